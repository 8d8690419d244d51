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


@dataclass(frozen=True)
class SpheroidFit:
    """A spheroid with its symmetry axis along ``axis``: ``equatorial_radius`` across it (where a gripper's
    fingers close on a hanging fruit), ``polar_radius`` along it."""

    center: np.ndarray  # (3,)
    equatorial_radius: float
    polar_radius: float
    rms_m: float  # rms of the approximate geometric residuals of the points kept
    n_points: int  # points kept after the trimming
    kept_share: float  # of the points given


def _spheroid_residuals(P: np.ndarray, center: np.ndarray, a: float, c: float) -> np.ndarray:
    """Approximate geometric distance of each point (axis along z) to the spheroid: the radial distance
    from the centre to the surface along the point's own direction, ``|q| (1 - 1 / f)``."""
    q = P - center
    f = np.sqrt((q[:, 0] ** 2 + q[:, 1] ** 2) / (a * a) + (q[:, 2] / c) ** 2)
    return np.linalg.norm(q, axis=1) * (1.0 - 1.0 / np.maximum(f, 1e-9))


def fit_spheroid(
    points: np.ndarray,
    center: np.ndarray,
    radius: float,
    axis: np.ndarray = (0.0, 0.0, 1.0),
    flatness_bounds: tuple[float, float] = (0.7, 1.05),
    trim_m: float = 0.0015,
    rounds: int = 3,
    max_points: int = 300,
) -> SpheroidFit | None:
    """A spheroid with its symmetry axis along ``axis`` through ``points`` (M, 3), started from a sphere fit
    (``center``, ``radius``); None when too few points remain.

    A tomato is a flattened ellipsoid hanging stem up, so a sphere fit of its visible side returns a
    radius between its radius across and its height, depending on where it was seen from (a view from
    the side sees the tighter curve over its top and bottom). The spheroid's radius across is the one
    the gripper's fingers meet. The fit is scipy's robust least squares (``soft_l1``); each round then
    drops the points farther than ``trim_m`` (or 2.5 times the median residual) from the surface, which
    are what a mask caught of a leaf or a neighbour, and fits again. The polar radius is bounded to
    ``flatness_bounds`` times the radius across, and the radius across to 0.6-1.6 times ``radius``.
    """
    from scipy.optimize import least_squares

    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    P = P[np.all(np.isfinite(P), axis=1)]
    n_all = len(P)
    if n_all < 20 or not np.isfinite(radius) or radius <= 0:
        return None
    if n_all > max_points:
        P = P[np.linspace(0, n_all - 1, max_points).round().astype(int)]
    n_given = len(P)
    # rotate so that the axis is z
    z = np.asarray(axis, float)
    z = z / np.linalg.norm(z)
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z])  # rows: the fit frame's axes in the input frame
    c0 = np.asarray(center, float)
    Q = (P - c0) @ R.T
    r0 = float(radius)
    lo = np.array([-2 * r0, -2 * r0, -2 * r0, 0.6 * r0, flatness_bounds[0]])
    hi = np.array([2 * r0, 2 * r0, 2 * r0, 1.6 * r0, flatness_bounds[1]])
    sol = np.clip(np.array([0.0, 0.0, 0.0, r0, 0.9]), lo + 1e-9, hi - 1e-9)
    keep = np.ones(len(Q), bool)
    for _ in range(max(1, rounds)):
        Qk = Q[keep]

        def res(v, Qk=Qk):
            return _spheroid_residuals(Qk, v[:3], v[3], v[3] * v[4])

        sol = least_squares(res, np.clip(sol, lo + 1e-9, hi - 1e-9), bounds=(lo, hi), loss="soft_l1",
                            f_scale=trim_m).x
        d = np.abs(_spheroid_residuals(Q, sol[:3], sol[3], sol[3] * sol[4]))
        new_keep = d < max(trim_m, 2.5 * float(np.median(d)))
        if new_keep.sum() < 20:
            return None
        if np.array_equal(new_keep, keep):
            break
        keep = new_keep
    d = _spheroid_residuals(Q[keep], sol[:3], sol[3], sol[3] * sol[4])
    return SpheroidFit(center=c0 + sol[:3] @ R, equatorial_radius=float(sol[3]), polar_radius=float(sol[3] * sol[4]),
                       rms_m=float(np.sqrt(np.mean(d ** 2))), n_points=int(keep.sum()), kept_share=float(keep.sum() / n_given))
