"""The cone of descent driving the point-mass multicopter through a gust (pure, no network)."""

import math

import cv2
import numpy as np
import pytest

from drivers.mavlink.vehicle import Multicopter
from services.uav_flight.cone import ConeOfDescent
from services.uav_flight.draw import draw_descent

pytestmark = pytest.mark.timeout(30)
DT, RATE = 0.05, 0.3  # 20 Hz setpoints, 0.3 m/s descent
TARGET = (1.0, 0.5, 0.16)  # plate pressed 4 cm onto a red brick's patch


def descend(gust: tuple[float, float, float] | None, tmp_path=None):
    uav = Multicopter()
    uav.armed = True
    uav.p[:] = (TARGET[0] + 0.05, TARGET[1], -2.0)
    uav.hold_here()
    cone = ConeOfDescent()
    cmd = 2.0
    track = []
    for k in range(int(20.0 / DT)):
        if gust and k == int(2.0 / DT):
            uav.wind.burst(gust, 1.0)
        pos = (float(uav.p[0]), float(uav.p[1]), uav.altitude)
        n, e, cmd = cone.setpoint(pos, TARGET, cmd, RATE * DT)
        uav.set_target(n, e, -cmd)
        for _ in range(10):
            uav.step(DT / 10)
        offset = math.hypot(uav.p[0] - TARGET[0], uav.p[1] - TARGET[1])
        track.append((offset, uav.altitude, cone.descending))
        if cone.reached((float(uav.p[0]), float(uav.p[1]), uav.altitude), TARGET):
            break
    return cone, track


def test_calm_descent_reaches_the_patch_within_9cm_without_leaving_the_cone():
    cone, track = descend(None)
    assert all(d for _, _, d in track)
    offset, alt, _ = track[-1]
    assert offset <= 0.09 and alt == pytest.approx(TARGET[2], abs=0.03)


def test_gust_pushes_it_out_it_holds_height_then_finishes_inside_9cm(tmp_path):
    cone, track = descend((0.0, 3.0, 0.0))
    out = [i for i, (_, _, d) in enumerate(track) if not d]
    assert out, "the gust did not push it out of the cone; the test would prove nothing"
    alts_out = [track[i][1] for i in out]
    assert max(alts_out) - min(alts_out) < 0.1  # held its height (no descending outside)
    # height lost while outside the cone is only the braking of the descent already under way
    lost = sum(
        max(0.0, a1 - a2)
        for (_, a1, d1), (_, a2, _) in zip(track, track[1:], strict=False)
        if not d1
    )
    assert lost < 0.05
    offset, alt, _ = track[-1]
    assert offset <= 0.09 and alt == pytest.approx(TARGET[2], abs=0.03)
    img = draw_descent(track, TARGET[2], cone)
    path = tmp_path / "descent.png"
    assert cv2.imwrite(str(path), img)
    red = np.all(img == (40, 40, 220), axis=2).sum()
    green = np.all(img == (40, 160, 40), axis=2).sum()
    assert red > 0 and green > 0  # both phases are in the picture
