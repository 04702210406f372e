r"""The friction figure's frictional packings: LAMMPS packings and the ensemble on their own networks.

One task per (N, mu, seed), :class:`DEMEnsembleTask`: a jammed frictional
packing from :func:`yielding.dem_packing` (kept under the build cache's
``dem/`` folder, keyed by its own arguments, so a source edit does not
regenerate it), its coordination, mobilised fraction and generalised
isostatic count, the range of ``t = q / p`` over its own frictional force
space along its principal direction (``t_min, t_max``: the yield stress
ratio of the frictional network) and the interval at ``sigma_xx =
sigma_yy`` (``tau_m(mu)`` as for the frictionless-generated networks, empty
for nearly isostatic networks at small mu), and one sampled ensemble of the
space at the DEM's whole stress tensor
(:meth:`yielding.DEMPacking.own_stress_space`): ``L`` there, ``P(f_n)``,
``P(|f_t| / mu f_n)`` against the DEM's own histograms, and the DEM
network's typicality (:func:`analysis.friction.network_typicality`).

The drawing helpers draw panels (e) to (i) of :mod:`paper_figs.fig_friction`.

References
----------
Shundyak, van Hecke, van Saarloos, Phys. Rev. E 75, 010301 (2007),
doi:10.1103/PhysRevE.75.010301; Somfai, van Hecke, Ellenbroek, Shundyak,
van Saarloos, Phys. Rev. E 75, 020301 (2007), doi:10.1103/PhysRevE.75.020301
(z(mu) from about 4 at mu -> 0 to about 3 at mu -> inf; generalised isostaticity).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

__all__ = ["DEMEnsembleTask", "dem_tasks", "dem_tables", "TYPICALITY_ALPHA", "Z_LIMITS"]

#: Level of the typicality test (:func:`analysis.friction.network_typicality`).
TYPICALITY_ALPHA = 0.01
#: The published limits of z(mu) of frictional disk packings at jamming: mu -> 0 and mu -> inf.
Z_LIMITS = (4.0, 3.0)
#: Statistics of the typicality panel, with their plot labels.
_TYP_STATS = {"var_fn": r"var$(f_n)/\langle f_n\rangle^2$", "mobilisation": r"$\langle|f_t|/\mu f_n\rangle$",
              "chi2_fn": r"$\chi^2$ of $P(f_n)$", "chi2_mob": r"$\chi^2$ of $P(|f_t|/\mu f_n)$",
              "dist2": r"$|f - \bar f|^2$"}


@dataclass(frozen=True)
class DEMEnsembleTask:
    """One DEM packing and the flat ensemble of its own force space at its own stress."""

    N: int
    mu: float
    seed: int
    pressure: float
    time_budget: float
    target_rel_error: float
    max_keep: int
    n_f_bins: int
    f_max: float
    n_mob_bins: int
    chains: int
    #: where the packing is kept (not an input: the packing's own cache key holds what it depends on)
    cache_dir: str | None = field(default=None, compare=False)

    def inputs(self) -> dict:
        from yielding.dem import PROTOCOL_VERSION, DEMSettings

        return {"kind": "friction_dem", "N": int(self.N), "mu": float(self.mu), "seed": int(self.seed),
                "pressure": float(self.pressure), "protocol": PROTOCOL_VERSION, "dem": DEMSettings().key(),
                "time_budget": float(self.time_budget), "target_rel_error": float(self.target_rel_error),
                "max_keep": int(self.max_keep), "n_f_bins": int(self.n_f_bins), "f_max": float(self.f_max),
                "n_mob_bins": int(self.n_mob_bins), "chains": int(self.chains)}

    @property
    def key(self) -> str:
        from .run.cache import task_key

        return task_key(self.inputs())

    def label(self) -> str:
        return f"DEM packing N={self.N} mu={self.mu:g} seed={self.seed} and its own ensemble"

    def cost_hint(self) -> float:
        return float(self.time_budget) + 0.5 * self.N

    def run(self) -> dict:
        """The payload: the packing's numbers, its LPs, the ensemble and the typicality (flat)."""
        from polytope.errors import LPError
        from yielding.errors import DEMUnavailableError, PackingGenerationError

        w0, c0 = time.perf_counter(), time.process_time()
        try:
            dem, dem_s = self._packing()
            out = _packing_row(dem)
            out["dem_load_seconds"] = dem_s
            out.update(_stress_range(dem))
        except (DEMUnavailableError, PackingGenerationError, LPError) as e:
            # no packing, or a solver failure on its LPs: said (an uncertain result), never drawn
            return {"error": f"{type(e).__name__}: {e}", "wall_time": time.perf_counter() - w0,
                    "cpu_time": time.process_time() - c0}
        out.update(self._ensemble(dem))
        out.update(error="", wall_time=time.perf_counter() - w0, cpu_time=time.process_time() - c0)
        return out

    def _packing(self):
        from yielding.dem import dem_packing

        t0 = time.perf_counter()
        dem = dem_packing(int(self.N), float(self.mu), pressure=float(self.pressure), rng=int(self.seed),
                          cache_dir=self.cache_dir)
        return dem, time.perf_counter() - t0

    def _ensemble(self, dem) -> dict:
        import numpy as np
        import polytope
        from analysis.friction import friction_summary, network_histograms, network_typicality

        space, x = dem.own_stress_space()
        seed = [int(self.seed), int(self.N), int(round(self.mu * 1000)), 29]
        with warnings.catch_warnings(record=True) as caught:   # a run that did not converge says so
            warnings.simplefilter("always")
            res = polytope.sample(space.P, chains=int(self.chains), time_budget=float(self.time_budget),
                                  target_rel_error=float(self.target_rel_error), max_keep=int(self.max_keep),
                                  rng=np.random.default_rng(seed))
        summ = friction_summary(space, res)
        fe = np.linspace(0.0, float(self.f_max), int(self.n_f_bins) + 1)
        me = np.linspace(0.0, 1.0, int(self.n_mob_bins) + 1)
        out = {k: summ[k] for k in ("dim", "L", "L_stderr", "converged", "rhat", "ess", "n_kept",
                                     "mobilisation", "mobilisation_stderr")}
        out.update(converged=bool(out["converged"]), sampler_wall_time=float(res.wall_time),
                   warnings=" | ".join(dict.fromkeys(str(w.message) for w in caught)),
                   dim_counted=int(2 * dem.network.n_contacts - 3 * dem.network.n_particles - 1))
        h = network_histograms(space, res, x, fe, me)
        for q, d in h.groupby("quantity"):
            for c in ("centre", "lo", "hi", "p", "p_stderr", "p_sd", "p_network"):
                out[f"hist_{q}.{c}"] = d[c].to_numpy(float)
        typ = network_typicality(space, res, x, fe, me, alpha=TYPICALITY_ALPHA)
        for r in typ.itertuples():
            for c in ("network", "ens_mean", "ens_sd", "z", "pct", "pct_stderr"):
                out[f"typ.{r.statistic}.{c}"] = float(getattr(r, c))
            out[f"typ.{r.statistic}.typical"] = float(r.typical)
        return out


def _packing_row(dem) -> dict:
    """The packing's own numbers: z, counts, mobilisation, the isostatic excess, its residuals."""
    from yielding.dem import MOBILISED_DEM_EPS

    net, m, r = dem.network, dem.packing.meta, dem.residuals()
    within = (r.force <= r.force_bound and r.torque <= r.torque_bound and r.coulomb <= r.coulomb_bound
              and r.stress <= r.stress_bound and max(r.lammps_force, r.lammps_torque) <= r.lammps_bound)
    return {"z": float(dem.z), "phi": float(m["phi"]), "p": float(m["pressure"]), "n_particles": int(net.n_particles),
            "n_contacts": int(net.n_contacts), "n_rattlers": int(net.n_rattlers),
            "mobilised": float(dem.mobilised(MOBILISED_DEM_EPS).mean()), "mobilised_1e-3": float(dem.mobilised(1e-3).mean()),
            "isostatic_excess": int(dem.isostatic_excess()), "residuals_within_bounds": bool(within),
            "force_residual": float(r.force), "torque_residual": float(r.torque), "coulomb_residual": float(r.coulomb),
            "dem_seconds": float(m["seconds"])}


def _stress_range(dem) -> dict:
    """``t_dem, t_min, t_max`` along the DEM's principal direction, the interval at sigma_xx = sigma_yy."""
    from yielding.errors import EmptyForceSpaceError
    from yielding.friction import frictional_yield_stress

    t0 = time.perf_counter()
    t, lo, hi = dem.own_stress_range()
    try:
        ys = frictional_yield_stress(dem.network, dem.mu)
        iso = (ys.tau_min, ys.tau_max)
    except EmptyForceSpaceError:        # no network of the space carries an isotropic normal stress
        iso = (math.nan, math.nan)
    return {"t_dem": t, "t_min": lo, "t_max": hi, "tau_min_iso": float(iso[0]), "tau_m_iso": float(iso[1]),
            "lp_seconds": time.perf_counter() - t0}


def dem_tasks(config, s, cache_root=None) -> list:
    """The figure's DEM tasks: every (mu, seed) of the settings at ``s.dem_N`` (else the build's N)."""
    N = int(s.dem_N) if s.dem_N is not None else int(config.N)
    where = None if cache_root is None else str(cache_root / "dem")
    return [DEMEnsembleTask(N, float(mu), int(seed), float(s.dem_pressure), float(s.dem_time_budget),
                            float(s.target_rel_error), int(s.dem_max_keep), int(s.n_f_bins), float(s.f_max),
                            int(s.n_mob_bins), int(config.chains), cache_dir=where)
            for mu in s.dem_mus for seed in s.dem_seeds]


_SCALARS = ("z", "phi", "p", "n_particles", "n_contacts", "n_rattlers", "mobilised", "mobilised_1e-3",
            "isostatic_excess", "residuals_within_bounds", "t_dem", "t_min", "t_max", "tau_min_iso", "tau_m_iso",
            "dim", "dim_counted", "L", "L_stderr", "rhat", "ess", "n_kept", "sampler_wall_time",
            "dem_seconds", "lp_seconds", "converged")     # the verdict last: it flags a row's infinite errors


def dem_tables(config, s, data):
    """``(packings, histograms, typicality, uncertain)`` DataFrames of the DEM tasks' payloads."""
    import numpy as np
    import pandas as pd

    rows, hists, typs, uncertain = [], [], [], []
    for t in dem_tasks(config, s):
        p = data.own_result(t)
        if p["error"]:
            uncertain.append(f"{t.label()}: not drawn ({p['error']})")
            continue
        rows.append(dict(N=t.N, mu=t.mu, seed=t.seed, **{k: p[k] for k in _SCALARS}))
        if not p["converged"]:
            uncertain.append(f"{t.label()}: ensemble not converged (R-hat {p['rhat']:.4g}, ESS {p['ess']:.4g})")
        for q in ("f_n", "mobilisation"):
            d = pd.DataFrame({c: np.asarray(p[f"hist_{q}.{c}"]) for c in
                              ("lo", "hi", "centre", "p", "p_stderr", "p_sd", "p_network")})
            d.insert(0, "quantity", q)
            d.insert(0, "seed", t.seed)
            d.insert(0, "mu", t.mu)
            hists.append(d)
        for st in sorted({k.split(".")[1] for k in p if k.startswith("typ.")}):
            typs.append(dict(N=t.N, mu=t.mu, seed=t.seed, statistic=st,
                             **{c: p[f"typ.{st}.{c}"] for c in ("network", "ens_mean", "ens_sd", "z", "pct",
                                                                 "pct_stderr", "typical")},
                             converged=bool(p["converged"])))
    cat = (lambda xs: pd.concat(xs, ignore_index=True) if xs else pd.DataFrame())
    return pd.DataFrame(rows), cat(hists), pd.DataFrame(typs), uncertain


# ---------------------------------------------------------------- drawing

def _no_data(ax, what: str) -> bool:
    if what:
        ax.text(0.5, 0.5, what, ha="center", va="center", transform=ax.transAxes, fontsize=8, wrap=True)
        ax.set_xticks([])
        ax.set_yticks([])
        return True
    return False


def _mu_axis(ax, mus) -> None:
    """A log mu axis with a plain tick at every mu drawn."""
    mus = sorted(set(float(m) for m in mus))
    ax.set_xscale("log")
    ax.set_xlim(min(mus) / 2.5, max(mus) * 2.5)
    ax.set_xticks(mus)
    ax.set_xticklabels([f"{m:g}" for m in mus])
    ax.minorticks_off()
    ax.set_xlabel(r"$\mu$")


def _per_mu(dem, col):
    g = dem.groupby("mu")[col]
    return g.mean().index.to_numpy(float), g.mean().to_numpy(float), g.std(ddof=1).fillna(0.0).to_numpy(float)


def draw_z(ax, dem, empty: str = "") -> None:
    """(e) z(mu) of the DEM packings against the published limits, and the mobilised fraction."""
    if _no_data(ax, empty):
        return
    mu, z, sd = _per_mu(dem, "z")
    ax.plot(dem["mu"], dem["z"], ".", color="C0", ms=4, alpha=0.6)
    ax.errorbar(mu, z, yerr=sd, fmt="o-", color="C0", ms=5, capsize=2, label=r"$z$ (DEM, mean $\pm$ sd)")
    for zl, txt in zip(Z_LIMITS, (r"$\mu \to 0$", r"$\mu \to \infty$")):
        ax.axhline(zl, color="k", ls=":", lw=1)
        ax.text(mu.min(), zl + 0.02, f"published limit {txt}: $z = {zl:g}$", fontsize=7)
    _mu_axis(ax, mu)
    ax.set_ylabel(r"$z$ (non-rattlers)")
    ax.set_ylim(2.8, 4.25)
    ax2 = ax.twinx()
    mu2, m, msd = _per_mu(dem, "mobilised_1e-3")
    ax2.errorbar(mu2, m, yerr=msd, fmt="s--", color="C3", ms=4, capsize=2,
                 label=r"fully mobilised, $|f_t| \geq (1 - 10^{-3})\mu f_n$")
    ax2.set_ylabel("fully mobilised fraction", color="C3")
    ax2.set_ylim(bottom=0)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="lower left")
    n = int(dem["N"].iloc[0])
    ax.set_title(rf"(e) frictional DEM packings (LAMMPS, $N = {n}$)" + "\n" + r"$z(\mu)$ and the mobilised fraction",
                 fontsize=9)


def draw_stress_range(ax, dem, empty: str = "") -> None:
    """(f) the yield stress ratio of the frictional networks along their own principal direction."""
    if _no_data(ax, empty):
        return
    for col, lab, c, mk in (("t_max", r"$t_{\max}$ (largest $q/p$, own direction)", "C1", "o-"),
                            ("t_dem", r"$t_{\rm DEM}$ (the packing's own $q/p$)", "C0", "s-"),
                            ("tau_m_iso", r"$\tau_m(\mu)$ at $\sigma_{xx} = \sigma_{yy}$ (where it exists)",
                             "C2", "^")):
        d = dem[dem[col].notna()]
        if len(d):
            mu, v, sd = _per_mu(d, col)
            ax.errorbar(mu, v, yerr=sd, fmt=mk, color=c, ms=5, capsize=2, label=lab)
    _mu_axis(ax, dem["mu"])
    ax.set_ylabel(r"$q/p$ along the DEM stress's principal axis")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=7)
    ax.set_title("(f) yield stress ratio of the frictional networks\n(their own pressure and principal axes)",
                 fontsize=9)


def _shown(mus, want):
    sel = [m for m in want if m in set(mus)]
    return sel or sorted(set(mus))[:: max(1, len(set(mus)) // 3)]


def draw_histogram(ax, hist, quantity: str, show_mus, letter: str, empty: str = "") -> None:
    """(g, h) the ensemble's P against the DEM network's own histogram (pooled over seeds)."""
    if _no_data(ax, empty):
        return
    import numpy as np

    floor = 1e-3           # the lowest density drawn (log axis)
    d = hist[hist["quantity"] == quantity]
    for i, mu in enumerate(_shown(d["mu"].unique(), show_mus)):
        g = d[d["mu"] == mu].groupby("centre")
        ens, own = g["p"].mean(), g["p_network"].mean()
        sd = g["p_sd"].mean() / math.sqrt(g.size().iloc[0])     # of a mean of that many networks
        ax.plot(ens.index, ens.to_numpy(), "-", color=f"C{i}", lw=1.5, label=rf"ensemble, $\mu = {mu:g}$")
        ax.fill_between(ens.index, np.maximum(ens - sd, floor), ens + sd, color=f"C{i}", alpha=0.2, lw=0)
        ax.plot(own.index, own.to_numpy(), "o", color=f"C{i}", ms=3, mfc="none", label=rf"DEM, $\mu = {mu:g}$")
    what = r"$f_n$ (units of the branch-weighted mean)" if quantity == "f_n" else r"$|f_t| / \mu f_n$"
    ax.set_xlabel(what)
    ax.set_ylabel("density")
    ax.set_yscale("log")
    ax.set_ylim(bottom=floor)
    ax.legend(fontsize=6, ncol=2)
    title = r"$P(f_n)$" if quantity == "f_n" else r"$P(|f_t| / \mu f_n)$"
    ax.set_title(rf"({letter}) {title}: flat ensemble at the DEM stress (lines)" + "\n"
                 "vs the DEM networks (circles; band: sd of their mean if typical)", fontsize=8)


def draw_typicality(ax, typ, empty: str = "") -> None:
    """(i) the DEM network's percentile in the ensemble's distribution of each statistic."""
    if _no_data(ax, empty):
        return
    import numpy as np

    mus = sorted(typ["mu"].unique())
    for k, (st, lab) in enumerate(_TYP_STATS.items()):
        d = typ[typ["statistic"] == st]
        if not len(d):
            continue
        x = d["mu"].to_numpy(float) * 10 ** (0.06 * (k - 2))
        ok = d["converged"].to_numpy(bool)
        ax.plot(x[ok], d["pct"][ok], "o", color=f"C{k}", ms=4, label=lab)
        if (~ok).any():
            ax.plot(x[~ok], d["pct"][~ok], "o", color=f"C{k}", ms=4, mfc="none")
    a = TYPICALITY_ALPHA
    ax.axhspan(a / 2, 1 - a / 2, color="0.9", zorder=0)
    ax.axhline(1 - a, color="k", ls=":", lw=1)
    _mu_axis(ax, mus)
    ax.set_ylim(-0.03, 1.03)
    ax.set_ylabel("percentile of the DEM network in the ensemble")
    drawn = typ[typ["statistic"].isin(list(_TYP_STATS))]
    decided = drawn["typical"].notna().to_numpy(bool)
    n_typ, n_dec = int(np.nansum(drawn["typical"])), int(decided.sum())
    ax.legend(fontsize=6, loc="center left")
    ax.set_title(rf"(i) typicality at level {a:g}: grey band (two-sided), below dotted ($\chi^2$, distance)"
                 + "\n" + rf"{n_typ} of {n_dec} tests typical (hollow: not converged, no verdict)", fontsize=8)
