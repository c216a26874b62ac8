"""The machines as runtime services: `brickwork run mission -c CONFIG` hosts one.

    [services.mission]
    use = "fsm.service:UgvMission"      # or fsm.service:UavMission
    store = "/var/lib/brickwork/ugv.db"
    [services.mission.mission]          # the machine's own settings (fsm.ugv.UgvMissionConfig)
    blueprint = ["R R G B R G R", ...]

`BW_FSM_CRASH_AT=<state>[@n]` (or a comma list of states) makes the process SIGKILL itself
on entering that state the n-th time, right after the state is committed: the kill campaign
uses it to kill in every state.
"""

from __future__ import annotations

import os
import signal
from typing import Any, ClassVar

import msgspec

from fsm.interfaces import FSM_STATE, MachineState
from fsm.link import NodeLink
from fsm.machine import MachineFailed, MissionMachine
from fsm.store import MissionStore
from fsm.uav import UavMachine, UavMissionConfig
from fsm.ugv import UgvMachine, UgvMissionConfig
from runtime import Service


def crash_hook(spec: str | None) -> Any:
    """`state[@n]`, or `a,b,c`: SIGKILL on entering any of them (the first time)."""
    if not spec:
        return None
    state, _, nth = spec.partition("@")
    targets = set(state.split(","))
    left = [int(nth or 1)]

    def hook(entered: str) -> None:
        if entered in targets:
            left[0] -= 1
            if left[0] == 0:
                os.kill(os.getpid(), signal.SIGKILL)

    return hook


class _Mission(Service):
    name = "mission"
    machine_cls: ClassVar[type[MissionMachine]]

    async def setup(self) -> None:
        self.store = MissionStore.open(self.config.store, self.machine_cls.robot)

    async def run(self) -> None:
        pub = self.node.publisher(self.node.key(FSM_STATE), MachineState)
        machine = self.machine_cls(self.store, NodeLink(self.node, self.config.rpc_timeout),
                                   self.config.mission, publish=pub.put, log=self.log,
                                   on_enter=crash_hook(os.environ.get("BW_FSM_CRASH_AT")))  # fmt: skip
        final = await machine.run()
        self.log.info(f"mission ended in {final} after {machine.seq} committed states")
        if final != "done":
            raise MachineFailed(f"{self.machine_cls.robot} mission ended in state {final!r}")

    async def shutdown(self) -> None:
        store = getattr(self, "store", None)
        if store is not None:
            store.close()


class UgvMissionSettings(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    store: str = "mission-ugv.db"
    rpc_timeout: float = 30.0
    mission: UgvMissionConfig = msgspec.field(default_factory=UgvMissionConfig)


class UgvMission(_Mission):
    machine_cls = UgvMachine
    Config = UgvMissionSettings


class UavMissionSettings(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    store: str = "mission-uav.db"
    rpc_timeout: float = 30.0
    mission: UavMissionConfig = msgspec.field(default_factory=UavMissionConfig)


class UavMission(_Mission):
    machine_cls = UavMachine
    Config = UavMissionSettings


MACHINES: dict[str, tuple[type[MissionMachine], type]] = {
    "ugv": (UgvMachine, UgvMissionConfig),
    "uav": (UavMachine, UavMissionConfig),
}
