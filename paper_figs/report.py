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
from .numbers import APPROX_MARGIN, fmt

__all__ = ["FigureResult", "FigureStatus", "fmt", "markdown_table", "write_report", "write_tables",
           "summary_line", "max_rel", "environment", "RHAT_MAX", "MAX_REPORT_ROWS", "APPROX_MARGIN"]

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
          "Snoeijer, Ellenbroek, Vlugt and van Hecke, PRL 96, 098001 (2006). `kind`: a *consistency "
          "check* follows from the constraints of the force space (it *holds* or the code is wrong); "
          "a *test* is a physical claim decided by its `criterion` (on packing means with their "
          "two-level errors where the figure samples several packings); a *size* reports how far an "
          "approximate law is off; a *derivation* is computed from the theory's truncation. "
          "`agree`: *yes* within the criterion, *approximately* when the paper's claim is itself "
          "approximate and the value is within its stated margin, *no* otherwise; rows whose figure "
          "was not built say so. `python -m paper_figs claims DIR DIR` compares the verdicts of two "
          "builds (e.g. N = 256 and 1024).", ""]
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
    from .claims import claims_table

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

