r"""Extra figure and table: error against run time for the estimates the figures rest on.

For each point (z, tau/tau_m) of ``Settings.z`` and ``Settings.tau_fractions`` one task first
samples the ensemble as usual (first pass, continued until converged within
``max_time_per_task``): that is the warm-up.  It then continues the *same*
chains (the sampler's exact continuation, no new burn-in) once per rung of
``Settings.budgets`` (fractions of ``time_per_task``), each rung
running its whole length without the target-error stop and estimated from its
own samples only.  Starting from mixed chains, every rung long enough for the
sampler's convergence test (R-hat < 1.01, ESS >= 400) gives a finite error, so
the ladder shows the ``1/sqrt(t)`` regime instead of the burn-in transient;
the rungs cost one run per rung, with no burn-in repeated.  Relative error
of L against the rung's CPU time is drawn with the ``1/sqrt(t)`` law fitted to
the converged rungs (slope fixed), and the free slope of log(error) against
log(CPU-s) is reported; the spread of the rungs around their inverse-variance
pooled L should match their errors (pulls of order 1).  Every other ensemble
of the build is shown too (grey).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from .errors import ConfigError
from .report import max_rel
from .run.figure import FigureResult, FigureSettings
from .run.plan import Need, Tau

NAME = "convergence"
TITLE = "Error against run time of the L estimates"
FIGSIZE = (6.4, 4.8)


@dataclass(frozen=True)
class Settings(FigureSettings):
    """What the convergence figure measures.

    Attributes
    ----------
    z, tau_fractions : tuple of float
        The points whose error against run time is shown: entry k is the
        ensemble at ``z[k]`` and ``tau = tau_fractions[k] tau_m``.
    budgets : tuple of float
        Rung lengths of the ladder as fractions of ``time_per_task``: after a
        warm-up (a normal task, continued until converged within
        ``max_time_per_task``), each rung continues the same chains for its
        length without the target-error stop and is estimated from its own
        samples only.
    """

    PRESETS: ClassVar[dict] = {"quick": {"z": (5.0,), "tau_fractions": (0.0,), "budgets": (0.25, 0.5, 1.0)},
                               "tiny": {"z": (5.0,), "tau_fractions": (0.0,), "budgets": (0.5, 1.0)}}
    z: tuple[float, ...] = (5.0, 5.0)
    tau_fractions: tuple[float, ...] = (0.0, 0.8)
    budgets: tuple[float, ...] = (0.0625, 0.125, 0.25, 0.5)

    def __post_init__(self):
        if len(self.z) != len(self.tau_fractions):
            raise ConfigError(f"convergence: z and tau_fractions pair up, got {len(self.z)} z and "
                              f"{len(self.tau_fractions)} tau fractions")
        if not all(0.0 <= float(f) <= 1.0 for f in self.tau_fractions):
            raise ConfigError(f"convergence: tau_fractions must lie in [0, 1], got {self.tau_fractions}")
        if not all(float(b) > 0.0 for b in self.budgets):
            raise ConfigError(f"convergence: budgets must be > 0, got {self.budgets}")


def tasks(config, settings) -> list:
    """One ladder task per point of ``settings`` (no observables beyond the moments)."""
    return [Need.of(float(z), Tau.frac(float(f)), replicate=1, ladder=tuple(settings.budgets))
            for z, f in zip(settings.z, settings.tau_fractions)]


def ladder_table(view, params: dict):
    """The rungs of one ladder task as a DataFrame (one row per rung)."""
    import numpy as np
    import pandas as pd

    p = view.p
    if "ladder_L2" not in p:
        return pd.DataFrame()
    L2 = np.asarray(p["ladder_L2"], float)
    se2 = np.asarray(p["ladder_L2_stderr"], float)
    L = np.sqrt(np.maximum(L2, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        Lse = np.where(L > 0, se2 / (2 * L), np.inf)
    conv = np.asarray(p["ladder_converged"], float) > 0.5
    d = pd.DataFrame(dict(rung=np.arange(1, L.size + 1), budget=np.asarray(p["ladder_budget"], float),
                          cpu_time=np.asarray(p["ladder_cpu_time"], float),
                          wall_time=np.asarray(p["ladder_wall_time"], float),
                          n_samples=np.asarray(p["ladder_n_samples"], float).astype(int),
                          L2=L2, L2_stderr=se2, L=L, L_stderr=Lse, L_rel_error=Lse / L,
                          rhat=np.asarray(p["ladder_rhat"], float), ess=np.asarray(p["ladder_ess"], float)))
    for k, v in reversed(list(params.items())):
        d.insert(0, k, v)
    d["converged"] = conv   # last column: a rung that did not converge reads "| NO |"
    return d


def compute(config, settings, data) -> FigureResult:
    import numpy as np
    import pandas as pd

    rows, uncertain, notes = [], [], []
    budget_unit = "steps" if config.n_steps is not None else "s"
    for n in tasks(config, settings):
        v = data.get(n)
        if v.uncertain:
            uncertain.append(f"warm-up of the ladder at {v.describe()}: {v.uncertain}")
        d = ladder_table(v, dict(z_target=float(n.z), tau_over_tau_m=n.tau.value, tau=v.tau,
                                 warmup_L=v.L, warmup_cpu_s=float(v.p["sampler_cpu_time"]),
                                 warmup_passes=int(v.p["passes"])))
        for r in d.itertuples():
            if not r.converged:
                notes.append(f"z = {n.z:g}, {n.tau.value:g} tau_m: rung {r.rung} ({r.budget:g} {budget_unit}) "
                             f"did not converge (R-hat {r.rhat:.4g}, ESS {r.ess:.0f}): drawn hollow, "
                             "not in the fits")
        rows.append(d)
    lad = pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()
    slopes = []
    for (z, f), d in lad.groupby(["z_target", "tau_over_tau_m"]) if len(lad) else []:
        ok = d["converged"].to_numpy(bool) & np.isfinite(d["L_stderr"].to_numpy(float))
        dc = d[ok]
        row = dict(z_target=z, tau_over_tau_m=f, n_rungs=len(d), n_converged=int(ok.sum()),
                   slope_log_err_vs_log_cpu=None, slope_stderr=None, expected_slope=-0.5,
                   sqrt_law_amplitude=None, L_pooled=None, L_pooled_stderr=None,
                   chi2_vs_pooled=None, dof=max(int(ok.sum()) - 1, 0))
        if ok.sum() >= 1:
            t = dc["cpu_time"].to_numpy(float)
            e = dc["L_rel_error"].to_numpy(float)
            # the 1/sqrt(t) law fitted with its slope fixed: e = A / sqrt(t)
            row["sqrt_law_amplitude"] = float(np.exp(np.mean(np.log(e) + 0.5 * np.log(t))))
            w = 1.0 / dc["L_stderr"] ** 2
            pooled = float(np.sum(w * dc["L"]) / np.sum(w))
            pooled_se = float(np.sqrt(1.0 / np.sum(w)))
            row.update(L_pooled=pooled, L_pooled_stderr=pooled_se,
                       chi2_vs_pooled=float(np.sum(((dc["L"] - pooled) / dc["L_stderr"]) ** 2)))
            lad.loc[dc.index, "pull_vs_pooled"] = (dc["L"] - pooled) / np.sqrt(
                np.maximum(dc["L_stderr"] ** 2 - pooled_se ** 2, 1e-300))
            if ok.sum() >= 3 and np.ptp(np.log(t)) > 0:
                c, cov = np.polyfit(np.log(t), np.log(e), 1, cov=True)
                row.update(slope_log_err_vs_log_cpu=float(c[0]), slope_stderr=float(np.sqrt(cov[0, 0])))
            elif ok.sum() == 2 and np.ptp(np.log(t)) > 0:
                row["slope_log_err_vs_log_cpu"] = float(np.polyfit(np.log(t), np.log(e), 1)[0])
        slopes.append(row)
    if len(lad):
        if "pull_vs_pooled" not in lad:
            lad["pull_vs_pooled"] = np.nan
        # 'converged' stays the last column: a rung without an error reads "| NO |"
        lad = lad[[c for c in lad.columns if c != "converged"] + ["converged"]]
    allr = []
    for v in data.samples.values():
        if v.exact:
            continue
        allr.append(dict(z=v.z, tau=v.tau, tau_over_tau_m=v.tau_frac, replicate=v.task.replicate,
                         budget_s=v.task.time_budget, passes=int(v.p["passes"]),
                         cpu_s=float(v.p["sampler_cpu_time"]),
                         L=v.L, L_stderr=v.L_stderr, rel_err_L=v.rel_err_L, rhat=float(v.result.rhat),
                         ess=float(v.result.ess), stopped_by=str(v.result.stopped_by),
                         converged=bool(v.result.converged)))
    every = pd.DataFrame(allr).sort_values(["z", "tau", "budget_s"], ignore_index=True)
    okl = lad[lad["converged"].astype(bool)] if len(lad) else lad
    what = [f"L at z = {r.z_target:g}, {r.tau_over_tau_m:g} tau_m, rung {r.rung} ({r.budget:g} {budget_unit})"
            for r in okl.itertuples()]
    mre, mwhat = max_rel(okl["L"], okl["L_stderr"], what) if len(okl) else (None, "no converged rung")
    notes = ["Rungs are consecutive segments of one run per point, continued exactly from the "
             "converged warm-up (no new burn-in); each is estimated from its own samples only. "
             "cpu_time is the rung's own sampler CPU time.",
             "pull_vs_pooled = (L - L_pooled) / sqrt(se^2 - se_pooled^2) over the converged rungs: "
             "of order 1 if the reported errors are honest.",
             "Largest relative error: over the converged rungs."] + notes
    return FigureResult(tables={"ladder": lad, "slopes": pd.DataFrame(slopes), "all_ensembles": every},
                        max_rel_error=mre, max_rel_error_what=mwhat, notes=notes, uncertain=uncertain)


def layout(fig) -> dict:
    """One panel, ``"error"``."""
    fig.set_layout_engine("tight")
    return {"error": fig.add_subplot()}


def draw(result: FigureResult, axes: dict) -> None:
    """Relative error of L against CPU time, the rungs of each point and every other ensemble."""
    import numpy as np

    ax = axes["error"]
    lad = result.tables["ladder"]
    slopes = result.tables["slopes"]
    every = result.tables["all_ensembles"]
    ev = every[every["converged"].astype(bool)]
    ax.loglog(ev["cpu_s"], ev["rel_err_L"], ".", color="0.65", ms=4,
              label="every converged ensemble of the build")
    for k, ((z, f), d) in enumerate(lad.groupby(["z_target", "tau_over_tau_m"]) if len(lad) else []):
        d = d.sort_values("cpu_time")
        ok = d["converged"].astype(bool) & np.isfinite(d["L_rel_error"])
        dc = d[ok]
        ax.loglog(dc["cpu_time"], dc["L_rel_error"], "o", color=f"C{k}",
                  label=rf"$z = {z:g}$, $\tau = {f:g}\,\tau_m$: rungs")
        bad = d[~ok]
        if len(bad):
            # a rung without a finite error: drawn at the top edge, hollow
            y = np.full(len(bad), float(np.nanmax(dc["L_rel_error"])) * 2 if len(dc) else 1e-2)
            ax.loglog(bad["cpu_time"], y, "o", mfc="none", color=f"C{k}",
                      label="  not converged (no error; placed at the top)")
        s = slopes[(slopes["z_target"] == z) & (slopes["tau_over_tau_m"] == f)]
        A = s["sqrt_law_amplitude"].iloc[0] if len(s) else None
        if A is not None and np.isfinite(A) and len(dc):
            t = np.geomspace(float(d["cpu_time"].min()) / 1.5, float(d["cpu_time"].max()) * 1.5, 20)
            sl = s["slope_log_err_vs_log_cpu"].iloc[0]
            lab = r"$\propto 1/\sqrt{t}$" + (f" (free fit: slope {sl:.2f})" if sl is not None and np.isfinite(sl) else "")
            ax.loglog(t, A / np.sqrt(t), "--", color=f"C{k}", lw=1, label=lab)
    ax.set_xlabel("CPU seconds of the run (rung: its own segment)")
    ax.set_ylabel(r"relative standard error of $L$ (sampler's own)")
    ax.set_title(r"Error of $L$ against run time: the $1/\sqrt{t}$ law (dashed)", fontsize=10)
    ax.legend(fontsize=7)
