"""Sweep fits: a polynomial of a simulated response against one parameter, and its inversion.

The paper fits ``y = a x^2 + b x + c`` to each one-factor sweep (Eq. 2, 4, 5) and solves it at
the bench measurement. Here the fit is OLS (statsmodels) on the Vandermonde columns, which also
gives the covariance of the coefficients; the inversion picks the real root inside the design
range and propagates the measurement's and the fit's uncertainty to the parameter, either by
the delta method (first-order Taylor expansion of the implicit root, JCGM 100:2008 "GUM"
sec. 5.1) or by Monte Carlo (JCGM 101:2008 "GUM Supplement 1").

Public API
----------
fit_sweep, SweepFit, invert_sweep, Inversion, InversionError
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import statsmodels.api as sm

from kgvision.errors import UserError

__all__ = ["SweepFit", "Inversion", "InversionError", "fit_sweep", "invert_sweep"]


class InversionError(UserError):
    """The measured value is not reached by the fitted curve inside the design range."""


@dataclass(frozen=True)
class SweepFit:
    """A polynomial fit ``y = sum_k coefficients[k] * x**(degree - k)`` (highest power first).

    Attributes
    ----------
    coefficients : (degree + 1,) ndarray
        Highest power first, as ``numpy.polyval`` and the paper (a, b, c) write them.
    covariance : (degree + 1, degree + 1) ndarray
        Covariance of the coefficients (OLS, residual variance estimated from the fit);
        zeros when built from printed coefficients.
    r2 : float
        Coefficient of determination (nan when built from printed coefficients).
    x_range : (float, float)
        The design range of the parameter; inversion looks for roots inside it.
    n : int
        Number of points fitted.
    x_name, y_name : str
        Names for reports.
    """

    coefficients: np.ndarray
    covariance: np.ndarray
    r2: float
    x_range: tuple[float, float]
    n: int = 0
    x_name: str = "x"
    y_name: str = "y"
    residual_std: float = float("nan")
    results: object = field(default=None, repr=False, compare=False)

    @property
    def degree(self) -> int:
        """Polynomial degree."""
        return len(self.coefficients) - 1

    def __call__(self, x):
        """Evaluate the polynomial."""
        return np.polyval(self.coefficients, x)

    @classmethod
    def from_coefficients(cls, coefficients, x_range, *, r2: float = float("nan"),
                          x_name: str = "x", y_name: str = "y") -> "SweepFit":
        """A fit from printed coefficients (e.g. the paper's Eq. 2), without covariance."""
        c = np.asarray(coefficients, dtype=float)
        return cls(coefficients=c, covariance=np.zeros((len(c), len(c))), r2=float(r2),
                   x_range=(float(min(x_range)), float(max(x_range))), x_name=x_name,
                   y_name=y_name)


def fit_sweep(x, y, degree: int = 2, *, x_name: str = "x", y_name: str = "y") -> SweepFit:
    """Fit a polynomial of ``y`` against ``x`` by OLS.

    Parameters
    ----------
    x, y : (N,) array_like
        Parameter levels and responses; repeats are separate points (same ``x`` repeated), so
        their scatter enters the residual variance.
    degree : int
        Polynomial degree (the paper uses 2).
    x_name, y_name : str
        Names carried into reports.

    Returns
    -------
    SweepFit
    """
    x = np.asarray(x, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    if x.shape != y.shape:
        raise ValueError(f"x and y must have the same length ({x.size} vs {y.size})")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ValueError("x and y must be finite")
    if np.unique(x).size < degree + 1:
        raise ValueError(f"a degree-{degree} fit needs at least {degree + 1} distinct x levels, "
                         f"got {np.unique(x).size}")
    X = np.vander(x, degree + 1)  # highest power first
    res = sm.OLS(y, X).fit()
    # R^2 about the mean (the Vandermonde constant column is not flagged as a constant)
    sst = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(res.ssr) / sst if sst > 0 else float("nan")
    cov = np.asarray(res.cov_params()) if res.df_resid > 0 else np.zeros((degree + 1,) * 2)
    return SweepFit(coefficients=np.asarray(res.params, dtype=float), covariance=cov, r2=r2,
                    x_range=(float(x.min()), float(x.max())), n=int(x.size), x_name=x_name,
                    y_name=y_name,
                    residual_std=float(np.sqrt(res.mse_resid)) if res.df_resid > 0 else 0.0,
                    results=res)


@dataclass(frozen=True)
class Inversion:
    """The parameter value at which the fitted curve equals the measurement.

    Attributes
    ----------
    value : float
        The root inside the design range.
    u : float
        Its standard uncertainty (from ``u_y`` and the fit covariance).
    u_measurement, u_fit : float
        The two contributions (delta method; in quadrature they give ``u``).
    y_measured, u_y : float
        The measurement and its standard uncertainty.
    r2 : float
        R^2 of the fit.
    coefficients, covariance : ndarray
        Of the fit, highest power first.
    slope : float
        ``dy/dx`` at the root (a small slope means a weakly identifying test).
    method : str
        "delta" or "mc".
    x_range : (float, float)
        Design range.
    """

    value: float
    u: float
    u_measurement: float
    u_fit: float
    y_measured: float
    u_y: float
    r2: float
    coefficients: np.ndarray
    covariance: np.ndarray
    slope: float
    method: str
    x_range: tuple[float, float]

    def to_dict(self) -> dict:
        """JSON-ready dictionary."""
        return {"value": self.value, "u": self.u, "u_measurement": self.u_measurement,
                "u_fit": self.u_fit, "y_measured": self.y_measured, "u_y": self.u_y,
                "r2": self.r2, "coefficients": self.coefficients.tolist(),
                "covariance": self.covariance.tolist(), "slope": self.slope,
                "method": self.method, "x_range": list(self.x_range)}


def _roots_in_range(coef: np.ndarray, y: float, lo: float, hi: float, tol: float) -> np.ndarray:
    c = np.array(coef, dtype=float)
    c[-1] -= y
    r = np.roots(c)
    r = r[np.abs(r.imag) <= 1e-9 * max(1.0, np.abs(r).max(initial=0.0))].real
    return np.sort(r[(r >= lo - tol) & (r <= hi + tol)])


def _choose_branch(fit: SweepFit, roots: np.ndarray, branch) -> np.ndarray:
    if isinstance(branch, (int, float)) and not isinstance(branch, bool):
        return roots[[int(np.argmin(np.abs(roots - float(branch))))]]
    if branch == "raise":
        return roots
    slopes = np.polyval(np.polyder(fit.coefficients), roots)
    if branch == "trend":
        lo, hi = fit.x_range
        sign = np.sign(fit(hi) - fit(lo))
    elif branch == "increasing":
        sign = 1.0
    elif branch == "decreasing":
        sign = -1.0
    else:
        raise ValueError(f"branch must be 'trend', 'increasing', 'decreasing', 'raise' or a "
                         f"number, got {branch!r}")
    keep = roots[np.sign(slopes) == sign]
    return keep if keep.size else roots


def invert_sweep(fit: SweepFit, y_measured: float, u_y: float = 0.0, *,
                 method: str = "delta", n_mc: int = 4000, seed: int = 0,
                 tolerance: float = 0.0, branch: str | float = "trend") -> Inversion:
    """Solve ``fit(x) = y_measured`` for ``x`` inside the design range, with uncertainty.

    Parameters
    ----------
    fit : SweepFit
    y_measured : float
        The bench measurement (e.g. 99.8 mm).
    u_y : float
        Its standard uncertainty (repeat scatter / sqrt(n), vision uncertainty).
    method : {"delta", "mc"}
        "delta": ``u^2 = (u_y / p')^2 + g^T C g`` with ``g_k = -x^(d-k) / p'`` (implicit
        function theorem on ``p(x; theta) = y``). "mc": draws ``theta ~ N(theta_hat, C)`` and
        ``y ~ N(y_measured, u_y)``, inverts each draw on the same branch, and takes the
        standard deviation; ``u_measurement`` and ``u_fit`` are still the delta values.
    n_mc, seed : int
        Monte Carlo draws and seed.
    tolerance : float
        How far outside ``x_range`` a root may lie (default 0: inside only).
    branch : {"trend", "increasing", "decreasing", "raise"} or float
        Which root to take when the curve reaches ``y_measured`` more than once inside the
        range (a fitted parabola whose vertex falls inside a noisy sweep). "trend" (default)
        takes the root whose slope has the sign of the sweep's overall trend
        ``fit(hi) - fit(lo)``; "increasing"/"decreasing" take the root with that slope sign;
        a number takes the root nearest to it; "raise" refuses.

    Returns
    -------
    Inversion

    Raises
    ------
    InversionError
        No real root inside the range (the message gives the curve's values at the range
        ends), or several roots inside it (the curve is not monotonic there).
    """
    if method not in ("delta", "mc"):
        raise ValueError(f"method must be 'delta' or 'mc', got {method!r}")
    lo, hi = fit.x_range
    roots = _roots_in_range(fit.coefficients, float(y_measured), lo, hi, tolerance)
    if roots.size == 0:
        raise InversionError(
            f"{fit.y_name} = {y_measured:g} is not reached by the fit inside the design range "
            f"{fit.x_name} in [{lo:g}, {hi:g}] (the fit gives {fit(lo):g} to {fit(hi):g}); "
            "extend the sweep")
    if roots.size > 1:
        roots = _choose_branch(fit, roots, branch)
    if roots.size > 1:
        raise InversionError(
            f"{fit.y_name} = {y_measured:g} is reached at several {fit.x_name} values "
            f"{roots.tolist()} inside [{lo:g}, {hi:g}]: the response is not monotonic there; "
            "narrow the sweep range or choose a branch")
    x0 = float(roots[0])
    d = fit.degree
    slope = float(np.polyval(np.polyder(fit.coefficients), x0))
    if slope == 0:
        raise InversionError(f"the fit of {fit.y_name} is flat at {fit.x_name} = {x0:g}: "
                             "the measurement does not identify the parameter")
    g = -np.array([x0 ** (d - k) for k in range(d + 1)]) / slope
    u_meas = abs(float(u_y) / slope)
    u_fit = float(np.sqrt(max(g @ fit.covariance @ g, 0.0)))
    u = float(np.hypot(u_meas, u_fit))
    if method == "mc":
        rng = np.random.default_rng(seed)
        thetas = rng.multivariate_normal(fit.coefficients, fit.covariance, size=n_mc,
                                         method="eigh")
        ys = float(y_measured) + float(u_y) * rng.standard_normal(n_mc)
        xs = np.full(n_mc, np.nan)
        span = hi - lo
        for i in range(n_mc):
            c = thetas[i].copy()
            c[-1] -= ys[i]
            r = np.roots(c)
            r = r[np.abs(r.imag) < 1e-9].real
            if r.size:
                # same branch: the root nearest the nominal one
                xs[i] = r[np.argmin(np.abs(r - x0))]
        ok = np.isfinite(xs) & (np.abs(xs - x0) < span)
        u = float(np.std(xs[ok], ddof=1)) if ok.sum() > 2 else float("nan")
    return Inversion(value=x0, u=u, u_measurement=u_meas, u_fit=u_fit,
                     y_measured=float(y_measured), u_y=float(u_y), r2=fit.r2,
                     coefficients=np.asarray(fit.coefficients), covariance=fit.covariance,
                     slope=slope, method=method, x_range=(lo, hi))
