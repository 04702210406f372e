"""Sampling near yield: ESS of L^2 per CPU-second from tau = 0 to 0.999 tau_m, two routes.

For N = 1024 WCA packings at z = 5 and 6 and tau / tau_m in {0, 0.5, 0.9,
0.99, 0.999}, in the same run and with the same budget:

* ``default``: ``sample(F_tau, target_rel_error=0.01, time_budget=cap, jobs=2)``
  (billiard walk, no rounding, dispersed starts);
* ``face``: the same call with the keyword arguments of
  :func:`yielding.near_yield.near_yield_setup` (rounding map from the optimal
  face at tau_m, starts dispersed along it); where that face is a single
  network (k = 0) the setup returns the default walk and the row is not run;
* ``dikin``: the same call with ``rounding="dikin"`` (the Dikin ellipsoid at
  the analytic centre of F_tau, :mod:`polytope.centre`; its cost, a few
  dozen sparse Newton steps and the dense basis, is inside ``cpu_s``).

Each run stops once L^2 is within 1 % with R-hat < 1.01 and ESS >= 400, or
at the cap. CPU seconds count the spawned workers (``RUSAGE_CHILDREN``);
``setup_s`` is the wall time of ``near_yield_setup`` (not in ``cpu_s``).
Rows where both routes converged are compared (``z_diff`` = difference of L
over the combined standard error).

Run from the repository root::

    OMP_NUM_THREADS=1 python -m benchmarks.bench_near_yield            # <= 30 runs, <= 2 x 120 s each
    OMP_NUM_THREADS=1 python -m benchmarks.bench_near_yield --quick    # z = 6 at 0.5 and 0.999 tau_m, 60 s cap

Writes ``benchmarks/out/near_yield.csv`` and ``benchmarks/near_yield.md``.
"""

from __future__ import annotations

import resource
import time
import warnings
from pathlib import Path

import numpy as np

from .common import OUT, argument_parser, case_seed, command_line, force_space_case, packing, write_csv

FRACS = (0.0, 0.5, 0.9, 0.99, 0.999)
ZS = (5.0, 6.0)
N = 1024
ROUTES = ("default", "face", "dikin")
REPORT = Path(__file__).resolve().parent / "near_yield.md"


def _cpu() -> float:
    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + ch.ru_utime + ch.ru_stime


def run_one(kwargs, cap, jobs, seed):
    """One sampler run; a row of its estimates and costs."""
    from polytope import sample
    from polytope.errors import ConvergenceWarning

    t0, c0 = time.perf_counter(), _cpu()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        r = sample(**kwargs, target_rel_error=0.01, time_budget=cap, jobs=jobs, chains=4, rng=seed)
    wall, cpu = time.perf_counter() - t0, _cpu() - c0
    L = float(np.sqrt(r.mean_sq_distance))
    se_L = 0.5 * r.mean_sq_distance_stderr / L if L > 0 else float("inf")
    return {"L": L, "stderr": se_L, "rhat": float(r.rhat), "ess": float(r.ess), "cpu_s": cpu,
            "wall_s": wall, "ess_per_cpu_s": float(r.ess) / cpu if cpu > 0 else float("nan"),
            "converged": bool(r.converged), "m": r.state.kernel_params[0].get("m") if r.state else None}


def run_z(z, fracs, cap, jobs, seed, routes=ROUTES):
    import yielding
    from yielding.near_yield import face_at_yield, near_yield_setup

    pk, _ = packing(N, z, case_seed(N, z))
    net = yielding.contact_network(pk)
    ys = yielding.yield_stress(net)
    t = time.perf_counter()
    face = face_at_yield(net)
    face_s = time.perf_counter() - t
    print(f"== z = {z:g}: n = {net.n_contacts}, tau_m = {ys.tau_max:.6g}, face at tau_m: dim {face.face.dim} "
          f"({face_s:.1f} s)", flush=True)
    rows = []
    for fr in fracs:
        P, info = force_space_case(N, z, fr)
        setup, kw = 0.0, None
        if "face" in routes and fr > 0:
            t = time.perf_counter()
            kw = near_yield_setup(net, info["tau"], interval=ys, face=face, rng=seed)
            setup = time.perf_counter() - t
            kw = kw if "rounding" in kw else None     # k = 0: the setup is the default walk
        todo = {"default": {"P": P}, "face": kw, "dikin": {"P": P, "rounding": "dikin"}}
        for route in routes:
            kwargs = todo[route]
            if kwargs is None:
                continue
            row = {"z": z, "tau/tau_m": fr, "route": route, "k": face.face.dim, "D": P.dim,
                   **run_one(kwargs, cap, jobs, seed),
                   "setup_s": setup if route == "face" else 0.0,
                   "rounded": "rounding" in kwargs}
            rows.append(row)
            print(f"  {fr:6g} {route:8s} L {row['L']:.4g} +- {row['stderr']:.2g}  R-hat {row['rhat']:.3f}  "
                  f"ESS {row['ess']:7.1f}  cpu {row['cpu_s']:6.1f} s  wall {row['wall_s']:6.1f} s  "
                  f"ESS/cpu-s {row['ess_per_cpu_s']:.3g}  {'converged' if row['converged'] else 'NOT converged'}",
                  flush=True)
    return rows


def agreement(rows):
    """(z, frac, route, z_diff) where a route and the default both converged."""
    out = []
    for z in sorted({r["z"] for r in rows}):
        for fr in sorted({r["tau/tau_m"] for r in rows}):
            got = {r["route"]: r for r in rows if r["z"] == z and r["tau/tau_m"] == fr and r["converged"]}
            if "default" not in got:
                continue
            a = got["default"]
            for route, b in got.items():
                if route != "default":
                    out.append((z, fr, route, (b["L"] - a["L"]) / np.hypot(a["stderr"], b["stderr"])))
    return out


def write_report(rows, cmd):
    cols = ["z", "tau/tau_m", "route", "k", "L", "stderr", "rhat", "ess", "cpu_s", "wall_s",
            "ess_per_cpu_s", "converged", "setup_s"]
    lines = ["# Sampling near yield: ESS of L^2 per CPU-second", "",
             f"Command (machine shared with other jobs: loaded): `{cmd}`", "",
             "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        cells = [f"{r[c]:.4g}" if isinstance(r[c], float) else str(r[c]) for c in cols]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Ratios ESS/cpu-s at 0.999 tau_m over 0.5 tau_m, of the route itself and over the "
              "default's at 0.5 (target: >= 1/3):", ""]
    for z in sorted({r["z"] for r in rows}):
        ref = {r["tau/tau_m"]: r["ess_per_cpu_s"] for r in rows if r["z"] == z and r["route"] == "default"}
        for route in ROUTES:
            v = {r["tau/tau_m"]: r["ess_per_cpu_s"] for r in rows if r["z"] == z and r["route"] == route}
            if 0.5 in v and 0.999 in v:
                lines.append(f"- z = {z:g}, {route}: {v[0.999] / v[0.5]:.3g} (own), "
                             f"{v[0.999] / ref[0.5]:.3g} (over the default at 0.5)" if 0.5 in ref else "")
    lines += ["", "Agreement of L where a route and the default both converged ((route - default) / "
              "combined stderr):", ""]
    lines += [f"- z = {z:g}, {fr:g} tau_m, {route}: {d:+.2f}" for z, fr, route, d in agreement(rows)] or ["- none"]
    REPORT.write_text("\n".join(lines) + "\n")


def main(argv=None):
    ap = argument_parser("bench_near_yield", __doc__)
    ap.add_argument("--quick", action="store_true", help="z = 6 at 0.5 and 0.999 tau_m, cap 60 s")
    ap.add_argument("--cap", type=float, default=None, help="wall seconds per run (default 120, quick 60)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--z", type=float, nargs="+", default=None)
    ap.add_argument("--fracs", type=float, nargs="+", default=None)
    ap.add_argument("--routes", nargs="+", choices=ROUTES, default=list(ROUTES))
    a = ap.parse_args(argv)
    zs = a.z or ((6.0,) if a.quick else ZS)
    fracs = a.fracs or ((0.5, 0.999) if a.quick else FRACS)
    cap = a.cap or (60.0 if a.quick else 120.0)
    rows = []
    for z in zs:
        rows += run_z(z, fracs, cap, a.jobs, a.seed, tuple(a.routes))
    write_csv(OUT / "near_yield.csv", rows)
    write_report(rows, command_line("bench_near_yield", argv))
    for z, fr, route, d in agreement(rows):
        print(f"agreement z = {z:g}, {fr:g} tau_m, {route}: {d:+.2f} combined sigma")
    print(f"wrote {OUT / 'near_yield.csv'} and {REPORT}")


if __name__ == "__main__":
    main()
