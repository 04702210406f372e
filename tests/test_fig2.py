"""Fig. 2 at tiny sizes: its settings, its tasks, its tables and panels."""

from __future__ import annotations

import numpy as np
import pytest
from _tiny_build import draw_into_own_figure, tiny_figure

from paper_figs import fig2
from paper_figs.run.config import default_config, tiny_config
from paper_figs.run.plan import Tau


def test_the_settings_choose_the_tasks():
    paper, tiny = fig2.Settings(), fig2.Settings.preset("tiny")
    assert fig2.Settings.preset("quick") == paper
    cfg = default_config()
    # panel (c)'s tau is one of panel (b)'s: one ensemble, not two
    assert [n.tau for n in fig2.tasks(cfg, paper)] == [Tau.abs(t) for t in (0.0, 0.1, 0.2, 0.3)]
    assert [n.tau for n in fig2.tasks(tiny_config(), tiny)] == [Tau.abs(0.0), Tau.abs(0.2)]
    other = fig2.tasks(cfg, paper.replace(b_taus="0, 0.15", c_tau="0.25", z="6"))
    assert [(n.z, n.tau) for n in other] == [(6.0, Tau.abs(0.0)), (6.0, Tau.abs(0.15)), (6.0, Tau.abs(0.25))]
    assert all(n.observables == fig2.OBSERVABLES for n in other)


@pytest.mark.slow
def test_tiny_fig2_build(tmp_path, monkeypatch):
    cfg = tiny_config()
    s = fig2.Settings.preset("tiny")
    st = tiny_figure("fig2", fig2, tmp_path, cfg)
    t = st.result.tables
    assert sorted(t["b_density"]["tau_requested"].unique()) == list(s.b_taus)
    prof = t["c_profiles"]
    assert np.allclose(prof["tau_requested"], s.c_tau)
    assert np.allclose(sorted(prof["phi"].unique()), [np.pi / 4, 3 * np.pi / 4])   # the bins of c_phis
    assert set(t["c_shape"]["axis"]) == {"major", "minor"}
    assert len(t["d_p_f_shape"]) == len(fig2.tasks(cfg, s))
    monkeypatch.chdir(tmp_path)
    axes = draw_into_own_figure(fig2, st.result)
    shown = [k for k in range(1, fig2.N_MAPS + 1) if axes[f"b{k}"].get_visible()]
    assert shown == list(range(1, len(s.b_taus) + 1))               # one map per tau, the rest hidden
    assert axes["c"].has_data() and axes["d"].has_data() and axes["e"].get_yscale() == "log"
