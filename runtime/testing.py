"""Helpers for tests over real Zenoh sessions on loopback (no mocks)."""

from __future__ import annotations

import asyncio
import contextlib
import socket
from collections.abc import AsyncIterator
from typing import Any

from .config import RuntimeConfig, RuntimeSection, ZenohSection
from .node import Node
from .service import Service


def free_tcp_port(host: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def free_tcp_endpoint(host: str = "127.0.0.1") -> str:
    return f"tcp/{host}:{free_tcp_port(host)}"


def loopback_config(
    listen: list[str] | None = None, connect: list[str] | None = None, **runtime: Any
) -> RuntimeConfig:
    """A peer config on loopback: listen where told (or an ephemeral port), connect where told."""
    return RuntimeConfig(
        runtime=RuntimeSection(**runtime),
        zenoh=ZenohSection(
            listen=listen if listen is not None else ["tcp/127.0.0.1:0"], connect=connect or []
        ),
        source="<test>",
    )


@contextlib.asynccontextmanager
async def node_pair(host: str = "127.0.0.1", **runtime: Any) -> AsyncIterator[tuple[Node, Node]]:
    """Two nodes (two sessions) in this process, the second connected to the first."""
    ep = free_tcp_endpoint(host)
    async with Node.open(loopback_config(listen=[ep], **runtime), name="a") as a:
        async with Node.open(loopback_config(connect=[ep], **runtime), name="b") as b:
            await asyncio.sleep(0.3)  # let the sessions mesh and declarations propagate
            yield a, b


@contextlib.asynccontextmanager
async def running(service_cls: type[Service], config: Any, node: Node) -> AsyncIterator[Service]:
    """Set up and run a service in the background; shut it down on exit."""
    svc = service_cls(node, config)
    await svc.setup()
    node.declare_presence(svc.name)
    task = node.spawn(svc.run(), name=f"{svc.name}.run")
    try:
        yield svc
    finally:
        task.cancel()
        with contextlib.suppress(BaseException):
            await task
        node.withdraw_presence(svc.name)
        await svc.shutdown()
