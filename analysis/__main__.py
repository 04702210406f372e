"""Command line for the studies of issue 6 (the only place in analysis that prints).

Examples
--------
The closing table (z, tau_m LP, tau_m fit, 2(z-4)/z, L_m, sqrt(N(z-4)))::

    python -m analysis scaling --N 1024 --z 4.25 4.5 5 5.5 6 --seed 1 \\
        --n-tau 8 --method billiard --n-steps 300 --out results/scaling_N1024

Packing-to-packing spread of tau_m (LP) and L(0)::

    python -m analysis spread --N 256 --z 5 --seeds 1 2 3 4 --method billiard --n-steps 300

and of the exact quantities only (tau_m / (2(z-4)/z), z_eff at tau_m), many packings::

    python -m analysis spread --N 1024 --z 5 --seeds 1 2 3 4 5 6 7 8 --no-L --out results/spread_z5
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time


def _sample_kwargs(a):
    kw = dict(method=a.method, chains=a.chains)
    if a.n_steps is not None:
        kw["n_steps"] = a.n_steps
    if a.time_budget is not None:
        kw["time_budget"] = a.time_budget
    if a.target_rel_error is not None:
        kw["target_rel_error"] = a.target_rel_error
    return kw


def main(argv=None) -> int:
    import pandas as pd

    p = argparse.ArgumentParser(prog="python -m analysis", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    for name in ("scaling", "spread"):
        s = sub.add_parser(name)
        s.add_argument("--N", type=int, required=True)
        s.add_argument("--method", default="billiard")
        s.add_argument("--chains", type=int, default=4)
        s.add_argument("--n-steps", type=int, default=None)
        s.add_argument("--time-budget", type=float, default=None)
        s.add_argument("--target-rel-error", type=float, default=None)
        s.add_argument("--out", type=pathlib.Path, default=None, help="directory for CSV tables")
    sc = sub.choices["scaling"]
    sc.add_argument("--z", type=float, nargs="+", required=True)
    sc.add_argument("--seed", type=int, default=1)
    sc.add_argument("--n-tau", type=int, default=8)
    sp = sub.choices["spread"]
    sp.add_argument("--z", type=float, required=True)
    sp.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4])
    sp.add_argument("--tau", type=float, default=0.0)
    sp.add_argument("--no-L", action="store_true",
                    help="exact (LP) quantities only: tau_m, tau_min, tau_m / (2(z-4)/z), z_eff at "
                         "tau_m; no sampling (seconds per packing at N = 1024)")
    a = p.parse_args(argv)

    pd.set_option("display.width", 250)
    pd.set_option("display.max_columns", 60)
    t0 = time.perf_counter()
    c0 = time.process_time()
    tables = {}
    if a.cmd == "scaling":
        from analysis.scaling import scaling_study
        out = scaling_study(a.N, a.z, seed=a.seed, n_tau=a.n_tau, **_sample_kwargs(a))
        tables["scaling_table"] = out["table"]
        tables["scaling_laws"] = out["laws"]
        for z, st in out["studies"].items():
            for k in ("size", "ellipse", "fourier", "b2", "z_eff"):
                tables[f"{k}_z{z:g}"] = st[k]
        cols = ["z_target", "z", "N", "N_particles", "tau_m_exact", "tau_m_fit", "tau_m_fit_stderr",
                "tau_m_fit_stderr_scaled", "tau_m_pred", "L_m", "L_m_stderr", "L_m_stderr_scaled",
                "L_m_pred", "chi2_dof"]
        print(out["table"][cols].to_string(index=False))
        print()
        print(out["laws"].to_string(index=False))
        for z, st in out["studies"].items():
            print(f"\n# z = {z:g}")
            print(st["size"][["tau", "L", "L_stderr", "L_rel_error", "exact", "converged",
                              "cpu_time"]].to_string(index=False))
            print(st["b2"][["tau", "b2", "b2_stderr"]].to_string(index=False))
            ze = st["z_eff"]
            print(ze[abs(ze["threshold"] - 1e-3) < 1e-12][["tau", "z_eff", "z_eff_stderr", "exact"]]
                  .to_string(index=False))
    else:
        from analysis.ensemble import packing_spread
        def show(i, n, row):
            print(f"# packing {i}/{n} (seed {int(row['seed'].iloc[0])}) done, "
                  f"{time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)

        out = packing_spread(a.N, a.z, a.seeds, tau=a.tau, sample_L=not a.no_L, progress=show,
                             **_sample_kwargs(a))
        tables.update(out)
        cols = ["seed", "z", "N_particles", "tau_min_exact", "tau_m_exact", "tau_m_ratio",
                "z_eff_all_at_tau_m"] + ([] if a.no_L else ["L", "L_stderr", "converged", "cpu_time"])
        print(out["packings"][cols].to_string(index=False))
        print()
        print(out["combined"].to_string(index=False))
    print(f"\n# {time.perf_counter() - t0:.1f} s wall, {time.process_time() - c0:.1f} s CPU "
          f"(this process); command: python -m analysis {' '.join(argv or sys.argv[1:])}")
    if a.out is not None:
        a.out.mkdir(parents=True, exist_ok=True)
        for k, df in tables.items():
            df.to_csv(a.out / f"{k}.csv", index=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
