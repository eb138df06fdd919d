"""``indoormap simulate plan``: a rendered (optionally photographed) evacuation plan with truth.

Writes, into ``OUT`` (atomically, :func:`indoormap.output.output_folder`):

* ``plan.jpg`` (photographed, the default) or ``plan.png`` (``photo=False``, the clean sheet);
* ``truth/plan_pixels.geojson``: ``"frame": "image_pixels"``, one Feature per element in the
  schema of ``indoormap plan`` (docs/formats.md): ``wall`` (centre-line, ``width_px``,
  ``exterior``), ``room`` (free floor area, ``space``, ``area_px``), ``door`` (jamb to jamb
  on the wall's centre-line, ``width_px``), ``symbol`` (``bbox``, ``category``, ``code``,
  ``score`` 1; exactly one ``you_are_here`` whose Point is the tip of its leader line and whose
  bbox is the blue box), ``outline`` (outer face of the exterior walls), all in pixels of the
  final image (through the photo homography). Signs in the legend are templates, not truth;
  ``truth/layout.json`` gives the legend, title and panel boxes and the sheet's corners;
* ``footprint.geojson``: the outer-face footprint in EPSG:25832 with a top-level ``"crs"``
  member (the old GeoJSON 2008 form GDAL reads): *not* RFC 7946, whose coordinates are WGS 84;
* ``truth/georef.json``: the true pixel -> EPSG:25832 transform (3 x 3, a similarity with a
  reflection, since y is down, for a clean sheet; a homography for a photo), its inverse,
  metres per pixel, the outline corners as control points;
* ``summary.json``.

The plan frame (:mod:`indoormap.sim.floorplan`) maps to the CRS with the building's x axis at
``building_azimuth_deg`` clockwise from grid north:
``E = E0 + x sin(az) + y cos(az)``, ``N = N0 + x cos(az) - y sin(az)`` (y is down on the plan).
"""

from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
from shapely.geometry import mapping, shape
from shapely.geometry.polygon import orient

from ..errors import InputError, OutputExistsError
from .floorplan import Floor, generate_floor
from .plan_render import (PhotoConfig, RenderConfig, apply_h, choose_scale, local_scale, photograph,
                          render_plan, wall_thicknesses, warp_features)

log = logging.getLogger(__name__)

CRS_NAME = "urn:ogc:def:crs:EPSG::25832"


@dataclass
class SimulatedPlan:
    """An in-memory simulated plan. ``image`` (H, W, 3) uint8 BGR (before JPEG); ``features``
    truth in its pixels; ``pixel_to_crs`` (3, 3) float64; ``sheet_to_image`` (3, 3) float64
    (identity for a clean sheet); ``clean`` the clean sheet (H0, W0, 3) uint8 and
    ``clean_features`` its truth; ``footprint`` the GeoJSON dict; ``meta`` the facts."""

    image: np.ndarray
    features: list[dict]
    pixel_to_crs: np.ndarray
    sheet_to_image: np.ndarray
    clean: np.ndarray
    clean_features: list[dict]
    footprint: dict
    layout: dict
    floor: Floor
    meta: dict


def _check(seed, length_m, depth_m, building_azimuth_deg, easting, northing, px_per_mm, photo_size):
    if int(seed) != seed or seed < 0:
        raise InputError(f"seed {seed!r} must be a non-negative integer")
    if length_m is not None and not (math.isfinite(length_m) and 20.0 <= length_m <= 120.0):
        raise InputError(f"plan floor length {length_m} m is outside 20..120 m")
    if depth_m is not None and not (math.isfinite(depth_m) and 8.0 <= depth_m <= 40.0):
        raise InputError(f"plan floor depth {depth_m} m is outside 8..40 m")
    if building_azimuth_deg is not None and not math.isfinite(building_azimuth_deg):
        raise InputError(f"building azimuth {building_azimuth_deg!r} is not finite")
    if not (math.isfinite(easting) and math.isfinite(northing)):
        raise InputError("easting and northing must be finite")
    if not (math.isfinite(px_per_mm) and 2.0 <= px_per_mm <= 20.0):
        raise InputError(f"sheet resolution {px_per_mm} px/mm is outside 2..20")
    w, h = photo_size
    if not (320 <= int(w) <= 12000 and 240 <= int(h) <= 12000):
        raise InputError(f"photo size {w}x{h} is outside 320x240..12000x12000")


def plan_to_crs_matrix(length_m: float, depth_m: float, building_azimuth_deg: float, centre_e: float,
                       centre_n: float) -> np.ndarray:
    """(3, 3) plan frame metres (x right, y down) -> EPSG:25832, the plan's x axis at
    ``building_azimuth_deg`` clockwise from grid north, the floor's centre at (centre_e, centre_n)."""
    s, c = math.sin(math.radians(building_azimuth_deg)), math.cos(math.radians(building_azimuth_deg))
    E0 = centre_e - (length_m / 2 * s + depth_m / 2 * c)
    N0 = centre_n - (length_m / 2 * c - depth_m / 2 * s)
    return np.array([[s, c, E0], [c, -s, N0], [0, 0, 1.0]])


def make_plan(seed: int = 0, photo: bool = True, length_m: float | None = None,
              depth_m: float | None = None, building_azimuth_deg: float | None = None,
              easting: float = 513000.0, northing: float = 5402000.0,
              render: RenderConfig | None = None, photo_cfg: PhotoConfig | None = None,
              floor: Floor | None = None, floor_name: str | None = None,
              yah_tip_m: tuple[float, float] | None = None,
              centre_offset_m: tuple[float, float] | None = None, stream: int = 0) -> SimulatedPlan:
    """Generate, render and (``photo``) photograph a floor; deterministic per ``seed``.

    length_m, depth_m : floor size (default random 40..80 m x 12..22 m); building_azimuth_deg :
    clockwise from grid north (default random 0..360); easting, northing : EPSG:25832 position
    near which the building centre is put (within 200 m, from the seed).

    For several plans of one building (:mod:`indoormap.sim.session`): ``floor`` a prebuilt
    floor to draw (its size replaces ``length_m``, ``depth_m``; it must have been generated with
    the wall thicknesses of its scale, :func:`~indoormap.sim.plan_render.wall_thicknesses`);
    ``floor_name`` the title block's floor line (default "1st floor"); ``yah_tip_m`` the "you
    are here" tip in plan metres; ``centre_offset_m`` (dE, dN) of the building centre from
    (easting, northing) instead of the random one; ``stream`` > 0 draws the rendering and the
    photo from another stream of the seed. The defaults give the plan of the seed unchanged.
    """
    render = render or RenderConfig()
    photo_cfg = photo_cfg or PhotoConfig()
    _check(seed, length_m, depth_m, building_azimuth_deg, easting, northing, render.px_per_mm,
           (photo_cfg.width, photo_cfg.height))
    rng = np.random.default_rng([int(seed), 23601] + ([int(stream)] if stream else []))
    if floor is not None:
        length_m, depth_m = floor.length_m, floor.depth_m
    L = float(rng.uniform(40.0, 80.0)) if length_m is None else float(length_m)
    D = float(rng.uniform(12.0, 22.0)) if depth_m is None else float(depth_m)
    az = float(rng.uniform(0.0, 360.0)) if building_azimuth_deg is None else float(building_azimuth_deg) % 360.0
    dE, dN = rng.uniform(-200.0, 200.0, 2)
    if centre_offset_m is not None:
        dE, dN = (float(v) for v in centre_offset_m)
    try:
        scale = choose_scale(round(L, 1), round(D, 1), render)
    except ValueError as e:
        raise InputError(str(e)) from None
    t_ext, t_int = wall_thicknesses(scale, render)
    if floor is None:
        floor = generate_floor(rng, t_ext, t_int, L, D)
    else:
        t_ext, t_int = floor.t_ext_m, floor.t_int_m
    extra = {} if floor_name is None else {"floor_name": floor_name}
    r = render_plan(floor, scale, rng, render, yah_tip_m=yah_tip_m, **extra)
    # pixel -> plan frame (m) -> CRS
    k, (ox, oy) = r.px_per_m, r.origin_px
    plan_to_crs = plan_to_crs_matrix(floor.length_m, floor.depth_m, az, easting + dE, northing + dN)
    px_to_plan = np.array([[1 / k, 0, -ox / k], [0, 1 / k, -oy / k], [0, 0, 1.0]])
    sheet_to_crs = plan_to_crs @ px_to_plan
    corners_m = np.asarray(floor.outline.exterior.coords)[:-1]
    ring = apply_h(plan_to_crs, corners_m)
    fp = orient(shape({"type": "Polygon", "coordinates": [ring.tolist()]}), sign=1.0)
    footprint = {
        "type": "FeatureCollection",
        "name": "footprint",
        "crs": {"type": "name", "properties": {"name": CRS_NAME}},
        "note": "coordinates in EPSG:25832 (ETRS89 / UTM 32N), not RFC 7946 WGS 84; "
                "the polygon is the outer face of the exterior walls",
        "features": [{"type": "Feature", "properties": {"name": "simulated building", "floor": 1},
                      "geometry": mapping(fp)}],
    }
    meta = {"seed": int(seed), "photo": bool(photo), "length_m": floor.length_m, "depth_m": floor.depth_m,
            "building_azimuth_deg": az, "scale_denominator": scale, "exterior_wall_m": t_ext,
            "partition_m": t_int, "sheet_px_per_m": k, "sheet_size_px": [r.image.shape[1], r.image.shape[0]]}
    if photo:
        img, Hs, params = photograph(r.image, rng, photo_cfg)
        feats = warp_features(r.features, Hs)
        meta["photo_effects"] = params
        layout = {name: _warp_box(Hs, b) for name, b in r.layout.items()}
        h0, w0 = r.image.shape[:2]
        layout["sheet_corners"] = apply_h(Hs, [(-0.5, -0.5), (w0 - 0.5, -0.5), (w0 - 0.5, h0 - 0.5),
                                               (-0.5, h0 - 0.5)]).tolist()
    else:
        img, Hs, feats = r.image, np.eye(3), r.features
        layout = dict(r.layout)
    meta["image_size_px"] = [img.shape[1], img.shape[0]]
    return SimulatedPlan(img, feats, sheet_to_crs @ np.linalg.inv(Hs), Hs, r.image, r.features, footprint,
                         layout, floor, meta)


def _warp_box(Hm, b):
    x0, y0, x1, y1 = b
    q = apply_h(Hm, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
    return {"corners": q.tolist()}


def simulate_plan(out_dir: str | Path, seed: int = 0, photo: bool = True, length_m: float | None = None,
                  depth_m: float | None = None, building_azimuth_deg: float | None = None,
                  easting: float = 513000.0, northing: float = 5402000.0, px_per_mm: float = 5.0,
                  photo_width: int = 4000, photo_height: int = 3000, overwrite: bool = False) -> dict:
    """Simulate an evacuation plan and write it to ``out_dir`` (atomically); return the summary body.

    See :func:`make_plan` for the arguments; px_per_mm : sheet resolution (A3 at 5 px/mm is
    2100 x 1485 px); photo_width, photo_height : size of the photo (default 12 MP).
    Raises InputError on bad arguments, OutputExistsError when ``out_dir`` exists without
    ``overwrite``.
    """
    from ..output import jsonable, output_folder, write_summary

    out_dir = Path(out_dir)
    if out_dir.exists() and not overwrite:
        raise OutputExistsError("output folder exists (use --overwrite to replace it)", path=str(out_dir))
    t0 = time.perf_counter()
    rcfg = RenderConfig(px_per_mm=float(px_per_mm))
    pcfg = PhotoConfig(width=int(photo_width), height=int(photo_height))
    sim = make_plan(seed, photo, length_m, depth_m, building_azimuth_deg, easting, northing, rcfg, pcfg)
    name = "plan.jpg" if photo else "plan.png"
    if photo:
        q = sim.meta["photo_effects"]["jpeg_quality"]
        ok, buf = cv2.imencode(".jpg", sim.image, [cv2.IMWRITE_JPEG_QUALITY, int(q)])
    else:
        ok, buf = cv2.imencode(".png", sim.image, [cv2.IMWRITE_PNG_COMPRESSION, 3])
    if not ok:
        raise RuntimeError("image encoding failed")
    h, w = sim.image.shape[:2]
    truth, georef = plan_truth_docs(sim, name)
    elapsed = time.perf_counter() - t0
    kinds: dict[str, int] = {}
    for f in sim.features:
        kk = f["properties"]["kind"]
        kinds[kk] = kinds.get(kk, 0) + 1
    spaces: dict[str, int] = {}
    for f in sim.features:
        if f["properties"]["kind"] == "room":
            spaces[f["properties"]["space"]] = spaces.get(f["properties"]["space"], 0) + 1
    codes = sorted({f["properties"]["code"] for f in sim.features
                    if f["properties"]["kind"] == "symbol" and f["properties"]["code"]})
    with output_folder(out_dir, overwrite=overwrite) as tmp:
        (tmp / "truth").mkdir()
        (tmp / name).write_bytes(buf.tobytes())
        _dump(tmp / "truth" / "plan_pixels.geojson", truth)
        _dump(tmp / "truth" / "georef.json", georef)
        _dump(tmp / "truth" / "layout.json", sim.layout)
        _dump(tmp / "footprint.geojson", sim.footprint)
        body = dict(jsonable(sim.meta))
        body.update({"image": name, "width": w, "height": h, "elements": kinds, "spaces": spaces,
                     "symbol_codes": codes, "generation_s": round(elapsed, 3),
                     "files": [name, "footprint.geojson", "truth/plan_pixels.geojson", "truth/georef.json",
                               "truth/layout.json"], "warnings": []})
        config = {"simulate": {"plan": {
            "seed": int(seed), "photo": bool(photo), "length_m": length_m, "depth_m": depth_m,
            "building_azimuth_deg": building_azimuth_deg, "easting": float(easting),
            "northing": float(northing), "render": asdict(rcfg), "camera": asdict(pcfg)}}}
        write_summary(tmp, body, config, inputs=[])
    log.info("wrote %s in %.2f s", out_dir, elapsed)
    return body


def plan_truth_docs(sim: SimulatedPlan, name: str) -> tuple[dict, dict]:
    """The truth documents of a simulated plan whose image file is ``name``:
    (``plan_pixels.geojson`` FeatureCollection, ``georef.json``) as :func:`simulate_plan` writes them."""
    photo = bool(sim.meta["photo"])
    h, w = sim.image.shape[:2]
    truth = {"type": "FeatureCollection", "frame": "image_pixels", "image": name, "width": w, "height": h,
             "image_size_px": [w, h],
             "pixel_convention": "the centre of the top-left pixel is (0, 0); x right, y down",
             "features": sim.features}
    cx, cy = _outline_centre(sim.features)
    mpp = 1.0 / (sim.meta["sheet_px_per_m"] * local_scale(sim.sheet_to_image, _inv_pt(sim.sheet_to_image, (cx, cy))))
    corners = [f for f in sim.features if f["properties"]["kind"] == "outline"][0]["geometry"]["coordinates"][0][:-1]
    georef = {
        "crs": "EPSG:25832",
        "model": "homography" if photo else "similarity",
        "pixel_to_crs": sim.pixel_to_crs / sim.pixel_to_crs[2, 2],
        "crs_to_pixel": np.linalg.inv(sim.pixel_to_crs) / np.linalg.inv(sim.pixel_to_crs)[2, 2],
        "metres_per_pixel": mpp,
        "metres_per_pixel_note": "exact for a clean sheet; for a photo, at the building centre",
        "scale_denominator": sim.meta["scale_denominator"],
        "building_azimuth_deg": sim.meta["building_azimuth_deg"],
        "sheet_to_image": sim.sheet_to_image,
        "control_points": [{"px": p[0], "py": p[1], "x": q[0], "y": q[1]}
                           for p, q in zip(corners, apply_h(sim.pixel_to_crs, corners).tolist())],
    }
    return truth, georef


def _inv_pt(Hm, xy):
    return apply_h(np.linalg.inv(Hm), [xy])[0]


def _outline_centre(features):
    g = shape([f for f in features if f["properties"]["kind"] == "outline"][0]["geometry"])
    return g.centroid.x, g.centroid.y


def _dump(path: Path, doc) -> None:
    from ..output import jsonable

    path.write_text(json.dumps(jsonable(doc), allow_nan=False) + "\n", encoding="utf-8")
