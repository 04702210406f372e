"""Coverage of the two-level intervals on a synthetic population of packings.

For each (K, tau / s) a population x_i = mu + u_i + e_i is drawn many times,
u_i ~ N(0, tau^2) and e_i ~ N(0, s_i^2) with unequal known s_i (s_i drawn
once per replicate from s * U(0.5, 1.5)), and the fraction of replicates
whose interval holds the true value is counted:

* mean, HKSJ: ``mu_w -+ t_{K-1} se_HKSJ``;
* mean, modified HKSJ: the same with ``se = max(se_HKSJ, 1/sqrt(sum w))`` (the package's choice);
* mean, Wald: ``mu_w -+ z / sqrt(sum w)`` (the random-effects textbook bar);
* tau^2, Q-profile.

Nominal coverage is one sigma, 0.6827; the binomial error of a fraction p
over R replicates is sqrt(p (1 - p) / R).

    python benchmarks/two_level_coverage.py [--replicates 4000] [--out FILE]
"""

from __future__ import annotations

import argparse

import numpy as np
import pandas as pd
from scipy.stats import norm
from scipy.stats import t as student

from analysis.two_level import LEVEL, two_level


def replicate(rng, K, ratio, mu=1.0, s=0.1):
    si = s * rng.uniform(0.5, 1.5, K)
    tau = ratio * s
    x = mu + rng.normal(0.0, tau, K) + rng.normal(0.0, si)
    r = two_level(x, si)
    w = 1.0 / (si ** 2 + r.tau2)
    wald = 1.0 / np.sqrt(np.sum(w))
    t = student.ppf(0.5 + LEVEL / 2, K - 1)
    return dict(hksj=abs(r.mean - mu) <= t * r.mean_stderr_hk,
                hksj_mod=r.mean_lo <= mu <= r.mean_hi,        # the package's: max(HK, 1/sqrt(sum w))
                wald=abs(r.mean - mu) <= norm.ppf(0.5 + LEVEL / 2) * wald,
                tau2=r.tau2_lo <= tau ** 2 <= r.tau2_hi)


def table(replicates: int, seed: int = 20261225) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    for K in (2, 3, 4, 8, 16):
        for ratio in (0.0, 0.3, 1.0, 3.0, 10.0):
            hits = pd.DataFrame([replicate(rng, K, ratio) for _ in range(replicates)]).mean()
            rows.append(dict(K=K, tau_over_s=ratio, **hits.to_dict()))
    return pd.DataFrame(rows)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--replicates", type=int, default=4000)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    t = table(a.replicates)
    se = np.sqrt(LEVEL * (1 - LEVEL) / a.replicates)
    text = (f"nominal {LEVEL:.4f}, binomial error {se:.4f} ({a.replicates} replicates)\n\n"
            + t.to_string(index=False, float_format=lambda v: f"{v:.4f}"))
    print(text)
    if a.out:
        open(a.out, "w").write(text + "\n")


if __name__ == "__main__":
    main()
