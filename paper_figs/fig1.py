r"""Fig. 1: the z-tau plane and three force networks.

(a) tau_m(z): the exact LP value of each packing (dashed line, grey region
below it: force networks exist), the value from the ellipse fit of L(tau)
(circles with errors) and the scaling line ``2 (z - 4)/z``; dots mark the
(z, tau) of panels (b-d).  (b-d) part of a *sampled* force network (the final
state of chain 0 of the ensemble, not the mean) at three (z, tau): segments
between the centres of contacting grains, line width proportional to the
force, in the periodic box.  The networks drawn in (b-d) are data files of
the figure (``FigureResult.files["networks"]``): ``fig1_<panel>_z<z>.npz``
and ``.csv`` in ``<out>/networks/``, by :func:`yielding.write_networks`; read
back with :func:`yielding.read_networks`.

Beyond the paper: with extra packings (``config.spread_packings``) the exact
tau_m of (a) is the mean over the build's own and the extra packings, drawn
with the packing sd; with ``config.sample_packings`` = K_s > 1 the ellipse-fit
tau_m is the mean over the K_s sampled packings, with its two-level error
(:func:`tau_m_tables`).  ``config.single_packing`` draws the build's own
packing only.

Snoeijer et al., PRL 96, 098001 (2006), doi:10.1103/PhysRevLett.96.098001.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import ClassVar

from .errors import ConfigError
from .report import max_rel
from .run.figure import FigureResult, FigureSettings
from .run.plan import Need, Tau, on_packings, plan_spread_packings
from .sweeps import spread_packings_table, sweep

NAME = "fig1"
TITLE = "The z-tau plane with the yield stress tau_m(z); force networks at three (z, tau)"
FIGSIZE = (10, 7)


@dataclass(frozen=True)
class Settings(FigureSettings):
    """What Fig. 1 draws besides the build's L(tau) sweeps.

    Attributes
    ----------
    network_z, network_tau_fractions : tuple of float
        The (z, tau/tau_m) of the three networks of panels (b-d), paired:
        network k is sampled at ``network_z[k]`` and ``network_tau_fractions[k] tau_m``.
    draw_window : float
        Fraction of the box side drawn in (b-d) ("parts of the networks").
    """

    PRESETS: ClassVar[dict] = {
        "quick": {"network_tau_fractions": (0.0, 0.5, 0.8), "draw_window": 1.0},
        "tiny": {"network_z": (5.0, 5.0, 6.0), "network_tau_fractions": (0.0, 0.5, 0.5), "draw_window": 1.0}}
    network_z: tuple[float, ...] = (4.5, 5.0, 6.0)
    network_tau_fractions: tuple[float, ...] = (0.0, 0.6, 0.9)
    draw_window: float = 0.5

    def __post_init__(self):
        if len(self.network_z) != len(self.network_tau_fractions):
            raise ConfigError(f"fig1: network_z and network_tau_fractions pair up, got {len(self.network_z)} "
                              f"z and {len(self.network_tau_fractions)} tau fractions")
        if not all(0.0 <= float(f) <= 1.0 for f in self.network_tau_fractions):
            raise ConfigError(f"fig1: network_tau_fractions must lie in [0, 1], got {self.network_tau_fractions}")
        if not 0.0 < float(self.draw_window) <= 1.0:
            raise ConfigError(f"fig1: draw_window must lie in (0, 1], got {self.draw_window}")


def tasks(config, settings) -> list:
    """The L(tau) sweep of every z (moments only) for the ellipse-fit tau_m, on each of the
    ``config.sample_packings`` packings per z, and the networks of (b-d) (the build's own packing)."""
    out = on_packings(config, [Need(float(z), Tau.frac(f)) for z in config.z_values for f in config.tau_fractions])
    out += [Need(float(z), Tau.frac(float(f)), frozenset({"snapshot"}))
            for z, f in zip(settings.network_z, settings.network_tau_fractions)]
    return out


def packings(config, settings) -> list:
    """The packings of the tau_m spread (LP only): panel (a) draws the packing mean of tau_m."""
    return plan_spread_packings(config)


def tau_m_tables(config, data, sweep_needs) -> tuple:
    """Panel (a) per packing and as packing means.

    Returns
    -------
    per : pandas.DataFrame
        One row per packing of each z (the build's own, then the extra ones
        of the tau_m spread; :func:`paper_figs.sweeps.spread_packings_table`):
        ``z_target, role, seed, z, tau_m_LP, tau_min_LP, sampled`` (an
        ensemble sweep on it) and, for the sampled ones, ``tau_m_fit,
        tau_m_fit_stderr, chi2_dof`` of the ellipse fit.
    mean : pandas.DataFrame
        :func:`analysis.packing_average.packing_mean` per ``z_target`` of
        ``tau_m_LP`` and ``z`` over every packing, and of ``tau_m_fit`` over
        the sampled ones.
    problems : list of str
        Extra packings left out (failed, or no finite interval).
    """
    import pandas as pd
    from analysis.packing_average import packing_mean

    per, problems = spread_packings_table(config, data)
    per = per.rename(columns={"tau_m_exact": "tau_m_LP", "tau_min_exact": "tau_min_LP"})
    sampled = set(config.sample_seeds())
    per["sampled"] = per["seed"].isin(sampled)
    fits = {}
    for seed in config.sample_seeds():
        for z in config.z_values:
            fit = sweep(config, data, z, sweep_needs, seed)[1]
            fits[(float(z), seed)] = (fit.tau_m, fit.tau_m_stderr, fit.chi2_dof)
    nan = (float("nan"),) * 3
    vals = [fits.get((z, s), nan) for z, s in zip(per["z_target"], per["seed"])]
    for k, col in enumerate(("tau_m_fit", "tau_m_fit_stderr", "chi2_dof")):
        per[col] = [v[k] for v in vals]
    cols = ["z_target", "role", "seed", "z", "tau_m_LP", "tau_min_LP", "tau_m_pred", "sampled", "tau_m_fit",
            "tau_m_fit_stderr", "chi2_dof", "LP_status"]
    per = per[cols]
    mean = pd.concat([packing_mean(per, ["tau_m_LP", "z"], by=("z_target",)),
                      packing_mean(per[per["sampled"]], "tau_m_fit", by=("z_target",))], ignore_index=True)
    return per, mean, problems


def _plane(config, data, sweep_needs, uncertain):
    """Panel (a) of the build's own packing: one row per z (exact and ellipse-fit tau_m)."""
    import pandas as pd

    from .run.codecs import exact_row

    rows = []
    for z in config.z_values:
        pk = data.packing(z)
        ex = exact_row(pk)
        for seed in config.sample_seeds()[1:]:
            views = sweep(config, data, z, sweep_needs, seed)[2]
            uncertain += [f"{v.describe(config.seed)}: {v.uncertain}" for v in views if v.uncertain]
        table, fit, views = sweep(config, data, z, sweep_needs)
        rows.append(dict(z_target=float(z), seed=int(config.seed), z=ex["z"], tau_m_LP=ex["tau_m_exact"],
                         tau_min_LP=ex["tau_min_exact"], LP_status=ex["LP_status"],
                         tau_m_fit=fit.tau_m, tau_m_fit_stderr=fit.tau_m_stderr,
                         chi2_dof=fit.chi2_dof, two_z_minus_4_over_z=ex["tau_m_pred"]))
        for v in views:
            if v.uncertain:
                uncertain.append(f"{v.describe()}: {v.uncertain}")
        if pk["yield_status"] != "OPTIMAL":
            uncertain.append(f"z = {z:g}: tau_m LP status {pk['yield_status']}")
    return pd.DataFrame(rows)


def _networks(data, nds, uncertain) -> tuple:
    """The sampled networks of (b-d), to draw and write, and one table row each."""
    import numpy as np
    import pandas as pd

    nets, nrows = [], []
    for n in nds:
        if "snapshot" not in n.observables:
            continue
        v = data.get(n)
        f = v.observable("snapshot")
        net = data.network(n.z)
        pk = data.packing(n.z)
        nets.append(dict(z=n.z, z_reached=float(pk["z_reached"]), tau=v.tau, tau_frac=v.tau_frac,
                         f=f, net=net, positions=np.asarray(pk["positions"]), box=np.asarray(pk["box"])))
        nrows.append(dict(z_target=n.z, z=float(pk["z_reached"]), tau=v.tau, tau_over_tau_m=v.tau_frac,
                          n_contacts=int(f.size), f_mean=float(f.mean()), f_max=float(f.max()),
                          f_min=float(f.min()), broken_below_1e_3=int(np.sum(f < 1e-3)),
                          source="sampled network (final state of chain 0)" if not v.exact
                          else "the single network of F_tau (a point)"))
        if v.uncertain:
            uncertain.append(f"network {v.describe()}: {v.uncertain}")
    return nets, pd.DataFrame(nrows)


def compute(config, settings, data) -> FigureResult:
    nds = tasks(config, settings)
    sweep_needs = [n for n in nds if "snapshot" not in n.observables]
    per, mean, uncertain = tau_m_tables(config, data, sweep_needs)
    plane = _plane(config, data, sweep_needs, uncertain)
    nets, networks = _networks(data, nds, uncertain)
    mre, what = max_rel(plane["tau_m_fit"], plane["tau_m_fit_stderr"],
                        [f"ellipse-fit tau_m at z = {z:g}" for z in plane["z_target"]])
    plane["K_s"] = int(config.sample_packings)
    single = bool(config.single_packing) or len(per) == len(config.z_values)
    notes = [_panel_a_note(config, per, single),
             "Networks (b-d) are single sampled force networks (not ensemble means) of the build's own "
             "packing; line width proportional to the force; a window of "
             f"{settings.draw_window:g} of the box side is drawn."]
    return FigureResult(tables={"a_tau_m": plane, "a_tau_m_packings": per, "a_tau_m_mean": mean,
                                "bcd_networks": networks},
                        max_rel_error=mre, max_rel_error_what=what, notes=notes,
                        uncertain=uncertain, extra={"nets": nets, "window": settings.draw_window,
                                                    "single_packing": single},
                        files={"networks": partial(write_drawn_networks, nets, notes=notes)})


def _panel_a_note(config, per, single: bool) -> str:
    """Which tau_m panel (a) draws and what its error bars hold."""
    K = int(config.sample_packings)
    n_lp = per.groupby("z_target").size()
    n_txt = str(int(n_lp.min())) if n_lp.min() == n_lp.max() else f"{int(n_lp.min())}-{int(n_lp.max())}"
    if single:
        why = "--single-packing" if config.single_packing else "one packing per z"
        return (f"Panel (a) draws the build's own packing of each z ({why}): its exact tau_m (LP) and "
                "the ellipse-fit tau_m with the fit's sampling error; a_tau_m_packings and a_tau_m_mean "
                "hold every packing and the packing means.")
    fit = ("the ellipse-fit tau_m (circles): the mean over the K_s = {K} sampled packings with the "
           "two-level error of the mean as error bar (packing spread and sampling noise)" if K > 1 else
           "the ellipse-fit tau_m (circles): one sampled packing per z (K_s = 1; --packings K for more), "
           "error bar its sampling error alone, the packing spread not measured").format(K=K)
    return (f"Panel (a): the boundary (dashed line, grey region) is the packing mean of the exact tau_m "
            f"(LP) over {n_txt} packings per z (the build's own and the extra packings of the tau_m "
            f"spread), with the packing sd as error bar (squares; no sampling error: LP values); {fit}. "
            "x: the mean reached z. a_tau_m is the build's own packing, a_tau_m_packings every packing "
            "(column seed), a_tau_m_mean the means (sd, sem = sd / sqrt(K), sampling_stderr, K).")


def draw_network(ax, d, window: float) -> None:
    """One sampled force network (a dict of :func:`compute`'s ``extra["nets"]``) on ``ax``: the
    segments between the centres of contacting grains, line width proportional to the force, in
    the central ``window`` of the periodic box (:func:`analysis.plotting.plot_network`)."""
    from analysis.plotting import plot_network

    plot_network(d["net"], d["f"], ax, window=window, positions=d["positions"])


def write_drawn_networks(nets, directory, *, notes=None) -> list:
    """Write the force networks of panels (b-d) to ``directory`` (npz + csv each).

    Each file holds one network (chain 0, sample 0: the final state of chain
    0 of its ensemble, or the single network of a point F_tau) on the
    packing's contact network; a note naming the files is added to `notes`
    (the figure's notes, for the report) when given.

    Parameters
    ----------
    nets : list of dict
        ``extra["nets"]`` of :func:`compute` (the first three are written).
    directory : path
        Created if missing (``<out>/networks`` in a build).

    Returns
    -------
    list of Path
    """
    from pathlib import Path

    from yielding import write_networks

    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    for label, d in zip("bcd", nets[:3]):
        stem = f"{NAME}_{label}_z{d['z']:g}"
        for suffix in (".npz", ".csv"):
            files.append(write_networks(out / (stem + suffix), d["net"], d["f"][None, :]))
    if files and notes is not None:
        notes.append(f"The force networks drawn in (b-d) are in {out.name}/: "
                     + ", ".join(f"`{f.name}`" for f in files)
                     + " (npz: pairs, phi, forces, positions, radii, box; csv: one row per "
                       "contact, columns i, j, phi, force, sample, chain).")
    return files


def _draw_plane(ax, res):
    """The tau_m of panel (a): the build's own packing, or the packing means; returns the z drawn."""
    import numpy as np

    if res.extra.get("single_packing", True):
        plane = res.tables["a_tau_m"].sort_values("z")
        z, t = plane["z"].to_numpy(float), plane["tau_m_LP"].to_numpy(float)
        fz, f, fe, lab = z, plane["tau_m_fit"], plane["tau_m_fit_stderr"], ""
    else:
        from analysis.packing_average import mean_rows

        m = res.tables["a_tau_m_mean"]
        zm, lp, fit = mean_rows(m, "z"), mean_rows(m, "tau_m_LP"), mean_rows(m, "tau_m_fit")
        z, t = zm["mean"].to_numpy(float), lp["mean"].to_numpy(float)
        order = np.argsort(z)
        z, t, zm, lp = z[order], t[order], zm.iloc[order], lp.iloc[order]
        ax.errorbar(z, t, yerr=np.nan_to_num(lp["sd"].to_numpy(float)), fmt="s", ms=3, color="k", capsize=2,
                    label=rf"$\tau_m$ exact (LP): mean of {int(lp['K'].min())} packings $\pm$ sd")
        zf = dict(zip(zm["z_target"], zm["mean"]))
        fz, f, fe = np.array([zf[q] for q in fit["z_target"]]), fit["mean"], fit["mean_error"]
        K = int(fit["K"].max())
        lab = f", mean of {K} packings (two-level error)" if K > 1 else ""
    ax.fill_between(np.r_[4.0, z], 0, np.r_[0.0, t], color="0.85", label="force networks exist")
    ax.plot(np.r_[4.0, z], np.r_[0.0, t], "k--", label=r"$\tau_m$ exact (LP)")
    ax.errorbar(fz, f, yerr=fe, fmt="o", mfc="none", color="C0", capsize=2,
                label=r"$\tau_m$ from the ellipse fit of $L(\tau)$" + lab)
    return z


def layout(fig) -> dict:
    """Panel ``"a"`` (the z-tau plane) across the top row, ``"b"``, ``"c"``, ``"d"`` (the networks)
    below it."""
    fig.set_layout_engine("tight")
    axes = {"a": fig.add_subplot(2, 3, (1, 3))}
    for k, name in enumerate("bcd"):
        axes[name] = fig.add_subplot(2, 3, 4 + k)
    return axes


def draw(result: FigureResult, axes: dict) -> None:
    """Draw Fig. 1 into the panels of :func:`layout` (a network panel without a network is hidden)."""
    import numpy as np

    ax = axes["a"]
    z = _draw_plane(ax, result)
    zz = np.linspace(4.0, max(6.2, float(z.max()) + 0.2), 50)
    ax.plot(zz, 2 * (zz - 4) / zz, "-", color="C3", lw=1, label=r"$2(z-4)/z$")
    labels = "bcd"
    for k, d in enumerate(result.extra["nets"]):
        ax.plot(d["z_reached"], d["tau"], "o", color="C1", ms=7)
        ax.annotate(f"({labels[k]})", (d["z_reached"], d["tau"]), textcoords="offset points",
                    xytext=(5, 5), fontsize=9)
    ax.set_xlabel(r"$z$")
    ax.set_ylabel(r"$\tau$")
    ax.set_xlim(4.0, zz[-1])
    ax.set_ylim(0, None)
    ax.set_title(r"(a) the $z$-$\tau$ plane: force networks exist below the yield stress $\tau_m(z)$",
                 fontsize=10)
    ax.legend(fontsize=8, loc="upper left")
    nets = result.extra["nets"][:3]
    for k, name in enumerate(labels):
        if k >= len(nets):
            axes[name].set_visible(False)
            continue
        d = nets[k]
        draw_network(axes[name], d, result.extra["window"])
        axes[name].set_title(rf"({labels[k]}) $z = {d['z_reached']:.2f}$, $\tau = {d['tau']:.3g}$", fontsize=9)
