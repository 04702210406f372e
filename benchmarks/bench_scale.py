"""Large systems: the force space, its hull and the billiard walk from N = 1024 to 16384.

For each N in ``--N`` and z in ``--z`` (default N in {1024, 4096, 16384}, z in
{5, 6}), in a fresh process per case so that its peak memory is its own:

* the packing's generation time (from the cache's side file, when it was
  generated there), the contact network, the two LPs of the tau interval;
* ``F_tau`` at tau = 0: the matrix, the hull by phase (implicit equalities,
  rank, interior point) and its route, the Chebyshev centre;
* the billiard walk's cost per bounce on the route ``"auto"`` picks and on the
  routes of ``--routes`` (dense float64 / float32 projector, sparse), from a
  short run of a few trajectories of D bounces, against this machine's floor:
  ``5 n`` doubles streamed at the copy bandwidth measured in the same process;
* ``L`` at tau = 0 and at 0.9 tau_m (``jobs`` chain threads, 4 dispersed chains,
  stop at 1 % once R-hat < 1.01 and ESS >= 400, or at ``--budget`` seconds);
* the peak resident memory of the case's process and of its workers.

Where both hull routes fit (``--dense-max``, default N <= 4096), the dense
route runs in the same command, on the same matrix, and the two are compared:
dimension, implicit zeros, rank, Chebyshev radius.

Run from the repository root::

    OMP_NUM_THREADS=1 python -m benchmarks.bench_scale                  # the whole table
    OMP_NUM_THREADS=1 python -m benchmarks.bench_scale --N 1024 4096 --z 5 --budget 120
    OMP_NUM_THREADS=1 python -m benchmarks.bench_scale --no-sample      # geometry only

Results: ``benchmarks/out/bench_scale.csv`` and the same table as Markdown
beside it (with the command line); ``benchmarks/scale.md`` holds the
measurements with their discussion. Timings are wall seconds on
this machine; a machine shared with other jobs says so in the report.
"""

from __future__ import annotations

import json
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
import resource
import time

import numpy as np

from .common import (OUT, argument_parser, case_seed, command_line, generation_seconds, packing,
                      write_csv)


def _rss_gb() -> tuple[float, float]:
    """Peak resident memory (GB) of this process and of its finished children."""
    me = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    ch = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1e6
    return me, ch


def _timed(fn, *a, **kw):
    t = time.perf_counter()
    out = fn(*a, **kw)
    return out, time.perf_counter() - t


def _hull_row(P, prefix: str) -> dict:
    """Build ``P.hull`` and its Chebyshev centre; their times, route and facts."""
    h, t_hull = _timed(lambda: P.hull)
    c, t_cheb = _timed(P.chebyshev_center)
    tm = dict(h.timings)
    return {f"{prefix}route": h.route, f"{prefix}hull_s": t_hull,
            f"{prefix}implicit_s": tm.get("implicit", np.nan), f"{prefix}rank_s": tm.get("rank", np.nan),
            f"{prefix}x0_s": tm.get("x0", np.nan), f"{prefix}cheb_s": t_cheb,
            f"{prefix}dim": int(h.dim), f"{prefix}rank": int(h.rank),
            f"{prefix}n_implicit": int((~np.asarray(h.free)).sum()), f"{prefix}r_cheb": float(c.radius),
            f"{prefix}pivot_gap": float(getattr(h, "pivot_gap", np.nan)),
            f"{prefix}nnz_factor": int(getattr(h, "nnz_factor", 0) or 0)}


#: bounces per trajectory of the per-bounce timing on the sparse route (a
#: sparse solve each); the dense routes run trajectories of D bounces, as the walk does
BOUNCE_SAMPLE = 400
#: the per-bounce routes timed beside "auto": (label, billiard options)
ROUTES = (("dense64", {"route": "dense", "p_dtype": "float64"}),
          ("dense32", {"route": "dense", "p_dtype": "float32"}),
          ("sparse", {"route": "sparse"}))


def _bounce_cost(P, options: dict, n_traj: int, seed: int) -> dict:
    """Microseconds per bounce of a short billiard run (one core, tuning off), the
    projector's build seconds and storage."""
    from polytope.sampling import KERNELS
    from polytope.sampling.geometry import build_geometry
    from polytope.sampling.kernels import billiard as bk

    geom = build_geometry(P)
    cap = BOUNCE_SAMPLE if options.get("route") == "sparse" else max(BOUNCE_SAMPLE, geom.D)
    t = time.perf_counter()
    k = KERNELS["billiard"](geom, tune=False, max_bounces=cap, **options)
    build = time.perf_counter() - t
    x = np.array(geom.center, dtype=np.float64)
    out = np.empty((1, geom.n_free))
    rng = np.random.default_rng(seed)
    k.run(x, 1, 1, rng, out)                # compile and warm the route's caches
    t = time.process_time()
    st = k.run(x, n_traj, 1, rng, np.empty((n_traj, geom.n_free)))
    cpu = time.process_time() - t
    row = dict(route=k.route_label, p_dtype=k.options["p_dtype"] if k.route == "dense" else "-",
               us_per_bounce=1e6 * cpu / max(1, st["bounces"]), build_s=build)
    bk.release_arrays(geom)                   # free this route's projector before the next
    return row


def _bandwidth_floor(n: int) -> dict:
    """Copy bandwidth of this machine (numpy, 2 x 0.4 GB, best of 3) and the
    floor: ``5 n`` doubles streamed per bounce."""
    a = np.ones(50_000_000)
    b = np.empty_like(a)
    best = np.inf
    for _ in range(3):
        t = time.perf_counter()
        np.copyto(b, a)
        best = min(best, time.perf_counter() - t)
    bw = 2 * a.nbytes / best
    return dict(bandwidth_gbs=bw / 1e9, floor_us=1e6 * 5 * 8 * n / bw)


def _sample_row(P, tag: str, budget: float, jobs: int, seed: int, options: dict) -> dict:
    """One L run: its estimate, diagnostics, wall time and bounces (``cpu_main``: the
    calling process only, without its workers')."""
    from polytope import sample

    r, wall = _timed(sample, P, chains=4, target_rel_error=0.01, time_budget=budget, jobs=jobs, rng=seed,
                     options=dict(options) or None)
    c = r.counters
    bounces = int(c.get("bounces", 0)) + int(c.get("burn_in", {}).get("bounces", 0))
    return {f"L_{tag}": float(r.L) if hasattr(r, "L") else float(np.sqrt(r.mean_sq_distance)),
            f"L_{tag}_rel": float(r.mean_sq_distance_stderr / r.mean_sq_distance / 2),
            f"rhat_{tag}": float(r.rhat), f"ess_{tag}": float(r.ess), f"converged_{tag}": bool(r.converged),
            f"wall_{tag}_s": wall, f"cpu_main_{tag}_s": float(r.cpu_time), f"bounces_{tag}": bounces,
            f"route_{tag}": str(c.get("billiard_route", "")), f"p_build_{tag}_s": float(c.get("p_build_time", 0.0)),
            f"m_{tag}": float(np.mean([float(p.get("m", np.nan)) for p in r.state.kernel_params])),
            f"max_resync_{tag}": float(c.get("max_resync", np.nan))}


def measure(N: int, z: float, *, dense: bool, sample_L: bool, budget: float, jobs: int,
            n_traj: int, options: dict, L_at=(0.0, 0.9), routes=("dense32",)) -> dict:
    """Every measurement of one (N, z) case (run in a fresh process)."""
    import polytope
    import yielding

    seed = case_seed(N, z)
    pk, gen = packing(N, z, seed)
    row = dict(N=N, z_target=z, seed=seed, packing_s=gen or generation_seconds(N, z, seed) or np.nan)
    net, row["network_s"] = _timed(yielding.contact_network, pk)
    ys, row["interval_s"] = _timed(yielding.yield_stress, net)
    F, row["force_space_s"] = _timed(yielding.force_space, net, 0.0, interval=ys)
    row.update(z=float(net.z), n_particles=int(net.n_particles), n_contacts=int(net.n_contacts),
               tau_min=float(ys.tau_min), tau_m=float(ys.tau_max))
    row.update(_hull_row(F, ""))
    row["rss_geometry_gb"] = _rss_gb()[0]
    row["n_free"] = int(np.count_nonzero(F.hull.free))
    row.update(_bandwidth_floor(row["n_free"]))
    for label, opts in (("auto", {}),) + tuple(r for r in ROUTES if r[0] in routes):
        auto = (row.get("bounce_auto_route"), row.get("bounce_auto_p_dtype"))
        if label == "dense32" and auto in (("hybrid", "float32"), ("dense", "float32")):
            row.update({f"bounce_dense32_{k}": row[f"bounce_auto_{k}"] for k in ("route", "p_dtype",
                        "us_per_bounce", "build_s", "per_floor")})     # the same route: not run twice
            continue
        try:
            b = _bounce_cost(F, opts, n_traj, seed)
        except polytope.errors.MemoryLimitError as e:
            b = dict(route=f"refused ({e.needed / 1e9:.1f} GB)", us_per_bounce=np.nan)
        b["per_floor"] = b["us_per_bounce"] / row["floor_us"]
        row.update({f"bounce_{label}_{k}": v for k, v in b.items()})
    for k, frac in enumerate(L_at if sample_L else ()):
        Ft = F if frac == 0.0 else yielding.force_space(net, frac * ys.tau_max, interval=ys)
        row.update(_sample_row(Ft, f"{frac:g}", budget, jobs, seed + k, options))
    if dense:
        D = polytope.Polytope(F.A, F.b, tol=F.tol, hull_route="dense")
        row.update(_hull_row(D, "dense_"))
        Fs = polytope.Polytope(F.A, F.b, tol=F.tol, hull_route="sparse")
        row.update(_hull_row(Fs, "sparse_"))
        row["routes_agree"] = bool(row["dense_dim"] == row["sparse_dim"] and row["dense_rank"] == row["sparse_rank"]
                                   and row["dense_n_implicit"] == row["sparse_n_implicit"]
                                   and np.array_equal(D.hull.free, Fs.hull.free))
    row["rss_peak_gb"], row["rss_workers_gb"] = _rss_gb()
    return row


def _in_child(args):
    (N, z), kw = args
    return measure(N, z, **kw)


def _markdown(rows: list[dict], cmd: str) -> str:
    cols = [("N", "N"), ("z", "z"), ("n_contacts", "n"), ("dim", "D"), ("packing_s", "packing s"),
            ("interval_s", "tau LPs s"), ("route", "hull route"), ("hull_s", "hull s"),
            ("implicit_s", "implicit s"), ("rank_s", "rank s"), ("x0_s", "x0 s"), ("cheb_s", "Chebyshev s"),
            ("dense_hull_s", "dense hull s"), ("routes_agree", "routes agree"),
            ("bounce_auto_route", "billiard route"), ("bounce_auto_p_dtype", "P dtype"),
            ("bounce_auto_build_s", "P build s"), ("bounce_auto_us_per_bounce", "us/bounce"),
            ("floor_us", "floor us"), ("bounce_auto_per_floor", "/ floor"),
            ("bounce_dense64_us_per_bounce", "float64 us/bounce"),
            ("bounce_dense32_us_per_bounce", "float32 us/bounce"), ("bounce_sparse_us_per_bounce", "sparse us/bounce"),
            ("rss_peak_gb", "peak RSS GB")]
    tags = sorted({k[2:] for r in rows for k in r if k.startswith("L_") and not k.endswith("_rel")}, key=float)
    at = len(cols) - 1
    for tag in tags:
        name = "L(0)" if tag == "0" else f"L({tag} tau_m)"
        cols[at:at] = [(f"L_{tag}", name), (f"L_{tag}_rel", "rel err"), (f"rhat_{tag}", "R-hat"),
                       (f"ess_{tag}", "ESS"), (f"bounces_{tag}", "bounces"), (f"m_{tag}", "m"),
                       (f"wall_{tag}_s", "wall s")]
        at += 7

    def fmt(v):
        if isinstance(v, (bool, np.bool_)):
            return "yes" if v else "no"
        if isinstance(v, (float, np.floating)):
            return "-" if not np.isfinite(v) else (f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}")
        return str(v)
    head = "| " + " | ".join(c[1] for c in cols) + " |"
    lines = [head, "|" + "---|" * len(cols)]
    for r in rows:
        lines.append("| " + " | ".join(fmt(r.get(k, "-")) for k, _ in cols) + " |")
    return f"Command: `{cmd}`\n\n" + "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argument_parser("bench_scale", __doc__)
    ap.add_argument("--N", type=int, nargs="+", default=[1024, 4096, 16384])
    ap.add_argument("--z", type=float, nargs="+", default=[5.0, 6.0])
    ap.add_argument("--budget", type=float, default=1200.0, help="sampling cap per L, seconds")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--csv", default="bench_scale.csv", help="table file under benchmarks/out (and its .md)")
    ap.add_argument("--dense-max", type=int, default=4096, help="largest N also run on the dense routes")
    ap.add_argument("--bounce-traj", type=int, default=3, help="trajectories of the per-bounce timing")
    ap.add_argument("--no-sample", action="store_true", help="geometry and per-bounce cost only")
    ap.add_argument("--routes", nargs="*", default=["dense32"], choices=[r[0] for r in ROUTES],
                    help="routes timed per bounce beside 'auto' (dense64, dense32, sparse)")
    ap.add_argument("--L-at", type=float, nargs="+", default=[0.0, 0.9], help="tau / tau_m of the L runs")
    ap.add_argument("--options", type=json.loads, default={},
                    help='billiard options of the L runs, as JSON (e.g. \'{"route": "dense", "p_dtype": "float32"}\')')
    a = ap.parse_args(argv)
    cmd = command_line("bench_scale", argv)
    ctx = mp.get_context("spawn")
    rows = []
    for N in a.N:
        for z in a.z:
            kw = dict(dense=N <= a.dense_max, sample_L=not a.no_sample, budget=a.budget, jobs=a.jobs,
                      n_traj=a.bounce_traj, options=a.options, L_at=tuple(a.L_at), routes=tuple(a.routes))
            # a fresh (non-daemonic) process per case: its peak RSS is its own, and the
            # sampler may start its own worker processes from it
            with ProcessPoolExecutor(1, mp_context=ctx) as pool:
                row = pool.submit(_in_child, ((N, z), kw)).result()
            rows.append(row)
            print({k: row[k] for k in ("N", "z", "route", "hull_s", "bounce_auto_us_per_bounce", "rss_peak_gb")
                   if k in row}, flush=True)
            write_csv(OUT / a.csv, rows)
    md = _markdown(rows, cmd)
    out = OUT / (a.csv.rsplit(".", 1)[0] + ".md")
    out.write_text("# Large systems (bench_scale)\n\n" + md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
