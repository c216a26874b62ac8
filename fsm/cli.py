"""`brickwork mission ...`: look at and manage the mission stores, run a machine, draw it."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path

import typer

app = typer.Typer(help="The mission machines and their stores.", no_args_is_help=True)


class Robot(StrEnum):
    ugv = "ugv"
    uav = "uav"


class Format(StrEnum):
    mermaid = "mermaid"
    dot = "dot"
    png = "png"


def _fail(msg: str, code: int = 1) -> typer.Exit:
    typer.echo(f"error: {msg}", err=True)
    return typer.Exit(code)


def _store_path(robot: Robot, store: Path | None, config: Path | None) -> Path:
    if store is not None:
        return store
    if config is not None:
        from runtime import BrickworkError, load_config

        try:
            cfg = load_config(config)
            for entry in cfg.services.values():
                if entry.use.startswith("fsm.service:") and "store" in entry.fields:
                    return Path(str(entry.fields["store"]))
        except BrickworkError as exc:
            raise _fail(str(exc), exc.exit_code) from None
        raise _fail(f"{config}: no mission service with a store in [services]", 2)
    return Path(f"mission-{robot.value}.db")


def _machine(robot: Robot) -> type:
    from fsm.service import MACHINES

    return MACHINES[robot.value][0]


STORE = typer.Option(
    None, "--store", help="the store file (default: from -c, else mission-<robot>.db)"
)
CONFIG = typer.Option(None, "-c", "--config", help="a runtime config with the mission service")
ROBOT = typer.Option(Robot.ugv, "--robot", help="which robot's machine")


@app.command()
def status(robot: Robot = ROBOT, store: Path | None = STORE, config: Path | None = CONFIG) -> None:
    """Print the machine's committed state and the brick table."""
    from fsm.store import StoreError, read_info

    path = _store_path(robot, store, config)
    try:
        info = read_info(path, robot.value)
    except StoreError as exc:
        raise _fail(str(exc), exc.exit_code) from None
    m = info.machine
    typer.echo(f"store   {info.path} (robot {info.robot}, schema {info.schema})")
    if m is None:
        typer.echo("machine not started")
    else:
        typer.echo(f"state   {m.state}   (commit {m.seq}; action in flight: {m.action or '-'})")
        ctx = {
            k: v
            for k, v in m.ctx.items()
            if k in ("mode", "seg", "stand", "target", "verify", "wp")
        }
        typer.echo(f"context {ctx}")
        typer.echo(f"counts  {m.ctx.get('counters', {})}")
    by_status: dict[str, int] = {}
    for b in info.bricks:
        by_status[b.status] = by_status.get(b.status, 0) + 1
    typer.echo(
        f"bricks  {len(info.bricks)}: "
        + ", ".join(f"{k} {v}" for k, v in sorted(by_status.items()))
    )
    if info.bricks:
        typer.echo(f"{'id':>4} {'key':<16} {'type':<4} {'status':<11} {'bin':>3} {'lvl':>3} {'slot':<12} "
                   f"{'tries':>5} {'conf':>5} pose (source)")  # fmt: skip
    for b in info.bricks:
        pose = ",".join(f"{c:.2f}" for c in b.pose) if b.pose else "-"
        typer.echo(f"{b.id:>4} {b.key:<16} {b.type:<4} {b.status:<11} {_n(b.bin):>3} {_n(b.level):>3} "
                   f"{b.slot or '-':<12} {b.attempts:>5} {b.confidence:>5.2f} {pose} ({b.pose_source or '-'})")  # fmt: skip


def _n(v: int | None) -> str:
    return "-" if v is None else str(v)


@app.command("reset-store")
def reset_store(robot: Robot = ROBOT, store: Path | None = STORE, config: Path | None = CONFIG,
                yes: bool = typer.Option(False, "--yes", "-y", help="do not ask")) -> None:  # fmt: skip
    """Delete a robot's mission store (asks first): the next start is a new mission."""
    from fsm.store import StoreError, read_info

    path = _store_path(robot, store, config)
    if not path.exists():
        raise _fail(f"mission store {path}: no such file; nothing to delete")
    try:
        info = read_info(path, robot.value)
        what = f"state {info.machine.state if info.machine else 'not started'}, {len(info.bricks)} bricks"
    except StoreError as exc:
        what = f"unreadable: {exc}"
    if not yes and not typer.confirm(f"delete mission store {path} ({what})?", default=False):
        typer.echo("kept")
        raise typer.Exit(1)
    for p in (path, path.with_name(path.name + "-wal"), path.with_name(path.name + "-shm")):
        p.unlink(missing_ok=True)
    typer.echo(f"deleted {path}")


@app.command()
def run(config: Path = typer.Option(..., "-c", "--config", help="runtime config with the mission service"),
        service: str = typer.Option("mission", help="the mission's service name")) -> None:  # fmt: skip
    """Run a mission machine process (as `python -m fsm.run`)."""
    from fsm.run import main

    code = main(["-c", str(config), "--service", service])
    if code:
        raise typer.Exit(code)


@app.command()
def diagram(robot: Robot = ROBOT, fmt: Format = typer.Option(Format.mermaid, "--format"),
            out: Path | None = typer.Option(None, "-o", "--out", help="file to write (default: stdout)"),
            store: Path | None = typer.Option(None, "--store", help="highlight this store's state")) -> None:  # fmt: skip
    """The machine's diagram from its transition table, the current state highlighted."""
    from fsm import diagram as d
    from fsm.store import StoreError, read_info

    current = None
    if store is not None:
        try:
            m = read_info(store, robot.value).machine
        except StoreError as exc:
            raise _fail(str(exc), exc.exit_code) from None
        current = m.state if m else None
    machine = _machine(robot)
    if fmt is Format.png:
        if out is None:
            raise _fail("--format png needs -o FILE")
        if not d.render_dot(d.dot(machine, current), out):
            raise _fail("graphviz `dot` is not installed; use --format mermaid or dot")
        typer.echo(f"wrote {out}")
        return
    text = d.mermaid(machine, current) if fmt is Format.mermaid else d.dot(machine, current)
    if out is None:
        typer.echo(text, nl=False)
    else:
        out.write_text(text)
        typer.echo(f"wrote {out}")


@app.command()
def timeline(out: Path = typer.Option(..., "-o", "--out", help="PNG to write"), robot: Robot = ROBOT,
             store: Path | None = STORE,
             recording: Path | None = typer.Option(None, "--recording", help="an MCAP with fsm/state")) -> None:  # fmt: skip
    """A state timeline PNG from a store's transition log or from a recording."""
    from fsm import diagram as d
    from fsm.store import StoreError

    machine = _machine(robot)
    if recording is not None:
        if not recording.exists():
            raise _fail(f"{recording}: no such recording")
        try:
            rows = d.transitions_from_mcap(recording, robot.value)
        except Exception as exc:  # a foreign or broken file: say which
            raise _fail(
                f"{recording}: cannot read the recording ({type(exc).__name__}: {exc})"
            ) from None
    else:
        from fsm.store import read_transitions

        try:
            rows = d.store_rows(read_transitions(_store_path(robot, store, None), robot.value))
        except StoreError as exc:
            raise _fail(str(exc), exc.exit_code) from None
    d.timeline_png(machine, rows, out)
    typer.echo(f"wrote {out} ({len(rows)} transitions)")


def register(root: typer.Typer) -> None:
    root.add_typer(app, name="mission")
