"""Where sampling CPU lowers the error of a packing mean most: the two-stage design on a build's tables.

For each (z, tau/tau_m) point of a build sampled on K >= 2 packings
(``ensembles.csv``, first replicates, converged), the variance components of
L (:func:`analysis.design.variance_components`: the between-packing tau^2 and
the sampling variance x CPU v) and the packings' own cost before sampling
(``packings.csv``: generation and LPs, c_0) give the sampling time per packing
that minimises the error of the packing mean at fixed cost,
``t* = sqrt(v c_0 / tau^2)`` (:func:`analysis.design.allocation`), set beside
the build's own (K, mean CPU per ensemble) and the error ratio of the
build's design to the optimum at the build's cost.

Each ensemble's ``cpu_s`` includes its hull, rounding and burn-in, so ``v``
is an upper bound of the sampling variance x CPU and ``c_0`` (packing and LPs
only) a lower bound of the cost per packing: both make ``t*`` an
underestimate by the same factor sqrt(cost share of the set-up).

Run from the repository root on a finished build's output directory::

    python -m benchmarks.design figures            # a build's --out directory

Prints a markdown table (and writes ``benchmarks/out/design.csv``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .common import OUT, argument_parser, command_line


def design_table(out_dir: Path):
    """One row per (z, tau/tau_m) with K >= 2 packings: components, t*, and the build's design against it."""
    import pandas as pd
    from analysis.design import allocation, variance_components

    e = pd.read_csv(out_dir / "ensembles.csv")
    pk = pd.read_csv(out_dir / "packings.csv")
    e = e[(e["replicate"] == 0) & e["ok"].astype(bool) & np.isfinite(e["L_stderr"]) & (e["L_stderr"] > 0)].copy()
    e["frac"] = e["tau_over_tau_m"].round(4)
    c0 = (pk["packing_s"] + pk["yield_s"]).groupby(pk["z_target"]).mean()
    rows = []
    for (z, frac), g in e.groupby(["z", "frac"]):
        g = g.drop_duplicates("z_reached")
        if len(g) < 2:
            continue
        vc = variance_components(g["L"], g["L_stderr"], g["cpu_s"])
        K, t = len(g), float(g["cpu_s"].mean())
        d = allocation(vc["tau2"], vc["v"], float(c0[z]), budget=K * (float(c0[z]) + t), compare=[(K, t)])
        opt, own = d.iloc[0], d.iloc[1]
        rows.append(dict(z=z, tau_over_tau_m=frac, K=K, L_mean=float(g["L"].mean()),
                         between_sd=float(np.sqrt(vc["tau2"])), sampling_se=float(np.sqrt(np.mean(g["L_stderr"] ** 2))),
                         c0_s=float(c0[z]), t_build_s=t, t_opt_s=float(opt["t"]), K_opt=int(opt["K"]),
                         sampling_share_build=float(own["sampling_share"]), stderr_ratio_build=float(own["stderr_ratio"])))
    return pd.DataFrame(rows)


def main(argv=None) -> None:
    p = argument_parser("design", __doc__)
    p.add_argument("out_dir", type=Path, help="a build's output directory (ensembles.csv, packings.csv)")
    a = p.parse_args(argv)
    from paper_figs.report import markdown_table

    t = design_table(a.out_dir)
    OUT.mkdir(parents=True, exist_ok=True)
    t.to_csv(OUT / "design.csv", index=False)
    print(f"{command_line('design', argv)}\n")
    print(markdown_table(t, digits=3))


if __name__ == "__main__":
    main()
