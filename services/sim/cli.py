"""`brickwork sim`: run the simulated world, or render what its sensors see as pictures.

brickwork sim                                   # the world service (defaults), until Ctrl-C
brickwork sim -c configs/sim/world.toml
brickwork sim map --seed 3 --out arena.png      # top-down map of the arena
brickwork sim render --view uav_pile --height 3 --out pile.png --depth pile_depth.png
brickwork sim scan --target pile --out scan.png --npy scan.npy
brickwork sim mission --time-limit 600         # the full mission -> out/sim/mission.json
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from runtime.errors import BrickworkError

VIEWS = ("uav_pile", "uav_wall", "ugv_wall", "ugv_pile")


def _fail(msg: str, code: int = 2) -> typer.Exit:
    print(f"error: {msg}", file=sys.stderr)
    return typer.Exit(code)


def _world_config(config: Path | None, rate: float | None, seed: int | None):
    from runtime.config import RuntimeConfig, RuntimeSection, ServiceEntry, load_config

    if config is not None:
        cfg = load_config(config)
        if "world" not in cfg.services:
            raise _fail(f"{config}: no [services.world] table")
    else:
        cfg = RuntimeConfig(
            runtime=RuntimeSection(robot="sim"),
            services={"world": ServiceEntry(name="world", use="services.sim.service:WorldService")},
            source="<brickwork sim defaults>",
        )
    fields = cfg.services["world"].fields
    if rate is not None:
        fields["rate"] = rate
    if seed is not None:
        fields["seed"] = seed
    return cfg


def _view(view: str, seed: int, height: float):
    import numpy as np

    from services.sim import scenes
    from services.sim.geometry import look_at

    if view == "uav_pile":
        return scenes.uav_pile_view(seed, height)
    if view == "uav_wall":
        return scenes.uav_wall_view(seed)
    if view == "ugv_wall":
        s = scenes.ugv_wall_scene(seed, n_built=20)
        M = s.ugv_marker_pose
        eye = (M @ np.array([2.5, 3.0, 2.0, 1.0]))[:3]
        return s, look_at(eye, (M @ np.array([1.5, 0.3, 0.0, 1.0]))[:3])
    s = scenes.ugv_pile_scene(seed)
    eye = (s.ugv_pile_pose @ np.array([0.0, -4.5, 2.2, 1.0]))[:3]
    return s, look_at(eye, s.ugv_pile_pose[:3, 3])


def register(app: typer.Typer) -> None:
    sim = typer.Typer(
        help="The simulated arena: run the world service, or render its sensors to pictures.",
        invoke_without_command=True,
    )
    app.add_typer(sim, name="sim")
    _mission(sim)

    @sim.callback()
    def world(
        ctx: typer.Context,
        config: Annotated[
            Path | None,
            typer.Option("--config", "-c", help="TOML config with a services.world table."),
        ] = None,
        rate: Annotated[
            float | None, typer.Option(help="Real-time factor (0 = as fast as possible).")
        ] = None,
        seed: Annotated[int | None, typer.Option(help="Arena seed.")] = None,
    ) -> None:
        """Without a sub-command: run the world service (clock, ground truth, peer RPCs)."""
        if ctx.invoked_subcommand is not None:
            return
        from runtime.log import setup_logging
        from runtime.service import main_for

        try:
            cfg = _world_config(config, rate, seed)
        except BrickworkError as e:
            raise _fail(str(e), e.exit_code) from None
        setup_logging(cfg.runtime.log_level)
        raise typer.Exit(main_for(cfg, ["world"], "world"))

    @sim.command("map")
    def map_cmd(
        out: Annotated[Path, typer.Option(help="PNG to write.")] = Path("arena.png"),
        seed: int = 0,
        arena: Annotated[Path | None, typer.Option(help="Arena config (.toml).")] = None,
    ) -> None:
        """A top-down map of the arena with every brick, the marker, the W wall and the slots."""
        from services.sim.pictures import arena_map, write_png

        try:
            scene = _load_scene(arena, seed)
            write_png(out, arena_map(scene))
        except (BrickworkError, OSError) as e:
            raise _fail(str(e), getattr(e, "exit_code", 1)) from None
        print(f"wrote {out}")

    @sim.command("render")
    def render_cmd(
        view: Annotated[str, typer.Option(help=f"One of {', '.join(VIEWS)}.")] = "uav_pile",
        seed: int = 0,
        height: Annotated[float, typer.Option(help="Camera height for uav_pile, m.")] = 3.0,
        out: Annotated[Path, typer.Option(help="RGB PNG to write.")] = Path("view.png"),
        depth: Annotated[
            Path | None, typer.Option(help="Also write depth as a colour PNG.")
        ] = None,
        overexposure: float = 0.0,
    ) -> None:
        """Render one 1280 x 720 RGB-D frame of a generated scene to PNG."""
        from services.sim.camera import Intrinsics, render_rgbd
        from services.sim.pictures import depth_colour, write_png

        if view not in VIEWS:
            raise _fail(f"--view: {view!r} is not one of {', '.join(VIEWS)}")
        try:
            scene, T = _view(view, seed, height)
            rgb, d = render_rgbd(scene, T, Intrinsics(), seed=seed, overexposure=overexposure)
            write_png(out, rgb)
            if depth is not None:
                write_png(depth, depth_colour(d))
        except (BrickworkError, OSError) as e:
            raise _fail(str(e), getattr(e, "exit_code", 1)) from None
        print(f"wrote {out}" + (f" and {depth}" if depth else ""))

    @sim.command("scan")
    def scan_cmd(
        target: Annotated[str, typer.Option(help="'pile' or 'wall'.")] = "pile",
        seed: int = 0,
        out: Annotated[Path, typer.Option(help="Top-down PNG of the returns.")] = Path("scan.png"),
        npy: Annotated[
            Path | None, typer.Option(help="Also save (N, 5) x y z intensity ring, sensor frame.")
        ] = None,
    ) -> None:
        """One VLP-16 revolution from the wrist scan pose, as a picture (and points)."""
        import numpy as np

        from services.sim import scenes
        from services.sim.lidar import Vlp16Sim
        from services.sim.pictures import scan_map, write_png

        if target not in ("pile", "wall"):
            raise _fail(f"--target: {target!r} is not 'pile' or 'wall'")
        scene = scenes.ugv_pile_scene(seed) if target == "pile" else scenes.ugv_wall_scene(seed)
        T = scenes.ugv_scan_pose(scene, target)
        pts = Vlp16Sim(scene, seed=seed).points(T)
        world_xyz = pts[:, :3] @ T[:3, :3].T + T[:3, 3]
        try:
            write_png(out, scan_map(scene, world_xyz, T))
            if npy is not None:
                np.save(npy, pts)
        except OSError as e:
            raise _fail(str(e), 1) from None
        print(f"wrote {out}: {len(pts)} returns")


MISSION_CONFIG = Path(__file__).resolve().parents[2] / "configs" / "sim" / "mission_full.toml"


def _mission(app: typer.Typer) -> None:
    @app.command("mission")
    def mission_cmd(
        config: Annotated[
            Path, typer.Option("--config", "-c", help="The mission stack's config.")
        ] = MISSION_CONFIG,
        out: Annotated[Path, typer.Option(help="Folder for mission.json, timelines, logs.")] = Path(
            "out/sim"
        ),
        time_limit: Annotated[
            float, typer.Option("--time-limit", help="Stop after this many sim seconds.")
        ] = 600.0,
        startup_timeout: Annotated[
            float, typer.Option("--startup-timeout", help="Wall s to wait for the sim clock.")
        ] = 120.0,
        robots: Annotated[
            str, typer.Option("--robots", help="Whose machines run: ugv,uav (default), ugv, uav.")
        ] = "ugv,uav",
    ) -> None:
        """The full simulated mission: router + stack + both machines, until both are done."""
        from services.sim.mission_config import parse_robots
        from services.sim.mission_run import run_mission

        try:
            code = run_mission(config, out, time_limit, startup_timeout,
                               robots=parse_robots(robots))  # fmt: skip
        except (BrickworkError, OSError) as e:
            raise _fail(str(e), getattr(e, "exit_code", 1)) from None
        raise typer.Exit(code)


def _load_scene(arena: Path | None, seed: int):
    from services.sim import scenes
    from services.sim.config import load_arena

    if arena is not None:
        return load_arena(arena)[1]
    return scenes.arena(seed)
