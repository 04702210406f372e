r"""Fig. 4: size of the force space and yielding.

(a) L(tau) for every z with the ellipse fits ``(L/L_m)^2 + (tau/tau_m)^2 = 1``;
(c) L_m against ``sqrt(N (z - 4))``; (d) tau_m (ellipse fit, and the exact LP
value) against ``2 (z - 4)/z``; (e) z_eff(tau).  Panel (b) of the paper is a
sketch (a sphere cut by constant-tau planes) and is left out.

Snoeijer et al., PRL 96, 098001 (2006), doi:10.1103/PhysRevLett.96.098001.

Draws on: the ensembles at tau = f tau_m for every z and every f of
``config.tau_fractions`` with the ``zeff`` observable (L comes from the
always-on moments).  At tau = tau_m, F_tau is the optimal face of the yield
LP (:func:`yielding.force_space`): L there is that face's own size, sampled
when the face has dim > 0 and exactly 0 when it is a single network.  The
ellipse fits use the points below tau_m only.

Beyond the paper (one packing per z there): ``config.spread_packings`` extra
packings per z (:func:`needs_packings`; their exact yield interval only, no
sampling) give the packing-to-packing spread of the exact tau_m.  Panel (d)
then also draws the mean over the main and the extra packings with the
packing standard deviation as error bar, the table ``tau_m_spread`` gives it
per z, ``tau_m_spread_packings`` lists every packing, and
``tau_m_spread_fit`` fits ``tau_m = a 2(z-4)/z`` over the per-packing values
with the packing spread of each z as their error.
"""

from __future__ import annotations

import math

from .report import FigureResult, max_rel, save_figure
from .plan import Need, Tau, plan_spread_packings

NAME = "fig4"
TITLE = "L(tau) with ellipse fits, L_m and tau_m scalings, z_eff(tau)"
OBSERVABLES = frozenset({"zeff"})


def needs(config) -> list:
    """One ensemble per (z, tau fraction), measuring z_eff (no histograms, no fbar)."""
    return [Need(float(z), Tau.frac(f), OBSERVABLES) for z in config.z_values for f in config.tau_fractions]


def needs_packings(config) -> list:
    """The extra packings of the tau_m spread: ``config.spread_packings`` per z (LP only).

    Returns
    -------
    list of PackingTask
        Empty when ``config.spread_packings == 0``.
    """
    return plan_spread_packings(config)


#: Per-packing quantities combined over the packings of one z (names as in
#: :func:`paper_figs.codecs.exact_row`).
SPREAD_VALUES = ("z", "tau_m_exact", "tau_m_pred", "tau_m_ratio", "tau_min_exact",
                 "z_vertex_at_tau_m", "zero_in_interval")


def spread_packings_table(config, data):
    """One row per packing (the main one, then the extra ones) of every z, and what is missing.

    Returns
    -------
    table : pandas.DataFrame
        ``z_target, role ("main" | "extra"), seed, z, N_particles, tau_min_exact,
        tau_m_exact, tau_m_pred = 2(z-4)/z, tau_m_ratio = tau_m_exact / tau_m_pred``
        (each packing's own z), ``z_vertex_at_tau_m`` (2 (contacts with f > 1e-6) / (all
        non-rattler particles) at the LP vertex that carries tau_m), ``zero_in_interval, LP_status``,
        ``packing_s, yield_s`` (wall seconds of its generation and of its two LPs).
    problems : list of str
        Extra packings that failed, LPs that did not end OPTIMAL.
    """
    import pandas as pd
    from .codecs import exact_row

    extra = {}
    for t in needs_packings(config):
        extra.setdefault(float(t.z), []).append(t)
    rows, problems = [], []
    for z in config.z_values:
        z = float(z)
        entries = [("main", int(config.seed), data.packing(z))]
        for t in extra.get(z, []):
            pk = data.packing_of(t)
            if pk is None:
                problems.append(f"{t.label()} failed ({data.packing_errors.get(t.key, 'no result')}): "
                                "left out of the tau_m spread")
                continue
            entries.append(("extra", int(t.seed), pk))
        for role, seed, pk in entries:
            ex = exact_row(pk)
            if not (math.isfinite(ex["tau_min_exact"]) and math.isfinite(ex["tau_m_exact"])):
                # an LP that gave no interval: no number to average (never a silent nan)
                problems.append(f"z = {z:g}, seed {seed}: no finite yield interval (LP status "
                                f"{pk['yield_status']}): left out of the tau_m spread")
                continue
            rows.append(dict(z_target=z, role=role, seed=seed, **ex, packing_s=float(pk["packing_seconds"]),
                             yield_s=float(pk["yield_seconds"])))
            if str(pk["yield_status"]) != "OPTIMAL" and role == "extra":
                problems.append(f"z = {z:g}, seed {seed}: tau_m LP status {pk['yield_status']}")
    return pd.DataFrame(rows), problems


def spread_summary(per):
    """Per-z spread of the per-packing values (:func:`analysis.ensemble.combine_packings`).

    Parameters
    ----------
    per : pandas.DataFrame
        :func:`spread_packings_table`.

    Returns
    -------
    pandas.DataFrame
        One row per z: ``z_target, n_packings, z_mean, tau_m_main`` (the main
        packing's exact tau_m), ``tau_m_mean, tau_m_sd`` (packing
        standard deviation, ddof = 1), ``tau_m_sem = sd / sqrt(n)``,
        ``tau_m_ratio_mean, tau_m_ratio_sem`` (tau_m / (2(z-4)/z), own z),
        ``tau_min_mean, tau_min_sd, z_vertex_mean, z_vertex_sd,
        frac_zero_in_interval`` and the abscissa of panel (d)
        ``tau_m_pred_mean, tau_m_pred_sd`` (2(z-4)/z over the packings).
    """
    import pandas as pd
    from analysis.ensemble import combine_packings

    d = per.assign(zero_in_interval=per["zero_in_interval"].astype(float))
    comb = combine_packings(d, list(SPREAD_VALUES), by=("z_target",))
    rows = []
    for z, g in comb.groupby("z_target", sort=True):
        q = g.set_index("quantity")
        main = per[(per["z_target"] == z) & (per["role"] == "main")]
        rows.append(dict(
            z_target=float(z), n_packings=int(q.loc["tau_m_exact", "n_packings"]),
            z_mean=q.loc["z", "mean"], tau_m_main=float(main["tau_m_exact"].iloc[0]),
            tau_m_mean=q.loc["tau_m_exact", "mean"], tau_m_sd=q.loc["tau_m_exact", "packing_std"],
            tau_m_sem=q.loc["tau_m_exact", "packing_sem"],
            tau_m_ratio_mean=q.loc["tau_m_ratio", "mean"], tau_m_ratio_sem=q.loc["tau_m_ratio", "packing_sem"],
            tau_min_mean=q.loc["tau_min_exact", "mean"], tau_min_sd=q.loc["tau_min_exact", "packing_std"],
            z_vertex_mean=q.loc["z_vertex_at_tau_m", "mean"],
            z_vertex_sd=q.loc["z_vertex_at_tau_m", "packing_std"],
            frac_zero_in_interval=q.loc["zero_in_interval", "mean"],
            tau_m_pred_mean=q.loc["tau_m_pred", "mean"], tau_m_pred_sd=q.loc["tau_m_pred", "packing_std"]))
    return pd.DataFrame(rows)


def spread_fit(per, summary):
    """``tau_m = a 2(z-4)/z`` over every packing, each with its z's packing sd as error.

    Weighted least squares through the origin
    (:func:`analysis.scaling.fit_proportional`) of the per-packing exact tau_m
    against each packing's own 2(z-4)/z; a z with fewer than two packings
    (no sd) is left out.

    Returns
    -------
    pandas.DataFrame
        One row: ``law, error`` (what the point errors are) and the columns of
        :func:`~analysis.scaling.fit_proportional` (``A, A_stderr, A_stderr_scaled,
        chi2, dof, chi2_dof, rms_rel_dev, n_points``), ``n_z``.
    """
    import numpy as np
    import pandas as pd
    from analysis.scaling import fit_proportional

    sd = summary.set_index("z_target")["tau_m_sd"]
    err = per["z_target"].map(sd).to_numpy(float)
    ok = np.isfinite(err) & (err > 0)
    r = fit_proportional(per.loc[ok, "tau_m_pred"].to_numpy(float), per.loc[ok, "tau_m_exact"].to_numpy(float),
                         err[ok], what="tau_m (LP, every packing) scaling")
    return pd.DataFrame([dict(law="tau_m_exact (every packing) = A 2(z-4)/z",
                              error="packing sd of its z (ddof = 1)", **r,
                              n_z=int(per.loc[ok, "z_target"].nunique()))])


def size_and_fit(items, tau_m: float, params=None):
    """``(size table, ellipse fit)`` of one packing's tau sweep (Fig. 4a, and the scaling study).

    Parameters
    ----------
    items : sequence of (tau, SampleResult)
        Every ensemble of the sweep, tau_m included; a result of dimension 0
        is a single force network (L = 0 exactly).
    tau_m : float
        The exact (LP) tau_m.
    params : mapping, optional
        Added to every row.

    Returns
    -------
    table : pandas.DataFrame
        :func:`analysis.size_sweep` in tau order (``exact``: a single
        network) with ``tau_over_tau_m`` and ``endpoint`` (tau = tau_m, the
        optimal face of the yield LP).
    fit : EllipseFit
        Fitted to the rows below tau_m.
    """
    from analysis.ellipse import fit_ellipse
    from analysis.size import size_sweep

    items = sorted(items, key=lambda it: it[0])
    table = size_sweep([(t, r if r.dim > 0 else None) for t, r in items], params=params)
    table["tau_over_tau_m"] = table["tau"] / tau_m
    table["endpoint"] = table["tau"] == tau_m
    return table, fit_ellipse(table[~table["endpoint"]], tau_m_exact=tau_m)


def z_eff_table(items, network, params=None):
    """:func:`analysis.z_eff_sweep` of ``(tau, SampleResult)`` items in tau order; a result of
    dimension 0 (a single network) enters as its forces (exact z_eff)."""
    import numpy as np
    from analysis.coordination import z_eff_sweep

    items = sorted(items, key=lambda it: it[0])
    return z_eff_sweep([(t, r if r.dim > 0 else np.asarray(r.mean)) for t, r in items], network,
                       params=params)


def sweep(config, data, z, need_list):
    """``(size table, ellipse fit, views)`` of one z from the ensembles of ``need_list``
    (:func:`size_and_fit`; views in tau order)."""
    views = [data.get(n) for n in need_list if float(n.z) == float(z)]
    views = sorted({v.task.key: v for v in views}.values(), key=lambda v: v.tau)
    pk = data.packing(z)
    params = dict(N=config.N, z=float(z), z_reached=float(pk["z_reached"]))
    table, fit = size_and_fit([(v.tau, v.result) for v in views], float(pk["tau_max"]), params)
    return table, fit, views


def compute(config, data) -> FigureResult:
    import numpy as np
    import pandas as pd
    from analysis.coordination import DEFAULT_THRESHOLD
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
        zeffs.append(z_eff_table([(v.tau, v.result) for v in views], data.network(z),
                                 params=dict(z_target=float(z))))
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
    tables_spread = {}
    if int(config.spread_packings) > 0:
        per, problems = spread_packings_table(config, data)
        uncertain.extend(problems)
        summ = spread_summary(per)
        tables_spread = {"tau_m_spread": summ, "tau_m_spread_fit": spread_fit(per, summ),
                         "tau_m_spread_packings": per}
    notes = ["Panel (b) of the paper is a schematic sketch (a sphere cut by constant-tau planes): "
             "left out.",
             "At tau = tau_m, F_tau is the optimal face of the yield LP: L there (endpoint = yes) is "
             "the face's own size, sampled when the face has dim > 0 and 0 exactly when it is a "
             "single network (exact = yes). The ellipse fits use the points below tau_m only and "
             "are compared with the LP tau_m.",
             f"z_eff (panel e, the paper's definition): 2 (contacts with f >= {DEFAULT_THRESHOLD:g} "
             "x the mean force) / (all non-rattler particles), averaged over the ensemble; the "
             "sensitivity table gives it at other thresholds.",
             "Panels (c, d) draw the Birge-scaled errors of L_m and tau_m^fit "
             "(L_m_stderr_scaled, tau_m_fit_stderr_scaled: the fit's error times "
             "sqrt(max(1, chi2/dof))); the unscaled ones are in the table too."]
    if tables_spread:
        notes.append(
            f"Beyond the paper: tau_m_spread combines the exact (LP) tau_m of the main packing and "
            f"{int(config.spread_packings)} extra packing(s) per z (same N, z, potential; other seeds; "
            "never sampled). sd: packing standard deviation (ddof = 1); sem = sd / sqrt(n_packings); "
            "tau_m_ratio = tau_m / (2(z-4)/z) with each packing's own z; z_vertex = 2 (contacts "
            "with f > 1e-6) / (all non-rattler particles) at the LP vertex that carries tau_m (the "
            "particles left without force-carrying contacts counted); frac_zero_in_interval: the share of "
            "packings whose [tau_min, tau_m] contains tau = 0. Panel (d) draws the mean with the sd "
            "as error bar, and the fit with its Birge-scaled error A_stderr_scaled. tau_m_spread_fit "
            "fits every packing's tau_m with its z's sd as error; cd_scaling_fits fits the main "
            "packing of each z only.")
    return FigureResult(
        tables={"a_L_of_tau": size, "a_ellipse_fits": ell, "cd_scaling": scal, "cd_scaling_fits": laws,
                "e_z_eff": zref, "e_z_eff_all_thresholds": zeff, **tables_spread},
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
    sp = res.tables.get("tau_m_spread")
    spread = sp is not None and len(sp) > 0
    ax.errorbar(x, scal["tau_m_fit"], yerr=_scaled(scal, "tau_m_fit"), fmt="o", mfc="none", color="k",
                capsize=2, label=r"$\tau_m$ (ellipse fit; Birge-scaled)" if spread
                else r"$\tau_m$ (ellipse fit; error bars Birge-scaled)")
    ax.plot(x, scal["tau_m_exact"], "x", color="C0",
            label=r"$\tau_m$ (exact LP), main packing" if spread else r"$\tau_m$ (exact LP)")
    xx = np.linspace(0, 1.05 * float(np.max(x)), 10)
    ax.plot(xx, xx, "-", color="C3", label=r"$2(z-z_c)/z$")
    if spread:
        ns = sorted(set(int(n) for n in sp["n_packings"]))
        n_lab = str(ns[0]) if len(ns) == 1 else f"{ns[0]}-{ns[-1]}"
        # x: the mean of each packing's own 2(z-4)/z (its z scatters a little too)
        ax.errorbar(sp["tau_m_pred_mean"], sp["tau_m_mean"], yerr=sp["tau_m_sd"], xerr=sp["tau_m_pred_sd"],
                    fmt="s", ms=4, color="C2", capsize=3, zorder=3,
                    label=rf"$\tau_m$ (exact LP), mean of {n_lab} packings $\pm$ sd")
        fit = res.tables["tau_m_spread_fit"].iloc[0]
        ax.plot(xx, fit["A"] * xx, "--", color="C2", lw=1,
                label=rf"fit $a\,2(z-z_c)/z$: $a = {fit['A']:.3f} \pm {fit['A_stderr_scaled']:.3f}$")
        ax.set_title(r"(d) circles: $\sigma\sqrt{\max(1,\chi^2/\nu)}$; squares: packing sd",
                     fontsize=9)
        # the points lie below the diagonal: the upper left corner is free (with some headroom)
        top = max(float(np.max(xx)), float(np.nanmax(sp["tau_m_mean"] + sp["tau_m_sd"])))
        ax.set_ylim(-0.03 * top, 1.12 * top)
        ax.legend(fontsize=7, loc="upper left")
    else:
        ax.set_title(r"(d) error bars: $\sigma\sqrt{\max(1,\chi^2/\nu)}$", fontsize=9)
        ax.legend(fontsize=8)
    ax.set_xlabel(r"$2(z-z_c)/z$")
    ax.set_ylabel(r"$\tau_m$")
    ax = axs[1, 1]
    for z in sorted(zeff["z_target"].unique()):
        d = zeff[zeff["z_target"] == z].sort_values("tau")
        ax.errorbar(d["tau"], d["z_eff"], yerr=d["z_eff_stderr"], fmt="o-", ms=3, color=col.get(z, "k"),
                    capsize=2, lw=0.8, label=f"z = {z:g}")
    ax.axhline(4.0, color="gray", ls=":", lw=1)
    ax.set_xlabel(r"$\tau$")
    ax.set_ylabel(r"$z_{\mathrm{eff}}$ (all non-rattler particles)")
    ax.set_title(rf"(e) $z_{{\mathrm{{eff}}}}$: $f \geq {zeff['threshold'].iloc[0]:g}\,\langle f\rangle$, "
                 "ensemble mean" if len(zeff) else "(e)", fontsize=9)
    ax.legend(fontsize=7)
    fig.suptitle("Fig. 4 (panel b, a sketch, left out)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, out_dir, NAME)
