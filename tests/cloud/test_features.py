"""Tests of indoormap.cloud.features: SIFT/ORB detection and ratio + mutual matching."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from indoormap.cloud.features import Keypoints, detect, match
from indoormap.config import FeatureConfig

REDWOOD = Path(__file__).resolve().parents[2] / "../shared/data/rgbd/redwood_livingroom"
CFG = FeatureConfig()


def _textured(seed: int, h: int = 480, w: int = 640) -> np.ndarray:
    """A named synthetic scene, "poster wall": blurred noise at three scales under random
    filled rectangles and circles, uint8 RGB."""
    rng = np.random.default_rng(seed)
    img = np.zeros((h, w), np.float32)
    for sigma, amp in [(12, 60), (4, 40), (1.5, 25)]:
        img += amp * cv2.GaussianBlur(rng.standard_normal((h, w)).astype(np.float32), (0, 0), sigma)
    img += 128
    for _ in range(60):
        colour = float(rng.uniform(0, 255))
        x, y = (int(a) for a in rng.integers(0, [w, h]))
        if rng.random() < 0.5:
            cv2.rectangle(img, (x, y), (x + int(rng.integers(8, 60)), y + int(rng.integers(8, 60))),
                          colour, -1)
        else:
            cv2.circle(img, (x, y), int(rng.integers(4, 30)), colour, -1)
    gray = np.clip(img, 0, 255).astype(np.uint8)
    return np.dstack([gray, np.roll(gray, 1, axis=1), gray])


def _homography() -> np.ndarray:
    a = np.radians(6.0)
    c, s = 1.04 * np.cos(a), 1.04 * np.sin(a)
    return np.array([[c, -s, 25.0], [s, c, -12.0], [2e-5, -1e-5, 1.0]])


def _apply(H, uv):
    p = np.column_stack([uv, np.ones(len(uv))]) @ H.T
    return p[:, :2] / p[:, 2:]


@pytest.mark.parametrize("kind, tol_px", [("sift", 1.5), ("orb", 3.0)])
def test_matches_of_a_warped_image_are_geometrically_right(kind, tol_px):
    img = _textured(seed=3)
    H = _homography()
    warped = cv2.warpPerspective(img, H, (640, 480), flags=cv2.INTER_LINEAR)
    a, b = detect(img, CFG, kind), detect(warped, CFG, kind)
    assert a.kind == b.kind == kind and len(a) > 300 and len(b) > 300
    assert a.uv.dtype == np.float64 and a.uv.shape == (len(a), 2)
    assert a.desc.dtype == (np.float32 if kind == "sift" else np.uint8)
    assert a.desc.shape == (len(a), 128 if kind == "sift" else 32) and a.response.shape == (len(a),)
    m = match(a, b, CFG)
    assert m.dtype == np.int64 and m.shape[1] == 2 and len(m) > 100
    assert len(np.unique(m[:, 0])) == len(m) and len(np.unique(m[:, 1])) == len(m)
    err = np.linalg.norm(_apply(H, a.uv[m[:, 0]]) - b.uv[m[:, 1]], axis=1)
    assert (err < tol_px).mean() >= 0.9
    # the checks matter: without ratio test and mutual consistency, more matches are wrong
    loose = match(a, b, FeatureConfig(ratio=1.01, mutual=False))
    err_loose = np.linalg.norm(_apply(H, a.uv[loose[:, 0]]) - b.uv[loose[:, 1]], axis=1)
    assert len(loose) > len(m) and (err_loose < tol_px).mean() < (err < tol_px).mean()


@pytest.mark.parametrize("kind", ["sift", "orb"])
def test_matching_agrees_with_brute_force(kind):
    img = _textured(seed=4)
    a = detect(img, CFG, kind)
    b = detect(cv2.warpPerspective(img, _homography(), (640, 480)), CFG, kind)
    bf = cv2.BFMatcher(cv2.NORM_L2 if kind == "sift" else cv2.NORM_HAMMING)
    fwd, back = bf.knnMatch(a.desc, b.desc, k=2), bf.match(b.desc, a.desc)
    ref = {(f[0].queryIdx, f[0].trainIdx) for f in fwd
           if f[0].distance < CFG.ratio * f[1].distance
           and back[f[0].trainIdx].trainIdx == f[0].queryIdx}
    got = set(map(tuple, match(a, b, CFG).tolist()))
    assert len(got ^ ref) <= max(1, len(ref) // 200)  # float rounding at the ratio threshold


def _synthetic(desc, kind="sift"):
    desc = np.asarray(desc, np.float32 if kind == "sift" else np.uint8)
    n = len(desc)
    return Keypoints(np.zeros((n, 2)), desc, np.ones(n), kind)


def test_mutual_consistency_removes_asymmetric_matches():
    e = np.eye(4, dtype=np.float32) * 100
    b = _synthetic([e[0], e[1], e[2]])
    # a0 and a1 both have b0 as nearest (clear ratio); b0's nearest is a0
    a = _synthetic([e[0] + [1, 0, 0, 0], e[0] + [0, 0, 0, 5], e[2] + [0, 0, 0, 2]])
    m_mutual = match(a, b, FeatureConfig(mutual=True))
    m_all = match(a, b, FeatureConfig(mutual=False))
    assert m_mutual.tolist() == [[0, 0], [2, 2]]
    assert m_all.tolist() == [[0, 0], [1, 0], [2, 2]]
    # ORB: the same with bit strings (Hamming distances 1 and 3 to b0, 128 to the others)
    zeros, ones = np.zeros(32, np.uint8), np.full(32, 255, np.uint8)
    half = np.r_[np.zeros(16, np.uint8), np.full(16, 255, np.uint8)]
    a1, a2 = zeros.copy(), zeros.copy()
    a1[0], a2[0] = 1, 7
    ob = _synthetic([zeros, ones, half], "orb")
    oa = _synthetic([a1, a2], "orb")
    assert match(oa, ob, FeatureConfig(mutual=True)).tolist() == [[0, 0]]
    assert match(oa, ob, FeatureConfig(mutual=False)).tolist() == [[0, 0], [1, 0]]


def test_ratio_test_rejects_ambiguous_matches():
    e = np.eye(3, dtype=np.float32) * 100
    b = _synthetic([e[0], e[1], e[2]])
    a = _synthetic([(e[0] + e[1]) / 2 + [0, 0, 1], e[2] + [0, 0, 3]])  # a0 halfway between b0, b1
    assert match(a, b, CFG).tolist() == [[1, 2]]
    assert match(a, b, FeatureConfig(ratio=1.01)).tolist() == [[0, 0], [1, 2]]


@pytest.mark.parametrize("kind, dim, dtype", [("sift", 128, np.float32), ("orb", 32, np.uint8)])
def test_empty_images_and_too_few_keypoints(kind, dim, dtype):
    flat = np.full((240, 320), 90, np.uint8)
    empty = detect(flat, CFG, kind)
    assert len(empty) == 0 and empty.desc.shape == (0, dim) and empty.desc.dtype == dtype
    assert empty.uv.shape == (0, 2)
    full = detect(_textured(seed=5, h=240, w=320), CFG, kind)
    assert len(full) > 10
    assert match(empty, full, CFG).shape == (0, 2) and match(full, empty, CFG).shape == (0, 2)
    one = Keypoints(full.uv[:1], full.desc[:1], full.response[:1], kind)
    assert match(one, full, CFG).shape == (0, 2) and match(full, one, CFG).shape == (0, 2)


def test_kind_mask_and_bad_input():
    img = _textured(seed=6)
    cfg = FeatureConfig(kind="orb", max_keypoints=300)
    kp = detect(img, cfg)
    assert kp.kind == "orb" and 0 < len(kp) <= 300
    mask = np.zeros((480, 640), bool)
    mask[:, :320] = True
    left = detect(img, CFG, "sift", mask=mask)
    assert len(left) > 50 and left.uv[:, 0].max() < 320
    rgb, gray = detect(img, CFG, "sift"), detect(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY), CFG, "sift")
    assert np.array_equal(rgb.uv, gray.uv) and len(rgb) == CFG.max_keypoints  # never more
    for bad in ("auto", "surf"):
        with pytest.raises(ValueError, match="sift, orb"):
            detect(img, CFG, bad)
    with pytest.raises(ValueError, match="uint8"):
        detect(img.astype(np.float32), CFG)
    with pytest.raises(ValueError, match="cannot match"):
        match(kp, left, CFG)


@pytest.mark.skipif(not (REDWOOD / "color/00000.jpg").exists(), reason="Redwood frames absent")
def test_redwood_consecutive_frames_match():
    imgs = [cv2.imread(str(REDWOOD / f"color/{i:05d}.jpg")) for i in (0, 1)]
    for kind in ("sift", "orb"):
        a, b = (detect(cv2.cvtColor(im, cv2.COLOR_BGR2RGB), CFG, kind) for im in imgs)
        m = match(a, b, CFG)
        shift = np.linalg.norm(a.uv[m[:, 0]] - b.uv[m[:, 1]], axis=1)
        assert len(m) > 200 and np.median(shift) < 10.0  # 33 ms apart: small image motion


def test_sift_positions_are_in_the_pixel_centre_convention():
    """OpenCV's SIFT reports blobs 0.25 px right of and below their centre; detect() corrects
    it, at full size and on a resized image alike."""
    h, w = 240, 320
    v, u = np.mgrid[0:h, 0:w]
    rng = np.random.default_rng(3)
    img = np.full((h, w), 128.0)
    pts = rng.uniform((20, 20), (w - 20, h - 20), size=(40, 2))
    for (cx, cy), s, sign in zip(pts, rng.uniform(2, 4, 40), rng.choice([-1, 1], 40)):
        img += sign * 90 * np.exp(-((u - cx) ** 2 + (v - cy) ** 2) / (2 * s * s))
    img = np.clip(img, 0, 255).astype(np.uint8)
    for scale in (1.0, 0.75):
        kp = detect(img, FeatureConfig(detect_scale=scale), kind="sift")
        d = np.linalg.norm(kp.uv[:, None] - pts[None], axis=2)
        near = d.min(axis=1) < 1.5
        assert near.sum() >= 30
        off = kp.uv[near] - pts[d[near].argmin(axis=1)]
        assert np.all(np.abs(np.median(off, axis=0)) < 0.08 / scale), (scale, np.median(off, axis=0))
