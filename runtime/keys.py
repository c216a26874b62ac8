"""Key expressions: `<namespace>/<robot>/<node>/<stream>`, RPCs under `<node>/rpc/<method>`.

Services take their keys from here and from config, never from literals scattered around.
"""

from __future__ import annotations

from typing import Final

SIM_CLOCK: Final = "sim/clock"  # under the namespace: bw/sim/clock
PRESENCE: Final = "presence"  # liveliness tokens: <ns>/presence/<robot>/<service>


def join(*parts: str) -> str:
    """Join key chunks, dropping empty ones and stray slashes."""
    return "/".join(p.strip("/") for p in parts if p and p.strip("/"))


def rpc(namespace: str, robot: str, node: str, method: str) -> str:
    return join(namespace, robot, node, "rpc", method)


def presence(namespace: str, robot: str = "*", service: str = "*") -> str:
    return join(namespace, PRESENCE, robot, service)


def sim_clock(namespace: str = "bw") -> str:
    return join(namespace, SIM_CLOCK)
