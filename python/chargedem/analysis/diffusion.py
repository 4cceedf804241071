r"""Vertical mean-squared displacement and the paper's diffusion coefficient.

MSD with multiple time origins, for uniformly spaced frames
:math:`t_k = t_0 + k\,\Delta t`:

.. math::

    \mathrm{MSD}(k\Delta t) = \frac{1}{N N_o(k)} \sum_{o} \sum_{i=1}^{N}
        \bigl(z_i(t_o + k\Delta t) - z_i(t_o)\bigr)^2,

averaged over the origins :math:`t_o` spaced ``origin_stride`` frames apart
(physics.md §7: origins every 1 s inside the steady state).

Diffusion coefficient. The paper defines :math:`D_z = \langle (z_i(t) - z_i(0))^2 \rangle / t`
(Fig. 4c inset), **without** the factor 2 of the 1D Einstein relation
:math:`\mathrm{MSD} = 2Dt`; we keep the paper's convention, so our D_z is twice
the textbook 1D diffusivity. Because z is bounded by the walls the MSD
saturates (at :math:`H^2/6` for a uniform distribution, ≈ 60 R̄²), and at short
lags it is ballistic, so D_z is the least-squares slope of MSD versus lag over
the window :math:`0.05 (2\bar R)^2 < \mathrm{MSD} < (2\bar R)^2` (roughly
0.1–10 s at v_s = 10). Fitting a slope with a free intercept, rather than
MSD/t at one lag, removes the ballistic offset.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ._validate import as_float_array, as_positive_float, as_positive_int, to_plain
from .fits import fit_linear

__all__ = ["DiffusionFit", "msd", "diffusion_coefficient"]


def _check_times(times, n_frames, rtol=1e-6):
    t = as_float_array("times", times, ndim=1)
    if t.size != n_frames:
        raise ValueError(f"times must have one entry per frame ({n_frames}), got {t.size}")
    if n_frames < 2:
        raise ValueError(f"need at least 2 frames for an MSD, got {n_frames}")
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.flatnonzero(dt <= 0)[0])
        raise ValueError(f"times must increase strictly; times[{k + 1}] = {t[k + 1]} <= times[{k}] = {t[k]}")
    mean_dt = (t[-1] - t[0]) / (n_frames - 1)
    dev = np.abs(dt - mean_dt)
    if np.any(dev > rtol * mean_dt):
        k = int(np.argmax(dev))
        raise ValueError(
            f"frames must be uniformly spaced (relative tolerance {rtol}); "
            f"interval {k} is {dt[k]} s against a mean of {mean_dt} s"
        )
    return mean_dt


def msd(z_series, times, origin_stride=1, max_lag=None):
    """Mean-squared vertical displacement averaged over particles and time origins.

    Parameters
    ----------
    z_series : array_like, shape (n_frames, n)
        Heights of the same n grains in every frame [m] (unwrapped if z is periodic).
    times : array_like, shape (n_frames,)
        Frame times [s]; must be uniformly spaced (relative tolerance 1e-6).
    origin_stride : int
        Spacing of the time origins in frames (1 = every frame).
    max_lag : int, optional
        Largest lag in frames; default ``n_frames - 1``.

    Returns
    -------
    lags : numpy.ndarray, shape (n_lags,)
        Lag times k Δt for k = 1 .. max_lag [s].
    msd : numpy.ndarray, shape (n_lags,)
        MSD at each lag [m²].
    """
    z = as_float_array("z_series", z_series, ndim=2)
    n_frames = z.shape[0]
    dt = _check_times(times, n_frames)
    stride = as_positive_int("origin_stride", origin_stride)
    if max_lag is None:
        max_lag = n_frames - 1
    max_lag = as_positive_int("max_lag", max_lag)
    if max_lag > n_frames - 1:
        raise ValueError(f"max_lag must be <= n_frames - 1 = {n_frames - 1}, got {max_lag}")
    out = np.empty(max_lag)
    for k in range(1, max_lag + 1):
        origins = np.arange(0, n_frames - k, stride)
        d = z[origins + k] - z[origins]
        out[k - 1] = np.mean(d * d)
    return dt * np.arange(1, max_lag + 1), out


@dataclasses.dataclass(frozen=True)
class DiffusionFit:
    """Result of :func:`diffusion_coefficient`.

    Attributes
    ----------
    d_z : float
        Paper's D_z = slope of MSD(t) in the window [m² s^-1] (no factor 2).
    d_z_err : float
        Least-squares standard error of the slope [m² s^-1]. MSD points at
        neighbouring lags are correlated, so this understates the true error;
        compare seeds for an honest one.
    intercept : float
        Intercept of the fitted line [m²] (negative-ish from the ballistic start).
    lag_min, lag_max : float
        First and last lag used [s].
    msd_lo, msd_hi : float
        MSD bounds of the window, lower·d_grain² and upper·d_grain² [m²].
    n_points : int
        Lags in the window.
    r_squared : float
        Coefficient of determination of the line.
    """

    d_z: float
    d_z_err: float
    intercept: float
    lag_min: float
    lag_max: float
    msd_lo: float
    msd_hi: float
    n_points: int
    r_squared: float

    def to_dict(self):
        """Fields as plain Python scalars."""
        return {f.name: to_plain(getattr(self, f.name)) for f in dataclasses.fields(self)}


def diffusion_coefficient(lags, msd_values, d_grain, lower=0.05, upper=1.0):
    """Paper's D_z: least-squares slope of MSD over the diffusive window.

    The window starts at the first lag with ``lower·d² < MSD < upper·d²`` and
    ends before the first later lag with ``MSD >= upper·d²``; inside it, lags
    whose MSD dips below ``lower·d²`` (noise) are dropped.

    Parameters
    ----------
    lags : array_like, shape (n_lags,)
        Lag times, increasing [s].
    msd_values : array_like, shape (n_lags,)
        MSD at each lag [m²], e.g. from :func:`msd`.
    d_grain : float
        Mean grain diameter 2R̄ [m] (1e-3 m in the paper).
    lower, upper : float
        Window bounds in units of d_grain², 0 <= lower < upper (paper: 0.05, 1).

    Returns
    -------
    DiffusionFit

    Raises
    ------
    ValueError
        If fewer than 2 lags fall in the window (e.g. the MSD saturates below
        ``lower·d²`` in a thin bed or never reaches it in a short run).
    """
    t = as_float_array("lags", lags, ndim=1)
    m = as_float_array("msd_values", msd_values, ndim=1)
    if t.shape != m.shape:
        raise ValueError(f"lags and msd_values must have the same length, got {t.size} and {m.size}")
    if t.size and np.any(np.diff(t) <= 0):
        raise ValueError("lags must increase strictly")
    d = as_positive_float("d_grain", d_grain)
    lower = as_positive_float("lower", lower, allow_zero=True)
    upper = as_positive_float("upper", upper)
    if not lower < upper:
        raise ValueError(f"lower must be < upper, got lower={lower}, upper={upper}")
    lo, hi = lower * d * d, upper * d * d
    inside = (m > lo) & (m < hi)
    if not np.any(inside):
        raise ValueError(
            f"no lag has {lower}·d² < MSD < {upper}·d² = ({lo:.3e}, {hi:.3e}) m²; "
            f"the MSD spans [{m.min() if m.size else float('nan'):.3e}, "
            f"{m.max() if m.size else float('nan'):.3e}] m² (bounded bed, too short a run, "
            f"or a wrong d_grain?)"
        )
    start = int(np.flatnonzero(inside)[0])
    above = np.flatnonzero(m[start:] >= hi)
    stop = start + int(above[0]) if above.size else m.size
    sel = np.flatnonzero(inside[start:stop]) + start
    if sel.size < 2:
        raise ValueError(
            f"only {sel.size} lag lies in the window {lower}·d² < MSD < {upper}·d²; "
            f"need >= 2 (sample the MSD more finely)"
        )
    fit = fit_linear(t[sel], m[sel])
    return DiffusionFit(
        d_z=fit.slope,
        d_z_err=fit.slope_err,
        intercept=fit.intercept,
        lag_min=float(t[sel[0]]),
        lag_max=float(t[sel[-1]]),
        msd_lo=lo,
        msd_hi=hi,
        n_points=int(sel.size),
        r_squared=fit.r_squared,
    )
