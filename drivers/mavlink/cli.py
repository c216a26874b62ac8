"""`brickwork peer autopilot`: run the autopilot peer by hand or from a test.

Prints `ready <endpoint>` once heartbeats go out, then one JSON line per event. Reads JSON
control lines on stdin (fault injection): {"cmd": "link", "up": false}, {"cmd": "wind",
"accel": [n, e, d], "duration": s}, {"cmd": "refuse_mode", "modes": ["HOLD"]},
{"cmd": "bricks", "patches": [[id, north, east, top]]}, {"cmd": "stats"}, {"cmd": "quit"}.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import signal
import sys
import threading
from typing import Any

import typer

from runtime import BrickworkError


def _parse_triplet(text: str, what: str) -> tuple[float, float, float]:
    try:
        a, b, c = (float(x) for x in text.split(","))
    except ValueError:
        raise typer.BadParameter(
            f"{what}: expected three comma-separated numbers, got {text!r}"
        ) from None
    return a, b, c


def _emit(event: dict[str, Any]) -> None:
    sys.stdout.write(json.dumps(event) + "\n")
    sys.stdout.flush()


async def serve(
    url: str,
    wind: float,
    seed: int,
    time_scale: float,
    home: tuple[float, float, float],
    quiet_mavsdk: bool = True,
) -> None:
    from mavsdk.logging import log_subscribe

    from .autopilot import AutopilotPeer, PeerOptions

    def to_stderr(level: int, msg: str, file: str | None, line: int) -> bool:
        if level >= 2:  # warnings and errors
            sys.stderr.write(f"mavsdk: {msg}\n")
        return True  # MAVSDK's own log goes to stdout otherwise and would garble our lines

    if quiet_mavsdk:
        log_subscribe(to_stderr)
    peer = AutopilotPeer(
        PeerOptions(url=url, wind_sigma=wind, wind_seed=seed, time_scale=time_scale, home=home),
        _emit,
    )
    await peer.start()
    print(f"ready {url}", flush=True)
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, peer.stop)

    def read_stdin() -> None:
        for line in sys.stdin:
            line = line.strip()
            if not line:
                continue
            try:
                cmd = json.loads(line)
                if not isinstance(cmd, dict):
                    raise ValueError
            except ValueError:
                loop.call_soon_threadsafe(
                    _emit, {"event": "error", "message": f"not a JSON object: {line[:60]}"}
                )
                continue
            loop.call_soon_threadsafe(lambda c=cmd: _emit(peer.control(c)))

    threading.Thread(target=read_stdin, name="peer-stdin", daemon=True).start()
    try:
        await peer.wait_closed()
    finally:
        await peer.close()


def register(app: typer.Typer) -> None:
    @app.command("autopilot")
    def autopilot(
        mavlink: str = typer.Option(
            "udpout://127.0.0.40:14600", help="udpout://HOST:PORT or udpin://HOST:PORT"
        ),
        wind: float = typer.Option(0.0, help="gust strength: std of the gust acceleration, m/s^2"),
        seed: int = typer.Option(0, help="seed of the gusts"),
        time_scale: float = typer.Option(1.0, help="sim seconds per wall second"),
        home: str = typer.Option("24.4190,54.4350,5.0", help="home lat,lon,amsl"),
    ) -> None:
        """Run a simulated autopilot (MAVSDK server components) on one MAVLink link."""
        home_t = _parse_triplet(home, "--home")
        if wind < 0 or time_scale <= 0:
            print("error: --wind must be >= 0 and --time-scale > 0", file=sys.stderr)
            raise typer.Exit(2)
        try:
            with contextlib.suppress(KeyboardInterrupt):
                asyncio.run(serve(mavlink, wind, seed, time_scale, home_t))
        except BrickworkError as e:
            print(f"error: {e}", file=sys.stderr)
            raise typer.Exit(e.exit_code) from None
        except TimeoutError:
            print(
                f"error: autopilot on {mavlink}: no heartbeat went out within 5 s", file=sys.stderr
            )
            raise typer.Exit(1) from None


def main() -> None:  # `python -m drivers.mavlink.cli` for tests and by hand
    app = typer.Typer(add_completion=False)
    register(app)

    @app.callback()
    def _root() -> None:
        pass

    app()


if __name__ == "__main__":
    main()
