"""Honest errors at scale: independent repeats against their error bars.

``--repeats`` (default 8) independent runs of ``polytope.sampling.sample`` with
its defaults (``method="auto"``: the billiard walk for dim > 50; 4 dispersed
chains; adaptive burn-in) on one force space ``F_tau`` (default N = 1024,
z = 6, tau = 0.9 tau_m; the packing of the billiard benchmark, cached in
benchmarks/out/cache/), each with its own rng seed.  Each run is made of two
halves of ``--budget / 2`` seconds: ``r1 = sample(F, time_budget=B/2, rng=seed)``
(burn-in included), then ``r2 = sample(F, state=r1.state, time_budget=B/2)``,
which continues every chain exactly (no new burn-in, estimates from its own
samples only).

Per run, the full-run estimate of ``L^2 = 2 sum_i Var(f_i)`` pools the two
halves exactly (the within-half variances plus the between-half shift of the
means, weighted by kept samples per chain ``n1``, ``n2``)::

    Var = (n1 v1 + n2 v2) / n + n1 n2 / n^2 (m1 - m2)^2,   n = n1 + n2

and its standard error is ``sqrt((n1 se1)^2 + (n2 se2)^2) / n`` (halves
independent: their separation is many autocorrelation times); ``L = sqrt(L^2)``
with the delta-method error ``se / (2 L)``.  ``converged`` = both halves
converged; ``rhat`` = the larger of the halves' R-hat.  A half that did not
converge reports ``inf`` errors (the sampler's contract), so the run's error
is ``inf`` too.

Checks (written to the .md):

* **spread vs errors**: ``chi2 = sum_k (L_k - Lbar)^2 / se_k^2`` over runs with
  finite errors, ``Lbar`` their inverse-variance mean, ``K - 1`` degrees of
  freedom, and its p-value (``scipy.stats.chi2.sf``); honest errors give a
  p-value that is not tiny (p < 0.01 says the errors are too small).  The
  same for the second halves alone (no burn-in in them);
* **halves**: per run ``zh = (L1 - L2) / sqrt(se1^2 + se2^2)`` and
  ``chi2_h = sum zh^2`` with K degrees of freedom;
* **non-converged runs** (any half): whether every one of them reported
  ``inf`` errors (and never a small error bar).

Run from the repository root (the full measurement, ~(repeats / jobs) x budget wall)::

    OMP_NUM_THREADS=1 python -m benchmarks.honesty --repeats 8 --budget 600 --jobs 2

Each run has one core.  With a budget shorter than the chains need to
converge, expect first halves (which carry the burn-in) not to converge: they
then report inf errors, the pooled run too, and only the second halves enter
a chi-square.

Small check::

    OMP_NUM_THREADS=1 python -m benchmarks.honesty --N 256 --repeats 4 --budget 20 --jobs 1

Writes ``benchmarks/out/honesty.csv`` and ``honesty.md`` (with a suffix
``_N{N}_z{z}_t{tau_frac}`` when not the default case).  Each worker process
runs one repeat at a time with BLAS / OpenMP threads pinned to 1 (``--jobs``
processes: one per core).  Timings on a shared machine are noisy.
"""

from __future__ import annotations

import os

# one BLAS / OpenMP thread per process, before numpy is imported (also in the
# spawned workers, which import this module afresh)
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[_v] = "1"

import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

from .common import OUT, argument_parser, command_line, force_space_case  # noqa: E402


def pool_halves(r1, r2):
    """Full-run ``L^2`` and its standard error from two consecutive halves.

    Parameters
    ----------
    r1, r2 : SampleResult
        The first half and its continuation (``state=r1.state``), same chains.

    Returns
    -------
    (msd, msd_stderr) : float, float
        ``L^2`` of the pooled samples and its error (``inf`` if either half's
        error is ``inf``).
    """
    from analysis.convergence import pool_chunks

    # exact pooling of the halves' moments plus their O(1/ESS) bias
    # corrections, as sample() estimates L^2 of one run
    msd, se, _ = pool_chunks([r1, r2])
    return msd, se


def one_repeat(N, z, tau_frac, seed, budget, chains):
    """One run of two halves; returns a flat dict (one CSV row)."""
    from polytope.sampling import sample

    F, info = force_space_case(N, z, tau_frac)
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        r1 = sample(F, chains=chains, time_budget=budget / 2, rng=seed)
        r2 = sample(F, state=r1.state, time_budget=budget / 2)
    wall = time.perf_counter() - t0
    msd, se = pool_halves(r1, r2)
    L = float(np.sqrt(msd))
    row = dict(N=N, z=info["z"], tau=info["tau"], tau_frac=tau_frac, seed=seed, method=r1.method,
               chains=chains, budget_s=budget, wall_s=wall,
               L=L, L_stderr=0.5 * se / L, rel_err=0.5 * se / L**2,
               rhat=max(r1.rhat, r2.rhat), converged=bool(r1.converged and r2.converged),
               n_warnings=len(w))
    for k, r in (("h1", r1), ("h2", r2)):
        row.update({f"{k}_L": r.L, f"{k}_L_stderr": r.L_stderr, f"{k}_rhat": r.rhat, f"{k}_ess": r.ess,
                    f"{k}_converged": r.converged, f"{k}_n_samples": r.n_samples, f"{k}_n_steps": r.n_steps,
                    f"{k}_wall_s": r.wall_time, f"{k}_cpu_s": r.cpu_time, f"{k}_stopped_by": r.stopped_by})
    row["h1_burn_in_steps"] = r1.counters.get("burn_in_steps")
    den = np.hypot(r1.L_stderr, r2.L_stderr)
    # no comparison when a half reports an infinite error (it did not converge)
    row["halves_z"] = float((r1.L - r2.L) / den) if np.isfinite(den) and den > 0 else float("nan")
    return row


def _one(args):
    return one_repeat(*args)


def analyse(df):
    """Chi-square checks; returns a dict of summary numbers (see module docstring)."""
    from scipy import stats

    out = {"repeats": len(df)}
    # the pooled runs, and (a second look) the continued halves alone, which
    # carry no burn-in: each is an independent estimate with its own error
    for pre in ("", "h2_"):
        L, se = df[f"{pre}L"], df[f"{pre}L_stderr"]
        ok = np.isfinite(se) & (se > 0)
        out[f"{pre}finite_errors"] = int(ok.sum())
        if ok.sum() >= 2:
            w = 1.0 / se[ok] ** 2
            Lbar = float((w * L[ok]).sum() / w.sum())
            chi2 = float((((L[ok] - Lbar) / se[ok]) ** 2).sum())
            dof = int(ok.sum()) - 1
            out.update({f"{pre}Lbar": Lbar, f"{pre}Lbar_stderr": float(1 / np.sqrt(w.sum())),
                        f"{pre}chi2": chi2, f"{pre}dof": dof, f"{pre}p_value": float(stats.chi2.sf(chi2, dof)),
                        f"{pre}sd_L": float(L[ok].std(ddof=1)),
                        f"{pre}rms_stderr": float(np.sqrt((se[ok] ** 2).mean()))})
    hz = df.halves_z[np.isfinite(df.halves_z)]
    if len(hz):
        chi2h = float((hz**2).sum())
        out.update(chi2_halves=chi2h, dof_halves=len(hz), p_halves=float(stats.chi2.sf(chi2h, len(hz))),
                   max_abs_halves_z=float(hz.abs().max()))
    # every estimate that did not converge must carry an infinite error
    for pre in ("h1_", "h2_", ""):
        conv = df[f"{pre}converged"].astype(bool)
        se = df[f"{pre}L_stderr"]
        out[f"{pre or 'run_'}not_converged"] = int((~conv).sum())
        out[f"{pre or 'run_'}not_converged_all_inf"] = bool(np.all(np.isinf(se[~conv])))
    out["all_nonconverged_inf"] = all(out[k] for k in out if k.endswith("_all_inf"))
    return out


def markdown(df, s, command):
    """The .md report: the per-run table and the verdicts."""
    r0 = df.iloc[0]
    lines = [f"# Honest errors: {s['repeats']} independent runs at N = {int(r0.N)}, z = {r0.z:.3f}, "
             f"tau = {r0.tau:.4g} ({r0.tau_frac:g} tau_m)", "",
             f"Command: `{command}`", "",
             f"Each run: `sample(F, chains={int(r0.chains)}, time_budget={r0.budget_s / 2:g}, rng=seed)` "
             f"(method {r0.method}), then `sample(F, state=r1.state, time_budget={r0.budget_s / 2:g})`; "
             "the run's L pools both halves. Loaded shared machine: wall times are noisy.", "",
             "| seed | L | stderr | rel | R-hat | conv | half 1 L ± se (R-hat) | half 2 L ± se (R-hat) | z halves | wall s |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for _, r in df.iterrows():
        lines.append(f"| {int(r.seed)} | {r.L:.5f} | {r.L_stderr:.3g} | {r.rel_err:.2e} | {r.rhat:.4f} | "
                     f"{'yes' if r.converged else 'NO'} | {r.h1_L:.4f} ± {r.h1_L_stderr:.3g} ({r.h1_rhat:.3f}) | "
                     f"{r.h2_L:.4f} ± {r.h2_L_stderr:.3g} ({r.h2_rhat:.3f}) | {r.halves_z:.2f} | {r.wall_s:.0f} |")
    lines.append("")
    for pre, what in (("", "pooled runs"), ("h2_", "second halves alone (no burn-in)")):
        if f"{pre}chi2" in s:
            ok = s[f"{pre}p_value"] >= 0.01
            verdict = "consistent" if ok else "NOT consistent (errors too small or a run is off)"
            lines += [f"- Spread vs reported errors, {what} ({s[f'{pre}finite_errors']} with finite errors): "
                      f"chi2 = {s[f'{pre}chi2']:.2f} with {s[f'{pre}dof']} dof, p = {s[f'{pre}p_value']:.3g} "
                      f"-> {verdict}. Weighted mean L = {s[f'{pre}Lbar']:.5f} ± {s[f'{pre}Lbar_stderr']:.2g}; "
                      f"sd of L {s[f'{pre}sd_L']:.3g} vs rms reported error {s[f'{pre}rms_stderr']:.3g}."]
        else:
            lines += [f"- Spread vs reported errors, {what}: only {s[f'{pre}finite_errors']} with finite "
                      "errors: no chi2."]
    if "chi2_halves" in s:
        verdict = "agree" if s["p_halves"] >= 0.01 else "DISAGREE"
        lines += [f"- Halves: chi2 = {s['chi2_halves']:.2f} with {s['dof_halves']} dof, p = {s['p_halves']:.3g} "
                  f"-> halves {verdict} within their errors; max |z| = {s['max_abs_halves_z']:.2f}."]
    else:
        lines += ["- Halves: no run with both halves converged (finite errors): no comparison."]
    lines += [f"- Not converged: {s['h1_not_converged']} first halves, {s['h2_not_converged']} second halves, "
              f"{s['run_not_converged']} runs; every non-converged estimate reported an infinite error: "
              f"{'yes' if s['all_nonconverged_inf'] else 'NO (a non-converged run gave a finite error bar)'}."]
    return "\n".join(lines) + "\n"


def main(argv=None):
    import pandas as pd

    ap = argument_parser("honesty", __doc__)
    ap.add_argument("--repeats", type=int, default=8, help="independent runs (seeds seed0 .. seed0+repeats-1)")
    ap.add_argument("--budget", type=float, default=600.0,
                    help="wall seconds per run (two halves of budget/2; the first includes burn-in)")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes, one run each at a time (one per core)")
    ap.add_argument("--chains", type=int, default=4)
    ap.add_argument("--N", type=int, default=1024)
    ap.add_argument("--z", type=float, default=6.0)
    ap.add_argument("--tau-frac", type=float, default=0.9, help="tau / tau_m")
    ap.add_argument("--seed0", type=int, default=101)
    a = ap.parse_args(argv)
    for name in ("repeats", "jobs", "chains", "N"):
        if getattr(a, name) < 1:
            ap.error(f"--{name} must be >= 1; got {getattr(a, name)}")
    if not (a.budget > 0):
        ap.error(f"--budget must be > 0; got {a.budget}")
    t0 = time.perf_counter()
    force_space_case(a.N, a.z, a.tau_frac)  # build / cache the polytope once, before the workers start
    print(f"polytope ready ({time.perf_counter() - t0:.0f} s); {a.repeats} runs x {a.budget:g} s "
          f"on {a.jobs} process(es)", flush=True)
    tasks = [(a.N, a.z, a.tau_frac, a.seed0 + k, a.budget, a.chains) for k in range(a.repeats)]
    rows = []
    if a.jobs == 1:
        for t in tasks:
            rows.append(one_repeat(*t))
            r = rows[-1]
            print(f"  seed {r['seed']}: L = {r['L']:.5f} +- {r['L_stderr']:.3g}  R-hat {r['rhat']:.4f}  "
                  f"converged {r['converged']}  halves z {r['halves_z']:.2f}  ({r['wall_s']:.0f} s)", flush=True)
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=a.jobs, mp_context=mp.get_context("spawn")) as ex:
            for r in ex.map(_one, tasks):
                rows.append(r)
                print(f"  seed {r['seed']}: L = {r['L']:.5f} +- {r['L_stderr']:.3g}  R-hat {r['rhat']:.4f}  "
                      f"converged {r['converged']}  halves z {r['halves_z']:.2f}  ({r['wall_s']:.0f} s)",
                      flush=True)
    df = pd.DataFrame(rows)
    s = analyse(df)
    default = (a.N, a.z, a.tau_frac) == (1024, 6.0, 0.9)
    tag = "" if default else f"_N{a.N}_z{a.z:g}_t{a.tau_frac:g}"
    OUT.mkdir(parents=True, exist_ok=True)
    df.to_csv(OUT / f"honesty{tag}.csv", index=False)
    md = markdown(df, s, command_line("honesty", argv))
    md += f"\nTotal wall time {time.perf_counter() - t0:.0f} s.\n"
    (OUT / f"honesty{tag}.md").write_text(md)
    print()
    print(md)
    print(f"wrote {OUT / f'honesty{tag}.csv'} and .md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
