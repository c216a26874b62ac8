"""The simulated arena as data: bricks, static objects, marker, geofence, with validation.

A `Scene` is what the sensors render and what the world state (`services.sim.state`) changes.
Frames: world z up, metres; a brick's frame has x along its long axis, z up, origin at its centre.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from runtime.errors import BrickworkError
from services.sim.geometry import footprint
from services.vocab import (
    ARENA_SIZE,
    BRICK_HEIGHT,
    BRICK_RGB,
    BRICK_WIDTH,
    BrickType,
)

BRICK_STATUSES = ("pile", "held", "placed", "dropped", "stored")

# LiDAR reflectivity (0..255) per material; the ferromagnetic patch is the shiniest thing.
REFLECTIVITY = {
    "ground": 20,
    "brick": 60,
    "patch": 180,
    "marker": 110,
    "uav_wall": 80,
    "pole": 40,
    "distractor": 50,
}


class SceneError(BrickworkError):
    """A scene description that cannot be a real arena (bad type, outside, overlapping)."""


@dataclass
class SimBrick:
    id: str  # e.g. "ugv-R-03"
    type: BrickType
    pose: np.ndarray  # 4x4 T_world_brick
    status: str = "pile"  # pile | held | placed | dropped | stored

    @property
    def size(self) -> np.ndarray:
        return np.array([self.type.length, BRICK_WIDTH, BRICK_HEIGHT])

    @property
    def rgb(self) -> tuple[int, int, int]:
        return BRICK_RGB[self.type]


@dataclass
class Box:
    """A static box in the arena: a UAV wall segment, a netting pole, a distractor crate."""

    name: str
    kind: str  # a key of REFLECTIVITY
    pose: np.ndarray  # 4x4 T_world_box, origin at the box's centre
    size: np.ndarray  # (3,) extents along the box's x, y, z
    rgb: tuple[int, int, int] = (170, 170, 170)


@dataclass
class Scene:
    bricks: list[SimBrick]
    geofence: np.ndarray  # (N, 2) polygon, world xy
    ugv_marker_pose: np.ndarray | None = None  # origin at the L's inner corner, x along the wall
    uav_wall_segments: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    ugv_pile_pose: np.ndarray | None = None  # pile frame, X along the long axis, Z up
    uav_pile_pose: np.ndarray | None = None
    boxes: list[Box] = field(default_factory=list)  # walls, poles, distractors
    arena_size: tuple[float, float] = ARENA_SIZE  # the arena spans [-sx/2, sx/2] x [-sy/2, sy/2]
    ground_rgb: tuple[int, int, int] = (196, 178, 140)  # sand
    texture_seed: int = 0
    # Ground truth of the wall to build: (slot id, type, T_world_brick) of every blueprint slot.
    slots: list[tuple[str, BrickType, np.ndarray]] = field(default_factory=list)

    def brick(self, brick_id: str) -> SimBrick:
        for b in self.bricks:
            if b.id == brick_id:
                return b
        raise SceneError(f"scene: no brick with id {brick_id!r}")

    def copy(self) -> Scene:
        """A deep copy, so a world state can change poses without touching the generator's scene."""
        return Scene(
            bricks=[SimBrick(b.id, b.type, b.pose.copy(), b.status) for b in self.bricks],
            geofence=self.geofence.copy(),
            ugv_marker_pose=None if self.ugv_marker_pose is None else self.ugv_marker_pose.copy(),
            uav_wall_segments=[(a.copy(), b.copy()) for a, b in self.uav_wall_segments],
            ugv_pile_pose=None if self.ugv_pile_pose is None else self.ugv_pile_pose.copy(),
            uav_pile_pose=None if self.uav_pile_pose is None else self.uav_pile_pose.copy(),
            boxes=[Box(o.name, o.kind, o.pose.copy(), o.size.copy(), o.rgb) for o in self.boxes],
            arena_size=self.arena_size,
            ground_rgb=self.ground_rgb,
            texture_seed=self.texture_seed,
            slots=[(i, t, T.copy()) for i, t, T in self.slots],
        )


def brick_type(token: object, where: str) -> BrickType:
    """Parse a brick type token ("R", "red", BrickType.RED) or raise a SceneError naming `where`."""
    if isinstance(token, BrickType):
        return token
    names = {t.name.lower(): t for t in BrickType}
    s = str(token).strip()
    if s.upper() in {t.value for t in BrickType}:
        return BrickType(s.upper())
    if s.lower() in names:
        return names[s.lower()]
    valid = ", ".join(t.value for t in BrickType)
    raise SceneError(f"{where}: unknown brick type {token!r} (expected one of {valid})")


def _separated(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test for two convex xy polygons (touching counts as separated)."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for e in edges:
            n = np.array([-e[1], e[0]])
            pa, pb = a @ n, b @ n
            tol = 1e-6 * max(1.0, float(np.linalg.norm(n)))
            if pa.max() <= pb.min() + tol or pb.max() <= pa.min() + tol:
                return True
    return False


def bricks_overlap(a: SimBrick, b: SimBrick, tol: float = 2e-3) -> bool:
    """True when two bricks' volumes interpenetrate by more than `tol` (level bricks only in xy)."""
    dz = abs(a.pose[2, 3] - b.pose[2, 3])
    if dz >= BRICK_HEIGHT - tol:
        return False
    shrink = np.array([tol, tol, 0.0])
    return not _separated(footprint(a.pose, a.size - shrink), footprint(b.pose, b.size - shrink))


def validate(scene: Scene, where: str = "scene") -> None:
    """Raise SceneError on unknown statuses, duplicate ids, bricks outside the arena or overlapping."""
    hx, hy = 0.5 * scene.arena_size[0], 0.5 * scene.arena_size[1]
    seen: set[str] = set()
    for b in scene.bricks:
        if b.id in seen:
            raise SceneError(f"{where}: duplicate brick id {b.id!r}")
        seen.add(b.id)
        if not isinstance(b.type, BrickType):
            brick_type(b.type, f"{where}: brick {b.id}")
        if b.status not in BRICK_STATUSES:
            raise SceneError(f"{where}: brick {b.id}: unknown status {b.status!r}")
        if b.pose.shape != (4, 4) or not np.all(np.isfinite(b.pose)):
            raise SceneError(f"{where}: brick {b.id}: pose must be a finite 4x4 transform")
        xy = footprint(b.pose, b.size)
        if np.any(np.abs(xy[:, 0]) > hx) or np.any(np.abs(xy[:, 1]) > hy):
            x, y = b.pose[0, 3], b.pose[1, 3]
            raise SceneError(
                f"{where}: brick {b.id} at ({x:.2f}, {y:.2f}) lies outside the "
                f"{scene.arena_size[0]:g} x {scene.arena_size[1]:g} m arena"
            )
    # Only bricks resting in the world can collide; a held brick moves with its gripper.
    resting = [b for b in scene.bricks if b.status != "held"]
    centres = np.array([b.pose[:3, 3] for b in resting]).reshape(-1, 3)
    radius = np.array([0.5 * np.hypot(b.type.length, BRICK_WIDTH) for b in resting])
    for i, a in enumerate(resting):
        near = np.linalg.norm(centres[i + 1 :, :2] - centres[i, :2], axis=1)
        for j in np.nonzero(near < radius[i] + radius[i + 1 :])[0]:
            b = resting[i + 1 + j]
            if bricks_overlap(a, b):
                raise SceneError(f"{where}: bricks {a.id} and {b.id} overlap")
    for o in scene.boxes:
        lo, hi = o.pose[2, 3] - 0.5 * o.size[2], o.pose[2, 3] + 0.5 * o.size[2]
        poly = footprint(o.pose, o.size)
        for b in resting:
            z = b.pose[2, 3]
            if z - 0.5 * BRICK_HEIGHT < hi - 2e-3 and z + 0.5 * BRICK_HEIGHT > lo + 2e-3:
                if not _separated(footprint(b.pose, b.size), poly):
                    raise SceneError(f"{where}: brick {b.id} overlaps {o.name}")
