"""The world's state and its rules: grippers take and release bricks, bricks come to rest.

Pure: poses in, poses out, no clock. The world service owns one `WorldState`, feeds it the
hardware peers' commands and advances it with `step`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import msgspec
import numpy as np

from services.sim.geometry import footprint, inv, pose, yaw_of
from services.sim.world import Scene, SceneError, SimBrick, _separated
from services.vocab import BRICK_HEIGHT, BRICK_WIDTH, MARKER_ARM_LENGTH, MARKER_ARM_WIDTH


class StorageBin(msgspec.Struct, frozen=True):
    """A bin of the UGV's storage, as a rectangle in the base frame."""

    x: float
    y: float
    length: float = 1.9
    width: float = 0.205
    floor_z: float = 0.25  # m above the base frame origin


class WorldConfig(msgspec.Struct, frozen=True):
    grasp_radius: float = 0.06  # m, TCP to patch centre in xy for the magnet to take a brick
    grasp_height: float = 0.03  # m, TCP to top face along z
    stable_margin: float = 0.01  # m, how far the centre may overhang its support and still stand
    storage_bins: list[StorageBin] = msgspec.field(
        default_factory=lambda: [StorageBin(-0.4, -0.3 + 0.3 * k) for k in range(3)]
    )


@dataclass
class Holder:
    """A gripper: the UGV's magnet on the arm, the UAV's magnet under the frame."""

    robot: str
    T_robot_tcp: np.ndarray = field(default_factory=lambda: np.eye(4))
    magnet: bool = False
    brick: str | None = None
    T_tcp_brick: np.ndarray = field(default_factory=lambda: np.eye(4))


@dataclass
class Event:
    """What happened to a brick: grasped, placed, dropped, stored."""

    brick: str
    what: str
    pose: np.ndarray


@dataclass
class _Support:
    top: float
    poly: np.ndarray
    counts_as_wall: bool


class WorldState:
    def __init__(self, scene: Scene, config: WorldConfig | None = None) -> None:
        self.scene = scene
        self.config = config or WorldConfig()
        self.robots: dict[str, np.ndarray] = {"ugv": pose(-14.0, -8.0), "uav": pose(14.0, -8.0)}
        self.holders: dict[str, Holder] = {
            "ugv_gripper": Holder("ugv"),
            "uav_gripper": Holder("uav"),
        }
        self._stored: dict[str, np.ndarray] = {}  # brick id -> T_base_brick
        self.events: list[Event] = []

    # --- commands from the hardware peers -----------------------------------------------------
    def set_robot_pose(
        self, robot: str, T_world_robot: np.ndarray, tcps: dict[str, np.ndarray] | None = None
    ) -> list[Event]:
        """Move a robot (and, in the same instant, its grippers' TCPs); returns the grasps
        the move caused (an energised magnet brought onto a brick takes it)."""
        if robot not in self.robots:
            raise SceneError(
                f"world: unknown robot {robot!r} (expected one of {sorted(self.robots)})"
            )
        holders = {h: self._holder(h) for h in tcps or {}}
        self.robots[robot] = np.asarray(T_world_robot, float)
        for name, T in (tcps or {}).items():
            holders[name].T_robot_tcp = np.asarray(T, float)
        return self._follow()

    def set_tcp(self, holder: str, T_robot_tcp: np.ndarray) -> list[Event]:
        self._holder(holder).T_robot_tcp = np.asarray(T_robot_tcp, float)
        return self._follow()

    def set_magnet(self, holder: str, on: bool) -> Event | None:
        """Switch a gripper's magnet: on takes the brick under the TCP (if any), off releases."""
        h = self._holder(holder)
        h.magnet = bool(on)
        if on and h.brick is None:
            return self._grasp(holder)
        if not on and h.brick is not None:
            return self._release(holder)
        return None

    def tcp_world(self, holder: str) -> np.ndarray:
        h = self._holder(holder)
        return self.robots[h.robot] @ h.T_robot_tcp

    def step(self) -> list[Event]:
        """Bring held and stored bricks along with their robots (call after moving robots)."""
        return self._follow()

    # --- rules ----------------------------------------------------------------------------------
    def _holder(self, name: str) -> Holder:
        if name not in self.holders:
            raise SceneError(
                f"world: unknown gripper {name!r} (expected one of {sorted(self.holders)})"
            )
        return self.holders[name]

    def _follow(self) -> list[Event]:
        """Held and stored bricks move with their robots; an energised magnet holding nothing
        takes the brick it has come onto (it need not be switched on right there)."""
        for h in self.holders.values():
            if h.brick is not None:
                b = self.scene.brick(h.brick)
                b.pose = self.robots[h.robot] @ h.T_robot_tcp @ h.T_tcp_brick
        base = self.robots["ugv"]
        for bid, T_base_brick in self._stored.items():
            self.scene.brick(bid).pose = base @ T_base_brick
        grasps = [self._grasp(n) for n, h in self.holders.items() if h.magnet and h.brick is None]
        return [ev for ev in grasps if ev is not None]

    def _grasp(self, holder: str) -> Event | None:
        T_tcp = self.tcp_world(holder)
        c = self.config
        best, best_d = None, np.inf
        for b in self.scene.bricks:
            if b.status == "held":
                continue
            top = b.pose[:3, 3] + b.pose[:3, 2] * 0.5 * BRICK_HEIGHT
            d_xy = float(np.linalg.norm(top[:2] - T_tcp[:2, 3]))
            dz = abs(float(top[2] - T_tcp[2, 3]))
            if d_xy <= c.grasp_radius and dz <= c.grasp_height and d_xy < best_d:
                best, best_d = b, d_xy
        if best is None:
            return None
        h = self.holders[holder]
        h.brick = best.id
        h.T_tcp_brick = inv(T_tcp) @ best.pose
        best.status = "held"
        self._stored.pop(best.id, None)
        ev = Event(best.id, "grasped", best.pose.copy())
        self.events.append(ev)
        return ev

    def _release(self, holder: str) -> Event:
        h = self.holders[holder]
        b = self.scene.brick(h.brick)
        h.brick = None
        ev = self._rest(b)
        self.events.append(ev)
        return ev

    def _rest(self, b: SimBrick) -> Event:
        """Let a released brick fall level onto whatever is highest under it."""
        stored = self._storage_bin(b)
        if stored is not None:
            b.pose, b.status = stored, "stored"
            self._stored[b.id] = inv(self.robots["ugv"]) @ b.pose
            return Event(b.id, "stored", b.pose.copy())
        x, y, z = b.pose[:3, 3]
        yaw = yaw_of(b.pose)
        bottom = z - 0.5 * BRICK_HEIGHT
        excluded: set[int] = set()
        for _ in range(8):  # each round either stands or slides off one support
            T = pose(x, y, 0.0, yaw)
            poly = footprint(T, b.size)
            sups = [
                s
                for k, s in enumerate(self._supports(b))
                if k not in excluded and s.top <= bottom + 0.05 and not _separated(poly, s.poly)
            ]
            top = max(s.top for s in sups)
            level = [s for s in sups if s.top >= top - 1e-3]
            centre = np.array([x, y])
            contact = [_clip(s.poly, poly) for s in level]
            hull = _hull(np.concatenate([c for c in contact if len(c)] or [poly]))
            if top <= 1e-6 or _contains(hull, centre, self.config.stable_margin):
                b.pose = pose(x, y, top + 0.5 * BRICK_HEIGHT, yaw)
                on_wall = top > 1e-6 and any(s.counts_as_wall for s in level)
                on_site = top <= 1e-6 and self._on_ugv_wall_site(centre)
                b.status = "placed" if (on_wall or on_site) else "dropped"
                return Event(b.id, b.status, b.pose.copy())
            # The centre overhangs: the brick tips off the side its centre is on.
            s = level[0]
            away = centre - s.poly.mean(axis=0)
            away /= max(float(np.linalg.norm(away)), 1e-9)
            x, y = centre + away * (0.5 * BRICK_WIDTH + 0.05)
            bottom = top - 1e-3
            b.status = "dropped"
            excluded |= {k for k, t in enumerate(self._supports(b)) if t.top >= top - 1e-3}
        b.pose = pose(x, y, 0.5 * BRICK_HEIGHT, yaw)
        b.status = "dropped"
        return Event(b.id, "dropped", b.pose.copy())

    def _supports(self, moving: SimBrick) -> list[_Support]:
        out = [_Support(0.0, np.array([[-1e4, -1e4], [1e4, -1e4], [1e4, 1e4], [-1e4, 1e4]]), False)]
        for o in self.scene.boxes:
            top = o.pose[2, 3] + 0.5 * o.size[2]
            out.append(_Support(top, footprint(o.pose, o.size), o.kind == "uav_wall"))
        for b in self.scene.bricks:
            if b is moving or b.status == "held":
                continue
            top = b.pose[2, 3] + 0.5 * BRICK_HEIGHT
            out.append(_Support(top, footprint(b.pose, b.size), b.status == "placed"))
        return out

    def _on_ugv_wall_site(self, xy: np.ndarray) -> bool:
        """On the L marker's strips (the first layer of the UGV wall stands on the ground there)."""
        M = self.scene.ugv_marker_pose
        if M is None:
            return False
        p = inv(M) @ np.array([xy[0], xy[1], 0.0, 1.0])
        a, w = MARKER_ARM_LENGTH, MARKER_ARM_WIDTH
        arm_x = -w <= p[0] <= a - w and -w <= p[1] <= 0.0
        arm_y = -w <= p[0] <= 0.0 and -w <= p[1] <= a - w
        return bool(arm_x or arm_y)

    def _storage_bin(self, b: SimBrick) -> np.ndarray | None:
        """The resting pose in a UGV storage bin if the brick was let go above one, else None."""
        base = self.robots["ugv"]
        p = inv(base) @ b.pose
        for sb in self.config.storage_bins:
            if abs(p[0, 3] - sb.x) <= 0.5 * sb.length and abs(p[1, 3] - sb.y) <= 0.5 * sb.width:
                if sb.floor_z - 0.05 <= p[2, 3] <= sb.floor_z + 1.2:
                    # Bricks stack in a bin: rest on the highest stored brick already there.
                    below = [
                        (inv(base) @ self.scene.brick(i).pose)[2, 3] + 0.5 * BRICK_HEIGHT
                        for i, T in self._stored.items()
                        if abs(T[0, 3] - sb.x) <= 0.5 * sb.length
                        and abs(T[1, 3] - sb.y) <= 0.5 * sb.width
                    ]
                    floor = max(below, default=sb.floor_z)
                    yaw = yaw_of(p)
                    return base @ pose(sb.x, sb.y, floor + 0.5 * BRICK_HEIGHT, yaw)
        return None


def _contains(poly: np.ndarray, pt: np.ndarray, margin: float) -> bool:
    """Point in convex CCW polygon, allowing `margin` metres outside."""
    if len(poly) < 3:
        return False
    edges = np.roll(poly, -1, axis=0) - poly
    rel = pt - poly
    cross = edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0]
    return bool(np.all(cross / np.linalg.norm(edges, axis=1) >= -margin))


def _clip(subject: np.ndarray, clip: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman: the part of convex polygon `subject` inside convex CCW `clip`."""
    out = subject
    for i in range(len(clip)):
        a, b = clip[i], clip[(i + 1) % len(clip)]
        if len(out) == 0:
            break
        e = b - a
        side = e[0] * (out[:, 1] - a[1]) - e[1] * (out[:, 0] - a[0])
        pts = []
        for j in range(len(out)):
            p, q, sp, sq = out[j], out[(j + 1) % len(out)], side[j], side[(j + 1) % len(out)]
            if sp >= 0:
                pts.append(p)
            if (sp >= 0) != (sq >= 0):
                pts.append(p + (q - p) * (sp / (sp - sq)))
        out = np.array(pts).reshape(-1, 2)
    return out


def _hull(points: np.ndarray) -> np.ndarray:
    """Convex hull, counter-clockwise (Andrew's monotone chain)."""
    pts = sorted(map(tuple, np.round(points, 9)))
    if len(pts) < 3:
        return np.array(pts).reshape(-1, 2)

    def half(seq):
        h: list = []
        for p in seq:
            while (
                len(h) >= 2
                and (
                    (h[-1][0] - h[-2][0]) * (p[1] - h[-2][1])
                    - (h[-1][1] - h[-2][1]) * (p[0] - h[-2][0])
                )
                <= 0
            ):
                h.pop()
            h.append(p)
        return h

    lower, upper = half(pts), half(reversed(pts))
    return np.array(lower[:-1] + upper[:-1])
