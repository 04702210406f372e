r"""Fig. 2: angle-resolved force distributions P_phi(f).

(b) P_phi(f) as density maps over (phi, f) at z = ``config.fig2_z`` for four
tau; the weight of the near-zero peak (forces below ``zero_threshold``, the
paper's black area) is drawn as a strip under each map.  (c) P_phi(f) for
several phi at tau = ``config.fig2c_tau``.  Panel (a) of the paper is a
sketch of the geometry and is left out.

Snoeijer et al., PRL 96, 098001 (2006), doi:10.1103/PhysRevLett.96.098001.
"""

from __future__ import annotations

from .report import FigureResult, max_rel, save_figure
from .plan import Need, Tau

NAME = "fig2"
TITLE = "Angle-resolved force distributions P_phi(f) at z = 5"
OBSERVABLES = frozenset({"hist"})


def needs(config) -> list:
    """Histograms at the four tau of panel (b) and the tau of panel (c) (z = fig2_z)."""
    taus = list(dict.fromkeys([*config.fig2_taus, config.fig2c_tau]))
    return [Need(float(config.fig2_z), Tau.abs(t), OBSERVABLES) for t in taus]


def compute(config, data) -> FigureResult:
    import numpy as np
    import pandas as pd
    from analysis.angular import p_phi_f

    z = float(config.fig2_z)
    dens, zero, maps, uncertain = [], [], [], []
    for n in needs(config):
        v = data.get(n)
        d, zw = p_phi_f(v.result, name="hist", params=dict(z=z, tau=v.tau, tau_requested=n.tau.value))
        dens.append(d)
        zero.append(zw)
        maps.append((n.tau.value, v.tau, d, zw))
        if v.uncertain:
            uncertain.append(f"{v.describe()}: {v.uncertain}")
    density = pd.concat(dens, ignore_index=True)
    zeros = pd.concat(zero, ignore_index=True)
    # panel (c): the angle bins containing the requested phi
    c = density[np.isclose(density["tau_requested"], config.fig2c_tau)]
    nb = int(config.n_phi_bins)
    centres = (np.arange(nb) + 0.5) * np.pi / nb
    # the angle bin whose centre is nearest to each requested phi (mod pi)
    want = sorted({int(np.argmin(np.abs(np.angle(np.exp(2j * (centres - p)))))) for p in config.fig2c_phis})
    prof = c[c["label"].isin(want)].reset_index(drop=True)
    # the largest relative error over the visible part of the maps: bins whose
    # density is at least 10 % of the largest density of their angle bin
    vis = density.groupby(["tau", "label"])["density"].transform("max")
    shown = density[density["density"] >= 0.1 * vis]
    what = [f"P_phi(f) at tau = {r.tau:.3g}, phi = {r.phi:.2f}, f = {r.f:.2f}" for r in shown.itertuples()]
    mre, mwhat = max_rel(shown["density"], shown["density_stderr"], what)
    notes = ["Panel (a) of the paper is a sketch of the geometry: left out.",
             f"The near-zero peak is the weight of forces below {config.zero_threshold:g} (mean force 1), "
             "drawn as the strip under each map.",
             "Largest relative error: over bins with at least 10 % of the largest density of their "
             "angle bin (the visible part of the maps)."]
    return FigureResult(tables={"b_density": density, "b_zero_weight": zeros, "c_profiles": prof},
                        max_rel_error=mre, max_rel_error_what=mwhat, notes=notes, uncertain=uncertain,
                        extra={"maps": maps[:4] if len(config.fig2_taus) >= 4 else maps[:len(config.fig2_taus)],
                               "z": z, "tau_c": config.fig2c_tau})


def draw(res: FigureResult, out_dir) -> list:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    maps = res.extra["maps"]
    nmap = len(maps)
    fig = plt.figure(figsize=(3.0 * nmap, 7.2))
    gs = fig.add_gridspec(3, nmap + 1, height_ratios=[4, 0.35, 3.4], width_ratios=[1] * nmap + [0.07],
                          hspace=0.35, wspace=0.25)
    vmax = max(float(np.nanmax(d["density"])) for _, _, d, _ in maps)
    im = None
    for k, (treq, tau, d, zw) in enumerate(maps):
        ax = fig.add_subplot(gs[0, k])
        phis = np.sort(d["phi"].unique())
        fs = np.sort(d["f"].unique())
        M = d.pivot_table(index="f", columns="phi", values="density").reindex(index=fs, columns=phis).to_numpy()
        flo, fhi = float(d["f_lo"].min()), float(d["f_hi"].max())
        im = ax.imshow(M, origin="lower", aspect="auto", extent=(0, np.pi, flo, fhi), cmap="magma_r",
                       vmin=0, vmax=vmax)
        ax.set_title(f"(b{k + 1}) tau = {tau:.3g}", fontsize=9)
        ax.set_xticks([0, np.pi / 4, np.pi / 2, 3 * np.pi / 4, np.pi], ["0", "π/4", "π/2", "3π/4", "π"])
        if k == 0:
            ax.set_ylabel("f")
        axz = fig.add_subplot(gs[1, k])
        zv = zw.sort_values("phi")
        axz.imshow(zv["zero_weight"].to_numpy()[None, :], aspect="auto", extent=(0, np.pi, 0, 1),
                   cmap="Greys", vmin=0, vmax=max(0.05, float(zv["zero_weight"].max())))
        axz.set_yticks([])
        axz.set_xticks([])
        if k == 0:
            axz.set_ylabel("f≈0", rotation=0, ha="right", va="center", fontsize=8)
    if im is not None:
        fig.colorbar(im, cax=fig.add_subplot(gs[0, nmap]), label=r"$P_\phi(f)$")
    ax = fig.add_subplot(gs[2, :nmap])
    prof = res.tables["c_profiles"]
    zrow = res.tables["b_zero_weight"]
    for lab in sorted(prof["label"].unique()):
        d = prof[prof["label"] == lab].sort_values("f")
        zwt = zrow[(np.isclose(zrow["tau_requested"], res.extra["tau_c"])) & (zrow["label"] == lab)]
        extra = f", zero weight {float(zwt['zero_weight'].iloc[0]):.3f}" if len(zwt) else ""
        ax.errorbar(d["f"], d["density"], yerr=d["density_stderr"], fmt="-o", ms=2, lw=1, capsize=1.5,
                    label=f"phi = {d['phi'].iloc[0]:.2f}{extra}")
    ax.set_xlabel("f")
    ax.set_ylabel(r"$P_\phi(f)$")
    ax.set_title(f"(c) tau = {res.extra['tau_c']:g}, z = {res.extra['z']:g}", fontsize=9)
    ax.legend(fontsize=8)
    fig.suptitle(f"Fig. 2 (panel a, a sketch, left out); z = {res.extra['z']:g}", fontsize=10)
    return save_figure(fig, out_dir, NAME)
