"""A point-mass multicopter with a cascaded position controller, seeded wind and a battery.

Pure: `step(dt)` advances the state; nothing here reads a clock or touches the network.
Frame: local NED metres around home (down positive, ground at down = 0). The vehicle's
reference point is the centre of the gripper plate with the telescopic rods fully extended,
which is what grasping cares about.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

G = 9.81


@dataclass
class Limits:
    vel_xy: float = 2.0  # m/s
    vel_up: float = 1.5
    vel_down: float = 1.0
    acc: float = 3.0  # m/s^2, per axis group (xy norm, z)
    land_speed: float = 0.7
    yaw_rate: float = math.radians(90.0)


@dataclass
class Gains:
    kp: float = 1.6  # position error -> velocity, 1/s
    kv: float = 4.0  # velocity error -> acceleration, 1/s
    ki: float = 2.0  # integral of velocity error, rejects steady wind; 1/s^2
    i_max: float = 2.0  # m/s^2


@dataclass
class WindModel:
    """Gusts as an Ornstein-Uhlenbeck acceleration per axis, plus injected bursts."""

    seed: int = 0
    sigma: float = 0.0  # m/s^2, stationary std of the gust acceleration (0 = calm)
    tau: float = 2.0  # s, gust correlation time
    state: np.ndarray = field(default_factory=lambda: np.zeros(3))
    bursts: list[tuple[float, np.ndarray]] = field(default_factory=list)  # (time left, accel)

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    def burst(self, accel: tuple[float, float, float], duration: float) -> None:
        self.bursts.append((duration, np.asarray(accel, dtype=float)))

    def step(self, dt: float) -> np.ndarray:
        if self.sigma > 0:
            a = math.exp(-dt / self.tau)
            noise = self._rng.standard_normal(3) * self.sigma * math.sqrt(1 - a * a)
            noise[2] *= 0.3  # vertical gusts are weaker
            self.state = a * self.state + noise
        total = self.state.copy()
        left = []
        for t, acc in self.bursts:
            total += acc
            if t - dt > 0:
                left.append((t - dt, acc))
        self.bursts = left
        return total


@dataclass
class Battery:
    endurance_s: float = 1200.0  # hover time on a full pack without payload (paper: ~20 min)
    fraction: float = 1.0
    cells: int = 6

    @property
    def voltage(self) -> float:
        return self.cells * (3.5 + 0.7 * max(self.fraction, 0.0))

    def drain(self, dt: float, load: float) -> None:
        self.fraction = max(0.0, self.fraction - dt * load / self.endurance_s)


class Multicopter:
    """Position-controlled point mass. `target` is held; `descend` lands at land speed."""

    def __init__(
        self,
        limits: Limits | None = None,
        gains: Gains | None = None,
        wind: WindModel | None = None,
        battery: Battery | None = None,
    ) -> None:
        self.limits = limits or Limits()
        self.gains = gains or Gains()
        self.wind = wind or WindModel()
        self.battery = battery or Battery()
        self.p = np.zeros(3)
        self.v = np.zeros(3)
        self.a = np.zeros(3)
        self.yaw = 0.0
        self.target = np.zeros(3)
        self.target_yaw = 0.0
        self.descending = False
        self.armed = False
        self.floor = 0.0  # altitude of whatever is under the plate (ground, a brick's patch)
        self.payload_kg = 0.0
        self._i = np.zeros(3)

    @property
    def altitude(self) -> float:
        return -float(self.p[2])

    @property
    def on_ground(self) -> bool:
        return self.altitude <= self.floor + 1e-3 and abs(self.v[2]) < 0.05

    def hold_here(self) -> None:
        self.target = self.p.copy()
        self.target[2] = min(self.target[2], -self.floor)
        self.target_yaw = self.yaw
        self.descending = False

    def set_target(self, north: float, east: float, down: float, yaw: float | None = None) -> None:
        self.target = np.array([north, east, down], dtype=float)
        if yaw is not None and math.isfinite(yaw):
            self.target_yaw = yaw
        self.descending = False

    def descend(self) -> None:
        self.target = self.p.copy()
        self.descending = True

    def _control(self, dt: float) -> np.ndarray:
        lim, k = self.limits, self.gains
        v_des = k.kp * (self.target - self.p)
        n = math.hypot(v_des[0], v_des[1])
        if n > lim.vel_xy:
            v_des[:2] *= lim.vel_xy / n
        v_des[2] = np.clip(v_des[2], -lim.vel_up, lim.vel_down)
        if self.descending:
            v_des[2] = lim.land_speed
        err = v_des - self.v
        acc = k.kv * err + self._i
        n = math.hypot(acc[0], acc[1])
        saturated = n > lim.acc
        if saturated:
            acc[:2] *= lim.acc / n
        acc[2] = np.clip(acc[2], -lim.acc, lim.acc)
        # Anti-windup: integrate only near the velocity target and while not saturated, so the
        # integral learns the wind, not the transients (which would overshoot the limits).
        if not saturated and float(np.max(np.abs(err))) < 0.3:
            self._i = np.clip(self._i + k.ki * err * dt, -k.i_max, k.i_max)
        return acc

    def step(self, dt: float) -> None:
        gust = self.wind.step(dt)
        if not self.armed:
            self.v[:] = 0.0
            self.a[:] = 0.0
            self._i[:] = 0.0
            self.p[2] = min(self.p[2], -self.floor) if self.altitude < self.floor else self.p[2]
            return
        load = 1.0 + 0.5 * self.payload_kg
        self.battery.drain(dt, load)
        cmd = self._control(dt)
        if self.on_ground and cmd[2] >= 0:
            self.a[:] = 0.0  # sitting on the ground: thrust below weight, wind can't slide it
            self.v[:] = 0.0
            self._i[:] = 0.0
            return
        self.a = cmd + gust
        self.v += self.a * dt
        self.p += self.v * dt
        if self.altitude < self.floor:  # contact: the ground or a brick stops the plate
            self.p[2] = -self.floor
            self.v[2] = min(self.v[2], 0.0)
            self.v[:2] *= 0.5
        dyaw = (self.target_yaw - self.yaw + math.pi) % (2 * math.pi) - math.pi
        self.yaw += float(np.clip(dyaw, -self.limits.yaw_rate * dt, self.limits.yaw_rate * dt))
        self.yaw = (self.yaw + math.pi) % (2 * math.pi) - math.pi

    def attitude(self) -> tuple[float, float]:
        """(roll, pitch) in rad that a multicopter needs for the current horizontal acceleration."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        fwd = self.a[0] * c + self.a[1] * s
        right = -self.a[0] * s + self.a[1] * c
        return math.atan2(right, G), -math.atan2(fwd, G)
