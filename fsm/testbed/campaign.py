"""The kill campaign: SIGKILL a machine's process again and again until its missions finish,
then check each store against the world's ground truth.

Three ways to kill, mixed from the seed: on entering a chosen state (the process kills
itself right after committing it, via BW_FSM_CRASH_AT; states not yet hit are chosen first),
from the world right after an RPC changed it but before the answer (the store lags the world
by one action), and at a random time. After some kills the world also does an MBZIRC reset.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import random
import socket
import sqlite3
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import msgspec

from fsm.machine import leaf_names
from fsm.store import read_info
from fsm.testbed.audit import audit
from fsm.testbed.serve import ArmKill, NewWorld, Ok, Stats, StatsQuery
from runtime import Node
from runtime.testing import loopback_config

HOST = "127.0.0.60"  # this helper's loopback allotment: 127.0.0.60-79, ports 27000-27999
NEVER_KILLED = {"idle", "failed"}  # idle is never entered; failed only when a mission aborts


def free_port(host: str, rng: random.Random) -> int:
    for _ in range(200):
        port = rng.randint(27000, 27999)
        with socket.socket() as s:
            try:
                s.bind((host, port))
            except OSError:
                continue
            return port
    raise RuntimeError(f"no free port in 27000-27999 on {host}")


def last_state(store: Path) -> str:
    if not store.exists():
        return "idle"
    db = sqlite3.connect(f"file:{store}?mode=ro", uri=True)
    try:
        row = db.execute("SELECT state FROM machine").fetchone()
    except sqlite3.Error:
        row = None
    finally:
        db.close()
    return row[0] if row else "idle"


def toml_value(v: Any) -> str:
    """A TOML value (inline tables for dicts); JSON spells strings, numbers and bools alike."""
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return json.dumps(v)


def machine_config(robot: str, endpoint: str, store: Path, mission: dict[str, Any]) -> str:
    use = "fsm.service:UgvMission" if robot == "ugv" else "fsm.service:UavMission"
    lines = [
        f'[runtime]\nrobot = "{robot}"\nshutdown_timeout = 1.0\n',
        f'[zenoh]\nlisten = []\nconnect = ["{endpoint}"]\n',
        f'[services.mission]\nuse = "{use}"\nstore = "{store}"\nrpc_timeout = 10.0\n',
        "[services.mission.mission]",
    ]
    for k, v in mission.items():
        lines.append(f"{k} = {toml_value(v)}")
    return "\n".join(lines) + "\n"


async def campaign(robot: str, kills: int, seed: int, work: Path, *, rates: dict[str, float] | None = None,
                   mission: dict[str, Any] | None = None, time_scale: float = 0.0, reset_p: float = 0.1,
                   max_missions: int = 100, log: Any = None) -> dict[str, Any]:  # fmt: skip
    """Run missions under kills until `kills` kills happened and the last mission finished."""
    from fsm.service import MACHINES

    log = log or (lambda msg: print(msg, file=sys.stderr))
    rng = random.Random(seed)
    work.mkdir(parents=True, exist_ok=True)
    endpoint = f"tcp/{HOST}:{free_port(HOST, rng)}"
    machine_cls, mission_cls = MACHINES[robot]
    mission = dict(mission or {})
    if robot == "ugv" and "pile_rows" not in mission:  # the pile holds spares for bricks lost
        from fsm.testbed.ugv_world import PILE_STOCK, stock_rows

        mission["pile_rows"] = msgspec.to_builtins(stock_rows(PILE_STOCK))
    states = [s for s in leaf_names(machine_cls.GROUPS) if s not in NEVER_KILLED]
    hits: dict[str, int] = {}
    tries: dict[str, int] = {}
    restart_ms: list[float] = []
    totals = {"bricks_lost": 0, "bricks_duplicated": 0, "bricks_placed_twice": 0}
    problems: list[str] = []
    done_missions = failed_missions = 0
    n_kills = 0
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    bed = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "fsm.testbed.serve", "--robot", robot, "--listen", endpoint,
        stdout=asyncio.subprocess.PIPE, env=env,
    )  # fmt: skip
    try:
        line = await asyncio.wait_for(bed.stdout.readline(), 20)
        if line.strip() != b"ready":
            raise RuntimeError(f"testbed did not start: {line!r}")
        async with Node.open(
            loopback_config(listen=[], connect=[endpoint], robot=robot), name="campaign"
        ) as node:
            ctl = lambda m: node.key("testbed/rpc/" + m)  # noqa: E731
            for idx in range(max_missions):
                if n_kills >= kills and idx > 0:
                    break
                store, truth = work / f"{robot}-{idx}.db", work / f"{robot}-{idx}.truth.json"
                cfg_path = work / f"{robot}-{idx}.toml"
                cfg_path.write_text(machine_config(robot, endpoint, store, mission))
                full_mission = msgspec.json.encode(msgspec.convert(mission, mission_cls)).decode()
                await node.call(ctl("new_world"), NewWorld(seed=seed * 1000 + idx, truth=str(truth),
                                rates=json.dumps(rates) if rates is not None else "",
                                time_scale=time_scale, mission=full_mission), Ok)  # fmt: skip
                lives = 0
                while True:
                    # states a few kill lives in a row never reached count as unreachable now
                    todo = [s for s in states if s not in hits and tries.get(s, 0) < 3]
                    # while some state had no kill yet, most lives die on entering one of them
                    modes = ["state"] * (7 if todo else 2) + ["rpc", "timer"] * (3 if todo else 1)
                    mode = "none" if n_kills >= kills else rng.choice(modes)
                    if mode == "state" and not todo:  # every state had its kill: kill mid-action
                        mode = "rpc"
                    penv = dict(env)
                    if mode == "state":  # die on entering any state no kill has hit yet
                        penv["BW_FSM_CRASH_AT"] = ",".join(todo)
                    t0 = time.time()
                    proc = await asyncio.create_subprocess_exec(
                        sys.executable, "-m", "fsm.run", "-c", str(cfg_path), env=penv,
                        stderr=asyncio.subprocess.PIPE,
                    )  # fmt: skip
                    if mode == "rpc":
                        await node.call(
                            ctl("arm_kill"),
                            ArmKill(pid=proc.pid, after_calls=rng.randint(1, 40)),
                            Ok,
                        )
                    limit = rng.uniform(0.2, 1.0) if mode == "timer" else 120.0
                    try:
                        _, err = await asyncio.wait_for(proc.communicate(), limit)
                    except TimeoutError:
                        with contextlib.suppress(ProcessLookupError):
                            proc.kill()
                        _, err = await proc.communicate()
                    if mode == "rpc":
                        await node.call(ctl("arm_kill"), ArmKill(pid=0, after_calls=0), Ok)
                    if lives > 0:
                        st = await node.call(ctl("stats"), StatsQuery(after=t0), Stats)
                        if st.first_call > 0:
                            restart_ms.append((st.first_call - t0) * 1000)
                    lives += 1
                    if proc.returncode == -9:
                        n_kills += 1
                        state = last_state(store)
                        hits[state] = hits.get(state, 0) + 1
                        if rng.random() < reset_p:
                            await node.call(ctl("reset"), Ok(), Ok)
                        continue
                    if mode == "state":
                        for s in todo:
                            tries[s] = tries.get(s, 0) + 1
                    if proc.returncode == 0:
                        done_missions += 1
                    else:
                        failed_missions += 1
                        problems.append(f"mission {idx}: exit {proc.returncode}: "
                                        f"{err.decode(errors='replace').strip().splitlines()[-1:]}")  # fmt: skip
                    break
                if not store.exists():  # the machine never got as far as its store
                    problems.append(f"mission {idx}: no store written")
                    continue
                result = audit(json.loads(truth.read_text()), read_info(store, robot).bricks)
                for k in totals:
                    totals[k] += result[k]
                problems += [f"mission {idx}: {p}" for p in result["problems"]]
                if not result["wall_complete"] and proc.returncode == 0:
                    problems.append(f"mission {idx}: machine done but the wall is not complete")
                log(f"{robot} mission {idx}: {lives} lives, kills so far {n_kills}, exit {proc.returncode}, "
                    f"lost {result['bricks_lost']} dup {result['bricks_duplicated']} "
                    f"twice {result['bricks_placed_twice']}")  # fmt: skip
    finally:
        if bed.returncode is None:
            bed.terminate()
            try:
                await asyncio.wait_for(bed.wait(), 5)
            except TimeoutError:
                bed.kill()
                await bed.wait()
    q = statistics.quantiles(restart_ms, n=20) if len(restart_ms) >= 2 else [0.0] * 19
    return {
        "robot": robot, "kills": n_kills, "missions_completed": done_missions,
        "missions_failed": failed_missions, **totals,
        "restart_ms_p50": round(statistics.median(restart_ms), 1) if restart_ms else 0.0,
        "restart_ms_p95": round(q[18], 1), "restart_samples": len(restart_ms),
        "restart_ms": [round(x, 1) for x in restart_ms],
        "states_killed": hits, "states_never_killed": [s for s in states if s not in hits],
        "problems": problems[:20],
    }  # fmt: skip
