"""The drive-to-pose controller reaches the goal within limits, on the swerve model."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from services.ugv_base.drive_to import DriveLimits, step
from services.ugv_base.swerve import SwerveGeometry, forward, integrate, inverse

pytestmark = pytest.mark.timeout(60)

GEOM = SwerveGeometry()
coord = st.floats(-5.0, 5.0, allow_nan=False)
yaw = st.floats(-math.pi, math.pi, allow_nan=False)


def simulate(start, goal, limits: DriveLimits, dt=0.02, t_max=60.0):
    pose, twist, angles = np.array(start, float), np.zeros(3), np.zeros(4)
    peak_speed = peak_accel = 0.0
    for i in range(int(t_max / dt)):
        s = step(pose, goal, twist, dt, limits)
        peak_accel = max(peak_accel, float(np.linalg.norm(s.twist[:2] - twist[:2])) / dt)
        if s.arrived:
            return pose, i * dt, peak_speed, peak_accel
        peak_accel = max(peak_accel, float(np.linalg.norm(s.twist[:2] - twist[:2])) / dt)
        twist = s.twist
        cmd = inverse(GEOM, twist, angles)
        angles = cmd.angles
        actual = forward(GEOM, cmd.angles, cmd.speeds)  # what the wheels really do
        peak_speed = max(peak_speed, float(np.hypot(actual[0], actual[1])))
        pose = integrate(pose, actual, dt)
    raise AssertionError(f"did not arrive from {start} to {goal}: at {pose}")


@given(coord, coord, yaw, coord, coord, yaw)
@settings(max_examples=25, deadline=None)
def test_reaches_any_goal_within_tolerance_and_limits(x0, y0, t0, x1, y1, t1) -> None:
    limits = DriveLimits()
    pose, _, peak_speed, peak_accel = simulate([x0, y0, t0], np.array([x1, y1, t1]), limits)
    assert math.hypot(pose[0] - x1, pose[1] - y1) < limits.tol_xy
    assert abs(math.remainder(pose[2] - t1, 2 * math.pi)) < limits.tol_yaw
    assert peak_speed <= limits.max_speed + 1e-6
    assert peak_accel <= limits.max_accel + 1e-6


def test_a_straight_3_m_drive_takes_about_the_trapezoid_time() -> None:
    limits = DriveLimits(max_speed=1.0, max_accel=0.5)
    _, t, _, _ = simulate([0, 0, 0], np.array([3.0, 0, 0]), limits)
    # Trapezoid: 2 s up, 1 m cruise, 2 s down = 5 s; braking with 10 % margin adds a little.
    assert 5.0 <= t <= 5.6, t


def test_at_the_goal_the_command_is_zero_and_arrived() -> None:
    s = step(np.array([1.0, 2.0, 0.5]), np.array([1.0, 2.0, 0.5]), np.zeros(3), 0.02)
    assert s.arrived and not s.twist.any()


@pytest.mark.parametrize("dt", [0.1, 0.25, 0.5])
def test_a_coarse_control_period_still_arrives(dt) -> None:
    # A loaded process ticks late (the simulated mission at 5x runs the base at a few Hz of
    # sim time): each step must not command more than brings the base to the goal in one
    # period, or it overshoots and circles the goal for ever.
    limits = DriveLimits()
    pose, t, _, _ = simulate([-14.0, -8.0, 0.0], [-8.97, -17.34, 1.871], limits, dt=dt)
    assert np.hypot(pose[0] + 8.97, pose[1] + 17.34) < limits.tol_xy
    assert t < 40.0
