"""indoormap.cloud.pipeline: register_sequence on a short closed loop (rich textures, every
10th frame of a small loop of ``room_from_floor(0)``), a forced break, fast_preset."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import scenes_rgbd as sc  # noqa: E402

from indoormap.cloud import se3  # noqa: E402
from indoormap.cloud.pipeline import fast_preset, register_sequence  # noqa: E402
from indoormap.config import CloudConfig  # noqa: E402
from indoormap.sim import rgbd  # noqa: E402

# FPFH RANSAC capped at 5000 iterations (default 100000, ~2 s per call) to keep the loop ~20 s
CFG = dataclasses.replace(CloudConfig(), geometric=dataclasses.replace(
    CloudConfig().geometric, ransac_max_iterations=5000))


@pytest.fixture(scope="module")
def loop_run():
    sim = rgbd.make_sequence(0, "rich", None, camera=sc.CAM, step=10,
                             loop_options={"loop_fraction": 0.25})
    seq = sc.MemorySequence(sim)
    return sim, seq, register_sequence(seq, sc.RIG, CFG, loop=True)


def test_closed_loop_registers_every_frame_and_closes(loop_run):
    sim, seq, reg = loop_run
    n = len(seq)
    assert 35 <= n <= 45
    assert reg.breaks == 0 and len(reg.pairs) == n - 1 and np.all(reg.segment == 0)
    assert np.all(np.isfinite(reg.poses)) and len(np.unique(reg.component)) == 1
    c = reg.closing
    for key in ("closing_distance_m", "closing_angle_deg", "closing_distance_after_m",
                "closing_angle_after_deg"):
        assert np.isfinite(c[key])
    assert c["closing_connected"] is True
    assert c["closing_distance_after_m"] <= c["closing_distance_m"]
    assert c["closing_angle_after_deg"] <= c["closing_angle_deg"] + 1e-6
    assert any(p.i == 0 and p.j == n - 1 and p.mode == "loop" for p in reg.loops)
    assert reg.keyframes[0] == 0 and reg.graph["loop_edges"] == len(reg.loops) >= 1
    np.testing.assert_allclose(reg.poses[0], np.eye(4), atol=1e-9)
    np.testing.assert_allclose(reg.t, sim.stamps)
    print(f"closing {c['closing_distance_m'] * 100:.1f} cm / {c['closing_angle_deg']:.2f} deg -> "
          f"{c['closing_distance_after_m'] * 100:.1f} cm / {c['closing_angle_after_deg']:.2f} deg")
    assert c["closing_distance_after_m"] < 0.1


def test_loop_trajectory_matches_the_truth(loop_run):
    sim, seq, reg = loop_run
    truth = se3.invert(sim.poses[0]) @ sim.poses
    rmse_odo = sc.trajectory_rmse(reg.odometry_poses[:, :3, 3], truth[:, :3, 3])
    rmse = sc.trajectory_rmse(reg.poses[:, :3, 3], truth[:, :3, 3])
    path = np.sum(np.linalg.norm(np.diff(truth[:, :3, 3], axis=0), axis=1))
    print(f"trajectory RMSE after rigid alignment: chained {rmse_odo * 100:.1f} cm, "
          f"optimised {rmse * 100:.1f} cm over {path:.2f} m")
    # measured 11.6 cm optimised (one 'icp' pair 34 cm off, several photometric 3-7 cm)
    assert rmse < 0.2
    assert rmse <= rmse_odo + 0.005


def test_a_frame_without_texture_or_depth_breaks_the_chain(caplog):
    sim = sc.loop_sequence("rich")
    seq = sc.MemorySequence(sim, picks=range(0, 16, 2), replace={4: "patch"})
    with caplog.at_level("WARNING"):
        reg = register_sequence(seq, sc.RIG, CFG)
    assert reg.breaks >= 1
    assert not reg.pairs[3].ok and reg.pairs[3].mode == "failed"
    assert reg.segment[4] != reg.segment[3]
    assert any("break between frames" in w for w in reg.warnings)
    assert any("break between frames" in r.getMessage() for r in caplog.records)
    assert np.all(np.isfinite(reg.poses))
    # the frames before the break still follow the truth
    truth = se3.invert(sim.poses[0]) @ sim.poses[[0, 2, 4, 6]]
    assert np.abs(reg.poses[:4, :3, 3] - truth[:4, :3, 3])[:3].max() < 0.05


def test_a_blank_frame_is_a_break_not_a_crash():
    sim = sc.loop_sequence("rich")
    seq = sc.MemorySequence(sim, picks=range(0, 10, 2), replace={2: "blank"})
    reg = register_sequence(seq, sc.RIG, CFG)
    assert reg.breaks >= 1


def test_another_rooms_frame_breaks_the_chain():
    sim = sc.loop_sequence("rich")
    other = sc.loop_sequence("rich", seed=2)
    seq = sc.MemorySequence(sim, picks=range(0, 10, 2), replace={2: (other, 0)})
    reg = register_sequence(seq, sc.RIG, CFG)
    assert reg.breaks >= 1


def test_fast_preset_uses_orb_and_a_coarse_cloud():
    base = CloudConfig()
    fast = fast_preset(base)
    assert fast.features.kind == "orb" and fast.features.max_keypoints == 500
    assert fast.icp.stride == 4 and fast.icp.voxels_m == (0.05,)
    assert len(fast.icp.iterations) == len(fast.icp.voxels_m)
    assert base.features.kind == "sift"  # the input is not modified


def test_no_frames_is_refused():
    with pytest.raises(ValueError, match="no frames"):
        register_sequence(sc.MemorySequence(sc.loop_sequence("rich"), picks=[]), sc.RIG, CFG)
