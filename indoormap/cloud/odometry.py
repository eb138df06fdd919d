"""Registration of two RGB-D frames: photometric features first, geometry when they fail, ICP.

A :class:`Frame` holds what one RGB-D frame contributes, computed once: its keypoints and their
3-D points (:mod:`indoormap.cloud.features`, :mod:`indoormap.cloud.correspond`) and its depth
cloud (:mod:`indoormap.cloud.geometric`). :func:`register_pair` estimates ``T_ij`` (frame j into
frame i) in the order of Khoshelham et al. and Yousif et al.:

1. **photometric**: matches (ratio test, mutual) turned into 3-D pairs, RANSAC with an inlier
   threshold scaled by each pair's depth noise, then the weighted least squares with the depth
   weights w = 1 / (sigma_Z(Z_i)^2 + sigma_Z(Z_j)^2) (or unit weights, ``weights = "none"``) and
   the pose covariance;
2. when fewer than ``estimate.min_inliers`` photometric inliers remain (texture-poor walls,
   darkness) and ``geometric.enabled``: **icp** from the prior motion (the previous pair's, a
   constant-velocity guess), and when that fit is poor **geometric**: FPFH + RANSAC, then ICP;
3. **ICP refinement** of the photometric estimate (point-to-plane, coarse to fine) when
   ``icp.enabled``, kept only where it agrees with the features' covariance (see
   :func:`_refine`: on planar, quantized depth ICP is biased, and many feature inliers beat it).

A pair whose final fit is poor (ICP fitness or RMSE outside ``[cloud.icp]``'s limits) is
``failed``: the caller starts a new segment rather than chain it.

``features = "auto"`` tries ORB first and SIFT when ORB leaves too few inliers.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from ..config import CloudConfig
from . import estimate, features, geometric, se3
from .camera import KINECT_V1_NOISE, KinectNoise, Rig
from .correspond import points_3d

log = logging.getLogger(__name__)

MODES = ("photometric", "icp", "geometric", "loop", "failed")


@dataclass
class Frame:
    """One prepared RGB-D frame: ``index`` (0-based position), ``t`` (stamp written to the
    outputs), keypoints per kind with their 3-D points, the depth cloud, and the time it took."""

    index: int
    t: float
    rgb: np.ndarray
    depth: np.ndarray
    cloud: geometric.FrameCloud
    keypoints: dict = field(default_factory=dict)  # kind -> (Keypoints, X (N,3), z (N,))
    seconds: float = 0.0

    def release(self) -> None:
        """Drop the images (the keypoints and clouds stay): a frame kept as keyframe or as the
        previous frame needs no pixels any more (``auto`` features come from the first kind's
        frame; a second kind then has no image and is skipped)."""
        self.rgb = None
        self.depth = None

    def features(self, kind: str, rig: Rig, cfg: CloudConfig,
                 noise: KinectNoise = KINECT_V1_NOISE):
        """Keypoints of ``kind`` with their 3-D points (only those with a valid 3-D point),
        computed on first use."""
        got = self.keypoints.get(kind)
        if got is None and self.rgb is None:
            return (features.Keypoints.empty(kind), np.zeros((0, 3)), np.zeros(0))
        if got is None:
            t0 = time.perf_counter()
            gray = self.rgb if self.rgb.ndim == 2 else _gray(self.rgb)
            kp = features.detect(gray, cfg.features, kind=kind, mask=_depth_mask(self.depth, rig, cfg))
            X, z = points_3d(kp.uv, self.depth, rig, cfg.correspond, noise)
            ok = np.isfinite(z)
            kp = features.Keypoints(kp.uv[ok], kp.desc[ok], kp.response[ok], kp.kind)
            got = (kp, X[ok], z[ok])
            self.keypoints[kind] = got
            self.seconds += time.perf_counter() - t0
        return got


def _depth_mask(depth: np.ndarray, rig: Rig, cfg: CloudConfig) -> np.ndarray | None:
    """Where a keypoint can get a 3-D point (registered depth only): depth within the
    correspondence range, away (3 px) from missing depth, so the keypoint budget is not spent
    on pixels without depth."""
    if not rig.registered:
        return None
    import cv2

    c = cfg.correspond
    ok = ((depth >= c.min_depth_m) & (depth <= c.max_depth_m)).astype(np.uint8)
    return cv2.erode(ok, np.ones((7, 7), np.uint8))


def _gray(rgb: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)


def prepare_frame(index: int, t: float, rgb: np.ndarray, depth: np.ndarray, rig: Rig,
                  cfg: CloudConfig) -> Frame:
    """A :class:`Frame` with its depth cloud (keypoints come on first use)."""
    t0 = time.perf_counter()
    cloud = geometric.frame_cloud(depth, rig, stride=cfg.icp.stride,
                                  min_depth=cfg.correspond.min_depth_m,
                                  max_depth=cfg.icp.max_depth_m)
    return Frame(index, t, rgb, depth, cloud, seconds=time.perf_counter() - t0)


@dataclass
class PairResult:
    """The registration of frame ``j`` to frame ``i``: ``T`` (T_ij, or None when failed),
    ``cov`` (6x6, rotation first, of the left perturbation; None when failed), the ``mode``
    that produced it, feature ``matches`` and ``inliers`` (3-D pairs), ICP ``fitness`` and
    ``rmse`` (NaN when no ICP ran), the feature ``kind`` used, ``sigma0`` of the least
    squares, ``seconds`` and a ``note`` saying why a pair failed or what was overruled."""

    i: int
    j: int
    T: np.ndarray | None
    cov: np.ndarray | None
    mode: str
    matches: int = 0
    inliers: int = 0
    fitness: float = float("nan")
    rmse: float = float("nan")
    kind: str = ""
    sigma0: float = float("nan")
    seconds: float = 0.0
    note: str = ""
    stages: dict = field(default_factory=dict)  # seconds per step: features, icp, geometric

    @property
    def ok(self) -> bool:
        return self.T is not None and self.mode != "failed"


def _photometric(a: Frame, b: Frame, kind: str, rig: Rig, cfg: CloudConfig,
                 noise: KinectNoise, rng: np.random.Generator):
    """Feature estimate of T_ab: (T, cov, sigma0, matches, inliers, weak) with T None when
    fewer than ``min_inliers`` inliers remain; ``weak`` is then RANSAC's estimate from the
    few there were (a guess for the geometric branch), or None."""
    kpa, Xa, za = a.features(kind, rig, cfg, noise)
    kpb, Xb, zb = b.features(kind, rig, cfg, noise)
    m = features.match(kpa, kpb, cfg.features)
    n_match = len(m)
    if n_match < 3:
        return None, None, float("nan"), n_match, 0, None
    P, Q = Xa[m[:, 0]], Xb[m[:, 1]]
    zP, zQ = za[m[:, 0]], zb[m[:, 1]]
    tol = estimate.inlier_tolerance(zP, zQ, noise, cfg.estimate)
    rs = estimate.ransac_rigid(P, Q, tol, cfg.estimate, rng)
    if rs is None:
        return None, None, float("nan"), n_match, 0, None
    inl = rs.inliers
    n_in = int(np.count_nonzero(inl))
    if n_in < cfg.estimate.min_inliers:
        return None, None, float("nan"), n_match, n_in, rs.T
    if cfg.estimate.weights == "depth":
        w = noise.pair_weights(zP[inl], zQ[inl])
    else:
        w = np.ones(n_in)
    try:
        lsq = estimate.weighted_lsq(P[inl], Q[inl], w, rs.T, cfg.estimate)
    except ValueError:  # degenerate inliers (e.g. nearly collinear)
        return None, None, float("nan"), n_match, n_in, rs.T
    return lsq.T, lsq.cov, float(lsq.sigma0), n_match, n_in, None


def _refine(a: Frame, b: Frame, T, cov, cfg: CloudConfig, target_cam, kind: str):
    """ICP refinement of a feature estimate, gated by the features' covariance.

    ICP on depth alone slides along planar walls and is pulled towards zero motion by the
    camera-fixed pattern of the Kinect's disparity quantization; a feature estimate with many
    inliers is then the better one. So the ICP result replaces the features' only when the
    change is consistent with the features' covariance (chi^2 of the 6-vector
    delta = log(T_icp T_feat^-1) at most ``icp.gate_chi2``), i.e. where the features are weak,
    or when the depth plainly rejects the features (ICP's fitness higher by
    ``override_fitness_gain``, or its RMSE below ``override_rmse_ratio`` times the features'):
    features locked onto a repeated pattern.
    Returns (T, cov, fit, note); T is None when neither fits within the ICP limits."""
    fit = geometric.icp(b.cloud, a.cloud, T, cfg.icp, target_cam)
    chi2 = _chi2(T, fit.T, cov)
    if not fit.poor(cfg.icp) and chi2 <= cfg.icp.gate_chi2:
        return fit.T, _icp_cov(fit), fit, ""
    feat = geometric.evaluate(b.cloud, a.cloud, T, cfg.icp, target_cam)
    dist, ang = se3.pose_error(T, fit.T)
    if not fit.poor(cfg.icp) and (fit.fitness > feat.fitness + cfg.icp.override_fitness_gain
                                  or fit.rmse < cfg.icp.override_rmse_ratio * feat.rmse):
        # the depth clearly prefers ICP: the features locked onto a wrong (e.g. repeated) pattern
        return fit.T, _icp_cov(fit), fit, (
            f"ICP moved the {kind} estimate by {dist * 100:.2f} cm / {np.degrees(ang):.2f} deg "
            f"(chi2 {chi2:.0f}) and fits the depth better (fitness {fit.fitness:.2f} vs "
            f"{feat.fitness:.2f}, rmse {fit.rmse * 100:.2f} vs {feat.rmse * 100:.2f} cm): kept ICP")
    if feat.poor(cfg.icp):
        why = "ICP" if fit.poor(cfg.icp) else "the features (ICP's change failed the gate)"
        return None, None, feat, (f"poor depth fit of {why} after the {kind} estimate "
                                  f"(fitness {feat.fitness:.2f}, rmse {feat.rmse * 100:.1f} cm)")
    note = (f"ICP moved the {kind} estimate by {dist * 100:.2f} cm / {np.degrees(ang):.2f} deg "
            f"(chi2 {chi2:.0f}); kept the features")
    return T, cov, feat, note


def _chi2(T_feat: np.ndarray, T_icp: np.ndarray, cov: np.ndarray | None) -> float:
    """Mahalanobis chi^2 of the change from ``T_feat`` to ``T_icp`` under ``cov``."""
    if cov is None or not np.all(np.isfinite(cov)):
        return 0.0
    delta = se3.log(T_icp @ se3.invert(T_feat))
    try:
        return float(delta @ np.linalg.solve(cov, delta))
    except np.linalg.LinAlgError:
        return 0.0


def _geometric(a: Frame, b: Frame, cfg: CloudConfig, target_cam, weak, prior):
    """The geometric branch: ICP from every guess there is (the few photometric inliers'
    RANSAC estimate, the prior motion, the identity, FPFH + RANSAC), the best fit (highest
    fitness) that is not poor wins. Returns (T, cov, fit, mode, why-not)."""
    guesses = [("icp", g) for g in (weak, prior) if g is not None] + [("icp", np.eye(4))]
    best = None
    for name, guess in guesses:
        g = geometric.icp(b.cloud, a.cloud, guess, cfg.icp, target_cam)
        if not g.poor(cfg.icp) and (best is None or g.fitness > best[1].fitness):
            best = (name, g)
    coarse = geometric.fpfh_ransac(b.cloud, a.cloud, cfg.geometric, seed=a.index * 7919 + b.index)
    if coarse is not None:
        g = geometric.icp(b.cloud, a.cloud, coarse.T, cfg.icp, target_cam)
        if not g.poor(cfg.icp) and (best is None or g.fitness > best[1].fitness + 0.02):
            best = ("geometric", g)
    if best is None:
        return None, None, None, "failed", "no geometric fit passed the ICP limits"
    name, g = best
    return g.T, _icp_cov(g), g, name, ""


def _icp_cov(res: geometric.IcpResult) -> np.ndarray | None:
    """Covariance of an ICP pose: rmse^2 times the inverse of Open3D's unit-noise information."""
    try:
        return np.linalg.inv(res.information) * max(res.rmse, 1e-4) ** 2
    except np.linalg.LinAlgError:
        return None


def register_pair(a: Frame, b: Frame, rig: Rig, cfg: CloudConfig, prior: np.ndarray | None = None,
                  noise: KinectNoise = KINECT_V1_NOISE, rng: np.random.Generator | None = None,
                  loop: bool = False) -> PairResult:
    """Register frame ``b`` to frame ``a`` (T_ab maps b's points into a); see the module text.

    ``prior`` is a guess of T_ab (e.g. the previous pair's motion) for the geometric branch;
    ``loop`` marks a loop-closure pair (mode ``loop`` when it succeeds, and no constant-velocity
    guess is tried)."""
    t0 = time.perf_counter()
    rng = rng if rng is not None else np.random.default_rng(a.index * 100003 + b.index)
    kinds = {"auto": ("orb", "sift"), "sift": ("sift",), "orb": ("orb",)}.get(cfg.features.kind)
    if kinds is None:
        raise ValueError(f"cloud.features.kind must be sift, orb or auto, got {cfg.features.kind!r}")
    T = cov = None
    sigma0, n_match, n_in, kind, mode, note = float("nan"), 0, 0, kinds[0], "failed", ""
    stages: dict[str, float] = {}
    tick = time.perf_counter()
    weak = None
    for kind in kinds:
        T, cov, sigma0, n_match, n_in, weak = _photometric(a, b, kind, rig, cfg, noise, rng)
        if T is not None:
            mode = "photometric"
            break
    stages["photometric"] = time.perf_counter() - tick
    tick = time.perf_counter()
    fit = None
    target_cam = rig.color
    if T is not None and cfg.icp.enabled:
        T, cov, fit, note = _refine(a, b, T, cov, cfg, target_cam, kind)
    stages["icp"] = time.perf_counter() - tick
    tick = time.perf_counter()
    if T is None and cfg.geometric.enabled:
        T, cov, fit, mode, why = _geometric(a, b, cfg, target_cam, weak, None if loop else prior)
        note = (note + "; " if note else "") + (
            f"{n_in} photometric inliers ({kinds[-1]}): "
            + (f"switched to {mode}" if T is not None else why))
    elif T is None and not note:
        note = f"{n_in} photometric inliers (< {cfg.estimate.min_inliers}), geometry disabled"
    stages["geometric"] = time.perf_counter() - tick
    if T is None:
        mode = "failed"
    elif loop:
        mode = "loop"
    res = PairResult(a.index, b.index, T, cov if T is not None else None, mode, n_match, n_in,
                     kind=kind, sigma0=sigma0, note=note, stages=stages)
    if fit is not None:
        res.fitness, res.rmse = fit.fitness, fit.rmse
    res.seconds = time.perf_counter() - t0
    return res

