"""Service lifecycle: `__init__` does no I/O, `setup()` connects and fails fast, `run()` is the
loop, `shutdown()` always runs. `run_services` drives a set of them inside one node.
"""

from __future__ import annotations

import asyncio
import contextlib
import importlib
import signal
from typing import Any, ClassVar

import msgspec

from .config import RuntimeConfig, ServiceEntry, service_config
from .errors import BrickworkError, ServiceError
from .node import Node
from .systemd import Notifier


class NoConfig(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    pass


class Service:
    """Base class of every service. Subclasses set `name` and `Config` (a msgspec Struct)."""

    name: ClassVar[str] = "service"
    Config: ClassVar[type] = NoConfig

    def __init__(self, node: Node, config: Any) -> None:
        self.node = node
        self.config = config
        self.log = node.log.getChild(self.name) if node.name != self.name else node.log

    async def setup(self) -> None:
        """Connect to what the service needs; raise a BrickworkError with a clear message."""

    async def run(self) -> None:
        """The service's loop. Returning ends the service; default: wait until cancelled."""
        await asyncio.Event().wait()

    async def shutdown(self) -> None:
        """Release resources. Always runs, also when setup failed halfway."""


def load_service_class(entry: ServiceEntry, source: str) -> type[Service]:
    mod_name, _, cls_name = entry.use.partition(":")
    try:
        mod = importlib.import_module(mod_name)
    except ImportError as exc:
        raise ServiceError(
            f"{source}: services.{entry.name}.use: cannot import {mod_name}: {exc}"
        ) from None
    cls = getattr(mod, cls_name, None)
    if not (isinstance(cls, type) and issubclass(cls, Service)):
        raise ServiceError(
            f"{source}: services.{entry.name}.use: {entry.use} is not a Service class"
        )
    return cls


def build_services(node: Node, config: RuntimeConfig, names: list[str]) -> list[Service]:
    out = []
    for name in names:
        entry = config.service(name)
        cls = load_service_class(entry, config.source)
        cfg = service_config(entry, cls.Config, config.source)
        svc = cls(node, cfg)
        out.append(svc)
    return out


async def run_services(
    services: list[Service],
    node: Node,
    stop: asyncio.Event | None = None,
    notifier: Notifier | None = None,
) -> None:
    """Set up every service, announce presence and READY, run until one ends or `stop` is set,
    then shut them all down in reverse order within the configured timeout."""
    stop = stop or asyncio.Event()
    notifier = notifier or Notifier()
    started: list[Service] = []
    timeout = node.config.runtime.shutdown_timeout
    try:
        for svc in services:
            started.append(svc)
            await svc.setup()
            node.declare_presence(svc.name)
        notifier.ready(f"{len(services)} service(s) running")
        runs = [node.spawn(svc.run(), name=f"{svc.name}.run") for svc in services]
        watchdog = node.spawn(notifier.watchdog(), name="watchdog")
        stopper = asyncio.ensure_future(stop.wait())
        done, _ = await asyncio.wait([*runs, stopper], return_when=asyncio.FIRST_COMPLETED)
        for task in runs:
            if task in done and not task.cancelled() and task.exception() is not None:
                exc = task.exception()
                raise exc  # type: ignore[misc]
        stopper.cancel()
        watchdog.cancel()
        for t in runs:
            t.cancel()
        await asyncio.wait([*runs], timeout=timeout / 2)
    finally:
        notifier.stopping()
        for svc in reversed(started):
            node.withdraw_presence(svc.name)
            try:
                await asyncio.wait_for(svc.shutdown(), timeout / 2)
            except TimeoutError:
                node.log.warning(f"{svc.name}: shutdown took longer than {timeout / 2:g} s")
            except Exception as exc:
                node.log.error(f"{svc.name}: shutdown failed: {type(exc).__name__}: {exc}")


def install_stop_signals(stop: asyncio.Event) -> None:
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(sig, stop.set)


async def serve_config(config: RuntimeConfig, names: list[str], node_name: str) -> None:
    """Open one node for this process and run the named services until SIGTERM/SIGINT."""
    stop = asyncio.Event()
    install_stop_signals(stop)
    async with Node.open(config, name=node_name) as node:
        services = build_services(node, config, names)
        await run_services(services, node, stop)


def main_for(config: RuntimeConfig, names: list[str], node_name: str) -> int:
    """Entry for a process hosting services. Returns the exit code; never raises to the user."""
    try:
        asyncio.run(serve_config(config, names, node_name))
    except BrickworkError as exc:
        import sys

        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    return 0
