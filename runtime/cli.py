"""The `brickwork` command. Verbs of the layers above runtime arrive as plugins (entry points
`brickwork.commands` and `brickwork.peers`), so runtime imports nothing of theirs."""

from __future__ import annotations

import asyncio
import json
import os
import sys
from importlib.metadata import entry_points
from pathlib import Path
from typing import Annotated

import click
import typer

from .config import DEFAULT_ROUTER, RuntimeConfig, effective, load_config, toml_value
from .errors import BrickworkError, ServiceError

app = typer.Typer(
    name="brickwork",
    help="Mission software of the brickwork wall-building UGV-UAV team.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
config_app = typer.Typer(help="Inspect configs.", no_args_is_help=True)
node_app = typer.Typer(
    help="Services alive on the network (from presence tokens).", no_args_is_help=True
)
peer_app = typer.Typer(
    help="Protocol-level device peers (fake UR controller, servo emulator, …).",
    no_args_is_help=True,
)
app.add_typer(config_app, name="config")
app.add_typer(node_app, name="node")
app.add_typer(peer_app, name="peer")

ConfigArg = Annotated[Path, typer.Argument(help="TOML config file.", show_default=False)]
ConnectOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--connect", "-e", help=f"Zenoh endpoint to connect to (default {DEFAULT_ROUTER})."
    ),
]


def inspector_config(config: Path | None, connect: list[str] | None) -> RuntimeConfig:
    """Config for a short-lived tool session: the given config's zenoh section, or a peer that
    connects to the local router (or to the given endpoints) and listens on nothing fixed."""
    cfg = load_config(config) if config else RuntimeConfig()
    if connect:
        cfg.zenoh.connect = list(connect)
    cfg.zenoh.listen = ["tcp/127.0.0.1:0"]
    return cfg


@config_app.command("show")
def config_show(
    config: ConfigArg,
    as_json: Annotated[bool, typer.Option("--json", help="JSON instead of TOML.")] = False,
) -> None:
    """Print the effective config with every default filled in."""
    from .service import load_service_class

    cfg = load_config(config)
    types = {n: load_service_class(e, cfg.source).Config for n, e in cfg.services.items()}
    data = effective(cfg, types)
    if as_json:
        print(json.dumps(data, indent=2))
    else:
        print(_to_toml(data))


def _to_toml(data: dict, prefix: str = "") -> str:
    lines: list[str] = []
    scalars = {
        k: v
        for k, v in data.items()
        if not isinstance(v, dict)
        or not v
        or not all(isinstance(x, dict) for x in v.values())
        and prefix.count(".") >= 1
    }
    tables = {k: v for k, v in data.items() if k not in scalars}
    for k, v in scalars.items():
        lines.append(f"{k} = {toml_value(v)}")
    for k, v in tables.items():
        name = f"{prefix}{k}"
        sub = _to_toml(v, name + ".")
        has_scalars = any(not isinstance(x, dict) for x in v.values())
        if has_scalars or not v:
            lines.append(f"\n[{name}]")
        lines.append(sub)
    return "\n".join(x for x in lines if x != "").strip() + ("\n" if not prefix else "")


@app.command("up")
def up_cmd(config: ConfigArg) -> None:
    """Run every service the config lists (in this process unless one asks for its own)."""
    from .launch import up
    from .log import setup_logging

    cfg = load_config(config)
    if not cfg.services:
        raise ServiceError(f"{config}: no [services.*] tables: nothing to run")
    setup_logging(cfg.runtime.log_level)
    asyncio.run(up(cfg, config))


@app.command("run")
def run_cmd(
    service: Annotated[str, typer.Argument(help="Service name in the config.")],
    config: Annotated[Path, typer.Option("--config", "-c", help="TOML config file.")],
) -> None:
    """Run one service (what a systemd unit calls)."""
    from .log import setup_logging
    from .service import serve_config

    cfg = load_config(config)
    cfg.service(service)
    setup_logging(cfg.runtime.log_level)
    asyncio.run(serve_config(cfg, [service], service))


@app.command("router")
def router_cmd(
    listen: Annotated[list[str] | None, typer.Option("--listen", "-l")] = None,
    connect: Annotated[list[str] | None, typer.Option("--connect", "-e")] = None,
) -> None:
    """Run a Zenoh router for this host (default listen tcp/127.0.0.1:7447)."""
    from .router import run_router

    asyncio.run(run_router(listen or [DEFAULT_ROUTER], connect or []))


@node_app.command("list")
def node_list(
    config: Annotated[Path | None, typer.Option("--config", "-c")] = None,
    connect: ConnectOpt = None,
    robot: Annotated[str, typer.Option(help="Only this robot.")] = "*",
) -> None:
    """List the services alive now (robot/service)."""
    from .node import Node

    async def go() -> list[str]:
        async with Node.open(inspector_config(config, connect), name="cli") as node:
            await asyncio.sleep(0.3)
            return await node.alive(robot)

    for name in asyncio.run(go()):
        print(name)


def _load_plugins() -> None:
    for group, target in (("brickwork.commands", app), ("brickwork.peers", peer_app)):
        for ep in entry_points(group=group):
            try:
                register = ep.load()
            except ModuleNotFoundError as exc:
                # A plugin whose layer is not installed here: leave the verb out, say why on demand.
                _missing[f"{group}:{ep.name}"] = str(exc)
                continue
            register(target)


_missing: dict[str, str] = {}


def _load_runtime_verbs() -> None:
    from . import inspect_cli  # noqa: F401  (registers record/play/info/recover/topic/call)


def main(argv: list[str] | None = None) -> int:
    """Console entry: one-line errors, never a traceback for a user error."""
    try:
        _load_runtime_verbs()
    except ImportError as exc:
        _missing["runtime:inspect"] = str(exc)
    _load_plugins()
    try:
        rc = app(args=argv, standalone_mode=False)
    except click.exceptions.ClickException as exc:
        exc.show()
        return exc.exit_code
    except click.exceptions.Abort:
        print("aborted", file=sys.stderr)
        return 130
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except BrickworkError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        return 130
    except Exception as exc:  # a bug, not a user error: one line, the traceback on request
        if os.environ.get("BRICKWORK_DEBUG"):
            raise
        print(
            f"error: internal error: {type(exc).__name__}: {exc} "
            "(run with BRICKWORK_DEBUG=1 for the traceback)",
            file=sys.stderr,
        )
        return 70
    return rc if isinstance(rc, int) else 0


if __name__ == "__main__":
    sys.exit(main())
