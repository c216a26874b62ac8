"""The simulated UR10e behind the fake controller: motion profiles, joint state, IO, safety.

Motion follows what the controller does: moveJ interpolates joints linearly with a trapezoidal
speed profile on the leading joint (speed rad/s, acceleration rad/s^2); moveL moves the TCP on a
straight line with a trapezoidal profile on the path length (m/s, m/s^2), joints from IK along
the path. Times run on a simulated clock: `time_scale` simulated seconds per wall second.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from drivers.ur import kinematics as kin

# Safety status bits (RTDE guide, safety_status_bits).
SAFETY_NORMAL = 1 << 0
SAFETY_PROTECTIVE_STOPPED = 1 << 2
SAFETY_EMERGENCY_STOPPED = 1 << 7
# robot_status_bits: 0 power on, 1 program running.
STATUS_POWER_ON = 1 << 0
STATUS_PROGRAM_RUNNING = 1 << 1
# runtime_state values.
RUNTIME_STOPPED = 1
RUNTIME_PLAYING = 2
# robot_mode / safety_mode values.
ROBOT_MODE_RUNNING = 7
SAFETY_MODE_NORMAL = 1
SAFETY_MODE_PROTECTIVE_STOP = 3

HOME_Q = (0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0)
PATH_STEP = 0.01  # m between IK samples along a moveL path (joints interpolate between)
SWITCH_TRAVEL = 0.004  # m: the contact switch closes this far before the plate is fully down
PRESS_LIMIT = 0.03  # m past the surface: the arm pushes so hard the controller protective-stops


@dataclass
class Profile:
    """Trapezoidal (or triangular) speed profile over path length `length`, from sim time t0."""

    length: float
    speed: float
    accel: float
    t0: float
    s0: float = 0.0
    v0: float = 0.0  # set for a braking profile: start speed, decelerating at `accel`
    braking: bool = False

    def duration(self) -> float:
        if self.braking:
            return self.v0 / self.accel
        v, a, d = self.speed, self.accel, self.length
        if d <= 0:
            return 0.0
        if d < v * v / a:
            return 2 * math.sqrt(d / a)
        return d / v + v / a

    def at(self, t: float) -> tuple[float, float]:
        """(s, ds/dt) at sim time t."""
        tau = min(max(t - self.t0, 0.0), self.duration())
        if self.braking:
            return (
                self.s0 + self.v0 * tau - 0.5 * self.accel * tau * tau,
                self.v0 - self.accel * tau,
            )
        v, a, d = self.speed, self.accel, self.length
        vp = min(v, math.sqrt(max(d, 0.0) * a))
        ta = vp / a
        total = self.duration()
        if tau < ta:
            return 0.5 * a * tau * tau, a * tau
        if tau < total - ta:
            return 0.5 * a * ta * ta + vp * (tau - ta), vp
        rem = total - tau
        return d - 0.5 * a * rem * rem, a * rem


@dataclass
class Motion:
    """A path q(s), s in [0, length], and the profile that moves along it."""

    path_s: np.ndarray  # (n,) path parameter at each sample
    path_q: np.ndarray  # (n, 6) joints at each sample
    profile: Profile
    kind: str  # "movej" | "movel"

    def q_at(self, s: float) -> np.ndarray:
        if len(self.path_s) == 1 or s <= 0:
            return self.path_q[0].copy()
        return np.array([np.interp(s, self.path_s, self.path_q[:, j]) for j in range(6)])

    def done(self, t: float) -> bool:
        return t >= self.profile.t0 + self.profile.duration()


@dataclass
class Box:
    """An axis-aligned surface the gripper can touch: xy footprint and the top's height (base frame)."""

    xmin: float
    xmax: float
    ymin: float
    ymax: float
    ztop: float

    def under(self, x: float, y: float) -> bool:
        return self.xmin <= x <= self.xmax and self.ymin <= y <= self.ymax


@dataclass
class ArmState:
    q: np.ndarray
    qd: np.ndarray
    tcp_pose: np.ndarray
    tcp_speed: np.ndarray
    moving: bool
    digital_in: int
    digital_out: int
    safety_status_bits: int
    safety_mode: int
    sim_time: float


@dataclass
class FakeArm:
    """Everything the controller knows about the arm; thread-safe (one lock)."""

    time_scale: float = 1.0
    contact_input: int = 0
    q: np.ndarray = field(default_factory=lambda: np.array(HOME_Q))
    tcp_offset: np.ndarray = field(default_factory=lambda: np.zeros(6))
    digital_out: int = 0
    digital_in: int = 0
    contact_override: bool | None = None
    surfaces: list[Box] = field(default_factory=list)
    protective_stop: bool = False
    protective_stop_time: float = 0.0
    motion: Motion | None = None
    last_error: str = ""

    def __post_init__(self) -> None:
        self._lock = threading.RLock()
        self._wall0 = time.monotonic()
        self._sim0 = 0.0
        self._cache: tuple[float, ArmState] | None = None

    # -- clock ----------------------------------------------------------------------------
    def now(self) -> float:
        return self._sim0 + (time.monotonic() - self._wall0) * self.time_scale

    def set_time_scale(self, scale: float) -> None:
        with self._lock:
            self._sim0, self._wall0 = self.now(), time.monotonic()
            self.time_scale = scale

    # -- state ----------------------------------------------------------------------------
    def _advance(self, t: float) -> np.ndarray:
        """Joint velocity at t; updates q and ends a finished motion."""
        m = self.motion
        if m is None:
            return np.zeros(6)
        s, v = m.profile.at(t)
        q = m.q_at(s)
        eps = 1e-4
        qd = (m.q_at(s + eps) - q) / eps * v if v > 0 else np.zeros(6)
        self.q = q
        if m.done(t):
            self.motion = None
            qd = np.zeros(6)
        return qd

    def _contact(self, pose: np.ndarray) -> tuple[bool, bool]:
        """(switch closed, pressed too far) for a TCP pose."""
        if self.contact_override is not None:
            return self.contact_override, False
        closed = crushed = False
        for b in self.surfaces:
            if b.under(pose[0], pose[1]) and pose[2] <= b.ztop + SWITCH_TRAVEL:
                closed = True
                crushed |= pose[2] < b.ztop - PRESS_LIMIT
        return closed, crushed

    def sample(self) -> ArmState:
        with self._lock:
            t = self.now()
            if self._cache is not None and t - self._cache[0] < 1e-3 * self.time_scale:
                return self._cache[1]
            qd = self._advance(t)
            pose = kin.forward(self.q, self.tcp_offset)
            closed, crushed = self._contact(pose)
            if crushed and not self.protective_stop:
                self._stop_now(t, "protective stop: the gripper pressed into a surface")
                qd = np.zeros(6)
            bit = 1 << self.contact_input
            self.digital_in = (self.digital_in | bit) if closed else (self.digital_in & ~bit)
            speed = kin.jacobian(self.q, self.tcp_offset) @ qd
            state = ArmState(
                q=self.q.copy(),
                qd=qd,
                tcp_pose=pose,
                tcp_speed=speed,
                moving=self.motion is not None,
                digital_in=self.digital_in,
                digital_out=self.digital_out,
                safety_status_bits=(
                    SAFETY_PROTECTIVE_STOPPED if self.protective_stop else SAFETY_NORMAL
                ),
                safety_mode=(
                    SAFETY_MODE_PROTECTIVE_STOP if self.protective_stop else SAFETY_MODE_NORMAL
                ),
                sim_time=t,
            )
            self._cache = (t, state)
            return state

    # -- commands -------------------------------------------------------------------------
    def _invalidate(self) -> None:
        self._cache = None

    def move_j(self, q: list[float], speed: float, accel: float) -> None:
        with self._lock:
            t = self.now()
            self._advance(t)
            target = np.asarray(q, dtype=float)
            if not kin.within_limits(target):
                raise ValueError(
                    f"moveJ target {np.round(target, 3).tolist()} outside joint limits"
                )
            length = float(np.max(np.abs(target - self.q)))
            path_s = np.array([0.0, max(length, 1e-9)])
            self.motion = Motion(
                path_s, np.stack([self.q, target]), Profile(length, speed, accel, t), "movej"
            )
            self._invalidate()

    def move_l(self, pose: list[float], speed: float, accel: float) -> None:
        """Straight TCP line; raises kin.IKError (the script's 'IK failed') when unreachable."""
        with self._lock:
            t = self.now()
            self._advance(t)
            start = kin.forward_matrix(self.q, self.tcp_offset)
            goal = kin.pose_to_matrix(pose)
            dist = float(np.linalg.norm(goal[:3, 3] - start[:3, 3]))
            drot = kin.matrix_to_rotvec(goal[:3, :3] @ start[:3, :3].T)
            angle = float(np.linalg.norm(drot))
            # Pure rotations are timed in rad with the same speed/acceleration numbers.
            length = dist if dist > 1e-6 else angle
            n = max(2, min(200, int(math.ceil(max(dist, angle * 0.1) / PATH_STEP)) + 1))
            qs = [self.q.copy()]
            for f in np.linspace(0.0, 1.0, n)[1:]:
                m = np.eye(4)
                m[:3, 3] = start[:3, 3] + f * (goal[:3, 3] - start[:3, 3])
                m[:3, :3] = kin.rotvec_to_matrix(drot * f) @ start[:3, :3]
                qs.append(kin.inverse(kin.matrix_to_pose(m), qs[-1], self.tcp_offset))
            path_s = np.linspace(0.0, max(length, 1e-9), n)
            # The motion starts once planned (IK along the path may take a while under load).
            t = self.now()
            self.motion = Motion(path_s, np.stack(qs), Profile(length, speed, accel, t), "movel")
            self._invalidate()

    def stop(self, decel: float) -> None:
        """stopj/stopl: brake along the current path at `decel`."""
        with self._lock:
            t = self.now()
            self._advance(t)
            m = self.motion
            if m is None:
                return
            s, v = m.profile.at(t)
            if v <= 0:
                self.motion = None
            else:
                m.profile = Profile(m.profile.length, v, decel, t, s0=s, v0=v, braking=True)
            self._invalidate()

    def halt(self) -> None:
        """Stop at once where the arm is (program stopped)."""
        with self._lock:
            self._advance(self.now())
            self.motion = None
            self._invalidate()

    def _stop_now(self, t: float, reason: str) -> None:
        self._advance(t)
        self.motion = None
        self.protective_stop = True
        self.protective_stop_time = t
        self.last_error = reason
        self._invalidate()

    def trigger_protective_stop(self, reason: str = "protective stop (injected)") -> None:
        with self._lock:
            self._stop_now(self.now(), reason)

    def unlock_protective_stop(self, min_delay: float) -> bool:
        with self._lock:
            if not self.protective_stop:
                return True
            if self.now() - self.protective_stop_time < min_delay:
                return False
            self.protective_stop = False
            self._invalidate()
            return True

    def set_outputs(self, mask: int, values: int, shift: int = 0) -> None:
        with self._lock:
            self.digital_out = (self.digital_out & ~(mask << shift)) | ((values & mask) << shift)
            self._invalidate()

    def set_joints(self, q: list[float]) -> None:
        with self._lock:
            self.motion = None
            self.q = np.asarray(q, dtype=float)
            self._invalidate()

    def set_tcp(self, offset: list[float]) -> None:
        with self._lock:
            self._advance(self.now())
            self.tcp_offset = np.asarray(offset, dtype=float)
            self._invalidate()

    def set_input(self, bit: int, value: bool) -> None:
        with self._lock:
            self.digital_in = self.digital_in | bit if value else self.digital_in & ~bit
            self._invalidate()

    def set_contact(self, value: bool | None) -> None:
        with self._lock:
            self.contact_override = value
            self._invalidate()

    def set_surfaces(self, boxes: list[Box]) -> None:
        with self._lock:
            self.surfaces = list(boxes)
            self._invalidate()
