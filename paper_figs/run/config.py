"""Run configurations of ``python -m paper_figs``: the paper's scale, ``--quick``, and tiny.

A :class:`RunConfig` fixes every number a build depends on (system size, the
z values, the tau grids, the sampler settings, the histogram binning).  The
figure modules read it to declare what they need; the planning layer turns
those needs into content-keyed tasks, so two builds with equal configurations
share their cache entries.

Each task's first pass gets ``time_per_task`` seconds and stops earlier at
``target_rel_error`` once converged; a first pass that has not converged is
continued exactly up to ``max_time_per_task`` seconds in all.  The tasks are
submitted longest first (``cost_hint``), so a long task does not run alone at
the end.  At tau = tau_m the force space is the optimal face of the yield LP
(usually a single network, where L = 0 exactly; sampled when it is not a
point).  Figs. 1 and 4 also ask for ``spread_packings`` extra packings per z
for the packing-to-packing spread of the exact tau_m: LP only, no sampling.
The ensembles of Figs. 1(a), 3 and 4(a) are sampled on ``sample_packings``
packings per z, the build's own and the first of those extra ones, and drawn
as packing means.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

__all__ = ["RunConfig", "default_config", "quick_config", "tiny_config", "TAU_FRACTIONS",
           "SPREAD_SEED_TAG"]

#: Salt of the seeds of the extra packings (:meth:`RunConfig.spread_seeds`); any fixed
#: constant will do (this one is the paper's page number), it only separates their stream.
SPREAD_SEED_TAG = 98001

#: Default tau grid, as fractions of the exact (LP) tau_m of each packing.
TAU_FRACTIONS = (0.0, 0.2, 0.4, 0.6, 0.8, 0.9, 0.95, 1.0)


@dataclass(frozen=True)
class RunConfig:
    """Every parameter of one build of the paper's figures.

    Parameters
    ----------
    name : str
        ``"paper"``, ``"quick"`` or ``"tiny"`` (printed in the report).
    N : int
        Number of disks per packing.
    z_values : tuple of float
        Target coordination numbers (after rattler removal) of the packings.
    seed : int
        Master seed: packing seeds and sampler seeds are derived from it and
        from the task's content, so a task's random stream does not depend on
        which other tasks run.
    potential : str
        Pair potential of the packings (``"wca"`` as in the paper).
    tau_fractions : tuple of float
        tau grid of Figs. 1a, 4a and 4e as fractions of the exact tau_m.
    tau_cap : float
        An absolute tau at or above ``tau_cap * tau_m`` is replaced by
        ``tau_cap * tau_m`` (and the report says so): F_tau is empty beyond
        tau_m.
    time_per_task : float
        Sampling budget of a task's first pass, seconds (passed as
        ``time_budget``).  Most tasks stop earlier at ``target_rel_error``.
    max_time_per_task : float
        Total sampling cap per task, seconds (first pass included).  A task
        whose first pass has not converged is *continued* exactly
        (``sample(P, state=res.state, ...)``: same chains, no new burn-in) for
        up to ``max_time_per_task - elapsed`` more seconds, stopping at
        ``target_rel_error`` once converged.  The continued segment's samples
        carry the estimate; the first pass serves as its burn-in (the
        sampler's ChainState carries positions, generators and kernel
        options, not the accumulated moments, and samples of a run that had
        not converged are the ones to discard).  Equal to ``time_per_task``:
        no continuation.  With ``n_steps`` the cap is the same multiple of
        ``n_steps``.
    continue_short_burn_in : bool
        Also continue a *converged* first pass whose burn-in the time budget
        cut short (the sampler warns, and the report would flag the run as
        UNCERTAIN): the first pass then serves as a longer burn-in and the
        continued segment has none.  If that segment does not converge within
        the cap, the converged first pass stands.
    rounding : str or None
        Passed to ``sample(rounding=...)`` on a task's first pass, for every
        ensemble; None (the default) leaves the choice to ``near_yield_*``.
    near_yield_rounding : str or None
        With ``rounding`` None: the rounding of the ensembles at
        ``tau >= near_yield_from * tau_m`` (not at tau_m itself, where the
        force space is the optimal face): ``"dikin"``, the Dikin ellipsoid at
        the analytic centre, which follows the slab that F_tau becomes near
        yield; None: the sampler's default there too.
    near_yield_from : float
        tau / tau_m from which ``near_yield_rounding`` applies (0.5: at N =
        1024 the Dikin rounding's effective samples per CPU-second match or
        beat the default walk's from 0.5 tau_m on, by 3-5x at 0.9 and by
        30-700x at 0.99-0.999, where the default does not converge;
        benchmarks/near_yield.md).
    target_rel_error : float
        Relative standard error of L^2 (``mean_sq_distance``) at which the
        sampler may stop before its time budget.
    chains : int
        Independent chains per task (R-hat needs at least 2).
    method : str
        Sampler method (``"auto"``: billiard for dim > 50, else CHR).
    n_phi_bins : int
        Contact-angle bins over [0, pi).
    n_f_bins : int
        Force bins over [0, f_hist_max) above the near-zero bin.
    f_hist_max : float
        Upper edge of the force histograms (in units of the mean force).
    zero_threshold : float
        Forces below it count as broken contacts in the histograms: their
        near-zero bin (units of the mean force, which is 1 by the stress
        normalisation).  z_eff has its own thresholds,
        :data:`analysis.coordination.DEFAULT_THRESHOLDS`.
    n_steps : int or None
        If set, every ensemble runs exactly this many kernel steps per chain
        (times its budget fraction) instead of a wall-time budget: a
        deterministic build, independent of the machine's load (tests).
    spread_packings : int
        Extra packings per z (same N, z, potential; seeds from
        :meth:`spread_seeds`) whose exact yield interval (LP only, no
        sampling) gives the packing-to-packing spread of tau_m in Fig. 4(d)
        and the table ``tau_m_spread``.  0 disables them (Fig. 4 as drawn
        from one packing per z).  Figs. 1 and 4 ask for them.
    sample_packings : int
        K_s: the packings per z on which the ensembles of Figs. 1(a), 3 and
        4(a) are sampled: the build's own packing (``seed``) first, then the
        first ``K_s - 1`` extra packings of :meth:`spread_seeds` (the same
        packings as the tau_m spread, so none is generated twice).  Between 1
        and ``1 + spread_packings``; 4 by default and in ``--quick`` (1 in the
        test preset).  Those figures draw the packing mean with its
        two-level error; with 1 they draw the one packing, with its sampling
        errors, and its packing spread is not measured.
    single_packing : bool
        Draw the curves of the build's own packing in Figs. 1(a), 3 and 4(a)
        even when ``sample_packings > 1`` (the per-packing and mean tables are
        written either way).  Drawing only: no task depends on it.
    """

    name: str = "paper"
    N: int = 1024
    z_values: tuple = (4.25, 4.5, 5.0, 5.5, 6.0)
    seed: int = 0
    potential: str = "wca"
    tau_fractions: tuple = TAU_FRACTIONS
    tau_cap: float = 0.97
    time_per_task: float = 90.0
    max_time_per_task: float = 300.0
    continue_short_burn_in: bool = True
    rounding: str | None = None
    near_yield_rounding: str | None = "dikin"
    near_yield_from: float = 0.5
    target_rel_error: float = 0.01
    chains: int = 4
    method: str = "auto"
    n_phi_bins: int = 16
    n_f_bins: int = 40
    f_hist_max: float = 4.0
    zero_threshold: float = 1e-3
    n_steps: int | None = None
    spread_packings: int = 8
    sample_packings: int = 4
    single_packing: bool = False

    def __post_init__(self):
        from polytope.validation import check_scalar

        from ..errors import ConfigError

        def integer(name, value, lo):
            check_scalar(name, value, kind="int", integral_float=True, lo=lo, error=ConfigError)

        def real(name, value, **bounds):
            check_scalar(name, value, error=ConfigError, **bounds)

        integer("N", self.N, 8)
        integer("chains", self.chains, 1)
        integer("seed", self.seed, 0)
        integer("spread_packings", self.spread_packings, 0)
        integer("sample_packings", self.sample_packings, 1)
        if self.sample_packings > 1 + self.spread_packings:
            raise ConfigError(f"sample_packings = {self.sample_packings} needs as many packings per z, "
                              f"but there are only 1 + spread_packings = {1 + self.spread_packings}: "
                              f"raise spread_packings to at least {self.sample_packings - 1}")
        if not self.z_values:
            raise ConfigError("z_values must not be empty")
        for z in self.z_values:
            real("z_values entries", z, lo=4.0, hi=7.0, lo_open=True)
        for t in self.tau_fractions:
            real("tau_fractions entries", t, lo=0.0, hi=1.0)
        if not isinstance(self.single_packing, bool):
            raise ConfigError(f"single_packing must be True or False, got single_packing={self.single_packing!r}")
        real("time_per_task", self.time_per_task, lo=0.0, lo_open=True,
             message="{name} must be > 0 seconds; got {value!r}")
        real("max_time_per_task", self.max_time_per_task, lo=self.time_per_task,
             message=f"{{name}} must be >= time_per_task = {self.time_per_task:g} seconds; got {{value!r}}")
        if self.rounding is not None and not isinstance(self.rounding, str):
            raise ConfigError(f"rounding must be None or a string naming a sampler rounding "
                              f"(e.g. 'pilot'), got rounding={self.rounding!r}")
        if self.near_yield_rounding is not None and not isinstance(self.near_yield_rounding, str):
            raise ConfigError(f"near_yield_rounding must be None or a string naming a sampler rounding "
                              f"(e.g. 'dikin'), got near_yield_rounding={self.near_yield_rounding!r}")
        real("near_yield_from", self.near_yield_from, lo=0.0, hi=1.0)
        real("target_rel_error", self.target_rel_error, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
        real("tau_cap", self.tau_cap, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
        integer("n_phi_bins", self.n_phi_bins, 1)
        integer("n_f_bins", self.n_f_bins, 1)
        real("f_hist_max", self.f_hist_max, lo=0.0, lo_open=True)
        real("zero_threshold", self.zero_threshold, lo=0.0, hi=self.f_hist_max / self.n_f_bins,
             lo_open=True, hi_open=True,
             message=f"{{name}} must be > 0 and < f_hist_max / n_f_bins = {self.f_hist_max / self.n_f_bins:g}; "
                     f"got {{value!r}}")

    def replace(self, **changes) -> "RunConfig":
        """Return a copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def spread_seeds(self) -> tuple:
        """Seeds of the ``spread_packings`` extra packings per z (Fig. 4d spread).

        Derived from the master seed: entry k is the first 32-bit word of
        ``numpy.random.SeedSequence([seed, SPREAD_SEED_TAG, k])``, so the first
        K seeds do not depend on how many are asked for (a build with more
        packings reuses the cached ones) and they are unrelated to the small
        integers used as master seeds.  A derived seed equal to the master
        seed or to an earlier one is skipped, so the extra packings never
        coincide with the main packing nor with each other.

        Returns
        -------
        tuple of int
            ``spread_packings`` distinct seeds in [0, 2**32), none equal to ``seed``.
        """
        import numpy as np

        out: list = []
        k = 0
        while len(out) < int(self.spread_packings):
            s = int(np.random.SeedSequence([int(self.seed), SPREAD_SEED_TAG, k]).generate_state(1)[0])
            k += 1
            if s != int(self.seed) and s not in out:
                out.append(s)
        return tuple(out)

    def sample_seeds(self) -> tuple:
        """Seeds of the ``sample_packings`` packings per z the figures' ensembles are sampled on.

        The build's own ``seed`` first (so that a build with one packing is the
        build of one packing, with the same tasks and cache entries), then the
        first ``sample_packings - 1`` seeds of :meth:`spread_seeds`, whose
        packings the tau_m spread already uses.

        Returns
        -------
        tuple of int
            ``sample_packings`` distinct seeds.

        Examples
        --------
        >>> c = default_config(sample_packings=3)
        >>> c.sample_seeds() == (c.seed,) + c.spread_seeds()[:2]
        True
        """
        return (int(self.seed),) + self.spread_seeds()[:int(self.sample_packings) - 1]

    def as_dict(self) -> dict:
        """Plain dict of the configuration (for the report)."""
        return dataclasses.asdict(self)


def default_config(**changes) -> RunConfig:
    """The paper's scale: N = 1024, z in {4.25, 4.5, 5, 5.5, 6}, 8 tau per z, and 8
    extra packings per z for the packing-to-packing spread of tau_m (Fig. 4d)."""
    return RunConfig(**changes)


def quick_config(**changes) -> RunConfig:
    """``--quick``: N = 256, fewer tau values, short budgets, 3 extra packings per z
    for the tau_m spread."""
    base = dict(
        name="quick", N=256, z_values=(4.5, 5.0, 5.5, 6.0),
        tau_fractions=(0.0, 0.5, 0.8, 0.95, 1.0),
        time_per_task=4.0, max_time_per_task=12.0, chains=4, n_phi_bins=10, n_f_bins=30,
        spread_packings=3,
    )
    base.update(changes)
    return RunConfig(**base)


def tiny_config(**changes) -> RunConfig:
    """A very small build for the test suite (N = 64, sub-second budgets)."""
    base = dict(
        name="tiny", N=64, z_values=(5.0, 6.0),
        tau_fractions=(0.0, 0.5, 1.0),
        time_per_task=0.6, max_time_per_task=1.2, n_steps=6000, method="billiard", target_rel_error=0.05, chains=2, n_phi_bins=6, n_f_bins=10,
        spread_packings=2, sample_packings=1,
    )
    base.update(changes)
    return RunConfig(**base)
