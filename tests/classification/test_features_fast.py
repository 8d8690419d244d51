"""The faster crop features equal straightforward references (np.quantile, numpy's any(), the
LBP shifted into an int64 code bit by bit) on small random crops."""

import numpy as np
import pytest

from p2ag.classification import features as F


def _ref_box(mask):
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    return int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1


def _ref_lbp(g, me):
    c = g[1:-1, 1:-1]
    code = np.zeros(c.shape, np.int64)
    hh, ww = g.shape
    for b, (dy, dx) in enumerate(F._LBP_OFFSETS):
        code |= (g[1 + dy: hh - 1 + dy, 1 + dx: ww - 1 + dx] >= c).astype(np.int64) << b
    inner = me[1:-1, 1:-1]
    return np.bincount(F._LBP_UNIFORM[code[inner]], minlength=F.LBP_BINS) / max(int(inner.sum()), 1)


def _blob(rng, h, w):
    yy, xx = np.mgrid[:h, :w]
    cy, cx, r = rng.uniform(0, h), rng.uniform(0, w), rng.uniform(2, max(h, w) / 2)
    return (yy - cy) ** 2 + (xx - cx) ** 2 < r * r


@pytest.mark.parametrize("n", [1, 2, 3, 7, 50, 333])
def test_quantiles_equal_numpy(n):
    rng = np.random.default_rng(n)
    x = rng.normal(size=(n, 4))
    for qs in (F.QUANTILES, (0.25, 0.5, 0.75, 0.9), (0.5, 0.75, 0.9), (0.0, 1.0)):
        np.testing.assert_allclose(F._quantiles(x, qs), np.quantile(x, qs, axis=0), rtol=1e-12, atol=0)
        np.testing.assert_allclose(F._quantiles(x[:, 0], qs), np.quantile(x[:, 0], qs), rtol=1e-12, atol=0)
    ties = np.repeat(rng.integers(0, 3, size=(n, 1)).astype(float), 2, axis=1)
    np.testing.assert_allclose(F._quantiles(ties, F.QUANTILES), np.quantile(ties, F.QUANTILES, axis=0), rtol=1e-12)


def test_box_from_mask_equals_any():
    rng = np.random.default_rng(0)
    for k in range(30):
        m = _blob(rng, 40, 57) if k % 5 else np.zeros((40, 57), bool)
        if k % 7 == 3:
            m = rng.random((40, 57)) < 0.01
        assert F._box_from_mask(m) == _ref_box(m)
        assert F._box_from_mask(np.asfortranarray(m)) == _ref_box(m)  # a non-contiguous view takes the copy path


def test_texture_lbp_equals_bitwise_reference():
    rng = np.random.default_rng(1)
    for _ in range(10):
        crop = rng.integers(0, 256, size=(F.TEXTURE_CROP, F.TEXTURE_CROP, 3), dtype=np.uint8)
        mask = _blob(rng, F.TEXTURE_CROP, F.TEXTURE_CROP)
        out = F.texture_features(crop, mask)
        me = F.cv2.erode(mask.astype(np.uint8), F._ERODE).astype(bool)
        if me.sum() < 10:
            me = mask
        if me.sum() == 0:
            assert not out.any()
            continue
        g = F.cv2.cvtColor(crop, F.cv2.COLOR_RGB2GRAY).astype(np.float32)
        np.testing.assert_allclose(out[: F.LBP_BINS], _ref_lbp(g, me).astype(np.float32), rtol=1e-6)
        mag = np.hypot(F.cv2.Sobel(g, F.cv2.CV_32F, 1, 0, ksize=3), F.cv2.Sobel(g, F.cv2.CV_32F, 0, 1, ksize=3))[me] / 255.0
        np.testing.assert_allclose(out[F.LBP_BINS + 4: F.LBP_BINS + 8], np.quantile(mag.astype(np.float64), (0.25, 0.5, 0.75, 0.9)),
                                   rtol=1e-6)
        hsv = F.cv2.cvtColor(crop, F.cv2.COLOR_RGB2HSV)[me].astype(np.float64) / 255.0
        dark_pale = np.array([(hsv[:, 2] < 0.35).mean(), (hsv[:, 1] < 0.35).mean()], np.float32)
        np.testing.assert_array_equal(out[F.LBP_BINS + 11: F.LBP_BINS + 13], dark_pale)


def test_colour_quantiles_equal_numpy_quantile():
    rng = np.random.default_rng(2)
    crop = rng.integers(0, 256, size=(F.COLOUR_CROP, F.COLOUR_CROP, 3), dtype=np.uint8)
    mask = _blob(rng, F.COLOUR_CROP, F.COLOUR_CROP) | (rng.random((F.COLOUR_CROP, F.COLOUR_CROP)) < 0.3)
    out = F.colour_features(crop, mask)
    hsv = F.cv2.cvtColor(crop, F.cv2.COLOR_RGB2HSV)[mask].astype(np.float64)
    lab = F.cv2.cvtColor(crop, F.cv2.COLOR_RGB2LAB)[mask].astype(np.float64) / 255.0
    hue_shift = ((hsv[:, 0] + 30.0) % 180.0) / 180.0
    q = np.quantile(np.stack([hue_shift, lab[:, 0], lab[:, 1], lab[:, 2]], axis=1), F.QUANTILES, axis=0).T.reshape(-1)
    start = F.HUE_BINS + F.SAT_BINS + F.VAL_BINS + 6 + 2
    np.testing.assert_allclose(out[start: start + q.size], q.astype(np.float32), rtol=1e-6)


def test_mask_bbox_reads_bool_masks_in_place():
    from p2ag.geometry.moments import mask_bbox

    rng = np.random.default_rng(3)
    full = np.zeros((5, 30, 40), bool)
    for k in range(4):
        full[k] = _blob(rng, 30, 40)
    for m in list(full) + [full[0][:, ::2], full[1].astype(np.uint8) * 255, full[2].T]:
        ref = _ref_box(np.asarray(m) != 0)
        want = np.zeros(4, np.float32) if ref is None else np.array(ref, np.float32)
        assert np.array_equal(mask_bbox(m), want)
