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
from dataclasses import dataclass, field, replace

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
            kp = features.detect(self.rgb, cfg.features, kind=kind, mask=_depth_mask(self.depth, rig, cfg))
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
    fewer than ``min_inliers`` inliers remain; ``weak`` is then ``(T, cov)`` of the few there
    were (at least 4; cov None below 4, or when they are degenerate), a guess and a soft
    constraint for the geometric branch, or None."""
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
    lsq = None
    if n_in >= 4:
        w = _weights(P[inl], Q[inl], zP[inl], zQ[inl], rs.T, rig, cfg, noise)
        try:
            lsq = estimate.weighted_lsq(P[inl], Q[inl], w, rs.T, cfg.estimate)
        except ValueError:  # degenerate inliers (e.g. nearly collinear)
            lsq = None
    if n_in < cfg.estimate.min_inliers or lsq is None:
        weak = (rs.T, None) if lsq is None else (lsq.T, lsq.cov)
        return None, None, float("nan"), n_match, n_in, weak
    return lsq.T, lsq.cov, float(lsq.sigma0), n_match, n_in, None


def _refine(a: Frame, b: Frame, T, cov, cfg: CloudConfig, target_cam, kind: str):
    """ICP refinement of a feature estimate, fused with it by their information matrices.

    The two are complementary: the feature pairs pin the motion along planar walls, where ICP
    slides (and where the camera-fixed pattern of the Kinect's disparity quantization pulls it
    towards zero motion); the dense depth pins the rotation and the motion across the surfaces.
    With ``delta = log(T_icp T_feat^-1)``, ``I_f = cov^-1`` and ``I_icp`` ICP's point-to-plane
    information times ``icp.information_scale`` (its points' errors are not independent), the
    fused pose is ``exp((I_f + I_icp)^-1 I_icp delta) T_feat`` with covariance
    ``(I_f + I_icp)^-1``. When the two disagree beyond ``icp.gate_chi2`` one of them is wrong:
    ICP wins only when the depth plainly rejects the features (fitness higher by
    ``override_fitness_gain``, or RMSE below ``override_rmse_ratio`` of the features': features
    locked onto a repeated pattern), else the features stay.
    Returns (T, cov, fit, note); T is None when neither fits within the ICP limits."""
    fit = geometric.icp(b.cloud, a.cloud, T, cfg.icp, target_cam)
    ok_cov = cov is not None and np.all(np.isfinite(cov))
    chi2 = float("nan")
    if not fit.poor(cfg.icp) and ok_cov:
        I_i = fit.information * (cfg.icp.information_scale / max(fit.rmse, 1e-4) ** 2)
        T_fused, fused_cov, chi2s = _fuse(T, np.linalg.inv(cov), [(fit.T, _inverse(I_i))],
                                          cfg.icp.gate_chi2)
        chi2 = chi2s[0]
        if chi2 <= cfg.icp.gate_chi2:
            return T_fused, fused_cov, fit, ""
    elif not fit.poor(cfg.icp):
        return fit.T, _icp_cov(fit, cfg.icp.information_scale), fit, ""
    feat = geometric.evaluate(b.cloud, a.cloud, T, cfg.icp, target_cam)
    dist, ang = se3.pose_error(T, fit.T)
    if not fit.poor(cfg.icp) and (fit.fitness > feat.fitness + cfg.icp.override_fitness_gain
                                  or fit.rmse < cfg.icp.override_rmse_ratio * feat.rmse):
        return fit.T, _icp_cov(fit, cfg.icp.information_scale), fit, (
            f"ICP moved the {kind} estimate by {dist * 100:.2f} cm / {np.degrees(ang):.2f} deg "
            f"(chi2 {chi2:.0f}) and fits the depth better (fitness {fit.fitness:.2f} vs "
            f"{feat.fitness:.2f}, rmse {fit.rmse * 100:.2f} vs {feat.rmse * 100:.2f} cm): kept ICP")
    if feat.poor(cfg.icp):
        return None, None, feat, (f"poor depth fit after the {kind} estimate (fitness "
                                  f"{feat.fitness:.2f}, rmse {feat.rmse * 100:.1f} cm)")
    return T, cov, feat, (f"ICP moved the {kind} estimate by {dist * 100:.2f} cm / "
                          f"{np.degrees(ang):.2f} deg (chi2 {chi2:.0f}); kept the features")


def _geometric(a: Frame, b: Frame, cfg: CloudConfig, target_cam, weak, prior, dt):
    """The geometric branch: ICP (coarse to fine, ``geometric.icp_voxels_m``) from every guess
    there is (the few photometric inliers' estimate, the prior motion, the identity, FPFH +
    RANSAC); of the fits within the ICP limits and a hand-held camera's speed, the one with the
    highest fitness wins (the one nearest the prior among equals). It is then fused, by
    information, with what else is known in the directions where a planar scene leaves ICP
    free to slide: the few photometric inliers' estimate and the constant-velocity prior
    (``geometric.prior_accel_mps2``, ``prior_angular_accel_rps2``: the motion may change by
    ``a dt^2``). Returns (T, cov, fit, mode, why-not)."""
    g_cfg = cfg.geometric
    icp_cfg = replace(cfg.icp, voxels_m=tuple(g_cfg.icp_voxels_m),
                      iterations=tuple(g_cfg.icp_iterations))
    weak_T, weak_cov = weak if weak is not None else (None, None)
    guesses = [("icp", g) for g in (weak_T, prior) if g is not None] + [("icp", np.eye(4))]
    best, why = None, "no geometric fit passed the ICP limits"
    slid = []  # fits within the ICP limits that moved too far: ICP sliding on a plain view

    def key(name, g):
        near = se3.pose_error(prior, g.T)[0] if prior is not None else 0.0
        return (round(g.fitness - (0.02 if name == "geometric" else 0.0), 2), -near)

    def consider(name, g):
        nonlocal best, why
        if g.poor(icp_cfg):
            return
        if not _plausible(g.T, dt, cfg):
            why = "the geometric fits imply an implausible motion"
            slid.append((name, g))
            return
        if best is None or key(name, g) > key(*best):
            best = (name, g)

    for name, guess in guesses:
        consider(name, geometric.icp(b.cloud, a.cloud, guess, icp_cfg, target_cam))
    if best is None or best[1].fitness < 0.9:
        coarse = geometric.fpfh_ransac(b.cloud, a.cloud, g_cfg, seed=a.index * 7919 + b.index)
        if coarse is not None:
            consider("geometric", geometric.icp(b.cloud, a.cloud, coarse.T, icp_cfg, target_cam))
    terms = []
    if weak_T is not None and weak_cov is not None:
        terms.append((weak_T, weak_cov))
    if prior is not None and dt is not None and dt > 0:
        st, sr = g_cfg.prior_accel_mps2 * dt * dt, g_cfg.prior_angular_accel_rps2 * dt * dt
        terms.append((prior, np.diag([sr * sr] * 3 + [st * st] * 3)))
    if best is None and slid and prior is not None and any(cov is not None for _, cov in terms):
        # a plain view: ICP slid along it; the prior (and the few features) hold the directions
        # it cannot see, provided the fused motion is plausible
        name, g = min(slid, key=lambda c: se3.pose_error(prior, c[1].T)[0])
        T, cov, _ = _fuse(g.T, g.information * (g_cfg.information_scale / max(g.rmse, 1e-4) ** 2),
                          terms, float("inf"))
        if _plausible(T, dt, cfg):
            return T, cov, g, name, ""
    if best is None:
        return None, None, None, "failed", why
    name, g = best
    T, cov, _ = _fuse(g.T, g.information * (g_cfg.information_scale / max(g.rmse, 1e-4) ** 2),
                      terms, cfg.icp.gate_chi2)
    return T, cov, g, name, ""


def _fuse(T0: np.ndarray, I0: np.ndarray, terms, gate: float):
    """Fuse pose ``T0`` (information ``I0``) with ``terms`` ``(T_k, cov_k)`` by information,
    linearised at T0 (left perturbation, rotation first); a term further than ``gate`` (chi^2
    of its difference under its covariance plus T0's) is left out. Returns (T, cov, the chi^2
    of each term: inf for a term without a usable covariance)."""
    I = I0.copy()
    b = np.zeros(6)
    C0 = np.linalg.pinv(I0)
    chi2s = []
    for T_k, cov_k in terms:
        chi2 = float("inf")
        if cov_k is not None and np.all(np.isfinite(cov_k)):
            d = se3.log(T_k @ se3.invert(T0))
            try:
                chi2 = float(d @ np.linalg.solve(cov_k + C0, d))
                I_k = np.linalg.inv(cov_k)
            except np.linalg.LinAlgError:
                chi2 = float("inf")
            if chi2 <= gate:
                I += I_k
                b += I_k @ d
        chi2s.append(chi2)
    cov = _inverse(I)
    return se3.exp(cov @ b) @ T0, cov, chi2s


def _inverse(I: np.ndarray) -> np.ndarray:
    """The inverse of an information matrix (a tiny ridge keeps a flat direction finite)."""
    return np.linalg.inv(I + 1e-12 * np.eye(len(I)))


def _plausible(T: np.ndarray, dt: float | None, cfg: CloudConfig) -> bool:
    """Whether relative pose ``T`` over ``dt`` seconds is within a hand-held camera's speed and
    turn rate (always True when ``dt`` is unknown, e.g. numbered frames)."""
    if dt is None or not dt > 0:
        return True
    d, ang = se3.pose_error(np.eye(4), T)
    g = cfg.geometric
    return d <= g.max_speed_mps * dt and np.degrees(ang) <= g.max_turn_dps * dt


def _weights(P, Q, zP, zQ, T, rig: Rig, cfg: CloudConfig, noise: KinectNoise):
    """The least-squares weights of ``cfg.estimate.weights``: ``ray`` per-pair 3x3 information
    (depth noise along each point's ray plus 0.5 px laterally), ``depth`` the paper's scalar
    weights, ``none`` ones."""
    kind = cfg.estimate.weights
    if kind == "ray":
        f = 0.5 * (rig.color.fx + rig.color.fy)
        return estimate.ray_information(P, Q, noise, f=f, R=T[:3, :3])
    if kind in ("depth", "none"):
        return estimate.scalar_weights(zP, zQ, noise, cfg.estimate)
    raise ValueError(f"cloud.estimate.weights must be ray, depth or none, got {kind!r}")


def _icp_cov(res: geometric.IcpResult, scale: float) -> np.ndarray | None:
    """Covariance of an ICP pose: rmse^2 / ``scale`` (``icp.information_scale``) times the
    inverse of the point-to-plane information."""
    try:
        return np.linalg.inv(res.information) * max(res.rmse, 1e-4) ** 2 / scale
    except np.linalg.LinAlgError:
        return None


def register_pair(a: Frame, b: Frame, rig: Rig, cfg: CloudConfig, prior: np.ndarray | None = None,
                  noise: KinectNoise = KINECT_V1_NOISE, rng: np.random.Generator | None = None,
                  loop: bool = False, dt: float | None = None) -> PairResult:
    """Register frame ``b`` to frame ``a`` (T_ab maps b's points into a); see the module text.

    ``prior`` is a guess of T_ab (e.g. the previous pair's motion) for the geometric branch;
    ``loop`` marks a loop-closure pair (mode ``loop`` when it succeeds, and no constant-velocity
    guess is tried); ``dt`` the time between the frames (s) when known: a result implying more
    than ``geometric.max_speed_mps`` / ``max_turn_dps`` is refused."""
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
        if T is not None and not _plausible(T, dt, cfg):
            note = (f"the {kind} estimate implies an implausible motion "
                    f"({np.linalg.norm(T[:3, 3]) * 100:.1f} cm in {dt:.3f} s)")
            T = cov = weak = None
        if T is not None:
            mode = "photometric"
            break
    stages["photometric"] = time.perf_counter() - tick
    tick = time.perf_counter()
    fit = None
    target_cam = rig.color
    if T is not None and cfg.icp.enabled:
        T, cov, fit, note = _refine(a, b, T, cov, cfg, target_cam, kind)
        if T is not None and not _plausible(T, dt, cfg):
            T = cov = None
            note = "the refined estimate implies an implausible motion"
    stages["icp"] = time.perf_counter() - tick
    tick = time.perf_counter()
    if T is None and cfg.geometric.enabled:
        T, cov, fit, mode, why = _geometric(a, b, cfg, target_cam, weak, None if loop else prior,
                                            dt)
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

