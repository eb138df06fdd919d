"""``indoormap cloud`` end to end: run_cloud and the command on small simulated TUM folders
(``simulate_rgbd``, 320 x 240, rendered once per module), the files of docs/formats.md, and
every bad input as exit 2 with one line naming the file and nothing written."""

from __future__ import annotations

import csv
import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import scenes_rgbd as sc  # noqa: E402

from indoormap.cli.main import main  # noqa: E402
from indoormap.cloud import se3  # noqa: E402
from indoormap.cloud.camera import camera_preset  # noqa: E402
from indoormap.cloud.io import read_rgbd  # noqa: E402
from indoormap.cloud.odometry import MODES  # noqa: E402
from indoormap.cloud.run import run_cloud  # noqa: E402
from indoormap.config import Config  # noqa: E402
from indoormap.sim.rgbd import simulate_rgbd  # noqa: E402

CONTRACT = ["i", "j", "mode", "matches", "inliers", "fitness", "rmse", "seconds"]
N = 6


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("rgbd") / "seq"
    simulate_rgbd(out, seed=sc.SEED, texture="rich", frames=N, camera=sc.CAM)
    return out


@pytest.fixture(scope="module")
def run(folder, tmp_path_factory):
    out = tmp_path_factory.mktemp("out") / "cloud"
    seq = read_rgbd(folder)
    body = run_cloud(seq, sc.RIG, Config(), out, loop=True)
    return out, body


def test_run_cloud_writes_every_file(run):
    out, body = run
    for name in ("trajectory.tum", "pairs.csv", "cloud.ply", "registration.png", "summary.json"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert not list(out.parent.glob(".cloud.partial-*"))


def test_trajectory_has_one_line_per_frame_at_the_rgb_stamps(run, folder):
    out, _ = run
    t, poses = se3.read_tum(out / "trajectory.tum")
    t_true, truth = se3.read_tum(folder / "truth" / "trajectory.tum")
    assert len(t) == N
    np.testing.assert_allclose(t, t_true, atol=1e-6)
    rel = se3.invert(truth[0]) @ truth
    err = np.linalg.norm(poses[:, :3, 3] - rel[:, :3, 3], axis=1).max()
    print(f"6-frame trajectory: max position error {err * 100:.2f} cm")
    assert err < 0.03


def test_pairs_csv_follows_the_contract(run):
    out, body = run
    with open(out / "pairs.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0][:8] == CONTRACT
    data = [dict(zip(rows[0], r)) for r in rows[1:]]
    assert len(data) == (N - 1) + body["loop_closures"]
    assert all(d["mode"] in MODES for d in data)
    assert all(d["mode"] != "loop" for d in data[:N - 1])
    assert all(float(d["seconds"]) > 0 for d in data)
    stamps = [float(x) for x in np.loadtxt(out / "trajectory.tum", usecols=0)]
    for k, d in enumerate(data[:N - 1]):
        assert float(d["i"]) == pytest.approx(stamps[k]) and float(d["j"]) == pytest.approx(stamps[k + 1])


def test_summary_has_the_contract_keys(run):
    out, body = run
    s = json.loads((out / "summary.json").read_text())
    blob = json.dumps(s)
    for key in ("frames", "registered", "breaks", "closing_distance_m", "closing_angle_deg"):
        assert f'"{key}"' in blob, key
    assert body["frames"] == N and body["registered"] == N and body["breaks"] == 0


def test_cloud_ply_is_coloured_and_lies_on_the_room(run, folder):
    import open3d as o3d

    out, _ = run
    pc = o3d.io.read_point_cloud(str(out / "cloud.ply"))
    P = np.asarray(pc.points)
    C = np.asarray(pc.colors)
    assert len(P) > 1000 and C.shape == P.shape and C.std() > 0.02
    scene = json.loads((folder / "truth" / "scene.json").read_text())
    _, truth = se3.read_tum(folder / "truth" / "trajectory.tum")
    Pw = P @ truth[0][:3, :3].T + truth[0][:3, 3]
    d = sc.plane_distance(Pw, sc.room_planes(scene["room"], scene["height_m"]))
    share = float(np.mean(d < 0.03))
    print(f"cloud.ply: {len(P)} points, {share * 100:.1f} % within 3 cm of walls/floor/ceiling")
    assert share > 0.9


def test_registration_png_is_a_non_blank_png(run):
    import cv2

    out, _ = run
    data = (out / "registration.png").read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    img = cv2.imread(str(out / "registration.png"))
    assert img is not None and img.shape[0] > 200 and img.std() > 5


# ------------------------------------------------------------------ the command


def _cli(args, capsys):
    code = main(["cloud"] + [str(a) for a in args])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def test_cli_success_and_loop(folder, tmp_path, capsys):
    out = tmp_path / "o"
    code, so, se = _cli([folder, "-o", out, "--camera", folder / "camera.json"], capsys)
    assert code == 0, se
    assert "frames registered" in so and (out / "summary.json").is_file()
    assert sum("frames registered" in line for line in so.splitlines()) == 1
    s = json.loads((out / "summary.json").read_text())
    assert "closing_distance_m" not in json.dumps(s)
    out2 = tmp_path / "o2"
    code, so, se = _cli([folder, "-o", out2, "--camera", folder / "camera.json", "--loop",
                         "--fast"], capsys)
    assert code == 0, se
    blob = json.dumps(json.loads((out2 / "summary.json").read_text()))
    assert '"closing_distance_m"' in blob and '"closing_angle_deg"' in blob
    assert "closing error" in so


def _copy(folder, tmp_path, name="copy"):
    dst = tmp_path / name
    shutil.copytree(folder, dst)
    return dst


def _frames(folder):
    seq = read_rgbd(folder)
    return seq.frames


def _expect_refusal(capsys, args, out, names):
    code, so, se = _cli(list(args) + ["-o", out], capsys)
    lines = [x for x in se.splitlines() if x.strip()]
    assert code == 2, (code, se)
    assert len(lines) == 1, se
    assert any(str(n) in lines[0] for n in names), lines[0]
    assert not out.exists() and not list(out.parent.glob(f".{out.name}.partial-*"))
    return lines[0]


def test_cli_missing_folder(tmp_path, capsys):
    missing = tmp_path / "nowhere"
    _expect_refusal(capsys, [missing], tmp_path / "o", [missing])


def test_cli_folder_of_no_layout(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "notes.txt").write_text("x")
    _expect_refusal(capsys, [empty], tmp_path / "o", [empty])


def test_cli_existing_output_without_overwrite(folder, tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    code, so, se = _cli([folder, "-o", out, "--camera", folder / "camera.json"], capsys)
    assert code == 2 and len(se.strip().splitlines()) == 1 and str(out) in se
    assert [p.name for p in out.iterdir()] == ["keep.txt"]


@pytest.mark.parametrize("opt", [["--features", "bogus"], ["--weights", "bogus"],
                                 ["--frames", "5:3"]])
def test_cli_bad_options(folder, tmp_path, capsys, opt):
    out = tmp_path / "o"
    code, so, se = _cli([folder, "-o", out, "--camera", folder / "camera.json"] + opt, capsys)
    lines = [x for x in se.splitlines() if x.strip()]
    assert code == 2 and len(lines) == 1, se
    assert opt[0] in lines[0] and opt[1] in lines[0]
    assert not out.exists()


def test_cli_camera_of_the_wrong_size(folder, tmp_path, capsys):
    # the default camera kinect-v1 is 640x480, the images 320x240
    first = _frames(folder)[0].color_path
    line = _expect_refusal(capsys, [folder], tmp_path / "o", [first])
    assert "320x240" in line and "640x480" in line


def test_cli_all_zero_depth(folder, tmp_path, capsys):
    import cv2

    src = _copy(folder, tmp_path)
    dpath = _frames(src)[0].depth_path
    cv2.imwrite(str(dpath), np.zeros((sc.CAM.height, sc.CAM.width), np.uint16))
    line = _expect_refusal(capsys, [src, "--camera", src / "camera.json"], tmp_path / "o", [dpath])
    assert "all zero" in line


def test_cli_all_zero_depth_in_a_later_frame(folder, tmp_path, capsys):
    import cv2

    src = _copy(folder, tmp_path)
    dpath = _frames(src)[3].depth_path
    cv2.imwrite(str(dpath), np.zeros((sc.CAM.height, sc.CAM.width), np.uint16))
    _expect_refusal(capsys, [src, "--camera", src / "camera.json"], tmp_path / "o", [dpath])


def test_cli_plainly_wrong_depth_scale(folder, tmp_path, capsys):
    dpath = _frames(folder)[0].depth_path
    line = _expect_refusal(capsys, [folder, "--camera", folder / "camera.json",
                                    "--depth-scale", "1"], tmp_path / "o", [dpath])
    assert "5000" in line and "would fit" in line


def test_cli_corrupt_colour_png(folder, tmp_path, capsys):
    src = _copy(folder, tmp_path)
    cpath = _frames(src)[0].color_path
    data = cpath.read_bytes()
    cpath.write_bytes(data[: len(data) // 2])
    _expect_refusal(capsys, [src, "--camera", src / "camera.json"], tmp_path / "o", [cpath])


def test_cli_corrupt_colour_png_in_a_later_frame(folder, tmp_path, capsys):
    src = _copy(folder, tmp_path)
    cpath = _frames(src)[4].color_path
    data = cpath.read_bytes()
    cpath.write_bytes(data[: len(data) // 2])
    _expect_refusal(capsys, [src, "--camera", src / "camera.json"], tmp_path / "o", [cpath])


def test_cli_tsdf_writes_a_mesh_on_the_room(folder, tmp_path, capsys):
    import open3d as o3d

    out = tmp_path / "mesh"
    code, so, se = _cli([folder, "-o", out, "--camera", folder / "camera.json", "--tsdf"], capsys)
    assert code == 0, se
    mesh = o3d.io.read_triangle_mesh(str(out / "mesh.ply"))
    assert len(mesh.triangles) > 1000 and mesh.has_vertex_colors()
    s = json.loads((out / "summary.json").read_text())
    assert s["mesh_triangles"] == len(mesh.triangles) and s["tsdf_voxel_m"] > 0
    # the mesh lies where the fused cloud is (same frame)
    cloud = o3d.io.read_point_cloud(str(out / "cloud.ply"))
    d = np.asarray(o3d.geometry.PointCloud(mesh.vertices).compute_point_cloud_distance(cloud))
    assert np.median(d) < 0.03


def test_cli_tsdf_refused_for_unregistered_depth(tmp_path, capsys):
    from indoormap.sim.rgbd import simulate_rgbd

    src = tmp_path / "unreg"
    simulate_rgbd(src, seed=0, frames=3, registered=False,
                  camera=camera_preset("kinect-v1").scaled(160, 120))
    line = _expect_refusal(capsys, [src, "--camera", src / "camera.json", "--tsdf"],
                           tmp_path / "o", [src / "camera.json"])
    assert "--tsdf needs depth registered" in line
