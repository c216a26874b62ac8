"""The simulated ODrive hub motors follow commands with their acceleration limit."""

from __future__ import annotations

import asyncio

import pytest

from drivers.odrive.interface import HubMotorError
from drivers.odrive.simulated import SimulatedHubMotors

pytestmark = pytest.mark.timeout(10)


class FakeTime:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_wheels_ramp_at_the_acceleration_limit_and_integrate_distance() -> None:
    async def main() -> None:
        t = FakeTime()
        m = SimulatedHubMotors(t, max_accel=2.0)
        await m.start()
        await m.set_speeds([1.0, -1.0, 0.5, 0.0])
        t.t = 0.25
        speeds, _ = await m.measured()
        assert speeds == pytest.approx([0.5, -0.5, 0.5, 0.0])
        t.t = 2.0
        speeds, dist = await m.measured()
        assert speeds == pytest.approx([1.0, -1.0, 0.5, 0.0])
        # 1 m/s wheel: 0.5 s ramp covers 0.25 m, then 1.5 s at 1 m/s.
        assert dist[0] == pytest.approx(0.25 + 1.5)
        assert dist[2] == pytest.approx(0.0625 + 1.75 * 0.5)

    asyncio.run(main())


def test_bad_commands_and_faults_are_hub_motor_errors() -> None:
    async def main() -> None:
        t = FakeTime()
        m = SimulatedHubMotors(t)
        with pytest.raises(HubMotorError, match="not armed"):
            await m.set_speeds([0.0] * 4)
        await m.start()
        with pytest.raises(HubMotorError, match="wheel 1 speed 5.0 m/s beyond 4.0"):
            await m.set_speeds([0.0, 5.0, 0.0, 0.0])
        with pytest.raises(HubMotorError, match="3 speeds for 4 wheels"):
            await m.set_speeds([0.0] * 3)
        await m.set_speeds([2.0] * 4)
        t.t = 2.0
        m.fault = "axis 2: motor over temperature"
        with pytest.raises(HubMotorError, match="over temperature"):
            await m.set_speeds([2.0] * 4)
        t.t = 4.0
        speeds, _ = await m.measured()
        assert speeds == [0.0] * 4  # a faulted drive coasts down at its limit

    asyncio.run(main())
