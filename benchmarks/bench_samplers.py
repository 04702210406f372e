"""Speed and accuracy of the uniform samplers on force spaces.

Force spaces ``F_0`` of jammed WCA packings (``yielding.generate_packing``,
z = 5, tau = 0; generated once and cached in benchmarks/out/cache/) at N = 256
and N = 1024.  For each method (``METHODS``):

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
4. ``--side-by-side``: on the N = 1024 force spaces
   (z = 5, tau = 0) and (z = 6, tau = 0.9 tau_m), every method through
   ``sample`` with its defaults (chr, chr_pilot, har, ball, billiard) and
   hopsy's coordinate hit-and-run on the same reduced polytope (hopsy_chr,
   hopsy_chr_pilot): cost per step (and per bounce), integrated
   autocorrelation time of g in steps and CPU-seconds, ESS of g per
   CPU-second (the package's bulk ESS for all, hopsy included) and the
   ratio billiard / method; see :func:`side_by_side`.  hopsy is the
   ``bench`` extra (``pip install -e ".[bench]"``), never a runtime
   dependency.

Run from the repository root::

    OMP_NUM_THREADS=1 python -m benchmarks.bench_samplers
    OMP_NUM_THREADS=1 python -m benchmarks.bench_samplers --N 256 --skip-L
    OMP_NUM_THREADS=1 python -m benchmarks.bench_samplers --long
    OMP_NUM_THREADS=1 python -m benchmarks.bench_samplers --side-by-side --budget 30

Writes benchmarks/out/bench_samplers_speed.csv, bench_samplers_L.csv (and
bench_samplers_long.csv; ``--side-by-side``: bench_samplers_side_by_side.csv
and .md).  Timings are single runs on a shared 2-core machine:
noisy; the load average is recorded with each row.
"""

from __future__ import annotations

import os
import resource
import time
import warnings

import numpy as np
import pandas as pd

from polytope.sampling import KERNELS, build_geometry, sample

from .common import (OUT, SAMPLER_CASES, argument_parser, case_label, command_line, force_space_case,
                      packing, parse_cases, split_method)

METHODS = ["chr", "har", "ball", "billiard"]
#: kernel steps timed per method (about 1-5 s each at N = 1024)
STEPS = {"chr": 400_000, "har": 4_000, "ball": 4_000, "billiard": 200}  # billiard: trajectories (~D bounces each)
Z = 5.0
SEED = 1


def force_space_polytope(N: int, z: float = Z, seed: int = SEED):
    """``F_0`` of a cached (or freshly generated) packing; returns (P, seconds to build)."""
    import yielding

    pk, _ = packing(N, z, seed)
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


# ------------------------------------------------------------------ side by side
#: methods of the side-by-side table; ``*_pilot`` = the package's pilot rotation
SBS_METHODS = ("chr", "chr_pilot", "har", "ball", "billiard", "hopsy_chr", "hopsy_chr_pilot")
#: sampling CPU per method after its warm-up, as a fraction of ``--budget``
WARM_FRACTION = 0.25


def _package_method(F, method, budget, seed, chains, warm_fraction=None):
    """Warm-up run (the driver's default burn-in), then a continued run.

    The continued run (``sample(F, state=warm.state, time_budget=budget)``)
    has no burn-in, so its ``cpu_time`` is sampling CPU only and its ``ess``
    (bulk ESS of ``g = |x - m|^2``, ``m`` the warm-up's pilot mean) is the
    ESS of those samples alone.

    Returns
    -------
    (warm, run) : two SampleResult
    """
    base, kw = split_method(method)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a short warm-up / a slow method need not converge
        wf = WARM_FRACTION if warm_fraction is None else warm_fraction
        warm = sample(F, base, chains=chains, time_budget=max(1.0, wf * budget), rng=seed, **kw)
        run = sample(F, base, state=warm.state, time_budget=budget)
    return warm, run


def _hopsy_chains(geom, T, starts_y, budget, seed):
    """hopsy's uniform coordinate hit-and-run on ``-Q y <= x0`` (y-space).

    With a rounding map ``T (D, D)`` (``y = T u``) the polytope is handed to
    hopsy already rotated, ``-(Q T) u <= x0``, and samples are mapped back
    with ``y = T u`` here: hopsy's own ``Problem(transformation=T)`` route
    gives the same chain but applies ``T`` at every step, which costs more
    than the step itself.

    Chains start at ``starts_y (chains, D)`` (equilibrated billiard states:
    no burn-in is charged to hopsy) and run, one after another in this
    process, until ``budget`` CPU-seconds are spent in total.

    Returns
    -------
    dict with ``Y (chains, k, D)`` kept samples in y-space, ``cpu`` seconds,
    ``steps`` per chain, ``thin``.
    """
    import hopsy

    Q = np.asarray(geom.Q)
    x0 = np.asarray(geom.x0)
    D = geom.D
    if T is None:
        A, to_u, to_y = -Q, (lambda y: y), (lambda u: u)
    else:
        T = np.asarray(T)
        Tinv = np.linalg.inv(T)
        A, to_u, to_y = -(Q @ T), (lambda y: y @ Tinv.T), (lambda u: u @ T.T)
    prob = hopsy.Problem(np.ascontiguousarray(A), np.ascontiguousarray(x0))
    mcs = [hopsy.MarkovChain(prob, hopsy.UniformCoordinateHitAndRunProposal,
                             starting_point=np.ascontiguousarray(to_u(y))) for y in starts_y]
    rngs = [hopsy.RandomNumberGenerator(int(seed) * 100 + i) for i in range(len(mcs))]
    # cost probe (also warms caches), then a thinning that leaves >= ~200 kept samples per chain
    c = time.process_time()
    hopsy.sample(mcs[0], rngs[0], n_samples=1, thinning=2000)
    probe_cpu = time.process_time() - c
    per_step = probe_cpu / 2000
    affordable = budget / max(per_step, 1e-9) / len(mcs)
    thin = int(max(1, min(D, affordable // 200)))
    # calls of ~min(2, budget / (4 chains)) CPU-s, so the budget is not overshot by much
    block = max(1, int(min(2.0, budget / (4 * len(mcs))) / max(per_step * thin, 1e-9)))
    chunks = [[] for _ in mcs]
    cpu = 0.0
    steps = 0
    while cpu < budget:
        for i, (mc, r) in enumerate(zip(mcs, rngs)):
            c = time.process_time()
            _, s = hopsy.sample(mc, r, n_samples=block, thinning=thin)
            cpu += time.process_time() - c
            chunks[i].append(np.asarray(s)[0])
        steps += block * thin
    Y = np.stack([to_y(np.concatenate(ch)) for ch in chunks])
    return {"Y": Y, "cpu": cpu, "steps": steps, "thin": thin, "probe_us_per_step": 1e6 * per_step}


def _package_measure(F, m, budget, seed, chains, warm_fraction):
    """Run the package's method ``m`` (:func:`_package_method`); (run, measurements)."""
    warm, run = _package_method(F, m, budget, seed, chains, warm_fraction)
    extra = dict(rhat=run.rhat, converged=run.converged, L=run.L,
                 warm_cpu_s=warm.cpu_time, burn_in_steps=warm.counters.get("burn_in_steps"),
                 kernel_params=str(run.state.kernel_params[0]))
    return run, (run.ess, run.cpu_time, run.n_steps, run.state.thin, run.n_samples,
                 run.counters.get("bounces"), extra)


def _hopsy_measure(F, geom, m, runs, budget, seed):
    """hopsy's CHR (``m``: hopsy_chr or hopsy_chr_pilot) from the billiard's final states.

    Returns the measurements as :func:`_package_measure`, or None if hopsy is
    not installed.
    """
    from polytope.sampling import diagnostics as dg

    try:
        import hopsy  # noqa: F401
    except ImportError as e:
        print(f"  {m}: hopsy not importable ({e}); pip install -e '.[bench]'", flush=True)
        return None
    bil = runs["billiard"]
    T = None
    if m == "hopsy_chr_pilot":
        if "chr_pilot" in runs:
            T = runs["chr_pilot"].state.T
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                T = sample(F, "chr", rounding="pilot", n_steps=20 * geom.D, chains=2,
                           rng=seed).state.T
    starts = geom.to_hull(np.asarray(bil.state.x)[:, geom.free])
    h = _hopsy_chains(geom, T, starts, budget, seed)
    mfree = np.asarray(bil.state.pilot_mean)[geom.free]
    X = geom.x0 + h["Y"] @ np.asarray(geom.Q).T  # (chains, k, n_free)
    G = ((X - mfree) ** 2).sum(axis=2)
    with np.errstate(invalid="ignore", divide="ignore"):
        ess = float(dg.ess_bulk(G))
        rh = float(dg.rhat(G))
    var = X.reshape(-1, X.shape[-1]).var(axis=0, ddof=1)
    extra = dict(rhat=rh, converged=bool(rh < 1.01 and ess >= 400), L=float(np.sqrt(2 * var.sum())),
                 warm_cpu_s=0.0, burn_in_steps=0, kernel_params=f"rotation={'pilot' if T is not None else 'none'}",
                 min_x=float(X.min()))
    return ess, h["cpu"], h["steps"], h["thin"], G.shape[1], None, extra


def side_by_side(N=1024, cases=SAMPLER_CASES, methods=SBS_METHODS, budget=30.0, chains=4, seed=SEED,
                 warm_fraction=WARM_FRACTION):
    """Cost, autocorrelation time and ESS of g per CPU-second, every method side by side.

    For each force space ``F_tau`` (N, z, tau = tau_frac tau_m) and method:
    the package's methods run through ``polytope.sampling.sample`` with its
    defaults (``chains`` dispersed chains, adaptive burn-in, the billiard's
    tuned trajectory length; ``*_pilot``: ``rounding="pilot"``), first a
    warm-up of ``WARM_FRACTION * budget`` s, then ``budget`` s continued from
    its state; hopsy's CHR runs on the same reduced polytope (hull
    coordinates, ``-Q y <= x0``) from the billiard's final (equilibrated)
    states for ``budget`` CPU-s.  hopsy's rounding (PolyRound) is not used
    (too slow at these sizes); ``hopsy_chr_pilot`` uses the
    package's pilot rotation of ``chr_pilot`` (or of a short pilot run).

    ``g = |x - m|^2`` with ``m`` the pilot mean of each package run; for
    hopsy, ``m`` of the billiard run.  ESS is the package's bulk ESS
    (``polytope.sampling.diagnostics.ess_bulk``, rank-normalised split
    chains, Vehtari et al. 2021) for every method, hopsy included.
    ``tau_int`` in kept samples is ``chains * samples / ESS``; in CPU-seconds
    it is ``CPU / ESS`` (CPU of all chains).  When a run has not converged
    (R-hat >= 1.01 or ESS < 400) its ESS is not reliable (the chains have
    not explored the polytope: correlations longer than the run are invisible
    to Geyer's sequence, so it typically overestimates), and the billiard's
    ratio to it is likely a lower bound: column ``ess_unreliable``.

    Returns
    -------
    pandas.DataFrame, one row per (case, method), with ``ratio_billiard_over``
    = ESS/CPU-s of the billiard divided by the method's.
    """
    rows = []
    for z, tf in cases:
        F, info = force_space_case(N, z, tf)
        geom = build_geometry(F)
        label = case_label(N, z, tf)
        print(f"\n== {label}: n_free={geom.n_free} D={geom.D} tau={info['tau']:.4g} "
              f"(tau_m {info['tau_max']:.4g})", flush=True)
        order = sorted(methods, key=lambda m: (m.startswith("hopsy"), m != "billiard"))
        if any(m.startswith("hopsy") for m in order) and "billiard" not in order:
            order.insert(0, "billiard")  # hopsy starts from the billiard's states
        runs = {}
        for m in order:
            t_wall = time.perf_counter()
            if not m.startswith("hopsy"):
                runs[m], meas = _package_measure(F, m, budget, seed, chains, warm_fraction)
            else:
                meas = _hopsy_measure(F, geom, m, runs, budget, seed)
                if meas is None:
                    continue
            ess, cpu, steps, thin, samples, bounces, extra = meas
            tau_samples = chains * samples / ess if ess > 0 else np.inf
            row = dict(case=label, N=N, z=info["z"], tau=info["tau"], tau_frac=tf, n_free=geom.n_free,
                       D=geom.D, method=m, chains=chains, thin=thin, samples_per_chain=samples,
                       steps_per_chain=steps, cpu_s=cpu,
                       us_per_step=1e6 * cpu / max(1, chains * steps),
                       bounces_per_step=(bounces / (chains * steps)) if bounces else np.nan,
                       us_per_bounce=(1e6 * cpu / bounces) if bounces else np.nan,
                       ess=ess, tau_int_samples=tau_samples, tau_int_steps=tau_samples * thin,
                       tau_int_cpu_s=cpu / ess if ess > 0 else np.inf,
                       ess_per_cpu_s=ess / cpu if cpu > 0 else np.nan,
                       wall_s=time.perf_counter() - t_wall, loadavg=os.getloadavg()[0], **extra)
            row["ess_unreliable"] = not row["converged"]
            rows.append(row)
            print(f"  {m:16s} {row['us_per_step']:10.2f} us/step  tau_int {row['tau_int_steps']:10.4g} steps "
                  f"= {row['tau_int_cpu_s']:8.4g} CPU-s  ESS/CPU-s {row['ess_per_cpu_s']:9.4g}  "
                  f"R-hat {row['rhat']:.3f}  L {row['L']:.4f}  ({row['wall_s']:.0f} s wall)", flush=True)
    df = pd.DataFrame(rows)
    if len(df):
        bil = df[df.method == "billiard"].set_index("case").ess_per_cpu_s
        df["ratio_billiard_over"] = df.ess_per_cpu_s.rdiv(df.case.map(bil))
    return df


def side_by_side_markdown(df, budget, command):
    """Markdown summary: one table per case and the ratio lines."""
    lines = [f"# Samplers side by side (N = {int(df.N.iloc[0]) if len(df) else '?'}; budget {budget:g} s per method)", "",
             f"Command: `{command}`", "",
             "ESS of g = |f - fbar|^2 (package bulk ESS for every method, hopsy included) per CPU-second "
             "of sampling after burn-in; tau_int in kernel steps (CHR/HAR/ball step, billiard trajectory) "
             "and in CPU-seconds (= CPU / ESS). `*` = not converged (R-hat >= 1.01 or ESS < 400): its ESS "
             "is not reliable, typically an overestimate (correlations longer than the run are invisible "
             "to the estimator), so the billiard's ratio to it is likely a lower bound when the billiard "
             "itself has converged (and not reliable when it has not). hopsy: coordinate hit-and-run "
             "on the same hull coordinates (-Q y <= x0), no PolyRound; `hopsy_chr_pilot` on the polytope "
             "rotated by the package's pilot map; hopsy starts from the billiard run's final states "
             "(equilibrated when the billiard converged; no burn-in charged to hopsy). Timings on a shared, loaded 2-core machine: noisy.", ""]
    for case, d in df.groupby("case", sort=False):
        r0 = d.iloc[0]
        bil = d[d.method == "billiard"]
        bil_ok = bool(len(bil)) and not bool(bil.iloc[0].ess_unreliable)
        lines += [f"## {case} (n_free = {r0.n_free}, D = {r0.D}, z = {r0.z:.3f}, tau = {r0.tau:.4g})", "",
                  "| method | us/step | us/bounce | tau_int (steps) | tau_int (CPU-s) | ESS/CPU-s | R-hat | L | billiard / method |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for _, r in d.iterrows():
            star = "*" if r.ess_unreliable else ""
            ub = "" if np.isnan(r.us_per_bounce) else f"{r.us_per_bounce:.3g}"
            note = ("" if r.method == "billiard" or (bil_ok and not star)
                    else " (likely a lower bound)" if bil_ok else " (billiard not converged: not reliable)")
            lines.append(f"| {r.method} | {r.us_per_step:.3g} | {ub} | {r.tau_int_steps:.4g}{star} | "
                         f"{r.tau_int_cpu_s:.4g}{star} | {r.ess_per_cpu_s:.4g}{star} | {r.rhat:.4f} | "
                         f"{r.L:.4f} | {r.ratio_billiard_over:.3g}x{note} |")
        lines.append("")
        rat = {r.method: r.ratio_billiard_over for _, r in d.iterrows()}
        parts = [f"billiard/{k} = {rat[k]:.3g}x" for k in ("chr", "chr_pilot", "hopsy_chr", "hopsy_chr_pilot")
                 if k in rat]
        lines += ["Ratios (target >= 20x vs chr and vs hopsy): " + ", ".join(parts)
                  + ("" if bil_ok else " -- the billiard itself has not converged here (raise --budget / "
                     "--warm): these ratios are not reliable"), ""]
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argument_parser("bench_samplers", __doc__)
    ap.add_argument("--N", type=int, nargs="+", default=[256, 1024])
    ap.add_argument("--methods", nargs="+", default=METHODS)
    ap.add_argument("--L-budget", type=float, default=300.0, help="seconds per method for the 1 %% L run")
    ap.add_argument("--skip-L", action="store_true")
    ap.add_argument("--skip-speed", action="store_true")
    ap.add_argument("--long", action="store_true", help="1e8-step CHR feasibility run at N=256")
    ap.add_argument("--side-by-side", action="store_true",
                    help="every method and hopsy's CHR on the N = 1024 force spaces (z=5, tau=0) "
                         "and (z=6, tau=0.9 tau_m); writes bench_samplers_side_by_side.csv/.md")
    ap.add_argument("--budget", type=float, default=30.0,
                    help="--side-by-side: sampling seconds per method and case (plus a warm-up of "
                         "--warm x that); total ~ 2 cases x (7.5 x budget + ~40 s) with the defaults")
    ap.add_argument("--cases", default=",".join(f"{z:g}:{t:g}" for z, t in SAMPLER_CASES),
                    help="--side-by-side: z:tau_frac pairs")
    ap.add_argument("--sbs-methods", default=",".join(SBS_METHODS),
                    help="--side-by-side: comma-separated subset of " + ",".join(SBS_METHODS))
    ap.add_argument("--seed", type=int, default=SEED, help="--side-by-side: rng seed of every run")
    ap.add_argument("--tag", default="", help="--side-by-side: suffix of the output file names")
    ap.add_argument("--warm", type=float, default=WARM_FRACTION,
                    help="--side-by-side: warm-up (burn-in) run per method, as a fraction of --budget")
    a = ap.parse_args(argv)
    OUT.mkdir(exist_ok=True)
    pd.set_option("display.width", 200)
    if a.side_by_side:
        cases = parse_cases(a.cases)
        methods = tuple(m for m in a.sbs_methods.split(",") if m)
        bad = [m for m in methods if m not in SBS_METHODS]
        if bad:
            ap.error(f"--sbs-methods: unknown {bad}; choose from {SBS_METHODS}")
        t0 = time.perf_counter()
        df = side_by_side(N=a.N[0] if a.N != [256, 1024] else 1024, cases=cases, methods=methods,
                          budget=a.budget, seed=a.seed, warm_fraction=a.warm)
        tag = ("" if a.N == [256, 1024] or a.N[0] == 1024 else f"_N{a.N[0]}") + (f"_{a.tag}" if a.tag else "")
        df.to_csv(OUT / f"bench_samplers_side_by_side{tag}.csv", index=False)
        md = side_by_side_markdown(df, a.budget, command_line("bench_samplers", argv))
        (OUT / f"bench_samplers_side_by_side{tag}.md").write_text(md)
        print()
        print(md)
        print(f"total wall {time.perf_counter() - t0:.0f} s; wrote {OUT / f'bench_samplers_side_by_side{tag}.csv'} and .md")
        return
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
