"""Storage geometry (pure): which belt position puts which bin in the arm's reach.

Lenz et al. 2020, Sec. "UGV": three compartments of five bins; a bin's ground plate is
20.5 cm wide; each compartment slides on a belt (Dynamixel L42-10-S300-R) so the wanted bin
comes into the UR10e's workspace. Bin `b` sits at (b - 2) * pitch from the compartment's
middle; with the belt at `reach[c]` the middle bin is in reach, so bin b needs the belt at
reach[c] - (b - 2) * pitch.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class StorageLayout:
    compartments: int = 3
    bins: int = 5
    pitch: float = 0.205  # m between bin centres
    reach: tuple[float, ...] = field(default_factory=lambda: (0.0, 0.0, 0.0))  # m, per compartment

    def __post_init__(self) -> None:
        if len(self.reach) != self.compartments:
            raise ValueError(f"reach needs {self.compartments} entries, got {len(self.reach)}")

    @property
    def middle(self) -> float:
        return (self.bins - 1) / 2

    def check(self, compartment: int, bin_: int) -> None:
        if not 0 <= compartment < self.compartments:
            raise ValueError(f"compartment {compartment} outside 0..{self.compartments - 1}")
        if not 0 <= bin_ < self.bins:
            raise ValueError(f"bin {bin_} outside 0..{self.bins - 1}")

    def belt_position(self, compartment: int, bin_: int) -> float:
        self.check(compartment, bin_)
        return self.reach[compartment] - (bin_ - self.middle) * self.pitch

    def bin_in_reach(self, compartment: int, belt: float, tolerance: float = 0.005) -> int:
        """The bin whose centre is within `tolerance` of the reach point, or -1."""
        b = round(self.middle - (belt - self.reach[compartment]) / self.pitch)
        if 0 <= b < self.bins and abs(self.belt_position(compartment, b) - belt) <= tolerance:
            return b
        return -1
