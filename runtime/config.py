"""TOML config into msgspec Structs with defaults that just work.

A config file has `[runtime]`, `[zenoh]` and one `[services.<name>]` table per service
(`use = "pkg.module:Class"`, `process = "shared" | "own"`, plus the service's own fields).
A wrong field is reported as `file: section.field: expected …, got …` (ConfigError, exit 2).
"""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path
from typing import Any, Literal, TypeVar

import msgspec

from .errors import ConfigError

T = TypeVar("T")

DEFAULT_ROUTER = "tcp/127.0.0.1:7447"


class RuntimeSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    namespace: str = "bw"
    robot: str = "ugv"
    clock: Literal["wall", "sim"] = "wall"
    log_level: Literal["debug", "info", "warning", "error"] = "info"
    shutdown_timeout: float = 2.0
    tune_malloc: bool = True  # keep freed memory in the process (see runtime/memory.py)


class ZenohSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """Zenoh session settings. Defaults: a peer on loopback that meshes through the local router."""

    mode: Literal["peer", "client", "router"] = "peer"
    listen: list[str] = msgspec.field(default_factory=lambda: ["tcp/127.0.0.1:0"])
    connect: list[str] = msgspec.field(default_factory=lambda: [DEFAULT_ROUTER])
    multicast_scouting: bool = False
    timestamping: bool = True
    shared_memory: bool = True
    # Raw zenoh config insertions, path -> JSON5 value, for anything not covered above.
    extra: dict[str, str] = msgspec.field(default_factory=dict)


class ServiceEntry(msgspec.Struct, kw_only=True):
    """How to launch one service; its own fields stay in `fields` until its Config type reads them."""

    name: str
    use: str
    process: Literal["shared", "own"] = "shared"
    fields: dict[str, Any] = msgspec.field(default_factory=dict)


class RuntimeConfig(msgspec.Struct, kw_only=True):
    runtime: RuntimeSection = msgspec.field(default_factory=RuntimeSection)
    zenoh: ZenohSection = msgspec.field(default_factory=ZenohSection)
    services: dict[str, ServiceEntry] = msgspec.field(default_factory=dict)
    source: str = "<defaults>"

    def service(self, name: str) -> ServiceEntry:
        try:
            return self.services[name]
        except KeyError:
            known = ", ".join(sorted(self.services)) or "none"
            raise ConfigError(
                f"{self.source}: no service {name!r} in [services] (known: {known})"
            ) from None


_AT = re.compile(r"^(?P<msg>.*?)(?: - at `\$(?P<path>[^`]*)`)?$", re.S)


def format_validation_error(source: str, prefix: str, exc: Exception) -> str:
    """msgspec's `Expected `int`, got `str` - at `$.a.b`` -> `source: prefix.a.b: expected int, got str`."""
    m = _AT.match(str(exc))
    msg = m.group("msg") if m else str(exc)
    path = (m.group("path") or "") if m else ""
    path = path.lstrip(".")
    where = ".".join(p for p in (prefix, path) if p)
    msg = msg.replace("`", "")
    if msg:
        msg = msg[0].lower() + msg[1:]
    unknown = re.match(r"object contains unknown field (\S+)", msg)
    if unknown:
        field = unknown.group(1)
        where = ".".join(p for p in (where, field) if p)
        msg = "unknown field (check the spelling)"
    return f"{source}: {where}: {msg}" if where else f"{source}: {msg}"


def convert(data: Any, cls: type[T], source: str, prefix: str = "") -> T:
    """msgspec.convert with errors in the project's one-line format."""
    try:
        return msgspec.convert(data, cls, strict=False)
    except msgspec.ValidationError as exc:
        raise ConfigError(format_validation_error(source, prefix, exc)) from None


def _check_known(data: dict[str, Any], cls: type, source: str, prefix: str) -> None:
    names = {f.encode_name for f in msgspec.structs.fields(cls)}
    for key in data:
        if key not in names:
            raise ConfigError(
                f"{source}: {prefix}.{key}: unknown field (known: {', '.join(sorted(names))})"
            )


def _catalogue() -> dict[str, str]:
    """Service name -> `module:Class` from the `brickwork.services` entry points."""
    from importlib.metadata import entry_points

    return {ep.name: ep.value for ep in entry_points(group="brickwork.services")}


def parse_config(data: dict[str, Any], source: str = "<memory>") -> RuntimeConfig:
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a table at the top level")
    unknown = set(data) - {"runtime", "zenoh", "services"}
    if unknown:
        raise ConfigError(
            f"{source}: {sorted(unknown)[0]}: unknown section (known: runtime, zenoh, services)"
        )
    runtime = convert(data.get("runtime", {}), RuntimeSection, source, "runtime")
    zen = convert(data.get("zenoh", {}), ZenohSection, source, "zenoh")
    services: dict[str, ServiceEntry] = {}
    raw_services = data.get("services", {})
    if not isinstance(raw_services, dict):
        raise ConfigError(
            f"{source}: services: expected a table, got {type(raw_services).__name__}"
        )
    for name, table in raw_services.items():
        where = f"services.{name}"
        if not isinstance(table, dict):
            raise ConfigError(f"{source}: {where}: expected a table, got {type(table).__name__}")
        table = dict(table)
        use = table.pop("use", None) or _catalogue().get(name)
        if not isinstance(use, str) or ":" not in use:
            raise ConfigError(
                f"{source}: {where}.use: expected 'package.module:Class', got {use!r}"
            )
        process = table.pop("process", "shared")
        if process not in ("shared", "own"):
            raise ConfigError(
                f"{source}: {where}.process: expected 'shared' or 'own', got {process!r}"
            )
        services[name] = ServiceEntry(name=name, use=use, process=process, fields=table)
    return RuntimeConfig(runtime=runtime, zenoh=zen, services=services, source=source)


def load_config(path: str | Path) -> RuntimeConfig:
    """Read and validate a TOML config file. Every problem is a one-line ConfigError."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such config file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: cannot read: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: invalid TOML: {exc}") from None
    return parse_config(data, str(p))


def service_config(entry: ServiceEntry, cls: type[T], source: str) -> T:
    """The service's own Config Struct, from the fields of its `[services.<name>]` table."""
    prefix = f"services.{entry.name}"
    if isinstance(cls, type) and issubclass(cls, msgspec.Struct):
        _check_known(entry.fields, cls, source, prefix)
    return convert(entry.fields, cls, source, prefix)


def effective(
    config: RuntimeConfig, service_types: dict[str, type] | None = None
) -> dict[str, Any]:
    """The config with every default filled in, as plain data (for `brickwork config show`)."""
    out: dict[str, Any] = {
        "runtime": msgspec.to_builtins(config.runtime),
        "zenoh": msgspec.to_builtins(config.zenoh),
        "services": {},
    }
    for name, entry in config.services.items():
        table: dict[str, Any] = {"use": entry.use, "process": entry.process}
        cls = (service_types or {}).get(name)
        if cls is not None:
            table.update(msgspec.to_builtins(service_config(entry, cls, config.source)))
        else:
            table.update(entry.fields)
        out["services"][name] = table
    return out


def toml_value(v: object, strict: bool = False) -> str:
    """A value as inline TOML. Unknown types become strings, or a ConfigError when `strict`."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x, strict) for x in v) + "]"
    if isinstance(v, dict):
        items = (f"{json.dumps(k)} = {toml_value(x, strict)}" for k, x in v.items())
        return "{ " + ", ".join(items) + " }"
    if strict:
        raise ConfigError(f"cannot write {type(v).__name__} {v!r} to TOML")
    return json.dumps(str(v))
