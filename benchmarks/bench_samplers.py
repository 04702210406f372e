"""Speed and accuracy of the uniform samplers on force spaces (issue 4, item 5).

Force spaces ``F_0`` of jammed WCA packings (``yielding.generate_packing``,
z = 5, tau = 0; generated once and cached in benchmarks/out/) at N = 256 and
N = 1024.  For each method (``METHODS``; the billiard engineer appends rows):

1. **Step cost**: microseconds per kernel step of the compiled kernel alone,
   in the basis rotated to the principal axes of a pilot run (the
   ``rounding="pilot"`` map of a short CHR run), wall and CPU time
   (``time.process_time``: on a shared machine the wall time includes time the
   process waited for a core).  The ratio to CHR is from the same run.
2. **Time to a 1 % estimate of L** at N = 256: ``sample(P, method,
   target="L", target_rel_error=0.01, rounding="pilot", time_budget=...)``,
   which stops only once the run has also converged (R-hat < 1.01, bulk ESS
   >= 400, 4 chains); wall time, L +- error, R-hat, ESS, and the z-score of
   each method's L against CHR (agreement within the reported errors).
3. ``--long``: one CHR chain of 1e8 steps at N = 256: feasibility after the
   run (``max|A f - b|`` relative, ``min f``) and peak memory.

Run::

    OMP_NUM_THREADS=1 python benchmarks/bench_samplers.py
    OMP_NUM_THREADS=1 python benchmarks/bench_samplers.py --N 256 --skip-L
    OMP_NUM_THREADS=1 python benchmarks/bench_samplers.py --long

Writes benchmarks/out/bench_samplers_speed.csv, bench_samplers_L.csv (and
bench_samplers_long.csv).  Timings are single runs on a shared 2-core machine:
noisy; the load average is recorded with each row.
"""

from __future__ import annotations

import argparse
import os
import resource
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from polytope.sampling import KERNELS, sample
from polytope.sampling.geometry import build_geometry

OUT = Path(__file__).parent / "out"
METHODS = ["chr", "har", "ball", "billiard"]
#: kernel steps timed per method (about 1-5 s each at N = 1024)
STEPS = {"chr": 400_000, "har": 4_000, "ball": 4_000, "billiard": 200}  # billiard: trajectories (~D bounces each)
Z = 5.0
SEED = 1


def force_space_polytope(N: int, z: float = Z, seed: int = SEED):
    """``F_0`` of a cached (or freshly generated) packing; returns (P, seconds to build)."""
    import yielding

    OUT.mkdir(exist_ok=True)
    path = OUT / f"packing_N{N}_z{z:.2f}_seed{seed}.npz"
    if path.exists():
        pk = yielding.load_packing(path)
    else:
        pk = yielding.generate_packing(N, z=z, rng=seed)
        pk.save(path)
    t = time.perf_counter()
    P = yielding.force_space(yielding.contact_network(pk), 0.0)
    P.hull  # noqa: B018  (reduction, timed separately from sampling)
    return P, time.perf_counter() - t


def pilot_geometry(P, rng=0):
    """Geometry with the pilot rounding map of a short CHR run."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a short pilot need not converge
        res = sample(P, "chr", rounding="pilot", n_steps=10 * P.hull.dim, chains=2, rng=rng)
    return build_geometry(P).with_rounding(res.state.T)


def time_kernel(geom, method, steps, rng=0):
    """(wall, cpu) microseconds per step of ``KERNELS[method]`` from the centre."""
    k = KERNELS[method](geom)
    x = np.ascontiguousarray(geom.center.copy())
    g = np.random.default_rng(rng)
    thin = max(1, steps // 100)
    out = np.empty((100, geom.n_free))
    k.run(x, 2, 5, g, out)  # compile / warm caches outside the timing
    t, c = time.perf_counter(), time.process_time()
    k.run(x, 100, thin, g, out)
    dt, dc = time.perf_counter() - t, time.process_time() - c
    n = 100 * thin
    return dt / n * 1e6, dc / n * 1e6


def bench_speed(Ns, methods):
    rows = []
    for N in Ns:
        P, t_hull = force_space_polytope(N)
        geom = pilot_geometry(P)
        base = None
        for m in methods:
            wall, cpu = time_kernel(geom, m, STEPS.get(m, 4000))
            if m == "chr":
                base = cpu
            rows.append(dict(N=N, n=geom.n_free, dim=geom.D, method=m, rounding="pilot",
                             us_per_step_wall=wall, us_per_step_cpu=cpu,
                             cpu_ratio_to_chr=cpu / base if base else np.nan,
                             hull_seconds=t_hull, loadavg=os.getloadavg()[0]))
            print(f"  N={N} {m:8s} {wall:9.3f} us/step wall {cpu:9.3f} us/step cpu", flush=True)
    return pd.DataFrame(rows)


def bench_L(N, methods, budget):
    P, _ = force_space_polytope(N)
    rows = []
    for m in methods:
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            r = sample(P, m, target="L", target_rel_error=0.01, rounding="pilot",
                       time_budget=budget, chains=4, rng=SEED)
        rows.append(dict(N=N, dim=r.dim, method=m, stopped_by=r.stopped_by, wall_s=r.wall_time,
                         cpu_s=r.cpu_time, L=r.L, L_stderr=r.L_stderr, rel_err=r.L_stderr / r.L,
                         rhat=r.rhat, ess=r.ess, converged=r.converged, n_steps_per_chain=r.n_steps,
                         max_eq_residual=r.max_eq_residual, min_f=r.min_x,
                         accept=r.counters.get("accepted", np.nan) / max(1, r.counters.get("steps", 1)),
                         warnings=len(w), loadavg=os.getloadavg()[0]))
        print(f"  N={N} {m:8s} {r.stopped_by:17s} {r.wall_time:7.1f} s  L={r.L:.4f} +- {r.L_stderr:.4f}"
              f"  rhat={r.rhat:.4f} ess={r.ess:.0f}", flush=True)
    df = pd.DataFrame(rows)
    ref = df[df.method == "chr"].iloc[0] if (df.method == "chr").any() else None
    if ref is not None:
        df["z_vs_chr"] = (df.L - ref.L) / np.sqrt(df.L_stderr**2 + ref.L_stderr**2)
        df.loc[df.method == "chr", "z_vs_chr"] = 0.0
    return df


def bench_long(N=256, steps=100_000_000):
    P, _ = force_space_polytope(N)
    t = time.perf_counter()
    r = sample(P, "chr", rounding="pilot", chains=1, n_steps=steps, rng=SEED)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # MB (Linux: kB)
    row = dict(N=N, dim=r.dim, method="chr", chains=1, n_steps=r.n_steps, wall_s=time.perf_counter() - t,
               max_eq_residual=r.max_eq_residual, min_f=r.min_x,
               max_resync_correction=r.counters["max_resync_correction"], peak_rss_MB=rss,
               L=r.L, L_stderr=r.L_stderr, loadavg=os.getloadavg()[0])
    print("  ", row, flush=True)
    return pd.DataFrame([row])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--N", type=int, nargs="+", default=[256, 1024])
    ap.add_argument("--methods", nargs="+", default=METHODS)
    ap.add_argument("--L-budget", type=float, default=300.0, help="seconds per method for the 1 %% L run")
    ap.add_argument("--skip-L", action="store_true")
    ap.add_argument("--skip-speed", action="store_true")
    ap.add_argument("--long", action="store_true", help="1e8-step CHR feasibility run at N=256")
    a = ap.parse_args(argv)
    OUT.mkdir(exist_ok=True)
    pd.set_option("display.width", 200)
    if not a.skip_speed:
        print("step cost (pilot-rotated basis):")
        sp = bench_speed(a.N, a.methods)
        sp.to_csv(OUT / "bench_samplers_speed.csv", index=False)
        print(sp.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    if not a.skip_L:
        print("time to a 1 % estimate of L at N = 256:")
        L = bench_L(256, a.methods, a.L_budget)
        L.to_csv(OUT / "bench_samplers_L.csv", index=False)
        print(L.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    if a.long:
        print("long run:")
        lg = bench_long()
        lg.to_csv(OUT / "bench_samplers_long.csv", index=False)
        print(lg.to_string(index=False, float_format=lambda v: f"{v:.4g}"))


if __name__ == "__main__":
    main()
