"""`brickwork up`: run the services a config lists, in this process by default; a service with
`process = "own"` gets its own process, started with `spawn` (never fork after zenoh.open)."""

from __future__ import annotations

import asyncio
import multiprocessing as mp
from pathlib import Path

from .config import RuntimeConfig, load_config
from .errors import BrickworkError
from .log import setup_logging
from .node import Node
from .service import build_services, install_stop_signals, run_services


def _child(config_path: str, name: str) -> None:
    import sys

    from .service import main_for

    try:
        config = load_config(config_path)
        setup_logging(config.runtime.log_level)
        sys.exit(main_for(config, [name], name))
    except BrickworkError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(exc.exit_code)


async def up(config: RuntimeConfig, config_path: str | Path) -> None:
    shared = [n for n, e in config.services.items() if e.process == "shared"]
    own = [n for n, e in config.services.items() if e.process == "own"]
    ctx = mp.get_context("spawn")
    children = []
    for name in own:
        p = ctx.Process(target=_child, args=(str(config_path), name), name=f"brickwork-{name}")
        p.start()
        children.append(p)
    stop = asyncio.Event()
    install_stop_signals(stop)
    try:
        async with Node.open(config, name="up") as node:
            services = build_services(node, config, shared)
            if services:
                await run_services(services, node, stop)
            else:
                await _wait_children(children, stop)
    finally:
        for p in children:
            if p.is_alive():
                p.terminate()  # SIGTERM: each child shuts down cleanly
        for p in children:
            await asyncio.to_thread(p.join, config.runtime.shutdown_timeout + 1.0)
            if p.is_alive():
                p.kill()


async def _wait_children(children: list, stop: asyncio.Event) -> None:
    while not stop.is_set() and any(p.is_alive() for p in children):
        try:
            await asyncio.wait_for(stop.wait(), 0.2)
        except TimeoutError:
            pass
