r"""Size of the force space, :math:`L(\tau)`, with errors, over a tau sweep.

``L^2 = <sum_c (f_c - f'_c)^2>`` over independent pairs of uniform force
networks equals ``2 sum_c Var f_c``, which the sampler returns as
``SampleResult.mean_sq_distance`` with its error (Snoeijer et al. 2006,
doi:10.1103/PhysRevLett.96.098001, Eq. 6).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from ._common import add_params, as_finite_real, as_float_array, as_positive_int, get_attr
from .errors import InvalidInputError

__all__ = ["size_from_l2", "size_row", "size_sweep", "default_taus"]


def size_from_l2(L2, L2_stderr) -> tuple[np.ndarray, np.ndarray]:
    r"""``L = sqrt(L^2)`` with its error by the delta method.

    Parameters
    ----------
    L2, L2_stderr : float or (n,) float
        Mean squared distance (force units squared) and its standard error.

    Returns
    -------
    L, L_stderr : ndarray
        ``L_stderr = L2_stderr / (2 L)``: first order in ``L2_stderr / L2``,
        good while the relative error of L^2 is small (the bias of sqrt is
        ``-L2_stderr^2 / (8 L^3)``, second order). ``L2 == 0`` with zero error
        is an exact point (``L = 0 +- 0``); ``L2 == 0`` with a non-zero error
        has no first-order error (``nan``). A non-finite ``L2_stderr`` (the
        sampler could not estimate it) gives a non-finite ``L_stderr``.
    """
    L2 = as_float_array(np.atleast_1d(L2), "L2", nonneg=True)
    # a sampler may report an unknown error (nan/inf, e.g. too few batches): propagate it
    se = as_float_array(np.atleast_1d(L2_stderr), "L2_stderr", finite=False)
    if np.any(se < 0):
        raise InvalidInputError(f"L2_stderr must be >= 0; got {se.tolist()}")
    if L2.shape != se.shape:
        raise InvalidInputError(f"L2 and L2_stderr must have the same shape; got {L2.shape}, {se.shape}")
    L = np.sqrt(L2)
    with np.errstate(divide="ignore", invalid="ignore"):
        Lse = np.where(L > 0, se / (2.0 * np.where(L > 0, L, 1.0)), np.where(se == 0, 0.0, np.nan))
    return L, Lse


def size_row(result, tau: float, *, params: Mapping[str, Any] | None = None) -> pd.DataFrame:
    """One tidy row of ``L(tau)`` from a :class:`SampleResult`.

    Returns
    -------
    DataFrame
        ``tau, L2, L2_stderr, L, L_stderr, L_rel_error, exact (False), ess,
        rhat, converged, n_steps, n_samples, chains, dim, method, cpu_time,
        wall_time`` and `params`.
    """
    tau = as_finite_real(tau, "tau")
    L2 = float(get_attr(result, "mean_sq_distance", "result"))
    se = float(get_attr(result, "mean_sq_distance_stderr", "result"))
    L, Lse = size_from_l2(L2, se)
    row = dict(tau=float(tau), L2=L2, L2_stderr=se, L=L[0], L_stderr=Lse[0],
               L_rel_error=(Lse[0] / L[0] if L[0] > 0 else np.nan), exact=False)
    for k in ("ess", "rhat", "converged", "n_steps", "n_samples", "chains", "dim", "method",
              "cpu_time", "wall_time"):
        row[k] = getattr(result, k, np.nan)
    return add_params(pd.DataFrame([row]), params)


def size_sweep(items: Sequence[tuple[float, Any]], *, tau_m: float | None = None,
               tau_tol: float = 1e-9, params: Mapping[str, Any] | None = None) -> pd.DataFrame:
    r"""``L(tau)`` over a sweep, one row per point.

    Parameters
    ----------
    items : sequence of (tau, SampleResult or None)
        Sampled points; ``None`` marks a point known to be a single force
        network (dimension 0), reported as ``L = 0 +- 0``.  At an end point of
        the interval the force space is the optimal face of the yield-stress
        LP, which is a single network only when that face is a vertex: pass
        its sampled result (or ``None`` for a vertex), never an assumed 0.
    tau_m : float, optional
        The exact (LP) largest shear stress: any ``tau > tau_m + tau_tol``
        raises (no force network carries it).

    Returns
    -------
    DataFrame
        Rows of :func:`size_row`, sorted by tau.

    Raises
    ------
    InvalidInputError
        Empty sweep, or a tau beyond tau_m (no force network carries it).
    """
    if len(items) == 0:
        raise InvalidInputError("size_sweep needs at least one (tau, result)")
    if tau_m is not None:
        tau_m = as_finite_real(tau_m, "tau_m", lo=0.0, must="finite and >= 0")
    rows = []
    for tau, res in items:
        if tau_m is not None and tau > tau_m + tau_tol:
            raise InvalidInputError(f"tau = {tau!r} exceeds tau_m = {tau_m!r}: F_tau is empty there")
        if res is None:
            rows.append(pd.DataFrame([dict(tau=float(tau), L2=0.0, L2_stderr=0.0, L=0.0,
                                           L_stderr=0.0, L_rel_error=np.nan, exact=True)]))
        else:
            rows.append(size_row(res, tau))
    df = pd.concat(rows, ignore_index=True).sort_values("tau", ignore_index=True)
    return add_params(df, params)


def default_taus(tau_m: float, n_tau: int = 8) -> np.ndarray:
    """``n_tau`` equally spaced shear stresses ``k tau_m / n_tau``, k = 0..n_tau-1.

    The end point tau_m itself is left out: there the force space is the
    optimal face of the yield-stress LP, sampled (or a single network) on its own.
    """
    tau_m = as_finite_real(tau_m, "tau_m", lo=0.0, lo_open=True, must="finite and > 0")
    n_tau = as_positive_int(n_tau, "n_tau")
    return tau_m * np.arange(n_tau) / n_tau
