"""The frame chain the machines use: arena -> odometry -> base -> arm mount -> TCP, the UR
rotation vector of a gripper pointing down, and world ENU <-> the flight service's frame."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from fsm import frames
from fsm.layout import default_rows, pile_layout, segment_plan

pytestmark = pytest.mark.timeout(10)


def _rotvec_to_matrix(rv: list[float]) -> np.ndarray:
    v = np.asarray(rv, float)
    th = np.linalg.norm(v)
    k = v / th
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * K @ K


def test_rotvec_down_points_the_tool_down_turned_by_yaw() -> None:
    for yaw in (-3.0, -1.2, 0.0, 0.4, 1.5, 3.1):
        R = _rotvec_to_matrix(frames.rotvec_down(yaw))
        assert R[:, 2] == pytest.approx([0, 0, -1], abs=1e-9)  # tool z straight down
        assert math.atan2(R[1, 0], R[0, 0]) == pytest.approx(frames.wrap(yaw), abs=1e-9)
        assert frames.yaw_of_rotvec_down(frames.rotvec_down(yaw)) == pytest.approx(
            frames.wrap(yaw), abs=1e-9
        )


def test_a_pose_goes_to_the_arm_frame_and_back() -> None:
    rng = random.Random(3)
    for _ in range(50):
        base = [rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-3, 3)]
        mount = [0.35, -0.1, 0.45, rng.uniform(-3, 3)]
        odom = [rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-3, 3)]
        arm = frames.arm_frame(base, mount, odom)
        brick = [rng.uniform(-20, 20), rng.uniform(-20, 20), 0.1, rng.uniform(-1.5, 1.5)]
        tcp = frames.tcp_pose(arm, brick, 0.1)
        back = frames.tcp_in_arena(arm, tcp)
        assert back[:2] == pytest.approx(brick[:2], abs=1e-9)
        assert back[2] == pytest.approx(brick[2] + 0.1, abs=1e-9)
        # a brick is symmetric under a half turn: the gripper may be turned by pi
        assert abs(math.sin(back[3] - brick[3])) < 1e-9


def test_the_arm_frame_composes_odometry_base_and_mount() -> None:
    # base at odometry (1, 0) facing +y; odometry origin at arena (10, 5) turned by +90 deg
    arm = frames.arm_frame([1.0, 0.0, math.pi / 2], [0.5, 0.0, 0.4, 0.0], [10.0, 5.0, math.pi / 2])
    # odom (1, 0) -> arena (10, 6); facing arena -x; the mount 0.5 ahead -> (9.5, 6)
    assert arm == pytest.approx([9.5, 6.0, 0.4, math.pi], abs=1e-9)
    # a brick 1 m ahead of the arm and 0.3 m below its base
    tcp = frames.tcp_pose(arm, [8.5, 6.0, 0.1, 0.0])
    assert tcp[:3] == pytest.approx([1.0, 0.0, -0.3], abs=1e-9)


def test_world_enu_and_the_flight_frame() -> None:
    home = [2.0, -3.0, 0.5, 0.0]
    n, e, alt, yaw = frames.enu_to_flight(home, [5.0, 1.0, 4.5, 0.0])  # facing east
    assert (n, e, alt) == pytest.approx((4.0, 3.0, 4.0))
    assert yaw == pytest.approx(90.0)  # east is 90 deg from north, clockwise
    assert frames.flight_to_enu(home, n, e, alt) == pytest.approx([5.0, 1.0, 4.5])


def test_the_pile_layout_and_the_planners_reply_as_the_machine_uses_them() -> None:
    from services.planning.messages import PlanRequest
    from services.planning.service import PlanningConfig, plan_reply

    pile = pile_layout(default_rows(), 0.4)
    assert len(pile) == 45 and len({b["id"] for b in pile}) == 45
    assert sum(b["type"] == "O" for b in pile) == 10
    reply = plan_reply(PlanRequest(blueprint="\n".join(["R R G B R G R"] * 5)), PlanningConfig())
    orange = segment_plan(reply, "orange", 1.0)
    colour = segment_plan(reply, "colour", 1.0)
    assert len(orange["slots"]) == 10 and len(colour["slots"]) == 35
    # every slot is loaded exactly once, and a bin's stack is loaded in reverse build order
    for seg in (orange, colour):
        assert sorted(seg["loading"]) == sorted(seg["slots"])
        order = [s for st in seg["stands"] for s in st["slots"]]
        for bin_ in {s["bin"] for s in seg["slots"].values()}:
            loaded = [s for s in seg["loading"] if seg["slots"][s]["bin"] == bin_]
            built = [s for s in order if seg["slots"][s]["bin"] == bin_]
            assert loaded == built[::-1]
    # the orange bricks stand on the orange arm, 0.2 m outside it, turned along it
    o = orange["slots"]["O1.1"]["rel"]
    assert o[0] == pytest.approx(-0.2) and o[3] == pytest.approx(math.pi / 2)
    with pytest.raises(ValueError, match="unknown wall segment"):
        segment_plan(reply, "blue", 1.0)
