"""`brickwork peer vlp16`: a simulated VLP-16 sending data packets to a UDP port.

brickwork peer vlp16 --to 127.0.0.1:2368                  # the UGV pile, 10 Hz
brickwork peer vlp16 --to 127.0.0.1:2368 --scene wall     # the partly built wall
brickwork peer vlp16 --scene configs/sim/arena.toml --target pile
"""

from __future__ import annotations

import signal
import sys
import threading
from pathlib import Path
from typing import Annotated

import typer

from runtime.errors import BrickworkError


def _scene(scene: str, target: str | None, seed: int):
    from services.sim import scenes
    from services.sim.config import load_arena

    if scene == "pile":
        s = scenes.ugv_pile_scene(seed)
        return s, scenes.ugv_scan_pose(s, target or "pile")
    if scene == "wall":
        s = scenes.ugv_wall_scene(seed)
        return s, scenes.ugv_scan_pose(s, target or "wall")
    path = Path(scene)
    if path.suffix != ".toml":
        raise ValueError(f"--scene: {scene!r} is not 'pile', 'wall' or an arena .toml file")
    _, s = load_arena(path)
    return s, scenes.ugv_scan_pose(s, target or "pile")


def register(app: typer.Typer) -> None:
    @app.command("vlp16")
    def vlp16(
        to: Annotated[str, typer.Option(help="HOST:PORT to send data packets to.")] = (
            "127.0.0.1:2368"
        ),
        scene: Annotated[
            str, typer.Option(help="'pile', 'wall', or an arena config (.toml).")
        ] = "pile",
        target: Annotated[
            str | None, typer.Option(help="Scan pose beside the 'pile' or the 'wall'.")
        ] = None,
        seed: Annotated[int, typer.Option(help="Scene and noise seed.")] = 0,
        noise: Annotated[float, typer.Option(help="Range noise sigma, m.")] = 0.03,
        rate: Annotated[float, typer.Option(help="Revolutions per second.")] = 10.0,
        revolutions: Annotated[int, typer.Option(help="Stop after this many (0 = run on).")] = 0,
        bind: Annotated[str | None, typer.Option(help="Source address to send from.")] = None,
    ) -> None:
        """Stream simulated VLP-16 packets until SIGINT/SIGTERM; prints `ready <HOST:PORT>`."""
        from services.sim.lidar import Vlp16Sim
        from services.sim.vlp16_peer import Vlp16Emitter, parse_endpoint

        try:
            dest = parse_endpoint(to)
            if target not in (None, "pile", "wall"):
                raise ValueError(f"--target: {target!r} is not 'pile' or 'wall'")
            sc, T = _scene(scene, target, seed)
            sim = Vlp16Sim(sc, noise_sigma=noise, seed=seed)
            emitter = Vlp16Emitter(sim, lambda: T, dest, rate_hz=rate, bind=bind)
        except (ValueError, OSError) as e:
            print(f"error: {e}", file=sys.stderr)
            raise typer.Exit(2) from None
        except BrickworkError as e:
            print(f"error: {e}", file=sys.stderr)
            raise typer.Exit(e.exit_code) from None
        stop = threading.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
        print(f"ready {dest[0]}:{dest[1]}", flush=True)
        try:
            emitter.run(stop, revolutions)
        except OSError as e:
            print(f"error: sending to {dest[0]}:{dest[1]}: {e}", file=sys.stderr)
            raise typer.Exit(1) from None
