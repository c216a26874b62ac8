"""The cone of descent on trajectories (pure)."""

import math

import pytest

from services.uav_flight.cone import ConeOfDescent

pytestmark = pytest.mark.timeout(20)
TARGET = (5.0, 2.0, 0.4)


def test_radius_is_9cm_at_target_height_and_grows_with_10_degrees():
    cone = ConeOfDescent()
    assert cone.radius(0.0) == pytest.approx(0.09)
    assert cone.radius(1.0) - cone.radius(0.0) == pytest.approx(math.tan(math.radians(10)))
    assert cone.radius(1.0, inner=True) < cone.radius(1.0)
    assert cone.radius(-0.5) == pytest.approx(0.09)  # below the target height: no narrower


def test_centred_descent_ramps_down_to_the_target_and_stops_there():
    cone = ConeOfDescent()
    alt, cmd = 2.0, 2.0
    for _ in range(200):
        n, e, cmd = cone.setpoint((TARGET[0], TARGET[1], alt), TARGET, cmd, step=0.015)
        alt = cmd  # a perfect follower
    assert alt == pytest.approx(TARGET[2]) and cone.reached((5.0, 2.0, alt), TARGET)


def test_drifting_out_holds_height_until_back_inside_the_narrower_cone():
    cone = ConeOfDescent()
    h = 1.0  # above target
    r_out, r_in = cone.radius(h), cone.radius(h, inner=True)
    alt = TARGET[2] + h
    cmd = alt
    offsets = [0.0, 0.5 * r_out, 1.05 * r_out, 0.95 * r_out, 0.5 * (r_in + r_out), 0.95 * r_in, 0.0]
    allowed, cmds = [], []
    for off in offsets:
        _, _, new_cmd = cone.setpoint((TARGET[0] + off, TARGET[1], alt), TARGET, cmd, step=0.01)
        allowed.append(cone.descending)
        cmds.append(new_cmd)
        cmd = new_cmd
    # out at 1.05 r_out; still held at 0.95 r_out and between the cones (hysteresis); back at 0.95 r_in
    assert allowed == [True, True, False, False, False, True, True]
    held = cmds[2]
    assert cmds[3] == held and cmds[4] == held
    assert cmds[5] < held


def test_boundary_noise_does_not_chatter():
    cone = ConeOfDescent()
    h = 0.5
    r = cone.radius(h)
    switches, last = 0, True
    for k in range(400):  # jitter of +-1 mm around the outer boundary
        off = r + 0.001 * math.sin(k * 1.7)
        state = cone.update(off, h)
        switches += state != last
        last = state
    assert switches <= 1


def test_gust_during_descent_stops_it_and_descent_resumes_after():
    cone = ConeOfDescent()
    alt = cmd = 1.5
    track = []
    for k in range(300):
        drift = 0.25 if 60 <= k < 120 else 0.0  # a gust pushes it 25 cm sideways for a while
        _, _, cmd = cone.setpoint((TARGET[0] + drift, TARGET[1], alt), TARGET, cmd, step=0.01)
        alt += 0.5 * (cmd - alt)  # a lagging follower
        track.append((k, cone.descending, alt))
    during = [a for k, d, a in track if 62 <= k < 120]
    assert all(not d for k, d, _ in track if 62 <= k < 120)
    assert max(during) - min(during) < 0.01  # held height while outside
    assert track[-1][2] == pytest.approx(TARGET[2], abs=0.01)


def test_bad_parameters_are_refused():
    with pytest.raises(ValueError, match="hysteresis"):
        ConeOfDescent(half_angle_deg=3.0, hysteresis_deg=3.0)
