"""The LiDAR brick perception pipeline: trigger -> rough alignment -> per-brick poses -> confidence.

`perceive` takes the accumulated scan (base frame, with sensor origins) and the world model's
guess (target pose + bricks relative to it) and returns corrected poses with a confidence per
brick, or a "not found" result with the reason. It never raises on bad data.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from services.ugv_perception.align import coarse_search, rough_align
from services.ugv_perception.bricks import AxisPrior, BrickParams, optimise_bricks
from services.ugv_perception.confidence import brick_confidence
from services.ugv_perception.model import Scan, WorldGuess, finite_rows, rot_z, wrap
from services.ugv_perception.pile import principal_frame
from services.ugv_perception.preprocess import prepare
from services.ugv_perception.render import box_corners, render_model, scan_rays


@dataclass(frozen=True)
class PipelineParams:
    crop_margin: float = 0.6  # m around the guessed model's extent
    min_scan_points: int = 200
    min_inlier_ratio: float = 0.3  # model points with a correspondence after rough alignment
    max_correction: float = 1.0  # m; a bigger rough correction means the guess was wrong
    prealign: bool = True  # match principal axes of model and scan first (the pile)
    refine_bricks: bool = True
    bricks: BrickParams = field(default_factory=BrickParams)
    # The pairwise terms keep a wall's bricks together. A pile's bricks lie where they were
    # dropped, independently: there the terms would drag a small brick's yaw along with its
    # neighbour's (its own yaw stiffness is tiny next to E^R), so they are off by default.
    pile_pairs: bool = False
    # a brick whose fit is less precise than this loses confidence (see confidence.py)
    max_sigma_yaw_deg: float = 0.4
    max_sigma_xy: float = 0.005
    # 1-sigma of the wall marker's position (m): with a marker, a wall brick's position along
    # its row is where the marker and the blueprint put it, to within this
    marker_sigma: float = 0.005


@dataclass(frozen=True)
class BrickResult:
    id: str
    type: str
    pose: np.ndarray  # T_target_brick, relative to the corrected target pose
    pose_base: np.ndarray  # T_base_brick
    confidence: float
    found_points: int
    expected_points: int
    sigma_yaw: float = float("inf")  # rad, 1-sigma the scan pins the yaw down to
    sigma_xy: float = float("inf")  # m


@dataclass(frozen=True)
class PerceptionResult:
    found: bool
    reason: str
    target_pose: np.ndarray | None = None  # corrected T_base_target
    bricks: list[BrickResult] = field(default_factory=list)
    rough_pose: np.ndarray | None = None  # after rough alignment only
    info: dict = field(default_factory=dict)


def not_found(reason: str, **info: object) -> PerceptionResult:
    return PerceptionResult(False, reason, info=dict(info))


def _check(scan: Scan, guess: WorldGuess) -> str | None:
    if guess.target not in ("pile", "wall"):
        return f"unknown target {guess.target!r} (expected 'pile' or 'wall')"
    if not guess.bricks:
        return "the trigger holds no bricks to look for"
    if guess.pose.shape != (4, 4) or not np.all(np.isfinite(guess.pose)):
        return "the guessed target pose is not a finite 4x4 transform"
    if any(b.pose.shape != (4, 4) or not np.all(np.isfinite(b.pose)) for b in guess.bricks):
        return "a guessed brick pose is not a finite 4x4 transform"
    if (
        scan.points.ndim != 2
        or scan.points.shape[1] != 3
        or scan.origins.shape != scan.points.shape
    ):
        return f"scan must be (N,3) points with (N,3) origins, got {scan.points.shape}"
    return None


def _prealign(model_pts: np.ndarray, scan_pts: np.ndarray) -> np.ndarray:
    """Correction that maps the model's principal frame onto the scan's (the smaller of the two
    yaw branches, since the guess is within a few tens of degrees)."""
    cm, ym, em = principal_frame(model_pts[:, :2])
    cs, ys, es = principal_frame(scan_pts[:, :2])
    T = np.eye(4)
    if em[0] > 1.2 * em[1] and es[0] > 1.2 * es[1]:  # the axis is only defined if elongated
        dyaw = float(wrap(ys - ym))
        if abs(dyaw) > np.pi / 2:
            dyaw = float(wrap(dyaw + np.pi))
        T[:3, :3] = rot_z(dyaw)
    T[:2, 3] = cs - T[:2, :2] @ cm
    return T


def perceive(
    scan: Scan,
    guess: WorldGuess,
    line_dir: np.ndarray | None = None,
    active: np.ndarray | None = None,
    params: PipelineParams | None = None,
) -> PerceptionResult:
    """Align the guessed model to the scan and refine every brick; see the module docstring."""
    P = params or PipelineParams()
    try:
        bad = _check(scan, guess)
    except (AttributeError, TypeError, ValueError) as e:
        bad = f"malformed input: {e}"
    if bad:
        return not_found(bad)
    ok = finite_rows(scan.points) & finite_rows(scan.origins)
    scan = Scan(scan.points[ok], scan.origins[ok])
    if len(scan.points) < P.min_scan_points:
        return not_found(f"scan has only {len(scan.points)} finite points")

    sizes = guess.sizes()
    poses0 = guess.brick_poses()
    corners = box_corners(poses0, sizes).reshape(-1, 3)
    centre = 0.5 * (corners.min(0) + corners.max(0))
    half = 0.5 * float(np.max(corners.max(0) - corners.min(0))) + P.crop_margin
    prep = prepare(scan, centre, half)
    if prep.index is None or len(prep.scan.points) < P.min_scan_points:
        n = 0 if prep.index is None else len(prep.scan.points)
        return not_found(f"only {n} scan points above the ground near the guessed {guess.target}")
    rays = scan_rays(prep.cropped.points, prep.cropped.origins)
    model = render_model(poses0, sizes, rays=rays)
    if len(model.points) < 20:
        return not_found(f"the guessed {guess.target} would not be visible from the scanner")

    T_init = coarse_search(model.points, prep.scan.points)[0] if P.prealign else np.eye(4)
    yaw0 = float(np.arctan2(guess.pose[1, 0], guess.pose[0, 0]))
    rough = rough_align(model.points, model.normals, prep, T_init, line_dir, yaw0)
    shift = float(np.linalg.norm(rough.T_corr[:3, 3] + rough.T_corr[:3, :3] @ centre - centre))
    info: dict = {
        "scan_points": len(prep.scan.points),
        "model_points": len(model.points),
        "rough_iterations": rough.iterations,
        "rough_inlier_ratio": rough.inlier_ratio,
        "rough_shift": shift,
    }
    if rough.inlier_ratio < P.min_inlier_ratio:
        return not_found(
            f"rough alignment matched only {100 * rough.inlier_ratio:.0f} % of the model", **info
        )
    if shift > P.max_correction:
        return not_found(f"rough alignment moved the {guess.target} by {shift:.2f} m", **info)
    T_target = rough.T_corr @ guess.pose
    poses = guess.brick_poses(T_target)
    gz = prep.ground.z if prep.ground is not None else None
    sig_yaw = sig_xy = None
    if P.refine_bricks:
        model2 = render_model(poses, sizes, ground_z=gz, rays=rays)
        bp = P.bricks
        if guess.target == "pile" and not P.pile_pairs:
            bp = replace(bp, lambda_r=0.0, lambda_t=0.0)
        prior = None
        if guess.target == "wall" and line_dir is not None:
            g0 = guess.brick_poses()  # where the marker puts them
            prior = AxisPrior(g0[:, :3, 3], g0[:, :3, 0], P.marker_sigma)
        fit = optimise_bricks(
            poses,
            sizes,
            model2,
            prep.scan.points,
            prep.normals,
            prep.index,
            gz,
            active,
            bp,
            axis_prior=prior,
            scan_weights=prep.counts,
        )
        poses = fit.poses
        sig_yaw, sig_xy = fit.sigma_yaw, fit.sigma_xy
        info["brick_iterations"] = fit.iterations
    near = np.all(np.abs(scan.points - centre) <= half, axis=1)
    conf, found, expected = brick_confidence(
        poses, sizes, Scan(scan.points[near], scan.origins[near]), gz,
        sigma_yaw=sig_yaw, sigma_xy=sig_xy,
        max_sigma_yaw=np.deg2rad(P.max_sigma_yaw_deg), max_sigma_xy=P.max_sigma_xy,
    )  # fmt: skip
    T_inv = np.linalg.inv(T_target)
    out = [
        BrickResult(b.id, b.type.value, T_inv @ poses[j], poses[j], float(conf[j]),
                    int(found[j]), int(expected[j]),
                    float(sig_yaw[j]) if sig_yaw is not None else float("inf"),
                    float(sig_xy[j]) if sig_xy is not None else float("inf"))
        for j, b in enumerate(guess.bricks)
    ]  # fmt: skip
    return PerceptionResult(True, "ok", T_target, out, rough.T_corr @ guess.pose, info)
