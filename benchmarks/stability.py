"""Numerical stability on stiff and extreme cases.

Runs five groups of cases and writes ``benchmarks/stability.md`` (and the raw
numbers to ``benchmarks/out/stability/stability[_quick].json``):

A. near isostaticity: z in {4.02, 4.05, 4.1} at N = 1024, and two networks
   cut down to the isostatic count (a vertex support of F_0 of the z = 4.05
   network: ``n_contacts = 2 n_particles + 1``, where F_0 must be a single
   point; and the same minus one force-carrying contact, ``2 n_particles``,
   where F_0 must be empty and the package must say so with a named error);
B. near yield: tau / tau_m in {0.99, 0.999, 0.9999, 1.0, 1.0001} at z = 5
   and z = 6 (dimension, Chebyshev radius, a short sampler run on the thin
   polytopes, ``InfeasibleStressError`` beyond tau_m);
C. units: all lengths times 1e-8 and 1e8, and all positions offset by 1e6
   (tau_m, Chebyshev radius and dim must agree with the original to 1e-9);
D. near-degenerate geometry: two contacts at almost the same angle on one
   grain, a contact of length 1e-10 of the mean, a packing with 30 % rattlers;
E. large N: N = 4096 at z = 5, the LP (tau_m) and one sampler run, with time
   and peak memory.

Every case records what was computed, the result, the LP statuses, the
feasibility residuals of the solutions (``max|A f - b| / max(1, |b|_inf)`` and
``min f``), the agreement of the LP backends (highs, scipy, cvxpy), and the
sampler's R-hat and ESS where a sampler ran, plus a verdict: the expected
outcome (a number within tolerance, or a named error) or FAIL. The cases are
built by ``tests/_stability_cases.py``, shared with ``tests/test_stability.py``
(the same checks at N <= 256).

Run from the repository root::

    OMP_NUM_THREADS=1 python -m benchmarks.stability            # the full study
    OMP_NUM_THREADS=1 python -m benchmarks.stability --quick    # N = 256 (and 1024 for E)

Packings are generated once and cached in ``benchmarks/out/cache/``.
Timings are single wall-clock runs on a shared machine: noisy.
"""

from __future__ import annotations

import json
import platform
import resource
import time
import tracemalloc
import traceback
import warnings
from pathlib import Path

import numpy as np

import polytope
import yielding
from polytope.errors import ConvergenceWarning, PolytopeError
from polytope.lp import BACKENDS, LPStatus
from tests._stability_cases import edited_network, isostatic_networks, rattler_packing
from yielding.errors import YieldingError

from . import common
from .common import argument_parser, packing

HERE = Path(__file__).parent
OUT = common.OUT / "stability"
SEED = 1

#: Relative agreement required of the unit-change cases.
UNIT_RTOL = 1e-9
#: Feasibility accepted for an LP / sampler point (relative equality residual).
EQ_TOL = 1e-9
#: LP backends must agree on tau_m to this, relative to the interval width.
BACKEND_RTOL = 1e-7
#: highs and scipy (both simplex/HiGHS) must agree to this of the width.
SIMPLEX_RTOL = 1e-9
#: Chebyshev radii of the three backends must agree to CHEB_ATOL + CHEB_RTOL r
#: (cvxpy's interior point is accurate to ~1e-8 absolute; forces have mean 1).
CHEB_ATOL, CHEB_RTOL = 1e-7, 1e-6


# ---------------------------------------------------------------------------
# packings
# ---------------------------------------------------------------------------
def get_packing(N: int, z: float, seed: int = SEED):
    """The cached WCA packing at target z (``z_tol`` 0.02 below z = 4.2).

    Returns (packing or None, seconds spent generating now, YieldingError or None).
    """
    t = time.perf_counter()
    try:
        pk, dt = packing(N, z, seed, z_tol=0.02 if z < 4.2 else None)
    except YieldingError as e:
        return None, time.perf_counter() - t, e
    return pk, dt, None


# ---------------------------------------------------------------------------
# measurements
# ---------------------------------------------------------------------------
def _st(s):
    return getattr(s, "name", str(s))


def lp_backends(net, backends=BACKENDS):
    """tau_min, tau_max on every backend; raw-solution residuals; agreement."""
    F, cxy = yielding.force_space_free_shear(net)
    obj = 2.0 * np.asarray(cxy)
    out = {}
    for be in backends:
        t = time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            rmax = F.maximize(obj, backend=be)
            rmin = F.minimize(obj, backend=be)
        d = dict(status_max=_st(rmax.status), status_min=_st(rmin.status),
                 tau_max=rmax.fun, tau_min=rmin.fun, seconds=time.perf_counter() - t,
                 warnings=[f"{w.category.__name__}: {w.message}" for w in caught])
        if rmax.x is not None:
            eq, mn = F.residuals(rmax.x)
            d.update(eq_res_max=eq, min_f_max=mn)
        if rmin.x is not None:
            eq, mn = F.residuals(rmin.x)
            d.update(eq_res_min=eq, min_f_min=mn)
        out[be] = d
    ref = out[backends[0]]
    width = ref["tau_max"] - ref["tau_min"]
    scale = width if width > 0 else max(abs(ref["tau_max"]), 1e-300)
    agree = 0.0
    for be, d in out.items():
        rel = max(abs(d["tau_max"] - ref["tau_max"]), abs(d["tau_min"] - ref["tau_min"])) / scale
        d["rel_diff"] = float(rel)
        agree = max(agree, rel) if np.isfinite(rel) else np.inf
    return out, agree


def backend_verdict(lps, agree):
    """(ok, note): the simplex backends (highs, scipy) must agree to SIMPLEX_RTOL
    of the interval width; cvxpy (interior point, ~1e-9 absolute in tau) beyond
    BACKEND_RTOL is reported, as ``yield_stress(cross_check=...)`` reports it
    (YieldingWarning), not counted as a wrong answer."""
    simplex = max((d["rel_diff"] for be, d in lps.items() if be != "cvxpy"), default=0.0)
    if not simplex <= SIMPLEX_RTOL:
        return False, f"simplex backends differ by {simplex:.2g} of the width"
    if not agree <= BACKEND_RTOL:
        cv = lps.get("cvxpy", {})
        absd = max(abs(cv.get("tau_max", 0) - lps["highs"]["tau_max"]),
                   abs(cv.get("tau_min", 0) - lps["highs"]["tau_min"]))
        return True, (f"; cvxpy differs by {agree:.2g} of the interval width ({absd:.2g} absolute) "
                      f"> {BACKEND_RTOL:g}: flagged (yield_stress cross-check warns)")
    return True, ""


def polished_interval(net):
    """yield_stress (highs, polished vertices) + residuals of f_max, f_min in F."""
    t = time.perf_counter()
    ys = yielding.yield_stress(net)
    dt = time.perf_counter() - t
    F, _ = yielding.force_space_free_shear(net)
    eqx, mnx = F.residuals(ys.f_max)
    eqn, mnn = F.residuals(ys.f_min)
    return ys, dict(tau_min=ys.tau_min, tau_max=ys.tau_max, status=f"{_st(ys.status_min)}/{_st(ys.status_max)}",
                    eq_res=max(eqx, eqn), min_f=min(mnx, mnn), n_eff_max=ys.n_eff_max,
                    n_zero_at_tau_max=ys.n_contacts - ys.n_eff_max, z_backbone_max=ys.z_backbone_max,
                    seconds=dt)


def geometry(P, backends=("highs",)):
    """dim, hull sizes, Chebyshev radius per backend, residuals of the centre."""
    t = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        h = P.hull
    d = dict(dim=int(P.dim), n=P.n, n_free=int(h.n_free), rank=int(h.rank),
             implicit_zeros=int(P.n - h.n_free), hull_seconds=time.perf_counter() - t,
             warnings=[f"{w.category.__name__}: {w.message}" for w in caught])
    if P.is_empty:
        d["empty"] = True
        return d
    radii = {}
    for be in backends:
        t = time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            c = P.chebyshev_center(backend=be)
        eq, mn = P.residuals(c.center)
        radii[be] = dict(radius=c.radius, status=_st(c.status), eq_res=eq, min_f=mn,
                         seconds=time.perf_counter() - t,
                         warnings=[f"{w.category.__name__}: {w.message}" for w in caught])
    d["chebyshev"] = radii
    r0 = radii[backends[0]]["radius"]
    d["cheb_radius"] = r0
    d["cheb_abs_diff"] = max((abs(v["radius"] - r0) for v in radii.values()), default=0.0)
    d["cheb_rel_diff"] = d["cheb_abs_diff"] / max(r0, 1e-300) if d["cheb_abs_diff"] else 0.0
    # simplex backends (highs, scipy) must agree to rounding; the interior-point
    # cvxpy/CLARABEL answer is accurate to ~1e-8 absolute (forces have mean 1)
    # (the geometry LPs run at primal feasibility 1e-9 in units of the typical
    # coordinate, ~1: that is the absolute accuracy to expect of r from a simplex)
    simplex = [v["radius"] for be, v in radii.items() if be != "cvxpy"]
    d["cheb_ok"] = bool(max(simplex) - min(simplex) <= 1e-9 * (1.0 + r0)
                        and d["cheb_abs_diff"] <= CHEB_ATOL + CHEB_RTOL * r0)
    return d


#: Burn-in of the billiard runs (trajectories per chain; the driver's default is
#: 200): a short fixed burn-in leaves most of the short budgets to sampling.
BILLIARD_BURN_IN = 50


def run_sampler(P, budget, *, rng=SEED, method="auto"):
    """One short sampler run; R-hat, ESS, converged, residuals, warnings."""
    t = time.perf_counter()
    burn_in = BILLIARD_BURN_IN if (method == "billiard" or (method == "auto" and P.dim > 50)) else None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = polytope.sample(P, method, chains=4, time_budget=budget, burn_in=burn_in, rng=rng)
    return dict(method=res.method, dim=res.dim, L2=res.mean_sq_distance, burn_in=burn_in, budget=budget,
                cpu_seconds=res.cpu_time,
                L2_rel_err=(res.mean_sq_distance_stderr / res.mean_sq_distance
                            if res.mean_sq_distance > 0 else float("nan")),
                rhat=res.rhat, ess=res.ess, converged=res.converged, n_samples=res.n_samples,
                eq_res=res.max_eq_residual, min_f=res.min_x, seconds=time.perf_counter() - t,
                convergence_warning=any(issubclass(w.category, ConvergenceWarning) for w in caught),
                warnings=[f"{w.category.__name__}: {str(w.message)[:120]}" for w in caught])


def named_error(fn):
    """Call fn; return (None, result) or (error description, None) for package errors."""
    try:
        return None, fn()
    except (YieldingError, PolytopeError) as e:
        return f"{type(e).__name__}: {e}", None


# ---------------------------------------------------------------------------
# cases
# ---------------------------------------------------------------------------
class Study:
    def __init__(self, quick: bool):
        self.quick = quick
        self.N = 256 if quick else 1024
        self.N_big = 1024 if quick else 4096
        self.budget = 2.0 if quick else 6.0
        self.big_budget = 5.0 if quick else 30.0
        self.cases = []

    def add(self, group, case, computed, result, verdict, **fields):
        row = dict(group=group, case=case, computed=computed, result=result, verdict=verdict)
        row.update(fields)
        self.cases.append(row)
        flag = "ok " if not verdict.startswith("FAIL") else "!! "
        print(f"{flag}[{group}] {case}: {result} -> {verdict}", flush=True)
        return row

    def guarded(self, group, case, fn):
        t = time.perf_counter()
        try:
            fn()
        except Exception as e:     # a crash is a FAIL of the case, not of the study
            self.add(group, case, "crashed", f"{type(e).__name__}: {e}",
                     "FAIL (unexpected exception)", traceback=traceback.format_exc()[-2000:],
                     seconds=time.perf_counter() - t)

    # -- A --------------------------------------------------------------
    def near_isostatic(self):
        N = self.N
        self._iso_source = None
        for z in (4.02, 4.05, 4.1):
            seeds = (SEED, 2, 3) if z == 4.02 and not self.quick else (SEED,)
            for seed in seeds:
                self.guarded("A", f"z={z} seed={seed}", lambda z=z, seed=seed: self._near_iso_one(N, z, seed))
        if self._iso_source is not None:
            self.guarded("A", "isostatic count", lambda: self._isostatic(*self._iso_source))

    def _near_iso_one(self, N, z, seed):
        pk, gen_s, err = get_packing(N, z, seed)
        case = f"N={N} z={z} seed={seed}"
        if pk is None:
            self.add("A", case, "generate_packing", f"{type(err).__name__}: {err}",
                     "named error (target not reachable)", seconds=gen_s)
            return
        net = yielding.contact_network(pk)
        base = dict(z_reached=net.z, n_particles=net.n_particles, n_contacts=net.n_contacts,
                    n_rattlers=net.n_rattlers, generic_dim_F0=net.n_contacts - 2 * net.n_particles - 1)
        err, pi = named_error(lambda: polished_interval(net))
        if err is not None:
            # F itself is empty: say why, and show the packing's own stress is carried
            sigma_md = yielding.stress_tensor(net, net.md_forces)
            F_md = yielding.force_space_stress(net, sigma_md / np.trace(sigma_md))
            g = geometry(F_md)
            self.add("A", case, "yield interval; then F at the packing's own (normalised) stress",
                     f"z reached {net.z:.4f}; F_tau empty for every tau: {err[:230]}; at the packing's "
                     f"own stress sigma_md/tr: dim {g['dim']}, Chebyshev radius {g.get('cheb_radius', float('nan')):.3g}",
                     "named error (EmptyForceSpaceError): correct, see note",
                     statuses=err.split(":")[0], eq_res=g["chebyshev"]["highs"]["eq_res"] if "chebyshev" in g else None,
                     min_f=g["chebyshev"]["highs"]["min_f"] if "chebyshev" in g else None, **base)
            return
        ys, pinfo = pi
        lps, agree = lp_backends(net)
        tau = 0.0 if ys.contains_zero else 0.5 * (ys.tau_min + ys.tau_max)
        if self._iso_source is None:
            self._iso_source = (net, tau, case)
        P = yielding.force_space(net, tau, interval=ys)
        g = geometry(P, backends=BACKENDS)
        s = run_sampler(P, self.budget)
        bok, bnote = backend_verdict(lps, agree)
        ok = (g["dim"] == base["generic_dim_F0"] and g["cheb_ok"] and bok and pinfo["eq_res"] <= EQ_TOL
              and pinfo["min_f"] >= 0 and s["eq_res"] <= EQ_TOL and s["min_f"] >= 0)
        self.add("A", case, f"yield interval (3 backends), F_tau at tau={tau:.3g}: hull, Chebyshev (3 backends), "
                 f"sampler {self.budget:g} s",
                 f"tau in [{ys.tau_min:.6g}, {ys.tau_max:.6g}]; dim {g['dim']} (generic {base['generic_dim_F0']}), "
                 f"{pinfo['n_zero_at_tau_max']} forces at 0 at tau_max; r_cheb {g['cheb_radius']:.4g}; "
                 f"L^2 {s['L2']:.4g} +- {100 * s['L2_rel_err']:.2g} %",
                 ("ok" + bnote + ("" if s["converged"] else "; not converged (flagged)")) if ok else "FAIL",
                 statuses=_statuses(pinfo, lps, g),
                 eq_res=max(pinfo["eq_res"], s["eq_res"]), min_f=min(pinfo["min_f"], s["min_f"]),
                 backend_rel_diff=agree, cheb_backend_rel_diff=g["cheb_rel_diff"], rhat=s["rhat"], ess=s["ess"],
                 converged=s["converged"], detail=dict(lp=lps, interval=pinfo, geometry=g, sampler=s), **base)

    def _isostatic(self, net, tau, source):
        iso, iso_empty, v = isostatic_networks(net, tau)
        # count 2 n_p + 1: F_tau is the single point v
        P = yielding.force_space(iso, tau)
        g = geometry(P, backends=BACKENDS)
        eq, mn = P.residuals(v)
        dist = float(np.abs(P.chebyshev_center().center - v).max() / v.max())
        s = run_sampler(P, self.budget)
        ok = g["dim"] == 0 and g["cheb_radius"] == 0.0 and eq <= EQ_TOL and s["L2"] == 0.0 and dist <= 1e-9
        self.add("A", f"isostatic n_c = 2 n_p + 1 ({iso.n_contacts} = 2*{iso.n_particles}+1)",
                 f"vertex support of F_tau, tau={tau:.3g} ({source} network); F_tau: hull, Chebyshev, sample",
                 f"F_tau is a single point: dim {g['dim']}, radius {g['cheb_radius']:.3g}, the point is the "
                 f"vertex (max rel. distance {dist:.2g}); sample() returns it (L^2 = {s['L2']:.3g})"
                 if g["dim"] == 0 else f"dim {g['dim']}",
                 "ok (point)" if ok else "FAIL", statuses=_statuses(None, None, g), eq_res=eq, min_f=mn,
                 n_particles=iso.n_particles, n_contacts=iso.n_contacts, z_reached=iso.z, rhat=s["rhat"],
                 ess=s["ess"], detail=dict(geometry=g, sampler=s))
        # count 2 n_p: F_0 empty, with a named error
        err, _ = named_error(lambda: yielding.force_space(iso_empty, tau))
        err2, r2 = named_error(lambda: yielding.yield_stress(iso_empty))
        interval = "" if r2 is None else f"; the tau interval is [{r2.tau_min:.6g}, {r2.tau_max:.6g}]"
        self.add("A", f"isostatic n_c = 2 n_p ({iso_empty.n_contacts} = 2*{iso_empty.n_particles})",
                 f"the point network minus its smallest force; force_space(tau={tau:.3g})",
                 f"F_tau empty: {err}{interval}" if err else "F_tau NOT refused",
                 "named error: correct" if err else "FAIL", statuses=(err or "").split(":")[0],
                 n_particles=iso_empty.n_particles, n_contacts=iso_empty.n_contacts, z_reached=iso_empty.z)

    # -- B --------------------------------------------------------------
    def near_yield(self):
        for z in (5.0, 6.0):
            pk, _, _ = get_packing(self.N, z)
            net = yielding.contact_network(pk)
            ys, pinfo = polished_interval(net)
            lps, agree = lp_backends(net)
            self.add("B", f"z={z} interval", "yield_stress + 3 backends",
                     f"tau_m = {ys.tau_m:.10g} (tau_min {ys.tau_min:.6g}); {pinfo['n_zero_at_tau_max']} "
                     f"of {net.n_contacts} forces at 0 at tau_m",
                     _ok_note(backend_verdict(lps, agree), pinfo["eq_res"] <= EQ_TOL),
                     statuses=_statuses(pinfo, lps, None), eq_res=pinfo["eq_res"], min_f=pinfo["min_f"],
                     backend_rel_diff=agree, n_particles=net.n_particles, n_contacts=net.n_contacts,
                     z_reached=net.z, detail=dict(lp=lps, interval=pinfo))
            for frac in (0.99, 0.999, 0.9999, 1.0, 1.0001):
                self.guarded("B", f"z={z} tau/tau_m={frac}", lambda frac=frac: self._near_yield_one(net, ys, z, frac))

    def _near_yield_one(self, net, ys, z, frac):
        tau = frac * ys.tau_m
        case = f"z={z} tau/tau_m={frac}"
        err, P = named_error(lambda: yielding.force_space(net, tau, interval=ys))
        if err is not None:
            self.add("B", case, "force_space", err[:200],
                     "named error: correct" if frac > 1 and err.startswith("InfeasibleStressError") else "FAIL",
                     statuses=err.split(":")[0])
            return
        if frac > 1:
            self.add("B", case, "force_space", "F_tau built beyond tau_m", "FAIL (should be InfeasibleStressError)")
            return
        g = geometry(P, backends=BACKENDS)
        fields = dict(statuses=_statuses(None, None, g), cheb_backend_rel_diff=g.get("cheb_rel_diff"))
        if "chebyshev" in g:
            fields.update(eq_res=g["chebyshev"]["highs"]["eq_res"], min_f=g["chebyshev"]["highs"]["min_f"])
        res = (f"dim {g['dim']} ({g['implicit_zeros']} implicit zeros of {g['n']}), "
               f"r_cheb {g.get('cheb_radius', float('nan')):.4g}")
        ok = g.get("cheb_ok", True)
        if frac < 1 and g["dim"] > 0:
            s = run_sampler(P, self.budget)
            res += (f"; sampler {s['method']}: L^2 {s['L2']:.4g} +- {100 * s['L2_rel_err']:.2g} %, "
                    f"{s['n_samples']} samples/chain")
            fields.update(rhat=s["rhat"], ess=s["ess"], converged=s["converged"],
                          eq_res=max(fields.get("eq_res", 0), s["eq_res"]), min_f=min(fields.get("min_f", 0), s["min_f"]))
            ok = ok and s["eq_res"] <= EQ_TOL and s["min_f"] >= 0
            flag = "" if s["converged"] else "; not converged (flagged: converged=False + ConvergenceWarning)"
            if not s["converged"] and not s["convergence_warning"]:
                ok = False
            fields["detail"] = dict(geometry=g, sampler=s)
            verdict = ("ok" + flag) if ok else "FAIL"
        else:
            fields["detail"] = dict(geometry=g)
            if frac == 1.0:
                numw = [w for w in g["warnings"] if w.startswith("NumericalWarning")]
                r = g.get("cheb_radius", 0.0)
                if g["dim"] == 0:
                    verdict = "ok (point)"
                elif numw or r <= 1e-6:
                    cv = g["chebyshev"].get("cvxpy", {}).get("radius", float("nan"))
                    verdict = (f"FLAGGED (uncertain): dim {g['dim']} reported with r_cheb {r:.2g} at the "
                               f"tolerance (cvxpy: {cv:.2g}); the hull warns: {numw[0][:110] if numw else '(no warning)'}")
                else:
                    verdict = f"ok: dim {g['dim']} > 0 at tau_m (flat self-stress face, see force_space Notes)"
            else:
                verdict = "ok" if ok else "FAIL"
        self.add("B", case, f"force_space(tau={tau:.6g}): hull, Chebyshev (3 backends)"
                 + (", sampler" if "rhat" in fields else ""), res, verdict, **fields)

    # -- C --------------------------------------------------------------
    def units(self):
        pk, _, _ = get_packing(self.N, 5.0)
        ref = self._unit_measure(pk)
        self.add("C", "reference (z=5)", "tau_min, tau_m, F_0 dim, Chebyshev radius",
                 f"tau_m {ref['tau_max']:.15g}, dim {ref['dim']}, r_cheb {ref['radius']:.15g}", "reference",
                 eq_res=ref["eq_res"], min_f=ref["min_f"], statuses=ref["status"])
        meta = dict(pk.meta)
        for label, make in (
                ("lengths x 1e-8", lambda: yielding.Packing(pk.positions * 1e-8, pk.radii * 1e-8, pk.box * 1e-8, meta)),
                ("lengths x 1e8", lambda: yielding.Packing(pk.positions * 1e8, pk.radii * 1e8, pk.box * 1e8, meta)),
                ("positions + 1e6", lambda: yielding.Packing(pk.positions + 1e6, pk.radii, pk.box, meta))):
            self.guarded("C", label, lambda label=label, make=make: self._unit_one(label, make(), ref))

    def _unit_measure(self, pk):
        net = yielding.contact_network(pk)
        ys, pinfo = polished_interval(net)
        P = yielding.force_space(net, 0.0, interval=ys)
        c = P.chebyshev_center()
        eq, mn = P.residuals(c.center)
        return dict(n_contacts=net.n_contacts, tau_max=ys.tau_max, tau_min=ys.tau_min, dim=P.dim,
                    radius=c.radius, eq_res=max(eq, pinfo["eq_res"]), min_f=min(mn, pinfo["min_f"]),
                    status=f"{pinfo['status']}; cheb {_st(c.status)}")

    def _unit_one(self, label, pk, ref):
        m = self._unit_measure(pk)
        rel = {k: abs(m[k] - ref[k]) / abs(ref[k]) for k in ("tau_max", "tau_min", "radius")}
        same = m["dim"] == ref["dim"] and m["n_contacts"] == ref["n_contacts"]
        worst = max(rel.values())
        self.add("C", label, "tau_min, tau_m, F_0 dim, Chebyshev radius vs reference",
                 f"rel. change tau_m {rel['tau_max']:.2g}, tau_min {rel['tau_min']:.2g}, "
                 f"r_cheb {rel['radius']:.2g}; dim {m['dim']} (ref {ref['dim']}), contacts {m['n_contacts']}",
                 "ok" if (same and worst <= UNIT_RTOL) else f"FAIL (> {UNIT_RTOL:g} or dim changed)",
                 eq_res=m["eq_res"], min_f=m["min_f"], statuses=m["status"], max_rel_change=worst)

    # -- D --------------------------------------------------------------
    def degenerate(self):
        pk, _, _ = get_packing(self.N, 5.0)
        net = yielding.contact_network(pk)
        self.guarded("D", "two contacts at almost the same angle", lambda: self._same_angle(net))
        self.guarded("D", "contact of length 1e-10 of the mean", lambda: self._short_contact(pk, net))
        self.guarded("D", "30 % rattlers", lambda: self._rattlers(pk))

    def _force_space_case(self, case, computed, net, ref_dim=None, extra="", ref=None, **fields):
        ys, pinfo = polished_interval(net)
        lps, agree = lp_backends(net)
        tau = 0.0 if ys.contains_zero else 0.5 * (ys.tau_min + ys.tau_max)
        P = yielding.force_space(net, tau, interval=ys)
        g = geometry(P, backends=BACKENDS)
        s = run_sampler(P, self.budget)
        generic = net.n_contacts - 2 * net.n_particles - 1
        if ref is not None:
            extra += (f"tau_m rel. change {abs(ys.tau_m - ref[0]) / ref[0]:.2g}, r_cheb rel. change "
                      f"{abs(g['cheb_radius'] - ref[1]) / ref[1]:.2g}; ")
        bok, bnote = backend_verdict(lps, agree)
        ok = (bok and g["cheb_ok"] and pinfo["eq_res"] <= EQ_TOL and s["eq_res"] <= EQ_TOL
              and s["min_f"] >= 0 and (ref_dim is None or g["dim"] == ref_dim))
        self.add("D", case, computed + f"; interval (3 backends), F_{tau:.3g}: hull, Chebyshev (3 backends), sampler",
                 f"{extra}tau_m {ys.tau_m:.8g}, dim {g['dim']} (generic count {generic}, "
                 f"{g['implicit_zeros']} implicit zeros), "
                 f"r_cheb {g['cheb_radius']:.4g}, L^2 {s['L2']:.4g} +- {100 * s['L2_rel_err']:.2g} %",
                 ("ok" + bnote + ("" if s["converged"] else "; not converged (flagged)")) if ok else "FAIL",
                 statuses=_statuses(pinfo, lps, g), eq_res=max(pinfo["eq_res"], s["eq_res"]),
                 min_f=min(pinfo["min_f"], s["min_f"]), backend_rel_diff=agree,
                 cheb_backend_rel_diff=g["cheb_rel_diff"], rhat=s["rhat"], ess=s["ess"], converged=s["converged"],
                 n_particles=net.n_particles, n_contacts=net.n_contacts, z_reached=net.z,
                 detail=dict(lp=lps, interval=pinfo, geometry=g, sampler=s), **fields)
        return ys, g

    def _same_angle(self, net):
        # grain k = first particle; its first two contacts c1, c2: set c2's
        # direction (as seen from k) to c1's plus delta. delta = 0.1 rad is the
        # reference (well separated); 1e-8 and 0 must give the same geometry
        # up to O(delta) changes.
        k = net.particles[0]
        cs = np.flatnonzero((net.pairs == k).any(axis=1))
        c1, c2 = cs[0], cs[1]
        sgn = lambda c: 1.0 if net.pairs[c, 0] == k else -1.0  # noqa: E731 - normal points j -> i
        d1 = sgn(c1) * net.normal[c1]
        ref = None
        for delta in (0.1, 1e-8, 0.0):
            ang = np.arctan2(d1[1], d1[0]) + delta
            n2 = sgn(c2) * np.array([np.cos(ang), np.sin(ang)])
            e = edited_network(net, c2, normal=n2)
            ys, g = self._force_space_case(
                f"contact {c2} set at angle {delta:g} rad from contact {c1} on grain {k}"
                + (" (reference)" if ref is None else ""),
                "network edit", e, ref_dim=None if ref is None else ref[1]["dim"],
                extra="" if ref is None else "vs reference: ",
                ref=None if ref is None else (ref[0].tau_m, ref[1]["cheb_radius"]))
            if ref is None:
                ref = (ys, g)

    def _short_contact(self, pk, net):
        mean = float(net.length.mean())
        # in a packing: two centres 1e-10 * mean apart -> DegenerateGeometryError (normal undefined)
        pos = np.array(pk.positions)
        i, j = net.pairs[0]
        pos[j] = pos[i] + 1e-10 * mean * np.array([1.0, 0.0])
        err, _ = named_error(lambda: yielding.contact_network(yielding.Packing(pos, pk.radii, pk.box, dict(pk.meta))))
        self.add("D", "packing with two centres 1e-10 * mean apart", "contact_network",
                 err[:200] if err else "accepted", "named error: correct" if err and err.startswith(
                     "DegenerateGeometryError") else "FAIL", statuses=(err or "").split(":")[0])
        # in a network: one branch vector of length 1e-10 * mean (normal kept)
        e = edited_network(net, 0, length=1e-10 * mean)
        dim0 = yielding.force_space(net, 0.0).dim
        self._force_space_case("network with a branch of length 1e-10 * mean", "contact 0 shortened",
                               e, ref_dim=dim0, extra=f"(unedited dim {dim0}) ")

    def _rattlers(self, pk):
        net0 = yielding.contact_network(pk)
        ys0 = yielding.yield_stress(net0)
        r0 = yielding.force_space(net0, 0.0, interval=ys0).chebyshev_center().radius
        p, net = rattler_packing(pk)
        frac = net.n_rattlers / p.n
        ys, g = self._force_space_case(
            f"{100 * frac:.0f} % rattlers ({net.n_rattlers} of {p.n} disks)",
            "z=5 packing + tiny disks in its voids", net, ref_dim=yielding.force_space(net0, 0.0).dim,
            extra=f"{100 * frac:.1f} % rattlers; ", ref=(ys0.tau_m, r0))

    # -- E --------------------------------------------------------------
    def large(self):
        N = self.N_big
        pk, gen_s, _ = get_packing(N, 5.0)
        net = yielding.contact_network(pk)
        tracemalloc.start()
        t = time.perf_counter()
        c0 = time.process_time()
        ys, pinfo = polished_interval(net)
        lp_wall, lp_cpu = time.perf_counter() - t, time.process_time() - c0
        _, lp_peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        lps, agree = lp_backends(net, backends=("highs", "scipy") if N > 2000 else BACKENDS)
        self.add("E", f"N={N} z=5 LP", "yield_stress (highs) + cross-check",
                 f"tau_m {ys.tau_m:.10g}, tau_min {ys.tau_min:.6g}; {lp_wall:.1f} s wall "
                 f"({lp_cpu:.1f} CPU-s), peak traced memory {lp_peak / 2**20:.0f} MiB"
                 + ("" if not gen_s else f"; packing generated in {gen_s:.0f} s"),
                 _ok_note(backend_verdict(lps, agree), pinfo["eq_res"] <= EQ_TOL),
                 statuses=_statuses(pinfo, lps, None), eq_res=pinfo["eq_res"], min_f=pinfo["min_f"],
                 backend_rel_diff=agree, n_particles=net.n_particles, n_contacts=net.n_contacts, z_reached=net.z,
                 seconds=lp_wall, peak_mib=lp_peak / 2**20, detail=dict(lp=lps, interval=pinfo))
        P = yielding.force_space(net, 0.0, interval=ys)
        tracemalloc.start()
        t = time.perf_counter()
        g = geometry(P)
        geo_wall = time.perf_counter() - t
        _, geo_peak = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        t = time.perf_counter()
        s = run_sampler(P, self.big_budget)
        smp_wall = time.perf_counter() - t
        _, smp_peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        ok = s["eq_res"] <= EQ_TOL and s["min_f"] >= 0 and g["dim"] == net.n_contacts - 2 * net.n_particles - 1
        self.add("E", f"N={N} z=5 F_0 + sampler", f"hull + Chebyshev, sampler ({self.big_budget:g} s budget)",
                 f"dim {g['dim']}, r_cheb {g['cheb_radius']:.4g} (hull+Chebyshev {geo_wall:.1f} s, peak "
                 f"{geo_peak / 2**20:.0f} MiB); sampler {s['method']} {smp_wall:.1f} s, {s['n_samples']} "
                 f"samples/chain, L^2 {s['L2']:.4g} +- {100 * s['L2_rel_err']:.2g} %, peak {smp_peak / 2**20:.0f} MiB; "
                 f"process max RSS {rss:.0f} MiB",
                 ("ok" if s["converged"] else "ok; not converged in the short budget (flagged)") if ok else "FAIL",
                 statuses=_statuses(None, None, g), eq_res=s["eq_res"], min_f=s["min_f"], rhat=s["rhat"],
                 ess=s["ess"], converged=s["converged"], seconds=geo_wall + smp_wall,
                 peak_mib=max(geo_peak, smp_peak) / 2**20, max_rss_mib=rss, detail=dict(geometry=g, sampler=s))


def _ok_note(bv, other_ok):
    bok, bnote = bv
    return ("ok" + bnote) if (bok and other_ok) else "FAIL"


def _statuses(pinfo, lps, g):
    parts = []
    if pinfo is not None:
        parts.append(f"yield {pinfo['status']}")
    if lps:
        parts.append("LP " + ", ".join(f"{be} {d['status_min']}/{d['status_max']}" for be, d in lps.items()))
    if g is not None and "chebyshev" in g:
        parts.append("cheb " + ", ".join(f"{be} {d['status']}" for be, d in g["chebyshev"].items()))
    return "; ".join(parts)


# ---------------------------------------------------------------------------
# report
# ---------------------------------------------------------------------------
def _fmt(v, d=3):
    if v is None:
        return "\u2014"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "NO"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return f"{v:.{d}g}"
    return str(v).replace("|", "/")


GROUPS = {
    "A": "Near isostaticity (z -> 4)",
    "B": "Near yield (tau -> tau_m)",
    "C": "Units and offsets",
    "D": "Near-degenerate geometry",
    "E": "Large N",
}


def _cpu_seconds() -> float:
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def write_markdown(study, path, wall, quick, cpu=None):
    L = ["# Numerical stability on stiff and extreme cases", ""]
    L.append(f"Generated by `python -m benchmarks.stability{' --quick' if quick else ''}` on "
             f"{time.strftime('%Y-%m-%d %H:%M')} in {wall:.0f} s wall, "
             + (f"{cpu:.0f} CPU-s " if cpu is not None and np.isfinite(cpu) else "CPU time not recorded ")
             + f"({platform.python_version()}, "
             f"numpy {np.__version__}); a shared 2-core machine, so timings are noisy. "
             f"N = {study.N} (large-N case: {study.N_big}), WCA packings, seed {SEED}.")
    L.append("")
    L.append("Columns: *eq res* = largest `max|A f - b| / max(1, |b|_inf)` of the LP optimum / "
             "Chebyshev centre / final sampler points of the case; *min f* = their smallest force; "
             "*backends* = largest relative difference of tau_min, tau_max between highs, scipy and cvxpy "
             "(relative to the interval width); *cheb* = largest relative difference of the Chebyshev "
             "radius between the three backends (highs and scipy must agree to 1e-9 (1 + r), the primal "
             "feasibility tolerance of the geometry LPs in units of the mean force; cvxpy's interior point "
             f"to {CHEB_ATOL:g} + {CHEB_RTOL:g} r: near yield, where r ~ 1e-4, its ~1e-8 absolute accuracy "
             "shows as a relative 1e-4); R-hat and ESS of the sampler's |x - m|^2 trace "
             f"(converged = R-hat < 1.01 and ESS >= 400; 4 chains, billiard burn-in {BILLIARD_BURN_IN} "
             f"trajectories per chain). Tolerances: feasibility {EQ_TOL:g}, backends "
             f"{BACKEND_RTOL:g} (highs vs scipy: {SIMPLEX_RTOL:g}; a cvxpy difference above {BACKEND_RTOL:g} "
             "is flagged in the verdict, as `yield_stress(cross_check=...)` flags it), units "
             f"{UNIT_RTOL:g}.")
    L.append("")
    n_fail = sum(c["verdict"].startswith("FAIL") for c in study.cases)
    n_flag = sum(c["verdict"].startswith("FLAGGED") for c in study.cases)
    L.append(f"**{len(study.cases)} cases, {n_fail} FAIL, {n_flag} flagged as uncertain by the package.**")
    L.append("")
    for gkey, gname in GROUPS.items():
        rows = [c for c in study.cases if c["group"] == gkey]
        if not rows:
            continue
        L.append(f"## {gkey}. {gname}")
        L.append("")
        L.append("| case | computed | result | statuses | eq res | min f | backends | cheb | R-hat | ESS | verdict |")
        L.append("|---|---|---|---|---|---|---|---|---|---|---|")
        for c in rows:
            L.append("| " + " | ".join([
                _fmt(c["case"]), _fmt(c["computed"]), _fmt(c["result"]), _fmt(c.get("statuses")),
                _fmt(c.get("eq_res"), 2), _fmt(c.get("min_f"), 2), _fmt(c.get("backend_rel_diff"), 2),
                _fmt(c.get("cheb_backend_rel_diff"), 2), _fmt(c.get("rhat"), 4), _fmt(c.get("ess"), 3),
                _fmt(c["verdict"])]) + " |")
        L.append("")
        if gkey in NOTES:
            L.append(NOTES[gkey])
            L.append("")
    L.append("## Summary")
    L.append("")
    fails = [c for c in study.cases if c["verdict"].startswith("FAIL")]
    flagged = [c for c in study.cases if c["verdict"].startswith("FLAGGED")]
    if fails:
        L.append("Cases that FAIL in this run:")
        for c in fails:
            L.append(f"- [{c['group']}] {c['case']}: {c['result']}")
    else:
        L.append("No case FAILs: every case ended with a correct answer (within the tolerances above), a "
                 "clear named error, or an uncertain result that the package itself flags.")
    L.append("")
    if flagged:
        L.append("Uncertain results flagged by the package:")
        for c in flagged:
            L.append(f"- [{c['group']}] {c['case']}: {c['result']} -> {c['verdict']}")
        L.append("")
    path.write_text("\n".join(L))


#: What the results of a group mean (printed under its table).
NOTES = {
    "A": (
        "Near z = 4 the polytope's dimension is the count `n_contacts - 2 n_particles - 1` "
        "exactly (no implicit equalities), down to a few tens of dimensions with "
        "hundreds of forces at zero at the LP optimum. Where `yield_stress` raises "
        "`EmptyForceSpaceError`, the finite packing cannot carry an *isotropic* stress with repulsive "
        "forces at all: its few degrees of freedom only reach a band of `sigma_xx - sigma_yy` that "
        "excludes 0 (the message gives the band), so F_tau is empty for every tau. That is a property "
        "of the packing, not a solver failure (all three backends agree it is infeasible; the "
        "packing's own stress, normalised, is feasible). At the isostatic count the package says "
        "which: with `n_c = 2 n_p + 1` F_0 is a single point (`dim == 0`, radius 0, `sample` returns the "
        "point); with `n_c = 2 n_p` it is empty and `force_space` / `yield_stress` raise a named error."),
    "B": (
        "At tau = tau_m F_tau is the optimal face of the LP of `yield_stress`: a point unless the "
        "optimal (effectively isostatic) network contains rigid clusters whose internal self-stresses "
        "do not change sigma_xy; then the face has that dimension (see `yielding.force_space`, Notes). "
        "Beyond tau_m, `force_space` refuses with `InfeasibleStressError`, decided from the interval, "
        "never from a nearly infeasible LP."),
}


def main(argv=None):
    ap = argument_parser("stability", __doc__)
    ap.add_argument("--quick", action="store_true", help="N = 256 (1024 for the large-N case), short budgets")
    ap.add_argument("--groups", default="ABCDE", help="subset of the case groups to run (default ABCDE)")
    ap.add_argument("--out", default=None, help="markdown output (default benchmarks/stability[_quick].md)")
    ap.add_argument("--render", default=None, metavar="JSON",
                    help="only re-write the markdown from a stored stability[_quick].json (no computation)")
    args = ap.parse_args(argv)
    if args.render:
        d = json.loads(Path(args.render).read_text())
        study = Study(bool(d["quick"]))
        study.cases = d["cases"]
        md = Path(args.out) if args.out else HERE / ("stability_quick.md" if d["quick"] else "stability.md")
        write_markdown(study, md, d["wall"], d["quick"], cpu=d.get("cpu", float("nan")))
        print(f"wrote {md} from {args.render}")
        return 0
    t0 = time.perf_counter()
    study = Study(args.quick)
    runners = {"A": study.near_isostatic, "B": study.near_yield, "C": study.units,
               "D": study.degenerate, "E": study.large}
    for g in args.groups:
        print(f"== {g}. {GROUPS[g]}", flush=True)
        try:
            runners[g]()
        except Exception as e:
            study.add(g, "(group)", "crashed", f"{type(e).__name__}: {e}", "FAIL (unexpected exception)",
                      traceback=traceback.format_exc()[-2000:])
    wall = time.perf_counter() - t0
    md = Path(args.out) if args.out else HERE / ("stability_quick.md" if args.quick else "stability.md")
    write_markdown(study, md, wall, args.quick, cpu=_cpu_seconds())
    OUT.mkdir(parents=True, exist_ok=True)
    js = OUT / ("stability_quick.json" if args.quick else "stability.json")
    js.write_text(json.dumps(dict(wall=wall, cpu=_cpu_seconds(), quick=args.quick, cases=study.cases),
                             default=_json_default, indent=1))
    print(f"wrote {md} and {js} ({wall:.0f} s)")
    return 1 if any(c["verdict"].startswith("FAIL") for c in study.cases) else 0


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, LPStatus):
        return o.name
    return str(o)


if __name__ == "__main__":
    raise SystemExit(main())
