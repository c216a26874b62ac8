"""Entry point of the fake UR controller process (`python -m drivers.ur.fake_main --host H`).

Prints `ready <host>` once every port accepts connections; runs until SIGINT/SIGTERM.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

from drivers.ur.fake_controller import FakeController


def serve(
    host: str,
    time_scale: float = 1.0,
    unlock_delay: float = 5.0,
    contact_input: int = 0,
    ready: Callable[[str], None] | None = None,
) -> None:
    """Run a fake controller until KeyboardInterrupt (the `brickwork peer ur` body)."""
    fake = FakeController(
        host, time_scale=time_scale, unlock_delay=unlock_delay, contact_input=contact_input
    )
    fake.start()
    if ready is not None:
        ready(host)
    try:
        while not fake.wait(0.5):
            pass
    finally:
        fake.stop()


def main(argv: list[str] | None = None) -> int:
    """What `brickwork peer ur` and FakeUrProcess run."""
    import argparse
    import signal

    ap = argparse.ArgumentParser(prog="brickwork peer ur")
    ap.add_argument("--host", required=True)
    ap.add_argument("--time-scale", type=float, default=1.0)
    ap.add_argument("--unlock-delay", type=float, default=5.0)
    ap.add_argument("--contact-input", type=int, default=0)
    a = ap.parse_args(argv)

    def _term(*_: object) -> None:
        raise KeyboardInterrupt

    # Both, explicitly: a peer started in the background may inherit SIGINT as ignored.
    signal.signal(signal.SIGTERM, _term)
    signal.signal(signal.SIGINT, _term)
    try:
        serve(
            a.host,
            a.time_scale,
            a.unlock_delay,
            a.contact_input,
            ready=lambda h: print(f"ready {h}", flush=True),
        )
    except OSError as e:
        print(f"error: fake UR controller on {a.host}: {e.strerror or e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
