r"""The laws of the scaling study across N and z: tables, figure and report section.

From the per-(N, z) packing means of :func:`paper_figs.finite_size.summarise`:

* ``sd_tau_m_law``: the packing-to-packing sd of the exact tau_m against N,
  ``sd = A N^b`` per z, and the inverse-variance mean of b over z;
* ``extrapolation``: ``tau_m / (2(z-4)/z)``, ``L_m / sqrt(N (z-4))`` and the
  ellipse fit's ``tau_m / (2(z-4)/z)`` extrapolated to N -> infinity in 1/N
  and in 1/sqrt(N) (:func:`analysis.finite_size.extrapolate`), per z;
* ``z_c``: ``tau_m = A 2(z - z_c)/z`` and ``L_m = A sqrt(N (z - z_c))`` per N,
  z_c free and fixed at 4 (:func:`analysis.finite_size.fit_z_c`).

Every point of a fit is a packing mean with its two-level error (between
packings and sampling, :mod:`analysis.two_level`).  A mean over one packing
enters only when its packing spread is predicted from the other sizes
(``sd ~ N^b``, ``error_kind``): a single packing's sampling error says
nothing of the spread between packings and would weigh its point far beyond
its worth.  A fit that does not describe its data (chi2 probability below
0.01) says so (``describes_data``); no error is Birge-scaled above
chi2/dof = 3; both extrapolation forms are kept, with their difference as
the systematic error of the limit.

The figure (:func:`layout`, :func:`draw`): (a) ``tau_m / (2(z-4)/z)`` and (b) ``L_m / sqrt(N(z-4))`` against
``N^-p`` (p of the chosen form) with the extrapolations, (c) ``sd(tau_m)``
against N on log axes with the power laws, (d) ``tau_m`` against z per N with
the law ``2(z-4)/z`` and the z_c-free fit at the largest N.
"""

from __future__ import annotations

import math

__all__ = ["laws", "layout", "draw", "report_markdown", "closing_table", "FIGSIZE"]

#: (width, height) in inches of the study's figure
FIGSIZE = (10, 8)

#: Quantities extrapolated to N -> infinity (means over packings).
EXTRAPOLATED = ("tau_m_ratio", "L_m_ratio", "tau_m_fit_ratio")
LABELS = {"tau_m_ratio": r"$\tau_m / (2(z-4)/z)$", "L_m_ratio": r"$L_m / \sqrt{N(z-4)}$",
          "tau_m_fit_ratio": r"ellipse $\tau_m / (2(z-4)/z)$"}


#: ``error_kind`` of a mean whose error includes the packing spread (measured or predicted from other N).
WITH_SPREAD = ("packings", "1 packing, spread from other N")


def _usable(by, q):
    """Rows of ``by`` where the mean of q has a two-level error (the packing spread measured or predicted)."""
    import numpy as np

    m = by[f"{q}_error_kind"].isin(WITH_SPREAD) & np.isfinite(by[f"{q}_error"]) & (by[f"{q}_error"] > 0)
    return by[m]


def _sd_law(by, notes):
    import numpy as np
    import pandas as pd
    from analysis.errors import FitError
    from analysis.finite_size import power_law

    rows = []
    for z, g in by.groupby("z_target"):
        g = g[(g["tau_m_exact_K"] >= 3) & (g["tau_m_exact_sd"] > 0)]
        try:
            r = power_law(g["N"], g["tau_m_exact_sd"], g["tau_m_exact_sd_stderr"], what=f"sd(tau_m), z = {z:g}")
            rows.append(dict(z_target=float(z), **r))
        except FitError as e:
            notes.append(f"sd(tau_m) against N at z = {z:g}: no fit ({e})")
    t = pd.DataFrame(rows)
    use = t[np.isfinite(t["b_stderr_scaled"])] if len(t) else t
    if len(t) > len(use):
        notes.append("sd(tau_m) ~ N^b does not describe the packing spread at z = "
                     + ", ".join(f"{z:g}" for z in t.loc[~np.isfinite(t["b_stderr_scaled"]), "z_target"])
                     + " (chi2/dof > 3): left out of the mean of b")
    if len(use) >= 1:
        w = 1.0 / use["b_stderr_scaled"].to_numpy() ** 2
        b = float(np.sum(w * use["b"]) / np.sum(w))
        chi2 = float(np.sum(w * (use["b"] - b) ** 2))
        t = pd.concat([t, pd.DataFrame([dict(z_target=np.nan, b=b, b_stderr=float(1 / np.sqrt(np.sum(w))),
                                             chi2=chi2, dof=len(use) - 1, n_points=int(use["n_points"].sum()),
                                             combined=True)])], ignore_index=True)
    if len(t):
        t["combined"] = t.get("combined", pd.Series(False, index=t.index)).fillna(False).astype(bool)
    return t


def _extrapolations(by, notes):
    import pandas as pd
    from analysis.errors import FitError
    from analysis.finite_size import extrapolate

    parts = []
    for q in EXTRAPOLATED:
        for z, g in _usable(by, q).groupby("z_target"):
            if len(g) < 2:
                notes.append(f"{q} at z = {z:g}: {len(g)} size(s) with a packing spread, no extrapolation")
                continue
            try:
                parts.append(extrapolate(g["N"], g[f"{q}_mean"], g[f"{q}_error"],
                                         params=dict(quantity=q, z_target=float(z),
                                                     N_max=int(g["N"].max()))))
            except FitError as e:
                notes.append(f"{q} at z = {z:g}: no extrapolation ({e})")
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()


def _z_c_fits(by, notes):
    import pandas as pd
    from analysis.errors import FitError
    from analysis.finite_size import fit_z_c

    parts = []
    for N, g in by.groupby("N"):
        for law, q in (("tau_m", "tau_m_exact"), ("L_m", "L_m")):
            u = _usable(g, q)
            if len(u) < 2:
                continue
            try:
                parts.append(fit_z_c(u["z_mean"], u[f"{q}_mean"], u[f"{q}_error"], law=law,
                                     N=u["N_particles_mean"], params=dict(N=int(N))))
            except FitError as e:
                notes.append(f"z_c of {law} at N = {N}: no fit ({e})")
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()


def laws(by) -> dict:
    """``sd_tau_m_law``, ``extrapolation``, ``z_c`` tables of the per-(N, z) means, and ``_notes``."""
    notes: list = []
    return dict(sd_tau_m_law=_sd_law(by, notes), extrapolation=_extrapolations(by, notes),
                z_c=_z_c_fits(by, notes), _notes=notes)


# --------------------------------------------------------------------------- figure

def _colours(zs):
    from matplotlib import colormaps

    cmap = colormaps["viridis"]
    return {z: cmap(i / max(1, len(zs) - 1)) for i, z in enumerate(zs)}


def _chosen_power(ex, q) -> float:
    """The exponent p of the form chosen most often for q (1 if none is chosen)."""
    from analysis.finite_size import EXTRAPOLATIONS

    if ex.empty:
        return 1.0
    ch = ex[(ex["quantity"] == q) & ex["chosen"]]
    return EXTRAPOLATIONS[ch["form"].mode().iloc[0]] if len(ch) else 1.0


def _draw_ratio(ax, by, ex, q, col):
    import numpy as np

    p = _chosen_power(ex, q)
    for z, g in by.groupby("z_target"):
        g = g[g[f"{q}_K"] >= 1]
        if g.empty:
            continue
        x = g["N"].to_numpy(float) ** -p
        err = np.where(g[f"{q}_error_kind"].isin(WITH_SPREAD), g[f"{q}_error"], np.nan)
        lab = rf"$z \approx {g['z_mean'].mean():.2f}$"
        ax.errorbar(x, g[f"{q}_mean"], yerr=err, fmt="o", ms=4, color=col[z], capsize=2, label=lab)
        one = (g[f"{q}_K"] < 2).to_numpy()
        ax.plot(x[one], g[f"{q}_mean"][one], "o", ms=6, mfc="white", color=col[z])
        e = ex[(ex["quantity"] == q) & (ex["z_target"] == z) & (ex["form"] == _form_of(p))] if len(ex) else ex
        if len(e):
            r = e.iloc[0]
            xs = np.linspace(0.0, x.max() * 1.05, 50)
            ax.plot(xs, r.y_inf + r.c * xs, "-", lw=0.8, color=col[z])
            # the limit with its statistical error (Birge-scaled) and the spread of the two forms
            stat = r.y_inf_stderr_scaled if np.isfinite(r.y_inf_stderr_scaled) else np.nan
            ax.errorbar([0.0], [r.y_inf], yerr=[np.hypot(stat, r.forms_spread)], fmt="s", ms=5,
                        mfc=col[z] if r.describes_data else "white", color=col[z], capsize=2)
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(5))
    ax.ticklabel_format(axis="x", style="sci", scilimits=(-2, 2))
    ax.set_xlabel(r"$N^{-1}$" if p == 1.0 else r"$N^{-1/2}$")
    ax.set_ylabel(LABELS[q])
    ax.axhline(1.0, color="0.5", ls=":", lw=0.8)
    ax.set_xlim(left=-0.02 * ax.get_xlim()[1])


def _form_of(p: float) -> str:
    from analysis.finite_size import EXTRAPOLATIONS

    return next(k for k, v in EXTRAPOLATIONS.items() if v == p)


def _draw_sd(ax, by, sd, col):
    import numpy as np

    for z, g in by.groupby("z_target"):
        g = g[g["tau_m_exact_K"] >= 2]
        if g.empty:
            continue
        ax.errorbar(g["N"], g["tau_m_exact_sd"], yerr=g["tau_m_exact_sd_stderr"], fmt="o", ms=4,
                    color=col[z], capsize=2)
        r = sd[(sd["z_target"] == z)] if len(sd) else sd
        if len(r):
            r = r.iloc[0]
            Ns = np.geomspace(g["N"].min(), g["N"].max(), 20)
            ax.plot(Ns, r.A * Ns ** r.b, "-", lw=0.8, color=col[z], label=rf"$b = {r.b:.2f} \pm {r.b_stderr:.2f}$")
    ax.set_xscale("log")
    ax.set_yscale("log")
    Ns = sorted(by["N"].unique())
    ax.set_xticks(Ns, [str(int(n)) for n in Ns])
    ax.minorticks_off()
    ax.set_xlabel(r"$N$")
    ax.set_ylabel(r"packing sd of $\tau_m$")
    if ax.get_legend_handles_labels()[0]:          # no fit (e.g. one N): no legend
        ax.legend(fontsize=7, title=r"$\mathrm{sd} \propto N^{b}$", title_fontsize=7)


def _draw_tau_z(ax, by, zc):
    import numpy as np
    from matplotlib import colormaps

    Ns = sorted(by["N"].unique())
    cmap = colormaps["plasma"]
    for i, N in enumerate(Ns):
        g = by[by["N"] == N]
        ax.errorbar(g["z_mean"], g["tau_m_exact_mean"], yerr=g["tau_m_exact_error"], fmt="o", ms=3.5,
                    capsize=2, color=cmap(0.85 * i / max(1, len(Ns) - 1)), label=f"N = {N}")
    zs = np.linspace(4.0, float(by["z_mean"].max()) + 0.1, 50)
    ax.plot(zs, 2 * (zs - 4) / zs, "k--", lw=0.8, label=r"$2(z-4)/z$")
    if len(zc):
        f = zc[(zc["law"] == "tau_m") & zc["z_c_free"]]
        if len(f):
            r = f.sort_values("N").iloc[-1]
            zz = np.linspace(r.z_c, zs.max(), 50)
            ax.plot(zz, r.A * 2 * (zz - r.z_c) / zz, "k-", lw=0.8,
                    label=rf"N = {int(r.N)}: $z_c = {r.z_c:.3f} \pm {r.z_c_stderr:.3f}$")
    ax.set_xlabel(r"$z$ (reached)")
    ax.set_ylabel(r"$\tau_m$ (packing mean)")
    ax.legend(fontsize=7)


def layout(fig) -> dict:
    """The panels ``a``, ``b`` (top), ``c``, ``d`` (bottom) on ``fig``, laid out tight."""
    fig.set_layout_engine("tight")
    axs = fig.subplots(2, 2)
    return dict(zip("abcd", axs.flat))


def draw(study, axes: dict) -> None:
    """Draw the figure of a :class:`~paper_figs.finite_size.ScalingStudy` into the panels of :func:`layout`."""
    t = study.tables
    by = t["by_N_z"]
    col = _colours(sorted(by["z_target"].unique()))
    _draw_ratio(axes["a"], by, t["extrapolation"], "tau_m_ratio", col)
    axes["a"].legend(fontsize=7)
    _draw_ratio(axes["b"], by, t["extrapolation"], "L_m_ratio", col)
    _draw_sd(axes["c"], by, t["sd_tau_m_law"], col)
    _draw_tau_z(axes["d"], by, t["z_c"])
    for tag in "abcd":
        axes[tag].set_title(f"({tag})", loc="left", fontsize=9)
    axes["a"].figure.suptitle("Packing means with their two-level error (hollow: one packing); squares: "
                              "N -> infinity, bar with the spread of the two forms\n(hollow square: the form "
                              "does not describe the data)", fontsize=9)


# --------------------------------------------------------------------------- report

def closing_table(by):
    """``N | z | K | K_s | tau_m/(2(z-4)/z) | L_m/sqrt(N(z-4)) | sd(tau_m) | ellipse chi2/dof`` as text rows."""
    rows = []
    for r in by.sort_values(["z_target", "N"]).itertuples():
        L = "—" if r.L_m_ratio_K == 0 else _pm(r.L_m_ratio_mean, r.L_m_ratio_error,
                                              _KIND_MARK.get(r.L_m_ratio_error_kind, ""))
        ell = "—" if not (r.ellipse_dof > 0) else f"{r.ellipse_chi2_dof:.2f} ({int(r.ellipse_dof)} dof)"
        rows.append(f"| {r.N} | {r.z_mean:.3f} | {r.K} | {r.K_s} | {_pm(r.tau_m_ratio_mean, r.tau_m_ratio_error)} "
                    f"| {L} | {r.tau_m_exact_sd:.4f} | {ell} |")
    head = ("| N | z (reached) | K | K_s | tau_m/(2(z-4)/z) mean ± error | L_m/sqrt(N(z-4)) mean ± error "
            "| sd(tau_m) | ellipse chi2/dof |\n|---|---|---|---|---|---|---|---|")
    return head + "\n" + "\n".join(rows)


#: Marks of the closing table for a mean over one packing.
_KIND_MARK = {"1 packing, spread from other N": " (1 packing, spread from N^b)",
              "1 packing, error unknown": " (1 packing, error unknown)"}


def _pm(v, e, tail="") -> str:
    if not math.isfinite(v):
        return "—"
    if not math.isfinite(e) or e <= 0:
        return f"{v:.4f}{tail}"
    digits = max(1, 1 - int(math.floor(math.log10(e))))
    return f"{v:.{digits}f} ± {e:.{digits}f}{tail}"


def _extrapolation_md(ex) -> str:
    if ex.empty:
        return "No extrapolation could be made (fewer than two sizes with K >= 2)."
    lines = ["| quantity | z | form | N -> inf ± stat | spread of forms | chi2/dof | p | describes the data "
             "| chosen |", "|---|---|---|---|---|---|---|---|---|"]
    for r in ex.itertuples():
        stat = (_pm(r.y_inf, r.y_inf_stderr_scaled) if math.isfinite(r.y_inf_stderr_scaled)
                else f"{r.y_inf:.4f} (no error: the model fails)")
        lines.append(f"| {r.quantity} | {r.z_target:g} | {r.form} | {stat} | {r.forms_spread:.4f} "
                     f"| {r.chi2_dof:.2f} | {r.p_value:.3g} | {'yes' if r.describes_data else '**no**'} "
                     f"| {'yes' if r.chosen else ''} |")
    return "\n".join(lines)


def _zc_md(zc) -> str:
    if zc.empty:
        return "No z_c fit could be made."
    lines = ["| law | N | z_c | A | chi2/dof | describes the data |", "|---|---|---|---|---|---|"]
    for r in zc.itertuples():
        z = _pm(r.z_c, r.z_c_stderr) if r.z_c_free else "4 (fixed)"
        lines.append(f"| {r.law} | {r.N} | {z} | {_pm(r.A, r.A_stderr)} | {r.chi2_dof:.2f} "
                     f"| {'yes' if r.describes_data else '**no**'} |")
    return "\n".join(lines)


def _sd_md(sd) -> str:
    if sd.empty:
        return "No power law of sd(tau_m) could be fitted."
    lines = ["| z | b (sd ∝ N^b) | chi2/dof |", "|---|---|---|"]
    for r in sd.itertuples():
        z = "all (weighted mean)" if bool(getattr(r, "combined", False)) else f"{r.z_target:g}"
        chi = r.chi2 / r.dof if r.dof > 0 else float("nan")
        lines.append(f"| {z} | {_pm(r.b, r.b_stderr)} | {chi:.2f} |")
    return "\n".join(lines)


def report_markdown(study, command: str = "") -> str:
    """The study's report: settings, the closing table, the laws, the cost and the notes."""
    s, c = study.settings, study.cost
    by = study.tables["by_N_z"]
    parts = [
        "# Finite-size scaling of the force-network ensemble over packings", "",
        f"Command: `{command or '(library call)'}`", "",
        f"Sizes N = {', '.join(map(str, s.Ns))}; target z = {', '.join(f'{z:g}' for z in s.z_values)}; "
        f"K = {', '.join(map(str, s.K_list()))} packings per (N, z) (exact interval by LP), "
        f"K_s = {', '.join(map(str, s.Ks_list()))} of them sampled at tau/tau_m = "
        f"{', '.join(f'{f:g}' for f in s.tau_fractions)} (N <= {s.ellipse_max_N}; tau = 0 only above).", "",
        "Errors: `mean ± error` is the two-level mean over packings and the error of the mean over all "
        "packings of that (N, z), from the between-packing variance (REML) and each packing's sampling "
        "error (Hartung-Knapp). A mean over one packing is marked: its error is its sampling error "
        "with a packing spread predicted by sd ~ N^b from the other sizes, or unknown. `by_N_z.csv` "
        "gives the parts apart (`*_between_sd` with its interval, `*_sem`, `*_sampling_stderr`). z is "
        "the reached coordination of the non-rattler network and N the number of its grains.", "",
        "## Per (N, z)", "", closing_table(by), "",
        "## Packing-to-packing spread of tau_m against N", "", _sd_md(study.tables["sd_tau_m_law"]), "",
        "## Prefactors extrapolated to N -> infinity", "",
        "y(N) = y_inf + c N^-p with p = 1 and p = 1/2. The statistical error is scaled by "
        "sqrt(max(1, chi2/dof)) up to chi2/dof = 3 and withheld above (the model fails); a form "
        "describes the data when p >= 0.01; the spread of the two forms' limits is the systematic error "
        "of the extrapolation; a form is chosen only when its chi2 is lower by 4 or more and it "
        "describes the data.", "", _extrapolation_md(study.tables["extrapolation"]), "",
        "## z_c free and fixed at 4", "", _zc_md(study.tables["z_c"]), "",
        "## Cost", "",
        f"{c['packings']} packings, {c['ensembles']} ensembles ({c['computed']} tasks computed, the rest "
        f"from the cache); {c['wall_seconds']:.0f} s wall; task CPU: packings {c['packing_cpu_seconds']:.0f} s, "
        f"ensembles {c['sampling_cpu_seconds']:.0f} s (cached tasks count the CPU they took when computed).", ""]
    if study.notes:
        parts += ["## Not to be read as certain", ""] + [f"- {n}" for n in study.notes] + [""]
    return "\n".join(parts)
