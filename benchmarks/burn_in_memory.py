"""Peak memory of a sampler run whose burn-in is long: the optimal face at tau_m.

At the end point of the tau interval the force space is the optimal face of
the yield-stress LP, of small dimension, which the driver samples with CHR;
its burn-in runs many kept samples, and the samples it keeps for the phase
tail and the pilot fit are decimated beyond a fixed size per chain
(``polytope.sampling.chains.COLLECT_CAP_DOUBLES``). This prints the face, the
burn-in length and the peak resident memory, each in a fresh process, with
the cap and without it (every burn-in sample kept), and their ratio.

Run::

    OMP_NUM_THREADS=1 python -m benchmarks.burn_in_memory --N 256 --z 6 --seed 0 256 6000 --steps 340000
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import time
import warnings

import numpy as np

import yielding
from benchmarks import common
from polytope import sample


def main(argv=None) -> None:
    ap = common.argument_parser("burn_in_memory", __doc__)
    ap.add_argument("--N", type=int, default=256)
    ap.add_argument("--z", type=float, default=6.0)
    ap.add_argument("--seed", type=int, nargs="+", default=[0, 256, 6000],
                    help="seed sequence of the packing (default: that of the z = 6 packing of "
                         "python -m paper_figs --quick --seed 0)")
    ap.add_argument("--steps", type=int, default=340_000, help="kernel steps per chain after burn-in")
    ap.add_argument("--no-cap", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--one", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if not a.one:
        return compare(argv)
    if a.no_cap:
        from polytope.sampling import chains
        chains.COLLECT_CAP_DOUBLES = 1 << 62
    pk = yielding.generate_packing(a.N, z=a.z, rng=np.random.default_rng(a.seed))
    net = yielding.contact_network(pk)
    ys = yielding.yield_stress(net)
    face = yielding.force_space(net, ys.tau_max, interval=ys)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = sample(face, chains=4, n_steps=a.steps, rng=1)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"N = {a.N}, z = {net.z:.3f}: face at tau_m of dim {face.dim} in n = {face.n}; "
          f"method {r.method}, burn-in {r.counters.get('burn_in_steps')} steps per chain, "
          f"{r.n_samples} samples per chain; {time.perf_counter() - t0:.1f} s wall")
    print(f"{'without' if a.no_cap else 'with'} the cap: peak RSS {rss:.0f} MB (before sampling {rss0:.0f} MB); "
          f"all burn-in samples would be about {4 * r.counters.get('burn_in_steps', 0) // max(1, face.dim)}"
          f" x {face.n} doubles")
    print(f"RSS_MB {rss:.1f}")


def compare(argv) -> None:
    """Run the case with and without the cap, each in its own process."""
    argv = list(sys.argv[1:] if argv is None else argv)
    peaks = {}
    for label, extra in (("cap", []), ("no cap", ["--no-cap"])):
        out = subprocess.run([sys.executable, "-m", "benchmarks.burn_in_memory", *argv, "--one", *extra],
                             capture_output=True, text=True, check=True).stdout
        print("\n".join(l for l in out.splitlines() if not l.startswith("RSS_MB")))
        peaks[label] = float(next(l for l in out.splitlines() if l.startswith("RSS_MB")).split()[1])
    print(f"peak RSS without / with the cap: {peaks['no cap'] / peaks['cap']:.2f}")


if __name__ == "__main__":
    main()
