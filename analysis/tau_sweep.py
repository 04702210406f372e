r"""The tables of one packing's tau sweep: L(tau) with its ellipse fit, z_eff(tau), b_2, Fourier.

A sweep is a sequence of ``(tau, SampleResult)`` items on one packing, from
tau = 0 up to the exact (LP) tau_m.  At tau_m the force space F_tau is the
optimal face of the yield LP: a single force network (a result of dimension 0,
``L = 0`` exactly and an exact z_eff from its forces) or a face sampled like
any force space.  The ellipse law (Snoeijer et al., PRL 96, 098001 (2006),
doi:10.1103/PhysRevLett.96.098001, Eq. 7) is fitted to the points below tau_m.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

__all__ = ["size_and_fit", "z_eff_table", "sweep_tables"]


def size_and_fit(items: Sequence[tuple[float, Any]], tau_m: float,
                 params: Mapping[str, Any] | None = None) -> tuple:
    """``(size table, ellipse fit)`` of one packing's tau sweep (Fig. 4a, and the scaling study).

    Parameters
    ----------
    items : sequence of (tau, SampleResult)
        Every ensemble of the sweep, tau_m included; a result of dimension 0
        is a single force network (L = 0 exactly).
    tau_m : float
        The exact (LP) tau_m.
    params : mapping, optional
        Added to every row.

    Returns
    -------
    table : pandas.DataFrame
        :func:`analysis.size_sweep` in tau order (``exact``: a single
        network) with ``tau_over_tau_m`` and ``endpoint`` (tau = tau_m, the
        optimal face of the yield LP).
    fit : EllipseFit
        Fitted to the rows below tau_m.
    """
    from .ellipse import fit_ellipse
    from .force_space_size import size_sweep

    items = sorted(items, key=lambda it: it[0])
    table = size_sweep([(t, r if r.dim > 0 else None) for t, r in items], params=params)
    table["tau_over_tau_m"] = table["tau"] / tau_m
    table["endpoint"] = table["tau"] == tau_m
    return table, fit_ellipse(table[~table["endpoint"]], tau_m_exact=tau_m)


def z_eff_table(items: Sequence[tuple[float, Any]], network,
                params: Mapping[str, Any] | None = None) -> pd.DataFrame:
    """:func:`analysis.z_eff_sweep` of ``(tau, SampleResult)`` items in tau order; a result of
    dimension 0 (a single network) enters as its forces (exact z_eff)."""
    from .coordination import z_eff_sweep

    items = sorted(items, key=lambda it: it[0])
    return z_eff_sweep([(t, r if r.dim > 0 else np.asarray(r.mean)) for t, r in items], network,
                       params=params)


def sweep_tables(network, items: Sequence[tuple[float, Any]], *, tau_m: float,
                 params: Mapping[str, Any] | None = None) -> tuple[dict, object]:
    r"""The tables of one packing's tau sweep.

    Parameters
    ----------
    network : ContactNetwork
    items : sequence of (tau, SampleResult)
        Every ensemble of the sweep, tau_m included (there F_tau is the
        optimal face of the yield LP); a result of dimension 0 is a single
        force network: ``L = 0`` exactly, and its forces give the exact z_eff.
    tau_m : float
        The exact (LP) tau_m.
    params : mapping, optional
        Added to every table; ``z`` (reached) and ``N_particles`` are added.

    Returns
    -------
    tables : dict
        ``"size"`` and the ellipse fit of :func:`size_and_fit` (``endpoint``
        at tau = tau_m, fitted below it), ``"ellipse"`` (one row of
        :meth:`EllipseFit.table`), ``"fourier"`` and ``"b2"`` (one row per
        ensemble that is not a single network), ``"z_eff"``
        (:func:`z_eff_table`, every threshold).
    fit : EllipseFit
    """
    from .angular import b2_sweep, fourier_coefficients

    p = dict(params or {})
    p.setdefault("z", float(network.z))
    p.setdefault("N_particles", int(network.n_particles))
    size, fit = size_and_fit(items, tau_m, p)
    sampled = sorted(((t, r) for t, r in items if r.dim > 0), key=lambda it: it[0])
    fourier = pd.concat([fourier_coefficients(r, network, tau=t, params=p) for t, r in sampled],
                        ignore_index=True)
    return dict(size=size, ellipse=fit.table(params=p), fourier=fourier,
                b2=b2_sweep(sampled, network, params=p), z_eff=z_eff_table(items, network, p)), fit
