r"""Friction: the yield stress tau_m(mu, z), L(tau), mobilisation; frictional DEM packings.

Panels (a) to (d): the same contact networks as the paper's figures (one
packing per z of the build, generated without friction, z >= 4.25), with
Coulomb friction ``|f_t| <= mu f_n`` and torque balance
(:mod:`yielding.friction`):

(a) the exact yield stress ``tau_m(mu)`` for each z (LP), log mu axis with
    ``mu = 0`` (the frictionless tau_m) and ``mu = inf`` at the two ends;
(b) the yield line ``tau_m(z)`` for each mu, with the frictionless scaling
    ``2 (z - 4) / z``;
(c) ``L(tau)`` of the frictional force space at one z for ``mu = 0`` and
    ``mu = 1`` (L over all ``2 N_c`` components ``(f_n, f_t)``);
(d) the mean mobilisation ``|f_t| / (mu f_n)`` and the fraction of fully
    mobilised contacts (``|f_t| >= (1 - 10^-3) mu f_n``) against tau at ``mu = 1``.

Panels (e) to (i): jammed frictional packings from LAMMPS (:func:`yielding.dem_packing`,
``dem_seeds`` packings per mu, :mod:`paper_figs.friction_dem`), each with the flat ensemble
of its own force space at its own stress tensor:

(e) z(mu) against the published limits 4 (mu -> 0) and 3 (mu -> inf), and the
    fully mobilised fraction;
(f) the largest ``q/p`` of the frictional network along its own principal
    direction, the DEM's own ``q/p``, and ``tau_m(mu)`` at ``sigma_xx = sigma_yy``
    where that space is not empty;
(g, h) ``P(f_n)`` and ``P(|f_t| / mu f_n)`` of the ensemble against the DEM's own;
(i) the DEM network's percentile in the ensemble's distribution of five statistics.

Snoeijer et al., PRL 96, 098001 (2006), doi:10.1103/PhysRevLett.96.098001.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import ClassVar

from .report import max_rel
from .run.figure import FigureResult, FigureSettings
from .run.plan import PackingBoundTask, PackingTask

NAME = "friction"
TITLE = ("Friction: the yield stress tau_m(mu, z), L(tau) and the mobilisation of the contacts; "
         "frictional DEM packings in their own force space")
FIGSIZE = (15, 13)


@dataclass(frozen=True)
class Settings(FigureSettings):
    """What the friction figure computes (the sampling fields enter the tasks' inputs).

    Attributes
    ----------
    mus : tuple of float
        Friction coefficients of the yield stress LPs, panels (a, b); ``inf``: f_t free.
    sample_z : float or None
        Target z of the packing whose frictional force space is sampled, panels
        (c, d); None: 5 if the build has it, else its first z (:func:`sample_z`).
    sample_mus : tuple of float
        Friction coefficients sampled; panel (d) draws the largest.
    tau_fractions : tuple of float
        tau / tau_m(mu) of the sampled ensembles.
    time_budget, target_rel_error, max_keep
        The sampler's time budget (s), target relative error of L^2 and kept
        networks per chain.
    n_phi_bins, n_f_bins, f_max
        Contact-angle bins over [0, pi) of fbar(phi); bins of P(f_n) over [0, f_max].
    dem_N : int or None
        Grains of the DEM packings; None: the build's N.
    dem_mus, dem_seeds
        Friction coefficients and seeds of the DEM packings (one packing per pair).
    dem_pressure : float
        Their target pressure (units of k_n).
    dem_time_budget, dem_max_keep
        Sampler budget (s) and kept networks per chain of each DEM packing's own ensemble.
    n_mob_bins : int
        Bins of P(|f_t| / mu f_n) over [0, 1].
    dem_show_mus : tuple of float
        The mu whose histograms panels (g, h) draw (those among ``dem_mus``).
    """

    PRESETS: ClassVar[dict] = {
        "quick": {"tau_fractions": (0.0, 0.45, 0.9), "time_budget": 30.0, "max_keep": 64, "n_phi_bins": 10,
                  "dem_time_budget": 30.0},
        "tiny": {"tau_fractions": (0.0, 0.5), "time_budget": 1.0, "target_rel_error": 0.05, "max_keep": 32,
                 "n_phi_bins": 6, "n_f_bins": 10, "dem_N": 64, "dem_mus": (0.3, 1.0), "dem_seeds": (1,),
                 "dem_pressure": 1e-3, "dem_time_budget": 1.0, "dem_max_keep": 32, "n_mob_bins": 5,
                 "dem_show_mus": (1.0,)},
    }
    mus: tuple[float, ...] = (0.0, 0.1, 0.3, 1.0, math.inf)
    sample_z: float | None = None
    sample_mus: tuple[float, ...] = (0.0, 1.0)
    tau_fractions: tuple[float, ...] = (0.0, 0.3, 0.6, 0.9)
    time_budget: float = 150.0
    target_rel_error: float = 0.01
    max_keep: int = 128
    n_phi_bins: int = 16
    n_f_bins: int = 30
    f_max: float = 4.0
    dem_N: int | None = None
    dem_mus: tuple[float, ...] = (0.001, 0.01, 0.1, 0.3, 1.0, 10.0)
    dem_seeds: tuple[int, ...] = (1, 2, 3)
    dem_pressure: float = 1e-4
    dem_time_budget: float = 60.0
    dem_max_keep: int = 250
    n_mob_bins: int = 20
    dem_show_mus: tuple[float, ...] = (0.001, 0.1, 10.0)

    def __post_init__(self):
        if self.sample_z is not None:     # command-line text of an optional field
            object.__setattr__(self, "sample_z", float(self.sample_z))
        if self.dem_N is not None:
            object.__setattr__(self, "dem_N", int(self.dem_N))


def sample_z(config, settings) -> float:
    """z of the sampled packing: ``settings.sample_z``, else 5 if the build has it, else its first z."""
    if settings.sample_z is not None:
        return float(settings.sample_z)
    return 5.0 if 5.0 in tuple(config.z_values) else float(config.z_values[0])


def _mu_json(mu: float):
    return "inf" if math.isinf(mu) else float(mu)


@dataclass(frozen=True)
class FrictionYieldTask(PackingBoundTask):
    """Exact tau interval of one packing at every mu (LPs)."""

    packing: PackingTask
    mus: tuple

    def inputs(self) -> dict:
        return {"kind": "friction_yield", "packing": self.packing.inputs(), "mus": [_mu_json(m) for m in self.mus]}

    def label(self) -> str:
        return f"friction LPs N={self.packing.N} z={self.packing.z:g}"

    def cost_hint(self) -> float:
        return 0.01 * self.packing.N * len(self.mus)

    def run(self, payload) -> dict:
        import numpy as np
        from yielding.friction import frictional_yield_stress

        from .run.codecs import network_from_payload

        w0, c0 = time.perf_counter(), time.process_time()
        net = network_from_payload(payload)
        cols = {k: [] for k in ("mu", "tau_min", "tau_max", "n_mobilised", "n_carrying", "lp_seconds")}
        status_min, status_max = [], []
        for mu in self.mus:
            t0 = time.perf_counter()
            ys = frictional_yield_stress(net, mu, strict=False)
            cols["mu"].append(mu)
            cols["tau_min"].append(ys.tau_min)
            cols["tau_max"].append(ys.tau_max)
            cols["n_mobilised"].append(ys.n_mobilised_max)
            cols["n_carrying"].append(ys.n_carrying_max)
            cols["lp_seconds"].append(time.perf_counter() - t0)
            status_min.append(ys.status_min.name)
            status_max.append(ys.status_max.name)
        out = {k: np.asarray(v, dtype=float) for k, v in cols.items()}
        out.update(status_min=" ".join(status_min), status_max=" ".join(status_max), z_reached=float(net.z),
                   n_contacts=int(net.n_contacts), n_particles=int(net.n_particles),
                   wall_time=time.perf_counter() - w0, cpu_time=time.process_time() - c0)
        return out


@dataclass(frozen=True)
class FrictionSampleTask(PackingBoundTask):
    """One sampled frictional ensemble: F_tau(mu) at ``tau = tau_fraction * tau_m(mu)``."""

    packing: PackingTask
    mu: float
    tau_fraction: float
    settings: Settings
    chains: int
    seed: int
    #: the sampler's rounding: the build's near-yield rule (``rounding_for``), as for the
    #: frictionless ensembles; None below ``near_yield_from * tau_m(mu)``
    rounding: str | None = None

    def inputs(self) -> dict:
        s = self.settings
        d = {"kind": "friction_sample", "packing": self.packing.inputs(), "mu": _mu_json(self.mu),
             "tau_fraction": float(self.tau_fraction), "time_budget": s.time_budget,
             "target_rel_error": s.target_rel_error, "max_keep": s.max_keep, "n_phi_bins": s.n_phi_bins,
             "n_f_bins": s.n_f_bins, "f_max": s.f_max, "chains": int(self.chains), "seed": int(self.seed)}
        if self.rounding is not None:
            d["rounding"] = self.rounding
        return d

    def label(self) -> str:
        return (f"friction ensemble N={self.packing.N} z={self.packing.z:g} mu={self.mu:g} "
                f"tau={self.tau_fraction:g} tau_m(mu)")

    def cost_hint(self) -> float:
        return float(self.settings.time_budget)

    def run(self, payload) -> dict:
        import numpy as np
        import polytope
        from analysis.friction import fbar_table, friction_observables, friction_summary, p_fn_table
        from yielding.friction import frictional_force_space, frictional_yield_stress

        from .run.codecs import network_from_payload

        w0, c0 = time.perf_counter(), time.process_time()
        s = self.settings
        net = network_from_payload(payload)
        ys = frictional_yield_stress(net, self.mu)
        tau = float(self.tau_fraction) * ys.tau_max
        space = frictional_force_space(net, tau, self.mu, interval=ys)
        obs = friction_observables(space, net.phi, s.n_phi_bins)
        seed = [int(self.seed), int(self.packing.N), int(round(self.packing.z * 1000)),
                int(round(self.mu * 1000)), int(round(self.tau_fraction * 1000))]
        import warnings
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            res = polytope.sample(space.P, chains=self.chains, time_budget=s.time_budget,
                                  target_rel_error=s.target_rel_error, max_keep=s.max_keep,
                                  observables=obs, rng=np.random.default_rng(seed), rounding=self.rounding)
        row = friction_summary(space, res)
        fb = fbar_table(space, res, net.phi, s.n_phi_bins)
        pf = p_fn_table(space, res, np.linspace(0.0, s.f_max, s.n_f_bins + 1))
        out = {k: (v if isinstance(v, str) else float(v)) for k, v in row.items()}
        out.update({f"fbar.{c}": fb[c].to_numpy(float) for c in fb.columns})
        out.update({f"pfn.{c}": pf[c].to_numpy(float) for c in pf.columns})
        out.update(tau_m_mu=float(ys.tau_max), tau_fraction=float(self.tau_fraction),
                   z_reached=float(net.z), sampler_wall_time=float(res.wall_time),
                   warnings=" | ".join(dict.fromkeys(str(w.message) for w in caught)),
                   wall_time=time.perf_counter() - w0, cpu_time=time.process_time() - c0)
        return out


def tasks(config, settings) -> list:
    """No ensembles of the frictionless build: every friction result is an own task."""
    return []


def packings(config, settings) -> list:
    """The build's packing at every z (the same networks as the paper's figures)."""
    return [PackingTask.of(config, z) for z in config.z_values]


def _yield_tasks(config, s):
    return [FrictionYieldTask(PackingTask.of(config, z), tuple(s.mus)) for z in config.z_values]


def _sample_tasks(config, s):
    from .run.plan import rounding_for

    pk = PackingTask.of(config, sample_z(config, s))
    return [FrictionSampleTask(pk, float(mu), float(f), s, int(config.chains), int(config.seed),
                               rounding=rounding_for(config, float(f), 1.0, False))
            for mu in s.sample_mus for f in s.tau_fractions]


def own_tasks(config, settings, data) -> list:
    """The yield-stress LPs of every packing, the sampled frictional ensembles and the DEM packings
    with their own ensembles (kept under the build cache's ``dem/``)."""
    from .friction_dem import dem_tasks

    return (_yield_tasks(config, settings) + _sample_tasks(config, settings)
            + dem_tasks(config, settings, getattr(data, "cache_root", None)))


def _yield_table(config, data, s):
    import numpy as np
    import pandas as pd
    from analysis.paper_scalings import tau_m_prediction

    rows = []
    for t in _yield_tasks(config, s):
        p = data.own_result(t)
        st_min, st_max = str(p["status_min"]).split(), str(p["status_max"]).split()
        tau0 = float(np.asarray(p["tau_max"])[list(t.mus).index(0.0)]) if 0.0 in t.mus else math.nan
        for k, mu in enumerate(t.mus):
            tm = float(np.asarray(p["tau_max"])[k])
            rows.append(dict(N=config.N, z_target=float(t.packing.z), z=float(p["z_reached"]), mu=float(mu),
                             tau_min=float(np.asarray(p["tau_min"])[k]), tau_m=tm,
                             tau_m_over_frictionless=tm / tau0, status_min=st_min[k], status_max=st_max[k],
                             n_mobilised_at_tau_m=int(np.asarray(p["n_mobilised"])[k]),
                             n_carrying_at_tau_m=int(np.asarray(p["n_carrying"])[k]),
                             tau_m_pred_frictionless=float(tau_m_prediction(float(p["z_reached"]))),
                             # tau > 1: the minor principal stress (1 - tau)/2 is tensile (friction allows it)
                             tensile_at_tau_m=bool(tm > 1.0),
                             lp_seconds=float(np.asarray(p["lp_seconds"])[k])))
    return pd.DataFrame(rows)


def _sample_tables(config, data, s):
    import numpy as np
    import pandas as pd

    rows, fbars, pfns, uncertain = [], [], [], []
    scalar = ("mu", "tau", "tau_fraction", "tau_m_mu", "dim", "L", "L_stderr", "L2", "L2_stderr", "L_method",
              "converged", "rhat", "ess", "h_rhat", "mobilisation", "mobilisation_stderr", "fully_mobilised",
              "fully_mobilised_stderr", "mobilised_eps", "n_samples", "n_kept", "sampler_wall_time")
    for t in _sample_tasks(config, s):
        p = data.own_result(t)
        row = dict(N=config.N, z_target=float(t.packing.z), z=float(p["z_reached"]))
        row.update({k: p[k] for k in scalar})
        row["converged"] = bool(row["converged"])
        rows.append(row)
        if not row["converged"]:
            uncertain.append(f"{t.label()}: not converged (R-hat {row['rhat']:.4g}, ESS {row['ess']:.4g})")
        fb = pd.DataFrame({c[5:]: np.asarray(v) for c, v in p.items() if c.startswith("fbar.")})
        pf = pd.DataFrame({c[4:]: np.asarray(v) for c, v in p.items() if c.startswith("pfn.")})
        for df, out in ((fb, fbars), (pf, pfns)):
            df.insert(0, "tau", row["tau"])
            df.insert(0, "mu", row["mu"])
            df["converged"] = row["converged"]     # an unconverged ensemble's errors are inf: flagged
            out.append(df)
    return pd.DataFrame(rows), pd.concat(fbars, ignore_index=True), pd.concat(pfns, ignore_index=True), uncertain


def compute(config, settings, data) -> FigureResult:
    """The tables of the nine panels from the own tasks' payloads."""
    s = settings
    ytab = _yield_table(config, data, s)
    samp, fbar, pfn, uncertain = _sample_tables(config, data, s)
    bad = ytab[ytab["status_max"] != "OPTIMAL"]
    for r in bad.itertuples():
        uncertain.append(f"tau_m at z = {r.z_target:g}, mu = {r.mu:g}: LP status {r.status_max}"
                         + (" (no yield: a tangential self-stress shears freely)" if r.status_max == "UNBOUNDED"
                            else ""))
    ok = samp[samp["dim"] > 0]
    mre, mwhat = max_rel(ok["L"], ok["L_stderr"], [f"L at mu = {r.mu:g}, tau = {r.tau:.3g}" for r in ok.itertuples()])
    mob = samp[samp["mu"] == max(s.sample_mus)][["N", "z_target", "z", "mu", "tau", "tau_fraction", "mobilisation",
                                                  "mobilisation_stderr", "fully_mobilised",
                                                  "fully_mobilised_stderr", "mobilised_eps", "converged"]]
    notes = [
        "Friction: |f_t| <= mu f_n per contact, force and torque balance on every grain (contact point at "
        "the midpoint of the overlap), sigma_xx = sigma_yy = 1/2 and the symmetric shear sigma_xy = tau/2 "
        "imposed; the antisymmetric stress vanishes with torque balance in the periodic box.",
        "tau_m(mu): exact (LP) on the build's packings; mu = 0 is the frictionless tau_m; at infinite mu f_t "
        "is free. tau_m is non-decreasing in mu (the Coulomb cones nest).",
        f"L: over all 2 N_c components (f_n, f_t), L^2 = <sum (f - f')^2> over pairs of networks; sampled "
        f"at z = {sample_z(config, s):g}, tau = fractions {list(s.tau_fractions)} of tau_m(mu).",
        f"Fully mobilised: |f_t| >= (1 - 1e-3) mu f_n. Mobilisation |f_t|/(mu f_n): per network, the mean "
        f"over contacts with f_n > 0, then the ensemble mean (from {s.max_keep} kept networks per chain).",
    ]
    tables = {"a_tau_m_of_mu": ytab,
              "b_yield_line": ytab[["N", "z_target", "z", "mu", "tau_m", "status_max",
                                    "tau_m_pred_frictionless"]].sort_values(["mu", "z"]),
              "c_L_of_tau": samp, "d_mobilisation": mob, "fbar_phi": fbar, "p_fn": pfn}
    extra = _dem_results(config, s, data, tables, notes, uncertain)
    return FigureResult(tables=tables, max_rel_error=mre, max_rel_error_what=mwhat, notes=notes,
                        uncertain=uncertain, extra=extra)


def _dem_results(config, s, data, tables, notes, uncertain) -> dict:
    """The DEM packings' tables (panels e to i) into ``tables``; what ``draw`` needs when there is none."""
    from .friction_dem import TYPICALITY_ALPHA, dem_tables

    dem, hist, typ, unc = dem_tables(config, s, data)
    uncertain.extend(unc)
    tables.update({"e_dem_packings": dem, "gh_dem_histograms": hist, "i_dem_typicality": typ})
    if len(typ):
        tables["i_dem_typical_per_mu"] = typ.groupby(["N", "mu"], as_index=False).agg(
            packings=("seed", "nunique"), tests=("typical", "size"), decided=("typical", "count"),
            typical=("typical", "sum"))
    notes.append(
        "Panels (a) to (d): networks of packings generated without friction (the build's z, >= 4.25), with "
        "friction imposed on their contacts. Panels (e) to (i): frictional packings from LAMMPS (GRANULAR, Hookean "
        f"normal force, tangential history with the Coulomb cap), {len(s.dem_seeds)} per mu, at pressure "
        f"{s.dem_pressure:g} k_n; each DEM network is compared with the flat ensemble of its own force "
        "space at its own stress tensor (pressure, principal direction and q/p fixed), of which it is a point.")
    notes.append(
        "Typicality: the DEM network's percentile (ties half) in the ensemble's own distribution of each "
        f"statistic; typical at level {TYPICALITY_ALPHA:g}: within [a/2, 1 - a/2] (var f_n, mobilisation, "
        "near-cap fraction), below 1 - a (chi2 of its histograms against the ensemble's with the per-network "
        "bin variances, squared distance to the ensemble's centre, that distance over the sd along it).")
    if len(dem):
        return {"dem_empty": "", "dem_show_mus": tuple(s.dem_show_mus)}
    return {"dem_empty": "no DEM packing: " + ("; ".join(unc) if unc else "none asked for")}


def _mu_positions(mus):
    """x positions on a log axis: finite mu > 0 at themselves, 0 and inf at the two ends."""
    import numpy as np

    finite = [m for m in mus if 0 < m < math.inf] or [1.0]
    lo, hi = min(finite) / 10 ** 0.75, max(finite) * 10 ** 0.75
    return {m: (lo if m == 0 else hi if math.isinf(m) else m) for m in mus}, lo, hi, np


def _draw_tau_of_mu(ax, ytab, col):
    pos, lo, hi, np = _mu_positions(sorted(ytab["mu"].unique()))
    top = float(np.nanmax(np.where(np.isfinite(ytab["tau_m"]), ytab["tau_m"], np.nan)))
    for z in sorted(ytab["z_target"].unique()):
        d = ytab[ytab["z_target"] == z].sort_values("mu")
        x = np.array([pos[m] for m in d["mu"]])
        y = d["tau_m"].to_numpy(float)
        fin = np.isfinite(y)
        ax.plot(x[fin], y[fin], "o-", color=col[z], ms=4, label=rf"$z = {d['z'].iloc[0]:.2f}$")
        # no finite tau_m: unbounded (no yield, a triangle) or a failed LP (a cross), drawn at the top
        unb = (~fin) & (d["status_max"].to_numpy() == "UNBOUNDED")
        for sel, mk in ((unb, "^"), ((~fin) & ~unb, "x")):
            if sel.any():
                ax.plot(x[sel], [1.08 * top] * int(sel.sum()), mk, color=col[z], ms=7, mfc="none")
    ax.set_xscale("log")
    ax.set_xlim(lo / 2, hi * 2)
    ticks = sorted(pos.values())
    ax.set_xticks(ticks)
    ax.set_xticklabels([("$0$" if m == 0 else r"$\infty$" if math.isinf(m) else f"${m:g}$")
                        for m in sorted(pos, key=pos.get)])
    ax.minorticks_off()
    ax.set_xlabel(r"friction coefficient $\mu$")
    ax.set_ylabel(r"$\tau_m(\mu)$")
    ax.set_title(r"(a) yield stress against $\mu$ ($\triangle$: no yield, LP unbounded; $\times$: LP failed)",
                 fontsize=9)
    ax.legend(fontsize=7)


def _draw_yield_line(ax, ytab):
    import numpy as np

    mus = sorted(ytab["mu"].unique())
    from matplotlib import colormaps

    cmap = colormaps["plasma"]
    for i, mu in enumerate(mus):
        d = ytab[(ytab["mu"] == mu) & np.isfinite(ytab["tau_m"])].sort_values("z")
        lab = r"$\mu = \infty$" if math.isinf(mu) else rf"$\mu = {mu:g}$"
        ax.plot(d["z"], d["tau_m"], "o-", ms=4, color=cmap(i / max(1, len(mus))), label=lab)
    zz = np.linspace(4.0, float(ytab["z"].max()) + 0.1, 50)
    ax.plot(zz, 2 * (zz - 4) / zz, "k--", lw=1, label=r"$2(z-4)/z$")
    ax.set_xlabel(r"$z$")
    ax.set_ylabel(r"$\tau_m$")
    ax.set_title(r"(b) yield line in the $(z, \tau)$ plane", fontsize=9)
    ax.legend(fontsize=7)


def _draw_size(ax, samp):
    for i, mu in enumerate(sorted(samp["mu"].unique())):
        d = samp[samp["mu"] == mu].sort_values("tau")
        ok = d["converged"].to_numpy(bool)
        ax.errorbar(d["tau"][ok], d["L"][ok], yerr=d["L_stderr"][ok], fmt="o-", ms=4, capsize=2, color=f"C{i}",
                    label=rf"$\mu = {mu:g}$, $\tau_m = {d['tau_m_mu'].iloc[0]:.3f}$")
        if (~ok).any():
            ax.plot(d["tau"][~ok], d["L"][~ok], "o", mfc="none", color=f"C{i}")
        ax.axvline(float(d["tau_m_mu"].iloc[0]), color=f"C{i}", ls=":", lw=1)
    ax.set_xlabel(r"$\tau$")
    ax.set_ylabel(r"$L$ over $(f_n, f_t)$")
    ax.set_title(rf"(c) size of $F_\tau(\mu)$ at $z = {samp['z'].iloc[0]:.2f}$ (dotted: $\tau_m(\mu)$)",
                 fontsize=9)
    ax.legend(fontsize=7)
    ax.set_ylim(bottom=0)


def _draw_mobilisation(ax, mob):
    from analysis.plotting import errorbar_converged

    d = mob.sort_values("tau")
    mu = float(d["mu"].iloc[0])
    ok = d["converged"].to_numpy(bool)
    ax.plot(d["tau"], d["mobilisation"], "-", color="C1", lw=1)
    errorbar_converged(ax, d["tau"], d["mobilisation"], d["mobilisation_stderr"], ok, color="C1", ms=4,
                       capsize=2, label=r"$\langle |f_t| / \mu f_n \rangle$")
    ax.set_xlabel(r"$\tau$")
    ax.set_ylabel(r"mobilisation $\langle |f_t|/\mu f_n\rangle$")
    ax2 = ax.twinx()
    ax2.plot(d["tau"], d["fully_mobilised"], "--", color="C2", lw=1)
    errorbar_converged(ax2, d["tau"], d["fully_mobilised"], d["fully_mobilised_stderr"], ok, color="C2",
                       fmt="s", ms=4, capsize=2, label=r"fully mobilised fraction")
    ax2.set_ylabel(r"fraction with $|f_t| \geq (1 - 10^{-3})\,\mu f_n$")
    ax.set_title(rf"(d) mobilisation at $\mu = {mu:g}$", fontsize=9)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="upper left")


def layout(fig) -> dict:
    """The panels ``a`` to ``i`` on ``fig`` (three rows of three), laid out tight: ``a`` to ``d`` on
    the frictionless-generated networks, ``e`` to ``i`` on the DEM packings."""
    fig.set_layout_engine("tight")
    axs = fig.subplots(3, 3)
    return dict(zip("abcdefghi", axs.flat))


def draw(result: FigureResult, axes: dict) -> None:
    """Draw the figure into the panels of :func:`layout`."""
    from matplotlib import colormaps

    ytab = result.tables["a_tau_m_of_mu"]
    zs = sorted(ytab["z_target"].unique())
    cmap = colormaps["viridis"]
    col = {z: cmap(i / max(1, len(zs) - 1)) for i, z in enumerate(zs)}
    _draw_tau_of_mu(axes["a"], ytab, col)
    _draw_yield_line(axes["b"], ytab)
    _draw_size(axes["c"], result.tables["c_L_of_tau"])
    _draw_mobilisation(axes["d"], result.tables["d_mobilisation"])
    for k in "abcd":
        axes[k].set_title(axes[k].get_title() + "\n[frictionless-generated networks]", fontsize=8)
    _draw_dem(result, axes)
    axes["a"].figure.suptitle(r"Coulomb friction $|f_t| \leq \mu f_n$ in the force network ensemble: "
                              rf"(a-d) packings generated without friction ($N = {int(ytab['N'].iloc[0])}$), "
                              r"(e-i) frictional DEM packings", fontsize=10)


def _draw_dem(result, axes) -> None:
    from . import friction_dem as fd

    t, empty = result.tables, result.extra.get("dem_empty", "")
    fd.draw_z(axes["e"], t["e_dem_packings"], empty)
    fd.draw_stress_range(axes["f"], t["e_dem_packings"], empty)
    show = Settings().dem_show_mus if empty else tuple(result.extra.get("dem_show_mus", ()))
    fd.draw_histogram(axes["g"], t["gh_dem_histograms"], "f_n", show, "g", empty)
    fd.draw_histogram(axes["h"], t["gh_dem_histograms"], "mobilisation", show, "h", empty)
    fd.draw_typicality(axes["i"], t["i_dem_typicality"], empty)
