"""Result types of :func:`polytope.sampling.sample`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "SampleResult",
    "ChainState",
    "HistogramResult",
    "LabelMeanResult",
    "ThresholdResult",
]


@dataclass(frozen=True, eq=False)
class ChainState:
    """Everything needed to continue a run exactly.

    ``sample(P, method, state=res.state, n_steps=N)`` continues every chain
    where it stopped, with the same (frozen) kernel options, rounding map and
    pilot mean; N steps then N more equals 2N steps with the same seed.

    Attributes
    ----------
    method : str
    x : (chains, n) float64
        Current points (all n coordinates).
    rng_states : tuple of dict
        ``bit_generator.state`` of every chain's generator.
    bit_generator : str
        Name of the bit generator class (``"PCG64"``).
    kernel_params : tuple of dict
        Frozen options of every chain's kernel (e.g. the ball walk's radius).
    T : (D, D) float64 or None
        Rounding map in hull coordinates.
    pilot_mean : (n,) float64
        Mean at the end of burn-in: centre of the trace ``g = |x - m|^2``.
    thin : int
    block_samples : int
        Driver block length in kept samples (re-syncs happen on block
        boundaries of the chain's own sample counter).
    samples_done : int
        Kept samples per chain since the end of burn-in (all runs).
    dim : int
    """

    method: str
    x: np.ndarray
    rng_states: tuple
    bit_generator: str
    kernel_params: tuple
    T: np.ndarray | None
    pilot_mean: np.ndarray
    thin: int
    block_samples: int
    samples_done: int
    dim: int

    @property
    def chains(self) -> int:
        return int(self.x.shape[0])


@dataclass(frozen=True, eq=False)
class HistogramResult:
    """Per-label histogram of coordinate values (see ``LabelHistogram``).

    Attributes
    ----------
    name : str
    edges : (n_bins + 1,)
    counts : (n_labels, n_bins) int64
        Over all chains, kept samples and coordinates of each label.
    underflow, overflow : (n_labels,) int64
    n_per_label : (n_labels,) int
        Coordinates (of all n) carrying each label.
    n_samples : int
        Kept samples over all chains.
    density : (n_labels, n_bins) float
        ``counts / (n_samples * n_per_label * bin_width)`` (integrates to the
        in-range fraction).  nan for labels with no coordinate.
    density_stderr : (n_labels, n_bins) float
        Batch-means standard error of ``density``.
    """

    name: str
    edges: np.ndarray
    counts: np.ndarray
    underflow: np.ndarray
    overflow: np.ndarray
    n_per_label: np.ndarray
    n_samples: int
    density: np.ndarray
    density_stderr: np.ndarray


@dataclass(frozen=True, eq=False)
class LabelMeanResult:
    """Per-label mean of the coordinates (see ``LabelMean``).

    Attributes
    ----------
    name : str
    mean : (n_labels,) float
        Expectation of the per-sample mean of the coordinates with that label.
    stderr : (n_labels,) float
        Batch-means standard error.
    n_per_label : (n_labels,) int
    """

    name: str
    mean: np.ndarray
    stderr: np.ndarray
    n_per_label: np.ndarray


@dataclass(frozen=True, eq=False)
class ThresholdResult:
    """Expected number of coordinates below a threshold (see ``Threshold``).

    Attributes
    ----------
    name : str
    threshold : float
    mean : float
    stderr : float
        Batch-means standard error.
    """

    name: str
    threshold: float
    mean: float
    stderr: float


@dataclass(frozen=True, eq=False)
class SampleResult:
    """Outcome of a uniform-sampling run (all arrays read-only).

    Attributes
    ----------
    method : str
    chains : int
    dim : int
    n_steps : int
        Kernel steps per chain after burn-in in this call.
    n_samples : int
        Kept (thinned) samples per chain that entered the estimates.
    mean, var, mean_stderr : (n,) float
        Per-coordinate mean, sample variance (pooled over chains, ddof=1,
        about the pooled mean; *not* corrected for autocorrelation, so that
        results can be pooled exactly from ``(n_samples, mean, var)``) and
        the batch-means standard error of the mean (implicit zeros: 0, 0, 0).
    mean_sq_distance : float
        Estimate of E|X - X'|^2 for two independent uniform points (L^2 of a
        force space): ``2 sum_c (var_c (N - 1) / N + Var^(mean_c))`` with
        ``N = chains * n_samples`` and ``Var^(mean_c)`` the between-chain
        estimate of the variance of the pooled mean (one chain: batch
        means).  Free of the ``O(L^2 / ESS)`` low bias of ``2 sum var``
        (kept in ``counters["mean_sq_distance_uncorrected"]``); see
        ``sample`` Notes and
        :func:`polytope.sampling.observables.unbiased_variance`.
    mean_sq_distance_stderr : float
        Monte Carlo standard error (delta method, see ``sample`` Notes);
        ``inf`` when ``converged`` is False (so are all other errors).
    ess : float
        Bulk effective sample size of the trace ``g = |x - m|^2``.
    rhat : float
        Rank-normalised split R-hat of ``g`` (max of bulk and folded).
    converged : bool
        ``rhat < 1.01 and ess >= 400``.
    stopped_by : str
        ``"n_steps"``, ``"time_budget"`` or ``"target_rel_error"``.
    wall_time, cpu_time : float, seconds
        ``cpu_time`` is this process's (with ``jobs > 1`` the workers' CPU
        time is not included).
    max_eq_residual : float
        ``max |A x - b| / max(1, |b|_inf)`` over the final chain points.
    min_x : float
        Smallest coordinate of the final chain points.
    observables : dict[str, HistogramResult | LabelMeanResult | ThresholdResult]
    state : ChainState or None
        For continuation (None when ``dim == 0``).
    samples : (chains, n_samples, n) or None
        Only with ``keep_samples=True``.
    warnings : tuple of str
    counters : dict
        Kernel counters summed over chains (steps, accepted, ...), the
        burn-in and set-up counters of ``sample`` Notes, and
        ``mean_sq_distance_uncorrected`` (``2 sum var``, the estimate before
        the bias correction).
    """

    method: str
    chains: int
    dim: int
    n_steps: int
    n_samples: int
    mean: np.ndarray
    var: np.ndarray
    mean_stderr: np.ndarray
    mean_sq_distance: float
    mean_sq_distance_stderr: float
    ess: float
    rhat: float
    converged: bool
    stopped_by: str
    wall_time: float
    cpu_time: float
    max_eq_residual: float
    min_x: float
    observables: dict = field(default_factory=dict)
    state: ChainState | None = None
    samples: np.ndarray | None = None
    warnings: tuple = ()
    counters: dict = field(default_factory=dict)

    @property
    def L(self) -> float:
        """``sqrt(mean_sq_distance)``."""
        return float(np.sqrt(self.mean_sq_distance))

    @property
    def L_stderr(self) -> float:
        """Standard error of ``L`` (delta method: ``se(L^2) / (2 L)``)."""
        L = self.L
        return float(self.mean_sq_distance_stderr / (2 * L)) if L > 0 else 0.0
