"""The tail figure end to end at tiny sizes: tasks, tables, files."""

from __future__ import annotations

import numpy as np
import pytest
from _tiny_build import tiny_figure

from paper_figs import fig_tails
from paper_figs.run.config import quick_config, tiny_config


def test_settings_enter_the_task_keys():
    cfg = tiny_config()
    s = fig_tails.settings_for(cfg)
    assert fig_tails.settings_for(quick_config()).floor == 1e-10
    pk = fig_tails.needs_packings(cfg)[0]
    a = fig_tails.TailTask(pk, 0.0, "all", 0, s)
    b = fig_tails.TailTask(pk, 0.0, "all", 0, fig_tails.TailSettings(floor=1e-5))
    c = fig_tails.TailTask(pk, 0.0, "all", 1, s)
    d = fig_tails.TailTask(pk, 0.0, "all", 0, fig_tails.TailSettings(levels=((1e-5, 9), (None, 3))))
    assert len({a.key, b.key, c.key, d.key}) == 4
    assert a.inputs()["kind"] == "tail_part" and a.packing_key == pk.key
    assert a.inputs()["settings"]["levels"][-1][0] is None        # JSON-like: lists, None for the floor


def test_parts_share_out_the_design():
    from analysis.tails import design_tail

    rng = np.random.default_rng(0)
    d = design_tail(rng.normal(1, 0.1, 40), 0.3 * np.exp(rng.normal(0, 0.3, 40)), floor=1e-20,
                    levels=((1e-6, 8), (None, 4)), rng=2)
    parts = [fig_tails._share(d, k, 2) for k in range(2)]
    assert sorted(parts[0] + parts[1]) == list(range(len(d["contacts"])))
    cost = [(-np.log(d["p_levels"][d["deepest"][p]])).sum() for p in parts]
    assert abs(cost[0] - cost[1]) <= -np.log(d["p_levels"][-1])    # balanced to within one deepest contact


@pytest.mark.slow
def test_tiny_tails_build(tmp_path):
    cfg = tiny_config()
    st = tiny_figure("tails", fig_tails, tmp_path, cfg)
    t = st.result.tables
    p = t["a_p_f"]
    assert set(p["axis"]) == {"all", "major", "minor"}
    assert p["P"].min() < 1e-3                   # well below the direct histogram's reach
    assert np.all(np.isfinite(p["lnP_stderr"]))
    chk = t["e_overlap_check"]
    assert len(chk) == 3 and (chk["distinct"] >= 1).all()
    assert (chk["check_max_abs_z"].dropna() < 5).all()     # the windowed P(f) agrees with the census
    c = t["d_contacts"]
    assert (c["n_windows"] >= 1).all() and set(c["reached"]) <= {"floor", "t_stop", "t_max", "max_windows"}
    assert set(p["source"]) == {"direct", "windowed"}
    assert len(t["c_fits"]) == 6 and set(t["c_fits"]["range"]) == {"f >= 2", "beyond the census"}
    assert (tmp_path / "report.md").exists()
