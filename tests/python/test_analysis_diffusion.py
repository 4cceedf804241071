"""MSD against explicit loops; D_z of synthetic walks; window handling."""

import numpy as np
import pytest

from chargedem.analysis.diffusion import diffusion_coefficient, msd

D_GRAIN = 1.0e-3  # 2 R̄ [m]


def test_msd_matches_loops():
    rng = np.random.default_rng(30)
    z = rng.normal(size=(13, 5)).cumsum(axis=0)
    times = 2.0 + 0.5 * np.arange(13)
    lags, m = msd(z, times, origin_stride=3, max_lag=10)
    np.testing.assert_allclose(lags, 0.5 * np.arange(1, 11))
    for k in range(1, 11):
        vals = [(z[o + k, i] - z[o, i]) ** 2 for o in range(0, 13 - k, 3) for i in range(5)]
        assert m[k - 1] == pytest.approx(np.mean(vals), rel=1e-12)


def test_msd_validation():
    z = np.zeros((5, 3))
    with pytest.raises(ValueError, match="uniformly spaced"):
        msd(z, [0.0, 1.0, 2.0, 3.5, 4.0])
    with pytest.raises(ValueError, match="increase strictly"):
        msd(z, [0.0, 1.0, 1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="one entry per frame"):
        msd(z, [0.0, 1.0])
    with pytest.raises(ValueError, match="max_lag must be <="):
        msd(z, np.arange(5.0), max_lag=5)


def random_walk(rng, d_paper, dt, n_frames, n, z0=0.0):
    # Paper convention MSD = D_z t, so the per-step variance is D_z dt (not 2 D dt).
    steps = rng.normal(0.0, np.sqrt(d_paper * dt), size=(n_frames - 1, n))
    return z0 + np.vstack([np.zeros((1, n)), steps.cumsum(axis=0)])


def test_free_random_walk_recovers_d():
    rng = np.random.default_rng(31)
    d_true, dt = 1.0e-7, 0.1  # window (5e-8, 1e-6) m² spans lags 0.5–10 s
    # 2000 walkers x 300 frames: seed-to-seed scatter of D_z is about 1.6 %.
    z = random_walk(rng, d_true, dt, 300, 2000)
    lags, m = msd(z, dt * np.arange(300))
    fit = diffusion_coefficient(lags, m, D_GRAIN)
    assert fit.d_z == pytest.approx(d_true, rel=0.04)
    # Window edges where D t crosses 0.05 d² and d²: about 0.5 s and 10 s.
    assert fit.lag_min == pytest.approx(0.5, abs=0.15) and fit.lag_max == pytest.approx(10.0, abs=0.5)
    i0 = int(np.argmin(np.abs(lags - fit.lag_min)))
    assert m[i0 - 1] <= fit.msd_lo < m[i0]
    assert fit.n_points == int(round((fit.lag_max - fit.lag_min) / dt)) + 1
    assert fit.msd_lo == pytest.approx(0.05e-6) and fit.msd_hi == pytest.approx(1e-6)
    assert abs(fit.intercept) < 0.05 * D_GRAIN**2
    assert set(fit.to_dict()) >= {"d_z", "lag_min", "lag_max", "n_points"}


def test_bounded_walk_saturates_at_h2_over_6():
    rng = np.random.default_rng(32)
    h, d_true, dt, n_frames = 1.5e-3, 1.0e-7, 0.1, 500
    free = random_walk(rng, d_true, dt, n_frames, 300, z0=rng.uniform(0, h, 300))
    y = np.mod(free, 2 * h)
    z = np.where(y > h, 2 * h - y, y)  # reflecting walls at 0 and h
    assert z.min() >= 0 and z.max() <= h
    lags, m = msd(z, dt * np.arange(n_frames), origin_stride=2)
    plateau = m[(lags > 30) & (lags < 40)].mean()
    assert plateau == pytest.approx(h**2 / 6, rel=0.1)
    # At the first lag (sqrt(D t) = 0.07 h) the walls barely matter: still diffusive.
    assert m[0] / lags[0] == pytest.approx(d_true, rel=0.1)
    assert np.all(m < 1.2 * h**2 / 6)


def test_thin_bed_window_empty_raises():
    rng = np.random.default_rng(33)
    h = 0.4e-3  # H²/6 = 2.7e-8 m² < 0.05 d² = 5e-8 m²
    free = random_walk(rng, 1e-7, 0.1, 200, 100, z0=rng.uniform(0, h, 100))
    y = np.mod(free, 2 * h)
    z = np.where(y > h, 2 * h - y, y)
    lags, m = msd(z, 0.1 * np.arange(200))
    with pytest.raises(ValueError, match="no lag has"):
        diffusion_coefficient(lags, m, D_GRAIN)


def test_window_selection_and_errors():
    lags = np.arange(1.0, 21.0)
    m = 1e-7 * lags - 2e-8  # exact line; 5e-8 < m < 1e-6 holds for lags 1..10
    fit = diffusion_coefficient(lags, m, D_GRAIN)
    sel = (m > 5e-8) & (m < 1e-6)
    assert fit.n_points == sel.sum()
    assert fit.lag_min == lags[sel][0] and fit.lag_max == lags[sel][-1]
    assert fit.d_z == pytest.approx(1e-7) and fit.intercept == pytest.approx(-2e-8)
    assert fit.r_squared == pytest.approx(1.0)
    with pytest.raises(ValueError, match="only 1 lag"):
        diffusion_coefficient([1.0, 2.0, 3.0], [1e-9, 1e-7, 2e-6], D_GRAIN)
    with pytest.raises(ValueError, match="lower must be < upper"):
        diffusion_coefficient(lags, m, D_GRAIN, lower=1.0, upper=0.5)
    with pytest.raises(ValueError, match="d_grain must be finite and > 0"):
        diffusion_coefficient(lags, m, -1.0)
