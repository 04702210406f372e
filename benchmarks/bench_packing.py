"""Benchmark of yielding.generate_packing: wall time and peak memory.

Run from the repository root::

    python -m benchmarks.bench_packing            # N = 256, 1024 at z = 5, 6
    python -m benchmarks.bench_packing --all-z    # the six z values at N = 1024
    python -m benchmarks.bench_packing --N 256 1024 --z 5 6 --potential wca --seed 0

Prints a table and writes it as CSV into ``benchmarks/out/``. Peak memory is
the tracemalloc peak of Python/numpy allocations during the call (numba's and
scipy's C-level scratch memory is not seen by tracemalloc), plus the process
max RSS from ``resource.getrusage`` after the run. Time and memory are
taken in two identical runs (same seed, so the same packing, checked), since
tracemalloc slows the Python parts down. The numba kernels are
compiled (or loaded from cache) by a warm-up call before timing.
"""

from __future__ import annotations

import resource
import time
import tracemalloc

import numpy as np

from yielding import contact_network, generate_packing

from .common import OUT, SIX_Z, argument_parser, write_csv


def run_one(N: int, z: float, potential: str, seed: int) -> dict:
    t0 = time.perf_counter()
    p = generate_packing(N, z=z, potential=potential, rng=seed)
    seconds = time.perf_counter() - t0
    # memory in a second, identical (deterministic) run: tracemalloc slows Python code
    tracemalloc.start()
    q = generate_packing(N, z=z, potential=potential, rng=seed)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert q.positions.tobytes() == p.positions.tobytes()
    net = contact_network(p)
    fn = net.net_forces(net.md_forces)[net.particles]
    balance = float(np.sqrt((fn ** 2).sum(axis=1)).max() / net.md_forces.mean())
    m = p.meta
    return {
        "N": N, "potential": potential, "seed": seed, "z_target": z,
        "phi": round(m["phi"], 6), "phi_eff": round(m["phi_eff"], 6),
        "z": round(net.z, 4), "rattlers": net.n_rattlers, "contacts": net.n_contacts,
        "trials": len(m["trials"]), "fire_steps": m["fire_steps"],
        "max_force_ratio": f"{m['max_force_ratio']:.2e}",
        "balance_stored": f"{balance:.2e}",
        "seconds": round(seconds, 2),
        "peak_MB": round(peak / 2 ** 20, 2),
    }


def print_table(rows: list[dict], columns: list[str]) -> None:
    width = {c: max(len(c), *(len(str(r[c])) for r in rows)) for c in columns}
    print("  ".join(c.rjust(width[c]) for c in columns))
    for r in rows:
        print("  ".join(str(r[c]).rjust(width[c]) for c in columns))


def main(argv=None) -> None:
    ap = argument_parser("bench_packing", __doc__)
    ap.add_argument("--all-z", action="store_true",
                    help="N = 1024 at z = 4.1, 4.25, 4.5, 5.0, 5.5, 6.0 (the packings of the figures)")
    ap.add_argument("--N", type=int, nargs="+", default=[256, 1024])
    ap.add_argument("--z", type=float, nargs="+", default=[5.0, 6.0])
    ap.add_argument("--potential", default="wca", choices=["wca", "harmonic"])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    cases = [(1024, z) for z in SIX_Z] if args.all_z else [(n, z) for n in args.N for z in args.z]

    generate_packing(64, z=5.0, potential=args.potential, rng=0)  # numba compile / cache load
    rows = []
    for N, z in cases:
        rows.append(run_one(N, z, args.potential, args.seed))
        print(f"  done N={N} z={z}: {rows[-1]['seconds']} s", flush=True)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    if args.all_z:
        cols = ["N", "z_target", "phi", "phi_eff", "z", "rattlers", "seconds"]
    else:
        cols = ["N", "z_target", "phi_eff", "z", "rattlers", "trials", "fire_steps",
                "max_force_ratio", "balance_stored", "seconds", "peak_MB"]
    print(f"\ngenerate_packing, potential={args.potential}, seed={args.seed}")
    print_table(rows, cols)
    print(f"process max RSS: {rss:.0f} MB")
    name = f"packing_{'all_z' if args.all_z else 'timing'}_{args.potential}.csv"
    write_csv(OUT / name, rows)
    print(f"written {OUT / name}")


if __name__ == "__main__":
    main()
