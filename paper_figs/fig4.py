r"""Fig. 4: size of the force space and yielding.

(a) L(tau) for every z with the ellipse fits ``(L/L_m)^2 + (tau/tau_m)^2 = 1``;
(c) L_m against ``sqrt(N (z - 4))``; (d) tau_m (ellipse fit, and the exact LP
value) against ``2 (z - 4)/z``; (e) z_eff(tau).  Panel (b) of the paper is a
sketch (a sphere cut by constant-tau planes) and is left out.

Snoeijer et al., PRL 96, 098001 (2006), doi:10.1103/PhysRevLett.96.098001.

Draws on: the ensembles at tau = f tau_m for every z and every f of
``config.tau_fractions`` with the ``zeff`` observable (L comes from the
always-on moments); tau = tau_m itself is the LP optimum (L = 0 exactly).
"""

from __future__ import annotations

from .report import FigureResult, max_rel, save_figure
from .tasks import Need, Tau

NAME = "fig4"
TITLE = "L(tau) with ellipse fits, L_m and tau_m scalings, z_eff(tau)"
REQUIRES = ("analysis.size.size_sweep", "analysis.ellipse.fit_ellipse",
            "analysis.ellipse.ellipse_L", "analysis.scaling.scaling_table",
            "analysis.scaling.fit_scalings", "analysis.coordination.z_eff_sweep",
            "analysis.coordination.threshold_observables",
            "polytope.sampling.Threshold")
OBSERVABLES = frozenset({"zeff"})


def needs(config) -> list:
    """One ensemble per (z, tau fraction), measuring z_eff (no histograms, no fbar)."""
    return [Need(float(z), Tau.frac(f), OBSERVABLES) for z in config.z_values for f in config.tau_fractions]


def sweep(config, data, z, need_list):
    """``(size table, ellipse fit, items)`` of one z from the ensembles of ``need_list``."""
    from analysis.ellipse import fit_ellipse
    from analysis.size import size_sweep

    views = [data.get(n) for n in need_list if float(n.z) == float(z)]
    views = sorted({v.task.key: v for v in views}.values(), key=lambda v: v.tau)
    items = [(v.tau, None if v.exact else v.as_result()) for v in views]
    pk = data.packing(z)
    params = dict(N=config.N, z=float(z), z_reached=float(pk["z_reached"]))
    table = size_sweep(items, tau_m=float(pk["tau_max"]), params=params)
    table["tau_over_tau_m"] = table["tau"] / float(pk["tau_max"])
    fit = fit_ellipse(table, tau_m_exact=float(pk["tau_max"]))
    return table, fit, views


def compute(config, data) -> FigureResult:
    import numpy as np
    import pandas as pd
    from analysis.coordination import DEFAULT_THRESHOLD, z_eff_sweep
    from analysis.scaling import fit_scalings, scaling_table

    nds = needs(config)
    sizes, fits, rows, zeffs, uncertain = [], {}, [], [], []
    for z in config.z_values:
        pk = data.packing(z)
        table, fit, views = sweep(config, data, z, nds)
        sizes.append(table)
        fits[float(z)] = fit
        rows.append(fit.table(params=dict(N=config.N, N_particles=int(pk["n_particles"]),
                                          z=float(pk["z_reached"]), z_target=float(z))))
        net = data.network(z)
        items = [(v.tau, np.asarray(pk["f_at_tau_max"]) if v.exact else v.as_result()) for v in views]
        zeffs.append(z_eff_sweep(items, net, params=dict(z_target=float(z))))
        for v in views:
            if v.uncertain:
                uncertain.append(f"{v.describe()}: {v.uncertain}")
        if pk["yield_status"] != "OPTIMAL":
            uncertain.append(f"z = {z:g}: tau_m LP status {pk['yield_status']}")
    size = pd.concat(sizes, ignore_index=True)
    ell = pd.concat(rows, ignore_index=True)
    scal = scaling_table(ell)
    laws = fit_scalings(scal)
    zeff = pd.concat(zeffs, ignore_index=True)
    zref = zeff[np.isclose(zeff["threshold"], DEFAULT_THRESHOLD)].reset_index(drop=True)
    sampled = size[~size["exact"].astype(bool)]
    what = [f"L at z = {r.z:g}, tau = {r.tau:.3g}" for r in sampled.itertuples()]
    mre, mwhat = max_rel(sampled["L"], sampled["L_stderr"], what)
    for r in ell.itertuples():
        if r.chi2_dof > 3:
            uncertain.append(f"ellipse fit at z = {r.z_target:g}: chi2/dof = {r.chi2_dof:.3g} "
                             "(the ellipse law is only approximate here; use the scaled errors)")
    notes = ["Panel (b) of the paper is a schematic sketch (a sphere cut by constant-tau planes): "
             "left out.",
             "L(tau_m) = 0 exactly: F_tau is the single LP-optimal network there (no sampling); "
             "those points are not used in the ellipse fit, which is compared with the LP tau_m.",
             f"z_eff uses the threshold {DEFAULT_THRESHOLD:g} of the mean force; the sensitivity "
             "table gives it at other thresholds.",
             "Panels (c, d) draw the Birge-scaled errors of L_m and tau_m^fit "
             "(L_m_stderr_scaled, tau_m_fit_stderr_scaled: the fit's error times "
             "sqrt(max(1, chi2/dof))); the unscaled ones are in the table too."]
    return FigureResult(
        tables={"a_L_of_tau": size, "a_ellipse_fits": ell, "cd_scaling": scal, "cd_scaling_fits": laws,
                "e_z_eff": zref, "e_z_eff_all_thresholds": zeff},
        max_rel_error=mre, max_rel_error_what=mwhat, notes=notes, uncertain=uncertain,
        extra={"fits": fits})


def _scaled(scal, name: str):
    """Birge-scaled standard error column ``<name>_stderr_scaled`` (unscaled if absent)."""
    col = f"{name}_stderr_scaled"
    return scal[col] if col in scal else scal[f"{name}_stderr"]


def draw(res: FigureResult, out_dir) -> list:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from analysis.ellipse import ellipse_L

    size = res.tables["a_L_of_tau"]
    scal = res.tables["cd_scaling"]
    zeff = res.tables["e_z_eff"]
    fig, axs = plt.subplots(2, 2, figsize=(9, 7.5))
    cmap = plt.get_cmap("viridis")
    zs = sorted(size["z"].unique())
    col = {z: cmap(i / max(1, len(zs) - 1)) for i, z in enumerate(zs)}
    ax = axs[0, 0]
    for z in zs:
        d = size[size["z"] == z]
        ax.errorbar(d["tau"], d["L"], yerr=d["L_stderr"], fmt="o", ms=4, color=col[z], capsize=2,
                    label=f"z = {d['z_reached'].iloc[0]:.2f}")
        f = res.extra["fits"][z]
        t = np.linspace(0, f.tau_m, 200)
        ax.plot(t, ellipse_L(t, f.L_m, f.tau_m), "-", color=col[z], lw=1)
    ax.set_xlabel(r"$\tau$")
    ax.set_ylabel(r"$L$")
    ax.set_title("(a) size of the force space; curves: ellipse fits")
    ax.legend(fontsize=7)
    ax = axs[0, 1]
    x = scal["L_m_pred"]
    # Birge-scaled errors (x sqrt(max(1, chi2/dof)) of each ellipse fit): the
    # ellipse law is only approximate (chi2/dof >> 1), so the unscaled
    # covariance errors understate the uncertainty of L_m and tau_m^fit
    ax.errorbar(x, scal["L_m"], yerr=_scaled(scal, "L_m"), fmt="o", mfc="none", color="k", capsize=2,
                label=r"$L_m$ (ellipse fit; error bars Birge-scaled)")
    xx = np.linspace(0, 1.05 * float(np.max(x)), 10)
    ax.plot(xx, xx, "-", color="C3", label=r"$\sqrt{N(z-4)}$")
    ax.set_xlabel(r"$\sqrt{N(z-z_c)}$ ($N$: non-rattlers)")
    ax.set_ylabel(r"$L_m$")
    ax.set_title(r"(c) error bars: $\sigma\sqrt{\max(1,\chi^2/\nu)}$", fontsize=9)
    ax.legend(fontsize=8)
    ax = axs[1, 0]
    x = scal["tau_m_pred"]
    ax.errorbar(x, scal["tau_m_fit"], yerr=_scaled(scal, "tau_m_fit"), fmt="o", mfc="none", color="k",
                capsize=2, label=r"$\tau_m$ (ellipse fit; error bars Birge-scaled)")
    ax.plot(x, scal["tau_m_exact"], "x", color="C0", label=r"$\tau_m$ (exact LP)")
    xx = np.linspace(0, 1.05 * float(np.max(x)), 10)
    ax.plot(xx, xx, "-", color="C3", label=r"$2(z-z_c)/z$")
    ax.set_xlabel(r"$2(z-z_c)/z$")
    ax.set_ylabel(r"$\tau_m$")
    ax.set_title(r"(d) error bars: $\sigma\sqrt{\max(1,\chi^2/\nu)}$", fontsize=9)
    ax.legend(fontsize=8)
    ax = axs[1, 1]
    for z in sorted(zeff["z_target"].unique()):
        d = zeff[zeff["z_target"] == z].sort_values("tau")
        ax.errorbar(d["tau"], d["z_eff"], yerr=d["z_eff_stderr"], fmt="o-", ms=3, color=col.get(z, "k"),
                    capsize=2, lw=0.8, label=f"z = {z:g}")
    ax.axhline(4.0, color="gray", ls=":", lw=1)
    ax.set_xlabel(r"$\tau$")
    ax.set_ylabel(r"$z_{\mathrm{eff}}$")
    ax.set_title(f"(e) threshold {zeff['threshold'].iloc[0]:g}" if len(zeff) else "(e)")
    ax.legend(fontsize=7)
    fig.suptitle("Fig. 4 (panel b, a sketch, left out)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, out_dir, NAME)
