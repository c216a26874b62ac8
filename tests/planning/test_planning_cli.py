"""`brickwork plan`: text and JSON output, the PNG, and one-line errors with exit code 2."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from services.planning.cli import register
from services.vocab import BRICK_RGB, BrickType

pytestmark = pytest.mark.timeout(30)

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "configs/blueprints/ugv_example.txt"
DATA = Path(__file__).parent / "data"


@pytest.fixture
def app() -> typer.Typer:
    app = typer.Typer()
    register(app)

    @app.callback()
    def main() -> None:  # a group, so the command is invoked as `plan ...`
        pass

    return app


def run(app: typer.Typer, *args: str):
    return CliRunner().invoke(app, ["plan", *map(str, args)])


def test_json_has_the_keys_the_issue_names(app: typer.Typer) -> None:
    res = run(app, EXAMPLE, "--json")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["stands"] == pytest.approx([0.825, 1.275, 2.925])
    assert out["B"] == 3 == len(out["per_stand"])
    assert out["d"] == pytest.approx(2.1)
    assert out["storage_moves"] == 24
    assert sum(len(s["bricks"]) for s in out["per_stand"]) == 35
    assert [b["order"] for s in out["per_stand"] for b in s["bricks"]] == list(range(1, 36))
    assert out["orange"]["stands"] == pytest.approx([0.9, 2.7])
    assert len(out["storage"]["take_from"]) == 35


def test_greedy_flag_switches_the_method(app: typer.Typer) -> None:
    out = json.loads(run(app, EXAMPLE, "--json", "--greedy").stdout)
    assert out["method"] == "greedy"
    opt = json.loads(run(app, EXAMPLE, "--json").stdout)
    assert (opt["B"], opt["d"]) <= (out["B"], out["d"])


def test_text_output_lists_stands_bricks_and_storage(app: typer.Typer) -> None:
    res = run(app, EXAMPLE)
    assert res.exit_code == 0, res.output
    assert "|S| = 3, d_S = 2.100 m" in res.stdout
    assert "stand 1  x =  0.825 m" in res.stdout
    assert "24 compartment moves" in res.stdout
    assert "orange segment: 2 stands" in res.stdout


def test_png_shows_the_bricks_in_their_colours(app: typer.Typer, tmp_path: Path) -> None:
    png = tmp_path / "plan.png"
    res = run(app, EXAMPLE, "--png", png)
    assert res.exit_code == 0, res.output
    img = cv2.imread(str(png))
    assert img is not None and img.shape[1] > 1000
    for kind in (BrickType.RED, BrickType.GREEN, BrickType.BLUE, BrickType.ORANGE):
        r, g, b = BRICK_RGB[kind]
        hits = np.all(img == np.array([b, g, r], np.uint8), axis=2).sum()
        assert hits > 2000, kind


@pytest.mark.parametrize(
    ("name", "where"),
    [("bad_token.txt", ":2:9: "), ("bad_count.txt", ":3:1: "), ("bad_layers.txt", ":4:1: ")],
)
def test_bad_blueprint_prints_one_line_and_exits_2(app: typer.Typer, name: str, where: str) -> None:
    res = run(app, DATA / name)
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and where in lines[0]
    assert "Traceback" not in res.output


def test_missing_blueprint_and_unwritable_png_are_one_line_errors(
    app: typer.Typer, tmp_path: Path
) -> None:
    res = run(app, tmp_path / "none.txt")
    assert res.exit_code == 2 and res.stderr.startswith("error: ")
    res = run(app, EXAMPLE, "--png", tmp_path / "no" / "dir.png")
    assert res.exit_code == 1
    assert res.stderr.strip().count("\n") == 0 and "cannot write PNG" in res.stderr


def test_short_reach_needs_more_stands(app: typer.Typer) -> None:
    short = json.loads(run(app, EXAMPLE, "--json", "--reach", "0.3").stdout)
    normal = json.loads(run(app, EXAMPLE, "--json").stdout)
    assert short["B"] > normal["B"]


def test_negative_gap_is_a_one_line_error(app: typer.Typer) -> None:
    res = run(app, EXAMPLE, "--gap", "-0.1")
    assert res.exit_code == 2
    assert res.stderr.startswith("error: --gap") and "Traceback" not in res.output


def test_installed_brickwork_command_runs_plan(tmp_path: Path) -> None:
    import subprocess
    import sys

    exe = [sys.executable, "-m", "runtime.cli", "plan"]
    ok = subprocess.run([*exe, str(EXAMPLE), "--json"], capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout.strip().splitlines()[-1])["B"] == 3
    bad = subprocess.run(
        [*exe, str(DATA / "bad_composition.txt")], capture_output=True, text=True, timeout=60
    )
    assert bad.returncode == 2
    assert bad.stderr.strip() == (
        f"error: {DATA / 'bad_composition.txt'}:4:3: layer is 3R 3G 1B, expected 4R 2G 1B"
    )
