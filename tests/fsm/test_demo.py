"""`brickwork demo`: every stage runs, says what it did, and writes its picture."""

import subprocess
import sys

import pytest

pytestmark = pytest.mark.timeout(240)


def test_demo_runs_every_stage_and_writes_pictures(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys; from runtime.cli import main; sys.exit(main())",
            "demo",
            "--out",
            str(tmp_path),
            "--kills",
            "2",
        ],
        capture_output=True,
        text=True,
        timeout=220,
    )
    assert r.returncode == 0, r.stderr
    # it says that this is the per-stage demo, and where the live mission is
    assert "every stage on simulated data" in r.stdout and "brickwork sim mission" in r.stdout
    assert "bricks lost 0, duplicated 0, placed twice 0" in r.stdout
    assert r.stdout.rstrip().endswith("done.")
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert {
        "1_arena.png",
        "2_build_plan.png",
        "4_uav_bricks.png",
        "5_uav_wall.png",
        "6_ugv_timeline.png",
        "6_uav_timeline.png",
    } <= set(pngs)
    assert all((tmp_path / p).stat().st_size > 5000 for p in pngs)
