"""Measured facts behind the physics notes of :mod:`yielding` (small packings only).

The docstrings of ``yielding`` state the theory and conventions; the numbers
that illustrate them on real packings are measured here and recorded in
``benchmarks/physics.md``. The packings are the stored ones of the tests
(``tests/data/force_packing_*.npz``, WCA, N = 128 and 256) plus two N = 64
packings of the shared cache, so the study runs in seconds.

Run::

    OMP_NUM_THREADS=1 python -m benchmarks.physics
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from benchmarks import common
from yielding import contact_network, force_space, force_space_free_shear, load_packing, yield_stress
from yielding.interval_lp import polish_vertex, solve_end

DATA = Path(__file__).resolve().parent.parent / "tests" / "data"
STORED = ("force_packing_N128_z4.50_seed2", "force_packing_N256_z4.25_seed1",
          "force_packing_N256_z6.00_seed1")


def cases():
    """(label, ContactNetwork) of the stored test packings and two generated N = 64 ones."""
    for name in STORED:
        yield name.replace("force_packing_", ""), contact_network(load_packing(DATA / f"{name}.npz"))
    for z, seed in ((5.0, 1), (6.0, 1)):
        yield f"N64_z{z:.2f}_seed{seed} (generated)", contact_network(common.packing(64, z, seed)[0])


def stress_normalisation(net) -> dict:
    """Mean force at the Chebyshev centre of F_0 and the box-area alternatives."""
    P0 = force_space(net, 0.0)
    f = np.asarray(P0.chebyshev_center().center)
    area = float(np.prod(net.box))
    r_sum = float(net.length.sum())
    return {"mean_f_cheb": f.mean(), "mean_f_box_area": f.mean() * area / r_sum,
            "prefactor_Nc_r_over_A": r_sum / area}


def end_faces(net, ys) -> dict:
    """Dimension of F_tau at both end points of the interval (optimal faces)."""
    return {"dim_at_tau_max": force_space(net, ys.tau_max, interval=ys).dim,
            "dim_at_tau_min": force_space(net, ys.tau_min, interval=ys).dim}


def polish_residuals(net) -> dict:
    """max |A f - b| of the LP vertex at tau_max before and after the polish."""
    F, c_xy = force_space_free_shear(net)
    obj = 2.0 * np.asarray(c_xy)
    r = solve_end(F, obj * obj.size, +1, "highs")     # the LP of yield_stress, before the polish
    x = polish_vertex(F, r.x)
    return {"residual_lp": float(np.abs(F.b - F.A @ r.x).max()),
            "residual_polished": float(np.abs(F.b - F.A @ x).max())}


def main(argv=None) -> None:
    common.argument_parser("physics", __doc__).parse_args(argv)
    rows = []
    for label, net in cases():
        t0 = time.process_time()
        ys = yield_stress(net)
        row = {"packing": label, "z": net.z, "tau_min": ys.tau_min, "tau_max": ys.tau_max,
               "contains_zero": ys.contains_zero,
               "z_backbone_min": ys.z_backbone_min, "z_backbone_max": ys.z_backbone_max,
               "z_vertex_min": ys.z_vertex_min, "z_vertex_max": ys.z_vertex_max}
        row.update(stress_normalisation(net))
        row.update(end_faces(net, ys))
        row.update(polish_residuals(net))
        row["cpu_s"] = time.process_time() - t0
        rows.append(row)
    cols = list(rows[0])
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in rows:
        cells = [f"{v:.4g}" if isinstance(v, float) else str(v) for v in r.values()]
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
