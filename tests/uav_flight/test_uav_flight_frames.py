"""The body pose the flight service publishes: NED telemetry to an FLU body in the arena frame."""

import math

import numpy as np
import pytest

from services.uav_flight.frames import body_in_arena

pytestmark = pytest.mark.timeout(10)


def test_level_flight_north_faces_arena_y():
    T = body_in_arena(north=3.0, east=1.0, altitude=2.0, roll_deg=0, pitch_deg=0, yaw_deg=0,
                      home=(10.0, -5.0))  # fmt: skip
    assert np.allclose(T[:3, 3], [11.0, -2.0, 2.0])
    assert np.allclose(T[:3, 0], [0, 1, 0])  # forward = north = arena +y
    assert np.allclose(T[:3, 2], [0, 0, 1])  # FLU z up


def test_yaw_east_and_nose_up_pitch():
    T = body_in_arena(0, 0, 0, roll_deg=0, pitch_deg=0, yaw_deg=90)
    assert np.allclose(T[:3, 0], [1, 0, 0])  # yaw 90 (clockwise from north) faces east
    T = body_in_arena(0, 0, 0, roll_deg=0, pitch_deg=10, yaw_deg=90)
    assert T[2, 0] == pytest.approx(math.sin(math.radians(10)))  # nose up: forward rises
    T = body_in_arena(0, 0, 0, roll_deg=10, pitch_deg=0, yaw_deg=0)
    assert T[2, 1] == pytest.approx(math.sin(math.radians(10)))  # right wing down: FLU y (left) up
