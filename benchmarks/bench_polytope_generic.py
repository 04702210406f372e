"""Timings of the generic polytope geometry on a force-space-sized random polytope.

Run from the repository root:
``OMP_NUM_THREADS=1 python -m benchmarks.bench_polytope_generic [--m 2051 --n 2560]``

The polytope: ``A`` (m, n) with 4 random normal entries per column in the
first m - 1 rows plus one dense row of U(0.5, 1.5) entries (which makes P
bounded), ``b = A x*`` with ``x* ~ U(0.5, 1.5)`` (so P has an interior
point). Like a force space: O(1) entries, ~5 nonzeros per column, m ~ 0.8 n.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from .common import argument_parser


def random_polytope_data(m: int, n: int, *, nnz_per_col: int = 4, rng=None):
    """(A (m, n) csr, b (m,)) as described in the module docstring."""
    rng = np.random.default_rng(rng)
    rows = np.stack([rng.choice(m - 1, size=nnz_per_col, replace=False) for _ in range(n)])
    cols = np.repeat(np.arange(n), nnz_per_col)
    A = sp.coo_array((rng.normal(size=n * nnz_per_col), (rows.ravel(), cols)), shape=(m - 1, n))
    A = sp.vstack([A, sp.csr_array(rng.uniform(0.5, 1.5, size=(1, n)))], format="csr")
    x_star = rng.uniform(0.5, 1.5, size=n)
    return A, A @ x_star


class _Timer:
    """Wall and CPU time of a block (CPU is the better number on a shared machine)."""

    def __enter__(self):
        self.w, self.c = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc):
        self.wall = time.perf_counter() - self.w
        self.cpu = time.process_time() - self.c
        return False

    def __str__(self):
        return f"wall {self.wall:6.2f} s  cpu {self.cpu:6.2f} s"


def main(argv=None):
    from polytope import Polytope

    ap = argument_parser("bench_polytope_generic", __doc__)
    ap.add_argument("--m", type=int, default=2051)
    ap.add_argument("--n", type=int, default=2560)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--bounds", type=int, default=100,
                    help="facet bounds of this many coordinates (0: none, -1: all)")
    args = ap.parse_args(argv)
    A, b = random_polytope_data(args.m, args.n, rng=args.seed)
    P = Polytope(A, b)
    # Warm up HiGHS/OSQP once (library load) on a tiny problem, outside the timings.
    Q = Polytope(np.ones((1, 2)), [1.0])
    Q.hull, Q.project(np.zeros(2))

    with _Timer() as t:
        h = P.hull
    print(f"m={P.m} n={P.n} nnz={P.A.nnz}: rank={h.rank} dim={h.dim} "
          f"implicit zeros={int((~h.free).sum())} LPs={h.n_lp}")
    print(f"hull (implicit eqs + pivoted QR + Chebyshev x0): {t}  cpu by step: "
          + ", ".join(f"{k} {v:.2f} s" for k, v in h.timings.items()))
    for backend in ("highs", "scipy", "cvxpy"):
        with _Timer() as t:
            c = P.chebyshev_center(backend=backend)
        note = "  (solved inside hull, cached)" if backend == "highs" else ""
        print(f"chebyshev[{backend}]: {t}  radius={c.radius:.12g} {c.status.name}{note}")
    with _Timer() as t:
        r = P.maximize(np.ones(P.n))
    print(f"maximize sum x [highs]: {t}  fun={r.fun:.12g}")
    if args.bounds:
        idx = None if args.bounds < 0 else np.arange(min(args.bounds, P.n))
        with _Timer() as t:
            fb = P.facet_bounds(indices=idx)
        k = P.n if idx is None else idx.size
        print(f"facet_bounds[highs] of {k} coordinates: {t}  LPs={fb.n_lp} ok={fb.ok}  "
              f"cpu/LP={t.cpu / max(fb.n_lp, 1):.3f} s -> all {P.n}: ~"
              f"{t.cpu / max(k, 1) * P.n:.0f} s cpu (extrapolated)" if idx is not None else
              f"facet_bounds[highs] of all {k} coordinates: {t}  LPs={fb.n_lp} ok={fb.ok}")
    x = P.hull.x0 + 0.5 * np.random.default_rng(1).normal(size=P.n)
    with _Timer() as t:
        y = P.projection(x)
    print(f"projection: {t}  eq_res={y.eq_residual:.2e} min_x={y.min_x:.2e} {y.message}")


if __name__ == "__main__":
    main()
