"""record -> play over real sessions on loopback: equal messages, same order, same timing."""

import asyncio
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from runtime import Message, Node, Policy
from runtime.foxglove import PointCloud
from runtime.messages import Time
from runtime.recording.info import read_info
from runtime.recording.player import Player, PlayOptions
from runtime.recording.recorder import Recorder
from runtime.testing import free_tcp_endpoint, loopback_config

pytestmark = pytest.mark.timeout(90)
CLI = [sys.executable, "-c", "import sys; from runtime.cli import main; sys.exit(main())"]


class Reading(Message):
    __schema__ = "test.rec.Reading"
    seq: int
    value: float
    tag: str = ""


def cloud(i: int) -> PointCloud:
    pts = np.zeros(100, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
    pts["x"] = i
    return PointCloud.from_array(pts, Time(sec=i), "lidar")


async def publish_session(node: Node, n: int, period: float) -> list[tuple[str, Message, float]]:
    pr = node.publisher("bw/test/reading", Reading, block=True)
    pc = node.publisher("bw/test/cloud", PointCloud, block=True)
    sent = []
    t0 = time.monotonic()
    for i in range(n):
        await asyncio.sleep(max(0.0, t0 + i * period - time.monotonic()))
        if i % 3 == 0:
            m = cloud(i)
            pc.put(m)
            sent.append(("bw/test/cloud", m, time.monotonic() - t0))
        m = Reading(seq=i, value=i * 0.5, tag="x" * (i % 5))
        pr.put(m)
        sent.append(("bw/test/reading", m, time.monotonic() - t0))
    return sent


def record_in_process(ep: str, path: Path, n: int = 60, period: float = 0.02):
    async def go():
        async with Node.open(loopback_config(listen=[ep]), name="pub") as node:
            rec_node_cfg = loopback_config(connect=[ep])
            import zenoh

            from runtime.node import zenoh_config

            s = zenoh.open(zenoh_config(rec_node_cfg))
            rec = Recorder(s, path, ["bw/**"])
            rec.start()
            await asyncio.sleep(0.4)
            sent = await publish_session(node, n, period)
            await asyncio.sleep(0.3)
            stats = rec.stop()
            s.close()
            return sent, stats

    return asyncio.run(go())


def test_replay_delivers_equal_messages_in_order_with_original_timing(tmp_path):
    path = tmp_path / "run.mcap"
    sent, stats = record_in_process(free_tcp_endpoint(), path)
    assert stats.dropped == 0
    assert stats.written == len(sent)
    info = read_info(path)
    assert info.messages == len(sent)
    schemas = {c.topic: c.schema for c in info.channels.values()}
    assert schemas == {
        "bw/test/reading": "test.rec.Reading",
        "bw/test/cloud": "foxglove.PointCloud",
    }

    ep = free_tcp_endpoint()

    async def go():
        async with Node.open(loopback_config(listen=[ep]), name="sub") as node:
            sr = node.subscribe("bw/test/reading", Reading, maxsize=1000, policy=Policy.BLOCK)
            sc = node.subscribe("bw/test/cloud", PointCloud, maxsize=1000, policy=Policy.BLOCK)
            got: list[tuple[str, Message, float]] = []

            async def drain(sub, key):
                while True:
                    m = await sub.recv()
                    got.append((key, m, time.monotonic()))

            tasks = [
                asyncio.create_task(drain(sr, "bw/test/reading")),
                asyncio.create_task(drain(sc, "bw/test/cloud")),
            ]
            import zenoh

            from runtime.node import zenoh_config

            s = zenoh.open(zenoh_config(loopback_config(connect=[ep])))
            await asyncio.sleep(0.4)
            player = Player(s, path, PlayOptions(rate=1.0))
            stats = await asyncio.to_thread(player.run)
            await asyncio.sleep(0.3)
            s.close()
            for t in tasks:
                t.cancel()
            return got, stats

    got, pstats = asyncio.run(go())
    assert pstats.published == len(sent)
    for key in ("bw/test/reading", "bw/test/cloud"):
        s_msgs = [(m, t) for k, m, t in sent if k == key]
        g_msgs = [(m, t) for k, m, t in got if k == key]
        assert [m for m, _ in g_msgs] == [m for m, _ in s_msgs]
    # Relative timing: what a live subscriber saw (the recorder's receive times) against what
    # the replay subscriber sees, at rate 1.
    from runtime.recording.mcapio import scan

    t_log = sorted(m.log_time / 1e9 for _, _, m in scan(path))
    t_got = sorted(t for _, _, t in got)
    # against the median offset, not the first message's: one slow first delivery (route set-up
    # on a loaded machine) must not shift every other message's error
    offsets = sorted(g - log for log, g in zip(t_log, t_got, strict=True))
    offset = offsets[len(offsets) // 2]
    errs = sorted(abs(g - log - offset) for log, g in zip(t_log, t_got, strict=True))
    p95 = errs[int(0.95 * len(errs))]
    assert p95 < 0.005, f"p95 timing error {p95 * 1e3:.2f} ms"
    assert errs[-1] < 0.02, f"max timing error {errs[-1] * 1e3:.2f} ms"


def test_rate_start_offset_topics_and_loop(tmp_path):
    path = tmp_path / "run.mcap"
    record_in_process(free_tcp_endpoint(), path, n=30, period=0.02)
    info = read_info(path)

    def play(opts: PlayOptions):
        ep = free_tcp_endpoint()
        import zenoh

        from runtime.node import zenoh_config

        a = zenoh.open(zenoh_config(loopback_config(listen=[ep])))
        b = zenoh.open(zenoh_config(loopback_config(connect=[ep])))
        got = []
        sub = a.declare_subscriber("bw/**", lambda s: got.append(str(s.key_expr)))
        time.sleep(0.3)
        st = Player(b, path, opts).run()
        time.sleep(0.2)
        sub.undeclare()
        b.close()
        a.close()
        return got, st

    got1, st1 = play(PlayOptions(rate=1.0))
    got2, st2 = play(PlayOptions(rate=4.0))
    assert len(got1) == len(got2) == info.messages
    assert st2.wall_seconds < st1.wall_seconds / 2.5
    got3, _ = play(PlayOptions(max_speed=True, topics=["bw/test/cloud"]))
    assert set(got3) == {"bw/test/cloud"} and len(got3) == 10
    got4, st4 = play(PlayOptions(max_speed=True, start_offset=0.3))
    assert 0 < len(got4) < info.messages


def test_loop_repeats_until_stopped(tmp_path):
    path = tmp_path / "run.mcap"
    record_in_process(free_tcp_endpoint(), path, n=10, period=0.01)
    import zenoh

    from runtime.node import zenoh_config

    s = zenoh.open(zenoh_config(loopback_config()))
    t0 = time.monotonic()
    st = Player(
        s,
        path,
        PlayOptions(max_speed=True, loop=True),
        should_stop=lambda: time.monotonic() - t0 > 0.5,
    ).run()
    s.close()
    assert st.loops >= 3
    assert st.published >= 3 * read_info(path).messages


def wait_ready(proc: subprocess.Popen) -> None:
    """The recorder says `recording … -> FILE` once it subscribes; then let declarations spread."""
    line = proc.stderr.readline()
    while line.startswith("warning: "):
        line = proc.stderr.readline()
    assert line.startswith("recording "), line
    time.sleep(0.5)


def test_sigkill_mid_record_loses_at_most_the_last_second(tmp_path):
    ep = free_tcp_endpoint()
    out = tmp_path / "killed.mcap"

    async def go():
        async with Node.open(loopback_config(listen=[ep]), name="pub") as node:
            proc = subprocess.Popen(
                [*CLI, "record", "-o", str(out), "-e", ep, "bw/**"],
                stderr=subprocess.PIPE,
                text=True,
            )
            await asyncio.to_thread(wait_ready, proc)
            pub = node.publisher("bw/test/reading", Reading, block=True)
            t0 = time.monotonic()
            n = 0
            while time.monotonic() - t0 < 3.0:
                pub.put(Reading(seq=n, value=0.0))
                n += 1
                await asyncio.sleep(0.005)
            proc.send_signal(signal.SIGKILL)
            proc.wait(10)
            return n

    n = asyncio.run(go())
    r = subprocess.run([*CLI, "info", str(out)], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    assert "truncated" in r.stderr or "unreadable" in r.stderr
    info = read_info(out)
    # at ~200 msg/s, losing at most the last second (+ one flush period of slack)
    assert info.messages >= n - 2 * 200, (info.messages, n)
    fixed = tmp_path / "fixed.mcap"
    r = subprocess.run(
        [*CLI, "recover", str(out), "-o", str(fixed)], capture_output=True, text=True, timeout=30
    )
    assert r.returncode == 0, r.stderr
    from mcap.reader import make_reader

    with fixed.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary.statistics.message_count == info.messages


def test_sigterm_finishes_the_file_cleanly(tmp_path):
    ep = free_tcp_endpoint()
    out = tmp_path / "clean.mcap"

    async def go():
        async with Node.open(loopback_config(listen=[ep]), name="pub") as node:
            proc = subprocess.Popen(
                [*CLI, "record", "-o", str(out), "-e", ep], stderr=subprocess.PIPE, text=True
            )
            await asyncio.to_thread(wait_ready, proc)
            pub = node.publisher("bw/test/reading", Reading, block=True)
            for i in range(100):
                pub.put(Reading(seq=i, value=0.0))
                await asyncio.sleep(0.002)
            await asyncio.sleep(0.3)
            proc.send_signal(signal.SIGTERM)
            _, err = proc.communicate(timeout=10)
            return proc.returncode, err

    rc, err = asyncio.run(go())
    assert rc == 0, err
    assert "recorded 100 messages" in err and "dropped 0" in err
    from mcap.reader import make_reader

    with out.open("rb") as f:
        assert make_reader(f).get_summary().statistics.message_count == 100


def test_play_with_clock_drives_a_sim_clock_node_in_recording_time(tmp_path):
    path = tmp_path / "run.mcap"
    record_in_process(free_tcp_endpoint(), path, n=30, period=0.02)
    from runtime.recording.mcapio import scan

    log_times = [m.log_time / 1e9 for _, _, m in scan(path)]
    ep = free_tcp_endpoint()

    async def go():
        async with Node.open(loopback_config(listen=[ep], clock="sim"), name="svc") as node:
            import zenoh

            from runtime.node import zenoh_config

            s = zenoh.open(zenoh_config(loopback_config(connect=[ep])))
            await asyncio.sleep(0.4)
            seen = []

            async def watch():
                while True:
                    await node.clock.sleep(0.005)
                    seen.append(node.clock.now())

            task = asyncio.create_task(watch())
            st = await asyncio.to_thread(Player(s, path, PlayOptions(rate=1.0, clock=True)).run)
            await asyncio.sleep(0.2)
            task.cancel()
            s.close()
            return seen, st

    seen, st = asyncio.run(go())
    assert seen, "the sim clock never advanced"
    assert log_times[0] - 0.05 <= seen[0] and seen[-1] <= log_times[-1] + 0.05
    assert seen[-1] - seen[0] > 0.5 * (log_times[-1] - log_times[0])
