"""``run_cloud``: the whole ``indoormap cloud`` stage (registration, fusion, outputs) into one
output folder, written atomically. The command line and the session runner both call it."""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Callable

import numpy as np

from ..config import Config, to_dict
from ..output import output_folder
from .camera import Rig
from .fuse import fuse, tsdf_mesh
from .io import RgbdSequence
from .outputs import write_cloud_outputs
from .pipeline import register_sequence

log = logging.getLogger(__name__)


def run_cloud(seq: RgbdSequence, rig: Rig, cfg: Config, out: str | Path, loop: bool = False,
              frames: list[int] | None = None, overwrite: bool = False,
              camera_spec: str | None = None, initial_pose: np.ndarray | None = None,
              progress: Callable[[str], None] | None = None) -> dict:
    """Register ``seq``, fuse the piece holding the first frame, write OUT; returns the summary
    body (with ``total_seconds`` and ``fused_points``)."""
    t0 = time.perf_counter()
    say = progress or (lambda _msg: None)
    idx = list(range(len(seq))) if frames is None else list(frames)
    n = len(idx)
    _check_camera(seq, rig)
    if cfg.cloud.fuse.tsdf and not rig.registered:
        from ..errors import InputError

        raise InputError("--tsdf needs depth registered to the colour images (the camera file "
                         "has a 'depth' part)", path=camera_spec or seq.folder)

    def tick(m: int) -> None:
        if m % 10 == 0 or m == n - 1:
            say(f"registering frame {m + 1} of {n}")

    with output_folder(out, overwrite=overwrite) as tmp:
        reg = register_sequence(seq, rig, cfg.cloud, loop=loop, initial_pose=initial_pose,
                                progress=tick, frames=idx)
        say("fusing the cloud")
        tick_f = time.perf_counter()
        step = max(int(cfg.cloud.fuse.frame_step), 1)
        main_piece = reg.component[0]
        use = [m for m in range(0, n, step) if reg.component[m] == main_piece]

        def triples():
            for m in use:
                rgb, depth = seq.load(idx[m])
                yield rgb, depth, reg.poses[m]

        cloud, used = fuse(triples(), rig, cfg.cloud.fuse)
        reg.timings["fuse"] = time.perf_counter() - tick_f
        fused = {"fused_frames": used, "fused_points": len(cloud.points)}
        mesh = None
        if cfg.cloud.fuse.tsdf and len(cloud.points):
            say("integrating the TSDF mesh")
            tick_f = time.perf_counter()
            mesh, voxel = tsdf_mesh(triples(), rig, cfg.cloud.fuse, cloud.get_min_bound(),
                                    cloud.get_max_bound())
            reg.timings["tsdf"] = time.perf_counter() - tick_f
            fused.update(mesh_triangles=len(mesh.triangles), tsdf_voxel_m=voxel)
        say("writing outputs")
        fused["total_seconds"] = time.perf_counter() - t0
        inputs = [seq.folder] + ([Path(camera_spec)] if camera_spec and Path(camera_spec).is_file() else [])
        body = write_cloud_outputs(tmp, reg, seq, rig, cloud, mesh, fused, to_dict(cfg), inputs, loop)
    body["total_seconds"] = time.perf_counter() - t0
    return body


def _check_camera(seq: RgbdSequence, rig: Rig) -> None:
    """The first frame's size must be the camera's (else the intrinsics are for another
    camera or resolution)."""
    from ..errors import InputError

    rgb, depth = seq.load(0)
    cam = rig.color
    if rgb.shape[:2] != (cam.height, cam.width):
        raise InputError(f"the colour images are {rgb.shape[1]}x{rgb.shape[0]} but camera "
                         f"{cam.name!r} is {cam.width}x{cam.height}: give --camera for these images",
                         path=seq.frames[0].color_path)
    dcam = cam if rig.registered else rig.depth
    if depth.shape != (dcam.height, dcam.width):
        raise InputError(f"the depth images are {depth.shape[1]}x{depth.shape[0]} but the depth "
                         f"camera is {dcam.width}x{dcam.height}", path=seq.frames[0].depth_path)
