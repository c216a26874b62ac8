"""`brickwork sim mission`: the full simulated mission, from one command.

Starts a router and the mission stack (`brickwork up` of configs/sim/mission_full.toml: the
world, the simulated actuators, the real sensor/perception/planning/tracking services and
both mission machines) as child processes, watches the machines' `bw/<robot>/fsm/state`
topics and the world's score, prints progress, and stops when every machine has ended (`done`
or `failed`: when one robot fails the other goes on, as a team would), at the sim-time limit,
or when the stack or a machine's process dies. Then it writes `mission.json` and one
state-timeline PNG per machine, stops every child (SIGTERM, SIGKILL
after 5 s) and exits 0 only if both machines finished. `robots` runs only some of the
machines (`--robots uav`: the whole world, the UAV's mission alone).

The runner is in `services/` and may not import `fsm/`: it decodes the machines' states with
the type the message registry has for `bw.fsm.MachineState`, and draws the timelines with
`brickwork mission timeline` from the machines' own stores.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import signal
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from runtime import BrickworkError, ConfigError, Node
from runtime.config import RuntimeConfig, RuntimeSection, ZenohSection
from runtime.errors import RemoteError, RpcTimeout
from runtime.testing import free_tcp_endpoint
from services.sim import messages as m
from services.sim.mission_config import ROBOTS, prepare_config

STOP_GRACE = 5.0  # s between SIGTERM and SIGKILL
MACHINE_STATE = "bw.fsm.MachineState"
MACHINE = "_machine"  # child process `<robot>_machine`
ENDED = ("done", "failed")  # a machine's final states
STATE_GRACE = 3.0  # wall s a machine's final state may come after its process has exited


class MissionRunError(BrickworkError):
    exit_code = 2


@dataclass
class Machine:
    state: str = ""
    seq: int = -1
    transitions: int = 0
    rows: list[tuple[float, str, str]] = field(default_factory=list)


@dataclass
class Progress:
    robots: tuple[str, ...] = ROBOTS
    machines: dict[str, Machine] = field(default_factory=dict)
    score: dict[str, Any] = field(default_factory=dict)
    sim_time: float = 0.0
    reason: str = ""

    def __post_init__(self) -> None:
        self.machines = self.machines or {r: Machine() for r in self.robots}

    def line(self) -> str:
        parts = [f"t={self.sim_time:7.1f} s"]
        for robot, mach in self.machines.items():
            parts.append(f"{robot}: {mach.state or '-'}")
        parts.append(f"placed {self.score.get('placed', 0)}, {self.score.get('points', 0)} pts")
        return " | ".join(parts)


# ---- children -------------------------------------------------------------------------------
class Children:
    """Child processes, each the leader of its own process group (so its children go too)."""

    def __init__(self, run_dir: Path) -> None:
        self.run_dir = run_dir
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self._logs: list[Any] = []

    def start(self, name: str, argv: list[str]) -> subprocess.Popen[bytes]:
        log = open(self.run_dir / f"{name}.log", "wb")  # noqa: SIM115 (closed in stop)
        self._logs.append(log)
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        # exec'd right away (no Python runs in the child between fork and exec), before the
        # runner opens its own Zenoh session
        p = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                             env=env, start_new_session=True)  # fmt: skip
        self.procs[name] = p
        return p

    def dead(self) -> list[tuple[str, int]]:
        return [(n, p.returncode) for n, p in self.procs.items() if p.poll() is not None]

    def pids(self) -> list[int]:
        return [p.pid for p in self.procs.values()]

    def stop(self) -> dict[str, int | None]:
        """SIGTERM each leader (it stops its own children in order), SIGKILL the groups after 5 s."""
        for p in self.procs.values():
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    p.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + STOP_GRACE
        while time.monotonic() < deadline and any(_group_alive(p.pid) for p in self.procs.values()):
            time.sleep(0.05)
        for p in self.procs.values():
            if _group_alive(p.pid):
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.killpg(p.pid, signal.SIGKILL)
        codes = {}
        for name, p in self.procs.items():
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(timeout=2.0)
            codes[name] = p.returncode
        for log in self._logs:
            log.close()
        return codes


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except (ProcessLookupError, PermissionError):
        return False
    # a zombie leader still counts for killpg; it is gone once reaped
    with contextlib.suppress(ChildProcessError):
        os.waitpid(pgid, os.WNOHANG)
    try:
        os.killpg(pgid, 0)
    except (ProcessLookupError, PermissionError):
        return False
    return True


def _wait_ready(proc: subprocess.Popen[bytes], log: Path, timeout: float) -> None:
    """Until the router prints `ready`."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if log.exists() and b"ready" in log.read_bytes():
            return
        if proc.poll() is not None:
            raise MissionRunError(f"the router exited with {proc.returncode}: see {log}")
        time.sleep(0.05)
    raise MissionRunError(f"the router did not start within {timeout:.0f} s: see {log}")


def _tail(log: Path, n: int = 1) -> str:
    try:
        lines = [ln for ln in log.read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return ""
    errors = [ln for ln in lines if ln.startswith("error:") or "ERROR" in ln]
    return " / ".join((errors or lines)[-n:])


def _error_line(log: Path) -> str:
    """The last `error: ...` line a process printed ("" if none)."""
    try:
        lines = log.read_text(errors="replace").splitlines()
    except OSError:
        return ""
    return next((ln for ln in reversed(lines) if ln.startswith("error:")), "")


# ---- watching -------------------------------------------------------------------------------
def _state_type() -> type:
    from runtime.messages import load_plugins, lookup

    load_plugins()
    cls = lookup(MACHINE_STATE)
    if cls is None:
        raise MissionRunError(f"no message type {MACHINE_STATE} registered (is fsm installed?)")
    return cls


def all_ended(states: dict[str, str]) -> str | None:
    """Why the run is over once every machine is `done` or `failed`; None while one works."""
    if not all(s in ENDED for s in states.values()):
        return None
    if all(s == "done" for s in states.values()):
        return "both machines done" if len(states) > 1 else "machine done"
    return ", ".join(f"{r} machine {s}" for r, s in states.items())


async def watch(node: Node, children: Children, progress: Progress, time_limit: float,
                startup_timeout: float, out: TextIO) -> None:  # fmt: skip
    """Follow the machines and the score until a stop condition; sets `progress.reason`."""
    state_cls = _state_type()
    subs = {r: node.subscribe(node.key("fsm/state", robot=r), state_cls, maxsize=256)
            for r in progress.machines}  # fmt: skip
    score_key = node.key(m.RPC_SCORE, robot="sim")
    for robot, sub in subs.items():
        node.spawn(_follow(sub, robot, progress, node, out), name=f"follow {robot}")
    started = time.monotonic()
    next_score = 0.0
    said: set[str] = set()
    dead_since: dict[str, float] = {}
    while True:
        if node.clock.started:
            progress.sim_time = node.clock.now()
        if time.monotonic() >= next_score and node.clock.started:
            next_score = time.monotonic() + 2.0
            await _update_score(node, score_key, progress)
            print(progress.line(), file=out, flush=True)
        states = {r: mach.state for r, mach in progress.machines.items()}
        ended = {r: s for r, s in states.items() if s in ENDED}
        reason = all_ended(states)
        if reason:
            progress.reason = reason
            return
        for robot in sorted(set(ended) - said):
            # a team goes on when one robot is out: the other's mission still scores
            print(f"{robot} machine {ended[robot]}; the others go on", file=out, flush=True)
            said.add(robot)
        if node.clock.started and progress.sim_time >= time_limit:
            progress.reason = ", ".join([f"time limit ({time_limit:g} sim s)"]
                                        + [f"{r} machine {s}" for r, s in ended.items()])  # fmt: skip
            return
        if not node.clock.started and time.monotonic() - started > startup_timeout:
            progress.reason = f"no sim clock within {startup_timeout:g} s of start"
            return
        # a machine's process ends by itself when its mission does (non-zero when it failed);
        # its last state may reach us a moment after its exit does
        now = time.monotonic()
        dead = []
        for n, c in children.dead():
            if n.endswith(MACHINE) and n.removesuffix(MACHINE) in ended:
                continue
            if n.endswith(MACHINE) and now - dead_since.setdefault(n, now) < STATE_GRACE:
                continue
            dead.append((n, c))
        if dead:
            name, code = dead[0]
            why = _tail(children.run_dir / f"{name}.log")
            progress.reason = f"{name} exited with {code}" + (f": {why}" if why else "")
            return
        await asyncio.sleep(0.1)


async def _follow(sub: Any, robot: str, progress: Progress, node: Node, out: TextIO) -> None:
    mach = progress.machines[robot]
    async for msg in sub:
        if msg.seq <= mach.seq and msg.event != "restart":
            continue  # a repeat (the machine re-publishes its state on restore)
        mach.state, mach.seq = msg.state, msg.seq
        mach.transitions += 1
        mach.rows.append((msg.stamp, msg.state, msg.event))
        t = node.clock.now()
        print(f"  [{t:7.1f} s] {robot}: {msg.source or '-'} --{msg.event}--> {msg.state}",
              file=out, flush=True)  # fmt: skip


async def _update_score(node: Node, key: str, progress: Progress) -> None:
    try:
        reply = await node.call(key, m.ScoreRequest(), m.ScoreReply, timeout=2.0)
    except (RpcTimeout, RemoteError):
        return
    progress.score = {"points": reply.points, "placed": reply.placed, "dropped": reply.dropped,
                      "matched": dict(reply.matched),
                      "unmatched_bricks": list(reply.unmatched_bricks)}  # fmt: skip


def _watch_config(router: str) -> RuntimeConfig:
    return RuntimeConfig(
        runtime=RuntimeSection(robot="sim", clock="sim"),
        zenoh=ZenohSection(listen=["tcp/127.0.0.1:0"], connect=[router]),
        source="<brickwork sim mission>",
    )


# ---- the run --------------------------------------------------------------------------------
def _timeline(robot: str, store: Path, png: Path) -> str:
    """`brickwork mission timeline` from the machine's store; "" or why it did not."""
    if not store.exists():
        return f"no store {store} (the machine never committed a state)"
    argv = [sys.executable, "-m", "runtime.cli", "mission", "timeline", "-o", str(png),
            "--robot", robot, "--store", str(store)]  # fmt: skip
    r = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    if r.returncode != 0:
        return (r.stderr.strip().splitlines() or [f"exit {r.returncode}"])[-1]
    return ""


def run_mission(config: Path, out_dir: Path, time_limit: float = 600.0,
                startup_timeout: float = 120.0, out: TextIO = sys.stdout,
                robots: tuple[str, ...] = ROBOTS) -> int:  # fmt: skip
    """Run the mission of `robots`; returns the exit code (0 = all their machines done)."""
    if time_limit <= 0:
        raise ConfigError(f"--time-limit: must be > 0 sim seconds, got {time_limit:g}")
    run_dir = out_dir / "run"
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        raw = tomllib.loads(config.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{config}: no such config file") from None
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{config}: {exc}") from None
    router = free_tcp_endpoint()
    prep = prepare_config(raw, str(config), run_dir, router, robots)
    stores = prep.stores
    children = Children(run_dir)
    progress = Progress(robots=tuple(prep.machines))
    wall0 = time.monotonic()
    codes: dict[str, int | None] = {}
    print(f"mission: {config} -> {run_dir} (router {router}, limit {time_limit:g} sim s)",
          file=out, flush=True)  # fmt: skip
    try:
        router_proc = children.start(
            "router", [sys.executable, "-m", "runtime.cli", "router", "--listen", router]
        )
        _wait_ready(router_proc, run_dir / "router.log", 30.0)
        children.start("stack", [sys.executable, "-m", "runtime.cli", "up", str(prep.stack)])
        for robot, name in prep.machines.items():
            children.start(robot + MACHINE, [sys.executable, "-m", "fsm.run", "-c",
                                                str(prep.mission), "--service", name])  # fmt: skip
        asyncio.run(_watch_main(router, children, progress, time_limit, startup_timeout, out))
    except KeyboardInterrupt:
        progress.reason = "interrupted"
    finally:
        print(f"stopping: {progress.reason or 'error'}", file=out, flush=True)
        codes = children.stop()
    wall = time.monotonic() - wall0
    pngs: dict[str, str] = {}
    for robot in progress.machines:
        png = out_dir / f"timeline_{robot}.png"
        why = _timeline(robot, stores[robot], png)
        pngs[robot] = str(png) if not why else ""
        if why:
            print(f"  no {robot} timeline: {why}", file=out, flush=True)
    ok = all(mach.state == "done" for mach in progress.machines.values())
    report = {
        "ok": ok,
        "reason": progress.reason,
        "config": str(config),
        "machines": {
            r: {
                "state": mach.state,
                "seq": mach.seq,
                "transitions": mach.transitions,
                "timeline": pngs[r],
                "store": str(stores[r]),
                "exit_code": codes.get(r + MACHINE),
                "error": _error_line(run_dir / f"{r}{MACHINE}.log"),
                "history": [list(row) for row in mach.rows],
            }
            for r, mach in progress.machines.items()
        },  # fmt: skip
        "score": progress.score,
        "placed_bricks": sorted(progress.score.get("matched", {}).values()),
        "sim_time": round(progress.sim_time, 3),
        "wall_time": round(wall, 3),
        "children": {n: {"pid": children.procs[n].pid, "exit_code": c} for n, c in codes.items()},
        "logs": str(run_dir),
    }
    path = out_dir / "mission.json"
    path.write_text(json.dumps(report, indent=2) + "\n")
    print(f"{'done' if ok else 'not finished'}: {progress.reason}; {progress.line()}", file=out)
    print(f"wrote {path}", file=out, flush=True)
    return 0 if ok else 1


async def _watch_main(router: str, children: Children, progress: Progress, time_limit: float,
                      startup_timeout: float, out: TextIO) -> None:  # fmt: skip
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    async with Node.open(_watch_config(router), name="mission_run") as node:
        task = asyncio.ensure_future(
            watch(node, children, progress, time_limit, startup_timeout, out)
        )
        stopper = asyncio.ensure_future(stop.wait())
        await asyncio.wait([task, stopper], return_when=asyncio.FIRST_COMPLETED)
        if not task.done():
            task.cancel()
            progress.reason = "interrupted"
        stopper.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
