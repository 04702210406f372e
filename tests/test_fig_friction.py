"""The friction figure end to end at tiny sizes: tasks, tables, files."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _tiny_build import tiny_figure

from paper_figs import fig_friction
from paper_figs.run.config import tiny_config


def test_settings_enter_the_task_keys():
    cfg = tiny_config()
    s = fig_friction.settings_for(cfg)
    tasks = fig_friction._sample_tasks(cfg, s)
    assert len({t.key for t in tasks}) == len(tasks) == len(s.sample_mus) * len(s.tau_fractions)
    other = fig_friction._sample_tasks(cfg, fig_friction.FrictionSettings(time_budget=2.0))
    assert {t.key for t in tasks}.isdisjoint(t.key for t in other)
    assert all(t.inputs()["kind"] == "friction_sample" for t in tasks)
    y = fig_friction._yield_tasks(cfg, s)[0]
    assert y.inputs()["mus"][-1] == "inf"


@pytest.mark.slow
def test_tiny_friction_build(tmp_path):
    cfg = tiny_config()
    st = tiny_figure("friction", fig_friction, tmp_path, cfg)
    t = st.result.tables
    a = t["a_tau_m_of_mu"]
    assert set(a["mu"]) == set(fig_friction.settings_for(cfg).mus)
    for z, d in a.groupby("z_target"):
        tau = d.sort_values("mu")["tau_m"].to_numpy()
        assert np.all(np.diff(tau) >= -1e-9)            # tau_m grows with mu
    c = t["c_L_of_tau"]
    assert np.all(np.isfinite(c["L"])) and set(c["mu"]) == {0.0, 1.0}
    d = t["d_mobilisation"]
    assert np.all((d["mobilisation"] >= 0) & (d["mobilisation"] <= 1))
    assert (tmp_path / "report.md").exists()
    assert not math.isnan(float(a[a["mu"] == 0.0]["tau_m"].iloc[0]))
