"""Tests of indoormap.cloud.estimate: closed-form fit, RANSAC, weighted least squares, covariance.

Synthetic scenes (seeded): keypoints at random pixels of the ``kinect-v1`` camera with depths
0.5-5 m in frame j (a room seen by a Kinect), a known small motion ``T_ij`` (1-10 degrees,
up to 15 cm per axis), and both frames measured with the Kinect noise: the depth perturbed by
``sigma_Z(z)`` (the point moves ALONG ITS RAY) and the pixel by 0.5 px (lateral).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from indoormap.cloud import se3
from indoormap.cloud.camera import KINECT_V1_NOISE, camera_preset
from indoormap.cloud.estimate import (
    closing_error,
    inlier_tolerance,
    ransac_rigid,
    ray_information,
    rigid_fit,
    scalar_weights,
    weighted_lsq,
)
from indoormap.config import EstimateConfig

CAM = camera_preset("kinect-v1")
LATERAL_PX = 0.5


def _measure(X: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Kinect measurement of camera-frame points X: depth noise sigma_Z(z) along the ray plus a
    pixel noise of LATERAL_PX, re-back-projected."""
    uv = CAM.project(X) + rng.normal(0.0, LATERAL_PX, (len(X), 2))
    z = X[:, 2] + rng.normal(0.0, 1.0, len(X)) * KINECT_V1_NOISE.sigma_z(X[:, 2])
    return CAM.backproject(uv[:, 0], uv[:, 1], z)


def _room_pairs(seed: int, n: int):
    """Scene "room pairs": true points Q (frame j), P = T Q (frame i), the true T_ij, and the rng
    to draw the measurements with."""
    rng = np.random.default_rng(seed)
    Q = CAM.backproject(rng.uniform(0, CAM.width - 1, n), rng.uniform(0, CAM.height - 1, n),
                        rng.uniform(0.5, 5.0, n))
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    xi = np.concatenate([axis * math.radians(rng.uniform(1.0, 10.0)), rng.uniform(-0.15, 0.15, 3)])
    T = se3.exp(xi)
    return Q, Q @ T[:3, :3].T + T[:3, 3], T, rng


def _noisy_room_pairs(seed: int, n: int):
    Q, P, T, rng = _room_pairs(seed, n)
    return _measure(P, rng), _measure(Q, rng), T


def _three_estimates(Pm, Qm):
    """Unit weights, the paper's scalar depth weights, and the ray (anisotropic) information."""
    unit = weighted_lsq(Pm, Qm, np.ones(len(Pm)))
    scalar = weighted_lsq(Pm, Qm, KINECT_V1_NOISE.pair_weights(Pm[:, 2], Qm[:, 2]))
    W = ray_information(Pm, Qm, KINECT_V1_NOISE, LATERAL_PX, CAM.fx, R=scalar.T[:3, :3])
    return unit, scalar, weighted_lsq(Pm, Qm, W, T0=scalar.T)


# --- rigid_fit ---------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(5))
def test_rigid_fit_is_exact_without_noise(seed):
    Q, P, T, rng = _room_pairs(seed, 40)
    assert np.max(np.abs(rigid_fit(P, Q) - T)) < 1e-9
    assert np.max(np.abs(rigid_fit(P, Q, rng.uniform(0.1, 5.0, 40)) - T)) < 1e-9


def test_rigid_fit_large_rotation_and_planar_points_give_a_rotation():
    rng = np.random.default_rng(7)
    Q = np.column_stack([rng.uniform(-2, 2, 30), rng.uniform(-2, 2, 30), np.full(30, 3.0)])  # wall
    T = se3.exp([0.0, 0.0, math.radians(175.0), 1.0, -2.0, 0.5])
    P = Q @ T[:3, :3].T + T[:3, 3]
    got = rigid_fit(P, Q)
    assert np.max(np.abs(got - T)) < 1e-9
    assert np.linalg.det(got[:3, :3]) == pytest.approx(1.0)


def test_rigid_fit_degenerate_is_none():
    Q, P, _, _ = _room_pairs(1, 10)
    assert rigid_fit(P[:2], Q[:2]) is None
    line = np.outer(np.linspace(0.5, 4.0, 10), [0.2, -0.1, 1.0])
    assert rigid_fit(line + [0.1, 0, 0], line) is None  # collinear: the roll about the line is free
    assert rigid_fit(P, Q, np.zeros(10)) is None
    assert rigid_fit(P, Q, np.r_[1.0, 1.0, np.zeros(8)]) is None  # only 2 weighted pairs
    assert rigid_fit(P, Q, np.r_[1.0, 1.0, 1.0, np.zeros(7)]) is not None


def test_rigid_fit_zero_weight_ignores_an_outlier():
    Q, P, T, _ = _room_pairs(2, 20)
    P = P.copy()
    P[5] += [0.5, -0.3, 1.0]
    w = np.ones(20)
    assert np.max(np.abs(rigid_fit(P, Q, w) - T)) > 1e-3  # the outlier pulls the unweighted fit
    w[5] = 0.0
    assert np.max(np.abs(rigid_fit(P, Q, w) - T)) < 1e-9


# --- RANSAC ------------------------------------------------------------------------------------


def test_inlier_tolerance_scales_with_depth_noise():
    cfg = EstimateConfig(inlier_sigmas=3.0, inlier_floor_m=0.01)
    tol = inlier_tolerance([1.0, 4.0, 0.0], [1.0, 2.0, 1.0], KINECT_V1_NOISE, cfg)
    s = KINECT_V1_NOISE.sigma_z
    assert tol[0] == pytest.approx(3.0 * math.sqrt(2.0) * float(s(1.0)) + 0.01)
    assert tol[1] == pytest.approx(3.0 * math.hypot(float(s(4.0)), float(s(2.0))) + 0.01)
    assert tol[1] > 0.06 > 0.02 > tol[0] > 0.01
    assert np.isnan(tol[2])  # missing depth: never an inlier


def _outlier_scene(seed: int, n: int = 500, share: float = 0.4):
    """Scene "40 % gross outliers": noisy room pairs where a share of the frame-i points are
    replaced by random points of the room (wrong matches)."""
    Pm, Qm, T = _noisy_room_pairs(seed, n)
    rng = np.random.default_rng(seed + 1000)
    bad = rng.permutation(n)[: int(round(share * n))]
    Pm[bad] = CAM.backproject(rng.uniform(0, 639, len(bad)), rng.uniform(0, 479, len(bad)),
                              rng.uniform(0.5, 5.0, len(bad)))
    outlier = np.zeros(n, bool)
    outlier[bad] = True
    return Pm, Qm, T, outlier


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ransac_recovers_T_and_inliers_with_40pct_outliers(seed):
    Pm, Qm, T, outlier = _outlier_scene(seed)
    cfg = EstimateConfig()
    tol = inlier_tolerance(Pm[:, 2], Qm[:, 2], KINECT_V1_NOISE, cfg)
    res = ransac_rigid(Pm, Qm, tol, cfg, np.random.default_rng(seed))
    assert res is not None
    dist, angle = se3.pose_error(T, res.T)
    assert dist < 0.01 and angle < math.radians(0.3), (dist, math.degrees(angle))
    tp = np.count_nonzero(res.inliers & ~outlier)
    precision, recall = tp / res.n_inliers, tp / np.count_nonzero(~outlier)
    assert precision > 0.95 and recall > 0.95, (precision, recall)
    assert res.iterations <= cfg.ransac_iterations


def test_ransac_is_deterministic_with_a_seed():
    Pm, Qm, _, _ = _outlier_scene(3)
    tol = inlier_tolerance(Pm[:, 2], Qm[:, 2], KINECT_V1_NOISE)
    a = ransac_rigid(Pm, Qm, tol, EstimateConfig(), np.random.default_rng(42))
    b = ransac_rigid(Pm, Qm, tol, EstimateConfig(), np.random.default_rng(42))
    assert np.array_equal(a.T, b.T) and np.array_equal(a.inliers, b.inliers)
    assert a.iterations == b.iterations


def test_ransac_stops_early_when_all_pairs_agree_and_caps_otherwise():
    Pm, Qm, _ = _noisy_room_pairs(4, 200)
    tol = inlier_tolerance(Pm[:, 2], Qm[:, 2], KINECT_V1_NOISE)
    cfg = EstimateConfig(ransac_iterations=5000)
    res = ransac_rigid(Pm, Qm, tol, cfg, np.random.default_rng(0))
    assert res.iterations < 200 and res.n_inliers > 190
    rng = np.random.default_rng(5)
    junk = ransac_rigid(rng.uniform(0, 4, (200, 3)), rng.uniform(0, 4, (200, 3)), 0.01,
                        EstimateConfig(ransac_iterations=300), rng)
    assert junk is None or junk.iterations == 300


def test_ransac_too_few_pairs_is_none():
    Q, P, _, _ = _room_pairs(5, 2)
    assert ransac_rigid(P, Q, 0.05, EstimateConfig(), np.random.default_rng(0)) is None


# --- weighted least squares --------------------------------------------------------------------


def test_weighted_beats_unweighted_over_200_trials():
    errors = {"unit": [], "scalar": [], "ray": []}
    for seed in range(200):
        Pm, Qm, T = _noisy_room_pairs(seed, 60)
        for name, res in zip(errors, _three_estimates(Pm, Qm)):
            errors[name].append(se3.pose_error(T, res.T))
    mean = {k: np.mean(v, axis=0) for k, v in errors.items()}  # (distance m, angle rad)
    ratio = mean["scalar"] / mean["unit"]
    # the paper's weights: at least 20 % better in translation and rotation (paper: ~30-40 %)
    assert ratio[0] < 0.8 and ratio[1] < 0.8, ratio
    # the anisotropic model (which matches the simulated noise) at least as good as the scalar one
    assert np.all(mean["ray"] <= mean["scalar"]), (mean["ray"], mean["scalar"])


def test_scalar_weights_start_at_the_optimum():
    Pm, Qm, T = _noisy_room_pairs(11, 80)
    w = KINECT_V1_NOISE.pair_weights(Pm[:, 2], Qm[:, 2])
    res = weighted_lsq(Pm, Qm, w)
    assert res.iterations <= 2
    assert np.max(np.abs(res.T - rigid_fit(Pm, Qm, w))) < 1e-10
    assert res.dof == 3 * 80 - 6 and res.residuals.shape == (80,)
    r = Pm - (Qm @ res.T[:3, :3].T + res.T[:3, 3])
    assert np.allclose(res.residuals, np.linalg.norm(r, axis=1))
    assert res.sigma0 == pytest.approx(math.sqrt(np.sum(w * np.sum(r * r, axis=1)) / res.dof))


def test_gauss_newton_converges_from_a_poor_start():
    Pm, Qm, T = _noisy_room_pairs(12, 80)
    w = KINECT_V1_NOISE.pair_weights(Pm[:, 2], Qm[:, 2])
    T0 = se3.exp([0.05, -0.08, 0.06, 0.2, -0.1, 0.15]) @ T  # ~6 degrees, 27 cm off
    res = weighted_lsq(Pm, Qm, w, T0=T0)
    assert np.max(np.abs(res.T - rigid_fit(Pm, Qm, w))) < 1e-9
    assert 2 <= res.iterations <= 10
    W = ray_information(Pm, Qm, KINECT_V1_NOISE, R=T[:3, :3])
    ray = weighted_lsq(Pm, Qm, W, T0=T0)
    grad = np.abs(weighted_lsq(Pm, Qm, W, T0=ray.T, cfg=EstimateConfig(lsq_iterations=1)).T - ray.T)
    assert np.max(grad) < 1e-9  # a converged anisotropic estimate is a fixed point
    assert ray.sigma0 == pytest.approx(1.0, abs=0.2)  # the noise model matches: unitless ~1


def test_weighted_lsq_degenerate_is_a_value_error():
    Q, P, _, _ = _room_pairs(13, 10)
    with pytest.raises(ValueError, match="do not fix"):
        weighted_lsq(P, Q, np.r_[1.0, 1.0, np.zeros(8)])
    with pytest.raises(ValueError, match="weights"):
        weighted_lsq(P, Q, np.ones(9))


def test_scalar_weights_follow_the_config():
    z1, z2 = np.array([1.0, 3.0, 0.0]), np.array([1.0, 4.0, 2.0])
    depth = scalar_weights(z1, z2, KINECT_V1_NOISE, EstimateConfig(weights="depth"))
    assert np.allclose(depth, KINECT_V1_NOISE.pair_weights(z1, z2)) and depth[0] > 50 * depth[1]
    assert np.array_equal(scalar_weights(z1, z2, KINECT_V1_NOISE, EstimateConfig(weights="none")),
                          [1.0, 1.0, 0.0])


def test_ray_information_is_the_inverse_noise_covariance_of_a_pair():
    """Monte Carlo of one pair: the covariance of r = P - (R Q + t) equals inv(W)."""
    T = se3.exp([0.02, 0.3, -0.05, 0.1, 0.0, -0.2])
    Q = np.array([[1.2, -0.8, 3.5]])
    P = Q @ T[:3, :3].T + T[:3, 3]
    rng = np.random.default_rng(14)
    m = 20000
    Pm, Qm = _measure(np.repeat(P, m, 0), rng), _measure(np.repeat(Q, m, 0), rng)
    r = Pm - (Qm @ T[:3, :3].T + T[:3, 3])
    C_mc = np.cov(r.T)
    C = np.linalg.inv(ray_information(P, Q, KINECT_V1_NOISE, LATERAL_PX, CAM.fx, R=T[:3, :3])[0])
    assert np.max(np.abs(C_mc - C)) < 0.05 * np.max(np.abs(C)), (C_mc, C)
    # most of the noise lies along the rays: the largest eigenvalue dominates
    ev = np.linalg.eigvalsh(C)
    assert ev[2] > 20 * ev[1]


def _mahalanobis_figures(model: str, trials: int = 300):
    """Monte Carlo over the noise of one fixed scene: mean squared Mahalanobis error of the
    estimates under their own predicted covariance, and the eigenvalues of inv(mean predicted
    cov) @ (Monte-Carlo cov) (all 1 for a calibrated model)."""
    Q, P, T, _ = _room_pairs(1000, 60)
    rng = np.random.default_rng(15)
    d2, errs, covs = [], [], []
    for _ in range(trials):
        Pm, Qm = _measure(P, rng), _measure(Q, rng)
        _, scalar, ray = _three_estimates(Pm, Qm)
        res = ray if model == "ray" else scalar
        e = se3.log(res.T @ se3.invert(T))  # left perturbation: T_est = exp(e) T_true
        d2.append(e @ np.linalg.solve(res.cov, e))
        errs.append(e)
        covs.append(res.cov)
    ev = np.linalg.eigvals(np.linalg.solve(np.mean(covs, axis=0), np.cov(np.array(errs).T))).real
    return float(np.mean(d2)), np.sort(ev)


def test_covariance_is_calibrated_for_the_matching_noise_model():
    mean_d2, ev = _mahalanobis_figures("ray")
    assert 6.0 * 0.8 < mean_d2 < 6.0 * 1.2, mean_d2
    assert ev[0] > 0.6 and ev[-1] < 1.6, ev


def test_closing_error_of_a_known_transform():
    T = se3.exp([0.0, math.radians(5.0), 0.0, 0.0, 0.0, 0.0])
    T[:3, 3] = [0.03, 0.0, -0.04]
    d, a = closing_error(T)
    assert d == pytest.approx(0.05, abs=1e-12) and a == pytest.approx(math.radians(5.0), abs=1e-12)
    assert closing_error(np.eye(4)) == (0.0, 0.0)
