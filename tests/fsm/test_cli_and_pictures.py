"""`brickwork mission ...` verbs, the mermaid diagram and the timeline pictures."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import pytest
import typer
from typer.testing import CliRunner

from fsm import diagram
from fsm.cli import register
from fsm.testbed.inproc import aio, make_world, run_life
from fsm.uav import UavMachine
from fsm.ugv import UgvMachine

pytestmark = pytest.mark.timeout(60)


def _app() -> typer.Typer:
    root = typer.Typer()
    register(root)

    @root.callback()
    def _root() -> None:  # keep `mission` a sub-command
        pass

    return root


@aio
async def _store(tmp_path: Path) -> Path:
    db = tmp_path / "ugv.db"
    final, _ = await run_life("ugv", make_world("ugv", 1), db)
    assert final == "done"
    return db


def test_status_prints_the_state_and_the_brick_table(tmp_path: Path) -> None:
    db = _store(tmp_path)
    r = CliRunner().invoke(_app(), ["mission", "status", "--robot", "ugv", "--store", str(db)])
    assert r.exit_code == 0, r.output
    assert "state   done" in r.output and "placed 10" in r.output
    rows = [
        line for line in r.output.splitlines() if line.split()[:1] and line.split()[0].isdigit()
    ]
    assert sum(line.split()[3] == "placed" for line in rows) == 10  # a row per brick


def test_status_of_a_bad_store_is_one_error_line(tmp_path: Path) -> None:
    bad = tmp_path / "ugv.db"
    bad.write_text("not a database" * 100)
    r = CliRunner().invoke(_app(), ["mission", "status", "--store", str(bad)])
    assert r.exit_code == 3
    assert r.output.strip().count("\n") == 0 and r.output.startswith("error: mission store")
    r = CliRunner().invoke(_app(), ["mission", "status", "--store", str(tmp_path / "none.db")])
    assert r.exit_code != 0 and "no such file" in r.output


def test_reset_store_asks_before_deleting(tmp_path: Path) -> None:
    db = _store(tmp_path)
    r = CliRunner().invoke(_app(), ["mission", "reset-store", "--store", str(db)], input="n\n")
    assert r.exit_code == 1 and db.exists() and "state done" in r.output
    r = CliRunner().invoke(_app(), ["mission", "reset-store", "--store", str(db)], input="y\n")
    assert r.exit_code == 0 and not db.exists()


def test_run_with_a_bad_config_is_a_clear_error(tmp_path: Path) -> None:
    cfg = tmp_path / "m.toml"
    cfg.write_text('[services.mission]\nuse = "fsm.service:UgvMission"\nstroe = "x.db"\n')
    r = CliRunner().invoke(_app(), ["mission", "run", "-c", str(cfg)])
    assert r.exit_code == 2


def test_mermaid_diagram_has_every_row_and_highlights_the_current_state(tmp_path: Path) -> None:
    db = _store(tmp_path)
    for machine in (UgvMachine, UavMachine):
        text = diagram.mermaid(machine, "manipulation.grip")
        assert text.startswith("stateDiagram-v2")
        assert text.count(" --> ") == len(machine.TRANSITIONS) + 2
        assert "class manipulation__grip current" in text
    r = CliRunner().invoke(_app(), ["mission", "diagram", "--store", str(db)])
    assert r.exit_code == 0 and "class done current" in r.output


def test_timeline_png_from_the_store(tmp_path: Path) -> None:
    db = _store(tmp_path)
    png = tmp_path / "t.png"
    r = CliRunner().invoke(_app(), ["mission", "timeline", "--store", str(db), "-o", str(png)])
    assert r.exit_code == 0, r.output
    img = cv2.imread(str(png))
    assert img is not None and img.shape[1] == 1600 and (img < 200).any()


def test_timeline_png_from_a_recording(tmp_path: Path) -> None:
    from mcap.writer import Writer

    rec = tmp_path / "r.mcap"
    with rec.open("wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("bw.fsm.MachineState", "jsonschema", b"{}")
        ch = w.register_channel("bw/uav/fsm/state", "json", sid)
        for i, (state, ev) in enumerate([("flight.takeoff", "start"), ("search.fly_to_pile", "airborne"),
                                         ("recover.check_status", "restart"), ("done", "finished")]):  # fmt: skip
            msg = {
                "robot": "uav",
                "state": state,
                "source": "",
                "event": ev,
                "seq": i,
                "stamp": 10.0 + i,
            }
            w.add_message(ch, log_time=i, data=json.dumps(msg).encode(), publish_time=i)
        w.finish()
    assert [r[1] for r in diagram.transitions_from_mcap(rec, "uav")][-1] == "done"
    png = tmp_path / "t.png"
    r = CliRunner().invoke(
        _app(), ["mission", "timeline", "--robot", "uav", "--recording", str(rec), "-o", str(png)]
    )
    assert r.exit_code == 0, r.output
    assert cv2.imread(str(png)) is not None
