"""Swerve kinematics: the wheels reproduce the twist, never turn more than a quarter turn."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from services.ugv_base.swerve import SwerveGeometry, forward, integrate, inverse, wheel_velocities

pytestmark = pytest.mark.timeout(60)

GEOM = SwerveGeometry()
speeds = st.floats(-6.0, 6.0, allow_nan=False)
rates = st.floats(-4.0, 4.0, allow_nan=False)
angles = st.lists(st.floats(-math.pi / 2, math.pi / 2), min_size=4, max_size=4)


@given(speeds, speeds, rates, angles)
@settings(max_examples=300, deadline=None)
def test_wheel_velocities_reproduce_the_scaled_twist(vx, vy, w, current) -> None:
    twist = np.array([vx, vy, w])
    cmd = inverse(GEOM, twist, np.array(current))
    ground = np.stack([cmd.speeds * np.cos(cmd.angles), cmd.speeds * np.sin(cmd.angles)], axis=1)
    np.testing.assert_allclose(ground, wheel_velocities(GEOM, twist * cmd.scale), atol=1e-5)
    if np.abs(cmd.speeds).max() > 1e-3:
        np.testing.assert_allclose(
            forward(GEOM, cmd.angles, cmd.speeds), twist * cmd.scale, atol=1e-5
        )


@given(speeds, speeds, rates, angles)
@settings(max_examples=300, deadline=None)
def test_no_wheel_turns_more_than_90_degrees_or_exceeds_4_m_s(vx, vy, w, current) -> None:
    cmd = inverse(GEOM, np.array([vx, vy, w]), np.array(current))
    assert np.all(np.abs(cmd.angles - np.array(current)) <= math.pi / 2 + 1e-9)
    assert np.all(np.abs(cmd.angles) <= math.pi + 1e-9)
    assert np.abs(cmd.speeds).max() <= 4.0 + 1e-9
    assert 0.0 < cmd.scale <= 1.0


def test_driving_backwards_flips_wheel_speed_instead_of_turning_the_wheels() -> None:
    cmd = inverse(GEOM, np.array([-1.0, 0.0, 0.0]), np.zeros(4))
    np.testing.assert_allclose(cmd.angles, 0.0, atol=1e-12)
    np.testing.assert_allclose(cmd.speeds, -1.0)


def test_pure_rotation_points_every_wheel_tangent_to_the_centre() -> None:
    cmd = inverse(GEOM, np.array([0.0, 0.0, 1.0]), np.zeros(4))
    radial = np.arctan2(GEOM.wheels[:, 1], GEOM.wheels[:, 0])
    # Tangent = radial + 90 deg, possibly flipped: the steering line is perpendicular to radial.
    np.testing.assert_allclose(np.cos(cmd.angles - radial), 0.0, atol=1e-9)
    np.testing.assert_allclose(np.abs(cmd.speeds), np.hypot(*GEOM.wheels.T), atol=1e-9)


def test_too_fast_a_twist_is_scaled_down_keeping_its_direction() -> None:
    cmd = inverse(GEOM, np.array([8.0, 0.0, 0.0]), np.zeros(4))
    assert cmd.scale == pytest.approx(0.5)
    np.testing.assert_allclose(cmd.speeds, 4.0)


def test_a_stopped_base_keeps_its_steering_angles() -> None:
    current = np.array([0.3, -0.2, 0.1, 1.0])
    cmd = inverse(GEOM, np.zeros(3), current)
    np.testing.assert_array_equal(cmd.angles, current)
    np.testing.assert_array_equal(cmd.speeds, 0.0)


def test_angles_near_the_servo_limit_come_back_inside_it() -> None:
    current = np.full(4, math.pi - 0.05)
    # Straight ahead plus a little left: direction 0.1 rad, equivalent to pi + 0.1 (out of range).
    cmd = inverse(GEOM, np.array([math.cos(0.1), math.sin(0.1), 0.0]), current)
    assert np.all(np.abs(cmd.angles) <= math.pi)
    np.testing.assert_allclose(
        forward(GEOM, cmd.angles, cmd.speeds), [math.cos(0.1), math.sin(0.1), 0], atol=1e-9
    )


@given(speeds, speeds, rates)
@settings(max_examples=100, deadline=None)
def test_integrating_in_small_steps_matches_one_exact_arc(vx, vy, w) -> None:
    assume(abs(w) > 1e-3)
    twist = np.array([vx, vy, w])
    pose = np.array([1.0, -2.0, 0.3])
    fine = pose
    for _ in range(200):
        fine = integrate(fine, twist, 0.005)
    coarse = integrate(pose, twist, 1.0)
    np.testing.assert_allclose(fine[:2], coarse[:2], atol=1e-6)
    assert math.cos(fine[2] - coarse[2]) == pytest.approx(1.0)
