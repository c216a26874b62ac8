"""Simulated hub motors: each wheel follows its command with an acceleration limit.

Time comes from the injected `now` function (the node clock in a service, so simulation
speed-ups apply); distances integrate the simulated speed exactly (trapezoid per update).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from drivers.odrive.interface import HubMotorError


class SimulatedHubMotors:
    def __init__(
        self,
        now: Callable[[], float],
        wheels: int = 4,
        max_accel: float = 3.0,  # m/s^2 at the wheel
        max_speed: float = 4.0,  # m/s (Lenz et al. 2020: up to 4 m/s)
    ) -> None:
        self._now = now
        self.n = wheels
        self.max_accel = max_accel
        self.max_speed = max_speed
        self._cmd = [0.0] * wheels
        self._speed = [0.0] * wheels
        self._dist = [0.0] * wheels
        self._t: float | None = None
        self.armed = False
        self.fault: str | None = None  # inject e.g. "axis 2: motor over temperature"

    def _advance(self) -> None:
        t = self._now()
        if self._t is None:
            self._t = t
            return
        dt = max(0.0, t - self._t)
        self._t = t
        for i in range(self.n):
            target = self._cmd[i] if self.armed and self.fault is None else 0.0
            v0 = self._speed[i]
            step = max(-self.max_accel * dt, min(self.max_accel * dt, target - v0))
            # Time spent accelerating within dt, then constant speed.
            t_acc = abs(step) / self.max_accel if self.max_accel > 0 else 0.0
            v1 = v0 + step
            self._dist[i] += (v0 + v1) / 2 * t_acc + v1 * (dt - t_acc)
            self._speed[i] = v1

    async def start(self) -> None:
        self._advance()
        self.armed = True

    async def set_speeds(self, speeds: Sequence[float]) -> None:
        if len(speeds) != self.n:
            raise HubMotorError(f"hub motors: {len(speeds)} speeds for {self.n} wheels")
        if self.fault is not None:
            raise HubMotorError(f"hub motors: {self.fault}")
        if not self.armed:
            raise HubMotorError("hub motors: not armed (start() first)")
        self._advance()
        for i, v in enumerate(speeds):
            if not abs(v) <= self.max_speed:
                raise HubMotorError(f"hub motors: wheel {i} speed {v} m/s beyond {self.max_speed}")
        self._cmd = [float(v) for v in speeds]

    async def measured(self) -> tuple[list[float], list[float]]:
        self._advance()
        return list(self._speed), list(self._dist)

    async def stop(self) -> None:
        self._advance()
        self._cmd = [0.0] * self.n
        self.armed = False
