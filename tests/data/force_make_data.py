"""Regenerate the stored packings of tests/test_force_space.py and tests/test_yield_stress.py.

Run once from the repository root (``python tests/data/force_make_data.py``);
the tests only read the files written here and recompute everything from the
stored geometry. The generator is not guaranteed to give the same packing on
another machine or version, which is why the packings themselves are stored.

Files
-----
force_packing_N{N}_z{z}_seed{s}.npz
    Packings used by the generic tests (dimension counts, md forces, scale
    invariance, backend agreement).
force_empty_N256.npz
    A packing near z = 4 whose force space F is empty (no repulsive network
    carries sigma_xx = sigma_yy): EmptyForceSpaceError.
tau_m_N128_z4.50.npz, tau_m_N128_z4.50.json
    Regression: the packing and its interval [tau_min, tau_max] as computed
    (HiGHS, cross-checked with scipy and cvxpy) when the file was written.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import yielding
from yielding.errors import EmptyForceSpaceError

HERE = Path(__file__).parent
CASES = [(256, 4.25, 1), (256, 6.0, 1), (128, 4.5, 2)]


def main():
    for N, z, seed in CASES:
        p = yielding.generate_packing(N, z=z, rng=seed)
        yielding.write_packing(HERE / f"force_packing_N{N}_z{z:.2f}_seed{seed}.npz", p)
    for seed in range(100, 200):
        p = yielding.generate_packing(256, z=4.15, rng=seed)
        try:
            yielding.yield_stress(yielding.contact_network(p))
        except EmptyForceSpaceError as e:
            yielding.write_packing(HERE / "force_empty_N256.npz", p)
            print("empty F at seed", seed, ":", e)
            break
    p = yielding.generate_packing(128, z=4.5, rng=7)
    yielding.write_packing(HERE / "tau_m_N128_z4.50.npz", p)
    net = yielding.contact_network(yielding.load_packing(HERE / "tau_m_N128_z4.50.npz"))
    ys = yielding.yield_stress(net, cross_check=("scipy", "cvxpy"))
    ref = dict(packing="tau_m_N128_z4.50.npz", generated_with="yielding.generate_packing(128, z=4.5, rng=7)",
               n_particles=net.n_particles, n_contacts=net.n_contacts, z=net.z,
               tau_min=ys.tau_min, tau_max=ys.tau_max, n_eff_max=ys.n_eff_max,
               backend=ys.backend, cross_check=[list(c) for c in ys.cross_check])
    (HERE / "tau_m_N128_z4.50.json").write_text(json.dumps(ref, indent=1) + "\n")
    print(ref)


if __name__ == "__main__":
    main()
