"""The default rounding="auto" of polytope.sample against both fixed routes (None, "dikin").

On a fresh packing (N = 1024, z = 6 by default) at 0, 0.5, 0.9, 0.99, 0.999 tau_m: the Dikin axis
spread that "auto" decides on, its choice, and for each fixed route the wall time until L is known
to 1 % with converged chains (split R-hat < 1.01, bulk ESS >= 400), capped at --budget seconds,
with R-hat, ESS and L. "auto" runs exactly the route it chooses (checked in tests/test_near_yield.py),
so its cost is that route's plus the spread measurement (setup time, given).

    OMP_NUM_THREADS=1 python -m benchmarks.bench_auto_rounding [--N 1024] [--z 6] [--budget 180]
        [--route none|dikin|both]   -> out/bench_auto_rounding_<route>.csv
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
import pandas as pd

import yielding
from polytope import sample
from polytope.sampling.geometry import build_geometry
from polytope.sampling.rounding import AUTO_SPREAD, dikin_spread

from .common import OUT

FRACTIONS = (0.0, 0.5, 0.9, 0.99, 0.999)


def run(N: int, z: float, seed: int, budget: float, routes) -> pd.DataFrame:
    pk = yielding.generate_packing(N, z=z, rng=seed)
    net = yielding.contact_network(pk)
    ys = yielding.yield_stress(net)
    rows = []
    for frac in FRACTIONS:
        P = yielding.force_space(net, frac * ys.tau_max, interval=ys)
        t0 = time.perf_counter()
        spread = dikin_spread(build_geometry(P, need_basis=True))
        t_spread = time.perf_counter() - t0
        for route in routes:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                t0 = time.perf_counter()
                r = sample(P, rounding=None if route == "none" else route, time_budget=budget,
                           target_rel_error=0.01, rng=seed)
                wall = time.perf_counter() - t0
            L = float(np.sqrt(r.mean_sq_distance))
            rows.append(dict(N=N, z=z, seed=seed, tau_frac=frac, dim=P.dim, dikin_spread=spread,
                             auto_choice="dikin" if spread >= AUTO_SPREAD else "none", spread_seconds=t_spread,
                             route=route, wall=wall, converged=bool(r.converged), rhat=float(r.rhat),
                             ess=float(r.ess), L=L, method=r.method))
            print(rows[-1], flush=True)
    return pd.DataFrame(rows)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, default=1024)
    ap.add_argument("--z", type=float, default=6.0)
    ap.add_argument("--seed", type=int, default=2027)
    ap.add_argument("--budget", type=float, default=180.0)
    ap.add_argument("--route", choices=("none", "dikin", "both"), default="both")
    a = ap.parse_args(argv)
    routes = ("none", "dikin") if a.route == "both" else (a.route,)
    t = run(a.N, a.z, a.seed, a.budget, routes)
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / f"bench_auto_rounding_{a.route}.csv"
    t.to_csv(path, index=False)
    print(t.to_string(index=False))
    print(f"-> {path}")


if __name__ == "__main__":
    main()
