"""`brickwork demo`: every stage of the project on simulated data, one picture per stage.

The live simulated mission is `brickwork sim mission` (what `make sim` runs: both machines
driving the real services over simulated actuators; it does not finish a whole mission yet,
see the README's Known gaps). This runs every stage, on simulated data with ground truth, and writes a picture per stage: the arena, the UGV build
plan, UGV LiDAR brick perception, UAV camera brick detection, tracking and wall localisation,
and both mission machines finishing their missions through kill -9 style crashes without
losing a brick.
"""

from __future__ import annotations

import asyncio
import tempfile
import time
from pathlib import Path
from typing import Annotated, Any

import typer

BLUEPRINT = Path(__file__).resolve().parent.parent / "configs" / "blueprints" / "ugv_example.txt"


def _say(msg: str) -> None:
    typer.echo(msg)


def stage_arena(out: Path, seed: int) -> None:
    from services.sim.pictures import arena_map, write_png
    from services.sim.scenes import arena

    scene = arena(seed)
    write_png(out / "1_arena.png", arena_map(scene))
    _say(f"  arena: {len(scene.bricks)} bricks, UGV and UAV piles, L marker, W wall -> 1_arena.png")


def stage_plan(out: Path, blueprint: Path) -> None:
    from services.planning.blueprint import load_blueprint
    from services.planning.plan import plan_wall
    from services.planning.render import render_plan, write_png

    t = time.perf_counter()
    plan = plan_wall(load_blueprint(blueprint))
    ms = (time.perf_counter() - t) * 1e3
    write_png(render_plan(plan), str(out / "2_build_plan.png"))
    stands = ", ".join(f"{s.x:.2f}" for s in plan.build.stands)
    _say(
        f"  build order for {blueprint.name}: {len(plan.build.stands)} stands at x = {stands} m, "
        f"path {plan.build.distance:.2f} m, {plan.storage.moves} compartment moves "
        f"({ms:.1f} ms) -> 2_build_plan.png"
    )


def stage_ugv_perception(out: Path, seed: int) -> None:
    """A nodding sweep of the wrist VLP-16 over the UGV pile, perceived from the nominal layout
    placed off by 0.2 m and 5 deg: what the mission's `perceive_pile` does."""
    import cv2
    import numpy as np

    from services.sim.geometry import rot_x
    from services.sim.layout import ArenaLayout, pile_slots
    from services.sim.lidar import Vlp16Sim
    from services.sim.scenes import ugv_pile_scene, ugv_scan_pose
    from services.ugv_perception import pictures as pic
    from services.ugv_perception.model import BrickGuess, Scan, WorldGuess, pose_xyyaw, wrap, yaw_of
    from services.ugv_perception.pipeline import perceive

    scene = ugv_pile_scene(seed)
    lidar = Vlp16Sim(scene, noise_sigma=0.03, seed=seed)
    T0 = ugv_scan_pose(scene, "pile")
    scans = []
    for tilt in np.linspace(-25.0, 25.0, 30):  # the wrist nods the scanner
        T = T0.copy()
        T[:3, :3] = T0[:3, :3] @ rot_x(np.deg2rad(tilt))
        scans.append(Scan.from_sensor(lidar.points(T), T))
    scan = Scan.concat(scans)
    layout, counters, bricks = ArenaLayout(), {}, []
    for t, T in pile_slots(layout.ugv_rows, layout.row_gap):
        k = counters.get(t, 0)
        counters[t] = k + 1
        bricks.append(BrickGuess(f"ugv-{t.value}-{k:02d}", t, T))
    guess = WorldGuess(
        "pile", scene.ugv_pile_pose @ pose_xyyaw(0.2, -0.1, 0.0, np.deg2rad(5)), bricks
    )
    t = time.perf_counter()
    res = perceive(scan, guess)
    secs = time.perf_counter() - t
    if not res.found:
        _say(f"  UGV LiDAR perception: pile not found ({res.reason})")
        return
    conf = [b for b in res.bricks if b.confidence >= 0.5]
    errs = []
    for b in conf:
        g = scene.brick(b.id).pose
        errs.append(
            (
                np.linalg.norm(b.pose_base[:3, 3] - g[:3, 3]) * 100,
                abs(np.degrees(wrap(yaw_of(b.pose_base) - yaw_of(g)))),
            )
        )
    final = np.stack([b.pose_base for b in res.bricks])
    img = pic.alignment_picture(
        scan.points,
        guess.sizes(),
        guess.brick_poses(res.rough_pose),
        final,
        np.array([b.confidence for b in res.bricks]),
        "per-brick optimisation",
    )
    cv2.imwrite(str(out / "3_ugv_bricks.png"), img)
    err = (
        f"mean error {np.mean([e[0] for e in errs]):.2f} cm / {np.mean([e[1] for e in errs]):.2f} deg"
        if errs
        else "no confident brick"
    )
    _say(
        f"  UGV LiDAR perception: {len(res.bricks)} bricks aligned in {secs:.1f} s, {len(conf)} with "
        f"confidence >= 0.5, {err} -> 3_ugv_bricks.png"
    )


def stage_uav_perception(out: Path, seed: int) -> None:
    import cv2
    import numpy as np

    from services.sim.camera import Intrinsics, render
    from services.sim.layout import ArenaLayout
    from services.sim.scenes import uav_pile_view, uav_wall_view
    from services.uav_perception import draw
    from services.uav_perception.camera import CameraModel
    from services.uav_perception.pipeline import BrickPipeline, PipelineParams
    from services.uav_perception.wall import localise_wall
    from services.uav_perception.wall_lines import DepthView

    K = Intrinsics()
    cam = CameraModel(K.width, K.height, K.fx, K.fy, K.cx, K.cy)
    scene, T = uav_pile_view(seed, 4.0)
    frame = render(scene, T, K, seed=seed)
    up = T[:3, :3].T @ np.array([0.0, 0.0, 1.0])
    res = BrickPipeline(cam, PipelineParams(use_marker=False)).process(frame.rgb, frame.depth, up)
    cv2.imwrite(str(out / "4_uav_bricks.png"), draw.draw_detections(frame.rgb, res, cam))
    colours = {}
    for d in res.detections:
        colours[str(d.type)] = colours.get(str(d.type), 0) + 1
    scene_w, Tw = uav_wall_view(seed)
    fw = render(scene_w, Tw, K, seed=seed)
    est = localise_wall([DepthView(fw.depth, cam, Tw)], ArenaLayout().uav_wall, scene_w.geofence)
    cv2.imwrite(
        str(out / "5_uav_wall.png"), draw.draw_wall(est, scene_w.uav_wall_segments, Tw[:2, 3])
    )
    wall = "found" if getattr(est, "found", est is not None) else "not found"
    _say(
        f"  UAV camera: {len(res.detections)} bricks detected at 4 m ({colours}); "
        f"W wall {wall} -> 4_uav_bricks.png, 5_uav_wall.png"
    )


async def _mission(robot: str, seed: int, kills: int, work: Path) -> dict[str, Any]:
    import random

    from fsm.testbed.inproc import check, make_world, run_life

    world = make_world(robot, seed)
    db = work / f"{robot}.db"
    rng = random.Random(seed)
    lives = 0
    while True:
        lives += 1
        kill_after = rng.randint(3, 40) if lives <= kills else 0
        final, _machine = await run_life(robot, world, db, kill_after=kill_after)
        if final != "killed":
            break
    result = check(world, db, robot)
    result.update(final=final, lives=lives)
    return result


def stage_missions(out: Path, seed: int, kills: int) -> None:
    from fsm import diagram
    from fsm.store import read_transitions
    from fsm.uav import UavMachine
    from fsm.ugv import UgvMachine

    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for robot in ("ugv", "uav"):
            r = asyncio.run(_mission(robot, seed, kills, work))
            png = out / f"6_{robot}_timeline.png"
            rows = diagram.store_rows(read_transitions(work / f"{robot}.db", robot))
            diagram.timeline_png(UgvMachine if robot == "ugv" else UavMachine, rows, png)
            lost, dup, twice = r["bricks_lost"], r["bricks_duplicated"], r["bricks_placed_twice"]
            _say(
                f"  {robot.upper()} mission machine: finished in state {r['final']!r} after "
                f"{r['lives'] - 1} crashes; bricks lost {lost}, duplicated {dup}, placed twice "
                f"{twice}; wall complete: {r['wall_complete']} -> {png.name}"
            )


def register(app: typer.Typer) -> None:
    @app.command("demo")
    def demo(
        out: Annotated[Path, typer.Option("--out", "-o", help="Folder for the pictures.")] = Path(
            "out/sim"
        ),
        seed: Annotated[int, typer.Option(help="Scene seed.")] = 2020,
        kills: Annotated[int, typer.Option(help="Crashes injected per mission.")] = 5,
        blueprint: Annotated[Path, typer.Option(help="UGV blueprint.")] = BLUEPRINT,
    ) -> None:
        """Every stage on simulated data with ground truth, a picture per stage."""
        out.mkdir(parents=True, exist_ok=True)
        _say(
            "brickwork demo: every stage on simulated data with ground truth (the live mission is "
            f"`brickwork sim mission`, what `make sim` runs).\nPictures go to {out}/."
        )
        stages = [
            ("arena", lambda: stage_arena(out, seed)),
            ("planning", lambda: stage_plan(out, blueprint)),
            ("UGV perception", lambda: stage_ugv_perception(out, seed)),
            ("UAV perception", lambda: stage_uav_perception(out, seed)),
            ("mission machines", lambda: stage_missions(out, seed, kills)),
        ]
        for i, (name, run) in enumerate(stages, 1):
            _say(f"[{i}/{len(stages)}] {name} ...")
            run()
        _say("done.")
