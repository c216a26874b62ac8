"""Which scanner pose a cloud was taken from, and whether it can be used (pure).

The wrist VLP-16 moves with the arm, and its pose arrives on its own stream (arm kinematics
and localisation), sampled a few times per revolution. A cloud is paired with the pose at its
stamp, and kept only if the scanner stood still over `window` s before it: a revolution taken
while the arm or the base moves is smeared over the motion, and the latency between the
two streams would register it at a pose the scanner had already left. The arm sweeps by
stopping at each pose of the sweep and letting a few revolutions in.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StillParams:
    window: float = 0.3  # s before a cloud's stamp over which the scanner must not have moved
    max_shift: float = 0.005  # m
    max_turn: float = np.deg2rad(0.3)  # rad


def _turn(a: np.ndarray, b: np.ndarray) -> float:
    c = (np.trace(a[:3, :3].T @ b[:3, :3]) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


class PoseHistory:
    """The scanner's recent poses, (stamp, T_arena_sensor), in stamp order."""

    def __init__(self, span: float = 10.0) -> None:
        self.span = span
        self._poses: collections.deque[tuple[float, np.ndarray]] = collections.deque()

    def __len__(self) -> int:
        return len(self._poses)

    def add(self, t: float, T: np.ndarray) -> None:
        if self._poses and t < self._poses[-1][0]:
            self._poses.clear()  # the clock went back (a replay or a restarted simulation)
        self._poses.append((t, T))
        while self._poses and self._poses[0][0] < t - self.span:
            self._poses.popleft()

    def latest(self) -> np.ndarray | None:
        return self._poses[-1][1] if self._poses else None

    def still_at(self, t: float, params: StillParams | None = None) -> np.ndarray | None:
        """The pose at `t` if the scanner stood still over [t - window, t], else None (it
        moved, or the history does not reach back that far)."""
        P = params or StillParams()
        start = t - P.window
        held: list[np.ndarray] = []
        covered = False
        for ts, T in self._poses:
            if ts <= start:
                held = [T]  # the pose the scanner held when the window opened
                covered = True
            elif ts <= t:
                held.append(T)
            else:
                break
        if not covered or not held:
            return None
        ref = held[-1]
        for T in held[:-1]:
            if np.linalg.norm(T[:3, 3] - ref[:3, 3]) > P.max_shift or _turn(T, ref) > P.max_turn:
                return None
        return ref
