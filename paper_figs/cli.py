"""Command line and build orchestration of ``python -m paper_figs``.

A build:

1. checks, per requested figure, that every lower-layer function it needs
   exists (``REQUIRES``); a figure that lacks one is reported as
   "not built yet: missing ..." and asks for nothing;
2. collects the needs of the remaining figures, generates (or loads from the
   cache) one packing per z with its exact yield interval, plus the extra
   packings a figure asks for with ``needs_packings(config)`` (Fig. 4: the
   packing-to-packing spread of tau_m; LP only, never sampled);
3. resolves tau (fractions of tau_m), merges the needs into de-duplicated
   sampling tasks carrying the union of observables, and runs the ones not in
   the cache through the executor;
4. lets each figure compute its tables and draw its PNG and PDF;
5. writes ``report.md`` and a CSV per figure, and prints one summary line per
   figure.
"""

from __future__ import annotations

import argparse
import importlib
import math
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from .errors import MissingDependencyError, PaperFigsError

__all__ = ["main", "build", "parse_args", "FIGURE_NAMES", "figure_modules", "missing_names",
           "BuildData", "BuildSummary", "PACKING_REQUIRES"]

FIGURE_NAMES = ("fig1", "fig2", "fig3", "fig4", "convergence")
_MODULES = {"fig1": "fig1", "fig2": "fig2", "fig3": "fig3", "fig4": "fig4",
            "convergence": "fig_convergence"}

#: What the packing stage needs from ``yielding``.
PACKING_REQUIRES = ("yielding.Packing", "yielding.generate_packing", "yielding.contact_network",
                    "yielding.yield_stress")
#: What every sampling task needs.
SAMPLE_REQUIRES = ("yielding.force_space", "polytope.sample|polytope.sampling.sample")


def figure_modules(names=FIGURE_NAMES) -> dict:
    """Import the figure modules by name (``"fig1"`` ... ``"convergence"``)."""
    return {n: importlib.import_module(f"paper_figs.{_MODULES[n]}") for n in names}


def _resolve(dotted: str):
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ModuleNotFoundError:
            continue
        for a in parts[i:]:
            obj = getattr(obj, a)
        return obj
    raise ModuleNotFoundError(dotted)


def missing_names(names) -> tuple:
    """The dotted names of ``names`` that cannot be imported / resolved (in order)."""
    out = []
    for d in names:
        why = None
        for alt in d.split("|"):   # "a|b": either name will do
            try:
                _resolve(alt)
                why = None
                break
            except (ImportError, AttributeError):
                why = d
            except Exception as e:  # a half-written module that fails to import is missing too
                why = f"{d} (import failed: {type(e).__name__}: {e})"
        if why:
            out.append(why)
    return tuple(out)


class SampleView:
    """A finished ensemble as the figures see it (payload + what it was)."""

    def __init__(self, task, payload: dict, cached: bool):
        self.task = task
        self.p = payload
        self.cached = cached

    z = property(lambda s: float(s.task.packing.z))
    tau = property(lambda s: float(s.task.tau))
    tau_m = property(lambda s: float(s.task.tau_m))
    exact = property(lambda s: bool(s.task.exact))

    @property
    def tau_frac(self) -> float:
        return self.tau / self.tau_m if self.tau_m > 0 else float("nan")

    @property
    def L(self) -> float:
        return float(max(self.p["L2"], 0.0) ** 0.5)

    @property
    def L_stderr(self) -> float:
        L = self.L
        return float(self.p["L2_stderr"]) / (2 * L) if L > 0 else 0.0

    @property
    def rel_err_L(self):
        """Relative standard error of L (None for an exact point)."""
        if self.exact:
            return None
        return self.L_stderr / self.L if self.L > 0 else float("inf")

    @property
    def uncertain(self) -> str:
        """Why this ensemble must not be read as certain ('' if it may)."""
        if self.exact:
            return ""
        why = []
        if not math.isfinite(float(self.p["L2_stderr"])):
            why.append("no finite error estimate (the sampler's verdict: not converged)")
        if not (self.p["rhat"] <= 1.01):
            why.append(f"R-hat = {self.p['rhat']:.4g} > 1.01")
        if not self.p["converged"]:
            why.append("converged = False (R-hat >= 1.01 or ESS < 400)")
        elif self.p.get("warnings"):
            # a converged run that still raised warnings (e.g. a NumericalWarning
            # from an LP inside the task) is reported, not silently plotted
            why.append(f"warnings: {str(self.p['warnings'])[:300]}")
        return "; ".join(why)

    def describe(self) -> str:
        return f"z = {self.z:g}, tau = {self.tau:.4g} ({self.tau_frac:.3g} tau_m)"

    def as_result(self):
        """Duck-typed stand-in of a SampleResult for the ``analysis`` functions."""
        from types import SimpleNamespace

        import numpy as np

        p = self.p
        obs = {}
        if "hist_counts" in p:
            obs["hist"] = SimpleNamespace(
                name="hist", edges=np.asarray(p["hist_edges"]), counts=np.asarray(p["hist_counts"]),
                underflow=np.asarray(p.get("hist_underflow", np.zeros(len(p["hist_counts"])))),
                overflow=np.asarray(p["hist_overflow"]), n_per_label=np.asarray(p["hist_n_per_label"]),
                n_samples=int(p["hist_n_samples"]), density=np.asarray(p["hist_density"]),
                density_stderr=np.asarray(p["hist_density_stderr"]))
        if "fbar_mean" in p:
            obs["fbar"] = SimpleNamespace(name="fbar", mean=np.asarray(p["fbar_mean"]),
                                          stderr=np.asarray(p["fbar_stderr"]))
        for k in p:
            if k.startswith("zeff_") and k.endswith("_mean"):
                from analysis.coordination import threshold_name
                t = float(k[len("zeff_"):-len("_mean")])
                obs[threshold_name(t)] = SimpleNamespace(name=threshold_name(t), mean=float(p[k]),
                                                         stderr=float(p[k[:-4] + "stderr"]))
        return SimpleNamespace(
            mean=np.asarray(p["mean"]) if "mean" in p else None,
            mean_stderr=np.asarray(p["mean_stderr"]) if "mean_stderr" in p else None,
            mean_sq_distance=float(p["L2"]), mean_sq_distance_stderr=float(p["L2_stderr"]),
            rhat=float(p["rhat"]), ess=float(p["ess"]), converged=bool(p["converged"]),
            dim=int(p["dim"]), n_samples=int(p["n_samples"]), n_steps=int(p["n_steps"]),
            chains=0 if self.exact else int(self.task.chains), method=str(p["method"]),
            cpu_time=float(p.get("cpu_time", 0.0)), wall_time=float(p.get("wall_time", 0.0)),
            observables=obs, exact=self.exact)


@dataclass
class BuildData:
    """Everything a figure's ``compute`` may read: packings and finished ensembles."""

    config: object
    packings: dict = field(default_factory=dict)      # z -> payload
    samples: dict = field(default_factory=dict)       # point -> SampleView
    index: dict = field(default_factory=dict)         # Need -> point
    by_key: dict = field(default_factory=dict)        # PackingTask.key -> payload (every packing)
    packing_errors: dict = field(default_factory=dict)  # PackingTask.key -> error of a failed one
    _networks: dict = field(default_factory=dict)

    def packing(self, z: float) -> dict:
        return self.packings[float(z)]

    def packing_of(self, task) -> dict | None:
        """Payload of any packing task of the build (main or from ``needs_packings``);
        None if it failed (its error is ``packing_errors[task.key]``)."""
        return self.by_key.get(task.key)

    def tau_m(self, z: float) -> float:
        return float(self.packings[float(z)]["tau_max"])

    def network(self, z: float):
        """The contact network of the packing at ``z`` (rebuilt from the cached packing)."""
        z = float(z)
        if z not in self._networks:
            import yielding

            from .tasks import _rebuild_packing
            self._networks[z] = yielding.contact_network(_rebuild_packing(self.packings[z]))
        return self._networks[z]

    def get(self, need) -> SampleView:
        """The ensemble serving ``need`` (raises KeyError if it was not computed)."""
        return self.samples[self.index[need]]


@dataclass
class BuildSummary:
    """What :func:`build` did."""

    statuses: list
    report: Path | None
    n_packing_tasks: int = 0                            # every packing task, extra ones included
    n_sample_tasks: int = 0
    n_computed: int = 0
    wall_seconds: float = 0.0
    sample_tasks: list = field(default_factory=list)
    packing_tasks: list = field(default_factory=list)   # main packings first, then the extra ones
    n_extra_packing_tasks: int = 0                      # of n_packing_tasks (``needs_packings``)

    @property
    def exit_code(self) -> int:
        states = {s.state for s in self.statuses}
        if "failed" in states:
            return 1
        if "not built yet" in states:
            return 3
        return 0


def _tasks_table(samples: dict):
    import pandas as pd

    rows = []
    for pt, v in sorted(samples.items(), key=lambda kv: kv[0]):
        p = v.p
        rows.append(dict(
            z=v.z, z_reached=p.get("z_reached"), tau=v.tau, tau_over_tau_m=v.tau_frac,
            replicate=v.task.replicate, observables=_obs_tag(v.task.observables),
            method=p.get("method"), dim=p.get("dim"), L=v.L, L_stderr=None if v.exact else v.L_stderr,
            rel_err_L=v.rel_err_L, rhat=None if v.exact else p.get("rhat"),
            ess=None if v.exact else p.get("ess"), n_samples=p.get("n_samples"),
            stopped_by=p.get("stopped_by"), budget_s=None if v.exact else v.task.time_budget,
            cap_s=None if v.exact else v.task.max_time, passes=p.get("passes", 1),
            pass1_rhat=None if v.exact or p.get("passes", 1) < 2 else p.get("pass1_rhat"),
            cpu_s=p.get("cpu_time"), cached=v.cached, ok=not v.uncertain))
    return pd.DataFrame(rows)


def _obs_tag(obs) -> str:
    from .cache import Cache
    return Cache.tag_of(obs)


def _packings_table(packings: dict, outcomes: dict):
    import pandas as pd

    rows = []
    for z, p in sorted(packings.items()):
        rows.append(dict(z_target=z, z_reached=p["z_reached"], n_particles=p["n_particles"],
                         n_contacts=p["n_contacts"], rattlers=p["n_rattlers"],
                         tau_min=p["tau_min"], tau_m_LP=p["tau_max"], two_z_minus_4_over_z=2 * (z - 4) / z,
                         z_eff_at_tau_m=p["z_eff_max"], LP_status=p["yield_status"],
                         packing_s=p["packing_seconds"], yield_s=p["yield_seconds"],
                         cached=outcomes.get(z, False)))
    return pd.DataFrame(rows)


def build(names, config, *, out_dir, cache, executor, progress: bool = False, figures=None,
          packing_fn=None, sample_fn=None, command: str = "") -> BuildSummary:
    """Build the figures ``names`` with ``config`` into ``out_dir``.

    Parameters
    ----------
    names : sequence of str
        Figure names (subset of :data:`FIGURE_NAMES`, or of ``figures``).
    config : RunConfig
    out_dir : path-like
        PNG, PDF, CSV and ``report.md`` go here.
    cache : Cache
    executor : ManagedExecutor
    progress : bool
        tqdm bars on stderr.
    figures : dict name -> module, optional
        Figure modules (default: the package's own).  Tests inject stand-ins.
    packing_fn, sample_fn : callable, optional
        Task functions (default :func:`paper_figs.tasks.run_packing_task` and
        :func:`~paper_figs.tasks.run_sample_task`).  Tests inject cheap ones.
    command : str
        Printed in the report header.

    Returns
    -------
    BuildSummary
    """
    from .cache import package_version
    from .report import FigureStatus, write_report
    from .tasks import execute, plan_packings, plan_samples, run_packing_task, run_sample_task

    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = figures if figures is not None else figure_modules(names)
    real_tasks = packing_fn is None and sample_fn is None
    packing_fn = packing_fn or run_packing_task
    sample_fn = sample_fn or run_sample_task
    statuses = {n: FigureStatus(n, getattr(figures[n], "TITLE", n)) for n in names}
    notes = []

    # 1. dependencies
    needs_of = {}
    extra_of = {}
    for n in names:
        mod = figures[n]
        req = tuple(getattr(mod, "REQUIRES", ()))
        if real_tasks:
            req = PACKING_REQUIRES + SAMPLE_REQUIRES + req
        miss = missing_names(dict.fromkeys(req))
        if miss:
            statuses[n].state, statuses[n].missing = "not built yet", miss
            continue
        needs_of[n] = list(mod.needs(config))
        # extra packings (LP only) a figure draws on besides the one packing per z
        needs_pk = getattr(mod, "needs_packings", None)
        if needs_pk is not None:
            extra_of[n] = list(needs_pk(config))

    # packings: real work even when no figure can be built yet (if yielding exists)
    all_needs = [nd for v in needs_of.values() for nd in v]
    data = BuildData(config)
    pk_tasks = plan_packings(config, all_needs) if all_needs else []
    if not pk_tasks and real_tasks and not missing_names(PACKING_REQUIRES[:3]):
        pk_tasks = plan_packings(config, [_z_need(z) for z in config.z_values[:1]])
        notes.append("No figure could be built yet; one packing was generated to show the "
                     "packing layer works (see the Packings table).")
    main_keys = {t.key for t in pk_tasks}
    # de-duplicated by content key; an extra packing equal to a main one is the main one
    extra_tasks = list({t.key: t for v in extra_of.values() for t in v if t.key not in main_keys}.values())
    all_pk = pk_tasks + extra_tasks
    pk_out = execute(all_pk, packing_fn, executor, cache, progress=progress, desc="packings") if all_pk else {}
    pk_cached = {}
    for t in all_pk:
        oc = pk_out[t.key]
        if oc.ok:
            data.by_key[t.key] = oc.payload
        else:
            # a failed extra packing does not sink its figure: the figure says
            # which packings it could not use
            data.packing_errors[t.key] = str(oc.error)
            notes.append(f"{t.label()}{' (extra packing)' if t.key not in main_keys else ''} "
                         f"failed: {oc.error}")
    for t in pk_tasks:
        if pk_out[t.key].ok:
            data.packings[float(t.z)] = pk_out[t.key].payload
            pk_cached[float(t.z)] = pk_out[t.key].cached
    for n, nds in list(needs_of.items()):
        bad = sorted({nd.z for nd in nds if float(nd.z) not in data.packings})
        if bad:
            errs = [pk_out[t.key].error for t in pk_tasks if t.z in bad]
            statuses[n].state = "failed"
            statuses[n].error = f"packing(s) at z = {bad} failed: {'; '.join(map(str, errs))}"
            del needs_of[n]

    # 2. sampling tasks: union of needs, de-duplicated
    all_needs = [nd for v in needs_of.values() for nd in v]
    tau_m = {z: float(p["tau_max"]) for z, p in data.packings.items()}
    s_tasks, index, cap_notes = plan_samples(config, all_needs, tau_m) if all_needs else ([], {}, [])
    notes.extend(cap_notes)
    data.index = index
    by_point = {t.point: t for t in s_tasks}
    # longest first (a cost hint: z and closeness to tau_m), so that the tasks that
    # need their continuation do not end up alone in the tail while workers idle
    order = sorted(s_tasks, key=lambda t: -t.cost_hint())
    s_out = execute(order, sample_fn, executor, cache, progress=progress, desc="ensembles",
                    args_for=lambda t: (data.packings[float(t.packing.z)],)) if s_tasks else {}
    failed_points = {}
    for pt, t in by_point.items():
        oc = s_out[t.key]
        if oc.ok:
            data.samples[pt] = SampleView(t, oc.payload, oc.cached)
        else:
            failed_points[pt] = f"{t.label()}: {oc.error}"

    # 3. figures
    for n in names:
        st = statuses[n]
        if st.state != "pending":
            continue
        pts = {index[nd] for nd in needs_of[n]}
        st.n_tasks = len(pts)
        errs = [failed_points[p] for p in sorted(pts) if p in failed_points]
        if errs:
            st.state, st.error = "failed", "ensemble(s) failed: " + " | ".join(errs)
            continue
        st.n_cached = sum(data.samples[p].cached for p in pts)
        st.task_cpu_seconds = float(sum(float(data.samples[p].p.get("cpu_time", 0.0)) for p in pts))
        t0 = time.perf_counter()
        try:
            # warnings of the analysis (e.g. a fit over points with infinite
            # errors) are uncertainties of this figure: recorded, not raised
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                res = figures[n].compute(config, data)
                st.result = res
                st.files = [Path(f) for f in figures[n].draw(res, out_dir)]
            for w in caught:
                msg = f"{w.category.__name__}: {w.message}"
                if msg not in res.uncertain:
                    res.uncertain.append(msg)
            st.state = "built"
        except MissingDependencyError as e:
            st.state, st.missing = "not built yet", e.missing
        except Exception as e:  # the report says which figure failed and why; the others go on
            import traceback
            tb = traceback.extract_tb(e.__traceback__)[-1]
            st.state = "failed"
            st.error = f"{type(e).__name__}: {e} (at {Path(tb.filename).name}:{tb.lineno})"
        st.draw_seconds = time.perf_counter() - t0

    wall = time.perf_counter() - t_start
    header = {"command": command or "(library call)", "configuration": config.name,
              "N": config.N, "z values": ", ".join(f"{z:g}" for z in config.z_values),
              "seed": config.seed, "sampler": f"method={config.method}, chains={config.chains}, "
              f"first pass {config.time_per_task:g} s per task, continued (if not converged) up "
              f"to {config.max_time_per_task:g} s, target relative error of L^2 "
              f"{config.target_rel_error:g}, rounding "
              f"{config.rounding if config.rounding is not None else 'sampler default'}",
              "executor": executor.description, "package version": package_version(),
              "figures requested": ", ".join(names),
              "tasks": f"{len(pk_tasks)} packing(s)"
                       + (f" + {len(extra_tasks)} extra packing(s) (LP only: the tau_m spread, "
                          f"{sum(not pk_out[t.key].cached for t in extra_tasks)} computed)"
                          if extra_tasks else "")
                       + f", {len(s_tasks)} ensemble(s) "
                       f"({sum(not o.cached for o in s_out.values())} computed, "
                       f"{sum(o.cached for o in s_out.values())} from cache)"}
    report = write_report(out_dir / "report.md", statuses=[statuses[n] for n in names], header=header,
                          packings=_packings_table(data.packings, pk_cached) if data.packings else None,
                          tasks_table=_tasks_table(data.samples) if data.samples else None,
                          notes=notes, cache_stats=cache.stats, wall_seconds=wall)
    return BuildSummary([statuses[n] for n in names], report, len(all_pk), len(s_tasks),
                        sum(not o.cached for o in list(pk_out.values()) + list(s_out.values())),
                        wall, s_tasks, all_pk, len(extra_tasks))


def _z_need(z):
    from .tasks import Need, Tau
    return Need(float(z), Tau.frac(0.0))


def parse_args(argv=None) -> argparse.Namespace:
    """Parse the command line (see ``python -m paper_figs --help``)."""
    ap = argparse.ArgumentParser(
        prog="python -m paper_figs",
        description=("Build the figures of Snoeijer, Ellenbroek, Vlugt and van Hecke, "
                     "'Sheared force-networks: anisotropies, yielding and geometry', PRL 96, "
                     "098001 (2006), doi:10.1103/PhysRevLett.96.098001, end to end: packings, "
                     "force spaces, exact yield stresses, uniform sampling, analysis, PNG/PDF "
                     "figures and a report with the numbers behind them."),
        epilog=("Exit status: 0 all requested figures built; 1 a figure or task failed; "
                "2 bad options; 3 a figure is not built yet because a lower-layer function "
                "it needs does not exist."),
    )
    ap.add_argument("figures", nargs="*", metavar="FIGURE",
                    help=f"figures to build, any of {', '.join(FIGURE_NAMES)} (default: all). "
                         "Only what these figures draw is computed.")
    ap.add_argument("--quick", action="store_true",
                    help="reduced run: N = 256, z in {4.5, 5, 5.5, 6}, fewer tau values, short "
                         "sampling budgets (under 3 minutes on 2 cores). Default: the paper's "
                         "N = 1024, z in {4.25, 4.5, 5, 5.5, 6} (measured 25 minutes on 2 cores).")
    ap.add_argument("--out", default="figures", metavar="DIR",
                    help="output directory for PNG, PDF, CSV and report.md (default: figures)")
    ap.add_argument("--seed", type=int, default=0, metavar="S",
                    help="master seed of packings and samplers (default: 0)")
    ap.add_argument("--jobs", type=int, default=None, metavar="J",
                    help="local worker processes (default: number of CPUs); 1 runs in-process")
    ap.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="run the tasks on a Dask cluster (e.g. tcp://host:8786) instead of local "
                         "processes; needs the 'dask' extra")
    ap.add_argument("--cache-dir", default=None, metavar="DIR",
                    help="cache of packings and ensembles (default: DIR/.cache under --out)")
    ap.add_argument("--no-cache", action="store_true",
                    help="neither read nor write the cache (everything is recomputed)")
    ap.add_argument("--time-per-task", type=float, default=None, metavar="SECONDS",
                    help="sampling time budget per ensemble (default: 90 s, --quick: 4 s)")
    ap.add_argument("--max-time-per-task", type=float, default=None, metavar="SECONDS",
                    help="total sampling cap per ensemble: an ensemble whose first pass "
                         "(--time-per-task) has not converged is continued exactly (same chains, "
                         "no new burn-in) up to this many seconds in all, stopping once converged "
                         "at the target error (default: 300 s, --quick: 12 s; at least "
                         "--time-per-task)")
    ap.add_argument("--rounding", default=None, metavar="NAME",
                    help="rounding passed to the sampler's first pass (e.g. 'pilot'); default: "
                         "the sampler's own default")
    ap.add_argument("--spread-packings", type=int, default=None, metavar="K",
                    help="extra packings per z (same N, z, potential; seeds derived from --seed) "
                         "whose exact tau_m (LP only, no sampling) gives the packing-to-packing "
                         "spread drawn in Fig. 4(d) and tabulated as tau_m_spread; only fig4 "
                         "asks for them (default: 8, --quick: 3; 0: none, one packing per z)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bars on stderr")
    args = ap.parse_args(argv)
    bad = [f for f in args.figures if f not in FIGURE_NAMES]
    if bad:
        ap.error(f"unknown figure(s) {bad}; choose from {list(FIGURE_NAMES)}")
    if args.seed < 0:
        ap.error(f"--seed must be >= 0, got {args.seed}")
    if args.spread_packings is not None and args.spread_packings < 0:
        ap.error(f"--spread-packings must be >= 0, got {args.spread_packings}")
    if args.jobs is not None and args.jobs < 1:
        ap.error(f"--jobs must be >= 1, got {args.jobs}")
    if args.time_per_task is not None and not (0 < args.time_per_task < float("inf")):
        ap.error(f"--time-per-task must be > 0 seconds, got {args.time_per_task}")
    if args.max_time_per_task is not None and not (0 < args.max_time_per_task < float("inf")):
        ap.error(f"--max-time-per-task must be > 0 seconds, got {args.max_time_per_task}")
    if (args.max_time_per_task is not None and args.time_per_task is not None
            and args.max_time_per_task < args.time_per_task):
        ap.error(f"--max-time-per-task ({args.max_time_per_task}) must be >= --time-per-task "
                 f"({args.time_per_task})")
    return args


def main(argv=None) -> int:
    """Entry point of ``python -m paper_figs``; returns the exit status."""
    import os

    from .cache import Cache
    from .config import default_config, quick_config
    from .executors import make_executor
    from .report import summary_line

    args = parse_args(argv)
    names = tuple(dict.fromkeys(args.figures)) or FIGURE_NAMES
    changes = {"seed": args.seed}
    # options left at None keep the configuration's own value
    for name in ("time_per_task", "max_time_per_task", "rounding", "spread_packings"):
        if getattr(args, name) is not None:
            changes[name] = getattr(args, name)
    try:
        make = quick_config if args.quick else default_config
        if args.time_per_task is not None and args.max_time_per_task is None:
            # a longer first pass raises the cap with it (never below the first pass)
            changes["max_time_per_task"] = max(make().max_time_per_task, args.time_per_task)
        config = make(**changes)
        out = Path(args.out)
        cache = Cache(Path(args.cache_dir) if args.cache_dir else out / ".cache", enabled=not args.no_cache)
        jobs = args.jobs if args.jobs is not None else (os.cpu_count() or 1)
        executor = make_executor(jobs, args.scheduler)
    except PaperFigsError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    cmd = "python -m paper_figs " + " ".join(argv if argv is not None else sys.argv[1:])
    with executor:
        summary = build(names, config, out_dir=out, cache=cache, executor=executor,
                        progress=not args.no_progress, command=cmd.strip())
    print(f"report: {summary.report}  ({summary.wall_seconds:.1f} s)")
    for st in summary.statuses:
        print(summary_line(st))
    return summary.exit_code
