r"""Finite-size scaling over packing ensembles: N -> infinity and z_c.

The paper's laws (Snoeijer et al., PRL 96, 098001 (2006),
doi:10.1103/PhysRevLett.96.098001, Eqs. 8-9),

    tau_m ~ 2 (z - z_c) / z,        L_m ~ sqrt(N (z - z_c)),   z_c = 4,

are stated for the thermodynamic limit and measured here on ensembles of
packings at several N.  The means over packings, with the sampling error
kept apart from the packing-to-packing spread, are
:func:`analysis.packing_average.packing_mean_wide`; the functions below fit
them across N and z:

:func:`power_law`
    ``y = A x^b`` by weighted least squares in ``ln y`` (e.g. ``sd(tau_m) ~ N^b``).
:func:`extrapolate`
    ``y(N) = y_inf + c N^-p`` for ``p = 1`` and ``p = 1/2``, with the form of
    lower chi2 marked ``chosen``.
:func:`fit_z_c`
    the coefficient A and z_c of either law, z_c free and fixed at 4.

Notes
-----
*Which error.*  The points are packing means with their two-level error
(:mod:`analysis.two_level`): the error of the mean over all packings of a
state point, from the between-packing variance and each packing's sampling
error.  A mean over one packing carries an error only when the packing
spread could be predicted from other sizes (``error_kind``); otherwise it
has none and is left out of the fits.

*The error of a standard deviation.*  For K values drawn from a normal
population the sample sd has relative standard error ``1/sqrt(2 (K - 1))``
(the ``sd_stderr`` of :func:`~analysis.packing_average.packing_mean_wide`);
:func:`power_law` fits ``ln sd`` with it.

*When a model fails.*  A fit describes its data when its chi^2 is not
improbable, ``p >= P_MIN`` (:data:`P_MIN` = 0.01); every table says so in
``describes_data``.  The Birge factor ``sqrt(chi2/dof)`` is applied to the
errors (``*_stderr_scaled``) only up to chi2/dof = :data:`BIRGE_MAX` = 3,
where scatter beyond the errors is plausibly an underestimate of them;
above it the scaled error is NaN: the model does not describe the data and
no rescaling makes its parameters a measurement.

*Which extrapolation.*  Corrections in 1/N (bulk) and in 1/sqrt(N) (a
boundary or fluctuation term) are both plausible for a periodic packing
and have the same number of parameters.  Both are returned; the difference
of their limits, ``forms_spread``, is the systematic error of the
extrapolation, and one form is ``chosen`` only when the data tell them
apart: its chi2 is lower by at least :data:`DELTA_CHI2` = 4 (a likelihood
ratio of e^2) and it describes the data.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from ._common import add_params, as_float_array, linear_fit
from .errors import FitError, InvalidInputError

__all__ = ["EXTRAPOLATIONS", "P_MIN", "BIRGE_MAX", "DELTA_CHI2", "power_law", "extrapolate", "fit_z_c"]

#: A fit describes its data when the chi2 probability is at least this.
P_MIN = 0.01
#: Largest chi2/dof at which errors are scaled by the Birge factor; above it the scaled error is NaN.
BIRGE_MAX = 3.0
#: chi2 difference by which one extrapolation form must beat the other to be chosen.
DELTA_CHI2 = 4.0

#: Forms of the finite-size correction: name -> exponent p of ``y_inf + c N^-p``.
EXTRAPOLATIONS = {"1/N": 1.0, "1/sqrt(N)": 0.5}


def _finite_points(x, y, s, what: str, minimum: int):
    x = as_float_array(x, "x")
    y = as_float_array(y, "y", finite=False)
    s = as_float_array(s, "y_stderr", finite=False)
    if not (x.shape == y.shape == s.shape):
        raise InvalidInputError(f"{what}: x, y and y_stderr must have one shape; got {x.shape}, {y.shape}, "
                                f"{s.shape}")
    ok = np.isfinite(y) & np.isfinite(s) & (s > 0)
    if ok.sum() < minimum:
        raise FitError(f"{what}: {int(ok.sum())} point(s) with a finite value and error > 0 (need {minimum})")
    return x[ok], y[ok], s[ok]


def _chi2_fields(fit) -> dict:
    from scipy.stats import chi2 as chi2_dist

    p = float(chi2_dist.sf(fit.chi2, fit.dof)) if fit.dof > 0 else np.nan
    return dict(chi2=float(fit.chi2), dof=int(fit.dof), chi2_dof=float(fit.chi2_dof), p_value=p,
                describes_data=bool(p >= P_MIN) if fit.dof > 0 else True)


def _scaled(fit, i: int) -> float:
    """Error of coefficient i times the Birge factor, NaN when chi2/dof > BIRGE_MAX (or no dof)."""
    if fit.dof <= 0 or not fit.chi2_dof <= BIRGE_MAX:
        return float("nan")
    return float(fit.stderr[i] * np.sqrt(max(1.0, fit.chi2_dof)))


def power_law(x, y, y_stderr, *, what: str = "power law") -> dict[str, float]:
    r"""Fit ``y = A x^b`` by weighted least squares of ``ln y = ln A + b ln x``.

    Parameters
    ----------
    x, y, y_stderr : (n,) float
        ``y > 0`` with its standard error (``sigma_ln y = se / y``); points
        with a non-finite value or error are left out.

    Returns
    -------
    dict
        ``A, A_stderr, b, b_stderr, b_stderr_scaled`` (by ``sqrt(max(1,
        chi2/dof))``, NaN above chi2/dof = :data:`BIRGE_MAX`), ``chi2, dof,
        chi2_dof, p_value, describes_data, n_points``.

    Examples
    --------
    >>> import numpy as np
    >>> N = np.array([256.0, 1024.0, 4096.0])
    >>> r = power_law(N, 3.0 * N ** -0.5, 0.01 * 3.0 * N ** -0.5)
    >>> round(r["b"], 10), round(r["A"], 10)
    (-0.5, 3.0)
    """
    x, y, s = _finite_points(x, y, y_stderr, what, 2)
    if np.any(x <= 0) or np.any(y <= 0):
        raise FitError(f"{what}: x and y must be > 0 for a power law")
    X = np.column_stack([np.ones_like(x), np.log(x)])
    fit = linear_fit(X, np.log(y), s / y, what=what)
    lnA, b = fit.coef
    se = fit.stderr
    return dict(A=float(np.exp(lnA)), A_stderr=float(np.exp(lnA) * se[0]), b=float(b), b_stderr=float(se[1]),
                b_stderr_scaled=_scaled(fit, 1), **_chi2_fields(fit), n_points=int(x.size))


def extrapolate(N, y, y_stderr, *, forms: Sequence[str] = tuple(EXTRAPOLATIONS),
                params: Mapping[str, Any] | None = None) -> pd.DataFrame:
    r"""``y(N) = y_inf + c N^-p`` for each correction form, with the spread of the forms as a systematic.

    Parameters
    ----------
    N, y, y_stderr : (n,) float
        Sizes, values (e.g. the packing mean of ``tau_m / (2(z-4)/z)``) and
        their errors (the sem over packings); points without a finite error
        are left out.
    forms : sequence of str
        Keys of :data:`EXTRAPOLATIONS`.
    params : mapping, optional
        Added as columns.

    Returns
    -------
    DataFrame
        One row per form: ``form, y_inf, y_inf_stderr, y_inf_stderr_scaled``
        (Birge-scaled, NaN above chi2/dof = :data:`BIRGE_MAX`), ``c,
        c_stderr, chi2, dof, chi2_dof, p_value, describes_data, n_points``,
        ``forms_spread`` (max - min of ``y_inf`` over the forms: the
        systematic error of the extrapolation) and ``chosen`` (True for the
        form whose chi2 is lower than every other's by :data:`DELTA_CHI2`
        and which describes the data; no row is chosen when the data do not
        tell the forms apart, or when a form has dof < 1).

    Raises
    ------
    FitError
        Fewer than 2 usable points.

    Examples
    --------
    >>> import numpy as np
    >>> N = np.array([256.0, 512.0, 1024.0, 2048.0])
    >>> t = extrapolate(N, 0.9 + 2.0 / N, np.full(4, 1e-4))
    >>> t[["form", "chosen", "describes_data"]].values.tolist()
    [['1/N', True, True], ['1/sqrt(N)', False, False]]
    >>> round(float(t["y_inf"].iloc[0]), 8)
    0.9
    """
    unknown = [f for f in forms if f not in EXTRAPOLATIONS]
    if unknown or not forms:
        raise InvalidInputError(f"forms must be among {list(EXTRAPOLATIONS)}; got {list(forms)}")
    x, yv, s = _finite_points(N, y, y_stderr, "extrapolation to N -> infinity", 2)
    if np.any(x <= 0):
        raise InvalidInputError(f"N must be > 0; got {x.tolist()}")
    rows = []
    for form in forms:
        X = np.column_stack([np.ones_like(x), x ** -EXTRAPOLATIONS[form]])
        fit = linear_fit(X, yv, s, what=f"extrapolation in {form}")
        rows.append(dict(form=form, y_inf=float(fit.coef[0]), y_inf_stderr=float(fit.stderr[0]),
                         y_inf_stderr_scaled=_scaled(fit, 0),
                         c=float(fit.coef[1]), c_stderr=float(fit.stderr[1]), **_chi2_fields(fit),
                         n_points=int(x.size)))
    t = pd.DataFrame(rows)
    t["forms_spread"] = float(t["y_inf"].max() - t["y_inf"].min())
    t["chosen"] = False
    if (t["dof"] >= 1).all():
        best = int(t["chi2"].idxmin())
        others = t["chi2"].drop(index=best)
        if t.loc[best, "describes_data"] and (others.empty or (others - t.loc[best, "chi2"] >= DELTA_CHI2).all()):
            t.loc[best, "chosen"] = True
    return add_params(t, params)


def fit_z_c(z, y, y_stderr, *, law: str, N=None, params: Mapping[str, Any] | None = None) -> pd.DataFrame:
    r"""The coefficient A and z_c of ``tau_m = A 2(z - z_c)/z`` or ``L_m = A sqrt(N (z - z_c))``.

    Both laws are linear after a change of variable: ``u = tau_m z / 2 = A z
    - A z_c`` and ``u = L_m^2 / N = A^2 z - A^2 z_c``, fitted by weighted
    least squares with ``sigma_u`` from ``sigma_y``; ``z_c`` and its error
    follow from the two coefficients and their covariance (delta method).

    Parameters
    ----------
    z : (n,) float
        Reached coordination numbers (e.g. the packing mean per (N, z)).
    y, y_stderr : (n,) float
        tau_m or L_m and their errors.
    law : {"tau_m", "L_m"}
    N : float or (n,) float
        Grains per packing; required for ``law = "L_m"``.
    params : mapping, optional

    Returns
    -------
    DataFrame
        Two rows, ``z_c_free`` False (z_c = 4 fixed) and True: ``law, A,
        A_stderr, z_c, z_c_stderr, chi2, dof, chi2_dof, p_value,
        describes_data, n_points``.

    Examples
    --------
    >>> import numpy as np
    >>> z = np.array([4.5, 5.0, 5.5, 6.0])
    >>> t = fit_z_c(z, 0.9 * 2 * (z - 3.9) / z, np.full(4, 1e-3), law="tau_m")
    >>> [round(float(v), 8) for v in t.loc[t.z_c_free, ["A", "z_c"]].iloc[0]]
    [0.9, 3.9]
    """
    if law not in ("tau_m", "L_m"):
        raise InvalidInputError(f"law must be 'tau_m' or 'L_m'; got {law!r}")
    zv, yv, s = _finite_points(z, y, y_stderr, f"{law} against z", 2)
    if law == "tau_m":
        u, su, power = yv * zv / 2.0, s * zv / 2.0, 1
    else:
        if N is None:
            raise InvalidInputError("fit_z_c: law 'L_m' needs N")
        Nv = np.broadcast_to(np.asarray(N, dtype=np.float64), np.shape(z))
        Nv = Nv[np.isfinite(np.asarray(y, float)) & np.isfinite(np.asarray(y_stderr, float))
                & (np.asarray(y_stderr, float) > 0)]
        u, su, power = yv ** 2 / Nv, 2.0 * yv * s / Nv, 2
    fixed = linear_fit((zv - 4.0)[:, None], u, su, what=f"{law} with z_c = 4")
    rows = [dict(law=law, z_c_free=False, **_coefficient(fixed.coef[0], fixed.stderr[0], power),
                 z_c=4.0, z_c_stderr=0.0, **_chi2_fields(fixed), n_points=int(zv.size))]
    if zv.size >= 3:
        free = linear_fit(np.column_stack([zv, np.ones_like(zv)]), u, su, what=f"{law} with z_c free")
        B, C = free.coef
        grad = np.array([C / B ** 2, -1.0 / B])          # z_c = -C / B
        rows.append(dict(law=law, z_c_free=True, **_coefficient(B, free.stderr[0], power), z_c=float(-C / B),
                         z_c_stderr=float(np.sqrt(grad @ free.cov @ grad)), **_chi2_fields(free),
                         n_points=int(zv.size)))
    return add_params(pd.DataFrame(rows), params)


def _coefficient(B: float, B_se: float, power: int) -> dict:
    """A from the fitted coefficient B = A^power."""
    if power == 1:
        return dict(A=float(B), A_stderr=float(B_se))
    if B <= 0:
        return dict(A=np.nan, A_stderr=np.nan)
    A = float(np.sqrt(B))
    return dict(A=A, A_stderr=float(B_se / (2.0 * A)))
