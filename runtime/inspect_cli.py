"""`brickwork record|play|info|recover|topic|call`: the ros2 bag / ros2 topic of brickwork."""

from __future__ import annotations

import datetime as dt
import json
import signal
import sys
import threading
import time
from collections import deque
from pathlib import Path
from typing import Annotated, Any

import msgspec
import typer
import zenoh

from .cli import ConnectOpt, app, inspector_config
from .config import RuntimeConfig
from .errors import BrickworkError
from .messages import JSON, MSGPACK, split_encoding
from .node import zenoh_config
from .recording.mcapio import RecordingError

topic_app = typer.Typer(help="Live topics: list, echo, hz, bw.", no_args_is_help=True)
app.add_typer(topic_app, name="topic")

ConfigOpt = Annotated[
    Path | None, typer.Option("--config", "-c", help="Take Zenoh settings from this config.")
]


def _session(config: Path | None, connect: list[str] | None) -> tuple[zenoh.Session, RuntimeConfig]:
    cfg = inspector_config(config, connect)
    try:
        return zenoh.open(zenoh_config(cfg)), cfg
    except zenoh.ZError as exc:
        raise BrickworkError(f"cannot open a Zenoh session: {exc}") from None


def _stop_event() -> threading.Event:
    ev = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: ev.set())
    return ev


def _progress(enabled: bool):  # noqa: ANN202
    if not enabled:
        return None
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.percentage:>5.1f}%"),
        TimeRemainingColumn(),
        transient=True,
    )


@app.command("record")
def record_cmd(
    key_exprs: Annotated[
        list[str] | None, typer.Argument(help="Key expressions (default: <ns>/**).")
    ] = None,
    output: Annotated[Path | None, typer.Option("-o", "--output", help="MCAP file.")] = None,
    config: ConfigOpt = None,
    connect: ConnectOpt = None,
    duration: Annotated[
        float, typer.Option(help="Stop after this many seconds (0 = until Ctrl-C).")
    ] = 0.0,
) -> None:
    """Record Zenoh traffic to MCAP (zstd chunks, flushed every second)."""
    from .messages import load_plugins
    from .recording.recorder import Recorder

    for problem in load_plugins():
        print(f"warning: message types not loaded: {problem}", file=sys.stderr)
    session, cfg = _session(config, connect)
    ns = cfg.runtime.namespace
    keys_ = key_exprs or [f"{ns}/**"]
    out = output or Path("recordings") / f"{dt.datetime.now():%Y-%m-%d_%H-%M-%S}.mcap"
    stop = _stop_event()
    rec = Recorder(session, out, keys_)
    try:
        rec.start()
        print(f"recording {' '.join(keys_)} -> {out}", file=sys.stderr, flush=True)
        t0 = time.monotonic()
        while not stop.wait(0.2):
            if duration and time.monotonic() - t0 >= duration:
                break
        stats = rec.stop()
    finally:
        session.close()
    print(
        f"recorded {stats.written} messages ({stats.bytes_in / 1e6:.1f} MB) to {out}; "
        f"dropped {stats.dropped}"
        + (f"; {stats.undecodable} undecodable kept as base64" if stats.undecodable else ""),
        file=sys.stderr,
    )


@app.command("play")
def play_cmd(
    file: Annotated[Path, typer.Argument(help="MCAP file.")],
    rate: Annotated[float, typer.Option("--rate", "-r", help="Speed factor.")] = 1.0,
    max_speed: Annotated[bool, typer.Option("--max", help="As fast as possible.")] = False,
    loop: Annotated[bool, typer.Option("--loop", "-l")] = False,
    start_offset: Annotated[
        float, typer.Option("--start-offset", help="Skip the first S seconds.")
    ] = 0.0,
    topics: Annotated[
        list[str] | None, typer.Option("--topics", help="Only these key expressions.")
    ] = None,
    clock: Annotated[bool, typer.Option("--clock", help="Publish <ns>/sim/clock.")] = False,
    config: ConfigOpt = None,
    connect: ConnectOpt = None,
) -> None:
    """Play a recording back onto Zenoh with the original keys and timing."""
    from .recording.info import read_info
    from .recording.player import Player, PlayOptions, topic_to_key

    if rate <= 0:
        raise BrickworkError(f"--rate must be > 0, got {rate}")
    info = read_info(file)  # validates the file and tells what is readable
    if info.scan and info.scan.error:
        print(
            f"warning: {file}: {info.scan.error}; playing the {info.messages} readable messages",
            file=sys.stderr,
        )
    if topics:
        wanted = [zenoh.KeyExpr(t) for t in topics]
        keys_ = [k for k in (topic_to_key(c.topic) for c in info.channels.values()) if k]
        matched = [k for k in keys_ if any(w.intersects(zenoh.KeyExpr(k)) for w in wanted)]
        if not matched:
            raise RecordingError(f"{file}: no channel matches --topics {' '.join(topics)}")
    session, cfg = _session(config, connect)
    stop = _stop_event()
    bar = _progress(sys.stderr.isatty())
    try:
        opts = PlayOptions(
            rate=rate,
            max_speed=max_speed,
            loop=loop,
            start_offset=start_offset,
            topics=topics or [],
            clock=clock,
            namespace=cfg.runtime.namespace,
        )
        if bar is not None:
            with bar:
                task = bar.add_task(f"playing {file.name}", total=max(info.duration, 1e-9))
                player = Player(
                    session,
                    file,
                    opts,
                    progress=lambda t, _f: bar.update(task, completed=t),
                    should_stop=stop.is_set,
                )
                stats = player.run()
        else:
            stats = Player(session, file, opts, should_stop=stop.is_set).run()
    finally:
        session.close()
    if stats.unheard_keys:
        shown = ", ".join(sorted(stats.unheard_keys)[:5])
        more = f" and {len(stats.unheard_keys) - 5} more" if len(stats.unheard_keys) > 5 else ""
        print(
            f"warning: {file}: no subscriber for {shown}{more} (do these keys still exist?)",
            file=sys.stderr,
        )
    for topic in stats.missing_keys:
        print(
            f"warning: {file}: channel {topic!r} is not a valid Zenoh key; skipped", file=sys.stderr
        )
    speed = stats.recording_seconds / stats.wall_seconds if stats.wall_seconds > 0 else 0.0
    print(
        f"played {stats.published} messages, {stats.recording_seconds:.2f} s of recording in "
        f"{stats.wall_seconds:.2f} s ({speed:.1f}x)",
        file=sys.stderr,
    )


@app.command("info")
def info_cmd(
    file: Annotated[Path, typer.Argument(help="MCAP file.")],
    validate: Annotated[bool, typer.Option("--validate", help="Check chunk CRCs.")] = False,
) -> None:
    """Duration, start/end, size and per-channel count, rate and schema of a recording."""
    from .recording.info import format_info, read_info

    info = read_info(file, validate_crcs=validate)
    print(format_info(info))
    if info.scan and info.scan.error:
        print(
            f"warning: {file}: {info.scan.error}; showing the {info.messages} readable messages "
            f"(first {info.scan.bytes_read} of {info.size} bytes)",
            file=sys.stderr,
        )
        if validate:
            raise typer.Exit(1)


@app.command("recover")
def recover_cmd(
    file: Annotated[Path, typer.Argument(help="Truncated or unindexed MCAP file.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Where to write the mended file.")],
) -> None:
    """Rewrite a truncated or unindexed file into a valid, indexed one."""
    from .recording.info import recover

    res = recover(file, output)
    tail = f"; lost the rest: {res.error}" if res.error else ""
    print(f"recovered {res.messages} messages into {output}{tail}", file=sys.stderr)


# -- live inspection -----------------------------------------------------------------------


def _decode_any(payload: bytes, encoding: str) -> Any:
    mime, _ = split_encoding(encoding)
    if mime == MSGPACK:
        return msgspec.msgpack.decode(payload)
    if mime in (JSON, "text/json"):
        return msgspec.json.decode(payload)
    if mime.startswith("text/") or mime == "zenoh/string":
        return payload.decode("utf-8", "replace")
    return {"bytes": len(payload)}


def _strip_arrays(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _strip_arrays(x) for k, x in v.items()}
    if isinstance(v, list):
        return f"<array of {len(v)}>" if len(v) > 16 else [_strip_arrays(x) for x in v]
    if isinstance(v, bytes | bytearray):
        return f"<{len(v)} bytes>"
    return v


def _field(v: Any, path: str) -> Any:
    for part in path.split("."):
        if isinstance(v, dict) and part in v:
            v = v[part]
        elif isinstance(v, list) and part.isdigit() and int(part) < len(v):
            v = v[int(part)]
        else:
            raise BrickworkError(f"--field {path}: no field {part!r} in the message")
    return v


def _jsonable(v: Any) -> Any:
    return msgspec.to_builtins(v, enc_hook=lambda x: repr(x))


@topic_app.command("list")
def topic_list(
    verbose: Annotated[bool, typer.Option("-v", "--verbose")] = False,
    window: Annotated[float, typer.Option("--window", help="Listen this long (s).")] = 1.0,
    config: ConfigOpt = None,
    connect: ConnectOpt = None,
) -> None:
    """Keys that carry traffic now (sampled for --window seconds), with their schema."""
    session, cfg = _session(config, connect)
    seen: dict[str, list[Any]] = {}
    lock = threading.Lock()

    def cb(s: zenoh.Sample) -> None:
        with lock:
            e = seen.setdefault(str(s.key_expr), [str(s.encoding), 0, 0])
            e[1] += 1
            e[2] += len(s.payload)

    try:
        sub = session.declare_subscriber(f"{cfg.runtime.namespace}/**", cb)
        time.sleep(window)
        sub.undeclare()
    finally:
        session.close()
    for key in sorted(seen):
        enc, n, size = seen[key]
        _, schema = split_encoding(enc)
        if verbose:
            print(f"{key}  [{schema or enc}]  {n / window:.1f} Hz  {size / window / 1e3:.1f} kB/s")
        else:
            print(f"{key} [{schema or enc}]")


@topic_app.command("echo")
def topic_echo(
    key: Annotated[str, typer.Argument(help="Key expression.")],
    once: Annotated[bool, typer.Option("--once")] = False,
    field: Annotated[
        str | None, typer.Option("--field", "-f", help="a.b: print one field.")
    ] = None,
    no_arr: Annotated[bool, typer.Option("--no-arr", help="Summarise arrays and bytes.")] = False,
    timeout: Annotated[float, typer.Option(help="With --once: give up after (s).")] = 10.0,
    config: ConfigOpt = None,
    connect: ConnectOpt = None,
) -> None:
    """Print each message on KEY as JSON."""
    session, _ = _session(config, connect)
    q: deque[tuple[str, bytes, str]] = deque(maxlen=1000)
    got = threading.Event()
    stop = _stop_event()

    def cb(s: zenoh.Sample) -> None:
        q.append((str(s.key_expr), s.payload.to_bytes(), str(s.encoding)))
        got.set()

    try:
        sub = session.declare_subscriber(key, cb)
        t0 = time.monotonic()
        while not stop.is_set():
            if not got.wait(0.2):
                if once and time.monotonic() - t0 > timeout:
                    raise BrickworkError(f"{key}: nothing received within {timeout:g} s")
                continue
            got.clear()
            while q:
                k, payload, enc = q.popleft()
                try:
                    v = _decode_any(payload, enc)
                except (msgspec.DecodeError, UnicodeDecodeError) as exc:
                    print(f"warning: {k}: cannot decode {enc}: {exc}", file=sys.stderr)
                    continue
                if field:
                    v = _field(v, field)
                if no_arr:
                    v = _strip_arrays(v)
                print(f"--- {k} [{split_encoding(enc)[1] or enc}]")
                print(json.dumps(_jsonable(v), indent=2, default=str), flush=True)
                if once:
                    return
        sub.undeclare()
    finally:
        session.close()


def _rate_loop(
    key: str,
    window: int,
    config: Path | None,
    connect: list[str] | None,
    report: Any,
    duration: float,
) -> None:
    session, _ = _session(config, connect)
    times: deque[tuple[float, int]] = deque(maxlen=window)
    lock = threading.Lock()
    stop = _stop_event()

    def cb(s: zenoh.Sample) -> None:
        with lock:
            times.append((time.monotonic(), len(s.payload)))

    try:
        sub = session.declare_subscriber(key, cb)
        t0 = time.monotonic()
        while not stop.wait(1.0):
            with lock:
                snap = list(times)
            if len(snap) < 2:
                print("no new messages", flush=True)
            else:
                report(snap)
            if duration and time.monotonic() - t0 >= duration:
                break
        sub.undeclare()
    finally:
        session.close()


@topic_app.command("hz")
def topic_hz(
    key: str,
    window: Annotated[int, typer.Option("-w", "--window")] = 100,
    duration: Annotated[float, typer.Option(help="Stop after (s); 0 = Ctrl-C.")] = 0.0,
    config: ConfigOpt = None,
    connect: ConnectOpt = None,
) -> None:
    """Publishing rate of KEY over the last N messages."""

    def report(snap: list[tuple[float, int]]) -> None:
        ts = [t for t, _ in snap]
        gaps = [b - a for a, b in zip(ts, ts[1:], strict=False)]
        mean = sum(gaps) / len(gaps)
        sd = (sum((g - mean) ** 2 for g in gaps) / len(gaps)) ** 0.5
        print(
            f"average rate: {1 / mean:.3f}\n\tmin: {min(gaps):.3f}s max: {max(gaps):.3f}s "
            f"std dev: {sd:.5f}s window: {len(snap)}",
            flush=True,
        )

    _rate_loop(key, window, config, connect, report, duration)


@topic_app.command("bw")
def topic_bw(
    key: str,
    window: Annotated[int, typer.Option("-w", "--window")] = 100,
    duration: Annotated[float, typer.Option(help="Stop after (s); 0 = Ctrl-C.")] = 0.0,
    config: ConfigOpt = None,
    connect: ConnectOpt = None,
) -> None:
    """Bandwidth used by KEY over the last N messages."""

    def report(snap: list[tuple[float, int]]) -> None:
        span = snap[-1][0] - snap[0][0]
        total = sum(n for _, n in snap[1:])
        mean = sum(n for _, n in snap) / len(snap)
        print(
            f"{total / span / 1e3:.2f} KB/s from {len(snap)} messages\n\tMessage size mean: "
            f"{mean / 1e3:.2f} KB min: {min(n for _, n in snap) / 1e3:.2f} KB max: "
            f"{max(n for _, n in snap) / 1e3:.2f} KB",
            flush=True,
        )

    _rate_loop(key, window, config, connect, report, duration)


@app.command("call")
def call_cmd(
    key: Annotated[str, typer.Argument(help="RPC key, e.g. bw/ugv/arm/rpc/move_l")],
    request: Annotated[str, typer.Argument(help="Request as JSON.")] = "{}",
    timeout: Annotated[float, typer.Option(help="Seconds to wait.")] = 5.0,
    config: ConfigOpt = None,
    connect: ConnectOpt = None,
) -> None:
    """Call an RPC with a JSON request and print the reply as JSON."""
    try:
        msgspec.json.decode(request.encode())
    except msgspec.DecodeError as exc:
        raise BrickworkError(f"request is not valid JSON: {exc}") from None
    session, _ = _session(config, connect)
    try:
        time.sleep(0.3)  # let the session mesh before querying
        replies = list(
            session.get(
                key,
                payload=request.encode(),
                encoding=zenoh.Encoding("application/json"),
                timeout=timeout,
            )
        )
    finally:
        session.close()
    if not replies:
        raise BrickworkError(f"{key}: no reply within {timeout:g} s (is the service running?)")
    r = replies[0]
    if r.ok is not None:
        v = _decode_any(r.ok.payload.to_bytes(), str(r.ok.encoding))
        print(json.dumps(_jsonable(v), indent=2, default=str))
        return
    payload = r.err.payload.to_bytes()
    try:
        err = _decode_any(payload, str(r.err.encoding))
        text = f"{err['kind']}: {err['message']}" if isinstance(err, dict) else str(err)
    except Exception:
        text = payload.decode("utf-8", "replace")
    raise BrickworkError(f"{key}: remote {text}")
