"""The observables a sampling task can measure: one registry entry per name.

A figure asks for observables by name (:class:`~paper_figs.run.plan.Need`); the
worker measures the union asked for at one ensemble.  Each entry of
:data:`REGISTRY` says everything about one observable:

``specs(task, labels)``
    the :mod:`polytope.sampling` observables the sampler streams for it;
``at_point(task, x, labels)``
    its result when the ensemble is a single force network ``x`` (the force
    space is a point, e.g. the optimal face at tau_m when it is a vertex):
    the same result types with zero errors;
``encode(result)``
    what the payload carries for it beyond the sampler's own result (whose
    observables travel in :func:`polytope.sampling.result.encode_result`);
``decode(payload, result)``
    what the figures read.

The always-on per-coordinate moments (from which ``L^2 = 2 sum Var f_c``) are
not an observable: every task measures them.

===============  ==========================================================
``"hist"``       P_phi(f): a label histogram over (contact-angle bin, force bin)
``"fbar"``       fbar(phi): per-angle-bin mean force
``"zeff"``       z_eff: per-network count of forces below each threshold of
                 :data:`analysis.coordination.DEFAULT_THRESHOLDS`
``"snapshot"``   one sampled force network (the final state of chain 0)
===============  ==========================================================
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

__all__ = ["Observable", "REGISTRY", "NAMES", "uses_labels", "specs_for", "at_point", "encode",
           "zeff_thresholds", "force_edges", "phi_labels"]


@dataclass(frozen=True)
class Observable:
    """One observable of a sampling task (see the module docstring for the four callables)."""

    name: str
    uses_labels: bool
    specs: Callable
    at_point: Callable
    encode: Callable
    decode: Callable


# ------------------------------------------------------------------ shared inputs

def phi_labels(phi, n_bins: int):
    """Contact-angle bin of every contact (:func:`analysis.angular.angle_labels`)."""
    from analysis.angular import angle_labels

    return angle_labels(phi, n_bins)


def force_edges(n_f_bins: int, f_max: float, zero_threshold: float):
    """Force-bin edges ``[0, zero_threshold, ..., f_max]`` (:func:`analysis.angular.force_edges`).

    The first bin isolates the delta-peak of (almost) broken contacts (the
    black area of Fig. 2b); shape (n_f_bins + 2,).
    """
    from analysis.angular import force_edges as edges

    return edges(f_max, n_f_bins, zero_threshold=zero_threshold)


def zeff_thresholds() -> tuple:
    """Thresholds (units of the mean force) at which z_eff is recorded: the
    default of :mod:`analysis.coordination` and its sensitivity grid."""
    from analysis.coordination import DEFAULT_THRESHOLDS

    return tuple(float(t) for t in DEFAULT_THRESHOLDS)


def _edges(task):
    return force_edges(task.n_f_bins, task.f_hist_max, task.zero_threshold)


def _per_label(labels):
    """``(n_labels, n_per_label)`` as the polytope label observables count them."""
    import numpy as np

    n_labels = int(labels.max()) + 1 if labels.size else 0
    return n_labels, np.bincount(labels, minlength=n_labels)[:n_labels]


def _zeros_like_ro(a):
    import numpy as np
    from polytope.validation import readonly

    return readonly(np.zeros_like(np.asarray(a, dtype=float)))


def _no_extra(result) -> dict:
    return {}


# ------------------------------------------------------------------ "hist"

def _hist_specs(task, labels) -> tuple:
    from polytope.sampling import LabelHistogram

    return (LabelHistogram(labels, _edges(task), name="hist"),)


def _hist_point(task, x, labels) -> dict:
    """The histogram of one network, binned as :class:`polytope.sampling.LabelHistogram` bins."""
    import numpy as np
    from polytope.validation import readonly
    from polytope.sampling import HistogramResult

    e = _edges(task)
    n_labels, n_per = _per_label(labels)
    counts = np.stack([np.histogram(x[labels == k], bins=e)[0] for k in range(n_labels)]).astype(np.int64)
    under = np.array([np.count_nonzero(x[labels == k] < e[0]) for k in range(n_labels)], np.int64)
    over = np.array([np.count_nonzero(x[labels == k] > e[-1]) for k in range(n_labels)], np.int64)
    with np.errstate(invalid="ignore", divide="ignore"):
        density = counts / (n_per[:, None] * np.diff(e)[None, :])
    return {"hist": HistogramResult(
        name="hist", edges=readonly(np.asarray(e, float)), counts=readonly(counts),
        underflow=readonly(under), overflow=readonly(over), n_per_label=readonly(n_per), n_samples=1,
        density=readonly(density), density_stderr=_zeros_like_ro(density))}


# ------------------------------------------------------------------ "fbar"

def _fbar_specs(task, labels) -> tuple:
    from polytope.sampling import LabelMean

    return (LabelMean(labels, name="fbar"),)


def _fbar_point(task, x, labels) -> dict:
    import numpy as np
    from polytope.validation import readonly
    from polytope.sampling import LabelMeanResult

    n_labels, n_per = _per_label(labels)
    mean = np.array([x[labels == k].mean() if n_per[k] else np.nan for k in range(n_labels)])
    err = np.where(n_per > 0, 0.0, np.nan)
    return {"fbar": LabelMeanResult(name="fbar", mean=readonly(mean), stderr=readonly(err),
                                    n_per_label=readonly(n_per))}


# ------------------------------------------------------------------ "zeff"

def _zeff_specs(task, labels) -> tuple:
    from analysis.coordination import threshold_observables

    return tuple(threshold_observables(zeff_thresholds()))


def _zeff_point(task, x, labels) -> dict:
    import numpy as np
    from analysis.coordination import threshold_name
    from polytope.sampling import ThresholdResult

    return {threshold_name(t): ThresholdResult(name=threshold_name(t), threshold=t,
                                               mean=float(np.count_nonzero(x < t)), stderr=0.0)
            for t in zeff_thresholds()}


def _zeff_decode(payload, result) -> dict:
    from analysis.coordination import threshold_name

    return {t: result.observables[threshold_name(t)] for t in zeff_thresholds()}


# ------------------------------------------------------------------ "snapshot"

def _snapshot_encode(result) -> dict:
    """One sampled force network (n,), not the mean: the final point of chain 0
    (a force space that is a single point: that point)."""
    import numpy as np

    x = result.mean if result.state is None else result.state.x[0]
    return {"snapshot": np.array(x, dtype=float)}


def _snapshot_decode(payload, result):
    import numpy as np

    return np.asarray(payload["snapshot"], dtype=float)


REGISTRY = {o.name: o for o in (
    Observable("hist", True, _hist_specs, _hist_point, _no_extra,
               lambda payload, result: result.observables["hist"]),
    Observable("fbar", True, _fbar_specs, _fbar_point, _no_extra,
               lambda payload, result: result.observables["fbar"]),
    Observable("zeff", False, _zeff_specs, _zeff_point, _no_extra, _zeff_decode),
    Observable("snapshot", False, lambda task, labels: (), lambda task, x, labels: {},
               _snapshot_encode, _snapshot_decode),
)}

#: The observable names a figure may ask for.
NAMES = tuple(REGISTRY)


def _of(task) -> list:
    """The observables of ``task`` in registry order."""
    return [n for n in NAMES if n in task.observables]


def uses_labels(names) -> bool:
    """True if any of ``names`` needs the contact-angle labels."""
    return any(REGISTRY[n].uses_labels for n in names)


def specs_for(task, labels) -> tuple:
    """Fresh polytope observable specifications of every observable of ``task``.

    Each call builds new ones: every sampling call accumulates its own segment.
    """
    return tuple(s for n in _of(task) for s in REGISTRY[n].specs(task, labels))


def at_point(task, x, labels) -> dict:
    """``result.observables`` of an ensemble that is the single network ``x`` (exact, zero error)."""
    import numpy as np

    x = np.asarray(x, dtype=float)
    out = {}
    for n in _of(task):
        out.update(REGISTRY[n].at_point(task, x, labels))
    return out


def encode(task, result) -> dict:
    """Payload entries of ``task``'s observables beyond ``result`` itself."""
    out = {}
    for n in _of(task):
        out.update(REGISTRY[n].encode(result))
    return out
