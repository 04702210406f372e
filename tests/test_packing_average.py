"""Packing averages in Figs. 1(a), 3 and 4(a): the mean tables against numpy, the sampled packings
(the build's own first, then the spread packings), unchanged tasks with one packing, --packings."""

import types

import numpy as np
import pandas as pd
import pytest

from analysis.errors import InvalidInputError
from analysis.packing_average import (BAR_FROM_SIZES, BAR_POOLED, BAR_TWO_LEVEL, BAR_UNCONVERGED, BAR_UNKNOWN,
                                      mean_rows, packing_mean)
from analysis.two_level import two_level
from paper_figs import cli, fig1, fig3, fig4
from paper_figs.sweeps import bar_note
from paper_figs.run.cache import Cache
from paper_figs.run.config import default_config, quick_config, tiny_config
from paper_figs.errors import ConfigError
from paper_figs.run.executors import make_executor
from paper_figs.run.plan import Need, PackingTask, Tau, plan_packings, plan_samples


# --------------------------------------------------------------------- packing_mean

def test_packing_mean_against_hand_worked_values():
    d = pd.DataFrame(dict(z=[5.0, 5.0, 5.0, 6.0], seed=[0, 3, 9, 0], x=[1.0, 2.0, 4.0, 7.0],
                          x_stderr=[0.1, 0.2, 0.2, 0.5], ok=[True, True, True, True]))
    m = packing_mean(d, "x", by=("z",), ok="ok")
    a, b = m.iloc[0], m.iloc[1]
    # z = 5: sample variance ((4/3)^2 + (1/3)^2 + (5/3)^2) / 2 = 7/3 (descriptive columns)
    assert a["K"] == 3 and a["sd"] == pytest.approx(np.sqrt(7 / 3), rel=1e-14)
    assert a["sem"] == pytest.approx(np.sqrt(7 / 3) / np.sqrt(3), rel=1e-14)
    assert a["sampling_stderr"] == pytest.approx(np.sqrt(0.01 + 0.04 + 0.04) / 3, rel=1e-14)
    # the mean and its error are the two-level estimate's
    r = two_level([1.0, 2.0, 4.0], [0.1, 0.2, 0.2])
    v = 1.0 / (np.array([0.01, 0.04, 0.04]) + r.tau2)
    assert a["mean"] == pytest.approx(np.sum(v * [1.0, 2.0, 4.0]) / np.sum(v), rel=1e-12)
    assert a["mean_error"] == pytest.approx(r.mean_stderr, rel=1e-14)
    assert a["between_sd"] == pytest.approx(r.between_sd) and a["between_sd_lo"] < a["between_sd"] < \
        a["between_sd_hi"]
    assert a["mean_lo"] < a["mean"] < a["mean_hi"]
    assert a["mean_error_is"] == BAR_TWO_LEVEL and a["converged"] and a["seeds"] == "0 3 9"
    # one packing and nothing to predict its spread from: the error is unknown, not the sampling error
    assert b["K"] == 1 and np.isnan(b["sd"]) and np.isnan(b["sem"]) and np.isnan(b["mean_error"])
    assert b["mean"] == 7.0 and b["sampling_stderr"] == 0.5 and b["mean_error_is"] == BAR_UNKNOWN


def test_one_packing_takes_its_spread_from_other_sizes_or_a_pooled_key():
    rng = np.random.default_rng(5)
    rows = []
    for N, K in ((64, 6), (256, 6), (1024, 1)):
        for k in range(K):
            rows.append(dict(N=N, z=5.0, seed=k, x=1.0 + 0.8 * N ** -0.5 * rng.standard_normal(),
                             x_stderr=1e-4))
    d = pd.DataFrame(rows)
    m = packing_mean(d, "x", by=("N", "z"), size="N").set_index("N")
    f = np.polyfit(np.log([64, 256]), np.log(m.loc[[64, 256], "between_sd"]), 1)   # two points: exact
    pred = np.exp(np.polyval(f, np.log(1024)))
    one = m.loc[1024]
    assert one["mean_error_is"].startswith(BAR_FROM_SIZES) and "N = 64 256" in one["mean_error_is"]
    assert one["between_sd"] == pytest.approx(pred, rel=1e-9)
    assert one["mean_error"] == pytest.approx(np.hypot(1e-4, pred), rel=1e-9)
    # pooled over tau at one z: variance weighted by K - 1
    p = pd.DataFrame(dict(z=5.0, t=[0.1, 0.1, 0.1, 0.5, 0.5, 0.9], seed=[0, 1, 2, 0, 1, 0],
                          x=[1.0, 1.2, 0.9, 2.0, 2.3, 3.0], x_stderr=0.0))
    q = packing_mean(p, "x", by=("z", "t"), borrow="t").set_index("t")
    tau2 = (2 * np.var([1.0, 1.2, 0.9], ddof=1) + 1 * np.var([2.0, 2.3], ddof=1)) / 3
    assert q.loc[0.9, "mean_error_is"] == BAR_POOLED + " t = 0.1 0.5"
    assert q.loc[0.9, "mean_error"] == pytest.approx(np.sqrt(tau2), rel=1e-12)
    with pytest.raises(InvalidInputError, match="borrow='w'"):
        packing_mean(p, "x", by=("z", "t"), borrow="w")


def test_packing_mean_of_an_unconverged_packing_has_no_error_and_exact_values_none_from_sampling():
    d = pd.DataFrame(dict(z=[5.0, 5.0], seed=[0, 1], x=[1.0, 3.0], x_stderr=[0.1, np.inf],
                          t=[0.2, 0.3], ok=[True, False]))
    m = packing_mean(d, ["x", "t"], by=("z",), ok="ok", stderr={"t": None})
    x, t = mean_rows(m, "x").iloc[0], mean_rows(m, "t").iloc[0]
    assert not x["converged"] and x["mean_error"] == np.inf and x["sampling_stderr"] == np.inf
    assert x["mean_error_is"] == BAR_UNCONVERGED
    assert x["sem"] == pytest.approx(1.0, rel=1e-14)        # the spread is still measured
    assert t["sampling_stderr"] == 0.0 and t["sd"] == pytest.approx(np.std([0.2, 0.3], ddof=1))
    assert not t["converged"]                                # a packing's run did not converge
    with pytest.raises(InvalidInputError, match="twice"):
        packing_mean(d.assign(seed=[4, 4]), "x", by=("z",))
    with pytest.raises(InvalidInputError, match="no column 'y'"):
        packing_mean(d, "y", by=("z",))
    with pytest.raises(InvalidInputError, match="quantity 'y'"):
        mean_rows(m, "y")


# --------------------------------------------------------------------- configuration

def test_sample_seeds_are_the_own_seed_then_the_spread_seeds():
    for make in (default_config, quick_config):
        c = make()
        assert c.sample_packings == 4 and c.sample_seeds() == (c.seed,) + c.spread_seeds()[:3]
        assert not c.single_packing
    c = tiny_config()
    assert c.sample_packings == 1 and c.sample_seeds() == (c.seed,)
    c = quick_config(seed=4, sample_packings=3)
    assert c.sample_seeds() == (4,) + c.spread_seeds()[:2]
    with pytest.raises(ConfigError, match="sample_packings"):
        default_config(sample_packings=0)
    with pytest.raises(ConfigError, match="sample_packings = 4.*1 \\+ spread_packings = 3"):
        tiny_config(sample_packings=4)
    with pytest.raises(ConfigError, match="single_packing"):
        tiny_config(single_packing="yes")


def _fake_tau_m(config, seeds):
    return {(float(z), s): 0.9 * 2 * (z - 4) / z * (1 + 0.01 * k) for z in config.z_values
            for k, s in enumerate(seeds)}


def test_one_packing_plans_the_tasks_of_a_build_without_packing_averages():
    """K_s = 1: the needs are the one-packing needs, and their tasks' inputs (hence cache keys)
    are those planned from them; K_s = 2 adds tasks on the first spread packing only."""
    cfg = default_config(sample_packings=1)
    s1, s3, s4 = (m.Settings.preset(cfg.name) for m in (fig1, fig3, fig4))
    old = {"fig4": [Need(float(z), Tau.frac(f), fig4.OBSERVABLES) for z in cfg.z_values for f in cfg.tau_fractions],
           "fig3": [Need(float(z), Tau.abs(t), fig3.OBSERVABLES) for z, t in zip(s3.z, s3.tau)]}
    assert fig4.tasks(cfg, s4) == old["fig4"] and fig3.tasks(cfg, s3) == old["fig3"]
    tm = {float(z): v for (z, s), v in _fake_tau_m(cfg, [cfg.seed]).items()}
    one = plan_samples(cfg, fig4.tasks(cfg, s4) + fig3.tasks(cfg, s3) + fig1.tasks(cfg, s1), tm)[0]
    base = plan_samples(cfg, old["fig4"] + old["fig3"] + fig1.tasks(cfg, s1), tm)[0]
    assert [t.inputs() for t in one] == [t.inputs() for t in base]
    assert [t.key for t in one] == [t.key for t in base]
    assert {t.packing for t in one} == {PackingTask(cfg.N, float(z), cfg.seed, cfg.potential) for z in cfg.z_values}
    two = cfg.replace(sample_packings=2)
    needs2 = fig4.tasks(two, s4) + fig3.tasks(two, s3) + fig1.tasks(two, s1)
    tasks2 = plan_samples(two, needs2, _fake_tau_m(two, two.sample_seeds()))[0]
    first = [t for t in tasks2 if t.packing.seed == cfg.seed]
    assert sorted(t.key for t in first) == sorted(t.key for t in one)
    other = {t.packing for t in tasks2} - {t.packing for t in one}
    assert other == {PackingTask.of(cfg, z, seed=cfg.spread_seeds()[0]) for z in cfg.z_values}
    assert other <= set(fig4.packings(cfg, s4))               # already built for the spread
    # every point again on the second packing (the snapshots of Fig. 1b-d are points of the
    # sweep), which draws no snapshot
    assert len(tasks2) == 2 * len(one)
    assert not any("snapshot" in t.observables for t in tasks2 if t.packing.seed != cfg.seed)
    assert any("snapshot" in t.observables for t in first)
    pk = plan_packings(two, needs2)
    assert [p.seed for p in pk[:len(cfg.z_values)]] == [cfg.seed] * len(cfg.z_values)


# --------------------------------------------------------------------- command line

def test_packings_options_reach_the_config(monkeypatch):
    seen = {}
    monkeypatch.setattr(cli, "build", lambda names, config, **kw: seen.setdefault("c", config) and
                        types.SimpleNamespace(report=None, wall_seconds=0.0, statuses=[], exit_code=0))
    cli.main(["--no-cache", "--jobs", "1", "--packings", "3", "fig4"])
    c = seen.pop("c")
    assert c.sample_packings == 3 and not c.single_packing
    cli.main(["--no-cache", "--jobs", "1", "--quick", "--packings", "4", "--single-packing", "fig3"])
    c = seen.pop("c")
    assert c.sample_packings == 4 and c.single_packing and c.name == "quick"
    cli.main(["--no-cache", "--jobs", "1", "--quick", "--spread-packings", "5", "--packings", "6"])
    assert seen.pop("c").sample_packings == 6
    cli.main(["--no-cache", "--jobs", "1"])
    assert seen.pop("c").sample_packings == 4


@pytest.mark.parametrize("argv", [["--packings", "0"], ["--packings", "-1"], ["--packings", "10"],
                                  ["--quick", "--packings", "5"], ["--packings", "2", "--spread-packings", "0"],
                                  ["--packings", "1.5"]])
def test_bad_packings_exit_2_naming_the_option(argv, capsys):
    with pytest.raises(SystemExit) as e:
        cli.parse_args(argv)
    assert e.value.code == 2
    assert "--packings" in capsys.readouterr().err


def test_help_documents_the_packings_options(capsys):
    with pytest.raises(SystemExit):
        cli.parse_args(["--help"])
    out = capsys.readouterr().out
    assert "--packings" in out and "--single-packing" in out


# --------------------------------------------------------------------- a tiny build, K_s = 2

def _tiny():
    """One z, the two tau of Fig. 3 and three fractions of tau_m, on two packings of N = 64."""
    return tiny_config(z_values=(5.0,), n_steps=3000, sample_packings=2, spread_packings=2)


#: The settings of :func:`_tiny`'s figures: every point at its one z.
TINY_SETTINGS = {"fig1": {"network_z": (5.0, 5.0, 5.0), "network_tau_fractions": (0.0, 0.5, 0.5)},
                 "fig3": {"z": (5.0, 5.0), "tau": (0.0, 0.2)}}


@pytest.fixture(scope="module")
def build_two(tmp_path_factory):
    cfg = _tiny()
    tmp = tmp_path_factory.mktemp("pavg")
    with make_executor(1) as ex:
        s = cli.build(["fig1", "fig3", "fig4"], cfg, out_dir=tmp / "out", cache=Cache(tmp / "cache"),
                      executor=ex, settings=TINY_SETTINGS)
    return cfg, s, tmp


def _check_mean(mean, per, by, value, se=None, ok="converged"):
    """Every row of a packing-mean table against the per-packing rows it averages."""
    n = 0
    for _, r in mean[mean["quantity"] == value].iterrows():
        g = per
        for c in by:
            g = g[np.isclose(g[c], r[c])] if g[c].dtype.kind == "f" else g[g[c] == r[c]]
        x = g[value].to_numpy(float)
        assert len(x) == r["K"] == 2 and sorted(g["seed"]) == sorted(int(s) for s in r["seeds"].split())
        assert r["sd"] == pytest.approx(np.std(x, ddof=1), rel=1e-12, abs=1e-15)
        assert r["sem"] == pytest.approx(np.std(x, ddof=1) / np.sqrt(2), rel=1e-12, abs=1e-15)
        s = np.zeros(2) if se is None else g[se].to_numpy(float)
        s = np.where(np.isnan(s), np.inf, s)        # an unknown error is no error
        assert r["sampling_stderr"] == pytest.approx(np.sqrt(np.sum(s**2)) / 2, rel=1e-12, abs=1e-15)
        conv = bool(np.all(g[ok])) if ok else True
        if conv and np.all(np.isfinite(s)):
            r2 = two_level(x, s)
            assert r["mean"] == pytest.approx(r2.mean, rel=1e-12, abs=1e-15)
            assert r["mean_error"] == pytest.approx(r2.mean_stderr, rel=1e-12, abs=1e-15)
        else:
            assert r["mean_error"] == np.inf
        n += 1
    assert n > 0
    return n


def test_a_build_on_two_packings_reuses_the_spread_packing_and_averages_over_both(build_two):
    cfg, s, tmp = build_two
    assert {x.name: x.state for x in s.statuses} == {"fig1": "built", "fig3": "built", "fig4": "built"}, \
        {x.name: x.reason() for x in s.statuses}
    second = cfg.spread_seeds()[0]
    assert {t.packing.seed for t in s.sample_tasks} == {cfg.seed, second}
    # no packing beyond the own one and the spread packings
    assert {(t.z, t.seed) for t in s.packing_tasks} == {(5.0, cfg.seed)} | {(5.0, x) for x in cfg.spread_seeds()}
    res = {x.name: x.result for x in s.statuses}
    t4, t3, t1 = res["fig4"].tables, res["fig3"].tables, res["fig1"].tables
    L = t4["a_L_of_tau"]
    assert sorted(set(L["seed"])) == sorted({cfg.seed, second}) and (L["K_s"] == 2).all()
    assert _check_mean(t4["a_L_of_tau_mean"], L, ("z", "tau_frac"), "L", "L_stderr", ok="ok") == 3
    _check_mean(t4["a_L_of_tau_mean"], L, ("z", "tau_frac"), "tau", ok="ok")
    ell = t4["a_ellipse_fits"]
    assert (ell["dof"] == 0).all()      # two points below tau_m: the Birge factor is undefined
    _check_mean(t4["a_ellipse_fits_mean"], ell, ("z_target",), "L_m", "L_m_stderr", ok=None)
    fb = t3["ab_fbar"]
    assert _check_mean(t3["ab_fbar_mean"], fb, ("z_target", "tau_target", "phi"), "fbar", "fbar_stderr") \
        == 2 * cfg.n_phi_bins
    _check_mean(t3["cd_b2_mean"], t3["cd_b2"], ("z_target", "tau_target"), "b2", "b2_stderr_scaled")
    _check_mean(t3["cd_b2_mean"], t3["cd_b2"], ("z_target", "tau_target"), "b2_contacts", "b2_contacts_stderr")
    per = t1["a_tau_m_packings"]
    assert len(per) == 1 + cfg.spread_packings and per["sampled"].sum() == 2
    lp = mean_rows(t1["a_tau_m_mean"], "tau_m_LP").iloc[0]
    assert lp["K"] == 3 and lp["mean"] == pytest.approx(per["tau_m_LP"].mean(), rel=1e-13)
    assert lp["sem"] == pytest.approx(per["tau_m_LP"].std(ddof=1) / np.sqrt(3), rel=1e-12)
    assert lp["sampling_stderr"] == 0.0
    _check_mean(t1["a_tau_m_mean"], per[per["sampled"]], ("z_target",), "tau_m_fit", "tau_m_fit_stderr", ok=None)
    # each figure's section says what its error bars hold; the report header states K_s
    text = (tmp / "out" / "report.md").read_text()
    assert "ensembles sampled on 2 packing(s) per z" in text and "--packings K for more" in text
    for name in ("fig3", "fig4"):
        assert any("K_s = 2 packings per z; error bar: the two-level error of the mean" in n for n in res[name].notes), name
    assert any("two-level error of the mean as error bar" in n for n in res["fig1"].notes)
    for name in ("fig1", "fig3", "fig4"):
        png = tmp / "out" / f"{name}.png"
        assert png.exists() and png.stat().st_size > 10_000


def test_single_packing_draws_the_own_packing_from_the_same_ensembles(build_two):
    cfg, s, tmp = build_two
    with make_executor(1) as ex:
        s1 = cli.build(["fig3", "fig4"], cfg.replace(single_packing=True), out_dir=tmp / "single",
                       cache=Cache(tmp / "cache"), executor=ex, settings=TINY_SETTINGS)
    assert s1.n_computed == 0 and all(x.state == "built" for x in s1.statuses)
    r3, r4 = (x.result for x in s1.statuses)
    assert r3.extra["single_packing"] and r4.extra["single_packing"]
    # the per-packing and mean tables are written either way
    for k in ("ab_fbar_mean", "cd_b2_mean"):
        pd.testing.assert_frame_equal(r3.tables[k], s.statuses[1].result.tables[k])
    fb, b2 = fig3.drawn_tables(r3)
    assert set(fb["seed"]) == {cfg.seed} and set(b2["seed"]) == {cfg.seed}
    assert any("--single-packing" in n for n in r4.notes)
    assert (tmp / "single" / "fig4.png").stat().st_size > 10_000


def test_one_packing_states_that_the_spread_is_not_measured(build_two):
    cfg, _, tmp = build_two
    with make_executor(1) as ex:
        s = cli.build(["fig4"], cfg.replace(sample_packings=1), out_dir=tmp / "one",
                      cache=Cache(tmp / "cache"), executor=ex)
    assert s.n_computed == 0 and s.statuses[0].state == "built"
    r = s.statuses[0].result
    assert any("the packing-to-packing spread is not measured" in n for n in r.notes)
    assert "spread is not measured, so the error of the mean is unknown" in bar_note(1, "fbar")
    m, L = r.tables["a_L_of_tau_mean"], r.tables["a_L_of_tau"]
    Lm = mean_rows(m, "L")
    assert (Lm["K"] == 1).all() and Lm["sd"].isna().all()
    assert Lm["mean_error"].isna().all() and (Lm["mean_error_is"] == BAR_UNKNOWN).all()
    np.testing.assert_array_equal(Lm["mean"], L.sort_values("tau")["L"])
