"""Arena configs from TOML: the shipped examples load, bad ones get a one-line error."""

from __future__ import annotations

from pathlib import Path

import pytest

from runtime.errors import ConfigError
from services.sim.config import load_arena
from services.sim.world import SceneError

pytestmark = pytest.mark.timeout(60)

CONFIGS = Path(__file__).resolve().parents[2] / "configs" / "sim"


@pytest.mark.parametrize("name", ["arena.toml", "lost_brick.toml"])
def test_shipped_arena_configs_build_valid_scenes(name):
    cfg, scene = load_arena(CONFIGS / name)
    assert sum(b.id.startswith("ugv-") for b in scene.bricks) == 45
    assert sum(b.id.startswith("uav-") for b in scene.bricks) == 46


def test_the_default_file_is_the_default_arena():
    from services.sim.scenes import arena

    _, scene = load_arena(CONFIGS / "arena.toml")
    ref = arena(0)
    assert [b.id for b in scene.bricks] == [b.id for b in ref.bricks]
    assert all((a.pose == b.pose).all() for a, b in zip(scene.bricks, ref.bricks, strict=True))


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "arena.toml"
    p.write_text(text)
    return p


def test_unknown_brick_type_names_the_file_and_field(tmp_path):
    p = write(tmp_path, '[arena]\nugv_rows = [{ type = "X", count = 3 }]\n')
    with pytest.raises(
        SceneError,
        match=r"arena.toml: arena.ugv_rows\[0\].type: unknown brick type 'X' \(expected one of R, G, B, O\)",
    ):
        load_arena(p)


def test_a_pile_outside_the_arena_is_refused(tmp_path):
    p = write(tmp_path, "[arena]\nugv_pile = { x = 19.0, y = 0.0 }\npile_jitter_xy = 0.0\n")
    with pytest.raises(
        SceneError,
        match=r"arena.toml: arena: brick ugv-\w-\d\d at .* lies outside the 40 x 50 m arena",
    ):
        load_arena(p)


def test_overlapping_bricks_are_refused(tmp_path):
    p = write(
        tmp_path,
        '[arena]\n[[arena.bricks]]\nid = "a"\ntype = "R"\nx = 0.0\ny = 5.0\n'
        '[[arena.bricks]]\nid = "b"\ntype = "green"\nx = 0.2\ny = 5.05\n',
    )
    with pytest.raises(SceneError, match="arena.toml: arena: bricks a and b overlap"):
        load_arena(p)


def test_wrong_field_types_and_unknown_fields_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match=r"arena.ugv_pile.x: expected `float`, got `str`"):
        load_arena(write(tmp_path, '[arena]\nugv_pile = { x = "far", y = 0.0 }\n'))
    with pytest.raises(ConfigError, match=r"arena: object contains unknown field `colour`"):
        load_arena(write(tmp_path, '[arena]\ncolour = "red"\n'))
    with pytest.raises(ConfigError, match="no such file"):
        load_arena(tmp_path / "missing.toml")


def test_a_pile_on_top_of_the_uav_wall_is_refused(tmp_path):
    p = write(
        tmp_path,
        "[arena]\npile_jitter_xy = 0.0\npile_jitter_yaw_deg = 0.0\n"
        "uav_pile = { x = 8.0, y = 12.0 }\nuav_wall = { x = 8.0, y = 12.0 }\n",
    )
    with pytest.raises(
        SceneError, match=r"arena.toml: arena: brick uav-\w-\d\d overlaps uav-wall-\d"
    ):
        load_arena(p)


def test_the_world_scores_against_a_blueprint_file(tmp_path):
    from services.sim.service import WorldServiceConfig, build_world

    bp = tmp_path / "ugv.txt"
    bp.write_text("# top layer first\nB G G R R R R\nR R R R G G B\n")
    world = build_world(WorldServiceConfig(ugv_blueprint=str(bp)))
    ugv = [s for s in world.scene.slots if s[0].startswith("ugv-")]
    assert len(ugv) == 2 * (7 + 2)
    bottom = [t.value for sid, t, _ in ugv if sid.startswith("ugv-L0-") and "-O" not in sid]
    assert bottom == list("RRRRGGB")
    bp.write_text("R R R R G G\n")
    with pytest.raises(ConfigError, match=r"ugv.txt:1: expected 7 bricks per layer, got 6"):
        build_world(WorldServiceConfig(ugv_blueprint=str(bp)))
    bp.write_text("R R R R G G X\n")
    with pytest.raises(SceneError, match=r"ugv.txt:1: unknown brick type 'X'"):
        build_world(WorldServiceConfig(ugv_blueprint=str(bp)))
