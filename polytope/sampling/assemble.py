"""The result of a run: estimates, observables, traces, kept samples and the chain state.

:func:`assemble_result` pools the finished chains' accumulators into a
:class:`~.result.SampleResult` (every standard error inf when the run has not
converged); :func:`point_result` is the result for a polytope that is one point.
"""

from __future__ import annotations

import time

import numpy as np

from polytope.errors import SamplingError
from polytope.validation import readonly

from .burn_in import BurnIn
from .chains import add_counters
from .estimates import ESS_MIN, RHAT_MAX, conservative_se, estimates, finalize_observables, inf_errors
from .geometry import SamplerGeometry
from .observables import pooled_batch_stderr
from .options import SampleOptions
from .result import ChainState, SampleResult
from .starts import Start

__all__ = ["assemble_result", "point_result"]


def point_result(P, opts: SampleOptions, t0: float, c0: float) -> SampleResult:
    """dim == 0: the polytope is one point."""
    x = readonly(np.array(P.hull.x0, dtype=np.float64))
    eq, mn = P.residuals(x)
    z = readonly(np.zeros_like(x))
    return SampleResult(
        method=opts.method, chains=opts.chains, dim=0, n_steps=0, n_samples=1,
        mean=x, var=z, mean_stderr=z, mean_sq_distance=0.0, mean_sq_distance_stderr=0.0,
        ess=float("inf"), rhat=1.0, converged=True, stopped_by="n_steps",
        wall_time=time.perf_counter() - t0, cpu_time=time.process_time() - c0,
        max_eq_residual=eq, min_x=mn, observables={}, state=None,
        samples=np.broadcast_to(x, (opts.chains, 1, x.size)) if opts.keeps else None,
        sample_index=readonly(np.zeros((opts.chains, 1), dtype=np.int64)) if opts.keeps else None,
        warnings=("dim == 0: the polytope is a single point; no sampling was done",),
    )


def _run_counters(chs, burn: BurnIn, opts: SampleOptions, thin: int, msd_raw: float, setup: tuple,
                  hull_route: str, rounding: str | None = None) -> dict:
    """Kernel counters summed over chains, and the burn-in and set-up record (``sample`` Notes)."""
    counters = {}
    for c in chs:
        add_counters(counters, c.walker.counters)
    counters["hull_route"] = hull_route
    if "p_build_time" in counters or "p_build_time" in burn.counters:
        counters["p_build_time"] = counters.get("p_build_time", 0.0) + burn.counters.get("p_build_time", 0.0)
    counters["max_resync_correction"] = max(c.walker.max_corr for c in chs)
    counters["burn_in"] = burn.counters
    counters["burn_in_steps"] = min(c.walker.burn_samples for c in chs) * thin
    counters["burn_in_steps_planned"] = burn.planned * thin
    counters["burn_in_rhat"] = burn.rhat
    counters["burn_in_stopped_by"] = burn.stopped_by
    counters["burn_in_time"] = burn.wall
    counters["burn_in_cpu_time"] = burn.cpu
    counters["setup_time"] = setup[0]
    counters["rounding"] = rounding or opts.rounding_name
    counters["setup_cpu_time"] = setup[1]
    # the estimate before the O(1/ESS) bias correction (2 sum var, ddof=1)
    counters["mean_sq_distance_uncorrected"] = msd_raw
    return counters


def _kept_samples(chs, geom: SamplerGeometry) -> tuple[np.ndarray, np.ndarray]:
    """The kept samples ``(chains, k, n)`` and their main-phase sample numbers ``(chains, k)``."""
    k = chs[0].acc.keeper.k
    out = np.empty((len(chs), k, geom.n))
    for i, c in enumerate(chs):
        c.acc.keeper.copy_into(out[i])
    index = np.broadcast_to(chs[0].acc.keeper.index, (len(chs), k)).copy()
    return readonly(out), readonly(index)


def _traces(chs, specs) -> tuple[dict, int]:
    """The returned traces ``{name: (chains, n_draws[, n_labels])}`` and their stride."""
    D = np.stack([c.acc.draws.rows for c in chs])
    out, col = {"g": readonly(D[:, :, 0].copy())}, 1
    for spec, acc in zip(specs, chs[0].acc.obs):
        w = acc.trace_width
        if w:
            v = D[:, :, col:col + w] if hasattr(spec, "labels") else D[:, :, col]
            out[spec.name] = readonly(np.ascontiguousarray(v))
            col += w
    return out, int(chs[0].acc.draws.stride)


def _chain_state(chs, geom: SamplerGeometry, opts: SampleOptions, m, thin: int, block_samples: int) -> ChainState:
    return ChainState(
        method=opts.method, x=readonly(geom.to_full(np.stack([c.walker.x for c in chs]))),
        rng_states=tuple(c.walker.rng.bit_generator.state for c in chs),
        bit_generator=type(chs[0].walker.rng.bit_generator).__name__,
        kernel_params=tuple(dict(c.walker.params) for c in chs),
        kernel_states=tuple(dict(c.walker.kstate) for c in chs),
        T=geom.T, pilot_mean=readonly(geom.to_full(m)), thin=thin, block_samples=block_samples,
        samples_done=chs[0].walker.counter, dim=opts.dim, metric=geom.metric,
    )


def assemble_result(P, chs, start: Start, burn: BurnIn, opts: SampleOptions, *, stopped_by: str,
                    t0: float, c0: float, setup: tuple) -> SampleResult:
    """The :class:`SampleResult` of the finished chains (errors inf when not converged).

    ``setup`` is ``(wall, cpu)`` seconds of set-up.  A ``ConvergenceWarning``
    message, if any, is the last entry of the result's ``warnings``.
    """
    geom, thin = burn.geom, start.thin
    est = estimates([c.acc for c in chs])
    n_samples = int(est.moments.count // opts.chains)
    if n_samples < 2:
        raise SamplingError(f"n_steps={opts.n_steps} with thin={thin} gives {n_samples} kept sample(s) "
                            "per chain; need >= 2")
    se = est.se
    mean_se = pooled_batch_stderr([c.acc.bm for c in chs])
    obs_res = finalize_observables([c.acc for c in chs], opts.observables)
    msgs = list(burn.warnings)
    if not est.converged:
        msgs.append(
            f"not converged: R-hat {est.rhat:.4f} (need < {RHAT_MAX}), bulk ESS {est.ess:.0f} (need >= "
            f"{ESS_MIN:.0f}) after {n_samples} samples x {opts.chains} chains; every standard error is "
            f"reported as inf (for mean_sq_distance the ESS-based one would be {se:.3g} and the "
            f"between-chain one {conservative_se([c.acc for c in chs]):.3g}, neither trustworthy): run longer")
        se = np.inf
        mean_se = np.full_like(mean_se, np.inf)
        obs_res = {k: inf_errors(v) for k, v in obs_res.items()}
    res_eq = [P.residuals(geom.to_full(c.walker.x)) for c in chs]
    samples, index = _kept_samples(chs, geom) if opts.keeps else (None, None)
    traces, stride = _traces(chs, opts.observables)

    def full(v):
        return readonly(geom.to_full(v))

    return SampleResult(
        method=opts.method, chains=opts.chains, dim=opts.dim, n_steps=n_samples * thin, n_samples=n_samples,
        mean=full(est.moments.mean), var=full(est.moments.var), mean_stderr=full(mean_se),
        mean_sq_distance=est.msd, mean_sq_distance_stderr=float(se), ess=float(est.ess), rhat=float(est.rhat),
        converged=est.converged, stopped_by=stopped_by,
        wall_time=time.perf_counter() - t0, cpu_time=time.process_time() - c0,
        max_eq_residual=float(max(e for e, _ in res_eq)), min_x=float(min(mn for _, mn in res_eq)),
        observables=obs_res, state=_chain_state(chs, geom, opts, burn.m, thin, start.block_samples),
        samples=samples, sample_index=index, traces=traces, trace_stride=stride, warnings=tuple(msgs),
        counters=_run_counters(chs, burn, opts, thin, est.msd_raw, setup, getattr(P.hull, "route", "dense"),
                               start.rounding_name),
    )
