"""Fixtures for the UR driver tests: a fake controller process per module, on its own address.

Addresses (the arm's allotment is 127.0.0.10-29): .20 rtde contract, .21 driver, .22 controller
kill/restart, .23 and .25 peer CLI, .29 stays empty (no controller); tests/ugv_arm uses .24,
.26, .27. Clients must disconnect before a fake stops.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from drivers.ur.peer import FakeUrProcess

TIME_SCALE = 10.0  # motions run ten times faster than real time
UNLOCK_DELAY = 1.0  # simulated seconds before a protective stop may be unlocked (real: 5 s)


@pytest.fixture(scope="module")
def fake_ur(request: pytest.FixtureRequest) -> Iterator[FakeUrProcess]:
    host = request.module.HOST
    fake = FakeUrProcess(host, time_scale=TIME_SCALE, unlock_delay=UNLOCK_DELAY).start()
    try:
        yield fake
    finally:
        fake.stop()
