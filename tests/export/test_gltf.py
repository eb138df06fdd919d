"""GLB of the two-floor office (:mod:`indoormap.export.gltf`): the Khronos glTF validator
(npm ``gltf-validator``, run by ``tools/gltf-validator/validate.mjs``) finds no error, and the
file read back with pygltflib holds the model: floor areas, wall heights, clouds, extras.

The validator test skips when node or the npm package is missing, except under ``CI=true``
where it fails (CI runs ``npm ci --prefix tools/gltf-validator``)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import scene  # noqa: E402

from indoormap.export.gltf import AXES, to_gltf, write_glb  # noqa: E402
from indoormap.model.results import SessionResult  # noqa: E402

pygltflib = pytest.importorskip("pygltflib")

VALIDATOR = Path(__file__).resolve().parents[2] / "tools" / "gltf-validator"


def _validate(path: Path) -> dict:
    """The Khronos validator's JSON report of ``path``; skip (fail under CI) when unavailable."""
    node = shutil.which("node")
    why = None
    if node is None:
        why = "node is not on PATH"
    elif not (VALIDATOR / "node_modules" / "gltf-validator").is_dir():
        why = f"gltf-validator is not installed (npm ci --prefix {VALIDATOR})"
    if why:
        if os.environ.get("CI") == "true":
            pytest.fail(f"glTF validator unavailable under CI: {why}")
        pytest.skip(why)
    run = subprocess.run([node, str(VALIDATOR / "validate.mjs"), str(path)], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


def _read(gl, acc_index: int) -> np.ndarray:
    acc = gl.accessors[acc_index]
    view = gl.bufferViews[acc.bufferView]
    blob = gl.binary_blob()
    dtype = {5126: np.float32, 5125: np.uint32, 5121: np.uint8}[acc.componentType]
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}[acc.type]
    a = np.frombuffer(blob, dtype=dtype, count=acc.count * width, offset=view.byteOffset + (acc.byteOffset or 0))
    return a.reshape(acc.count, width) if width > 1 else a


@pytest.fixture(scope="module")
def glb(tmp_path_factory):
    result = scene.session_result(seed=0)
    return result, write_glb(tmp_path_factory.mktemp("gltf") / "session.glb", result)


def test_khronos_validator_finds_no_error(glb):
    result, path = glb
    report = _validate(path)
    issues = report["issues"]
    msgs = [f"{m['code']} {m.get('pointer', '')}: {m['message']}" for m in issues["messages"]]
    assert issues["numErrors"] == 0, "\n".join(msgs)
    assert issues["numWarnings"] == 0, "warnings:\n" + "\n".join(msgs)
    n_points = sum(len(c.points) for c in result.captures)
    assert report["info"]["totalVertexCount"] > n_points


def test_read_back(glb):
    result, path = glb
    m = result.model
    gl = pygltflib.GLTF2().load(str(path))
    assert gl.asset.version == "2.0"
    assert gl.asset.extras == {"crs": "EPSG:25832", "origin": [513000.0, 5402000.0, 250.0], "axes": AXES,
                               "generator": "indoormap"}
    names = [n.name for n in gl.nodes]
    assert names == ["Floor 0", "Floor 1", "capture room_001", "capture room_104", "indoormap"]
    assert gl.scenes[gl.scene].nodes == [4] and gl.nodes[4].children == [0, 1, 2, 3]
    mats = {i: mt.name for i, mt in enumerate(gl.materials)}
    for k, f in enumerate(m.floors):
        mesh = gl.meshes[gl.nodes[k].mesh]
        area = 0.0
        for prim in mesh.primitives:
            assert prim.mode == 4 and prim.material is not None
            pos = _read(gl, prim.attributes.POSITION).astype(np.float64)
            acc = gl.accessors[prim.attributes.POSITION]
            np.testing.assert_allclose(acc.min, pos.min(axis=0), rtol=0, atol=0)
            np.testing.assert_allclose(acc.max, pos.max(axis=0), rtol=0, atol=0)
            tri = pos[_read(gl, prim.indices).astype(int)].reshape(-1, 3, 3)
            if mats[prim.material] == "wall":
                # boxes from the floor surface to the ceiling (glTF y = up)
                assert pos[:, 1].min() == pytest.approx(f.z_m) and pos[:, 1].max() == pytest.approx(f.z_m + f.height_m)
                # divergence theorem over the closed boxes: the sum of signed tetrahedra
                vol = float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)
                expect = sum(w.line.length * w.thickness_m for w in f.walls) * f.height_m
                assert vol == pytest.approx(expect, rel=1e-5)  # positive: outward (CCW) faces
            else:
                assert mats[prim.material].startswith("floor_")
                np.testing.assert_allclose(pos[:, 1], f.z_m, atol=1e-6)
                nrm = _read(gl, prim.attributes.NORMAL)
                np.testing.assert_array_equal(nrm, np.tile([0, 1, 0], (len(nrm), 1)))
                # CCW seen from above (+y): the face normal (cross product) points up
                cr = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
                assert (cr[:, 1] > 0).all()
                area += float(0.5 * cr[:, 1].sum())
        assert area == pytest.approx(sum(r.area_m2 for r in f.rooms), rel=1e-6)
    # clouds: POINTS, positions = local (x, z, -y), colours as unsigned bytes
    for k, c in enumerate(result.captures):
        prim = gl.meshes[gl.nodes[2 + k].mesh].primitives[0]
        assert prim.mode == 0
        pos = _read(gl, prim.attributes.POSITION)
        assert len(pos) == len(c.points)
        np.testing.assert_allclose(pos, to_gltf(c.points), atol=1e-5)
        col = _read(gl, prim.attributes.COLOR_0)
        assert gl.accessors[prim.attributes.COLOR_0].normalized
        np.testing.assert_allclose(col[:, :3] / 255.0, c.colors, atol=0.5 / 255 + 1e-6)
    np.testing.assert_allclose(to_gltf(np.array([[1.0, 2.0, 3.0]])), [[1.0, 3.0, -2.0]])


def test_nothing_to_draw(tmp_path):
    from indoormap.errors import InputError
    from indoormap.model.indoor import IndoorModel

    with pytest.raises(InputError, match="nothing to write"):
        write_glb(tmp_path / "e.glb", SessionResult(model=IndoorModel(crs="EPSG:25832", origin=(0, 0, 0))))
    assert not (tmp_path / "e.glb").exists()
