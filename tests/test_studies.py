"""End-to-end tests of paper_figs.studies: the packing-to-packing spread and the tau sweep /
scaling study through the cache, their command line, and no LP solved per tau.

Small and deterministic: N = 64, kernel steps instead of seconds, in-process tasks."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import yielding
from paper_figs import studies
from paper_figs.__main__ import main
from paper_figs.run.cache import Cache
from paper_figs.errors import ConfigError
from paper_figs.run.executors import make_executor

N = 64
SAMPLER = dict(method="billiard", chains=4, n_steps=1000)


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    """One cache for the module: later tests read what earlier ones computed."""
    return tmp_path_factory.mktemp("study-cache")


@pytest.fixture
def lp_calls(monkeypatch):
    """Count yield-stress LPs; fail any force space built without the known interval."""
    calls = []
    ys, fs = yielding.yield_stress, yielding.force_space

    def counted(net, *a, **kw):
        calls.append(int(net.n_contacts))
        return ys(net, *a, **kw)

    def with_interval(net, tau, *a, **kw):
        assert kw.get("interval") is not None, "force_space re-solves the interval LPs"
        return fs(net, tau, *a, **kw)

    monkeypatch.setattr(yielding, "yield_stress", counted)
    monkeypatch.setattr(yielding, "force_space", with_interval)
    return calls


def run(study, *args, cache_dir, **kw):
    """``study(*args)`` in-process through the cache in ``cache_dir``; (Study, outcomes)."""
    outcomes = []
    with make_executor(1) as ex:
        st = study(*args, cache=Cache(cache_dir), executor=ex, on_done=outcomes.append, **kw)
    return st, outcomes


def assert_same_tables(a, b):
    assert a.tables.keys() == b.tables.keys()
    for k in a.tables:
        pd.testing.assert_frame_equal(a.tables[k], b.tables[k], check_exact=True, obj=k)


def test_study_config_sweep_grid_and_budget():
    cfg = studies.study_config(N, [5.0, 6.0], n_tau=4, time_budget=3.0, target_rel_error=0.02)
    assert cfg.tau_fractions == (0.0, 0.25, 0.5, 0.75, 1.0)
    # no continuation beyond the budget: the cap is the budget
    assert cfg.time_per_task == cfg.max_time_per_task == 3.0
    assert cfg.target_rel_error == 0.02 and cfg.z_values == (5.0, 6.0)
    with pytest.raises(ConfigError, match="n_tau must be an integer >= 2"):
        studies.study_config(N, [5.0], n_tau=1)
    with pytest.raises(ConfigError, match="seeds"):
        studies.spread_study(cfg, [1, 1], sample_L=False)


def test_spread_exact_only_through_the_cache(cache_dir, lp_calls):
    from analysis.paper_scalings import tau_m_prediction

    cfg = studies.study_config(N, [5.0], **SAMPLER)
    st, oc = run(studies.spread_study, cfg, [1, 2, 3], sample_L=False, cache_dir=cache_dir)
    assert len(lp_calls) == 3 and not any(o.cached for o in oc)
    per = st.tables["packings"]
    assert per["seed"].tolist() == [1, 2, 3] and "L" not in per.columns
    # the ratio to 2 (z - 4)/z with the packing's own (reached) z
    np.testing.assert_allclose(per["tau_m_ratio"], per["tau_m_exact"] / tau_m_prediction(per["z"]),
                               rtol=1e-12)
    assert np.all(per["tau_min_exact"] < per["tau_m_exact"])
    assert np.all((per["z_vertex_at_tau_m"] > 3.0) & (per["z_vertex_at_tau_m"] <= 4.0))
    assert np.all(per["z_backbone_at_tau_m"] >= per["z_vertex_at_tau_m"])
    row = st.tables["combined"].set_index("quantity").loc["tau_m_ratio"]
    assert row["K"] == 3 and row["sampling_stderr"] == 0.0 and row["seeds"] == "1 2 3"
    assert row["mean"] == pytest.approx(per["tau_m_ratio"].mean(), rel=1e-12)
    st2, oc2 = run(studies.spread_study, cfg, [1, 2, 3], sample_L=False, cache_dir=cache_dir)
    assert len(lp_calls) == 3 and len(oc2) == 3 and all(o.cached for o in oc2)
    assert_same_tables(st, st2)


def test_spread_with_L_through_the_cache(cache_dir, lp_calls):
    cfg = studies.study_config(N, [5.0], **SAMPLER)
    st, oc = run(studies.spread_study, cfg, [1, 2], tau=0.0, cache_dir=cache_dir)
    per = st.tables["packings"]
    assert per["tau"].tolist() == [0.0, 0.0] and per["converged"].all()
    assert np.all(per["L"] > 0) and np.all((per["L_stderr"] > 0) & (per["L_rel_error"] < 0.1))
    # packings 1 and 2 come from the previous test's cache when it ran first; one LP each otherwise
    assert len(lp_calls) == sum(not o.cached for o in oc if o.task.kind == "packing") <= 2
    comb = st.tables["combined"].set_index("quantity")
    assert comb.loc["L", "K"] == 2 and comb.loc["L", "sampling_stderr"] > 0
    st2, oc2 = run(studies.spread_study, cfg, [1, 2], tau=0.0, cache_dir=cache_dir)
    assert all(o.cached for o in oc2) and len(oc2) == 4
    assert_same_tables(st, st2)


def test_an_absolute_tau_beyond_tau_m_is_capped_with_a_note(cache_dir):
    cfg = studies.study_config(N, [5.0], **SAMPLER)
    st, _ = run(studies.spread_study, cfg, [1], tau=5.0, cache_dir=cache_dir)
    per = st.tables["packings"]
    assert per["tau"].item() == pytest.approx(cfg.tau_cap * per["tau_m_exact"].item(), rel=1e-12)
    assert sum("capped to 0.97 tau_m" in n for n in st.notes) == 1


def test_scaling_study_solves_one_lp_per_packing_and_reads_the_cache(cache_dir, lp_calls):
    cfg = studies.study_config(N, [5.0, 6.0], n_tau=3, seed=1, **SAMPLER)
    st, oc = run(studies.scaling_study, cfg, cache_dir=cache_dir)
    n_packings_computed = sum(not o.cached for o in oc if o.task.kind == "packing")
    assert len(lp_calls) == n_packings_computed <= 2          # never one per tau
    assert sum(o.task.kind == "sample" for o in oc) == 2 * 4
    t = st.tables
    for z in (5.0, 6.0):
        size = t[f"size_z{z:g}"]
        assert len(size) == 4 and size["tau"].is_monotonic_increasing
        assert (size["L"].iloc[:3] > 0).all() and size["L"].iloc[0] > size["L"].iloc[2]
        tau_m = size["tau"].iloc[-1]
        # planned tau values are rounded to 12 digits
        assert size["tau"].iloc[1] == pytest.approx(tau_m / 3, abs=1e-12)
        ell = t[f"ellipse_z{z:g}"]
        assert ell["tau_m_exact"].item() == tau_m and np.isfinite(ell["tau_m_fit"].item())
        assert {"N", "z", "z_target", "N_particles", "seed"} <= set(ell.columns)
        assert len(t[f"b2_z{z:g}"]) == len(t[f"fourier_z{z:g}"]) == 3 + int(not size["exact"].iloc[-1])
        ze = t[f"z_eff_z{z:g}"]
        assert ze.loc[ze["tau"] == tau_m, "z_eff"].max() <= ze.loc[ze["tau"] == 0.0, "z_eff"].min()
    table = t["scaling_table"]
    assert table["z_target"].tolist() == [5.0, 6.0]
    np.testing.assert_allclose(table["tau_m_pred"], 2 * (table["z"] - 4) / table["z"], rtol=1e-12)
    assert set(t["scaling_laws"]["law"]) == {"L_m = A sqrt(N(z-4))", "tau_m_fit = A 2(z-4)/z",
                                             "tau_m_exact = A 2(z-4)/z"}
    st2, oc2 = run(studies.scaling_study, cfg, cache_dir=cache_dir)
    assert all(o.cached for o in oc2) and len(lp_calls) == n_packings_computed
    assert_same_tables(st, st2)
    assert st2.fits.keys() == {5.0, 6.0}


def test_one_packing_per_n_z_seed_across_studies(tmp_path):
    """The spread and the sweep plan the same packing task for (N, z, seed): the sweep reads
    the packing the spread computed (a fresh cache, so nothing else could have stored it)."""
    cfg = studies.study_config(N, [5.0], n_tau=3, seed=1, **SAMPLER)
    spread, oc1 = run(studies.spread_study, cfg, [1], sample_L=False, cache_dir=tmp_path)
    sweep, oc2 = run(studies.scaling_study, cfg, cache_dir=tmp_path)
    (pk1,) = [o for o in oc1 if o.task.kind == "packing"]
    (pk2,) = [o for o in oc2 if o.task.kind == "packing"]
    assert not pk1.cached and pk2.cached and pk2.task == pk1.task
    assert (sweep.tables["scaling_table"]["tau_m_exact"].item()
            == spread.tables["packings"]["tau_m_exact"].item())


def test_cli_spread_exact_only(cache_dir, tmp_path, capsys):
    args = ["spread", "--N", str(N), "--z", "5", "--seeds", "1", "2", "3", "--no-L", "--jobs", "1",
            "--cache-dir", str(cache_dir), "--out", str(tmp_path)]
    assert main(args) == 0
    out = capsys.readouterr()
    assert "tau_m_ratio" in out.out and "L_stderr" not in out.out
    assert out.err.count("# packing N=64 z=5") == 3
    per = pd.read_csv(tmp_path / "packings.csv")
    assert len(per) == 3 and "L" not in per.columns
    comb = pd.read_csv(tmp_path / "combined.csv")
    assert comb.loc[comb.quantity == "tau_m_exact", "K"].item() == 3
    assert main(args) == 0
    assert capsys.readouterr().err.count("from cache") == 3
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "packings.csv"), per)


def test_cli_scaling_writes_every_table(cache_dir, tmp_path, capsys):
    assert main(["sweep", "--N", str(N), "--z", "5", "--seed", "1", "--n-tau", "3",
                 "--n-steps", "1000", "--chains", "4", "--jobs", "1", "--cache-dir", str(cache_dir),
                 "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "tau_m_fit" in out and "L_m = A sqrt(N(z-4))" in out and "# z = 5" in out
    names = {p.stem for p in tmp_path.glob("*.csv")}
    assert names == {"scaling_table", "scaling_laws", "size_z5", "ellipse_z5", "fourier_z5", "b2_z5",
                     "z_eff_z5"}
    assert len(pd.read_csv(tmp_path / "size_z5.csv")) == 4


def test_figure_names_still_go_to_the_figure_parser(capsys):
    with pytest.raises(SystemExit) as e:
        main(["fig9"])
    assert e.value.code == 2 and "unknown figure" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["spread", "--N", str(N), "--z", "5", "--jobs", "0"])
    assert e.value.code == 2 and "--jobs must be >= 1" in capsys.readouterr().err


def test_python_m_paper_figs_spread(cache_dir):
    r = subprocess.run([sys.executable, "-m", "paper_figs", "spread", "--N", str(N), "--z", "5",
                        "--seeds", "1", "--no-L", "--jobs", "1", "--cache-dir", str(cache_dir)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "tau_m_ratio" in r.stdout and "# packing N=64 z=5 seed=1" in r.stderr


def test_cli_exit_status_of_bad_options_and_failed_tasks(cache_dir, capsys):
    common = ["--N", str(N), "--jobs", "1", "--cache-dir", str(cache_dir)]
    assert main(["sweep", *common, "--z", "5", "--n-tau", "1"]) == 2
    assert "n_tau must be an integer >= 2" in capsys.readouterr().err
    # tau below tau_min: F_tau is empty, the ensemble fails and the study says which
    assert main(["spread", *common, "--z", "5", "--seeds", "1", "--tau", "-5", "--n-steps", "100"]) == 1
    err = capsys.readouterr().err
    assert "1 of 1 ensembles failed: z=5 tau=-5" in err and "FAILED" in err
