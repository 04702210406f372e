"""tau at mu = inf on the friction figure's N = 1024 packings: the shear-ray certificate and the interval.

    OMP_NUM_THREADS=1 python -m benchmarks.friction_inf [--z 6]

For each z: N_c - 3 N', whether a shear ray exists above and below (``shear_ray``) and its time,
then ``frictional_yield_stress(net, inf)`` (HiGHS, CLARABEL where HiGHS fails), its backend and time,
and the residual of the equalities at the polished upper vertex.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import yielding
from paper_figs.run.config import default_config
from paper_figs.run.plan import PackingTask
from yielding.friction import frictional_free_shear, frictional_yield_stress, shear_ray


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--z", type=float, nargs="+", default=[6.0])
    a = ap.parse_args(argv)
    for z in a.z:
        t = PackingTask.of(default_config(), z)
        pk = yielding.generate_packing(t.N, z=t.z, rng=np.random.default_rng(t.rng_seed()), potential=t.potential)
        net = yielding.contact_network(pk)
        t0 = time.perf_counter()
        up, dn = shear_ray(net, +1), shear_ray(net, -1)
        t_ray = time.perf_counter() - t0
        t0 = time.perf_counter()
        fy = frictional_yield_stress(net, np.inf, strict=False)
        t_lp = time.perf_counter() - t0
        res = float("nan")
        if fy.f_n_max is not None:
            F, _ = frictional_free_shear(net, np.inf)
            x = np.r_[fy.f_n_max, np.maximum(fy.f_t_max, 0), np.maximum(-fy.f_t_max, 0)]
            res = float(np.abs(F.A @ x - F.b).max())
        print(f"z = {net.z:.4f}: N_c - 3N' = {net.n_contacts - 3 * net.n_particles}; shear ray above {up.unbounded}, "
              f"below {dn.unbounded} ({t_ray:.1f} s); tau in [{fy.tau_min:.6g}, {fy.tau_max:.6g}] "
              f"({fy.status_min.name}/{fy.status_max.name}, {fy.backend}, {t_lp:.1f} s); residual {res:.2g}")


if __name__ == "__main__":
    main()
