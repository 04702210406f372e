r"""Effective coordination ``z_eff(tau)``: contacts whose force is below a
small threshold count as broken (Snoeijer et al. 2006,
doi:10.1103/PhysRevLett.96.098001, Fig. 4e).

Definition used here
--------------------
``z_eff = 2 (n_contacts - n_broken) / N'``, with ``n_broken`` the number of
contacts with ``f < threshold x mean force`` in a force network, averaged
over the uniform ensemble on ``F_tau`` (the sampler's ``Threshold``
observable). ``N' = network.n_particles`` is fixed: the non-rattler particles
of the contact network. A particle whose contacts all break is therefore
*still counted* (it is not turned into a new rattler), so ``z_eff`` is the
mean number of carrying contacts per originally load-bearing particle. At a
vertex of ``F_tau`` at most ``rank(A)`` forces are non-zero
(``2 N' + 3`` equations), so ``z_eff -> ~4`` at tau_m, the isostatic value.

Two exact coordination numbers of :class:`yielding.YieldStress` describe the
single optimal network at an end point of the tau interval instead, both with
the threshold ``f > 1e-6`` (the LP vertex has exact zeros):
``z_vertex = 2 n_eff / N'`` over the same ``N'`` particles (what ``z_eff``
becomes at tau_m, up to the threshold), and ``z_backbone = 2 n_eff /
n_active`` over only the particles that keep a force-carrying contact
(exactly 4 at a non-degenerate vertex). ``z_eff`` is an ensemble average at
any tau in the interval; those two are properties of one network.

Threshold
---------
Default ``1e-3`` of the mean force. The forces are normalised so that the
branch-length-weighted mean force is exactly 1, so the default absolute
threshold is ``1e-3`` force units; :func:`z_eff_sensitivity` reports
``z_eff`` over a list of thresholds.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from polytope.validation import plain

from ._common import (add_params, as_finite_real, as_float_array, as_stderr_array, get_attr,
                      get_observable)
from .errors import InvalidInputError

__all__ = ["DEFAULT_THRESHOLD", "DEFAULT_THRESHOLDS", "threshold_name", "threshold_observables",
           "z_eff_from_counts", "z_eff", "z_eff_from_forces", "z_eff_sweep",
           "z_eff_sensitivity"]

#: default relative threshold (units of the mean force, which is 1)
DEFAULT_THRESHOLD = 1e-3
#: thresholds of the sensitivity table
DEFAULT_THRESHOLDS = (1e-4, 3e-4, 1e-3, 3e-3, 1e-2)


def _check_thresholds(thresholds) -> np.ndarray:
    t = as_float_array(np.atleast_1d(thresholds), "thresholds")
    if np.any(t <= 0):
        raise InvalidInputError(f"thresholds must be > 0; got {t.tolist()}")
    return t


def threshold_name(threshold: float) -> str:
    """Observable name for a threshold, e.g. ``"below_0.001"``."""
    return f"below_{as_finite_real(threshold, 'threshold'):.6g}"


def threshold_observables(thresholds=DEFAULT_THRESHOLDS, *, mean_force: float = 1.0) -> tuple:
    """``Threshold`` observables (one per threshold) to pass to ``polytope.sample``.

    Parameters
    ----------
    thresholds : float or (k,) float
        Relative thresholds (units of the mean force).
    mean_force : float
        Mean force in force units (1 with the contract's normalisation).
    """
    from polytope.sampling.observables import Threshold  # noqa: PLC0415 - only with the sampler
    t = _check_thresholds(thresholds)
    return tuple(Threshold(float(x * mean_force), threshold_name(x)) for x in t)


def _network_counts(network):
    n_c = int(get_attr(network, "n_contacts", "network"))
    n_p = int(get_attr(network, "n_particles", "network"))
    if n_c < 1 or n_p < 1:
        raise InvalidInputError(f"network has n_contacts={n_c}, n_particles={n_p}; both must be >= 1")
    return n_c, n_p


def z_eff_from_counts(n_broken, n_broken_stderr, n_contacts: int, n_particles: int):
    """``z_eff = 2 (n_contacts - n_broken) / n_particles`` and its error.

    The map is linear, so ``z_eff_stderr = 2 n_broken_stderr / n_particles``.
    """
    nb = as_float_array(n_broken, "n_broken", ndim=None)
    se = as_stderr_array(n_broken_stderr, "n_broken_stderr", ndim=None)
    if np.any(nb < 0) or np.any(nb > n_contacts):
        raise InvalidInputError(f"n_broken must lie in [0, n_contacts={n_contacts}]; got {nb}")
    return 2.0 * (n_contacts - nb) / n_particles, 2.0 * se / n_particles


def z_eff(result, network, *, thresholds=DEFAULT_THRESHOLDS, tau: float | None = None,
          params: Mapping[str, Any] | None = None) -> pd.DataFrame:
    """``z_eff`` of one sample run, one row per threshold.

    ``z_eff = 2 (n_contacts - <n_broken>) / N'``: ``<n_broken>`` the ensemble
    mean number of contacts with ``f < threshold`` (units of the mean force,
    default 1e-3) on ``F_tau``, ``N' = network.n_particles`` all non-rattler
    particles, including any whose contacts all break. This is the paper's
    ``z_eff`` (Fig. 4e). It differs from the two exact numbers of
    :class:`yielding.YieldStress` at an end point of the interval (threshold
    ``f > 1e-6``, one optimal network): ``z_vertex`` divides by the same
    ``N'``, ``z_backbone`` only by the particles that keep a force.

    Parameters
    ----------
    result : SampleResult
        Run with :func:`threshold_observables` (``thresholds``) among its
        observables.
    network : ContactNetwork
        ``n_contacts``, ``n_particles``, ``z``.
    thresholds : float or (k,) float
        Relative thresholds; each must have been recorded.
    tau : float, optional
        Added as a column.

    Returns
    -------
    DataFrame
        ``threshold, n_broken, n_broken_stderr, z_eff, z_eff_stderr, z,
        n_contacts, n_particles`` (+ ``tau``, `params`).
    """
    n_c, n_p = _network_counts(network)
    rows = []
    for t in _check_thresholds(thresholds):
        obs = get_observable(result, threshold_name(t), ("mean", "stderr"))
        ze, ze_se = z_eff_from_counts(float(obs.mean), float(obs.stderr), n_c, n_p)
        rows.append(dict(threshold=float(t), n_broken=float(obs.mean),
                         n_broken_stderr=float(obs.stderr), z_eff=float(ze),
                         z_eff_stderr=float(ze_se), z=2.0 * n_c / n_p, n_contacts=n_c,
                         n_particles=n_p, exact=False))
    df = pd.DataFrame(rows)
    if tau is not None:
        df.insert(0, "tau", float(tau))
    return add_params(df, params)


def z_eff_from_forces(forces, network, *, thresholds=DEFAULT_THRESHOLDS, mean_force: float = 1.0,
                      tau: float | None = None, params: Mapping[str, Any] | None = None
                      ) -> pd.DataFrame:
    """``z_eff`` of one force network (e.g. the single network at tau_m); error 0.

    Parameters
    ----------
    forces : (n_contacts,) float
    """
    n_c, n_p = _network_counts(network)
    f = as_float_array(forces, "forces")
    if f.shape != (n_c,):
        raise InvalidInputError(f"forces must have shape ({n_c},); got {f.shape}")
    rows = []
    for t in _check_thresholds(thresholds):
        nb = int(np.count_nonzero(f < t * mean_force))
        ze, _ = z_eff_from_counts(nb, 0.0, n_c, n_p)
        rows.append(dict(threshold=float(t), n_broken=float(nb), n_broken_stderr=0.0,
                         z_eff=float(ze), z_eff_stderr=0.0, z=2.0 * n_c / n_p, n_contacts=n_c,
                         n_particles=n_p, exact=True))
    df = pd.DataFrame(rows)
    if tau is not None:
        df.insert(0, "tau", float(tau))
    return add_params(df, params)


def z_eff_sweep(items: Sequence[tuple[float, Any]], network, *, thresholds=DEFAULT_THRESHOLDS,
                params: Mapping[str, Any] | None = None) -> pd.DataFrame:
    """``z_eff(tau)`` for every threshold over a sweep of ``(tau, result)``.

    A ``result`` may also be a ``(n_contacts,)`` array of forces (an exact
    single network, e.g. the LP solution at tau_m). Rows sorted by
    (threshold, tau): the sensitivity to the threshold is read across
    thresholds at fixed tau.
    """
    rows = []
    for tau, res in items:
        if isinstance(res, np.ndarray):
            rows.append(z_eff_from_forces(res, network, thresholds=thresholds, tau=tau))
        else:
            rows.append(z_eff(res, network, thresholds=thresholds, tau=tau))
    if not rows:
        raise InvalidInputError("z_eff_sweep needs at least one (tau, result)")
    df = pd.concat(rows, ignore_index=True).sort_values(["threshold", "tau"], ignore_index=True)
    return add_params(df, params)


def z_eff_sensitivity(table: pd.DataFrame, *, reference: float = DEFAULT_THRESHOLD) -> pd.DataFrame:
    """Change of ``z_eff`` with the threshold, relative to `reference`.

    Parameters
    ----------
    table : DataFrame
        From :func:`z_eff_sweep` (columns ``tau, threshold, z_eff, z_eff_stderr``).
    reference : float
        Threshold to compare with; must be in the table.

    Returns
    -------
    DataFrame
        The rows of `table` plus ``dz_eff = z_eff - z_eff(reference)`` at the
        same tau and ``dz_eff_stderr``, the quadrature sum of both errors
        (conservative: the two counts come from the same samples and are
        positively correlated).
    """
    for col in ("tau", "threshold", "z_eff", "z_eff_stderr"):
        if col not in table.columns:
            raise InvalidInputError(f"z_eff_sensitivity: table lacks column {col!r}")
    is_ref = np.isclose(table["threshold"].to_numpy(float), reference, rtol=1e-9, atol=0)
    if not is_ref.any():
        raise InvalidInputError(f"reference threshold {plain(reference)!r} is not in the table; has "
                                f"{sorted(table['threshold'].unique().tolist())}")
    ref = table.loc[is_ref, ["tau", "z_eff", "z_eff_stderr"]].rename(
        columns={"z_eff": "_zr", "z_eff_stderr": "_zr_se"})
    out = table.merge(ref, on="tau", how="left")
    out["dz_eff"] = out["z_eff"] - out["_zr"]
    out["dz_eff_stderr"] = np.hypot(out["z_eff_stderr"], out["_zr_se"])
    out.loc[np.isclose(out["threshold"].to_numpy(float), reference, rtol=1e-9, atol=0),
            "dz_eff_stderr"] = 0.0
    return out.drop(columns=["_zr", "_zr_se"])
