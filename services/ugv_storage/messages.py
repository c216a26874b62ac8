"""Storage messages: its RPC requests and its state topic. The state machine imports these
types (fsm/interfaces.py); `Empty` keeps its historical schema name."""

from __future__ import annotations

import msgspec

from runtime import Message


class Empty(Message):
    __schema__ = "bw.fsm.Empty"


class MoveCompartment(Message):
    __schema__ = "bw.ugv.storage.MoveCompartment"
    compartment: int
    bin: int  # which of its five bins to bring into the arm's reach


class StorageState(Message):
    __schema__ = "bw.ugv.storage.StorageState"
    positions: list[int]  # bin in reach per compartment, -1 while between bins
    belt: list[float] = msgspec.field(default_factory=list)  # m, measured, per compartment
    error: str = ""
