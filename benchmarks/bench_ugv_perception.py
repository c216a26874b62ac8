"""Accuracy and speed of the UGV perception on simulated scenes with ground truth.

Pile scenes: the UGV pile (bricks perturbed by up to 5 cm / 10 deg), the world model's guess
off by up to 0.3 m / 10 deg, a nodding sweep of the wrist VLP-16 (3 cm range noise). Wall
scenes: a partly built wall at the L marker, found from wrist-camera images, then aligned.
Brick errors count bricks reported with confidence >= 0.5 (what the robot acts on); a brick
with confidence >= 0.5 whose pose is off by more than 3 cm or 3 deg counts as bad.

    python benchmarks/bench_ugv_perception.py --seed 0 --json
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from services.sim.camera import Intrinsics, render_rgbd
from services.sim.geometry import inv, look_at, rot_x
from services.sim.layout import ArenaLayout, pile_slots
from services.sim.lidar import Vlp16Sim
from services.sim.scenes import ugv_pile_scene, ugv_scan_pose, ugv_wall_scene
from services.ugv_perception.bricks import optimise_bricks
from services.ugv_perception.marker import MarkerAccumulator, detect_in_image, estimate_marker
from services.ugv_perception.model import BrickGuess, Scan, WorldGuess, pose_xyyaw, wrap, yaw_of
from services.ugv_perception.pile import detect_pile
from services.ugv_perception.pipeline import PipelineParams, perceive
from services.ugv_perception.preprocess import prepare
from services.ugv_perception.render import box_corners, render_model, scan_rays

WRONG_CM, WRONG_DEG, CONF = 3.0, 3.0, 0.5


def sweep(scene, T0: np.ndarray, revs: int, seed: int) -> Scan:
    """`revs` revolutions while the wrist nods the scanner through +-25 deg."""
    lidar = Vlp16Sim(scene, noise_sigma=0.03, seed=seed)
    scans = []
    for tilt in np.linspace(-25.0, 25.0, revs):
        T = T0.copy()
        T[:3, :3] = T0[:3, :3] @ rot_x(np.deg2rad(tilt))
        scans.append(Scan.from_sensor(lidar.points(T), T))
    return Scan.concat(scans)


def pile_guess(scene, rng: np.random.Generator) -> WorldGuess:
    """The nominal pile layout (what the world model knows) at a pose off by <= 0.3 m, 10 deg."""
    L = ArenaLayout()
    counters: dict = {}
    bricks = []
    for t, T in pile_slots(L.ugv_rows, L.row_gap):
        k = counters.get(t, 0)
        counters[t] = k + 1
        bricks.append(BrickGuess(f"ugv-{t.value}-{k:02d}", t, T))
    r, phi = 0.3 * np.sqrt(rng.uniform()), rng.uniform(0, 2 * np.pi)
    d = pose_xyyaw(r * np.cos(phi), r * np.sin(phi), 0.0, np.deg2rad(rng.uniform(-10, 10)))
    return WorldGuess("pile", scene.ugv_pile_pose @ d, bricks)


def brick_errors(scene, res) -> list[tuple[float, float, float]]:
    out = []
    for b in res.bricks:
        G = scene.brick(b.id).pose
        te = float(np.linalg.norm(b.pose_base[:3, 3] - G[:3, 3]) * 100)
        ye = float(abs(np.degrees(wrap(yaw_of(b.pose_base) - yaw_of(G)))))
        out.append((te, ye, b.confidence))
    return out


def far_view(scene) -> np.ndarray:
    """An upright scanner 7 m from the pile, leaning 15 deg towards it: the rough detection."""
    Tp = scene.ugv_pile_pose
    eye = (Tp @ np.array([0.0, -7.0, 1.8, 1.0]))[:3]
    T = look_at(eye, (Tp @ np.array([0.0, 0.0, 0.0, 1.0]))[:3])  # z forward
    S = np.eye(4)  # sensor: z up-ish (spin axis), x forward
    fwd = T[:3, 2].copy()
    fwd[2] = 0
    fwd /= np.linalg.norm(fwd)
    tilt = np.deg2rad(15.0)
    z = np.cos(tilt) * np.array([0, 0, 1.0]) + np.sin(tilt) * fwd
    x = np.cross(np.cross(z, fwd), z)
    x /= np.linalg.norm(x)
    S[:3, 0], S[:3, 1], S[:3, 2], S[:3, 3] = x, np.cross(z, x), z, eye
    return S


def align20_ms(scan: Scan, guess: WorldGuess, scene) -> tuple[float, float]:
    """Per-brick optimisation alone, the 20 best-seen bricks active, all iterations, with the
    wall's pairwise terms on: (wall-clock ms, process CPU ms; the latter is less sensitive to a
    loaded machine)."""
    poses, sizes = guess.brick_poses(scene.ugv_pile_pose), guess.sizes()
    c = box_corners(poses, sizes).reshape(-1, 3)
    centre = 0.5 * (c.min(0) + c.max(0))
    prep = prepare(scan, centre, 0.5 * float(np.max(c.max(0) - c.min(0))) + 0.6)
    gz = prep.ground.z if prep.ground else 0.0
    m = render_model(
        poses, sizes, ground_z=gz, rays=scan_rays(prep.cropped.points, prep.cropped.origins)
    )
    cnt = np.bincount(m.labels[m.labels >= 0], minlength=len(poses))
    act = np.zeros(len(poses), bool)
    act[np.argsort(-cnt)[:20]] = True
    t, c = time.perf_counter(), time.process_time()
    optimise_bricks(poses, sizes, m, prep.scan.points, prep.normals, prep.index, gz, act,
                    scan_weights=prep.counts)  # fmt: skip
    return (time.perf_counter() - t) * 1000, (time.process_time() - c) * 1000


def marker_views(scene, seed: int) -> MarkerAccumulator | None:
    Tm = scene.ugv_marker_pose
    rng = np.random.default_rng([seed, 7])
    K = Intrinsics()
    acc = MarkerAccumulator(window=10.0)

    def at(x: float, y: float, z: float = 0.0) -> np.ndarray:
        return (Tm @ np.array([x, y, z, 1.0]))[:3]

    eye = np.array([-1.5, -1.5, 2.0]) + rng.uniform(-0.3, 0.3, 3)
    targets = [(0.2, 0.2), (1.5, -0.2), (3.0, -0.2), (-0.2, 1.5), (-0.2, 3.0), (1.0, 1.0)]
    for k, (tx, ty) in enumerate(targets):  # the arm sweeps the camera over ~6 s
        T = look_at(at(*eye), at(tx + rng.normal(0, 0.1), ty + rng.normal(0, 0.1)))
        rgb, _ = render_rgbd(scene, T, K, seed=seed * 10 + k)
        det = detect_in_image(rgb, K.matrix(), T)
        if det.found:
            acc.add(float(k), det.ground_points)
    return acc


def wall_guess(scene, T_wall: np.ndarray) -> WorldGuess:
    placed = [b for b in scene.bricks if b.status == "placed"]
    Tm_inv = inv(scene.ugv_marker_pose)
    # The world model holds where it put each brick relative to the marker: its slot.
    slot_of = {}
    for _sid, t, T in scene.slots:
        for b in placed:
            if (
                b.type == t
                and b.id not in slot_of
                and np.linalg.norm(T[:3, 3] - b.pose[:3, 3]) < 0.05
            ):
                slot_of[b.id] = T
    bricks = [BrickGuess(b.id, b.type, Tm_inv @ slot_of[b.id]) for b in placed if b.id in slot_of]
    return WorldGuess("wall", T_wall, bricks)


def knocked_scene(seed: int):
    """A UGV pile scene with one brick knocked over: pitched 30-70 deg about its short axis,
    resting on the ground at one end. Returns (scene, that brick's id)."""
    scene = ugv_pile_scene(seed)
    rng = np.random.default_rng([seed, 13])
    ugv = [b for b in scene.bricks if b.id.startswith("ugv-") and b.type.length > 0.5]
    b = ugv[int(rng.integers(len(ugv)))]
    th = np.deg2rad(rng.uniform(30.0, 70.0))
    T = b.pose.copy()
    c, s_ = np.cos(th), np.sin(th)
    T[:3, :3] = T[:3, :3] @ np.array([[c, 0, s_], [0, 1, 0], [-s_, 0, c]])
    T[2, 3] = 0.5 * (b.type.length * s_ + 0.2 * c)
    b.pose = T
    return scene, b.id


def write_pictures(outdir: str, seed: int, revs: int) -> None:
    """One PNG per stage for one pile scene and one wall scene."""
    import pathlib

    import cv2

    from services.ugv_perception import pictures as pic

    out = pathlib.Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    scene = ugv_pile_scene(seed)
    guess = pile_guess(scene, np.random.default_rng([seed, 99]))
    Tf = far_view(scene)
    far = Scan.from_sensor(Vlp16Sim(scene, 0.03, seed=seed).points(Tf), Tf)
    det = detect_pile(far.points, scene.geofence, yaw_hint=float(yaw_of(guess.pose)),
                      sensor_xy=Tf[:2, 3], near_xy=guess.pose[:2, 3])  # fmt: skip
    cv2.imwrite(str(out / "1_pile_detection.png"),
                pic.pile_picture(det, Tf[:2, 3], scene.geofence, scene.ugv_pile_pose))  # fmt: skip
    scan = sweep(scene, ugv_scan_pose(scene, "pile"), revs, seed)
    res = perceive(scan, guess)
    if res.found:
        sizes = guess.sizes()
        rough = guess.brick_poses(res.rough_pose)
        final = np.stack([b.pose_base for b in res.bricks])
        conf = np.array([b.confidence for b in res.bricks])
        cv2.imwrite(str(out / "3_rough_alignment.png"), pic.alignment_picture(
            scan.points, sizes, guess.brick_poses(), rough, None, "rough alignment"))  # fmt: skip
        cv2.imwrite(str(out / "4_brick_alignment.png"), pic.alignment_picture(
            scan.points, sizes, rough, final, conf, "per-brick optimisation"))  # fmt: skip
    wall = ugv_wall_scene(seed + 500, n_built=10)
    Tm = wall.ugv_marker_pose
    T = look_at(
        (Tm @ np.array([-1.5, -1.5, 2.0, 1.0]))[:3], (Tm @ np.array([0.2, 0.2, 0, 1.0]))[:3]
    )
    rgb, _ = render_rgbd(wall, T, Intrinsics(), seed=seed)
    cv2.imwrite(str(out / "2a_marker_masks.png"),
                pic.marker_picture(rgb, detect_in_image(rgb, Intrinsics().matrix(), T)))  # fmt: skip
    pts = marker_views(wall, seed + 500).points()
    cv2.imwrite(str(out / "2b_marker_result.png"),
                pic.marker_result_picture(estimate_marker(pts), pts, Tm))  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--n-pile", type=int, default=50)
    ap.add_argument("--n-wall", type=int, default=20)
    ap.add_argument(
        "--n-knocked", type=int, default=10, help="pile scenes with a brick tipped over"
    )
    ap.add_argument("--revs", type=int, default=60, help="revolutions per scan sweep")
    ap.add_argument("--json", action="store_true", help="only progress on stderr, JSON last")
    ap.add_argument("--pictures", metavar="DIR", help="write one PNG per stage and stop")
    a = ap.parse_args()
    if a.pictures:
        write_pictures(a.pictures, a.seed, a.revs)
        return
    log = sys.stderr if a.json else sys.stdout
    errs: list[tuple[float, float, float]] = []
    wall_errs: list[tuple[float, float, float]] = []
    pile_found, a20, a20cpu, per_scene = [], [], [], []
    for i in range(a.n_pile):
        seed = a.seed + i
        scene = ugv_pile_scene(seed)
        rng = np.random.default_rng([seed, 99])
        lidar = Vlp16Sim(scene, noise_sigma=0.03, seed=seed + 1000)
        Tf = far_view(scene)
        far = Scan.from_sensor(lidar.points(Tf), Tf)
        guess = pile_guess(scene, rng)
        det = detect_pile(
            far.points,
            scene.geofence,
            yaw_hint=float(yaw_of(guess.pose)),
            sensor_xy=Tf[:2, 3],
            near_xy=guess.pose[:2, 3],
        )
        ok = False
        if det.found:
            dp = np.linalg.norm(det.pose[:2, 3] - scene.ugv_pile_pose[:2, 3])
            dy = abs(float(wrap(yaw_of(det.pose) - yaw_of(scene.ugv_pile_pose))))
            ok = dp < 0.5 and dy < np.deg2rad(10)
        pile_found.append(ok)
        scan = sweep(scene, ugv_scan_pose(scene, "pile"), a.revs, seed)
        t = time.perf_counter()
        res = perceive(scan, guess)
        per_scene.append(time.perf_counter() - t)
        errs += brick_errors(scene, res) if res.found else []
        wall_ms, cpu_ms = align20_ms(scan, guess, scene)
        a20.append(wall_ms)
        a20cpu.append(cpu_ms)
        print(f"pile {i + 1}/{a.n_pile}: detect {ok} perceive {res.found} ({res.reason}) "
              f"{per_scene[-1]:.1f} s, align20 {a20[-1]:.0f} ms", file=log, flush=True)  # fmt: skip
    knocked_conf = []
    for i in range(a.n_knocked):
        seed = a.seed + 200 + i
        scene, kid = knocked_scene(seed)
        guess = pile_guess(scene, np.random.default_rng([seed, 99]))
        res = perceive(sweep(scene, ugv_scan_pose(scene, "pile"), a.revs, seed), guess)
        if res.found:
            knocked_conf.append(next(b.confidence for b in res.bricks if b.id == kid))
        print(f"knocked {i + 1}/{a.n_knocked}: perceive {res.found} ({res.reason}), "
              f"knocked brick confidence {knocked_conf[-1] if res.found else None}",
              file=log, flush=True)  # fmt: skip
    m_found, m_err = [], []
    for i in range(a.n_wall):
        seed = a.seed + 500 + i
        scene = ugv_wall_scene(seed, n_built=10)
        mres = estimate_marker(marker_views(scene, seed).points())
        m_found.append(mres.found)
        if not mres.found:
            print(f"wall {i + 1}/{a.n_wall}: marker not found ({mres.reason})", file=log)
            continue
        m_err.append(float(np.linalg.norm(mres.pose[:2, 3] - scene.ugv_marker_pose[:2, 3]) * 100))
        guess = wall_guess(scene, mres.pose)
        scan = sweep(scene, ugv_scan_pose(scene, "wall"), a.revs, seed)
        res = perceive(scan, guess, line_dir=mres.line_dir, params=PipelineParams(prealign=False))
        wall_errs += brick_errors(scene, res) if res.found else []
        print(f"wall {i + 1}/{a.n_wall}: marker err {m_err[-1]:.1f} cm, perceive {res.found} "
              f"({res.reason})", file=log, flush=True)  # fmt: skip

    def stats(e: list[tuple[float, float, float]]) -> dict:
        if not e:
            return {"n": 0}
        t, y, c = (np.array(v) for v in zip(*e, strict=True))
        m = c >= CONF
        bad = m & ((t > WRONG_CM) | (y > WRONG_DEG))
        f = lambda v, q: float(np.percentile(v, q)) if len(v) else float("nan")  # noqa: E731
        return {
            "n": int(len(c)), "n_confident": int(m.sum()),
            "trans_mean": float(t[m].mean()) if m.any() else float("nan"), "trans_p95": f(t[m], 95),
            "yaw_mean": float(y[m].mean()) if m.any() else float("nan"), "yaw_p95": f(y[m], 95),
            "bad_rate": float(bad.sum() / max(m.sum(), 1)),
            "confident_rate": float(m.mean()),
            "all_trans_mean": float(t.mean()), "all_yaw_mean": float(y.mean()),
        }  # fmt: skip

    s_all, s_pile, s_wall = stats(errs + wall_errs), stats(errs), stats(wall_errs)
    out = {
        "pile_found_rate": float(np.mean(pile_found)) if pile_found else float("nan"),
        "marker_found_rate": float(np.mean(m_found)) if m_found else float("nan"),
        "marker_pos_err_cm": float(np.mean(m_err)) if m_err else float("nan"),
        "brick_trans_err_cm_mean": s_all.get("trans_mean", float("nan")),
        "brick_trans_err_cm_p95": s_all.get("trans_p95", float("nan")),
        "brick_yaw_err_deg_mean": s_all.get("yaw_mean", float("nan")),
        "brick_yaw_err_deg_p95": s_all.get("yaw_p95", float("nan")),
        "bad_confidence_rate": s_all.get("bad_rate", float("nan")),
        "confident_rate": s_all.get("n_confident", 0) / max(s_all.get("n", 0), 1),
        "knocked_confident_rate": (
            float(np.mean(np.array(knocked_conf) >= CONF)) if knocked_conf else float("nan")
        ),
        "align20_ms": float(np.median(a20)) if a20 else float("nan"),
        "align20_ms_max": float(np.max(a20)) if a20 else float("nan"),
        "align20_cpu_ms": float(np.median(a20cpu)) if a20cpu else float("nan"),
        "confident_bricks": s_all.get("n_confident", 0),
        "bricks": s_all.get("n", 0),
        "pile": s_pile,
        "wall": s_wall,
        "perceive_s_median": float(np.median(per_scene)) if per_scene else float("nan"),
        "n_pile": a.n_pile, "n_wall": a.n_wall, "n_knocked": len(knocked_conf), "seed": a.seed,
        "revs": a.revs,
        "wrong_pose": f">{WRONG_CM} cm or >{WRONG_DEG} deg", "confident": f">={CONF}",
    }  # fmt: skip

    def clean(v):  # NaN (nothing to average) is not JSON: null
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        return None if isinstance(v, float) and not np.isfinite(v) else v

    print(json.dumps(clean(out)))


if __name__ == "__main__":
    main()
