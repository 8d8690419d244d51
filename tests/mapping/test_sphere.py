"""The sphere fit recovers a known centre and radius from noisy, one-sided surface points."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from p2ag.mapping.sphere import fit_sphere, fit_sphere_algebraic


def cap_points(center, radius, view_dir, half_angle, n, noise, rng):
    """Points on the spherical cap facing a camera that looks along ``view_dir``."""
    view_dir = np.asarray(view_dir, float) / np.linalg.norm(view_dir)
    pts = []
    while len(pts) < n:
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        if d @ -view_dir >= np.cos(half_angle):
            pts.append(center + radius * d)
    P = np.array(pts)
    return P + rng.normal(scale=noise, size=P.shape)


def test_algebraic_fit_on_full_sphere_is_exact():
    rng = np.random.default_rng(0)
    c = np.array([0.5, -0.1, 0.9])
    P = cap_points(c, 0.03, [1, 0, 0], np.pi, 200, 0.0, rng)
    c_hat, r_hat = fit_sphere_algebraic(P)
    assert np.allclose(c_hat, c, atol=1e-9) and abs(r_hat - 0.03) < 1e-9


@settings(max_examples=25, deadline=None)
@given(radius=st.floats(0.02, 0.045), seed=st.integers(0, 10_000), noise=st.floats(0.0, 0.0015))
def test_fit_recovers_radius_from_noisy_cap(radius, seed, noise):
    rng = np.random.default_rng(seed)
    c = np.array([0.6, 0.05, 0.8]) + rng.uniform(-0.1, 0.1, 3)
    view = rng.normal(size=3)
    view[2] *= 0.3
    P = cap_points(c, radius, view, np.deg2rad(70), 300, noise, rng)
    fit = fit_sphere(P, view_dirs=view[None])
    assert abs(fit.radius - radius) < 0.004
    assert np.linalg.norm(fit.center - c) < 0.005


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_radius_prior_steadies_a_shallow_cap(seed):
    rng = np.random.default_rng(seed)
    c = np.array([0.6, 0.0, 0.8])
    P = cap_points(c, 0.03, [1, 0, 0], np.deg2rad(35), 200, 0.001, rng)
    fit = fit_sphere(P, radius_prior=0.031, view_dirs=np.array([[1.0, 0, 0]]))
    assert abs(fit.radius - 0.03) < 0.004
    assert np.linalg.norm(fit.center - c) < 0.006
