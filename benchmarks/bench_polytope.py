"""Benchmark of the force-space polytope at N = 1024.

For z in {4.25, 4.5, 5.0, 5.5, 6.0} (one WCA packing each, generated once and
cached in benchmarks/out/cache/), and for each LP backend:

* reduction time: ``P.hull`` of a fresh ``F_0 = force_space(net, 0)``
  (backend-independent: the reduction is not an LP front end);
* tau_m time: ``F.maximize(2 c_xy)`` (one LP), and the full interval
  ``yield_stress`` (two LPs + bookkeeping);
* Chebyshev-centre time of F_0 (F at the interval midpoint if 0 is infeasible);
* facet-bounds time (2 n LPs): HiGHS by default; ``--facet-backends`` adds
  others (scipy re-solves 2 n cold LPs and cvxpy pays its canonicalisation per
  LP: about 10^3 s per packing, so they are off by default);
* agreement of tau_m across backends (relative difference to HiGHS).

Targets: reduction < 5 s, tau_m < 0.5 s, Chebyshev < 2 s, facet
bounds < 30 s, backends agree to 1e-7.

Run from the repository root::

    OMP_NUM_THREADS=1 python -m benchmarks.bench_polytope            # all five z
    OMP_NUM_THREADS=1 python -m benchmarks.bench_polytope --z 4.5 --N 256
    # facet_bounds only: all bounds of F_0 timed in-process
    OMP_NUM_THREADS=1 python -m benchmarks.bench_polytope --z 5.0 6.0 --facets-only --facet-jobs 2
    # why all bounds take minutes: pivots needed x cost per pivot (40 LPs per z)
    OMP_NUM_THREADS=1 python -m benchmarks.bench_polytope --facet-floor 40

Results are printed and written to benchmarks/out/bench_polytope_N{N}.json.
Timings are wall-clock single runs on a shared machine: treat them as noisy.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import time

import numpy as np

import yielding
from polytope.lp import BACKENDS, solve_lp
from polytope.hull import solve_chebyshev
from yielding import force_space, force_space_free_shear, yield_stress
from yielding.errors import EmptyForceSpaceError
from yielding.interval_lp import polish_vertex, solve_end

from .common import OUT, argument_parser, packing_path
from .common import packing as get_packing

TARGETS = {"reduction": 5.0, "tau_m": 0.5, "chebyshev": 2.0, "facets": 30.0, "agree": 1e-7}
Z_VALUES = (4.25, 4.5, 5.0, 5.5, 6.0)


def _facets_child(path, tau, backend, conn):
    net = yielding.contact_network(yielding.load_packing(path))
    P = force_space(net, tau)
    _ = P.hull
    t, c = time.perf_counter(), time.process_time()
    fb = P.facet_bounds(backend=backend)
    dt, dc = time.perf_counter() - t, time.process_time() - c
    w = fb.hi - fb.lo
    conn.send(dict(t_facets=dt, t_facets_cpu=dc, facets_n_lp=int(fb.n_lp),
                   facets_not_optimal=int(sum(s.name != "OPTIMAL" for s in fb.statuses.ravel())),
                   mean_width=float(np.mean(w)), n_zero_width=int(np.sum(w <= 1e-9))))
    conn.close()


def facet_bounds_with_timeout(path, tau, backend, timeout):
    """Time P.facet_bounds in a child process (spawned), killed after `timeout` s."""
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_facets_child, args=(str(path), tau, backend, child))
    proc.start()
    child.close()
    out = None
    if parent.poll(timeout + 30.0):     # + start-up of the child (imports, hull)
        out = parent.recv()
    proc.join(5.0)
    if proc.is_alive():
        proc.kill()
        proc.join()
    if out is None:
        out = dict(t_facets=float("nan"), t_facets_cpu=float("nan"), facets_timeout=timeout)
    return out


def facet_floor(N, z, seed, k, jobs=2):
    """Why all facet bounds take minutes: pivots needed x cost per pivot, measured.

    Runs ``k`` maximisations of F_0 in the order of ``facet_bounds`` (next
    the coordinate largest relative to the interior point at the vertex just
    found) on the same warm-started dual model, and records per LP

    * the dual simplex pivots HiGHS took, and the CPU time per pivot;
    * ``|N_prev ^ N_new| / 2``, half the symmetric difference of the primal
      nonbasic sets of the previous and the new optimal basis: each pivot
      swaps one nonbasic variable for one basic, so no pivoting rule started
      from the previous basis reaches the new one in fewer pivots.

    and for the last optimal basis B (rank x rank, columns of A_red): the
    fill of its sparse LU (SuperLU, COLAMD), the CPU time of one solve with a
    dense right-hand side, and the fraction of non-zeros of ``B^-1 e_0``
    (how dense the simplex's FTRAN/BTRAN vectors are). Every simplex pivot
    needs at least one FTRAN and one BTRAN with such vectors, hence

        floor = n_max_LPs * mean(|N_prev ^ N_new| / 2) * 2 * t_solve / jobs

    is a lower bound on the wall time of all maximisations for any
    vertex-to-vertex method warm-started from the previous vertex in this
    order, on ``jobs`` cores, with a factorisation of this fill (a sparser
    LU, or starting each LP from a better vertex than the previous one,
    would lower it).
    """
    import highspy
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla
    from polytope.facets import dual_solver

    packing, _ = get_packing(N, z, seed)
    P = force_space(yielding.contact_network(packing), 0.0)
    h = P.hull
    A = sp.csr_array(h.A_red)
    x0 = np.maximum(h.x0[h.free] / h.scale, 1e-300)
    m, n = A.shape
    solve = dual_solver(A, h.b_red / h.scale)      # the model facet_bounds uses
    basic = int(highspy.HighsBasisStatus.kBasic)
    todo = np.ones(n, bool)
    v, prev_nb = x0, None
    piv, lb, cpu = [], [], []
    for _ in range(k):
        j = int(np.argmax(np.where(todo, v / x0, -np.inf)))
        p0 = solve.pivots[0]
        c = time.process_time()
        name, x, fun, msg = solve(j, 1.0)
        dc = time.process_time() - c
        if name != "OPTIMAL":
            raise RuntimeError(f"facet floor: LP for coordinate {j} ended {name}: {msg}")
        # dual-model rows that are nonbasic <-> primal basic variables
        nb = np.array([int(s_) for s_ in solve.highs.getBasis().row_status]) == basic
        if prev_nb is not None:       # the first LP starts from scratch: not counted
            piv.append(solve.pivots[0] - p0)
            cpu.append(dc)
            lb.append(int((nb ^ prev_nb).sum()) // 2)
        todo[j] = False
        v, prev_nb = x, nb
    B = sp.csc_matrix(A[:, np.flatnonzero(~prev_nb)])
    lu = spla.splu(B, permc_spec="COLAMD")
    rhs = np.random.default_rng(0).standard_normal(B.shape[0])
    reps = 50
    c = time.process_time()
    for _ in range(reps):
        lu.solve(rhs)
    t_solve = (time.process_time() - c) / reps
    e0 = np.zeros(B.shape[0])
    e0[0] = 1.0
    dens = float(np.mean(np.abs(lu.solve(e0)) > 1e-14 * np.max(np.abs(lu.solve(e0)))))
    piv, lb, cpu = map(np.asarray, (piv, lb, cpu))
    n_lp = n                           # one maximisation per free coordinate
    floor = n_lp * lb.mean() * 2 * t_solve / jobs
    return dict(z_target=z, n=P.n, rank=m, dim=P.dim, k=int(piv.size),
                pivots_per_lp=float(piv.mean()), lower_bound_per_lp=float(lb.mean()),
                pivots_over_bound=float(piv.mean() / lb.mean()),
                us_per_pivot=float(cpu.sum() / piv.sum() * 1e6), lu_nnz=int(lu.L.nnz + lu.U.nnz),
                a_nnz=int(A.nnz), solve_us=t_solve * 1e6, ftran_density=dens,
                measured_all_bounds_estimate_s=float(n_lp * cpu.mean() / jobs),
                floor_s=float(floor), jobs=int(jobs))


def facet_floor_report(rows):
    lines = ["\nfacet_bounds floor (F_0, warm-started dual model in facet_bounds' order; CPU): "
             "pivots per LP against the fewest possible from the previous basis (|N_prev ^ N_new|/2), "
             "cost per pivot against one sparse solve with the optimal basis"]
    lines.append(f"{'z':>5} {'n':>5} {'rank':>5} {'dim':>5} {'k':>4} {'piv/LP':>7} {'>=piv':>6} {'ratio':>6} "
                 f"{'us/piv':>7} {'nnz A':>7} {'nnz LU':>7} {'solve us':>9} {'dense':>6} "
                 f"{'est. all s':>10} {'floor s':>8}")
    for r in rows:
        lines.append(f"{r['z_target']:5.2f} {r['n']:5d} {r['rank']:5d} {r['dim']:5d} {r['k']:4d} "
                     f"{r['pivots_per_lp']:7.0f} {r['lower_bound_per_lp']:6.0f} {r['pivots_over_bound']:6.2f} "
                     f"{r['us_per_pivot']:7.0f} {r['a_nnz']:7d} {r['lu_nnz']:7d} {r['solve_us']:9.0f} "
                     f"{r['ftran_density']:6.2f} {r['measured_all_bounds_estimate_s']:10.0f} {r['floor_s']:8.0f}")
    lines.append(f"est. all s = n x (CPU s per LP) / jobs; floor s = n x (>=piv) x 2 solves / jobs "
                 f"(jobs = {rows[0]['jobs'] if rows else 2}): a lower bound for any vertex-to-vertex method "
                 "warm-started from the previous vertex in this order, even one that took the fewest "
                 "possible pivots and did only one FTRAN and one BTRAN per pivot at SuperLU's speed "
                 "with this basis' fill. Target: 30 s.")
    return "\n".join(lines)


def warm_up():
    """First calls of each backend pay imports and set-up: keep them out of the timings."""
    A = np.array([[1.0, 1.0, 1.0]])
    for be in BACKENDS:
        solve_lp(np.array([1.0, 2.0, 3.0]), A_eq=A, b_eq=np.ones(1), maximize=True, backend=be)


def timed(rec, key, fn, *a, **kw):
    """Call fn; store wall time in rec[key] and process CPU time in rec[key + '_cpu'].

    On a loaded machine wall time is inflated by waiting; CPU time is what the
    same run takes on an idle core, so targets are compared with CPU time.
    """
    t, c = time.perf_counter(), time.process_time()
    out = fn(*a, **kw)
    rec[key] = time.perf_counter() - t
    rec[key + "_cpu"] = time.process_time() - c
    return out


def tau_max_lp(F, obj, backend):
    """The tau_m part of yield_stress: the max LP (same options) + vertex polish."""
    r = solve_end(F, obj * obj.size, +1, backend)     # as in yield_stress (objective scaling)
    return r, (polish_vertex(F, r.x) if r.x is not None else None)


def bench_one(N, z, seed, facet_backends, facet_timeout):
    packing, t_gen = get_packing(N, z, seed)
    path = packing_path(N, z, seed)
    net = yielding.contact_network(packing)
    row = dict(z_target=z, seed=seed, t_generate=t_gen, n_particles=net.n_particles,
               n_rattlers=int(net.n_total - net.n_particles), n_contacts=net.n_contacts,
               z=net.z, backends={})
    F, c_xy = force_space_free_shear(net)
    obj = 2.0 * np.asarray(c_xy)

    ys = yield_stress(net, backend="highs")
    tau0 = 0.0 if ys.contains_zero else 0.5 * (ys.tau_min + ys.tau_max)
    row.update(tau_min=ys.tau_min, tau_max=ys.tau_max, contains_zero=ys.contains_zero,
               tau_cheb=tau0, z_backbone_max=ys.z_backbone_max, z_backbone_min=ys.z_backbone_min,
               n_eff_max=ys.n_eff_max, n_active_max=ys.n_active_max)

    P = force_space(net, tau0, interval=ys)
    hull = timed(row, "t_reduction", lambda: P.hull)
    row.update(dim=P.dim, rank=int(hull.rank),
               n_implicit_zeros=int((~np.asarray(hull.free)).sum()),
               dim_count=(net.z - 4) * net.n_particles / 2,
               # stress normalisation (see yielding.stress_rows): prefactor
               # N_c <|r|> / box area, i.e. 1 / (mean force if V were the box area)
               prefactor_box=float(np.sum(net.length) / np.prod(net.box)))
    # the other end of the interval is a single point
    P_end = force_space(net, ys.tau_max, interval=ys)
    try:
        row["dim_at_tau_max"] = P_end.dim
    except Exception as e:          # report, do not hide: the reduction failed
        row["dim_at_tau_max"] = f"{type(e).__name__}: {e}"
    # the same end face decided by Polytope.optimal_face (interior point, no crossover)
    for sense, key in (("max", "tau_max"), ("min", "tau_min")):
        of = F.optimal_face(obj, sense=sense)
        row[f"face_{key}"] = dict(dim=of.face.dim, gap_decades=of.gap_decades, resolved=of.resolved,
                                  rel_diff_value=abs(of.value - getattr(ys, key)) / abs(getattr(ys, key)))

    for be in BACKENDS:
        r = {}
        res, x = timed(r, "t_tau_m", tau_max_lp, F, obj, be)
        timed(r, "t_tau_m_default", F.maximize, obj, backend=be)   # Polytope.maximize, no options
        r["tau_m_status"] = res.status.name
        r["tau_m"] = float(obj @ x) if x is not None else float("nan")
        r["tau_m_rel_diff"] = abs(r["tau_m"] - ys.tau_max) / abs(ys.tau_max)
        timed(r, "t_interval", yield_stress, net, backend=be)
        Pb = force_space(net, tau0, interval=ys)
        _ = Pb.hull                                    # reduction outside the timing
        cheb = timed(r, "t_chebyshev", Pb.chebyshev_center, backend=be)
        if be == "highs":
            # the reduction already solved (and cached) the HiGHS Chebyshev LP
            # for its interior point: time a fresh solve of the same LP
            timed(r, "t_chebyshev", solve_chebyshev, Pb.hull, "highs")
        r["cheb_status"] = cheb.status.name
        r["cheb_radius"] = float(cheb.radius)
        if be == "highs":
            c = np.asarray(cheb.center)
            row["mean_force_cheb"] = float(c.mean())
            row["wmean_force_cheb"] = float(c @ net.length / net.length.sum())
            row["mean_force_fmax"] = float(np.mean(ys.f_max))
        if facet_timeout > 0 and (be == "highs" or be in facet_backends):
            r.update(facet_bounds_with_timeout(path, tau0, be, facet_timeout))
        row["backends"][be] = r
    row["cheb_radius"] = row["backends"]["highs"]["cheb_radius"]
    rr = [row["backends"][b]["cheb_radius"] for b in BACKENDS]
    row["cheb_radius_rel_spread"] = (max(rr) - min(rr)) / max(rr) if max(rr) > 0 else 0.0
    return row


def _flag(t, target):
    return "ok " if t <= target else "SLOW"


def report(rows, N):
    lines = []
    lines.append(f"\nTimings, N = {N}: CPU seconds (wall seconds in brackets); single runs on a "
                 "shared 2-core machine: wall is inflated by other jobs, CPU is the comparable figure")
    lines.append(f"{'z':>5} {'backend':>7} {'reduce':>14} {'tau_m':>14} {'tau_m dflt':>11} "
                 f"{'[min,max]':>14} {'cheb':>14} {'facets':>16} {'rel d tau_m':>11}")

    def tw(r, k, w=6, p=2):
        return f"{r[k + '_cpu']:{w}.{p}f} ({r[k]:{w - 1}.{p}f})"

    for row in rows:
        for be, r in row["backends"].items():
            if "t_facets" in r and np.isfinite(r["t_facets"]):
                fac = f"{r['t_facets_cpu']:7.1f} ({r['t_facets']:6.1f})"
            elif "facets_timeout" in r:
                fac = f"{'killed >':>8}{r['facets_timeout']:.0f} s"
            else:
                fac = f"{'-':>16}"
            lines.append(f"{row['z_target']:5.2f} {be:>7} {tw(row, 't_reduction')} {tw(r, 't_tau_m', 6, 3)} "
                         f"{r['t_tau_m_default_cpu']:11.3f} {tw(r, 't_interval', 6, 3)} "
                         f"{tw(r, 't_chebyshev', 6, 3)} {fac:>16} {r['tau_m_rel_diff']:11.2e}")
    lines.append("reduce = P.hull of F_0 (HiGHS inside, same for every backend); tau_m = the max LP of "
                 "yield_stress + vertex polish (HiGHS: IPM + crossover); tau_m dflt = Polytope.maximize "
                 "with default options (HiGHS: dual simplex); [min,max] = whole yield_stress; "
                 "cheb = Chebyshev LP of F_0; facets = facet_bounds of F_0 (own process).")

    def worst(key, where):
        vals = []
        for r in rows:
            for b in (r["backends"].values() if where == "be" else [r]):
                if key + "_cpu" in b and np.isfinite(b[key + "_cpu"]):
                    vals.append(b[key + "_cpu"])
                elif key == "t_facets" and "facets_timeout" in b:
                    vals.append(float("inf"))
        return max(vals, default=float("nan"))

    worst_ = {
        "reduction": worst("t_reduction", "row"),
        "tau_m": worst("t_tau_m", "be"),
        "chebyshev": worst("t_chebyshev", "be"),
        "facets": worst("t_facets", "be"),
        "agree": max(b["tau_m_rel_diff"] for r in rows for b in r["backends"].values()),
    }
    lines.append("\nWorst case (CPU s; agree = max relative difference of tau_m to HiGHS) vs target:")
    for k, v in worst_.items():
        lines.append(f"  {k:10s} {v:10.3g}  target {TARGETS[k]:g}  ratio {v / TARGETS[k]:.3g}  "
                     f"{_flag(v, TARGETS[k])}")
    lines.append(f"\nSummary, N = {N} disks (n_particles after rattler removal):")
    lines.append(f"{'z_tgt':>5} {'z':>6} {'N_p':>5} {'n_c':>5} {'dim':>5} {'(z-4)N/2':>8} "
                 f"{'tau_min':>9} {'tau_m':>8} {'2(z-4)/z':>8} {'z_backbone':>10} {'R_cheb':>8} {'0 in I':>6}")
    for r in rows:
        lines.append(f"{r['z_target']:5.2f} {r['z']:6.3f} {r['n_particles']:5d} {r['n_contacts']:5d} "
                     f"{r['dim']:5d} {r['dim_count']:8.0f} {r['tau_min']:9.4f} {r['tau_max']:8.4f} "
                     f"{2 * (r['z'] - 4) / r['z']:8.4f} {r['z_backbone_max']:10.3f} {r['cheb_radius']:8.4f} "
                     f"{str(r['contains_zero']):>6}")
    lines.append("\nStress normalisation check (V = sum|r|): plain mean force at the Chebyshev centre of F_0 "
                 "and at f_max; N_c<|r|>/box area (= 1/mean force if V were the box area):")
    for r in rows:
        lines.append(f"  z = {r['z']:.3f}: mean f (cheb) {r['mean_force_cheb']:.4f}, weighted {r['wmean_force_cheb']:.6f}, "
                     f"mean f (f_max) {r['mean_force_fmax']:.4f}, N_c<|r|>/A = {r['prefactor_box']:.3f}, "
                     f"z_vertex (over all particles) {2 * r['n_eff_max'] / r['n_particles']:.3f} "
                     f"({r['n_active_max']} of {r['n_particles']} keep a contact), dim(F_tau_max) = {r['dim_at_tau_max']}, "
                     f"optimal_face dim at tau_max / tau_min = {r['face_tau_max']['dim']} / {r['face_tau_min']['dim']} "
                     f"(gap {r['face_tau_max']['gap_decades']:.1f} / {r['face_tau_min']['gap_decades']:.1f} decades), "
                     f"seeds skipped (F empty): {r.get('skipped_seeds', [])}")
    lines.append("dim = dim F_tau at tau = 0 (or the midpoint if 0 is infeasible) = (z-4)N/2 - 1 "
                 "for a generic network; R_cheb = Chebyshev radius of that F_tau (HiGHS).")
    return "\n".join(lines)


def run_facet_floor(args):
    """``--facet-floor K``: :func:`facet_floor` per z, printed and written."""
    rows = []
    for z in args.z:
        rows.append(facet_floor(args.N, z, args.seed, args.facet_floor))
        if len(args.z) > 1:
            print(facet_floor_report(rows[-1:]), flush=True)
    text = facet_floor_report(rows)
    print(text)
    OUT.mkdir(exist_ok=True)
    (OUT / f"bench_facet_floor_N{args.N}.json").write_text(json.dumps(rows, indent=1))
    (OUT / f"bench_facet_floor_N{args.N}.txt").write_text(text + "\n")


def run_facets_only(args):
    """``--facets-only``: the full ``facet_bounds`` of F_0 (HiGHS) per z, in this process."""
    rows = []
    for z in args.z:
        packing, _ = get_packing(args.N, z, args.seed)
        P = force_space(yielding.contact_network(packing), 0.0)
        _ = P.hull
        t, c = time.perf_counter(), time.process_time()
        fb = P.facet_bounds(jobs=args.facet_jobs)
        r = dict(z_target=z, jobs=args.facet_jobs, n=P.n, dim=P.dim,
                 cpu=time.process_time() - c, wall=time.perf_counter() - t,
                 n_lp=int(fb.n_lp), n_min_lp=int(fb.n_lp) - int(np.sum(P.hull.free)),
                 pivots=int(fb.n_pivots), ok=bool(fb.ok),
                 n_zero_width=int(np.sum(fb.width <= 1e-9)),
                 n_positive_min=int(np.sum(fb.lo > 1e-9 * P.hull.scale)))
        rows.append(r)
        print(f"z = {z:.2f} [jobs={r['jobs']}]: n = {r['n']}, dim {r['dim']}: all facet "
              f"bounds {r['wall']:.1f} s wall ({r['cpu']:.1f} CPU s of this process), "
              f"{r['n_lp']} LPs ({r['n_min_lp']} minimisations; {r['n_positive_min']} positive "
              f"minima), {r['pivots'] / max(r['n_lp'], 1):.0f} pivots/LP, ok={r['ok']}", flush=True)
    OUT.mkdir(exist_ok=True)
    (OUT / f"bench_facets_only_N{args.N}.json").write_text(json.dumps(rows, indent=1))


def run_all(args):
    """The default run: :func:`bench_one` per z (next seed if F is empty), report."""
    rows = []
    for z in args.z:
        t = time.perf_counter()
        skipped = []
        for seed in range(args.seed, args.seed + 5):
            try:
                row = bench_one(args.N, z, seed, set(args.facet_backends), args.facet_timeout)
                break
            except EmptyForceSpaceError as e:    # near z = 4: no tau feasible at all
                skipped.append([seed, str(e)])
        else:
            raise RuntimeError(f"z = {z}: F empty for 5 seeds: {skipped}")
        row["skipped_seeds"] = skipped
        rows.append(row)
        print(f"z = {z}: done in {time.perf_counter() - t:.1f} s "
              f"(packing generated in {row['t_generate']:.1f} s; 0 = cached)", flush=True)
    text = report(rows, args.N)
    print(text)
    OUT.mkdir(exist_ok=True)
    out = OUT / f"bench_polytope_N{args.N}.json"
    out.write_text(json.dumps(dict(N=args.N, omp=os.environ.get("OMP_NUM_THREADS"), rows=rows),
                              indent=1, default=str))
    (OUT / f"bench_polytope_N{args.N}.txt").write_text(text + "\n")


def main(argv=None):
    ap = argument_parser("bench_polytope", __doc__)
    ap.add_argument("--N", type=int, default=1024)
    ap.add_argument("--z", type=float, nargs="*", default=list(Z_VALUES))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--facet-backends", nargs="*", default=[], choices=[b for b in BACKENDS if b != "highs"])
    ap.add_argument("--facet-timeout", type=float, default=300.0,
                    help="kill a facet-bounds run after this many seconds (reported as '>'); 0 = skip")
    ap.add_argument("--facet-floor", type=int, default=0, metavar="K",
                    help="only measure the cost floor of all facet bounds from K warm-started LPs "
                         "per z (pivots needed x cost per pivot), then exit")
    ap.add_argument("--facets-only", action="store_true",
                    help="only time the full facet_bounds of F_0 (HiGHS) per z, in this process")
    ap.add_argument("--facet-jobs", type=int, default=1,
                    help="jobs= of facet_bounds with --facets-only (default 1)")
    args = ap.parse_args(argv)
    warm_up()
    if args.facet_floor:
        run_facet_floor(args)
    elif args.facets_only:
        run_facets_only(args)
    else:
        run_all(args)


if __name__ == "__main__":
    main()
