"""Frictional DEM packings from LAMMPS: z(mu), mobilisation, tau_m(mu) on their own networks.

    OMP_NUM_THREADS=1 nice -n 10 python -m benchmarks.dem [--N 256 1024] [--mu 0.001 0.01 ...]

Generates (or reads from ``benchmarks/out/cache/dem/``) one packing per (N, mu) with
:func:`yielding.dem.dem_packing` at the target pressure, and reports per packing: the reached
pressure and phi, z and the rattlers, the fraction of fully mobilised contacts at three
thresholds, the generalised isostatic excess ``2 N_c - N_m - (3 N' + 1)``, the residuals of the
DEM network in its own force space against their bounds, the DEM's own ``t = q/p`` against the
largest ``t`` along its direction, ``tau_m(mu)`` by ``frictional_yield_stress`` with the yield
vertex's counts, and the wall times. Writes ``benchmarks/dem.md`` (``--out``).
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from polytope import Polytope, sample
from polytope.lp import solve_lp
from yielding.dem import DEMSettings, dem_packing
from yielding.errors import EmptyForceSpaceError
from yielding.friction import frictional_yield_stress

from .common import CACHE

MUS = (0.001, 0.01, 0.1, 0.3, 1.0, 10.0)
EPS = (1e-6, 1e-3, 1e-2)


def _t_range(dem) -> tuple[float, float, float]:
    """The DEM's own t and the least and largest t of its own force space along its direction."""
    F, obj, x, t = dem.own_force_space()
    ends = [solve_lp(sign * obj, A_eq=F.A, b_eq=F.b, lb=0.0, backend="highs") for sign in (+1, -1)]
    lo, hi = (sign * r.fun if r.x is not None else float("nan") for sign, r in zip((+1, -1), ends))
    return t, lo, hi


def _ensemble_statistics(f_n, f_t, mu) -> dict:
    """Per network (last axis: contacts): var(f_n)/<f_n>^2, <|f_t|/(mu f_n)>, the fraction within 1 % of the cap."""
    fbar = f_n.mean(axis=-1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        mob = np.where(f_n > 0, np.abs(f_t) / (mu * f_n), 0.0)
    return {"var_fn": (((f_n - fbar) / fbar) ** 2).mean(axis=-1), "mobilisation": mob.mean(axis=-1),
            "near_cap": (mob >= 0.99).mean(axis=-1)}


def typicality(dem, seconds: float, seed: int) -> dict:
    """The DEM network against the flat ensemble of its own force space at its own stress (t fixed):
    each statistic's ensemble mean and sd, and the DEM's percentile among the sampled networks."""
    F, obj, x, t = dem.own_force_space()
    P = Polytope(sp.vstack([F.A, sp.csr_array(obj[None, :])], format="csr"), np.r_[F.b, t])
    t0 = time.perf_counter()
    res = sample(P, time_budget=seconds, max_keep=250, rng=seed)
    n_c, mu = dem.network.n_contacts, dem.mu
    X = res.samples.reshape(-1, P.n)
    ens = _ensemble_statistics(X[:, :n_c] + X[:, n_c:], mu * (X[:, :n_c] - X[:, n_c:]), mu)
    own = _ensemble_statistics(x[:n_c] + x[n_c:], mu * (x[:n_c] - x[n_c:]), mu)
    row = {"N": dem.packing.n, "mu": mu, "dim": P.dim, "L": res.L, "converged": bool(res.converged),
           "sample_s": time.perf_counter() - t0}
    for k in ens:
        row[f"{k}_dem"] = float(own[k])
        row[f"{k}_ens"] = float(ens[k].mean())
        row[f"{k}_sd"] = float(ens[k].std())
        row[f"{k}_pct"] = float((ens[k] < own[k]).mean())
    centre, half = X.mean(axis=0), 0.5 * res.L ** 2
    d2, d2_ens = float(((x - centre) ** 2).sum()) / half, ((X - centre) ** 2).sum(axis=1) / half
    row.update({"dist2/(L^2/2)": d2, "dist2_ens": float(d2_ens.mean()), "dist2_sd": float(d2_ens.std()),
                "dist2_pct": float((d2_ens < d2).mean())})
    return row


def _tau_m(net, mu):
    """tau_m(mu) at sigma_xx = sigma_yy, or nan when no network of F carries that isotropic normal
    stress (a nearly isostatic network carries only stresses near its own)."""
    try:
        return frictional_yield_stress(net, mu)
    except EmptyForceSpaceError:
        return None


def measure(N: int, mu: float, seed: int, pressure: float, cache: Path, settings) -> dict:
    """One packing's row of the report."""
    t0 = time.perf_counter()
    d = dem_packing(N, mu, pressure=pressure, rng=seed, cache_dir=cache, settings=settings)
    load = time.perf_counter() - t0
    net, m = d.network, d.packing.meta
    res = d.residuals()
    t_dem, t_lo, t_hi = _t_range(d)
    t1 = time.perf_counter()
    ys = _tau_m(net, mu)
    lp = time.perf_counter() - t1
    row = {"N": N, "mu": mu, "p": m["pressure"], "phi": m["phi"], "z": d.z, "N'": net.n_particles,
           "rattlers": net.n_rattlers, "N_c": net.n_contacts}
    for eps in EPS:
        row[f"m({eps:g})"] = float(d.mobilised(eps).mean())
    within = (res.force <= res.force_bound and res.torque <= res.torque_bound and res.coulomb <= res.coulomb_bound
              and res.stress <= res.stress_bound and max(res.lammps_force, res.lammps_torque) <= res.lammps_bound)
    row.update({"excess": d.isostatic_excess(), "bounds": within, "force": res.force, "force_bound": res.force_bound,
                "torque": res.torque, "coulomb": res.coulomb, "stress": res.stress,
                "lammps": max(res.lammps_force, res.lammps_torque), "t_dem": t_dem, "t_min(theta)": t_lo,
                "t_max(theta)": t_hi, "tau_min": ys.tau_min if ys else float("nan"),
                "tau_m": ys.tau_max if ys else float("nan"),
                "vertex_Nc": ys.n_carrying_max if ys else -1, "vertex_Nm": ys.n_mobilised_max if ys else -1,
                "dem_s": m["seconds"], "steps": m["steps"], "cached": load < 0.5 * m["seconds"], "lp_s": lp})
    return row


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(v)
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def write_report(rows, command: str, path: Path, name: str = "main") -> None:
    """The table between the markers named ``name`` of ``path`` (the text around them is kept)."""
    START, END = f"<!-- benchmarks/dem.py: table {name} -->", f"<!-- benchmarks/dem.py: end {name} -->"
    cols = list(rows[0])
    lines = [START, "", f"Command: `{command}`", "",
             "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(_fmt(r[c]) for c in cols) + " |" for r in rows]
    table = "\n".join(lines + ["", END])
    old = path.read_text() if path.exists() else "# Frictional DEM packings (LAMMPS)\n\n"
    head, rest = old.split(START, 1) if START in old else (old + "\n", END)
    tail = rest.split(END, 1)[1] if END in rest else ""
    path.write_text(head + table + tail)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, nargs="+", default=[256])
    ap.add_argument("--mu", type=float, nargs="+", default=list(MUS))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--pressure", type=float, default=1e-4)
    ap.add_argument("--drag", type=float, default=DEMSettings().drag, help="the global drag (DEMSettings.drag)")
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "dem.md")
    ap.add_argument("--table", default="main", help="which table of --out this run replaces")
    ap.add_argument("--typicality", type=float, default=0.0, metavar="SECONDS",
                    help="also sample each packing's own force space for SECONDS (table <table>-typicality)")
    a = ap.parse_args(argv)
    rows, typical = [], []
    command = "OMP_NUM_THREADS=1 nice -n 10 python -m benchmarks.dem " + shlex.join(
        sys.argv[1:] if argv is None else argv)
    for N in a.N:
        for mu in a.mu:
            settings = DEMSettings(drag=a.drag)
            rows.append(measure(N, mu, a.seed, a.pressure, CACHE / "dem", settings))
            print(" ".join(f"{k}={_fmt(v)}" for k, v in rows[-1].items()), flush=True)
            if a.typicality > 0:
                d = dem_packing(N, mu, pressure=a.pressure, rng=a.seed, cache_dir=CACHE / "dem", settings=settings)
                typical.append(typicality(d, a.typicality, a.seed))
                print(" ".join(f"{k}={_fmt(v)}" for k, v in typical[-1].items()), flush=True)
    write_report(rows, command, a.out, a.table)
    if typical:
        write_report(typical, command, a.out, a.table + "-typicality")


if __name__ == "__main__":
    main()
