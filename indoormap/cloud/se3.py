"""SE(3) helpers of the RGB-D pipeline: exponential, logarithm, inverse, pose errors, TUM rows.

Conventions: a pose or relative transform is a 4x4 homogeneous matrix ``T = [[R, t], [0, 1]]``;
``T_ij`` maps points of frame j into frame i, ``X_i = R X_j + t`` (``docs/formats.md``,
``indoormap cloud``). Twists ``xi = (wx, wy, wz, tx, ty, tz)`` put the rotation FIRST (radians,
then metres), the order of Open3D's pose-graph information matrices, and perturb on the LEFT:
``T = exp(xi) T0``, so a twist is expressed in the frame the transform maps into (frame i).
:func:`exp` is the full SE(3) exponential (translation part ``V(w) t``, not just ``t``); to first
order, which is all a covariance sees, the two agree.

Every function takes one item or a batch: a twist (6,) or (N, 6), a transform (4, 4) or
(N, 4, 4), a rotation (3, 3) or (N, 3, 3); the result has the matching leading shape.

TUM rows: ``tx ty tz qx qy qz qw`` (the pose file format of ``docs/formats.md``: quaternion of the
body-to-world rotation, scalar last), written with ``qw >= 0`` (q and -q are the same rotation).
:func:`write_tum` reuses the project's atomic fixed-point writer
(:mod:`indoormap.imu.fastio`, also behind ``indoormap imu``'s ``trajectory.tum``);
:func:`read_tum` reads any TUM trajectory file (the project had no reader of its own).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import FormatError, InputError

__all__ = ["hat", "vee", "exp", "log", "invert", "compose", "rotation_angle", "pose_error",
           "to_tum_row", "from_tum_row", "read_tum", "write_tum"]

#: Below this angle (rad) the series expansions of the cancelling SE(3) coefficients are used
#: (their next terms are below 1e-17 there).
_SMALL_ANGLE = 1e-2


def hat(w) -> np.ndarray:
    """The skew-symmetric matrix ``[w]x`` (3, 3) of ``w`` (3,), or (N, 3, 3) of (N, 3):
    ``hat(w) @ v == cross(w, v)``."""
    w = np.asarray(w, dtype=float)
    out = np.zeros(w.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -w[..., 2], w[..., 1]
    out[..., 1, 0], out[..., 1, 2] = w[..., 2], -w[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -w[..., 1], w[..., 0]
    return out


def vee(W) -> np.ndarray:
    """The vector (3,) (or (N, 3)) of a skew-symmetric matrix; inverse of :func:`hat`."""
    W = np.asarray(W, dtype=float)
    return np.stack([W[..., 2, 1], W[..., 0, 2], W[..., 1, 0]], axis=-1)


def _coefficients(theta: np.ndarray):
    """sin(q)/q, (1 - cos q)/q^2 = 2 sin^2(q/2)/q^2 and (q - sin q)/q^3, accurate for all q
    (the last by its Taylor series below ``_SMALL_ANGLE``)."""
    zero = theta == 0
    t = np.where(zero, 1.0, theta)
    t2 = theta * theta
    a = np.where(zero, 1.0, np.sin(t) / t)
    b = np.where(zero, 0.5, 2.0 * (np.sin(0.5 * t) / t) ** 2)
    c = np.where(theta < _SMALL_ANGLE, 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0,
                 (t - np.sin(t)) / (t * t * t))
    return a, b, c


def exp(xi) -> np.ndarray:
    """The SE(3) exponential of twists ``xi = (wx, wy, wz, tx, ty, tz)`` (6,) or (N, 6):
    4x4 transforms ``[[R, V t], [0, 1]]`` with ``R = exp([w]x)`` (Rodrigues) and
    ``V = I + (1 - cos q)/q^2 [w]x + (q - sin q)/q^3 [w]x^2``, q = |w| (rad)."""
    xi = np.asarray(xi, dtype=float)
    if xi.shape[-1] != 6:
        raise ValueError(f"a twist has 6 components (rotation first), got shape {xi.shape}")
    w, v = xi[..., :3], xi[..., 3:]
    theta = np.linalg.norm(w, axis=-1)
    a, b, c = (x[..., None, None] for x in _coefficients(theta))
    W = hat(w)
    W2 = W @ W
    eye = np.eye(3)
    out = np.zeros(xi.shape[:-1] + (4, 4))
    out[..., :3, :3] = eye + a * W + b * W2
    out[..., :3, 3] = np.einsum("...ij,...j->...i", eye + b * W + c * W2, v)
    out[..., 3, 3] = 1.0
    return out


def log(T) -> np.ndarray:
    """The twist (6,) or (N, 6) of transforms (4, 4) or (N, 4, 4); inverse of :func:`exp` for
    rotation angles below pi (at exactly pi the axis sign is arbitrary). The rotation vector comes
    from scipy's ``Rotation.as_rotvec`` (stable near 0 and pi), the translation part is
    ``V^-1 t`` with ``V^-1 = I - [w]x / 2 + (1 - a / (2 b)) / q^2 [w]x^2``."""
    T = np.asarray(T, dtype=float)
    R, t = T[..., :3, :3], T[..., :3, 3]
    w = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec().reshape(R.shape[:-2] + (3,))
    theta = np.linalg.norm(w, axis=-1)
    a, b, _ = _coefficients(theta)
    small = theta < _SMALL_ANGLE
    q2 = np.where(small, 1.0, theta * theta)
    t2 = theta * theta
    d = np.where(small, 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0, (1.0 - a / (2.0 * b)) / q2)
    W = hat(w)
    Vinv = np.eye(3) - 0.5 * W + d[..., None, None] * (W @ W)
    return np.concatenate([w, np.einsum("...ij,...j->...i", Vinv, t)], axis=-1)


def invert(T) -> np.ndarray:
    """The inverse ``[[R^T, -R^T t], [0, 1]]`` of rigid transforms (4, 4) or (N, 4, 4)."""
    T = np.asarray(T, dtype=float)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    out = np.zeros_like(T)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def compose(*transforms) -> np.ndarray:
    """The product ``T1 @ T2 @ ...`` of transforms (each (4, 4) or (N, 4, 4), broadcast):
    ``compose(T_ij, T_jk) = T_ik``."""
    if not transforms:
        return np.eye(4)
    out = np.asarray(transforms[0], dtype=float)
    for T in transforms[1:]:
        out = out @ np.asarray(T, dtype=float)
    return out


def rotation_angle(R) -> np.ndarray | float:
    """The rotation angle (rad, in [0, pi]) of rotation matrices (3, 3) or (N, 3, 3) (a 4x4
    transform's rotation part is used). ``atan2(|vee(R - R^T)| / 2, (trace R - 1) / 2)``: accurate
    near 0 (where ``arccos`` of the trace loses half the digits) and near pi."""
    R = np.asarray(R, dtype=float)
    if R.shape[-2:] == (4, 4):
        R = R[..., :3, :3]
    s = 0.5 * np.linalg.norm(vee(R - np.swapaxes(R, -1, -2)), axis=-1)
    c = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    angle = np.arctan2(s, c)
    return float(angle) if np.ndim(angle) == 0 else angle


def pose_error(T_a, T_b):
    """Distance (m) and angle (rad) of ``inv(T_a) @ T_b``: how far pose ``T_b`` is from ``T_a``,
    seen from ``T_a`` (the relative pose error of the TUM benchmark). Floats for single transforms,
    arrays (N,) for batches."""
    E = compose(invert(T_a), T_b)
    dist = np.linalg.norm(E[..., :3, 3], axis=-1)
    return (float(dist) if np.ndim(dist) == 0 else dist), rotation_angle(E)


def to_tum_row(T) -> np.ndarray:
    """A transform (4, 4) to the TUM row ``tx ty tz qx qy qz qw`` (7,) (batch: (N, 4, 4) to
    (N, 7)); the quaternion (scalar last) has ``qw >= 0``."""
    T = np.asarray(T, dtype=float)
    q = Rotation.from_matrix(T[..., :3, :3].reshape(-1, 3, 3)).as_quat()
    q = np.where(q[:, 3:4] < 0, -q, q).reshape(T.shape[:-2] + (4,))
    return np.concatenate([T[..., :3, 3], q], axis=-1)


def from_tum_row(row) -> np.ndarray:
    """A TUM row ``tx ty tz qx qy qz qw`` (7,) (or (N, 7)) to the transform (4, 4) (or
    (N, 4, 4)); the quaternion is normalised (a zero quaternion is a ValueError)."""
    row = np.asarray(row, dtype=float)
    if row.shape[-1] != 7:
        raise ValueError(f"a TUM row has 7 values (tx ty tz qx qy qz qw), got shape {row.shape}")
    q = row[..., 3:].reshape(-1, 4)
    if np.any(~(np.linalg.norm(q, axis=1) > 0)):
        raise ValueError("a TUM row has a zero (or non-finite) quaternion")
    out = np.zeros(row.shape[:-1] + (4, 4))
    out[..., :3, :3] = Rotation.from_quat(q).as_matrix().reshape(row.shape[:-1] + (3, 3))
    out[..., :3, 3] = row[..., :3]
    out[..., 3, 3] = 1.0
    return out


def read_tum(path) -> tuple[np.ndarray, np.ndarray]:
    """Read a TUM trajectory file: stamps (N,) in s and poses (N, 4, 4). Lines
    ``t tx ty tz qx qy qz qw`` separated by spaces (or commas), ``#`` comments and blank lines
    skipped. A line with another number of values, a non-number or a zero quaternion is a
    one-line :class:`~indoormap.errors.FormatError` naming the file and the line."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = getattr(exc, "strerror", None) or exc
        raise InputError(f"cannot read the trajectory file: {reason}", path=path) from None
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.split("#", 1)[0].replace(",", " ").strip()
        if not line:
            continue
        fields = line.split()
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise FormatError(f"not a TUM trajectory line (numbers expected): {line[:60]!r}",
                              path=path, where=f"line {number}") from None
        if len(values) != 8 or not np.all(np.isfinite(values)):
            raise FormatError(f"a TUM trajectory line holds 8 finite numbers "
                              f"(t tx ty tz qx qy qz qw), got {len(values)}: {line[:60]!r}",
                              path=path, where=f"line {number}")
        if not np.linalg.norm(values[4:]) > 0:
            raise FormatError("zero quaternion", path=path, where=f"line {number}")
        rows.append(values)
    data = np.array(rows, dtype=float).reshape(-1, 8)
    return data[:, 0], from_tum_row(data[:, 1:]).reshape(-1, 4, 4)


def write_tum(path, stamps, poses, comment: str = "") -> Path:
    """Write a TUM trajectory file atomically: the header line
    ``# t tx ty tz qx qy qz qw (camera-to-reference)`` (plus ``; comment``), then one line per
    pose, stamps with 6 decimals, translations 6 (micrometres), quaternions 9. Returns ``path``."""
    from ..imu.fastio import format_columns, write_text_atomic

    stamps = np.asarray(stamps, dtype=float).ravel()
    poses = np.asarray(poses, dtype=float).reshape(-1, 4, 4)
    if stamps.size != poses.shape[0]:
        raise ValueError(f"{stamps.size} stamps for {poses.shape[0]} poses")
    rows = to_tum_row(poses).reshape(-1, 7)
    header = "# t tx ty tz qx qy qz qw (camera-to-reference)" + (f"; {comment}" if comment else "")
    body = format_columns([stamps, rows[:, :3], rows[:, 3:]], [6, 6, 9])
    return write_text_atomic(path, header + "\n", body)
