"""Fault injection and inspection of the autopilot peer: what its stdin control lines do.

Faults: cut the radio link (both ways), a wind burst, refusing flight modes; plus the brick
patches under the gripper and a stats snapshot (counts taken on the autopilot's side).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

from .gripper import Patch

if TYPE_CHECKING:
    from .autopilot import AutopilotPeer


def apply_control(peer: AutopilotPeer, cmd: dict[str, Any]) -> dict[str, Any]:
    """Apply one control command (from stdin) to the peer; return the reply event."""
    what = cmd.get("cmd")
    if what == "link":
        peer.link.down = not bool(cmd.get("up", False))
        return {"event": "link_fault", "down": peer.link.down, "t": time.monotonic()}
    if what == "wind":
        accel = cmd.get("accel", [0.0, 0.0, 0.0])
        peer.uav.wind.burst(
            (float(accel[0]), float(accel[1]), float(accel[2])), float(cmd.get("duration", 1.0))
        )
        return {"event": "wind_burst", "accel": accel, "t": time.monotonic()}
    if what == "refuse_mode":
        peer.refused_modes = {str(m).upper() for m in cmd.get("modes", [])}
        return {"event": "refusing", "modes": sorted(peer.refused_modes)}
    if what == "bricks":
        peer.gripper.patches = [
            Patch(int(b[0]), float(b[1]), float(b[2]), float(b[3])) for b in cmd.get("patches", [])
        ]
        return {"event": "bricks", "count": len(peer.gripper.patches)}
    if what == "stats":
        return peer_stats(peer)
    if what == "quit":
        peer.stop()
        return {"event": "bye"}
    return {"event": "error", "message": f"unknown control command {what!r}"}


def peer_stats(peer: AutopilotPeer) -> dict[str, Any]:
    p, v = peer.uav.p, peer.uav.v
    return {
        "event": "stats",
        **peer.counts,
        "mode": peer.mode,
        "armed": peer.uav.armed,
        "position": [round(float(x), 4) for x in p],
        "velocity": [round(float(x), 4) for x in v],
        "fence_polygons": len(peer.fence.inclusion) + len(peer.fence.exclusion),
        "battery": round(peer.uav.battery.fraction, 5),
        "magnet": peer.gripper.magnet,
        "grasp_switch": peer.gripper.switch,
        "sim_time": round(peer.sim_time, 3),
        "link_down": peer.link.down,
        "t": time.monotonic(),
    }
