"""Fits recover known parameters within their stated errors; derived peak quantities."""

import json

import numpy as np
import pytest

from chargedem.analysis.fits import (
    PAPER_COLLAPSE_2D,
    PAPER_COLLAPSE_3D,
    collapsed_segregation_model,
    fit_collapsed_segregation_model,
    fit_linear,
    fit_quadratic,
    fit_segregation_model,
    optimum,
    scaled_collapse,
    segregation_model,
)

# Paper-like S(v): v* = 13.5, S_max = 0.06 (physics.md §7, φ = 0.55 line fits).
A_TRUE = 0.1
C_TRUE = A_TRUE * 13.5**2
B_TRUE = 1.0 / 0.06 - 2.0 * np.sqrt(A_TRUE * C_TRUE)
V_GRID = np.array([1, 2, 3, 5, 7, 10, 13, 16, 20, 25, 30, 38, 45, 52, 60], dtype=float)


def test_linear_perfect_data():
    x = np.linspace(0.5, 0.6, 6)
    f = fit_linear(x, -170 * x + 107)
    assert f.slope == pytest.approx(-170) and f.intercept == pytest.approx(107)
    assert f.r_squared == pytest.approx(1.0, abs=1e-12)
    assert f.slope_err < 1e-9
    assert f(0.55) == pytest.approx(13.5)


def test_linear_matches_numpy_polyfit_cov():
    rng = np.random.default_rng(20)
    x = rng.uniform(0, 10, 30)
    y = 2.0 * x + 1.0 + rng.normal(0, 0.5, 30)
    f = fit_linear(x, y)
    coef, cov = np.polyfit(x, y, 1, cov="unscaled")
    resid = y - np.polyval(coef, x)
    cov = cov * (resid @ resid) / (30 - 2)
    np.testing.assert_allclose([f.slope, f.intercept], coef, rtol=1e-10)
    np.testing.assert_allclose([f.slope_err, f.intercept_err], np.sqrt(np.diag(cov)), rtol=1e-8)
    assert f.cov_slope_intercept == pytest.approx(cov[0, 1], rel=1e-8)


def test_linear_error_coverage_with_absolute_sigma():
    # Over many noisy realisations the stated 1-σ errors must cover the truth ~68 % of the time.
    rng = np.random.default_rng(21)
    x = np.linspace(0.5, 0.6, 6)
    sigma = 0.004
    z = []
    for _ in range(400):
        y = -0.4 * x + 0.28 + rng.normal(0, sigma, x.size)
        f = fit_linear(x, y, sigma=sigma)
        z.append((f.slope + 0.4) / f.slope_err)
    z = np.abs(np.array(z))
    assert 0.62 < np.mean(z < 1) < 0.74
    assert np.mean(z < 2) > 0.92


def test_linear_validation():
    with pytest.raises(ValueError, match="at least 2 points"):
        fit_linear([1.0], [2.0])
    with pytest.raises(ValueError, match="all equal"):
        fit_linear([1.0, 1.0, 1.0], [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="sigma must be > 0"):
        fit_linear([1.0, 2.0], [1.0, 2.0], sigma=[1.0, 0.0])
    with pytest.raises(ValueError, match="same length"):
        fit_linear([1.0, 2.0], [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="must be finite"):
        fit_linear([1.0, np.nan], [1.0, 2.0])


def test_quadratic_recovers_parameters():
    rng = np.random.default_rng(22)
    v = np.repeat([1, 2, 5, 10, 20, 30, 45, 60], 3).astype(float)
    a, b, c = 5e-12, 1e-11, 2e-10  # T(v_s) [J]
    assert fit_quadratic(v, a * v**2 + b * v + c).r_squared == pytest.approx(1.0, abs=1e-12)
    sigma = 0.03 * (a * v**2 + b * v + c)
    t = a * v**2 + b * v + c + rng.normal(0, 1, v.size) * sigma
    q = fit_quadratic(v, t, sigma=sigma)
    for est, err, true in [(q.a, q.a_err, a), (q.b, q.b_err, b), (q.c, q.c_err, c)]:
        assert abs(est - true) < 3 * err
    np.testing.assert_allclose(q.cov, q.cov.T)
    coef = np.polyfit(v, t, 2, w=1 / sigma)
    np.testing.assert_allclose([q.a, q.b, q.c], coef, rtol=1e-8)
    assert q(10.0) == pytest.approx(q.a * 100 + q.b * 10 + q.c)


def test_segregation_model_perfect_data():
    s = segregation_model(V_GRID, A_TRUE, B_TRUE, C_TRUE)
    f = fit_segregation_model(V_GRID, s)
    assert f.a == pytest.approx(A_TRUE, rel=1e-6)
    assert f.b == pytest.approx(B_TRUE, rel=1e-6)
    assert f.c == pytest.approx(C_TRUE, rel=1e-6)
    assert f.v_star == pytest.approx(13.5, rel=1e-6)
    assert f.s_max == pytest.approx(0.06, rel=1e-6)
    assert f.r_squared == pytest.approx(1.0, abs=1e-10)
    # The model value at v* is the stated maximum.
    assert f(f.v_star) == pytest.approx(f.s_max)


def test_segregation_model_noisy_within_errors():
    rng = np.random.default_rng(23)
    sigma = 0.002
    s = segregation_model(V_GRID, A_TRUE, B_TRUE, C_TRUE) + rng.normal(0, sigma, V_GRID.size)
    f = fit_segregation_model(V_GRID, s, sigma=sigma)
    assert abs(f.v_star - 13.5) < 3 * f.v_star_err
    assert abs(f.s_max - 0.06) < 3 * f.s_max_err
    for est, err, true in [(f.a, f.a_err, A_TRUE), (f.b, f.b_err, B_TRUE), (f.c, f.c_err, C_TRUE)]:
        assert abs(est - true) < 3 * err
    assert 0.8 < f.r_squared < 1.0
    json.dumps(f.to_dict())


def test_segregation_model_error_coverage():
    # Delta-method errors of v* and S_max are honest: ~68 % coverage at 1σ.
    rng = np.random.default_rng(24)
    sigma = 0.0015
    clean = segregation_model(V_GRID, A_TRUE, B_TRUE, C_TRUE)
    zv, zs = [], []
    for _ in range(80):
        f = fit_segregation_model(V_GRID, clean + rng.normal(0, sigma, V_GRID.size), sigma=sigma)
        zv.append(abs(f.v_star - 13.5) / f.v_star_err)
        zs.append(abs(f.s_max - 0.06) / f.s_max_err)
    assert 0.55 < np.mean(np.array(zv) < 1) < 0.82
    assert 0.55 < np.mean(np.array(zs) < 1) < 0.82


def test_segregation_model_three_points_and_noisy_data():
    v = V_GRID[[2, 6, 12]]
    f = fit_segregation_model(v, segregation_model(v, A_TRUE, B_TRUE, C_TRUE))
    assert f.v_star == pytest.approx(13.5, rel=1e-5)
    assert np.isinf(f.a_err) and np.isinf(f.v_star_err) and np.isinf(f.s_max_err)
    # Very noisy data, including negative ΔS values, must still fit without warnings.
    rng = np.random.default_rng(26)
    for _ in range(20):
        s = segregation_model(V_GRID, A_TRUE, B_TRUE, C_TRUE) + rng.normal(0, 0.03, V_GRID.size)
        g = fit_segregation_model(V_GRID, s)
        assert g.a > 0 and g.c > 0 and np.isfinite(g.v_star_err)


def test_segregation_model_validation():
    with pytest.raises(ValueError, match="v must be > 0"):
        fit_segregation_model([0.0, 1.0, 2.0], [0.0, 0.1, 0.1])
    with pytest.raises(ValueError, match="p0 must be"):
        fit_segregation_model([1.0, 2.0, 3.0], [0.1, 0.2, 0.1], p0=[-1, 0, 1])


def test_collapsed_model():
    x = np.linspace(0.1, 4.0, 20)
    y = collapsed_segregation_model(x, 0.3)
    assert collapsed_segregation_model(1.0, 0.3) == pytest.approx(1.0)
    assert np.all(y <= 1.0 + 1e-12)
    f = fit_collapsed_segregation_model(x, y)
    assert f.a == pytest.approx(0.3, rel=1e-6) and f.r_squared == pytest.approx(1.0)
    rng = np.random.default_rng(25)
    f = fit_collapsed_segregation_model(x, y + rng.normal(0, 0.03, x.size), sigma=0.03)
    assert abs(f.a - 0.3) < 3 * f.a_err


def test_optimum_parabolic_refinement():
    v = np.array([1.0, 2.0, 5.0, 10.0, 20.0, 30.0])
    s = -0.001 * (v - 8.3) ** 2 + 0.07
    o = optimum(v[::-1], s[::-1])  # order must not matter
    assert o.v_opt == pytest.approx(8.3) and o.s_opt == pytest.approx(0.07)
    assert o.refined and not o.at_boundary and o.index == 3
    # Non-parabolic peak: the refined estimate beats the grid point.
    s2 = segregation_model(V_GRID, A_TRUE, B_TRUE, C_TRUE)
    o2 = optimum(V_GRID, s2)
    assert abs(o2.v_opt - 13.5) < abs(V_GRID[np.argmax(s2)] - 13.5)
    assert V_GRID[o2.index - 1] <= o2.v_opt <= V_GRID[o2.index + 1]
    # Monotonic data: the maximum is at the boundary, unrefined.
    o3 = optimum([1.0, 2.0, 3.0], [0.1, 0.2, 0.3])
    assert o3.at_boundary and o3.v_opt == 3.0 and not o3.refined
    with pytest.raises(ValueError, match="distinct"):
        optimum([1.0, 1.0, 2.0], [0.1, 0.2, 0.3])


def test_scaled_collapse():
    (a_s, b_s), (a_v, b_v) = PAPER_COLLAPSE_3D
    phi = np.array([0.5, 0.55, 0.6])
    v_opt = a_v * phi + b_v
    s_max = a_s * phi + b_s
    np.testing.assert_allclose(v_opt, [22.0, 13.5, 5.0])
    np.testing.assert_allclose(s_max, [0.08, 0.06, 0.04])
    c = scaled_collapse(phi, v_opt, s_max)
    np.testing.assert_allclose(c.v_scaled, 1.0)
    np.testing.assert_allclose(c.s_scaled, 1.0)
    c = scaled_collapse(0.55, [13.5, 27.0], [0.03, 0.06])
    np.testing.assert_allclose(c.v_scaled, [1.0, 2.0])
    np.testing.assert_allclose(c.s_scaled, [0.5, 1.0])
    # 2D lines (physics.md §7): at phi_2D = 0.80 the optimum is 12 and max S 0.026.
    (a2s, b2s), (a2v, b2v) = PAPER_COLLAPSE_2D
    c2 = scaled_collapse(0.8, [12.0], [0.026], (a2s, b2s), (a2v, b2v))
    np.testing.assert_allclose([c2.v_scaled[0], c2.s_scaled[0]], 1.0)
    with pytest.raises(ValueError, match="non-positive scale"):
        scaled_collapse([0.55, 0.63], [1.0, 1.0], [0.1, 0.1])
    with pytest.raises(ValueError, match="phi must be a scalar"):
        scaled_collapse([0.5, 0.55], [1.0, 2.0, 3.0], [0.1, 0.1, 0.1])
