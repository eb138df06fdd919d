"""Photometric keypoints (SIFT or ORB) and their matching by ratio test and mutual consistency.

Step 1 of the registration of consecutive RGB-D frames (issue 4; Khoshelham, dos Santos &
Vosselman, slide 4: keypoint extraction and matching in the RGB images). SIFT is the default, as
in the paper (which used SURF, patented and absent from OpenCV's main modules); ORB is the fast
alternative. Configuration: :class:`indoormap.config.FeatureConfig`.

Keypoint positions are the pixels of the image as given (distorted), centre of the top-left pixel
at (0, 0) (OpenCV's convention for keypoints). Detectors are created once per parameter set (and
thread) and reused.

Matching (:func:`match`) is exhaustive and exact: the full descriptor distance matrix gives each
keypoint of ``a`` its two nearest neighbours in ``b`` (Lowe's ratio test) and each keypoint of
``b`` its nearest neighbour in ``a`` (mutual consistency). For SIFT the squared L2 distances come
from one float32 matrix product, ``|a|^2 + |b|^2 - 2 a.b`` (BLAS); for ORB a numba kernel counts
the differing bits of the 256-bit descriptors (64-bit popcounts). On a 2-core machine, 1000 x 1000
descriptors: SIFT ~7 ms, ORB ~4 ms, against ~25 ms (SIFT) and ~11 ms (ORB) for OpenCV's
``BFMatcher.knnMatch`` in both directions, and ~32 ms for FLANN (approximate) in both directions.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass

import cv2
import numba
import numpy as np

from ..config import FeatureConfig

log = logging.getLogger(__name__)

KINDS = ("sift", "orb")
#: descriptor length (elements) and type of each kind, for empty results
_DESC = {"sift": (128, np.float32), "orb": (32, np.uint8)}
#: rows of ``a`` per block of the SIFT distance matrix (bounds the memory for many keypoints)
_BLOCK_ROWS = 2048

_local = threading.local()

#: OpenCV's SIFT reports keypoints 0.25 px right of and below where they are in the pixel-centre
#: convention (an artefact of its doubled first octave): measured on Gaussian blobs at known
#: sub-pixel positions (median offset +0.25 px in u and v, at any image scale). Left in, it reads
#: the depth a quarter pixel off the keypoint's ray and biases the rotation of every pair alike
#: (a pitch drift of 0.007-0.014 deg per pair on simulated loops).
SIFT_OFFSET_PX = 0.25


@dataclass
class Keypoints:
    """Keypoints of one image: ``uv`` (N, 2) float64 pixel positions (distorted image),
    ``desc`` (N, D) descriptors (float32 for SIFT, D = 128; uint8 for ORB, D = 32 bytes),
    ``response`` (N,) detector responses, ``kind`` "sift" or "orb"."""

    uv: np.ndarray
    desc: np.ndarray
    response: np.ndarray
    kind: str

    def __len__(self) -> int:
        return len(self.uv)

    @classmethod
    def empty(cls, kind: str) -> "Keypoints":
        """No keypoints of ``kind`` (descriptors of shape (0, D))."""
        dim, dtype = _DESC[_check_kind(kind)]
        return cls(np.zeros((0, 2)), np.zeros((0, dim), dtype), np.zeros(0), kind)


def _check_kind(kind: str) -> str:
    if kind not in KINDS:
        raise ValueError(f"feature kind must be one of {', '.join(KINDS)}, got {kind!r} "
                         f"('auto' is resolved by the caller)")
    return kind


def _detector(kind: str, cfg: FeatureConfig):
    """The OpenCV detector for ``kind`` and the parameters of ``cfg``, created once per thread."""
    if kind == "sift":
        key = ("sift", int(cfg.max_keypoints), float(cfg.sift_contrast))
    else:
        key = ("orb", int(cfg.max_keypoints), int(cfg.orb_fast_threshold))
    cache = getattr(_local, "detectors", None)
    if cache is None:
        cache = _local.detectors = {}
    det = cache.get(key)
    if det is None:
        if kind == "sift":
            det = cv2.SIFT_create(nfeatures=key[1], contrastThreshold=key[2])
        else:
            det = cv2.ORB_create(nfeatures=key[1], fastThreshold=key[2])
        cache[key] = det
        log.debug("created detector %s", key)
    return det


def _gray(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise ValueError(f"image must be uint8, got {image.dtype}")
    if image.ndim == 2:
        return image
    if image.ndim == 3 and image.shape[2] == 3:
        return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    if image.ndim == 3 and image.shape[2] == 1:
        return image[:, :, 0]
    raise ValueError(f"image must be gray (H, W) or RGB (H, W, 3), got shape {image.shape}")


def detect(image, cfg: FeatureConfig, kind: str | None = None, mask=None) -> Keypoints:
    """Keypoints and descriptors of ``image`` (uint8, gray or RGB).

    ``kind`` ("sift" | "orb") overrides ``cfg.kind``; anything else (including "auto", which the
    caller resolves) is a ValueError. ``mask`` (uint8 or bool, H x W; e.g. where the depth is
    valid) restricts the detection to its non-zero pixels. At most ``cfg.max_keypoints``
    keypoints, the strongest; SIFT with ``cfg.sift_contrast`` as contrast threshold, ORB with
    ``cfg.orb_fast_threshold`` as FAST threshold. No keypoint found is a valid empty result."""
    kind = _check_kind(cfg.kind if kind is None else kind)
    gray = _gray(image)
    if mask is not None:
        mask = np.asarray(mask)
        if mask.shape != gray.shape:
            raise ValueError(f"mask shape {mask.shape} differs from the image's {gray.shape}")
        mask = (mask != 0).astype(np.uint8)
    scale = float(cfg.detect_scale)
    if not 0.1 <= scale <= 1.0:
        raise ValueError(f"features.detect_scale must be in [0.1, 1], got {scale}")
    h0, w0 = gray.shape
    if scale < 1.0:
        size = (max(int(round(w0 * scale)), 1), max(int(round(h0 * scale)), 1))
        gray = cv2.resize(gray, size, interpolation=cv2.INTER_AREA)
        if mask is not None:
            mask = cv2.resize(mask, size, interpolation=cv2.INTER_NEAREST)
    keypoints, desc = _detector(kind, cfg).detectAndCompute(gray, mask)
    if desc is None or len(keypoints) == 0:
        return Keypoints.empty(kind)
    uv = np.array([k.pt for k in keypoints], dtype=np.float64).reshape(-1, 2)
    if kind == "sift":
        uv -= SIFT_OFFSET_PX
    if scale < 1.0:  # pixel centres: u = (u' + 0.5) / s - 0.5
        uv = (uv + 0.5) * np.array([w0 / size[0], h0 / size[1]]) - 0.5
    response = np.array([k.response for k in keypoints], dtype=np.float64)
    if len(uv) > cfg.max_keypoints:  # SIFT keeps the ties at its cut-off: 1001 of 1000
        keep = np.sort(np.argsort(-response, kind="stable")[:cfg.max_keypoints])
        uv, response, desc = uv[keep], response[keep], desc[keep]
    dim, dtype = _DESC[kind]
    return Keypoints(uv, np.ascontiguousarray(desc, dtype=dtype), response, kind)


def match(a: Keypoints, b: Keypoints, cfg: FeatureConfig) -> np.ndarray:
    """Matches (M, 2) of int indices into ``a`` and ``b``, in increasing order of the index in
    ``a``: Lowe's ratio test (nearest distance < ``cfg.ratio`` x second nearest, in ``b``) and,
    when ``cfg.mutual``, only pairs that are each other's nearest neighbour. L2 distances for
    SIFT, Hamming for ORB; exact (exhaustive). Fewer than 2 keypoints on either side: no match."""
    if a.kind != b.kind:
        raise ValueError(f"cannot match {a.kind} keypoints with {b.kind} keypoints")
    if len(a) < 2 or len(b) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    if a.kind == "sift":
        best, d1, d2, back = _nearest_l2(a.desc, b.desc)
    else:
        best, d1, d2, back = _nearest_hamming(a.desc, b.desc)
    keep = d1 < cfg.ratio * d2
    if cfg.mutual:
        keep &= back[best] == np.arange(len(a))
    idx = np.flatnonzero(keep)
    return np.column_stack([idx, best[idx]]).astype(np.int64)


def _nearest_l2(a: np.ndarray, b: np.ndarray):
    """For each row of ``a``: its nearest and second-nearest L2 distance to the rows of ``b``
    and the index of the nearest; for each row of ``b`` the index of its nearest row of ``a``."""
    a = np.ascontiguousarray(a, dtype=np.float32)
    b = np.ascontiguousarray(b, dtype=np.float32)
    nb = len(b)
    bb = np.einsum("ij,ij->i", b, b)
    best = np.empty(len(a), np.int64)
    d1 = np.empty(len(a), np.float32)
    d2 = np.empty(len(a), np.float32)
    col_d = np.full(nb, np.inf, np.float32)
    col_i = np.zeros(nb, np.int64)
    for s in range(0, len(a), _BLOCK_ROWS):
        ab = a[s:s + _BLOCK_ROWS]
        D = ab @ b.T  # squared distances, built in place
        D *= -2.0
        D += np.einsum("ij,ij->i", ab, ab)[:, None]
        D += bb[None, :]
        rows = np.arange(len(ab))
        j = D.argmin(axis=1)
        dj = D[rows, j]
        i_col = D.argmin(axis=0)
        dcol = D[i_col, np.arange(nb)]
        better = dcol < col_d
        col_d[better], col_i[better] = dcol[better], i_col[better] + s
        D[rows, j] = np.inf
        best[s:s + len(ab)], d1[s:s + len(ab)], d2[s:s + len(ab)] = j, dj, D.min(axis=1)
    # float32 cancellation can leave tiny negatives; distances, not squares, for the ratio
    return (best, np.sqrt(np.maximum(d1, 0.0)), np.sqrt(np.maximum(d2, 0.0)), col_i)


def _nearest_hamming(a: np.ndarray, b: np.ndarray):
    """As :func:`_nearest_l2` with Hamming distances of uint8 bit-string descriptors."""
    a = np.ascontiguousarray(a, dtype=np.uint8)
    b = np.ascontiguousarray(b, dtype=np.uint8)
    pad = (-a.shape[1]) % 8
    if pad:
        a = np.pad(a, ((0, 0), (0, pad)))
        b = np.pad(b, ((0, 0), (0, pad)))
    best, d1, d2, back = _hamming_kernel(a.view(np.uint64), b.view(np.uint64))
    return best, d1.astype(np.float64), d2.astype(np.float64), back


@numba.njit(cache=True, nogil=True)
def _hamming_kernel(a, b):
    na, nb, words = a.shape[0], b.shape[0], a.shape[1]
    big = 1 << 30
    best = np.empty(na, np.int64)
    d1 = np.empty(na, np.int64)
    d2 = np.empty(na, np.int64)
    col_d = np.full(nb, big, np.int64)
    col_i = np.zeros(nb, np.int64)
    for i in range(na):
        b1, b2, bj = big, big, 0
        for j in range(nb):
            s = 0
            for k in range(words):
                x = a[i, k] ^ b[j, k]  # SWAR popcount of 64 bits
                x = x - ((x >> np.uint64(1)) & np.uint64(0x5555555555555555))
                x = (x & np.uint64(0x3333333333333333)) + (
                    (x >> np.uint64(2)) & np.uint64(0x3333333333333333))
                x = (x + (x >> np.uint64(4))) & np.uint64(0x0F0F0F0F0F0F0F0F)
                s += np.int64((x * np.uint64(0x0101010101010101)) >> np.uint64(56))
            if s < b1:
                b2, b1, bj = b1, s, j
            elif s < b2:
                b2 = s
            if s < col_d[j]:
                col_d[j], col_i[j] = s, i
        best[i], d1[i], d2[i] = bj, b1, b2
    return best, d1, d2, col_i
