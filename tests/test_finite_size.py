"""Finite-size scaling: the fits of analysis.finite_size against known answers, and the study
python -m paper_figs scaling at tiny sizes (in-process, through the cache, on a Dask cluster)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from analysis.errors import FitError, InvalidInputError
from analysis.finite_size import BIRGE_MAX, DELTA_CHI2, extrapolate, fit_z_c, power_law
from analysis.packing_average import packing_mean_wide
from analysis.two_level import two_level
from paper_figs.errors import ConfigError


# --------------------------------------------------------------------------- analysis

def test_packing_mean_wide_by_hand_and_the_single_packing_case():
    per = pd.DataFrame(dict(N=[64, 64, 64, 128], z_target=5.0, seed=[1, 2, 3, 1], x=[1.0, 2.0, 4.0, 3.0],
                            x_stderr=[0.3, 0.4, 0.0, 0.2], y=[1.0, np.nan, 3.0, np.nan]))
    t = packing_mean_wide(per, ["x", "y"]).set_index("N")
    r = t.loc[64]
    assert r.x_K == 3
    sd = np.std([1.0, 2.0, 4.0], ddof=1)
    assert r.x_sd == pytest.approx(sd) and r.x_sem == pytest.approx(sd / np.sqrt(3))
    assert r.x_sd_stderr == pytest.approx(sd / 2.0)
    assert r.x_sampling_stderr == pytest.approx(0.5 / 3)
    two = two_level([1.0, 2.0, 4.0], [0.3, 0.4, 0.0])
    assert r.x_mean == pytest.approx(two.mean) and r.x_error == pytest.approx(two.mean_stderr)
    assert r.x_between_sd == pytest.approx(two.between_sd) and r.x_error_kind == "packings"
    close = packing_mean_wide(pd.DataFrame(dict(N=64, z_target=5.0, seed=[1, 2], x=[1.0, 1.0 + 1e-6],
                                                x_stderr=0.1)), ["x"])
    # plain HKSJ would give the scatter, 5e-7; the corrected error is never below the model's own
    assert close.x_error.item() == pytest.approx(0.1 / np.sqrt(2), rel=1e-6)
    assert r.y_K == 2 and r.y_mean == 2.0                     # the nan row is not measured: left out
    one = t.loc[128]
    # one packing at N = 128: the spread of N = 64 scaled by b = -1/2 (one other size), with its error
    assert one.x_K == 1 and one.x_error_kind == "1 packing, spread from other N"
    assert one.x_between_sd == pytest.approx(two.between_sd * 2 ** -0.5)
    assert one.x_error == pytest.approx(np.hypot(0.2, two.between_sd * 2 ** -0.5))
    assert one.y_K == 0 and one.y_error_kind == "not measured"
    with pytest.raises(InvalidInputError, match="no column 'w'"):
        packing_mean_wide(per, ["w"])


def test_power_law_is_exact_on_a_law_and_its_error_covers_the_scatter():
    N = np.array([256.0, 512.0, 1024.0, 2048.0, 4096.0])
    r = power_law(N, 2.0 * N ** -0.4, 0.02 * 2.0 * N ** -0.4)
    assert r["b"] == pytest.approx(-0.4, abs=1e-12) and r["A"] == pytest.approx(2.0, rel=1e-12)
    rng = np.random.default_rng(3)
    pulls = []
    for _ in range(300):
        y = 2.0 * N ** -0.4 * (1 + 0.05 * rng.standard_normal(N.size))
        f = power_law(N, y, 0.05 * 2.0 * N ** -0.4)
        pulls.append((f["b"] + 0.4) / f["b_stderr"])
    # the stated error is the scatter's: the pulls' sd is 1 within its sampling error (1/sqrt(2*300))
    assert abs(np.std(pulls) - 1.0) < 5 / np.sqrt(600) + 0.05     # + the log-linearisation of 5 % errors
    assert abs(np.mean(pulls)) < 5 / np.sqrt(300)
    with pytest.raises(FitError, match="need 2"):
        power_law([1.0], [1.0], [0.1])


def test_extrapolation_recovers_the_limit_and_prefers_the_true_form():
    N = np.array([256.0, 512.0, 1024.0, 2048.0, 4096.0])
    rng = np.random.default_rng(11)
    se = np.full(N.size, 5e-4)     # small enough that the two forms are told apart (chi2 differ by ~40)
    chosen, pulls = [], []
    for _ in range(200):
        y = 0.95 - 0.8 / np.sqrt(N) + se * rng.standard_normal(N.size)
        t = extrapolate(N, y, se).set_index("form")
        chosen.append(t.loc["1/sqrt(N)", "chosen"])
        pulls.append((t.loc["1/sqrt(N)", "y_inf"] - 0.95) / t.loc["1/sqrt(N)", "y_inf_stderr"])
    assert np.mean(chosen) > 0.95
    assert abs(np.mean(pulls)) < 5 / np.sqrt(200) and abs(np.std(pulls) - 1) < 5 / np.sqrt(400)
    two = extrapolate(N[:2], [1.0, 1.1], [0.01, 0.01])
    assert not two["chosen"].any() and (two["dof"] == 0).all()     # no dof: no form preferred
    with pytest.raises(InvalidInputError, match="forms must be among"):
        extrapolate(N, N, N, forms=("1/N^2",))
    with pytest.raises(FitError, match="1 point"):
        extrapolate(N[:2], [1.0, np.nan], [0.01, 0.01])


def test_a_wrong_model_is_reported_not_rescaled_and_forms_not_told_apart_are_not_chosen():
    N = np.array([256.0, 512.0, 1024.0, 2048.0, 4096.0])
    # a limit with a bump no correction form describes: chi2/dof >> 3 in both forms
    y = 0.9 + 2.0 / N + np.array([0.0, 0.01, -0.01, 0.01, 0.0])
    t = extrapolate(N, y, np.full(5, 1e-3)).set_index("form")
    assert (t["chi2_dof"] > BIRGE_MAX).all() and not t["describes_data"].any()
    assert t["y_inf_stderr_scaled"].isna().all() and np.isfinite(t["y_inf_stderr"]).all()
    assert not t["chosen"].any()
    assert t["forms_spread"].iloc[0] == pytest.approx(abs(t.loc["1/N", "y_inf"] - t.loc["1/sqrt(N)", "y_inf"]))
    # errors so large that both forms fit: chi2 differ by < 4, no form is chosen, the spread is kept
    loose = extrapolate(N, 0.9 + 2.0 / N, np.full(5, 0.05)).set_index("form")
    assert loose["describes_data"].all() and not loose["chosen"].any()
    assert abs(loose.loc["1/N", "chi2"] - loose.loc["1/sqrt(N)", "chi2"]) < DELTA_CHI2
    assert loose["forms_spread"].iloc[0] > 0
    # a moderate excess (1 < chi2/dof <= 3) is Birge-scaled
    rng = np.random.default_rng(0)
    for _ in range(50):
        yy = 1.0 + 3.0 * N ** -0.5 + 1.6e-3 * rng.standard_normal(5)
        fit = extrapolate(N, yy, np.full(5, 1e-3), forms=("1/sqrt(N)",)).iloc[0]
        if 1.0 < fit["chi2_dof"] <= BIRGE_MAX:
            assert fit["y_inf_stderr_scaled"] == pytest.approx(fit["y_inf_stderr"] * np.sqrt(fit["chi2_dof"]))
            break
    else:
        pytest.fail("no draw with 1 < chi2/dof <= 3")


def test_z_c_of_both_laws_from_exact_and_noisy_points():
    z = np.array([4.25, 4.5, 5.0, 5.5, 6.0])
    t = fit_z_c(z, 0.92 * 2 * (z - 3.95) / z, np.full(5, 1e-4), law="tau_m").set_index("z_c_free")
    assert t.loc[True, "A"] == pytest.approx(0.92, rel=1e-10) and t.loc[True, "z_c"] == pytest.approx(3.95)
    assert t.loc[False, "z_c"] == 4.0 and t.loc[False, "chi2"] > 100      # z_c = 4 is ruled out here
    Np = np.array([1000.0, 1010.0, 1020.0, 1015.0, 1024.0])
    L = 1.12 * np.sqrt(Np * (z - 4.0))
    t = fit_z_c(z, L, 1e-3 * L, law="L_m", N=Np).set_index("z_c_free")
    assert t.loc[True, "z_c"] == pytest.approx(4.0, abs=1e-9) and t.loc[False, "A"] == pytest.approx(1.12)
    rng = np.random.default_rng(5)
    pulls = []
    for _ in range(300):
        se = 0.01 * L
        r = fit_z_c(z, L + se * rng.standard_normal(5), se, law="L_m", N=Np).set_index("z_c_free")
        pulls.append((r.loc[True, "z_c"] - 4.0) / r.loc[True, "z_c_stderr"])
    assert abs(np.mean(pulls)) < 5 / np.sqrt(300) + 0.05 and abs(np.std(pulls) - 1) < 0.15
    with pytest.raises(InvalidInputError, match="needs N"):
        fit_z_c(z, L, L, law="L_m")
    with pytest.raises(InvalidInputError, match="law must be"):
        fit_z_c(z, L, L, law="L")


# --------------------------------------------------------------------------- the study

from paper_figs import finite_size as fs  # noqa: E402
from paper_figs.run.cache import Cache  # noqa: E402
from paper_figs.run.executors import make_executor  # noqa: E402

TINY = fs.ScalingSettings(Ns=(32, 64), z_values=(5.0,), packings=(3, 3), sampled=(2, 2), ellipse_max_N=64,
                          name="tiny", n_steps=1500, method="billiard")


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    root = tmp_path_factory.mktemp("fss")
    st = fs.run_scaling(TINY, cache=Cache(root / "cache"), executor=make_executor(1))
    return st, root


def test_the_study_tables_are_the_means_of_their_packings(tiny_study):
    st, _ = tiny_study
    per, by = st.tables["packings"], st.tables["by_N_z"]
    assert len(per) == 6 and per["sampled"].sum() == 4
    assert per.loc[per["sampled"], "L_m_converged"].all(), st.notes
    assert set(per["seed"]) == {1, 2, 3}
    for r in by.itertuples():
        g = per[per["N"] == r.N]
        assert r.K == 3 and r.K_s == 2
        assert r.tau_m_ratio_mean == pytest.approx(g["tau_m_ratio"].mean())
        assert r.tau_m_exact_sem == pytest.approx(g["tau_m_exact"].std(ddof=1) / np.sqrt(3))
        s = g[g["sampled"]]
        two = two_level(s["L_m_ratio"], s["L_m_ratio_stderr"])
        assert r.L_m_ratio_mean == pytest.approx(two.mean) and r.L_m_ratio_error == pytest.approx(two.mean_stderr)
        assert r.L_m_ratio_sampling_stderr == pytest.approx(np.sqrt((s["L_m_ratio_stderr"] ** 2).sum()) / 2)
    # each ratio uses the packing's own reached z and non-rattler count
    p = per.iloc[0]
    assert p.tau_m_ratio == pytest.approx(p.tau_m_exact / (2 * (p.z - 4) / p.z))
    assert p.L_m_pred == pytest.approx(np.sqrt(p.N_particles * (p.z - 4)))
    ex = st.tables["extrapolation"]
    assert set(ex["quantity"]) == {"tau_m_ratio", "L_m_ratio", "tau_m_fit_ratio"}


def test_the_study_rerun_reads_every_task_from_the_cache(tiny_study, monkeypatch):
    st, root = tiny_study
    import yielding

    def no_lp(*a, **k):
        raise AssertionError("an LP was solved again")

    monkeypatch.setattr(yielding, "yield_stress", no_lp)
    again = fs.run_scaling(TINY, cache=Cache(root / "cache"), executor=make_executor(1))
    assert again.cost["computed"] == 0
    pd.testing.assert_frame_equal(again.tables["by_N_z"], st.tables["by_N_z"])


def test_the_study_writes_its_report_figure_and_tables(tiny_study, tmp_path):
    st, _ = tiny_study
    paths = fs.write_outputs(st, tmp_path, "python -m paper_figs scaling (test)")
    names = {p.name for p in paths}
    assert {"scaling.png", "scaling_report.md", "by_N_z.csv", "packings.csv", "extrapolation.csv",
            "sd_tau_m_law.csv", "z_c.csv"} <= names
    md = (tmp_path / "scaling_report.md").read_text()
    assert "| N | z (reached) | K | K_s |" in md and "mean ± error" in md and "describes the data" in md
    assert len(pd.read_csv(tmp_path / "by_N_z.csv")) == 2
    # the per-packing table is the primary data: the rest follows from it alone
    again = fs.replot(tmp_path)
    pd.testing.assert_frame_equal(again.tables["by_N_z"].reset_index(drop=True),
                                  pd.read_csv(tmp_path / "by_N_z.csv"), check_dtype=False)
    assert (tmp_path / "scaling_report.md").read_text() == md
    with pytest.raises(ConfigError, match="no packings.csv"):
        fs.replot(tmp_path / "nothing")


def test_the_scaling_figure_draws_into_the_axes_it_is_given(tiny_study, tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    from paper_figs import fig_scaling

    st, _ = tiny_study
    monkeypatch.chdir(tmp_path)
    fig = Figure(figsize=fig_scaling.FIGSIZE)
    axes = fig_scaling.layout(fig)
    assert set(axes) == set("abcd") and all(ax.figure is fig for ax in axes.values())
    fig_scaling.draw(st, axes)
    assert [axes[t].get_title(loc="left") for t in "abcd"] == ["(a)", "(b)", "(c)", "(d)"]
    assert axes["a"].has_data() and axes["d"].has_data() and fig.get_suptitle()
    assert list(tmp_path.iterdir()) == []              # drawing writes no file


def test_the_study_on_a_dask_cluster_of_two_worker_processes(tmp_path):
    distributed = pytest.importorskip("distributed")
    s = fs.ScalingSettings(Ns=(32,), z_values=(5.0,), packings=(2,), sampled=(1,), tau_fractions=(0.0,),
                           name="tiny", n_steps=100)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        with make_executor(scheduler=cluster) as ex:
            st = fs.run_scaling(s, cache=Cache(None), executor=ex)
    local = fs.run_scaling(s, cache=Cache(None), executor=make_executor(1))
    pd.testing.assert_frame_equal(st.tables["packings"], local.tables["packings"])


def test_large_ensembles_run_one_at_a_time_with_chain_threads(tiny_study, monkeypatch):
    """From LARGE_MIN_N on, ensembles run in this process, one at a time, their chains as
    threads (no worker process): the same numbers as the executor's run."""
    import concurrent.futures as cf

    st, _ = tiny_study
    seen = []
    real = fs.sampler_threads
    monkeypatch.setattr(fs, "LARGE_MIN_N", 64)
    monkeypatch.setattr(fs, "sampler_threads", lambda: seen.append(1) or max(2, real()))

    def no_processes(*a, **k):
        raise AssertionError("a worker process was started")

    monkeypatch.setattr(cf, "ProcessPoolExecutor", no_processes)
    again = fs.run_scaling(TINY, cache=Cache(None), executor=make_executor(1))
    assert len(seen) == 2 * len(TINY.fractions_at(64))    # every ensemble at N = 64
    pd.testing.assert_frame_equal(again.tables["by_N_z"], st.tables["by_N_z"])


def test_large_option_adds_the_sizes_and_packings():
    a = fs.parse_args(["--large", "--no-cache"])
    s = fs.settings_from_args(a)
    assert s.Ns == (256, 512, 1024, 2048, 4096, 8192, 16384)
    assert dict(zip(s.Ns, s.Ks_list())) == {256: 3, 512: 3, 1024: 3, 2048: 2, 4096: 4, 8192: 2, 16384: 2}
    assert dict(zip(s.Ns, s.K_list()))[16384] == 2
    with pytest.raises(ConfigError, match="--large and --quick"):
        fs.settings_from_args(fs.parse_args(["--large", "--quick", "--no-cache"]))


def test_settings_and_command_line_errors(capsys):
    with pytest.raises(ConfigError, match="sampled packings"):
        fs.ScalingSettings(Ns=(64,), packings=(2,), sampled=(3,))
    with pytest.raises(ConfigError, match="tau_fractions must start at 0"):
        fs.ScalingSettings(tau_fractions=(0.5,))
    with pytest.raises(ConfigError, match="z must lie in"):
        fs.ScalingSettings(z_values=(3.5,))
    assert fs.main(["--N", "64", "128", "--packings", "2", "3", "4", "--no-cache"]) == 2
    assert "--packings takes one number or one per N (2); got 3" in capsys.readouterr().err
    assert fs.main(["--N", "64", "--packings", "2", "--sampled", "3", "--no-cache"]) == 2
    assert "cannot exceed packings" in capsys.readouterr().err
    assert [fs.default_packings(N) for N in (256, 1024, 2048, 4096, 16384)] == [16, 16, 8, 4, 2]
    assert [fs.default_sampled(N) for N in (256, 1024, 2048, 4096, 16384)] == [3, 3, 2, 1, 0]


def test_a_packing_whose_yield_lp_failed_is_left_out_and_not_sampled():
    plan = fs.plan_scaling(fs.ScalingSettings(Ns=(32,), z_values=(5.0,), packings=(2,), sampled=(2,),
                                              name="tiny", n_steps=10))
    t1, t2 = plan.packings[(32, 5.0, 1)], plan.packings[(32, 5.0, 2)]
    pays = {t1.key: dict(yield_status="OPTIMAL", tau_max=0.3), t2.key: dict(yield_status="NUMERICAL", tau_max=0.3)}
    notes = fs._drop_failed_lps(plan, pays)
    assert list(plan.sampled) == [(32, 5.0, 1)]
    assert notes == ["N = 32, z = 5, seed 2: yield LP NUMERICAL; left out of every mean and not sampled"]
