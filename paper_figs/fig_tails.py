r"""The tail of the force distribution, P(f) down to 1e-30, by windowed sampling.

The force network ensemble predicts a distribution of contact forces that
decays faster than exponentially, ``P(f) ~ exp(-c f^a)`` with ``a`` close to 2
in 2D (van Eerd, Ellenbroek, van Hecke, Snoeijer & Vlugt, Phys. Rev. E 75,
060302 (2007), doi:10.1103/PhysRevE.75.060302).  A direct histogram of F_tau
ends near f = 3-5; windows on single contact forces
(:func:`polytope.sampling.windowed.windowed_marginal`) go down to the floor.

(a) ``P(f)`` at ``tau = 0`` for each N of the settings, windowed (points with
    errors) over the direct histogram of all contacts (grey), with the fits of
    ``ln P = k - c f^a`` (solid) and ``ln P = k - c (f - f_0)^2`` (dotted) over
    ``f >= 2``;
(b) under shear (``tau = tau_m / 2``) ``P_phi(f)`` of the contacts within
    ``pi/16`` of the major axis ``phi = pi/4`` (the compressive principal
    direction of ``sigma_xy > 0``) and of the minor axis ``3 pi/4``, in units
    of each axis's mean force ``fbar(phi)``;
(c-e) the local exponent ``a(f) = d ln(-ln P) / d ln f`` at ``tau = 0``
    against f, against the depth ``log10 P`` and against ``f / f_max(N)``
    (with the normalisation-free ``a_free``),
    ``f_max(N)`` the largest LP maximum of a contact force on the force
    space (the finite-N cutoff: no contact force exceeds it);
(f) the local exponent on the two axes against ``f / fbar(phi)``.

A case (N, tau, axis) runs as ``parts`` tasks (``TailTask``).  Every part
samples F_tau twice with fixed seeds, so all parts see the same samples: the
*census* (a histogram of all the case's contacts, and each contact's mean
and spread, from which :func:`analysis.tails.design_tail` draws the
contacts to measure and their depths) and the *direct sample* (window 0 of
every contact's windows, kept samples).  The census is independent of the
windows, so the check of the windowed P(f) against it is a check between
independent estimates.  Each part then runs the windows of its share of the
drawn contacts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import ClassVar

from analysis.errors import InvalidInputError
from analysis.tails import check_levels

from .errors import ConfigError
from .run.figure import FigureResult, FigureSettings
from .run.plan import PackingBoundTask, PackingTask

NAME = "tails"
TITLE = "Tail of the force distribution P(f) by windowed sampling"
FIGSIZE = (14, 8.6)

#: half-width of the angle bins of the major and minor axes (part of what the axes are: a task's
#: key does not carry it)
AXIS_HALF_WIDTH = math.pi / 16
AXES = {"all": None, "major": math.pi / 4, "minor": 3 * math.pi / 4}


@dataclass(frozen=True)
class Settings(FigureSettings):
    """What the tail figure computes: "paper" (N = 256 and 1024 to 1e-30; with ``Ns=256,1024,4096`` also
    N = 4096 to ``large_floor``, see benchmarks/tails.md for its cost), "quick" (N = 256 to 1e-10), "tiny"
    (N = 64 to 1e-5, few windows).

    Every field but those of ``COMPUTE_ONLY`` enters every task's key
    (:meth:`inputs`); ``z`` enters it through the packing.

    Attributes
    ----------
    Ns : tuple of int
        Sizes of panel (a), at tau = 0.
    shear_N : int
        Size of panel (b), at ``tau = shear_fraction * tau_m``.
    floor : float
        Lowest P(f) followed.
    levels : tuple of (float or None, int)
        Per depth level of the design, the lowest P it covers (None: the
        floor) and its number of draws (:func:`analysis.tails.design_tail`).
    defensive, eta
        The design's uniform share and the neglected share of P per contact.
    n_samples, window_burn_in, census_samples, direct_samples, chains
        Billiard samples per window and chain, burn-in of a window started
        from the previous window's draws, the census sample and the direct
        sample (window 0, all kept) per chain, and the chains.
    overlap, df, max_windows
        Overlap of neighbouring windows, bin width of f (units of the mean
        force) and the most windows per contact.
    parts : int
        Tasks per case (N, tau, axis).
    z : float
        Target z of the packings.
    census_rel : float
        The census stands for P(f) where its relative error is at most this.
    check_census_rel : float
        The overlap check compares where the census error is at most this.
    f_fit : float
        The fit of ``ln P = k - c f^a`` starts at ``f = f_fit``.
    max_abs_z : float
        A windowed P(f) departing from the census by more sigma is reported.
    large_N, large_floor : int, float
        Sizes ``N >= large_N`` (0: none) stop at ``large_floor`` instead of
        ``floor``: the levels above it are kept, the first at or below it
        becomes the last (:meth:`for_N`).
    lp_all_N, lp_top, lp_random, reach
        The design knows each candidate contact's LP maximum force: every
        contact's at ``N <= lp_all_N``, beyond only those of the ``lp_top``
        contacts the Gaussian proxy ranks highest and ``lp_random`` drawn
        uniformly from the rest (:func:`analysis.tails.lp_candidates`);
        ``reach`` is the share of each level given to the contacts that can
        reach it (:func:`analysis.tails.design_tail`).
    window : int
        Bins of each local fit of the local exponent
        (:func:`analysis.tails.local_exponent`).
    """

    PRESETS: ClassVar[dict] = {
        "quick": {"Ns": (256,), "shear_N": 256, "floor": 1e-10, "levels": ((1e-5, 8), (None, 6))},
        "tiny": {"Ns": (64,), "shear_N": 64, "floor": 1e-5, "levels": ((1e-3, 4), (None, 2)), "n_samples": 150,
                 "window_burn_in": 20, "census_samples": 600, "direct_samples": 300, "chains": 2, "df": 0.25,
                 "max_windows": 8},
    }
    #: fields that the tasks do not read (the figure's planning and compute): a case's task keeps its key when
    #: sizes are added or removed
    COMPUTE_ONLY: ClassVar[tuple] = ("Ns", "shear_N", "z", "census_rel", "check_census_rel", "f_fit", "max_abs_z",
                                     "window")
    Ns: tuple[int, ...] = (256, 1024)
    shear_N: int = 256
    floor: float = 1e-30
    levels: tuple = ((1e-5, 8), (1e-14, 4), (None, 3))
    defensive: float = 0.2
    eta: float = 0.01
    n_samples: int = 300
    window_burn_in: int = 40
    census_samples: int = 1500
    direct_samples: int = 600
    chains: int = 4
    overlap: float = 0.1
    df: float = 0.1
    max_windows: int = 60
    shear_fraction: float = 0.5
    parts: int = 2
    z: float = 5.0
    census_rel: float = 0.1
    check_census_rel: float = 0.3
    f_fit: float = 2.0
    max_abs_z: float = 5.0
    large_N: int = 4096
    large_floor: float = 1e-14
    lp_all_N: int = 256
    lp_top: int = 64
    lp_random: int = 32
    reach: float = 0.2
    window: int = 7

    def __post_init__(self):
        try:
            for N in {int(n) for n in self.Ns} | {int(self.shear_N)}:
                floor, levels = self.for_N(N)
                check_levels(levels, floor, defensive=self.defensive, eta=self.eta, reach=self.reach)
        except InvalidInputError as e:
            raise ConfigError(f"tails: {e}") from None
        if not (self.window >= 3 and self.lp_top >= 0 and self.lp_random >= 0):
            raise ConfigError(f"tails: window must be >= 3 and lp_top, lp_random >= 0; got {self.window}, "
                              f"{self.lp_top}, {self.lp_random}")

    def for_N(self, N: int) -> tuple:
        """``(floor, levels)`` of size N: ``floor`` and ``levels``, or at ``N >= large_N`` the levels
        down to ``large_floor``.

        Examples
        --------
        >>> Settings().for_N(4096)
        (1e-14, ((1e-05, 8), (None, 4)))
        """
        if not (self.large_N and int(N) >= self.large_N and self.large_floor > self.floor):
            return self.floor, tuple(self.levels)
        keep = [(p, m) for p, m in self.levels if p is not None and p > self.large_floor]
        cut = self.levels[len(keep)]
        return float(self.large_floor), tuple(keep) + ((None, int(cut[1])),)

    def inputs(self) -> dict:
        """The fields the tasks read, as JSON-like values (lists, None), in field order."""
        def plain(v):
            return [plain(x) for x in v] if isinstance(v, tuple) else v
        return {f.name: plain(getattr(self, f.name)) for f in fields(self) if f.name not in self.COMPUTE_ONLY}


@dataclass(frozen=True)
class TailTask(PackingBoundTask):
    """One part of a case (N, tau, axis): the windows of its share of the drawn contacts."""

    packing: PackingTask
    tau_fraction: float
    axis: str
    part: int
    settings: Settings

    def inputs(self) -> dict:
        return {"kind": "tail_part", "packing": self.packing.inputs(), "tau_fraction": float(self.tau_fraction),
                "axis": self.axis, "part": int(self.part), "settings": self.settings.inputs()}

    def label(self) -> str:
        return (f"tail N={self.packing.N} z={self.packing.z:g} tau={self.tau_fraction:g} tau_m "
                f"axis={self.axis} part {self.part + 1}/{self.settings.parts}")

    def cost_hint(self) -> float:
        s = self.settings
        floor, levels = s.for_N(self.packing.N)
        draws = sum(m for _, m in levels)
        return float(self.packing.N) * s.n_samples * math.log(1 / floor) * draws / s.parts

    def run(self, payload) -> dict:
        import time

        w0, c0 = time.perf_counter(), time.process_time()
        out = _run_tail_task(self, payload)
        out.update(cpu_time=time.process_time() - c0, wall_time=time.perf_counter() - w0)
        return out


def _case_seed(task: TailTask) -> list:
    return [int(task.packing.seed), int(task.packing.N), int(round(1000 * task.tau_fraction)),
            list(AXES).index(task.axis)]


def _candidates(task: TailTask, P, net):
    import numpy as np

    centre = AXES[task.axis]
    if centre is None:
        return np.arange(P.n)
    d = np.abs(((np.asarray(net.phi) - centre + np.pi / 2) % np.pi) - np.pi / 2)
    return np.flatnonzero(d <= AXIS_HALF_WIDTH)


def _census(task: TailTask, P, cand, edges):
    """The census sample (histogram of the candidates, their moments) and the design drawn from it."""
    import warnings

    import numpy as np
    from analysis.tails import design_tail
    from polytope import sample
    from polytope.errors import ConvergenceWarning
    from polytope.sampling import LabelHistogram

    s = task.settings
    labels = np.zeros(P.n, np.int64)
    labels[cand] = 1
    with warnings.catch_warnings():   # recorded in the payload (census_converged), reported by compute
        warnings.simplefilter("ignore", ConvergenceWarning)
        res = sample(P, "billiard", chains=s.chains, n_steps=s.census_samples,
                     rng=np.random.SeedSequence(_case_seed(task) + [0]),
                     observables=(LabelHistogram(labels, edges, name="census", n_labels=2),), rounding=None)
    sd = np.sqrt(np.asarray(res.var)[cand])
    live = cand[sd > 0]          # contacts that carry no force in any state have no tail
    m, sd = np.asarray(res.mean)[live], np.sqrt(np.asarray(res.var)[live])
    floor, levels = s.for_N(task.packing.N)
    lp = _lp_maxima(task, P, live, m, sd, floor)
    design = design_tail(m, sd, floor=floor, levels=levels, defensive=s.defensive, eta=s.eta,
                         rng=np.random.SeedSequence(_case_seed(task) + [1]), f_max=lp["f_max"], reach=s.reach)
    return res, live, design, lp


def _lp_maxima(task: TailTask, P, live, m, sd, floor: float) -> dict:
    """The LP maxima of a task's candidates (:func:`lp_maxima` with the task's settings and seed)."""
    import numpy as np

    return lp_maxima(P, live, m, sd, floor, task.settings, task.packing.N,
                     rng=np.random.SeedSequence(_case_seed(task) + [4]))


def lp_maxima(P, live, m, sd, floor: float, settings: Settings, N: int, rng=None) -> dict:
    """Each candidate contact's LP maximum force (inf where not solved), and the LP's cost.

    Parameters
    ----------
    P : Polytope
        The force space.
    live : (k,) int
        The candidates (coordinates of P).
    m, sd : (k,) float
        Their census moments (the Gaussian proxy ranks them).
    floor : float
    settings : Settings
        ``lp_all_N, lp_top, lp_random``: every candidate at ``N <= lp_all_N``,
        else the proxy's ``lp_top`` ranks and ``lp_random`` drawn uniformly
        from the rest (:func:`analysis.tails.lp_candidates`).
    N : int
    rng : None, int, SeedSequence or Generator

    Returns
    -------
    dict
        ``f_max`` ((k,), inf where not solved or where the LP did not end
        optimal: not known), ``lp_solved`` (positions solved), ``lp_failed``,
        ``lp_cpu``, ``lp_n``, ``lp_pivots``.

    Notes
    -----
    The maxima are warm-started HiGHS re-solves of the LP dual in one model
    (:meth:`polytope.Polytope.facet_bounds` with ``indices``).
    """
    import time

    import numpy as np
    from analysis.tails import lp_candidates
    from polytope.lp import LPStatus

    s = settings
    if N <= s.lp_all_N:
        sel = np.arange(live.size)
    else:
        sel = lp_candidates(m, sd, floor=floor, k_top=s.lp_top, k_random=s.lp_random, rng=rng)
    c0 = time.process_time()
    fb = P.facet_bounds(indices=live[sel])
    cpu = time.process_time() - c0
    hi = np.asarray(fb.hi)[live[sel]]
    good = np.array([st is LPStatus.OPTIMAL for st in fb.statuses[1][live[sel]]]) & np.isfinite(hi) & (hi > 0)
    f_max = np.full(live.size, np.inf)
    f_max[sel[good]] = hi[good]
    return dict(f_max=f_max, lp_solved=sel[good], lp_failed=int((~good).sum()), lp_cpu=float(cpu),
                lp_n=int(fb.n_lp), lp_pivots=int(fb.n_pivots))


def _share(design, part: int, parts: int):
    """This part's distinct contacts (positions in ``design["contacts"]``): dealt out largest expected
    cost first (the decades of its deepest level), each to the part with the least expected cost so far."""
    import numpy as np

    cost = -np.log(np.asarray(design["p_levels"])[design["deepest"]])
    order = np.lexsort((-design["pi_mix"][design["contacts"]], -cost))
    load, mine = np.zeros(parts), []
    for i in order:
        k = int(np.argmin(load))
        load[k] += cost[i]
        if k == part:
            mine.append(int(i))
    return mine


def _measure(task: TailTask, P, j: int, design_row: dict, direct, edges):
    import warnings

    import numpy as np
    from polytope.errors import ConvergenceWarning
    from polytope.sampling.windowed import windowed_marginal

    s = task.settings
    c = np.zeros(P.n)
    c[j] = 1.0
    t_stop = float(design_row["t_stop"])
    with warnings.catch_warnings():   # recorded per window (converged, max_rhat), reported by compute
        warnings.simplefilter("ignore", ConvergenceWarning)
        return windowed_marginal(P, c, floor=float(design_row["floor"]), overlap=s.overlap, n_samples=s.n_samples,
                                 chains=s.chains, method="billiard", max_windows=s.max_windows, edges=edges,
                                 window_burn_in=s.window_burn_in, direct=direct,
                                 t_stop=t_stop if math.isfinite(t_stop) else None,
                                 rng=np.random.SeedSequence(_case_seed(task) + [3, int(j)]))


def _run_tail_task(task: TailTask, payload) -> dict:
    import time
    import warnings

    import numpy as np
    import yielding
    from polytope import sample
    from polytope.errors import ConvergenceWarning

    from .run.codecs import network_from_payload

    s = task.settings
    net = network_from_payload(payload)
    P = yielding.force_space(net, task.tau_fraction * float(payload["tau_max"]))
    floor, _ = s.for_N(task.packing.N)
    f_end = 3.0 * math.sqrt(math.log(1.0 / floor))     # beyond the reach at the floor (mean force 1)
    edges = np.arange(0.0, f_end + s.df, s.df)
    c0 = time.process_time()
    cres, live, design, lp = _census(task, P, _candidates(task, P, net), edges)
    with warnings.catch_warnings():   # recorded in the payload (direct_converged)
        warnings.simplefilter("ignore", ConvergenceWarning)
        direct = sample(P, "billiard", chains=s.chains, n_steps=s.direct_samples, max_keep=s.direct_samples,
                        rng=np.random.SeedSequence(_case_seed(task) + [2]), rounding=None)
    samples_cpu = time.process_time() - c0
    mine = _share(design, task.part, s.parts)
    rows = []
    for i in mine:
        row = {k: design[k][i] for k in ("contacts", "floor", "t_stop")}
        wm = _measure(task, P, int(live[row["contacts"]]), row, direct, edges)
        rows.append((i, wm))
    return _payload(edges, cres, live, design, direct, rows, samples_cpu, lp)


def _payload(edges, cres, live, design, direct, rows, samples_cpu, lp) -> dict:
    """The flat payload: the census, the design, and per measured contact its windowed density."""
    import numpy as np

    h = cres.observables["census"]
    K = max([wm.n_windows for _, wm in rows], default=1)
    lzs = np.full((len(rows), K), np.nan)
    for r, (_, wm) in enumerate(rows):
        lzs[r, :wm.n_windows] = wm.log_Z_stderr
    nb = edges.size - 1        # a part may hold no contact (fewer distinct draws than parts)
    stack = (lambda f, dt=np.float64: np.array([f(wm) for _, wm in rows], dtype=dt).reshape(len(rows), nb))
    levels_of_draws = np.concatenate([np.full(len(d), l) for l, d in enumerate(design["draws"])])
    return dict(
        edges=edges, n_candidates=int(design["n"]), live=np.asarray(live), bounds=design["bounds"],
        m=design["m"], pi=design["pi"], p_levels=design["p_levels"], draws=np.concatenate(design["draws"]), draw_level=levels_of_draws,
        depth=design["depth"], design_floor=design["floor"], design_t_stop=design["t_stop"],
        design_deepest=design["deepest"], design_contacts=design["contacts"],
        census_density=np.asarray(h.density[1]), census_stderr=np.asarray(h.density_stderr[1]),
        census_converged=bool(cres.converged), direct_converged=bool(direct.converged),
        census_mean=np.asarray(cres.mean)[live], census_sd=np.sqrt(np.asarray(cres.var)[live]),
        f_max=lp["f_max"], lp_solved=lp["lp_solved"], lp_failed=lp["lp_failed"], lp_cpu=lp["lp_cpu"],
        lp_n=lp["lp_n"], lp_pivots=lp["lp_pivots"],
        samples_cpu=float(samples_cpu),
        rows=np.array([i for i, _ in rows], dtype=np.int64),
        density=stack(lambda w: w.density), window=stack(lambda w: w.window, np.int64),
        bin_stderr=stack(lambda w: w.bin_stderr), log_Z_stderr=lzs,
        n_windows=np.array([wm.n_windows for _, wm in rows], dtype=np.int64),
        reached=",".join(wm.reached for _, wm in rows),
        max_rhat=np.array([np.nanmax(wm.diagnostics["rhat"]) for _, wm in rows]),
        max_rhat_t=np.array([np.nanmax(wm.diagnostics["rhat_t"]) for _, wm in rows]),
        min_ess_t=np.array([np.nanmin(wm.diagnostics["ess_t"]) for _, wm in rows]),
        converged=np.array([wm.converged for _, wm in rows], dtype=bool),
        contact_cpu=np.array([wm.cpu_time for _, wm in rows]),
        t_max=np.array([wm.t_max for _, wm in rows]),
        lo_last=np.array([wm.lo[-1] for _, wm in rows]))


# --------------------------------------------------------------------------
# the build's hooks
# --------------------------------------------------------------------------
def tasks(config, settings) -> list:
    """No ensembles of the build's own: every tail is an own task."""
    return []


def packings(config, settings) -> list:
    """One packing per size of the settings, at z = ``settings.z`` (LP only)."""
    s = settings
    return [PackingTask(int(N), float(s.z), int(config.seed), config.potential)
            for N in sorted(set(s.Ns) | {s.shear_N})]


def cases(s) -> list:
    """The figure's cases ``(N, tau / tau_m, axis)`` for settings ``s``: tau = 0 at each of ``s.Ns``
    (all contacts), then the sheared case's two principal axes."""
    out = [(int(N), 0.0, "all") for N in s.Ns]
    out += [(int(s.shear_N), s.shear_fraction, ax) for ax in ("major", "minor")]
    return out


def own_tasks(config, settings, data) -> list:
    """``parts`` tasks per case (N, tau, axis); raises KeyError if a case's packing failed."""
    s = settings
    out = []
    for N, tf, ax in cases(s):
        pk = PackingTask(N, float(s.z), int(config.seed), config.potential)
        data.packing_of(pk)      # KeyError if that packing failed: the figure fails, the build goes on
        out += [TailTask(pk, tf, ax, k, s) for k in range(s.parts)]
    return out


# --------------------------------------------------------------------------
# compute and draw
# --------------------------------------------------------------------------
def _merge_parts(pays) -> tuple:
    """The design (identical in every part) and the measured contacts of all parts."""
    import numpy as np
    from polytope.sampling.windowed import log_density_cov

    p0 = pays[0]
    for p in pays[1:]:
        if not (np.array_equal(p["draws"], p0["draws"]) and np.array_equal(p["live"], p0["live"])):
            raise ValueError("the parts of a case drew different designs (their census samples differ)")
    lev = np.asarray(p0["draw_level"])
    draws = [np.asarray(p0["draws"])[lev == l] for l in range(len(p0["m"]))]
    design = dict(n=int(p0["n_candidates"]), bounds=np.asarray(p0["bounds"]), m=np.asarray(p0["m"]),
                  pi=np.asarray(p0["pi"]), draws=draws)
    measured, rows = {}, []
    for p in pays:
        reached = str(p["reached"]).split(",") if len(p["rows"]) else []
        for r, i in enumerate(np.asarray(p["rows"])):
            j = int(np.asarray(p0["design_contacts"])[i])
            cov = log_density_cov(p["window"][r], p["log_Z_stderr"][r], p["bin_stderr"][r])
            measured[j] = (np.asarray(p["density"][r]), cov)
            rows.append(dict(contact=int(np.asarray(p0["live"])[j]), deepest_level=int(p0["design_deepest"][i]),
                             draws=int(np.sum(np.asarray(p0["draws"]) == j)),
                             pi_max=float(np.asarray(p0["pi"])[:, j].max()), f_max=float(np.asarray(p0["f_max"])[j]),
                             floor=float(p0["design_floor"][i]),
                             t_stop=float(p0["design_t_stop"][i]), n_windows=int(p["n_windows"][r]),
                             reached=reached[r], f_last_window=float(p["lo_last"][r]), t_max=float(p["t_max"][r]),
                             max_rhat=float(p["max_rhat"][r]), max_rhat_t=float(p["max_rhat_t"][r]),
                             min_ess_t=float(p["min_ess_t"][r]),
                             converged=bool(p["converged"][r]), cpu_time=float(p["contact_cpu"][r])))
    return design, measured, rows


def _case_tables(s, data, case, tasks):
    """(P(f) table, direct table, fit rows, per-contact rows, local exponents, check row, problems) of one case."""
    import numpy as np
    import pandas as pd
    from analysis.tails import ensemble_tail, overlap_check

    N, tf, ax = case
    floor, _ = s.for_N(N)
    pays = [data.own_result(t) for t in tasks]
    p0 = pays[0]
    edges = np.asarray(p0["edges"])
    params = dict(N=N, z_target=float(s.z), tau_fraction=tf, axis=ax)
    design, measured, rows = _merge_parts(pays)
    dd, ds = np.asarray(p0["census_density"]), np.asarray(p0["census_stderr"])
    table, lnC = ensemble_tail(edges, design, measured, floor=floor, census=(dd, ds),
                                census_rel=s.census_rel, params=params)
    scales = _scales(p0)
    for col, v in (("f_over_fmax", scales["f_max_N"]), ("f_over_fbar", scales["fbar"])):
        table[col] = table["f"] / v
    fc = 0.5 * (edges[1:] + edges[:-1])
    ok = dd > 0
    direct = pd.DataFrame({"f": fc[ok], "P": dd[ok], "P_stderr": ds[ok], "f_over_fbar": fc[ok] / scales["fbar"]})
    for k, v in params.items():
        direct.insert(0, k, v)
    fit, problems = _fits(s, table, lnC, floor, params, 1.0 if ax == "all" else scales["fbar"])
    local, prob = _local(s, table, lnC, floor, params, scales)
    problems += prob
    contacts = pd.DataFrame([dict(params, **r) for r in rows])
    chk = overlap_check(table, census_rel=s.check_census_rel, f_from=float(np.asarray(p0["depth"])[0, 0]))
    junction = table[(table["source"] == "windowed") & np.isfinite(table["carried"])]
    check = dict(params, **{f"check_{k}": v for k, v in chk.items()}, n_candidates=design["n"],
                 draws=int(sum(design["m"])), distinct=len(measured),
                 windows=int(contacts["n_windows"].sum()) if len(contacts) else 0,
                 carried_at_junction=float(junction["carried"].iloc[0]) if len(junction) else np.nan,
                 f_junction=float(junction["f"].iloc[0]) if len(junction) else np.nan,
                 cpu_time=float(sum(p["cpu_time"] for p in pays)), samples_cpu=float(p0["samples_cpu"]))
    problems += _case_problems(case, contacts, chk, pays, s.max_abs_z)
    cutoff = pd.DataFrame([dict(params, **scales, floor=floor, f_deepest=float(table["f"].max()))])
    return table, direct, fit, contacts, local, cutoff, check, problems


def _scales(p0) -> dict:
    """The case's force scales: the largest LP maximum (of the contacts solved), the mean force of its
    candidates (census), and the LP's cost and the Gaussian proxy's ranks of the largest maxima."""
    import numpy as np
    from analysis.tails import proxy_order

    fm = np.asarray(p0["f_max"], dtype=float)
    m, sd = np.asarray(p0["census_mean"]), np.asarray(p0["census_sd"])
    known = np.isfinite(fm)
    order = np.argsort(-np.where(known, fm, -np.inf))[:min(5, int(known.sum()))]
    # the Gaussian proxy's rank of each contact (1: the largest share of P anywhere in the tail)
    rank = np.empty(m.size, np.int64)
    rank[proxy_order(m, sd, floor=float(np.asarray(p0["p_levels"])[-1]))] = np.arange(1, m.size + 1)
    return dict(f_max_N=float(fm[known].max()) if known.any() else np.nan, fbar=float(np.mean(m)),
                lp_solved=int(known.sum()), lp_all=bool(known.all()), lp_failed=int(p0["lp_failed"]),
                lp_cpu=float(p0["lp_cpu"]), lp_n=int(p0["lp_n"]), lp_pivots=int(p0["lp_pivots"]),
                top_f_max=",".join(f"{fm[i]:.3f}" for i in order),
                top_proxy_ranks=",".join(str(int(rank[i])) for i in order))


def _fits(s, table, lnC, floor, params, u: float):
    """Both forms over ``x >= f_fit`` and beyond the census, ``x = f / u`` (u: 1 at tau = 0, the axis's mean
    force on a sheared axis; the fit is of the density of x)."""
    import numpy as np
    import pandas as pd
    from analysis.errors import FitError
    from analysis.tails import TAIL_FORMS, fit_tail

    problems, fits = [], []
    win = (table["source"] == "windowed").to_numpy()
    x, y = table["f"].to_numpy() / u, table["lnP"].to_numpy() + np.log(u)
    for name, rows_ in ((f"f >= {s.f_fit:g}", np.ones(len(table), bool)), ("beyond the census", win)):
        idx = np.flatnonzero(rows_)
        for form in TAIL_FORMS:
            p = dict(params, range=name, unit=u)
            try:
                fits.append(fit_tail(x[idx], y[idx], lnC[np.ix_(idx, idx)], f_fit=s.f_fit, floor=floor * u, form=form,
                                     params=p))
            except FitError as e:
                problems.append(f"N = {params['N']}, tau = {params['tau_fraction']:g} tau_m, {params['axis']}: "
                                f"no {form} fit over {name} ({e})")
                fits.append(pd.DataFrame([dict(p, form=form)]))
    return pd.concat(fits, ignore_index=True), problems


def _local(s, table, lnC, floor, params, scales):
    """The local exponent over the case's tail, with f in units of the cutoff and of the mean force.  At
    tau = 0 of ``P(f)`` in units of the mean force of all contacts (1); on a sheared axis of the density of
    ``x = f / fbar(phi)``, ``fbar P_phi(f)``, over ``x >= f_fit`` (the axes' mean forces differ)."""
    import numpy as np
    import pandas as pd
    from analysis.errors import FitError
    from analysis.tails import local_exponent

    u = 1.0 if params["axis"] == "all" else scales["fbar"]
    try:
        t = local_exponent(table["f"].to_numpy() / u, table["lnP"].to_numpy() + np.log(u), lnC, window=s.window,
                           f_from=s.f_fit, floor=floor * u, params=params)
    except FitError as e:
        return pd.DataFrame([params]), [f"N = {params['N']}, {params['axis']}: no local exponent ({e})"]
    t.insert(t.columns.get_loc("f") + 1, "unit", u)
    t["f_over_fbar"] = t["f"] / scales["fbar"] * u
    t["f"] *= u
    t["f_over_fmax"] = t["f"] / scales["f_max_N"]
    return t, []


def _case_problems(case, contacts, chk, pays, max_abs_z: float) -> list:
    N, tf, ax = case
    out = []
    bad = contacts[~contacts["converged"]]
    if len(bad):
        out.append(f"N = {N}, tau = {tf:g} tau_m, {ax}: {len(bad)} of {len(contacts)} measured contacts have a "
                   f"window whose sampler did not converge (largest R-hat of g {bad['max_rhat'].max():.4g}, of "
                   f"the contact force itself {bad['max_rhat_t'].max():.4g}; smallest ESS of the force "
                   f"{bad['min_ess_t'].min():.0f})")
    if not all(bool(p["census_converged"]) and bool(p["direct_converged"]) for p in pays):
        out.append(f"N = {N}, {ax}: the census or direct sample did not converge")
    if chk["bins"] and chk["max_abs_z"] > max_abs_z:
        out.append(f"N = {N}, tau = {tf:g} tau_m, {ax}: the windowed P(f) departs from the census by up to "
                   f"{chk['max_abs_z']:.1f} sigma over {chk['bins']} bins (chi2 {chk['chi2']:.1f})")
    return out


def compute(config, settings, data) -> FigureResult:
    """The tables of every case from its parts' payloads."""
    import pandas as pd

    s = settings
    tasks = own_tasks(config, s, data)
    names = ("a_p_f", "b_direct", "c_fits", "d_contacts", "f_local_exponent", "g_cutoff")
    out = {k: [] for k in names + ("e_overlap_check",)}
    uncertain = []
    for i, case in enumerate(cases(s)):
        *tabs, check, probs = _case_tables(s, data, case, tasks[i * s.parts:(i + 1) * s.parts])
        for k, t in zip(names, tabs):
            out[k].append(t)
        out["e_overlap_check"].append(pd.DataFrame([check]))
        uncertain += probs
    levels = ", ".join(f"{m} to {'the floor' if p is None else f'{p:g}'}" for p, m in s.levels)
    notes = [
        "P(f): the distribution of all contact forces of the case (f in units of the mean force), from "
        "windowed marginals of single contacts drawn with probability proportional to a size (the largest "
        "Gaussian-extrapolated share of P over a depth range, with a uniform share) in depth levels "
        f"({levels} draws; a draw followed down to its level's depth), combined by the Hansen-Hurwitz "
        "estimator of each depth level from the draws of that level and the deeper ones (analysis.tails; "
        f"column level). Errors: stitching (grows with the number of windows) and the between-draw spread "
        f"within each level. Bias: downward, at most {s.eta:g} of P (a contact's terms below that are "
        "not followed).",
        "P is the census (direct histogram of all contacts, an independent sample) where its relative error "
        f"is <= {100 * s.census_rel:g} % (column source), the windowed estimate beyond. e_overlap_check "
        f"compares the windowed estimate with the census where the census error is <= "
        f"{100 * s.check_census_rel:g} % and f is beyond the start of the first depth level (check_chi2 over "
        "check_bins); "
        "carried_at_junction is the share of the census carried by the distinct measured contacts where "
        "the windowed estimate takes over.",
        f"Fits (c_fits, column form): ln P = k - c f^a (stretched; solid lines) and ln P = k - c (f - f0)^2 "
        f"(shifted_gaussian; dotted) by generalised least squares over f >= {s.f_fit:g} and P >= the floor, and "
        "over the rows beyond the census only (column range), with the full covariance of ln P; "
        "a_stderr_scaled = a_stderr sqrt(max(1, chi2/dof)); on the sheared axes of the density of x = f / fbar(phi) "
        "over x >= f_fit (column unit = fbar; c, k, f0 in those units). A chi2/dof far above 1 says the form does not "
        "describe the range; the errors are not rescaled into agreement.",
        f"Local exponent (f_local_exponent): a(f) = d ln(-ln P)/d ln f and c2(f) = -d ln P/d f^2, GLS slopes over "
        f"{s.window} consecutive bins (sliding by one; neighbouring rows share bins), errors from the full "
        "covariance of ln P. For ln P = k - c f^a, a(f) = a (1 - k/ln P): read a against -log10 P; a_free = "
        "d ln(-g)/d ln f, g = d ln P/d ln f, is free of k (panel e, open markers). On the sheared "
        "axes of the density of f / fbar(phi) (column unit = fbar; lnP, log10P of that density), over "
        f"f / fbar >= {s.f_fit:g}.",
        "Cutoff (g_cutoff): f_max_N is the largest LP maximum of a contact force on the case's force space "
        "(lp_all: every candidate solved; else the largest of the lp_solved contacts the Gaussian proxy ranks "
        "highest plus a random share, a lower bound); top_proxy_ranks are the Gaussian proxy's ranks of the "
        "contacts of the largest LP maxima (top_f_max); fbar the mean force of the case's contacts; the "
        "sheared axes are drawn in f / fbar.",
        f"Major/minor axes: contacts with |phi - pi/4| or |phi - 3 pi/4| <= pi/16 at tau = "
        f"{s.shear_fraction:g} tau_m (sigma_xy > 0: pi/4 is the compressive principal direction).",
    ]
    tables = {k: pd.concat(v, ignore_index=True) for k, v in out.items()}
    return FigureResult(tables=tables, notes=notes, uncertain=uncertain)


def _label(fit, base):
    import numpy as np

    parts = []
    for r in fit.itertuples():
        if r.range.startswith("f >= ") and np.isfinite(getattr(r, "chi2", np.nan)):
            what = rf"$a = {r.a:.2f}$" if r.form == "stretched" else rf"$f_0 = {r.f0:.2f}$"
            parts.append(rf"{what} ($\chi^2/\nu$ {r.chi2 / r.dof:.3g})")
    return f"{base}: " + ", ".join(parts) if parts else base


def _select(t, key):
    import numpy as np

    m = np.ones(len(t), bool)
    for k, v in key.items():
        m &= (t[k] == v).to_numpy()
    return t[m]


def _panel(ax, res, sel, title, x="f"):
    """P(f) of the cases ``sel`` with the direct histogram and the fits over f >= f_fit."""
    import numpy as np

    for i, (key, lab) in enumerate(sel):
        tt, dd, ff = (_select(res.tables[k], key) for k in ("a_p_f", "b_direct", "c_fits"))
        scale = float((tt["f"] / tt[x]).iloc[0]) if len(tt) else 1.0
        col = f"C{i}"
        ok = (dd["P_stderr"] > 0) & (dd["P_stderr"] <= 0.5 * dd["P"])   # bins of more than a few counts
        ax.plot(dd["f"][ok] / scale, dd["P"][ok] * scale, "-", color="0.6", lw=2.5, alpha=0.7, zorder=1,
                label="direct histogram (error <= 50 %)" if i == 0 else None)
        lo = tt["P"] * np.exp(-tt["lnP_stderr"])
        hi = tt["P"] * np.exp(tt["lnP_stderr"])
        ax.errorbar(tt[x], tt["P"] * scale, yerr=[(tt["P"] - lo) * scale, (hi - tt["P"]) * scale], fmt="o", ms=2,
                    color=col, elinewidth=0.6, label=_label(ff, lab), zorder=2)
        for r in ff.itertuples():
            if r.range.startswith("f >= ") and np.isfinite(getattr(r, "chi2", np.nan)):
                xx = np.linspace(r.f_min, r.f_max, 100)          # in the fit's unit of force
                yy = r.k - r.c * (xx ** r.a if r.form == "stretched" else (xx - r.f0) ** 2)
                ax.plot(xx * r.unit / scale, np.exp(yy) / r.unit * scale, "-" if r.form == "stretched" else ":",
                        color=col, lw=1)
    ax.set_yscale("log")
    ax.set_xlabel(r"$f / \langle f \rangle$" if x == "f" else r"$f / \bar f(\phi)$")
    ax.set_ylabel(r"$P(f)$" if x == "f" else r"$\bar f\, P_\phi(f)$")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=6)


def _exponent_panel(ax, res, sel, x, xlabel, title, free: bool = False):
    """The local exponent a(f) of the cases ``sel`` against column ``x`` of its table; with ``free`` also the
    normalisation-free ``a_free`` (open markers, every fourth row: neighbours share bins)."""
    import numpy as np

    t = res.tables["f_local_exponent"]
    for i, (key, lab) in enumerate(sel):
        tt = _select(t, key)
        if "a" not in tt or not np.isfinite(tt["a"]).any():
            continue
        ok = tt["a_stderr"] < 1.0           # windows that say something (the census bins and the deep tail)
        ax.errorbar(tt[x][ok], tt["a"][ok], yerr=tt["a_stderr"][ok], fmt="o-", ms=2, lw=0.6, elinewidth=0.5,
                    color=f"C{i}", label=lab)
        if free:
            ff = tt.iloc[::4]
            ok = np.isfinite(ff["a_free"]) & (ff["a_free_stderr"] < 1.0)
            ax.errorbar(ff[x][ok], ff["a_free"][ok], yerr=ff["a_free_stderr"][ok], fmt="s", ms=3, mfc="none",
                        elinewidth=0.5, color=f"C{i}", alpha=0.7,
                        label=r"$a_{free} = d\ln(-d\ln P/d\ln f)/d\ln f$" if i == 0 else None)
    ax.axhline(2.0, color="0.5", lw=0.8, ls="--", label="$a = 2$")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(r"$a(f) = d\ln(-\ln P)/d\ln f$")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=6.5)


def _tau_text(fraction: float) -> str:
    return r"\tau_m/2" if fraction == 0.5 else rf"{fraction:g}\,\tau_m"


def layout(fig) -> dict:
    """Panels ``a-f`` on ``fig`` (two rows of three), laid out tight."""
    fig.set_layout_engine("tight")
    axs = fig.subplots(2, 3)
    return dict(zip("abcdef", axs.ravel()))


def draw(result: FigureResult, axes: dict) -> None:
    """Draw the figure into the panels of :func:`layout`."""
    t = result.tables["a_p_f"]
    cut = result.tables["g_cutoff"]
    zero = sorted(int(N) for N in t[t["axis"] == "all"]["N"].unique())
    shear = t[t["axis"] != "all"]
    z = float(t["z_target"].iloc[0])
    sel0 = [(dict(N=N, axis="all"), rf"$N = {N}$") for N in zero]
    _panel(axes["a"], result, sel0, rf"(a) $\tau = 0$, $z = {z:g}$: all contacts")
    fmax = {int(r.N): r.f_max_N for r in cut[cut["axis"] == "all"].itertuples()}
    sel_c = [(k, rf"{lab}, $f_{{max}} = {fmax.get(k['N'], float('nan')):.2f}$") for k, lab in sel0]
    _exponent_panel(axes["c"], result, sel_c, "f", r"$f / \langle f \rangle$", r"(c) local exponent, $\tau = 0$")
    _exponent_panel(axes["d"], result, sel0, "log10P", r"$\log_{10} P$", r"(d) against the depth")
    axes["d"].invert_xaxis()
    _exponent_panel(axes["e"], result, sel_c, "f_over_fmax", r"$f / f_{max}(N)$ (largest LP maximum)",
                    r"(e) against the finite-$N$ cutoff", free=True)
    if len(shear):
        Ns = int(shear["N"].iloc[0])
        tf = float(shear["tau_fraction"].iloc[0])
        sel1 = [(dict(N=Ns, axis="major"), r"major axis $\phi = \pi/4$"),
                (dict(N=Ns, axis="minor"), r"minor axis $\phi = 3\pi/4$")]
        _panel(axes["b"], result, sel1, rf"(b) $\tau = {_tau_text(tf)}$, $N = {Ns}$: $P_\phi(f)$", x="f_over_fbar")
        _exponent_panel(axes["f"], result, sel1, "f_over_fbar", r"$f / \bar f(\phi)$",
                        rf"(f) local exponent, $\tau = {_tau_text(tf)}$")
    axes["a"].figure.suptitle(r"Tail of the force distribution: $P(f)$, the local exponent and the cutoff",
                              fontsize=10)
