"""The fake controller's control channel (port 30100, JSON lines): how tests and the simulator
reach into the controller: faults, the contact switch, surfaces, state. Not a UR interface.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from drivers.ur.fake_arm import Box

if TYPE_CHECKING:
    from drivers.ur.fake_controller import FakeController


def control_request(fake: FakeController, msg: dict) -> dict:
    """Apply one control-channel request and answer with the controller's state."""
    op = msg["op"]
    arm = fake.arm
    if op == "protective_stop":
        arm.trigger_protective_stop(msg.get("reason", "protective stop (injected)"))
    elif op == "contact":
        arm.set_contact(msg.get("value"))
    elif op == "surfaces":
        arm.set_surfaces([Box(*b) for b in msg["boxes"]])
    elif op == "set_joints":
        arm.set_joints(msg["q"])
    elif op == "digital_input":
        bit = 1 << int(msg["index"])
        arm.set_input(bit, bool(msg["value"]))
    elif op == "time_scale":
        arm.set_time_scale(float(msg["value"]))
    elif op != "state":
        raise ValueError(f"unknown op {op!r}")
    st = arm.sample()
    return {
        "ok": True,
        "q": list(st.q),
        "tcp_pose": list(st.tcp_pose),
        "moving": st.moving,
        "digital_in": st.digital_in,
        "digital_out": st.digital_out,
        "protective_stop": arm.protective_stop,
        "program_running": fake.program.playing,
        "scripts_received": fake.scripts_received,
        "messages": fake.program.messages[-5:],
    }
