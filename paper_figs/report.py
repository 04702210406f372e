"""``figures/report.md``: the paper's claims against this build, then the numbers behind every figure.

The report opens with a short summary and ONE table of the paper's claims
beside the values this build measured (with their errors, N, and whether
they agree, by a criterion stated in the table), then lists every uncertain
result once, then the environment (versions, git commit, CPUs) and the cost
(CPU seconds per figure and per ensemble), then a section per figure with
its small tables.  Every table is also written as its own tidy CSV,
``<figure>_<table>.csv`` (one table per file, no empty columns), plus
``packings.csv`` and ``ensembles.csv``; a table longer than
:data:`MAX_REPORT_ROWS` rows is in its CSV only.

The report is written even when some figures could not be built: a figure is
*built* or *failed* (the exception is shown).  Uncertain results are marked,
never hidden: an LP that did not end OPTIMAL, an ensemble with R-hat > 1.01 or
``converged == False``.

Numbers are printed with :func:`fmt`; a value that does not apply (the error of
an exact point) is printed as an em dash, a non-finite value that should not
be there as ``nan`` (so that the test suite, which checks every number of the
report, catches it).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

from .run.figure import FigureResult

__all__ = ["FigureResult", "FigureStatus", "fmt", "markdown_table", "write_report", "write_tables",
           "summary_line", "max_rel", "claims_table", "compare_claims", "environment", "RHAT_MAX",
           "MAX_REPORT_ROWS"]

#: R-hat above which an ensemble is reported as not converged (Vehtari et al. 2021).
RHAT_MAX = 1.01

#: Tables longer than this are written to their CSV only, not into report.md.
MAX_REPORT_ROWS = 30


@dataclass
class FigureStatus:
    """Outcome of one figure in a build."""

    name: str
    title: str
    state: str = "pending"          # "built" | "failed"
    error: str = ""
    files: list = field(default_factory=list)
    result: FigureResult | None = None
    n_tasks: int = 0
    n_cached: int = 0
    task_cpu_seconds: float = 0.0
    draw_seconds: float = 0.0

    def reason(self) -> str:
        """``built``, ``pending`` or ``failed: <error>``."""
        if self.state == "failed":
            return "failed: " + self.error
        return self.state


def fmt(x, digits: int = 4) -> str:
    """Format a number for the report (``None`` -> em dash; non-finite stays visible)."""
    if x is None:
        return "\u2014"
    if isinstance(x, bool):
        return "yes" if x else "NO"
    if isinstance(x, int):
        return str(x)
    try:
        v = float(x)
    except (TypeError, ValueError):
        return str(x)
    if not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    return f"{v:.{digits}g}"


def markdown_table(df, *, max_rows: int = 200, digits: int = 4) -> str:
    """A pandas DataFrame as a GitHub markdown table (no tabulate dependency)."""
    import numpy as np

    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for _, row in df.head(max_rows).iterrows():
        cells = []
        for v in row.tolist():
            if isinstance(v, (float, np.floating)) and np.isnan(v):
                cells.append("\u2014")   # a missing cell of the long format, not a computed nan
            elif isinstance(v, (np.integer,)):
                cells.append(str(int(v)))
            else:
                cells.append(fmt(v, digits))
        # a "|" inside a cell (|pull|) would end the cell
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    if len(df) > max_rows:
        lines.append(f"\n({len(df) - max_rows} more rows in the CSV)")
    return "\n".join(lines)


def summary_line(st: FigureStatus) -> str:
    """One line per figure: what was computed, how long, the largest relative error."""
    if st.state != "built":
        return f"{st.name}: {st.reason()}"
    r = st.result
    if r is None or r.max_rel_error is None:
        err = "largest relative error \u2014 (exact values only)"
    elif not math.isfinite(r.max_rel_error):
        err = f"largest relative error unbounded: infinite error of {r.max_rel_error_what} (run not converged)"
    else:
        err = f"largest relative error {100 * r.max_rel_error:.2g} % ({r.max_rel_error_what})"
    unc = f"; {len(r.uncertain)} uncertain result(s)" if r and r.uncertain else ""
    return (f"{st.name}: built from {st.n_tasks} ensemble(s) ({st.n_cached} from cache), "
            f"{st.task_cpu_seconds:.1f} CPU-s of tasks + {st.draw_seconds:.1f} s analysis/drawing; "
            f"{err}{unc}")


def tidy(df):
    """``df`` without the columns that hold no value at all (every entry None or NaN)."""
    return df.dropna(axis=1, how="all")


def write_tables(st: FigureStatus, out_dir) -> list:
    """One tidy CSV per table of a built figure: ``<out_dir>/<fig>_<table>.csv``.

    Each file is one table (one header, no empty columns: columns without any
    value are dropped), read back by ``pandas.read_csv``.

    Returns
    -------
    list of Path
        The files written (none when the figure has no tables).
    """
    if st.result is None:
        return []
    out = []
    for table, df in st.result.tables.items():
        if df is None or not len(df.columns):
            continue
        path = Path(out_dir) / f"{st.name}_{table}.csv"
        tidy(df).to_csv(path, index=False)
        out.append(path)
    return out


#: What the columns of the Packings table are.
PACKINGS_LEGEND = (
    "`z_reached`: contacts per non-rattler particle (`2 n_contacts / n_particles`); "
    "`two_z_minus_4_over_z`: the prediction 2(z-4)/z of tau_m at that z. At the LP vertex "
    "`f_max` that carries tau_m (a vertex of the optimal face): `z_backbone_at_tau_m` = "
    "2 (contacts with f > 1e-6) / (particles keeping such a contact); `z_vertex_at_tau_m` = "
    "2 (the same contacts) / (all non-rattler particles). Neither is the paper's z_eff of "
    "Fig. 4e (contacts with f above a threshold times the mean force, over all non-rattler "
    "particles, averaged over the ensemble).")


def environment() -> dict:
    """Python and the versions of the numerical libraries, the git commit, the CPU count.

    The commit is ``git rev-parse --short HEAD`` of the checkout the package
    is imported from (with ``+ uncommitted changes`` when ``git status``
    lists modified tracked files), ``"unknown"`` outside a checkout.
    """
    import os
    import platform
    import subprocess
    from importlib import metadata

    env = {"Python": platform.python_version()}
    for dist in ("numpy", "scipy", "highspy", "numba", "pandas", "matplotlib", "clarabel", "osqp"):
        try:
            env[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            env[dist] = "not installed"
    root = Path(__file__).resolve().parent.parent
    try:
        run = dict(cwd=root, capture_output=True, text=True, timeout=10, check=True)
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], **run).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], **run).stdout.strip()
        env["git commit"] = commit + (" + uncommitted changes" if dirty else "") if commit else "unknown"
    except (OSError, subprocess.SubprocessError):
        env["git commit"] = "unknown"
    env["CPUs"] = str(os.cpu_count())
    env["platform"] = platform.platform()
    return env


def _table_or_csv(df, csv_name: str, *, digits: int = 4) -> list:
    """The table in markdown when short, else a pointer to its CSV."""
    if df is None or not len(df):
        return ["(empty)", ""]
    df = tidy(df)
    if len(df) > MAX_REPORT_ROWS:
        return [f"{len(df)} rows, {len(df.columns)} columns: in `{csv_name}` only.", ""]
    return [markdown_table(df, max_rows=MAX_REPORT_ROWS, digits=digits), ""]


def _uncertain_index(statuses: list) -> dict:
    """Each uncertain result once, with the figures that draw on it."""
    out: dict = {}
    for st in statuses:
        for u in (st.result.uncertain if st.result else []):
            out.setdefault(u, []).append(st.name)
    return out


def _summary_lines(statuses, header, wall_seconds, unc, claims) -> list:
    built = sum(st.state == "built" for st in statuses)
    L = ["# Sheared force networks: figures and the numbers behind them", "",
         "## Summary", "",
         f"Built {time.strftime('%Y-%m-%d %H:%M')} in {wall_seconds:.1f} s wall: {built} of "
         f"{len(statuses)} figure(s) built; configuration `{header.get('configuration', '?')}`, "
         f"N = {header.get('N', '?')}, z = {header.get('z values', '?')}; "
         f"{len(unc)} uncertain result(s) (listed below).", ""]
    if header.get("packings sampled"):
        L += [f"Packings: {header['packings sampled']}.", ""]
    L += [f"- {summary_line(st)}" for st in statuses] + [""]
    L += ["### The paper's claims against this build", "",
          "Snoeijer, Ellenbroek, Vlugt and van Hecke, PRL 96, 098001 (2006). `agree`: *yes* within "
          "the stated criterion, *approximately* when the paper's claim is itself approximate and "
          "the value is within its stated margin, *no* otherwise; rows whose figure was not built "
          "say so.", ""]
    L += [markdown_table(claims, max_rows=100), ""] if len(claims) else ["(no figure built)", ""]
    return L


def _uncertain_lines(unc: dict) -> list:
    L = ["## Uncertain results", ""]
    if not unc:
        return L + [f"None: every LP ended OPTIMAL and every ensemble drawn has R-hat <= {RHAT_MAX} and "
                    "converged.", ""]
    return L + [f"- UNCERTAIN: {u} [{', '.join(figs)}]" for u, figs in unc.items()] + [""]


def _environment_lines(header: dict, cache_stats) -> list:
    L = ["## Environment and build", ""]
    L += [f"- **{k}**: {v}" for k, v in environment().items()]
    L += [f"- **{k}**: {v}" for k, v in header.items()]
    L.append(f"- **cache**: {cache_stats.hits} hit(s), {cache_stats.misses} miss(es), "
             f"{cache_stats.written} written, {cache_stats.corrupt} corrupt file(s) deleted and recomputed")
    L += [f"  - corrupt cache file `{name}`: {why}" for name, why in cache_stats.corrupt_files]
    return L + [""]


def _cost_lines(statuses, tasks_table, packings) -> list:
    import pandas as pd

    L = ["## Cost", "",
         "CPU seconds per figure: the tasks it draws on (an ensemble shared by several figures counts "
         "in each) and its analysis and drawing (wall s, in the building process).", ""]
    rows = [dict(figure=st.name, state=st.state, tasks=st.n_tasks, from_cache=st.n_cached,
                 task_cpu_s=st.task_cpu_seconds, analysis_and_drawing_s=st.draw_seconds) for st in statuses]
    L += [markdown_table(pd.DataFrame(rows), digits=4), ""]
    if tasks_table is not None and len(tasks_table):
        tot = float(pd.to_numeric(tasks_table["cpu_s"], errors="coerce").sum())
        L += [f"Ensembles: {len(tasks_table)}, {tot:.1f} CPU-s in all (sampling task CPU, cached ones as "
              "measured when computed). `rel_err_L` is the sampler's own standard error of L over L; "
              f"`ok` is NO when R-hat > {RHAT_MAX}, the run is not converged, or it failed.", ""]
        L += _table_or_csv(tasks_table, "ensembles.csv")
    if packings is not None and len(packings):
        L += [f"Packings: {len(packings)} (generation and yield LPs: "
              f"{float(packings['packing_s'].sum()) + float(packings['yield_s'].sum()):.1f} s wall in all; "
              "table below).", ""]
    return L


def _figure_lines(st: FigureStatus, n_unc: int) -> list:
    L = [f"### {st.name}: {st.title}", "", f"Status: **{st.reason()}**", ""]
    if st.files:
        L += ["Files: " + ", ".join(f"`{Path(f).name}`" for f in st.files), ""]
    r = st.result
    if r is None:
        return L
    L += [f"- {n}" for n in r.notes]
    if r.notes:
        L.append("")
    if n_unc:
        L += [f"{n_unc} uncertain result(s): see Uncertain results.", ""]
    for panel, df in r.tables.items():
        L += [f"#### {st.name} / {panel}", ""] + _table_or_csv(df, f"{st.name}_{panel}.csv")
    return L


def write_report(path, *, statuses: list, header: dict, packings, tasks_table, notes: list,
                 cache_stats, wall_seconds: float) -> Path:
    """Write the markdown report and one CSV per table next to it.

    Parameters
    ----------
    path : path-like
        ``figures/report.md``.
    statuses : list of FigureStatus
    header : dict
        Build facts (command, configuration, N, z values, executor, version).
    packings : pandas.DataFrame or None
        One row per packing (also written to ``packings.csv``).
    tasks_table : pandas.DataFrame or None
        One row per ensemble (also written to ``ensembles.csv``).
    notes : list of str
    cache_stats : CacheStats
    wall_seconds : float

    Returns
    -------
    Path
    """
    path = Path(path)
    for st in statuses:
        for csv in write_tables(st, path.parent):
            if csv not in st.files:
                st.files.append(csv)
    for df, name in ((packings, "packings.csv"), (tasks_table, "ensembles.csv")):
        if df is not None and len(df):
            tidy(df).to_csv(path.parent / name, index=False)
    unc = _uncertain_index(statuses)
    claims = claims_table(statuses, N=header.get("N"))
    if len(claims):
        claims.to_csv(path.parent / "claims.csv", index=False)
    L = _summary_lines(statuses, header, wall_seconds, unc, claims) + _uncertain_lines(unc)
    L += _environment_lines(header, cache_stats) + _cost_lines(statuses, tasks_table, packings)
    L += ["## Figures", ""]
    for st in statuses:
        L += _figure_lines(st, sum(st.name in figs for figs in unc.values()))
    if packings is not None and len(packings):
        L += ["## Packings", "", PACKINGS_LEGEND, ""] + _table_or_csv(packings, "packings.csv", digits=6)
    if notes:
        L += ["## Notes", ""] + [f"- {n}" for n in dict.fromkeys(notes)] + [""]
    path.write_text("\n".join(L))
    return path


def max_rel(values, errors, what):
    """(largest errors/|values| over finite pairs with values != 0, the ``what`` of it)."""
    import numpy as np

    v = np.asarray(values, dtype=float)
    e = np.asarray(errors, dtype=float)
    # an infinite error (the sampler's verdict on a run that did not converge)
    # counts: the largest relative error is then unbounded, never understated
    ok = np.isfinite(v) & ~np.isnan(e) & (v != 0)
    if not ok.any():
        return None, ""
    r = np.where(ok, np.abs(e) / np.where(ok, np.abs(v), 1.0), -np.inf)
    i = int(np.argmax(r))
    return float(r[i]), what[i] if not isinstance(what, str) else what


# ------------------------------------------------------------------ the paper's claims

#: Margin of the paper's approximate laws ("approximately", "well approximated"): a value
#: within it of the claim counts as agreeing approximately.
APPROX_MARGIN = 0.15


def _verdict(value, err, target, *, margin=APPROX_MARGIN, n_sigma=3.0) -> str:
    """``yes`` within n_sigma errors of target, ``approximately`` within margin x |target|, else ``no``."""
    if value is None or not math.isfinite(value):
        return "no value"
    if err is not None and math.isfinite(err) and abs(value - target) <= n_sigma * err:
        return "yes"
    scale = abs(target) if target != 0 else 1.0
    return "approximately" if abs(value - target) <= margin * scale else "no"


def _pm(v, e, digits=3) -> str:
    if e is None or not math.isfinite(float(e)):
        return fmt(v, digits)
    return f"{fmt(v, digits)} \u00b1 {fmt(e, 2)}"


def _row(claim, paper, package, N, agree, basis, K=1) -> dict:
    return dict(claim=claim, paper=paper, package=package, N=N, K=K, agree=agree, basis=basis)


def _t_limit(K) -> float:
    """The |pull| of a packing mean over K packings that has the tail probability of 3 normal sigma
    (0.27 %, two-sided) under the t distribution with K - 1 degrees of freedom (3 for K = 1: a
    sampling error, normal)."""
    from scipy.stats import norm, t

    return float(t.ppf(norm.cdf(3.0), int(K) - 1)) if int(K) >= 2 else 3.0


def _k_text(K) -> str:
    """Packings per state point: one number, or the range ``lo-hi`` when it varies."""
    import numpy as np

    k = np.atleast_1d(np.asarray(K, dtype=int))
    return str(int(k.min())) if k.min() == k.max() else f"{int(k.min())}-{int(k.max())}"


def _claims_scaling(t4, N) -> list:
    import numpy as np

    rows = []
    laws = t4["cd_scaling_fits"].set_index("law")
    if "tau_m_spread_fit" in t4 and len(t4["tau_m_spread_fit"]):
        f = t4["tau_m_spread_fit"].iloc[0]
        sp = t4["tau_m_spread"]
        K = int(sp["n_packings"].min())
        A, e, what = float(f["A"]), float(f["A_stderr_scaled"]), (
            f"A of tau_m = A 2(z-4)/z over {int(sp['n_packings'].sum())} packings (LP), "
            f"{int(f['n_z'])} z; error Birge-scaled")
    else:
        f = laws.loc["tau_m_exact = A 2(z-4)/z"]
        K, A, e, what = 1, float(f["A"]), float("nan"), "A of tau_m = A 2(z-4)/z, one packing per z (LP)"
    rows.append(_row("yield stress scaling", "tau_m ~ 2(z-4)/z (A = 1)", f"A = {_pm(A, e)}", N,
                     _verdict(A, e, 1.0), what, K))
    rows.append(_size_scaling_row(t4, laws, N))
    ell = t4["a_ellipse_fits"]
    c2 = ell["chi2_dof"].to_numpy(float)
    r = (ell["tau_m_fit"] / ell["tau_m_exact"]).to_numpy(float)
    fin = np.isfinite(c2)
    low = (ell["z"].to_numpy(float) <= 5.0 + 0.05) & fin
    ok_all, ok_low = bool(fin.any() and np.all(c2[fin] <= 3)), bool(low.any() and np.all(c2[low] <= 3))
    Kz = ell.groupby("z_target").size().to_numpy()
    c2_txt = (f"chi2/dof {fmt(c2[fin].min(), 3)} to {fmt(c2[fin].max(), 3)} over {int(fin.sum())} fits"
              if fin.any() else "chi2/dof: no degrees of freedom (too few points)")
    rows.append(_row("ellipse law", "(L/L_m)^2 + (tau/tau_m)^2 = 1, most accurate for z < 5",
                     f"{c2_txt}; tau_m(fit)/tau_m(LP) {fmt(np.nanmin(r), 3)} to {fmt(np.nanmax(r), 3)}", N,
                     ("yes" if ok_all else ("for z <= 5" if ok_low else "no")) if fin.any() else "no value",
                     "chi2/dof <= 3 of the fit below tau_m, every sampled packing of every z (a_ellipse_fits)",
                     _k_text(Kz)))
    return rows


def _size_scaling_row(t4, laws, N) -> dict:
    """L_m ~ sqrt(N(z-4)) from the packing means over z (cd_scaling_mean_fit) when there are several
    packings, else from the build's own packing of each z."""
    m = t4.get("cd_scaling_mean_fit")
    if m is not None and len(m):
        f = m.iloc[0]
        A, K = float(f["A"]), int(f["K_min"])
        one_A = not (f["dof"] > 0 and f["chi2_dof"] > 3)
        e = float(f["A_stderr_scaled"]) if one_A else float("nan")
        agree = _verdict(A, e, 1.0) if one_A else "no (one A does not describe every z)"
        return _row("size scaling", "L_m ~ sqrt(N(z-4)) (A = 1)", f"A = {_pm(A, e)}", N, agree,
                    f"packing means of L_m / sqrt(N'(z-4)) per z with their two-level errors, one A over "
                    f"{int(f['n_points'])} z (chi2/dof {fmt(f['chi2_dof'], 3)}); error Birge-scaled up to "
                    "chi2/dof = 3", K)
    f = laws.loc["L_m = A sqrt(N(z-4))"]
    A, e = float(f["A"]), float(f["A_stderr_scaled"])
    return _row("size scaling", "L_m ~ sqrt(N(z-4)) (A = 1)", f"A = {_pm(A, e)}", N, _verdict(A, e, 1.0),
                f"ellipse-fit L_m against sqrt(N'(z-4)), {int(f['n_points'])} z, one packing each; error "
                "Birge-scaled")


def _claims_yield_point(t4, N) -> list:
    import numpy as np

    rows = []
    every = t4["a_L_of_tau"]
    allp = every[every["endpoint"].astype(bool)]
    size = every[every["main"].astype(bool)] if "main" in every else every   # z_eff (panel e): own packing
    ep = size[size["endpoint"].astype(bool)]
    dims = "; ".join(f"z = {z:g}: " + ", ".join(str(int(d)) for d in g["dim"].fillna(0))
                     for z, g in allp.groupby("z"))
    Kz = allp.groupby("z").size().to_numpy()
    rows.append(_row("F_tau at tau_m", "a single force network (L = 0)",
                     f"dimension of the optimal face per packing: {dims}", N,
                     "yes" if np.all(allp["dim"].fillna(0) == 0) else "no (a face on some packing)",
                     "the optimal face of the yield LP of every sampled packing (a_L_of_tau, endpoint rows)",
                     _k_text(Kz)))
    ze = t4["e_z_eff"]
    tm = dict(zip(ep["z"], ep["tau"]))
    at = ze[[np.isclose(t, tm.get(z, np.nan)) for z, t in zip(ze["z_target"], ze["tau"])]]
    if len(at):
        v = at["z_eff"].to_numpy(float)
        agree = "yes" if np.all(np.abs(v - 4.0) <= 0.25) else "no"
        rows.append(_row("z_eff at yield", "drops sharply to z_c = 4 at tau_m",
                         f"z_eff(tau_m) = {fmt(v.min(), 4)} to {fmt(v.max(), 4)} over {len(v)} z", N, agree,
                         f"|z_eff - 4| <= 0.25; f < {fmt(float(at['threshold'].iloc[0]))} <f> broken"))
    return rows


def _claims_fourier(t3, N) -> list:
    import numpy as np

    rows = []
    d = t3["ef_fourier"]
    d = d[d["converged"].astype(bool)]
    if not len(d):
        return [_row("fbar Fourier series", "a_0 = 1, a_1 = 2 tau, b_1 = 0", "no converged ensemble", N,
                     "no value", "ef_fourier", "\u2014")]
    for col, target, claim, paper in (("a0", 1.0, "a_0", "a_0 = 1"),
                                      ("a1_over_2tau", 1.0, "a_1", "a_1 = 2 tau"),
                                      ("b1", 0.0, "b_1", "b_1 = 0 (symmetry of simple shear)")):
        v, p, K, how = _fourier_pulls(d, col, target)
        ok = np.isfinite(v) & np.isfinite(p)
        if not ok.any():
            continue
        lim = _t_limit(int(np.min(K[ok])))
        what = "a_1/(2 tau)" if col == "a1_over_2tau" else claim
        rows.append(_row(f"fbar: {claim}", paper,
                         f"{what} = {fmt(v[ok].min(), 4)} to {fmt(v[ok].max(), 4)}; largest |pull| "
                         f"{fmt(np.abs(p[ok]).max(), 3)}", N, "yes" if np.abs(p[ok]).max() <= lim else "no",
                         f"free fit over contacts, {int(ok.sum())} converged {how} at z = "
                         f"{', '.join(f'{z:g}' for z in sorted(d['z_target'].unique()))}; |pull| <= "
                         f"{fmt(lim, 3)} (3 sigma{', t with K - 1 dof' if lim != 3.0 else ''})", _k_text(K[ok])))
    b2, how, Kb = _b2_claim_rows(t3)
    b2 = b2[b2["converged"].astype(bool)]
    parts, grows = [], []
    for z, g in b2.groupby("z_target"):
        g = g.sort_values("tau")
        lo, hi = g.iloc[0], g.iloc[-1]
        se = "b2_stderr_scaled" if "b2_stderr_scaled" in g else "b2_stderr"
        parts.append(f"z = {z:g}: {_pm(lo['b2'], lo[se])} at tau = {fmt(lo['tau'], 3)}, "
                     f"{_pm(hi['b2'], hi[se])} at tau = {fmt(hi['tau'], 3)}")
        grows.append(len(g) > 1 and hi["b2"] - lo["b2"] > 3 * math.hypot(hi[se], lo[se]))
    if parts:
        rows.append(_row("fbar: b_2", "b_2 grows with tau, towards 1/3 (limit curve) at z = 6",
                         "; ".join(parts), N, "yes" if all(grows) else "no",
                         f"one-parameter fit to the angle bins{how}; growth: last - first > 3 sigma", Kb))
    return rows


def _fourier_pulls(d, col, target):
    """``(values, pulls, K per point, what the points are)``: per (z, tau) the packing mean of `col`
    with its two-level error when there are several packings, else every ensemble's own value."""
    import numpy as np
    from analysis.packing_average import packing_mean

    if "seed" not in d or d["seed"].nunique() < 2:
        v, e = d[col].to_numpy(float), d[f"{col}_stderr"].to_numpy(float)
        with np.errstate(divide="ignore", invalid="ignore"):
            return v, (v - target) / e, np.ones(v.size, int), "ensembles"
    m = packing_mean(d[np.isfinite(d[col].to_numpy(float))], col, by=("z_target", "tau_target"))
    v, e = m["mean"].to_numpy(float), m["mean_error"].to_numpy(float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return v, (v - target) / e, m["K"].to_numpy(int), "packing means"


def _b2_claim_rows(t3):
    """``(b_2 rows with tau, b2, b2_stderr, converged; what they are)``: the packing means of
    ``cd_b2_mean`` (two-level error) when Fig. 3 was sampled on several packings, else
    the one packing's rows of ``cd_b2``."""
    import pandas as pd

    m = t3.get("cd_b2_mean")
    if m is None or not len(m) or int(m["K"].max()) < 2:
        return t3["cd_b2"], "", 1
    b, tau = m[m["quantity"] == "b2"], m[m["quantity"] == "tau"]
    tau = tau.set_index(["z_target", "tau_target"])["mean"]
    rows = pd.DataFrame(dict(z_target=b["z_target"].to_numpy(), b2=b["mean"].to_numpy(),
                             b2_stderr=b["mean_error"].to_numpy(), converged=b["converged"].to_numpy(),
                             tau=[tau[(z, t)] for z, t in zip(b["z_target"], b["tau_target"])]))
    return rows, f", mean of {int(m['K'].max())} packings per z (two-level error)", _k_text(m["K"].to_numpy())


def _claims_bound(t4, N) -> list:
    from analysis.angular import second_order_bound

    with_axis = second_order_bound(require_minor_axis_minimum=True)
    free = second_order_bound(require_minor_axis_minimum=False)
    rows = [_row("second-order bound", "tau_m <= 2/3 (Eq. 4: b_2 = 1/3)",
                 f"tau = {fmt(with_axis.tau_m, 6)} at b_2 = {fmt(with_axis.b2, 6)} only if fbar is smallest "
                 f"on the minor axis; without it tau = {fmt(free.tau_m, 6)} (1/sqrt 2) at b_2 = "
                 f"{fmt(free.b2, 6)}", "\u2014", "yes, with the condition",
                 "LP with cutting planes (analysis.second_order_bound), both readings", "\u2014")]
    if t4 is not None and "cd_scaling" in t4 and len(t4["cd_scaling"]):
        sc = t4["cd_scaling"].sort_values("z")
        top = sc.iloc[-1]
        v = float(top["tau_m_exact"])
        rows.append(_row("tau_m of the most connected packing", "close to 2/3 at z = 6",
                         f"tau_m = {fmt(v, 4)} at z = {fmt(top['z'], 3)} (LP)", N,
                         ("approximately" if v <= 2 / 3 + 1e-9 and _verdict(v, None, 2 / 3) != "no"
                          else ("no (above the bound)" if v > 2 / 3 else "no")),
                         f"within {100 * APPROX_MARGIN:g} % of 2/3 and not above it"))
    return rows


def _shape_word(flag, word: str) -> str:
    """``word``, ``not word``, or ``unknown`` for a run without finite errors (flag None or NaN)."""
    if flag is None or (isinstance(flag, float) and math.isnan(flag)):
        return f"{word}: unknown (not converged)"
    return word if bool(flag) else f"not {word}"


def _claims_distributions(t2, N, n_sigma: float) -> list:
    rows = []
    sh = t2["d_p_f_shape"].sort_values("tau")
    lo, hi = sh.iloc[0], sh.iloc[-1]
    known = "unknown" not in _shape_word(lo["peaked"], "") + _shape_word(hi["monotonic"], "")
    agree = ("yes" if bool(lo["peaked"]) and bool(hi["monotonic"]) else "no") if known else "no value"
    rows.append(_row("total P(f)", "peaked at tau = 0, monotonically decreasing at large tau",
                     f"tau = {fmt(lo['tau'], 3)}: {_shape_word(lo['peaked'], 'peaked')} (mode f = "
                     f"{fmt(lo['f_mode'], 3)}); tau = {fmt(hi['tau'], 3)}: "
                     f"{_shape_word(hi['monotonic'], 'monotonic')}", N, agree,
                     f"d_p_f_shape: differences beyond {n_sigma:g} standard errors"))
    if "c_shape" in t2 and len(t2["c_shape"]):
        cs = t2["c_shape"].set_index("axis")
        if {"major", "minor"} <= set(cs.index):
            ma, mi = cs.loc["major"], cs.loc["minor"]
            ok = ("unknown" not in _shape_word(ma["peaked"], "") + _shape_word(mi["monotonic"], "")
                  and bool(ma["peaked"]) and bool(mi["monotonic"]))
            rows.append(_row("P_phi(f) by direction", "peaked on the major axis, monotonic on the minor axis",
                             f"tau = {fmt(ma['tau'], 3)}: major axis {_shape_word(ma['peaked'], 'peaked')}, "
                             f"minor axis {_shape_word(mi['monotonic'], 'monotonic')}", N,
                             "yes" if ok else "no", "c_shape: the angle bins centred on pi/4 and 3pi/4"))
    return rows


def compare_claims(tables):
    """The verdicts of several builds' claims side by side, and whether each holds in all of them.

    Parameters
    ----------
    tables : sequence of DataFrame
        :func:`claims_table` of each build (e.g. the ``claims.csv`` of ``--quick`` at N = 256 and
        of the full build at N = 1024).

    Returns
    -------
    DataFrame
        One row per claim (in the order of the first table): ``claim``, per build ``N=<N>:
        agree`` with its ``K``, and ``same verdict`` (``yes`` when every build gives the same
        verdict, else ``no``; ``not in every build`` when a build lacks the claim).
    """
    import pandas as pd

    if len(tables) < 2:
        raise ValueError(f"compare_claims needs at least two claims tables; got {len(tables)}")
    out = pd.DataFrame({"claim": list(dict.fromkeys(c for t in tables for c in t["claim"]))})
    cols = []
    for i, t in enumerate(tables):
        sizes = sorted({str(v) for v in t["N"].dropna() if str(v) not in ("\u2014", "-", "")})
        n = "/".join(sizes) if sizes else "\u2014"
        col = f"N={n}" if f"N={n}" not in cols else f"N={n} ({i + 1})"
        cols.append(col)
        t = t.drop_duplicates("claim").set_index("claim")
        out[col] = [f"{t.loc[c, 'agree']} (K = {t.loc[c, 'K']})" if c in t.index else "\u2014"
                    for c in out["claim"]]
    def same(row):
        v = [row[c] for c in cols]
        if "\u2014" in v:
            return "not in every build"
        return "yes" if len({x.rsplit(" (K", 1)[0] for x in v}) == 1 else "no"
    out["same verdict"] = out.apply(same, axis=1)
    return out


def claims_table(statuses: list, *, N=None):
    """The paper's claims beside this build's values: one row per claim.

    Parameters
    ----------
    statuses : list of FigureStatus
        The figures of the build; claims whose figure was not built say so.
    N : int, optional
        Disks per packing (printed in every row).

    Returns
    -------
    pandas.DataFrame
        ``claim, paper, package, N, K, agree, basis``: the paper's statement,
        the value measured here (with its error), the packings per state point
        behind it, the verdict and how it was reached.
    """
    import pandas as pd

    built = {st.name: st.result for st in statuses if st.state == "built" and st.result is not None}
    res = {name: r.tables for name, r in built.items()}
    rows = []
    for fig, fn in (("fig4", _claims_scaling), ("fig4", _claims_yield_point), ("fig3", _claims_fourier),
                    ("fig2", _claims_distributions)):
        if fig not in res:
            continue
        try:
            kw = {"n_sigma": built[fig].extra["n_sigma"]} if fn is _claims_distributions else {}
            rows += fn(res[fig], N, **kw)
        except (KeyError, IndexError, ValueError) as e:     # a table the figure did not produce
            rows.append(_row(fn.__name__.removeprefix("_claims_"), "\u2014", f"not available ({e})", N,
                             "no value", fig, "\u2014"))
    rows += _claims_bound(res.get("fig4"), N)
    names = {"fig2": "P(f), P_phi(f)", "fig3": "fbar Fourier coefficients, b_2",
             "fig4": "tau_m, L_m, ellipse, z_eff"}
    wanted = {st.name for st in statuses}
    for fig, what in names.items():
        if fig not in res and fig in wanted:
            rows.append(_row(what, "\u2014", f"{fig} not built", N, "no value", fig, "\u2014"))
    return pd.DataFrame(rows)
