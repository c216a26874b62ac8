"""Render-and-sample and the rough alignment, on boxes sampled with numpy (no simulator)."""

import numpy as np
import pytest

from services.ugv_perception.align import coarse_search, rough_align
from services.ugv_perception.model import Scan, pose_xyyaw, wrap, yaw_of
from services.ugv_perception.preprocess import prepare
from services.ugv_perception.render import GROUND, box_corners, render_model

pytestmark = pytest.mark.timeout(60)
SENSOR = np.array([[0.0, -2.5, 1.8]])


def layout():
    poses = np.stack([pose_xyyaw(-0.8 + 0.55 * i, 0.4 * (i % 2), 0.1, 0.1 * i) for i in range(4)])
    sizes = np.array([[0.3, 0.2, 0.2], [0.6, 0.2, 0.2], [1.2, 0.2, 0.2], [0.3, 0.2, 0.2]])
    return poses, sizes


def sampled_scan(poses, sizes, rng, sigma=0.005, step=0.01) -> Scan:
    """Box surfaces facing the sensor and the ground, sampled on a grid, with noise."""
    pts = []
    for T, s in zip(poses, sizes, strict=True):
        ax = [np.arange(-0.5, 0.5 + 1e-9, step / v) for v in s]
        for a in range(3):
            for sign in (-0.5, 0.5):
                g = np.stack(np.meshgrid(*[ax[k] if k != a else [sign] for k in range(3)],
                                         indexing="ij"), -1).reshape(-1, 3) * s  # fmt: skip
                w = g @ T[:3, :3].T + T[:3, 3]
                n = T[:3, a] * np.sign(sign)
                if (SENSOR[0] - w.mean(0)) @ n > 0 and not (a == 2 and sign < 0):
                    pts.append(w)
    gx, gy = np.meshgrid(np.arange(-2, 2, 0.03), np.arange(-1.5, 1.5, 0.03))
    ground = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], 1)
    inside = np.zeros(len(ground), bool)
    for T, s in zip(poses, sizes, strict=True):
        loc = (ground - T[:3, 3]) @ T[:3, :3]
        inside |= np.all(np.abs(loc[:, :2]) <= 0.5 * s[:2], axis=1)
    p = np.concatenate(pts + [ground[~inside]])
    p = p + rng.normal(0, sigma, p.shape)
    return Scan(p, np.broadcast_to(SENSOR[0], p.shape).copy())


def test_rendered_points_lie_on_the_boxes_and_face_the_sensor():
    poses, sizes = layout()
    m = render_model(poses, sizes, SENSOR, ground_z=0.0)
    assert set(np.unique(m.labels)) == {GROUND, 0, 1, 2, 3}
    for j in range(4):
        loc = (m.of(j) - poses[j, :3, 3]) @ poses[j, :3, :3]
        dist = np.min(np.abs(np.abs(loc) - 0.5 * sizes[j]), axis=1)
        assert dist.max() < 1e-4
    assert np.all(np.einsum("ij,ij->i", m.normals, SENSOR - m.points) > 0)
    d = np.linalg.norm(m.points[:, None] - m.points[None, :200], axis=2)
    d[d == 0] = np.inf
    assert np.median(d.min(0)) > 0.015  # voxel filtered to ~2 cm


def _err(T, T_true):
    return np.linalg.norm(T[:2, 3] - T_true[:2, 3]), abs(float(wrap(yaw_of(T) - yaw_of(T_true))))


def test_rough_alignment_recovers_a_guess_off_by_25_cm_and_8_deg():
    rng = np.random.default_rng(0)
    poses, sizes = layout()
    scan = sampled_scan(poses, sizes, rng)
    D = pose_xyyaw(0.2, -0.15, 0.0, np.deg2rad(8.0))  # the guess: everything moved by D
    guess = D[None] @ poses
    c = box_corners(guess, sizes).reshape(-1, 3)
    prep = prepare(scan, c.mean(0), 2.0)
    m = render_model(guess, sizes, SENSOR)
    T0, score = coarse_search(m.points, prep.scan.points)
    assert score > 0.5
    res = rough_align(m.points, m.normals, prep, T0)
    dp, dyaw = _err(res.T_corr @ D, np.eye(4))
    assert dp < 0.01 and dyaw < np.deg2rad(0.5)


def test_direction_term_turns_the_wall_onto_the_marker_line():
    rng = np.random.default_rng(1)
    poses, sizes = layout()
    scan = sampled_scan(poses, sizes, rng)
    c = box_corners(poses, sizes).reshape(-1, 3)
    prep = prepare(scan, c.mean(0), 2.0)
    m = render_model(poses, sizes, SENSOR)
    # a marker line 3 deg off the truth pulls the yaw towards it, the data pulls back
    line = np.array([np.cos(np.deg2rad(3)), np.sin(np.deg2rad(3)), 0.0])
    free = rough_align(m.points, m.normals, prep, None)
    pulled = rough_align(m.points, m.normals, prep, None, line_dir=line)
    y_free, y_pulled = float(yaw_of(free.T_corr)), float(yaw_of(pulled.T_corr))
    assert y_pulled > y_free
