"""Rigid transforms from 3-D point pairs: closed form, RANSAC, weighted least squares, covariance.

Steps 3-4 of the RGB-D registration (issue 4; Khoshelham, dos Santos & Vosselman, "Generation and
weighting of 3D point correspondences for improved registration of RGB-D data", slides 10-11).
Convention throughout: ``P`` (N, 3) are points in frame i, ``Q`` (N, 3) the same physical points
in frame j, and the estimate is ``T_ij`` (4x4) with ``P ~ R Q + t`` (the paper's
``X_{i,j-1} = R_j^{j-1} X_{i,j} + t_j^{j-1}``), metres.

* :func:`rigid_fit`: weighted closed-form fit (Umeyama 1991 / Kabsch via SVD, no scale, the
  reflection case handled), None when the pairs do not fix a rotation.
* :func:`inlier_tolerance`, :func:`ransac_rigid`: RANSAC on minimal samples of 3 pairs, with a
  per-pair threshold scaled by the depth noise of both points,
  ``cfg.inlier_sigmas * sqrt(sigma_Z(z_i)^2 + sigma_Z(z_j)^2) + cfg.inlier_floor_m``.
  Hypotheses are made and scored in batches (batched 3x3 SVD, a residual matrix of hypotheses by
  pairs); samples whose three pairwise distances disagree between the frames by more than the
  tolerances (a rigid motion keeps distances) or that are nearly collinear are dropped before
  fitting. The loop stops once ``cfg.ransac_confidence`` is reached for the best inlier ratio
  (``k = log(1 - p) / log(1 - e^3)``, counted in drawn samples) or after
  ``cfg.ransac_iterations`` samples.
* :func:`weighted_lsq`: Gauss-Newton on ``sum_i r_i^T W_i r_i``, ``r_i = P_i - (R Q_i + t)``, with
  scalar weights (the paper: ``w_i = 1 / (sigma_Z(Z_{i,j-1})^2 + sigma_Z(Z_{i,j})^2)``, or ones for
  ``--weights none``) or per-pair 3x3 information matrices (:func:`ray_information`: the depth
  noise along each point's viewing ray). The update is the left perturbation
  ``T = exp(delta) T0``, ``delta = (w, t)`` rotation first (:mod:`indoormap.cloud.se3`), so the
  covariance of ``delta`` is expressed in frame i, in Open3D's pose-graph order.

Covariance and units: ``cov = sigma0^2 (J^T W J)^-1`` (6x6; rad^2 in the rotation block, m^2 in the
translation block, rad m across) with the a-posteriori variance factor
``sigma0^2 = sum r^T W r / (3 N - 6)``. With weights in 1/m^2 (inverse variances) ``sigma0`` is
unitless and close to 1 when the noise model is right (greater than 1: the noise is larger than
modelled); with unit weights ``sigma0`` is the RMS residual per coordinate, in metres. The
a-posteriori scaling makes the covariance right in size for any weight scale, but only a weight
model with the right SHAPE (:func:`ray_information` for Kinect-like noise) makes it right in
direction: scalar weights treat each pair's error as isotropic while depth noise is elongated
along the viewing rays.

:func:`closing_error`: the paper's closing translation and rotation of an end-to-start transform
(slide 15). :func:`scalar_weights` applies ``cfg.weights`` (``depth`` | ``none``).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from ..config import EstimateConfig
from . import se3
from .camera import KinectNoise

log = logging.getLogger(__name__)

__all__ = ["RansacResult", "LsqResult", "rigid_fit", "inlier_tolerance", "scalar_weights",
           "ray_information", "ransac_rigid", "weighted_lsq", "closing_error"]

#: Centred point sets whose second singular value is below this fraction of the first are
#: collinear (the rotation about their line is free).
_COLLINEAR_RATIO = 1e-6
#: RANSAC samples: shortest side (m) and height over longest side below these are rejected.
_MIN_SAMPLE_SIDE_M = 0.02
_MIN_SAMPLE_HEIGHT_RATIO = 0.05
#: Hypotheses per RANSAC batch (more: fewer Python round trips, less early stopping).
_BATCH = 64
#: Gauss-Newton stops when the update is below these (rad, m).
_GN_TOL_ROT = 1e-10
_GN_TOL_TRANS = 1e-10


@dataclass(frozen=True)
class RansacResult:
    """The best RANSAC hypothesis, refitted on its inliers: ``T`` (4x4, ``P ~ R Q + t``),
    ``inliers`` (N,) bool, ``iterations`` = samples drawn (rejected samples included)."""

    T: np.ndarray
    inliers: np.ndarray
    iterations: int

    @property
    def n_inliers(self) -> int:
        return int(np.count_nonzero(self.inliers))


@dataclass(frozen=True)
class LsqResult:
    """A weighted least-squares estimate: ``T`` (4x4), ``cov`` (6x6, of the left perturbation
    ``(w, t)`` rotation first; rad^2 / m^2), ``sigma0`` (a-posteriori standard deviation of unit
    weight: unitless for weights in 1/m^2, metres for unit weights), ``residuals`` (N,) norms of
    ``P - (R Q + t)`` in m, ``iterations`` (Gauss-Newton updates applied), ``dof`` (3 N - 6, N
    counting pairs of non-zero weight)."""

    T: np.ndarray
    cov: np.ndarray
    sigma0: float
    residuals: np.ndarray
    iterations: int
    dof: int

    @property
    def information(self) -> np.ndarray:
        """``inv(cov)``: the 6x6 information matrix (Open3D pose-graph edge order)."""
        return np.linalg.inv(self.cov)


def _pairs(P, Q) -> tuple[np.ndarray, np.ndarray]:
    P = np.asarray(P, dtype=float).reshape(-1, 3)
    Q = np.asarray(Q, dtype=float).reshape(-1, 3)
    if P.shape != Q.shape:
        raise ValueError(f"P and Q must have the same number of points, got {len(P)} and {len(Q)}")
    return P, Q


def _finite_rows(X: np.ndarray) -> np.ndarray:
    return np.all(np.isfinite(X), axis=1)


def _transform(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _apply(T: np.ndarray, Q: np.ndarray) -> np.ndarray:
    return Q @ T[:3, :3].T + T[:3, 3]


def _kabsch(H: np.ndarray) -> np.ndarray:
    """Rotations (..., 3, 3) maximising trace(R H) for cross-covariances ``H = sum q p^T``:
    ``R = V diag(1, 1, det(V U^T)) U^T`` with ``H = U S V^T`` (the reflection case handled)."""
    U, _, Vt = np.linalg.svd(H)
    V = np.swapaxes(Vt, -1, -2)
    Ut = np.swapaxes(U, -1, -2)
    d = np.sign(np.linalg.det(V @ Ut))
    d = np.where(d == 0, 1.0, d)
    V = V.copy()
    V[..., :, 2] *= d[..., None]
    return V @ Ut


def rigid_fit(P, Q, w=None) -> np.ndarray | None:
    """The rigid transform ``T`` (4x4) minimising ``sum_i w_i |P_i - (R Q_i + t)|^2`` in closed
    form (weighted centroids, SVD of the weighted cross-covariance; a reflection is turned into
    the nearest rotation). ``w`` (N,) non-negative weights, ones when None. None when the fit is
    degenerate: fewer than 3 pairs of positive weight, non-finite input, or collinear points in
    either frame."""
    P, Q = _pairs(P, Q)
    w = np.ones(len(P)) if w is None else np.asarray(w, dtype=float).ravel()
    if w.shape != (len(P),):
        raise ValueError(f"w must have one weight per pair ({len(P)}), got shape {w.shape}")
    keep = (w > 0) & np.isfinite(w) & _finite_rows(P) & _finite_rows(Q)
    if np.count_nonzero(keep) < 3:
        return None
    P, Q, w = P[keep], Q[keep], w[keep]
    w = w / w.sum()
    pc, qc = w @ P, w @ Q
    Pd, Qd = P - pc, Q - qc
    sw = np.sqrt(w)[:, None]
    for X in (Pd, Qd):
        s = np.linalg.svd(X * sw, compute_uv=False)
        if not s[0] > 0 or s[1] < _COLLINEAR_RATIO * s[0]:
            return None
    R = _kabsch((Qd * w[:, None]).T @ Pd)
    return _transform(R, pc - R @ qc)


def inlier_tolerance(z_i, z_j, noise: KinectNoise, cfg: EstimateConfig | None = None) -> np.ndarray:
    """Per-pair RANSAC thresholds (N,) in m: ``cfg.inlier_sigmas * sqrt(sigma_Z(z_i)^2 +
    sigma_Z(z_j)^2) + cfg.inlier_floor_m`` for the depths ``z_i``, ``z_j`` (m) of the two points
    of each pair (a pair with a missing depth gets NaN: never an inlier)."""
    cfg = cfg or EstimateConfig()
    sz = np.sqrt(noise.sigma_z(z_i) ** 2 + noise.sigma_z(z_j) ** 2)
    return cfg.inlier_sigmas * np.asarray(sz, dtype=float).ravel() + cfg.inlier_floor_m


def scalar_weights(z_i, z_j, noise: KinectNoise, cfg: EstimateConfig | None = None) -> np.ndarray:
    """The scalar weights (N,) of ``cfg.weights``: ``depth`` the paper's
    ``1 / (sigma_Z(z_i)^2 + sigma_Z(z_j)^2)`` (1/m^2, :meth:`KinectNoise.pair_weights`), ``none``
    ones (0 where a depth is missing, in both cases)."""
    cfg = cfg or EstimateConfig()
    z_i, z_j = (np.asarray(z, dtype=float).ravel() for z in (z_i, z_j))
    w = noise.pair_weights(z_i, z_j)
    if cfg.weights == "depth":
        return w
    if cfg.weights == "none":
        return (w > 0).astype(float)
    raise ValueError(f"unknown weights {cfg.weights!r} (depth | none)")


def _point_covariance(X: np.ndarray, noise: KinectNoise, lateral_sigma_px: float,
                      f: float) -> np.ndarray:
    """Covariances (N, 3, 3) of back-projected points X (camera frame) for a depth error of
    std sigma_Z(z) (moving the point along its ray by dz * X / z) and a pixel error of
    ``lateral_sigma_px`` in u and v (moving it by z / f per pixel in x and y)."""
    z = X[:, 2]
    ray = X / z[:, None]
    sz = noise.sigma_z(z)
    C = (sz * sz)[:, None, None] * ray[:, :, None] * ray[:, None, :]
    lat = (z * lateral_sigma_px / f) ** 2
    C[:, 0, 0] += lat
    C[:, 1, 1] += lat
    return C


def ray_information(Pc_i, Pc_j, noise: KinectNoise, lateral_sigma_px: float = 0.5,
                    f: float = 525.0, R=None) -> np.ndarray:
    """Per-pair information matrices (N, 3, 3) in 1/m^2 for :func:`weighted_lsq`: the inverse of
    ``C_i + R C_j R^T``, where ``C`` is each point's covariance in its own camera frame
    (``Pc_i``, ``Pc_j`` (N, 3), z forward): ``sigma_Z(z)^2`` along its viewing ray (the direction
    ``X / z``, in which a depth error moves a back-projected point) plus the lateral
    ``(z sigma_px / f)^2`` in x and y of a pixel error of ``lateral_sigma_px`` at focal length
    ``f`` (px). ``R`` (3x3, default identity) rotates frame j into frame i: pass the rotation of
    the current estimate (RANSAC's); consecutive Kinect frames barely rotate. Pairs with a
    missing depth get a zero matrix (no weight)."""
    Pi, Pj = _pairs(Pc_i, Pc_j)
    R = np.eye(3) if R is None else np.asarray(R, dtype=float)[:3, :3]
    C = _point_covariance(Pi, noise, lateral_sigma_px, f)
    C += R @ _point_covariance(Pj, noise, lateral_sigma_px, f) @ R.T
    ok = np.all(np.isfinite(C), axis=(1, 2)) & (Pi[:, 2] > 0) & (Pj[:, 2] > 0)
    out = np.zeros_like(C)
    if np.any(ok):
        out[ok] = np.linalg.inv(C[ok])
    return out


def _sample_ok(A: np.ndarray, B: np.ndarray, tol3: np.ndarray) -> np.ndarray:
    """Which minimal samples (S, 3, 3 points) are usable: sides long enough and not thin in
    frame j (A), and every side of the same length in both frames within the two tolerances."""
    e_a = A[:, [1, 2, 0]] - A            # sides 01, 12, 20
    e_b = B[:, [1, 2, 0]] - B
    la, lb = np.linalg.norm(e_a, axis=2), np.linalg.norm(e_b, axis=2)
    tol_side = tol3 + tol3[:, [1, 2, 0]]
    consistent = np.all(np.abs(la - lb) <= tol_side, axis=1)
    longest = la.max(axis=1)
    area2 = np.linalg.norm(np.cross(e_a[:, 0], e_a[:, 1]), axis=1)
    shape_ok = ((la.min(axis=1) >= _MIN_SAMPLE_SIDE_M)
                & (area2 >= _MIN_SAMPLE_HEIGHT_RATIO * longest ** 2))
    return consistent & shape_ok


def _fit_batch(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unweighted closed-form fits of S samples at once: B (S, k, 3) in frame i ~ R A + t."""
    ac, bc = A.mean(axis=1), B.mean(axis=1)
    H = np.swapaxes(A - ac[:, None], 1, 2) @ (B - bc[:, None])
    R = _kabsch(H)
    t = bc - np.einsum("sij,sj->si", R, ac)
    return R, t


def _score(P, Q, R, t, tol):
    """Inlier masks (S, N) and truncated costs (S,) ``sum min((r / tol)^2, 1)`` of hypotheses."""
    r = P[None] - (Q @ np.swapaxes(R, 1, 2) + t[:, None])
    e = np.einsum("snk,snk->sn", r, r) / (tol * tol)
    inl = e < 1.0
    return inl, np.minimum(e, 1.0).sum(axis=1)


def _needed(n_in: int, n: int, confidence: float) -> float:
    """Samples of 3 needed for ``confidence`` at inlier ratio n_in / n."""
    e3 = (n_in / n) ** 3
    if e3 >= 1.0:
        return 1.0
    if e3 <= 0.0:
        return math.inf
    return math.log(1.0 - confidence) / math.log(1.0 - e3)


def ransac_rigid(P, Q, tol, cfg: EstimateConfig | None = None,
                 rng: np.random.Generator | None = None) -> RansacResult | None:
    """RANSAC for ``T_ij`` from pairs ``P`` (frame i), ``Q`` (frame j) (N, 3), with per-pair
    thresholds ``tol`` (N,) or a scalar, m (:func:`inlier_tolerance`). A pair is an inlier when
    ``|P - (R Q + t)| < tol``; a hypothesis scores its inlier count, ties broken by the lower
    truncated cost ``sum min((r / tol)^2, 1)``. The best one is refitted on its inliers
    (:func:`rigid_fit`) and the inliers re-collected once (kept only if that does not lose
    inliers). ``rng`` makes it repeatable (default: seed 0). None when there are fewer than 3
    pairs or no usable sample was found."""
    cfg = cfg or EstimateConfig()
    rng = np.random.default_rng(0) if rng is None else rng
    P, Q = _pairs(P, Q)
    n = len(P)
    tol = np.broadcast_to(np.asarray(tol, dtype=float), (n,)).copy()
    valid = _finite_rows(P) & _finite_rows(Q) & np.isfinite(tol) & (tol > 0)
    if np.count_nonzero(valid) < 3:
        return None
    tol[~valid] = np.nan  # never an inlier (comparisons with NaN are False)
    idx_valid = np.flatnonzero(valid)
    Pz, Qz = np.where(valid[:, None], P, 0.0), np.where(valid[:, None], Q, 0.0)
    cap = max(int(cfg.ransac_iterations), 1)
    best = (-1, math.inf)
    best_R = best_t = None
    drawn, needed = 0, math.inf
    while drawn < min(cap, needed):
        m = int(min(_BATCH, cap - drawn))
        s = idx_valid[rng.integers(0, len(idx_valid), size=(m, 3))]
        drawn += m
        s = s[(s[:, 0] != s[:, 1]) & (s[:, 1] != s[:, 2]) & (s[:, 0] != s[:, 2])]
        A, B = Q[s], P[s]
        s = s[_sample_ok(A, B, tol[s])]
        if len(s) == 0:
            continue
        R, t = _fit_batch(Q[s], P[s])
        inl, cost = _score(Pz, Qz, R, t, tol)
        count = inl.sum(axis=1)
        k = int(np.lexsort((cost, -count))[0])
        if (count[k], -cost[k]) > (best[0], -best[1]):
            best, best_R, best_t = (int(count[k]), float(cost[k])), R[k], t[k]
            needed = _needed(best[0], len(idx_valid), cfg.ransac_confidence)
    if best_R is None or best[0] < 3:
        log.debug("ransac_rigid: no usable hypothesis among %d samples of %d pairs", drawn, n)
        return None
    T = _transform(best_R, best_t)
    inliers, _ = _score(Pz, Qz, best_R[None], best_t[None], tol)
    inliers = inliers[0]
    refit = rigid_fit(P[inliers], Q[inliers])
    if refit is not None:
        again, _ = _score(Pz, Qz, refit[None, :3, :3], refit[None, :3, 3], tol)
        if np.count_nonzero(again[0]) >= np.count_nonzero(inliers):
            T, inliers = refit, again[0]
    log.debug("ransac_rigid: %d of %d inliers after %d samples", np.count_nonzero(inliers), n,
              drawn)
    return RansacResult(T=T, inliers=inliers, iterations=drawn)


def weighted_lsq(P, Q, w, T0=None, cfg: EstimateConfig | None = None) -> LsqResult:
    """Weighted least squares for ``T_ij``: minimise ``sum_i r_i^T W_i r_i`` with
    ``r_i = P_i - (R Q_i + t)`` by Gauss-Newton on the left perturbation ``T = exp(delta) T0``,
    ``delta = (w, t)`` (Jacobian of r_i: ``[[Y_i]x, -I]`` with ``Y_i = R Q_i + t``).

    ``w``: (N,) scalar weights (``W_i = w_i I``; the paper's depth weights in 1/m^2, or ones) or
    (N, 3, 3) information matrices (:func:`ray_information`). ``T0``: the start (default: the
    closed-form :func:`rigid_fit`, with the scalar weights or with ``trace(W_i) / 3``; for scalar
    weights this is already the optimum, so Gauss-Newton only confirms it). At most
    ``cfg.lsq_iterations`` updates. Returns :class:`LsqResult` with
    ``cov = sigma0^2 (J^T W J)^-1`` and ``sigma0^2 = sum r^T W r / (3 N - 6)`` (N: pairs of
    non-zero weight; ``sigma0`` NaN, and ``cov`` unscaled, when 3 N - 6 = 0). A ValueError when
    the pairs do not fix the transform (fewer than 3 weighted pairs, collinear points)."""
    cfg = cfg or EstimateConfig()
    P, Q = _pairs(P, Q)
    w = np.asarray(w, dtype=float)
    n = len(P)
    if w.shape == (n,):
        W = w[:, None, None] * np.eye(3)
        scalar = w
    elif w.shape == (n, 3, 3):
        W = 0.5 * (w + np.swapaxes(w, 1, 2))
        scalar = np.trace(W, axis1=1, axis2=2) / 3.0
    else:
        raise ValueError(f"w must be (N,) weights or (N, 3, 3) information matrices for N = {n}, "
                         f"got shape {w.shape}")
    ok = np.all(np.isfinite(W), axis=(1, 2)) & (scalar > 0) & _finite_rows(P) & _finite_rows(Q)
    P, Q, W, scalar = P[ok], Q[ok], W[ok], scalar[ok]
    if T0 is None:
        T0 = rigid_fit(P, Q, scalar)
        if T0 is None:
            raise ValueError(f"weighted_lsq: {len(P)} weighted pairs do not fix a rigid transform "
                             f"(fewer than 3, or collinear)")
    T = np.array(T0, dtype=float)
    iterations = 0
    for _ in range(max(int(cfg.lsq_iterations), 0)):
        A, b, _, _ = _normal_equations(P, Q, W, T)
        try:
            delta = np.linalg.solve(A, -b)
        except np.linalg.LinAlgError:
            raise ValueError("weighted_lsq: singular normal equations (degenerate pairs)") from None
        T = se3.exp(delta) @ T
        iterations += 1
        if np.linalg.norm(delta[:3]) < _GN_TOL_ROT and np.linalg.norm(delta[3:]) < _GN_TOL_TRANS:
            break
    A, _, r, cost = _normal_equations(P, Q, W, T)
    dof = 3 * len(P) - 6
    try:
        A_inv = np.linalg.inv(A)
    except np.linalg.LinAlgError:
        raise ValueError("weighted_lsq: singular normal equations (degenerate pairs)") from None
    if dof > 0:
        var0 = cost / dof
        sigma0 = math.sqrt(var0)
        cov = var0 * A_inv
    else:
        sigma0, cov = math.nan, A_inv
    residuals = np.full(n, np.nan)
    residuals[ok] = np.linalg.norm(r, axis=1)
    return LsqResult(T=T, cov=0.5 * (cov + cov.T), sigma0=sigma0, residuals=residuals,
                     iterations=iterations, dof=dof)


def _normal_equations(P, Q, W, T):
    """``J^T W J`` (6x6), ``J^T W r`` (6,), residuals (N, 3) and ``sum r^T W r`` at T."""
    Y = _apply(T, Q)
    r = P - Y
    J = np.concatenate([se3.hat(Y), np.broadcast_to(-np.eye(3), (len(Y), 3, 3))], axis=2)  # (N,3,6)
    WJ = W @ J
    A = np.einsum("nki,nkj->ij", J, WJ)
    Wr = np.einsum("nij,nj->ni", W, r)
    b = np.einsum("nki,nk->i", J, Wr)
    return A, b, r, float(np.einsum("ni,ni->", r, Wr))


def closing_error(T) -> tuple[float, float]:
    """Closing distance (m) and angle (rad) of an end-to-start transform (slide 15 of the paper):
    ``|t|`` and the rotation angle of R; zero for a perfectly closed loop."""
    T = np.asarray(T, dtype=float)
    return float(np.linalg.norm(T[:3, 3])), float(se3.rotation_angle(T[:3, :3]))
