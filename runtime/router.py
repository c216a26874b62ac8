"""`brickwork router`: a zenoh-python session in router mode, one per host."""

from __future__ import annotations

import asyncio
import json
import logging

import zenoh

from .service import install_stop_signals
from .systemd import Notifier

log = logging.getLogger("router")


async def run_router(listen: list[str], connect: list[str]) -> None:
    c = zenoh.Config()
    c.insert_json5("mode", '"router"')
    c.insert_json5("listen/endpoints", json.dumps(listen))
    c.insert_json5("connect/endpoints", json.dumps(connect))
    c.insert_json5("scouting/multicast/enabled", "false")
    stop = asyncio.Event()
    install_stop_signals(stop)
    notifier = Notifier()
    session = await asyncio.to_thread(zenoh.open, c)
    try:
        print(f"ready {' '.join(listen)}", flush=True)
        notifier.ready("router running")
        wd = asyncio.ensure_future(notifier.watchdog())
        await stop.wait()
        wd.cancel()
    finally:
        notifier.stopping()
        session.close()
