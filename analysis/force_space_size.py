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

from polytope.validation import plain

from ._common import add_params, as_finite_real, as_float_array, as_positive_int, get_attr
from .errors import InvalidInputError

__all__ = ["size_from_l2", "size_row", "size_sweep", "default_taus", "approach_exponent", "local_slopes"]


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
            raise InvalidInputError(f"tau = {plain(tau)!r} exceeds tau_m = {tau_m!r}: F_tau is empty there")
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


def approach_exponent(eps, L2, L2_stderr, *, L2_face: float = 0.0, L2_face_stderr: float = 0.0,
                      eps_max: float = 0.1, params: Mapping[str, Any] | None = None) -> pd.DataFrame:
    r"""Exponent ``alpha`` of ``L^2 - L_face^2 ~ eps^(2 alpha)`` as ``eps = 1 - tau/tau_m -> 0``.

    Parameters
    ----------
    eps : (n,) float
        ``1 - tau / tau_m`` of each point, in (0, 1].
    L2, L2_stderr : (n,) float
        Mean squared distance and its standard error at each point (an
        infinite error marks a run that did not converge: left out).
    L2_face, L2_face_stderr : float
        ``L^2`` of the optimal face at ``tau_m`` (0 and 0 when the face is a
        single network).
    eps_max : float
        Only the points with ``eps <= eps_max`` are fitted (the approach).
    params : mapping, optional
        Added to the row.

    Returns
    -------
    DataFrame
        One row: ``alpha, alpha_stderr`` (from the given errors),
        ``alpha_stderr_scaled`` (Birge-scaled), ``log_prefactor``, ``chi2_dof``,
        ``n_points, eps_min, eps_max, L2_face`` and `params`.

    Raises
    ------
    FitError
        Fewer than two usable points (with a finite error and ``L^2 > L_face^2``).

    Notes
    -----
    What the geometry of a polytope predicts near its optimal face G
    depends on G's dimension k (:func:`local_slopes`): at a vertex (k = 0)
    F_tau is the slice of the vertex's tangent cone, ``L ~ eps`` exactly
    (alpha = 1), but only below the gap to the next vertex; on a face of
    dimension k > 0 the facets that bound G are oblique to the shear, G's
    extent in the slice moves linearly in eps and ``L^2 - L_G^2 ~ eps``
    (alpha = 1/2). A single exponent over a window is a mixture of the two
    wherever the window straddles the crossover; :func:`local_slopes` reads
    the exponent point by point. The ellipse law ``(L/L_m)^2 + (tau/tau_m)^2
    = 1`` of Snoeijer et al. (2006), doi:10.1103/PhysRevLett.96.098001, also
    gives ``alpha = 1/2`` near its end point. The fit
    is weighted least squares of ``ln(L^2 - L_G^2) = 2 alpha ln eps + c``
    with ``sigma_y = sqrt(se^2 + se_G^2) / (L^2 - L_G^2)`` (the face's error is
    common to all points; treating it as independent is conservative for
    ``alpha``).
    """
    from ._common import fit_with_known_errors
    from .errors import FitError

    e = as_float_array(eps, "eps")
    y2 = as_float_array(L2, "L2", nonneg=True)
    se = as_float_array(L2_stderr, "L2_stderr", finite=False)
    if not (e.shape == y2.shape == se.shape):
        raise InvalidInputError(f"eps, L2, L2_stderr must have the same length; got {e.size}, {y2.size}, {se.size}")
    if np.any((e <= 0) | (e > 1)):
        raise InvalidInputError(f"eps = 1 - tau/tau_m must lie in (0, 1]; got {e.tolist()}")
    face = as_finite_real(L2_face, "L2_face", lo=0.0, must="finite and >= 0")
    face_se = as_finite_real(L2_face_stderr, "L2_face_stderr", lo=0.0, must="finite and >= 0")
    emax = as_finite_real(eps_max, "eps_max", lo=0.0, lo_open=True, must="> 0")
    d = y2 - face
    use = (e <= emax) & (d > 0) & np.isfinite(se) & (se > 0)
    if use.sum() < 2:
        raise FitError(f"approach exponent: {int(use.sum())} usable point(s) with eps <= {emax:g} "
                       "(finite error, L^2 above the face's); need 2")
    y = np.log(d[use])
    sy = np.sqrt(se[use] ** 2 + face_se ** 2) / d[use]
    X = np.column_stack([2.0 * np.log(e[use]), np.ones(int(use.sum()))])
    fit, _ = fit_with_known_errors(X, y, sy, what="approach exponent")
    row = dict(alpha=float(fit.coef[0]), alpha_stderr=float(fit.stderr[0]),
               alpha_stderr_scaled=float(fit.stderr_scaled[0]), log_prefactor=float(fit.coef[1]),
               chi2_dof=float(fit.chi2_dof), n_points=int(use.sum()), eps_min=float(e[use].min()),
               eps_max=float(e[use].max()), L2_face=face)
    return add_params(pd.DataFrame([row]), params)


def local_slopes(eps, L2, L2_stderr, *, L2_face: float = 0.0, L2_face_stderr: float = 0.0,
                 params: Mapping[str, Any] | None = None) -> pd.DataFrame:
    r"""Local exponent ``2 alpha(eps) = d ln(L^2 - L_G^2) / d ln eps`` between consecutive points.

    Parameters
    ----------
    eps : (n,) float
        ``1 - tau / tau_m`` of each point, in (0, 1], distinct.
    L2, L2_stderr : (n,) float
        ``L^2`` and its standard error (an infinite error: a run that did not
        converge; the slopes it would enter are left out).
    L2_face, L2_face_stderr : float
        ``L_G^2`` of the optimal face at ``tau_m`` and its error (0, 0 for a
        vertex).
    params : mapping, optional
        Added to every row.

    Returns
    -------
    DataFrame
        One row per consecutive pair (sorted by eps): ``eps_lo, eps_hi,
        eps_mid`` (geometric mean), ``slope`` (= 2 alpha) and
        ``slope_stderr``, ``resolved`` (both differences ``L^2 - L_G^2`` at
        least 2 standard errors above zero; otherwise slope and error are
        NaN) and `params`.

    Raises
    ------
    InvalidInputError
        Arrays of different lengths, eps outside (0, 1] or repeated.

    Notes
    -----
    With ``d_i = L^2_i - L_G^2`` and ``r = ln(eps_hi / eps_lo)`` the slope is
    ``ln(d_hi / d_lo) / r``; the ensembles are independent, the face's error
    is common to both differences, so

    .. math:: \sigma^2 = [\sigma_{hi}^2/d_{hi}^2 + \sigma_{lo}^2/d_{lo}^2
              + \sigma_G^2 (1/d_{lo} - 1/d_{hi})^2] / r^2 .

    Geometry of the slice ``F_tau = F cap {tau}`` as ``tau -> tau_m``: at a
    vertex v (k = 0), for ``tau_m - tau`` below the objective gap to the
    next vertex (adjacent to v: a vertex that is not optimal has an
    improving edge), ``F_tau`` is the slice of v's tangent cone, scaled by
    ``tau_m - tau``: every length is linear in eps, slope 2 exactly. On a
    face G of dimension k > 0 the tangent cone is ``aff(G) + N``; the
    facets that bound G within ``aff(G)`` move by ``O(eps)`` across the
    slice (they are oblique to the objective), so G's part of ``L^2``
    changes by ``O(eps)`` and the transversal part is ``O(eps^2)``: slope 1,
    as for the ellipse law ``(L/L_m)^2 + (tau/tau_m)^2 = 1`` (Snoeijer et
    al., PRL 96, 098001 (2006), doi:10.1103/PhysRevLett.96.098001) near
    its end point. A vertex with a nearby second vertex looks like a face
    of dimension 1 above the gap: slope 1 there, 2 below it.
    """
    e = as_float_array(eps, "eps")
    y2 = as_float_array(L2, "L2", nonneg=True)
    se = as_float_array(L2_stderr, "L2_stderr", finite=False)
    if not (e.shape == y2.shape == se.shape):
        raise InvalidInputError(f"eps, L2, L2_stderr must have the same length; got {e.size}, {y2.size}, {se.size}")
    if np.any((e <= 0) | (e > 1)) or np.unique(e).size != e.size:
        raise InvalidInputError(f"eps = 1 - tau/tau_m must be distinct values in (0, 1]; got {e.tolist()}")
    face = as_finite_real(L2_face, "L2_face", lo=0.0, must="finite and >= 0")
    face_se = as_finite_real(L2_face_stderr, "L2_face_stderr", lo=0.0, must="finite and >= 0")
    o = np.argsort(e)
    e, d, se = e[o], y2[o] - face, se[o]
    rows = []
    for i in range(e.size - 1):
        lo, hi = i, i + 1
        r = float(np.log(e[hi] / e[lo]))
        ok = all(np.isfinite(se[j]) and d[j] > 2.0 * np.hypot(se[j], face_se) for j in (lo, hi))
        slope = err = float("nan")
        if ok:
            slope = float(np.log(d[hi] / d[lo]) / r)
            var = (se[hi] / d[hi]) ** 2 + (se[lo] / d[lo]) ** 2 + (face_se * (1 / d[lo] - 1 / d[hi])) ** 2
            err = float(np.sqrt(var) / r)
        rows.append(dict(eps_lo=float(e[lo]), eps_hi=float(e[hi]), eps_mid=float(np.sqrt(e[lo] * e[hi])),
                         slope=slope, slope_stderr=err, resolved=bool(ok)))
    return add_params(pd.DataFrame(rows, columns=["eps_lo", "eps_hi", "eps_mid", "slope", "slope_stderr",
                                                  "resolved"]), params)
