"""Arena / scene configs from TOML, checked with errors that say which file and field.

```toml
[arena]
seed = 3
ugv_pile = { x = -10.0, y = -14.0, yaw = 0.3 }
[[arena.ugv_rows]]
type = "O"
count = 10
pitch = 0.4
[[arena.bricks]]            # extra bricks placed by hand
id = "lost-R-0"
type = "R"
x = 2.0
y = 3.0
```
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import msgspec

from runtime.errors import ConfigError
from services.sim.geometry import pose
from services.sim.layout import ArenaLayout, PileRow
from services.sim.world import BRICK_STATUSES, Scene, SceneError, SimBrick, brick_type, validate
from services.vocab import BRICK_HEIGHT


class Place(msgspec.Struct, forbid_unknown_fields=True):
    x: float
    y: float
    yaw: float = 0.0

    def tuple(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.yaw)


class RowConfig(msgspec.Struct, forbid_unknown_fields=True):
    type: str
    count: int
    pitch: float = 0.4


class BrickConfig(msgspec.Struct, forbid_unknown_fields=True):
    id: str
    type: str
    x: float
    y: float
    z: float = 0.5 * BRICK_HEIGHT
    yaw: float = 0.0
    status: str = "dropped"


_D = ArenaLayout()


class ArenaConfig(msgspec.Struct, forbid_unknown_fields=True, kw_only=True):
    seed: int = 0
    max_shift: float = 0.05  # m, per-brick perturbation in the piles
    max_yaw_deg: float = 10.0
    ugv_pile: Place = msgspec.field(default_factory=lambda: Place(*_D.ugv_pile))
    uav_pile: Place = msgspec.field(default_factory=lambda: Place(*_D.uav_pile))
    ugv_marker: Place = msgspec.field(default_factory=lambda: Place(*_D.ugv_marker))
    uav_wall: Place = msgspec.field(default_factory=lambda: Place(*_D.uav_wall))
    distractor_pile: Place = msgspec.field(default_factory=lambda: Place(*_D.distractor_pile))
    pile_jitter_xy: float = _D.pile_jitter_xy
    pile_jitter_yaw_deg: float = _D.pile_jitter_yaw_deg
    ugv_rows: list[RowConfig] = msgspec.field(
        default_factory=lambda: [RowConfig(r.type.value, r.count, r.pitch) for r in _D.ugv_rows]
    )
    uav_rows: list[RowConfig] = msgspec.field(
        default_factory=lambda: [RowConfig(r.type.value, r.count, r.pitch) for r in _D.uav_rows]
    )
    bricks: list[BrickConfig] = msgspec.field(default_factory=list)


def _rows(rows: list[RowConfig], where: str) -> list[PileRow]:
    out = []
    for i, r in enumerate(rows):
        t = brick_type(r.type, f"{where}[{i}].type")
        if r.count < 0 or r.pitch <= 0:
            raise SceneError(f"{where}[{i}]: count must be >= 0 and pitch > 0")
        out.append(PileRow(t, r.count, r.pitch))
    return out


def build_scene(cfg: ArenaConfig, source: str = "<config>") -> Scene:
    """The arena a config describes; SceneError / ConfigError name the file and field."""
    from services.sim.scenes import arena

    layout = ArenaLayout(
        ugv_pile=cfg.ugv_pile.tuple(),
        uav_pile=cfg.uav_pile.tuple(),
        ugv_marker=cfg.ugv_marker.tuple(),
        uav_wall=cfg.uav_wall.tuple(),
        distractor_pile=cfg.distractor_pile.tuple(),
        pile_jitter_xy=cfg.pile_jitter_xy,
        pile_jitter_yaw_deg=cfg.pile_jitter_yaw_deg,
        ugv_rows=_rows(cfg.ugv_rows, f"{source}: arena.ugv_rows"),
        uav_rows=_rows(cfg.uav_rows, f"{source}: arena.uav_rows"),
    )
    try:
        scene = arena(cfg.seed, layout, max_shift=cfg.max_shift, max_yaw_deg=cfg.max_yaw_deg)
    except SceneError as exc:
        raise SceneError(f"{source}: arena: {str(exc).removeprefix('scene: ')}") from None
    for i, b in enumerate(cfg.bricks):
        where = f"{source}: arena.bricks[{i}]"
        t = brick_type(b.type, f"{where}.type")
        if b.status not in BRICK_STATUSES or b.status == "held":
            raise SceneError(f"{where}.status: {b.status!r} is not a resting status")
        scene.bricks.append(SimBrick(b.id, t, pose(b.x, b.y, b.z, b.yaw), b.status))
    try:
        validate(scene, f"{source}: arena")
    except SceneError as exc:
        raise SceneError(str(exc)) from None
    return scene


def load_arena(path: str | Path) -> tuple[ArenaConfig, Scene]:
    """Read `[arena]` from a TOML file and build its scene."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    cfg = arena_config(data.get("arena", {}), str(path))
    return cfg, build_scene(cfg, str(path))


def arena_config(table: dict, source: str) -> ArenaConfig:
    try:
        return msgspec.convert(table, ArenaConfig)
    except msgspec.ValidationError as exc:
        msg = str(exc)
        field = ""
        if " - at `$" in msg:
            msg, _, at = msg.partition(" - at `$")
            field = "." + at.rstrip("`").lstrip(".")
        raise ConfigError(f"{source}: arena{field}: {msg[0].lower()}{msg[1:]}") from None


def read_blueprint(path: str | Path, per_layer: int) -> list[list]:
    """A blueprint in the competition's text form (one line per layer, top layer first, R/G/B
    tokens, `#` comments); returned bottom layer first. Errors name the file and line."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    layers = []
    for n, line in enumerate(text.splitlines(), start=1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        tokens = line.replace(",", " ").split()
        if len(tokens) != per_layer:
            raise ConfigError(
                f"{path}:{n}: expected {per_layer} bricks per layer, got {len(tokens)}"
            )
        layer = []
        for tok in tokens:
            t = brick_type(tok, f"{path}:{n}")
            if t.value == "O":
                raise ConfigError(f"{path}:{n}: orange bricks are implicit, list only R, G, B")
            layer.append(t)
        layers.append(layer)
    if not layers:
        raise ConfigError(f"{path}: no layers")
    return layers[::-1]
