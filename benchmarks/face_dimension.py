"""The optimal face at tau_m over packings: its dimension against N and z.

At ``tau_m`` the force space ends on the optimal face G of ``max sigma_xy``
over F (:func:`yielding.near_yield.face_at_yield`, an interior-point solve).
Its dimension k decides how ``L^2(tau)`` approaches ``L_G^2``
(:mod:`paper_figs.fig_yield`): a vertex (k = 0) is the apex of a cone, so
``L`` is linear in ``eps = 1 - tau/tau_m`` below the gap to the next vertex;
a face of dimension k > 0 has oblique neighbouring facets and ``L^2 - L_G^2``
linear in eps. This script measures k on K packings per (N, z), LP only, and
writes its distribution (count of each k, mean, median, range) and, per
packing, k, the number of contacts carrying force on G and the solve time;
at a vertex (up to ``--gap-max-N``) also ``eps_gap``, the largest
``1 - tau/tau_m`` at which F_tau is still the vertex's cone
(:func:`yielding.near_yield.vertex_gap`).

Run from the repository root::

    OMP_NUM_THREADS=1 python -m benchmarks.face_dimension                        # N = 256, 1024, 4096
    OMP_NUM_THREADS=1 python -m benchmarks.face_dimension --N 256 --packings 4   # a short run

Writes ``benchmarks/out/face_dimension.csv`` and prints a markdown table.
"""

from __future__ import annotations

import time

import numpy as np

from .common import OUT, argument_parser, command_line, packing, write_csv

NS = (256, 1024, 4096)
ZS = (4.5, 5.0, 5.5, 6.0)


def face_row(N: int, z: float, seed: int, *, gap: bool = False) -> dict:
    """k, the support and the cost of the optimal face at tau_m of one packing; with ``gap``, at a
    vertex also the gap to the next vertex (:func:`yielding.near_yield.vertex_gap`) and its cost."""
    import warnings

    from yielding import contact_network, yield_stress
    from yielding.near_yield import face_at_yield

    net = contact_network(packing(N, z, seed)[0])
    t0 = time.perf_counter()
    ys = yield_stress(net)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        of = face_at_yield(net, interval=ys)
    row = dict(N=N, z_target=z, seed=seed, z=float(net.z), tau_m=float(ys.tau_max), face_dim=int(of.face.dim),
               n_support=int(np.asarray(of.support).sum()) if np.asarray(of.support).dtype == bool
               else int(np.asarray(of.support).size),
               z_vertex=float(ys.z_vertex_max), n_warnings=len(caught), seconds=time.perf_counter() - t0,
               eps_gap=float("nan"), gap_seconds=float("nan"))
    if gap and row["face_dim"] == 0:
        from yielding.near_yield import vertex_gap

        t1 = time.perf_counter()
        row.update(eps_gap=float(vertex_gap(net, interval=ys).eps_gap), gap_seconds=time.perf_counter() - t1)
    return row


def summary(rows: list) -> list:
    """Per (N, z): K, the count of each k, mean, median and range of k."""
    import pandas as pd

    d = pd.DataFrame(rows)
    out = []
    for (N, z), g in d.groupby(["N", "z_target"]):
        k = g["face_dim"].to_numpy()
        counts = ", ".join(f"{v}: {c}" for v, c in zip(*np.unique(k, return_counts=True)))
        out.append(dict(N=int(N), z=float(z), K=len(k), vertex_fraction=float(np.mean(k == 0)),
                        k_mean=float(k.mean()), k_median=float(np.median(k)), k_min=int(k.min()), k_max=int(k.max()),
                        counts=counts, seconds_per_packing=float(g["seconds"].mean()),
                        eps_gap_median=float(np.nanmedian(g["eps_gap"])) if g["eps_gap"].notna().any() else float("nan"),
                        eps_gap_min=float(g["eps_gap"].min()), eps_gap_max=float(g["eps_gap"].max())))
    return out


def main(argv=None) -> None:
    p = argument_parser("face_dimension", __doc__)
    p.add_argument("--N", type=int, nargs="+", default=list(NS))
    p.add_argument("--z", type=float, nargs="+", default=list(ZS))
    p.add_argument("--packings", type=int, default=8, help="packings per (N, z) (seeds 1 ... K)")
    p.add_argument("--gap-max-N", type=int, default=1024,
                   help="at vertex faces, the gap to the next vertex up to this N (one LP per loaded contact)")
    p.add_argument("--out", default="face_dimension.csv", help="file name under benchmarks/out")
    a = p.parse_args(argv)
    rows = []
    for N in a.N:
        for z in a.z:
            for seed in range(1, a.packings + 1):
                rows.append(face_row(N, z, seed, gap=N <= a.gap_max_N))
                r = rows[-1]
                print(f"N = {N}, z = {z:g}, seed {seed}: k = {r['face_dim']}, {r['seconds']:.1f} s", flush=True)
    write_csv(OUT / a.out, rows)
    import pandas as pd
    from paper_figs.report import markdown_table

    print(f"\n{command_line('face_dimension', argv)}\n")
    print(markdown_table(pd.DataFrame(summary(rows)), digits=3))


if __name__ == "__main__":
    main()
