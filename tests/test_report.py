"""Tests of the report (tidy CSVs, the claims table, the environment block), the figure
helpers (P(f) shape, the force-space slice of Fig. 4b, hollow unconverged points)."""

import numpy as np
import pandas as pd
import pytest

from paper_figs import fig2, fig4
from paper_figs.claims import COLUMNS, _verdict, claims_table, compare_claims, ellipse_deviations
from paper_figs.report import FigureResult, FigureStatus, environment, markdown_table, write_tables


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
    assert tuple(c.columns) == COLUMNS
    bound = c[c["claim"] == "second-order bound"].iloc[0]
    # 2/3 needs fbar smallest on the minor axis; without that condition the optimum is 1/sqrt 2;
    # it is the truncation's bound, and the exact frictionless one is tau < 1
    assert "0.666667" in bound["package"] and "0.707107" in bound["package"]
    assert bound["kind"] == "derivation" and "two-harmonic truncation" in bound["package"]
    assert "tau < 1" in bound["package"]
    assert set(c.loc[c["claim"] != "second-order bound", "agree"]) == {"no value"}


def test_the_p_f_shape_claim_states_the_figures_own_n_sigma():
    shape = pd.DataFrame([dict(tau=0.0, peaked=True, monotonic=False, f_mode=0.9),
                          dict(tau=0.3, peaked=False, monotonic=True, f_mode=0.1)])
    for n_sigma in (2.0, 3.5):
        st = FigureStatus("fig2", "t", state="built",
                          result=FigureResult(tables={"d_p_f_shape": shape}, extra={"n_sigma": n_sigma}))
        row = claims_table([st], N=64).set_index("claim").loc["total P(f)"]
        assert row["criterion"].startswith(f"d_p_f_shape: a rise or fall counts beyond {n_sigma:g} standard errors")
        assert row["agree"] == "yes" and row["kind"] == "test" and row["K"] == 1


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

    a = pd.DataFrame(dict(claim=["fbar: a_1", "ellipse law", "only here"], kind="test", N=256, K=[4, "4", 4],
                          agree=["yes", "yes", "no"], paper="", package=["a = 0.99", "1 %", ""], criterion=""))
    b = pd.DataFrame(dict(claim=["fbar: a_1", "ellipse law"], kind="test", N=1024, K=[4, "2-4"], agree=["no", "yes"],
                          paper="", package=["a = 0.95", "2 %"], criterion=""))
    t = compare_claims([a, b]).set_index("claim")
    assert list(t.columns) == ["kind", "N=256", "N=1024", "same verdict", "why"]
    assert t.loc["fbar: a_1", "N=256"] == "yes (K = 4)" and t.loc["fbar: a_1", "same verdict"] == "no"
    # a verdict that differs shows each build's value, to be read against the criterion
    assert t.loc["fbar: a_1", "why"] == "N=256: a = 0.99; N=1024: a = 0.95"
    assert t.loc["ellipse law", "N=1024"] == "yes (K = 2-4)" and t.loc["ellipse law", "same verdict"] == "yes"
    assert t.loc["ellipse law", "why"] == "\u2014"
    assert t.loc["only here", "same verdict"] == "not in every build"
    # the same verdict word with other qualifiers is the same verdict
    a.loc[1, "agree"], b.loc[1, "agree"] = "no (one A does not describe every z)", "no (largest 20 %)"
    assert compare_claims([a, b]).set_index("claim").loc["ellipse law", "same verdict"] == "yes"
    # a claims table of an older build (no kind, no package) still compares
    old = b.drop(columns=["kind", "package"])
    t2 = compare_claims([a, old]).set_index("claim")
    assert t2.loc["fbar: a_1", "why"] == "N=256: a = 0.99; N=1024: (no value recorded)"
    for name, d in (("q", a), ("f", b)):
        (tmp_path / name).mkdir()
        d.to_csv(tmp_path / name / "claims.csv", index=False)
    assert entry(["claims", str(tmp_path / "q"), str(tmp_path / "f"), "--out", str(tmp_path / "c.md")]) == 0
    out = capsys.readouterr().out
    assert "same verdict" in out and (tmp_path / "c.md").read_text().strip() == out.strip()
    with pytest.raises(SystemExit, match="does not exist"):
        entry(["claims", str(tmp_path / "q"), str(tmp_path / "nowhere")])


# --------------------------------------------------------------------- the claims' new rows

def _built(name, tables, **extra):
    return FigureStatus(name, "t", state="built", result=FigureResult(tables=tables, extra=extra))


def _fourier_table(residual=1e-14, corr=0.015, fabric=(-0.02, 0.01, 0.0, 0.01)):
    """ef_fourier of 4 packings at z = 5, tau = 0.3: a_1/(2 tau) = 1 + fabric - corr, exactly."""
    rows = []
    for seed, fab in enumerate(fabric):
        c = corr[seed] if np.ndim(corr) else corr
        r = 1.0 + fab - c
        rows.append(dict(z_target=5.0, tau_target=0.3, tau=0.3, seed=seed, converged=True,
                         a0=1.0, a0_stderr=0.01, a1_over_2tau=r, a1_over_2tau_stderr=0.03, b1=0.0, b1_stderr=0.01,
                         identity_residual=residual, a0_corr=0.003, a0_fabric=0.0, a1_corr_over_2tau=c,
                         a1_fabric_over_2tau=fab, b1_corr=0.0, b1_fabric=0.0))
    return pd.DataFrame(rows)


def _b2_mean(z_grows):
    """cd_b2_mean of 4 packings per z: b_2 at tau = 0 and 0.3, growing by 0.1 +- 0.01 or by 0.01 +- 0.01."""
    rows = []
    for z, grows in z_grows.items():
        for tt, b in ((0.0, 0.0), (0.3, 0.1 if grows else 0.01)):
            rows += [dict(z_target=z, tau_target=tt, quantity="b2", mean=b, mean_error=0.01, K=4, converged=True),
                     dict(z_target=z, tau_target=tt, quantity="tau", mean=tt, mean_error=0.0, K=4, converged=True)]
    return pd.DataFrame(rows)


def test_the_stress_identity_is_a_consistency_check_and_a_1_a_measurement_with_its_parts():
    st = _built("fig3", {"ef_fourier": _fourier_table(), "cd_b2_mean": _b2_mean({5.0: True}), "cd_b2": pd.DataFrame()})
    c = claims_table([st], N=64).set_index("claim")
    ident = c.loc["stress identity of fbar (length-weighted)"]
    assert ident["kind"] == "consistency check" and ident["agree"] == "holds"
    a1 = c.loc["fbar: a_1"]
    assert a1["kind"] == "test" and "not an identity" in a1["criterion"] and a1["K"] == "4"
    # the parts: force-length 0.015 in every packing, the fabric part's packing mean 0
    assert "force-length 0.015 to 0.015 (positive in every ensemble)" in a1["package"]
    assert "fabric 0 to 0" in a1["package"]
    mixed = _built("fig3", {"ef_fourier": _fourier_table(corr=(0.02, -0.01, 0.03, 0.01)), "cd_b2": pd.DataFrame(),
                            "cd_b2_mean": _b2_mean({5.0: True})})
    assert "(positive in 3 of 4 ensembles)" in claims_table([mixed], N=64).set_index("claim").loc["fbar: a_1", "package"]
    bad = _built("fig3", {"ef_fourier": _fourier_table(residual=1e-6), "cd_b2_mean": _b2_mean({5.0: True}),
                          "cd_b2": pd.DataFrame()})
    assert claims_table([bad], N=64).set_index("claim").loc["stress identity of fbar (length-weighted)",
                                                            "agree"] == "FAILS"


def test_b2_growth_is_decided_per_z():
    st = _built("fig3", {"ef_fourier": _fourier_table(), "cd_b2_mean": _b2_mean({5.0: False, 6.0: True}),
                         "cd_b2": pd.DataFrame()})
    c = claims_table([st], N=64).set_index("claim")
    z5, z6 = c.loc["fbar: b_2 at z = 5"], c.loc["fbar: b_2 at z = 6"]
    assert z5["agree"] == "no" and "(0.707 sigma)" in z5["package"]          # 0.01 / (0.01 sqrt 2)
    assert z6["agree"] == "yes" and "(7.07 sigma)" in z6["package"] and "towards 1/3" in z6["paper"]
    assert z5["K"] == "4" and "two-level" in z5["criterion"]


def _ellipse_tables(bump):
    """Two packings at z = 4.5 with the ellipse L_m = 10, tau_m = 0.2 exactly, the second with one
    point raised by `bump` L_m."""
    fits = pd.DataFrame([dict(z_target=4.5, seed=s, L_m=10.0, tau_m_fit=0.2, chi2_dof=c2) for s, c2 in ((0, 1.0), (1, 5.0))])
    tau = np.array([0.0, 0.1, 0.15])
    pts = []
    for s in (0, 1):
        L = 10.0 * np.sqrt(1 - (tau / 0.2) ** 2)
        if s == 1:
            L[1] += bump * 10.0
        pts += [dict(z=4.5, seed=s, tau=t, L=v, L_stderr=0.01, endpoint=False) for t, v in zip(tau, L)]
        pts.append(dict(z=4.5, seed=s, tau=0.2, L=0.0, L_stderr=0.0, endpoint=True))
    return fits, pd.DataFrame(pts)


def test_ellipse_deviation_is_reported_as_its_size():
    fits, pts = _ellipse_tables(0.03)
    dev = ellipse_deviations(fits, pts).set_index("seed")
    assert dev.loc[0, "rms"] == pytest.approx(0.0, abs=1e-15) and dev.loc[0, "n_points"] == 3
    assert dev.loc[1, "largest"] == pytest.approx(0.03) and dev.loc[1, "rms"] == pytest.approx(0.03 / np.sqrt(3))
    t4 = {"cd_scaling_fits": pd.DataFrame([dict(law="L_m = A sqrt(N(z-4))", A=1.0, A_stderr_scaled=0.01, n_points=1),
                                           dict(law="tau_m_exact = A 2(z-4)/z", A=1.0, A_stderr_scaled=0.01, n_points=1)]),
          "a_ellipse_fits": fits, "a_L_of_tau": pts.assign(dim=0)}
    row = claims_table([_built("fig4", t4)], N=64).set_index("claim").loc["ellipse law"]
    assert row["kind"] == "size" and "largest 3 %" in row["package"]
    assert row["agree"] == "approximately (not exact)"                             # chi2/dof 5 > 3
    t4["a_ellipse_fits"] = fits.assign(chi2_dof=np.nan)                        # no degree of freedom
    row = claims_table([_built("fig4", t4)], N=64).set_index("claim").loc["ellipse law"]
    assert row["agree"] == "approximately (untested: no fit has a degree of freedom)"
    fits, pts = _ellipse_tables(0.2)
    t4.update(a_ellipse_fits=fits, a_L_of_tau=pts.assign(dim=0))
    assert claims_table([_built("fig4", t4)], N=64).set_index("claim").loc["ellipse law", "agree"].startswith("no")


def test_vertex_counting_and_tau_below_one_are_consistency_checks():
    per = pd.DataFrame(dict(z_target=[5.0, 5.0], N_particles=[100, 100], z_vertex_at_tau_m=[3.9, 4.02],
                            tau_m_exact=[0.4, 0.5], tau_min_exact=[-0.4, -0.3]))
    from paper_figs.claims import _vertex_checks

    count, tau = _vertex_checks({"tau_m_spread_packings": per}, 64)
    assert count["kind"] == tau["kind"] == "consistency check"
    assert count["agree"] == "holds" and tau["agree"] == "holds"        # 4.02 = 4 + 2/100
    per.loc[1, "z_vertex_at_tau_m"] = 4.03
    per.loc[0, "tau_m_exact"] = 1.0
    count, tau = _vertex_checks({"tau_m_spread_packings": per}, 64)
    assert count["agree"] == "FAILS" and tau["agree"] == "FAILS"


def test_z_eff_at_yield_is_the_sharpness_of_the_drop_and_names_the_missing_eps():
    rows = []
    for eps, ze in ((1.0, 6.0), (1e-2, 5.8), (1e-3, 5.0), (0.0, 4.0)):
        rows.append(dict(z_target=6.0, eps=eps, z_eff=ze, z_eff_stderr=0.001, threshold=1e-3))
    st = _built("yield", {"b_z_eff_of_eps": pd.DataFrame(rows)})
    row = claims_table([st], N=64).set_index("claim").loc["z_eff at yield"]
    assert "5.8 at eps = 0.01 (90 % of the drop left)" in row["package"]
    assert "5 at eps = 0.001 (50 % of the drop left)" in row["package"]
    assert "no ensemble at eps = 0.0001 in this build" in row["package"] and row["agree"] == "yes"
    rows[1]["z_eff"] = 4.5                                              # 25 % left at 1e-2: not sharp
    st = _built("yield", {"b_z_eff_of_eps": pd.DataFrame(rows)})
    assert claims_table([st], N=64).set_index("claim").loc["z_eff at yield", "agree"] == "no"


def test_claims_computed_afresh_from_a_builds_tables(tmp_path, capsys):
    """--from-tables: the claims of a build from its CSV tables with this version's criteria,
    Fig. 2's n_sigma from the report header when --set changed it; missing figures say so."""
    from paper_figs.__main__ import main as entry
    from paper_figs.compare import claims_from_tables

    shape = pd.DataFrame([dict(N=64, tau=0.0, peaked=True, monotonic=False, f_mode=0.9),
                          dict(N=64, tau=0.3, peaked=False, monotonic=True, f_mode=0.1)])
    for name, header in (("a", "- **figure settings**: preset 'tiny', unchanged"),
                         ("b", "- **figure settings**: preset 'tiny'; changed by --set: fig2: n_sigma = 3.0 (preset 2.0)")):
        (tmp_path / name).mkdir()
        shape.to_csv(tmp_path / name / "fig2_d_p_f_shape.csv", index=False)
        (tmp_path / name / "report.md").write_text(header + "\n")
    a, b = (claims_from_tables(tmp_path / n).set_index("claim") for n in "ab")
    assert a.loc["total P(f)", "agree"] == "yes" and a.loc["total P(f)", "N"] == 64
    assert "beyond 2 standard errors" in a.loc["total P(f)", "criterion"]
    assert "beyond 3 standard errors" in b.loc["total P(f)", "criterion"]
    assert a.loc["z_eff at yield", "package"] == "yield not built"
    assert entry(["claims", "--from-tables", str(tmp_path / "a"), str(tmp_path / "b")]) == 0
    assert "| total P(f) | test | yes (K = 1) | yes (K = 1) | yes |" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="not a build directory"):
        claims_from_tables(tmp_path / "nowhere")
