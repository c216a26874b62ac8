from __future__ import annotations

from collections.abc import Iterator

import pytest

from drivers.dynamixel.driver import AsyncBus, Bus, ServoSpec
from drivers.dynamixel.emulator import UGV_SERVOS, EmulatedBus


@pytest.fixture
def emulator() -> Iterator[EmulatedBus]:
    with EmulatedBus(UGV_SERVOS) as bus:
        yield bus


@pytest.fixture
def bus(emulator: EmulatedBus) -> Iterator[Bus]:
    b = Bus(emulator.path, [ServoSpec(i, m) for i, m in UGV_SERVOS])
    b.open()
    try:
        yield b
    finally:
        b.close()


@pytest.fixture
def make_async(emulator: EmulatedBus):
    """An AsyncBus on the emulator; the test closes it."""

    def make() -> AsyncBus:
        b = Bus(emulator.path, [ServoSpec(i, m) for i, m in UGV_SERVOS])
        return AsyncBus(b)

    return make
