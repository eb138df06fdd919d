"""The RGB-D simulator: exact geometry, the Kinect v1 noise model, missing depth where a Kinect
has none, a closed handheld loop, a TUM folder that reads back, texture-poor rooms that starve
ORB, determinism, the CLI.

Named scenes (seeded; small cameras where the size does not matter):
* ``plain_room``: a 6 m x 4 m room, 2.7 m high, no doors, no furniture, uniform colours;
* ``box_room``: the same room with one 0.8 m wide, 2 m high cupboard at x = 4.3..4.7 m;
* ``sequence(seed=3)``: the room :func:`room_from_floor` picks from the floor of
  ``indoormap simulate plan --seed 3``, its furniture and loop, rich and poor textures.
"""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from shapely.geometry import Point, box

from indoormap.cloud.camera import KINECT_V1_NOISE, KINECT_V1_SIGMA_D, camera_preset, read_camera
from indoormap.cloud.io import read_rgbd
from indoormap.errors import InputError
from indoormap.sim import rgbd
from indoormap.sim.rgbd import (DISPARITY_C0, DISPARITY_C1, Box, cast, disparity_levels,
                                kinect_depth, make_room_scene, make_sequence, render,
                                room_from_floor, simulate_rgbd)

KINECT = camera_preset("kinect-v1")
SMALL = KINECT.scaled(160, 120)
MEDIUM = KINECT.scaled(320, 240)
SEED = 3


def look(c, yaw_deg: float, pitch_deg: float = 0.0) -> np.ndarray:
    """T_wc of a camera at ``c`` looking along yaw (CCW from world x), pitch (up +), no roll."""
    yaw, pitch = math.radians(yaw_deg), math.radians(pitch_deg)
    f = np.array([math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), math.sin(pitch)])
    x = np.cross(f, [0, 0, 1.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(f, x), f])
    T[:3, 3] = c
    return T


@pytest.fixture(scope="module")
def plain_room():
    return make_room_scene(box(0.0, 0.0, 6.0, 4.0), doors=(), boxes=[], texture="poor")


@pytest.fixture(scope="module")
def box_room():
    cupboard = Box("cupboard", (4.5, 2.0), 0.8, 0.4, 2.0, math.pi / 2)  # front face at x = 4.3
    return make_room_scene(box(0.0, 0.0, 6.0, 4.0), doors=(), boxes=[cupboard], texture="poor")


@pytest.fixture(scope="module")
def rich_seq():
    return make_sequence(SEED, "rich")


@pytest.fixture(scope="module")
def poor_seq():
    return make_sequence(SEED, "poor")


# ------------------------------------------------------------------------------------------
# geometry of the rendering
# ------------------------------------------------------------------------------------------


def test_wall_at_known_distance_has_exact_depth(plain_room):
    T = look([3.0, 2.0, 1.4], 0.0)  # facing the wall x = 6 m, 3 m away
    rgb, depth = render(plain_room, SMALL, T)
    hits = cast(plain_room, SMALL, T)
    names = [plain_room.surfaces[s]["kind"] for s in hits.surface.ravel()]
    wall = np.array([n == "wall" for n in names]).reshape(depth.shape)
    # the wall x = 6 fills the rows between floor and ceiling: at 3 m, +-1.3 m vertically
    assert wall.mean() > 0.9
    assert np.abs(depth[wall] - 3.0).max() < 1e-3
    assert rgb.shape == (120, 160, 3) and rgb.dtype == np.uint8 and depth.dtype == np.float32


def test_depth_of_a_turned_camera_is_along_the_optical_axis(plain_room):
    T = look([2.0, 1.5, 1.2], 25.0, -8.0)
    hits = cast(plain_room, MEDIUM, T)
    v, u = np.mgrid[0:MEDIUM.height, 0:MEDIUM.width]
    d_cam = MEDIUM.backproject(u.ravel(), v.ravel(), np.ones(u.size))  # z = 1
    d_w = d_cam @ T[:3, :3].T
    z_plane = (6.0 - T[0, 3]) / d_w[:, 0]  # hits of the plane x = 6, depth along the axis
    p = T[:3, 3] + z_plane[:, None] * d_w
    on_wall = (d_w[:, 0] > 0) & (p[:, 1] > 0.01) & (p[:, 1] < 3.99) & (p[:, 2] > 0.01) & (p[:, 2] < 2.69)
    on_wall &= hits.surface.ravel() >= 0
    assert on_wall.sum() > 1000
    assert np.abs(hits.depth.ravel()[on_wall] - z_plane[on_wall]).max() < 1e-3


def test_a_known_point_lands_on_the_pixel_camera_project_gives(box_room):
    T = look([2.5, 1.7, 1.1], 10.0, 5.0)
    corner = np.array([4.3, 2.4, 2.0])  # top front corner of the cupboard (front x = 4.3, y 1.6..2.4)
    X = (T[:3, :3].T @ (corner - T[:3, 3]))[None]
    u, v = MEDIUM.project(X)[0]
    hits = cast(box_room, MEDIUM, T)
    i, j = int(round(v)), int(round(u))
    kinds = lambda a, b: box_room.surfaces[hits.surface[a, b]]["kind"]  # noqa: E731
    # the corner is the cupboard's top left: box down-right of its pixel, none elsewhere
    assert kinds(i + 2, j + 2) == "box"
    assert all(kinds(i + a, j + b) != "box" for a, b in ((-2, -2), (-2, 2), (2, -2)))
    # a point on the cupboard's front face: its nearest pixel's back-projection is the point to
    # within that pixel's footprint
    P = np.array([4.3, 1.9, 1.4])
    u, v = MEDIUM.project((T[:3, :3].T @ (P - T[:3, 3]))[None])[0]
    i, j = int(round(v)), int(round(u))
    z = hits.depth[i, j]
    back = T[:3, :3] @ MEDIUM.backproject([j], [i], [z])[0] + T[:3, 3]
    assert abs(back[0] - 4.3) < 1e-3
    assert np.linalg.norm(back - P) < 0.75 * z / MEDIUM.fx
    # exact consistency: a rendered hit projects back to its own pixel centre
    P = MEDIUM.backproject([100.0], [80.0], [hits.depth[80, 100]])
    assert np.allclose(MEDIUM.project(P)[0], [100.0, 80.0], atol=1e-6)


# ------------------------------------------------------------------------------------------
# Kinect v1 noise
# ------------------------------------------------------------------------------------------


def _expected_std(z: float, sigma_d: float = KINECT_V1_SIGMA_D) -> float:
    """Exact std of Z = 1/(c0 + c1 k), k = round(d + N(0, sigma_d)), d = (1/z - c0)/c1."""
    from scipy.stats import norm

    d = (1.0 / z - DISPARITY_C0) / DISPARITY_C1
    k = np.arange(math.floor(d) - 8, math.ceil(d) + 9)
    p = norm.cdf((k + 0.5 - d) / sigma_d) - norm.cdf((k - 0.5 - d) / sigma_d)
    zk = 1.0 / (DISPARITY_C0 + DISPARITY_C1 * k)
    mean = (p * zk).sum() / p.sum()
    return float(math.sqrt((p * (zk - mean) ** 2).sum() / p.sum()))


@pytest.mark.parametrize("z", [1.0, 3.0])
def test_depth_noise_follows_the_disparity_model(z):
    truth = np.full((400, 500), z, np.float32)
    out = kinect_depth(truth, np.zeros_like(truth), np.random.default_rng(5), dropout=0.0,
                       projector_x_m=None)
    assert np.count_nonzero(out) == out.size  # a flat frontal wall in range: all valid
    std = float(out.std())
    # the exact expectation (Gaussian disparity noise, then rounding to an integer) ...
    assert std == pytest.approx(_expected_std(z), rel=0.03)
    # ... is sigma_Z of the registration's noise model with Sheppard's quantization term
    sheppard = float(KINECT_V1_NOISE.sigma_z(z)) * math.sqrt(1 + 1 / (12 * KINECT_V1_SIGMA_D ** 2))
    assert std == pytest.approx(sheppard, rel=0.06)
    assert abs(float(out.mean()) - z) < 0.1 * std


def test_depth_values_lie_on_the_quantization_levels():
    truth = np.random.default_rng(1).uniform(2.8, 3.2, (100, 100)).astype(np.float32)
    out = kinect_depth(truth, None, np.random.default_rng(2), projector_x_m=None, edge_band_px=0)
    k = disparity_levels(out[out > 0])
    assert np.abs(k - np.round(k)).max() < 1e-3
    assert len(np.unique(np.round(k))) < 40  # 0.4 m of depth at 3 m: ~16 levels, +-3 sigma
    step = abs(DISPARITY_C1) * 3.0 ** 2  # the level spacing at 3 m, m
    assert 0.02 < step < 0.03
    levels = np.unique(out[(out > 2.95) & (out < 3.05)])
    assert np.all(np.diff(levels) > 0.8 * step)


def test_missing_depth_out_of_range_at_grazing_incidence_and_dropout():
    truth = np.full((100, 200), 2.0, np.float32)
    truth[:10] = 0.3  # too near
    truth[10:20] = 7.0  # too far
    inc = np.full(truth.shape, math.radians(30.0), np.float32)
    inc[:, :100] = math.radians(80.0)
    out = kinect_depth(truth, inc, np.random.default_rng(0), projector_x_m=None, edge_band_px=0)
    assert np.all(out[:20] == 0)
    assert np.all(out[20:, :100] == 0)  # above 75 deg
    valid = np.count_nonzero(out[20:, 100:]) / out[20:, 100:].size
    assert 0.99 < valid < 0.999  # 0.5 % random dropout


def test_grazing_wall_in_a_rendered_room_loses_its_depth(plain_room):
    T = look([0.5, 2.0, 1.4], 0.0)  # looking along the room: the side walls at grazing angles
    hits = cast(plain_room, MEDIUM, T)
    out = kinect_depth(hits.depth, hits.incidence, np.random.default_rng(0), camera=MEDIUM,
                       dropout=0.0, max_depth_m=10.0)
    graze = hits.incidence > math.radians(76.0)
    frontal = hits.incidence < math.radians(60.0)
    assert graze.sum() > 500 and frontal.sum() > 500
    assert np.all(out[graze] == 0)
    assert np.count_nonzero(out[frontal]) / frontal.sum() > 0.97
    # the same from camera-frame normals instead of incidence angles
    hit = hits.surface >= 0
    n_cam = np.zeros(hits.depth.shape + (3,))
    n_cam[hit] = plain_room._surf["normal"][hits.surface[hit]] @ T[:3, :3]
    out2 = kinect_depth(hits.depth, n_cam, np.random.default_rng(0), camera=MEDIUM,
                        dropout=0.0, max_depth_m=10.0)
    assert np.array_equal(out, out2)


def test_projector_shadow_right_of_a_foreground_edge(box_room):
    T = look([3.0, 2.0, 1.0], 0.0)  # cupboard front at 1.3 m, wall behind it at 3.0 m
    hits = cast(box_room, MEDIUM, T)
    out = kinect_depth(hits.depth, hits.incidence, np.random.default_rng(0), camera=MEDIUM,
                       dropout=0.0, projector_x_m=-0.1)
    row = MEDIUM.height // 2
    z = hits.depth[row]
    near = np.flatnonzero(np.abs(z - 1.3) < 1e-3)
    left, right = near.min(), near.max()
    width = MEDIUM.fx * 0.1 * (1 / 1.3 - 1 / 3.0)  # f b (1/Z_near - 1/Z_far), ~11 px
    assert 9 < width < 13
    assert np.all(out[row, right + 1:right + int(width)] == 0)  # the shadow on the far wall
    assert np.all(out[row, right + int(math.ceil(width)) + 2:right + 40] > 0)
    assert np.all(out[row, left:right + 1] > 0)  # the cupboard itself keeps its depth
    assert out[row, left - 1] == 0  # the 1 px band on the far side of the jump
    assert np.all(out[row, left - 40:left - 2] > 0)  # no shadow on the left
    # the band agrees with a ray cast from the projector (10 cm left of the camera)
    proj = T[:3, :3] @ np.array([-0.1, 0.0, 0.0]) + T[:3, 3]
    v, u = np.mgrid[row - 20:row + 20, 0:MEDIUM.width]
    P = MEDIUM.backproject(u.ravel(), v.ravel(), hits.depth[row - 20:row + 20].ravel())
    P = P @ T[:3, :3].T + T[:3, 3]
    lit = box_room.line_of_sight(proj, P, tol_m=0.01).reshape(u.shape)
    simulated = out[row - 20:row + 20] > 0
    far = hits.depth[row - 20:row + 20] > 2.9
    assert np.mean(simulated[far & ~lit] == False) > 0.98  # noqa: E712
    disagree = (simulated != lit) & far
    assert disagree.sum() <= 0.02 * far.sum() + 3 * 40  # edge band and rounding


# ------------------------------------------------------------------------------------------
# the loop
# ------------------------------------------------------------------------------------------


def test_handheld_loop_closes_keeps_clear_and_walks_at_pace(rich_seq):
    sim = rich_seq
    P = sim.poses
    assert np.array_equal(P[0], P[-1])  # the closing frame is the start pose
    assert np.allclose(np.diff(sim.stamps), 1 / 30, atol=2e-6)
    xy = P[:, :2, 3]
    scene = sim.scene
    walls = min(scene.room.exterior.distance(Point(p)) for p in xy)
    boxes = min((b.footprint().distance(Point(p)) for b in scene.boxes for p in xy), default=9)
    assert walls >= 0.8 - 0.01 and boxes >= 0.8 - 0.01
    assert all(scene.room.contains(Point(p)) for p in xy)
    step = np.linalg.norm(np.diff(P[:, :3, 3], axis=0), axis=1)
    assert np.median(step) == pytest.approx(0.5 / 30, rel=0.15)  # 1.7 cm per frame
    assert step.max() < 0.04
    # the camera looks outward (within the yaw offset) and slightly down
    centre = np.asarray(scene.room.centroid.coords[0])
    fwd = P[:, :3, 2]
    out = xy - sim.loop.centre
    cosang = np.sum(fwd[:, :2] * out, 1) / np.linalg.norm(fwd[:, :2], axis=1) / np.linalg.norm(out, axis=1)
    assert np.percentile(cosang, 5) > math.cos(math.radians(75))
    pitch = np.degrees(np.arcsin(fwd[:, 2]))
    assert -14 < pitch.mean() < -6 and pitch.max() < 0
    assert np.linalg.norm(centre - sim.loop.centre) < 3.0
    # hand shake: the rotation between frames stays Kinect-like
    rel = [np.linalg.norm(Rotation.from_matrix(P[i, :3, :3].T @ P[i + 1, :3, :3]).as_rotvec())
           for i in range(len(P) - 1)]
    assert np.degrees(np.max(rel)) < 4.0


def test_room_from_floor_is_a_room_of_the_simulated_plan():
    from indoormap.sim.plan import make_plan
    from indoormap.sim.plan_render import RenderConfig

    fr = room_from_floor(SEED)
    assert not fr.info["fallback"] and fr.room.area >= 12.0
    floor = make_plan(SEED, photo=False, render=RenderConfig(px_per_mm=2.0)).floor
    sp = floor.spaces[fr.info["space_index"]]
    assert sp.space == "room" and sp.label == fr.info["label"]
    flipped = np.asarray(fr.room.exterior.coords) * [1, -1]
    assert sp.polygon.symmetric_difference(box(*np.r_[flipped.min(0), flipped.max(0)])).area < 1e-6
    assert len(fr.doors) == 1
    for p in fr.doors[0]:
        assert fr.room.exterior.distance(Point(p)) < 1e-6


# ------------------------------------------------------------------------------------------
# texture
# ------------------------------------------------------------------------------------------


def test_texture_poor_frames_starve_orb(rich_seq, poor_seq):
    orb = cv2.ORB_create(nfeatures=5000)
    idx = np.linspace(0, len(rich_seq) - 1, 5).astype(int)[:4]
    counts = {}
    for name, sim in (("rich", rich_seq), ("poor", poor_seq)):
        assert np.array_equal(sim.poses, rich_seq.poses)  # same room, furniture and loop
        n = 0
        for i in idx:
            rgb, _ = sim.frame(int(i))
            n += len(orb.detect(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), None))
        counts[name] = n
    assert counts["rich"] > 800
    assert counts["poor"] < counts["rich"] / 5, counts


def test_poor_surfaces_are_uniform_but_geometry_remains(poor_seq):
    rgb, depth, truth = poor_seq.frame_with_truth(0)
    hits = cast(poor_seq.scene, poor_seq.camera, poor_seq.poses[0])
    for sid in np.unique(hits.surface):
        tex = poor_seq.scene._atlas[poor_seq.scene._surf["offset"][sid]]
        assert poor_seq.scene._surf["tw"][sid] * poor_seq.scene._surf["th"][sid] == 1, tex
    assert np.count_nonzero(depth) / depth.size > 0.6
    assert np.array_equal(truth, hits.depth)


# ------------------------------------------------------------------------------------------
# files
# ------------------------------------------------------------------------------------------


def _read_tum(path):
    rows = [line.split() for line in path.read_text().splitlines() if line and not line.startswith("#")]
    return np.array(rows, float)


def test_written_sequence_reads_back(tmp_path):
    out = tmp_path / "seq"
    body = simulate_rgbd(out, seed=SEED, texture="poor", step=150, camera=SMALL)
    sim = make_sequence(SEED, "poor", step=150, camera=SMALL)
    assert body["frames"] == len(sim) >= 4 and body["closed_loop"]
    seq = read_rgbd(out)
    assert seq.layout == "tum" and len(seq) == len(sim) and seq.unpaired == {"color": 0, "depth": 0}
    assert seq.depth_scale == 5000.0
    for i in range(len(sim)):
        rgb, depth = seq.load(i)
        rgb0, depth0 = sim.frame(i)
        assert seq.frames[i].t == pytest.approx(sim.stamps[i], abs=1e-6)
        assert np.array_equal(rgb, rgb0)
        assert np.array_equal(depth > 0, depth0 > 0)
        assert np.abs(depth - depth0).max() <= 0.0002
    traj = _read_tum(out / "truth" / "trajectory.tum")
    assert traj.shape == (len(sim), 8)
    assert np.array_equal(traj[0, 1:], traj[-1, 1:])  # closes
    assert np.allclose(traj[:, 1:4], sim.poses[:, :3, 3], atol=1e-6)
    R = Rotation.from_quat(traj[:, 4:]).as_matrix()
    assert np.allclose(R, sim.poses[:, :3, :3], atol=1e-6)
    cam = read_camera(out / "camera.json")
    assert (cam.width, cam.height, cam.fx, cam.cx) == (SMALL.width, SMALL.height, SMALL.fx, SMALL.cx)
    scene = json.loads((out / "truth" / "scene.json").read_text())
    assert scene["texture"] == "poor" and scene["seed"] == SEED and len(scene["boxes"]) == len(sim.scene.boxes)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == len(sim) and summary["registered"] is True
    assert summary["path_length_m"] > 0.5 * sim.loop.length_m


def test_unregistered_depth_comes_from_the_ir_camera(tmp_path):
    sim = make_sequence(SEED, "poor", frames=2, registered=False, camera=SMALL)
    assert sim.depth_camera.fx == pytest.approx(580.0 / 4)
    assert np.allclose(sim.depth_poses[0][:3, 3], (sim.poses[0] @ [-0.025, 0, 0, 1])[:3])
    assert np.allclose(sim.depth_poses[0][:3, :3], sim.poses[0][:3, :3])
    _, depth, truth = sim.frame_with_truth(0)
    assert np.array_equal(truth, cast(sim.scene, sim.depth_camera, sim.depth_poses[0]).depth)
    out = tmp_path / "u"
    simulate_rgbd(out, seed=SEED, texture="poor", frames=2, registered=False, camera=SMALL)
    d = json.loads((out / "camera.json").read_text())["depth"]
    assert d["fx"] == pytest.approx(145.0) and d["translation"] == [-0.025, 0.0, 0.0]
    assert d["rotation"] == [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]


def test_same_seed_same_bytes_other_seed_other_scene(tmp_path):
    for name, seed in (("a", 4), ("b", 4), ("c", 5)):
        simulate_rgbd(tmp_path / name, seed=seed, texture="poor", frames=3, camera=SMALL)
    files = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*")
                   if p.is_file() and p.name != "summary.json")
    assert len(files) == 3 * 2 + 5
    for f in files:
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f
    sa = json.loads((tmp_path / "a" / "truth" / "scene.json").read_text())
    sc = json.loads((tmp_path / "c" / "truth" / "scene.json").read_text())
    assert sa["room"] != sc["room"] or sa["boxes"] != sc["boxes"]
    assert (tmp_path / "a" / "truth" / "trajectory.tum").read_bytes() != \
        (tmp_path / "c" / "truth" / "trajectory.tum").read_bytes()


def test_bad_arguments_are_refused(tmp_path):
    with pytest.raises(InputError, match="texture"):
        make_sequence(0, "shiny")
    with pytest.raises(InputError, match="speed"):
        make_sequence(0, "poor", speed_mps=0.0)
    with pytest.raises(InputError, match="loop"):
        make_sequence(0, "poor", room=rgbd.FloorRoom(box(0, 0, 2.0, 2.0), [], {}))
    with pytest.raises(InputError, match="door"):
        make_room_scene(box(0, 0, 5, 4), doors=[((1.0, 1.0), (2.0, 1.0))], boxes=[])


def test_cli_writes_and_refuses_an_existing_folder(tmp_path, capsys):
    from indoormap.cli.main import main
    from indoormap.cli.simulate_rgbd import rgbd_command  # registers the command

    assert callable(rgbd_command)

    out = tmp_path / "cli"
    args = ["simulate", "rgbd", "-o", str(out), "--seed", "2", "--texture", "poor", "--frames", "2"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "wrote" in text and "2 frames" in text
    assert len(read_rgbd(out)) == 2
    assert main(args) == 2
    assert "exists" in capsys.readouterr().err
    assert main(args + ["--overwrite", "--unregistered"]) == 0
    assert "depth" in json.loads((out / "camera.json").read_text())
