"""Command line and build orchestration of ``python -m paper_figs``.

A build:

1. makes each requested figure's settings (its preset for the run, changed by
   ``--set [FIGURE.]FIELD=VALUE``), collects the ensembles the figures draw,
   generates (or loads from the cache) their packings with their exact yield
   intervals, plus the extra packings a figure asks for (Fig. 4: the
   packing-to-packing spread of tau_m; LP only, never sampled);
2. resolves tau (fractions of tau_m), merges the needs into de-duplicated
   sampling tasks carrying the union of observables (:mod:`paper_figs.run.plan`),
   and runs the ones not in the cache through the executor
   (:mod:`paper_figs.run.execute`), then the figures' own tasks;
3. lets each figure compute its tables, lays out a
   :class:`matplotlib.figure.Figure` (no pyplot, no backend), lets the figure
   draw into its axes and saves its PNG and PDF (:func:`save_figure`);
4. writes ``report.md`` and a CSV per table, and prints one summary line per
   figure.

``python -m paper_figs spread|sweep|scaling ...`` runs a study instead
(:data:`STUDY_COMMANDS`, :func:`run_study`).
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from .errors import ConfigError, PaperFigsError
from .run.views import SampleView

__all__ = ["main", "build", "parse_args", "run_study", "FIGURE_NAMES", "DEFAULT_FIGURES", "STUDY_COMMANDS",
           "figure_modules", "figure_settings", "settings_overrides", "BuildData", "BuildSummary", "SampleView"]

FIGURE_NAMES = ("fig1", "fig2", "fig3", "fig4", "yield", "convergence", "friction", "tails", "surface")
#: What ``python -m paper_figs`` builds without figure names: the paper's figures, the
#: approach to yield and the convergence figure.  Friction, the tails of P(f) and the yield
#: surface are built when named (each takes longer than the rest of the build).
DEFAULT_FIGURES = ("fig1", "fig2", "fig3", "fig4", "yield", "convergence")
_MODULES = {"fig1": "fig1", "fig2": "fig2", "fig3": "fig3", "fig4": "fig4",
            "yield": "fig_yield", "convergence": "fig_convergence", "friction": "fig_friction",
            "tails": "fig_tails", "surface": "fig_surface"}


#: The studies ``python -m paper_figs COMMAND ...`` runs instead of a figure build:
#: command -> (module whose ``main`` runs it, what it does).
STUDY_COMMANDS = {
    "spread": ("paper_figs.studies", "the exact interval (and L at one tau) over many packings at one (N, z)"),
    "sweep": ("paper_figs.studies", "one packing per z: exact interval, L(tau), ellipse fit, b2, z_eff; "
                                    "then the scalings of L_m and tau_m over z"),
    "analyse": ("paper_figs.own_file", "one's own packing file: exact yield stress, L(tau), P(f), fbar(phi) "
                                       "and a picture of a sampled network"),
    "claims": ("paper_figs.compare", "the paper's claims of two or more builds (e.g. --quick and the full "
                                     "build) side by side: does each verdict hold at every N?"),
    "scaling": ("paper_figs.finite_size", "finite-size scaling over packing ensembles: K packings per (N, z), "
                                          "the packing means, sd(tau_m) against N, the laws at N -> infinity"),
}


def run_study(argv) -> int:
    """Run the study ``argv[0]`` (a key of :data:`STUDY_COMMANDS`) with the options ``argv[1:]``."""
    cmd, *rest = list(argv)
    mod = importlib.import_module(STUDY_COMMANDS[cmd][0])
    # spread and sweep share one parser with a sub-command each; scaling has its own
    return mod.main([cmd, *rest] if cmd in ("spread", "sweep") else rest)


def figure_settings(mod, config, overrides=None):
    """The settings of figure module ``mod`` for ``config`` (its preset), with overrides.

    Parameters
    ----------
    mod : module
        A figure module; one without ``Settings`` has none (None is returned).
    config : RunConfig
        Its ``name`` picks the preset (``"paper"``, ``"quick"``, ``"tiny"``).
    overrides : mapping str -> value or str, optional
        Fields to change; text is parsed by the field's type
        (:func:`paper_figs.run.figure.parse_setting`).

    Raises
    ------
    ConfigError
        A field the settings do not have, or a value that does not parse.
    """
    cls = getattr(mod, "Settings", None)
    return None if cls is None else cls.preset(config.name, **dict(overrides or {}))


def _setting_fields(figures: dict) -> dict:
    """Figure name -> its settings' field names, for the figures with ``Settings``."""
    import dataclasses

    return {n: [f.name for f in dataclasses.fields(m.Settings)]
            for n, m in figures.items() if getattr(m, "Settings", None) is not None}


def _fields_listing(fields: dict) -> str:
    if not fields:
        return "none of the requested figures has settings"
    return "settings of the requested figures: " + "; ".join(f"{n}: {', '.join(fs)}" for n, fs in fields.items())


def settings_overrides(items, figures: dict) -> dict:
    """The overrides of ``--set [FIGURE.]FIELD=VALUE`` items, as :func:`build` takes them.

    Parameters
    ----------
    items : sequence of str
        ``FIGURE.FIELD=VALUE`` sets the field of that figure; ``FIELD=VALUE``
        sets it in every requested figure that has it.  A later item wins.
    figures : dict name -> module
        The requested figures.

    Returns
    -------
    dict
        Figure name -> {field: text}; the text is parsed by the field's type
        when the settings are made (:func:`figure_settings`).

    Raises
    ------
    ConfigError
        An item without ``=``, a figure not requested or without settings, a
        field no (named) figure has; the message lists the settings of the
        requested figures.

    Examples
    --------
    >>> from dataclasses import dataclass
    >>> from types import SimpleNamespace
    >>> from paper_figs.run.figure import FigureSettings
    >>> @dataclass(frozen=True)
    ... class S(FigureSettings):
    ...     n_bins: int = 16
    >>> settings_overrides(["n_bins=8"], {"demo": SimpleNamespace(Settings=S)})
    {'demo': {'n_bins': '8'}}
    """
    fields = _setting_fields(figures)
    out: dict = {}
    for item in items:
        key, eq, value = str(item).partition("=")
        fig, dot, name = key.strip().rpartition(".")
        if not eq or not name:
            raise ConfigError(f"--set {item!r}: expected [FIGURE.]FIELD=VALUE")
        if dot and fig not in figures:
            raise ConfigError(f"--set {item}: {fig!r} is not a requested figure "
                              f"(requested: {', '.join(figures)}); {_fields_listing(fields)}")
        if dot and name not in fields.get(fig, ()):
            what = f"has no setting {name!r}" if fig in fields else "has no settings"
            raise ConfigError(f"--set {item}: figure {fig} {what}; {_fields_listing(fields)}")
        targets = [fig] if dot else [n for n, fs in fields.items() if name in fs]
        if not targets:
            raise ConfigError(f"--set {item}: no requested figure has a setting {name!r}; "
                              f"{_fields_listing(fields)}")
        for n in targets:
            out.setdefault(n, {})[name] = value
    return out


def _figure_settings_checked(figures: dict, config, overrides: dict) -> dict:
    """Name -> settings of every figure; a value that does not parse or validate names its figure."""
    out = {}
    for n, mod in figures.items():
        try:
            out[n] = figure_settings(mod, config, overrides.get(n))
        except (ConfigError, TypeError, ValueError) as e:
            given = ", ".join(f"{k}={v}" for k, v in (overrides.get(n) or {}).items())
            raise ConfigError(f"settings of {n} ({given or 'preset ' + config.name}): {e}") from e
    return out


def settings_changed(settings, config) -> dict:
    """The fields of ``settings`` whose values differ from the preset of ``config``: field -> (value, preset's)."""
    if settings is None:
        return {}
    preset = type(settings).preset(config.name).as_dict()
    return {k: (v, preset[k]) for k, v in settings.as_dict().items() if v != preset[k]}


def settings_text(settings: dict, config) -> str:
    """What the report header says of the figures' settings: the preset, and each change from it."""
    changed = {n: settings_changed(s, config) for n, s in settings.items() if s is not None}
    parts = [f"{n}: " + ", ".join(f"{k} = {v!r} (preset {p!r})" for k, (v, p) in ch.items())
             for n, ch in changed.items() if ch]
    base = f"preset {config.name!r}"
    return base + ("; changed by --set: " + "; ".join(parts) if parts else ", unchanged")


def figure_tasks(mod, config, settings) -> list:
    """The sampled ensembles figure module ``mod`` asks for (:func:`paper_figs.run.figure`'s ``tasks``)."""
    return list(mod.tasks(config, settings))


def figure_packings(mod, config, settings):
    """The extra (LP-only) packings ``mod`` asks for, or None when it asks for none."""
    fn = getattr(mod, "packings", None)
    return None if fn is None else list(fn(config, settings))


def save_figure(fig, out_dir, name: str) -> list:
    """Save a matplotlib figure as ``<name>.png`` (150 dpi) and ``<name>.pdf``."""
    out = []
    for ext, kw in (("png", {"dpi": 150}), ("pdf", {})):
        p = Path(out_dir) / f"{name}.{ext}"
        fig.savefig(p, bbox_inches="tight", **kw)
        out.append(p)
    return out


def draw_and_save(mod, res, out_dir) -> list:
    """Lay out, draw and save one figure of the protocol; write its data files.

    The figure is a bare ``matplotlib.figure.Figure``: no backend is chosen
    and no pyplot state is touched, so a build leaves the caller's matplotlib
    as it found it.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=mod.FIGSIZE)
    mod.draw(res, mod.layout(fig))
    files = save_figure(fig, out_dir, mod.NAME)
    for rel, write in res.files.items():
        files += [Path(f) for f in write(Path(out_dir) / rel)]
    return files


def figure_modules(names=FIGURE_NAMES) -> dict:
    """Import the figure modules by name (``"fig1"`` ... ``"convergence"``)."""
    return {n: importlib.import_module(f"paper_figs.{_MODULES[n]}") for n in names}


@dataclass
class BuildData:
    """Everything a figure's ``compute`` may read: packings and finished ensembles."""

    config: object
    packings: dict = field(default_factory=dict)      # z -> payload of the build's own packing
    samples: dict = field(default_factory=dict)       # point -> SampleView
    index: dict = field(default_factory=dict)         # Need -> point
    by_key: dict = field(default_factory=dict)        # PackingTask.key -> payload (every packing)
    packing_errors: dict = field(default_factory=dict)  # PackingTask.key -> error of a failed one
    own: dict = field(default_factory=dict)           # key of a figure's own task -> payload
    own_errors: dict = field(default_factory=dict)    # key of a figure's own task -> error
    #: the build cache's directory (None without a cache): own tasks keep inputs that outlive a
    #: source edit there (the DEM packings of the friction figure, under ``dem/``)
    cache_root: Path | None = None
    _networks: dict = field(default_factory=dict)

    def packing(self, z: float, seed: int | None = None) -> dict:
        """Payload of the packing at ``z``: the build's own (``seed`` None or ``config.seed``), or
        the packing of ``seed`` (raises KeyError naming it if it was not built or failed)."""
        if seed is None or int(seed) == int(self.config.seed):
            return self.packings[float(z)]
        from .run.plan import PackingTask

        t = PackingTask.of(self.config, z, seed=int(seed))
        if t.key not in self.by_key:
            raise KeyError(f"{t.label()}: {self.packing_errors.get(t.key, 'not built')}")
        return self.by_key[t.key]

    def packing_of(self, task) -> dict | None:
        """Payload of any packing task of the build (main or from ``packings``);
        None if it failed (its error is ``packing_errors[task.key]``)."""
        return self.by_key.get(task.key)

    def tau_m(self, z: float, seed: int | None = None) -> float:
        """The exact (LP) tau_m of the packing at ``z`` (of ``seed``, default the build's own)."""
        return float(self.packing(z, seed)["tau_max"])

    def network(self, z: float, seed: int | None = None):
        """The contact network of the packing at ``z`` (of ``seed``, default the build's own),
        rebuilt from the cached packing."""
        from .run.codecs import network_from_payload

        key = (float(z), int(self.config.seed) if seed is None else int(seed))
        if key not in self._networks:
            self._networks[key] = network_from_payload(self.packing(z, seed))
        return self._networks[key]

    def get(self, need) -> SampleView:
        """The ensemble serving ``need`` (raises KeyError if it was not computed)."""
        return self.samples[self.index[need]]

    def own_result(self, task) -> dict:
        """Payload of one of a figure's own tasks (``own_tasks``); raises KeyError naming the
        task and its error if it failed."""
        if task.key in self.own:
            return self.own[task.key]
        raise KeyError(f"{task.label()}: {self.own_errors.get(task.key, 'not run')}")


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
    n_extra_packing_tasks: int = 0                      # of n_packing_tasks (``packings``)

    @property
    def exit_code(self) -> int:
        """1 if any figure failed, else 0."""
        return 1 if any(s.state == "failed" for s in self.statuses) else 0


def _tasks_table(samples: dict):
    import pandas as pd

    from .run.cache import Cache

    rows = []
    for pt, v in sorted(samples.items(), key=lambda kv: kv[0]):
        r, p, ex = v.result, v.p, v.exact
        rows.append(dict(
            z=v.z, z_reached=p["z_reached"], tau=v.tau, tau_over_tau_m=v.tau_frac,
            replicate=v.task.replicate, observables=Cache.tag_of(v.task.observables),
            method="single network (dim 0)" if ex else r.method, dim=r.dim, L=v.L,
            L_stderr=None if ex else v.L_stderr, rel_err_L=v.rel_err_L, rhat=None if ex else r.rhat,
            ess=None if ex else r.ess, n_samples=None if ex else r.n_samples,
            stopped_by=None if ex else r.stopped_by, budget_s=None if ex else v.task.time_budget,
            cap_s=None if ex else v.task.max_time, passes=p["passes"],
            pass1_rhat=None if ex or p["passes"] < 2 else p["pass1_rhat"],
            cpu_s=p["cpu_time"], cached=v.cached, ok=not v.uncertain))
    return pd.DataFrame(rows)


def _packings_table(packings: dict, cached: dict):
    """One row per sampled packing; ``packings`` and ``cached`` keyed by ``(z, seed)``."""
    import pandas as pd

    from .run.codecs import exact_row

    rows = []
    for (z, seed), p in sorted(packings.items()):
        ex = exact_row(p)
        rows.append(dict(z_target=z, seed=seed, z_reached=ex["z"], n_particles=ex["N_particles"],
                         n_contacts=ex["n_contacts"], rattlers=p["n_rattlers"],
                         tau_min=ex["tau_min_exact"], tau_m_LP=ex["tau_m_exact"],
                         two_z_minus_4_over_z=ex["tau_m_pred"], z_backbone_at_tau_m=ex["z_backbone_at_tau_m"],
                         z_vertex_at_tau_m=ex["z_vertex_at_tau_m"], LP_status=ex["LP_status"],
                         packing_s=p["packing_seconds"], yield_s=p["yield_seconds"],
                         cached=cached.get((z, seed), False)))
    return pd.DataFrame(rows)


def _run_packings(config, needs_of: dict, extra_of: dict, fn, executor, cache, progress, notes) -> tuple:
    """Packing stage: ``(data, main tasks, extra tasks, outcomes, cached-by-(z, seed))``.

    The main tasks are the packings the needs sample (the build's own packing
    of each z first, then those of the further sampled seeds); the extra ones
    are the LP-only packings of ``packings`` that no need samples.
    """
    from .run.execute import execute
    from .run.plan import plan_packings

    all_needs = [nd for v in needs_of.values() for nd in v]
    data = BuildData(config, cache_root=cache.root if cache.enabled else None)
    main = plan_packings(config, all_needs) if all_needs else []
    main_keys = {t.key for t in main}
    # de-duplicated by content key; an extra packing equal to a main one is the main one
    extra = list({t.key: t for v in extra_of.values() for t in v if t.key not in main_keys}.values())
    out = execute(main + extra, fn, executor, cache, progress=progress, desc="packings") if main + extra else {}
    for t in main + extra:
        oc = out[t.key]
        if oc.ok:
            data.by_key[t.key] = oc.payload
        else:
            # a failed extra packing does not sink its figure: the figure says
            # which packings it could not use
            data.packing_errors[t.key] = str(oc.error)
            notes.append(f"{t.label()}{' (extra packing)' if t.key not in main_keys else ''} "
                         f"failed: {oc.error}")
    cached = {}
    for t in main:
        if out[t.key].ok:
            if int(t.seed) == int(config.seed):
                data.packings[float(t.z)] = out[t.key].payload
            cached[(float(t.z), int(t.seed))] = out[t.key].cached
    return data, main, extra, out, cached


def _drop_figures_without_packings(statuses: dict, needs_of: dict, data, main: list, out: dict) -> None:
    """Mark failed (and stop planning for) every figure whose sampled packing failed."""
    from .run.plan import PackingTask

    for n, nds in list(needs_of.items()):
        bad = sorted({(float(nd.z), nd.packing_seed(data.config)) for nd in nds
                      if PackingTask.of(data.config, nd.z, seed=nd.packing_seed(data.config)).key
                      not in data.by_key})
        if bad:
            errs = [out[t.key].error for t in main if (float(t.z), int(t.seed)) in bad]
            where = ", ".join(f"z = {z:g}" + ("" if s == data.config.seed else f" (seed {s})") for z, s in bad)
            statuses[n].state = "failed"
            statuses[n].error = f"packing(s) at {where} failed: {'; '.join(map(str, errs))}"
            del needs_of[n]


def _run_samples(config, needs_of: dict, data, fn, executor, cache, progress, notes) -> tuple:
    """Sampling stage: fills ``data.samples`` and ``data.index``; ``(tasks, outcomes, failed)``."""
    from .run.execute import execute
    from .run.plan import plan_samples

    from .run.plan import PackingTask

    all_needs = [nd for v in needs_of.values() for nd in v]
    tau_m = {}
    for nd in all_needs:
        seed = nd.packing_seed(config)
        tau_m[(float(nd.z), seed)] = float(data.by_key[PackingTask.of(config, nd.z, seed=seed).key]["tau_max"])
    tasks, data.index, cap_notes = plan_samples(config, all_needs, tau_m) if all_needs else ([], {}, [])
    notes.extend(cap_notes)
    # longest first (a cost hint: z and closeness to tau_m), so that the tasks that
    # need their continuation do not end up alone in the tail while workers idle
    order = sorted(tasks, key=lambda t: -t.cost_hint())
    out = execute(order, fn, executor, cache, progress=progress, desc="ensembles",
                  args_for=lambda t: (data.by_key[t.packing.key],)) if tasks else {}
    failed = {}
    for t in tasks:
        oc = out[t.key]
        if oc.ok:
            data.samples[t.point] = SampleView(t, oc.payload, oc.cached)
        else:
            failed[t.point] = f"{t.label()}: {oc.error}"
    return tasks, out, failed


def run_own_task(task, *args) -> dict:
    """Worker entry of a figure's own task: ``task.run(*args)`` (picklable: the task's class is)."""
    return task.run(*args)


def _own_args(data):
    def args_for(t):
        pk = getattr(t, "packing_key", None)
        return () if pk is None else (data.by_key[pk],)
    return args_for


def _run_own(figures: dict, names, config, settings, data, executor, cache, progress, notes) -> tuple:
    """Stage of the figures' own tasks (friction, tails, ...): after the packings.

    A figure module may define ``own_tasks(config, data) -> list`` of task
    objects with ``key``, ``inputs()``, ``label()``, ``run(*args) -> dict``
    (a flat payload; ``cpu_time`` in it is counted as the figure's CPU) and
    optionally ``packing_key`` (the key of a packing task of this build, whose
    payload ``run`` receives) and ``cost_hint()``.  They run through the same
    executor and cache as the ensembles; payloads land in ``data.own``.
    """
    from .run.execute import execute

    own_of = {}
    for n in names:
        fn = getattr(figures[n], "own_tasks", None)
        if fn is None:
            continue
        try:
            own_of[n] = list(fn(config, settings[n], data))
        except KeyError as e:   # a packing it needs failed: the figure fails, the build goes on
            own_of[n] = []
            notes.append(f"{n}: its own tasks could not be planned: {e}")
    tasks = list({t.key: t for v in own_of.values() for t in v}.values())
    tasks.sort(key=lambda t: -float(getattr(t, "cost_hint", lambda: 0.0)()))
    out = execute(tasks, run_own_task, executor, cache, progress=progress, desc="own tasks",
                  args_for=_own_args(data)) if tasks else {}
    for t in tasks:
        oc = out[t.key]
        if oc.ok:
            data.own[t.key] = oc.payload
        else:
            data.own_errors[t.key] = str(oc.error)
    return own_of, out


def _draw_figure(st, mod, config, s, data, out_dir) -> None:
    """Compute and draw one figure; its warnings become uncertainties, an exception its failure."""
    t0 = time.perf_counter()
    try:
        # warnings of the analysis (e.g. a fit over points with infinite
        # errors) are uncertainties of this figure: recorded, not raised
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            res = mod.compute(config, s, data)
            st.result = res
            st.files = draw_and_save(mod, res, out_dir)
        for w in caught:
            msg = f"{w.category.__name__}: {w.message}"
            if msg not in res.uncertain:
                res.uncertain.append(msg)
        st.state = "built"
    except Exception as e:  # the report says which figure failed and why; the others go on
        import traceback
        tb = traceback.extract_tb(e.__traceback__)[-1]
        st.state = "failed"
        st.error = f"{type(e).__name__}: {e} (at {Path(tb.filename).name}:{tb.lineno})"
    st.draw_seconds = time.perf_counter() - t0


def _draw_figures(statuses: dict, figures: dict, needs_of: dict, data, failed: dict, config, settings,
                  out_dir, own_of=None, own_out=None) -> None:
    own_of, own_out = own_of or {}, own_out or {}
    for n, st in statuses.items():
        if st.state != "pending":
            continue
        pts = {data.index[nd] for nd in needs_of[n]}
        own = own_of.get(n, [])
        st.n_tasks = len(pts) + len(own)
        errs = [failed[p] for p in sorted(pts) if p in failed]
        errs += [f"{t.label()}: {data.own_errors[t.key]}" for t in own if t.key in data.own_errors]
        if errs:
            st.state, st.error = "failed", "task(s) failed: " + " | ".join(errs)
            continue
        st.n_cached = sum(data.samples[p].cached for p in pts) + sum(own_out[t.key].cached for t in own)
        st.task_cpu_seconds = float(sum(float(data.samples[p].p["cpu_time"]) for p in pts)
                                    + sum(float(data.own[t.key].get("cpu_time", 0.0)) for t in own))
        _draw_figure(st, figures[n], config, settings[n], data, out_dir)


def _header(config, executor, names, command, main, extra, pk_out, s_tasks, s_out, settings=None) -> dict:
    from .run.cache import package_version

    rounding = config.rounding if config.rounding is not None else (
        "sampler default" if config.near_yield_rounding is None else
        f"sampler default below {config.near_yield_from:g} tau_m, {config.near_yield_rounding!r} from there on")
    tasks = f"{len(main)} packing(s)"
    if extra:
        tasks += (f" + {len(extra)} extra packing(s) (LP only: the tau_m spread, "
                  f"{sum(not pk_out[t.key].cached for t in extra)} computed)")
    tasks += (f", {len(s_tasks)} ensemble(s) ({sum(not o.cached for o in s_out.values())} computed, "
              f"{sum(o.cached for o in s_out.values())} from cache)")
    return {"command": command or "(library call)", "configuration": config.name,
            "N": config.N, "z values": ", ".join(f"{z:g}" for z in config.z_values),
            "seed": config.seed, "packings sampled": packings_sampled_text(config),
            "sampler": f"method={config.method}, chains={config.chains}, first pass "
                       f"{config.time_per_task:g} s per task, continued (if not converged) up to "
                       f"{config.max_time_per_task:g} s, target relative error of L^2 "
                       f"{config.target_rel_error:g}, rounding {rounding}",
            "executor": executor.description, "package version": package_version(),
            "figures requested": ", ".join(names), "tasks": tasks,
            **({"figure settings": settings_text(settings, config)}
               if any(v is not None for v in (settings or {}).values()) else {})}


def packings_sampled_text(config) -> str:
    """What the report header says of K_s, the packings per z the ensembles are sampled on."""
    k = int(config.sample_packings)
    seeds = ", ".join(str(s) for s in config.sample_seeds())
    txt = (f"ensembles sampled on {k} packing(s) per z (seed(s) {seeds}); --packings K for more "
           f"(up to 1 + spread packings = {1 + int(config.spread_packings)})")
    if k > 1 and config.single_packing:
        txt += "; --single-packing: Figs. 1(a), 3 and 4(a) draw the first packing's curves"
    return txt


def build(names, config, *, out_dir, cache, executor, progress: bool = False, figures=None,
          packing_fn=None, sample_fn=None, command: str = "", settings=None) -> BuildSummary:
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
        Task functions (default :func:`paper_figs.run.workers.run_packing_task` and
        :func:`~paper_figs.run.workers.run_sample_task`).  Tests inject cheap ones.
    command : str
        Printed in the report header.
    settings : dict name -> dict, optional
        Overrides of each figure's settings (field -> value or command-line text).

    Returns
    -------
    BuildSummary
    """
    from .report import FigureStatus, write_report
    from .run.workers import run_packing_task, run_sample_task

    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = figures if figures is not None else figure_modules(names)
    statuses = {n: FigureStatus(n, figures[n].TITLE) for n in names}
    notes: list = []
    settings = _figure_settings_checked({n: figures[n] for n in names}, config, settings or {})
    needs_of = {n: figure_tasks(figures[n], config, settings[n]) for n in names}
    # extra packings (LP only) a figure draws on besides the one packing per z
    extra_of = {n: v for n in names if (v := figure_packings(figures[n], config, settings[n])) is not None}
    data, main, extra, pk_out, pk_cached = _run_packings(
        config, needs_of, extra_of, packing_fn or run_packing_task, executor, cache, progress, notes)
    _drop_figures_without_packings(statuses, needs_of, data, main, pk_out)
    s_tasks, s_out, failed = _run_samples(config, needs_of, data, sample_fn or run_sample_task,
                                          executor, cache, progress, notes)
    own_of, own_out = _run_own(figures, [n for n in names if statuses[n].state == "pending"], config, settings,
                               data, executor, cache, progress, notes)
    _draw_figures(statuses, figures, needs_of, data, failed, config, settings, out_dir, own_of, own_out)
    wall = time.perf_counter() - t_start
    report = write_report(
        out_dir / "report.md", statuses=list(statuses.values()),
        header=_header(config, executor, names, command, main, extra, pk_out, s_tasks, s_out, settings),
        packings=_packings_table({(float(t.z), int(t.seed)): data.by_key[t.key] for t in main
                                  if t.key in data.by_key}, pk_cached) if data.packings else None,
        tasks_table=_tasks_table(data.samples) if data.samples else None,
        notes=notes, cache_stats=cache.stats, wall_seconds=wall)
    return BuildSummary(list(statuses.values()), report, len(main) + len(extra), len(s_tasks),
                        sum(not o.cached for o in list(pk_out.values()) + list(s_out.values())),
                        wall, s_tasks, main + extra, len(extra))


class _HelpParser(argparse.ArgumentParser):
    """A parser whose epilog is made when help is printed (it imports every figure module)."""

    def __init__(self, *args, epilog_fn=None, **kw):
        super().__init__(*args, **kw)
        self._epilog_fn = epilog_fn

    def format_help(self) -> str:
        if self._epilog_fn is not None:
            self.epilog = self._epilog_fn()
        return super().format_help()


def help_epilog() -> str:
    """The epilog of ``python -m paper_figs --help``: every figure's settings, the studies, the exit status.

    The settings are listed from the figures' ``Settings`` dataclasses
    (:func:`paper_figs.run.figure.settings_help`), for the figures that define one.
    """
    import textwrap

    from .run.figure import settings_help

    mods = figure_modules(FIGURE_NAMES)
    blocks = [settings_help(n, m.Settings) for n, m in mods.items() if getattr(m, "Settings", None) is not None]
    L = ["figure settings (--set [FIGURE.]FIELD=VALUE; the paper's value, then the",
         "presets' where they differ):"]
    L += blocks or ["  (no figure defines settings)"]
    L += ["", "studies (python -m paper_figs COMMAND --help):"]
    L += [textwrap.fill(what, 78, initial_indent=f"  {cmd:<9}", subsequent_indent=" " * 11)
          for cmd, (_, what) in STUDY_COMMANDS.items()]
    L += ["", "Exit status: 0 all requested figures built; 1 a figure or task failed; 2 bad options."]
    return "\n".join(L)


def parse_args(argv=None) -> argparse.Namespace:
    """Parse the command line (see ``python -m paper_figs --help``)."""
    import textwrap

    from .run.config import default_config, quick_config

    paper, quick = default_config(), quick_config()
    ap = _HelpParser(
        prog="python -m paper_figs", formatter_class=argparse.RawDescriptionHelpFormatter, epilog_fn=help_epilog,
        description=textwrap.fill(
            "Build the figures of Snoeijer, Ellenbroek, Vlugt and van Hecke, 'Sheared force-networks: "
            "anisotropies, yielding and geometry', PRL 96, 098001 (2006), doi:10.1103/PhysRevLett.96.098001, "
            "end to end: packings, force spaces, exact yield stresses, uniform sampling, analysis, PNG/PDF "
            "figures and a report with the numbers behind them. `python -m paper_figs spread|sweep|scaling "
            "...` runs a study instead (listed below).", 78),
    )
    zs = lambda c: ", ".join(f"{z:g}" for z in c.z_values)  # noqa: E731
    ap.add_argument("figures", nargs="*", metavar="FIGURE",
                    help=f"figures to build, any of {', '.join(FIGURE_NAMES)} (default: "
                         f"{', '.join(DEFAULT_FIGURES)}). "
                         "Only what these figures draw is computed.")
    ap.add_argument("--quick", action="store_true",
                    help=f"reduced run: N = {quick.N}, z in {{{zs(quick)}}}, fewer tau values, short "
                         f"sampling budgets. Default: the paper's N = {paper.N}, z in {{{zs(paper)}}}.")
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
                    help=f"sampling time budget per ensemble (default: {paper.time_per_task:g} s, "
                         f"--quick: {quick.time_per_task:g} s)")
    ap.add_argument("--max-time-per-task", type=float, default=None, metavar="SECONDS",
                    help="total sampling cap per ensemble: an ensemble whose first pass "
                         "(--time-per-task) has not converged is continued exactly (same chains, "
                         "no new burn-in) up to this many seconds in all, stopping once converged "
                         f"at the target error (default: {paper.max_time_per_task:g} s, --quick: "
                         f"{quick.max_time_per_task:g} s; at least --time-per-task)")
    ap.add_argument("--rounding", default=None, metavar="NAME",
                    help="rounding passed to the sampler's first pass (e.g. 'pilot'); default: "
                         "the sampler's own default")
    ap.add_argument("--spread-packings", type=int, default=None, metavar="K",
                    help="extra packings per z (same N, z, potential; seeds derived from --seed) "
                         "whose exact tau_m (LP only, no sampling) gives the packing-to-packing "
                         "spread drawn in Figs. 1(a) and 4(d) and tabulated as tau_m_spread "
                         f"(default: {paper.spread_packings}, --quick: "
                         f"{quick.spread_packings}; 0: none, one packing per z)")
    ap.add_argument("--packings", type=int, default=None, metavar="K",
                    help="packings per z on which the ensembles of Figs. 1(a), 3 and 4(a) are "
                         "sampled (K_s): the --seed packing first, then the first K - 1 packings of "
                         "the tau_m spread; those figures draw the packing mean with its error "
                         f"(default: {paper.sample_packings}; at most 1 + the spread packings, "
                         f"{1 + paper.spread_packings}; --quick: {quick.sample_packings}, at most "
                         f"{1 + quick.spread_packings})")
    ap.add_argument("--single-packing", action="store_true",
                    help="with --packings K > 1: draw the curves of the first packing only in "
                         "Figs. 1(a), 3 and 4(a) (the per-packing and mean tables are written either way)")
    ap.add_argument("--set", action="append", default=None, metavar="[FIGURE.]FIELD=VALUE",
                    help="change one setting of the figures (repeatable): with FIGURE. of that figure, "
                         "without of every requested figure that has the field; VALUE is parsed by the "
                         "field's type (tuples comma-separated, floats accept inf: --set "
                         "friction.mus=0,0.5,inf). The settings are listed below.")
    ap.add_argument("--no-progress", action="store_true", help="no progress bars on stderr")
    from .run.cache import package_version

    ap.add_argument("--version", action="version", version=f"%(prog)s {package_version()}")
    args = ap.parse_args(argv)
    _check_args(ap, args)
    return args


def _check_args(ap, args) -> None:
    """``ap.error`` (exit status 2) for option values argparse's types let through."""
    bad = [f for f in args.figures if f not in FIGURE_NAMES]
    if bad:
        ap.error(f"unknown figure(s) {bad}; choose from {list(FIGURE_NAMES)}")
    if args.seed < 0:
        ap.error(f"--seed must be >= 0, got {args.seed}")
    if args.spread_packings is not None and args.spread_packings < 0:
        ap.error(f"--spread-packings must be >= 0, got {args.spread_packings}")
    if args.jobs is not None and args.jobs < 1:
        ap.error(f"--jobs must be >= 1, got {args.jobs}")
    if args.packings is not None:
        from .run.config import default_config, quick_config

        spread = args.spread_packings if args.spread_packings is not None else (
            quick_config() if args.quick else default_config()).spread_packings
        if not 1 <= args.packings <= 1 + spread:
            ap.error(f"--packings must be between 1 and 1 + the spread packings per z = {1 + spread} "
                     f"(the sampled packings are the --seed packing and the first K - 1 of the spread; "
                     f"raise --spread-packings for more), got {args.packings}")
    if args.time_per_task is not None and not (0 < args.time_per_task < float("inf")):
        ap.error(f"--time-per-task must be > 0 seconds, got {args.time_per_task}")
    if args.max_time_per_task is not None and not (0 < args.max_time_per_task < float("inf")):
        ap.error(f"--max-time-per-task must be > 0 seconds, got {args.max_time_per_task}")
    if (args.max_time_per_task is not None and args.time_per_task is not None
            and args.max_time_per_task < args.time_per_task):
        ap.error(f"--max-time-per-task ({args.max_time_per_task}) must be >= --time-per-task "
                 f"({args.time_per_task})")


def main(argv=None) -> int:
    """Entry point of ``python -m paper_figs``; returns the exit status."""
    import os

    from .run.cache import Cache
    from .run.config import default_config, quick_config
    from .run.executors import make_executor
    from .report import summary_line

    args = parse_args(argv)
    names = tuple(dict.fromkeys(args.figures)) or DEFAULT_FIGURES
    changes = {"seed": args.seed}
    # options left at None keep the configuration's own value
    for name in ("time_per_task", "max_time_per_task", "rounding", "spread_packings"):
        if getattr(args, name) is not None:
            changes[name] = getattr(args, name)
    if args.packings is not None:
        changes["sample_packings"] = args.packings
    if args.single_packing:
        changes["single_packing"] = True
    try:
        make = quick_config if args.quick else default_config
        if args.packings is None and args.spread_packings is not None:
            # fewer spread packings than the default K_s: sample on all there are
            changes["sample_packings"] = min(make().sample_packings, 1 + args.spread_packings)
        if args.time_per_task is not None and args.max_time_per_task is None:
            # a longer first pass raises the cap with it (never below the first pass)
            changes["max_time_per_task"] = max(make().max_time_per_task, args.time_per_task)
        config = make(**changes)
        figures = figure_modules(names)
        overrides = settings_overrides(args.set or [], figures)
        _figure_settings_checked(figures, config, overrides)     # a bad value stops here, before any task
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
                        progress=not args.no_progress, figures=figures, command=cmd.strip(),
                        settings=overrides)
    print(f"report: {summary.report}  ({summary.wall_seconds:.1f} s)")
    for st in summary.statuses:
        print(summary_line(st))
    return summary.exit_code
