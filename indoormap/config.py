"""Typed configuration: one dataclass per stage, nested under :class:`Config`.

Defaults live in code. ``load_config(path)`` overrides them from a TOML file (unknown keys are an
error naming the key); command-line flags override the file. ``dump_toml(Config())`` is what
``indoormap config dump`` prints. The resolved configuration goes into every ``summary.json``.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_type_hints

from .errors import ConfigError


@dataclass
class ReaderConfig:
    """How IMU logs are read and checked (``indoormap.imu.io``)."""

    format: str = "auto"  # auto | csv | openshoe | rosbag
    rate_hz: float | None = None  # nominal rate; when given, timestamps are rebuilt from it
    acc_unit: str | None = None  # g | m/s2; None: from the header, else from the data
    gyro_unit: str | None = None  # deg/s | rad/s
    time_unit: str | None = None  # s | ms | us | ns
    topic: str | None = None  # ROS topic of sensor_msgs/Imu
    strict: bool = False  # refuse every repair instead of making it
    gap_periods: float = 5.0  # a step of more than this many sample periods is a gap
    max_gap_repair_s: float = 1.0  # gaps up to this long are resampled, longer ones are errors
    saturation_min_run: int = 3  # equal samples at the range limit that count as saturation
    min_still_s: float = 0.5  # a stationary start at least this long is required


@dataclass
class DetectorConfig:
    """Zero-velocity detection (``indoormap.imu.detectors``).

    Thresholds are for the normalized statistics of Skog et al. (2010); the defaults hold for
    100-400 Hz because the window is given in seconds and the statistics are averages over it.
    """

    name: str = "shoe"  # shoe | ared | mv | mag
    window_s: float = 0.025  # test window (5 samples at 200 Hz)
    sigma_acc_mps2: float = 0.01  # accelerometer noise in the test statistic
    sigma_gyro_rps: float = 0.1 * 3.141592653589793 / 180  # gyro noise in the test statistic
    shoe_threshold: float = 4.0e4
    ared_threshold: float = 0.4  # rad/s (mean squared rate compared with its square)
    mv_threshold: float = 0.02  # (m/s^2)^2
    mag_threshold: float = 0.05  # (m/s^2)^2
    min_stance_s: float = 0.04  # stances shorter than this are dropped
    min_swing_s: float = 0.04  # swings shorter than this are merged into the stance around them


@dataclass
class FilterConfig:
    """Error-state EKF (``indoormap.imu.ins``)."""

    sigma_acc_mps2: float = 0.5  # accelerometer process noise per sample
    sigma_gyro_rps: float = 0.5 * 3.141592653589793 / 180
    # gyro scale-factor uncertainty: attitude noise grows with the angle turned (sigma * |w dt|);
    # consumer MEMS gyros are specified to 1-3 % (MPU-9250: +-3 %), so a heading error builds up
    # at every turn and the heading pseudo-measurements (HDE) can correct it
    sigma_gyro_scale: float = 0.01
    estimate_acc_bias: bool = True
    estimate_gyro_bias: bool = True
    sigma_acc_bias_mps2: float = 1e-3  # bias random walk per sample
    sigma_gyro_bias_rps: float = 1e-6
    sigma_zupt_mps: float = 0.01  # zero-velocity measurement noise
    zaru: bool = True  # zero angular rate updates during stance
    sigma_zaru_rps: float = 0.003
    zaru_gate: float = 3.0  # per-axis chi-square gate of the ZARU samples; 0 turns it off
    zaru_per_stance: bool = True  # one ZARU per stance on the mean rate of its accepted samples
    zaru_window_s: float = 1.0  # a long standstill gets one ZARU per this interval
    zupt_lever_m: float = 0.0  # ZUPT noise grows as (lever * |w|): foot rolling about its contact
    rts_max_swing_s: float = 3.0  # longest swing the smoother buffers
    init_sigma_pos_m: float = 1e-5
    init_sigma_vel_mps: float = 0.01
    init_sigma_tilt_rad: float = 3.141592653589793 / 180  # 1 degree
    init_sigma_yaw_rad: float = 0.1 * 3.141592653589793 / 180
    init_sigma_acc_bias_mps2: float = 0.05
    init_sigma_gyro_bias_rps: float = 0.05 * 3.141592653589793 / 180
    rts_smoothing: bool = True  # smooth each swing between two stances
    initial_heading_deg: float = 0.0  # yaw of the sensor's forward (x) axis, CCW from east


@dataclass
class HeadingConfig:
    """Principal-direction alignment and heuristic drift elimination (``indoormap.imu.heading``)."""

    building_azimuth_deg: float | None = None  # principal direction, clockwise from north
    straight_min_steps: int = 6  # a straight segment has at least this many steps
    straight_max_turn_deg: float = 8.0  # heading change between consecutive strides
    align: bool = True  # rotate the track about z onto the principal direction
    align_mode: str = "piecewise"  # piecewise: each straight segment; global: one rotation
    hde: bool = True  # heading pseudo-measurement on confirmed straight segments
    hde_max_deg: float = 10.0  # only when the segment lies within this of a principal direction
    hde_sigma_deg: float = 2.0  # standard deviation of the heading pseudo-measurement


@dataclass
class HeightConfig:
    """Stair and floor detection, height levelling (``indoormap.imu.stairs``)."""

    stair_step_m: float = 0.15  # a footfall this much above/below the previous is a stair candidate
    min_flight_steps: int = 2  # consecutive candidates that make a flight
    floor_height_m: float = 3.0  # storey height, for the floor index
    level: bool = True  # hold the height level between flights


@dataclass
class ImuConfig:
    reader: ReaderConfig = field(default_factory=ReaderConfig)
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    filter: FilterConfig = field(default_factory=FilterConfig)
    heading: HeadingConfig = field(default_factory=HeadingConfig)
    height: HeightConfig = field(default_factory=HeightConfig)
    plot: bool = True  # write track.png
    closed_loop: bool = False  # the walk ends where it started: judge the end-to-start distance


@dataclass
class PlanLoadConfig:
    """Loading plan images (``indoormap.plans.io``)."""

    max_pixels: int = 100_000_000  # refuse larger images (decompression bombs)
    pdf_dpi: float = 200.0  # rendering resolution of the first PDF page
    min_std: float = 3.0  # grey-level spread below which an image is blank/uniform


@dataclass
class BinarizeConfig:
    """Binarization (``indoormap.plans.binarize``)."""

    method: str = "auto"  # auto | otsu | sauvola
    nonuniformity_max: float = 0.25  # auto: Sauvola above this 1 - p2/p98 of the background
    sauvola_k: float = 0.5  # Sauvola's k: their value; 0.2 fattens blurred strokes by 1-2 px
    sauvola_r: float = 128.0  # Sauvola's R, dynamic range of the std (8-bit)
    window: int | None = None  # Sauvola window in pixels (odd); None: from strokes and size
    window_per_stroke: float = 6.0  # window = this x bold stroke width ...
    window_min: int = 15  # ... at least this ...
    window_image_fraction: float = 0.02  # ... and at least this fraction of min(H, W) ...
    window_max_fraction: float = 0.12  # ... but at most this fraction of min(H, W)
    white_balance: bool = True  # neutralise the paper colour before colour segmentation
    chroma_min: float = 40.0  # saturated colour: chroma max-min (0-255) at least this ...
    sat_min: float = 0.25  # ... and saturation (max-min)/max at least this
    pale_chroma_min: float = 16.0  # pale fill: chroma at least this ...
    pale_sat_min: float = 0.08  # ... saturation at least this ...
    pale_value_min: float = 150.0  # ... and V = max(R,G,B) at least this (a light colour)
    green_hue: tuple[float, float] = (75.0, 190.0)  # degrees, ISO 3864 safety green ~150
    red_hue: tuple[float, float] = (330.0, 20.0)  # degrees (wraps through 0), safety red ~0
    analysis_max_side: int = 1024  # downscaled copy for background and white balance


@dataclass
class OutlineConfig:
    """Building outline (``indoormap.plans.outline``)."""

    allow_single_width: bool = False  # no bold class: take the outline from all ink
    min_bold_ratio: float = 1.4  # bold width / thin width below this: no distinct bold class
    kernel_fraction: float = 0.6  # erosion disc = this * bold width when only stroke_px is given
    kernel_position: float = 0.35  # disc = thin + this * (bold - thin) when both are measured
    max_gap_factor: float = 8.0  # bridge door gaps up to this many bold widths
    min_area_fraction: float = 0.01  # a candidate encloses at least this share of the image
    frame_child_fraction: float = 0.25  # a ring around a candidate this large is a frame
    approx_epsilon_factor: float = 0.5  # Douglas-Peucker epsilon = this * bold width (>= 1.5 px)
    rectilinear_tol_deg: float = 4.0  # edge deviation from its family's vanishing direction
    min_edge_factor: float = 2.5  # rectilinear edges shorter than this * bold width are jogs
    off_length_fraction: float = 0.12  # perimeter share allowed off both families (chamfers)
    min_family_angle_deg: float = 35.0  # the two edge families differ by at least this
    work_thin_px: float = 3.0  # downscale the mask so that thin strokes are about this wide (0: never)
    union_fallback: bool = True  # no closed bold line: the outer boundary of all line work
    union_close_factor: float = 3.0  # ... after a closing by a disc of this many thin widths
    union_max_fraction: float = 0.97  # ... covering less than this share of the image
    rectified_margin_fraction: float = 0.05  # margin around the rectified outline


@dataclass
class SymbolConfig:
    """Symbol detection (``indoormap.plans.symbols``).

    Hues are in OpenCV's 0..180 scale, saturation and value 0..255; sizes in pixels of the
    image given to :func:`detect_symbols`.
    """

    green_hue: tuple[float, float] = (45.0, 95.0)  # safety green ~150 deg -> ~75
    red_hue_low: float = 10.0  # red: hue <= this or >= red_hue_high
    red_hue_high: float = 165.0
    blue_hue: tuple[float, float] = (96.0, 130.0)  # "you are here" marker
    min_saturation: float = 100.0  # pale corridor tints (S ~ 80) stay out
    min_value: float = 50.0
    blue_min_saturation: float = 80.0
    min_side_px: int = 8  # plates smaller than this are not read
    max_side_frac: float = 0.12  # plate side at most this fraction of the shorter image side
    max_aspect: float = 1.6  # minimum-area rectangle long/short side
    min_rect_fill: float = 0.84  # convex hull area / minimum-area rectangle area
    min_colour_frac: float = 0.25  # colour pixels / hull area: a pictogram leaves white
    max_colour_frac: float = 0.94
    border_frac: float = 0.12  # width of the plate's outer ring, fraction of its short side
    min_border: float = 0.45  # colour cover of that ring
    plate_min_pictogram: float = 0.1  # inside that ring, at least this fraction not the colour
    text_height_ratio: float = 0.75  # glyphs of one line differ in height by less than this
    text_gap: float = 0.5  # glyphs of one word are closer than this times their height
    merge_gap_px: int = 2  # failing pieces closer than this are tried together
    merge_gap_frac: float = 0.6  # ... or closer than this times the larger piece's side
    close_px: tuple[int, ...] = (1, 3)  # candidate passes: the mask, then closed by 3x3
    end_square_min_aspect: float = 1.4  # a component this elongated may be a plate with a
    end_square_max_aspect: float = 2.5  # label stuck on: its end squares are tried
    end_rest_max: float = 0.75  # ... and what sticks out of it is at most this high
    split_max: int = 3  # plates touching in a row: split into up to this many squares
    split_cut_min: float = 0.8  # ... where they meet, their frames draw a line this full
    split_cut_shift: float = 0.25  # ... within this x the short side of the equal cut
    core_colours: tuple[str, ...] = ("green",)  # colours drawn as bands under plates
    core_min_gap: float = 40.0  # its 2 saturation classes (Otsu) differ this much
    core_max_frac: float = 0.9  # ... the saturated one is at most this fraction
    core_ring_frac: float = 0.5  # a core plate's surround: a ring this times its side wide ...
    core_ring_max: float = 0.3  # ... whose colour pixels are at most this fraction saturated
    core_one_piece: float = 0.9  # a core plate's saturated pixels: this fraction in one component
    core_min_area_plates: float = 3.0  # only components of this x min_side_px^2 are split
    core_hue_gap: float = 5.0  # classes this far apart in hue are told apart by hue instead
    match_px: int = 32  # candidates and templates are compared at this side length
    match_scales: tuple[float, ...] = (0.85, 1.0, 1.15)
    match_margin: float = 0.15  # crop margin around the candidate, fraction of its side
    match_min: float = 0.45  # NCC from which a template's code is assigned
    colour_score_max: float = 0.44  # colour-only scores are scaled into 0..this
    work_pixels: int = 3_000_000  # candidates are searched at most at this many pixels
    yah_colours: tuple[str, ...] = ("blue",)  # the marker's colours: blue, green, red
    yah_min_body_px: int = 10  # the marker's body is at least this wide and high
    yah_leader_min: float = 0.5  # a leader is at least this times the body size long
    yah_faint_dark: int = 15  # faint leader: a thin line (black-hat) this much darker
    yah_faint_tint: float = 3.0  # ... and this much bluer (Lab b*, 0..255) ...
    yah_faint_bg_px: int = 15  # ... measured over this window, px (odd: a median filter)
    yah_dark_ratio: float = 0.9  # hidden leader: pixels darker than this x local white
    yah_step_frac: float = 0.3  # tracing look-ahead, x the body's short side (6..24 px)
    yah_gap_frac: float = 4.0  # a leader may vanish (under walls) over this x short side
    yah_seed_frac: float = 0.4  # the leader starts within this times the short side of the body
    yah_turn_cost: float = 0.5  # support given up per radian of turn: a leader goes straight on
    yah_mass_frac: float = 0.15  # marker mass: survives an opening by this x short side
    yah_support: tuple[float, float, float, float] = (0.5, 0.6, 0.8, 0.7)  # evidence fraction to
    # start, go on, turn, resume after a gap
    text_max_char_frac: float = 0.03  # characters at most this fraction of the image diagonal
    text_min_chars: int = 2


@dataclass
class SheetConfig:
    """Parameters of :func:`find_sheet`."""

    work_side: int = 1000  # long side of the working copy, px
    close_fraction: float = 0.006  # closing disc diameter, fraction of the working long side
    window_fraction: float = 0.4  # flat-field window, fraction of the working long side
    ratio_min: float = 1.04  # paper (seed): V at least this times the local mean ...
    ratio_weak: float = 1.02  # ... grown (hysteresis) over pixels at least this times the mean
    min_area: float = 0.15  # the sheet covers at least this fraction of the image
    full_area: float = 0.92  # a quad covering more than this is the image itself (found False)
    edge_close_fraction: float = 0.02  # closing before the edge-bounded regions, fraction of the side
    search_fraction: float = 0.03  # edge refinement reach, fraction of the working long side
    band_fraction: float = 0.01  # contrast band width, fraction of the working long side
    contrast_max: float = 0.95  # the surround is at most this times as bright as the sheet's rim
    solidity_min: float = 0.93  # region area / hull area
    a_ratio_tolerance: float = 0.07  # snap the ratio to sqrt(2) (ISO 216) within this relative error:
    # Zhang & He (2007) assume a pinhole camera; a sheet not quite flat, or the simulator's corner
    # jitter, leaves up to ~6 % error in the estimated ratio
    # fallback by the frame's straight inner edges (paper as bright as the wall):
    frame_reach: float = 0.3  # each side is searched within this fraction of the image from its border
    frame_max_tilt_deg: float = 20.0  # sides at most this far from the image axes
    frame_profiles: int = 160  # profiles across each side (over its central 76 %)
    frame_step: float = 10.0  # print: neighbouring profiles differ by more than this (grey levels) ...
    frame_texture: float = 0.05  # ... at this fraction of them, or a third are saturated (S > frame_sat)
    frame_sat: int = 80  # saturation (0-255) of a coloured band
    frame_edge_min: float = 6.0  # a side: median step across it (+-3 px) >= this, grey levels/px ...
    frame_edge_rel: float = 0.25  # ... and this times the strongest step between the border and the print
    frame_out_contrast: float = 0.1  # paper inside a side: within this fraction of its grey; outside: not


@dataclass
class LayoutConfig:
    """Parameters of :func:`plan_region`."""

    work_side: int = 1000  # long side of the working copy of the masks, px
    close_fraction: float = 0.008  # closing square side, fraction of the working long side
    line_fraction: float = 0.04  # a long straight stroke spans this fraction of the long side
    min_plan_lines: float = 1.5  # plan: interior long lines at least this many long sides in total
    inset_fraction: float = 0.008  # plan area inset from its neighbours, fraction of the long side
    large_fraction: float = 0.01  # a piece whose bounding box covers this much of the sheet stays whole
    furniture_min_area: float = 0.003  # smaller blocks (signs, labels) do not bound the plan area
    ring_fill_max: float = 0.12  # a frame ring fills at most this fraction of its bounding box
    overview_min_area: float = 0.02  # overview map: at least this fraction of the sheet area
    solid_sw: float = 5.0  # ink wider than this many stroke widths is a filled area (a header bar), no line
    plan_min_rel_lines: float = 1.5  # plan drawn small: interior long strokes >= this many own long sides ...
    plan_min_lines_floor: float = 0.75  # ... and >= this many long sides of the sheet ...
    plan_min_area: float = 0.1  # ... on a box of at least this fraction of the sheet
    join_gap: float = 0.02  # a piece of the plan: within this fraction of the sheet's long side ...
    join_min_rel_lines: float = 1.0  # ... with interior long strokes >= this many of its own long sides
    join_max_small: float = 0.1  # ... or a box of at most this fraction of the plan's box ...
    join_small_gap_sw: float = 2.5  # ... within this many stroke widths of it
    legend_frame_inset: float = 0.03  # a block's content: inside its box inset by this x its shorter side
    mark_max: float = 0.25  # a coloured mark: at most this x the block's shorter side
    legend_column_share: float = 0.6  # legend: >= this share of its text rows have a coloured mark on their left ...
    legend_pitch_share: float = 0.7  # ... and this share of the row pitches are within 25 % of their median
    overview_min_marks: int = 8  # an overview map: at least this many coloured marks spread over it, or ...
    overview_span: float = 0.5  # ... one ink component spans this fraction of its width or height ...
    overview_ink_per_perimeter: float = 1.5  # ... with strokes of at least this x its box's perimeter
    overview_max_plan: float = 0.5  # an overview map: a box of at most this fraction of the plan's box
    legend_max_plan: float = 1.0  # a legend: a box of at most this fraction of the plan's box


@dataclass
class VectorizeConfig:
    """Parameters of :func:`vectorize_walls` (pixels unless stated; widths are stroke widths)."""

    leaf_radius_tol: float = 0.3  # door leaf: |hinge - swing end| within this fraction of its length
    leaf_angle_tol_deg: float = 25.0  # ... and the swing spans 90 degrees within this
    dp_tol_per_width: float = 0.6  # Douglas-Peucker tolerance = this x width ...
    dp_tol_min_px: float = 1.5  # ... at least this
    snap_deg: float = 6.0  # snap to a principal direction when within this (degrees)
    keep_oblique_min_px: float = 40.0  # unsnapped (oblique) pieces shorter than this are dropped
    collinear_tol_px: float = 3.0  # collinear: offsets across differ by at most max(this, width/2)
    merge_gap_per_width: float = 1.5  # merge collinear pieces whose gap is below this x width ...
    merge_gap_min_px: float = 4.0  # ... or below this
    extend_per_width: float = 2.0  # extend an end to a perpendicular wall within this x width ...
    extend_min_px: float = 6.0  # ... or this
    extend_ink_per_width: float = 10.0  # further, up to this x width, along unbroken ink ...
    extend_ink_fraction: float = 0.9  # ... (this share of the pixels on the way)
    min_len_per_width: float = 2.0  # final pieces shorter than this x width are dropped ...
    min_len_px: float = 8.0  # ... or shorter than this
    hatch_min_lines: int = 5  # stair hatching: at least this many parallel pieces ...
    hatch_max_spacing_per_width: float = 4.0  # ... spaced below this x the median width
    hatch_min_spacing_px: float = 8.0  # (spacing threshold at least this)
    hatch_width_tol: float = 0.35  # neighbouring tread lines' widths differ by at most this fraction
    hatch_width_slack_px: float = 3.5  # ... or by this: widths of 1-3 px strokes are quantised (2 d - 1)
    hatch_label_gap: float = 4.0  # tread lines this many spacings beyond a run go too (a label cuts it)
    spur_per_width: float = 1.5  # walls_from_ink: spurs shorter than this x the bold width go


@dataclass
class RoomsConfig:
    """Parameters of :func:`rooms_and_doors` (metres with a scale, else relative)."""

    door_min_m: float = 0.7  # door opening width range with a known scale
    door_max_m: float = 2.0
    door_min_frac: float = 0.025  # without a scale: fraction of the outline's shorter side
    door_max_frac: float = 0.13
    perp_door_frac: float = 0.85  # openings ending at a perpendicular wall: at most this x max
    door_min_per_width: float = 1.5  # an opening is at least this x the wall width
    ray_reach_per_width: float = 4.0  # door rays stop at walls lengthened by this x their width
    leaf_length_tol: float = 0.3  # a door leaf drawn open is as long as its opening within this fraction
    leaf_angle_tol_deg: float = 20.0  # ... and perpendicular to it within this
    body_margin_px: float = 1.0  # wall bodies grown by this (closes sub-pixel leaks at junctions)
    min_space_m2: float = 1.0  # faces smaller than this are no spaces (cupboards, slivers): dropped
    min_space_frac: float = 0.002  # without a scale: fraction of the outline area
    typical_door_m: float = 0.9  # without a scale: the median door opening is taken as this wide ...
    scale_min_doors: int = 3  # ... when at least this many doors are found
    min_space_thickness_px: float = 4.0  # faces thinner than this (~4A/P) are no floor: dropped
    corridor_aspect: float = 4.0  # minimum rotated rectangle long / short side at least this
    corridor_max_width_m: float = 4.0  # ... and short side at most this
    corridor_max_width_frac: float = 0.3  # without a scale: fraction of the outline's shorter side
    stair_min_lines: int = 5  # hatching: at least this many elongated ink components ...
    stair_line_aspect: float = 4.0  # ... each at least this elongated ...
    stair_line_min_frac: float = 0.4  # ... and at least this fraction of the face's short side
    stair_max_area_m2: float = 60.0  # stairs are not larger than this
    stair_max_area_frac: float = 0.1  # without a scale: fraction of the outline area


@dataclass
class GeorefConfig:
    """Georeferencing settings.

    kind : final transform from the plan's rectified work frame (``indoormap plan``; input pixels
        when :func:`georeference` is called directly): "affine" (default: the work frame is
        rectified up to the scale of each axis, since the aspect ratio a photo's perspective
        leaves is only known to a few per cent), "similarity" (a frame known to be metric, e.g.
        a clean scan) or "homography" (a photo not rectified). tolerance_m : refuse when the
        RMSE of the final fit exceeds it (0.5 m).
    shape_tolerance : refuse when the RMSE of the best similarity exceeds this fraction of the
        footprint's bounding diagonal (0.05): the shapes do not correspond (a photo's
        perspective leaves a few per cent, another building far more).
    max_corner_difference : corner counts may differ by this many (0); the extra corners of the
        larger polygon, the flattest first, are dropped.
    simplify_px : Douglas-Peucker tolerance for the plan outline, pixels (2.0).
    simplify_m : Douglas-Peucker tolerance for the footprint, metres (0.05).
    min_corner_angle_deg : a vertex turning by less than this is not a corner (15).
    min_corners : fewer footprint corners are refused (4; 3 is the geometric minimum).
    allow_mirrored : also consider pixel -> CRS maps that are rotations (a mirrored plan); off by
        default, since image y is down and a true plan maps by a reflection (False).
    ambiguity : two correspondences whose similarity RMSE differ by less than this fraction of
        the footprint size are equally good (0.01): a symmetric footprint (a rectangle matches
        rotated by 180 degrees).
    on_ambiguous : "refuse" (InputError asking for a prior or control points) or "warn" (keep
        the first and add a note); with ``prior_azimuth_deg`` the nearest candidate is kept.
    """

    kind: str = "affine"
    tolerance_m: float = 0.5
    shape_tolerance: float = 0.05
    max_corner_difference: int = 0
    simplify_px: float = 2.0
    simplify_m: float = 0.05
    min_corner_angle_deg: float = 15.0
    min_corners: int = 4
    allow_mirrored: bool = False
    ambiguity: float = 0.01
    on_ambiguous: str = "refuse"


@dataclass
class PlanConfig:
    """Evacuation-plan interpretation (``indoormap.plans``). Steps add their sections here."""

    load: PlanLoadConfig = field(default_factory=PlanLoadConfig)
    binarize: BinarizeConfig = field(default_factory=BinarizeConfig)
    outline: OutlineConfig = field(default_factory=OutlineConfig)
    symbols: SymbolConfig = field(default_factory=SymbolConfig)
    sheet: SheetConfig = field(default_factory=SheetConfig)
    layout: LayoutConfig = field(default_factory=LayoutConfig)
    vectorize: VectorizeConfig = field(default_factory=VectorizeConfig)
    rooms: RoomsConfig = field(default_factory=RoomsConfig)
    georef: GeorefConfig = field(default_factory=GeorefConfig)


@dataclass
class RgbdLoadConfig:
    """Reading RGB-D folders (``indoormap.cloud.io``)."""

    depth_scale: float | None = None  # depth units per metre; None: 5000 (TUM layout) or 1000 (numbered)
    max_time_diff_s: float = 0.02  # TUM layout: colour and depth paired by nearest stamp within this
    disparity: bool = False  # depth images hold raw Kinect disparity d: Z = 1 / (c0 + c1 d)
    # Z = 1 / (c0 + c1 d) (Khoshelham & Elberink 2012); the defaults are N. Burrus's Kinect v1
    # calibration (used by the ROS openni driver): c0 in m^-1, c1 in m^-1 per disparity unit
    disparity_c0: float = 3.3309495
    disparity_c1: float = -0.0030711016
    median_depth_range_m: tuple[float, float] = (0.2, 10.0)  # a plausible median depth of a frame


@dataclass
class FeatureConfig:
    """Photometric keypoints and their matching (``indoormap.cloud.features``)."""

    kind: str = "sift"  # sift | orb | auto (sift, falling back to orb on too few keypoints)
    max_keypoints: int = 1000  # the strongest keypoints kept per frame
    detect_scale: float = 0.75  # detect on the image resized by this (OpenCV's SIFT doubles its
    #                            input first: 0.5 starts SIFT's pyramid at the sensor's pixels, 3x faster)
    sift_contrast: float = 0.01  # SIFT contrast threshold (OpenCV's 0.04 finds few on plain walls;
    #                              max_keypoints keeps the strongest where there is texture)
    orb_fast_threshold: int = 12  # ORB: FAST corner threshold
    ratio: float = 0.8  # Lowe's ratio test: best / second-best descriptor distance below this
    mutual: bool = True  # keep a match only when it is the best in both directions


@dataclass
class CorrespondConfig:
    """2-D keypoints to 3-D points (``indoormap.cloud.correspond``)."""

    min_depth_m: float = 0.5  # Kinect v1 operating range (Khoshelham & Elberink 2012)
    max_depth_m: float = 5.0
    edge_sigmas: float = 3.0  # a keypoint whose 3x3 depth neighbourhood spans more than this many
    #                           sigma_Z (plus edge_floor_m) sits on a depth edge and is dropped
    edge_floor_m: float = 0.02
    epipolar_max_px: float = 1.5  # unregistered depth: a hit must reproject within this of the keypoint


@dataclass
class EstimateConfig:
    """RANSAC on 3-D pairs and the weighted least squares (``indoormap.cloud.estimate``)."""

    weights: str = "ray"  # ray (sigma_Z along each point's ray, + 0.5 px lateral: a 3x3 information
    #                       per pair) | depth (the paper's scalar w = 1 / (sigma_Z1^2 + sigma_Z2^2)) | none
    ransac_iterations: int = 500  # upper bound; stops early once the inlier ratio is certain
    ransac_confidence: float = 0.999
    inlier_sigmas: float = 3.0  # a pair is an inlier within this many sigma of its depth noise ...
    inlier_floor_m: float = 0.01  # ... plus this floor (keypoint localisation, calibration)
    lsq_iterations: int = 10  # Gauss-Newton iterations of the weighted least squares
    min_inliers: int = 12  # fewer photometric inliers than this: switch to geometry


@dataclass
class GeometricConfig:
    """Registration from depth alone, when texture fails (``indoormap.cloud.geometric``)."""

    enabled: bool = True  # switch to geometry when photometric inliers are too few
    voxel_m: float = 0.05  # voxel size of the clouds for FPFH and ICP
    fpfh_radius_voxels: float = 5.0  # FPFH feature radius, in voxels
    normal_radius_voxels: float = 2.0  # normal estimation radius, in voxels
    ransac_max_iterations: int = 5000
    ransac_confidence: float = 0.999
    icp_voxels_m: tuple[float, ...] = (0.05, 0.025)  # ICP from a guess, coarse to fine
    icp_iterations: tuple[int, ...] = (15, 8)
    information_scale: float = 0.01  # the geometric branch's ICP information times this: in rooms
    #                                  of few planes ICP's own information is overconfident
    prior_accel_mps2: float = 3.0  # constant-velocity prior of the geometric branch: the motion of
    prior_angular_accel_rps2: float = 10.0  # consecutive frames may change by a dt^2 (m, rad)
    max_speed_mps: float = 2.0  # consecutive frames (TUM stamps): a result implying a faster ...
    max_turn_dps: float = 180.0  # ... or quicker motion than a hand-held camera's is refused


@dataclass
class IcpConfig:
    """Point-to-plane ICP refinement of each pair (``indoormap.cloud.geometric``)."""

    enabled: bool = True
    stride: int = 3  # the depth cloud of a frame takes every stride-th pixel in each direction
    voxels_m: tuple[float, ...] = (0.04,)  # voxel sizes (coarse to fine) refining a feature estimate
    max_distance_voxels: float = 2.0  # correspondence distance, in voxels of the level
    iterations: tuple[int, ...] = (4,)  # per level
    information_scale: float = 1.0  # ICP's point-to-plane information (sum J^T J / rmse^2) times this
    #                                 before it is fused with the features' (< 1 when neighbouring
    #                                 points' errors are correlated; at 4 cm voxels 1 was best on
    #                                 sim seeds 0-2, 0.1-0.3 at 2.5 cm)
    max_depth_m: float = 4.0  # points beyond are left out of ICP (their noise is large)
    min_fitness: float = 0.3  # ICP inlier share below this is a poor pair
    max_rmse_m: float = 0.03  # ICP inlier RMSE above this is a poor pair
    gate_chi2: float = 300.0  # ICP and features are fused when they agree within this chi^2 (6 dof; the
    #                          covariances are ~3x too optimistic in variance: sim seeds 0-2);
    #                           beyond, one of them is wrong: ICP replaces the features only when ...
    override_fitness_gain: float = 0.05  # ... its fitness is higher by this much
    override_rmse_ratio: float = 0.6  # ... or its RMSE below this share of the features' RMSE


@dataclass
class PoseGraphConfig:
    """Keyframes, loop closure and the pose graph (``indoormap.cloud.posegraph``)."""

    keyframe_distance_m: float = 0.25  # a new keyframe after this much travel ...
    keyframe_angle_deg: float = 15.0  # ... or this much turn
    loop_closure: bool = True
    loop_radius_m: float = 1.0  # keyframes closer than this (and facing alike) are loop candidates
    loop_angle_deg: float = 40.0
    loop_min_separation: int = 30  # frames between two keyframes for a loop candidate
    loop_max_candidates: int = 3  # tried per new keyframe, nearest first
    optimize: bool = True  # run Open3D's global optimisation when loops were found
    edge_prune_threshold: float = 0.25
    preference_loop_closure: float = 2.0  # Open3D: > 1 favours loop closures over odometry


@dataclass
class FuseConfig:
    """The fused room cloud (``indoormap.cloud.fuse``)."""

    voxel_m: float = 0.02  # voxel size of cloud.ply
    max_depth_m: float = 4.0  # points beyond are left out
    stride: int = 2  # every stride-th pixel in each direction of each frame
    frame_step: int = 1  # every frame_step-th registered frame
    tsdf: bool = False  # also integrate a TSDF mesh (mesh.ply)
    tsdf_voxel_m: float = 0.02


@dataclass
class CloudConfig:
    """RGB-D registration (``indoormap.cloud``)."""

    load: RgbdLoadConfig = field(default_factory=RgbdLoadConfig)
    features: FeatureConfig = field(default_factory=FeatureConfig)
    correspond: CorrespondConfig = field(default_factory=CorrespondConfig)
    estimate: EstimateConfig = field(default_factory=EstimateConfig)
    geometric: GeometricConfig = field(default_factory=GeometricConfig)
    icp: IcpConfig = field(default_factory=IcpConfig)
    posegraph: PoseGraphConfig = field(default_factory=PoseGraphConfig)
    fuse: FuseConfig = field(default_factory=FuseConfig)


@dataclass
class MatchConfig:
    """Map matching of the foot track in the plan (``indoormap.fusion.mapmatch``)."""

    enabled: bool = True
    particles: int = 1500  # particles per candidate rotation
    heading_sd_deg: float = 1.0  # heading random walk per stride (floor of the IMU's own)
    stride_sd: float = 0.05  # position noise per stride, as a fraction of the stride length
    scale_sd: float = 0.03  # initial spread of the stride scale (around 1) ...
    scale_walk_sd: float = 0.002  # ... and its random walk per stride
    start_sd_m: float = 0.3  # initial position spread around "you are here"
    rotation_sd_deg: float = 3.0  # initial spread of the residual rotation
    resample_ess: float = 0.5  # resample when the effective sample size falls below this share
    wall_margin_m: float = 0.02  # wall bodies are thickness / 2 - this either side of the line
    cell_m: float = 0.025  # raster cell of the wall test
    stair_tol_m: float = 0.4  # a particle this close to a stair space counts as inside it
    stair_miss_weight: float = 0.05  # weight factor of a stair footfall outside a stair space
    recovery_inflate: float = 4.0  # noise factor of the first retry when every particle died
    abandon_fraction: float = 0.15  # a rotation candidate is dropped past this share of recoveries


@dataclass
class AlignConfig:
    """Each RGB-D capture fitted to the model's faces (``indoormap.fusion.align``)."""

    enabled: bool = True
    sample_spacing_m: float = 0.05  # spacing of the points sampled on the model's faces
    slab_m: float = 0.3  # storey height minus this is the room height (ceiling of the model)
    door_height_m: float = 2.0  # door openings are left out of the wall faces up to this height
    cloud_voxel_m: float = 0.04  # the room cloud is thinned to this before ICP
    voxels_m: tuple[float, ...] = (0.10, 0.05, 0.03)  # ICP levels, coarse to fine
    max_distance_m: tuple[float, ...] = (0.50, 0.20, 0.08)  # correspondence distance per level
    iterations: tuple[int, ...] = (40, 30, 30)  # per level
    offsets_m: float = 0.4  # the first guess is also tried this far off in x and y ...
    good_coarse_fitness: float = 0.85  # ... unless a heading from the first guess fits this well
    tie_fitness: float = 0.03  # coarse fits this close to the best are ties: the walking direction decides
    min_fitness: float = 0.6  # share of cloud points within the finest distance of a face
    max_rmse_m: float = 0.05  # RMSE of those points (Kinect v1 noise alone gives ~4 cm at 3-4 m:
    #                          measured 3.9-4.3 cm at the true pose against the true model)
    max_shift_m: float = 1.5  # a fit this far from the first guess is not trusted
    forward_m: float = 0.2  # the camera is held this far ahead of the foot
    drift: bool = True  # also fit a constant drift per frame-to-frame step of the registration
    drift_prior_deg: float = 0.2  # prior standard deviation of that drift, per step ...
    drift_prior_m: float = 0.005  # ... rotation and translation
    drift_stride: int = 8  # every drift_stride-th pixel of each frame enters the drift fit


@dataclass
class FusionConfig:
    """The fused pipeline (``indoormap.fusion``)."""

    match: MatchConfig = field(default_factory=MatchConfig)
    align: AlignConfig = field(default_factory=AlignConfig)


@dataclass
class Config:
    """The root: one section per stage."""

    imu: ImuConfig = field(default_factory=ImuConfig)
    plan: PlanConfig = field(default_factory=PlanConfig)
    cloud: CloudConfig = field(default_factory=CloudConfig)
    fusion: FusionConfig = field(default_factory=FusionConfig)


def to_dict(cfg: Any) -> dict[str, Any]:
    """The configuration as plain data (None values kept)."""
    return dataclasses.asdict(cfg)


def _strip_none(d: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out[k] = _strip_none(v)
        elif v is not None:
            out[k] = v
    return out


def dump_toml(cfg: Any) -> str:
    """TOML text of ``cfg``. Unset optional values (None) are written as comments."""
    import tomli_w

    text = tomli_w.dumps(_strip_none(to_dict(cfg)))
    # name the optional keys so a user sees they exist
    lines: list[str] = []
    section: list[str] = []
    none_keys = _none_keys(to_dict(cfg))
    for line in text.splitlines():
        lines.append(line)
        if line.startswith("[") and line.endswith("]"):
            section = line.strip("[]").split(".")
            for key in none_keys.get(tuple(section), []):
                lines.append(f"# {key} = (unset)")
    for key in none_keys.get((), []):
        lines.insert(0, f"# {key} = (unset)")
    return "\n".join(lines) + "\n"


def _none_keys(d: dict[str, Any], prefix: tuple[str, ...] = ()) -> dict[tuple[str, ...], list[str]]:
    out: dict[tuple[str, ...], list[str]] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_none_keys(v, prefix + (k,)))
        elif v is None:
            out.setdefault(prefix, []).append(k)
    return out


def update(cfg: Any, values: dict[str, Any], where: str = "") -> Any:
    """A copy of dataclass ``cfg`` with ``values`` (nested dicts) applied, types checked."""
    hints = get_type_hints(type(cfg))
    changes: dict[str, Any] = {}
    for key, value in values.items():
        name = f"{where}.{key}" if where else key
        if key not in hints:
            known = ", ".join(sorted(hints))
            raise ConfigError(f"unknown key '{name}' (known: {known})")
        current = getattr(cfg, key)
        if dataclasses.is_dataclass(current):
            if not isinstance(value, dict):
                raise ConfigError(f"'{name}' must be a table")
            changes[key] = update(current, value, name)
        else:
            changes[key] = _coerce(value, hints[key], name)
    return dataclasses.replace(cfg, **changes)


def _coerce(value: Any, hint: Any, name: str) -> Any:
    text = str(hint)
    if value is None:
        if "None" in text:
            return None
        raise ConfigError(f"'{name}' cannot be empty")
    if hint is bool or text.startswith("bool"):
        if isinstance(value, bool):
            return value
        raise ConfigError(f"'{name}' must be true or false, got {value!r}")
    if "float" in text and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if "int" in text and isinstance(value, int) and not isinstance(value, bool):
        return value
    if "str" in text and isinstance(value, str):
        return value
    if "tuple" in text and isinstance(value, (list, tuple)):
        kind = float if "float" in text else int if "int" in text else str
        try:
            return tuple(kind(v) for v in value)
        except (TypeError, ValueError):
            raise ConfigError(f"'{name}' must be a list of {kind.__name__}, got {value!r}") from None
    raise ConfigError(f"'{name}' has the wrong type: {value!r} (expected {text})")


def load_config(path: str | Path | None = None, base: Config | None = None) -> Config:
    """Defaults, overridden by the TOML file at ``path`` when given."""
    cfg = base or Config()
    if path is None:
        return cfg
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError("configuration file not found", path=str(p)) from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"not valid TOML: {err}", path=str(p)) from None
    try:
        return update(cfg, data)
    except ConfigError as err:
        raise ConfigError(err.message, path=str(p)) from None
