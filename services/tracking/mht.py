"""A basic multi-hypothesis tracker: one filterpy Kalman filter per brick hypothesis.

Detections from all three cameras arrive in the world (ENU) frame with covariance and
colour. Each hypothesis is a static brick (x, y, z, yaw) with a little process noise,
so a brick nudged by the downwash is followed. Per update: predict, gate by
Mahalanobis distance (same colour only), assign by minimum total cost, update, spawn
a tentative hypothesis for every unassigned detection, confirm after enough hits,
merge hypotheses that have converged onto one brick, and delete hypotheses that were
expected in view but missed too often, or not seen for too long. A brick's yaw is
only defined modulo pi (it is symmetric), so residuals are folded into (-pi/2, pi/2].
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from filterpy.kalman import KalmanFilter
from scipy.optimize import linear_sum_assignment

from services.vocab import BrickType


@dataclass
class Measurement:
    position: np.ndarray  # (3,) world
    cov: np.ndarray  # (3, 3) world
    yaw: float  # rad, world, about z
    yaw_var: float
    type: BrickType
    source: str = ""  # camera name


@dataclass(frozen=True)
class TrackerParams:
    q_pos: float = 1e-4  # m^2/s random walk of a lying brick (1 cm in a second)
    q_yaw: float = 3e-4  # rad^2/s
    gate: float = 16.0  # chi-square, 4 dof (~99.7 %)
    confirm_hits: int = 3
    max_misses: int = 8  # consecutive in-view misses
    max_age: float = 10.0  # s without an update (confirmed)
    tentative_age: float = 1.0  # s without an update (tentative)
    merge_dist: float = 0.1  # m between two hypotheses of one colour that are one brick
    min_var: float = 1e-4  # floor on measurement variances (m^2, rad^2)


def fold(angle: float) -> float:
    """An angle modulo pi, in (-pi/2, pi/2]."""
    return float(-((-angle + np.pi / 2) % np.pi - np.pi / 2))


@dataclass
class Track:
    id: int
    type: BrickType
    kf: KalmanFilter
    last_update: float
    hits: int = 1
    misses: int = 0
    confirmed: bool = False
    sources: set[str] = field(default_factory=set)

    @property
    def position(self) -> np.ndarray:
        return self.kf.x[:3, 0].copy()

    @property
    def yaw(self) -> float:
        return float(self.kf.x[3, 0])

    @property
    def cov(self) -> np.ndarray:
        return self.kf.P.copy()


def _z(m: Measurement) -> np.ndarray:
    return np.array([[*m.position, m.yaw]], float).T


def _R(m: Measurement, floor: float) -> np.ndarray:
    R = np.zeros((4, 4))
    R[:3, :3] = m.cov + floor * np.eye(3)
    R[3, 3] = max(m.yaw_var, floor)
    return R


class MultiHypothesisTracker:
    def __init__(self, params: TrackerParams = TrackerParams()) -> None:
        self.params = params
        self.tracks: list[Track] = []
        self._next_id = 1
        self._t: float | None = None

    def confirmed(self) -> list[Track]:
        return [t for t in self.tracks if t.confirmed]

    def _new_track(self, m: Measurement, t: float) -> Track:
        kf = KalmanFilter(dim_x=4, dim_z=4)
        kf.x = _z(m)
        kf.x[3, 0] = fold(m.yaw)
        kf.P = _R(m, self.params.min_var)
        kf.F = np.eye(4)
        kf.H = np.eye(4)
        track = Track(self._next_id, m.type, kf, t, sources={m.source})
        self._next_id += 1
        return track

    def update(
        self,
        t: float,
        measurements: list[Measurement],
        in_view: Callable[[np.ndarray], bool] | None = None,
    ) -> list[Track]:
        """Fuse one batch of detections taken at time `t`; returns the confirmed tracks.

        `in_view(position)` says whether a hypothesis should have been seen by the
        cameras that produced this batch; without it, only age deletes hypotheses.
        """
        p = self.params
        dt = 0.0 if self._t is None else max(0.0, t - self._t)
        self._t = t
        for tr in self.tracks:
            tr.kf.Q = np.diag([p.q_pos, p.q_pos, p.q_pos, p.q_yaw]) * dt
            tr.kf.predict()
        assigned = self._assign(measurements)
        for ti, mi in assigned:
            tr, m = self.tracks[ti], measurements[mi]
            z = _z(m)
            z[3, 0] = tr.yaw + fold(m.yaw - tr.yaw)  # the yaw residual, folded
            tr.kf.update(z, R=_R(m, p.min_var))
            tr.kf.x[3, 0] = fold(tr.kf.x[3, 0])
            tr.hits += 1
            tr.misses = 0
            tr.last_update = t
            tr.sources.add(m.source)
            tr.confirmed |= tr.hits >= p.confirm_hits
        seen = {ti for ti, _ in assigned}
        for ti, tr in enumerate(self.tracks):
            if ti not in seen and in_view is not None and in_view(tr.position):
                tr.misses += 1
        used = {mi for _, mi in assigned}
        self.tracks += [self._new_track(m, t) for i, m in enumerate(measurements) if i not in used]
        self._merge()
        self.tracks = [tr for tr in self.tracks if self._alive(tr, t)]
        return self.confirmed()

    def _assign(self, measurements: list[Measurement]) -> list[tuple[int, int]]:
        if not self.tracks or not measurements:
            return []
        big = 1e9
        cost = np.full((len(self.tracks), len(measurements)), big)
        for ti, tr in enumerate(self.tracks):
            for mi, m in enumerate(measurements):
                if m.type != tr.type:
                    continue
                y = _z(m) - tr.kf.x
                y[3, 0] = fold(y[3, 0])
                S = tr.kf.P + _R(m, self.params.min_var)
                d2 = float((y.T @ np.linalg.solve(S, y)).item())
                if d2 < self.params.gate:
                    cost[ti, mi] = d2
        rows, cols = linear_sum_assignment(cost)
        return [(int(r), int(c)) for r, c in zip(rows, cols, strict=True) if cost[r, c] < big]

    def _merge(self) -> None:
        keep: list[Track] = []
        for tr in sorted(self.tracks, key=lambda tr: (-tr.hits, tr.id)):
            twin = next(
                (
                    k
                    for k in keep
                    if k.type == tr.type
                    and np.linalg.norm(k.position - tr.position) < self.params.merge_dist
                ),
                None,
            )
            if twin is None:
                keep.append(tr)
            else:
                twin.hits += tr.hits
                twin.sources |= tr.sources
                twin.confirmed |= tr.confirmed or twin.hits >= self.params.confirm_hits
        self.tracks = sorted(keep, key=lambda tr: tr.id)

    def _alive(self, tr: Track, t: float) -> bool:
        p = self.params
        if tr.misses > p.max_misses:
            return False
        return t - tr.last_update <= (p.max_age if tr.confirmed else p.tentative_age)
