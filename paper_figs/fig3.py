r"""Fig. 3: mean force per contact direction, fbar(phi), and b_2(tau).

(a) fbar(phi) at z = 5 and (b) at z = 6 for several tau, each with the fit
``1 + 2 tau sin 2phi - b_2 cos 4phi`` (one free parameter b_2); (b) also the
limit curve ``1 + 4/3 sin 2phi - 1/3 cos 4phi`` of the second-order bound
(derived in :func:`analysis.angular.limit_curve`, not typed in here).
(c, d) b_2(tau) at z = 5 and 6.

The points are the angle-bin means of the ``LabelMean`` observable with the
sampler's batch-means errors; the plotted fit is the weighted fit to those
bins (``method="bins"``; errors scaled by sqrt(chi2/dof) when it exceeds 1).
The per-contact regression (``method="contacts"``, whose sandwich error holds
the contact-to-contact scatter) is in the table too.

Snoeijer et al., PRL 96, 098001 (2006), doi:10.1103/PhysRevLett.96.098001.
"""

from __future__ import annotations

from .report import FigureResult, max_rel, save_figure
from .plan import Need, Tau

NAME = "fig3"
TITLE = "fbar(phi) at z = 5 and 6 with the b_2 fits; b_2(tau)"
OBSERVABLES = frozenset({"fbar"})


def needs(config) -> list:
    return [Need(float(z), Tau.abs(t), OBSERVABLES) for z in config.fig3_z for t in config.fig3_taus_for(z)]


def compute(config, data) -> FigureResult:
    import pandas as pd
    from analysis.angular import fbar_binned, fit_b2

    fb, b2, uncertain = [], [], []
    seen = set()
    for n in needs(config):
        v = data.get(n)
        if v.task.key in seen:  # two requested tau capped to the same value
            continue
        seen.add(v.task.key)
        net = data.network(n.z)
        r = v.result
        p = dict(z_target=float(n.z), z=float(net.z), tau=v.tau, tau_over_tau_m=v.tau_frac)
        fb.append(fbar_binned(r, net, name="fbar", params=p))
        bins = fit_b2(r, net, v.tau, method="bins", name="fbar", params=dict(z_target=float(n.z)))
        cont = fit_b2(r, net, v.tau, method="contacts", params=dict(z_target=float(n.z)))
        row = bins
        row["b2_contacts"] = float(cont["b2"].iloc[0])
        row["b2_contacts_stderr"] = float(cont["b2_stderr"].iloc[0])
        b2.append(row)
        if v.uncertain:
            uncertain.append(f"{v.describe()}: {v.uncertain}")
    fbar = pd.concat(fb, ignore_index=True)
    b2t = pd.concat(b2, ignore_index=True)
    for r in b2t.itertuples():
        if r.dof > 0 and r.chi2 / r.dof > 3:
            uncertain.append(f"b_2 fit at z = {r.z_target:g}, tau = {r.tau:.3g}: chi2/dof = "
                             f"{r.chi2 / r.dof:.3g} (one harmonic does not describe fbar; errors scaled)")
    what = [f"fbar at z = {r.z_target:g}, tau = {r.tau:.3g}, phi = {r.phi:.2f}" for r in fbar.itertuples()]
    mre, mwhat = max_rel(fbar["fbar"], fbar["fbar_stderr"], what)
    notes = ["Points: angle-bin means of fbar with the sampler's errors; curves: weighted fits of "
             "1 + 2 tau sin 2phi - b_2 cos 4phi to the bins (b2, b2_stderr_scaled); b2_contacts: "
             "the per-contact regression.",
             "Largest relative error is that of the plotted fbar points (b_2 itself can be ~0)."]
    return FigureResult(tables={"ab_fbar": fbar, "cd_b2": b2t}, max_rel_error=mre,
                        max_rel_error_what=mwhat, notes=notes, uncertain=uncertain,
                        extra={"zs": [float(z) for z in config.fig3_z]})


def draw(res: FigureResult, out_dir) -> list:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from analysis.angular import fbar_truncated, limit_curve

    fbar = res.tables["ab_fbar"]
    b2 = res.tables["cd_b2"]
    zs = res.extra["zs"]
    fig, axs = plt.subplots(2, len(zs), figsize=(4.6 * len(zs), 7), squeeze=False)
    phi = np.linspace(0, np.pi, 300)
    letters = "abcd"
    for k, z in enumerate(zs):
        ax = axs[0, k]
        d = fbar[fbar["z_target"] == z]
        taus = sorted(d["tau"].unique())
        for i, t in enumerate(taus):
            di = d[d["tau"] == t]
            c = f"C{i}"
            ax.errorbar(di["phi"], di["fbar"], yerr=di["fbar_stderr"], fmt="o", ms=3, color=c, capsize=1.5,
                        label=f"tau = {t:.3g}")
            row = b2[(b2["z_target"] == z) & np.isclose(b2["tau"], t)]
            if len(row):
                ax.plot(phi, fbar_truncated(phi, t, float(row["b2"].iloc[0])), "-", color=c, lw=1)
        if k == len(zs) - 1:
            lc = limit_curve(phi)
            ax.plot(lc["phi"], lc["fbar"], "k--", lw=1.2, label=(f"limit curve: tau = {float(lc['tau_m'].iloc[0]):.4g}, "
                                                    f"b_2 = {float(lc['b2'].iloc[0]):.4g}"))
        ax.axhline(0, color="gray", lw=0.5)
        ax.set_xticks([0, np.pi / 4, np.pi / 2, 3 * np.pi / 4, np.pi], ["0", "π/4", "π/2", "3π/4", "π"])
        ax.set_xlabel(r"$\phi$")
        ax.set_ylabel(r"$\bar f(\phi)$")
        ax.set_title(f"({letters[k]}) z = {z:g}", fontsize=10)
        ax.legend(fontsize=7)
        ax = axs[1, k]
        d = b2[b2["z_target"] == z].sort_values("tau")
        se = d["b2_stderr_scaled"] if "b2_stderr_scaled" in d else d["b2_stderr"]
        ax.errorbar(d["tau"], d["b2"], yerr=se, fmt="o-", color="k", capsize=2, ms=4, lw=0.8,
                    label="fit to angle bins")
        ax.errorbar(d["tau"], d["b2_contacts"], yerr=d["b2_contacts_stderr"], fmt="s", mfc="none",
                    color="C3", capsize=2, ms=4, label="per-contact regression")
        ax.axhline(0, color="gray", lw=0.5)
        ax.set_xlabel(r"$\tau$")
        ax.set_ylabel(r"$b_2$")
        ax.set_title(f"({letters[len(zs) + k]}) z = {z:g}", fontsize=10)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, out_dir, NAME)
