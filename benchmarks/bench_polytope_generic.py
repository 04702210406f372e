"""Timings of the generic polytope geometry on a force-space-sized random polytope.

Run: ``OMP_NUM_THREADS=1 python benchmarks/bench_polytope_generic.py [--m 2051 --n 2560]``

The polytope: ``A`` (m, n) with 4 random normal entries per column in the
first m - 1 rows plus one dense row of U(0.5, 1.5) entries (which makes P
bounded), ``b = A x*`` with ``x* ~ U(0.5, 1.5)`` (so P has an interior
point). Like a force space: O(1) entries, ~5 nonzeros per column, m ~ 0.8 n.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.sparse as sp


def random_polytope_data(m: int, n: int, *, nnz_per_col: int = 4, rng=None):
    """(A (m, n) csr, b (m,)) as described in the module docstring."""
    rng = np.random.default_rng(rng)
    rows = np.stack([rng.choice(m - 1, size=nnz_per_col, replace=False) for _ in range(n)])
    cols = np.repeat(np.arange(n), nnz_per_col)
    A = sp.coo_array((rng.normal(size=n * nnz_per_col), (rows.ravel(), cols)), shape=(m - 1, n))
    A = sp.vstack([A, sp.csr_array(rng.uniform(0.5, 1.5, size=(1, n)))], format="csr")
    x_star = rng.uniform(0.5, 1.5, size=n)
    return A, A @ x_star


def main(argv=None):
    from polytope import Polytope

    ap = argparse.ArgumentParser()
    ap.add_argument("--m", type=int, default=2051)
    ap.add_argument("--n", type=int, default=2560)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip-bounds", action="store_true")
    args = ap.parse_args(argv)
    A, b = random_polytope_data(args.m, args.n, rng=args.seed)
    P = Polytope(A, b)
    # Warm up HiGHS once (library load) on a tiny problem, outside the timings.
    Polytope(np.ones((1, 2)), [1.0]).hull

    t = time.perf_counter()
    h = P.hull
    t_hull = time.perf_counter() - t
    print(f"m={P.m} n={P.n} nnz={P.A.nnz}: rank={h.rank} dim={h.dim} "
          f"implicit zeros={int((~h.free).sum())} LPs={h.n_lp}")
    print(f"hull (implicit eqs + QR + x0): {t_hull:.2f} s")
    for backend in ("highs", "scipy", "cvxpy"):
        t = time.perf_counter()
        c = P.chebyshev_center(backend=backend)
        print(f"chebyshev[{backend}]: {time.perf_counter() - t:.2f} s  radius={c.radius:.10g} "
              f"status={c.status.name}  (highs cached from hull)" if backend == "highs" else
              f"chebyshev[{backend}]: {time.perf_counter() - t:.2f} s  radius={c.radius:.10g} "
              f"status={c.status.name}")
    t = time.perf_counter()
    r = P.maximize(np.ones(P.n))
    print(f"maximize sum x: {time.perf_counter() - t:.2f} s  fun={r.fun:.10g}")
    if not args.skip_bounds:
        t = time.perf_counter()
        fb = P.facet_bounds()
        print(f"facet_bounds[highs]: {time.perf_counter() - t:.2f} s  LPs={fb.n_lp} "
              f"ok={fb.ok} mean width={fb.width.mean():.4g}")
    t = time.perf_counter()
    y = P.projection(P.hull.x0 + 0.5 * np.random.default_rng(1).normal(size=P.n))
    print(f"projection: {time.perf_counter() - t:.2f} s  eq_res={y.eq_residual:.2e} "
          f"min_x={y.min_x:.2e} status={y.status}")


if __name__ == "__main__":
    main()
