"""Shared private helpers of :mod:`analysis`: input validation, tidy-frame
parameters, and the weighted linear least-squares core used by every fit."""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from polytope.validation import check_array, check_scalar, plain

from .errors import AnalysisWarning, FitError, InvalidInputError

#: parameter columns that a tidy table carries when they are known
PARAM_COLUMNS = ("N", "z", "tau", "seed")


def as_float_array(x, name: str, *, ndim: int | None = 1, finite: bool = True,
                   nonneg: bool = False) -> np.ndarray:
    """A float64 private copy of `x`, validated by :func:`polytope.validation.check_array`.

    ``finite`` refuses nan and inf, ``nonneg`` negative entries; the error
    (:class:`InvalidInputError`) names `name` and the first bad entry.
    """
    lo = 0.0 if nonneg else None
    a = check_array(name, x, ndim=ndim, finite=False, copy=True, error=InvalidInputError)
    if a.ndim == 0:
        # a scalar: the message shows its value (an array's names its first bad entry)
        v = float(a)
        if (finite and not np.isfinite(v)) or (nonneg and v < 0):
            raise InvalidInputError(f"{name} must be {'finite' if finite else 'a number'}"
                                    f"{' and >= 0' if nonneg else ''}; got {v!r}")
        return a
    return check_array(name, a, finite=finite, lo=lo, error=InvalidInputError)


def as_stderr_array(x, name: str, *, ndim: int | None = 1) -> np.ndarray:
    """Standard errors: >= 0, ``inf`` allowed (the sampler's "unknown" for an
    unconverged run), ``nan`` refused (:func:`polytope.validation.check_array`)."""
    return check_array(name, x, ndim=ndim, allow_inf=True, lo=0.0, copy=True, error=InvalidInputError)


def as_finite_real(x, name: str, *, lo=None, hi=None, lo_open: bool = False,
                   hi_open: bool = False, must: str = "finite, a real number") -> float:
    """A finite real scalar as float, within optional bounds (:func:`polytope.validation.check_scalar`).

    Strings, complex numbers, bools, nan and inf are refused; the message reads
    ``"{name} must be {must}; got {x}"`` (plus the type for a non-number).
    """
    text = f"{{name}} must be {must}; got {{value!r}}"
    return check_scalar(name, x, kind="float", lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open,
                        error=InvalidInputError, message=text, type_message=text + " ({type})")


def as_positive_int(n, name: str, *, minimum: int = 1) -> int:
    """An integer argument ``>= minimum`` as int (bools refused); the error names `name`."""
    return check_scalar(name, n, kind="int", lo=minimum, error=InvalidInputError)


def check_same_length(**arrays) -> int:
    """All arrays share their first dimension; return it."""
    lengths = {k: len(v) for k, v in arrays.items() if v is not None}
    if len(set(lengths.values())) > 1:
        raise InvalidInputError(f"arguments must have the same length; got {lengths}")
    return next(iter(lengths.values()))


def get_attr(obj, attr: str, what: str):
    """`obj.attr` or a named error saying which object lacks which field."""
    try:
        return getattr(obj, attr)
    except AttributeError as e:
        raise InvalidInputError(
            f"{what} has no attribute {attr!r} (got an object of type {type(obj).__name__})") from e


def get_observable(result, name: str, required: tuple[str, ...]):
    """Fetch ``result.observables[name]`` (or accept the observable itself).

    `result` is a :class:`polytope.sampling.SampleResult` (anything with an
    ``observables`` mapping) or directly an observable result carrying the
    attributes in `required`.
    """
    if hasattr(result, "observables"):
        obs = result.observables
        if name not in obs:
            raise InvalidInputError(
                f"observable {name!r} is not in the sample result; available: {sorted(obs)}")
        obj = obs[name]
    else:
        obj = result
    missing = [a for a in required if not hasattr(obj, a)]
    if missing:
        raise InvalidInputError(
            f"observable {name!r} lacks the fields {missing} (type {type(obj).__name__})")
    return obj


def add_params(df: pd.DataFrame, params: Mapping[str, Any] | None) -> pd.DataFrame:
    """Prepend parameter columns (N, z, tau, seed, ... when known) to `df`.

    Columns already present are not overwritten.
    """
    if not params:
        return df
    if not isinstance(params, Mapping):
        raise InvalidInputError(f"params must be a mapping (e.g. dict(N=1024, z=5.0)); got {params!r}")
    df = df.copy()
    front = []
    for k, v in params.items():
        if v is None or k in df.columns:
            continue
        df.insert(len(front), k, v)
        front.append(k)
    return df


@dataclass(frozen=True)
class LinearFit:
    """Result of a (weighted) linear least-squares fit ``y ~ X beta``.

    Attributes
    ----------
    coef : (p,) float
    cov : (p, p) float
        Covariance from the given standard errors, ``(X^T W X)^{-1}`` with
        ``W = diag(1/sigma^2)``; ``nan`` when no errors were given.
    cov_robust : (p, p) float
        Heteroscedasticity-consistent (HC1 sandwich) covariance built from the
        residuals; valid whatever the weights, includes scatter the given
        errors do not describe.
    residuals : (n,) float
        ``y - X coef``.
    chi2 : float
        ``sum(residuals^2 / sigma^2)`` (``nan`` without errors).
    dof : int
        ``n - p``.
    """

    coef: np.ndarray
    cov: np.ndarray
    cov_robust: np.ndarray
    residuals: np.ndarray
    chi2: float
    dof: int

    @property
    def stderr(self) -> np.ndarray:
        return np.sqrt(np.diag(self.cov))

    @property
    def stderr_robust(self) -> np.ndarray:
        return np.sqrt(np.diag(self.cov_robust))

    @property
    def chi2_dof(self) -> float:
        return self.chi2 / self.dof if self.dof > 0 else np.nan

    @property
    def stderr_scaled(self) -> np.ndarray:
        """Errors inflated by the Birge ratio ``sqrt(max(1, chi2/dof))``."""
        r = self.chi2_dof
        if not np.isfinite(r):
            return np.where(np.isinf(self.stderr), np.inf, np.nan)
        return self.stderr * np.sqrt(max(1.0, r))


def linear_fit(X, y, sigma=None, *, fit_weights=None, what: str = "fit") -> LinearFit:
    """Weighted linear least squares with model and sandwich covariances.

    Parameters
    ----------
    X : (n, p) float
        Design matrix.
    y : (n,) float
    sigma : (n,) float, optional
        Standard errors of `y` (> 0). They define the model covariance and chi2.
    fit_weights : (n,) float, optional
        Weights used to *solve* the fit; default ``1/sigma^2`` (or ones).
    what : str
        Name used in error messages.

    Raises
    ------
    FitError
        Fewer points than parameters, or a rank-deficient design.
    """
    X = np.asarray(X, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    n, p = X.shape
    if n < p:
        raise FitError(f"{what}: {n} points cannot determine {p} parameters")
    if sigma is not None:
        sigma = np.asarray(sigma, dtype=np.float64)
        if np.any(~(sigma > 0)) or not np.all(np.isfinite(sigma)):
            raise FitError(f"{what}: standard errors must be finite and > 0; got min {plain(np.min(sigma))!r}")
    if fit_weights is None:
        w = 1.0 / sigma**2 if sigma is not None else np.ones(n)
    else:
        w = np.asarray(fit_weights, dtype=np.float64)
    sw = np.sqrt(w)
    Xw = X * sw[:, None]
    # Solve through a QR-based lstsq; (X^T W X)^{-1} from the pseudo-inverse of Xw
    coef, _, rank, sv = np.linalg.lstsq(Xw, y * sw, rcond=None)
    if rank < p or sv[-1] <= 1e-12 * sv[0]:
        raise FitError(f"{what}: design matrix is rank deficient (rank {rank} < {p} parameters)")
    bread = np.linalg.inv(Xw.T @ Xw)              # (X^T W X)^{-1}
    resid = y - X @ coef
    # Sandwich: bread X^T W diag(r^2) W X bread, with the HC1 small-sample factor
    meat = (X * (w * resid)[:, None]).T @ (X * (w * resid)[:, None])
    hc1 = n / (n - p) if n > p else np.nan
    cov_robust = hc1 * bread @ meat @ bread
    if sigma is not None:
        if fit_weights is None:
            cov = bread
        else:
            # solved with other weights: propagate the given errors exactly
            A = bread @ (X * w[:, None]).T          # coef = A y
            cov = (A * sigma**2) @ A.T
        chi2 = float(np.sum((resid / sigma) ** 2))
    else:
        cov = np.full((p, p), np.nan)
        chi2 = np.nan
    return LinearFit(coef=coef, cov=cov, cov_robust=cov_robust, residuals=resid,
                     chi2=chi2, dof=n - p)


def fit_with_known_errors(X, y, sigma, *, what: str, stacklevel: int = 3
                          ) -> tuple[LinearFit, np.ndarray]:
    """Weighted fit on the points whose error is known (finite).

    A run that did not converge reports infinite errors (``polytope.sample``).
    Such points get no weight: they are left out, with an
    :class:`AnalysisWarning`. If fewer points with a finite error remain than
    there are parameters, the fit is made unweighted on all points and every
    error of the result is ``inf`` (the values are estimates, their
    uncertainty is unknown).

    Returns
    -------
    (fit, used) : LinearFit and the (n,) bool mask of the points fitted.
    """
    X = np.asarray(X, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    sigma = np.asarray(sigma, dtype=np.float64)
    if np.any(np.isnan(sigma)) or np.any(sigma <= 0):
        raise FitError(f"{what}: standard errors must be > 0 (or inf); got {sigma.tolist()}")
    known = np.isfinite(sigma)
    p = X.shape[1]
    if known.all():
        return linear_fit(X, y, sigma, what=what), known
    n_unknown = int((~known).sum())
    if known.sum() >= p and np.linalg.matrix_rank(X[known]) == p:
        warnings.warn(f"{what}: {n_unknown} point(s) with an infinite standard error (runs that did "
                      "not converge) are left out of the fit", AnalysisWarning, stacklevel=stacklevel)
        return linear_fit(X[known], y[known], sigma[known], what=what), known
    warnings.warn(f"{what}: {n_unknown} of {sigma.size} points have an infinite standard error (runs "
                  "that did not converge); unweighted fit, all errors reported as inf",
                  AnalysisWarning, stacklevel=stacklevel)
    fit = linear_fit(X, y, what=what)
    inf = np.full((p, p), np.inf)
    return LinearFit(coef=fit.coef, cov=inf, cov_robust=inf, residuals=fit.residuals,
                     chi2=np.nan, dof=fit.dof), np.ones(y.size, bool)
