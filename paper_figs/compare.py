"""``python -m paper_figs claims DIR DIR [...]``: the paper's claims of several builds side by side.

Each build writes ``claims.csv`` beside ``report.md``; this command reads two or more of them
(e.g. ``--quick`` at N = 256 and the full build at N = 1024) and prints one row per claim with
each build's verdict and K, whether the verdict is the same in all of them, and, where it is
not, each build's measured value (:func:`paper_figs.claims.compare_claims`). With
``--from-tables`` each build's claims are computed afresh from its CSV tables with this version's
criteria (:func:`claims_from_tables`), so that builds made by older versions compare on the same
rules.
"""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["main", "claims_from_tables", "CLAIM_FIGURES"]


def _read(path: Path):
    import pandas as pd

    f = path / "claims.csv" if path.is_dir() else path
    if not f.exists():
        raise SystemExit(f"error: {f} does not exist (a build writes claims.csv beside report.md)")
    t = pd.read_csv(f)
    missing = {"claim", "N", "K", "agree"} - set(t.columns)
    if missing:
        raise SystemExit(f"error: {f} is not a claims table: no column(s) {sorted(missing)}")
    return t


#: The figures whose tables the claims are computed from.
CLAIM_FIGURES = ("fig2", "fig3", "fig4", "yield")


def _n_sigma(build: Path) -> float:
    """Fig. 2's ``n_sigma`` of a build: its report's header when ``--set`` changed it, else the default."""
    import re

    from .fig2 import Settings

    report = build / "report.md"
    text = report.read_text() if report.exists() else ""
    m = re.search(r"fig2: [^;\n]*n_sigma = ([0-9.eE+-]+)", text)
    return float(m.group(1)) if m else float(Settings().n_sigma)


def claims_from_tables(build: Path):
    """The claims of a finished build computed afresh from its CSV tables (``<figure>_<table>.csv``)
    with this package's criteria; a figure without tables counts as not built.

    Columns a build did not write (an older version's tables) leave out the rows that need them.
    N is read from ``fig4_a_L_of_tau.csv`` (or any table with a column N).
    """
    import pandas as pd

    from .claims import claims_table
    from .report import FigureResult, FigureStatus

    if not build.is_dir():
        raise SystemExit(f"error: {build} is not a build directory")
    statuses, N = [], None
    for fig in CLAIM_FIGURES:
        tables = {f.name[len(fig) + 1:-4]: pd.read_csv(f) for f in sorted(build.glob(f"{fig}_*.csv"))}
        if not tables:
            statuses.append(FigureStatus(fig, fig, state="failed", error="no tables in the build"))
            continue
        N = N or next((int(t["N"].iloc[0]) for t in tables.values() if "N" in t and len(t)), None)
        extra = {"n_sigma": _n_sigma(build)} if fig == "fig2" else {}
        statuses.append(FigureStatus(fig, fig, state="built", result=FigureResult(tables=tables, extra=extra)))
    return claims_table(statuses, N=N)


def main(argv=None) -> int:
    """Entry point; returns the exit status."""
    from .claims import compare_claims
    from .report import markdown_table

    ap = argparse.ArgumentParser(prog="python -m paper_figs claims", description=__doc__.splitlines()[0])
    ap.add_argument("builds", nargs="+", type=Path, help="build directories (or claims.csv files), two or more")
    ap.add_argument("--out", type=Path, default=None, help="also write the table as Markdown to this file")
    ap.add_argument("--from-tables", action="store_true",
                    help="compute each build's claims afresh from its CSV tables with this version's criteria "
                         "(instead of reading the claims.csv it wrote)")
    a = ap.parse_args(argv)
    if len(a.builds) < 2:
        ap.error(f"give two or more builds to compare; got {len(a.builds)}")
    read = claims_from_tables if a.from_tables else _read
    table = compare_claims([read(p) for p in a.builds])
    text = markdown_table(table, max_rows=200)
    print(text)
    if a.out is not None:
        a.out.write_text(text + "\n")
    return 0
