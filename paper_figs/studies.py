r"""Studies beyond the figures, on the figures' machinery: ``python -m paper_figs spread|sweep|scaling``.

Two studies of Snoeijer et al., PRL 96, 098001 (2006),
doi:10.1103/PhysRevLett.96.098001, each planned as
:class:`~paper_figs.run.plan.PackingTask` and :class:`~paper_figs.run.plan.SampleTask`
values, run by :func:`paper_figs.run.execute.execute` through the same cache and
executor as a figure build (an ensemble with the same inputs that a build
already sampled is read back, not sampled again), and reduced by the pure
functions of :mod:`analysis` to tidy DataFrames:

:func:`spread_study`
    The packing-to-packing spread at fixed (N, z): the exact interval
    ``[tau_min, tau_m]`` of every packing (``tau_m / (2(z-4)/z)`` with the
    packing's own z, z_backbone and z_vertex at tau_m) and, optionally, L at
    one tau per packing; :func:`analysis.packing_mean` then separates the
    sampling error from the spread over packings.
:func:`scaling_study`
    Per z: one packing and its exact interval, L(tau) at ``tau = k tau_m /
    n_tau`` (k < n_tau) and at tau_m, the ellipse fit ``(L/L_m)^2 +
    (tau/tau_m)^2 = 1``, the Fourier coefficients and b2 of fbar(phi), and
    z_eff(tau); then :func:`analysis.scaling_table` and
    :func:`analysis.fit_scalings` over z (``L_m ~ sqrt(N (z - 4))``,
    ``tau_m ~ 2 (z - 4)/z``, Eqs. 8-9).

The tau values of a sweep are fractions of the exact tau_m that the packing
task computed once (:func:`yielding.yield_stress`), and every sample task is
handed that interval: no LP is solved again per tau.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from . import fig4
from .errors import ConfigError, PaperFigsError, TaskError
from .run.codecs import exact_row, network_from_payload
from .run.config import default_config
from .run.plan import Need, PackingTask, Tau, plan_packings, plan_samples
from .run.study import add_machinery_options, default_machinery, machinery_from_args, progress_printer, run_tasks
from .run.views import SampleView
from .run.workers import run_packing_task, run_sample_task

__all__ = ["SWEEP_OBSERVABLES", "Study", "study_config", "spread_study", "scaling_study",
           "main"]

#: Observables of a tau sweep: Fig. 4's, z_eff (L and the per-contact means behind
#: fbar's Fourier coefficients come from the always-on moments), so that a figure
#: build's ensembles serve a sweep with the same settings.
SWEEP_OBSERVABLES = fig4.OBSERVABLES


def study_config(N: int, z_values, *, seed: int = 1, potential: str = "wca", n_tau: int = 8,
                 method: str = "auto", chains: int = 4, n_steps: int | None = None,
                 time_budget: float | None = None, target_rel_error: float | None = None):
    """The :class:`~paper_figs.run.config.RunConfig` of a study.

    Parameters
    ----------
    N : int
        Disks per packing.
    z_values : sequence of float
        Target coordination numbers.
    seed : int
        Packing seed (:class:`~paper_figs.run.plan.PackingTask`); the sampler's
        streams derive from each task's content.
    potential : str
    n_tau : int
        Sweep points below tau_m, at least 2 (the ellipse has two
        parameters): ``tau_fractions = (0, 1/n_tau, ..., (n_tau - 1)/n_tau, 1)``.
    method, chains : str, int
        Sampler kernel and number of chains.
    n_steps : int, optional
        Kernel steps per chain (a deterministic run); overrides ``time_budget``.
    time_budget : float, optional
        Seconds per ensemble (default: the figures' ``time_per_task``); the
        ensemble is not continued beyond it.
    target_rel_error : float, optional
        Relative error of L^2 at which a timed run may stop early (default:
        the figures' value).

    Returns
    -------
    RunConfig

    Examples
    --------
    >>> cfg = study_config(64, [5.0, 6.0], n_tau=4, n_steps=500)
    >>> cfg.tau_fractions, cfg.n_steps
    ((0.0, 0.25, 0.5, 0.75, 1.0), 500)
    """
    from polytope.validation import check_scalar

    n_tau = check_scalar("n_tau", n_tau, kind="int", integral_float=True, lo=2, error=ConfigError)
    base = default_config()
    budget = base.time_per_task if time_budget is None else float(time_budget)
    return base.replace(
        name="study", N=int(N), z_values=tuple(float(z) for z in z_values), seed=int(seed),
        potential=potential, tau_fractions=tuple(k / n_tau for k in range(n_tau)) + (1.0,),
        method=method, chains=int(chains), n_steps=None if n_steps is None else int(n_steps),
        time_per_task=budget, max_time_per_task=budget, spread_packings=0, sample_packings=1,
        target_rel_error=base.target_rel_error if target_rel_error is None else float(target_rel_error))


# --------------------------------------------------------------------------- running tasks

def _sample(config, needs_by_seed, packings, executor, cache, on_done):
    """Plan the needs of each packing seed into sample tasks and run them.

    Returns
    -------
    dict
        ``(seed, Need) -> SampleView`` (the task, its payload and result).
    notes : list of str
        Capping notes of the planner (an absolute tau at or beyond the cap)
        and the ensembles not to be read as certain (not converged...).
    """
    planned, notes = [], []
    for seed, needs in needs_by_seed.items():
        cfg = config.replace(seed=int(seed))
        tau_m = {float(n.z): float(packings[PackingTask.of(cfg, n.z).key]["tau_max"]) for n in needs}
        tasks, index, cap_notes = plan_samples(cfg, needs, tau_m)
        notes.extend(f"seed {seed}: {m}" for m in cap_notes)
        by_point = {t.point: t for t in tasks}
        planned.extend((seed, n, by_point[index[n]]) for n in needs)
    tasks = list({t.key: t for _, _, t in planned}.values())
    out = run_tasks(sorted(tasks, key=lambda t: -t.cost_hint()), run_sample_task, executor, cache,
               args_for=lambda t: (packings[t.packing.key],), on_done=on_done, what="ensembles")
    views = {k: SampleView(oc.task, oc.payload, oc.cached) for k, oc in out.items()}
    notes.extend(f"{v.describe()}: {v.uncertain}" for v in views.values() if v.uncertain)
    return {(s, n): views[t.key] for s, n, t in planned}, notes


def _packings(tasks, executor, cache, on_done) -> dict:
    """``key -> payload`` of the packing tasks."""
    out = run_tasks(tasks, run_packing_task, executor, cache, on_done=on_done, what="packings")
    return {k: oc.payload for k, oc in out.items()}


@dataclass(frozen=True)
class Study:
    """What a study returns.

    Attributes
    ----------
    tables : dict str -> DataFrame
        Tidy tables by name (``--out`` writes ``<name>.csv``).
    notes : tuple of str
        What the planner changed (an absolute tau capped below tau_m) and
        the ensembles not to be read as certain, with the reason (the
        figures' verdict: R-hat, convergence, warnings).
    fits : dict float -> EllipseFit
        The ellipse fit per target z (:func:`scaling_study` only).
    """

    tables: dict
    notes: tuple = ()
    fits: dict = field(default_factory=dict)


# --------------------------------------------------------------------------- the spread

def _packing_row(task, pk: dict) -> dict:
    """The exact quantities of one packing payload, in the columns of the spread table."""
    return dict(N=int(task.N), z_target=float(task.z), seed=int(task.seed), **exact_row(pk))


def spread_study(config, seeds, *, tau: float = 0.0, sample_L: bool = True, cache=None,
                 executor=None, on_done=None) -> Study:
    r"""The exact interval (and L at one tau) over independent packings at each (N, z).

    Parameters
    ----------
    config : RunConfig
        N, z values, potential and sampler settings (:func:`study_config`);
        its ``seed`` is not used.
    seeds : sequence of int
        One packing per seed and z (``PackingTask(N, z, seed, potential)``).
    tau : float
        Absolute shear stress of the L ensembles (capped below tau_m as in
        the figures, with a note).
    sample_L : bool
        False: the exact (LP) quantities only, no sampling.
    cache : Cache, optional
        Default: none (everything computed).
    executor : ManagedExecutor, optional
        Default: in-process.
    on_done : callable, optional
        Called with each :class:`~paper_figs.run.execute.TaskOutcome` as it ends.

    Returns
    -------
    Study
        ``tables["packings"]``: one row per (z, seed) with ``N, z_target,
        seed`` and the columns of :func:`paper_figs.run.codecs.exact_row` (``z``
        reached, ``N_particles, n_contacts, tau_min_exact, tau_m_exact,
        tau_m_pred = 2(z-4)/z, tau_m_ratio`` with its own z,
        ``z_backbone_at_tau_m, z_vertex_at_tau_m, zero_in_interval,
        LP_status``), with ``sample_L`` also the columns of
        :func:`analysis.size_row`; ``tables["combined"]``:
        :func:`analysis.packing_mean` of the exact quantities (and L) by
        ``(N, z_target, tau)`` (``tau`` with ``sample_L`` only).

    Examples
    --------
    The exact interval of two packings (no sampling, no cache):

    >>> st = spread_study(study_config(64, [5.0]), [1, 2], sample_L=False)
    >>> per = st.tables["packings"]
    >>> per["seed"].tolist(), bool((per["tau_min_exact"] < 0).all() and (per["tau_m_exact"] > 0).all())
    ([1, 2], True)
    >>> st.tables["combined"]["quantity"].tolist()
    ['tau_m_exact', 'tau_m_ratio', 'tau_min_exact', 'z_vertex_at_tau_m', 'z']
    """
    import pandas as pd
    from analysis.force_space_size import size_row
    from analysis.packing_average import packing_mean

    seeds = [int(s) for s in seeds]
    if not seeds or len(set(seeds)) != len(seeds):
        raise ConfigError(f"seeds must be distinct and not empty, got {seeds}")
    cache, executor = default_machinery(cache, executor)
    pk_tasks = [PackingTask.of(config, z, seed=s) for z in config.z_values for s in seeds]
    packings = _packings(pk_tasks, executor, cache, on_done)
    rows = {(t.seed, float(t.z)): _packing_row(t, packings[t.key]) for t in pk_tasks}
    notes = []
    if sample_L:
        needs = {s: [Need(float(z), Tau.abs(tau)) for z in config.z_values] for s in seeds}
        got, notes = _sample(config, needs, packings, executor, cache, on_done)
        per = [size_row(v.result, v.tau, params=rows[(s, float(n.z))]) for (s, n), v in got.items()]
    else:
        per = [pd.DataFrame([r]) for r in rows.values()]
    per = pd.concat(per, ignore_index=True).sort_values(["z_target"], kind="stable", ignore_index=True)
    values = ["tau_m_exact", "tau_m_ratio", "tau_min_exact", "z_vertex_at_tau_m", "z"]
    by = [k for k in ("N", "z_target", "tau") if k in per.columns]
    comb = packing_mean(per, values + (["L"] if sample_L else []), by=by)
    return Study({"packings": per, "combined": comb}, tuple(notes))


# --------------------------------------------------------------------------- the tau sweep

def scaling_study(config, *, cache=None, executor=None, on_done=None) -> Study:
    r"""The closing table across z: one packing per z, a tau sweep on each.

    For each z of ``config.z_values``: the packing ``PackingTask(N, z,
    seed, potential)`` and its exact interval, one ensemble at every
    ``config.tau_fractions`` of tau_m (:func:`study_config`: ``k / n_tau``
    and 1) with the z_eff observable, then :func:`analysis.sweep_tables`; over z,
    :func:`analysis.scaling_table` and :func:`analysis.fit_scalings` of the
    ellipse fits.

    Parameters
    ----------
    config : RunConfig
    cache, executor, on_done
        As in :func:`spread_study`.

    Returns
    -------
    Study
        ``tables``: ``"scaling_table"`` (one row per z: ``z_target, z``
        (reached), ``N, N_particles, tau_m_exact, tau_m_fit(_stderr),
        tau_m_pred, L_m(_stderr), L_m_pred``, fit quality and ratios),
        ``"scaling_laws"`` (the one-parameter fits) and per z
        ``"<table>_z<z>"`` for each table of :func:`analysis.sweep_tables`;
        ``fits``: the ellipse fit per z.
    """
    import pandas as pd
    from analysis.paper_scalings import fit_scalings, scaling_table
    from analysis.tau_sweep import sweep_tables

    cache, executor = default_machinery(cache, executor)
    needs = [Need(float(z), Tau.frac(f), SWEEP_OBSERVABLES)
             for z in config.z_values for f in config.tau_fractions]
    pk_tasks = plan_packings(config, needs)
    packings = _packings(pk_tasks, executor, cache, on_done)
    got, notes = _sample(config, {config.seed: needs}, packings, executor, cache, on_done)
    tables, fits, rows = {}, {}, []
    for pt in pk_tasks:
        pk = packings[pt.key]
        items = [(v.tau, v.result) for (_, n), v in got.items() if float(n.z) == float(pt.z)]
        st, fit = sweep_tables(network_from_payload(pk), items, tau_m=float(pk["tau_max"]),
                               params=dict(N=int(config.N), z_target=float(pt.z), seed=int(config.seed)))
        fits[float(pt.z)] = fit
        rows.append(st["ellipse"])
        tables.update({f"{k}_z{float(pt.z):g}": v for k, v in st.items()})
    table = scaling_table(pd.concat(rows, ignore_index=True))
    return Study({"scaling_table": table, "scaling_laws": fit_scalings(table), **tables},
                 tuple(notes), fits)


# --------------------------------------------------------------------------- command line

_EPILOG = """examples:
  python -m paper_figs sweep --N 1024 --z 4.25 4.5 5 5.5 6 --seed 1 --n-tau 8 \\
      --method billiard --n-steps 300 --out results/scaling_N1024
  python -m paper_figs spread --N 256 --z 5 --seeds 1 2 3 4 --method billiard --n-steps 300
  python -m paper_figs spread --N 1024 --z 5 --seeds 1 2 3 4 5 6 7 8 --no-L --out results/spread_z5

Exit status: 0 done; 1 a task failed; 2 bad options."""


def _add_common(s) -> None:
    from .run.cache import package_version

    figs = default_config()
    s.add_argument("--version", action="version", version=f"%(prog)s {package_version()}")
    s.add_argument("--N", type=int, required=True, help="disks per packing")
    s.add_argument("--method", default="billiard", help="sampler kernel (default: billiard)")
    s.add_argument("--chains", type=int, default=4, help="chains per ensemble (default: 4)")
    s.add_argument("--n-steps", type=int, default=None, metavar="STEPS",
                   help="kernel steps per chain: a deterministic run (overrides --time-budget)")
    s.add_argument("--time-budget", type=float, default=None, metavar="SECONDS",
                   help=f"sampling seconds per ensemble (default: the figures' {figs.time_per_task:g} s)")
    s.add_argument("--target-rel-error", type=float, default=None, metavar="E",
                   help="relative error of L^2 at which a timed ensemble stops early "
                        f"(default: the figures' {figs.target_rel_error:g})")
    s.add_argument("--out", type=Path, default=None, metavar="DIR", help="directory for CSV tables")
    add_machinery_options(s)


def parse_args(argv=None) -> argparse.Namespace:
    """Parse ``python -m paper_figs spread|sweep ...`` (``scaling``: :func:`paper_figs.finite_size.parse_args`)."""
    ap = argparse.ArgumentParser(
        prog="python -m paper_figs", epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Studies on the figures' tasks, cache and executors: the packing-to-packing "
                    "spread and the tau sweep of one packing per z (Snoeijer et al., PRL 96, 098001 (2006)); "
                    "`python -m paper_figs scaling --help`: the finite-size scaling study over packing ensembles.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    sc = sub.add_parser("sweep", help="one packing per z: exact interval, L(tau), ellipse fit, b2, z_eff; "
                                      "then the scalings of L_m and tau_m over z")
    sp = sub.add_parser("spread", help="exact interval (and L at one tau) over many packings")
    for s in (sc, sp):
        _add_common(s)
    sc.add_argument("--z", type=float, nargs="+", required=True, help="target coordination numbers")
    sc.add_argument("--seed", type=int, default=1, help="packing seed (default: 1)")
    sc.add_argument("--n-tau", type=int, default=8, help="sweep points below tau_m, >= 2 (default: 8)")
    sp.add_argument("--z", type=float, required=True, help="target coordination number")
    sp.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4], help="packing seeds")
    sp.add_argument("--tau", type=float, default=0.0, help="shear stress of the L ensembles")
    sp.add_argument("--no-L", action="store_true",
                    help="exact (LP) quantities only: tau_m, tau_min, tau_m / (2(z-4)/z), "
                         "z_backbone and z_vertex at tau_m; no sampling")
    a = ap.parse_args(argv)
    for name in ("jobs", "n_steps", "chains"):
        if getattr(a, name) is not None and getattr(a, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(a, name)}")
    if a.time_budget is not None and not (0 < a.time_budget < float("inf")):
        ap.error(f"--time-budget must be > 0 seconds, got {a.time_budget}")
    if a.cmd == "spread" and min(a.seeds) < 0:
        ap.error(f"--seeds must be >= 0, got {a.seeds}")
    if a.cmd == "sweep" and a.seed < 0:
        ap.error(f"--seed must be >= 0, got {a.seed}")
    return a


def _setup(a):
    """Configuration, cache and executor of the parsed options (raises PaperFigsError)."""
    z = a.z if a.cmd == "sweep" else [a.z]
    config = study_config(a.N, z, seed=getattr(a, "seed", 0), n_tau=getattr(a, "n_tau", 8),
                          method=a.method, chains=a.chains, n_steps=a.n_steps,
                          time_budget=a.time_budget, target_rel_error=a.target_rel_error)
    return (config, *machinery_from_args(a))


def _show(df, cols=None) -> None:
    print((df if cols is None else df[[c for c in cols if c in df.columns]]).to_string(index=False))


def _print_study(cmd: str, study: Study) -> None:
    """The tables of a finished study on stdout."""
    import numpy as np
    from analysis.coordination import DEFAULT_THRESHOLD

    t = study.tables
    if cmd == "spread":
        _show(t["packings"], ["seed", "z", "N_particles", "tau_min_exact", "tau_m_exact", "tau_m_ratio",
                              "z_backbone_at_tau_m", "z_vertex_at_tau_m", "tau", "L", "L_stderr",
                              "converged", "cpu_time"])
        print()
        _show(t["combined"])
        return
    _show(t["scaling_table"], ["z_target", "z", "N", "N_particles", "tau_m_exact", "tau_m_fit",
                               "tau_m_fit_stderr", "tau_m_fit_stderr_scaled", "tau_m_pred", "L_m",
                               "L_m_stderr", "L_m_stderr_scaled", "L_m_pred", "chi2_dof"])
    print()
    _show(t["scaling_laws"])
    for z in study.fits:
        print(f"\n# z = {z:g}")
        _show(t[f"size_z{z:g}"], ["tau", "L", "L_stderr", "L_rel_error", "exact", "converged", "cpu_time"])
        _show(t[f"b2_z{z:g}"], ["tau", "b2", "b2_stderr"])
        ze = t[f"z_eff_z{z:g}"]
        _show(ze[np.isclose(ze["threshold"], DEFAULT_THRESHOLD)], ["tau", "z_eff", "z_eff_stderr", "exact"])


def main(argv=None) -> int:
    """Entry point of ``python -m paper_figs spread|sweep ...``; returns the exit status."""
    import pandas as pd

    argv = list(sys.argv[1:] if argv is None else argv)
    a = parse_args(argv)
    try:
        config, cache, executor = _setup(a)
    except PaperFigsError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        with executor:
            if a.cmd == "sweep":
                study = scaling_study(config, cache=cache, executor=executor, on_done=progress_printer(t0))
            else:
                study = spread_study(config, a.seeds, tau=a.tau, sample_L=not a.no_L, cache=cache,
                                     executor=executor, on_done=progress_printer(t0))
    except TaskError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    for note in study.notes:
        print(f"# note: {note}", file=sys.stderr)
    with pd.option_context("display.width", 250, "display.max_columns", 60):
        _print_study(a.cmd, study)
    print(f"\n# {time.perf_counter() - t0:.1f} s wall, {time.process_time() - c0:.1f} s CPU "
          f"(this process); {cache.stats.hits} cache hits; command: python -m paper_figs {' '.join(argv)}")
    if a.out is not None:
        a.out.mkdir(parents=True, exist_ok=True)
        for name, df in study.tables.items():
            df.to_csv(a.out / f"{name}.csv", index=False)
    return 0
