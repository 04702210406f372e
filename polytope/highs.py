"""Helpers around :mod:`highspy` (HiGHS, https://highs.dev): a silent model, an LP
passed in one call, and its status, solution and row duals read back.

:mod:`polytope.lp`, :mod:`polytope.hull`, :mod:`polytope.facets` and
:class:`polytope.Polytope` call HiGHS only through these, as ``highs.run(h)``
(looked up here at each call, so a test can substitute an outcome).

Huangfu & Hall, "Parallelizing the dual revised simplex method",
Math. Prog. Comp. 10, 119 (2018), doi:10.1007/s12532-017-0130-5.
"""

from __future__ import annotations

import os
import sys
import threading
from types import MappingProxyType

import numpy as np
import scipy.sparse as sp

import highspy

__all__ = ["new_highs", "pass_lp", "run", "run_for_row_duals", "GEOM_OPTIONS", "STATUS_MAP", "INF"]

INF = highspy.kHighsInf

#: HiGHS tolerances for the LPs that decide the geometry (defaults are 1e-7):
#: a coordinate is declared free when it exceeds ``tol`` (default 1e-7 of the
#: typical coordinate), which must stay well above the feasibility slack.
GEOM_OPTIONS = MappingProxyType({"primal_feasibility_tolerance": 1e-9,
                                 "dual_feasibility_tolerance": 1e-9})

_banner_lock = threading.Lock()
_banner_done = False


def new_highs(options: dict | None = None) -> highspy.Highs:
    """A silent :class:`highspy.Highs` instance.

    The C++ constructor prints a licence banner to file descriptor 1 on the
    first construction in a process, before any option can be set; library
    code must not print, so that first construction runs with fd 1 pointed at
    /dev/null.
    """
    global _banner_done
    if not _banner_done:
        with _banner_lock:
            if not _banner_done:
                h = _construct_silently()
                _banner_done = True
            else:
                h = highspy.Highs()
    else:
        h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    for key, value in (options or {}).items():
        h.setOptionValue(key, value)
    return h


def _construct_silently() -> highspy.Highs:
    try:
        sys.stdout.flush()
        fd = sys.__stdout__.fileno() if sys.__stdout__ is not None else 1
    except (AttributeError, OSError, ValueError):
        return highspy.Highs()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), fd)
            h = highspy.Highs()
    finally:
        os.dup2(saved, fd)
        os.close(saved)
    return h


def pass_lp(h: highspy.Highs, c, A_rows, row_lo, row_hi, col_lo, col_hi,
            maximize: bool = False) -> None:
    """Load ``min/max c.x s.t. row_lo <= A x <= row_hi, col_lo <= x <= col_hi``.

    Parameters
    ----------
    c : (n,) float
    A_rows : scipy.sparse (k, n)
    row_lo, row_hi : (k,) float, may hold +-inf
    col_lo, col_hi : (n,) float, may hold +-inf
    """
    n = int(np.size(c))
    A = sp.csc_array(A_rows, dtype=np.float64)
    A.sort_indices()
    lp = highspy.HighsLp()
    lp.num_col_ = n
    lp.num_row_ = int(A.shape[0])
    lp.col_cost_ = np.ascontiguousarray(c, dtype=np.float64)
    lp.col_lower_ = _inf(col_lo)
    lp.col_upper_ = _inf(col_hi)
    lp.row_lower_ = _inf(row_lo)
    lp.row_upper_ = _inf(row_hi)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.num_col_ = n
    lp.a_matrix_.num_row_ = int(A.shape[0])
    lp.a_matrix_.start_ = A.indptr.astype(np.int32)
    lp.a_matrix_.index_ = A.indices.astype(np.int32)
    lp.a_matrix_.value_ = A.data
    lp.sense_ = highspy.ObjSense.kMaximize if maximize else highspy.ObjSense.kMinimize
    status = h.passModel(lp)
    if status == highspy.HighsStatus.kError:
        raise RuntimeError(f"highspy passModel failed: {status}")


def _inf(v) -> np.ndarray:
    v = np.array(v, dtype=np.float64, copy=True)
    v[v == np.inf] = INF
    v[v == -np.inf] = -INF
    return v


M = highspy.HighsModelStatus

#: HiGHS model status -> name of :class:`polytope.lp.LPStatus` member.
STATUS_MAP = {
    M.kOptimal: "OPTIMAL",
    M.kInfeasible: "INFEASIBLE",
    M.kUnbounded: "UNBOUNDED",
    M.kUnboundedOrInfeasible: "AMBIGUOUS",
    M.kTimeLimit: "LIMIT",
    M.kIterationLimit: "LIMIT",
    M.kSolutionLimit: "LIMIT",
    M.kInterrupt: "LIMIT",
    M.kMemoryLimit: "LIMIT",
    M.kObjectiveBound: "LIMIT",
    M.kObjectiveTarget: "LIMIT",
}


def run(h: highspy.Highs):
    """Run the loaded model; return (status name, x or None, objective, message)."""
    h.run()
    ms = h.getModelStatus()
    name = STATUS_MAP.get(ms, "NUMERICAL")
    message = h.modelStatusToString(ms)
    info = h.getInfo()
    x = None
    # A primal point is returned only when HiGHS says it is feasible
    # (primal_solution_status 2 == kSolutionStatusFeasible).
    if info.primal_solution_status == 2:
        x = np.array(h.getSolution().col_value, dtype=np.float64)
    fun = float(info.objective_function_value) if x is not None else float("nan")
    if name == "OPTIMAL" and x is None:
        name = "NUMERICAL"
        message += " (no feasible primal solution reported)"
    return name, x, fun, message


def run_for_row_duals(h: highspy.Highs):
    """Run the loaded model; return (status name, row duals or None, objective, message, pivots).

    For a model that is the LP dual of the problem of interest: the row duals
    are then that problem's primal solution. They are returned only when
    HiGHS reports both a feasible primal and a feasible dual solution
    (solution status 2, kSolutionStatusFeasible).
    """
    h.run()
    ms = h.getModelStatus()
    name = STATUS_MAP.get(ms, "NUMERICAL")
    message = h.modelStatusToString(ms)
    info = h.getInfo()
    pivots = int(max(info.simplex_iteration_count, 0))
    y = None
    if info.primal_solution_status == 2 and info.dual_solution_status == 2:
        y = np.array(h.getSolution().row_dual, dtype=np.float64)
    fun = float(info.objective_function_value) if y is not None else float("nan")
    if name == "OPTIMAL" and y is None:
        name = "NUMERICAL"
        message += " (no feasible primal and dual solution reported)"
    return name, y, fun, message, pivots
