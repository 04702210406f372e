"""``python -m paper_figs claims DIR DIR [...]``: the paper's claims of several builds side by side.

Each build writes ``claims.csv`` beside ``report.md``; this command reads two or more of them
(e.g. ``--quick`` at N = 256 and the full build at N = 1024) and prints one row per claim with
each build's verdict and K, whether the verdict is the same in all of them, and, where it is
not, each build's measured value (:func:`paper_figs.claims.compare_claims`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["main"]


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


def main(argv=None) -> int:
    """Entry point; returns the exit status."""
    from .claims import compare_claims
    from .report import markdown_table

    ap = argparse.ArgumentParser(prog="python -m paper_figs claims", description=__doc__.splitlines()[0])
    ap.add_argument("builds", nargs="+", type=Path, help="build directories (or claims.csv files), two or more")
    ap.add_argument("--out", type=Path, default=None, help="also write the table as Markdown to this file")
    a = ap.parse_args(argv)
    if len(a.builds) < 2:
        ap.error(f"give two or more builds to compare; got {len(a.builds)}")
    table = compare_claims([_read(p) for p in a.builds])
    text = markdown_table(table, max_rows=200)
    print(text)
    if a.out is not None:
        a.out.write_text(text + "\n")
    return 0
