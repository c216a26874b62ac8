"""Time passed on a clock since the last look: what a stand-in actuator advances by."""

from __future__ import annotations

from collections.abc import Callable


class Elapsed:
    """Call it for the seconds since the previous call (0 the first time, never negative)."""

    def __init__(self, now: Callable[[], float]) -> None:
        self._now = now
        self._t: float | None = None

    def __call__(self) -> float:
        t = self._now()
        dt = 0.0 if self._t is None else max(0.0, t - self._t)
        self._t = t
        return dt
