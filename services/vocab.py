"""The shared brick and arena vocabulary: what every layer above drivers calls a brick.

Dimensions follow MBZIRC 2020 Challenge 2 (Lenz et al. 2020, Sec. "MBZIRC 2020"):
all bricks have a 0.2 x 0.2 m cross-section; the length depends on the colour.
"""

from __future__ import annotations

import enum
from typing import Final


class BrickType(enum.StrEnum):
    """Brick colour, which fixes the brick's length. Values are the blueprint tokens."""

    RED = "R"
    GREEN = "G"
    BLUE = "B"
    ORANGE = "O"

    @property
    def length(self) -> float:
        """Length along the brick's long (x) axis in metres."""
        return BRICK_LENGTH[self]

    @property
    def rgb(self) -> tuple[int, int, int]:
        """Nominal face colour, 8-bit RGB."""
        return BRICK_RGB[self]


BRICK_WIDTH: Final = 0.2  # m, y extent
BRICK_HEIGHT: Final = 0.2  # m, z extent
BRICK_LENGTH: Final[dict[BrickType, float]] = {
    BrickType.RED: 0.3,
    BrickType.GREEN: 0.6,
    BrickType.BLUE: 1.2,
    BrickType.ORANGE: 1.8,
}
BRICK_MASS: Final[dict[BrickType, float]] = {  # kg, as in the paper
    BrickType.RED: 1.0,
    BrickType.GREEN: 1.5,
    BrickType.BLUE: 1.5,
    BrickType.ORANGE: 2.0,
}
BRICK_RGB: Final[dict[BrickType, tuple[int, int, int]]] = {
    BrickType.RED: (200, 30, 30),
    BrickType.GREEN: (30, 160, 60),
    BrickType.BLUE: (30, 60, 200),
    BrickType.ORANGE: (240, 130, 20),
}
# The white ferromagnetic patch on top of every brick, where the grippers hold it.
PATCH_SIZE: Final = (0.16, 0.16)  # m, (x, y), centred on the top face
PATCH_RGB: Final = (245, 245, 245)

# Brick stock per robot (Lenz et al. 2020; CTU/KAIST arena files for the UAV pile).
UGV_STOCK: Final[dict[BrickType, int]] = {
    BrickType.ORANGE: 10,
    BrickType.BLUE: 5,
    BrickType.GREEN: 10,
    BrickType.RED: 20,
}
UAV_STOCK: Final[dict[BrickType, int]] = {
    BrickType.ORANGE: 4,
    BrickType.BLUE: 6,
    BrickType.GREEN: 12,
    BrickType.RED: 24,
}

# UGV wall: one colour segment of 5 layers x (4R + 2G + 1B) = 3.6 m per layer, and an
# orange segment of two stacks of 5 orange bricks.
UGV_WALL_LAYERS: Final = 5
LAYER_COMPOSITION: Final[dict[BrickType, int]] = {
    BrickType.RED: 4,
    BrickType.GREEN: 2,
    BrickType.BLUE: 1,
}
LAYER_LENGTH: Final = 3.6  # m

# Arena (MBZIRC 2020 Challenge 2).
ARENA_SIZE: Final = (40.0, 50.0)  # m, (x, y)
UAV_WALL_SEGMENT_LENGTH: Final = 4.0
UAV_WALL_HEIGHT: Final = 1.7
UAV_WALL_DEPTH: Final = 0.35
MARKER_ARM_LENGTH: Final = 4.0
MARKER_ARM_WIDTH: Final = 0.4

# --- arena vocabulary (appended by the simulator; sim renders exactly these) -----------------
# The L marker: two strips of MARKER_ARM_LENGTH x MARKER_ARM_WIDTH, magenta with a checker of
# yellow squares (8 cm squares on a 16 cm pitch along each row, rows offset by 8 cm).
MARKER_RGB: Final = (200, 40, 160)  # magenta
MARKER_SQUARE_RGB: Final = (240, 220, 30)  # yellow
MARKER_SQUARE_SIZE: Final = 0.08  # m
MARKER_SQUARE_PITCH: Final = 0.16  # m
# Marker frame: origin at the L's inner corner, x along the R/G/B arm, y along the orange arm,
# z up; the strips lie at y in [-0.4, 0] (R/G/B arm) and x in [-0.4, 0] (orange arm). The UGV
# wall stands centred on the strips, i.e. its bricks' centres are 0.2 m outside the inner edges,
# the R/G/B layer running from x = 0 to 3.6 m and the two orange bricks from y = 0 to 3.6 m.
UGV_WALL_CENTRE_OFFSET: Final = -0.2  # m, brick centre line in the marker frame (y, resp. x)
# UAV wall: four segments in a W, neighbours at +-45 degrees to the wall's axis; 2 layers.
UAV_WALL_SEGMENTS: Final = 4
UAV_WALL_LAYERS: Final = 2
