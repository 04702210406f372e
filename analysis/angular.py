r"""Angle-resolved force statistics: :math:`P_\phi(f)`, :math:`P(f)`,
:math:`\bar f(\phi)`, its Fourier series, the :math:`b_2` fit and the
second-order bound on :math:`\tau_m`.

Reference: J. H. Snoeijer, W. G. Ellenbroek, T. J. H. Vlugt, M. van Hecke,
"Sheared force networks: anisotropies, yielding and geometry",
Phys. Rev. Lett. 96, 098001 (2006), doi:10.1103/PhysRevLett.96.098001.

Conventions
-----------
Contact angles ``phi`` lie in ``[0, pi)`` (a contact and its reverse are the
same direction). Forces are in units of the branch-length-weighted mean force,
which the stress constraints fix to 1 (:func:`yielding.stress_rows`). The shear
stress ``tau = sigma_xy / sigma_xx > 0`` puts the major axis at ``phi = pi/4``
and the minor axis at ``phi = 3 pi/4``.

The general Fourier series is
``fbar(phi) = a_0 + sum_k [a_k sin(2 k phi) + b_k cos(2 k phi)]``;
the paper's one-parameter form is ``1 + 2 tau sin(2 phi) - b2 cos(4 phi)``,
so the paper's (fit) ``b2`` is *minus* the Fourier coefficient ``b_2``.

What the Fourier coefficients of fbar measure
---------------------------------------------
The stress constraints of the force space read (:func:`yielding.stress_rows`)
``V^{-1} sum_c f_c |r_c| (1, cos 2phi_c, sin 2phi_c) = (1, 0, tau)`` with
``V = sum_c |r_c|``: they fix the *length-weighted* moments of the forces,
``(a_0, a_1, b_1) = (1, 2 tau, 0)`` for ``f_c |r_c| / <|r|>``, exactly and for
every force network (:func:`stress_fourier_identity`, a consistency check).
The continuum form ``sigma_ab = pi^{-1} int dphi fbar(phi) n_a n_b``
(Snoeijer et al. 2006, Eq. 2) gives the same values for fbar itself only if
the angles are uniform and the forces do not depend on the branch lengths.
The regression on the contacts' own angles (:func:`fourier_coefficients`)
estimates the conditional mean ``E[f | phi]``, which is what ``fbar(phi)``
means; its deviation from ``(1, 2 tau, 0)`` is, exactly, a fabric term (the
angle density) minus the force-length covariance by angle
(:func:`stress_fourier_identity`, Notes; :func:`force_length_covariance`),
plus nothing else: it is a measurement of those two, with the finite-size
scatter that the error describes.

Which error to use: ``*_stderr`` (sandwich) is the error of ``a_k`` as an
estimate of the fbar of packings like this one, treating the
contact-to-contact scatter as independent. It is conservative for ``a_0,
a_1, b_1``: the stress constraints tie the scatter, so over independent
packings their pulls ``(a0 - 1, a1 - 2 tau, b1) / stderr`` scatter by less
than 1. The deviation of *this* packing's fbar from ``(1, 2 tau, 0)`` is a
fixed number, known to ``*_stderr_sampling`` (approximate: contacts' sampling
errors are treated as independent).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from scipy import optimize

from ._common import (LinearFit, add_params, as_finite_real, as_float_array, as_positive_int,
                      as_stderr_array, check_same_length, fit_with_known_errors, get_attr,
                      get_observable, linear_fit)
from .errors import FitError, InvalidInputError

__all__ = [
    "angle_labels", "angle_bin_offset", "angle_bin_edges", "angle_bin_centres", "force_edges",
    "p_phi_f", "p_f", "fbar_binned", "fourier_basis", "fourier_names",
    "fourier_coefficients", "stress_fourier_identity", "force_length_covariance", "fit_b2",
    "b2_sweep", "fabric_moments", "fabric_tensor",
    "fbar_truncated", "min_over_phi", "tau_bound_given_b2", "SecondOrderBound",
    "second_order_bound", "limit_curve", "to_arviz",
]

MINOR_AXIS = 3.0 * np.pi / 4.0   # direction of least compression for tau > 0


# --------------------------------------------------------------------------
# angle bins and force bins
# --------------------------------------------------------------------------

def _phi_array(phi, name="phi") -> np.ndarray:
    """Contact angles from an array or a ContactNetwork, wrapped into [0, pi)."""
    if hasattr(phi, "phi") and not isinstance(phi, np.ndarray):
        phi = phi.phi
    a = as_float_array(phi, name)
    # tolerate angles given in [-pi, pi) or equal to pi: a direction is mod pi
    return np.mod(a, np.pi)


def angle_bin_offset(n_bins: int) -> float:
    r"""Lower edge of angle bin 0 (radians): where the bins start on ``[0, pi)``.

    The bins have width ``w = pi / n_bins`` and are placed so that one bin is
    centred on the major axis ``phi = pi/4`` and, for even ``n_bins``, one on
    the minor axis ``phi = 3 pi/4``: the edges are ``o + k w`` with
    ``o = w ((n_bins - 2) mod 4) / 4``, periodic in ``pi``.  For
    ``n_bins = 2 (mod 4)`` that is ``o = 0`` (bins from 0, e.g. 10 bins);
    for ``n_bins = 0 (mod 4)`` the bins are shifted by half a width (16 bins:
    edges at ``pi/32 + k pi/16``, the last bin straddles ``phi = 0 = pi``).

    Examples
    --------
    >>> import numpy as np
    >>> from analysis import angle_bin_centres
    >>> c = angle_bin_centres(16)
    >>> bool(np.isclose(c, np.pi / 4).any() and np.isclose(c, 3 * np.pi / 4).any())
    True
    """
    n_bins = as_positive_int(n_bins, "n_bins")
    return (np.pi / n_bins) * (((n_bins - 2) % 4) / 4.0)


def angle_bin_edges(n_bins: int) -> np.ndarray:
    """Edges ``(n_bins + 1,)`` of the angle bins, from :func:`angle_bin_offset` to it plus ``pi``.

    Bin ``k`` is ``[edges[k], edges[k + 1])`` modulo ``pi``; when the offset is
    positive the last bin extends beyond ``pi`` and holds the angles just
    above 0 as well (a direction is defined modulo pi).
    """
    n_bins = as_positive_int(n_bins, "n_bins")
    return angle_bin_offset(n_bins) + np.linspace(0.0, np.pi, n_bins + 1)


def angle_bin_centres(n_bins: int) -> np.ndarray:
    """Centres ``(n_bins,)`` of the bins of :func:`angle_bin_edges`, wrapped into ``[0, pi)``."""
    e = angle_bin_edges(n_bins)
    c = 0.5 * (e[1:] + e[:-1])
    # a centre at pi (16 bins: the last one) is the direction phi = 0
    return np.where(np.isclose(c, np.pi, rtol=0.0, atol=1e-12), 0.0, np.mod(c, np.pi))


def angle_labels(phi, n_bins: int) -> np.ndarray:
    """Angle-bin label of every contact, for ``LabelHistogram``/``LabelMean``.

    Parameters
    ----------
    phi : (n_contacts,) float or ContactNetwork
        Contact angles in radians (wrapped modulo pi into ``[0, pi)``).
    n_bins : int
        Number of equal bins on ``[0, pi)``, placed as :func:`angle_bin_offset`
        says (one centred on ``pi/4``, one on ``3 pi/4`` for even ``n_bins``).

    Returns
    -------
    labels : (n_contacts,) int64
        ``floor((phi - o) / (pi / n_bins)) mod n_bins`` in ``[0, n_bins)``, ``o``
        the offset of :func:`angle_bin_offset`.

    Examples
    --------
    >>> import numpy as np
    >>> from analysis import angle_labels
    >>> angle_labels(np.array([0.0, np.pi / 4, 3 * np.pi / 4, np.pi - 1e-3]), 4).tolist()
    [3, 0, 2, 3]
    """
    n_bins = as_positive_int(n_bins, "n_bins")
    p = _phi_array(phi)
    shift = ((n_bins - 2) % 4) / 4.0        # offset in units of the bin width (exact)
    lab = np.floor(p * (n_bins / np.pi) - shift).astype(np.int64)
    # phi just below pi can round up to n_bins; below the offset: the last (wrapped) bin
    return np.mod(lab, n_bins)


def force_edges(f_max: float = 6.0, n_bins: int = 60, *, zero_threshold: float = 1e-3) -> np.ndarray:
    """Force-histogram edges whose first bin ``[0, zero_threshold)`` is the zero peak.

    Parameters
    ----------
    f_max : float
        Upper edge (units of the mean force); larger forces go to ``overflow``.
    n_bins : int
        Number of bins of the continuous part on ``[zero_threshold, f_max]``.
    zero_threshold : float
        Forces below it count as broken contacts (the delta peak at f = 0).

    Returns
    -------
    edges : (n_bins + 2,) float
        ``[0, zero_threshold, ..., f_max]``. With these edges
        :func:`p_phi_f` reports the first bin as ``zero_weight`` with the
        sampler's batch-means error.
    """
    n_bins = as_positive_int(n_bins, "n_bins")
    zero_threshold = as_finite_real(zero_threshold, "zero_threshold", lo=0.0, lo_open=True,
                                    must="finite and > 0")
    f_max = as_finite_real(f_max, "f_max", lo=zero_threshold, lo_open=True,
                           must=f"finite and > zero_threshold={zero_threshold}")
    return np.concatenate([[0.0], np.linspace(zero_threshold, f_max, n_bins + 1)])


# --------------------------------------------------------------------------
# P_phi(f) and P(f)
# --------------------------------------------------------------------------

_HIST_FIELDS = ("counts", "underflow", "overflow", "edges")


def _hist_arrays(hist, name):
    h = get_observable(hist, name, _HIST_FIELDS)
    counts = as_float_array(h.counts, f"{name}.counts", ndim=2, nonneg=True)
    under = as_float_array(h.underflow, f"{name}.underflow", nonneg=True)
    over = as_float_array(h.overflow, f"{name}.overflow", nonneg=True)
    edges = as_float_array(h.edges, f"{name}.edges")
    n_labels, n_bins = counts.shape
    if edges.shape != (n_bins + 1,) or np.any(np.diff(edges) <= 0):
        raise InvalidInputError(
            f"{name}.edges must be increasing with shape ({n_bins + 1},); got shape {edges.shape}")
    if under.shape != (n_labels,) or over.shape != (n_labels,):
        raise InvalidInputError(
            f"{name}.underflow/overflow must have shape ({n_labels},); got {under.shape}, {over.shape}")
    se = getattr(h, "density_stderr", None)
    se = (np.full_like(counts, np.nan) if se is None
          else as_float_array(se, f"{name}.density_stderr", ndim=2, finite=False))
    if se.shape != counts.shape:
        raise InvalidInputError(f"{name}.density_stderr must have shape {counts.shape}; got {se.shape}")
    under_se = getattr(h, "underflow_stderr", None)
    under_se = (None if under_se is None
                else as_float_array(under_se, f"{name}.underflow_stderr", finite=False))
    return counts, under, over, edges, se, under_se


def _zero_bins(edges, zero_threshold):
    """Number of leading bins that lie below the zero threshold."""
    if zero_threshold is None:
        # force_edges convention: the first bin [0, t) is the zero peak
        return 1 if edges[0] <= 0.0 else 0
    k = int(np.searchsorted(edges, zero_threshold, side="right") - 1)
    if k < 0:
        return 0
    if not np.isclose(edges[k], zero_threshold, rtol=1e-12, atol=0.0):
        raise InvalidInputError(
            f"zero_threshold={zero_threshold!r} must coincide with a histogram edge; edges start "
            f"{edges[:4].tolist()}")
    return k


def p_phi_f(hist, *, name: str = "p_phi_f", zero_threshold: float | None = None,
            phi_centres=None, params: Mapping[str, Any] | None = None
            ) -> tuple[pd.DataFrame, pd.DataFrame]:
    r"""Angle-resolved force density :math:`P_\phi(f)` and the zero-force weight.

    Parameters
    ----------
    hist : SampleResult or histogram ObservableResult
        A ``LabelHistogram`` result whose labels are angle bins
        (:func:`angle_labels`) and whose edges are force bins (best built with
        :func:`force_edges`). With a SampleResult the observable `name` is used.
    name : str
        Name of the observable in ``result.observables``.
    zero_threshold : float, optional
        Forces below it form the delta peak at f = 0. It must be a histogram
        edge. Default: ``edges[1]`` if ``edges[0] == 0`` (the first bin is the
        zero peak, the :func:`force_edges` convention), otherwise only the
        underflow counts as zero.
    phi_centres : (n_labels,) float, optional
        Angle of each label; default the centres of ``n_labels`` equal bins.
    params : mapping, optional
        Parameters (N, z, tau, seed...) added as columns.

    Returns
    -------
    density : DataFrame
        One row per (angle bin, force bin) of the continuous part: ``label,
        phi, f, f_lo, f_hi, density, density_stderr, n_contacts``. Densities
        in 1/force.
    zero : DataFrame
        One row per angle bin: ``label, phi, zero_weight, zero_weight_stderr,
        overflow_weight, n_contacts``.

    Notes
    -----
    Normalisation is exact per angle bin, over *all* force values counted
    (underflow, zero bins, continuous bins and overflow):
    ``zero_weight + sum_f density * df + overflow_weight = 1``, so
    :math:`\int df\,P_\phi(f) = 1` once the delta peak is included. Errors are
    the sampler's batch-means errors of the density; the zero weight error is
    that of the zero bin(s) (summed linearly over several bins: an upper
    bound), ``nan`` when only an underflow without error carries it. Angle
    bins with no contact are left out.

    Examples
    --------
    Two angle bins, four force bins, the first of them the zero peak:

    >>> from types import SimpleNamespace
    >>> import numpy as np
    >>> from analysis import force_edges, p_phi_f
    >>> hist = SimpleNamespace(counts=np.array([[10, 40, 30, 20], [0, 50, 30, 20]]),
    ...                        underflow=np.zeros(2), overflow=np.zeros(2),
    ...                        edges=force_edges(f_max=3.0, n_bins=3))
    >>> density, zero = p_phi_f(hist)
    >>> len(density), zero["zero_weight"].tolist()
    (6, [0.1, 0.0])
    >>> d = density[density.label == 0]
    >>> total = zero.zero_weight[0] + (d.density * (d.f_hi - d.f_lo)).sum() + zero.overflow_weight[0]
    >>> bool(np.isclose(total, 1.0))
    True
    """
    counts, under, over, edges, se, under_se = _hist_arrays(hist, name)
    n_labels, n_bins = counts.shape
    kz = _zero_bins(edges, zero_threshold)
    phi_c = _phi_centres(phi_centres, n_labels)
    n_per = getattr(get_observable(hist, name, _HIST_FIELDS), "n_per_label", None)
    n_per = (np.full(n_labels, -1) if n_per is None else np.asarray(n_per, dtype=np.int64))
    total = counts.sum(axis=1) + under + over
    keep = total > 0
    dens, zero_w, over_w, zero_se = _normalised(counts, under, over, edges, se, under_se, kz, total)
    lab = np.arange(n_labels)
    fc = 0.5 * (edges[1:] + edges[:-1])
    L, B = np.meshgrid(lab[keep], np.arange(kz, n_bins), indexing="ij")
    density = pd.DataFrame({
        "label": L.ravel(), "phi": phi_c[L.ravel()], "f": fc[B.ravel()],
        "f_lo": edges[B.ravel()], "f_hi": edges[B.ravel() + 1],
        "density": dens[L, B].ravel(), "density_stderr": se[L, B].ravel(),
        "n_contacts": n_per[L.ravel()],
    })
    zero = pd.DataFrame({
        "label": lab[keep], "phi": phi_c[keep], "zero_weight": zero_w[keep],
        "zero_weight_stderr": zero_se[keep], "overflow_weight": over_w[keep],
        "n_contacts": n_per[keep],
    })
    return add_params(density, params), add_params(zero, params)


def _phi_centres(phi_centres, n_labels: int) -> np.ndarray:
    """The angle of each label: given, or the centres of ``n_labels`` equal bins."""
    if phi_centres is None:
        return angle_bin_centres(n_labels)
    phi_c = as_float_array(phi_centres, "phi_centres")
    if phi_c.shape != (n_labels,):
        raise InvalidInputError(f"phi_centres must have shape ({n_labels},); got {phi_c.shape}")
    return phi_c


def _normalised(counts, under, over, edges, se, under_se, kz: int, total) -> tuple:
    """``(density, zero weight, overflow weight, zero-weight error)`` of each angle bin, every
    count of the bin (underflow and overflow included) in the normalisation."""
    width = np.diff(edges)
    with np.errstate(invalid="ignore", divide="ignore"):
        dens = counts / (total[:, None] * width[None, :])
        zero_w = (under + counts[:, :kz].sum(axis=1)) / total
        over_w = over / total
    # zero-weight error: bins carry batch-means density errors (times width)
    zero_se = (se[:, :kz] * width[None, :kz]).sum(axis=1)
    if np.any(under[total > 0] > 0):
        if under_se is None:
            zero_se = np.where(under > 0, np.nan, zero_se)
        else:
            zero_se = zero_se + under_se
    return dens, zero_w, over_w, zero_se


def p_f(hist, *, name: str = "p_phi_f", zero_threshold: float | None = None,
        params: Mapping[str, Any] | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    r"""Angle-averaged force density :math:`P(f)` from an angle-labelled histogram.

    The average is over all contacts (each angle bin weighted by its number of
    counted values, i.e. by its number of contacts), which is the distribution
    of all contact forces; for an isotropic fabric it equals the uniform
    angle average :math:`\pi^{-1}\int d\phi\, P_\phi(f)`.

    Returns
    -------
    density : DataFrame
        ``f, f_lo, f_hi, density, density_stderr`` (one row per force bin).
    zero : DataFrame
        One row: ``zero_weight, zero_weight_stderr, overflow_weight``.

    Notes
    -----
    Errors combine the per-angle-bin batch-means errors as if the angle bins
    were independent: ``se = sqrt(sum_l w_l^2 se_l^2)``. Angle bins are
    correlated through force balance, so this is an approximation; for an
    exact error record a ``LabelHistogram`` with a single label.
    """
    counts, under, over, edges, se, under_se = _hist_arrays(hist, name)
    kz = _zero_bins(edges, zero_threshold)
    total_l = counts.sum(axis=1) + under + over
    tot = total_l.sum()
    if tot <= 0:
        raise InvalidInputError(f"histogram {name!r} is empty (no counts)")
    w = total_l / tot
    width = np.diff(edges)
    dens = counts.sum(axis=0) / (tot * width)
    keep = total_l > 0
    dens_se = np.sqrt(np.sum((w[keep, None] * se[keep]) ** 2, axis=0))
    zero_w = (under.sum() + counts[:, :kz].sum()) / tot
    zl = (se[:, :kz] * width[None, :kz]).sum(axis=1)
    if under.sum() > 0:
        zl = zl + (under_se if under_se is not None else np.nan)
    zero_se = float(np.sqrt(np.sum((w[keep] * zl[keep]) ** 2)))
    fc = 0.5 * (edges[1:] + edges[:-1])
    density = pd.DataFrame({"f": fc[kz:], "f_lo": edges[kz:-1], "f_hi": edges[kz + 1:],
                            "density": dens[kz:], "density_stderr": dens_se[kz:]})
    zero = pd.DataFrame({"zero_weight": [zero_w], "zero_weight_stderr": [zero_se],
                         "overflow_weight": [over.sum() / tot]})
    return add_params(density, params), add_params(zero, params)


# --------------------------------------------------------------------------
# fbar(phi) and its Fourier series
# --------------------------------------------------------------------------

def fbar_binned(result, phi, *, name: str = "fbar", params: Mapping[str, Any] | None = None
                ) -> pd.DataFrame:
    r"""Mean force per angle bin, :math:`\bar f(\phi)`, from a ``LabelMean``.

    Parameters
    ----------
    result : SampleResult or label-mean ObservableResult
        Carries ``mean (n_bins,)`` and ``stderr (n_bins,)`` of a ``LabelMean``
        whose labels are ``angle_labels(phi, n_bins)``.
    phi : (n_contacts,) float or ContactNetwork
        Contact angles (to count contacts per bin and give their mean angle).
    name : str
        Observable name.

    Returns
    -------
    DataFrame
        One row per non-empty bin: ``label, phi (bin centre, in [0, pi)),
        phi_mean (mean contact angle in the bin, modulo pi), fbar, fbar_stderr,
        n_contacts``.
    """
    obs = get_observable(result, name, ("mean", "stderr"))
    mean = as_float_array(obs.mean, f"{name}.mean", finite=False)
    se = as_float_array(obs.stderr, f"{name}.stderr", finite=False)
    n_bins = check_same_length(mean=mean, stderr=se)
    p = _phi_array(phi)
    lab = angle_labels(p, n_bins)
    n_c = np.bincount(lab, minlength=n_bins)
    centres = angle_bin_centres(n_bins)
    # mean angle relative to the bin centre, modulo pi: a bin straddling 0 = pi
    # has its mean near 0, not near pi/2
    dphi = np.mod(p - centres[lab] + 0.5 * np.pi, np.pi) - 0.5 * np.pi
    with np.errstate(invalid="ignore", divide="ignore"):
        phi_mean = np.mod(centres + np.bincount(lab, weights=dphi, minlength=n_bins) / n_c, np.pi)
    keep = n_c > 0
    if np.any(~np.isfinite(mean[keep])):
        raise InvalidInputError(f"{name}.mean is not finite in a bin that has contacts")
    df = pd.DataFrame({"label": np.flatnonzero(keep), "phi": centres[keep],
                       "phi_mean": phi_mean[keep], "fbar": mean[keep],
                       "fbar_stderr": se[keep], "n_contacts": n_c[keep]})
    return add_params(df, params)


def fourier_names(kmax: int) -> list[str]:
    """Names ``['a0', 'a1', 'b1', ..., 'a{kmax}', 'b{kmax}']`` of the basis columns."""
    kmax = as_positive_int(kmax, "kmax", minimum=0)
    out = ["a0"]
    for k in range(1, kmax + 1):
        out += [f"a{k}", f"b{k}"]
    return out


def fourier_basis(phi, kmax: int) -> np.ndarray:
    """Basis ``(n, 2 kmax + 1)``: ``[1, sin 2phi, cos 2phi, ..., sin 2kphi, cos 2kphi]``."""
    kmax = as_positive_int(kmax, "kmax", minimum=0)
    p = np.asarray(phi, dtype=np.float64)
    cols = [np.ones_like(p)]
    for k in range(1, kmax + 1):
        cols += [np.sin(2 * k * p), np.cos(2 * k * p)]
    return np.stack(cols, axis=-1)


def _contact_means(result, n_contacts):
    mean = as_float_array(get_attr(result, "mean", "result"), "result.mean")
    se = getattr(result, "mean_stderr", None)
    se = None if se is None else as_stderr_array(se, "result.mean_stderr")
    if mean.shape != (n_contacts,):
        raise InvalidInputError(
            f"result.mean has shape {mean.shape} but there are {n_contacts} contact angles")
    return mean, se


def _expected(tau):
    """``(a0, a1, b1) = (1, 2 tau, 0)``: exactly the length-weighted moments (:func:`stress_fourier_identity`);
    the plain coefficients only for uniform angles and forces independent of the branch lengths."""
    return {"a0": 1.0, "a1": 2.0 * tau, "b1": 0.0}



def _binned_label_mean(result, name, p):
    """The LabelMean observable ``name`` and the angle bins of the contacts at ``p``.

    Returns mean, stderr (n_bins,), n_bins, the bin label of every contact,
    the contacts per bin and the mask of non-empty bins.
    """
    obs = get_observable(result, name, ("mean", "stderr"))
    mean = as_float_array(obs.mean, f"{name}.mean", finite=False)
    se = as_float_array(obs.stderr, f"{name}.stderr", finite=False)
    n_bins = check_same_length(mean=mean, stderr=se)
    lab = angle_labels(p, n_bins)
    cnt = np.bincount(lab, minlength=n_bins)
    return mean, se, n_bins, lab, cnt, cnt > 0


def fourier_coefficients(result, phi, *, kmax: int = 2, tau: float | None = None,
                         method: str = "contacts", name: str = "fbar",
                         params: Mapping[str, Any] | None = None) -> pd.DataFrame:
    r"""Fourier coefficients of :math:`\bar f(\phi)` with standard errors.

    Fits ``fbar(phi) = a_0 + sum_{k<=kmax} a_k sin 2k phi + b_k cos 2k phi``.

    Parameters
    ----------
    result : SampleResult
        ``method="contacts"``: uses ``mean (n_contacts,)`` and ``mean_stderr``
        (any object with these works: ``f_c`` per contact).
        ``method="bins"``: uses the ``LabelMean`` observable `name`.
    phi : (n_contacts,) float or ContactNetwork
        Contact angles in the order of the force coordinates.
    kmax : int
        Highest harmonic (>= 1).
    tau : float, optional
        Applied shear stress; when given the deviations ``da0 = a0 - 1``,
        ``da1 = a1 - 2 tau``, ``db1 = b1`` and their pulls are added.
    method : {"contacts", "bins"}
        ``"contacts"`` (default): ordinary least squares of the per-contact
        mean forces on the basis evaluated at each contact's own angle, with
        the sandwich (HC1) error, which contains the contact-to-contact
        scatter. ``"bins"``: weighted least squares on the angle-bin means of
        a ``LabelMean`` with weights 1/stderr^2; the design matrix is the
        average of the basis over the contacts of each bin (no bin-width
        attenuation). ``*_stderr`` is then the error propagated from the bin
        errors and ``*_stderr_scaled`` that times ``sqrt(max(1, chi2/dof))``.
        Bins with an infinite error (a run that did not converge) get no
        weight; if too few remain the fit is unweighted and its errors are
        inf (:func:`analysis._common.fit_with_known_errors`).

    Returns
    -------
    DataFrame
        One row: for each coefficient ``c``: ``c, c_stderr`` (``contacts``:
        the sandwich error; ``bins``: propagated), ``c_stderr_sampling``
        (``contacts``: propagated from ``mean_stderr`` assuming independent
        contacts; ``bins``: equal to ``c_stderr``), ``c_stderr_scaled``
        (``bins`` only); then ``chi2, dof, rms_residual, n_contacts, kmax,
        method``, the deviations when `tau` is given, and `params`.

    Notes
    -----
    The regression estimates the conditional mean ``E[f | phi]``; why it, and
    not the moments the stress constraints fix, and which error to use: see
    the module docstring (:mod:`analysis.angular`).
    """
    kmax = as_positive_int(kmax, "kmax")
    p = _phi_array(phi)
    if method == "contacts":
        row, fit = _fourier_over_contacts(result, p, kmax)
        chi2 = np.nan
    elif method == "bins":
        row, fit = _fourier_over_bins(result, p, kmax, name)
        chi2 = fit.chi2
    else:
        raise InvalidInputError(f"method must be 'contacts' or 'bins'; got {method!r}")
    row.update(chi2=chi2, dof=fit.dof, rms_residual=float(np.sqrt(np.mean(fit.residuals**2))),
               n_contacts=p.size, kmax=kmax, method=method)
    if tau is not None:
        _add_deviations(row, as_finite_real(tau, "tau"))
    return add_params(pd.DataFrame([row]), params)


def _fourier_over_contacts(result, p, kmax: int) -> tuple[dict, LinearFit]:
    """Ordinary least squares on the per-contact means: sandwich errors, and the errors
    propagated from the contacts' sampling errors."""
    names = fourier_names(kmax)
    y, y_se = _contact_means(result, p.size)
    X = fourier_basis(p, kmax)
    fit = linear_fit(X, y, what="Fourier fit over contacts")
    A = np.linalg.solve(X.T @ X, X.T)         # coef = A y (OLS)
    se_s = (np.sqrt(np.einsum("ij,j,ij->i", A, y_se**2, A)) if y_se is not None
            else np.full(len(names), np.nan))
    row: dict[str, Any] = {}
    for i, c in enumerate(names):
        row[c] = fit.coef[i]
        row[f"{c}_stderr"] = fit.stderr_robust[i]
        row[f"{c}_stderr_sampling"] = se_s[i]
    return row, fit


def _fourier_over_bins(result, p, kmax: int, name: str) -> tuple[dict, LinearFit]:
    """Weighted least squares on the angle-bin means, the basis averaged over each bin's contacts."""
    mean, se, n_bins, lab, cnt, keep = _binned_label_mean(result, name, p)
    Xc = fourier_basis(p, kmax)
    Xb = np.stack([np.bincount(lab, weights=Xc[:, j], minlength=n_bins)
                   for j in range(Xc.shape[1])], axis=1)[keep] / cnt[keep, None]
    fit, _ = fit_with_known_errors(Xb, mean[keep], se[keep], what="Fourier fit over angle bins",
                                   stacklevel=4)
    row: dict[str, Any] = {}
    for i, c in enumerate(fourier_names(kmax)):
        row[c] = fit.coef[i]
        row[f"{c}_stderr"] = fit.stderr[i]
        row[f"{c}_stderr_sampling"] = fit.stderr[i]
        row[f"{c}_stderr_scaled"] = fit.stderr_scaled[i]
    return row, fit


def _add_deviations(row: dict, tau: float) -> None:
    """``tau`` and the deviations ``da0 = a0 - 1, da1 = a1 - 2 tau, db1 = b1`` with their pulls."""
    row["tau"] = float(tau)
    for c, v in _expected(float(tau)).items():
        d = row[c] - v
        row[f"d{c}"] = d
        row[f"d{c}_stderr"] = row[f"{c}_stderr"]
        se_c = row[f"{c}_stderr"]
        row[f"d{c}_pull"] = d / se_c if (np.isfinite(se_c) and se_c > 0) else np.nan


# --------------------------------------------------------------------------
# the exact identity of the stress constraints, and what separates a_k from it
# --------------------------------------------------------------------------

#: The coefficients the stress constraints fix: name -> (basis column, factor of its moment).
_IDENTITY_COEFS = (("a0", 0, 1.0), ("a1", 1, 2.0), ("b1", 2, 2.0))


def _force_rows(forces, n_contacts: int) -> tuple[np.ndarray, bool]:
    """``(F (n_networks, n_contacts), given as one network)`` from a result's ``mean`` or an array."""
    if hasattr(forces, "mean") and not isinstance(forces, np.ndarray):
        return _contact_means(forces, n_contacts)[0][None, :], True
    F = as_float_array(forces, "forces", ndim=None)
    one = F.ndim == 1
    F = np.atleast_2d(F)
    if F.ndim != 2 or F.shape[1] != n_contacts:
        raise InvalidInputError(f"forces must have shape ({n_contacts},) or (n_networks, {n_contacts}) "
                                f"(one column per contact angle); got {F.shape}")
    return F, one


def _branch_lengths(network, n_contacts: int) -> np.ndarray:
    """The contacts' branch lengths ``network.length``, validated (positive, one per angle)."""
    length = as_float_array(get_attr(network, "length", "network"), "network.length", nonneg=True)
    if length.shape != (n_contacts,) or np.any(length <= 0):
        raise InvalidInputError(f"network.length must hold {n_contacts} positive branch lengths (one per "
                                f"contact angle); got shape {length.shape}, minimum "
                                f"{float(length.min()) if length.size else float('nan'):.3g}")
    return length


def stress_fourier_identity(forces, network, *, tau: float | None = None, kmax: int = 2,
                            params: Mapping[str, Any] | None = None) -> pd.DataFrame:
    r"""The Fourier moments of fbar that the stress constraints fix exactly, and the parts of the
    plain coefficients ``a_0, a_1, b_1`` that differ from them.

    Parameters
    ----------
    forces : SampleResult, or (n_contacts,) or (n_networks, n_contacts) array of float
        A sampler's result (its per-contact ``mean``), one force network, or one per row
        (e.g. sampled points of ``F_tau``: the identity then holds row by row).
    network : ContactNetwork
        ``phi`` and ``length`` (branch lengths ``|r_c|``) of the contacts, in the order of the
        force coordinates.
    tau : float, optional
        The imposed shear stress; adds the residuals of the identity ``a0_w - 1, a1_w - 2 tau,
        b1_w`` and ``a1_over_2tau``.
    kmax : int
        Highest harmonic of the regressions (>= 1), as in :func:`fourier_coefficients`.
    params : mapping, optional
        Columns added to every row.

    Returns
    -------
    DataFrame
        One row per force network. For ``c`` in ``a0, a1, b1``: ``c_w`` the length-weighted
        moment (the identity: ``1, 2 tau, 0``); ``c`` the plain regression coefficient of
        :func:`fourier_coefficients` (``method="contacts"``); ``c_fabric`` and ``c_corr``, with
        ``c = c_w + c_fabric - c_corr`` exactly (Notes); ``c_moment`` the plain moment. With `tau`:
        ``c_w_residual`` (the identity's residual: rounding and the solver's tolerance only),
        ``tau`` and ``a1_over_2tau`` (``a1 / 2 tau``). Also ``n_contacts, kmax``.

    Notes
    -----
    *The identity.* The stress rows (:func:`yielding.stress_rows`) are
    ``sigma_ab = V^{-1} sum_c f_c l_c n_a n_b`` with ``l_c = |r_c|`` and ``V = sum_c l_c =
    N_c <l>``; with ``n n = (I + D(phi))/2``, ``D = [[cos 2phi, sin 2phi], [sin 2phi, -cos 2phi]]``,
    the constraints ``sigma_xx = sigma_yy = 1/2``, ``sigma_xy = tau/2`` read, for
    ``g_c = f_c l_c / <l>``,

    ``<g> = 1,   2 <g sin 2phi> = 2 tau,   2 <g cos 2phi> = 0``

    (``<.>`` the plain mean over contacts): the length-weighted Fourier moments
    ``a0_w, a1_w, b1_w`` equal ``1, 2 tau, 0`` for every force network of ``F_tau``, and so for
    any average over it. This is a consistency check of a sampler, not a measurement.

    *What the plain coefficients are.* :func:`fourier_coefficients` regresses ``f`` (not ``g``)
    on the basis ``X`` of the contacts' own angles: ``a = M^{-1} m_f`` with
    ``M = X^T X / N_c`` (the fabric's Gram matrix) and ``m_f = X^T f / N_c``. With
    ``dl_c = l_c / <l> - 1`` and ``f = g - f dl``,

    ``a = M^{-1} m_g - M^{-1} m_{f dl} = a_w + (M^{-1} m_g - a_w) - M^{-1} m_{f dl}``,

    where ``a_w`` holds the identity's values (and the plain moments of ``g`` beyond ``b_1``).
    The *fabric* term ``c_fabric = [M^{-1} m_g]_c - c_w`` vanishes for a uniform angle density
    (``M = diag(1, 1/2, ..., 1/2)``); the *correlation* term ``c_corr = [M^{-1} m_{f dl}]_c``
    is the force-length covariance by angle, ``m_{f dl} = X^T (f dl) / N_c``: it vanishes when
    the forces do not depend on the branch lengths. So ``a_1 = 2 tau`` is *not* an identity for
    bidisperse disks: ``a_1 - 2 tau = a1_fabric - a1_corr`` exactly, where
    ``a1_corr ~ 2 <f dl sin 2phi>`` is positive when the longer branches carry the larger forces
    along the major axis. The same holds for ``a_0 - 1`` and ``b_1``. ``c_moment`` are the plain
    moments ``<f>, 2 <f sin 2phi>, 2 <f cos 2phi>`` (``= c_w - `` the moments of ``f dl``).
    The per-angle covariance itself is :func:`force_length_covariance`.
    """
    p = _phi_array(network)
    length = _branch_lengths(network, p.size)
    F, _ = _force_rows(forces, p.size)
    kmax = as_positive_int(kmax, "kmax")
    X = fourier_basis(p, kmax)
    dl = length / length.mean() - 1.0
    Minv = np.linalg.inv(X.T @ X / p.size)
    m_g = (F * (1.0 + dl)) @ X / p.size            # (n_networks, n_basis)
    m_fdl = (F * dl) @ X / p.size
    reg_g, reg_fdl = m_g @ Minv.T, m_fdl @ Minv.T
    rows = {"n_contacts": np.full(F.shape[0], p.size), "kmax": np.full(F.shape[0], kmax)}
    for c, j, k in _IDENTITY_COEFS:
        rows[f"{c}_w"] = k * m_g[:, j]
        rows[c] = reg_g[:, j] - reg_fdl[:, j]
        rows[f"{c}_fabric"] = reg_g[:, j] - k * m_g[:, j]
        rows[f"{c}_corr"] = reg_fdl[:, j]
        rows[f"{c}_moment"] = k * (m_g[:, j] - m_fdl[:, j])
    df = pd.DataFrame(rows)
    if tau is not None:
        tau = as_finite_real(tau, "tau")
        for c, v in _expected(tau).items():
            df[f"{c}_w_residual"] = df[f"{c}_w"] - v
        df["tau"] = tau
        df["a1_over_2tau"] = df["a1"] / (2.0 * tau) if tau != 0 else np.nan
    return add_params(df, params)


def force_length_covariance(forces, network, n_bins: int = 16, *,
                            params: Mapping[str, Any] | None = None) -> pd.DataFrame:
    r"""The covariance of contact force and branch length within each angle bin.

    Parameters
    ----------
    forces : SampleResult or (n_contacts,) array of float
        A result (its per-contact ``mean``) or one force network.
    network : ContactNetwork
        ``phi`` and ``length`` of the contacts.
    n_bins : int
        Angle bins (:func:`angle_labels`).
    params : mapping, optional
        Columns added to every row.

    Returns
    -------
    DataFrame
        One row per non-empty bin: ``label, phi`` (centre), ``n_contacts``, ``fbar`` (mean
        force), ``lbar`` (mean branch length over ``<l>`` of all contacts), ``cov_fl`` (the
        covariance of ``f`` and ``l / <l>`` over the bin's contacts), ``corr_fl`` (its
        correlation coefficient, nan when f does not vary), ``f_dl`` (the bin's mean of
        ``f (l/<l> - 1)`` = ``cov_fl + fbar (lbar - 1)``).

    Notes
    -----
    Within a bin the covariance is linear in the forces, so that of the mean forces is the
    ensemble mean of every sample's covariance (the correlation coefficient is not). The bin
    means ``f_dl`` are what the plain Fourier coefficients miss against the identity
    (:func:`stress_fourier_identity`): ``2 <f dl sin 2phi> = sum_b (n_b / N_c) f_dl_b sin 2phi_b``
    up to the angle spread within the bins, split into the force-length covariance
    (``cov_fl``) and the angle dependence of the mean branch length (``lbar - 1``).
    """
    p = _phi_array(network)
    length = _branch_lengths(network, p.size)
    F, one = _force_rows(forces, p.size)
    if not one:
        raise InvalidInputError(f"force_length_covariance takes one force network or a result; got "
                                f"{F.shape[0]} networks")
    f, x = F[0], length / length.mean()
    lab = angle_labels(p, n_bins)
    n = np.bincount(lab, minlength=n_bins).astype(float)
    keep = n > 0

    def bmean(v):
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.bincount(lab, weights=v, minlength=n_bins) / n
    fb, lb = bmean(f), bmean(x)
    cov = bmean(f * x) - fb * lb
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.sqrt((bmean(f * f) - fb ** 2) * (bmean(x * x) - lb ** 2))
    df = pd.DataFrame({"label": np.flatnonzero(keep), "phi": angle_bin_centres(n_bins)[keep],
                       "n_contacts": n[keep].astype(int), "fbar": fb[keep], "lbar": lb[keep],
                       "cov_fl": cov[keep], "corr_fl": corr[keep], "f_dl": bmean(f * (x - 1.0))[keep]})
    return add_params(df, params)


def fit_b2(result, phi, tau: float, *, method: str = "contacts", name: str = "fbar",
           params: Mapping[str, Any] | None = None) -> pd.DataFrame:
    r"""Fit :math:`\bar f = 1 + 2\tau\sin 2\phi - b_2\cos 4\phi` (tau known).

    One free parameter ``b2`` (the paper's sign: ``b2 > 0`` lowers fbar on the
    axes ``phi = 0, pi/2``). Same inputs, estimators and errors as
    :func:`fourier_coefficients`.

    Returns
    -------
    DataFrame
        One row: ``tau, b2, b2_stderr, b2_stderr_sampling, (b2_stderr_scaled),
        chi2, dof, rms_residual, n_contacts, method`` and `params`.
    """
    tau = as_finite_real(tau, "tau")
    p = _phi_array(phi)
    n_c = p.size
    if method == "contacts":
        y, y_se = _contact_means(result, n_c)
        x = -np.cos(4 * p)
        r = y - 1.0 - 2.0 * tau * np.sin(2 * p)
        fit = linear_fit(x[:, None], r, what="b2 fit over contacts")
        a = x / (x @ x)
        row = dict(tau=float(tau), b2=fit.coef[0], b2_stderr=fit.stderr_robust[0],
                   b2_stderr_sampling=(float(np.sqrt(np.sum(a**2 * y_se**2)))
                                       if y_se is not None else np.nan),
                   chi2=np.nan)
    elif method == "bins":
        mean, se, n_bins, lab, cnt, keep = _binned_label_mean(result, name, p)

        def bavg(v):
            return np.bincount(lab, weights=v, minlength=n_bins)[keep] / cnt[keep]
        x = bavg(-np.cos(4 * p))
        r = mean[keep] - 1.0 - 2.0 * tau * bavg(np.sin(2 * p))
        fit, _ = fit_with_known_errors(x[:, None], r, se[keep], what="b2 fit over angle bins")
        row = dict(tau=float(tau), b2=fit.coef[0], b2_stderr=fit.stderr[0],
                   b2_stderr_sampling=fit.stderr[0], b2_stderr_scaled=fit.stderr_scaled[0],
                   chi2=fit.chi2)
    else:
        raise InvalidInputError(f"method must be 'contacts' or 'bins'; got {method!r}")
    row.update(dof=fit.dof, rms_residual=float(np.sqrt(np.mean(fit.residuals**2))),
               n_contacts=n_c, method=method)
    return add_params(pd.DataFrame([row]), params)


def b2_sweep(items: Sequence[tuple[float, Any]], phi, *, method: str = "contacts",
             name: str = "fbar", params: Mapping[str, Any] | None = None) -> pd.DataFrame:
    """``b2(tau)`` over a sweep: one :func:`fit_b2` row per ``(tau, result)``.

    Exact points (``result is None``, e.g. the single network at tau_m) are
    skipped: with one force network fbar is that network's, not an average.
    """
    rows = [fit_b2(res, phi, tau, method=method, name=name) for tau, res in items
            if res is not None]
    if not rows:
        raise InvalidInputError("b2_sweep needs at least one (tau, result) with a result")
    return add_params(pd.concat(rows, ignore_index=True), params)


def fabric_moments(network, *, params: Mapping[str, Any] | None = None) -> pd.DataFrame:
    r"""Anisotropy of the contact fabric: with the force-length correlation, what makes the
    plain ``a_0, a_1, b_1`` differ from ``1, 2 tau, 0`` (the exact split:
    :func:`stress_fourier_identity`).

    Returns
    -------
    DataFrame
        One row: ``n_contacts``, plain angle moments ``cos2 = <cos 2phi>``,
        ``sin2 = <sin 2phi>`` (zero for a uniform angle density, scatter
        ``~ 1/sqrt(2 n_contacts)``), their branch-length-weighted versions
        ``cos2_w, sin2_w``, and ``length_cv`` (std/mean of branch lengths).
    """
    p = _phi_array(network)
    length = as_float_array(get_attr(network, "length", "network"), "network.length")
    check_same_length(phi=p, length=length)
    w = length / length.sum()
    df = pd.DataFrame([dict(n_contacts=p.size,
                            cos2=float(np.mean(np.cos(2 * p))), sin2=float(np.mean(np.sin(2 * p))),
                            cos2_w=float(w @ np.cos(2 * p)), sin2_w=float(w @ np.sin(2 * p)),
                            length_cv=float(length.std() / length.mean()))])
    return add_params(df, params)


def fabric_tensor(network, *, weighted: bool = True, params: Mapping[str, Any] | None = None) -> pd.DataFrame:
    r"""The fabric tensor of the contact normals, its deviatoric amplitude and direction.

    Parameters
    ----------
    network : ContactNetwork
        Its ``phi`` (contact angles) and, with `weighted`, ``length`` (branch lengths).
    weighted : bool
        Weight each contact by its branch length ``|r_c|`` (default): the
        weighting of the stress rows (:func:`yielding.stress_rows`), so that
        ``anisotropy`` is the ``a`` of the continuum stress
        (:mod:`analysis.fabric_bound`); False: every contact alike.
    params : mapping, optional
        Columns added to the row (N, z, seed, ...).

    Returns
    -------
    DataFrame
        One row: ``n_contacts``, ``R_xx, R_yy, R_xy`` (``R = <n n>``, trace 1),
        ``anisotropy`` (``a``), ``direction`` (``theta_c`` in ``[0, pi)``, radians)
        and ``direction_deg``, ``anisotropy_stderr`` (from the contact-to-contact
        scatter, contacts taken as independent), ``weighted``.

    Notes
    -----
    With ``w_c`` the weights (sum 1) the angle density truncated at its second
    harmonic is ``rho(phi) = pi^-1 [1 + a cos 2(phi - theta_c)]`` (Rothenburg and
    Bathurst, Geotechnique 39, 49 (1989), doi:10.1680/geot.1989.39.1.49), with

    ``a e^{2 i theta_c} = 2 sum_c w_c e^{2 i phi_c}``,

    so ``R = <n n> = I/2 + (a/4) D(theta_c)``, ``D(t) = [[cos 2t, sin 2t],
    [sin 2t, -cos 2t]]``, and ``a = 2 (R_1 - R_2)`` with ``R_1 >= R_2`` its
    eigenvalues; ``theta_c`` is the major eigenvector (more contacts along it).
    For an isotropic fabric ``a`` is biased upwards by its scatter (it is a
    modulus): about ``anisotropy_stderr`` at ``a ~ 0``.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> import numpy as np
    >>> net = SimpleNamespace(phi=np.array([0.0, 0.0, np.pi / 2]), length=np.ones(3))
    >>> r = fabric_tensor(net).iloc[0]
    >>> round(float(r["anisotropy"]), 12), round(float(r["direction_deg"]), 12), float(r["R_xx"])
    (0.666666666667, 0.0, 0.6666666666666666)
    """
    p = _phi_array(network)
    if p.size == 0:
        raise InvalidInputError("fabric_tensor needs a network with contacts; network.phi is empty")
    if weighted:
        length = as_float_array(get_attr(network, "length", "network"), "network.length", nonneg=True)
        check_same_length(phi=p, length=length)
        w = length / length.sum()
    else:
        w = np.full(p.size, 1.0 / p.size)
    m = 2.0 * complex(w @ np.exp(2j * p))
    a, d = abs(m), float(np.mod(np.angle(m) / 2.0, np.pi))
    proj = np.cos(2.0 * (p - d))                     # the scatter of a's own estimator
    se = 2.0 * float(np.sqrt(np.sum(w ** 2 * (proj - w @ proj) ** 2)))
    c, s = np.cos(2 * p), np.sin(2 * p)
    df = pd.DataFrame([dict(n_contacts=p.size, R_xx=float(w @ (1 + c) / 2), R_yy=float(w @ (1 - c) / 2),
                            R_xy=float(w @ s / 2), anisotropy=float(a), direction=d,
                            direction_deg=float(np.degrees(d)), anisotropy_stderr=se, weighted=bool(weighted))])
    return add_params(df, params)


# --------------------------------------------------------------------------
# second-order truncation and the bound on tau_m
# --------------------------------------------------------------------------

def fbar_truncated(phi, tau: float, b2: float) -> np.ndarray:
    """``1 + 2 tau sin 2phi - b2 cos 4phi`` (Snoeijer et al. 2006, Eq. 3)."""
    p = as_float_array(phi, "phi", ndim=None)
    tau, b2 = as_finite_real(tau, "tau"), as_finite_real(b2, "b2")
    return 1.0 + 2.0 * tau * np.sin(2 * p) - b2 * np.cos(4 * p)


def min_over_phi(tau: float, b2: float, *, n_grid: int = 2048) -> tuple[float, float]:
    """Global minimum of :func:`fbar_truncated` over ``phi in [0, pi)``.

    A dense grid brackets the minimum and a bounded Brent search refines it
    to ~1e-14 in phi (the function is pi-periodic and smooth).

    Returns
    -------
    (phi_min, fbar_min) : tuple of float
    """
    tau, b2 = as_finite_real(tau, "tau"), as_finite_real(b2, "b2")
    n_grid = as_positive_int(n_grid, "n_grid", minimum=4)
    grid = np.linspace(0.0, np.pi, n_grid, endpoint=False)
    vals = fbar_truncated(grid, tau, b2)
    h = np.pi / n_grid
    best = (np.nan, np.inf)
    # refine the two lowest grid minima: a symmetric pair can be nearly tied
    for i in np.argsort(vals)[:2]:
        res = optimize.minimize_scalar(lambda q: float(fbar_truncated(q, tau, b2)),
                                       bounds=(grid[i] - h, grid[i] + h), method="bounded",
                                       options={"xatol": 1e-14})
        if res.fun < best[1]:
            best = (float(np.mod(res.x, np.pi)), float(res.fun))
    return best


def tau_bound_given_b2(b2: float, *, require_minor_axis_minimum: bool = True) -> float:
    """Largest tau >= 0 with ``min_phi fbar_truncated(phi; tau, b2) >= 0``.

    With `require_minor_axis_minimum` the minimum of fbar must also sit on
    the minor axis ``phi = 3 pi/4`` (nan if no tau >= 0 allows that).
    ``min_phi fbar`` is concave in tau (a minimum of affine functions) and
    positive at tau = 0 for ``|b2| < 1``, so the feasible taus form an
    interval and its end is found by root finding.
    """
    b2 = as_finite_real(b2, "b2", lo=-1.0, hi=1.0, lo_open=True, hi_open=True,
                        must="in (-1, 1) for fbar(tau=0) > 0")

    def g(t):
        return min_over_phi(t, b2)[1]
    hi = 2.0
    while g(hi) >= 0:
        hi *= 2
    t_pos = optimize.brentq(g, 0.0, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps)
    if not require_minor_axis_minimum:
        return t_pos

    def gap(t):      # >= 0 iff the minimum is on the minor axis
        return min_over_phi(t, b2)[1] - float(fbar_truncated(MINOR_AXIS, t, b2))
    tol = 1e-12
    if gap(t_pos) >= -tol:
        return t_pos
    return np.nan


@dataclass(frozen=True)
class SecondOrderBound:
    r"""The largest tau allowed by ``fbar >= 0`` at second order.

    Attributes
    ----------
    tau_m, b2 : float
        Optimum of the semi-infinite LP (see :func:`second_order_bound`).
    phi_min, fbar_min : float
        Where ``fbar`` is smallest at the optimum, and its value (~0).
    n_iter : int
        Cutting-plane iterations.
    require_minor_axis_minimum : bool
    """

    tau_m: float
    b2: float
    phi_min: float
    fbar_min: float
    n_iter: int
    require_minor_axis_minimum: bool
    cuts: np.ndarray = field(repr=False)

    def curve(self, phi) -> np.ndarray:
        """The limiting ``fbar_max(phi)`` (Eq. 4 of the paper)."""
        return fbar_truncated(phi, self.tau_m, self.b2)


def second_order_bound(*, require_minor_axis_minimum: bool = True, tol: float = 1e-9,
                       max_iter: int = 500) -> SecondOrderBound:
    r"""Derive the bound on tau_m from ``fbar >= 0`` truncated at second order.

    Solves, by linear programming with cutting planes,

    ``max tau  over (tau, b2)  s.t.  1 + 2 tau sin 2phi - b2 cos 4phi >= 0
    for all phi``,

    which is linear in ``(tau, b2)`` with one constraint per angle. Each
    iteration solves the LP on the current set of angles (HiGHS) and adds the
    angle where the candidate fbar is smallest, until the violation is below
    `tol`. With `require_minor_axis_minimum` the constraints
    ``fbar(phi) >= fbar(3 pi/4)`` (also linear) are added: the broken contacts
    sit on the minor axis, as the paper's Fig. 2 shows.

    Parameters
    ----------
    require_minor_axis_minimum : bool
        Default True, the reading that reproduces the paper's Eq. (4).
    tol : float
        Largest allowed constraint violation at the end (HiGHS is run with
        feasibility tolerances of 1e-10 (its floor), so ~1e-9 is the attainable floor;
        the optimum then carries an error of order `tol`).

    Returns
    -------
    SecondOrderBound

    Notes
    -----
    Analytically, with ``s = sin 2phi`` and ``cos 4phi = 1 - 2 s^2``,
    ``fbar = (1 - b2) + 2 tau s + 2 b2 s^2`` on ``s in [-1, 1]``. For
    ``b2 <= tau/2`` its minimum is at ``s = -1`` (``phi = 3pi/4``), where
    ``fbar = 1 + b2 - 2 tau``; so ``tau <= (1 + b2)/2`` and ``tau >= 2 b2``,
    whose largest ``tau`` is ``2/3`` at ``b2 = 1/3``: Eq. (4),
    ``1 + 4/3 sin 2phi - 1/3 cos 4phi``. Without the minor-axis condition the
    minimum may move off the axis (``s = -tau/(2 b2)``) and
    ``tau^2 <= 2 b2 (1 - b2)`` allows ``tau = 1/sqrt(2)`` at ``b2 = 1/2``,
    where fbar has two zeros at ``phi = 5pi/8, 7pi/8`` and a local maximum on
    the minor axis. Snoeijer et al. (2006), doi:10.1103/PhysRevLett.96.098001.
    """
    def row(q):      # constraint  -(2 sin 2q) tau + (cos 4q) b2 <= 1
        return [-2.0 * np.sin(2 * q), np.cos(4 * q)], 1.0

    A, b = [], []
    for q in np.linspace(0.0, np.pi, 16, endpoint=False):
        a_, b_ = row(q)
        A.append(a_)
        b.append(b_)
    if require_minor_axis_minimum:
        sm, cm = np.sin(2 * MINOR_AXIS), np.cos(4 * MINOR_AXIS)

        def row_m(q):   # fbar(q) >= fbar(3pi/4):  -2 tau (s - sm) + b2 (c - cm) <= 0
            return [-2.0 * (np.sin(2 * q) - sm), np.cos(4 * q) - cm], 0.0
        for q in np.linspace(0.0, np.pi, 16, endpoint=False):
            a_, b_ = row_m(q)
            A.append(a_)
            b.append(b_)
        a_, b_ = row(MINOR_AXIS)
        A.append(a_)
        b.append(b_)
        # local condition for a minimum there, fbar''(3pi/4) >= 0, linear in
        # (tau, b2): d2/dphi2 of (2 sin 2phi, -cos 4phi) is (-8 sin 2phi, 16 cos 4phi).
        # The cuts alone enforce it only at fourth order in (phi - 3pi/4).
        A.append([8.0 * np.sin(2 * MINOR_AXIS), -16.0 * np.cos(4 * MINOR_AXIS)])
        b.append(0.0)
    cuts = []
    for it in range(1, max_iter + 1):
        res = optimize.linprog(c=[-1.0, 0.0], A_ub=np.array(A), b_ub=np.array(b),
                               bounds=[(0.0, 10.0), (-10.0, 10.0)], method="highs",
                               options={"primal_feasibility_tolerance": 1e-10,
                                        "dual_feasibility_tolerance": 1e-10})
        if res.status != 0:
            raise FitError(f"second_order_bound: LP failed at iteration {it}: {res.message}")
        tau, b2 = res.x
        phi_min, fmin = min_over_phi(tau, b2)
        viol = -fmin
        if require_minor_axis_minimum:
            viol = max(viol, float(fbar_truncated(MINOR_AXIS, tau, b2)) - fmin)
        if viol <= tol:
            return SecondOrderBound(tau_m=float(tau), b2=float(b2), phi_min=phi_min,
                                    fbar_min=fmin, n_iter=it,
                                    require_minor_axis_minimum=require_minor_axis_minimum,
                                    cuts=np.array(cuts))
        cuts.append(phi_min)
        a_, b_ = row(phi_min)
        A.append(a_)
        b.append(b_)
        if require_minor_axis_minimum:
            a_, b_ = row_m(phi_min)
            A.append(a_)
            b.append(b_)
    raise FitError(f"second_order_bound did not converge in {max_iter} iterations "
                   f"(violation {viol:.3g} > tol {tol:.3g})")


def limit_curve(phi, *, require_minor_axis_minimum: bool = True) -> pd.DataFrame:
    r"""The limiting ``fbar_max(phi)`` at the bound, as a table ``phi, fbar``.

    Computed from :func:`second_order_bound` (``1 + 4/3 sin 2phi - 1/3 cos 4phi``
    with the default); the optimum's ``tau_m, b2`` are added as columns.
    """
    bound = second_order_bound(require_minor_axis_minimum=require_minor_axis_minimum)
    p = as_float_array(phi, "phi")
    return pd.DataFrame({"phi": p, "fbar": bound.curve(p), "tau_m": bound.tau_m, "b2": bound.b2})


def to_arviz(result):
    """``result.to_arviz()`` with the angle-bin centres (:func:`angle_bin_centres`) as the label
    coordinates of every ``LabelMean`` trace (whose labels must be :func:`angle_labels` bins);
    empty bins are left out (their traces are NaN)."""
    traces = getattr(result, "traces", None)
    if traces is None:
        raise InvalidInputError(f"to_arviz needs a SampleResult, got {type(result).__name__}")
    coords = {k: angle_bin_centres(np.asarray(v).shape[2]) for k, v in traces.items() if np.ndim(v) == 3}
    return result.to_arviz(label_coords=coords)
