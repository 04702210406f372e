r"""Scalings across coordination number: ``L_m ~ sqrt(N (z - z_c))`` and
``tau_m ~ 2 (z - z_c) / z`` (Snoeijer et al. 2006,
doi:10.1103/PhysRevLett.96.098001, Eqs. 8-9, z_c = 4 for frictionless disks).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from ._common import add_params, as_float_array, as_stderr_array, fit_with_known_errors, linear_fit
from .errors import FitError, InvalidInputError

__all__ = ["Z_C", "L_m_prediction", "tau_m_prediction", "scaling_table", "fit_proportional",
           "fit_scalings", "SPREAD_VALUES", "tau_m_spread", "tau_m_spread_fit"]

#: isostatic coordination number of frictionless disks in 2D
Z_C = 4.0


def L_m_prediction(N, z, z_c: float = Z_C) -> np.ndarray:
    """``sqrt(N (z - z_c))`` (force units); nan where z < z_c."""
    N = as_float_array(N, "N", ndim=None)
    z = as_float_array(z, "z", ndim=None)
    if np.any(N <= 0):
        raise InvalidInputError(f"N must be > 0; got {N.tolist()}")
    with np.errstate(invalid="ignore"):
        return np.sqrt(N * (z - z_c))


def tau_m_prediction(z, z_c: float = Z_C) -> np.ndarray:
    """``2 (z - z_c) / z``."""
    z = as_float_array(z, "z", ndim=None)
    if np.any(z <= 0):
        raise InvalidInputError(f"z must be > 0; got {z.tolist()}")
    return 2.0 * (z - z_c) / z


def scaling_table(rows: pd.DataFrame | Sequence[Mapping[str, Any]], *, z_c: float = Z_C,
                  N_col: str = "N_particles") -> pd.DataFrame:
    r"""The closing table ``(z, tau_m LP, tau_m fit, 2(z-4)/z, L_m, sqrt(N(z-4)))``.

    Parameters
    ----------
    rows : DataFrame or sequence of mappings
        One row per packing with at least ``z`` and ``N`` (particles in the
        packing, for labels) and any of ``tau_m_exact``, ``tau_m_fit``,
        ``tau_m_fit_stderr``, ``L_m``, ``L_m_stderr`` (e.g. the rows of
        :meth:`EllipseFit.table` with ``params=dict(N=..., z=...)``).
        ``z`` should be the measured coordination of the non-rattler network.
    N_col : str
        Column giving the particle number used in ``sqrt(N (z - z_c))``: the
        paper's N counts the grains that carry the forces, so by default the
        non-rattlers ``N_particles`` when present, else ``N``.

    Returns
    -------
    DataFrame
        The input columns plus ``tau_m_pred = 2 (z - z_c)/z``,
        ``L_m_pred = sqrt(N (z - z_c))`` and the ratios ``tau_m_exact_ratio``,
        ``tau_m_fit_ratio``, ``L_m_ratio`` (measured / predicted), with errors
        where the measured value has one; sorted by z.
    """
    df = pd.DataFrame(list(rows)) if not isinstance(rows, pd.DataFrame) else rows.copy()
    for col in ("z", "N"):
        if col not in df.columns:
            raise InvalidInputError(f"scaling_table: rows lack column {col!r}; have {list(df.columns)}")
    n_used = df[N_col] if N_col in df.columns else df["N"]
    df["tau_m_pred"] = tau_m_prediction(df["z"].to_numpy(float), z_c)
    df["L_m_pred"] = L_m_prediction(n_used.to_numpy(float), df["z"].to_numpy(float), z_c)
    if "tau_m_exact" in df.columns:
        df["tau_m_exact_ratio"] = df["tau_m_exact"] / df["tau_m_pred"]
    if "tau_m_fit" in df.columns:
        df["tau_m_fit_ratio"] = df["tau_m_fit"] / df["tau_m_pred"]
        if "tau_m_fit_stderr" in df.columns:
            df["tau_m_fit_ratio_stderr"] = df["tau_m_fit_stderr"] / df["tau_m_pred"]
    if "L_m" in df.columns:
        df["L_m_ratio"] = df["L_m"] / df["L_m_pred"]
        if "L_m_stderr" in df.columns:
            df["L_m_ratio_stderr"] = df["L_m_stderr"] / df["L_m_pred"]
    return df.sort_values("z", ignore_index=True)


def fit_proportional(x, y, y_stderr=None, *, what: str = "y = A x") -> dict[str, float]:
    r"""One-parameter fit ``y = A x`` (through the origin).

    Parameters
    ----------
    x, y : (n,) float
    y_stderr : (n,) float, optional
        Errors of y (inf = unknown: no weight). With errors: weighted least squares, ``A_stderr`` from
        the errors and ``A_stderr_scaled`` inflated by ``sqrt(max(1,
        chi2/dof))``. Without (exact values such as the LP tau_m): ordinary
        least squares, ``A_stderr`` from the residual scatter
        (``s^2 / sum x^2``), i.e. how well a single A describes the points.

    Returns
    -------
    dict
        ``A, A_stderr, A_stderr_scaled, chi2, dof, chi2_dof, rms_rel_dev, n_points``.
    """
    x = as_float_array(x, "x")
    y = as_float_array(y, "y")
    if x.shape != y.shape:
        raise InvalidInputError(f"x and y must have one shape; got {x.shape}, {y.shape}")
    if x.size < 1 or not np.any(x != 0):
        raise FitError(f"{what}: needs at least one point with x != 0")
    if y_stderr is not None:
        s = as_stderr_array(y_stderr, "y_stderr")
        if s.shape != y.shape:
            raise InvalidInputError(f"y_stderr must have shape {y.shape}; got {s.shape}")
        # points with an infinite error (unconverged runs) get no weight
        fit, _ = fit_with_known_errors(x[:, None], y, s, what=what)
        A, se, sc, chi2 = fit.coef[0], fit.stderr[0], fit.stderr_scaled[0], fit.chi2
    else:
        fit = linear_fit(x[:, None], y, what=what)
        A = fit.coef[0]
        chi2 = np.nan
        if fit.dof > 0:
            s2 = float(fit.residuals @ fit.residuals) / fit.dof
            se = np.sqrt(s2 / float(x @ x))
        else:
            se = np.nan
        sc = se
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = (y - A * x) / (A * x)
    return dict(A=float(A), A_stderr=float(se), A_stderr_scaled=float(sc), chi2=float(chi2),
                dof=int(fit.dof), chi2_dof=float(chi2 / fit.dof) if fit.dof > 0 else np.nan,
                rms_rel_dev=float(np.sqrt(np.nanmean(rel**2))), n_points=int(x.size))


def fit_scalings(table: pd.DataFrame, *, params: Mapping[str, Any] | None = None) -> pd.DataFrame:
    """One-parameter fits of the scaling laws on a :func:`scaling_table`.

    Parameters
    ----------
    table : DataFrame
        From :func:`scaling_table` (columns ``L_m_pred``, ``tau_m_pred`` and
        any of ``L_m(_stderr)``, ``tau_m_fit(_stderr)``, ``tau_m_exact``).
    params : mapping, optional
        Added as columns.

    Returns
    -------
    DataFrame
        One row per law present: ``law`` in ``{"L_m = A sqrt(N(z-4))",
        "tau_m_fit = A 2(z-4)/z", "tau_m_exact = A 2(z-4)/z"}`` with the
        columns of :func:`fit_proportional`. ``A = 1`` is the paper's claim.

    Examples
    --------
    A synthetic table: the LP tau_m on the law, L_m 10 % above it:

    >>> import numpy as np
    >>> import pandas as pd
    >>> from analysis import fit_scalings, scaling_table
    >>> z = np.array([4.5, 5.0, 5.5, 6.0])
    >>> rows = pd.DataFrame(dict(z=z, N=64, tau_m_exact=2 * (z - 4) / z,
    ...                          L_m=1.1 * np.sqrt(64 * (z - 4)), L_m_stderr=0.1))
    >>> laws = fit_scalings(scaling_table(rows))
    >>> laws[["law", "A", "n_points"]].round(6).values.tolist()
    [['L_m = A sqrt(N(z-4))', 1.1, 4], ['tau_m_exact = A 2(z-4)/z', 1.0, 4]]
    """
    out = []
    if "L_m" in table.columns:
        r = fit_proportional(table["L_m_pred"], table["L_m"],
                             table["L_m_stderr"] if "L_m_stderr" in table.columns else None,
                             what="L_m scaling")
        out.append(dict(law="L_m = A sqrt(N(z-4))", **r))
    if "tau_m_fit" in table.columns:
        r = fit_proportional(table["tau_m_pred"], table["tau_m_fit"],
                             table["tau_m_fit_stderr"] if "tau_m_fit_stderr" in table.columns else None,
                             what="tau_m (fit) scaling")
        out.append(dict(law="tau_m_fit = A 2(z-4)/z", **r))
    if "tau_m_exact" in table.columns:
        r = fit_proportional(table["tau_m_pred"], table["tau_m_exact"], None,
                             what="tau_m (LP) scaling")
        out.append(dict(law="tau_m_exact = A 2(z-4)/z", **r))
    if not out:
        raise InvalidInputError("fit_scalings: table has none of L_m, tau_m_fit, tau_m_exact")
    return add_params(pd.DataFrame(out), params)


#: Per-packing quantities of the tau_m spread combined over the packings of one z
#: (the exact yield interval of each packing and what follows from it).
SPREAD_VALUES = ("z", "tau_m_exact", "tau_m_pred", "tau_m_ratio", "tau_min_exact",
                 "z_vertex_at_tau_m", "zero_in_interval")


def tau_m_spread(per: pd.DataFrame) -> pd.DataFrame:
    """Per z, the packing-to-packing spread of the exact yield interval (Fig. 4d).

    Parameters
    ----------
    per : DataFrame
        One row per packing: ``z_target, role`` (``"main"`` for the build's
        own packing), ``seed`` and the columns of :data:`SPREAD_VALUES`
        (``z`` reached, ``tau_m_exact``, ``tau_m_pred = 2(z-4)/z``,
        ``tau_m_ratio``, ``tau_min_exact``, ``z_vertex_at_tau_m``,
        ``zero_in_interval``), all exact.

    Returns
    -------
    DataFrame
        One row per z (:func:`analysis.packing_mean` of each value):
        ``z_target, n_packings, z_mean, tau_m_main`` (the main packing's
        exact tau_m), ``tau_m_mean, tau_m_sd`` (packing standard deviation,
        ddof = 1), ``tau_m_sem = sd / sqrt(n)``, ``tau_m_ratio_mean,
        tau_m_ratio_sem`` (tau_m / (2(z-4)/z), own z), ``tau_min_mean,
        tau_min_sd, z_vertex_mean, z_vertex_sd, frac_zero_in_interval`` and
        ``tau_m_pred_mean, tau_m_pred_sd`` (2(z-4)/z over the packings).

    Examples
    --------
    >>> per = pd.DataFrame(dict(z_target=5.0, role=["main", "extra"], seed=[0, 9], z=[5.0, 5.2],
    ...                         tau_m_exact=[0.40, 0.44], tau_m_pred=[0.4, 2 * 1.2 / 5.2],
    ...                         tau_m_ratio=[1.0, 0.44 / (2 * 1.2 / 5.2)], tau_min_exact=[-0.3, -0.2],
    ...                         z_vertex_at_tau_m=[3.9, 3.8], zero_in_interval=[True, True]))
    >>> r = tau_m_spread(per).iloc[0]
    >>> int(r.n_packings), round(float(r.tau_m_mean), 6), round(float(r.tau_m_sd), 6), float(r.tau_m_main)
    (2, 0.42, 0.028284, 0.4)
    """
    from .packing_average import packing_mean

    d = per.assign(zero_in_interval=per["zero_in_interval"].astype(float))
    comb = packing_mean(d, list(SPREAD_VALUES), by=("z_target",), stderr={v: None for v in SPREAD_VALUES})
    rows = []
    for z, g in comb.groupby("z_target", sort=True):
        q = g.set_index("quantity")
        main = per[(per["z_target"] == z) & (per["role"] == "main")]
        rows.append(dict(
            z_target=float(z), n_packings=int(q.loc["tau_m_exact", "K"]),
            z_mean=q.loc["z", "mean"], tau_m_main=float(main["tau_m_exact"].iloc[0]),
            tau_m_mean=q.loc["tau_m_exact", "mean"], tau_m_sd=q.loc["tau_m_exact", "sd"],
            tau_m_sem=q.loc["tau_m_exact", "sem"],
            tau_m_ratio_mean=q.loc["tau_m_ratio", "mean"], tau_m_ratio_sem=q.loc["tau_m_ratio", "sem"],
            tau_min_mean=q.loc["tau_min_exact", "mean"], tau_min_sd=q.loc["tau_min_exact", "sd"],
            z_vertex_mean=q.loc["z_vertex_at_tau_m", "mean"],
            z_vertex_sd=q.loc["z_vertex_at_tau_m", "sd"],
            frac_zero_in_interval=q.loc["zero_in_interval", "mean"],
            tau_m_pred_mean=q.loc["tau_m_pred", "mean"], tau_m_pred_sd=q.loc["tau_m_pred", "sd"]))
    return pd.DataFrame(rows)


def tau_m_spread_fit(per: pd.DataFrame, spread: pd.DataFrame) -> pd.DataFrame:
    """``tau_m = a 2(z-4)/z`` over every packing, each with its z's packing sd as error.

    Weighted least squares through the origin (:func:`fit_proportional`) of
    the per-packing exact tau_m against each packing's own 2(z-4)/z; a z
    with fewer than two packings (no sd) is left out.

    Parameters
    ----------
    per : DataFrame
        One row per packing (as for :func:`tau_m_spread`).
    spread : DataFrame
        :func:`tau_m_spread` of `per`.

    Returns
    -------
    DataFrame
        One row: ``law, error`` (what the point errors are) and the columns of
        :func:`fit_proportional` (``A, A_stderr, A_stderr_scaled, chi2, dof,
        chi2_dof, rms_rel_dev, n_points``), ``n_z``.
    """
    sd = spread.set_index("z_target")["tau_m_sd"]
    err = per["z_target"].map(sd).to_numpy(float)
    ok = np.isfinite(err) & (err > 0)
    r = fit_proportional(per.loc[ok, "tau_m_pred"].to_numpy(float), per.loc[ok, "tau_m_exact"].to_numpy(float),
                         err[ok], what="tau_m (LP, every packing) scaling")
    return pd.DataFrame([dict(law="tau_m_exact (every packing) = A 2(z-4)/z",
                              error="packing sd of its z (ddof = 1)", **r,
                              n_z=int(per.loc[ok, "z_target"].nunique()))])
