"""The run folder's copy of a mission config: this run's router, LiDAR port and stores.

`brickwork sim mission` never edits the config it is given: it writes `run/mission.toml`
with the router's (ephemeral) endpoint as every process's `connect`, a free UDP port on
loopback between the world's VLP-16 emitter and the lidar service, and each mission
machine's store in the run folder, emptied so that the mission starts from the beginning.
"""

from __future__ import annotations

import json
import socket
from pathlib import Path
from typing import Any, NamedTuple

from runtime import ConfigError
from runtime.config import toml_value

ROBOTS = ("ugv", "uav")
FSM_SERVICES = "fsm.service:"
ONROBOT = "services.sim.actuators.hosted:OnRobot"


def free_udp_port(host: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def parse_robots(text: str) -> tuple[str, ...]:
    """`--robots` ("ugv,uav", "uav") -> the robots in ROBOTS' order; ConfigError if unknown."""
    asked = [r.strip() for r in text.split(",") if r.strip()]
    unknown = [r for r in asked if r not in ROBOTS]
    if unknown or not asked:
        raise ConfigError(
            f"--robots: expected a comma-separated list of {', '.join(ROBOTS)}, got {text!r}"
        )
    return tuple(r for r in ROBOTS if r in asked)


def _machines(raw: dict[str, Any], source: str) -> dict[str, str]:
    """Robot -> the mission machine's service name, for every machine the config has."""
    robot0 = raw.get("runtime", {}).get("robot", "ugv")
    found: dict[str, str] = {}
    for name, table in raw.get("services", {}).items():
        if not isinstance(table, dict):
            continue
        use = str(table.get("use", ""))
        if use.startswith(FSM_SERVICES):
            robot = robot0
        elif use == ONROBOT and str(table.get("service", "")).startswith(FSM_SERVICES):
            robot = str(table.get("robot", ""))
        else:
            continue
        if robot in found:
            raise ConfigError(f"{source}: services.{name}: a second mission machine for {robot}")
        found[robot] = name
    return found


def mission_services(
    raw: dict[str, Any], source: str, robots: tuple[str, ...] = ROBOTS
) -> dict[str, str]:
    """Robot -> the name of the service running that robot's mission machine (of `robots`)."""
    found = _machines(raw, source)
    missing = [r for r in robots if r not in found]
    if missing:
        raise ConfigError(
            f"{source}: no mission machine for {', '.join(missing)} (a [services.<name>] with "
            f"use = 'fsm.service:...', or OnRobot with service = 'fsm.service:...')"
        )
    return {r: found[r] for r in robots}


class Prepared(NamedTuple):
    mission: Path  # the whole config: what each machine's process reads
    stack: Path  # the same without the machines: what `brickwork up` runs
    machines: dict[str, str]  # robot -> its mission service's name (the robots asked for)
    stores: dict[str, Path]  # robot -> its store (emptied)


def prepare_config(
    raw: dict[str, Any], source: str, run_dir: Path, router: str, robots: tuple[str, ...] = ROBOTS
) -> Prepared:
    """Write `run_dir/mission.toml` and `run_dir/stack.toml` for this run. The stack is the
    whole world either way; only the machines of `robots` are run (the others' services are
    left out of both files, so a one-robot run sees one robot's mission)."""
    data = json.loads(json.dumps(raw))  # a deep copy of plain TOML data
    services = data.get("services", {})
    data.setdefault("zenoh", {})["connect"] = [router]
    world = services.get("world")
    if not isinstance(world, dict):
        raise ConfigError(f"{source}: no [services.world] table")
    lidar = world.get("lidar", {})
    if lidar.get("to"):
        port = free_udp_port()
        lidar["to"] = f"127.0.0.1:{port}"
        for table in services.values():
            if isinstance(table, dict) and str(table.get("use", "")).endswith(":LidarService"):
                table.update(host="127.0.0.1", port=port)
        if "lidar" in services and "use" not in services["lidar"]:  # the catalogue's lidar
            services["lidar"].update(host="127.0.0.1", port=port)
    stores: dict[str, Path] = {}
    machines = mission_services(data, source, robots)
    for name in set(_machines(data, source).values()) - set(machines.values()):
        del services[name]
    for robot, name in machines.items():
        store = (run_dir / f"mission-{robot}.db").resolve()
        for suffix in ("", "-wal", "-shm"):
            Path(f"{store}{suffix}").unlink(missing_ok=True)
        services[name]["store"] = str(store)
        stores[robot] = store
    head = f"# written by `brickwork sim mission` from {source}; edits are overwritten\n"
    mission = run_dir / "mission.toml"
    mission.write_text(head + to_toml(data))
    data["services"] = {n: t for n, t in services.items() if n not in machines.values()}
    stack = run_dir / "stack.toml"
    stack.write_text(head + to_toml(data))
    return Prepared(mission, stack, machines, stores)


def to_toml(data: dict[str, Any]) -> str:
    """Top-level tables as `[section]`, services as `[services.<name>]`, the rest inline."""
    out: list[str] = []
    for section, table in data.items():
        if section == "services":
            for name, svc in table.items():
                out.append(f"\n[services.{name}]")
                out += [f"{json.dumps(k)} = {toml_value(v, strict=True)}" for k, v in svc.items()]
        elif isinstance(table, dict):
            out.append(f"\n[{section}]")
            out += [f"{json.dumps(k)} = {toml_value(v, strict=True)}" for k, v in table.items()]
        else:
            out.append(f"{json.dumps(section)} = {toml_value(table, strict=True)}")
    return "\n".join(out).lstrip("\n") + "\n"
