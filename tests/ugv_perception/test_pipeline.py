"""The whole pipeline on the simulator's arena: rough alignment, per-brick poses, confidence,
and the "not found" answers for bad input."""

import numpy as np
import pytest

from services.sim.scenes import ugv_pile_scene, ugv_scan_pose
from services.ugv_perception.model import BrickGuess, Scan, WorldGuess, pose_xyyaw, wrap, yaw_of
from services.ugv_perception.pipeline import perceive
from services.vocab import BrickType

from .conftest import sweep, truth_guess

pytestmark = pytest.mark.timeout(90)


def errors(scene, res):
    out = {}
    for b in res.bricks:
        G = scene.brick(b.id).pose
        out[b.id] = (np.linalg.norm(b.pose_base[:3, 3] - G[:3, 3]),
                     abs(float(wrap(yaw_of(b.pose_base) - yaw_of(G)))), b.confidence)  # fmt: skip
    return out


def test_guess_off_by_20_cm_and_6_deg_is_corrected_per_brick(small_pile):
    scene, scan, guess = small_pile
    res = perceive(scan, guess)
    assert res.found, res.reason
    e = np.linalg.norm(res.target_pose[:2, 3] - scene.ugv_pile_pose[:2, 3])
    assert e < 0.05
    errs = errors(scene, res)
    rough = {b.id: np.linalg.norm(T[:3, 3] - scene.brick(b.id).pose[:3, 3])
             for b, T in zip(guess.bricks, guess.brick_poses(res.rough_pose), strict=True)}  # fmt: skip
    confident = [k for k, (_, _, c) in errs.items() if c >= 0.5]
    assert confident, "no brick confident"
    for k in confident:
        t, y, _ = errs[k]
        assert t < 0.03 and y < np.deg2rad(3.0), (k, t, np.degrees(y))
    # the per-brick stage improves on the rough pose of every well seen brick
    assert np.mean([errs[k][0] for k in confident]) < np.mean([rough[k] for k in confident])


def test_a_knocked_over_brick_gets_low_confidence():
    scene = ugv_pile_scene(3, n_bricks=6)
    knocked = next(b for b in scene.bricks if b.id.startswith("ugv-G"))
    T = knocked.pose.copy()
    R = np.array([[np.cos(1.2), 0, np.sin(1.2)], [0, 1, 0], [-np.sin(1.2), 0, np.cos(1.2)]])
    T[:3, :3] = T[:3, :3] @ R  # pitched 70 deg: resting on its end, leaning
    T[2, 3] = 0.5 * (0.6 * np.sin(1.2) + 0.2 * np.cos(1.2))
    knocked.pose = T
    scan = sweep(scene, ugv_scan_pose(scene, "pile"), 12, seed=4)
    guess = truth_guess(scene)
    guess = WorldGuess("pile", guess.pose, [
        BrickGuess(b.id, b.type, pose_xyyaw(*b.pose[:2, 3], 0.1, 0.0)) if b.id == knocked.id else b
        for b in guess.bricks])  # fmt: skip
    res = perceive(scan, guess)
    assert res.found, res.reason
    ratio = {b.id: b.found_points / max(b.expected_points, 1) for b in res.bricks}
    assert next(b for b in res.bricks if b.id == knocked.id).confidence < 0.5
    assert ratio[knocked.id] < 0.5
    others = [r for k, r in ratio.items() if k != knocked.id]
    assert np.median(others) > 0.8  # the upright bricks' expected points are found


def test_a_missing_brick_gets_low_confidence(small_pile):
    scene, scan, guess = small_pile
    ghost = BrickGuess("ghost", BrickType.GREEN, pose_xyyaw(0.0, -2.3, 0.1, 0.0))
    res = perceive(scan, WorldGuess("pile", guess.pose, [*guess.bricks, ghost]))
    assert res.found, res.reason
    assert next(b for b in res.bricks if b.id == "ghost").confidence < 0.2


def _scan(n, value=0.0):
    p = np.full((n, 3), value)
    return Scan(p, np.zeros((n, 3)))


@pytest.mark.parametrize(
    "make, words",
    [
        (lambda s, g: (_scan(0), g), "finite points"),
        (lambda s, g: (_scan(50), g), "finite points"),
        (lambda s, g: (_scan(5000, np.nan), g), "finite points"),
        (lambda s, g: (s, WorldGuess("pile", g.pose, [])), "no bricks"),
        (lambda s, g: (s, WorldGuess("pile", np.full((4, 4), np.nan), g.bricks)), "finite 4x4"),
        (lambda s, g: (s, WorldGuess("tower", g.pose, g.bricks)), "unknown target"),
        (
            lambda s, g: (s, WorldGuess("pile", g.pose @ pose_xyyaw(8.0, 3.0, 0, 0), g.bricks)),
            "near the guessed pile",
        ),
        (lambda s, g: (Scan(s.points, s.origins[:10]), g), "origins"),
    ],
)
def test_bad_input_is_not_found_with_a_reason(small_pile, make, words):
    _, scan, guess = small_pile
    res = perceive(*make(scan, guess))
    assert not res.found
    assert words in res.reason, res.reason
