"""The hull reduction and the yield-stress LPs of force spaces at scale, phase by phase.

For each N in {1024, 4096, 16384} and z in {5, 6} (the cached packings of
:func:`benchmarks.common.packing`): ``F = force_space(net, 0)``, its hull by
``compute_hull(F.A, F.b, F.tol, route="sparse")`` (CPU seconds of the phases
``implicit`` (the LP(s) that decide the free coordinates), ``rank`` and
``x0`` (the Chebyshev LP when it is not the same LP), LPs, free
coordinates, dimension, Chebyshev radius), and ``yield_stress(net)`` (the
two interval LPs with their polishing). A baseline measured in the same run,
``implicit="lp"`` (the LP rounds first), is given up to ``--baseline-max-N``
with the ratio of the totals and the relative difference of the radii.

    OMP_NUM_THREADS=1 python -m benchmarks.bench_hull [--N 1024 4096 16384] [--z 5 6]

writes ``benchmarks/hull.md``.
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

import yielding
from polytope.hull import compute_hull

from .common import case_seed, packing

OUT = Path(__file__).with_name("hull.md")


def _hull_row(F, implicit: str) -> dict:
    t0 = time.process_time()
    h, c = compute_hull(F.A, F.b, F.tol, route="sparse", implicit=implicit)
    total = time.process_time() - t0
    return dict(total=total, **{k: h.timings[k] for k in ("implicit", "rank", "x0")},
                n_lp=h.n_lp, n_free=h.n_free, n=h.n, dim=h.dim,
                radius=float("nan") if c is None else c.radius,
                backend="-" if c is None else c.backend)


def _yield_row(net) -> dict:
    t0 = time.process_time()
    ys = yielding.yield_stress(net)
    return dict(t_yield=time.process_time() - t0, tau_min=ys.tau_min, tau_max=ys.tau_max,
                yield_backend=ys.backend)


def run_case(N: int, z: float, baseline: bool) -> dict:
    pk, _ = packing(N, z, case_seed(N, z))
    net = yielding.contact_network(pk)
    F = yielding.force_space(net, 0.0, interval=(-1.0, 1.0))
    row = dict(N=N, z=z, **_hull_row(F, "auto"))
    if baseline:
        base = _hull_row(F, "lp")
        row.update(base_total=base["total"], base_implicit=base["implicit"],
                   base_n_lp=base["n_lp"], same_free=base["n_free"] == row["n_free"],
                   radius_rel=abs(row["radius"] - base["radius"]) / base["radius"])
    row.update(_yield_row(net))
    row["rss_gb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    return row


def _table(rows) -> str:
    head = ("| N | z | n | n_free | dim | LPs | implicit | rank | x0 | hull total | radius "
            "(backend) | baseline `lp` total (LPs) | ratio | same free | radius rel. diff | "
            "yield_stress | tau_min, tau_max | peak RSS so far (GB) |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        if "base_total" in r:
            base = (f"{r['base_total']:.1f} ({r['base_n_lp']}) | {r['base_total'] / r['total']:.1f} | "
                    f"{r['same_free']} | {r['radius_rel']:.1e}")
        else:
            base = "- | - | - | -"
        lines.append(
            f"| {r['N']} | {r['z']:g} | {r['n']} | {r['n_free']} | {r['dim']} | {r['n_lp']} | "
            f"{r['implicit']:.1f} | {r['rank']:.1f} | {r['x0']:.1f} | {r['total']:.1f} | "
            f"{r['radius']:.10g} ({r['backend']}) | {base} | {r['t_yield']:.1f} "
            f"({r['yield_backend']}) | {r['tau_min']:.10g}, {r['tau_max']:.10g} | "
            f"{r['rss_gb']:.2f} |")
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, nargs="+", default=[1024, 4096, 16384])
    ap.add_argument("--z", type=float, nargs="+", default=[5.0, 6.0])
    ap.add_argument("--baseline-max-N", type=int, default=4096)
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    rows = []
    for N in args.N:
        for z in args.z:
            rows.append(run_case(N, z, N <= args.baseline_max_N))
            print(_table(rows[-1:]).splitlines()[-1], flush=True)
    cmd = "OMP_NUM_THREADS=1 python -m benchmarks.bench_hull " + " ".join(sys.argv[1:])
    text = (f"# Hull reduction and yield-stress LPs at scale\n\n`{cmd.strip()}`\n\n"
            "CPU seconds (time.process_time) on a shared 2-core machine (loaded by other "
            "jobs: wall times are larger). Hull: `compute_hull(F.A, F.b, F.tol, "
            "route=\"sparse\")` of `F = force_space(net, 0)`, default `implicit=\"auto\"` "
            "(above 1000 columns: the Chebyshev LP on all coordinates decides them, CLARABEL); "
            "baseline `implicit=\"lp\"`: the LP rounds (HiGHS IPX + crossover, then warm "
            "simplex) before the rank phase and the Chebyshev LP. `yield_stress(net)`: both "
            "interval LPs with polishing (above 5000 contacts CLARABEL + HiGHS crossover).\n\n"
            + _table(rows) + "\n")
    args.out.write_text(text)


if __name__ == "__main__":
    main()
