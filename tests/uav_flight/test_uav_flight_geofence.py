"""The geofence and the setpoint guard, on points whose answer is known by construction."""

import numpy as np
import pytest

from services.uav_flight.geofence import FenceError, Geofence, SetpointGuard

pytestmark = pytest.mark.timeout(20)
# An L: the union of two rectangles, so insideness is known without a point-in-polygon test.
L_SHAPE = [(0, 0), (20, 0), (20, 8), (8, 8), (8, 20), (0, 20)]


def in_l(n: float, e: float) -> bool:
    return (0 < n < 20 and 0 < e < 8) or (0 < n < 8 and 0 < e < 20)


def test_random_points_in_a_concave_fence_match_the_known_answer():
    fence = Geofence(L_SHAPE, floor=0.5, ceiling=6.0)
    rng = np.random.default_rng(1)
    for n, e, alt in rng.uniform([-5, -5, -1], [25, 25, 8], size=(5000, 3)):
        if min(abs(n - v) for v in (0, 8, 20)) < 1e-6 or min(abs(e - v) for v in (0, 8, 20)) < 1e-6:
            continue
        expected_ok = in_l(n, e) and 0.5 <= alt <= 6.0
        assert (fence.violation(n, e, alt) is None) == expected_ok, (n, e, alt)


def test_reasons_name_what_is_wrong():
    fence = Geofence(L_SHAPE, floor=0.5, ceiling=6.0)
    assert fence.violation(4, 4, 2) is None
    assert fence.violation(4, 4, 7) == "above ceiling"
    assert fence.violation(4, 4, 0.2) == "below floor"
    assert fence.violation(15, 15, 2) == "outside polygon"  # the L's notch
    assert fence.violation(float("nan"), 4, 2) == "not finite"


def test_guard_refuses_a_path_across_the_notch_and_counts_by_reason():
    guard = SetpointGuard(Geofence(L_SHAPE, floor=0.5, ceiling=6.0))
    assert guard.check((18, 4, 2), current=(4, 4, 2)) is None
    assert guard.check((4, 18, 2), current=(18, 4, 2)) == "path leaves polygon"  # cuts the notch
    assert guard.check((15, 15, 2)) == "outside polygon"
    assert guard.check((4, 4, 9)) == "above ceiling"
    assert guard.accepted == 1 and guard.refused_total == 3
    assert guard.refused["path leaves polygon"] == 1


@pytest.mark.parametrize(
    "polygon, floor, ceiling, message",
    [
        ([(0, 0), (1, 0)], 0.5, 5, "at least 3"),
        ([(0, 0), (10, 10), (10, 0), (0, 10)], 0.5, 5, "crosses itself"),
        ([(0, 0), (1, 1), (2, 2)], 0.5, 5, "no area"),
        ([(0, 0), (10, 0), (10, 10)], 5, 5, "below the ceiling"),
    ],
)
def test_unusable_fences_are_refused(polygon, floor, ceiling, message):
    with pytest.raises(FenceError, match=message):
        Geofence(polygon, floor, ceiling)
