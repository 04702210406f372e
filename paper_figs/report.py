"""``figures/report.md``: the numbers behind every figure, a CSV per figure, summaries.

The report is written even when some figures could not be built: a figure is
*built* or *failed* (the exception is shown).  Uncertain results are marked,
never hidden: an LP that did not end OPTIMAL, an ensemble with R-hat > 1.01 or
``converged == False`` is listed under "Uncertain results" and flagged in the
tables.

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

__all__ = ["FigureResult", "FigureStatus", "fmt", "markdown_table", "write_report",
           "summary_line", "save_figure", "max_rel", "RHAT_MAX"]

#: R-hat above which an ensemble is reported as not converged (Vehtari et al. 2021).
RHAT_MAX = 1.01


@dataclass
class FigureResult:
    """What a figure module's ``compute`` returns.

    Attributes
    ----------
    tables : dict str -> pandas.DataFrame
        Tidy tables (one per panel); written to ``<fig>.csv`` (long format,
        a ``panel`` column) and into the report.
    max_rel_error : float or None
        Largest relative standard error of any plotted estimate.
    max_rel_error_what : str
        Which estimate it is.
    notes : list of str
        Remarks printed under the figure (left-out panels, capped tau...).
    uncertain : list of str
        Results that must not be read as certain.
    extra : dict
        Anything ``draw`` needs besides the tables (networks to draw...).
    """

    tables: dict = field(default_factory=dict)
    max_rel_error: float | None = None
    max_rel_error_what: str = ""
    notes: list = field(default_factory=list)
    uncertain: list = field(default_factory=list)
    extra: dict = field(default_factory=dict)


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
        lines.append("| " + " | ".join(cells) + " |")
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


def write_csv(st: FigureStatus, out_dir: Path) -> Path | None:
    """``<out_dir>/<fig>.csv``: all tables of the figure, long format with a ``panel`` column."""
    import pandas as pd

    if st.result is None or not st.result.tables:
        return None
    parts = []
    for panel, df in st.result.tables.items():
        d = df.copy()
        d.insert(0, "panel", panel)
        parts.append(d)
    path = Path(out_dir) / f"{st.name}.csv"
    pd.concat(parts, ignore_index=True, sort=False).to_csv(path, index=False)
    return path


#: What the columns of the Packings table are.
PACKINGS_LEGEND = (
    "`z_reached`: contacts per non-rattler particle (`2 n_contacts / n_particles`); "
    "`two_z_minus_4_over_z`: the prediction 2(z-4)/z of tau_m at that z. At the LP vertex "
    "`f_max` that carries tau_m (a vertex of the optimal face): `z_backbone_at_tau_m` = "
    "2 (contacts with f > 1e-6) / (particles keeping such a contact); `z_vertex_at_tau_m` = "
    "2 (the same contacts) / (all non-rattler particles). Neither is the paper's z_eff of "
    "Fig. 4e (contacts with f above a threshold times the mean force, over all non-rattler "
    "particles, averaged over the ensemble).")


def _header_lines(header: dict, cache_stats, wall_seconds: float) -> list:
    L = ["# Sheared force networks: figures and the numbers behind them", ""]
    L.append(f"Built {time.strftime('%Y-%m-%d %H:%M:%S')} in {wall_seconds:.1f} s (wall).")
    L.append("")
    for k, v in header.items():
        L.append(f"- **{k}**: {v}")
    L.append(f"- **cache**: {cache_stats.hits} hit(s), {cache_stats.misses} miss(es), "
             f"{cache_stats.written} written, {cache_stats.corrupt} corrupt file(s) deleted and recomputed")
    for name, why in cache_stats.corrupt_files:
        L.append(f"  - corrupt cache file `{name}`: {why}")
    return L + [""]


def _figure_lines(st: FigureStatus) -> list:
    L = [f"### {st.name}: {st.title}", "", f"Status: **{st.reason()}**", ""]
    if st.files:
        L += ["Files: " + ", ".join(f"`{Path(f).name}`" for f in st.files), ""]
    r = st.result
    if r is None:
        return L
    L += [f"- {n}" for n in r.notes]
    if r.notes:
        L.append("")
    for panel, df in r.tables.items():
        L += [f"#### {st.name} / {panel}", "", markdown_table(df), ""]
    if r.uncertain:
        L += ["Uncertain results in this figure:", ""]
        L += [f"- UNCERTAIN: {u}" for u in r.uncertain]
        L.append("")
    return L


def _tables_lines(packings, tasks_table) -> list:
    L = []
    if packings is not None and len(packings):
        L += ["## Packings", "", PACKINGS_LEGEND, "", markdown_table(packings, digits=6), ""]
    if tasks_table is not None and len(tasks_table):
        L += ["## Ensembles (one row per sampling task)", "",
              "`rel_err_L` is the sampler's own standard error of L over L; "
              f"`ok` is no when R-hat > {RHAT_MAX}, the run is not converged, or it failed.", "",
              markdown_table(tasks_table, max_rows=500), ""]
    return L


def _closing_lines(statuses: list, notes: list) -> list:
    all_unc = [u for st in statuses if st.result for u in st.result.uncertain]
    L = ["## Uncertain results", ""]
    if all_unc:
        L += [f"- UNCERTAIN: {u}" for u in dict.fromkeys(all_unc)]
    else:
        L.append("None: every LP ended OPTIMAL and every ensemble drawn has R-hat <= "
                 f"{RHAT_MAX} and converged.")
    L.append("")
    if notes:
        L += ["## Notes", ""] + [f"- {n}" for n in dict.fromkeys(notes)] + [""]
    L += ["## Summary", ""] + [f"- {summary_line(st)}" for st in statuses] + [""]
    return L


def write_report(path, *, statuses: list, header: dict, packings, tasks_table, notes: list,
                 cache_stats, wall_seconds: float) -> Path:
    """Write the markdown report (and the CSV of every built figure next to it).

    Parameters
    ----------
    path : path-like
        ``figures/report.md``.
    statuses : list of FigureStatus
    header : dict
        Build facts (command, configuration, executor, version) printed first.
    packings : pandas.DataFrame or None
        One row per packing.
    tasks_table : pandas.DataFrame or None
        One row per ensemble.
    notes : list of str
    cache_stats : CacheStats
    wall_seconds : float
    """
    path = Path(path)
    for st in statuses:
        csv = write_csv(st, path.parent)
        if csv is not None and csv not in st.files:
            st.files.append(csv)
    L = _header_lines(header, cache_stats, wall_seconds) + ["## Figures", ""]
    for st in statuses:
        L += _figure_lines(st)
    L += _tables_lines(packings, tasks_table) + _closing_lines(statuses, notes)
    path.write_text("\n".join(L))
    return path


def save_figure(fig, out_dir, name: str) -> list:
    """Save a matplotlib figure as ``<name>.png`` (150 dpi) and ``<name>.pdf``; close it."""
    import matplotlib.pyplot as plt

    out = []
    for ext, kw in (("png", {"dpi": 150}), ("pdf", {})):
        p = Path(out_dir) / f"{name}.{ext}"
        fig.savefig(p, bbox_inches="tight", **kw)
        out.append(p)
    plt.close(fig)
    return out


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
