"""Fit a sphere to the visible surface points of a fruit.

A camera sees less than half of a tomato, so a plain algebraic fit of a spherical cap is
badly conditioned: noise of a millimetre can move the radius by centimetres. The fit here is
geometric (Gauss-Newton / Levenberg-Marquardt on ``|p - c| - r``) with a soft prior on the
radius (for instance half the measured width) and hard bounds on it, started from the
algebraic solution or from the surface pushed away from the camera by the prior radius.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

RADIUS_BOUNDS_M = (0.008, 0.09)


@dataclass(frozen=True)
class SphereFit:
    center: np.ndarray  # (3,)
    radius: float
    rms_m: float  # rms of the geometric residuals |p - c| - r
    n_points: int


def fit_sphere_algebraic(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Linear least squares of |p|^2 = 2 c.p + (r^2 - |c|^2); needs >= 4 non-coplanar points."""
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if P.shape[0] < 4:
        raise ValueError("a sphere needs at least 4 points")
    mean = P.mean(axis=0)
    Q = P - mean  # centre for conditioning
    A = np.column_stack([2.0 * Q, np.ones(len(Q))])
    b = np.einsum("ij,ij->i", Q, Q)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    c = sol[:3]
    r2 = sol[3] + c @ c
    return c + mean, float(np.sqrt(max(r2, 1e-12)))


def fit_sphere(
    points: np.ndarray,
    radius_prior: float | None = None,
    prior_weight: float = 0.3,
    view_dirs: np.ndarray | None = None,
    bounds: tuple[float, float] = RADIUS_BOUNDS_M,
    iterations: int = 30,
    robust_m: float = 0.004,
) -> SphereFit:
    """Sphere through ``points`` (M, 3).

    ``radius_prior`` (metres) adds ``prior_weight^2 * M * (r - prior)^2`` to the cost, which keeps
    a shallow cap from running away; ``view_dirs`` (K, 3), the unit directions from the cameras
    to the fruit, gives the initial centre when the algebraic one is implausible (behind the
    surface, or a radius out of bounds). Residuals larger than ``robust_m`` are down-weighted
    (Huber), so a few stray points of leaf or neighbour do not drag the fit.
    """
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    P = P[np.all(np.isfinite(P), axis=1)]
    if P.shape[0] < 4:
        raise ValueError("a sphere needs at least 4 finite points")
    lo, hi = bounds
    r_prior = None if radius_prior is None or not np.isfinite(radius_prior) else float(np.clip(radius_prior, lo, hi))
    mean = P.mean(axis=0)
    view_dir = None
    if view_dirs is not None:
        vd = np.asarray(view_dirs, dtype=np.float64).reshape(-1, 3)
        vd = vd / np.maximum(np.linalg.norm(vd, axis=1, keepdims=True), 1e-12)
        s = vd.mean(axis=0)
        if np.linalg.norm(s) > 1e-6:
            view_dir = s / np.linalg.norm(s)

    # start: the algebraic fit when it is plausible, else the surface pushed back by the prior
    r0 = r_prior if r_prior is not None else 0.03
    try:
        c_alg, r_alg = fit_sphere_algebraic(P)
        ok = lo <= r_alg <= hi
        if ok and view_dir is not None:
            ok = (c_alg - mean) @ view_dir > 0  # centre must lie behind the seen surface
        if ok and r_prior is not None:
            ok = abs(r_alg - r_prior) < 0.6 * r_prior
    except (ValueError, np.linalg.LinAlgError):
        ok = False
    if ok:
        c, r = c_alg, r_alg
    else:
        push = view_dir if view_dir is not None else np.zeros(3)
        c, r = mean + push * (0.6 * r0), r0
    n = P.shape[0]
    lam = (prior_weight**2) * n if r_prior is not None else 0.0
    x = np.array([*c, r])
    damping = 1e-3
    for _ in range(iterations):
        d = P - x[:3]
        dist = np.linalg.norm(d, axis=1)
        dist = np.maximum(dist, 1e-9)
        res = dist - x[3]
        w = np.where(np.abs(res) <= robust_m, 1.0, robust_m / np.maximum(np.abs(res), 1e-12))
        J = np.column_stack([-d / dist[:, None], -np.ones(n)])
        JW = J * w[:, None]
        H = J.T @ JW
        g = JW.T @ res
        if lam > 0:
            H[3, 3] += lam
            g[3] += lam * (x[3] - r_prior)
        H = H + damping * np.diag(np.diag(H) + 1e-12)
        try:
            step = -np.linalg.solve(H, g)
        except np.linalg.LinAlgError:
            break
        x_new = x + step
        x_new[3] = float(np.clip(x_new[3], lo, hi))
        x = x_new
        if np.linalg.norm(step) < 1e-7:
            break
    res = np.linalg.norm(P - x[:3], axis=1) - x[3]
    return SphereFit(center=x[:3].copy(), radius=float(x[3]), rms_m=float(np.sqrt(np.mean(res**2))), n_points=int(n))
