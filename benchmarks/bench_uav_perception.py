"""UAV brick perception, tracking and wall localisation on the simulator's renderings.

Brick frames: a down camera 2-8 m above the UAV pile, moved and rolled at random so bricks
appear at every yaw and some only partly in view; a fifth of the frames over-exposed.
Frames come in flights of ten over one scene, which feed the tracker. Wall views: the
simulator's views of the W, plus views of a W-shaped structure behind the netting
(outside the geofence), with a prior near it, which must never be accepted.

frame_ms_* is the single-thread CPU time (thread_time, cv2.setNumThreads(1)) of patch
segmentation + brick detection + PnP on one 1280 x 720 frame; the wall-clock figure is
reported as frame_wall_ms_p50 (the machine is shared, so it is noisier).
Last line: one JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter

import cv2
import numpy as np

from services.sim.camera import Intrinsics, render
from services.sim.geometry import look_at, pose
from services.sim.layout import ArenaLayout, uav_wall_polyline
from services.sim.scenes import uav_pile_view, uav_wall_view
from services.sim.world import Box
from services.tracking.mht import Measurement, MultiHypothesisTracker, fold
from services.uav_perception.camera import CameraModel
from services.uav_perception.pipeline import (
    BrickPipeline,
    PipelineParams,
    refine_with_depth,
    to_world,
)
from services.uav_perception.wall import localise_wall
from services.uav_perception.wall_lines import DepthView
from services.vocab import PATCH_SIZE, UAV_WALL_DEPTH, UAV_WALL_HEIGHT

FLIGHT = 10  # frames per simulated flight over one scene


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _roll(T: np.ndarray, angle: float, shift: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    out = T.copy()
    out[:3, :3] = T[:3, :3] @ R
    out[:2, 3] += shift
    return out


def _patch_corners(T_world_brick: np.ndarray) -> np.ndarray:
    a, b = PATCH_SIZE[0] / 2, PATCH_SIZE[1] / 2
    local = np.array([[a, b, 0.1, 1], [-a, b, 0.1, 1], [-a, -b, 0.1, 1], [a, -b, 0.1, 1]])
    return (T_world_brick @ local.T).T[:, :3]


def _fully_in_view(scene, T_world_cam, K: Intrinsics, frame) -> set[int]:
    T_cw = np.linalg.inv(T_world_cam)
    seen = set(np.unique(frame.brick_index[frame.patch]).tolist())
    out = set()
    for i in seen:
        if i < 0:
            continue
        p = _patch_corners(scene.bricks[i].pose) @ T_cw[:3, :3].T + T_cw[:3, 3]
        if (p[:, 2] <= 0).any():
            continue
        uv = p[:, :2] / p[:, 2:3] * [K.fx, K.fy] + [K.cx, K.cy]
        if (uv[:, 0] > 3).all() and (uv[:, 0] < K.width - 4).all():
            if (uv[:, 1] > 3).all() and (uv[:, 1] < K.height - 4).all():
                out.add(int(i))
    return out


def bench_bricks(seed: int, n_frames: int, K: Intrinsics, cam: CameraModel) -> dict:
    rng = np.random.default_rng(seed)
    pipe = BrickPipeline(cam, PipelineParams(use_marker=False))
    stats = Counter()
    cpu_ms, wall_ms, pos_err, yaw_err, pnp_err, track_err = [], [], [], [], [], []
    reasons = Counter()
    tracker = None
    for i in range(n_frames):
        flight = i // FLIGHT
        height = rng.uniform(2.0, 8.0)
        scene, T = uav_pile_view(seed * 1000 + flight, height)
        T = _roll(T, rng.uniform(-np.pi, np.pi), rng.uniform(-1.5, 1.5, 2))
        over = rng.uniform(0.2, 0.6) if rng.uniform() < 0.2 else 0.0
        frame = render(scene, T, K, seed=seed * 100000 + i, overexposure=over)
        c0, w0 = time.thread_time(), time.perf_counter()
        up_cam = T[:3, :3].T @ np.array([0.0, 0.0, 1.0])  # the autopilot's attitude
        res = pipe.process(frame.rgb, None, up_cam)
        cpu_ms.append((time.thread_time() - c0) * 1e3)
        wall_ms.append((time.perf_counter() - w0) * 1e3)
        reasons.update(res.reasons)
        pnp_pos = [(T @ d.T_cam_brick)[:3, 3] for d in res.detections]
        refine_with_depth(res.detections, frame.depth, pipe.params, reasons)
        truth = _fully_in_view(scene, T, K, frame)
        stats["gt"] += len(truth)
        hit = set()
        for d, p_pnp in zip(res.detections, pnp_pos, strict=True):
            u, v = np.rint(d.corners.mean(axis=0)).astype(int)
            bi = int(frame.brick_index[v, u]) if frame.patch[v, u] else -1
            stats["det"] += 1
            if bi < 0 or bi in hit:
                stats["fp"] += 1
                continue
            hit.add(bi)
            b = scene.bricks[bi]
            stats["tp"] += 1
            stats["colour_ok"] += int(b.type == d.type)
            Tw = T @ d.T_cam_brick
            pos_err.append(np.linalg.norm(Tw[:3, 3] - b.pose[:3, 3]))
            pnp_err.append(np.linalg.norm(p_pnp - b.pose[:3, 3]))
            yaw = np.arctan2(Tw[1, 0], Tw[0, 0]) - np.arctan2(b.pose[1, 0], b.pose[0, 0])
            yaw_err.append(abs(fold(yaw)))
        stats["tp_full"] += len(hit & truth)
        # Tracking: one tracker per flight; t advances 0.1 s per frame.
        if i % FLIGHT == 0:
            tracker = MultiHypothesisTracker()
        ms = []
        for d in res.detections:
            p, cov, yaw, yaw_var = to_world(d, T)
            ms.append(Measurement(p, cov, yaw, yaw_var, d.type, "down"))
        tracker.update(0.1 * (i % FLIGHT), ms)
        if i % FLIGHT == FLIGHT - 1 or i == n_frames - 1:
            for tr in tracker.confirmed():
                cands = [b for b in scene.bricks if b.type == tr.type]
                dist = min(np.linalg.norm(b.pose[:3, 3] - tr.position) for b in cands)
                track_err.append(dist)
        if (i + 1) % 25 == 0:
            _log(
                f"bricks: {i + 1}/{n_frames} frames, recall so far {stats['tp_full'] / max(stats['gt'], 1):.3f}"
            )
    _log(f"brick rejections: {dict(reasons)}")
    return {
        "det_recall": stats["tp_full"] / max(stats["gt"], 1),
        "det_precision": stats["tp"] / max(stats["det"], 1),
        "color_accuracy": stats["colour_ok"] / max(stats["tp"], 1),
        "pose_err_cm_mean": 100 * float(np.mean(pos_err)) if pos_err else None,
        "pose_err_cm_pnp_only": 100 * float(np.mean(pnp_err)) if pnp_err else None,
        "yaw_err_deg_mean": float(np.degrees(np.mean(yaw_err))) if yaw_err else None,
        "frame_ms_p50": float(np.percentile(cpu_ms, 50)),
        "frame_ms_p95": float(np.percentile(cpu_ms, 95)),
        "frame_wall_ms_p50": float(np.percentile(wall_ms, 50)),
        "track_rmse_cm": 100 * float(np.sqrt(np.mean(np.square(track_err)))) if track_err else None,
        "n_frames": n_frames,
        "n_bricks_in_view": stats["gt"],
        "n_tracks": len(track_err),
    }


def _w_centre(segments) -> tuple[np.ndarray, float]:
    pts = np.array([segments[0][0]] + [b for _, b in segments])
    a, b = segments[0]
    return pts.mean(axis=0), float(np.arctan2(b[1] - a[1], b[0] - a[0]) + np.pi / 4)


def _distractor_view(seed: int, rng: np.random.Generator):
    """A W-shaped structure behind the netting, seen from inside, and a prior beside it."""
    scene, _ = uav_wall_view(seed)
    hy = 0.5 * scene.arena_size[1]
    x = rng.uniform(-10, 10)
    centre = (x, hy + 3.5, rng.uniform(-0.1, 0.1))
    for k, (a, b) in enumerate(uav_wall_polyline(centre)):
        c = 0.5 * (a + b)
        yaw = float(np.arctan2(b[1] - a[1], b[0] - a[0]))
        size = np.array([np.linalg.norm(b - a), UAV_WALL_DEPTH, UAV_WALL_HEIGHT])
        box_pose = pose(c[0], c[1], 0.5 * UAV_WALL_HEIGHT, yaw)
        scene.boxes.append(Box(f"fake-w-{k}", "uav_wall", box_pose, size, (205, 205, 200)))
    eye = np.array([x + rng.uniform(-1, 1), hy - 2.5, rng.uniform(2.0, 3.0)])
    T = look_at(eye, np.array([x, hy + 3.5, 1.2]))
    prior = (centre[0] + rng.uniform(-0.3, 0.3), centre[1] + rng.uniform(-0.3, 0.3), centre[2])
    return scene, T, prior


def bench_walls(seed: int, n_walls: int, K: Intrinsics, cam: CameraModel) -> dict:
    rng = np.random.default_rng([seed, 9])
    prior = ArenaLayout().uav_wall
    found, errs, yaw_errs, fake, fake_ok, ms = 0, [], [], 0, 0, []
    n_real = 0
    reasons = Counter()
    for i in range(n_walls):
        if i % 4 == 3:
            scene, T, p = _distractor_view(seed * 1000 + i, rng)
        else:
            scene, T = uav_wall_view(seed * 1000 + i)
            p = prior
        frame = render(scene, T, K, seed=seed * 100000 + i)
        c0 = time.thread_time()
        est = localise_wall([DepthView(frame.depth, cam, T)], p, scene.geofence, seed=i)
        ms.append((time.thread_time() - c0) * 1e3)
        reasons.update(est.reasons)
        if i % 4 == 3:
            fake += 1
            fake_ok += est.pose is not None
            continue
        n_real += 1
        if est.pose is None:
            continue
        found += 1
        c, yaw = _w_centre(scene.uav_wall_segments)
        errs.append(np.hypot(est.pose[0] - c[0], est.pose[1] - c[1]))
        yaw_errs.append(abs(fold(est.pose[2] - yaw)))
        if (i + 1) % 20 == 0:
            _log(f"walls: {i + 1}/{n_walls}")
    _log(f"wall reasons: {dict(reasons)}")
    return {
        "wall_found_rate": found / max(n_real, 1),
        "wall_pos_err_cm": 100 * float(np.mean(errs)) if errs else None,
        "wall_yaw_err_deg": float(np.degrees(np.mean(yaw_errs))) if yaw_errs else None,
        "false_wall_rate": fake_ok / max(fake, 1),
        "wall_ms_p50": float(np.percentile(ms, 50)) if ms else None,
        "n_walls": n_real,
        "n_fake_walls": fake,
    }


def write_pictures(out_dir: str, seed: int, K: Intrinsics, cam: CameraModel) -> None:
    """One annotated PNG per stage for a sample frame, flight and wall view."""
    from pathlib import Path

    from services.uav_perception import draw
    from services.uav_perception.gripper_marker import MarkerParams

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scene, T = uav_pile_view(seed, 4.0)
    frame = render(scene, T, K, seed=seed)
    T_cam_marker = np.eye(4)
    T_cam_marker[:3, :3] = cv2.Rodrigues(np.array([np.pi, 0.0, 0.0]))[0]
    T_cam_marker[:3, 3] = (0.0, 0.3, 1.0)
    rgb = draw.paint_marker(frame.rgb, T_cam_marker, cam, MarkerParams())  # the sim has no gripper
    up = T[:3, :3].T @ np.array([0.0, 0.0, 1.0])
    res = BrickPipeline(cam, PipelineParams()).process(rgb, frame.depth, up)
    cv2.imwrite(str(out / "1_gripper_marker.png"), draw.draw_gripper(rgb, res, cam))
    cv2.imwrite(str(out / "2_patches.png"), draw.draw_segmentation(res))
    cv2.imwrite(str(out / "3_bricks.png"), draw.draw_detections(rgb, res, cam))
    tracker = MultiHypothesisTracker()
    rng = np.random.default_rng(seed)
    seen = set()
    for k in range(8):
        Tk = _roll(T, rng.uniform(-0.3, 0.3), rng.uniform(-0.8, 0.8, 2))
        f = render(scene, Tk, K, seed=seed + k)
        up = Tk[:3, :3].T @ np.array([0.0, 0.0, 1.0])
        r = BrickPipeline(cam, PipelineParams(use_marker=False)).process(f.rgb, f.depth, up)
        seen |= _fully_in_view(scene, Tk, K, f)
        ms = [Measurement(*to_world(d, Tk), d.type, "down") for d in r.detections]
        tracker.update(0.1 * k, ms)
    truth = [(scene.bricks[i].pose[:3, 3], scene.bricks[i].rgb) for i in sorted(seen)]
    cv2.imwrite(str(out / "4_tracking.png"), draw.draw_tracks(tracker.confirmed(), truth))
    scene, T = uav_wall_view(seed)
    f = render(scene, T, K, seed=seed)
    est = localise_wall([DepthView(f.depth, cam, T)], ArenaLayout().uav_wall, scene.geofence)
    cv2.imwrite(str(out / "5_wall.png"), draw.draw_wall(est, scene.uav_wall_segments, T[:2, 3]))
    cv2.imwrite(str(out / "5_wall_view.png"), cv2.cvtColor(f.rgb, cv2.COLOR_RGB2BGR))
    _log(f"pictures written to {out}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--n-frames", type=int, default=300)
    ap.add_argument("--n-walls", type=int, default=100)
    ap.add_argument("--json", action="store_true", help="progress on stderr, JSON last")
    ap.add_argument("--pictures", default="", help="also write one PNG per stage to this folder")
    args = ap.parse_args(argv)
    if args.n_frames < 1 or args.n_walls < 1:
        print("error: --n-frames and --n-walls must be >= 1", file=sys.stderr)
        return 2
    cv2.setNumThreads(1)
    K = Intrinsics()
    cam = CameraModel(K.width, K.height, K.fx, K.fy, K.cx, K.cy)
    if args.pictures:
        write_pictures(args.pictures, args.seed, K, cam)
    out = {"seed": args.seed}
    out.update(bench_bricks(args.seed, args.n_frames, K, cam))
    out.update(bench_walls(args.seed, args.n_walls, K, cam))
    if not args.json:
        for k, v in out.items():
            print(f"{k:24s} {v}")
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
