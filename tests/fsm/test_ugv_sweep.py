"""The UGV scans the pile by moving its wrist scanner before it looks, and moves far in joint
space: against the testbed world through the machine's own table."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from drivers.ur import kinematics as kin
from fsm import frames
from fsm import interfaces as api
from fsm.link import DirectLink
from fsm.store import MissionStore
from fsm.testbed.inproc import UGV_CFG, aio
from fsm.testbed.ugv_world import UgvWorld
from fsm.ugv import UgvMachine

pytestmark = pytest.mark.timeout(60)


class Recording(DirectLink):
    """A DirectLink that keeps every request, in order."""

    def __init__(self, *a, **kw) -> None:
        super().__init__(*a, **kw)
        self.requests: list[tuple[str, object]] = []

    async def call(self, key, request, resp_type, *, timeout=None):
        self.requests.append((key, request))
        return await super().call(key, request, resp_type, timeout=timeout)


@aio
async def test_the_pile_is_swept_stop_by_stop_and_aligned_on_the_sweep(tmp_path: Path) -> None:
    world = UgvWorld(seed=3, rates={}, config=UGV_CFG)
    clock = iter(range(1000, 10**6))
    link = Recording(world.handlers(), world.topics(), clock=lambda: float(next(clock)))
    store = MissionStore.open(tmp_path / "m.db", "ugv", durable=False)
    m = UgvMachine(store, link, UGV_CFG)
    assert await m.act_plan() == "planned"
    assert await m.act_drive_to_pile() == "arrived"
    start = len(link.requests)
    assert await m.act_scan_pile() == "scanned"
    sweep = link.requests[start:]
    # each stop: a joint-space move there, then a capture, in the configured order
    assert [k for k, _ in sweep] == [api.MOVE_J, api.CAPTURE] * len(UGV_CFG.scan_poses)
    assert [r.pose for k, r in sweep if k == api.MOVE_J] == UGV_CFG.scan_poses
    since = m.ctx["since"]
    assert await m.act_detect_pile() == "detected"
    assert await m.act_align_pile() == "aligned"
    looks = [r for k, r in link.requests if k in (api.DETECT_PILE, api.ALIGN)]
    assert [r.since for r in looks] == [since, since]  # the clouds of this sweep only
    store.close()


@aio
async def test_transfers_to_the_pile_the_bins_and_the_wall_go_in_joint_space(
    tmp_path: Path,
) -> None:
    world = UgvWorld(seed=3, rates={}, config=UGV_CFG)
    link = Recording(world.handlers(), world.topics())
    store = MissionStore.open(tmp_path / "m.db", "ugv", durable=False)
    m = UgvMachine(store, link, UGV_CFG)
    for act in ("plan", "drive_to_pile", "scan_pile", "detect_pile", "align_pile"):
        await getattr(m, "act_" + act)()
    assert await m.act_select_brick() == "target"
    for act, event in [("approach", "above"), ("descend", "contact"), ("grip", "gripped"),
                       ("check_contact", "held"), ("lift", "lifted"),
                       ("move_compartment", "moved")]:  # fmt: skip
        n = len(link.requests)
        assert await getattr(m, "act_" + act)() == event
        moves = [k for k, _ in link.requests[n:] if k in (api.MOVE_J, api.MOVE_L)]
        far = act in ("approach", "move_compartment")
        assert moves == ([api.MOVE_J] if far else [api.MOVE_L] if act in ("descend", "lift") else []), act  # fmt: skip
    # over the target bin, clear of the stacks
    bin_ = m.ctx["target"]["bin"]
    assert world.tcp[:3] == pytest.approx(m.bin_tcp(bin_, 1.2)[:3])
    assert world.held is not None
    store.close()


def test_scan_poses_lean_towards_their_yaw_and_come_back_and_forth() -> None:
    poses = frames.scan_poses(0.9, 1.0, [-30, 0, 30], [20, 60])
    assert [round(p[1], 2) for p in poses] == [-0.45, 0.0, 0.45, 0.45, 0.0, -0.45]
    for p in poses:
        z = kin.rotvec_to_matrix(p[3:])[:, 2]  # the scanner's spin axis
        yaw = np.arctan2(p[1], p[0])
        assert np.arctan2(z[1], z[0]) == pytest.approx(yaw, abs=1e-4)
        assert np.degrees(np.arccos(z[2])) in (
            pytest.approx(20.0, abs=0.01),
            pytest.approx(60.0, abs=0.01),
        )
