"""The tail figure end to end at tiny sizes: tasks, tables, files."""

from __future__ import annotations

import dataclasses
import types

import numpy as np
import pytest
from _tiny_build import tiny_figure

from paper_figs import fig_tails
from polytope import Polytope
from paper_figs.run.config import tiny_config


def test_settings_enter_the_task_keys():
    cfg = tiny_config()
    s = fig_tails.Settings.preset("tiny")
    assert fig_tails.Settings.preset("quick").floor == 1e-10
    pk = fig_tails.packings(cfg, s)[0]
    assert fig_tails.tasks(cfg, s) == [] and (pk.N, pk.z) == (cfg.N, s.z)
    a = fig_tails.TailTask(pk, 0.0, "all", 0, s)
    b = fig_tails.TailTask(pk, 0.0, "all", 0, s.replace(floor=1e-6))
    c = fig_tails.TailTask(pk, 0.0, "all", 1, s)
    d = fig_tails.TailTask(pk, 0.0, "all", 0, fig_tails.Settings(levels=((1e-5, 9), (None, 3))))
    assert len({a.key, b.key, c.key, d.key}) == 4
    assert a.inputs()["kind"] == "tail_part" and a.packing_key == pk.key
    assert a.inputs()["settings"]["levels"][-1][0] is None        # JSON-like: lists, None for the floor
    # what only compute reads is not in the key; z enters it through the packing
    for change in (dict(max_abs_z=3.0), dict(f_fit=1.5), dict(census_rel=0.2), dict(check_census_rel=0.5),
                   dict(Ns=(64, 256)), dict(window=5)):
        assert fig_tails.TailTask(pk, 0.0, "all", 0, s.replace(**change)).key == a.key
    assert set(s.inputs()) == {f.name for f in dataclasses.fields(s)} - set(s.COMPUTE_ONLY)
    assert fig_tails.packings(cfg, s.replace(z=6.0))[0].key != pk.key


def test_own_tasks_are_parts_of_every_case():
    cfg = tiny_config()
    s = fig_tails.Settings.preset("tiny")
    seen = []
    data = types.SimpleNamespace(packing_of=seen.append)
    own = fig_tails.own_tasks(cfg, s, data)
    assert len(own) == s.parts * (len(s.Ns) + 2) and len({t.key for t in own}) == len(own)
    assert {(t.axis, t.tau_fraction) for t in own} == {("all", 0.0), ("major", s.shear_fraction),
                                                      ("minor", s.shear_fraction)}
    assert {p.key for p in seen} == {p.key for p in fig_tails.packings(cfg, s)}


def test_parts_share_out_the_design():
    from analysis.tails import design_tail

    rng = np.random.default_rng(0)
    d = design_tail(rng.normal(1, 0.1, 40), 0.3 * np.exp(rng.normal(0, 0.3, 40)), floor=1e-20,
                    levels=((1e-6, 8), (None, 4)), rng=2)
    parts = [fig_tails._share(d, k, 2) for k in range(2)]
    assert sorted(parts[0] + parts[1]) == list(range(len(d["contacts"])))
    cost = [(-np.log(d["p_levels"][d["deepest"][p]])).sum() for p in parts]
    assert abs(cost[0] - cost[1]) <= -np.log(d["p_levels"][-1])    # balanced to within one deepest contact


def _box(u):
    """``{x_i + x_{i+k} = u_i, x >= 0}`` in R^(2k): each coordinate's maximum is its ``u``."""
    k = len(u)
    return Polytope(np.hstack([np.eye(k), np.eye(k)]), np.asarray(u, float))


def test_lp_maxima_of_the_figure_on_an_exact_polytope():
    """The figure's LP maxima on a polytope whose every coordinate's maximum is known, all of them at small
    N, the proxy's top ranks and a random share at large N (the others unknown: inf)."""
    from paper_figs import fig_tails
    from paper_figs.run.config import tiny_config
    from paper_figs.run.plan import PackingTask

    u = np.array([1.5, 2.5, 4.0, 3.0, 6.0])
    P = _box(u)
    live = np.arange(5)
    m, sd = np.full(5, 1.0), np.array([0.2, 0.3, 0.5, 0.25, 0.4])
    s = fig_tails.Settings.preset("tiny")
    task = fig_tails.TailTask(PackingTask(64, 5.0, 0, tiny_config().potential), 0.0, "all", 0, s)
    lp = fig_tails._lp_maxima(task, P, live, m, sd, 1e-10)
    assert lp["f_max"] == pytest.approx(u, rel=1e-9) and lp["lp_failed"] == 0 and lp["lp_solved"].tolist() == [0, 1, 2, 3, 4]
    big = fig_tails.TailTask(PackingTask(1024, 5.0, 0, tiny_config().potential), 0.0, "all", 0,
                             s.replace(lp_top=2, lp_random=1))
    lp = fig_tails._lp_maxima(big, P, live, m, sd, 1e-10)
    solved = np.isfinite(lp["f_max"])
    assert solved.sum() == 3 and lp["f_max"][solved] == pytest.approx(u[solved], rel=1e-9)
    assert solved[[2, 4]].all()                      # the proxy's two largest sd: its top ranks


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
    fits = t["c_fits"]
    assert len(fits) == 12 and set(fits["range"]) == {"f >= 2", "beyond the census"}
    assert set(fits["form"]) == {"stretched", "shifted_gaussian"}
    cut = t["g_cutoff"]
    assert len(cut) == 3 and cut["lp_all"].all() and (cut["lp_failed"] == 0).all()   # N = 64: every contact's LP
    for r in cut.itertuples():
        rows = p[(p["axis"] == r.axis) & (p["N"] == r.N)]
        # no contact force exceeds its LP maximum: P vanishes beyond the largest one
        assert rows["f_lo"].max() < r.f_max_N
        assert np.allclose(rows["f_over_fmax"], rows["f"] / r.f_max_N)
    loc = t["f_local_exponent"]
    assert set(loc["axis"]) == {"all", "major", "minor"}
    assert np.all(np.isfinite(loc["a"])) and np.all(loc["a_stderr"] > 0) and (loc["f"] >= 2).all()
    assert (tmp_path / "report.md").exists()
