"""Build order, optimal vs greedy, over random blueprints (Lenz et al. 2020, Table
"Build order optimization": optimal |B| 5.0 +- 0.91, d_B 3.36 +- 0.97 m, 7.5 +- 29.0 s;
greedy 5.5 +- 1.10, 5.63 +- 1.86 m).

Both planners run on the same blueprints in one run. Runtime is the wall time of one
blueprint's plan (layout + search), single thread; `opt_cpu_ms_*` is the same as process CPU
time, which a shared machine disturbs less. Also writes a runtime histogram PNG.

Extra keys: how many optimal plans drive back to a stand, and of those how many are worse
(`norev_worse`) or impossible within two more stands (`norev_impossible`) when every stand
may be used once, as in the paper's S subset of P.

    python benchmarks/bench_build_order.py --n 1000 --seed 2020 --json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from services.planning.blueprint import random_blueprint
from services.planning.build_order import optimal_plan
from services.planning.config import PlannerConfig
from services.planning.errors import PlanningError
from services.planning.greedy import greedy_plan
from services.planning.no_revisit import optimal_no_revisit_plan
from services.planning.storage import lower_bound, plan_storage
from services.planning.wall import build_wall

ROOT = Path(__file__).resolve().parents[1]


def histogram_png(ms: np.ndarray, path: Path, title: str) -> None:
    """Runtime histogram drawn with OpenCV (no matplotlib here)."""
    w, h, m = 900, 420, 60
    img = np.full((h, w, 3), 255, np.uint8)
    hi = float(np.ceil(ms.max() * 1.05 * 10) / 10)
    n_bins = 40
    counts, edges = np.histogram(ms, bins=n_bins, range=(0.0, hi))
    top = max(int(counts.max()), 1)
    plot_w, plot_h = w - 2 * m, h - 2 * m
    for i, c in enumerate(counts):
        x1 = m + int(plot_w * i / n_bins)
        x2 = m + int(plot_w * (i + 1) / n_bins) - 1
        y = h - m - int(plot_h * c / top)
        cv2.rectangle(img, (x1, y), (x2, h - m), (180, 110, 40), -1)
    cv2.line(img, (m, h - m), (w - m, h - m), (0, 0, 0), 1)
    cv2.line(img, (m, h - m), (m, m), (0, 0, 0), 1)
    font = cv2.FONT_HERSHEY_SIMPLEX
    for t in np.linspace(0, hi, 6):
        x = m + int(plot_w * t / hi)
        cv2.line(img, (x, h - m), (x, h - m + 5), (0, 0, 0), 1)
        cv2.putText(img, f"{t:.1f}", (x - 12, h - m + 20), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    for t in np.linspace(0, top, 5):
        y = h - m - int(plot_h * t / top)
        cv2.putText(img, f"{int(t)}", (m - 40, y + 4), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    mean_x = m + int(plot_w * float(ms.mean()) / hi)
    cv2.line(img, (mean_x, m), (mean_x, h - m), (40, 40, 200), 1)
    cv2.putText(img, "mean", (mean_x + 4, m + 14), font, 0.45, (40, 40, 200), 1, cv2.LINE_AA)
    cv2.putText(img, title, (m, m - 25), font, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, "runtime per blueprint [ms]", (w // 2 - 110, h - 15), font, 0.5, (0, 0, 0), 1)
    cv2.putText(img, "count", (5, m - 5), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    path.parent.mkdir(parents=True, exist_ok=True)
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise OSError(f"{path}: could not encode PNG")
    path.write_bytes(buf.tobytes())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000, help="number of random blueprints")
    ap.add_argument("--seed", type=int, default=2020)
    ap.add_argument("--gap", type=float, default=0.0, help="gap between bricks, m")
    ap.add_argument("--json", action="store_true", help="progress to stderr, JSON last")
    ap.add_argument(
        "--png",
        default=str(ROOT / "docs/planning/build_order_runtime.png"),
        help="runtime histogram PNG ('' to skip)",
    )
    args = ap.parse_args()
    if args.n < 1:
        print("error: --n must be at least 1", file=sys.stderr)
        return 2
    log = sys.stderr if args.json else sys.stdout
    cfg = PlannerConfig(gap=args.gap)
    rng = np.random.default_rng(args.seed)
    blueprints = [random_blueprint(rng) for _ in range(args.n)]
    for bp in blueprints[:20]:  # warm caches and numpy before timing
        optimal_plan(build_wall(bp, cfg))
    opt_b, opt_d, opt_ms, opt_cpu, gr_b, gr_d, gr_ms = [], [], [], [], [], [], []
    worse, storage_moves, at_bound, revisits, norev_worse, norev_impossible = 0, [], 0, 0, 0, 0
    for j, bp in enumerate(blueprints):
        c0, t0 = time.process_time(), time.perf_counter()
        opt = optimal_plan(build_wall(bp, cfg))
        t1, c1 = time.perf_counter(), time.process_time()
        opt_cpu.append((c1 - c0) * 1e3)
        gr = greedy_plan(build_wall(bp, cfg))
        t2 = time.perf_counter()
        opt_b.append(opt.n_stands)
        opt_d.append(opt.distance)
        opt_ms.append((t1 - t0) * 1e3)
        gr_b.append(gr.n_stands)
        gr_d.append(gr.distance)
        gr_ms.append((t2 - t1) * 1e3)
        if (opt.n_stands, round(opt.distance, 9)) > (gr.n_stands, round(gr.distance, 9)):
            worse += 1
        xs = [s.x for s in opt.stands]
        if len(set(xs)) != len(xs):
            revisits += 1
            try:
                strict = optimal_no_revisit_plan(build_wall(bp, cfg))
                norev_worse += (strict.n_stands, round(strict.distance, 9)) > (
                    opt.n_stands,
                    round(opt.distance, 9),
                )
            except PlanningError:
                norev_impossible += 1
        kinds = [b.kind for b in opt.order]
        st = plan_storage(kinds)
        storage_moves.append(st.moves)
        at_bound += st.moves == lower_bound(kinds)
        if (j + 1) % 100 == 0:
            print(f"{j + 1}/{args.n} blueprints", file=log, flush=True)
    ms = np.array(opt_ms)
    out = {
        "opt_B_mean": round(float(np.mean(opt_b)), 3),
        "opt_B_std": round(float(np.std(opt_b)), 3),
        "opt_d_mean": round(float(np.mean(opt_d)), 3),
        "opt_d_std": round(float(np.std(opt_d)), 3),
        "opt_ms_mean": round(float(ms.mean()), 3),
        "opt_ms_std": round(float(ms.std()), 3),
        "opt_ms_max": round(float(ms.max()), 3),
        "greedy_B_mean": round(float(np.mean(gr_b)), 3),
        "greedy_B_std": round(float(np.std(gr_b)), 3),
        "greedy_d_mean": round(float(np.mean(gr_d)), 3),
        "greedy_d_std": round(float(np.std(gr_d)), 3),
        "greedy_ms_mean": round(float(np.mean(gr_ms)), 3),
        "opt_worse_than_greedy": worse,
        "opt_cpu_ms_mean": round(float(np.mean(opt_cpu)), 3),
        "opt_cpu_ms_max": round(float(np.max(opt_cpu)), 3),
        "opt_revisits_a_stand": revisits,
        "norev_worse": norev_worse,
        "norev_impossible": norev_impossible,
        "storage_moves_mean": round(float(np.mean(storage_moves)), 3),
        "storage_at_lower_bound": at_bound,
        "n": args.n,
        "seed": args.seed,
        "gap": args.gap,
    }
    if args.png:
        title = (
            f"optimal build order, {args.n} blueprints (seed {args.seed}): "
            f"mean {ms.mean():.2f} ms, max {ms.max():.2f} ms"
        )
        histogram_png(ms, Path(args.png), title)
        print(f"histogram: {args.png}", file=log)
    if not args.json:
        for k, v in out.items():
            print(f"{k:24s} {v}")
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
