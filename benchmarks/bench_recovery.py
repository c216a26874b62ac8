"""The kill campaign as a benchmark: SIGKILL each machine's process N times (at random moments,
right after an RPC changed the world, and on entering states), restart it, finish every mission
and check its store against the world's ground truth.

    python benchmarks/bench_recovery.py --kills 200 --seed 1 --json

Last line: one JSON object with kills, missions_completed, bricks_lost, bricks_duplicated,
bricks_placed_twice, restart_ms_p50, restart_ms_p95 (process start to its next action),
summed over both machines (per robot under "per_robot").
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kills", type=int, default=200, help="kills per machine")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--robot", choices=["ugv", "uav", "both"], default="both")
    ap.add_argument(
        "--uav-bricks", type=int, default=10, help="UAV mission length (0 = whole blueprint)"
    )
    ap.add_argument("--json", action="store_true", help="progress on stderr, the JSON line last")
    a = ap.parse_args()
    if a.kills < 1:
        print("error: --kills must be >= 1", file=sys.stderr)
        return 2
    from fsm.testbed.campaign import campaign

    log = (lambda m: print(m, file=sys.stderr)) if a.json else print
    robots = ["ugv", "uav"] if a.robot == "both" else [a.robot]
    missions = {"ugv": {}, "uav": {"bricks": a.uav_bricks}}
    t0 = time.time()
    with tempfile.TemporaryDirectory(prefix="bench_recovery_") as work:
        results = [
            asyncio.run(
                campaign(r, a.kills, a.seed + i, Path(work) / r, mission=missions[r], log=log)
            )
            for i, r in enumerate(robots)
        ]
    out = {k: sum(r[k] for r in results) for k in
           ("kills", "missions_completed", "missions_failed", "bricks_lost", "bricks_duplicated",
            "bricks_placed_twice")}  # fmt: skip
    samples = [x for r in results for x in r["restart_ms"]] or [0.0]
    out["restart_ms_p50"] = round(statistics.median(samples), 1)
    out["restart_ms_p95"] = (
        round(statistics.quantiles(samples, n=20)[18], 1) if len(samples) > 1 else samples[0]
    )
    out["seconds"] = round(time.time() - t0, 1)
    out["per_robot"] = {r["robot"]: {k: v for k, v in r.items() if k not in ("robot", "restart_ms")}
                        for r in results}  # fmt: skip
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
