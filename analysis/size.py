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

from ._common import add_params, as_finite_real, as_float_array, get_attr
from .errors import InvalidInputError

__all__ = ["size_from_l2", "size_row", "size_sweep", "default_taus", "observables_for",
           "run_tau_sweep"]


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
    r"""``L(tau)`` over a sweep, ending with the exact point ``L(tau_m) = 0``.

    Parameters
    ----------
    items : sequence of (tau, SampleResult or None)
        Sampled points; ``None`` marks a point known to be a single force
        network (dimension 0), reported as ``L = 0 +- 0``.
    tau_m : float, optional
        The exact (LP) largest shear stress. When given, a row
        ``tau = tau_m, L = 0, L_stderr = 0, exact = True`` is appended (unless
        already present) and any ``tau > tau_m + tau_tol`` raises.

    Returns
    -------
    DataFrame
        Rows of :func:`size_row`, sorted by tau.

    Raises
    ------
    InvalidInputError
        Empty sweep, or a tau beyond tau_m (no force network carries it).
    """
    if len(items) == 0 and tau_m is None:
        raise InvalidInputError("size_sweep needs at least one (tau, result) or tau_m")
    rows = []
    for tau, res in items:
        if tau_m is not None and tau > tau_m + tau_tol:
            raise InvalidInputError(f"tau = {tau!r} exceeds tau_m = {tau_m!r}: F_tau is empty there")
        if res is None:
            rows.append(pd.DataFrame([dict(tau=float(tau), L2=0.0, L2_stderr=0.0, L=0.0,
                                           L_stderr=0.0, L_rel_error=np.nan, exact=True)]))
        else:
            rows.append(size_row(res, tau))
    if tau_m is not None:
        if not (np.isfinite(tau_m) and tau_m >= 0):
            raise InvalidInputError(f"tau_m must be finite and >= 0; got {tau_m!r}")
        if not any(abs(t - tau_m) <= tau_tol for t, _ in items):
            rows.append(pd.DataFrame([dict(tau=float(tau_m), L2=0.0, L2_stderr=0.0, L=0.0,
                                           L_stderr=0.0, L_rel_error=np.nan, exact=True)]))
    df = pd.concat(rows, ignore_index=True).sort_values("tau", ignore_index=True)
    return add_params(df, params)


def default_taus(tau_m: float, n_tau: int = 8) -> np.ndarray:
    """``n_tau`` equally spaced shear stresses ``k tau_m / n_tau``, k = 0..n_tau-1.

    The end point tau_m itself is exact (a single network) and is added by
    :func:`size_sweep`.
    """
    tau_m = as_finite_real(tau_m, "tau_m")
    if not tau_m > 0:
        raise InvalidInputError(f"tau_m must be finite and > 0; got {tau_m!r}")
    if int(n_tau) != n_tau or n_tau < 1:
        raise InvalidInputError(f"n_tau must be an integer >= 1; got {n_tau!r}")
    return tau_m * np.arange(int(n_tau)) / int(n_tau)


def observables_for(network, tau: float | None = None, *, n_angle_bins: int = 16, edges=None,
                    thresholds=None, hist_name: str = "p_phi_f", mean_name: str = "fbar") -> tuple:
    """The observables of the paper's figures for one contact network.

    Parameters
    ----------
    network : ContactNetwork
        Its ``phi (n_contacts,)`` labels the force coordinates.
    tau : float, optional
        Unused (the signature fits :func:`run_tau_sweep`'s factory).
    n_angle_bins : int
        Angle bins on ``[0, pi)`` for ``P_phi(f)`` and ``fbar(phi)``.
    edges : (n_bins + 1,) float, optional
        Force bins; default :func:`analysis.force_edges` (first bin
        ``[0, 1e-3)`` = the zero peak).
    thresholds : float or sequence, optional
        Relative thresholds of ``z_eff``; default
        :data:`analysis.coordination.DEFAULT_THRESHOLDS`.

    Returns
    -------
    tuple
        ``LabelHistogram(name=hist_name)``, ``LabelMean(name=mean_name)`` and
        one ``Threshold`` per threshold (names from
        :func:`analysis.threshold_name`).
    """
    from polytope.sampling import LabelHistogram, LabelMean  # noqa: PLC0415

    from .angular import angle_labels, force_edges  # noqa: PLC0415
    from .coordination import DEFAULT_THRESHOLDS, threshold_observables  # noqa: PLC0415

    labels = angle_labels(get_attr(network, "phi", "network"), n_angle_bins)
    e = force_edges() if edges is None else as_float_array(edges, "edges")
    thr = DEFAULT_THRESHOLDS if thresholds is None else thresholds
    return (LabelHistogram(labels, e, name=hist_name, n_labels=n_angle_bins),
            LabelMean(labels, name=mean_name, n_labels=n_angle_bins),
            *threshold_observables(thr))


def run_tau_sweep(network, taus=None, *, n_tau: int = 8, observables=None, rng=None,
                  progress: bool = False, **sample_kwargs) -> tuple[float, list[tuple[float, Any]]]:
    """Sample the force spaces ``F_tau`` of one contact network over a sweep.

    Parameters
    ----------
    network : yielding.ContactNetwork
    taus : (k,) float, optional
        Shear stresses; default :func:`default_taus` ``(tau_m, n_tau)``.
    observables : callable, optional
        ``observables(network, tau) -> tuple`` of observables to record
        (e.g. :func:`observables_for`); default none.
    rng : seed or Generator
        One independent child stream per tau (``rng.spawn``).
    **sample_kwargs
        Passed to :func:`polytope.sample` (``n_steps``, ``time_budget``,
        ``target_rel_error``, ``chains``...).

    Returns
    -------
    tau_m : float
        The exact largest shear stress (``yield_stress(network).tau_max``).
    items : list of (tau, SampleResult)
        Ready for :func:`size_sweep` and the other sweep tables.
    """
    from polytope import sample          # noqa: PLC0415 - heavy, pipeline only
    from yielding import force_space, yield_stress  # noqa: PLC0415

    rng = np.random.default_rng(rng)
    tau_m = float(yield_stress(network).tau_max)
    taus = default_taus(tau_m, n_tau) if taus is None else as_float_array(taus, "taus")
    if np.any(taus > tau_m) or np.any(taus < 0):
        raise InvalidInputError(f"taus must lie in [0, tau_m = {tau_m!r}]; got {taus.tolist()}")
    items = []
    children = rng.spawn(len(taus))
    it = taus
    if progress:
        from tqdm.auto import tqdm  # noqa: PLC0415
        it = tqdm(taus, desc="tau sweep")
    for tau, child in zip(it, children):
        P = force_space(network, float(tau))
        obs = tuple(observables(network, float(tau))) if observables is not None else ()
        res = sample(P, observables=obs, rng=child, **sample_kwargs)
        items.append((float(tau), res))
    return tau_m, items
