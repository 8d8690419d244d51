"""Crop features for ripeness classification.

Every fruit becomes one fixed-length feature vector, computed from the image and its instance
mask (or, when there is no mask, its box):

1. **The crop.**  The mask's tight box (or the given box) is made square about its centre
   (side = the longer edge), cut out of the image (parts outside the image count as
   background), every pixel outside the mask is set to the neutral grey
   :data:`BACKGROUND` (128, 128, 128), and the square is resized to ``size x size`` with
   ``cv2.INTER_AREA``.  A box without a mask uses the ellipse inscribed in the box as its mask
   (a tomato is round; the corners of a box are background).  An empty mask falls back to the
   box; an empty box gives an all-grey crop (and so a valid, if uninformative, feature vector).
2. **Feature sets.**

   - ``raw16`` / ``raw24`` / ``raw32``: the paper's raw downsized pixels: the ``size x size x 3``
     RGB crop, flattened (row-major, RGB interleaved) and divided by 255;
   - ``colour``: colour statistics of the pixels inside the mask of a 32 x 32 crop: an 18-bin
     hue histogram, 8-bin saturation and value histograms (each normalised to sum 1), the mean
     and standard deviation of L, a, b (OpenCV 8-bit Lab, divided by 255), and the cosine and
     sine of the saturation-weighted mean hue, the 10/25/50/75/90 % quantiles of hue (shifted so
     that red is one run), L, a and b, and a 6 x 6 histogram of (a, b) over 0.25..0.75 (98 numbers);
   - ``colour_texture``: ``colour`` plus texture statistics of a 64 x 64 crop inside the mask
     eroded by 2 px (damage shows as wrinkles, cracks and spots, not as a colour): a 10-bin
     histogram of uniform 8-neighbour local binary patterns, mean / std / quantiles of the Sobel
     gradient magnitude and of the absolute Laplacian, the share of dark (V < 0.35) and of pale
     (S < 0.35) pixels, the standard deviations of L, a, b and the mean absolute step of a along
     the rows (125 numbers);
   - ``chroma_texture``: light-strength invariant chromaticity plus the texture statistics: per pixel
     of the 32 x 32 crop's mask, in linear RGB, ``log(R/G)`` and ``log(B/G)`` (each + 0.002 first;
     scaling the light scales R, G and B alike, so these do not change), their mean, standard
     deviation and 10/25/50/75/90 % quantiles, their 6 x 4 joint histogram (log(R/G) over -1.5..3,
     log(B/G) over -3..1), the r and g chromaticities' (R/(R+G+B), G/(R+G+B)) mean and standard
     deviation, and an 18-bin hue histogram in which each pixel counts by its saturation (a
     near-grey pixel, whose hue is noise, counts for little); then the ``colour_texture`` texture
     statistics of the 64 x 64 crop (73 + 27 = 100 numbers).  With a per-image white balance
     (below) the ratios are relative to the scene's own light (the foliage and background), and a
     per-channel light change cancels out of them exactly;
   - ``colour_chroma_texture``: ``colour_texture`` plus the 73 chromaticity numbers (198);
   - ``colour_foliage_texture``: ``colour_texture`` plus the fruit's colour relative to the photo's own
     foliage (every greenhouse has leaves): per pixel of the 32 x 32 crop's mask, in linear RGB,
     ``log(R/G) - log(Rf/Gf)`` and ``log(B/G) - log(Bf/Gf)``, where ``(Rf, Gf, Bf)`` is the foliage's
     colour in the same (white-balanced) image, the ``leaf`` estimate of :func:`p2ag.colour.estimate_light`
     (the median of the mid-bright pixels outside every fruit; :func:`foliage_reference`); their mean,
     10/25/50/75/90 % quantiles and a 6 x 4 joint histogram (relative log(R/G) over -1.5..3, relative
     log(B/G) over -2.5..1.5): 36 numbers between the colour and the texture statistics (161).  A photo
     with too few usable pixels outside the fruit takes the typical Laboro foliage
     (:data:`p2ag.colour.CANONICAL_LIGHT` ``leaf``) as its reference.  The fruit-to-leaf ratios change
     little from one light to another, even under a narrow-band LED light that no per-channel white
     balance undoes;
   - ``colour_foliage_core_texture``: ``colour_foliage_texture`` plus the 36 foliage-relative statistics once
     more, over the crop's *core* only: the pixels of the 32 x 32 crop's mask whose
     distance to the mask's edge is at least :data:`CORE_SHARE` of the largest such distance (for a round
     fruit, the concentric disc of 0.6 its radius: about a third of its area; :func:`core_mask`).  A
     box crop's inscribed ellipse holds, at its rim, whatever the box caught besides the fruit (stems,
     leaves, a neighbouring fruit); a fruit's centre is its own colour, so the core statistics let the
     model weigh the centre over the rim (197 numbers).  A core of fewer than :data:`CORE_MIN_PIXELS`
     pixels is the whole mask;
   - ``colour_shoulder_texture``: ``colour_texture`` plus the colour of the fruit's *shoulders*: the pixels
     of the 64 x 64 crop's mask in the top :data:`SHOULDER_BAND` of the mask's rows (a tomato hangs stem up
     and the robot's camera keeps the base's z up in the image, so the top of the mask is the part round
     the calyx, the last to colour): the band's share of the mask, the shares of its pixels of
     yellow-to-green hue (OpenCV H 22..89) and of orange hue (12..21), the 10/25/50/75/90 % quantiles of
     its shifted hue (as in ``colour``), the mean and standard deviation of its L, a, b, and the band's
     median a and shifted hue minus the whole mask's (16 numbers after the 125: 141).  A fruit 85 %
     coloured seen from its coloured side is red in the middle and yellow-green at the top; a fully
     ripe one is red there too.  An empty band gives zeros.

3. **White balance (optional, per image).**  A model may name a white balance of
   :data:`p2ag.colour.WHITE_BALANCES`: before any crop is cut, the whole image is corrected for
   its scene light, estimated from the pixels outside every fruit of the image (the instance
   masks, or the boxes of mask-less fruit), so that the colour features read the fruit's colour
   relative to its surroundings and hold under another light (:func:`balanced_image`).
"""

from __future__ import annotations

import math
import re
from contextlib import contextmanager
from typing import Iterator

import cv2
import numpy as np
from scipy import ndimage

from p2ag.colour import GRID_STRIDE, WHITE_BALANCES, white_balance
from p2ag.types import Instances, PixelColourSample

BACKGROUND = 128
"""Grey level given to pixels outside the mask."""

COLOUR_CROP = 32
HUE_BINS, SAT_BINS, VAL_BINS = 18, 8, 8
QUANTILES = (0.1, 0.25, 0.5, 0.75, 0.9)
AB_BINS = 6
COLOUR_DIM = HUE_BINS + SAT_BINS + VAL_BINS + 6 + 2 + 4 * len(QUANTILES) + AB_BINS * AB_BINS

TEXTURE_CROP = 64
LBP_BINS = 10
TEXTURE_DIM = LBP_BINS + 17
COLOUR_TEXTURE_DIM = COLOUR_DIM + TEXTURE_DIM

CHROMA_EPS = 0.002  # added to linear R, G, B before the log ratios (a black pixel gives 0, not -inf)
RG_RANGE, BG_RANGE = (-1.5, 3.0), (-3.0, 1.0)
RG_BINS, BG_BINS = 6, 4
CHROMA_DIM = 2 * (2 + len(QUANTILES)) + RG_BINS * BG_BINS + 4 + HUE_BINS
CHROMA_TEXTURE_DIM = CHROMA_DIM + TEXTURE_DIM
COLOUR_CHROMA_TEXTURE_DIM = COLOUR_DIM + CHROMA_DIM + TEXTURE_DIM
REL_RG_RANGE, REL_BG_RANGE = (-1.5, 3.0), (-2.5, 1.5)
FOLIAGE_DIM = 2 * (1 + len(QUANTILES)) + RG_BINS * BG_BINS
COLOUR_FOLIAGE_TEXTURE_DIM = COLOUR_DIM + FOLIAGE_DIM + TEXTURE_DIM

CORE_SHARE = 0.4  # core: mask pixels at least this share of the largest distance from the mask's edge
CORE_MIN_PIXELS = 6
COLOUR_FOLIAGE_CORE_TEXTURE_DIM = COLOUR_FOLIAGE_TEXTURE_DIM + FOLIAGE_DIM

SHOULDER_BAND = 0.3  # share of the mask's rows, from its top, that make the shoulder band
SHOULDER_GREEN_HUE = (22, 90)  # OpenCV hue: yellow to green (not yet coloured)
SHOULDER_ORANGE_HUE = (12, 22)  # OpenCV hue: orange (the colour just behind the front)
SHOULDER_DIM = 3 + len(QUANTILES) + 6 + 2
COLOURED_HUE = 22  # OpenCV hue: below it red to orange (coloured), as SHOULDER_GREEN_HUE's start
COLOURED_HUE_WRAP = 165  # and above it, the reds past magenta (hue wraps at 180)
#: pixels of each classified mask the pipeline keeps (with whether each is red) for the map's surface colour
COLOUR_SAMPLE_PX = 400
#: Pixels of OpenCV hue from this up to COLOURED_HUE_WRAP (green past the yellow-green of a tomato's shoulders,
#: cyan, blue, purple) or of saturation under SKIN_MIN_SATURATION (highlights, grey) are not the fruit's skin:
#: the calyx's sepals (hue 46-54 on simulated fruit, where a ripening fruit's green skin reads 22-35) and leaves
#: at the mask's rim (:func:`skin_pixels`).
SKIN_MAX_HUE = 40
SKIN_MIN_SATURATION = 60
#: a skin pixel is dark (a rotten patch, a bruise) when its HSV value is under this share of the 90th percentile
#: of the mask's skin values (the lit skin): a rotten simulated fruit's brown patches keep 0.3-0.4 of the skin's
#: value, a shading's fall towards the rim of a lit sphere stays above it over most of the mask
DARK_VALUE_SHARE = 0.4
#: fewer skin pixels than this in the sample: no dark share
DARK_MIN_SKIN_PX = 10
COLOUR_SHOULDER_TEXTURE_DIM = COLOUR_TEXTURE_DIM + SHOULDER_DIM

FEATURE_SETS = ("raw16", "raw24", "raw32", "colour", "colour_texture", "chroma_texture", "colour_chroma_texture",
                "colour_foliage_texture", "colour_foliage_core_texture", "colour_shoulder_texture")
FOLIAGE_SETS = ("colour_foliage_texture", "colour_foliage_core_texture")
"""The feature sets that read the photo's foliage (:func:`foliage_reference`)."""


def feature_dim(feature_set: str) -> int:
    """Length of one feature vector of ``feature_set``."""
    if feature_set == "colour":
        return COLOUR_DIM
    if feature_set == "colour_texture":
        return COLOUR_TEXTURE_DIM
    if feature_set == "chroma_texture":
        return CHROMA_TEXTURE_DIM
    if feature_set == "colour_chroma_texture":
        return COLOUR_CHROMA_TEXTURE_DIM
    if feature_set == "colour_foliage_texture":
        return COLOUR_FOLIAGE_TEXTURE_DIM
    if feature_set == "colour_foliage_core_texture":
        return COLOUR_FOLIAGE_CORE_TEXTURE_DIM
    if feature_set == "colour_shoulder_texture":
        return COLOUR_SHOULDER_TEXTURE_DIM
    m = re.fullmatch(r"raw(\d+)", feature_set)
    if m and 4 <= int(m.group(1)) <= 64:
        return int(m.group(1)) ** 2 * 3
    raise ValueError(f"unknown feature set {feature_set!r}; known: {', '.join(FEATURE_SETS)}")


def _raw_size(feature_set: str) -> int:
    feature_dim(feature_set)
    return int(feature_set[3:])


def _box_from_mask(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """The mask's tight box (x1, y1, x2, y2), x2/y2 exclusive, or None for an empty mask."""
    m = np.asarray(mask)
    m = m.view(np.uint8) if m.dtype == np.bool_ and m.flags.c_contiguous else np.ascontiguousarray(m != 0, np.uint8)
    x, y, w, h = cv2.boundingRect(m)  # one pass in C; numpy's any() over the columns of a full frame is slow
    if w == 0 or h == 0:
        return None
    return x, y, x + w, y + h


def _quantiles(x: np.ndarray, qs: tuple[float, ...]) -> np.ndarray:
    """``np.quantile(x, qs, axis=0)`` (the default ``linear`` method) for finite ``x`` (n, ...) with
    n >= 1: one sort and numpy's own interpolation formula, the indices worked out in Python,
    without np.quantile's per-call overhead (which costs more than the work on a crop's pixels)."""
    s = np.sort(x, axis=0)
    n = s.shape[0]
    lo, hi, t = [], [], []
    for q in qs:
        v = n * q + (1.0 + q * -1.0) - 1.0  # numpy's virtual index for alpha = beta = 1
        f = math.floor(v)
        lo.append(min(max(f, 0), n - 1))
        hi.append(min(max(f + 1, 0), n - 1))
        t.append(v - f)
    a, b = s[lo], s[hi]
    tt = np.array(t).reshape((-1,) + (1,) * (s.ndim - 1))
    d = b - a
    return np.where(tt >= 0.5, b - d * (1.0 - tt), a + d * tt)


def masked_crop(
    rgb: np.ndarray,
    mask: np.ndarray | None = None,
    box: np.ndarray | None = None,
    size: int = 16,
    background: int = BACKGROUND,
) -> tuple[np.ndarray, np.ndarray]:
    """The square masked crop of one fruit, resized: (uint8 (size, size, 3), bool (size, size)).

    ``mask`` is bool (H, W) (or None); ``box`` is xyxy with exclusive x2/y2 (used when the mask is
    None or empty).  The returned mask marks the crop pixels that are fruit (more than half
    covered after resizing).
    """
    h, w = rgb.shape[:2]
    mbox = _box_from_mask(mask) if mask is not None else None
    use_mask = mbox is not None
    if use_mask:
        x1, y1, x2, y2 = mbox
    elif box is not None:
        bx = np.asarray(box, dtype=np.float64).reshape(4)
        if not np.all(np.isfinite(bx)):
            bx = np.zeros(4)
        x1, y1 = int(np.floor(bx[0])), int(np.floor(bx[1]))
        x2, y2 = int(np.ceil(bx[2])), int(np.ceil(bx[3]))
    else:
        x1 = y1 = x2 = y2 = 0
    bw, bh = x2 - x1, y2 - y1
    # clip against the image: a box wholly outside it is empty
    if bw <= 0 or bh <= 0 or x2 <= 0 or y2 <= 0 or x1 >= w or y1 >= h:
        return np.full((size, size, 3), background, np.uint8), np.zeros((size, size), bool)

    side = max(bw, bh)
    sx1 = x1 + (bw - side) // 2
    sy1 = y1 + (bh - side) // 2
    patch = np.full((side, side, 3), background, np.uint8)
    pmask = np.zeros((side, side), np.uint8)
    # intersection of the square with the image
    ix1, iy1, ix2, iy2 = max(sx1, 0), max(sy1, 0), min(sx1 + side, w), min(sy1 + side, h)
    if use_mask:
        pmask[iy1 - sy1 : iy2 - sy1, ix1 - sx1 : ix2 - sx1] = mask[iy1:iy2, ix1:ix2]
    else:
        ell = np.zeros((side, side), np.uint8)
        cx, cy = (x1 - sx1) + bw / 2.0 - 0.5, (y1 - sy1) + bh / 2.0 - 0.5
        cv2.ellipse(ell, (int(round(cx)), int(round(cy))), (max(int(round(bw / 2.0)), 1), max(int(round(bh / 2.0)), 1)), 0, 0, 360, 1, -1)
        inside = np.zeros((side, side), np.uint8)
        inside[iy1 - sy1 : iy2 - sy1, ix1 - sx1 : ix2 - sx1] = 1
        pmask = ell & inside
    square = np.full((side, side, 3), background, np.uint8)
    square[iy1 - sy1 : iy2 - sy1, ix1 - sx1 : ix2 - sx1] = rgb[iy1:iy2, ix1:ix2]
    pmask = np.ascontiguousarray(pmask, np.uint8)
    cv2.copyTo(square, pmask, patch)  # the fruit's pixels over the grey (numpy's masked copy is slow)
    if side == size:
        return patch, pmask.astype(bool)
    interp = cv2.INTER_AREA if side > size else cv2.INTER_LINEAR
    crop = cv2.resize(patch, (size, size), interpolation=interp)
    cmask = cv2.resize(pmask.astype(np.float32), (size, size), interpolation=interp) > 0.5
    return crop, cmask


def raw_features(crop: np.ndarray) -> np.ndarray:
    """The paper's features: the crop's pixels, flattened, in [0, 1] (float32)."""
    return (np.asarray(crop, np.float32) / 255.0).reshape(-1)


def colour_features(crop: np.ndarray, crop_mask: np.ndarray) -> np.ndarray:
    """Colour statistics of the fruit pixels of a crop (float32, :data:`COLOUR_DIM` numbers)."""
    m = np.asarray(crop_mask, bool)
    out = np.zeros(COLOUR_DIM, np.float32)
    if not m.any():
        return out
    crop = np.ascontiguousarray(crop, np.uint8)
    hsv = cv2.cvtColor(crop, cv2.COLOR_RGB2HSV)[m].astype(np.float64)
    lab = cv2.cvtColor(crop, cv2.COLOR_RGB2LAB)[m].astype(np.float64) / 255.0
    n = hsv.shape[0]
    hh = np.bincount(np.minimum((hsv[:, 0] * HUE_BINS / 180.0).astype(int), HUE_BINS - 1), minlength=HUE_BINS) / n
    sh = np.bincount(np.minimum((hsv[:, 1] * SAT_BINS / 256.0).astype(int), SAT_BINS - 1), minlength=SAT_BINS) / n
    vh = np.bincount(np.minimum((hsv[:, 2] * VAL_BINS / 256.0).astype(int), VAL_BINS - 1), minlength=VAL_BINS) / n
    ang = hsv[:, 0] * (2.0 * np.pi / 180.0)
    wgt = hsv[:, 1] / 255.0
    sw = wgt.sum()
    if sw > 0:
        c, s = float((np.cos(ang) * wgt).sum() / sw), float((np.sin(ang) * wgt).sum() / sw)
    else:
        c = s = 0.0
    # quantiles: hue shifted so that red is one run (green 60 deg -> 90/180), and L, a, b
    hue_shift = ((hsv[:, 0] + 30.0) % 180.0) / 180.0
    q = _quantiles(np.stack([hue_shift, lab[:, 0], lab[:, 1], lab[:, 2]], axis=1), QUANTILES).T.reshape(-1)
    # coarse a-b histogram over the part of the plane that fruit colours use (a, b in 0.25..0.75)
    ai = np.clip(((lab[:, 1] - 0.25) * 2 * AB_BINS).astype(int), 0, AB_BINS - 1)
    bi = np.clip(((lab[:, 2] - 0.25) * 2 * AB_BINS).astype(int), 0, AB_BINS - 1)
    ab = np.bincount(ai * AB_BINS + bi, minlength=AB_BINS * AB_BINS) / n
    out[:] = np.concatenate([hh, sh, vh, lab.mean(0), lab.std(0), [c, s], q, ab])
    return out


_LINEAR = None


def _linear_table() -> np.ndarray:
    global _LINEAR
    if _LINEAR is None:
        c = np.arange(256, dtype=np.float64) / 255.0
        _LINEAR = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return _LINEAR


def chroma_features(crop: np.ndarray, crop_mask: np.ndarray) -> np.ndarray:
    """Chromaticity of the fruit pixels of a crop (float32, :data:`CHROMA_DIM` numbers; see the
    module docs): log ratios in linear RGB, their joint histogram, r/g chromaticities, and a
    saturation-weighted hue histogram."""
    m = np.asarray(crop_mask, bool)
    out = np.zeros(CHROMA_DIM, np.float32)
    if not m.any():
        return out
    crop = np.ascontiguousarray(crop, np.uint8)
    px = crop[m]
    lin = _linear_table()[px] + CHROMA_EPS
    lrg = np.log(lin[:, 0] / lin[:, 1])
    lbg = np.log(lin[:, 2] / lin[:, 1])
    n = px.shape[0]
    ratios = np.stack([lrg, lbg], axis=1)
    q = _quantiles(ratios, QUANTILES).T.reshape(-1)
    ri = np.clip(((lrg - RG_RANGE[0]) / (RG_RANGE[1] - RG_RANGE[0]) * RG_BINS).astype(int), 0, RG_BINS - 1)
    bi = np.clip(((lbg - BG_RANGE[0]) / (BG_RANGE[1] - BG_RANGE[0]) * BG_BINS).astype(int), 0, BG_BINS - 1)
    joint = np.bincount(ri * BG_BINS + bi, minlength=RG_BINS * BG_BINS) / n
    rg = lin[:, :2] / lin.sum(axis=1, keepdims=True)
    hsv = cv2.cvtColor(px.reshape(1, -1, 3), cv2.COLOR_RGB2HSV).reshape(-1, 3).astype(np.float64)
    hbin = np.minimum((hsv[:, 0] * HUE_BINS / 180.0).astype(int), HUE_BINS - 1)
    hue_w = np.bincount(hbin, weights=hsv[:, 1] / 255.0, minlength=HUE_BINS) / n
    out[:] = np.concatenate([ratios.mean(0), ratios.std(0), q, joint, rg.mean(0), rg.std(0), hue_w])
    return out


def foliage_features(crop: np.ndarray, crop_mask: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """The fruit pixels' colour relative to the foliage (float32, :data:`FOLIAGE_DIM` numbers; see the
    module docs): ``reference`` is the foliage's (log(R/G), log(B/G)) in linear RGB
    (:func:`foliage_reference`)."""
    m = np.asarray(crop_mask, bool)
    out = np.zeros(FOLIAGE_DIM, np.float32)
    if not m.any():
        return out
    lin = _linear_table()[np.ascontiguousarray(crop, np.uint8)[m]] + CHROMA_EPS
    rel = np.log(lin[:, [0, 2]] / lin[:, 1:2]) - np.asarray(reference, np.float64).reshape(1, 2)
    q = _quantiles(rel, QUANTILES).T.reshape(-1)
    ri = np.clip(((rel[:, 0] - REL_RG_RANGE[0]) / (REL_RG_RANGE[1] - REL_RG_RANGE[0]) * RG_BINS).astype(int), 0, RG_BINS - 1)
    bi = np.clip(((rel[:, 1] - REL_BG_RANGE[0]) / (REL_BG_RANGE[1] - REL_BG_RANGE[0]) * BG_BINS).astype(int), 0, BG_BINS - 1)
    joint = np.bincount(ri * BG_BINS + bi, minlength=RG_BINS * BG_BINS) / rel.shape[0]
    out[:] = np.concatenate([rel.mean(0), q, joint])
    return out


def foliage_reference(rgb: np.ndarray, masks: list[np.ndarray | None] | np.ndarray, boxes: np.ndarray | None = None) -> np.ndarray:
    """The foliage's colour in ``rgb`` as (log(R/G), log(B/G)) in linear RGB (float64 (2,)): the ``leaf``
    estimate of :func:`p2ag.colour.estimate_light` outside every fruit (``masks``, or ``boxes`` where a
    mask is missing); the typical Laboro foliage (``CANONICAL_LIGHT["leaf"]``) when too few pixels are usable."""
    from p2ag.colour import CANONICAL_LIGHT, estimate_light

    est = estimate_light(rgb, "leaf", fruit_region(rgb.shape[:2], masks, boxes, stride=GRID_STRIDE))
    if est is None:
        est = np.asarray(CANONICAL_LIGHT["leaf"], np.float64)
    return np.log(np.array([est[0] / est[1], est[2] / est[1]], np.float64))


def core_mask(crop_mask: np.ndarray, share: float = CORE_SHARE) -> np.ndarray:
    """bool: the core of a crop's mask, the pixels whose (Euclidean) distance to the nearest pixel outside
    the mask (or outside the crop) is at least ``share`` times the largest; the mask itself when that
    core has fewer than :data:`CORE_MIN_PIXELS` pixels (a tiny or empty mask)."""
    m = np.asarray(crop_mask, bool)
    if not m.any():
        return m
    # the crop's border counts as outside; scipy's exact transform, not OpenCV's DIST_MASK_PRECISE, whose
    # float32 distances vary by ~1e-6 from run to run and so flip pixels at the threshold (found by the
    # batch-equals-run test)
    dist = ndimage.distance_transform_edt(np.pad(m, 1))[1:-1, 1:-1]
    core = m & (dist >= share * float(dist.max()))
    return core if int(np.count_nonzero(core)) >= CORE_MIN_PIXELS else m


def coloured_pixel_share(rgb: np.ndarray, mask: np.ndarray, box: np.ndarray | None = None) -> float | None:
    """The share of a mask's pixels whose colour is red to orange: OpenCV hue below
    :data:`COLOURED_HUE` or above :data:`COLOURED_HUE_WRAP` (the ripening colour; yellow to green,
    from 22 up, is not yet coloured, as :data:`SHOULDER_GREEN_HUE`), on the mask's box only; None for an
    empty mask. A check beside the classifier, not a feature of it: a fruit whose visible skin is mostly
    green is not ripe whatever its crop's features say (the pick gate's ``min_coloured_px_share``).
    ``box``: the mask's xyxy box (x2/y2 exclusive) when known, which spares a search of the whole frame."""
    out = coloured_pixels(rgb, mask, box, max_sample=0)
    return None if out is None else out[0]


def coloured_pixels(rgb: np.ndarray, mask: np.ndarray, box: np.ndarray | None = None,
                    max_sample: int = COLOUR_SAMPLE_PX) -> tuple[float, PixelColourSample | None] | None:
    """``(share, sample)``: :func:`coloured_pixel_share` and an even sample of at most ``max_sample`` of
    the mask's pixels (row-major order, every k-th) with whether each is red to orange
    (:class:`~p2ag.types.PixelColourSample`, pixel coordinates (u, v) = (column, row); None when
    ``max_sample`` is 0), from one HSV conversion of the mask's box; None for an empty mask. The semantic
    map lays the sample onto the fused fruit's sphere (:mod:`p2ag.mapping.surface_colour`)."""
    m = np.asarray(mask, bool)
    if box is None:
        box = _box_from_mask(m)
        if box is None:
            return None
    h, w = m.shape
    x0, y0 = max(int(box[0]), 0), max(int(box[1]), 0)
    x1, y1 = min(int(math.ceil(box[2])), w), min(int(math.ceil(box[3])), h)
    inside = m[y0:y1, x0:x1]
    n = int(np.count_nonzero(inside))
    if n == 0:
        return None
    crop = np.ascontiguousarray(np.asarray(rgb)[y0:y1, x0:x1], dtype=np.uint8)
    hsv = cv2.cvtColor(crop, cv2.COLOR_RGB2HSV)
    hue = hsv[..., 0]
    red_px = (hue < COLOURED_HUE) | (hue > COLOURED_HUE_WRAP)
    share = float(np.count_nonzero(red_px & inside) / n)
    if max_sample <= 0:
        return share, None
    rows, cols = np.nonzero(inside)
    step = max(1, int(math.ceil(n / max_sample)))
    rows, cols = rows[::step], cols[::step]
    uv = np.stack([cols + x0, rows + y0], axis=1).astype(np.float32)
    return share, PixelColourSample(uv=uv, hsv=hsv[rows, cols].copy(), red=red_px[rows, cols].copy())


def skin_pixels(hsv: np.ndarray) -> np.ndarray:
    """bool (M,): which of the OpenCV HSV colours ``hsv`` (M, 3) are a tomato's skin (:data:`SKIN_MAX_HUE`,
    :data:`SKIN_MIN_SATURATION`): not the sepals' green, not leaves, not highlights."""
    hsv = np.asarray(hsv).reshape(-1, 3)
    return ((hsv[:, 0] < SKIN_MAX_HUE) | (hsv[:, 0] > COLOURED_HUE_WRAP)) & (hsv[:, 1] >= SKIN_MIN_SATURATION)


def dark_skin_share(sample: PixelColourSample | None) -> float | None:
    """The share of a mask's skin pixels (:func:`skin_pixels`, from its colour sample) that are dark: HSV value
    under :data:`DARK_VALUE_SHARE` of the 90th percentile of the skin's values. Rot shows as dark brown
    patches over a quarter of the skin or more; a sound fruit's shading keeps this share near 0 (the pick
    gate's ``max_dark_px_share``). None without a sample or with fewer than :data:`DARK_MIN_SKIN_PX` skin pixels."""
    if sample is None:
        return None
    skin = skin_pixels(sample.hsv)
    if int(np.count_nonzero(skin)) < DARK_MIN_SKIN_PX:
        return None
    value = sample.hsv[skin, 2].astype(np.float64)
    lit = float(np.quantile(value, 0.9))
    if lit <= 0:
        return None
    return float(np.count_nonzero(value < DARK_VALUE_SHARE * lit) / value.size)


def shoulder_band(crop_mask: np.ndarray, share: float = SHOULDER_BAND) -> np.ndarray:
    """bool: the pixels of a crop's mask in the top ``share`` of the mask's rows (at least one row)."""
    m = np.asarray(crop_mask, bool)
    rows = np.flatnonzero(m.any(axis=1))
    if not len(rows):
        return m
    r0, r1 = int(rows[0]), int(rows[-1])
    n = max(1, int(math.ceil(share * (r1 - r0 + 1))))
    band = np.zeros_like(m)
    band[r0:r0 + n] = m[r0:r0 + n]
    return band


def shoulder_features(crop: np.ndarray, crop_mask: np.ndarray) -> np.ndarray:
    """Colour statistics of the shoulder band of a crop's mask (float32, :data:`SHOULDER_DIM` numbers)."""
    m = np.asarray(crop_mask, bool)
    out = np.zeros(SHOULDER_DIM, np.float32)
    band = shoulder_band(m)
    nb = int(np.count_nonzero(band))
    if not nb:
        return out
    crop = np.ascontiguousarray(crop, np.uint8)
    hsv = cv2.cvtColor(crop, cv2.COLOR_RGB2HSV)
    lab = cv2.cvtColor(crop, cv2.COLOR_RGB2LAB).astype(np.float64) / 255.0
    hue = hsv[..., 0].astype(np.float64)
    hue_shift = ((hue + 30.0) % 180.0) / 180.0
    hb, lb = hue[band], lab[band]
    green = np.mean((hb >= SHOULDER_GREEN_HUE[0]) & (hb < SHOULDER_GREEN_HUE[1]))
    orange = np.mean((hb >= SHOULDER_ORANGE_HUE[0]) & (hb < SHOULDER_ORANGE_HUE[1]))
    q = _quantiles(hue_shift[band], QUANTILES)
    d_a = float(np.median(lb[:, 1]) - np.median(lab[m][:, 1]))
    d_h = float(np.median(hue_shift[band]) - np.median(hue_shift[m]))
    out[:] = np.concatenate([[nb / np.count_nonzero(m), green, orange], q, lb.mean(0), lb.std(0), [d_a, d_h]])
    return out


def _lbp_uniform_table() -> np.ndarray:
    table = np.empty(256, np.int64)
    for v in range(256):
        bits = [(v >> i) & 1 for i in range(8)]
        changes = sum(bits[i] != bits[(i + 1) % 8] for i in range(8))
        table[v] = sum(bits) if changes <= 2 else 9
    return table


_LBP_UNIFORM = _lbp_uniform_table()
_LBP_OFFSETS = ((-1, -1), (-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1))
_ERODE = np.ones((5, 5), np.uint8)


def texture_features(crop: np.ndarray, crop_mask: np.ndarray) -> np.ndarray:
    """Texture statistics inside the (eroded) mask of a crop (float32, :data:`TEXTURE_DIM` numbers)."""
    m = np.asarray(crop_mask, bool)
    me = cv2.erode(m.astype(np.uint8), _ERODE).astype(bool)
    n_me = int(np.count_nonzero(me))
    if n_me < 10:
        me = m
        n_me = int(np.count_nonzero(me))
    out = np.zeros(TEXTURE_DIM, np.float32)
    if n_me == 0:
        return out
    crop = np.ascontiguousarray(crop, np.uint8)
    g = cv2.cvtColor(crop, cv2.COLOR_RGB2GRAY).astype(np.float32)
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3)
    mag = np.hypot(gx, gy)[me].astype(np.float64) / 255.0
    lap = np.abs(cv2.Laplacian(g, cv2.CV_32F, ksize=3))[me].astype(np.float64) / 255.0
    # uniform 8-neighbour LBP codes (bit b: the neighbour at _LBP_OFFSETS[b] >= the centre), packed in one call
    hh, ww = g.shape
    c = g[1:-1, 1:-1]
    code = np.packbits(np.stack([g[1 + dy : hh - 1 + dy, 1 + dx : ww - 1 + dx] >= c for dy, dx in _LBP_OFFSETS]),
                       axis=0, bitorder="little")[0]
    inner = me[1:-1, 1:-1]
    lbp = np.bincount(_LBP_UNIFORM[code[inner]], minlength=LBP_BINS) / max(int(np.count_nonzero(inner)), 1)
    hsv = cv2.cvtColor(crop, cv2.COLOR_RGB2HSV)[me]  # uint8: V / 255 < 0.35 exactly when V < 90 (89.25)
    lab = cv2.cvtColor(crop, cv2.COLOR_RGB2LAB)[me].astype(np.float64) / 255.0
    step_a = float(np.abs(np.diff(lab[:, 1])).mean()) if lab.shape[0] > 1 else 0.0
    qm = _quantiles(mag, (0.25, 0.5, 0.75, 0.9))
    ql = _quantiles(lap, (0.5, 0.75, 0.9))
    out[:] = np.concatenate([
        lbp,
        [mag.mean(), mag.std(), lap.mean(), lap.std()],
        qm,
        ql,
        [(hsv[:, 2] < 90).mean(), (hsv[:, 1] < 90).mean()],
        lab.std(0),
        [step_a],
    ])
    return out


@contextmanager
def single_threaded_cv() -> Iterator[None]:
    """Run OpenCV single-threaded for a while: on these tiny crops its thread pool costs 10-30x
    more than the work when the CPUs are busy (measured: a 32 x 32 Lab conversion 414 us with
    2 threads under load, 14 us with one).  Changing the thread count itself costs a few ms, so
    wrap a whole batch of crops, not each one."""
    n = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(n)


def fruit_features(rgb: np.ndarray, mask: np.ndarray | None, box: np.ndarray | None, feature_set: str,
                   reference: np.ndarray | None = None) -> np.ndarray:
    """One fruit's feature vector of ``feature_set``; ``reference``: the photo's foliage
    (:func:`foliage_reference`), needed by :data:`FOLIAGE_SETS` only."""
    if feature_set == "colour":
        crop, cmask = masked_crop(rgb, mask, box, COLOUR_CROP)
        return colour_features(crop, cmask)
    if feature_set in FOLIAGE_SETS and reference is None:
        raise ValueError(f"feature set {feature_set} needs the photo's foliage reference")
    if feature_set in ("colour_texture", "chroma_texture", "colour_chroma_texture", "colour_foliage_texture",
                       "colour_foliage_core_texture", "colour_shoulder_texture"):
        crop, cmask = masked_crop(rgb, mask, box, TEXTURE_CROP)
        small = cv2.resize(crop, (COLOUR_CROP, COLOUR_CROP), interpolation=cv2.INTER_AREA)
        smask = cv2.resize(cmask.astype(np.float32), (COLOUR_CROP, COLOUR_CROP), interpolation=cv2.INTER_AREA) > 0.5
        parts = [colour_features(small, smask)] if feature_set.startswith("colour_") else []
        if "chroma" in feature_set:
            parts.append(chroma_features(small, smask))
        if "foliage" in feature_set:
            parts.append(foliage_features(small, smask, reference))
        parts.append(texture_features(crop, cmask))
        if "core" in feature_set:
            parts.append(foliage_features(small, core_mask(smask), reference))
        if "shoulder" in feature_set:
            parts.append(shoulder_features(crop, cmask))
        return np.concatenate(parts)
    crop, _ = masked_crop(rgb, mask, box, _raw_size(feature_set))
    return raw_features(crop)


def fruit_region(shape: tuple[int, int], masks: list[np.ndarray | None] | np.ndarray, boxes: np.ndarray | None = None,
                 stride: int = 1) -> np.ndarray:
    """bool (H, W): the pixels of any fruit: its mask, or (no or empty mask) its box; with
    ``stride`` s, only every s-th row and column of that (shape ceil(H / s) x ceil(W / s))."""
    gh, gw = -(-int(shape[0]) // stride), -(-int(shape[1]) // stride)
    region = np.zeros((gh, gw), bool)
    boxes = None if boxes is None else np.asarray(boxes, np.float64).reshape(-1, 4)
    for i, m in enumerate(masks):
        if m is not None and m.any():
            region |= m[::stride, ::stride]
        elif boxes is not None and np.all(np.isfinite(boxes[i])):
            x1, y1, x2, y2 = boxes[i]
            r0, r1 = max(int(y1), 0), max(int(np.ceil(y2)), 0)
            c0, c1 = max(int(x1), 0), max(int(np.ceil(x2)), 0)
            # full-resolution rows r0..r1-1 hold grid rows i with r0 <= s i < r1
            region[-(-r0 // stride) : -(-r1 // stride), -(-c0 // stride) : -(-c1 // stride)] = True
    return region


def balanced_image(rgb: np.ndarray, method: str, masks: list[np.ndarray | None] | np.ndarray,
                   boxes: np.ndarray | None = None) -> np.ndarray:
    """``rgb`` white-balanced by ``method`` (:data:`p2ag.colour.WHITE_BALANCES`), the light
    estimated outside the fruit (``masks``, or ``boxes`` where a mask is missing)."""
    if method not in WHITE_BALANCES:
        raise ValueError(f"unknown white balance {method!r}; known: {', '.join(WHITE_BALANCES)}")
    if method == "none":
        return rgb
    return white_balance(rgb, method, fruit_region(rgb.shape[:2], masks, boxes, stride=GRID_STRIDE))


def instance_features(rgb: np.ndarray, instances: Instances, feature_set: str, white_balance: str = "none") -> np.ndarray:
    """Feature vectors (N, D) float32 of every instance of an image (N may be 0), after the
    per-image ``white_balance`` (see the module docs)."""
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"rgb must be uint8 (H, W, 3), got {rgb.dtype} {rgb.shape}")
    n = len(instances)
    out = np.zeros((n, feature_dim(feature_set)), np.float32)
    if n and instances.masks.shape[1:] != rgb.shape[:2]:
        raise ValueError(f"masks are {instances.masks.shape[1:]} but the image is {rgb.shape[:2]}")
    with single_threaded_cv():  # (the white balance's table look-up too: OpenCV's threads cost more than they give)
        if n:
            rgb = balanced_image(rgb, white_balance, instances.masks, instances.boxes)
        ref = foliage_reference(rgb, instances.masks, instances.boxes) if n and feature_set in FOLIAGE_SETS else None
        for i in range(n):
            out[i] = fruit_features(rgb, instances.masks[i], instances.boxes[i], feature_set, ref)
    return out
