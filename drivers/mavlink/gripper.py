"""The UAV's magnetic gripper: a plate on compliant telescopic rods, 8 magnets, a grasp switch.

Pure. The plate can be pushed up by `travel` before the rods bottom out; the switch closes
once it is pushed up by `press` on a brick's white patch. With the magnet on and the switch
closed the brick is held; while held, the load keeps the switch closed.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Patch:
    """A brick's top patch, where the magnets hold it. `top` is the patch's altitude (m)."""

    brick_id: int
    north: float
    east: float
    top: float
    half: float = 0.08  # patch is 0.16 m square
    mass: float = 1.0
    height: float = 0.2


@dataclass
class Gripper:
    travel: float = 0.12  # m the plate can move up before the rods are rigid
    press: float = 0.02  # m of push that closes the switch
    slack: float = 0.03  # m of sideways give of the compliant rods
    magnet: bool = False
    switch: bool = False
    held: Patch | None = None
    patches: list[Patch] = field(default_factory=list)

    def under(self, north: float, east: float) -> Patch | None:
        """The patch under the plate centre, if any (brick yaw ignored: the patch is square)."""
        best = None
        for p in self.patches:
            if (
                abs(p.north - north) <= p.half + self.slack
                and abs(p.east - east) <= p.half + self.slack
            ):
                if best is None or p.top > best.top:
                    best = p
        return best

    def floor(self, north: float, east: float) -> float:
        """Lowest altitude the plate reference can reach here (ground 0, or pressed on a brick)."""
        if self.held is not None:
            return self.held.height  # the hanging brick touches down first
        p = self.under(north, east)
        return max(0.0, p.top - self.travel) if p else 0.0

    def update(self, north: float, east: float, altitude: float) -> str | None:
        """Advance switch and grasp state for the plate at this position; return an event name."""
        if self.held is not None:
            self.switch = True
            if not self.magnet:
                brick, self.held = self.held, None
                brick.north, brick.east = north, east
                brick.top = max(altitude, brick.height)
                self.patches.append(brick)
                self.switch = False
                return "released"
            return None
        p = self.under(north, east)
        self.switch = p is not None and p.top - altitude >= self.press
        if self.switch and self.magnet and p is not None:
            self.held = p
            self.patches.remove(p)
            return "grasped"
        return None

    @property
    def payload_kg(self) -> float:
        return self.held.mass if self.held else 0.0
