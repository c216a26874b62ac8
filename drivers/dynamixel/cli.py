"""`brickwork peer dynamixel`: a Protocol 2.0 servo bus on a pty, for a person at a desk.

Point dynamixel-sdk (or the driver) at the printed path:
    brickwork peer dynamixel                       # the UGV's seven servos
    brickwork peer dynamixel --servos 1-4:H54-200-S500-R,5:L42-10-S300-R --link /tmp/ttyDXL
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from pathlib import Path
from typing import Annotated

import typer

from drivers.dynamixel import control_table as ct
from drivers.dynamixel.emulator import EmulatedBus

DEFAULT_SERVOS = "1-4:H54-200-S500-R,5-7:L42-10-S300-R"


def parse_servos(spec: str) -> list[tuple[int, ct.Model]]:
    """`1-4:H54-200-S500-R,5:L42-10-S300-R` -> [(1, H54), ..., (5, L42)]; ValueError says why."""
    out: dict[int, ct.Model] = {}
    for item in filter(None, (s.strip() for s in spec.split(","))):
        ids, sep, name = item.partition(":")
        if not sep:
            raise ValueError(f"--servos: {item!r} is not ID:MODEL (e.g. 1-4:H54-200-S500-R)")
        model = ct.MODELS_BY_NAME.get(name.strip())
        if model is None:
            known = ", ".join(ct.MODELS_BY_NAME)
            raise ValueError(f"--servos: unknown model {name.strip()!r} (known: {known})")
        lo, _, hi = ids.partition("-")
        try:
            first, last = int(lo), int(hi or lo)
        except ValueError:
            raise ValueError(f"--servos: {ids!r} is not an ID or ID range") from None
        if not 0 <= first <= last <= 252:
            raise ValueError(f"--servos: IDs {ids!r} outside 0..252")
        for i in range(first, last + 1):
            if i in out:
                raise ValueError(f"--servos: ID {i} given twice")
            out[i] = model
    if not out:
        raise ValueError("--servos: no servos given")
    return sorted(out.items())


def register(app: typer.Typer) -> None:
    @app.command("dynamixel")
    def dynamixel(
        servos: Annotated[
            str, typer.Option(help="ID:MODEL list, ID ranges allowed.", show_default=True)
        ] = DEFAULT_SERVOS,
        link: Annotated[
            Path | None, typer.Option(help="Also make this symlink to the pty (a stable name).")
        ] = None,
        time_scale: Annotated[
            float, typer.Option(help="Servo motion speed-up (simulation).")
        ] = 1.0,
    ) -> None:
        """Emulate a Dynamixel Protocol 2.0 bus on a pty; prints `ready <pty path>`."""
        try:
            table = parse_servos(servos)
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            raise typer.Exit(2) from None
        if not time_scale > 0:
            print(f"error: --time-scale must be > 0, got {time_scale}", file=sys.stderr)
            raise typer.Exit(2)
        stop = threading.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
        with EmulatedBus(table, time_scale=time_scale) as bus:
            if link is not None:
                try:
                    if link.is_symlink():
                        link.unlink()
                    os.symlink(bus.path, link)
                except OSError as e:
                    print(f"error: --link {link}: {e.strerror}", file=sys.stderr)
                    raise typer.Exit(1) from None
            print(f"ready {bus.path}", flush=True)
            try:
                while not stop.wait(0.5):
                    pass
            finally:
                if link is not None and link.is_symlink():
                    link.unlink()


if __name__ == "__main__":
    _app = typer.Typer(add_completion=False)
    register(_app)
    _app()
