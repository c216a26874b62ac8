"""The simulator's costs: one VLP-16 revolution of the UGV pile scene (ray casting + 75 packets),
one 1280 x 720 RGB + depth frame of the UAV pile scene, one world step with a held and a
stored brick.

Last line: one JSON object with vlp16_rev_ms, rgbd_frame_ms, world_step_us (medians), and
the minima as *_min and the process CPU time as *_cpu_ms; the machine is shared, so the
minimum is the better estimate of cost.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import numpy as np


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _time(fn, n: int, cpu: list[float] | None = None) -> list[float]:
    """Wall time per call; `cpu` gets the process CPU time per call (all threads), which a
    shared machine's load inflates less than wall time."""
    fn()  # warm caches (textures, noise pools, BVH)
    out = []
    for _ in range(n):
        t, c = time.perf_counter(), time.process_time()
        fn()
        out.append(time.perf_counter() - t)
        if cpu is not None:
            cpu.append(time.process_time() - c)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="progress to stderr, JSON last")
    ap.add_argument("--repeat", type=int, default=30)
    args = ap.parse_args()

    from services.sim import scenes
    from services.sim.camera import Intrinsics, render_rgbd
    from services.sim.geometry import pose
    from services.sim.lidar import Vlp16Sim
    from services.sim.state import WorldState

    scene = scenes.ugv_pile_scene(0)
    T = scenes.ugv_scan_pose(scene)
    sim = Vlp16Sim(scene, seed=0)
    n_packets = len(sim.packets(T))
    _log(f"vlp16: {n_packets} packets per revolution, {len(sim.points(T))} points")
    lidar_cpu: list[float] = []
    lidar = _time(lambda: sim.packets(T), args.repeat, lidar_cpu)
    _log(f"vlp16_rev_ms median {1e3 * statistics.median(lidar):.2f}")

    pile, T_cam = scenes.uav_pile_view(0, 3.0)
    K = Intrinsics()
    seeds = iter(range(10**6))
    rgbd_cpu: list[float] = []
    rgbd = _time(lambda: render_rgbd(pile, T_cam, K, seed=next(seeds)), args.repeat, rgbd_cpu)
    _log(f"rgbd_frame_ms median {1e3 * statistics.median(rgbd):.2f}")

    world = WorldState(scenes.ugv_pile_scene(1))
    b = next(x for x in world.scene.bricks if x.id.startswith("ugv-R"))
    base = pose(-12.0, -12.0)
    world.set_robot_pose("ugv", base)
    world.set_tcp("ugv_gripper", np.linalg.inv(base) @ b.pose @ pose(0, 0, 0.1))
    assert world.set_magnet("ugv_gripper", True) is not None
    k = [0]

    def step() -> None:
        k[0] += 1
        world.set_robot_pose("ugv", pose(-12.0 + 1e-4 * k[0], -12.0, 0.0, 1e-4 * k[0]))
        world.step()

    steps = _time(step, 2000)
    _log(f"world_step_us median {1e6 * statistics.median(steps):.1f}")

    result = {
        "vlp16_rev_ms": round(1e3 * statistics.median(lidar), 3),
        "rgbd_frame_ms": round(1e3 * statistics.median(rgbd), 3),
        "world_step_us": round(1e6 * statistics.median(steps), 2),
        "vlp16_rev_ms_min": round(1e3 * min(lidar), 3),
        "rgbd_frame_ms_min": round(1e3 * min(rgbd), 3),
        "world_step_us_min": round(1e6 * min(steps), 2),
        "vlp16_rev_cpu_ms": round(1e3 * statistics.median(lidar_cpu), 3),
        "rgbd_frame_cpu_ms": round(1e3 * statistics.median(rgbd_cpu), 3),
        "vlp16_packets_per_rev": n_packets,
    }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
