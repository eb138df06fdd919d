"""The IMU stage's face: ``navigate(recording, cfg) -> Track``.

The recipe (Haala et al. 2012, section 2):

1. initial alignment on the stationary start (roll, pitch from gravity; gyro bias);
2. zero-velocity detection (SHOE by default, Skog et al. 2010);
3. ZUPT-aided error-state EKF (pass 1, no heading aid) -> footfalls -> straight segments;
4. the building's principal direction: given (``building_azimuth_deg``) or the dominant direction
   of the track modulo 90 degrees;
5. pass 2 with heuristic drift elimination (Borenstein & Ojeda 2010) on confirmed straight
   segments near a principal direction;
6. the remaining angle between the straight segments and the principal direction removed by a
   rotation about z;
7. stair flights (footfall height changes > 15 cm), height held level between flights, floors.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from typing import Callable

import numpy as np

from ..config import ImuConfig
from ..errors import ConfigError, InputError
from .detectors import zero_velocity
from .heading import (alignment_rotation, apply_heading_correction, azimuth_to_enu,
                      dominant_direction, heading_corrections, straight_segments)
from .ins import HdeParams, align_initial, run_ekf
from .io import initial_still_period
from .stairs import detect_flights, level_heights
from .steps import MIN_STRIDE_M, make_steps
from .types import ImuRecording, Track

log = logging.getLogger(__name__)

Progress = Callable[[str], None]


def _wrap_quarter(a: float) -> float:
    """Wrap an angle to [-pi/4, pi/4)."""
    q = math.pi / 2
    return (a + q / 2) % q - q / 2


def navigate(rec: ImuRecording, cfg: ImuConfig | None = None,
             progress: Progress | None = None) -> Track:
    """Foot track, footfalls, straight segments, stair flights and floors from a foot IMU log."""
    cfg = cfg or ImuConfig()
    say = progress or (lambda _msg: None)
    warnings: list[str] = list(rec.warnings)

    say("initial alignment")
    i0, i1 = initial_still_period(rec.t, rec.acc_mps2, rec.gyro_rps, cfg.reader.min_still_s,
                                  path=rec.path)
    quat0, bias0 = align_initial(rec.acc_mps2, rec.gyro_rps, slice(i0, i1),
                                 math.radians(cfg.filter.initial_heading_deg))

    say("zero-velocity detection")
    zv, _stat = zero_velocity(rec.acc_mps2, rec.gyro_rps, rec.rate_hz, cfg.detector)
    zv[i0:i1] = True  # the still start is a stance by construction

    hcfg = cfg.heading
    if hcfg.align_mode not in ("piecewise", "global"):
        raise ConfigError(f"imu.heading.align_mode must be 'piecewise' or 'global', got {hcfg.align_mode!r}")
    max_turn = math.radians(hcfg.straight_max_turn_deg)
    max_dev = math.radians(hcfg.hde_max_deg)
    heading0 = math.radians(cfg.filter.initial_heading_deg)
    say("EKF pass 1")
    # pass 1 only finds the footfalls and straight segments: the swing smoother, which barely
    # moves footfalls, is left to the final pass
    pass1 = dataclasses.replace(cfg.filter, rts_smoothing=False)
    ins, info = run_ekf(rec.t, rec.acc_mps2, rec.gyro_rps, zv, quat0, bias0, pass1)
    steps = make_steps(rec.t, ins.positions, zv)
    segments = straight_segments(steps, hcfg.straight_min_steps, max_turn)

    # The principal direction, and the coarse turn (|r| <= 45 deg) that takes the track's
    # dominant direction onto it. The turn is applied through the initial heading, so pass 2's
    # heuristic drift elimination already works in the building's frame.
    if not np.any(steps.stride > MIN_STRIDE_M):
        raise InputError(f"no walking strides were found ({steps.n} stance phase(s), "
                         f"{float(np.mean(zv)) * 100:.0f} % of the samples at rest): is this a "
                         "foot-mounted recording of a walk? (see --detector and "
                         "detector.*_threshold)", path=rec.path)
    dominant = dominant_direction(steps, segments)
    if hcfg.building_azimuth_deg is not None:
        principal = azimuth_to_enu(hcfg.building_azimuth_deg)
        principal_source = "given"
        coarse = _wrap_quarter(principal - dominant) if hcfg.align else 0.0
    else:
        principal = dominant
        principal_source = "estimated from the track"
        coarse = 0.0
    log.info("principal direction %.1f deg (ENU, mod 90; %s); dominant %.1f deg",
             math.degrees(principal), principal_source, math.degrees(dominant))

    hde_updates = 0
    use_hde = hcfg.hde and len(segments) > 0
    if use_hde or coarse != 0.0 or cfg.filter.rts_smoothing:
        say("EKF pass 2" + (" (heuristic drift elimination)" if use_hde else ""))
        quat0, _ = align_initial(rec.acc_mps2, rec.gyro_rps, slice(i0, i1), heading0 + coarse)
        hde = HdeParams(principal_rad=principal, max_rad=max_dev,
                        sigma_rad=math.radians(hcfg.hde_sigma_deg),
                        min_steps=hcfg.straight_min_steps, max_turn_rad=max_turn) if use_hde else None
        known = _segment_footfalls(steps, segments, principal - coarse, max_dev) if use_hde else None
        ins, info = run_ekf(rec.t, rec.acc_mps2, rec.gyro_rps, zv, quat0, bias0, cfg.filter, hde=hde,
                            hde_footfalls=known)
        hde_updates = int(info.get("hde_updates", 0))
        steps = make_steps(rec.t, ins.positions, zv)
        segments = straight_segments(steps, hcfg.straight_min_steps, max_turn)

    raw_positions = ins.positions.copy()
    positions, quat = ins.positions, ins.quat_wxyz
    fine = 0.0
    if hcfg.align and segments:
        if hcfg.align_mode == "global":
            fine = alignment_rotation(segments, principal, max_dev, steps=steps)
            knots_t, knots_a = np.array([rec.t[0]]), np.array([fine])
        else:  # piecewise: each straight segment onto its principal direction
            knots_t, knots_a = heading_corrections(steps, segments, principal, max_dev)
            fine = float(np.median(knots_a)) if len(knots_a) else 0.0
        if len(knots_a):
            positions, quat = apply_heading_correction(rec.t, positions, quat, knots_t, knots_a)
            steps = make_steps(rec.t, positions, zv)
            segments = straight_segments(steps, hcfg.straight_min_steps, max_turn)
    rotation = coarse + fine
    log.info("alignment rotation %.2f deg about z (coarse %.2f, fine %.2f)",
             math.degrees(rotation), math.degrees(coarse), math.degrees(fine))

    say("stairs and floors")
    flights = detect_flights(steps, cfg.height)
    positions, steps = level_heights(rec.t, positions, steps, flights, cfg.height.floor_height_m,
                                     hold_level=cfg.height.level)

    figures = _figures(rec, zv, steps, flights, positions, raw_positions)
    figures.update({
        "principal_direction_deg": math.degrees(principal),
        "principal_direction_source": principal_source,
        "alignment_rotation_deg": math.degrees(rotation),
        "straight_segments": len(segments),
        "hde_updates": hde_updates,
        "closed_loop": bool(cfg.closed_loop),
        "zupt_updates": int(info.get("zupt_updates", 0)),
        "zaru_updates": int(info.get("zaru_updates", 0)),
        "rts_swings_smoothed": int(info.get("rts_swings", 0)),
        "rts_swings_skipped": int(info.get("rts_skipped", 0)),
        "still_start_s": float(rec.t[i1 - 1] - rec.t[i0]),
        "gyro_bias_initial_dps": np.degrees(bias0).tolist(),
    })
    return Track(t=rec.t, positions=positions, quat_wxyz=quat, zero_velocity=zv,
                 raw_positions=raw_positions, steps=steps, segments=tuple(segments),
                 flights=tuple(flights), principal_direction_rad=principal, rotation_rad=rotation,
                 figures=figures, warnings=tuple(warnings),
                 yaw_sd=np.sqrt(np.maximum(ins.yaw_var, 0.0)))


def _segment_footfalls(steps, segments, principal: float, max_dev: float) -> np.ndarray:
    """First stance samples of the footfalls (after the first) of the straight segments that lie
    within ``max_dev`` of a principal direction: where pass 2 applies its heading aid."""
    out = []
    for seg in segments:
        if abs(_wrap_quarter(principal - seg.heading)) <= max_dev:
            out.extend(int(i) for i in steps.i_start[seg.first + 1: seg.last + 1])
    return np.asarray(sorted(set(out)), dtype=np.int64)


def _figures(rec, zv, steps, flights, positions, raw_positions) -> dict:
    """The summary figures of the contract (distances from the footfalls)."""
    distance = float(np.sum(steps.stride)) if steps.n else 0.0
    end = positions[-1] - positions[0]
    raw_end = raw_positions[-1] - raw_positions[0]
    floors = sorted({int(f) for f in steps.floor}) if steps.n else [0]
    horiz = float(np.hypot(end[0], end[1]))
    d3 = float(np.linalg.norm(end))
    pct = (lambda v: 100.0 * v / distance if distance > 0 else None)
    return {
        "distance_m": distance,
        "duration_s": float(rec.t[-1] - rec.t[0]),
        "samples": int(rec.n),
        "rate_hz": round(float(rec.rate_hz), 6),
        "steps": int(steps.n),
        "stair_flights": len(flights),
        "floors": len(floors),
        "floor_min": floors[0],
        "floor_max": floors[-1],
        "end_to_start_horizontal_m": horiz,
        "end_to_start_3d_m": d3,
        "end_to_start_horizontal_pct": pct(horiz),
        "end_to_start_3d_pct": pct(d3),
        "raw_end_to_start_3d_m": float(np.linalg.norm(raw_end)),
        "raw_end_to_start_vertical_m": float(abs(raw_end[2])),
        "zero_velocity_fraction": float(np.mean(zv)),
    }
