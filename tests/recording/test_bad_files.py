"""Truncated, foreign, corrupt and non-MCAP files: one-line errors, never a traceback."""

import random
import subprocess
import sys
from pathlib import Path

import pytest
import zenoh
from mcap.writer import CompressionType, Writer

from runtime.node import zenoh_config
from runtime.recording.info import read_info, recover
from runtime.recording.player import Player, PlayOptions
from runtime.testing import loopback_config

pytestmark = pytest.mark.timeout(60)
CLI = [sys.executable, "-c", "import sys; from runtime.cli import main; sys.exit(main())"]


def make_file(path: Path, n: int = 2000, chunk: int = 16 * 1024) -> Path:
    rng = random.Random(7)
    with path.open("wb") as f:
        w = Writer(f, chunk_size=chunk, compression=CompressionType.ZSTD)
        w.start()
        sid = w.register_schema("test.Json", "jsonschema", b'{"type":"object"}')
        a = w.register_channel("bw/test/a", "json", sid)
        b = w.register_channel("bw/test/b", "json", sid)
        for i in range(n):
            t = 1_000_000_000 + i * 10_000_000
            pad = rng.randbytes(40).hex()  # incompressible, so chunks fill most of the file
            w.add_message(a if i % 2 else b, t, f'{{"i": {i}, "pad": "{pad}"}}'.encode(), t)
        w.finish()
    return path


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("fraction", [0.2, 0.5, 0.9, 0.999])
def test_truncated_files_are_read_up_to_the_damage(tmp_path, fraction):
    src = make_file(tmp_path / "full.mcap")
    data = src.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * fraction)])
    info = read_info(cut)
    assert info.scan.error is not None
    assert 0 < info.messages <= 2000
    assert info.messages >= int(2000 * fraction) - 400  # at most ~one chunk lost
    r = cli("info", str(cut))
    assert r.returncode == 0
    assert "Traceback" not in r.stderr
    assert r.stderr.startswith(f"warning: {cut}: ")
    assert f"showing the {info.messages} readable messages" in r.stderr
    fixed = tmp_path / "fixed.mcap"
    res = recover(cut, fixed)
    assert res.messages == info.messages
    assert read_info(fixed).scan.error is None


def test_truncated_file_plays_what_is_readable(tmp_path):
    src = make_file(tmp_path / "full.mcap", n=200, chunk=1024)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(src.read_bytes()[: src.stat().st_size // 2])
    s = zenoh.open(zenoh_config(loopback_config()))
    try:
        st = Player(s, cut, PlayOptions(max_speed=True)).run()
    finally:
        s.close()
    assert 0 < st.published < 200
    r = cli("play", "--max", str(cut), "-e", "tcp/127.0.0.1:1")
    assert r.returncode == 0, r.stderr
    assert "warning:" in r.stderr and "playing the" in r.stderr


def test_not_mcap_and_missing_files(tmp_path):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not a recording at all" * 10)
    for verb in (["info"], ["play", "--max"], ["recover", "-o", str(tmp_path / "o.mcap")]):
        r = cli(*verb, str(junk))
        assert r.returncode != 0
        assert r.stderr.strip() == f"error: {junk}: not an MCAP file (bad magic bytes)"
    r = cli("info", str(tmp_path / "missing.mcap"))
    assert r.returncode != 0 and "no such file" in r.stderr and "Traceback" not in r.stderr


def test_corrupt_chunk_is_found_by_validate(tmp_path):
    src = make_file(tmp_path / "full.mcap")
    data = bytearray(src.read_bytes())
    mid = len(data) // 2
    data[mid : mid + 64] = bytes(64)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    r = cli("info", "--validate", str(bad))
    assert r.returncode == 1
    assert "Traceback" not in r.stderr
    assert f"warning: {bad}: " in r.stderr


def test_unknown_topic_filter_is_an_error(tmp_path):
    src = make_file(tmp_path / "full.mcap", n=10)
    r = cli("play", "--max", "--topics", "bw/nothing/here", str(src), "-e", "tcp/127.0.0.1:1")
    assert r.returncode != 0
    assert "no channel matches --topics bw/nothing/here" in r.stderr


def test_recording_written_by_foxglove_sdk_is_read_and_played(tmp_path):
    import foxglove
    from foxglove.messages import Log, LogLevel

    path = tmp_path / "fox.mcap"
    with foxglove.open_mcap(str(path)):
        ch = foxglove.channels.LogChannel("/bw/test/log")
        for i in range(20):
            ch.log(
                Log(message=f"hello {i}", level=LogLevel.Info),
                log_time=1_000_000_000 + i * 1_000_000,
            )
            foxglove.log("/bw/test/json", {"i": i}, log_time=1_000_000_000 + i * 1_000_000)
    info = read_info(path)
    assert info.messages == 40
    assert {c.schema for c in info.channels.values()} >= {"foxglove.Log"}
    s = zenoh.open(zenoh_config(loopback_config()))
    try:
        st = Player(s, path, PlayOptions(max_speed=True)).run()
    finally:
        s.close()
    assert st.published == 40
    r = cli("info", str(path))
    assert r.returncode == 0 and "foxglove.Log" in r.stdout


@pytest.mark.parametrize("cut", [None, 0.31, 0.77])
def test_parallel_scan_yields_what_a_serial_scan_does(tmp_path, cut):
    """Chunks are decompressed ahead in worker threads: the messages, their order, and where
    a damaged file stops must not depend on how many workers there are."""
    from runtime.recording.mcapio import ScanResult, scan

    path = make_file(tmp_path / "many.mcap")
    if cut is not None:
        data = path.read_bytes()
        path.write_bytes(data[: int(len(data) * cut)])
    seen = {}
    for workers in (1, 2, 4):
        res = ScanResult(path, 0)
        msgs = [
            (c.topic, m.sequence, m.data) for _, c, m in scan(path, result=res, workers=workers)
        ]
        seen[workers] = (msgs, res.error is None, res.bytes_read)
    assert seen[1][0], "the file holds messages"
    assert seen[1] == seen[2] == seen[4]
    assert seen[1][1] == (cut is None)
    if cut is None:
        assert [int(d[6 : d.index(b",")]) for _, _, d in seen[1][0]] == list(range(2000))
