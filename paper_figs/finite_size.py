r"""The finite-size scaling study over packing ensembles: ``python -m paper_figs scaling``.

Snoeijer et al., PRL 96, 098001 (2006), doi:10.1103/PhysRevLett.96.098001,
state ``tau_m ~ 2(z - 4)/z`` and ``L_m ~ sqrt(N (z - 4))`` (Eqs. 8-9) from
one packing per z at one N.  This study measures them as laws: at every
(N, z) of the settings,

* K packings (``PackingTask(N, z, seed)``, seeds ``1 .. K``) and the exact
  interval ``[tau_min, tau_m]`` of each by LP (:func:`yielding.yield_stress`);
* the first K_s of them sampled at ``tau = f tau_m`` for each sampled
  fraction f (``tau = 0`` gives ``L_m``; with two or more fractions below
  tau_m the ellipse ``(L/L_m)^2 + (tau/tau_m)^2 = 1`` is fitted per packing);

then per (N, z) the packing means with both errors
(:func:`analysis.packing_average.packing_mean_wide`), the power law of
``sd(tau_m)`` against N, the prefactors extrapolated to N -> infinity in
1/N and in 1/sqrt(N), and z_c fitted free and fixed at 4
(:mod:`analysis.finite_size`).  Every law uses the *reached* z and the
number of non-rattler grains of each packing.

The tasks are the figures' own (:class:`~paper_figs.run.plan.PackingTask`,
:class:`~paper_figs.run.plan.SampleTask`), run by
:func:`paper_figs.run.execute.execute` on the process pool or a Dask cluster and
cached with them: a rerun with more packings computes only the new ones.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field

from .run.codecs import exact_row
from .run.config import default_config
from .errors import ConfigError
from .run.plan import Need, PackingTask, Tau, plan_samples

__all__ = ["ScalingSettings", "settings_named", "default_packings", "default_sampled", "scaling_config",
           "plan_scaling", "run_scaling", "ScalingStudy"]


def default_packings(N: int) -> int:
    """Packings per (N, z) for the exact interval: 16 up to N = 1024, then 8, 4 and 2."""
    return 16 if N <= 1024 else 8 if N <= 2048 else 4 if N <= 4096 else 2


#: sizes ``--large`` adds to the study, and the smallest size whose ensembles run
#: one at a time with their chains as threads (one dense projector per ensemble)
LARGE_NS = (8192, 16384)
LARGE_MIN_N = 8192


#: measured cost of one large ensemble (benchmarks/scale.md), quoted by ``--help``
LARGE_COST = ("measured on a loaded 2-core machine, L(0) to 1 %%: 8.3 GB peak and 15 min wall at "
              "z = 5, 10.6 GB and 18 min at z = 6; estimated from these per-ensemble costs, the "
              "five default z take about 4 hours; benchmarks/scale.md")


def large_sampled(N: int) -> int:
    """Packings per (N, z) sampled with ``--large``: 4 at N = 4096, 2 at 8192 and 16384, else as default."""
    return 4 if N == 4096 else 2 if N >= LARGE_MIN_N else default_sampled(N)


def sampler_threads() -> int:
    """Chain threads of one large ensemble: the cores this process may use, at most 4
    (the billiard's own rule for the threads that build its projector)."""
    from polytope.sampling.kernels.billiard import build_threads

    return build_threads()


def default_sampled(N: int) -> int:
    """Packings per (N, z) sampled: 3 up to N = 1024, 2 at 2048, 1 at 4096, none above.

    Notes
    -----
    A converged ensemble at tau = 0 costs about 100 CPU-s at N = 4096 and
    about 900 CPU-s at N = 16384, z = 5 (``benchmarks/scale.md``); the
    default study keeps to one packing at 4096 and none above, and
    ``--large`` samples K_s = 4 at 4096 and 2 at 8192 and 16384.
    """
    return 3 if N <= 1024 else 2 if N <= 2048 else 1 if N <= 4096 else 0


@dataclass(frozen=True)
class ScalingSettings:
    """What the scaling study computes.

    Attributes
    ----------
    Ns, z_values : tuple
        Sizes and target coordination numbers.
    packings, sampled : tuple of int, optional
        K and K_s per N (same length as ``Ns``); default
        :func:`default_packings` and :func:`default_sampled`.
    tau_fractions : tuple of float
        Sampled ``tau / tau_m`` (0 first: L_m) up to ``ellipse_max_N``.
    ellipse_max_N : int
        Above it only ``tau = 0`` is sampled (no ellipse fit).
    seed0 : int
        Seeds of the packings are ``seed0, seed0 + 1, ...``.
    name : str
        "paper", "quick" or "tiny" (the sampler's budgets follow it).
    n_steps : int, optional
        Kernel steps per chain (deterministic runs: tests).
    method : str
        Sampler kernel (``polytope.sample``'s ``method``).
    """

    Ns: tuple = (256, 512, 1024, 2048, 4096)
    z_values: tuple = (4.25, 4.5, 5.0, 5.5, 6.0)
    packings: tuple | None = None
    sampled: tuple | None = None
    tau_fractions: tuple = (0.0, 0.5, 0.8)
    ellipse_max_N: int = 1024
    seed0: int = 1
    name: str = "paper"
    n_steps: int | None = None
    method: str = "auto"
    potential: str = "wca"

    def __post_init__(self):
        from polytope.validation import check_scalar

        def count(name, value, lo):
            check_scalar(name, value, kind="int", integral_float=True, lo=lo, error=ConfigError)

        for what, vals in (("Ns", self.Ns), ("z_values", self.z_values)):
            if not vals or len(set(vals)) != len(vals):
                raise ConfigError(f"{what} must be distinct and not empty; got {vals}")
        for N in self.Ns:
            count("N", N, 8)
        for z in self.z_values:
            if not (4.0 < float(z) < 7.0):
                raise ConfigError(f"z must lie in (4, 7) (above isostaticity, below a packing's reach); got {z}")
        for what, vals in (("packings", self.packings), ("sampled", self.sampled)):
            if vals is not None and len(vals) != len(self.Ns):
                raise ConfigError(f"{what} must give one count per N ({len(self.Ns)}); got {vals}")
        for N, K, Ks in zip(self.Ns, self.K_list(), self.Ks_list()):
            count("packings", K, 1)
            count("sampled", Ks, 0)
            if Ks > K:
                raise ConfigError(f"N = {N}: sampled packings ({Ks}) cannot exceed packings ({K})")
        fr = tuple(float(f) for f in self.tau_fractions)
        if not fr or fr[0] != 0.0 or any(not (0.0 <= f < 1.0) for f in fr) or len(set(fr)) != len(fr):
            raise ConfigError(f"tau_fractions must start at 0 and lie in [0, 1), distinct; got {fr}")

    def K_list(self) -> tuple:
        """K per N: the packings whose exact interval is computed."""
        return tuple(self.packings) if self.packings is not None else tuple(default_packings(N) for N in self.Ns)

    def Ks_list(self) -> tuple:
        """K_s per N: the packings of them that are sampled."""
        return tuple(self.sampled) if self.sampled is not None else tuple(default_sampled(N) for N in self.Ns)

    def fractions_at(self, N: int) -> tuple:
        """The sampled tau / tau_m at size N."""
        return tuple(self.tau_fractions) if N <= self.ellipse_max_N else (0.0,)

    def seeds(self, K: int) -> list:
        """The packing seeds ``seed0, ..., seed0 + K - 1``."""
        return [int(self.seed0) + k for k in range(int(K))]

    def replace(self, **kw) -> "ScalingSettings":
        """A copy with ``kw`` changed (validated again)."""
        return ScalingSettings(**{**asdict(self), **kw})


def settings_named(name: str) -> ScalingSettings:
    """The study's defaults ("paper"), a short run ("quick": N = 128-512, three z) or a test size ("tiny")."""
    if name == "paper":
        return ScalingSettings()
    if name == "quick":
        return ScalingSettings(Ns=(128, 256, 512), z_values=(4.5, 5.0, 6.0), packings=(8, 8, 8),
                               sampled=(2, 2, 2), name="quick")
    if name == "tiny":
        return ScalingSettings(Ns=(32, 64), z_values=(5.0, 6.0), packings=(3, 3), sampled=(2, 2),
                               ellipse_max_N=64, name="tiny", n_steps=3000, method="billiard")
    raise ConfigError(f"unknown settings {name!r}; use 'paper', 'quick' or 'tiny'")


def scaling_config(settings: ScalingSettings, N: int):
    """The :class:`~paper_figs.run.config.RunConfig` of the ensembles at size N.

    The figures' sampler settings (target 1 % on L^2, converged = R-hat <
    1.01 and ESS >= 400, the Dikin rounding from 0.5 tau_m on); the time
    budgets grow in proportion to N above 1024 (the bounces a converged walk
    needs grow with the dimension).
    """
    base = default_config()
    grow = max(1.0, N / 1024.0)
    if settings.name != "paper":
        base = base.replace(time_per_task=30.0, max_time_per_task=120.0)
    return base.replace(
        name=f"scaling-{settings.name}", N=int(N), z_values=tuple(float(z) for z in settings.z_values),
        seed=int(settings.seed0), potential=settings.potential, tau_fractions=settings.fractions_at(N),
        time_per_task=base.time_per_task * grow, max_time_per_task=base.max_time_per_task * grow,
        n_steps=settings.n_steps, spread_packings=0, sample_packings=1, chains=4, method=settings.method)


@dataclass
class ScalingPlan:
    """The study's tasks: packings by (N, z, seed) and, per sampled packing, its needs."""

    settings: ScalingSettings
    packings: dict = field(default_factory=dict)      # (N, z, seed) -> PackingTask
    sampled: dict = field(default_factory=dict)       # (N, z, seed) -> list of Need


def plan_scaling(settings: ScalingSettings) -> ScalingPlan:
    """Every packing task and, for the first K_s seeds of each (N, z), the needs to sample."""
    plan = ScalingPlan(settings)
    for N, K, Ks in zip(settings.Ns, settings.K_list(), settings.Ks_list()):
        cfg = scaling_config(settings, N)
        for z in settings.z_values:
            for i, s in enumerate(settings.seeds(K)):
                plan.packings[(N, float(z), s)] = PackingTask.of(cfg, z, seed=s)
                if i < Ks:
                    plan.sampled[(N, float(z), s)] = [Need(float(z), Tau.frac(f), seed=s)
                                                       for f in settings.fractions_at(N)]
    return plan


def _lp_ok(pk: dict) -> bool:
    return str(pk["yield_status"]) == "OPTIMAL" and math.isfinite(float(pk["tau_max"]))


def _drop_failed_lps(plan: ScalingPlan, payloads: dict) -> list:
    """Packings whose yield LP did not end OPTIMAL are not sampled (their tau_m is unknown); the notes."""
    notes = []
    for key, task in sorted(plan.packings.items()):
        pk = payloads[task.key]
        if not _lp_ok(pk):
            notes.append(f"N = {key[0]}, z = {key[1]:g}, seed {key[2]}: yield LP {pk['yield_status']}; "
                         "left out of every mean and not sampled")
            plan.sampled.pop(key, None)
    return notes


def _sample_tasks(plan: ScalingPlan, payloads: dict) -> tuple[list, dict, list]:
    """Sample tasks of the plan (tau from each packing's exact tau_m), ``(N, z, seed, f) -> task``, notes."""
    tasks, where, notes = [], {}, []
    by_N = {}
    for (N, z, s), needs in plan.sampled.items():
        by_N.setdefault(N, []).extend(needs)
    for N, needs in by_N.items():
        cfg = scaling_config(plan.settings, N)
        tau_m = {(float(n.z), int(n.seed)): float(payloads[plan.packings[(N, float(n.z), int(n.seed))].key]
                                                   ["tau_max"]) for n in needs}
        ts, index, cap = plan_samples(cfg, needs, tau_m)
        notes.extend(f"N = {N}: {m}" for m in cap)
        by_point = {t.point: t for t in ts}
        tasks.extend(ts)
        for n in needs:
            where[(N, float(n.z), int(n.seed), float(n.tau.value))] = by_point[index[n]]
    return tasks, where, notes


@dataclass
class ScalingStudy:
    """What :func:`run_scaling` returns: the tidy tables by name, notes, the settings and the cost."""

    tables: dict
    notes: tuple
    settings: ScalingSettings
    cost: dict


def run_scaling(settings: ScalingSettings, *, cache=None, executor=None, on_done=None) -> ScalingStudy:
    """Run the study: packings, then ensembles, then the tables of :func:`scaling_tables`.

    Parameters
    ----------
    settings : ScalingSettings
    cache : Cache, optional
        Default: none.
    executor : ManagedExecutor, optional
        Default: in-process.
    on_done : callable, optional
        Called with every finished :class:`~paper_figs.run.execute.TaskOutcome`.

    Raises
    ------
    TaskError
        A packing or ensemble failed (named); the finished ones are cached.
    """
    import time

    from .run.study import default_machinery, run_tasks
    from .run.views import SampleView
    from .run.workers import run_packing_task, run_sample_task

    cache, executor = default_machinery(cache, executor)
    t0 = time.perf_counter()
    plan = plan_scaling(settings)
    pk_tasks = sorted(plan.packings.values(), key=lambda t: -t.N)
    pk_out = run_tasks(pk_tasks, run_packing_task, executor, cache, on_done=on_done, what="packings")
    payloads = {k: oc.payload for k, oc in pk_out.items()}
    lp_notes = _drop_failed_lps(plan, payloads)
    tasks, where, notes = _sample_tasks(plan, payloads)
    notes = lp_notes + notes
    s_out = _run_ensembles(tasks, payloads, executor, cache, on_done)
    views = {k: SampleView(s_out[t.key].task, s_out[t.key].payload, s_out[t.key].cached)
             for k, t in where.items()}
    notes += [f"N = {k[0]}, z = {k[1]:g}, seed {k[2]}, {k[3]:g} tau_m: {v.uncertain}"
              for k, v in sorted(views.items()) if v.uncertain]
    tables, more = scaling_tables(plan, payloads, views)
    cost = dict(wall_seconds=time.perf_counter() - t0,
                packing_cpu_seconds=sum(float(p.get("cpu_seconds", 0.0)) for p in payloads.values()),
                sampling_cpu_seconds=sum(float(oc.payload["cpu_time"]) for oc in s_out.values()),
                packings=len(pk_tasks), ensembles=len(tasks),
                computed=sum(not o.cached for o in list(pk_out.values()) + list(s_out.values())))
    return ScalingStudy(tables, tuple(notes + more), settings, cost)


def _run_ensembles(tasks, payloads, executor, cache, on_done) -> dict:
    """The ensembles: below :data:`LARGE_MIN_N` on ``executor``; from it one at a time in
    this process, chains as :func:`sampler_threads` threads sharing one projector (two
    concurrent N = 16384 ensembles would need two 7-10 GB projectors)."""
    import dataclasses

    from .run.executors import make_executor
    from .run.study import run_tasks
    from .run.workers import run_sample_task

    small = [t for t in tasks if t.packing.N < LARGE_MIN_N]
    large = [dataclasses.replace(t, jobs=sampler_threads()) for t in tasks if t.packing.N >= LARGE_MIN_N]
    order = lambda ts: sorted(ts, key=lambda t: -t.cost_hint())  # noqa: E731
    args = lambda t: (payloads[t.packing.key],)  # noqa: E731
    out = run_tasks(order(small), run_sample_task, executor, cache, args_for=args, on_done=on_done,
                    what="ensembles")
    if large:
        with make_executor(1) as serial:
            out.update(run_tasks(order(large), run_sample_task, serial, cache, args_for=args,
                                 on_done=on_done, what="large ensembles"))
    return out


# --------------------------------------------------------------------------- tables

def per_packing_table(plan: ScalingPlan, payloads: dict, views: dict):
    """One row per packing: its exact interval and, if sampled, L_m and its ellipse fit."""
    import pandas as pd

    rows = []
    for (N, z, s), task in sorted(plan.packings.items()):
        pk = payloads[task.key]
        row = dict(N=int(N), z_target=float(z), seed=int(s), **exact_row(pk))
        if not _lp_ok(pk):      # an interval not known: out of the means (the note says why)
            row.update(tau_min_exact=math.nan, tau_m_exact=math.nan, tau_m_ratio=math.nan)
        Np, zr = row["N_particles"], row["z"]
        row["L_m_pred"] = math.sqrt(Np * (zr - 4.0)) if zr > 4.0 else math.nan
        row.update(_sampled_fields(plan, views, N, z, s, row))
        rows.append(row)
    return pd.DataFrame(rows)


def _sampled_fields(plan, views, N, z, s, row) -> dict:
    """``sampled, L_m, L_m_stderr, L_m_ratio(_stderr), L_m_converged`` and the ellipse fit's fields."""
    from analysis.errors import FitError
    from analysis.tau_sweep import size_and_fit

    nan = math.nan
    empty = dict(sampled=False, L_m=nan, L_m_stderr=nan, L_m_ratio=nan, L_m_ratio_stderr=nan,
                 L_m_converged=False, tau_m_fit=nan, tau_m_fit_stderr=nan, tau_m_fit_ratio=nan,
                 tau_m_fit_ratio_stderr=nan, L_m_fit=nan, ellipse_chi2=nan, ellipse_dof=0)
    if (N, z, s) not in plan.sampled:
        return empty
    fr = plan.settings.fractions_at(N)
    vs = {f: views[(N, z, s, f)] for f in fr}
    v0 = vs[0.0]
    L, Lse = float(v0.L), float(v0.L_stderr)
    ok = not v0.uncertain
    out = dict(empty, sampled=True, L_m=L, L_m_stderr=Lse if ok else math.inf, L_m_converged=ok)
    out["L_m_ratio"] = L / row["L_m_pred"]
    out["L_m_ratio_stderr"] = out["L_m_stderr"] / row["L_m_pred"]
    if len(fr) >= 2:
        try:
            _, fit = size_and_fit([(v.tau, v.result) for v in vs.values()], row["tau_m_exact"])
            t = fit.table().iloc[0]
            out.update(tau_m_fit=float(t.tau_m_fit), tau_m_fit_stderr=float(t.tau_m_fit_stderr),
                       tau_m_fit_ratio=float(t.tau_m_fit) / row["tau_m_pred"],
                       tau_m_fit_ratio_stderr=float(t.tau_m_fit_stderr) / row["tau_m_pred"],
                       L_m_fit=float(t.L_m), ellipse_chi2=float(t.chi2), ellipse_dof=int(t.dof))
        except FitError:
            pass
    return out


#: Quantities averaged over packings per (N, z), with the sampling error column where it has one.
MEAN_VALUES = ("z", "N_particles", "tau_m_exact", "tau_min_exact", "tau_m_ratio", "L_m", "L_m_ratio",
               "tau_m_fit", "tau_m_fit_ratio")


def scaling_tables(plan: ScalingPlan, payloads: dict, views: dict) -> tuple[dict, list]:
    """The study's tables from the finished tasks: :func:`per_packing_table`, then :func:`tables_from_packings`."""
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        per = per_packing_table(plan, payloads, views)
    tables, notes = tables_from_packings(per)
    return tables, notes + sorted({f"{w.category.__name__}: {w.message}" for w in caught})


def tables_from_packings(per) -> tuple[dict, list]:
    """Every table of the study from the per-packing table (the study's primary data).

    Parameters
    ----------
    per : DataFrame
        :func:`per_packing_table` (or its CSV, ``packings.csv``, read back).

    Returns
    -------
    tables : dict str -> DataFrame
        ``packings`` (``per``), ``by_N_z`` (:func:`summarise`: packing means,
        the closing table's columns), ``sd_tau_m_law`` (power law of the
        packing sd of tau_m against N, per z and their weighted mean),
        ``extrapolation`` (both forms, per z and quantity), ``z_c`` (per N,
        z_c free and fixed).
    notes : list of str
        Fits that could not be made, and why; warnings of the analysis (a fit
        over points with infinite errors, i.e. runs that did not converge).
    """
    import warnings

    from .fig_scaling import laws

    # warnings of the analysis are the study's notes: recorded, not raised
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        by = summarise(per)
        more = laws(by)
    tables = {"packings": per, "by_N_z": by}
    notes = more.pop("_notes")
    notes += sorted({f"{w.category.__name__}: {w.message}" for w in caught})
    tables.update(more)
    return tables, notes


def summarise(per):
    """Per (N, z_target): K, K_s, the packing means of :data:`MEAN_VALUES` and the pooled ellipse chi2/dof."""
    import numpy as np

    from analysis.packing_average import packing_mean_wide

    by = packing_mean_wide(per, MEAN_VALUES)
    K = per.groupby(["N", "z_target"]).size().rename("K").reset_index()
    Ks = per[per["sampled"]].groupby(["N", "z_target"]).size().rename("K_s").reset_index()
    ell = per[per["ellipse_dof"] > 0].groupby(["N", "z_target"])[["ellipse_chi2", "ellipse_dof"]].sum()
    ell = ell.reset_index()
    ell["ellipse_chi2_dof"] = ell["ellipse_chi2"] / ell["ellipse_dof"]
    out = by.merge(K, on=["N", "z_target"]).merge(Ks, on=["N", "z_target"], how="left")
    out = out.merge(ell, on=["N", "z_target"], how="left")
    out["K_s"] = out["K_s"].fillna(0).astype(int)
    out["ellipse_dof"] = out["ellipse_dof"].fillna(0).astype(int)
    unconv = per[per["sampled"] & ~per["L_m_converged"]].groupby(["N", "z_target"]).size()
    out["L_m_unconverged"] = [int(unconv.get((n, z), 0)) for n, z in zip(out["N"], out["z_target"])]
    out["L_m_pred_mean"] = np.sqrt(out["N_particles_mean"] * (out["z_mean"] - 4.0))
    return out.sort_values(["z_target", "N"], ignore_index=True)


# --------------------------------------------------------------------------- command line

_EPILOG = """examples:
  python -m paper_figs scaling --out results/scaling             # the defaults (30 min on 2 cores)
  python -m paper_figs scaling --quick --out results/scaling_quick
  python -m paper_figs scaling --N 1024 4096 16384 --z 5 6 --packings 16 4 2 --sampled 0 0 0
  python -m paper_figs scaling --scheduler tcp://host:8786 --out results/scaling

Exit status: 0 done; 1 a task failed; 2 bad options."""


def parse_args(argv=None):
    """Parse ``python -m paper_figs scaling ...``."""
    import argparse
    from pathlib import Path

    from .run.cache import package_version
    from .run.study import add_machinery_options

    d = ScalingSettings()
    ap = argparse.ArgumentParser(
        prog="python -m paper_figs scaling", epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Finite-size scaling over packing ensembles: the exact interval of K packings and L on "
                    "K_s of them per (N, z), the packing means with their errors, sd(tau_m) against N, the "
                    "prefactors at N -> infinity and z_c (Snoeijer et al., PRL 96, 098001 (2006), Eqs. 8-9).")
    ap.add_argument("--version", action="version", version=f"%(prog)s {package_version()}")
    ap.add_argument("--quick", action="store_true", help="a short run: N = 128, 256, 512; z = 4.5, 5, 6; K = 8, K_s = 2")
    ap.add_argument("--N", type=int, nargs="+", default=None, metavar="N",
                    help=f"disks per packing (default: {' '.join(map(str, d.Ns))})")
    ap.add_argument("--z", type=float, nargs="+", default=None, metavar="Z",
                    help=f"target coordination numbers (default: {' '.join(f'{z:g}' for z in d.z_values)})")
    ap.add_argument("--packings", type=int, nargs="+", default=None, metavar="K",
                    help="packings per (N, z) for the exact interval: one number, or one per N "
                         "(default: 16 up to N = 1024, 8 at 2048, 4 at 4096, 2 above)")
    ap.add_argument("--sampled", type=int, nargs="+", default=None, metavar="KS",
                    help="of them, sampled for L (0: exact interval only): one number or one per N "
                         "(default: 3 up to N = 1024, 2 at 2048, 1 at 4096, 0 above)")
    ap.add_argument("--large", action="store_true",
                    help="add N = 8192 and 16384 (K = K_s = 2 per z) and sample K_s = 4 packings at N = 4096; "
                         "the ensembles from N = 8192 on run one at a time, their chains as threads sharing "
                         "one float32 projector (N = 16384: " + LARGE_COST + ")")
    ap.add_argument("--tau-fractions", type=float, nargs="+", default=None, metavar="F",
                    help=f"sampled tau/tau_m, 0 first (default: {' '.join(f'{f:g}' for f in d.tau_fractions)})")
    ap.add_argument("--ellipse-max-N", type=int, default=None, metavar="N",
                    help=f"above this N only tau = 0 is sampled (default: {d.ellipse_max_N})")
    ap.add_argument("--seed0", type=int, default=1, help="first packing seed (default: 1)")
    ap.add_argument("--out", type=Path, default=None, metavar="DIR",
                    help="directory for scaling.png/.pdf, scaling_report.md and the CSV tables")
    add_machinery_options(ap)
    ap.add_argument("--no-progress", action="store_true", help="no line per finished task on stderr")
    ap.add_argument("--replot", type=Path, default=None, metavar="DIR",
                    help="recompute the tables, report and figure of the study written to DIR from its "
                         "packings.csv and study.json (nothing is sampled or solved)")
    a = ap.parse_args(argv)
    if a.jobs is not None and a.jobs < 1:
        ap.error(f"--jobs must be >= 1, got {a.jobs}")
    if a.seed0 < 0:
        ap.error(f"--seed0 must be >= 0, got {a.seed0}")
    return a


def settings_from_args(a) -> ScalingSettings:
    """The settings of parsed options (raises ConfigError naming the bad option)."""
    base = settings_named("quick" if a.quick else "paper")
    Ns = tuple(a.N) if a.N is not None else base.Ns
    if getattr(a, "large", False):
        if a.quick:
            raise ConfigError("--large and --quick exclude each other")
        Ns = tuple(sorted(set(Ns) | set(LARGE_NS)))
        base = base.replace(Ns=Ns, packings=tuple(default_packings(N) for N in Ns),
                            sampled=tuple(large_sampled(N) for N in Ns))
    kw = dict(Ns=Ns, seed0=int(a.seed0))
    if a.z is not None:
        kw["z_values"] = tuple(a.z)
    for opt, name, default in (("--packings", "packings", base.packings), ("--sampled", "sampled", base.sampled)):
        v = getattr(a, name)
        if v is None:
            kw[name] = default if (a.N is None or getattr(a, "large", False)) else None
        elif len(v) == 1:
            kw[name] = tuple(v) * len(Ns)
        elif len(v) == len(Ns):
            kw[name] = tuple(v)
        else:
            raise ConfigError(f"{opt} takes one number or one per N ({len(Ns)}); got {len(v)}")
    if a.tau_fractions is not None:
        kw["tau_fractions"] = tuple(a.tau_fractions)
    if a.ellipse_max_N is not None:
        kw["ellipse_max_N"] = int(a.ellipse_max_N)
    try:
        return base.replace(**kw)
    except ConfigError as e:
        raise ConfigError(f"bad options: {e}") from None


def write_outputs(study: ScalingStudy, out_dir, command: str) -> list:
    """The CSV tables, ``scaling_report.md`` and the figure in ``out_dir``; returns the paths."""
    from pathlib import Path

    from matplotlib.figure import Figure

    from .fig_scaling import FIGSIZE, draw, layout, report_markdown

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, df in study.tables.items():
        df.to_csv(out / f"{name}.csv", index=False)
        paths.append(out / f"{name}.csv")
    (out / "scaling_report.md").write_text(report_markdown(study, command))
    meta = dict(settings=asdict(study.settings), cost=study.cost, notes=list(study.notes), command=command)
    (out / "study.json").write_text(json.dumps(meta, indent=1, default=_plain))
    fig = Figure(figsize=FIGSIZE)
    draw(study, layout(fig))
    figures = []
    for ext, kw in (("png", {"dpi": 150}), ("pdf", {})):
        figures.append(out / f"scaling.{ext}")
        fig.savefig(figures[-1], bbox_inches="tight", **kw)
    return paths + [out / "scaling_report.md", out / "study.json"] + figures


def _plain(v):
    """JSON of numpy scalars and tuples."""
    return v.item() if hasattr(v, "item") else list(v)


def replot(out_dir, command: str = "") -> ScalingStudy:
    """Tables, report and figure again from ``packings.csv`` and ``study.json`` of a finished study.

    The per-packing table is the study's primary data: the means, the laws,
    the report and the figure follow from it without sampling or solving
    anything (e.g. after a change to the analysis or the figure).

    Raises
    ------
    ConfigError
        ``out_dir`` lacks ``packings.csv`` or ``study.json``.
    """
    from pathlib import Path

    import pandas as pd

    out = Path(out_dir)
    for name in ("packings.csv", "study.json"):
        if not (out / name).is_file():
            raise ConfigError(f"--replot {out}: no {name} there (write one with --out DIR first)")
    meta = json.loads((out / "study.json").read_text())
    per = pd.read_csv(out / "packings.csv")
    tables, notes = tables_from_packings(per)
    sett = {k: (tuple(v) if isinstance(v, list) else v) for k, v in meta["settings"].items()}
    kept = [n for n in meta["notes"] if n not in notes]
    study = ScalingStudy(tables, tuple(kept + notes), ScalingSettings(**sett), meta["cost"])
    write_outputs(study, out, meta.get("command") or command)
    return study


def main(argv=None) -> int:
    """Entry point of ``python -m paper_figs scaling ...``; returns the exit status."""
    import sys
    import time

    from .errors import PaperFigsError, TaskError
    from .fig_scaling import closing_table
    from .run.study import machinery_from_args, progress_printer

    argv = list(sys.argv[1:] if argv is None else argv)
    a = parse_args(argv)
    if a.replot is not None:
        try:
            study = replot(a.replot)
        except PaperFigsError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        print(closing_table(study.tables["by_N_z"]))
        print(f"# tables, scaling_report.md and scaling.png rewritten in {a.replot}")
        return 0
    try:
        settings = settings_from_args(a)
        cache, executor = machinery_from_args(a)
    except PaperFigsError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    try:
        with executor:
            study = run_scaling(settings, cache=cache, executor=executor,
                                on_done=None if a.no_progress else progress_printer(t0))
    except TaskError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    command = "python -m paper_figs scaling " + " ".join(argv)
    for note in study.notes:
        print(f"# note: {note}", file=sys.stderr)
    print(closing_table(study.tables["by_N_z"]))
    if a.out is not None:
        write_outputs(study, a.out, command)
        print(f"# tables, scaling_report.md and scaling.png in {a.out}")
    print(f"# {time.perf_counter() - t0:.1f} s wall; {cache.stats.hits} cache hits")
    return 0
