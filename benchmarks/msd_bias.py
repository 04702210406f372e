"""The O(1/ESS) bias of MCMC variances, measured: L^2 and the batch-means errors.

Two measurements on the N = 1024 seed-1 force spaces of the polytope
benchmark (generated and cached in ``benchmarks/out/cache/`` on first use):

``--cases``   for each ``z:tau/tau_m``, one ``sample(P, chains=4,
              target_rel_error=0.01, time_budget=...)`` run: the corrected
              ``mean_sq_distance`` against the uncorrected ``2 sum var``
              (``counters["mean_sq_distance_uncorrected"]``), the correction
              in units of its standard error, and L uncorrected / corrected.
``--batches`` for one case, with the samples kept: ``2 sum_c Var^(xbar_c)``
              from non-overlapping batch means of 2, 4, ..., 128 batches per
              chain and from the spread of the chain means (one batch per
              chain), against ``2 sum mean_stderr^2`` as reported: do batch
              means of short batches underestimate the variance of the mean?

Run from the repository root (one core)::

    OMP_NUM_THREADS=1 python -m benchmarks.msd_bias --cases 6:0 5:0 6:0.9 5:0.9
    OMP_NUM_THREADS=1 python -m benchmarks.msd_bias --batches 6:0

Writes benchmarks/out/msd_bias.csv (cases) and msd_bias_batches.csv.
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import pandas as pd

import polytope

from .common import OUT, argument_parser, force_space_case, parse_cases


def force_space(case: str):
    """``(z, tau / tau_m, tau, F_tau)`` of a ``"z:tau_frac"`` case (N = 1024, seed 1)."""
    ((z, frac),) = parse_cases(case)
    F, info = force_space_case(1024, z, frac, seed=1)
    return z, frac, info["tau"], F


def run_case(case: str, budget: float, seed: int) -> dict:
    z, frac, tau, P = force_space(case)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = polytope.sample(P, chains=4, target_rel_error=0.01, time_budget=budget, rng=seed)
    old = float(r.counters["mean_sq_distance_uncorrected"])
    new, se = float(r.mean_sq_distance), float(r.mean_sq_distance_stderr)
    return dict(z_target=z, tau_over_tau_m=frac, tau=tau, dim=r.dim, n_samples=r.n_samples,
                ess=r.ess, rhat=r.rhat, converged=r.converged, stopped_by=r.stopped_by,
                wall_s=time.perf_counter() - t0, L2_uncorrected=old, L2=new, L2_stderr=se,
                correction_in_se=(new - old) / se, L_uncorrected=np.sqrt(old), L=r.L,
                L_stderr=r.L_stderr)


def run_batches(case: str, budget: float, seed: int) -> pd.DataFrame:
    z, frac, tau, P = force_space(case)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = polytope.sample(P, chains=4, target_rel_error=0.01, time_budget=budget, rng=seed,
                            keep_samples=True)
    S = np.asarray(r.samples)                      # (chains, n, n_coords)
    m, n, _ = S.shape
    se = float(r.mean_sq_distance_stderr)
    rows = [dict(batches_per_chain="reported mean_stderr", batch_length=np.nan,
                 two_sum_var_of_mean=2 * float(np.sum(np.asarray(r.mean_stderr) ** 2)))]
    for b in (128, 64, 32, 16, 8, 4, 2):
        s = n // b
        if s < 1:
            continue
        bm = S[:, : b * s].reshape(m, b, s, -1).mean(axis=2).reshape(m * b, -1)
        rows.append(dict(batches_per_chain=b, batch_length=s,
                         two_sum_var_of_mean=2 * float((bm.var(axis=0, ddof=1) / (m * b)).sum())))
    cm = S.mean(axis=1)
    rows.append(dict(batches_per_chain=1, batch_length=n,
                     two_sum_var_of_mean=2 * float((cm.var(axis=0, ddof=1) / m).sum())))
    df = pd.DataFrame(rows)
    ref = df["two_sum_var_of_mean"].iloc[-1]
    df["over_between_chain"] = df["two_sum_var_of_mean"] / ref
    df["in_L2_stderr"] = df["two_sum_var_of_mean"] / se
    df.insert(0, "case", case)
    df["n_per_chain"], df["ess"], df["iid_value"] = n, r.ess, 2 * float(np.sum(r.var)) / (m * n)
    return df


def main(argv=None):
    ap = argument_parser("msd_bias", __doc__)
    ap.add_argument("--cases", nargs="*", default=[], metavar="Z:FRAC")
    ap.add_argument("--batches", default=None, metavar="Z:FRAC")
    ap.add_argument("--budget", type=float, default=120.0, help="time_budget per run (s)")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args(argv)
    OUT.mkdir(exist_ok=True)
    pd.set_option("display.width", 250)
    if a.cases:
        rows = []
        for c in a.cases:
            rows.append(run_case(c, a.budget, a.seed))
            print(pd.DataFrame(rows[-1:]).to_string(index=False), flush=True)
        df = pd.DataFrame(rows)
        df.to_csv(OUT / "msd_bias.csv", index=False)
        print("\n" + df.to_string(index=False))
    if a.batches:
        df = run_batches(a.batches, a.budget, a.seed)
        df.to_csv(OUT / "msd_bias_batches.csv", index=False)
        print(df.to_string(index=False))


if __name__ == "__main__":
    main()
