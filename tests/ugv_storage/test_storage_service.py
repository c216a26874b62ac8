"""The storage service over Zenoh, moving belt drives on the Dynamixel emulator."""

from __future__ import annotations

import asyncio
import signal
import subprocess
import sys
from pathlib import Path
from typing import TypeVar

import pytest

from drivers.dynamixel import control_table as ct
from drivers.dynamixel.emulator import UGV_SERVOS, EmulatedBus
from runtime import Message, Node, RemoteError, RpcTimeout
from runtime.testing import node_pair, running
from services.ugv_storage.messages import Empty, MoveCompartment, StorageState
from services.ugv_storage.service import StorageConfig, StorageService

M = TypeVar("M", bound=Message)

pytestmark = pytest.mark.timeout(40)

KEY = "bw/ugv/storage/rpc/move_compartment"


async def until_served(
    node: Node, key: str, req: Message, resp: type[M], timeout: float = 10.0
) -> M:
    """Call `key` until it answers: a queryable declared in setup() takes a moment to reach
    the other session, and a query that finds no queryable ends at once with RpcTimeout."""
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout
    while True:
        try:
            return await node.call(key, req, resp, timeout=1.0)
        except RpcTimeout:
            if loop.time() > end:
                raise
            await asyncio.sleep(0.05)


def test_move_compartment_brings_the_bin_into_reach_and_validates_requests() -> None:
    async def main() -> None:
        with EmulatedBus(UGV_SERVOS) as bus:
            cfg = StorageConfig(port=bus.path, speed=1.0)
            async with node_pair(host="127.0.0.33") as (a, b):
                async with running(StorageService, cfg, a):
                    await until_served(b, "bw/ugv/storage/rpc/state", Empty(), StorageState)
                    sub = b.subscribe("bw/ugv/storage/state", StorageState, maxsize=4)
                    st = await b.call(
                        KEY, MoveCompartment(compartment=1, bin=4), StorageState, timeout=10
                    )
                    assert st.positions[1] == 4
                    assert st.belt[1] == pytest.approx(-0.41, abs=0.002)
                    assert bus.position(6) == pytest.approx(-0.41 * 4096, abs=9)
                    assert bus.position(5) == pytest.approx(0, abs=1)  # the others stay put
                    state = await sub.recv(timeout=3)
                    assert len(state.positions) == 3
                    with pytest.raises(RemoteError, match="bin 7 outside 0..4") as info:
                        await b.call(KEY, MoveCompartment(compartment=0, bin=7), StorageState)
                    assert info.value.kind == "ValueError"
                    # A hardware error mid-job is a typed error; the servo is rebooted, and works.
                    bus.inject_hardware_error(7, ct.HW_OVERLOAD)
                    with pytest.raises(RemoteError, match="id 7: hardware error 0x20") as info:
                        await b.call(
                            KEY, MoveCompartment(compartment=2, bin=0), StorageState, timeout=10
                        )
                    assert info.value.kind == "HardwareError"
                    st = await b.call(
                        KEY, MoveCompartment(compartment=2, bin=0), StorageState, timeout=10
                    )
                    assert st.positions[2] == 0

    asyncio.run(main())


def test_a_servo_that_does_not_answer_fails_setup_with_a_clear_error() -> None:
    async def main() -> None:
        with EmulatedBus(UGV_SERVOS[:5]) as bus:  # ids 6 and 7 missing
            async with node_pair(host="127.0.0.33") as (a, _):
                svc = StorageService(a, StorageConfig(port=bus.path))
                try:
                    with pytest.raises(Exception, match="id 6: no status packet"):
                        await svc.setup()
                finally:
                    await svc.shutdown()

    asyncio.run(main())


def test_storage_drives_the_peer_started_from_the_command_line() -> None:
    """The same service against `brickwork peer dynamixel` in its own process."""
    proc = subprocess.Popen(
        [str(Path(sys.executable).parent / "brickwork"), "peer", "dynamixel"],
        stdout=subprocess.PIPE,
        text=True,
    )

    async def main(path: str) -> None:
        async with node_pair(host="127.0.0.33") as (a, b):
            async with running(StorageService, StorageConfig(port=path, speed=1.0), a):
                await until_served(b, "bw/ugv/storage/rpc/state", Empty(), StorageState)
                st = await b.call(
                    KEY, MoveCompartment(compartment=0, bin=1), StorageState, timeout=10
                )
                assert st.positions[0] == 1
                assert st.belt[0] == pytest.approx(0.205, abs=0.002)

    try:
        line = proc.stdout.readline().split()
        assert line[0] == "ready"
        asyncio.run(main(line[1]))
    finally:
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=5) == 0
