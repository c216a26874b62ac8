"""Scene generators with ground truth: the same seed always gives the same scene.

Every generator builds the whole arena (both piles, the L marker, the W wall, poles, a
distractor pile), so perception always has to tell its target from the rest.
"""

from __future__ import annotations

import numpy as np

from services.sim.geometry import inv, look_at, pose, rot_x
from services.sim.layout import (
    ArenaLayout,
    PileRow,
    pile_slots,
    random_layer,
    uav_wall_polyline,
    uav_wall_slots,
    ugv_wall_slots,
)
from services.sim.world import Box, Scene, SceneError, SimBrick, bricks_overlap, validate
from services.vocab import (
    ARENA_SIZE,
    UAV_WALL_DEPTH,
    UAV_WALL_HEIGHT,
    BrickType,
)

TYPE_ORDER = (BrickType.RED, BrickType.GREEN, BrickType.BLUE, BrickType.ORANGE)


def _jitter(
    rng: np.random.Generator, nominal: tuple[float, float, float], xy: float, yaw_deg: float
) -> np.ndarray:
    x, y, yaw = nominal
    dx, dy = rng.uniform(-xy, xy, 2)
    dyaw = np.deg2rad(rng.uniform(-yaw_deg, yaw_deg))
    return pose(x + dx, y + dy, 0.0, yaw + dyaw)


def _pile(
    prefix: str,
    T_world_pile: np.ndarray,
    rows: list[PileRow],
    row_gap: float,
    rng: np.random.Generator,
    max_shift: float,
    max_yaw_deg: float,
) -> list[SimBrick]:
    """Bricks of a pile, each perturbed by up to max_shift / max_yaw; resampled until none touch."""
    counters: dict[BrickType, int] = {}
    bricks: list[SimBrick] = []
    for t, T_pile_brick in pile_slots(rows, row_gap):
        k = counters.get(t, 0)
        counters[t] = k + 1
        brick = SimBrick(f"{prefix}-{t.value}-{k:02d}", t, np.eye(4))
        for _ in range(50):
            r = max_shift * np.sqrt(rng.uniform())
            phi = rng.uniform(0, 2 * np.pi)
            dyaw = np.deg2rad(rng.uniform(-max_yaw_deg, max_yaw_deg))
            d = pose(r * np.cos(phi), r * np.sin(phi), 0.0, dyaw)
            brick.pose = T_world_pile @ T_pile_brick @ d
            if not any(bricks_overlap(brick, o) for o in bricks[-12:]):
                break
        else:  # perturbation too large for the spacing: keep the nominal pose, which never touches
            brick.pose = T_world_pile @ T_pile_brick
        bricks.append(brick)
    return bricks


def _round_robin(bricks: list[SimBrick], n: int | None) -> list[SimBrick]:
    """The first n bricks taking one of each type in turn, so small piles still mix colours."""
    if n is None or n >= len(bricks):
        return bricks
    if n < 0:
        raise SceneError(f"scene: n_bricks must be >= 0, got {n}")
    by_type = {t: [b for b in bricks if b.type == t] for t in TYPE_ORDER}
    picked: list[SimBrick] = []
    while len(picked) < n:
        for t in TYPE_ORDER:
            if by_type[t] and len(picked) < n:
                picked.append(by_type[t].pop(0))
    keep = {b.id for b in picked}
    return [b for b in bricks if b.id in keep]


def _static_boxes(layout: ArenaLayout, scene: Scene, rng: np.random.Generator) -> list[Box]:
    boxes: list[Box] = []
    for k, (a, b) in enumerate(scene.uav_wall_segments):
        c = 0.5 * (a + b)
        yaw = float(np.arctan2(b[1] - a[1], b[0] - a[0]))
        size = np.array([np.linalg.norm(b - a), UAV_WALL_DEPTH, UAV_WALL_HEIGHT])
        T = pose(c[0], c[1], 0.5 * UAV_WALL_HEIGHT, yaw)
        boxes.append(Box(f"uav-wall-{k}", "uav_wall", T, size, (205, 205, 200)))
    hx, hy = 0.5 * scene.arena_size[0], 0.5 * scene.arena_size[1]
    pole = np.array([0.1, 0.1, 3.0])
    n = 0
    for x in np.arange(-hx, hx + 1e-6, layout.pole_spacing):
        for y in (-hy + 0.1, hy - 0.1):
            boxes.append(Box(f"pole-{n}", "pole", pose(x, y, 1.5), pole, (90, 90, 90)))
            n += 1
    for y in np.arange(-hy + layout.pole_spacing, hy - 1e-6, layout.pole_spacing):
        for x in (-hx + 0.1, hx - 0.1):
            boxes.append(Box(f"pole-{n}", "pole", pose(x, y, 1.5), pole, (90, 90, 90)))
            n += 1
    T_d = _jitter(rng, layout.distractor_pile, layout.pile_jitter_xy, layout.pile_jitter_yaw_deg)
    crates = [
        ((0.0, 0.0), (0.6, 0.4, 0.4), (235, 235, 230)),
        ((0.9, 0.2), (0.5, 0.5, 0.3), (150, 110, 70)),
    ]
    crates += [
        ((-0.8, 0.3), (1.0, 0.3, 0.25), (120, 120, 125)),
        ((0.1, 0.9), (0.4, 0.4, 0.6), (235, 235, 230)),
    ]
    for k, ((x, y), size, rgb) in enumerate(crates):
        T = T_d @ pose(x, y, 0.5 * size[2], 0.3 * k)
        boxes.append(Box(f"distractor-{k}", "distractor", T, np.array(size), rgb))
    return boxes


def arena(
    seed: int,
    layout: ArenaLayout | None = None,
    ugv_pile: bool = True,
    uav_pile: bool = True,
    max_shift: float = 0.05,
    max_yaw_deg: float = 10.0,
) -> Scene:
    """The full arena with both piles laid out and perturbed from `seed`."""
    layout = layout or ArenaLayout()
    rng = np.random.default_rng(seed)
    scene_size = ARENA_SIZE
    j_xy, j_yaw = layout.pile_jitter_xy, layout.pile_jitter_yaw_deg
    T_ugv = _jitter(rng, layout.ugv_pile, j_xy, j_yaw)
    T_uav = _jitter(rng, layout.uav_pile, j_xy, j_yaw)
    T_marker = _jitter(rng, layout.ugv_marker, j_xy, j_yaw)
    wall_c = _jitter(rng, layout.uav_wall, j_xy, j_yaw)
    wall_centre = (wall_c[0, 3], wall_c[1, 3], float(np.arctan2(wall_c[1, 0], wall_c[0, 0])))
    hx, hy = 0.5 * scene_size[0], 0.5 * scene_size[1]
    m = layout.geofence_margin
    scene = Scene(
        bricks=[],
        geofence=np.array(
            [[-hx + m, -hy + m], [hx - m, -hy + m], [hx - m, hy - m], [-hx + m, hy - m]]
        ),
        ugv_marker_pose=T_marker,
        uav_wall_segments=uav_wall_polyline(wall_centre),
        ugv_pile_pose=T_ugv,
        uav_pile_pose=T_uav,
        texture_seed=seed,
    )
    scene.boxes = _static_boxes(layout, scene, rng)
    # Separate streams per pile, so n_bricks or one pile's spacing never moves the other pile.
    if ugv_pile:
        r = np.random.default_rng([seed, 1])
        scene.bricks += _pile(
            "ugv", T_ugv, layout.ugv_rows, layout.row_gap, r, max_shift, max_yaw_deg
        )
    if uav_pile:
        r = np.random.default_rng([seed, 2])
        scene.bricks += _pile(
            "uav", T_uav, layout.uav_rows, layout.row_gap, r, max_shift, max_yaw_deg
        )
    # The blueprints of both walls, from the seed: 5 UGV layers of 7 R/G/B (plus orange) and
    # 2 UAV layers of 21 (plus orange on segment 4).
    r = np.random.default_rng([seed, 3])
    ugv_layers = [random_layer(r) for _ in range(5)]
    uav_layers = [random_layer(r) + random_layer(r) + random_layer(r) for _ in range(2)]
    scene.slots = ugv_wall_slots(T_marker, ugv_layers) + uav_wall_slots(
        scene.uav_wall_segments, uav_layers, UAV_WALL_HEIGHT
    )
    validate(scene)
    return scene


def ugv_pile_scene(
    seed: int, n_bricks: int | None = None, max_shift: float = 0.05, max_yaw_deg: float = 10.0
) -> Scene:
    """The arena with the UGV pile of `n_bricks` (default all 45) perturbed from `seed`."""
    scene = arena(seed, max_shift=max_shift, max_yaw_deg=max_yaw_deg)
    ugv = _round_robin([b for b in scene.bricks if b.id.startswith("ugv-")], n_bricks)
    scene.bricks = ugv + [b for b in scene.bricks if b.id.startswith("uav-")]
    return scene


def ugv_wall_scene(seed: int, n_built: int = 10) -> Scene:
    """A partly built UGV wall at the L marker: n_built bricks in build order, from the pile.

    Bricks are built layer by layer, each layer's two orange bricks first; the blueprint's
    layers come from `seed`. Built bricks are taken out of the UGV pile (status "placed").
    """
    scene = arena(seed)
    rng = np.random.default_rng([seed, 6])
    slots = [s for s in scene.slots if s[0].startswith("ugv-")]
    if not 0 <= n_built <= len(slots):
        raise SceneError(f"scene: n_built must be in 0..{len(slots)}, got {n_built}")
    pile = [b for b in scene.bricks if b.id.startswith("ugv-")]
    for _slot_id, t, T in slots[:n_built]:
        brick = next(b for b in pile if b.type == t and b.status == "pile")
        # Built bricks sit within a few mm / a tenth of a degree of their slot, as a real arm
        # leaves them; along the wall less than 1 mm, since neighbouring slots touch.
        e = (rng.uniform(-9e-4, 9e-4), rng.normal(0.0, 3e-3), np.deg2rad(rng.uniform(-0.1, 0.1)))
        brick.pose = T @ pose(e[0], e[1], 0.0, e[2])
        brick.status = "placed"
    validate(scene)
    return scene


def uav_pile_view(seed: int, height: float) -> tuple[Scene, np.ndarray]:
    """The arena and T_world_cam of a down-looking camera `height` m above the UAV pile."""
    if not 0.3 <= height <= 30.0:
        raise SceneError(f"scene: camera height must be in 0.3..30 m, got {height}")
    scene = arena(seed)
    rng = np.random.default_rng([seed, 4])
    c = scene.uav_pile_pose @ np.array([*rng.uniform(-0.4, 0.4, 2), 0.0, 1.0])
    eye = c[:3] + (0, 0, height)
    T = look_at(eye, c[:3])
    tilt = np.deg2rad(rng.uniform(-3.0, 3.0))
    T[:3, :3] = T[:3, :3] @ rot_x(tilt)
    return scene, T


def uav_wall_view(seed: int) -> tuple[Scene, np.ndarray]:
    """The arena with a few bricks on the W wall, and a camera 4-6 m away looking at the wall."""
    scene = arena(seed)
    rng = np.random.default_rng([seed, 5])
    slots = [s for s in scene.slots if s[0].startswith("uav-L0-")]
    pile = [b for b in scene.bricks if b.id.startswith("uav-")]
    n = int(rng.integers(3, 8))
    for _slot_id, t, T in slots[:n]:
        brick = next(b for b in pile if b.type == t and b.status == "pile")
        brick.pose = T.copy()
        brick.status = "placed"
    a, b = scene.uav_wall_segments[1]
    mid = 0.5 * (a + b)
    u = (b - a) / np.linalg.norm(b - a)
    normal = np.array([-u[1], u[0]])
    dist = rng.uniform(4.0, 6.0) * (1 if rng.uniform() < 0.5 else -1)
    eye = np.array([*(mid + dist * normal + rng.uniform(-1, 1) * u), rng.uniform(2.0, 3.0)])
    target = np.array([*mid, 1.2])
    validate(scene)
    return scene, look_at(eye, target)


def ugv_scan_pose(scene: Scene, target: str = "pile") -> np.ndarray:
    """A plausible T_world_sensor for the wrist VLP-16: 2.3 m up beside the target, spin axis
    tilted 40 deg towards it, so that one revolution sweeps the target from near to far edge."""
    if target == "pile":
        if scene.ugv_pile_pose is None:
            raise SceneError("scene: ugv_scan_pose(target='pile') needs a UGV pile")
        ys = [
            abs((inv(scene.ugv_pile_pose) @ b.pose)[1, 3])
            for b in scene.bricks
            if b.id.startswith("ugv-")
        ]
        half = max(ys, default=1.0) + 0.1
        T_ref = scene.ugv_pile_pose
        eye_local, look_local = np.array([0.0, -(half + 1.5), 2.3]), np.array([0.0, 0.0, 0.0])
    elif target == "wall":
        if scene.ugv_marker_pose is None:
            raise SceneError("scene: ugv_scan_pose(target='wall') needs the L marker")
        T_ref = scene.ugv_marker_pose
        eye_local, look_local = np.array([1.8, 2.0, 2.3]), np.array([1.8, -0.2, 0.5])
    else:
        raise SceneError(f"scene: unknown scan target {target!r} (expected 'pile' or 'wall')")
    eye = (T_ref @ np.append(eye_local, 1.0))[:3]
    look = (T_ref @ np.append(look_local, 1.0))[:3]
    fwd = look - eye
    fwd[2] = 0.0
    fwd /= np.linalg.norm(fwd)
    # The spin axis (sensor z) leans 40 deg from vertical towards the target, so azimuth 0
    # (sensor x) looks 25-55 deg down: the 30 deg fan spans the target from near to far edge.
    tilt = np.deg2rad(40.0)
    up = np.array([0.0, 0.0, 1.0])
    z = np.cos(tilt) * up + np.sin(tilt) * fwd
    y = np.cross(up, fwd)
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T
