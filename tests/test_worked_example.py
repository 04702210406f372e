"""docs/worked_example.md runs: its code blocks, in order, in one namespace, and
what they compute obeys the invariants it claims."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "worked_example.md"
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def blocks() -> list[str]:
    return BLOCK.findall(DOC.read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def ran(tmp_path_factory):
    """The namespace after running every block (in a temporary working directory)."""
    import os

    cwd = os.getcwd()
    os.chdir(tmp_path_factory.mktemp("worked_example"))
    ns: dict = {"__name__": "worked_example"}
    try:
        for k, code in enumerate(blocks()):
            exec(compile(code, f"{DOC.name} block {k + 1}", "exec"), ns)
        ns["cwd"] = Path.cwd()
    finally:
        os.chdir(cwd)
    return ns


def test_the_document_has_its_code_blocks():
    assert len(blocks()) == 7


def test_the_example_runs_and_its_results_hold(ran):
    net, ys, P, res = ran["net"], ran["ys"], ran["P"], ran["res"]
    at_wall = ran["at_wall"]
    assert not net.periodic and net.n_rattlers == 0
    np.testing.assert_array_equal(net.boundary, np.flatnonzero(at_wall))
    assert ys.tau_min < 0 < ys.tau_max
    # every sampled network is in F_tau: interior grains balance, the stress is the imposed one
    f = res.samples.reshape(-1, net.n_contacts)
    tau = ran["tau"]
    from yielding import stress_tensor

    for x in f[:: max(1, len(f) // 10)]:
        assert x.min() >= -1e-9
        np.testing.assert_allclose(net.net_forces(x)[net.balanced], 0.0, atol=1e-8)
        np.testing.assert_allclose(stress_tensor(net, x), [[0.5, tau / 2], [tau / 2, 0.5]], atol=1e-8)
    # P_phi(f) is normalised per angle bin over every force counted
    d, z = ran["density"], ran["zero"]
    width = (d["f_hi"] - d["f_lo"]) * d["density"]
    total = width.groupby(d["label"]).sum().to_numpy() + z["zero_weight"].to_numpy() \
        + z["overflow_weight"].to_numpy()
    np.testing.assert_allclose(total, 1.0, atol=1e-12)
    # the written networks are the sampled ones
    back = ran["back"]
    np.testing.assert_array_equal(back.forces, f)
    from yielding import read_networks

    npz = read_networks(ran["cwd"] / "networks.npz")
    np.testing.assert_array_equal(npz.forces, f)
    np.testing.assert_array_equal(npz.boundary, net.boundary)


def test_the_arviz_summary(ran):
    pytest.importorskip("arviz")
    if not hasattr(ran["res"], "to_arviz"):
        pytest.skip("SampleResult.to_arviz is not available in this version of polytope")
    summary = ran["summary"]
    assert len(summary) >= 1 and np.all(np.isfinite(summary["r_hat"].to_numpy()))


def test_the_command_line_analyses_the_walled_dump(ran):
    run = ran["run"]
    assert run.returncode in (0, 1), run.stderr            # 1: an ensemble did not converge in 5 s
    out = ran["cwd"] / "walls_out"
    import pandas as pd

    y = pd.read_csv(out / "yield.csv").iloc[0]
    assert y["tau_m"] == pytest.approx(ran["ys"].tau_max, rel=1e-9)      # the walled network of section 2
    size = pd.read_csv(out / "size.csv")
    assert list(size["tau_frac"]) == [0.0, 0.5]
    assert (out / "network.png").stat().st_size > 5_000 and len(pd.read_csv(out / "fbar.csv"))
    assert "walls (" in run.stdout
