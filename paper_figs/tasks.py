"""Task specifications, the union of the figures' needs, de-duplication, execution.

A figure declares *needs*: (z, tau, observables) triples, tau either absolute or
a fraction of the packing's exact tau_m.  Planning has two phases because a
fraction of tau_m is only known once the packing exists:

1. :class:`PackingTask` per (N, z, seed, potential): generate the packing, its
   contact network and its exact yield interval (LP).
2. :class:`SampleTask` per (packing, tau, replicate, budget): one ensemble of
   F_tau, carrying the *union* of the observables every figure asked for at
   that point, so two figures that draw the same ensemble share one run.

Observables (the only things a sample task measures beyond the always-on
per-coordinate moments, from which L^2 = 2 sum Var f_c):

``"hist"``      P_phi(f): a label histogram over (contact-angle bin, force bin)
``"fbar"``      fbar(phi): per-angle-bin mean force
``"zeff"``      z_eff: per-sample count of forces below ``zero_threshold``
``"snapshot"``  one sampled force network (the final state of chain 0)

:func:`execute` runs tasks through any executor of :mod:`paper_figs.executors`
with the verified cache of :mod:`paper_figs.cache` in front of it; it takes the
task function as an argument, so tests inject cheap stand-ins.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import math
import time
import warnings
from dataclasses import dataclass

from .errors import ConfigError, TaskError

__all__ = ["OBSERVABLES", "Tau", "Need", "PackingTask", "SampleTask", "plan_packings",
           "plan_samples", "plan_spread_packings", "execute", "TaskOutcome", "run_packing_task", "run_sample_task",
           "phi_labels", "force_edges", "resolve"]

OBSERVABLES = ("hist", "fbar", "zeff", "snapshot")


@dataclass(frozen=True)
class Tau:
    """A tau asked for by a figure: absolute, or a fraction of the exact tau_m."""

    value: float
    relative: bool = False

    @classmethod
    def frac(cls, f: float) -> "Tau":
        return cls(float(f), True)

    @classmethod
    def abs(cls, t: float) -> "Tau":
        return cls(float(t), False)

    def label(self) -> str:
        return f"{self.value:g} tau_m" if self.relative else f"{self.value:g}"


@dataclass(frozen=True)
class Need:
    """One ensemble a figure draws on.

    Parameters
    ----------
    z : float
        Target coordination of the packing (must be in the config's z values).
    tau : Tau
    observables : frozenset of str
        Subset of :data:`OBSERVABLES`.
    replicate : int
        Independent repeat index (the convergence ladder); 0 for the figures.
    budget : float
        Fraction of ``time_per_task`` this ensemble gets.
    stop_at_target : bool
        False: run the whole budget (no ``target_rel_error`` stop).
    ladder : tuple of float
        Non-empty: an error-against-run-time ladder.  After the ensemble has
        been sampled as usual (first pass, continued until converged), the
        same chains are continued once per entry for that fraction of
        ``time_per_task`` (no target-error stop), each rung estimated from its
        own samples only.
    """

    z: float
    tau: Tau
    observables: frozenset = frozenset()
    replicate: int = 0
    budget: float = 1.0
    stop_at_target: bool = True
    ladder: tuple = ()

    def __post_init__(self):
        bad = set(self.observables) - set(OBSERVABLES)
        if bad:
            raise ConfigError(f"unknown observables {sorted(bad)}; known: {OBSERVABLES}")
        object.__setattr__(self, "observables", frozenset(self.observables))
        lad = tuple(float(b) for b in self.ladder)
        if any(not (math.isfinite(b) and b > 0) for b in lad):
            raise ConfigError(f"ladder fractions must be > 0, got ladder={self.ladder!r}")
        object.__setattr__(self, "ladder", lad)


@dataclass(frozen=True)
class PackingTask:
    """Inputs of one packing, its contact network and its yield interval."""

    N: int
    z: float
    seed: int
    potential: str = "wca"

    kind = "packing"

    def inputs(self) -> dict:
        return {"kind": "packing", "N": int(self.N), "z": float(self.z), "seed": int(self.seed),
                "potential": self.potential}

    @property
    def key(self) -> str:
        from .cache import task_key
        return task_key(self.inputs())

    def rng_seed(self) -> list:
        # N and z enter the seed so that packings at different z are independent
        return [int(self.seed), int(self.N), int(round(float(self.z) * 1000))]

    def label(self) -> str:
        return f"packing N={self.N} z={self.z:g} seed={self.seed}"


@dataclass(frozen=True)
class SampleTask:
    """Inputs of one ensemble of F_tau (everything its result depends on but the observables)."""

    packing: PackingTask
    tau: float
    tau_m: float
    exact: bool
    observables: frozenset
    time_budget: float
    replicate: int
    method: str
    chains: int
    target_rel_error: float
    n_phi_bins: int
    n_f_bins: int
    f_hist_max: float
    zero_threshold: float
    n_steps: int | None = None
    max_time: float | None = None
    max_steps: int | None = None
    rounding: str | None = None
    ladder: tuple = ()
    ladder_steps: tuple = ()
    continue_short_burn_in: bool = True
    kind = "sample"

    def inputs(self) -> dict:
        # The observables are the cache *tag*, not part of the key, so that a
        # stored superset of observables satisfies a smaller request; the
        # binning therefore enters every key (it cannot depend on the tag).
        d = {"kind": "sample", "packing": self.packing.inputs(), "tau": float(self.tau),
             "exact": bool(self.exact), "replicate": int(self.replicate),
             "n_phi_bins": int(self.n_phi_bins), "n_f_bins": int(self.n_f_bins),
             "f_hist_max": float(self.f_hist_max), "zero_threshold": float(self.zero_threshold),
             "zeff_thresholds": list(zeff_thresholds())}
        if not self.exact:
            d.update(time_budget=float(self.time_budget), method=self.method, chains=int(self.chains),
                     target_rel_error=None if self.target_rel_error is None else float(self.target_rel_error))
            # the continuation cap, the rounding and the ladder change the final
            # result, so they are inputs (a stored result is never reused for a
            # different budget)
            d.update(max_time=None if self.max_time is None else float(self.max_time),
                     rounding=self.rounding, ladder=[float(b) for b in self.ladder],
                     continue_short_burn_in=bool(self.continue_short_burn_in))
            if self.n_steps is not None:
                d.update(n_steps=int(self.n_steps), time_budget=None, max_time=None,
                         max_steps=None if self.max_steps is None else int(self.max_steps),
                         ladder=[int(b) for b in self.ladder_steps])
        return d

    def first_pass_inputs(self) -> dict:
        """Inputs of the task's first pass: everything but the continuation cap.

        The first pass does not depend on the cap (its seed comes from these
        inputs), so a stored first pass serves any cap: if it converged it *is*
        the result; if not, a larger cap continues it from its stored chain
        state instead of sampling again.
        """
        d = dict(self.inputs())
        d.pop("max_time", None)
        d.pop("max_steps", None)
        d.pop("continue_short_burn_in", None)
        d["stage"] = "first pass"
        return d

    @property
    def first_pass_key(self) -> str:
        from .cache import task_key
        return task_key(self.first_pass_inputs())

    @property
    def resumable(self) -> bool:
        """True for a sampled ensemble without a ladder (first pass cached on its own)."""
        return not self.exact and not self.ladder

    def cost_hint(self) -> float:
        """Rough relative cost (for scheduling the longest tasks first).

        Mixing slows down toward tau_m (thin slivers) and the dimension grows
        with z; a ladder runs its rungs after the ensemble itself.
        """
        if self.exact:
            return 0.0
        frac = float(self.tau) / float(self.tau_m) if self.tau_m > 0 else 0.0
        c = (float(self.packing.z) - 3.5) / max(1.0 - frac, 0.03)
        if self.ladder:
            c += 2.0 * sum(self.ladder) / max(float(self.time_budget), 1e-9)
        return c

    @property
    def key(self) -> str:
        from .cache import task_key
        return task_key(self.inputs())

    @property
    def point(self) -> tuple:
        """(z, tau, replicate, time_budget, exact, stops at target, ladder): the identity of the ensemble."""
        return (float(self.packing.z), float(self.tau), int(self.replicate), float(self.time_budget),
                bool(self.exact), self.target_rel_error is not None, tuple(self.ladder))

    def label(self) -> str:
        s = f"z={self.packing.z:g} tau={self.tau:.4g}"
        if self.exact:
            s += " (tau_m, exact)"
        if self.replicate:
            s += f" rep={self.replicate}"
        if self.ladder:
            s += f" ladder x{len(self.ladder)}"
        return s


def resolve(tau: Tau, tau_m: float, cap: float) -> tuple[float, bool, str]:
    """Absolute value of a requested tau at a packing with yield stress ``tau_m``.

    Returns
    -------
    tau_abs : float
    exact : bool
        True at tau = tau_m (F_tau is a single point: no sampling).
    note : str
        Non-empty when an absolute tau had to be capped below tau_m.
    """
    if tau.relative:
        if tau.value >= 1.0:
            return float(tau_m), True, ""
        return float(tau.value * tau_m), False, ""
    if tau.value >= cap * tau_m:
        return float(cap * tau_m), False, (f"tau = {tau.value:g} is not below {cap:g} tau_m = "
                                           f"{cap * tau_m:.4g}: capped to {cap:g} tau_m")
    return float(tau.value), False, ""


def plan_packings(config, needs: list) -> list:
    """The distinct packings a list of needs draws on (one per z), in z order."""
    zs = sorted({float(n.z) for n in needs})
    known = {float(z) for z in config.z_values}
    for z in zs:
        if z not in known:
            raise ConfigError(f"a figure needs z = {z:g}, which is not in z_values = {config.z_values}")
    return [PackingTask(int(config.N), z, int(config.seed), config.potential) for z in zs]


def plan_spread_packings(config, z_values=None) -> list:
    """The extra packings of the packing-to-packing spread (Fig. 4d), in (z, seed) order.

    Ordinary :class:`PackingTask` s: same N and potential as the main packing
    at each z, seeds :meth:`RunConfig.spread_seeds` (distinct from the master
    seed and from each other), so they are cached like the main packings.
    Their payloads carry the exact yield interval (LP); nothing is sampled on them.

    Parameters
    ----------
    config : RunConfig
    z_values : sequence of float, optional
        Default: ``config.z_values``.

    Returns
    -------
    list of PackingTask
        ``config.spread_packings`` per z (empty if 0).
    """
    zs = [float(z) for z in (config.z_values if z_values is None else z_values)]
    known = {float(z) for z in config.z_values}
    for z in zs:
        if z not in known:
            raise ConfigError(f"spread packings at z = {z:g}, which is not in z_values = {config.z_values}")
    seeds = config.spread_seeds()
    return [PackingTask(int(config.N), z, int(s), config.potential) for z in sorted(set(zs)) for s in seeds]


def plan_samples(config, needs: list, tau_m: dict) -> tuple[list, dict, list]:
    """Union and de-duplication of the needs into sample tasks.

    Parameters
    ----------
    config : RunConfig
    needs : list of Need
    tau_m : dict float -> float
        Exact tau_m (LP) of the packing at each z.

    Returns
    -------
    tasks : list of SampleTask
        One per distinct (z, tau, replicate, budget) with the union of observables.
    index : dict Need -> tuple
        The task point each need maps to (look results up with it).
    notes : list of str
        Capping notes.
    """
    by_point: dict = {}
    index = {}
    notes = []
    for need in needs:
        tm = tau_m[float(need.z)]
        t, exact, note = resolve(need.tau, tm, config.tau_cap)
        if note:
            notes.append(f"z = {need.z:g}: {note}")
        budget = float(config.time_per_task * need.budget)
        # tau values are rounded to 12 digits so that 0.5 * tau_m computed twice is one point
        lad = () if exact else tuple(round(float(config.time_per_task * b), 9) for b in need.ladder)
        point = (float(need.z), round(t, 12), int(need.replicate), round(budget, 9), bool(exact),
                 bool(need.stop_at_target) or bool(exact), lad)
        index[need] = point
        prev = by_point.get(point)
        by_point[point] = (set(need.observables) | (prev if prev is not None else set()))
    pk = {p.z: p for p in plan_packings(config, needs)}
    tasks = []
    ratio = float(config.max_time_per_task) / float(config.time_per_task)
    for (z, t, rep, budget, exact, target, lad), obs in sorted(by_point.items()):
        steps = None if config.n_steps is None else max(1, int(round(config.n_steps * budget
                                                                     / config.time_per_task)))
        # deterministic mode: budgets in kernel steps, same ratios as the seconds
        lad_steps = () if steps is None else tuple(
            max(1, int(round(config.n_steps * b / config.time_per_task))) for b in lad)
        tasks.append(SampleTask(
            packing=pk[z], tau=t, tau_m=float(tau_m[z]), exact=exact, observables=frozenset(obs),
            time_budget=budget, replicate=rep, method=config.method, chains=int(config.chains),
            target_rel_error=float(config.target_rel_error) if target else None,
            n_phi_bins=int(config.n_phi_bins),
            n_f_bins=int(config.n_f_bins), f_hist_max=float(config.f_hist_max),
            zero_threshold=float(config.zero_threshold), n_steps=steps,
            max_time=float(budget * ratio), max_steps=None if steps is None else int(round(steps * ratio)),
            rounding=config.rounding, ladder=lad, ladder_steps=lad_steps,
            continue_short_burn_in=bool(config.continue_short_burn_in),
            ))
    return tasks, index, notes


@dataclass
class TaskOutcome:
    """What became of one task: its payload, or the error, and where it came from."""

    task: object
    payload: dict | None = None
    error: str | None = None
    cached: bool = False
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return self.payload is not None


def execute(tasks: list, fn, executor, cache, *, args_for=None, progress: bool = False,
            desc: str = "tasks", on_done=None) -> dict:
    """Run ``fn(task, *args_for(task))`` for every task not found in the cache.

    Parameters
    ----------
    tasks : list of PackingTask or SampleTask (anything with ``key``, ``inputs()``,
        ``observables`` (optional) and ``label()``)
    fn : callable
        Top-level (picklable) function returning a flat payload dict.
    executor : ManagedExecutor
    cache : Cache
    args_for : callable, optional
        Extra positional arguments for a task (e.g. the packing it samples).
    progress : bool
        tqdm bar on stderr.
    on_done : callable, optional
        Called with each TaskOutcome as it completes.

    Returns
    -------
    dict key -> TaskOutcome
        In completion order; failed tasks carry ``error`` (the build goes on).
    """
    out = {}
    todo = []
    resume = {}
    for t in tasks:
        obs = getattr(t, "observables", frozenset())
        hit = cache.load(t.key, t.inputs(), obs)
        if hit is None and getattr(t, "resumable", False):
            # a stored first pass (any cap): final if it converged, else continued
            first = cache.load(t.first_pass_key, t.first_pass_inputs(), obs)
            if (first is not None and bool(first.get("converged"))
                    and not (bool(first.get("burn_in_cut_short", False))
                             and getattr(t, "continue_short_burn_in", True))):
                hit = first
            elif first is not None and first.get("state_json") is not None:
                resume[t.key] = first
        if hit is not None:
            out[t.key] = TaskOutcome(t, hit, cached=True)
            if on_done:
                on_done(out[t.key])
        else:
            todo.append(t)
    if not todo:
        return out
    bar = None
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=len(todo), desc=desc, unit="task", leave=True)
    futures = {}
    t0 = {}
    for t in todo:
        extra = tuple(args_for(t)) if args_for else ()
        if t.key in resume:
            extra = extra + (resume[t.key],)
        t0[t.key] = time.perf_counter()
        futures[executor.submit(fn, t, *extra)] = t
    try:
        for fut in cf.as_completed(futures):
            t = futures[fut]
            oc = TaskOutcome(t, seconds=time.perf_counter() - t0[t.key])
            try:
                payload = fut.result()
                if not isinstance(payload, dict):
                    raise TaskError(f"task {t.label()} returned {type(payload).__name__}, not dict")
                first = payload.pop("first_pass_payload", None)
                oc.payload = payload
                obs = getattr(t, "observables", frozenset())
                cache.store(t.key, t.inputs(), payload, obs)
                if getattr(t, "resumable", False) and t.key not in resume:
                    # the first pass on its own (the final result when it converged)
                    cache.store(t.first_pass_key, t.first_pass_inputs(),
                                payload if first is None else first, obs)
            except Exception as e:  # one failed ensemble must not sink the others
                oc.error = f"{type(e).__name__}: {e}"
            out[t.key] = oc
            if on_done:
                on_done(oc)
            if bar is not None:
                bar.set_postfix_str(t.label()[:40])
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return out


# --------------------------------------------------------------------------
# The real task functions (run in workers; they import the lower layers)
# --------------------------------------------------------------------------

def phi_labels(phi, n_bins: int):
    """Contact-angle bin of every contact (``analysis.angular.angle_labels``)."""
    from analysis.angular import angle_labels

    return angle_labels(phi, n_bins)


def force_edges(n_f_bins: int, f_max: float, zero_threshold: float):
    """Force-bin edges ``[0, zero_threshold, ..., f_max]`` (``analysis.angular.force_edges``).

    The first bin isolates the delta-peak of (almost) broken contacts (the
    black area of Fig. 2b); shape (n_f_bins + 2,).
    """
    from analysis.angular import force_edges as fe

    return fe(f_max, n_f_bins, zero_threshold=zero_threshold)


def zeff_thresholds() -> tuple:
    """Thresholds (units of the mean force) at which z_eff is recorded: the
    default of :mod:`analysis.coordination` and its sensitivity grid."""
    from analysis.coordination import DEFAULT_THRESHOLDS

    return tuple(float(t) for t in DEFAULT_THRESHOLDS)


def _zeff_key(t: float) -> str:
    return f"zeff_{float(t):.6g}_"


def _wall_cpu():
    return time.perf_counter(), time.process_time()


def _rebuild_packing(payload):
    import numpy as np
    import yielding

    meta = json.loads(payload["meta_json"]) if payload.get("meta_json") else {}
    return yielding.Packing(positions=np.asarray(payload["positions"]),
                            radii=np.asarray(payload["radii"]),
                            box=np.asarray(payload["box"]), meta=meta)


def _jsonable(d):
    out = {}
    for k, v in dict(d).items():
        try:
            json.dumps(v)
            out[str(k)] = v
        except TypeError:
            try:
                out[str(k)] = float(v)
            except (TypeError, ValueError):
                out[str(k)] = repr(v)
    return out


def run_packing_task(task: PackingTask, existing: dict | None = None) -> dict:
    """Generate the packing of ``task`` (or reuse ``existing``), its network and yield interval.

    Returns
    -------
    dict
        positions (N, 2), radii (N,), box (2,), meta_json, z_reached, n_contacts,
        n_particles, n_rattlers, tau_min, tau_max, f_at_tau_max (n_contacts,),
        z_eff_max, z_eff_all_max (``2 n_eff / n_particles`` at tau_m, the
        particles left without force-carrying contacts counted), n_eff_max,
        zero_in_interval (tau_min <= 0 <= tau_max), yield_status,
        packing_seconds, yield_seconds (wall) and cpu_seconds.
    """
    import numpy as np
    import yielding

    w0, c0 = _wall_cpu()
    if existing is None:
        rng = np.random.default_rng(task.rng_seed())
        packing = yielding.generate_packing(int(task.N), z=float(task.z), potential=task.potential, rng=rng)
        pay = {"positions": np.asarray(packing.positions), "radii": np.asarray(packing.radii),
               "box": np.asarray(packing.box),
               "meta_json": json.dumps(_jsonable(getattr(packing, "meta", {}) or {}))}
    else:
        pay = {k: existing[k] for k in ("positions", "radii", "box", "meta_json")}
        packing = _rebuild_packing(pay)
    w1 = time.perf_counter()
    net = yielding.contact_network(packing)
    pay.update(z_reached=float(net.z), n_contacts=int(net.n_contacts), n_particles=int(net.n_particles),
               n_rattlers=int(len(net.rattlers)))
    ys = yielding.yield_stress(net)
    f_max = getattr(ys, "f_max", None)
    # YieldStress has one status per end point; report the worse of the two
    # (any status other than OPTIMAL marks the packing as uncertain)
    sts = [getattr(ys, k, None) for k in ("status_min", "status_max")]
    bad = [s_ for s_ in sts if s_ is not None and getattr(s_, "name", s_) != "OPTIMAL"]
    status = bad[0] if bad else getattr(ys, "status", None)
    pay.update(tau_min=float(ys.tau_min), tau_max=float(ys.tau_max),
               f_at_tau_max=None if f_max is None else np.asarray(f_max, dtype=float),
               z_eff_max=float(getattr(ys, "z_eff_max", float("nan"))),
               z_eff_all_max=float(getattr(ys, "z_eff_all_max", float("nan"))),
               n_eff_max=int(getattr(ys, "n_eff_max", -1)),
               zero_in_interval=bool(ys.contains_zero),
               yield_status=str(getattr(status, "name", status) if status is not None else "OPTIMAL"),
               packing_seconds=float(w1 - w0) if existing is None else float(existing.get("packing_seconds", 0.0)),
               yield_seconds=float(time.perf_counter() - w1),
               cpu_seconds=float(time.process_time() - c0))
    return pay


def _observable_classes():
    """The contract's streaming observables, wherever polytope exports them."""
    import importlib

    for modname in ("polytope", "polytope.sampling", "polytope.sampling.observables"):
        try:
            m = importlib.import_module(modname)
        except ImportError:
            continue
        if all(hasattr(m, n) for n in ("LabelHistogram", "LabelMean", "Threshold")):
            return m.LabelHistogram, m.LabelMean, m.Threshold
    raise ImportError("polytope.LabelHistogram / LabelMean / Threshold not found")


def _point_observables(task: SampleTask, x, labels) -> dict:
    """Observables of an ensemble that is a single point ``x`` (tau = tau_m): exact, zero error."""
    import numpy as np

    pay = {}
    nl = task.n_phi_bins
    if "hist" in task.observables:
        edges = force_edges(task.n_f_bins, task.f_hist_max, task.zero_threshold)
        counts = np.zeros((nl, len(edges) - 1))
        for k in range(nl):
            counts[k] = np.histogram(x[labels == k], bins=edges)[0]
        n_per = np.bincount(labels, minlength=nl).astype(float)
        dens = counts / np.maximum(n_per, 1)[:, None] / np.diff(edges)[None, :]
        pay.update(hist_density=dens, hist_density_stderr=np.zeros_like(dens), hist_counts=counts,
                   hist_edges=edges, hist_n_per_label=n_per,
                   hist_overflow=np.array([np.sum(x[labels == k] >= edges[-1]) for k in range(nl)], float),
                   hist_underflow=np.zeros(nl), hist_n_samples=1)
    if "fbar" in task.observables:
        m = np.array([x[labels == k].mean() if np.any(labels == k) else np.nan for k in range(nl)])
        pay.update(fbar_mean=m, fbar_stderr=np.zeros(nl))
    if "zeff" in task.observables:
        for t in zeff_thresholds():
            k = _zeff_key(t)
            pay[k + "mean"] = float(np.count_nonzero(x < t))
            pay[k + "stderr"] = 0.0
    if "snapshot" in task.observables:
        pay.update(snapshot=np.asarray(x, dtype=float))
    return pay


def run_sample_task(task: SampleTask, packing_payload: dict, resume: dict | None = None) -> dict:
    """Sample F_tau of one packing, measuring only ``task.observables`` (plus the moments).

    A first pass (``time_per_task``) that has not converged is continued
    exactly up to the cap (see :func:`_continuation_budget`).  ``resume``, a
    stored first-pass payload that had not converged (with its chain state),
    skips the first pass and continues it.  When a continuation ran, the
    returned dict carries the first pass's own payload under
    ``"first_pass_payload"`` (:func:`execute` stores it separately).

    Returns
    -------
    dict
        L2, L2_stderr, rhat, ess, converged, stopped_by, n_steps, n_samples, dim,
        method, wall_time, cpu_time, max_eq_residual, min_x, warnings, and per
        observable: ``hist_*`` (density, density_stderr, counts, edges, ...),
        ``fbar_mean``/``fbar_stderr`` (n_phi_bins,), ``zeff_below_mean``/``_stderr``
        (forces below threshold per network), ``snapshot`` (n_contacts,); the pass
        history ``passes`` (1 or 2), ``pass1_rhat``, ``pass1_ess``, ``pass1_converged``,
        ``pass1_wall_time`` (s), ``n_steps_total``, ``sampler_wall_time`` and
        ``sampler_cpu_time`` (s, all passes), ``burn_in_cut_short``; the final
        chain state ``state_*`` (see :func:`state_payload`); with a ladder,
        ``ladder_*`` arrays (n_rungs,).  The estimates are those of the last
        pass; ``cpu_time`` is what this call cost.
    """
    import numpy as np
    import polytope
    import polytope.sampling
    import yielding

    w0, c0 = _wall_cpu()
    packing = _rebuild_packing(packing_payload)
    net = yielding.contact_network(packing)
    labels = phi_labels(net.phi, task.n_phi_bins) if task.observables & {"hist", "fbar"} else None
    base = {"tau": float(task.tau), "tau_m": float(task.tau_m), "z_reached": float(net.z),
            "n_contacts": int(net.n_contacts), "n_particles": int(net.n_particles)}
    if task.exact:
        x = packing_payload.get("f_at_tau_max")
        if x is None:
            raise TaskError("the yield-stress result carries no force network at tau_m (f_max)")
        base.update(L2=0.0, L2_stderr=0.0, rhat=1.0, ess=float("inf"), converged=True,
                    stopped_by="exact", n_steps=0, n_samples=0, dim=0, method="exact (LP optimum)",
                    max_eq_residual=0.0, min_x=float(np.min(x)), warnings="",
                    mean=np.asarray(x, float), mean_stderr=np.zeros(len(x)))
        base.update(_point_observables(task, np.asarray(x, float), labels))
        w1, c1 = _wall_cpu()
        base.update(wall_time=w1 - w0, cpu_time=c1 - c0, setup_seconds=w1 - w0)
        return base
    # the exact interval was computed with the packing: passing it saves the
    # two LPs force_space would otherwise solve to decide feasibility
    P = yielding.force_space(net, float(task.tau), interval=(float(packing_payload["tau_min"]),
                                                            float(packing_payload["tau_max"])))
    def make_obs():
        # fresh specifications for every call (each call accumulates its own segment)
        LabelHistogram, LabelMean, _ = _observable_classes()
        obs = []
        if "hist" in task.observables:
            obs.append(LabelHistogram(labels, force_edges(task.n_f_bins, task.f_hist_max,
                                                          task.zero_threshold), name="hist"))
        if "fbar" in task.observables:
            obs.append(LabelMean(labels, name="fbar"))
        if "zeff" in task.observables:
            from analysis.coordination import threshold_observables

            obs.extend(threshold_observables(zeff_thresholds()))
        return tuple(obs)

    setup = time.perf_counter() - w0
    # seeded from the first-pass inputs: the first pass does not depend on the cap
    rng = np.random.default_rng(int(task.first_pass_key[:15], 16))
    sample = getattr(polytope, "sample", None) or polytope.sampling.sample

    def run(**kw):
        # the sampler's warnings (not converged...) are recorded in the result and
        # reported as UNCERTAIN in the report; keep them out of the worker's stderr
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            r = sample(P, chains=task.chains, keep_samples=False, **kw)
        return r, [str(w.message) for w in caught]

    first = dict(method=task.method, n_steps=task.n_steps,
                 time_budget=task.time_budget if task.n_steps is None else None,
                 target_rel_error=task.target_rel_error if task.n_steps is None else None,
                 observables=make_obs(), rng=rng)
    if task.rounding is not None:   # None: the sampler's own default
        first["rounding"] = task.rounding
    if resume is None:
        s0 = time.perf_counter()
        res, caught = run(**first)
        p1 = dict(converged=bool(res.converged), n_steps=int(res.n_steps), rhat=float(res.rhat),
                  ess=float(res.ess), wall=float(time.perf_counter() - s0), cpu=float(res.cpu_time),
                  short_burn=_burn_in_cut_short(res, caught))
        state = res.state
    else:
        res, caught = None, []
        p1 = dict(converged=bool(resume["converged"]), n_steps=int(resume["n_steps"]),
                  rhat=float(resume["rhat"]), ess=float(resume["ess"]),
                  wall=float(resume["sampler_wall_time"]), cpu=float(resume["sampler_cpu_time"]),
                  short_burn=bool(resume.get("burn_in_cut_short", False)))
        state = state_from_payload(resume)
    # a converged first pass whose burn-in the time budget cut short is
    # continued too (the report would flag its warning): the first pass then
    # served as a longer burn-in, and the continued segment has none
    short = p1["short_burn"] and task.continue_short_burn_in
    more = _continuation_budget(task, p1["converged"] and not short, state, p1["n_steps"], p1["wall"])
    first_payload = None
    if more is not None:
        if res is not None:
            # the first pass as it stands, for the cache: a later build with a
            # larger cap continues it instead of sampling again
            first_payload = dict(base)
            _measured(first_payload, task, P, res, caught, rng, [p1], setup)
            first_payload.update(wall_time=float(setup + p1["wall"]), cpu_time=float(p1["cpu"]))
        # exact continuation: same chains, generators, kernel options, rounding
        # map and pilot mean, no new burn-in; the estimate is the new segment's
        res1, caught1 = res, caught
        res, caught = run(method=state.method, state=state, observables=make_obs(), **more)
        passes = [p1, dict(converged=bool(res.converged), n_steps=int(res.n_steps), rhat=float(res.rhat),
                           ess=float(res.ess), wall=float(res.wall_time), cpu=float(res.cpu_time),
                           short_burn=False)]
        if p1["converged"] and not res.converged:
            # continued only for its short burn-in, and the new segment did not
            # reach the convergence test within the cap: the converged first pass stands
            if res1 is None:
                out = dict(resume)
                out.update(wall_time=time.perf_counter() - w0, cpu_time=time.process_time() - c0)
                return out
            res, caught, passes, first_payload = res1, caught1, [p1], None
    elif res is None:
        # a stored first pass that cannot be continued within this cap: it is the result
        out = dict(resume)
        out.update(wall_time=time.perf_counter() - w0, cpu_time=time.process_time() - c0)
        return out
    else:
        passes = [p1]
    _measured(base, task, P, res, caught, rng, passes, setup)
    if task.ladder:
        base.update(_ladder(task, res, run))
    w1, c1 = _wall_cpu()
    base.update(wall_time=w1 - w0, cpu_time=c1 - c0)
    if first_payload is not None:
        base["first_pass_payload"] = first_payload
    return base


def _measured(base: dict, task: SampleTask, P, res, caught, rng, passes: list, setup: float) -> None:
    """Fill ``base`` with the estimates of ``res`` (the last pass) and the pass history."""
    import numpy as np

    base.update(L2=float(res.mean_sq_distance), L2_stderr=float(res.mean_sq_distance_stderr),
                rhat=float(res.rhat), ess=float(res.ess), converged=bool(res.converged),
                stopped_by=str(res.stopped_by), n_steps=int(res.n_steps), n_samples=int(res.n_samples),
                dim=int(res.dim), method=str(res.method), max_eq_residual=float(res.max_eq_residual),
                min_x=float(res.min_x),
                warnings=" | ".join(dict.fromkeys([*map(str, res.warnings), *caught])),
                sampler_wall_time=float(sum(p["wall"] for p in passes)),
                sampler_cpu_time=float(sum(p["cpu"] for p in passes)),
                passes=len(passes), n_steps_total=int(sum(p["n_steps"] for p in passes)),
                pass1_rhat=float(passes[0]["rhat"]), pass1_ess=float(passes[0]["ess"]),
                pass1_converged=bool(passes[0]["converged"]), pass1_wall_time=float(passes[0]["wall"]),
                burn_in_cut_short=bool(passes[-1].get("short_burn", False)),
                setup_seconds=float(setup), mean=np.asarray(res.mean, float),
                mean_stderr=np.asarray(res.mean_stderr, float))
    base.update(state_payload(res.state))
    if "hist" in task.observables:
        h = res.observables["hist"]
        base.update(hist_density=np.asarray(h.density, float), hist_density_stderr=np.asarray(h.density_stderr, float),
                    hist_counts=np.asarray(h.counts, float), hist_edges=np.asarray(h.edges, float),
                    hist_n_per_label=np.asarray(h.n_per_label, float),
                    hist_overflow=np.asarray(h.overflow, float),
                    hist_underflow=np.asarray(h.underflow, float), hist_n_samples=int(h.n_samples))
    if "fbar" in task.observables:
        m = res.observables["fbar"]
        base.update(fbar_mean=np.asarray(m.mean, float), fbar_stderr=np.asarray(m.stderr, float))
    if "zeff" in task.observables:
        from analysis.coordination import threshold_name

        for t in zeff_thresholds():
            th = res.observables[threshold_name(t)]
            base[_zeff_key(t) + "mean"] = float(th.mean)
            base[_zeff_key(t) + "stderr"] = float(th.stderr)
    if "snapshot" in task.observables:
        base.update(snapshot=_snapshot(P, res, rng))


def _burn_in_cut_short(res, caught) -> bool:
    """True if the sampler says the time budget ended this run's burn-in early."""
    if res is None or res.state is None:
        return False
    c = getattr(res, "counters", None) or {}
    if c.get("burn_in_stopped_by") is not None:
        return c.get("burn_in_stopped_by") == "time_budget"
    # older drivers: only the warning text says so
    return any("burn-in" in str(w) and "time budget" in str(w) for w in [*res.warnings, *caught])


def _continuation_budget(task: SampleTask, converged: bool, state, steps_done: int,
                         elapsed: float) -> dict | None:
    """Keyword arguments of the continuation of a first pass that has not converged, or None.

    Seconds mode: the rest of ``task.max_time`` after the first pass's
    ``elapsed`` wall seconds (with the target-error stop); nothing if less
    than a tenth of the first-pass budget is left.  Steps mode (``n_steps``):
    ``max_steps - steps_done`` more steps.
    """
    if converged or state is None:
        return None
    if task.n_steps is not None:
        extra = int(task.max_steps or 0) - int(steps_done)
        return dict(n_steps=extra) if extra >= 1 else None
    left = float(task.max_time or 0.0) - float(elapsed)
    if left < 0.1 * float(task.time_budget):
        return None
    return dict(time_budget=left, target_rel_error=task.target_rel_error)


def _json_default(o):
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")


def state_payload(st) -> dict:
    """Flat, pickle-free form of a sampler ``ChainState`` (empty dict for None).

    Arrays stay arrays (bit-exact in the ``.npz`` cache); generator states and
    kernel options go to JSON (Python ints keep PCG64's 128-bit words exact).
    """
    import numpy as np

    if st is None:
        return {}
    meta = dict(method=st.method, rng_states=list(st.rng_states), bit_generator=st.bit_generator,
                kernel_params=[dict(p) for p in st.kernel_params], thin=int(st.thin),
                block_samples=int(st.block_samples), samples_done=int(st.samples_done), dim=int(st.dim))
    return {"state_json": json.dumps(meta, default=_json_default), "state_x": np.asarray(st.x, float),
            "state_T": None if st.T is None else np.asarray(st.T, float),
            "state_pilot_mean": np.asarray(st.pilot_mean, float)}


def state_from_payload(p: dict):
    """Inverse of :func:`state_payload`: the ``ChainState`` to continue from (None if absent)."""
    import numpy as np
    import polytope

    if p.get("state_json") is None:
        return None
    ChainState = getattr(polytope, "ChainState", None)
    if ChainState is None:
        from polytope.sampling.result import ChainState
    m = json.loads(str(p["state_json"]))

    def ro(a):
        a = np.array(a, dtype=np.float64, copy=True)
        a.setflags(write=False)
        return a
    return ChainState(method=m["method"], x=ro(p["state_x"]), rng_states=tuple(m["rng_states"]),
                      bit_generator=m["bit_generator"], kernel_params=tuple(m["kernel_params"]),
                      T=None if p.get("state_T") is None else ro(p["state_T"]),
                      pilot_mean=ro(p["state_pilot_mean"]), thin=int(m["thin"]),
                      block_samples=int(m["block_samples"]), samples_done=int(m["samples_done"]),
                      dim=int(m["dim"]))


def _ladder(task: SampleTask, res, run) -> dict:
    """Error against run time: continue ``res``'s chains once per rung of ``task.ladder``.

    Each rung runs its whole length (seconds, or kernel steps in steps mode)
    without the target-error stop and is estimated from its own samples only;
    consecutive rungs are nearly independent when a rung is much longer than
    the autocorrelation time.  Returns arrays ``ladder_*`` of shape (n_rungs,).
    """
    import numpy as np

    rows = []
    state = res.state
    for b in (task.ladder_steps if task.n_steps is not None else task.ladder):
        if state is None:      # dim 0: nothing to continue
            break
        kw = dict(n_steps=int(b)) if task.n_steps is not None else dict(time_budget=float(b))
        r, _ = run(method=res.method, state=state, **kw)
        rows.append((float(b), r.cpu_time, r.wall_time, r.mean_sq_distance, r.mean_sq_distance_stderr,
                     r.rhat, r.ess, float(r.converged), r.n_samples, r.n_steps))
        state = r.state
    cols = ("budget", "cpu_time", "wall_time", "L2", "L2_stderr", "rhat", "ess", "converged",
            "n_samples", "n_steps")
    arr = np.array(rows, dtype=float).reshape(len(rows), len(cols))
    return {f"ladder_{c}": arr[:, k].copy() for k, c in enumerate(cols)}


def _snapshot(P, res, rng):
    """One sampled force network (n,), not the mean: the final point of chain 0."""
    import numpy as np

    if res.state is None:  # dim == 0: the single point is the mean
        return np.asarray(res.mean, dtype=float)
    return np.asarray(res.state.x[0], dtype=float)


def finite_or_none(x):
    """``float(x)`` if finite, else None (the report never prints nan)."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None
