"""The friction figure end to end at tiny sizes: tasks, tables, files."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _tiny_build import tiny_figure

from paper_figs import fig_friction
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
