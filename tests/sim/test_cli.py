"""`brickwork sim` verbs write pictures a person can check, and refuse bad input in one line."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from services.sim.cli import register

pytestmark = pytest.mark.timeout(60)


@pytest.fixture(scope="module")
def app():
    a = typer.Typer()
    register(a)
    a.command("other")(lambda: None)
    return a


def test_map_render_and_scan_write_pngs_and_points(app, tmp_path):
    r = CliRunner()
    res = r.invoke(app, ["sim", "map", "--seed", "1", "--out", str(tmp_path / "map.png")])
    assert res.exit_code == 0, res.output
    m = cv2.imread(str(tmp_path / "map.png"))
    assert m.shape == (1000, 1000, 3)
    res = r.invoke(
        app,
        [
            "sim",
            "render",
            "--view",
            "uav_wall",
            "--out",
            str(tmp_path / "v.png"),
            "--depth",
            str(tmp_path / "d.png"),
        ],
    )
    assert res.exit_code == 0, res.output
    assert cv2.imread(str(tmp_path / "v.png")).shape == (720, 1280, 3)
    assert cv2.imread(str(tmp_path / "d.png")).shape == (720, 1280, 3)
    res = r.invoke(
        app, ["sim", "scan", "--out", str(tmp_path / "s.png"), "--npy", str(tmp_path / "s.npy")]
    )
    assert res.exit_code == 0, res.output
    pts = np.load(tmp_path / "s.npy")
    assert pts.shape[1] == 5 and len(pts) > 5000


def test_bad_arguments_give_one_error_line(app, tmp_path):
    r = CliRunner()
    for args, msg in [
        (["sim", "render", "--view", "moon"], "--view: 'moon' is not one of"),
        (["sim", "scan", "--target", "roof"], "--target: 'roof' is not 'pile' or 'wall'"),
        (["sim", "map", "--arena", str(tmp_path / "none.toml")], "none.toml: no such file"),
    ]:
        res = r.invoke(app, args)
        assert res.exit_code != 0
        lines = [x for x in res.output.splitlines() if x.strip()]
        assert len(lines) == 1 and lines[0].startswith("error: ") and msg in lines[0], res.output
    bad = tmp_path / "w.toml"
    bad.write_text("[runtime]\nrobot = 'sim'\n")
    res = r.invoke(app, ["sim", "-c", str(bad)])
    assert res.exit_code == 2 and "no [services.world] table" in res.output
