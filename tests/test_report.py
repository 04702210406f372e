"""Tests of the report (tidy CSVs, the claims table, the environment block), the figure
helpers (P(f) shape, the force-space slice of Fig. 4b, hollow unconverged points)."""

import numpy as np
import pandas as pd
import pytest

from paper_figs import fig2, fig4
from paper_figs.report import (FigureResult, FigureStatus, _verdict, claims_table, environment,
                               markdown_table, write_tables)


# --------------------------------------------------------------------- CSV and markdown

def test_one_tidy_csv_per_table_without_empty_columns(tmp_path):
    a = pd.DataFrame({"x": [1.0, 2.0], "empty": [np.nan, np.nan], "none": [None, None], "y": ["a", None]})
    b = pd.DataFrame({"z": [3]})
    st = FigureStatus("figX", "t", state="built", result=FigureResult(tables={"first": a, "second": b}))
    paths = write_tables(st, tmp_path)
    assert [p.name for p in paths] == ["figX_first.csv", "figX_second.csv"]
    back = pd.read_csv(paths[0])
    assert list(back.columns) == ["x", "y"] and back["x"].tolist() == [1.0, 2.0]
    assert pd.read_csv(paths[1])["z"].tolist() == [3]


def test_markdown_cells_with_a_pipe_do_not_split_the_row():
    t = markdown_table(pd.DataFrame({"c": ["largest |pull| 2"], "d": [1.5]}))
    row = t.splitlines()[2]
    assert row.count(" | ") == 1 and "\\|pull\\|" in row


def test_verdicts():
    assert _verdict(1.02, 0.01, 1.0) == "yes"                 # within 3 sigma
    assert _verdict(0.9, 0.001, 1.0) == "approximately"       # 10 % off, inside the 15 % margin
    assert _verdict(0.7, 0.001, 1.0) == "no"
    assert _verdict(float("nan"), 0.1, 1.0) == "no value"
    assert _verdict(0.5, float("inf"), 1.0) == "no"           # an infinite error proves nothing


def test_environment_names_versions_commit_and_cpus():
    env = environment()
    for k in ("Python", "numpy", "scipy", "highspy", "numba", "git commit", "CPUs"):
        assert env[k], k
    assert env["CPUs"] == str(__import__("os").cpu_count())


def test_claims_table_says_which_figures_were_not_built_and_states_the_bound_both_ways():
    st = [FigureStatus("fig2", "t", state="failed", error="boom"), FigureStatus("fig4", "t", state="failed")]
    c = claims_table(st, N=64)
    assert set(c.columns) == {"claim", "paper", "package", "N", "K", "agree", "basis"}
    bound = c[c["claim"] == "second-order bound"].iloc[0]
    # 2/3 needs fbar smallest on the minor axis; without that condition the optimum is 1/sqrt 2
    assert "0.666667" in bound["package"] and "0.707107" in bound["package"]
    assert set(c.loc[c["claim"] != "second-order bound", "agree"]) == {"no value"}


def test_the_p_f_shape_claim_states_the_figures_own_n_sigma():
    shape = pd.DataFrame([dict(tau=0.0, peaked=True, monotonic=False, f_mode=0.9),
                          dict(tau=0.3, peaked=False, monotonic=True, f_mode=0.1)])
    for n_sigma in (2.0, 3.5):
        st = FigureStatus("fig2", "t", state="built",
                          result=FigureResult(tables={"d_p_f_shape": shape}, extra={"n_sigma": n_sigma}))
        row = claims_table([st], N=64).set_index("claim").loc["total P(f)"]
        assert row["basis"] == f"d_p_f_shape: differences beyond {n_sigma:g} standard errors"
        assert row["agree"] == "yes"


# --------------------------------------------------------------------- P(f) shape

def _density(y, se):
    f = np.arange(len(y)) + 0.5
    return pd.DataFrame({"f": f, "density": y, "density_stderr": se})


def test_p_f_shape_peaked_monotonic_and_unknown():
    peaked = fig2.p_f_shape(_density([0.2, 0.6, 0.4, 0.1], [0.01] * 4))
    assert peaked["peaked"] and not peaked["monotonic"] and peaked["f_mode"] == 1.5
    mono = fig2.p_f_shape(_density([0.9, 0.5, 0.52, 0.1], [0.02] * 4))   # a rise of 1 sigma: still monotonic
    assert not mono["peaked"] and mono["monotonic"]
    unk = fig2.p_f_shape(_density([0.9, 0.5, 0.3, 0.1], [0.02, np.inf, 0.02, 0.02]))
    assert unk["peaked"] is None and unk["monotonic"] is None


# --------------------------------------------------------------------- Fig. 4(b): the slice

@pytest.fixture(scope="module")
def packing64():
    from paper_figs.run.plan import PackingTask
    from paper_figs.run.workers import run_packing_task

    return run_packing_task(PackingTask(64, 5.0, 0))


def test_slice_payload_is_the_yielding_slice_of_the_packing_flattened(packing64):
    """The task's payload holds yielding.force_space_slice of the payload's network, interval and
    vertex, bit for bit, and its table one row per cut (the physics: tests/test_slice.py)."""
    import yielding
    from paper_figs.run.codecs import network_from_payload

    p = fig4.slice_payload(packing64, 7, rng=3)
    assert p["available"] == 1 and p["residual"] < 1e-9
    sl = yielding.force_space_slice(network_from_payload(packing64),
                                    (packing64["tau_min"], packing64["tau_max"]), 7,
                                    vertex=packing64["f_at_tau_max"], rng=3)
    np.testing.assert_array_equal(p["offsets"], sl.offsets)
    np.testing.assert_array_equal(np.c_[p["u"], p["w"]], sl.vertices)
    np.testing.assert_array_equal(p["tau"], sl.tau)
    np.testing.assert_array_equal(p["rms_radius"], sl.rms_radius)
    assert (p["tau_0"], p["tau_m"], p["n_contacts"]) == (sl.tau_0, packing64["tau_max"], packing64["n_contacts"])
    assert p["tau"][-1] == pytest.approx(packing64["tau_max"])
    tab = fig4.slice_table(p)
    assert list(tab["n_vertices"]) == list(np.diff(p["offsets"])) and tab["tau_over_tau_m"].iloc[-1] == pytest.approx(1)


def test_slice_payload_without_a_vertex_is_unavailable(packing64):
    p = fig4.slice_payload(dict(packing64, f_at_tau_max=None), 7, rng=3)
    assert p["available"] == 0 and p["offsets"].tolist() == [0] and fig4.slice_table(p).empty


def test_slice_task_is_keyed_on_its_packing_and_cuts():
    from paper_figs.run.config import tiny_config
    from paper_figs.run.plan import PackingTask

    cfg = tiny_config()
    s = fig4.Settings.preset("tiny")
    (t,) = fig4.own_tasks(cfg, s, None)
    assert t.packing == PackingTask.of(cfg, fig4.slice_z(cfg, s)) and t.packing_key == t.packing.key
    assert t.n_cuts == s.slice_cuts == fig4.SLICE_CUTS
    (t7,) = fig4.own_tasks(cfg, s.replace(slice_cuts="7"), None)
    assert t7.n_cuts == 7 and t7.key != t.key
    assert t.inputs()["kind"] == "force_space_slice"
    assert fig4.SliceTask(t.packing, t.n_cuts + 1, t.seed).key != t.key


# --------------------------------------------------------------------- hollow points

def test_unconverged_points_are_hollow_without_error_bars():
    from matplotlib.figure import Figure

    from analysis.plotting import UNCONVERGED_LABEL, errorbar_converged

    ax = Figure().add_subplot()
    errorbar_converged(ax, [0, 1, 2], [1, 2, 3], [0.1, np.inf, 0.1], [True, True, False], label="L")
    (bars,) = [c for c in ax.containers]          # one errorbar container: the filled points
    assert len(bars[0].get_xdata()) == 1          # only x = 0 is converged with a finite error
    hollow = [ln for ln in ax.lines if ln.get_markerfacecolor() == "white" and len(ln.get_xdata())]
    assert len(hollow) == 1 and list(hollow[0].get_xdata()) == [1, 2]
    assert UNCONVERGED_LABEL in [t.get_text() for t in ax.legend().get_texts()]
    ax2 = Figure().add_subplot()
    errorbar_converged(ax2, [0], [1], [np.inf], [False], label="only")
    assert ax2.containers == [] and "only (not converged)" in [t.get_text() for t in ax2.legend().get_texts()]


def test_claims_of_two_builds_side_by_side(tmp_path, capsys):
    import pandas as pd

    from paper_figs.__main__ import main as entry
    from paper_figs.report import compare_claims

    a = pd.DataFrame(dict(claim=["fbar: a_1", "ellipse law", "only here"], N=256, K=[4, "4", 4],
                          agree=["yes", "yes", "no"], paper="", package="", basis=""))
    b = pd.DataFrame(dict(claim=["fbar: a_1", "ellipse law"], N=1024, K=[4, "2-4"], agree=["no", "yes"],
                          paper="", package="", basis=""))
    t = compare_claims([a, b]).set_index("claim")
    assert list(t.columns) == ["N=256", "N=1024", "same verdict"]
    assert t.loc["fbar: a_1", "N=256"] == "yes (K = 4)" and t.loc["fbar: a_1", "same verdict"] == "no"
    assert t.loc["ellipse law", "N=1024"] == "yes (K = 2-4)" and t.loc["ellipse law", "same verdict"] == "yes"
    assert t.loc["only here", "same verdict"] == "not in every build"
    for name, d in (("q", a), ("f", b)):
        (tmp_path / name).mkdir()
        d.to_csv(tmp_path / name / "claims.csv", index=False)
    assert entry(["claims", str(tmp_path / "q"), str(tmp_path / "f"), "--out", str(tmp_path / "c.md")]) == 0
    out = capsys.readouterr().out
    assert "same verdict" in out and (tmp_path / "c.md").read_text().strip() == out.strip()
    with pytest.raises(SystemExit, match="does not exist"):
        entry(["claims", str(tmp_path / "q"), str(tmp_path / "nowhere")])
