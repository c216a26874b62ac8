"""The per-brick optimisation on boxes sampled with numpy (no simulator)."""

import numpy as np
import pytest

from services.ugv_perception.bricks import BrickParams, optimise_bricks, touching_pairs
from services.ugv_perception.model import pose_xyyaw, wrap, yaw_of
from services.ugv_perception.preprocess import prepare
from services.ugv_perception.render import render_model

from .test_render_align import SENSOR, layout, sampled_scan

pytestmark = pytest.mark.timeout(60)


def perturbed(poses, rng, shift=0.03, yaw_deg=5.0):
    out = poses.copy()
    for j in range(len(poses)):
        d = pose_xyyaw(
            *rng.uniform(-shift, shift, 2), 0.0, np.deg2rad(rng.uniform(-yaw_deg, yaw_deg))
        )
        out[j] = poses[j] @ d
    return out


def spaced_layout():
    poses, sizes = layout()
    poses[:, 1, 3] *= 1.5  # 0.4 m between the rows' centres
    return poses, sizes


def test_every_brick_is_refined_to_millimetres_from_3_cm_and_5_deg():
    rng = np.random.default_rng(2)
    truth, sizes = spaced_layout()
    _check_refinement(rng, truth, sizes)


def test_close_neighbours_are_refined_as_well_without_pair_terms():
    # the pile setting: with pair terms on, the red brick 0.16 m from the long one would be
    # dragged 3.7 deg along with the long one's yaw correction (its own yaw stiffness is small)
    _check_refinement(np.random.default_rng(2), *layout(), BrickParams(lambda_r=0, lambda_t=0))


def _check_refinement(rng, truth, sizes, params=None):
    scan = sampled_scan(truth, sizes, rng, sigma=0.003)
    guess = perturbed(truth, rng)
    prep = prepare(scan, np.zeros(3), 2.5)
    model = render_model(guess, sizes, SENSOR, ground_z=0.0)
    fit = optimise_bricks(
        guess, sizes, model, prep.scan.points, prep.normals, prep.index, 0.0, params=params
    )
    assert fit.iterations <= 20
    for j in range(len(truth)):
        if fit.sigma_xy[j] > 0.05:  # a long axis with no end in view: kept, and flagged
            continue
        assert np.linalg.norm(fit.poses[j, :2, 3] - truth[j, :2, 3]) < 0.006, j
        assert abs(float(wrap(yaw_of(fit.poses[j]) - yaw_of(truth[j])))) < np.deg2rad(0.5), j
        assert abs(fit.poses[j, 2, 3] - 0.1) < 0.005


def test_excluded_bricks_keep_their_guess():
    rng = np.random.default_rng(3)
    truth, sizes = layout()
    scan = sampled_scan(truth, sizes, rng)
    guess = perturbed(truth, rng)
    prep = prepare(scan, np.zeros(3), 2.5)
    model = render_model(guess, sizes, SENSOR, ground_z=0.0)
    active = np.array([True, False, True, False])
    fit = optimise_bricks(guess, sizes, model, prep.scan.points, prep.normals, prep.index, 0.0,
                          active=active)  # fmt: skip
    np.testing.assert_allclose(fit.poses[~active], guess[~active])
    assert np.linalg.norm(fit.poses[0, :2, 3] - truth[0, :2, 3]) < 0.01


def test_touching_bricks_are_paired_and_the_pair_term_holds_an_unseen_one():
    sizes = np.array([[0.6, 0.2, 0.2], [0.6, 0.2, 0.2], [0.6, 0.2, 0.2]])
    poses = np.stack([pose_xyyaw(0.6 * i, 0.0, 0.1, 0.0) for i in range(2)] +
                     [pose_xyyaw(3.0, 0.0, 0.1, 0.0)])  # fmt: skip
    pairs = touching_pairs(poses, sizes, 0.03)
    assert pairs.tolist() == [[0, 1]]
    rng = np.random.default_rng(4)
    # only brick 0 is in the scan, 2 cm towards the sensor from where the model has it
    truth = poses.copy()
    truth[0, 1, 3] -= 0.02
    scan = sampled_scan(truth[:1], sizes[:1], rng, sigma=0.002)
    prep = prepare(scan, np.zeros(3), 2.5)
    model = render_model(poses, sizes, SENSOR, ground_z=0.0)
    fit = optimise_bricks(poses, sizes, model, prep.scan.points, prep.normals, prep.index, 0.0)
    assert abs(fit.poses[0, 1, 3] - truth[0, 1, 3]) < 0.006
    # brick 1 is not in the scan: the pair term drags it along, brick 2 (unpaired) stays
    assert fit.poses[1, 1, 3] < poses[1, 1, 3] - 0.002
    np.testing.assert_allclose(fit.poses[2], poses[2])
