"""The friction figure end to end at tiny sizes: tasks, tables, files."""

from __future__ import annotations

import math
import sys
import types

import numpy as np
import pytest
from _tiny_build import tiny_figure

from paper_figs import fig_friction, friction_dem as fig_friction_dem
from paper_figs.run.config import tiny_config


def sample_tasks(cfg, s):
    return [t for t in fig_friction.own_tasks(cfg, s, None) if isinstance(t, fig_friction.FrictionSampleTask)]


def test_settings_enter_the_task_keys():
    cfg = tiny_config()
    s = fig_friction.Settings.preset("tiny")
    tasks = sample_tasks(cfg, s)
    assert len({t.key for t in tasks}) == len(tasks) == len(s.sample_mus) * len(s.tau_fractions)
    other = sample_tasks(cfg, fig_friction.Settings(time_budget=2.0))
    assert {t.key for t in tasks}.isdisjoint(t.key for t in other)
    assert all(t.inputs()["kind"] == "friction_sample" for t in tasks)
    y = [t for t in fig_friction.own_tasks(cfg, s, None) if isinstance(t, fig_friction.FrictionYieldTask)][0]
    assert y.inputs()["mus"][-1] == "inf"
    assert len(fig_friction.packings(cfg, s)) == len(cfg.z_values) and fig_friction.tasks(cfg, s) == []


def test_presets_and_the_derived_sample_z():
    q, t = fig_friction.Settings.preset("quick"), fig_friction.Settings.preset("tiny")
    assert (q.tau_fractions, q.time_budget, q.max_keep, q.n_phi_bins) == ((0.0, 0.45, 0.9), 30.0, 64, 10)
    assert (t.tau_fractions, t.time_budget, t.target_rel_error, t.max_keep, t.n_phi_bins, t.n_f_bins) == (
        (0.0, 0.5), 1.0, 0.05, 32, 6, 10)
    assert fig_friction.Settings.preset("paper") == fig_friction.Settings()
    cfg = tiny_config()
    assert fig_friction.sample_z(cfg, t) == 5.0                                   # the build has z = 5
    assert fig_friction.sample_z(cfg.replace(z_values=(4.5, 6.0)), t) == 4.5      # else its first z
    s6 = fig_friction.Settings.preset("tiny", sample_z="6")                      # command-line text
    assert s6.sample_z == 6.0 and fig_friction.sample_z(cfg, s6) == 6.0
    assert {tk.packing.z for tk in sample_tasks(cfg, s6)} == {6.0}
    assert fig_friction.Settings.preset("paper", mus="0, 1, inf").mus == (0.0, 1.0, math.inf)


@pytest.mark.slow
def test_tiny_friction_build(tmp_path):
    cfg = tiny_config()
    st = tiny_figure("friction", fig_friction, tmp_path, cfg)
    t = st.result.tables
    a = t["a_tau_m_of_mu"]
    assert set(a["mu"]) == set(fig_friction.Settings.preset("tiny").mus)
    for z, d in a.groupby("z_target"):
        tau = d.sort_values("mu")["tau_m"].to_numpy()
        assert np.all(np.diff(tau) >= -1e-9)            # tau_m grows with mu
    c = t["c_L_of_tau"]
    assert np.all(np.isfinite(c["L"])) and set(c["mu"]) == {0.0, 1.0}
    d = t["d_mobilisation"]
    assert np.all((d["mobilisation"] >= 0) & (d["mobilisation"] <= 1))
    assert (tmp_path / "report.md").exists()
    assert not math.isnan(float(a[a["mu"] == 0.0]["tau_m"].iloc[0]))
    e = t["e_dem_packings"]                 # the DEM panels: a row per packing, or none without LAMMPS
    try:
        import lammps  # noqa: F401
        assert sorted(e["mu"]) == sorted(fig_friction.Settings.preset("tiny").dem_mus)
        assert set(t["i_dem_typicality"]["statistic"]) >= {"chi2_fn", "dist2"}
    except ImportError:
        assert e.empty and st.result.extra["dem_empty"]


# ---------------------------------------------------------------- the DEM packings' panels

def dem_tasks(cfg, s, data=None):
    return [t for t in fig_friction.own_tasks(cfg, s, data) if isinstance(t, fig_friction_dem.DEMEnsembleTask)]


def test_dem_tasks_one_per_mu_and_seed_keyed_by_their_inputs(tmp_path):
    cfg = tiny_config()
    s = fig_friction.Settings.preset("tiny")
    tasks = dem_tasks(cfg, s)
    assert [(t.N, t.mu, t.seed) for t in tasks] == [(64, mu, 1) for mu in s.dem_mus]
    assert dem_tasks(cfg, fig_friction.Settings())[0].N == cfg.N           # None: the build's N
    # where the packings are kept is not an input: a build with a cache finds the same results
    with_cache = dem_tasks(cfg, s, types.SimpleNamespace(cache_root=tmp_path))
    assert [t.key for t in with_cache] == [t.key for t in tasks]
    assert with_cache[0].cache_dir == str(tmp_path / "dem") and tasks[0].cache_dir is None
    longer = dem_tasks(cfg, s.replace(dem_time_budget="2"))
    assert {t.key for t in tasks}.isdisjoint(t.key for t in longer)
    assert fig_friction.Settings.preset("tiny", dem_N="32").dem_N == 32


def test_without_lammps_the_dem_panels_say_so(monkeypatch):
    """A DEM task without LAMMPS returns its error; the figure's DEM tables are empty and the
    panels carry the message, the frictionless panels are unaffected."""
    monkeypatch.setitem(sys.modules, "lammps", None)
    cfg = tiny_config()
    s = fig_friction.Settings.preset("tiny")
    t = dem_tasks(cfg, s)[0]
    p = t.run()
    assert "DEMUnavailableError" in p["error"] and 'pip install -e ".[dem]"' in p["error"]
    data = types.SimpleNamespace(own_result=lambda task: p)
    dem, hist, typ, unc = fig_friction_dem.dem_tables(cfg, s, data)
    assert dem.empty and hist.empty and typ.empty and len(unc) == len(s.dem_mus)


def test_a_dem_packing_in_its_own_ensemble(tmp_path):
    """With LAMMPS: the task's packing is stable (z > 3, residuals within their bounds, the
    generalised isostatic count), its own q/p lies in its LP range, its space has the counted
    dimension, the histograms are densities and the typicality table has every statistic."""
    pytest.importorskip("lammps")
    cfg = tiny_config()
    s = fig_friction.Settings.preset("tiny", dem_mus="1")
    t = dem_tasks(cfg, s, types.SimpleNamespace(cache_root=tmp_path))[0]
    p = t.run()
    assert p["error"] == "" and p["residuals_within_bounds"] and p["isostatic_excess"] >= 0
    assert 3.0 < p["z"] < 4.2 and p["t_min"] <= p["t_dem"] <= p["t_max"]
    assert p["dim"] == p["dim_counted"] and len(list((tmp_path / "dem").glob("*.npz"))) == 1
    w = p["hist_mobilisation.hi"] - p["hist_mobilisation.lo"]
    assert float((p["hist_mobilisation.p_network"] * w).sum()) == pytest.approx(1.0, abs=1e-12)
    stats = {k.split(".")[1] for k in p if k.startswith("typ.")}
    assert stats == {"var_fn", "mobilisation", "near_cap", "chi2_fn", "chi2_mob", "dist2", "dist_along"}
    for st in stats:
        pct = p[f"typ.{st}.pct"]
        assert 0.0 <= pct <= 1.0
        assert math.isnan(p[f"typ.{st}.typical"]) != bool(p["converged"])
