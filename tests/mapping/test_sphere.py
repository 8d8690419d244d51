"""The sphere fit recovers a known centre and radius from noisy, one-sided surface points."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from p2ag.mapping.sphere import fit_sphere, fit_sphere_algebraic, fit_spheroid


def cap_points(center, radius, view_dir, half_angle, n, noise, rng, axes=(1.0, 1.0, 1.0)):
    """Points on the spherical cap facing a camera that looks along ``view_dir`` (with ``axes``, of the
    spheroid that sphere is stretched to: each direction's point scaled per axis)."""
    view_dir = np.asarray(view_dir, float) / np.linalg.norm(view_dir)
    pts = []
    while len(pts) < n:
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        if d @ -view_dir >= np.cos(half_angle):
            pts.append(center + radius * np.asarray(axes) * d)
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


def spheroid_cap(center, a, c, view_dir, half_angle, n, noise, rng):
    """Points on the side of a spheroid (radius across ``a``, height ``c``, axis z) facing the camera."""
    return cap_points(center, a, view_dir, half_angle, n, noise, rng, axes=(1.0, 1.0, c / a))


def test_spheroid_fit_of_a_flattened_fruit_seen_from_one_side_is_exact():
    rng = np.random.default_rng(3)
    c = np.array([0.5, 0.1, 0.3])
    P = spheroid_cap(c, 0.0135, 0.012, [1, 0, 0], np.deg2rad(80), 800, 0.0, rng)
    fit = fit_spheroid(P, c + [0.002, 0.0, 0.0], 0.0128)
    assert abs(fit.equatorial_radius - 0.0135) < 1e-6 and abs(fit.polar_radius - 0.012) < 1e-6
    assert np.linalg.norm(fit.center - c) < 1e-6 and fit.rms_m < 1e-6 and fit.kept_share == 1.0


@settings(max_examples=25, deadline=None)
@given(a=st.floats(0.011, 0.045), flat=st.floats(0.78, 0.98), seed=st.integers(0, 10_000), noise=st.floats(0.0, 0.0002),
       elevation=st.floats(-0.5, 0.9))
def test_spheroid_fit_measures_the_radius_across_from_any_side(a, flat, seed, noise, elevation):
    """The spheroid's radius across is within 3 % of the truth seen from any side and height (noise of a
    good RGB-D camera), started from a sphere fit."""
    rng = np.random.default_rng(seed)
    c = np.array([0.6, 0.05, 0.8]) + rng.uniform(-0.1, 0.1, 3)
    az = rng.uniform(0, 2 * np.pi)
    view = -np.array([np.cos(elevation) * np.cos(az), np.cos(elevation) * np.sin(az), np.sin(elevation)])
    P = spheroid_cap(c, a, a * flat, view, np.deg2rad(75), 400, noise, rng)
    sphere = fit_sphere(P, view_dirs=view[None])
    fit = fit_spheroid(P, sphere.center, sphere.radius)
    assert fit is not None
    assert abs(fit.equatorial_radius - a) < 0.03 * a
    assert fit.polar_radius <= fit.equatorial_radius * 1.05 + 1e-9


def test_spheroid_fit_drops_a_neighbours_points_and_refuses_too_few():
    rng = np.random.default_rng(5)
    c = np.array([0.5, 0.0, 0.8])
    P = spheroid_cap(c, 0.014, 0.0125, [1, 0, 0], np.deg2rad(75), 340, 0.0001, rng)
    other = spheroid_cap(c + [0.004, 0.026, 0.0], 0.014, 0.0125, [1, 0, 0], np.deg2rad(30), 60, 0.0001, rng)
    other = other[np.linalg.norm(other - c, axis=1) > 0.016]  # what a mask spilling onto the neighbour catches
    fit = fit_spheroid(np.concatenate([P, other]), c, 0.014)
    assert abs(fit.equatorial_radius - 0.014) < 0.0004 and fit.kept_share < 1.0
    assert fit_spheroid(P[:10], c, 0.014) is None
    assert fit_spheroid(P, c, float("nan")) is None
