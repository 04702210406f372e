"""Frictional DEM packings from LAMMPS: z(mu), mobilisation, tau_m(mu) on their own networks.

    OMP_NUM_THREADS=1 nice -n 10 python -m benchmarks.dem [--N 256 1024] [--mu 0.001 0.01 ...]

Generates (or reads from ``benchmarks/out/cache/dem/``) one packing per (N, mu, seed) with
:func:`yielding.dem.dem_packing` at the target pressure, and reports per packing: the reached
pressure and phi, z and the rattlers, the fraction of fully mobilised contacts at three
thresholds, the generalised isostatic excess ``2 N_c - N_m - (3 N' + 1)``, the residuals of the
DEM network in its own force space against their bounds, the DEM's own ``t = q/p`` against the
largest ``t`` along its direction, ``tau_m(mu)`` by ``frictional_yield_stress`` with the yield
vertex's counts, and the wall times. Writes ``benchmarks/dem.md`` (``--out``). With
``--typicality SECONDS`` it also samples each packing's own force space at its own stress
tensor and tests the DEM network's typicality (table ``<table>-typicality``), and with more
than one seed summarises per (N, mu): mean and sd over the packings (``<table>-summary``).
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import numpy as np

from polytope import sample
from yielding.dem import DEMSettings, dem_packing
from yielding.errors import EmptyForceSpaceError
from yielding.friction import frictional_yield_stress

from .common import CACHE

MUS = (0.001, 0.01, 0.1, 0.3, 1.0, 10.0)
EPS = (1e-6, 1e-3, 1e-2)


STATS = ("var_fn", "mobilisation", "near_cap", "chi2_fn", "chi2_mob", "dist2", "dist_along")


def _control(space, res, fn_edges, mob_edges, seed: int) -> str:
    """The typicality test of an independent member of the same ensemble (one draw, after the
    sampler's burn-in, from a chain of its own): how many tests a flat-ensemble network passes."""
    import warnings

    from analysis.friction import network_typicality
    from polytope.errors import ConvergenceWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)     # one draw; its estimates are not used
        other = sample(space.P, chains=1, n_steps=2000, max_keep=4, rng=seed + 1000)
    typ = network_typicality(space, res, np.asarray(other.samples)[0, -1], fn_edges, mob_edges)
    return f"{int(np.nansum(typ['typical']))}/{int(typ['typical'].notna().sum())}" if res.converged else "no verdict"


def typicality(dem, seconds: float, seed: int, control: bool = False) -> dict:
    """The DEM network against the flat ensemble of its own force space at its own stress tensor
    (:meth:`yielding.DEMPacking.own_stress_space`): the sampler's verdict, L, and per statistic of
    :func:`analysis.friction.network_typicality` the DEM's value, the ensemble's mean, the DEM's
    percentile and whether it is typical at level 0.01."""
    from analysis.friction import friction_summary, network_typicality

    space, x = dem.own_stress_space()
    t0 = time.perf_counter()
    res = sample(space.P, time_budget=seconds, max_keep=250, rng=seed)
    summ = friction_summary(space, res)
    fe, me = np.linspace(0.0, 4.0, 31), np.linspace(0.0, 1.0, 21)
    typ = network_typicality(space, res, x, fe, me).set_index("statistic")
    row = {"N": dem.packing.n, "mu": dem.mu, "seed": seed, "z": dem.z, "m(1e-6)": float(dem.mobilised().mean()),
           "t_dem": space.tau, "dim": space.P.dim, "L": summ["L"], "L_se": summ["L_stderr"],
           "converged": bool(res.converged), "rhat": float(res.rhat), "ess": float(res.ess),
           "n_kept": int(summ["n_kept"]) * int(res.chains), "sample_s": time.perf_counter() - t0}
    for st in STATS:
        row[f"{st}_dem"], row[f"{st}_ens"] = float(typ.loc[st, "network"]), float(typ.loc[st, "ens_mean"])
        row[f"{st}_pct"] = float(typ.loc[st, "pct"])
    row["typical"] = (f"{int(np.nansum(typ['typical']))}/{int(typ['typical'].notna().sum())}"
                      if res.converged else "no verdict")
    row["atypical_in"] = " ".join(st for st in STATS if typ.loc[st, "typical"] == 0.0) or "-"
    if control:
        row["control_typical"] = _control(space, res, fe, me, seed)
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
    t_dem, t_lo, t_hi = d.own_stress_range()
    t1 = time.perf_counter()
    ys = _tau_m(net, mu)
    lp = time.perf_counter() - t1
    row = {"N": N, "mu": mu, "seed": seed, "p": m["pressure"], "phi": m["phi"], "z": d.z, "N'": net.n_particles,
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


def summary(rows, typical) -> list:
    """Per (N, mu): the packings' z, mobilised fraction, t_dem and t_max (mean and sd), and how
    many typicality tests the DEM networks passed (of those with a verdict)."""
    out = []
    for key in dict.fromkeys((r["N"], r["mu"]) for r in rows):
        rs = [r for r in rows if (r["N"], r["mu"]) == key]
        row = {"N": key[0], "mu": key[1], "packings": len(rs)}
        for c in ("z", "m(0.001)", "t_dem", "t_max(theta)", "tau_m"):
            v = np.array([r[c] for r in rs], dtype=float)
            row[c], row[f"{c}_sd"] = float(np.nanmean(v)) if np.isfinite(v).any() else float("nan"), (
                float(np.nanstd(v, ddof=1)) if np.isfinite(v).sum() > 1 else float("nan"))
        ts = [t for t in typical if (t["N"], t["mu"]) == key]
        if ts:
            done = [t["typical"].split("/") for t in ts if t["typical"] != "no verdict"]
            row["converged"] = f"{sum(t['converged'] for t in ts)}/{len(ts)}"
            row["typical_tests"] = f"{sum(int(a) for a, _ in done)}/{sum(int(b) for _, b in done)}"
            row["atypical_in"] = "; ".join(t["atypical_in"] for t in ts)
        out.append(row)
    return out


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
    ap.add_argument("--seed", type=int, nargs="+", default=[1], help="one packing per seed, N and mu")
    ap.add_argument("--pressure", type=float, default=1e-4)
    ap.add_argument("--drag", type=float, default=DEMSettings().drag, help="the global drag (DEMSettings.drag)")
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "dem.md")
    ap.add_argument("--table", default="main", help="which table of --out this run replaces")
    ap.add_argument("--typicality", type=float, default=0.0, metavar="SECONDS",
                    help="also sample each packing's own force space for SECONDS (table <table>-typicality)")
    ap.add_argument("--control", action="store_true",
                    help="with --typicality: also test an independent member of each ensemble (the null case)")
    a = ap.parse_args(argv)
    rows, typical = [], []
    command = "OMP_NUM_THREADS=1 nice -n 10 python -m benchmarks.dem " + shlex.join(
        sys.argv[1:] if argv is None else argv)
    for N in a.N:
        for mu in a.mu:
            for seed in a.seed:
                settings = DEMSettings(drag=a.drag)
                rows.append(measure(N, mu, seed, a.pressure, CACHE / "dem", settings))
                print(" ".join(f"{k}={_fmt(v)}" for k, v in rows[-1].items()), flush=True)
                if a.typicality > 0:
                    d = dem_packing(N, mu, pressure=a.pressure, rng=seed, cache_dir=CACHE / "dem", settings=settings)
                    typical.append(typicality(d, a.typicality, seed, a.control))
                    print(" ".join(f"{k}={_fmt(v)}" for k, v in typical[-1].items()), flush=True)
    write_report(rows, command, a.out, a.table)
    if typical:
        write_report(typical, command, a.out, a.table + "-typicality")
    if len(a.seed) > 1:
        write_report(summary(rows, typical), command, a.out, a.table + "-summary")


if __name__ == "__main__":
    main()
