"""`brickwork sim mission`: the router, the stack and both machines start, both machines are
seen publishing states, mission.json and the timelines are written, and every child process
(and theirs) is gone afterwards. Run on an ephemeral router port and LiDAR port."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from runtime import ConfigError
from services.sim.mission_config import mission_services, parse_robots, prepare_config

pytestmark = pytest.mark.timeout(120)

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "configs" / "sim" / "mission_full.toml"


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def test_a_short_mission_starts_everything_reports_and_leaves_no_process_behind(
    tmp_path: Path,
) -> None:
    out = tmp_path / "sim"
    argv = [sys.executable, "-m", "runtime.cli", "sim", "mission", "--out", str(out),
            "--time-limit", "15", "--startup-timeout", "60"]  # fmt: skip
    r = subprocess.run(argv, capture_output=True, text=True, timeout=100, cwd=ROOT)
    assert "Traceback" not in r.stderr + r.stdout
    report = json.loads((out / "mission.json").read_text())
    # 15 sim s is not a mission: it ends at the limit (or earlier, at a failure), not done
    assert r.returncode == 1, r.stdout[-2000:]
    assert not report["ok"]
    assert report["reason"], report
    assert set(report["children"]) == {"router", "stack", "ugv_machine", "uav_machine"}
    for robot in ("ugv", "uav"):
        mach = report["machines"][robot]
        assert mach["transitions"] >= 1, (robot, report["reason"], r.stdout[-2000:])
        assert mach["state"] not in ("", "idle")
        assert mach["history"][0][2] == "start"
        assert mach["exit_code"] is not None and isinstance(mach["error"], str)
        png = Path(mach["timeline"])
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"{robot}: idle --start-->" in r.stdout
    assert report["sim_time"] > 0
    assert "score" in report and "placed_bricks" in report
    # every child was a process-group leader: nothing of any group is left
    for name, child in report["children"].items():
        assert not _group_alive(child["pid"]), f"{name} left processes behind"
        assert child["exit_code"] is not None


def test_the_run_folder_config_gets_this_runs_router_lidar_port_and_fresh_stores(
    tmp_path: Path,
) -> None:
    raw = tomllib.loads(CONFIG.read_text())
    old = tmp_path / "mission-ugv.db"
    old.write_bytes(b"a previous run")
    prep = prepare_config(raw, str(CONFIG), tmp_path, "tcp/127.0.0.85:7999")
    assert not old.exists()  # the mission starts from the beginning
    mission = tomllib.loads(prep.mission.read_text())
    stack = tomllib.loads(prep.stack.read_text())
    assert mission["zenoh"]["connect"] == ["tcp/127.0.0.85:7999"]
    port = mission["services"]["lidar"]["port"]
    assert mission["services"]["world"]["lidar"]["to"] == f"127.0.0.1:{port}"
    assert port != 2368
    assert prep.machines == {"ugv": "ugv_mission", "uav": "uav_mission"}
    assert mission["services"]["uav_mission"]["store"] == str(prep.stores["uav"])
    assert set(mission["services"]) - set(stack["services"]) == {"ugv_mission", "uav_mission"}
    # the given config is untouched
    assert tomllib.loads(CONFIG.read_text()) == raw


def test_a_config_without_both_machines_is_a_one_line_error(tmp_path: Path) -> None:
    raw = {"services": {"world": {}, "m": {"use": "fsm.service:UgvMission"}}}
    with pytest.raises(ConfigError, match="no mission machine for uav"):
        mission_services(raw, "x.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text('[runtime]\nrobot = "ugv"\n[services.world]\n')
    argv = [sys.executable, "-m", "runtime.cli", "sim", "mission", "-c", str(bad),
            "--out", str(tmp_path / "o")]  # fmt: skip
    r = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        f"error: {bad}: no mission machine for ugv, uav (a [services.<name>] with "
        "use = 'fsm.service:...', or OnRobot with service = 'fsm.service:...')"
    ]
    r = subprocess.run(argv[:-2] + ["--time-limit", "0"], capture_output=True, text=True,
                       timeout=60)  # fmt: skip
    assert r.returncode == 2 and r.stderr.startswith("error: --time-limit: must be > 0")


def test_robots_uav_runs_the_uav_machine_alone_in_the_whole_world(tmp_path: Path) -> None:
    raw = tomllib.loads(CONFIG.read_text())
    prep = prepare_config(raw, str(CONFIG), tmp_path, "tcp/127.0.0.85:7999", ("uav",))
    mission = tomllib.loads(prep.mission.read_text())
    stack = tomllib.loads(prep.stack.read_text())
    assert prep.machines == {"uav": "uav_mission"} and set(prep.stores) == {"uav"}
    assert "ugv_mission" not in mission["services"]
    # the world and every other service still run: only the UGV's machine is left out
    assert set(stack["services"]) == set(raw["services"]) - {"ugv_mission", "uav_mission"}
    assert parse_robots("uav") == ("uav",) and parse_robots("uav, ugv") == ("ugv", "uav")
    for bad in ("", "uav,drone"):
        with pytest.raises(ConfigError, match="--robots: expected a comma-separated list"):
            parse_robots(bad)


def test_the_run_goes_on_while_one_machine_works_and_ends_when_all_have_ended() -> None:
    from services.sim.mission_run import all_ended

    # one robot out is not the end of the team's mission
    assert all_ended({"ugv": "failed", "uav": "transport.place"}) is None
    assert all_ended({"ugv": "manipulation.store", "uav": "done"}) is None
    assert all_ended({"ugv": "failed", "uav": "done"}) == "ugv machine failed, uav machine done"
    assert all_ended({"ugv": "failed", "uav": "failed"}) == "ugv machine failed, uav machine failed"
    assert all_ended({"ugv": "done", "uav": "done"}) == "both machines done"
    assert all_ended({"uav": "done"}) == "machine done"
