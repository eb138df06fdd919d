"""indoormap.cloud.odometry: prepare_frame and register_pair (photometric -> ICP gate ->
geometric switching) on consecutive frames of the simulated loop of ``scenes_rgbd``
(``room_from_floor(1)``, 320 x 240), errors against the sim's truth."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import scenes_rgbd as sc  # noqa: E402

from indoormap.cloud import odometry, se3  # noqa: E402
from indoormap.config import CloudConfig  # noqa: E402

CFG = CloudConfig()
PAIRS = (0, 60, 120, 200, 300)  # frame i registered to i + 1


def _cfg(**sections):
    return dataclasses.replace(CFG, **{k: dataclasses.replace(getattr(CFG, k), **v)
                                       for k, v in sections.items()})


def _frame(sim, i, cfg=CFG):
    rgb, depth = sim.frame(i)
    return odometry.prepare_frame(i, float(sim.stamps[i]), rgb, depth, sc.RIG, cfg)


@pytest.fixture(scope="module")
def rich_frames():
    sim = sc.loop_sequence("rich")
    return sim, {i: _frame(sim, i) for k in PAIRS for i in (k, k + 1)}


@pytest.fixture(scope="module")
def poor_frames():
    sim = sc.loop_sequence("poor")
    return sim, {i: _frame(sim, i) for k in (0, 200) for i in (k, k + 1)}


def _error(sim, res):
    d, a = se3.pose_error(sc.truth_rel(sim, res.i, res.j), res.T)
    return d, np.degrees(a)


def test_prepare_frame_holds_the_cloud_and_features_come_on_first_use(rich_frames):
    sim, fr = rich_frames
    f = fr[0]
    assert f.index == 0 and f.t == pytest.approx(sim.stamps[0]) and len(f.cloud) > 5000
    kp, X, z = f.features("sift", sc.RIG, CFG)
    assert len(kp.uv) == len(X) == len(z) > 50 and np.all(np.isfinite(X))
    np.testing.assert_allclose(X[:, 2], z)
    assert f.features("sift", sc.RIG, CFG)[0] is kp  # cached


def test_rich_consecutive_frames_register_photometrically_within_a_cm(rich_frames):
    sim, fr = rich_frames
    errs = []
    for k in PAIRS:
        res = odometry.register_pair(fr[k], fr[k + 1], sc.RIG, CFG)
        assert res.ok and res.mode == "photometric", (k, res.mode, res.note)
        assert res.inliers >= CFG.estimate.min_inliers and res.matches >= res.inliers
        assert res.cov.shape == (6, 6) and np.all(np.linalg.eigvalsh(res.cov) > 0)
        assert np.isfinite(res.fitness) and res.kind == "sift"
        errs.append(_error(sim, res))
    errs = np.array(errs)
    print("rich pairs (cm, deg):", np.round(errs * [100, 1], 2).tolist())
    assert np.median(errs[:, 0]) < 0.01 and np.median(errs[:, 1]) < 0.5
    assert errs[:, 0].max() < 0.015 and errs[:, 1].max() < 0.6


def test_weights_none_runs_and_stays_close(rich_frames):
    sim, fr = rich_frames
    res = odometry.register_pair(fr[0], fr[1], sc.RIG, _cfg(estimate={"weights": "none"}))
    d, a = _error(sim, res)
    print(f"unit weights: {d * 100:.2f} cm / {a:.2f} deg")
    assert res.mode == "photometric" and d < 0.02 and a < 1.0


@pytest.mark.parametrize("kind", ["orb", "auto"])
def test_orb_and_auto_features_run(rich_frames, kind):
    sim, fr = rich_frames
    cfg = _cfg(features={"kind": kind})
    a = _frame(sim, 0, cfg)
    b = _frame(sim, 1, cfg)
    res = odometry.register_pair(a, b, sc.RIG, cfg)
    assert res.ok and res.mode in ("photometric", "icp", "geometric")
    assert res.kind in (("orb",) if kind == "orb" else ("orb", "sift"))
    d, ang = _error(sim, res)
    print(f"{kind}: {res.mode} {res.kind} {res.inliers} inliers, {d * 100:.2f} cm / {ang:.2f} deg")
    assert d < 0.03 and ang < 1.0


def test_unknown_feature_kind_is_refused(rich_frames):
    _, fr = rich_frames
    with pytest.raises(ValueError, match="sift, orb or auto"):
        odometry.register_pair(fr[0], fr[1], sc.RIG, _cfg(features={"kind": "surf"}))


def test_poor_texture_switches_to_geometry(poor_frames):
    sim, fr = poor_frames
    for k in (0, 200):
        res = odometry.register_pair(fr[k], fr[k + 1], sc.RIG, CFG)
        d, a = _error(sim, res)
        print(f"poor {k}: {res.mode}, {res.inliers} inliers, {d * 100:.2f} cm / {a:.2f} deg; {res.note}")
        assert res.ok and res.mode in ("icp", "geometric")
        assert res.inliers < CFG.estimate.min_inliers and "switched to" in res.note
        assert d < 0.05 and a < 1.0


def test_poor_texture_without_geometry_fails_with_a_note(poor_frames):
    _, fr = poor_frames
    res = odometry.register_pair(fr[0], fr[1], sc.RIG, _cfg(geometric={"enabled": False}))
    assert res.mode == "failed" and not res.ok and res.T is None and res.cov is None
    assert "geometry disabled" in res.note


@pytest.mark.xfail(strict=True, reason="register_pair accepts ICP/FPFH fits of unrelated frames: "
                   "planar rooms give fitness ~1 and rmse ~1 cm for a pose metres off (seed 1 "
                   "frames 0 vs 245: 'geometric', 5.9 m from the truth; another room: "
                   "'geometric', fitness 0.99)")
@pytest.mark.parametrize("other", ["far", "other_room"])
def test_unrelated_frames_fail_rather_than_give_a_wrong_pose(rich_frames, other):
    sim, fr = rich_frames
    if other == "far":
        b = _frame(sim, 245)  # the opposite side of the loop, looking the other way
    else:
        osim = sc.loop_sequence("rich", seed=2)
        rgb, depth = osim.frame(0)
        b = odometry.prepare_frame(1, 0.0, rgb, depth, sc.RIG, CFG)
    res = odometry.register_pair(fr[0], b, sc.RIG, CFG)
    if res.ok and other == "far":
        d, a = se3.pose_error(sc.truth_rel(sim, 0, 245), res.T)
        print(f"far pair accepted as {res.mode}: {d:.2f} m / {np.degrees(a):.1f} deg off")
    assert res.mode == "failed"
