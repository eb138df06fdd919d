"""indoormap.cloud.posegraph: information, keyframe motion test, loop candidates, components,
Open3D pose-graph optimisation of a synthetic chain, closing error."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from indoormap.cloud import posegraph, se3
from indoormap.config import PoseGraphConfig

PG = PoseGraphConfig()


def _pose(x, y, yaw_deg):
    T = se3.exp(np.array([0.0, 0.0, math.radians(yaw_deg), 0.0, 0.0, 0.0]))
    T[:3, 3] = [x, y, 0.0]
    return T


def test_information_inverts_a_covariance_with_a_floor():
    cov = np.diag([1e-4, 4e-4, 9e-4, 1e-6, 4e-6, 9e-6])
    info = posegraph.information(cov)
    expect = 1.0 / (np.diag(cov) + np.array([1e-8] * 3 + [1e-8] * 3))
    np.testing.assert_allclose(np.diag(info), expect, rtol=1e-9)
    # a singular covariance is capped at 0.1 mrad / 0.1 mm
    capped = posegraph.information(np.zeros((6, 6)))
    np.testing.assert_allclose(np.diag(capped), 1e8, rtol=1e-9)
    assert np.all(np.isfinite(posegraph.information(None)))
    assert np.all(np.isfinite(posegraph.information(np.full((6, 6), np.nan))))


def test_moved_by_distance_or_angle():
    a = np.eye(4)
    assert not posegraph.moved(a, _pose(0.2, 0.0, 10.0), PG)
    assert posegraph.moved(a, _pose(0.26, 0.0, 0.0), PG)
    assert posegraph.moved(a, _pose(0.0, 0.0, 16.0), PG)


def test_loop_candidates_order_and_filters():
    cfg = dataclasses.replace(PG, loop_max_candidates=2)
    here = _pose(0.0, 0.0, 0.0)  # camera z = world z here: rotate about camera z keeps the axis
    # camera z axis of these poses is world z; tilt one by 60 deg about x to change its view
    tilted = se3.exp(np.array([math.radians(60), 0, 0, 0, 0, 0]))
    tilted[:3, 3] = [0.1, 0.0, 0.0]
    kf = [(0, _pose(0.5, 0.0, 0.0)), (5, _pose(0.2, 0.0, 0.0)), (10, _pose(0.3, 0.0, 0.0)),
          (20, _pose(1.5, 0.0, 0.0)), (30, tilted), (90, _pose(0.0, 0.05, 0.0))]
    got = posegraph.loop_candidates(here, 100, kf, cfg)
    # 90 too recent (< 30 frames), 20 too far (> 1 m), 30 looks elsewhere; nearest first, 2 kept
    assert got == [5, 10]
    assert posegraph.loop_candidates(here, 100, kf, PG) == [5, 10, 0]


def test_components_of_a_broken_chain():
    E = posegraph.Edge
    edges = [E(0, 1, np.eye(4), None), E(1, 2, np.eye(4), None), E(3, 4, np.eye(4), None)]
    lab = posegraph.components(6, edges)
    assert lab[0] == lab[1] == lab[2] and lab[3] == lab[4]
    assert len({lab[0], lab[3], lab[5]}) == 3
    assert list(posegraph.components(3, [])) == [0, 1, 2]


def _square_loop(n=24, side=2.0):
    """True camera-to-world poses around a square (a closed loop: the last equals the first)."""
    poses = []
    per = n // 4
    for k in range(n + 1):
        q, r = divmod(k % n, per)
        s = r / per * side
        xy = [(s, 0.0), (side, s), (side - s, side), (0.0, side - s)][q]
        yaw = 90.0 * q + 90.0 * r / per
        poses.append(_pose(xy[0], xy[1], yaw))
    return np.array(poses)


def _chain(truth, rng, sig_t=0.01, sig_r=math.radians(0.5)):
    """Noisy odometry edges with their covariance, and the chained poses."""
    cov = np.diag([sig_r ** 2] * 3 + [sig_t ** 2] * 3)
    edges, poses = [], [truth[0]]
    for k in range(1, len(truth)):
        T = se3.invert(truth[k - 1]) @ truth[k]
        noise = np.concatenate([rng.normal(0, sig_r, 3), rng.normal(0, sig_t, 3)])
        Tn = se3.exp(noise) @ T
        edges.append(posegraph.Edge(k - 1, k, Tn, cov))
        poses.append(poses[-1] @ Tn)
    return edges, np.array(poses)


def test_optimize_closes_a_noisy_loop_towards_the_truth():
    truth = _square_loop()
    # (with 1 cm / 0.5 deg per edge the chain drifts 17 cm and Open3D's line process prunes this
    # exact loop edge; 5 mm / 0.2 deg drift 7 cm)
    edges, chained = _chain(truth, np.random.default_rng(4), sig_t=0.005, sig_r=math.radians(0.2))
    n = len(truth)
    loop_cov = np.diag([1e-6] * 3 + [1e-6] * 3)
    loop = posegraph.Edge(0, n - 1, np.eye(4), loop_cov, uncertain=True)  # exact: the loop closes
    opt, fig = posegraph.optimize(chained, edges + [loop], PG)
    before = posegraph.closing_error(se3.invert(chained[0]) @ chained[-1])
    after = posegraph.closing_error(se3.invert(opt[0]) @ opt[-1])
    err_b = np.linalg.norm(chained[:, :3, 3] - truth[:, :3, 3], axis=1)
    err_a = np.linalg.norm(opt[:, :3, 3] - truth[:, :3, 3], axis=1)
    print(f"closing {before[0] * 100:.1f} cm -> {after[0] * 100:.2f} cm; position RMSE "
          f"{np.sqrt(np.mean(err_b ** 2)) * 100:.1f} -> {np.sqrt(np.mean(err_a ** 2)) * 100:.1f} cm")
    assert before[0] > 0.03
    assert after[0] < 0.2 * before[0]
    assert np.sqrt(np.mean(err_a ** 2)) < np.sqrt(np.mean(err_b ** 2))
    np.testing.assert_allclose(opt[0], chained[0], atol=1e-9)  # the first node stays fixed
    assert fig == {"loop_edges": 1, "loop_edges_kept": 1, "components": 1}


def test_a_wrong_uncertain_loop_edge_does_not_wreck_the_chain():
    truth = _square_loop()
    edges, chained = _chain(truth, np.random.default_rng(5), sig_t=0.002, sig_r=math.radians(0.1))
    wrong = _pose(1.0, 0.5, 40.0)  # claims frame 12 sits 1 m / 40 deg from frame 0's truth
    bad = posegraph.Edge(0, 12, wrong, np.diag([1e-3] * 3 + [1e-2] * 3), uncertain=True)
    opt, fig = posegraph.optimize(chained, edges + [bad], PG)
    err = np.linalg.norm(opt[:, :3, 3] - truth[:, :3, 3], axis=1).max()
    print(f"wrong loop edge: kept {fig['loop_edges_kept']}, max position error {err * 100:.1f} cm")
    assert fig["loop_edges"] == 1
    assert err < 0.1
    assert fig["loop_edges_kept"] == 0


def test_optimize_leaves_a_chain_without_loops_and_each_piece_alone():
    truth = _square_loop(8)
    edges, chained = _chain(truth, np.random.default_rng(1))
    opt, fig = posegraph.optimize(chained, edges, PG)
    np.testing.assert_array_equal(opt, chained)
    assert fig["components"] == 1 and fig["loop_edges"] == 0


def test_closing_error_of_a_known_transform():
    T = se3.exp(np.array([0.0, 0.0, math.radians(3.0), 0.0, 0.0, 0.0]))
    T[:3, 3] = [0.3, 0.4, 0.0]
    d, a = posegraph.closing_error(T)
    assert d == pytest.approx(0.5) and math.degrees(a) == pytest.approx(3.0)
    d2, a2 = posegraph.closing_error(T, T)
    assert d2 == pytest.approx(0.0, abs=1e-12) and a2 == pytest.approx(0.0, abs=1e-7)
