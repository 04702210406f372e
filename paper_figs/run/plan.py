"""Planning: the figures' needs, the task specifications, their union and de-duplication.

A figure declares *needs*: (z, tau, observables) triples, tau either absolute or
a fraction of the packing's exact tau_m.  Planning has two phases because a
fraction of tau_m is only known once the packing exists:

1. :class:`PackingTask` per (N, z, seed, potential): generate the packing, its
   contact network and its exact yield interval (LP).
2. :class:`SampleTask` per (packing, tau, replicate, budget): one ensemble of
   F_tau, carrying the *union* of the observables every figure asked for at
   that point (:mod:`paper_figs.run.observables`), so two figures that draw the
   same ensemble share one run.

Nothing here solves or samples: :mod:`paper_figs.run.execute` runs the tasks and
:mod:`paper_figs.run.workers` is what one task does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import ConfigError
from .observables import NAMES as OBSERVABLES
from .observables import zeff_thresholds

__all__ = ["OBSERVABLES", "Tau", "Need", "PackingTask", "SampleTask", "resolve", "plan_packings",
           "plan_spread_packings", "plan_samples", "on_packings"]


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

    Built complete: the fields are validated, never converted (use
    :meth:`of` to build one from loose values).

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
    seed : int or None
        Seed of the packing to sample (same N, z and potential); None: the
        build's own packing (``config.seed``).  See :func:`on_packings`.
    """

    z: float
    tau: Tau
    observables: frozenset = frozenset()
    replicate: int = 0
    budget: float = 1.0
    stop_at_target: bool = True
    ladder: tuple = ()
    seed: int | None = None

    def __post_init__(self):
        if not isinstance(self.observables, frozenset):
            raise ConfigError(f"observables must be a frozenset, got {self.observables!r}")
        bad = self.observables - set(OBSERVABLES)
        if bad:
            raise ConfigError(f"unknown observables {sorted(bad)}; known: {OBSERVABLES}")
        if not isinstance(self.ladder, tuple) or any(
                not (isinstance(b, float) and math.isfinite(b) and b > 0) for b in self.ladder):
            raise ConfigError(f"ladder fractions must be floats > 0, got ladder={self.ladder!r}")
        if self.seed is not None and not (isinstance(self.seed, int) and not isinstance(self.seed, bool)
                                          and self.seed >= 0):
            raise ConfigError(f"seed must be None or an int >= 0, got seed={self.seed!r}")

    @classmethod
    def of(cls, z, tau: Tau, observables=(), *, replicate: int = 0, budget: float = 1.0,
           stop_at_target: bool = True, ladder=(), seed=None) -> "Need":
        """A :class:`Need` from loose values (any iterable of names, ladder of numbers)."""
        return cls(float(z), tau, frozenset(observables), int(replicate), float(budget),
                   bool(stop_at_target), tuple(float(b) for b in ladder), None if seed is None else int(seed))

    def packing_seed(self, config) -> int:
        """The seed of the packing this need samples: ``seed``, or ``config.seed`` when None."""
        return int(config.seed) if self.seed is None else int(self.seed)


def on_packings(config, needs) -> list:
    """``needs`` on each of the ``config.sample_packings`` packings per z.

    The needs themselves (the build's own packing) come first, then a copy of
    each on every further packing of :meth:`RunConfig.sample_seeds`.  With one
    packing per z the list is ``needs`` unchanged, so its tasks and cache keys
    are those of a build that knows nothing of several packings.

    Parameters
    ----------
    config : RunConfig
    needs : sequence of Need
        Needs on the build's own packing (``seed`` None).

    Returns
    -------
    list of Need

    Examples
    --------
    >>> from paper_figs.run.config import tiny_config
    >>> c = tiny_config(sample_packings=2)
    >>> out = on_packings(c, [Need(5.0, Tau.frac(0.5))])
    >>> [n.seed for n in out] == [None, c.sample_seeds()[1]]
    True
    """
    import dataclasses

    needs = list(needs)
    return needs + [dataclasses.replace(n, seed=int(s)) for s in config.sample_seeds()[1:] for n in needs]


def _key(inputs: dict) -> str:
    """Content key of a task's inputs (:func:`paper_figs.run.cache.task_key`; imported when asked,
    since the cache imports numpy)."""
    from .cache import task_key

    return task_key(inputs)


class PackingBoundTask:
    """Base of a figure's own task on one packing of the build (``own_tasks``, see
    :func:`paper_figs.cli.build`).

    A subclass is a frozen dataclass with a field ``packing`` (:class:`PackingTask`)
    and defines ``inputs()``, ``label()`` and ``run(packing_payload) -> dict``; this
    base gives its content key, the key of the packing whose payload ``run``
    receives, and a neutral cost hint.
    """

    @property
    def packing_key(self) -> str:
        return self.packing.key

    @property
    def key(self) -> str:
        return _key(self.inputs())

    def cost_hint(self) -> float:
        return 1.0


@dataclass(frozen=True)
class PackingTask:
    """Inputs of one packing, its contact network and its yield interval."""

    N: int
    z: float
    seed: int
    potential: str = "wca"

    kind = "packing"
    resumable = False

    @classmethod
    def of(cls, config, z, *, seed=None) -> "PackingTask":
        """The packing of ``config`` (its N and potential) at target ``z``, with ``config.seed``
        or ``seed``."""
        return cls(int(config.N), float(z), int(config.seed if seed is None else seed), config.potential)

    def inputs(self) -> dict:
        return {"kind": "packing", "N": int(self.N), "z": float(self.z), "seed": int(self.seed),
                "potential": self.potential}

    @property
    def key(self) -> str:
        return _key(self.inputs())

    def rng_seed(self) -> list:
        # N and z enter the seed so that packings at different z are independent
        return [int(self.seed), int(self.N), int(round(float(self.z) * 1000))]

    def label(self) -> str:
        return f"packing N={self.N} z={self.z:g} seed={self.seed}"


@dataclass(frozen=True)
class SampleTask:
    """Inputs of one ensemble of F_tau (everything its result depends on but the observables).

    ``endpoint`` marks tau at an end point of the packing's yield interval:
    :func:`yielding.force_space` then returns the optimal face of the yield
    LP, which is sampled like any force space (a single network when the
    face is a vertex).
    """

    packing: PackingTask
    tau: float
    tau_m: float
    endpoint: bool
    observables: frozenset
    time_budget: float
    replicate: int
    method: str
    chains: int
    target_rel_error: float | None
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
    #: chains run as this many threads by the sampler (not an input: the result
    #: is the same for any number; large ensembles share one projector this way)
    jobs: int = 1
    kind = "sample"

    def inputs(self) -> dict:
        # The observables are the cache *tag*, not part of the key, so that a
        # stored superset of observables satisfies a smaller request; the
        # binning therefore enters every key (it cannot depend on the tag).
        # The continuation cap, the rounding and the ladder change the final
        # result, so they are inputs (a stored result is never reused for a
        # different budget).
        d = {"kind": "sample", "packing": self.packing.inputs(), "tau": float(self.tau),
             "replicate": int(self.replicate), "n_phi_bins": int(self.n_phi_bins),
             "n_f_bins": int(self.n_f_bins), "f_hist_max": float(self.f_hist_max),
             "zero_threshold": float(self.zero_threshold), "zeff_thresholds": list(zeff_thresholds()),
             "time_budget": float(self.time_budget), "method": self.method, "chains": int(self.chains),
             "target_rel_error": None if self.target_rel_error is None else float(self.target_rel_error),
             "max_time": None if self.max_time is None else float(self.max_time),
             "rounding": self.rounding, "ladder": [float(b) for b in self.ladder],
             "continue_short_burn_in": bool(self.continue_short_burn_in)}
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
        return _key(self.first_pass_inputs())

    @property
    def sampler_seed(self) -> int:
        """Seed of the sampler's generator: from the first-pass inputs (not the cap)."""
        from .cache import input_seed

        return input_seed(self.first_pass_inputs())

    @property
    def resumable(self) -> bool:
        """True for an ensemble without a ladder (its first pass is cached on its own)."""
        return not self.ladder

    def cost_hint(self) -> float:
        """Rough relative cost (for scheduling the longest tasks first).

        Mixing slows down toward tau_m (thin slivers) and the dimension grows
        with z; a ladder runs its rungs after the ensemble itself.  The
        optimal face at an end point is low-dimensional: cheap.
        """
        frac = 0.0 if self.endpoint or not self.tau_m > 0 else float(self.tau) / float(self.tau_m)
        c = (float(self.packing.z) - 3.5) / max(1.0 - frac, 0.03)
        if self.ladder:
            c += 2.0 * sum(self.ladder) / max(float(self.time_budget), 1e-9)
        return c

    @property
    def key(self) -> str:
        return _key(self.inputs())

    @property
    def point(self) -> tuple:
        """(z, tau, replicate, time_budget, endpoint, stops at target, ladder, packing seed): the
        ensemble's identity."""
        return (float(self.packing.z), float(self.tau), int(self.replicate), float(self.time_budget),
                bool(self.endpoint), self.target_rel_error is not None, tuple(self.ladder),
                int(self.packing.seed))

    def label(self) -> str:
        s = f"z={self.packing.z:g} tau={self.tau:.4g}"
        if self.endpoint:
            s += " (tau_m: optimal face)"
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
    endpoint : bool
        True at tau = tau_m: F_tau is the optimal face of the yield LP.
    note : str
        Non-empty when an absolute tau had to be capped below tau_m.

    Examples
    --------
    >>> resolve(Tau.frac(1.0), 0.5, 0.97)
    (0.5, True, '')
    >>> resolve(Tau.abs(0.6), 0.5, 0.97)[:2]
    (0.485, False)
    """
    if tau.relative:
        if tau.value >= 1.0:
            return float(tau_m), True, ""
        return float(tau.value * tau_m), False, ""
    if tau.value >= cap * tau_m:
        return float(cap * tau_m), False, (f"tau = {tau.value:g} is not below {cap:g} tau_m = "
                                           f"{cap * tau_m:.4g}: capped to {cap:g} tau_m")
    return float(tau.value), False, ""


def _known_z(config, zs, what: str) -> list:
    """``zs`` as sorted distinct floats, each one of ``config.z_values``."""
    known = {float(z) for z in config.z_values}
    out = sorted({float(z) for z in zs})
    for z in out:
        if z not in known:
            raise ConfigError(f"{what} z = {z:g}, which is not in z_values = {config.z_values}")
    return out


def plan_packings(config, needs: list) -> list:
    """The distinct packings a list of needs draws on: the build's own packing of each z, in z
    order, then those of other seeds (:attr:`Need.seed`) in (z, seed) order."""
    zs = _known_z(config, [n.z for n in needs], "a figure needs")
    others = sorted({(float(n.z), n.packing_seed(config)) for n in needs} - {(z, int(config.seed)) for z in zs})
    return [PackingTask.of(config, z) for z in zs] + [PackingTask.of(config, z, seed=s) for z, s in others]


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
    zs = _known_z(config, config.z_values if z_values is None else z_values, "spread packings at")
    seeds = config.spread_seeds()
    return [PackingTask.of(config, z, seed=s) for z in zs for s in seeds]


def _points(config, needs: list, tau_m: dict) -> tuple[dict, dict, list]:
    """Each need's task point, the union of observables per point, and the capping notes."""
    by_point: dict = {}
    index = {}
    notes = []
    for need in needs:
        seed = need.packing_seed(config)
        t, endpoint, note = resolve(need.tau, _tau_m_of(config, tau_m, need.z, seed), config.tau_cap)
        if note:
            notes.append(f"z = {need.z:g}{'' if seed == config.seed else f', seed {seed}'}: {note}")
        budget = float(config.time_per_task * need.budget)
        # tau values are rounded to 12 digits so that 0.5 * tau_m computed twice is one
        # point; an end point keeps tau_m exactly (force_space recognises it by equality)
        lad = tuple(round(float(config.time_per_task * b), 9) for b in need.ladder)
        point = (float(need.z), t if endpoint else round(t, 12), int(need.replicate), round(budget, 9),
                 endpoint, bool(need.stop_at_target), lad, seed)
        index[need] = point
        by_point[point] = by_point.get(point, frozenset()) | need.observables
    return by_point, index, notes


def _tau_m_of(config, tau_m: dict, z, seed: int) -> float:
    """The exact tau_m of the packing (z, seed): ``tau_m[(z, seed)]``, or ``tau_m[z]`` for the
    build's own packing."""
    z = float(z)
    if (z, seed) in tau_m:
        return float(tau_m[(z, seed)])
    if seed == int(config.seed) and z in tau_m:
        return float(tau_m[z])
    raise ConfigError(f"no tau_m given for the packing at z = {z:g}, seed {seed}")


def rounding_for(config, tau: float, tau_m: float, endpoint: bool) -> str | None:
    """The sampler's rounding of the ensemble at ``tau``: ``config.rounding`` if set, else the
    near-yield rounding from ``near_yield_from * tau_m`` on (not at the end point itself).

    >>> from paper_figs.run.config import default_config
    >>> c = default_config()
    >>> rounding_for(c, 0.2, 1.0, False), rounding_for(c, 0.99, 1.0, False), rounding_for(c, 1.0, 1.0, True)
    (None, 'dikin', None)
    """
    if config.rounding is not None:
        return config.rounding
    # the planner's tau is frac * tau_m: compare with a margin for its rounding
    if endpoint or not tau_m > 0 or abs(tau) < (config.near_yield_from - 1e-9) * tau_m:
        return None
    return config.near_yield_rounding


def plan_samples(config, needs: list, tau_m: dict) -> tuple[list, dict, list]:
    """Union and de-duplication of the needs into sample tasks.

    Parameters
    ----------
    config : RunConfig
    needs : list of Need
    tau_m : dict
        Exact tau_m (LP) of each packing: ``z -> tau_m`` for the build's own
        packing, ``(z, seed) -> tau_m`` for any (needs with :attr:`Need.seed`).

    Returns
    -------
    tasks : list of SampleTask
        One per distinct (packing, tau, replicate, budget) with the union of observables.
    index : dict Need -> tuple
        The task point each need maps to (look results up with it).
    notes : list of str
        Capping notes.
    """
    by_point, index, notes = _points(config, needs, tau_m)
    pk = {(p.z, p.seed): p for p in plan_packings(config, needs)}
    ratio = float(config.max_time_per_task) / float(config.time_per_task)

    def in_steps(seconds: float) -> int:
        # deterministic mode: budgets in kernel steps, same ratios as the seconds
        return max(1, int(round(config.n_steps * seconds / config.time_per_task)))

    tasks = []
    for (z, t, rep, budget, endpoint, target, lad, seed), obs in sorted(by_point.items()):
        steps = None if config.n_steps is None else in_steps(budget)
        lad_steps = () if steps is None else tuple(in_steps(b) for b in lad)
        tm = _tau_m_of(config, tau_m, z, seed)
        tasks.append(SampleTask(
            packing=pk[(z, seed)], tau=t, tau_m=tm, endpoint=endpoint, observables=obs,
            time_budget=budget, replicate=rep, method=config.method, chains=int(config.chains),
            target_rel_error=float(config.target_rel_error) if target else None,
            n_phi_bins=int(config.n_phi_bins), n_f_bins=int(config.n_f_bins),
            f_hist_max=float(config.f_hist_max), zero_threshold=float(config.zero_threshold),
            n_steps=steps, max_time=float(budget * ratio),
            max_steps=None if steps is None else int(round(steps * ratio)),
            rounding=rounding_for(config, t, tm, endpoint), ladder=lad, ladder_steps=lad_steps,
            continue_short_burn_in=bool(config.continue_short_burn_in)))
    return tasks, index, notes
