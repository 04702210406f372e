"""How the report writes numbers, and the margin of the paper's approximate laws.

Shared by :mod:`paper_figs.report` (which re-exports both) and :mod:`paper_figs.claims`.
"""

from __future__ import annotations

import math

__all__ = ["fmt", "APPROX_MARGIN"]

#: Margin of the paper's approximate laws ("approximately", "well approximated"): a value
#: within it of the claim counts as agreeing approximately (:mod:`paper_figs.claims`).
APPROX_MARGIN = 0.15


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
