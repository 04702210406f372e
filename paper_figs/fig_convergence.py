r"""Extra figure and table: error against run time for the estimates the figures rest on.

For each point of ``config.convergence_points`` (z, tau/tau_m), independent
runs with budgets ``b * time_per_task`` (``b`` in ``config.convergence_budgets``),
each running its whole budget (no target-error stop), give L and the sampler's own
standard error; the error should fall like ``1/sqrt(t)``, and the spread of
the shorter runs around the inverse-variance pooled value should match their
reported errors (pulls of order 1).  The slope of log(error) against
log(CPU-s) is fitted and reported.  Every other ensemble of the build is
shown too (grey), with its relative error of L against its CPU time.
"""

from __future__ import annotations

from .report import FigureResult, max_rel, save_figure
from .tasks import Need, Tau

NAME = "convergence"
TITLE = "Error against run time of the L estimates"
REQUIRES = ("analysis.size.size_row",)


def needs(config) -> list:
    out = []
    for z, f in config.convergence_points:
        for i, b in enumerate(config.convergence_budgets):
            # independent repeats (own seeds) that run their whole budget: a run that
            # stops at the target error would not show how the error falls with time
            out.append(Need(float(z), Tau.frac(f), frozenset(), replicate=i + 1, budget=float(b),
                            stop_at_target=False))
    return out


def compute(config, data) -> FigureResult:
    import numpy as np
    import pandas as pd
    from analysis.size import size_row

    rows, uncertain = [], []
    for n in needs(config):
        v = data.get(n)
        r = size_row(v.as_result(), v.tau, params=dict(z_target=float(n.z), tau_over_tau_m=n.tau.value,
                                                       budget_s=v.task.time_budget, replicate=n.replicate))
        rows.append(r)
        if v.uncertain:
            uncertain.append(f"{v.describe()} (budget {v.task.time_budget:g} s): {v.uncertain}")
    lad = pd.concat(rows, ignore_index=True)
    slopes = []
    for (z, f), d in lad.groupby(["z_target", "tau_over_tau_m"]):
        w = 1.0 / d["L_stderr"] ** 2
        pooled = float(np.sum(w * d["L"]) / np.sum(w))
        pooled_se = float(np.sqrt(1.0 / np.sum(w)))
        lad.loc[d.index, "L_pooled"] = pooled
        lad.loc[d.index, "pull_vs_pooled"] = (d["L"] - pooled) / np.sqrt(np.maximum(d["L_stderr"] ** 2 - pooled_se ** 2, 1e-300))
        t = d["cpu_time"].to_numpy(float)
        e = d["L_rel_error"].to_numpy(float)
        ok = (t > 0) & (e > 0)
        slope = float(np.polyfit(np.log(t[ok]), np.log(e[ok]), 1)[0]) if ok.sum() >= 2 else None
        slopes.append(dict(z_target=z, tau_over_tau_m=f, n_runs=len(d), slope_log_err_vs_log_cpu=slope,
                           expected_slope=-0.5, L_pooled=pooled, L_pooled_stderr=pooled_se,
                           chi2_vs_pooled=float(np.sum(((d["L"] - pooled) / d["L_stderr"]) ** 2)),
                           dof=len(d) - 1))
    allr = []
    for v in data.samples.values():
        if v.exact:
            continue
        allr.append(dict(z=v.z, tau=v.tau, tau_over_tau_m=v.tau_frac, replicate=v.task.replicate,
                         budget_s=v.task.time_budget, cpu_s=float(v.p.get("cpu_time", np.nan)),
                         L=v.L, L_stderr=v.L_stderr, rel_err_L=v.rel_err_L, rhat=float(v.p["rhat"]),
                         ess=float(v.p["ess"]), converged=bool(v.p["converged"]),
                         stopped_by=str(v.p["stopped_by"])))
    every = pd.DataFrame(allr).sort_values(["z", "tau", "budget_s"], ignore_index=True)
    what = [f"L at z = {r.z_target:g}, {r.tau_over_tau_m:g} tau_m, budget {r.budget_s:g} s" for r in lad.itertuples()]
    mre, mwhat = max_rel(lad["L"], lad["L_stderr"], what)
    notes = ["Shorter runs are independent repeats (own seeds), not prefixes of the long run.",
             "pull_vs_pooled = (L - L_pooled) / sqrt(se^2 - se_pooled^2): should be of order 1 if the "
             "reported errors are honest."]
    return FigureResult(tables={"ladder": lad, "slopes": pd.DataFrame(slopes), "all_ensembles": every},
                        max_rel_error=mre, max_rel_error_what=mwhat, notes=notes, uncertain=uncertain)


def draw(res: FigureResult, out_dir) -> list:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    lad = res.tables["ladder"]
    every = res.tables["all_ensembles"]
    fig, ax = plt.subplots(figsize=(6, 4.5))
    ax.loglog(every["cpu_s"], every["rel_err_L"], ".", color="0.6", label="every ensemble of the build")
    for k, ((z, f), d) in enumerate(lad.groupby(["z_target", "tau_over_tau_m"])):
        d = d.sort_values("cpu_time")
        ax.loglog(d["cpu_time"], d["L_rel_error"], "o-", color=f"C{k}", label=f"z = {z:g}, tau = {f:g} tau_m")
        t = d["cpu_time"].to_numpy(float)
        e = d["L_rel_error"].to_numpy(float)
        ref = e[-1] * np.sqrt(t[-1] / t)
        ax.loglog(t, ref, ":", color=f"C{k}", lw=1)
    ax.set_xlabel("CPU seconds per ensemble")
    ax.set_ylabel("relative standard error of L (sampler's own)")
    ax.set_title("error against run time (dotted: 1/sqrt(t))", fontsize=10)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, out_dir, NAME)
