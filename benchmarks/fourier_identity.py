"""The stress identity of the length-weighted Fourier moments, and what separates the plain a_1 from 2 tau.

    OMP_NUM_THREADS=1 python -m benchmarks.fourier_identity CACHE_DIR [--seed 0] [--out FILE.csv]

Reads the Fig. 3 ensembles (observable ``fbar``) that a build of
``python -m paper_figs`` stored in its cache directory (``figures/.cache`` or
``--out DIR``'s ``.cache``), whatever source hash keyed them, with their
packings, and prints one row per ensemble (the final, continued pass):

- ``a1_over_2tau``: the plain per-contact regression (:func:`analysis.fourier_coefficients`,
  the ``ef_fourier`` table of Fig. 3, recomputed here as a check);
- ``identity_mean``, ``identity_states``: ``a1_w - 2 tau`` of the length-weighted
  moment on the mean forces, and the largest ``|a1_w - 2 tau|`` over the chains' final
  states (sampled force networks): rounding and the solver's tolerance only;
- ``fabric``, ``corr`` (over 2 tau): the two exact parts of ``a_1 - 2 tau``
  (:func:`analysis.stress_fourier_identity`); ``sum_check``: ``1 + fabric - corr - a1/(2 tau)``;
- ``corr_cov``: the part of ``corr`` (over 2 tau) that the within-bin force-length covariance
  gives (16 angle bins, :func:`analysis.force_length_covariance`), the rest being the mean
  branch length's angle dependence;
- ``rho_fl``: the contact-weighted mean of the bins' force-length correlation coefficients.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def ensembles(cache_dir: Path, seed: int | None):
    """``(inputs, payload, packing payload)`` of every final fbar ensemble in ``cache_dir``."""
    from paper_figs.run.cache import decode

    packs, found = {}, []
    for f in sorted(cache_dir.glob("*.sfn")):
        payload, inputs = decode(f.read_bytes())
        if inputs.get("kind") == "packing":
            packs.setdefault((inputs["N"], inputs["seed"], inputs["z"]), []).append(payload)
        elif (inputs.get("kind") == "sample" and "fbar" in f.name.split(".")[1].split("+")
              and inputs.get("stage") is None and (seed is None or inputs["packing"]["seed"] == seed)):
            found.append((inputs, payload))
    for inputs, payload in found:
        p = inputs["packing"]
        n_c = np.asarray(payload["result.mean"]).size
        match = [q for q in packs.get((p["N"], p["seed"], p["z"]), []) if int(q["n_contacts"]) == n_c]
        if match:
            yield inputs, payload, match[0]


def row(inputs, payload, pk) -> dict:
    """The measured quantities of one ensemble (see the module docstring)."""
    from analysis import fourier_coefficients, force_length_covariance, stress_fourier_identity
    from paper_figs.run.codecs import decode_sample, network_from_payload

    net, res = network_from_payload(pk), decode_sample(payload)
    tau = float(inputs["tau"])
    s = stress_fourier_identity(res, net, tau=tau).iloc[0]
    states = np.asarray(res.state.x) if res.state is not None else np.zeros((0, net.n_contacts))
    st = stress_fourier_identity(states.reshape(-1, net.n_contacts), net, tau=tau) if states.size else None
    plain = fourier_coefficients(res, net, kmax=2, tau=tau).iloc[0]
    cov = force_length_covariance(res, net, 16)
    w = cov["n_contacts"] / cov["n_contacts"].sum()
    corr_cov = 2 * float(np.sum(w * cov["cov_fl"] * np.sin(2 * cov["phi"])))
    t2 = 2 * tau
    return dict(N=int(inputs["packing"]["N"]), z=float(inputs["packing"]["z"]), seed=int(inputs["packing"]["seed"]),
                tau=tau, n_contacts=int(net.n_contacts), a1_over_2tau=plain["a1"] / t2,
                a1_recomputed_diff=float(s["a1"] - plain["a1"]),
                identity_mean=float(s["a1_w_residual"]),
                identity_states=float(np.abs(st["a1_w_residual"]).max()) if st is not None else np.nan,
                n_states=0 if st is None else len(st), fabric=s["a1_fabric"] / t2, corr=s["a1_corr"] / t2,
                sum_check=1 + (s["a1_fabric"] - s["a1_corr"]) / t2 - plain["a1"] / t2,
                corr_cov=corr_cov / t2, rho_fl=float(np.nansum(w * cov["corr_fl"])),
                a0=float(s["a0"]), a0_corr=float(s["a0_corr"]), a0_fabric=float(s["a0_fabric"]))


def main(argv=None) -> int:
    import pandas as pd

    from paper_figs.report import markdown_table

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cache", type=Path, help="a build's cache directory (e.g. figures/.cache)")
    ap.add_argument("--seed", type=int, default=None, help="only the packing of this seed")
    ap.add_argument("--out", type=Path, default=None, help="CSV of the rows")
    a = ap.parse_args(argv)
    if not a.cache.is_dir():
        raise SystemExit(f"{a.cache} is not a directory")
    rows = [row(i, p, pk) for i, p, pk in ensembles(a.cache, a.seed) if float(i["tau"]) > 0]
    if not rows:
        raise SystemExit(f"no fbar ensemble at tau > 0 with its packing in {a.cache}")
    # the same ensemble stored twice (two source hashes of one build directory): one row
    df = pd.DataFrame(rows).drop_duplicates(["N", "z", "seed", "tau"]).sort_values(["N", "z", "seed", "tau"])
    print(markdown_table(df, digits=4))
    if a.out:
        df.to_csv(a.out, index=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
