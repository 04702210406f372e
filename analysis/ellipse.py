r"""The ellipse law ``(L/L_m)^2 + (tau/tau_m)^2 = 1`` by weighted least squares.

Snoeijer et al. (2006), doi:10.1103/PhysRevLett.96.098001, Eq. (7).
Written for ``L^2`` the law is linear in ``(1, tau^2)``:
``L^2 = c_0 + c_1 tau^2`` with ``c_0 = L_m^2`` and ``c_1 = -(L_m/tau_m)^2``,
so ``L_m = sqrt(c_0)`` and ``tau_m = sqrt(-c_0/c_1)``. The fit uses the
errors of ``L^2`` (which are close to Gaussian, unlike those of ``L`` near
tau_m) and the delta method for ``L_m, tau_m``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from ._common import (LinearFit, add_params, as_finite_real, as_float_array, as_stderr_array,
                      fit_with_known_errors)
from .errors import FitError, InvalidInputError

__all__ = ["EllipseFit", "fit_ellipse", "ellipse_L"]


def ellipse_L(tau, L_m: float, tau_m: float) -> np.ndarray:
    """``L(tau) = L_m sqrt(1 - (tau/tau_m)^2)`` (0 beyond tau_m)."""
    t = as_float_array(tau, "tau", ndim=None)
    L_m, tau_m = as_finite_real(L_m, "L_m"), as_finite_real(tau_m, "tau_m")
    if not (L_m >= 0 and tau_m > 0):
        raise InvalidInputError(f"ellipse_L needs L_m >= 0 and tau_m > 0; got L_m={L_m!r}, tau_m={tau_m!r}")
    return L_m * np.sqrt(np.clip(1.0 - (t / tau_m) ** 2, 0.0, None))


@dataclass(frozen=True)
class EllipseFit:
    """Weighted least-squares fit of the ellipse law.

    Attributes
    ----------
    L_m, L_m_stderr : float
        Size at tau = 0 (force units) and its error.
    tau_m, tau_m_stderr : float
        Fitted largest shear stress and its error.
    cov_Lm_taum : float
        Covariance of (L_m, tau_m) by the delta method.
    c : (2,) float
        ``(c_0, c_1)`` of ``L^2 = c_0 + c_1 tau^2``; ``c_cov (2, 2)``.
    chi2, dof : float, int
        Of the fit to ``L^2`` with the given errors.
    tau_m_exact : float or None
        The LP value, when given.
    residuals : DataFrame
        Per point: ``tau, L2, L2_stderr, L2_fit, residual, pull, used``.
    """

    L_m: float
    L_m_stderr: float
    tau_m: float
    tau_m_stderr: float
    cov_Lm_taum: float
    c: np.ndarray
    c_cov: np.ndarray
    chi2: float
    dof: int
    tau_m_exact: float | None
    residuals: pd.DataFrame
    fit: LinearFit

    @property
    def chi2_dof(self) -> float:
        return self.chi2 / self.dof if self.dof > 0 else np.nan

    def table(self, params: Mapping[str, Any] | None = None) -> pd.DataFrame:
        """One tidy row: ``L_m, L_m_stderr, tau_m_fit, tau_m_fit_stderr,
        tau_m_exact, tau_m_diff, tau_m_pull, chi2, dof, chi2_dof, n_points``.

        ``tau_m_pull = (tau_m_fit - tau_m_exact) / tau_m_fit_stderr``;
        ``*_stderr_scaled`` are the errors times ``sqrt(max(1, chi2/dof))``
        (use them when the law is only approximate, chi2/dof >> 1).
        """
        birge = np.sqrt(max(1.0, self.chi2_dof)) if np.isfinite(self.chi2_dof) else np.nan
        if not np.isfinite(self.tau_m_stderr):
            birge = 1.0       # unknown errors stay inf
        ex = np.nan if self.tau_m_exact is None else float(self.tau_m_exact)
        row = dict(L_m=self.L_m, L_m_stderr=self.L_m_stderr, L_m_stderr_scaled=self.L_m_stderr * birge,
                   tau_m_fit=self.tau_m, tau_m_fit_stderr=self.tau_m_stderr,
                   tau_m_fit_stderr_scaled=self.tau_m_stderr * birge,
                   tau_m_exact=ex, tau_m_diff=self.tau_m - ex,
                   tau_m_pull=((self.tau_m - ex) / self.tau_m_stderr
                               if np.isfinite(self.tau_m_stderr) else np.nan),
                   chi2=self.chi2, dof=self.dof, chi2_dof=self.chi2_dof,
                   n_points=int(self.residuals["used"].sum()))
        return add_params(pd.DataFrame([row]), params)


def fit_ellipse(tau, L2=None, L2_stderr=None, *, tau_m_exact: float | None = None) -> EllipseFit:
    r"""Fit ``(L/L_m)^2 + (tau/tau_m)^2 = 1`` to ``L^2(tau)`` with errors.

    Parameters
    ----------
    tau : (n,) float or DataFrame
        Shear stresses, or a table from :func:`analysis.size_sweep` (columns
        ``tau, L2, L2_stderr``; then `L2`, `L2_stderr` are not given and
        `tau_m_exact` defaults to the tau of its exact row, if any).
    L2, L2_stderr : (n,) float
        ``L^2`` and its standard error (> 0 for points used in the fit).
    tau_m_exact : float, optional
        The LP tau_m, for comparison only.

    Returns
    -------
    EllipseFit

    Notes
    -----
    Points with ``L2_stderr == 0`` (the exact ``L(tau_m) = 0`` of a single
    network) are not fitted, since they would pin ``tau_m^fit`` to the LP
    value that the fit is meant to be compared with; their residual is
    reported. Points with an infinite error (a run that did not converge)
    are left out with an :class:`AnalysisWarning`; with fewer than two
    finite errors the fit is unweighted and ``L_m, tau_m`` carry infinite
    errors. Model: WLS on ``(1, tau^2)`` with weights ``1/L2_stderr^2``;
    ``cov(c) = (X^T W X)^{-1}``. Delta method:
    ``var L_m = var c_0 / (4 c_0)``;
    ``grad tau_m = (1 / (2 tau_m)) (-1/c_1, c_0/c_1^2)``.

    Raises
    ------
    FitError
        Fewer than two distinct taus, or a fit with ``c_0 <= 0`` or
        ``c_1 >= 0`` (no ellipse: L^2 does not fall with tau).

    Examples
    --------
    Points on the ellipse ``L_m = 10, tau_m = 0.4``, each with error 1 in ``L^2``:

    >>> import numpy as np
    >>> from analysis import fit_ellipse
    >>> tau = np.array([0.0, 0.1, 0.2, 0.3])
    >>> fit = fit_ellipse(tau, 100.0 * (1 - (tau / 0.4) ** 2), np.ones(4), tau_m_exact=0.4)
    >>> round(fit.L_m, 6), round(fit.tau_m, 6), fit.dof
    (10.0, 0.4, 2)
    >>> round(fit.L_m_stderr, 4), round(fit.tau_m_stderr, 5)
    (0.0354, 0.00371)
    """
    t, y, s, tau_m_exact = _ellipse_inputs(tau, L2, L2_stderr, tau_m_exact)
    # zero-error points are exact (L(tau_m) = 0 of a single network): not fitted
    cand = s > 0
    if np.unique(t[cand] ** 2).size < 2:
        raise FitError(f"fit_ellipse needs >= 2 distinct |tau| with L2_stderr > 0; got {t[cand].tolist()}")
    X = np.stack([np.ones(cand.sum()), t[cand] ** 2], axis=1)
    fit, used_c = fit_with_known_errors(X, y[cand], s[cand], what="fit_ellipse")
    used = np.zeros(t.size, bool)
    used[np.flatnonzero(cand)[used_c]] = True
    c0, c1 = fit.coef
    if not (c0 > 0 and c1 < 0):
        raise FitError(f"ellipse fit gives L^2 = {c0:.6g} + ({c1:.6g}) tau^2: no ellipse "
                       "(needs L_m^2 > 0 and a negative tau^2 coefficient)")
    L_m, tau_m, var_L, var_t, cov_lt = _axes_with_errors(c0, c1, fit.cov)
    y_fit = c0 + c1 * t**2
    with np.errstate(divide="ignore", invalid="ignore"):
        pull = np.where(s > 0, (y - y_fit) / s, np.nan)
    resid = pd.DataFrame({"tau": t, "L2": y, "L2_stderr": s, "L2_fit": y_fit,
                          "residual": y - y_fit, "pull": pull, "used": used})
    return EllipseFit(L_m=float(L_m), L_m_stderr=float(np.sqrt(var_L)),
                      tau_m=float(tau_m), tau_m_stderr=float(np.sqrt(var_t)),
                      cov_Lm_taum=float(cov_lt), c=fit.coef.copy(), c_cov=fit.cov.copy(),
                      chi2=fit.chi2, dof=fit.dof,
                      tau_m_exact=None if tau_m_exact is None else float(tau_m_exact),
                      residuals=resid, fit=fit)


def _ellipse_inputs(tau, L2, L2_stderr, tau_m_exact) -> tuple:
    """``(tau, L2, L2_stderr, tau_m_exact)`` of :func:`fit_ellipse` from arrays or a
    :func:`analysis.size_sweep` table, validated."""
    if isinstance(tau, pd.DataFrame):
        df = tau
        for col in ("tau", "L2", "L2_stderr"):
            if col not in df.columns:
                raise InvalidInputError(f"fit_ellipse: table lacks column {col!r}; has {list(df.columns)}")
        if tau_m_exact is None and "exact" in df.columns and df["exact"].any():
            tau_m_exact = float(df.loc[df["exact"].astype(bool), "tau"].max())
        t, y, s = df["tau"].to_numpy(float), df["L2"].to_numpy(float), df["L2_stderr"].to_numpy(float)
    else:
        if L2 is None or L2_stderr is None:
            raise InvalidInputError("fit_ellipse: give L2 and L2_stderr with a tau array")
        t, y, s = tau, L2, L2_stderr
    t = as_float_array(t, "tau")
    y = as_float_array(y, "L2")
    # an infinite error is allowed (a run that did not converge); nan and < 0 are not
    s = as_stderr_array(s, "L2_stderr")
    if tau_m_exact is not None:
        tau_m_exact = as_finite_real(tau_m_exact, "tau_m_exact")
    if not (t.shape == y.shape == s.shape):
        raise InvalidInputError(f"tau, L2, L2_stderr must have one shape; got {t.shape}, {y.shape}, {s.shape}")
    return t, y, s, tau_m_exact


def _axes_with_errors(c0: float, c1: float, C) -> tuple:
    """``L_m = sqrt(c0)``, ``tau_m = sqrt(-c0/c1)`` and, by the delta method, ``var L_m,
    var tau_m, cov(L_m, tau_m)`` from the covariance ``C`` of ``(c0, c1)`` (infinite when
    ``C`` is: an unweighted fallback fit)."""
    L_m = np.sqrt(c0)
    tau_m = np.sqrt(-c0 / c1)
    g_L = np.array([1.0 / (2.0 * L_m), 0.0])
    g_t = np.array([-1.0 / c1, c0 / c1**2]) / (2.0 * tau_m)
    if not np.all(np.isfinite(C)):
        # unweighted fallback: the values stand, their errors are unknown
        var_L = var_t = np.inf
        cov_lt = np.nan
    else:
        var_L, var_t, cov_lt = g_L @ C @ g_L, g_t @ C @ g_t, g_L @ C @ g_t
    return L_m, tau_m, var_L, var_t, cov_lt
