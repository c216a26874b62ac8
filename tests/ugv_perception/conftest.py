"""Scenes for the UGV perception tests: the simulator's arena with a small UGV pile."""

from __future__ import annotations

import numpy as np
import pytest

from services.sim.geometry import inv, rot_x  # noqa: F401 (rot_x is shared with test_service)
from services.sim.lidar import Vlp16Sim
from services.sim.scenes import ugv_pile_scene, ugv_scan_pose
from services.ugv_perception.model import BrickGuess, Scan, WorldGuess, pose_xyyaw


def sweep(scene, T0: np.ndarray, revs: int, seed: int = 0, sigma: float = 0.03) -> Scan:
    lidar = Vlp16Sim(scene, noise_sigma=sigma, seed=seed)
    scans = []
    for tilt in np.linspace(-25.0, 25.0, revs):
        T = T0.copy()
        T[:3, :3] = T0[:3, :3] @ rot_x(np.deg2rad(tilt))
        scans.append(Scan.from_sensor(lidar.points(T), T))
    return Scan.concat(scans)


def truth_guess(scene, offset: np.ndarray | None = None) -> WorldGuess:
    """The world model's guess: the true UGV bricks relative to the pile, rounded to nominal
    (slot) positions, at the pile pose moved by `offset`."""
    Tp = scene.ugv_pile_pose
    bricks = []
    for b in scene.bricks:
        if not b.id.startswith("ugv-"):
            continue
        rel = inv(Tp) @ b.pose
        nominal = pose_xyyaw(round(rel[0, 3] / 0.05) * 0.05, round(rel[1, 3] / 0.05) * 0.05,
                             0.1, 0.0)  # fmt: skip
        bricks.append(BrickGuess(b.id, b.type, nominal))
    T = Tp @ (offset if offset is not None else np.eye(4))
    return WorldGuess("pile", T, bricks)


@pytest.fixture(scope="session")
def small_pile():
    """A 6-brick UGV pile, a 30-revolution nodding sweep, and a guess off by 0.2 m / 6 deg."""
    scene = ugv_pile_scene(3, n_bricks=6)
    scan = sweep(scene, ugv_scan_pose(scene, "pile"), 30, seed=3)
    guess = truth_guess(scene, pose_xyyaw(0.15, -0.12, 0.0, np.deg2rad(6.0)))
    return scene, scan, guess
