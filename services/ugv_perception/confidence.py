"""Confidence per brick: found correspondences over the points the model expects to be visible.

The model is rendered along the scan's own rays, so the expectation counts exactly the
measurements that should have landed on brick j (occlusion by other bricks and the ground
included) and is independent of the scanner's density. A measurement "is found" when it agrees
with the model range within `tol`. A brick that is knocked over, missing or misplaced leaves
many of its expected rays unexplained. Fewer than `min_expected` expected rays mean too little
evidence, so the ratio is taken over at least that many.
"""

from __future__ import annotations

import numpy as np

from services.ugv_perception.model import Scan
from services.ugv_perception.render import Renderer


def brick_confidence(
    poses: np.ndarray,
    sizes: np.ndarray,
    scan: Scan,
    ground_z: float | None,
    tol: float = 0.06,
    min_expected: int = 30,
    max_rays: int = 200_000,
    seed: int = 0,
    sigma_yaw: np.ndarray | None = None,
    sigma_xy: np.ndarray | None = None,
    max_sigma_yaw: float = np.deg2rad(0.4),
    max_sigma_xy: float = 0.005,
    sigma_power: float = 4.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(confidence, found, expected) per brick, each (N,).

    With the fit's 1-sigma yaw / xy, the ratio is scaled by min(1, (max_sigma / sigma)^p) for
    each (p = `sigma_power`): a brick the scan cannot pin down (too few points for the noise,
    a face seen edge-on, a long axis with no end in view) is not confident, however well its
    points agree. The steep fall-off keeps a brick just past the limit from scraping over
    0.5 on a good ratio."""
    n = len(poses)
    if n == 0 or len(scan.points) == 0:
        return np.zeros(n), np.zeros(n, np.int64), np.zeros(n, np.int64)
    pts, org = scan.points, scan.origins
    if len(pts) > max_rays:
        keep = np.random.default_rng(seed).choice(len(pts), max_rays, replace=False)
        pts, org = pts[keep], org[keep]
    v = pts - org
    rng = np.linalg.norm(v, axis=1)
    ok = rng > 1e-6
    dirs = v[ok] / rng[ok, None]
    _, _, lab, t = Renderer(poses, sizes, ground_z).cast(org[ok], dirs)
    on = lab >= 0
    agree = on & (np.abs(np.where(on, t, 0.0) - rng[ok]) < tol)
    expected = np.bincount(lab[on], minlength=n)
    found = np.bincount(lab[agree], minlength=n)
    conf = found / np.maximum(expected, min_expected)
    if sigma_yaw is not None:
        conf = conf * np.minimum(1.0, max_sigma_yaw / np.maximum(sigma_yaw, 1e-12)) ** sigma_power
    if sigma_xy is not None:
        conf = conf * np.minimum(1.0, max_sigma_xy / np.maximum(sigma_xy, 1e-12)) ** sigma_power
    return conf, found, expected
