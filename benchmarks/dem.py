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
    a = ap.parse_args(argv)
    rows = []
    for N in a.N:
        for mu in a.mu:
            rows.append(measure(N, mu, a.seed, a.pressure, CACHE / "dem", DEMSettings(drag=a.drag)))
            print(" ".join(f"{k}={_fmt(v)}" for k, v in rows[-1].items()), flush=True)
    write_report(rows, "OMP_NUM_THREADS=1 nice -n 10 python -m benchmarks.dem " + shlex.join(sys.argv[1:]
                                                                                            if argv is None else argv),
                 a.out, a.table)


if __name__ == "__main__":
    main()
