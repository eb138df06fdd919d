"""Pinhole cameras with Brown-Conrady distortion, presets, camera files, Kinect v1 depth noise.

Conventions: pixel coordinates ``u`` right, ``v`` down, the centre of the top-left pixel at (0, 0);
camera frame x right, y down, z forward (optical axis), metres. Distortion coefficients are
OpenCV's ``(k1, k2, p1, p2, k3)`` acting on normalised coordinates ``(x/z, y/z)``.

Presets (:data:`PRESETS`, :func:`camera_preset`):

- ``kinect-v1``: the nominal Kinect / PrimeSense 640x480 camera fx = fy = 525, cx = 319.5,
  cy = 239.5, no distortion (the values the TUM RGB-D page gives for its registered depth
  images, and Open3D's ``PrimeSenseDefault``).
- ``tum-fr1``, ``tum-fr2``, ``tum-fr3``: the colour-camera intrinsics published by the TUM RGB-D
  benchmark, page "File Formats", section "Intrinsic Camera Calibration of the Kinect"
  (https://vision.in.tum.de/data/datasets/rgbd-dataset/file_formats#intrinsic_camera_calibration_of_the_kinect),
  fr1/rgb 517.3 516.5 318.6 255.3 d = 0.2624 -0.9531 -0.0054 0.0026 1.1633,
  fr2/rgb 520.9 521.0 325.1 249.7 d = 0.2312 -0.7849 -0.0033 -0.0001 0.9172,
  fr3/rgb 535.4 539.2 320.1 247.6 without distortion (fr3 images are already undistorted).
  The 4-digit values of that page are used as published (ORB-SLAM's ``TUM1.yaml``/``TUM2.yaml``
  carry the same numbers to 6 decimals, e.g. fx = 517.306408).

Rigs (:class:`Rig`, :func:`rig`, :func:`read_rig`): the colour camera, and for depth images not
registered to it the depth (IR) camera with the relative orientation ``X_color = R X_depth + t``
(Khoshelham, dos Santos & Vosselman, slides 6-9: estimated by stereo calibration or space
resection), read from a ``"depth"`` object in the camera file.

Depth noise (:class:`KinectNoise`): the theoretical random error of Kinect v1 depth,
Khoshelham & Elberink (2012), "Accuracy and resolution of Kinect depth data for indoor mapping
applications", Sensors 12(2):1437-1454, eq. sigma_Z = (m / (f b)) Z^2 sigma_d', and the weights of
Khoshelham, dos Santos & Vosselman (weighted RGB-D registration),
w = 1 / (sigma_Z(Z_{i,j-1})^2 + sigma_Z(Z_{i,j})^2). See :class:`KinectNoise` for the constants and
how far each is confirmed. The disparity-to-depth conversion Z = 1 / (c0 + c1 d) lives in the
cloud input module, not here; its c1 is this module's ``m / (f b)``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import FormatError, InputError

DISTORTION_NAMES = ("k1", "k2", "p1", "p2", "k3")
_NEWTON_ITERATIONS = 30
_NEWTON_TOL = 1e-13


@dataclass(frozen=True)
class Camera:
    """A pinhole camera: image size (pixels), focal lengths and principal point (pixels),
    distortion ``(k1, k2, p1, p2, k3)`` (zeros when none) and a name."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    name: str = "custom"

    def __post_init__(self):
        d = tuple(float(x) for x in self.distortion)
        if len(d) > 5:
            raise InputError(f"camera {self.name!r}: at most 5 distortion coefficients "
                             f"(k1, k2, p1, p2, k3), got {len(d)}")
        object.__setattr__(self, "distortion", d + (0.0,) * (5 - len(d)))
        for key in ("width", "height", "fx", "fy"):
            value = getattr(self, key)
            if not (np.isfinite(value) and value > 0):
                raise InputError(f"camera {self.name!r}: {key} must be positive, got {value}")

    @property
    def K(self) -> np.ndarray:
        """The 3x3 calibration matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def has_distortion(self) -> bool:
        return any(c != 0.0 for c in self.distortion)

    def backproject(self, u, v, z) -> np.ndarray:
        """Pixels ``u``, ``v`` (N,) with depths ``z`` (N,, metres along the optical axis) to
        points (N, 3) in the camera frame. The pixels are undistorted first when the camera has
        distortion. Rows whose ``z`` is not finite or ``<= 0`` (missing depth), or whose pixel is
        not finite, are all NaN (not filtered), so that row i always belongs to pixel i."""
        u, v, z = (np.asarray(a, dtype=float).ravel() for a in (u, v, z))
        if not (u.shape == v.shape == z.shape):
            raise ValueError(f"u, v, z must have the same length, got {u.size}, {v.size}, {z.size}")
        xn, yn = self._normalised(np.column_stack([u, v]))
        z = np.where(np.isfinite(z) & (z > 0) & np.isfinite(xn) & np.isfinite(yn), z, np.nan)
        return np.column_stack([xn * z, yn * z, z])

    def project(self, points) -> np.ndarray:
        """Points (N, 3) in the camera frame (metres) to pixels (N, 2), distortion applied.
        Points with ``z <= 0`` (behind the camera) or not finite give NaN rows."""
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        z = np.where(np.isfinite(p[:, 2]) & (p[:, 2] > 0), p[:, 2], np.nan)
        xd, yd = _distort(p[:, 0] / z, p[:, 1] / z, self.distortion)
        return np.column_stack([self.fx * xd + self.cx, self.fy * yd + self.cy])

    def undistort_points(self, uv) -> np.ndarray:
        """Distorted pixels (N, 2) to the pixels (N, 2) an ideal pinhole camera with the same
        K would see (Newton iterations on the distortion model; exact to ~1e-9 px inside the
        image). Without distortion the input is returned as floats."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        xn, yn = self._normalised(uv)
        return np.column_stack([self.fx * xn + self.cx, self.fy * yn + self.cy])

    def scaled(self, width: int, height: int) -> "Camera":
        """The same camera for images resized to ``width`` x ``height``: focal lengths scale
        with the size, the principal point keeps its place on the sensor under the pixel-centre
        convention (c' = (c + 0.5) s - 0.5); the distortion (on normalised coordinates) is kept."""
        sx, sy = width / self.width, height / self.height
        return replace(self, width=int(width), height=int(height), fx=self.fx * sx,
                       fy=self.fy * sy, cx=(self.cx + 0.5) * sx - 0.5,
                       cy=(self.cy + 0.5) * sy - 0.5)

    def _normalised(self, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (N, 2) to undistorted normalised coordinates (x/z, y/z)."""
        xd = (uv[:, 0] - self.cx) / self.fx
        yd = (uv[:, 1] - self.cy) / self.fy
        if not self.has_distortion:
            return xd, yd
        return _undistort(xd, yd, self.distortion)


def _distort(x, y, d):
    """Brown-Conrady distortion of normalised coordinates (OpenCV's model)."""
    k1, k2, p1, p2, k3 = d
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    return (x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y)


def _undistort(xd, yd, d):
    """Invert :func:`_distort` by Newton's method (analytic 2x2 Jacobian), vectorised."""
    k1, k2, p1, p2, k3 = d
    x, y = xd.copy(), yd.copy()
    for _ in range(_NEWTON_ITERATIONS):
        fx_, fy_ = _distort(x, y, d)
        ex, ey = fx_ - xd, fy_ - yd
        if np.nanmax(np.abs(np.concatenate([ex, ey])), initial=0.0) < _NEWTON_TOL:
            break
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        dradial = k1 + 2.0 * k2 * r2 + 3.0 * k3 * r2 * r2  # d radial / d r2
        j11 = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x
        j22 = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x
        j12 = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
        det = j11 * j22 - j12 * j12
        x = x - (j22 * ex - j12 * ey) / det
        y = y - (j11 * ey - j12 * ex) / det
    return x, y


PRESETS: dict[str, Camera] = {
    "kinect-v1": Camera(640, 480, 525.0, 525.0, 319.5, 239.5, name="kinect-v1"),
    "tum-fr1": Camera(640, 480, 517.3, 516.5, 318.6, 255.3,
                      (0.2624, -0.9531, -0.0054, 0.0026, 1.1633), name="tum-fr1"),
    "tum-fr2": Camera(640, 480, 520.9, 521.0, 325.1, 249.7,
                      (0.2312, -0.7849, -0.0033, -0.0001, 0.9172), name="tum-fr2"),
    "tum-fr3": Camera(640, 480, 535.4, 539.2, 320.1, 247.6, name="tum-fr3"),
}


def camera_preset(name: str) -> Camera:
    """The preset camera ``name`` (one of :data:`PRESETS`); anything else is an InputError."""
    try:
        return PRESETS[name]
    except KeyError:
        raise InputError(f"unknown camera {name!r}; presets: {', '.join(PRESETS)}, "
                         f"or a camera JSON file") from None


def camera(spec) -> Camera:
    """A :class:`Camera` from a preset name, a JSON file path, or a Camera (returned as is)."""
    if isinstance(spec, Camera):
        return spec
    if str(spec) in PRESETS:
        return PRESETS[str(spec)]
    if Path(spec).is_file():
        return read_camera(spec)
    raise InputError(f"camera {str(spec)!r} is neither a preset ({', '.join(PRESETS)}) "
                     f"nor an existing file")


def read_camera(path) -> Camera:
    """Read a camera JSON file: Open3D's PinholeCameraIntrinsic (``width``, ``height``,
    ``intrinsic_matrix``: 9 numbers in column-major order) or the simple form
    ``{"fx", "fy", "cx", "cy", "width", "height", "distortion": [k1, k2, p1, p2, k3]}``
    (``distortion`` optional, 4 or 5 numbers). A missing key or a non-positive value is a
    one-line InputError naming the file and the key. A ``"depth"`` object (the depth camera of an
    unregistered rig, see :func:`read_rig`) is ignored here: this is the colour camera."""
    path = Path(path)
    return _camera_from(_load_json(path), path, path.name)


def _camera_from(data: dict, path: Path, name: str, prefix: str = "") -> Camera:
    """The camera described by the keys of ``data``; ``prefix`` (e.g. ``"depth."``) names the
    object in error messages."""
    size = {key: _positive(data, key, path, integer=True, label=prefix + key)
            for key in ("width", "height")}
    if "intrinsic_matrix" in data:
        values = _open3d_intrinsics(data["intrinsic_matrix"], path, prefix + "intrinsic_matrix")
    else:
        values = {key: _positive(data, key, path, label=prefix + key)
                  for key in ("fx", "fy", "cx", "cy")}
    distortion = _distortion(data.get("distortion", ()), path, prefix + "distortion")
    return Camera(distortion=distortion, name=name, **size, **values)


def _load_json(path: Path) -> dict:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"cannot read the camera file: {exc.strerror or exc}", path=path) from None
    try:
        data = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FormatError(f"not a JSON camera file ({exc})", path=path) from None
    if not isinstance(data, dict):
        raise FormatError("a camera file must hold a JSON object", path=path)
    return data


def _number(value, key: str, path: Path) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{key!r} must be a finite number, got {value!r}", path=path,
                         where=f"key {key!r}")
    return float(value)


def _positive(data: dict, key: str, path: Path, integer: bool = False,
              label: str | None = None):
    label = key if label is None else label
    if key not in data:
        raise InputError(f"missing key {label!r}", path=path, where=f"key {label!r}")
    value = _number(data[key], label, path)
    if value <= 0 or (integer and value != int(value)):
        kind = "a positive integer" if integer else "positive"
        raise InputError(f"{label!r} must be {kind}, got {data[key]!r}", path=path,
                         where=f"key {label!r}")
    return int(value) if integer else value


def _open3d_intrinsics(matrix, path: Path, key: str = "intrinsic_matrix") -> dict:
    """fx, fy, cx, cy from Open3D's column-major 9-list; a row-major matrix is refused."""
    if not isinstance(matrix, list) or len(matrix) != 9:
        raise InputError(f"{key!r} must be a list of 9 numbers", path=path, where=f"key {key!r}")
    K = np.array([_number(v, key, path) for v in matrix]).reshape(3, 3).T  # column-major
    if K[2, 0] != 0 or K[2, 1] != 0 or K[2, 2] != 1:
        raise InputError(f"{key!r} is not a calibration matrix in Open3D's column-major order "
                         f"(last row {K[2].tolist()}, expected [0, 0, 1])", path=path,
                         where=f"key {key!r}")
    values = {"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2]}
    for name, value in values.items():
        if value <= 0:
            raise InputError(f"{key!r}: {name} must be positive, got {value}", path=path,
                             where=f"key {key!r}")
    return {name: float(v) for name, v in values.items()}


def _distortion(values, path: Path, key: str = "distortion") -> tuple[float, ...]:
    if not isinstance(values, (list, tuple)) or len(values) not in (0, 4, 5):
        raise InputError(f"{key!r} must be a list of 4 or 5 numbers (k1, k2, p1, p2[, k3])",
                         path=path, where=f"key {key!r}")
    return tuple(_number(v, key, path) for v in values)


# --- RGB + depth rigs ------------------------------------------------------------------------

_IDENTITY9 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
#: Largest accepted deviation of a rig rotation from orthonormality (max |R^T R - I|, |det R - 1|):
#: calibration files print rotations to 4-6 decimals. An accepted rotation is replaced by the
#: nearest proper rotation (SVD), so that poses composed with it stay rigid.
ROTATION_TOL = 1e-3


@dataclass(frozen=True)
class Rig:
    """A colour camera and, for unregistered depth, the depth (IR) camera with the relative
    orientation between them: ``X_color = R X_depth + t`` (metres).

    ``depth=None`` is a registered rig: the depth image lies on the colour image's pixel grid
    (TUM, Redwood, Kinect SDK "registered" output); ``R`` and ``t`` are then meaningless and kept
    at the identity. ``R`` is given as a 3x3 nested sequence or 9 numbers in row-major order,
    stored as a 9-tuple of floats; :attr:`rotation`, :attr:`translation` and :attr:`T` are the
    numpy forms. The rotation must be orthonormal with det +1 (within :data:`ROTATION_TOL`)."""

    color: Camera
    depth: Camera | None = None
    R: tuple = _IDENTITY9
    t: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        R = np.asarray(self.R, dtype=float)
        t = np.asarray(self.t, dtype=float)
        if R.size != 9 or t.size != 3:
            raise InputError(f"rig: R must be 3x3 (or 9 numbers) and t 3 numbers, got "
                             f"{R.size} and {t.size}")
        if not (np.isfinite(R).all() and np.isfinite(t).all()):
            raise InputError("rig: R and t must be finite")
        problem = _rotation_problem(R.reshape(3, 3))
        if problem:
            raise InputError(f"rig: R is not a rotation ({problem})")
        U, _, Vt = np.linalg.svd(R.reshape(3, 3))
        R = U @ Vt
        object.__setattr__(self, "R", tuple(float(x) for x in R.ravel()))
        object.__setattr__(self, "t", tuple(float(x) for x in t.ravel()))

    @property
    def registered(self) -> bool:
        """True when the depth image is registered to the colour image (no depth camera)."""
        return self.depth is None

    @property
    def rotation(self) -> np.ndarray:
        """R (3, 3): depth-camera frame to colour-camera frame."""
        return np.array(self.R).reshape(3, 3)

    @property
    def translation(self) -> np.ndarray:
        """t (3,), metres: the depth camera's centre in the colour frame."""
        return np.array(self.t)

    @property
    def T(self) -> np.ndarray:
        """The 4x4 transform from the depth-camera frame to the colour-camera frame."""
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.rotation, self.translation
        return T

    @property
    def depth_camera(self) -> Camera:
        """The camera of the depth image: the depth camera, or the colour camera if registered."""
        return self.color if self.depth is None else self.depth


def _rotation_problem(R: np.ndarray) -> str:
    """Why ``R`` (3x3) is not a proper rotation, or "" when it is one within ROTATION_TOL."""
    ortho = float(np.abs(R.T @ R - np.eye(3)).max())
    det = float(np.linalg.det(R))
    if ortho > ROTATION_TOL:
        return f"max |R^T R - I| = {ortho:.3g} > {ROTATION_TOL:g}"
    if abs(det - 1.0) > ROTATION_TOL:
        return f"det R = {det:.6g}, expected +1"
    return ""


def rig(spec) -> Rig:
    """A :class:`Rig` from a Rig (returned as is), a Camera or preset name (registered rig of
    that camera), or a camera JSON file (see :func:`read_rig`)."""
    if isinstance(spec, Rig):
        return spec
    if isinstance(spec, Camera) or str(spec) in PRESETS:
        return Rig(camera(spec))
    if Path(spec).is_file():
        return read_rig(spec)
    raise InputError(f"camera {str(spec)!r} is neither a preset ({', '.join(PRESETS)}) "
                     f"nor an existing file")


def read_rig(path) -> Rig:
    """Read a camera JSON file as a rig. The colour camera is read as by :func:`read_camera`;
    without a ``"depth"`` key the rig is registered. A ``"depth"`` object
    ``{"width", "height", "fx", "fy", "cx", "cy", "rotation": [9 numbers, row-major],
    "translation": [3 numbers, metres], "distortion": [...] (optional)}`` (or Open3D's
    ``intrinsic_matrix`` instead of fx..cy) describes the depth camera and the relative
    orientation ``X_color = R X_depth + t``. Missing keys, non-finite numbers and a rotation that
    is not orthonormal with det +1 (within :data:`ROTATION_TOL`) are one-line InputErrors naming
    the file and the key."""
    path = Path(path)
    data = _load_json(path)
    color = _camera_from(data, path, path.name)
    if "depth" not in data:
        return Rig(color)
    part = data["depth"]
    if not isinstance(part, dict):
        raise InputError("'depth' must be a JSON object", path=path, where="key 'depth'")
    depth = _camera_from(part, path, f"{path.name}:depth", prefix="depth.")
    R = _numbers(part, "rotation", 9, path)
    t = _numbers(part, "translation", 3, path)
    problem = _rotation_problem(np.array(R).reshape(3, 3))
    if problem:
        raise InputError(f"'depth.rotation' is not a rotation matrix in row-major order "
                         f"({problem})", path=path, where="key 'depth.rotation'")
    return Rig(color, depth, R, t)


def _numbers(part: dict, key: str, n: int, path: Path) -> tuple[float, ...]:
    label = f"depth.{key}"
    if key not in part:
        raise InputError(f"missing key {label!r}", path=path, where=f"key {label!r}")
    values = part[key]
    if isinstance(values, list) and len(values) == 3 and n == 9 and all(
            isinstance(row, list) for row in values):
        values = [x for row in values for x in row]  # a nested 3x3 matrix
    if not isinstance(values, list) or len(values) != n:
        raise InputError(f"{label!r} must be a list of {n} numbers", path=path,
                         where=f"key {label!r}")
    return tuple(_number(v, label, path) for v in values)


# --- Kinect v1 depth noise -------------------------------------------------------------------

#: m / (f b) in 1/m per unit of normalised disparity: Khoshelham & Elberink's depth calibration
#: 1/Z = (m/(f b)) d' + (1/Zo + n/(f b)) gives |m/(f b)| = 2.85e-5 1/cm. Not read from the paper
#: itself (no full text in reach); confirmed indirectly: CAPE (Proenca & Gao 2018) uses
#: sigma_Z = 1.425e-6 Z^2 (mm) "according to Khoshelham and Elberink" = 2.85e-3 * 0.5, and the
#: OpenKinect fit 1/Z[cm] = -2.88e-5 d + 0.0314 has the same slope.
KINECT_V1_M_OVER_FB = 2.85e-3
#: sigma_d': standard deviation of the normalised disparity, 1/2 pixel (Khoshelham & Elberink's
#: assumption as far as it could be confirmed; gives sigma_Z = 3.6 cm at 5 m, the paper's
#: "about 4 cm at the maximum range").
KINECT_V1_SIGMA_D = 0.5
#: Nominal parts of m/(f b) (NOT confirmed from the paper): IR focal length ~580 px and
#: emitter-camera base ~7.5 cm (Konolige & Mihelich, ROS "Technical description of Kinect
#: calibration"), m = 1/8 (disparity in 1/8 px steps); 0.125 / (580 * 0.075) = 2.87e-3.
KINECT_V1_FOCAL_PX = 580.0
KINECT_V1_BASELINE_M = 0.075
KINECT_V1_M = 1.0 / 8.0


@dataclass(frozen=True)
class KinectNoise:
    """The random depth error of a Kinect-v1-class sensor, quadratic in depth.

    ``m_over_fb`` is m / (f b) in 1/m per normalised-disparity unit (for a sensor with its own
    depth calibration Z = 1/(c0 + c1 d), pass |c1|); ``sigma_d`` the disparity standard
    deviation in the same units."""

    m_over_fb: float = KINECT_V1_M_OVER_FB
    sigma_d: float = KINECT_V1_SIGMA_D
    name: str = field(default="kinect-v1", compare=False)

    def sigma_z(self, z) -> np.ndarray:
        """Standard deviation (m) of the depth at ``z`` (m), any shape; NaN where z <= 0 or not
        finite: sigma_Z = (m / (f b)) z^2 sigma_d."""
        z = np.asarray(z, dtype=float)
        z = np.where(np.isfinite(z) & (z > 0), z, np.nan)
        return abs(self.m_over_fb) * z * z * self.sigma_d

    def pair_weights(self, z1, z2) -> np.ndarray:
        """Weights (1/m^2) of 3-D point pairs with depths ``z1``, ``z2`` (m, broadcast):
        w = 1 / (sigma_Z(z1)^2 + sigma_Z(z2)^2); 0 where either depth is missing (z <= 0)."""
        var = self.sigma_z(z1) ** 2 + self.sigma_z(z2) ** 2
        return np.where(np.isfinite(var), 1.0 / np.where(np.isfinite(var), var, 1.0), 0.0)


KINECT_V1_NOISE = KinectNoise()


def sigma_z(z, m_over_fb: float = KINECT_V1_M_OVER_FB, sigma_d: float = KINECT_V1_SIGMA_D):
    """Kinect depth standard deviation (m) at depth ``z`` (m); see :meth:`KinectNoise.sigma_z`."""
    return KinectNoise(m_over_fb, sigma_d).sigma_z(z)


def pair_weights(z1, z2, m_over_fb: float = KINECT_V1_M_OVER_FB,
                 sigma_d: float = KINECT_V1_SIGMA_D):
    """Registration weights (1/m^2) of point pairs; see :meth:`KinectNoise.pair_weights`."""
    return KinectNoise(m_over_fb, sigma_d).pair_weights(z1, z2)
