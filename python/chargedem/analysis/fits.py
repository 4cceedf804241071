r"""Least-squares fits used to reduce S_∞(φ, v_s), T(v_s) and D_z(v_s).

Models (physics.md §7, paper Eqs. 2–3 and Figs. 3–4):

* Straight line :math:`y = m x + k` (optimal v_s and max S_∞ versus φ; D_z
  versus v_s). Closed-form weighted least squares.
* Quadratic :math:`T(v_s) = a v_s^2 + b v_s + c` (paper: R² = 0.92).
* Segregation model

  .. math:: S(v) = \frac{v}{a v^2 + b v + c},\qquad a, c > 0,

  motivated by :math:`S \sim \mu = D_z/T` with :math:`D_z \propto v_s` and a
  quadratic T. It peaks at :math:`v^* = \sqrt{c/a}` with
  :math:`S_{max} = 1/(b + 2\sqrt{ac})`. If scaled curves collapse with their
  peak at (1, 1) then c = a and b = 1 − 2a (:func:`fit_collapsed_segregation_model`).
* Scaled collapse (paper Fig. 3c): :math:`S/(\alpha_s\phi + \beta_s)` versus
  :math:`v/(\alpha_v\phi + \beta_v)`; paper 3D values (α, β) = (−0.4, 0.28) and
  (−170, 107), 2D values (−0.53, 0.45) and (−360, 300).

Uncertainty conventions. With ``sigma`` given, it is taken as the absolute
1-σ error of each y (``absolute_sigma=True``); parameter errors then come from
the inverse Fisher matrix alone. Without ``sigma``, unit weights are used and
the covariance is scaled by the reduced χ² = RSS/(n − p), the usual estimate
of the noise from the residuals. Derived quantities (v*, S_max) carry
first-order (delta-method) errors from the full covariance.

R² is :math:`1 - \sum w r^2 / \sum w (y - \bar y_w)^2` with :math:`w = 1/\sigma^2`
(unit weights without ``sigma``); it is 1 for a perfect fit and NaN when y is
constant.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
from scipy.optimize import OptimizeWarning, curve_fit

from ._validate import as_float_array, to_plain

__all__ = [
    "LinearFit",
    "QuadraticFit",
    "SegregationModelFit",
    "CollapsedModelFit",
    "Optimum",
    "ScaledCollapse",
    "PAPER_COLLAPSE_2D",
    "PAPER_COLLAPSE_3D",
    "PAPER_COLLAPSE_2D",
    "fit_linear",
    "fit_quadratic",
    "segregation_model",
    "fit_segregation_model",
    "collapsed_segregation_model",
    "fit_collapsed_segregation_model",
    "optimum",
    "scaled_collapse",
]

#: Paper Fig. 3c: ((α_s, β_s), (α_v, β_v)) for the 3D collapse (S and v_s in units of 2R̄/s).
PAPER_COLLAPSE_3D = ((-0.4, 0.28), (-170.0, 107.0))
#: The paper's 2D lines (Fig. 5d): max S_∞ = −0.53 φ + 0.45, optimal v_s = −360 φ + 300 [2R̄/s].
PAPER_COLLAPSE_2D = ((-0.53, 0.45), (-360.0, 300.0))
#: Paper Fig. 3d: the same for the 2D simulations.
PAPER_COLLAPSE_2D = ((-0.53, 0.45), (-360.0, 300.0))


class _DictMixin:
    def to_dict(self):
        """Fields as plain Python scalars and lists (JSON-serialisable)."""
        return {f.name: to_plain(getattr(self, f.name)) for f in dataclasses.fields(self)}


def _xy_sigma(x, y, sigma, min_points):
    x = as_float_array("x", x, ndim=1)
    y = as_float_array("y", y, ndim=1)
    if x.shape != y.shape:
        raise ValueError(f"x and y must have the same length, got {x.size} and {y.size}")
    if x.size < min_points:
        raise ValueError(f"need at least {min_points} points to fit, got {x.size}")
    if sigma is None:
        return x, y, None
    s = as_float_array("sigma", sigma, ndim=(0, 1))
    s = np.broadcast_to(s, x.shape).astype(np.float64) if s.ndim == 0 else s
    if s.shape != x.shape:
        raise ValueError(f"sigma must be a scalar or have the length of x ({x.size}), got {s.shape}")
    if np.any(s <= 0):
        raise ValueError(f"sigma must be > 0 everywhere, got minimum {s.min()}")
    return x, y, s


def _r_squared(y, y_fit, w):
    ybar = np.sum(w * y) / np.sum(w)
    ss_tot = np.sum(w * (y - ybar) ** 2)
    ss_res = np.sum(w * (y - y_fit) ** 2)
    if ss_tot == 0:
        return float("nan")
    return float(1.0 - ss_res / ss_tot)


@dataclasses.dataclass(frozen=True)
class LinearFit(_DictMixin):
    """Result of :func:`fit_linear`, y = slope·x + intercept.

    Attributes
    ----------
    slope : float
        [units of y / units of x].
    intercept : float
        [units of y].
    slope_err, intercept_err : float
        1-σ standard errors (NaN when n = 2 and no sigma is given).
    cov_slope_intercept : float
        Covariance of slope and intercept.
    r_squared : float
        Coefficient of determination [dimensionless].
    chi2 : float
        Weighted residual sum of squares (plain RSS without sigma).
    n_points : int
        Points used.
    """

    slope: float
    intercept: float
    slope_err: float
    intercept_err: float
    cov_slope_intercept: float
    r_squared: float
    chi2: float
    n_points: int

    def __call__(self, x):
        """Evaluate the fitted line at ``x`` (array_like)."""
        return self.slope * np.asarray(x, dtype=float) + self.intercept


def fit_linear(x, y, sigma=None):
    """Weighted least-squares straight line (closed form).

    Parameters
    ----------
    x : array_like, shape (n,)
        Abscissae, n >= 2, not all equal.
    y : array_like, shape (n,)
        Ordinates.
    sigma : float or array_like, shape (n,), optional
        Absolute 1-σ errors of y. Without it the errors are estimated from
        the residual scatter (n − 2 degrees of freedom).

    Returns
    -------
    LinearFit
    """
    x, y, s = _xy_sigma(x, y, sigma, 2)
    w = np.ones_like(x) if s is None else 1.0 / s**2
    sw = w.sum()
    xm = np.sum(w * x) / sw
    ym = np.sum(w * y) / sw
    sxx = np.sum(w * (x - xm) ** 2)
    if sxx <= 0:
        raise ValueError("x values are all equal; the slope is undefined")
    slope = np.sum(w * (x - xm) * (y - ym)) / sxx
    intercept = ym - slope * xm
    resid = y - (slope * x + intercept)
    chi2 = float(np.sum(w * resid**2))
    # Centred form: Var(slope) = 1/Sxx, Var(intercept) = 1/Σw + xm² Var(slope).
    var_slope, var_int, cov = 1.0 / sxx, 1.0 / sw + xm**2 / sxx, -xm / sxx
    if s is None:
        scale = chi2 / (x.size - 2) if x.size > 2 else float("nan")
        var_slope, var_int, cov = var_slope * scale, var_int * scale, cov * scale
    return LinearFit(
        slope=float(slope),
        intercept=float(intercept),
        slope_err=float(np.sqrt(var_slope)),
        intercept_err=float(np.sqrt(var_int)),
        cov_slope_intercept=float(cov),
        r_squared=_r_squared(y, slope * x + intercept, w),
        chi2=chi2,
        n_points=int(x.size),
    )


@dataclasses.dataclass(frozen=True)
class QuadraticFit(_DictMixin):
    """Result of :func:`fit_quadratic`, y = a x² + b x + c.

    Attributes
    ----------
    a, b, c : float
        Coefficients [y/x², y/x, y].
    a_err, b_err, c_err : float
        1-σ standard errors.
    cov : numpy.ndarray, shape (3, 3)
        Covariance of (a, b, c).
    r_squared : float
        Coefficient of determination.
    chi2 : float
        Weighted residual sum of squares.
    n_points : int
        Points used.
    """

    a: float
    b: float
    c: float
    a_err: float
    b_err: float
    c_err: float
    cov: np.ndarray
    r_squared: float
    chi2: float
    n_points: int

    def __call__(self, x):
        """Evaluate the fitted quadratic at ``x``."""
        x = np.asarray(x, dtype=float)
        return (self.a * x + self.b) * x + self.c


def fit_quadratic(x, y, sigma=None):
    """Weighted least-squares quadratic, e.g. T(v_s) = a v_s² + b v_s + c [J].

    Parameters
    ----------
    x : array_like, shape (n,)
        Abscissae (n >= 3, at least 3 distinct values).
    y : array_like, shape (n,)
        Ordinates.
    sigma : float or array_like, shape (n,), optional
        Absolute 1-σ errors of y (see module docstring).

    Returns
    -------
    QuadraticFit
    """
    x, y, s = _xy_sigma(x, y, sigma, 3)
    if np.unique(x).size < 3:
        raise ValueError("need at least 3 distinct x values for a quadratic fit")
    w = np.ones_like(x) if s is None else 1.0 / s**2
    # Scale x to O(1) for conditioning, then map the coefficients back.
    xs = np.max(np.abs(x))
    u = x / xs
    design = np.column_stack([u**2, u, np.ones_like(u)])
    sw = np.sqrt(w)
    coef_u, *_ = np.linalg.lstsq(design * sw[:, None], y * sw, rcond=None)
    cov_u = np.linalg.inv(design.T @ (design * w[:, None]))
    fit = design @ coef_u
    chi2 = float(np.sum(w * (y - fit) ** 2))
    if s is None:
        cov_u = cov_u * (chi2 / (x.size - 3) if x.size > 3 else float("nan"))
    scale = np.array([1.0 / xs**2, 1.0 / xs, 1.0])
    coef = coef_u * scale
    cov = cov_u * np.outer(scale, scale)
    err = np.sqrt(np.diag(cov))
    return QuadraticFit(
        a=float(coef[0]), b=float(coef[1]), c=float(coef[2]),
        a_err=float(err[0]), b_err=float(err[1]), c_err=float(err[2]),
        cov=cov, r_squared=_r_squared(y, fit, w), chi2=chi2, n_points=int(x.size),
    )


def segregation_model(v, a, b, c):
    """The paper's model S(v) = v / (a v² + b v + c).

    Parameters
    ----------
    v : array_like
        Shear velocity (any unit, e.g. 2R̄ s^-1 as in the paper).
    a, b, c : float
        Parameters [1/v], [1], [v].

    Returns
    -------
    numpy.ndarray
        S [dimensionless].
    """
    v = np.asarray(v, dtype=float)
    return v / ((a * v + b) * v + c)


@dataclasses.dataclass(frozen=True)
class SegregationModelFit(_DictMixin):
    """Result of :func:`fit_segregation_model`.

    Attributes
    ----------
    a, b, c : float
        Parameters of S = v/(a v² + b v + c) [1/v], [1], [v].
    a_err, b_err, c_err : float
        1-σ standard errors.
    cov : numpy.ndarray, shape (3, 3)
        Covariance of (a, b, c).
    v_star, v_star_err : float
        Peak position sqrt(c/a) and its error [units of v].
    s_max, s_max_err : float
        Peak value 1/(b + 2 sqrt(ac)) and its error [dimensionless].
    r_squared : float
        Coefficient of determination.
    chi2 : float
        Weighted residual sum of squares.
    n_points : int
        Points used.
    """

    a: float
    b: float
    c: float
    a_err: float
    b_err: float
    c_err: float
    cov: np.ndarray
    v_star: float
    v_star_err: float
    s_max: float
    s_max_err: float
    r_squared: float
    chi2: float
    n_points: int

    def __call__(self, v):
        """Evaluate the fitted model at ``v``."""
        return segregation_model(v, self.a, self.b, self.c)


def _segregation_p0s(v, s):
    """Start values: the linearised model v/S = a v² + b v + c, and the peak.

    The linearisation is weighted by σ(v/S) ∝ v/S², so points with S near
    zero (where v/S explodes) barely count; the peak-based guess (b = 0,
    c = a v*², S_max = 1/(2 a v*)) is always offered as a second start.
    """
    starts = []
    pos = s > 0
    if np.count_nonzero(pos) >= 3 and np.unique(v[pos]).size >= 3:
        vp, sp = v[pos], s[pos]
        q = fit_quadratic(vp, vp / sp, sigma=vp / sp**2)
        if q.a > 0 and q.c > 0:
            starts.append([q.a, q.b, q.c])
    k = int(np.argmax(s))
    v_pk = v[k]
    s_pk = s[k] if s[k] > 0 else 1.0
    starts.append([1.0 / (2.0 * s_pk * v_pk), 0.0, v_pk / (2.0 * s_pk)])
    return starts


def _fit_curve(model, v, s, sig, p0, bounds):
    with warnings.catch_warnings():
        # curve_fit warns when the covariance cannot be estimated (e.g. as many
        # points as parameters); the errors are then reported as inf instead.
        warnings.simplefilter("ignore", OptimizeWarning)
        try:
            popt, pcov = curve_fit(
                model, v, s, p0=p0, sigma=sig, absolute_sigma=sig is not None,
                bounds=bounds, max_nfev=5000,
            )
        except RuntimeError as exc:
            raise RuntimeError(
                f"{model.__name__} fit did not converge from p0 = {np.asarray(p0).tolist()} "
                f"({exc}); the data may not show a peak"
            ) from None
    return popt, pcov


def _propagate(jac, cov):
    """First-order error sqrt(J C J^T); inf when the covariance is undetermined."""
    if not np.all(np.isfinite(cov)):
        return float("inf")
    return float(np.sqrt(max(jac @ cov @ jac, 0.0)))


def fit_segregation_model(v, s, sigma=None, p0=None):
    """Fit S(v) = v/(a v² + b v + c) with a, c > 0 (scipy.optimize.curve_fit, TRF).

    Parameters
    ----------
    v : array_like, shape (n,)
        Shear velocities (> 0) [e.g. 2R̄ s^-1], n >= 3.
    s : array_like, shape (n,)
        Segregation values S_∞ [dimensionless].
    sigma : float or array_like, shape (n,), optional
        Absolute 1-σ errors of s.
    p0 : sequence of 3 float, optional
        Start values (a, b, c). By default two starts are tried (weighted
        linearised fit of v/S, and a guess from the largest sample) and the
        lower-χ² result is kept.

    Returns
    -------
    SegregationModelFit
        With exactly 3 points and no ``sigma`` the errors are inf (no
        degrees of freedom left to estimate the noise).

    Raises
    ------
    RuntimeError
        If the least-squares iteration does not converge.
    """
    v, s, sig = _xy_sigma(v, s, sigma, 3)
    if np.any(v <= 0):
        raise ValueError(f"v must be > 0 for the segregation model, got minimum {v.min()}")
    if p0 is None:
        starts = _segregation_p0s(v, s)
    else:
        p0 = np.asarray(p0, dtype=float)
        if p0.shape != (3,) or p0[0] <= 0 or p0[2] <= 0:
            raise ValueError(f"p0 must be (a, b, c) with a > 0 and c > 0, got {p0.tolist()}")
        starts = [p0]
    w = np.ones_like(v) if sig is None else 1.0 / sig**2
    best, error = None, None
    # Several starts guard against a poor linearised guess on noisy data; keep the lowest χ².
    for start in starts:
        try:
            popt, pcov = _fit_curve(segregation_model, v, s, sig, start, ([0.0, -np.inf, 0.0], np.inf))
        except RuntimeError as exc:
            error = exc
            continue
        chi2 = float(np.sum(w * (s - segregation_model(v, *popt)) ** 2))
        if best is None or chi2 < best[0]:
            best = (chi2, popt, pcov)
    if best is None:
        raise error
    _, popt, pcov = best
    a, b, c = popt
    v_star = np.sqrt(c / a)
    root = np.sqrt(a * c)
    s_max = 1.0 / (b + 2.0 * root)
    j_v = np.array([-0.5 * v_star / a, 0.0, 0.5 * v_star / c])
    j_s = -s_max**2 * np.array([np.sqrt(c / a), 1.0, np.sqrt(a / c)])
    fit = segregation_model(v, a, b, c)
    err = np.sqrt(np.diag(pcov))
    return SegregationModelFit(
        a=float(a), b=float(b), c=float(c),
        a_err=float(err[0]), b_err=float(err[1]), c_err=float(err[2]), cov=pcov,
        v_star=float(v_star), v_star_err=_propagate(j_v, pcov),
        s_max=float(s_max), s_max_err=_propagate(j_s, pcov),
        r_squared=_r_squared(s, fit, w), chi2=float(np.sum(w * (s - fit) ** 2)),
        n_points=int(v.size),
    )


def collapsed_segregation_model(x, a):
    """One-parameter collapsed model x/(a x² + (1 − 2a) x + a): peak 1 at x = 1.

    Parameters
    ----------
    x : array_like
        Scaled shear velocity v/(α_v φ + β_v) [dimensionless].
    a : float
        Shape parameter (> 0; larger a means a narrower peak).

    Returns
    -------
    numpy.ndarray
        Scaled S [dimensionless].
    """
    return segregation_model(x, a, 1.0 - 2.0 * a, a)


@dataclasses.dataclass(frozen=True)
class CollapsedModelFit(_DictMixin):
    """Result of :func:`fit_collapsed_segregation_model`.

    Attributes
    ----------
    a, a_err : float
        Shape parameter and its 1-σ error [dimensionless].
    r_squared : float
        Coefficient of determination.
    chi2 : float
        Weighted residual sum of squares.
    n_points : int
        Points used.
    """

    a: float
    a_err: float
    r_squared: float
    chi2: float
    n_points: int

    def __call__(self, x):
        """Evaluate the fitted collapsed model at ``x``."""
        return collapsed_segregation_model(x, self.a)


def fit_collapsed_segregation_model(x, y, sigma=None, a0=0.5):
    """Fit scaled data to x/(a x² + (1 − 2a) x + a) (peak fixed at (1, 1)).

    Parameters
    ----------
    x, y : array_like, shape (n,)
        Scaled v and scaled S from :func:`scaled_collapse`, x > 0, n >= 2.
    sigma : float or array_like, optional
        Absolute 1-σ errors of y.
    a0 : float
        Start value of a (> 0).

    Returns
    -------
    CollapsedModelFit
    """
    x, y, sig = _xy_sigma(x, y, sigma, 2)
    if np.any(x <= 0):
        raise ValueError(f"x must be > 0, got minimum {x.min()}")
    if not a0 > 0:
        raise ValueError(f"a0 must be > 0, got {a0!r}")
    popt, pcov = _fit_curve(collapsed_segregation_model, x, y, sig, [a0], ([0.0], [np.inf]))
    fit = collapsed_segregation_model(x, popt[0])
    w = np.ones_like(x) if sig is None else 1.0 / sig**2
    return CollapsedModelFit(
        a=float(popt[0]), a_err=float(np.sqrt(pcov[0, 0])),
        r_squared=_r_squared(y, fit, w), chi2=float(np.sum(w * (y - fit) ** 2)),
        n_points=int(x.size),
    )


@dataclasses.dataclass(frozen=True)
class Optimum(_DictMixin):
    """Result of :func:`optimum`.

    Attributes
    ----------
    v_opt : float
        Location of the maximum [units of v].
    s_opt : float
        Value at the maximum [units of s].
    index : int
        Index (into the v-sorted data) of the largest sample.
    refined : bool
        True when a three-point parabola through the largest sample and its
        neighbours moved the estimate off the grid point.
    at_boundary : bool
        True when the largest sample is the first or last one (no refinement;
        the true optimum may lie outside the sampled range).
    """

    v_opt: float
    s_opt: float
    index: int
    refined: bool
    at_boundary: bool


def optimum(v, s):
    """Arg-max of sampled s(v) with a local parabolic refinement.

    The parabola through the largest sample and its two neighbours (exact for
    uneven spacing) has its vertex inside the neighbours' interval whenever
    the middle sample is the largest, so the refinement never extrapolates.

    Parameters
    ----------
    v : array_like, shape (n,)
        Distinct abscissae (e.g. v_s) in any order, n >= 1.
    s : array_like, shape (n,)
        Values (e.g. S_∞).

    Returns
    -------
    Optimum
    """
    v, s, _ = _xy_sigma(v, s, None, 1)
    order = np.argsort(v, kind="stable")
    v, s = v[order], s[order]
    if np.any(np.diff(v) == 0):
        raise ValueError("v values must be distinct (average repeated points first)")
    k = int(np.argmax(s))
    if k == 0 or k == v.size - 1:
        return Optimum(float(v[k]), float(s[k]), k, False, True)
    x0, x1, x2 = v[k - 1 : k + 2]
    y0, y1, y2 = s[k - 1 : k + 2]
    f01 = (y1 - y0) / (x1 - x0)
    f12 = (y2 - y1) / (x2 - x1)
    curv = (f12 - f01) / (x2 - x0)
    if curv >= 0:
        return Optimum(float(x1), float(y1), k, False, False)
    # Newton form p(x) = y0 + f01 (x − x0) + curv (x − x0)(x − x1); p'(x*) = 0.
    x_star = 0.5 * (x0 + x1) - f01 / (2.0 * curv)
    y_star = y0 + f01 * (x_star - x0) + curv * (x_star - x0) * (x_star - x1)
    return Optimum(float(x_star), float(y_star), k, bool(x_star != x1), False)


@dataclasses.dataclass(frozen=True)
class ScaledCollapse(_DictMixin):
    """Result of :func:`scaled_collapse`.

    Attributes
    ----------
    v_scaled : numpy.ndarray, shape (n,)
        v / (α_v φ + β_v) [dimensionless when v is in the fit's units].
    s_scaled : numpy.ndarray, shape (n,)
        S / (α_s φ + β_s) [dimensionless].
    v_scale : numpy.ndarray, shape (n,)
        α_v φ + β_v: the predicted optimal v at each φ [units of v].
    s_scale : numpy.ndarray, shape (n,)
        α_s φ + β_s: the predicted maximum S at each φ.
    """

    v_scaled: np.ndarray
    s_scaled: np.ndarray
    v_scale: np.ndarray
    s_scale: np.ndarray


def scaled_collapse(phi, v, s, alpha_beta_s=PAPER_COLLAPSE_3D[0], alpha_beta_v=PAPER_COLLAPSE_3D[1]):
    """Scale S and v by linear functions of φ (paper Fig. 3c/d).

    Parameters
    ----------
    phi : float or array_like, shape (n,)
        Solid fraction of each point [dimensionless].
    v : array_like, shape (n,)
        Shear velocities [2R̄ s^-1 for the paper's coefficients].
    s : array_like, shape (n,)
        Segregation values.
    alpha_beta_s : (float, float)
        (α_s, β_s) of the max-S line; default the paper's 3D (−0.4, 0.28).
    alpha_beta_v : (float, float)
        (α_v, β_v) of the optimal-v line; default the paper's 3D (−170, 107).

    Returns
    -------
    ScaledCollapse

    Raises
    ------
    ValueError
        If a scale α φ + β is not > 0 at some φ (e.g. the 3D optimal-v line
        reaches 0 at φ = 0.629).
    """
    v = as_float_array("v", v, ndim=1)
    s = as_float_array("s", s, ndim=1)
    if v.shape != s.shape:
        raise ValueError(f"v and s must have the same length, got {v.size} and {s.size}")
    phi = as_float_array("phi", phi, ndim=(0, 1))
    if phi.ndim == 1 and phi.shape != v.shape:
        raise ValueError(f"phi must be a scalar or have the length of v ({v.size}), got {phi.size}")
    phi = np.broadcast_to(phi, v.shape)
    scales = {}
    for name, ab in (("alpha_beta_s", alpha_beta_s), ("alpha_beta_v", alpha_beta_v)):
        ab = np.asarray(ab, dtype=float)
        if ab.shape != (2,) or not np.all(np.isfinite(ab)):
            raise ValueError(f"{name} must be a pair of finite floats (alpha, beta), got {ab.tolist()}")
        scale = ab[0] * phi + ab[1]
        if np.any(scale <= 0):
            bad = phi[scale <= 0][0]
            raise ValueError(
                f"{name} = {tuple(ab.tolist())} gives a non-positive scale {ab[0] * bad + ab[1]} at phi = {bad}"
            )
        scales[name] = scale
    return ScaledCollapse(
        v_scaled=v / scales["alpha_beta_v"], s_scaled=s / scales["alpha_beta_s"],
        v_scale=np.array(scales["alpha_beta_v"]), s_scale=np.array(scales["alpha_beta_s"]),
    )
