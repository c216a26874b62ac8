"""The cone of descent (Lenz et al. 2020, UAV high-level control; Beul et al. 2019).

Pure. While grasping or placing, the UAV may descend toward the target only while it is
inside a cone around the vertical through the target: 10 deg half-angle, shifted down so its
radius at the target height is 9 cm (the largest offset that still grasps). Once outside,
it holds its height until it is back inside the narrower cone (half-angle minus the 3 deg
hysteresis, same apex), so it does not chatter on the boundary.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class ConeOfDescent:
    half_angle_deg: float = 10.0
    hysteresis_deg: float = 3.0
    radius_at_target: float = 0.09
    descending: bool = True  # the hysteresis state: inside the cone, allowed down
    hold_altitude: float | None = None

    def __post_init__(self) -> None:
        if not 0 < self.hysteresis_deg < self.half_angle_deg < 90 or self.radius_at_target <= 0:
            raise ValueError("cone: need 0 < hysteresis < half-angle < 90 deg and radius > 0")
        # Distance of the common apex below the target height.
        self._apex_depth = self.radius_at_target / math.tan(math.radians(self.half_angle_deg))

    def radius(self, height_above_target: float, inner: bool = False) -> float:
        angle = self.half_angle_deg - (self.hysteresis_deg if inner else 0.0)
        return (max(height_above_target, 0.0) + self._apex_depth) * math.tan(math.radians(angle))

    def update(self, horizontal_offset: float, height_above_target: float) -> bool:
        """Advance the hysteresis with the UAV's offset from the target; True = may descend."""
        if self.descending:
            self.descending = horizontal_offset <= self.radius(height_above_target)
        else:
            self.descending = horizontal_offset <= self.radius(height_above_target, inner=True)
        return self.descending

    def setpoint(
        self,
        position: tuple[float, float, float],
        target: tuple[float, float, float],
        commanded_altitude: float,
        step: float,
    ) -> tuple[float, float, float]:
        """Next (north, east, altitude) setpoint: over the target, lower by `step` if allowed.

        `commanded_altitude` is the altitude of the previous setpoint, so a descent is a ramp
        of setpoints, not a jump; outside the cone the altitude at which it left is held.
        """
        n, e, alt = position
        tn, te, talt = target
        allowed = self.update(math.hypot(n - tn, e - te), alt - talt)
        if allowed:
            self.hold_altitude = None
            return tn, te, max(talt, commanded_altitude - step)
        if self.hold_altitude is None:  # where it is now, not where the ramp had got to
            self.hold_altitude = max(talt, alt)
        return tn, te, self.hold_altitude

    def reached(
        self,
        position: tuple[float, float, float],
        target: tuple[float, float, float],
        tolerance: float = 0.03,
    ) -> bool:
        n, e, alt = position
        tn, te, talt = target
        return abs(alt - talt) <= tolerance and math.hypot(n - tn, e - te) <= self.radius_at_target
