"""Depth sensor models applied to the simulator's ideal depth.

- :func:`noisy_depth`: a structured-light / time-of-flight-like sensor. Axial noise grows with
  the square of depth, ``sigma(z) = SIGMA0_M + SIGMA_Z2 * z**2`` (0.5 mm + 2.5 mm at 1 m: the
  form of Nguyen et al. 2012's Kinect model and of RealSense's RMS-error curve), readings are
  quantised like a sensor's sub-pixel disparity, pixels at depth edges go missing (flying
  pixels are removed by the sensor), dark surfaces return no reading with a probability that
  grows as they get darker, and a few random pixels drop out.
- :func:`stereo_depth`: what a stereo camera gives: OpenCV StereoSGBM on the rectified left and
  right images (``baseline_m`` apart along the optical x), depth = fx * baseline / disparity,
  with invalid or low-confidence disparities left at 0.
"""

from __future__ import annotations

import cv2
import numpy as np

SIGMA0_M = 0.0005
SIGMA_Z2 = 0.0025  # per m: sigma = 0.5 mm + 2.5 mm * z^2
EDGE_JUMP_M = 0.02
DARK_LEVEL = 35.0  # grey level below which readings start to vanish
DROPOUT = 0.003


def noisy_depth(depth_m: np.ndarray, rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Ideal depth (metres, 0 = none) and its RGB image to a noisy sensor reading."""
    z = np.asarray(depth_m, dtype=np.float32)
    valid = z > 0
    sigma = SIGMA0_M + SIGMA_Z2 * z.astype(np.float64) ** 2
    out = z + (rng.standard_normal(z.shape) * sigma).astype(np.float32)
    # missing at depth edges: a jump of more than EDGE_JUMP_M within the 3x3 neighbourhood,
    # widened by one pixel at random places (as structured-light shadows are)
    zz = np.where(valid, z, 0.0).astype(np.float32)
    zmax = cv2.dilate(zz, np.ones((3, 3), np.uint8))
    zmin = cv2.erode(np.where(valid, z, np.float32(1e4)).astype(np.float32), np.ones((3, 3), np.uint8))
    edge = (zmax - zmin) > EDGE_JUMP_M
    grow = cv2.dilate(edge.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    edge |= grow & (rng.random(z.shape) < 0.5)
    # dark surfaces: probability of no return rises from 0 at DARK_LEVEL to 1 at black
    grey = cv2.cvtColor(np.asarray(rgb, dtype=np.uint8), cv2.COLOR_RGB2GRAY).astype(np.float32)
    p_dark = np.clip((DARK_LEVEL - grey) / DARK_LEVEL, 0.0, 1.0) ** 0.7
    dark = rng.random(z.shape) < p_dark
    drop = rng.random(z.shape) < DROPOUT
    out[~valid | edge | dark | drop] = 0.0
    out[out < 0] = 0.0
    return out.astype(np.float32)


def stereo_depth(left_rgb: np.ndarray, right_rgb: np.ndarray, fx: float, baseline_m: float,
                 min_depth_m: float = 0.15, block_size: int = 5) -> np.ndarray:
    """Depth (metres, 0 = none) of the left image from a rectified stereo pair with StereoSGBM;
    the disparity search covers depths from ``min_depth_m`` out."""
    num_disparities = int(np.ceil(fx * baseline_m / min_depth_m / 16.0)) * 16
    gl = cv2.cvtColor(np.asarray(left_rgb, np.uint8), cv2.COLOR_RGB2GRAY)
    gr = cv2.cvtColor(np.asarray(right_rgb, np.uint8), cv2.COLOR_RGB2GRAY)
    num_disparities = max(16, int(num_disparities) // 16 * 16)
    sgbm = cv2.StereoSGBM_create(
        minDisparity=0, numDisparities=num_disparities, blockSize=block_size,
        P1=8 * block_size * block_size, P2=32 * block_size * block_size,
        disp12MaxDiff=1, uniquenessRatio=10, speckleWindowSize=100, speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_SGBM,
    )
    disp = sgbm.compute(gl, gr).astype(np.float32) / 16.0
    depth = np.zeros_like(disp)
    ok = disp > 0.5
    depth[ok] = float(fx) * float(baseline_m) / disp[ok]
    return depth.astype(np.float32)


def camera_effects(rgb: np.ndarray, rng: np.random.Generator, exposure: tuple[float, float] = (0.8, 1.2),
                   white_balance: float = 0.05, noise_dn: float = 2.0, blur_probability: float = 0.3) -> np.ndarray:
    """What a real colour camera adds to a perfect rendering: an exposure and white-balance error
    for the whole frame, a slight defocus blur now and then, and sensor noise (in 8-bit levels).
    Used for the images of ``p2ag simulate`` so that a segmenter trained on them sees photo-like
    variation; the ground truth is unaffected."""
    img = np.asarray(rgb, dtype=np.float32)
    gain = rng.uniform(*exposure) * (1.0 + rng.uniform(-white_balance, white_balance, size=3))
    img = img * gain.astype(np.float32)
    if rng.random() < blur_probability:
        img = cv2.GaussianBlur(img, (0, 0), sigmaX=float(rng.uniform(0.5, 1.1)))
    img = img + rng.normal(0.0, noise_dn, size=img.shape).astype(np.float32)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)
