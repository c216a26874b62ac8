"""The fake controller's dashboard server (port 29999): one text line in, one line out.

Replies follow the PolyScope 5 dashboard server; ur-rtde parses several of them literally
(`PolyscopeVersion` by regex, `Stopped`, `Protective stop releasing`).
"""

from __future__ import annotations

from drivers.ur.fake_arm import FakeArm
from drivers.ur.fake_program import ControlProgram

POLYSCOPE = "URSoftware 5.11.1.108318 (Mar 22 2021)"
SERIAL = "20185500001"


def dashboard_reply(line: str, arm: FakeArm, prog: ControlProgram, unlock_delay: float) -> str:
    cmd = line.lower()
    if cmd == "polyscopeversion":
        return POLYSCOPE
    if cmd == "version":
        return "5.11.1.108318"
    if cmd == "get serial number":
        return SERIAL
    if cmd == "get robot model":
        return "UR10"
    if cmd == "is in remote control":
        return "true"
    if cmd == "robotmode":
        return "Robotmode: RUNNING"
    if cmd == "safetymode" or cmd == "safetystatus":
        word = "PROTECTIVE_STOP" if arm.protective_stop else "NORMAL"
        return f"{'Safetymode' if cmd == 'safetymode' else 'Safetystatus'}: {word}"
    if cmd == "programstate":
        return "PLAYING rtde_control" if prog.playing else "STOPPED <unnamed>"
    if cmd == "running":
        return f"Program running: {'true' if prog.playing else 'false'}"
    if cmd == "stop":
        # ur-rtde sends this right after stopScript and insists on "Stopped".
        prog.halt()
        return "Stopped"
    if cmd == "unlock protective stop":
        if arm.unlock_protective_stop(unlock_delay):
            return "Protective stop releasing"
        return (
            f"Cannot unlock protective stop until {unlock_delay:g}s after occurrence. "
            "Always inspect cause of protective stop before unlocking"
        )
    if cmd == "close safety popup" or cmd == "close popup":
        return "closing safety popup" if "safety" in cmd else "closing popup"
    if cmd in ("power on", "brake release", "power off"):
        return {"power on": "Powering on", "brake release": "Brake releasing"}.get(
            cmd, "Powering off"
        )
    if cmd == "quit":
        return "Disconnected"
    return f"could not understand: '{line}'"
