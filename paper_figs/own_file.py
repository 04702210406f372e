"""``python -m paper_figs analyse FILE`` (also ``python -m yielding analyse FILE``): one's own packing.

Reads a packing file of any format :func:`yielding.read_packing` knows, builds its contact network
(periodic, or with walls: the grains that overlap a wall are boundary grains, as in
``docs/worked_example.md``), computes the exact yield interval and the optimal face at tau_m by LP,
samples F_tau at the requested fractions of tau_m with the package's default sampler, and writes
tidy tables and a picture:

``yield.csv``       tau_min, tau_m, the dimension of the optimal face at tau_m and its support
``size.csv``        L(tau) with its error, ESS, R-hat and the convergence verdict per tau
``p_f.csv``         P(f) per tau (force bins in units of the mean force, the f ~ 0 weight apart)
``fbar.csv``        fbar(phi) per tau (angle bins centred on the principal axes)
``network.png``     one sampled force network per tau (line width: the force)
``networks_tau<k>.npz``  the sampled networks (:func:`yielding.write_networks`)

Each ensemble samples for ``--budget`` seconds at most and stops once L is known to 1 % with
converged chains (split R-hat < 1.01, bulk ESS >= 400); an ensemble that did not converge is
reported as such, with infinite errors, never as a result.
"""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["main", "analyse", "parse_args"]

#: The default fractions of tau_m sampled.
TAU_FRACTIONS = (0.0, 0.5, 0.9)


def parse_args(argv=None, prog: str = "python -m paper_figs analyse") -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        prog=prog,
        description="One's own packing file: its exact yield stress, L(tau), P(f) and fbar(phi) by "
                    "sampling the force-network ensemble, and a picture of a sampled network.")
    ap.add_argument("file", type=Path, help="packing file (npz, text, LAMMPS dump, extxyz, CSV, x y r, GSD; "
                                             "may be .gz, .bz2, .xz)")
    ap.add_argument("--format", default=None, help="file format, when the suffix does not say it")
    ap.add_argument("--box", type=float, nargs="+", default=None, metavar="L",
                    help="box side(s) Lx [Ly] for files without a box (CSV, x y r)")
    ap.add_argument("--potential", default=None, choices=("wca", "harmonic", "disks"),
                    help="the interaction, when the file does not carry it (disks: touching hard disks)")
    ap.add_argument("--tau-frac", type=float, nargs="+", default=list(TAU_FRACTIONS), metavar="T",
                    help=f"fractions of tau_m to sample, in [0, 1) (default {' '.join(map(str, TAU_FRACTIONS))})")
    ap.add_argument("--budget", type=float, default=60.0, metavar="S",
                    help="seconds of sampling per tau at most (default 60)")
    ap.add_argument("--bins", type=int, default=8, help="angle bins of fbar(phi) and P_phi(f) (default 8)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the sampler (default 0)")
    ap.add_argument("--jobs", type=int, default=1, help="processes for the chains (default 1)")
    ap.add_argument("--out", type=Path, default=Path("analysis_out"), help="output directory (default analysis_out)")
    a = ap.parse_args(argv)
    if a.box is not None and len(a.box) not in (1, 2):
        ap.error(f"--box takes Lx or Lx Ly, got {len(a.box)} numbers")
    if any(not 0.0 <= t < 1.0 for t in a.tau_frac):
        ap.error(f"--tau-frac entries must lie in [0, 1) (tau_m itself is a face, see yield.csv); got {a.tau_frac}")
    if not a.budget > 0:
        ap.error(f"--budget must be > 0 seconds, got {a.budget}")
    if a.bins < 2 or a.bins % 2:
        ap.error(f"--bins must be an even number >= 2 (one bin on each principal axis), got {a.bins}")
    if a.jobs < 1:
        ap.error(f"--jobs must be >= 1, got {a.jobs}")
    return a


def network_of(packing, potential=None):
    """The contact network of a packing: periodic, or with walls (boundary grains) when its file
    declares them."""
    import numpy as np

    import yielding

    per = packing.meta.get("periodic")
    if per is None or all(bool(p) for p in per):
        return yielding.contact_network(packing, potential=potential), "periodic"
    pos, r, box = np.asarray(packing.positions), np.asarray(packing.radii), np.asarray(packing.box)
    pairs = yielding.contact_pairs(pos, r)
    at_wall = ((pos - r[:, None] <= 0) | (pos + r[:, None] >= box)).any(axis=1)
    net = yielding.ContactNetwork.from_contacts(pos, pairs, radii=r, boundary=np.flatnonzero(at_wall))
    return net, f"walls ({int(at_wall.sum())} boundary grains; contacts: touching or overlapping disks)"


def _yield_row(net):
    import pandas as pd

    import yielding
    from yielding.near_yield import face_at_yield

    ys = yielding.yield_stress(net)
    face = face_at_yield(net, interval=ys)
    return ys, pd.DataFrame([dict(tau_min=ys.tau_min, tau_m=ys.tau_max, face_dim=int(face.face.dim),
                                  face_support=int(face.support.sum()), face_resolved=bool(face.resolved),
                                  z=net.z, n_particles=net.n_particles, n_contacts=net.n_contacts,
                                  n_rattlers=net.n_rattlers)])


def _ensemble(net, ys, tau, a):
    """One ensemble of F_tau with the observables of the tables."""
    import analysis
    import yielding
    from polytope import LabelHistogram, LabelMean, sample

    labels = analysis.angle_labels(net.phi, a.bins)
    obs = (LabelHistogram(labels, analysis.force_edges(f_max=4.0, n_bins=40), name="p_phi_f", n_labels=a.bins),
           LabelMean(labels, name="fbar", n_labels=a.bins))
    P = yielding.force_space(net, tau, interval=ys)
    return sample(P, time_budget=a.budget, target_rel_error=0.01, observables=obs, rng=a.seed,
                  keep_samples=True, max_keep=20, jobs=a.jobs)


def analyse(a) -> dict:
    """Run the analysis of :func:`parse_args`' namespace ``a``; returns the tables and paths."""
    import numpy as np
    import pandas as pd

    import analysis
    import yielding

    pk = yielding.read_packing(a.file, format=a.format, box=None if a.box is None else
                               (a.box[0] if len(a.box) == 1 else tuple(a.box)))
    net, kind = network_of(pk, a.potential)
    print(f"{a.file}: {pk.summary()}\nnetwork ({kind}): {net.summary()}")
    ys, yrow = _yield_row(net)
    print(f"tau in [{ys.tau_min:.6g}, {ys.tau_max:.6g}]; optimal face at tau_m: dimension "
          f"{int(yrow.face_dim.iloc[0])}")
    size, pf, fb, nets = [], [], [], []
    a.out.mkdir(parents=True, exist_ok=True)
    for k, frac in enumerate(a.tau_frac):
        tau = frac * ys.tau_max
        res = _ensemble(net, ys, tau, a)
        p = dict(tau=tau, tau_frac=frac)
        size.append(analysis.size_row(res, tau, params=dict(tau_frac=frac)))
        pf.append(analysis.p_f(res, params=p)[0])
        fb.append(analysis.fbar_binned(res, net, params=p))
        nets.append((frac, res.samples[0, -1]))
        yielding.write_networks(a.out / f"networks_tau{k}.npz", net, res.samples)
        r = size[-1].iloc[0]
        print(f"tau/tau_m = {frac:g}: L = {r.L:.5g} +- {r.L_stderr:.2g}, R-hat {r.rhat:.4f}, ESS {r.ess:.0f}, "
              f"{'converged' if r.converged else 'NOT converged'}")
    tables = {"yield": yrow, "size": pd.concat(size, ignore_index=True), "p_f": pd.concat(pf, ignore_index=True),
              "fbar": pd.concat(fb, ignore_index=True)}
    paths = [a.out / f"{name}.csv" for name in tables]
    for (name, t), path in zip(tables.items(), paths):
        t.to_csv(path, index=False)
    paths.append(_picture(net, nets, a.out / "network.png"))
    print("wrote " + ", ".join(str(p) for p in paths))
    return dict(tables=tables, paths=paths, network=net, yield_stress=ys,
                converged=bool(np.all(tables["size"]["converged"])))


def _picture(net, nets, path):
    from matplotlib.figure import Figure

    import analysis

    fig = Figure(figsize=(3.2 * len(nets), 3.7), layout="constrained")
    for k, (frac, f) in enumerate(nets):
        ax = fig.add_subplot(1, len(nets), k + 1)
        analysis.plot_network(net, f, ax)
        ax.set_title(rf"$\tau/\tau_m = {frac:g}$", fontsize=9)
    fig.savefig(path, dpi=120)
    return path


def main(argv=None, prog: str = "python -m paper_figs analyse") -> int:
    """Entry point; returns the exit status (1 when an ensemble did not converge)."""
    from yielding.errors import YieldingError

    a = parse_args(argv, prog)
    try:
        out = analyse(a)
    except (YieldingError, FileNotFoundError) as e:
        raise SystemExit(f"error: {e}") from e
    return 0 if out["converged"] else 1
