"""The sampling driver: :func:`sample`, a short function calling named phases.

``sample`` runs, over one frozen :class:`~.options.SampleOptions`:

=====================================  ==================================================
:func:`~.options.validate_options`     the arguments checked once (:mod:`.options`)
:func:`~.starts.start_chains`          geometry, rounding, start points, generators,
                                       kernel options resolved (:mod:`.starts`)
:func:`~.main_rounds.check_memory`     kept samples whose size is known in advance
:func:`~.burn_in.run_burn_in`          burn-in, doubled while the chains disagree
                                       (:mod:`.burn_in`)
:func:`~.main_rounds.run_main_rounds`  rounds sized by the pure
                                       :func:`~.main_rounds.next_round_size`
                                       (:mod:`.main_rounds`)
:func:`~.assemble.assemble_result`     the :class:`~.result.SampleResult` (:mod:`.assemble`)
=====================================  ==================================================

Kernels only move one chain (:mod:`.kernels.base`); :mod:`.chains` advances
chains in blocks, serially or in processes.

Notes
-----
``mean_sq_distance`` (``L^2`` of a force space) is ``2 sum_c var^_c`` with
variances free of the ``O(L^2 / ESS)`` low bias of MCMC sample variances; its
error is ``2 MCSE`` of the mean of ``g = |x - m|^2`` with Geyer's initial
monotone sequence ESS (Vehtari et al. 2021, doi:10.1214/20-BA1221);
``converged = rhat < 1.01 and ess >= 400``, else every standard error is
``inf`` and a :class:`~polytope.errors.ConvergenceWarning` is issued.
Derivations: :mod:`polytope.sampling.estimates`.  Re-syncs onto the hull
follow the chain's own sample counter, so N steps then N more equals 2N steps
with the same seed.

Stopping rules: with ``time_budget`` the set-up (hull, geometry, start-point LPs) cannot be
shortened (``counters["setup_time"]``); burn-in gets at most half of the rest
(:data:`~.burn_in.BURN_BUDGET_SHARE`); the main rounds are sized from the
measured rate to end near the budget, with at least
:data:`~.main_rounds.MIN_FIRST_ROUND` samples per chain.  ``target_rel_error``
stops once the relative standard error of the target is at most that *and*
the run has converged; without ``time_budget`` or ``n_steps`` as a cap a
chain that never mixes runs on.
"""

from __future__ import annotations

import time
import warnings

from polytope.errors import ConvergenceWarning

from .assemble import assemble_result, point_result
from .burn_in import run_burn_in
from .chains import Runner
from .kernels import KERNELS
from .main_rounds import check_memory, run_main_rounds
from .options import SampleOptions, check_rng, validate_options
from .result import SampleResult
from .starts import start_chains

__all__ = ["sample"]


def _run(P, opts: SampleOptions, rng, t0: float, c0: float) -> SampleResult:
    """The phases of :func:`sample` after validation (``dim >= 1``)."""
    start = start_chains(P, opts, rng)
    check_memory(start, opts)
    runner = Runner(opts.jobs, opts.chains, threads=KERNELS[opts.method].threads)
    # everything so far (hull, geometry, start points, worker start-up) is
    # set-up that no budget can shorten: measured and reported
    setup = (time.perf_counter() - t0, time.process_time() - c0)
    try:
        chs, burn = run_burn_in(start, opts, runner, t0=t0, setup_time=setup[0])
        chs, stopped_by = run_main_rounds(P, chs, start, burn, opts, runner, t0=t0)
    finally:
        runner.close()
    return assemble_result(P, chs, start, burn, opts, stopped_by=stopped_by, t0=t0, c0=c0, setup=setup)


def sample(P, method: str = "auto", *, chains: int | None = None, n_steps: int | None = None,
           burn_in: int | None = None, thin: int | None = None,
           time_budget: float | None = None, target_rel_error: float | None = None,
           target: str = "mean_sq_distance", observables=(), rounding="auto", state=None,
           keep_samples: bool = False, max_keep: int | None = None, jobs: int = 1,
           progress: bool = False, rng=None, options: dict | None = None) -> SampleResult:
    """Sample a bounded polytope ``{x : A x = b, x >= 0}`` uniformly (MCMC).

    Parameters
    ----------
    P : Polytope
    method : {"auto", "chr", "har", "ball", "billiard", ...}
        A key of ``polytope.sampling.KERNELS``; ``"auto"``: ``"billiard"`` if ``dim > 50``
        or ``hull.basis is None`` (the others refuse it), else ``"chr"``.
    chains : int, optional
        Independent chains (generators spawned from ``rng``).  Default: 4, or
        the continued state's (an explicit other number is an error).
    n_steps : int, optional
        Kernel steps per chain after burn-in (rounded up to a multiple of
        ``thin``); a cap with ``time_budget`` / ``target_rel_error``.
        Default without a stopping rule: 1000 kept samples.
    burn_in : int, optional
        Steps per chain discarded first.  Default for a fresh run: ``200 *
        thin`` steps, doubled (up to 8 times) while the chains disagree (split
        R-hat of g >= 1.05); 0 when continuing.
    thin : int, optional
        Steps per kept sample; default ``Kernel.default_thin`` (``D`` for
        CHR: one sweep).
    time_budget : float, optional, seconds
        Wall time of the whole call (stopping rules: module Notes).
    target_rel_error : float, optional
        Stop once the relative standard error of ``target`` is at most this
        and the run has converged; give ``time_budget`` or ``n_steps`` as a cap.
    target : str
        ``"mean_sq_distance"``, ``"L"`` (= sqrt of it) or the name of a
        ``LabelMean`` / ``Threshold`` observable (max relative error over labels).
    observables : sequence of LabelHistogram | LabelMean | Threshold
    rounding : "auto", None, "pilot", "ellipsoid", "dikin" or (D, D) array
        Affine rounding of the directions (the maps: :mod:`polytope.sampling.rounding`;
        ``"pilot"`` is refitted in burn-in).  Estimates stay in the original
        coordinates; the map is ``state.T``.  ``"auto"``: the run of ``"dikin"`` when the
        Dikin axes spread by 4 or more (a slab, e.g. near yield), else of ``None``.  Without a
        basis the billiard applies ``"dikin"`` as a diagonal metric (``state.metric``).
    state : ChainState or array_like, optional
        A ``ChainState`` continues a previous run exactly (generators,
        rounding, kernel parameters and counters, pilot mean); an array
        ``(n,)`` or ``(chains, n)`` gives start points (checked).
    keep_samples : bool
        Also return all kept samples ``(chains, n_samples, n)`` (memory checked first).
    max_keep : int, optional
        Keep at most this many samples per chain (implies keeping), evenly
        spread by thinning by halving (:class:`~.chains.Halving`; numbers in
        ``res.sample_index``); ``2 chains max_keep n`` doubles, checked first.
    jobs : int
        Processes (one BLAS thread each; a script needs an ``if __name__ ==
        "__main__":`` guard); results are identical to ``jobs=1``.
    progress : bool
        A tqdm bar per main round: seconds against ``time_budget`` (else
        samples), relative error of ``target`` and R-hat of g (measured).
    rng : None, int seed, SeedSequence or Generator (not a legacy RandomState)
    options : dict, optional
        Kernel options (e.g. ``{"delta": 0.1}`` for the ball walk).

    Returns
    -------
    SampleResult
        Estimates and errors as the module Notes define them (with ``hull_route``,
        ``billiard_route``, ``p_build_time`` in ``counters``).

    Raises
    ------
    InfeasiblePolytopeError, UnboundedPolytopeError, StartPointError, SamplingError, MemoryLimitError

    Examples
    --------
    The triangle ``{x1 + x2 + x3 = 1, x >= 0}``: each coordinate has mean 1/3.

    >>> import numpy as np
    >>> from polytope import Polytope
    >>> P = Polytope(np.ones((1, 3)), np.ones(1))
    >>> res = sample(P, "chr", n_steps=4000, rng=0)
    >>> res.converged, res.chains, res.dim
    (True, 4, 2)
    >>> bool(np.all(np.abs(res.mean - 1 / 3) < 5 * res.mean_stderr))
    True
    >>> more = sample(P, state=res.state, n_steps=2000)
    >>> more.n_samples
    1000
    """
    t0, c0 = time.perf_counter(), time.process_time()
    check_rng(rng)
    opts = validate_options(P, method, chains=chains, n_steps=n_steps, burn_in=burn_in, thin=thin,
                            time_budget=time_budget, target_rel_error=target_rel_error, target=target,
                            observables=observables, rounding=rounding, state=state,
                            keep_samples=keep_samples, max_keep=max_keep, jobs=jobs, progress=progress,
                            options=options)
    res = point_result(P, opts, t0, c0) if opts.dim == 0 else _run(P, opts, rng, t0, c0)
    if not res.converged:
        warnings.warn(res.warnings[-1], ConvergenceWarning, stacklevel=2)
    return res
