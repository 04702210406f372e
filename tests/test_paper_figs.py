"""Tests of paper_figs: planning (union of needs, dedup, subsets), the build with injected
task functions, the command line, and one real end-to-end build at N = 64."""

import math
import re
import types
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from paper_figs import cli, fig1, fig2, fig3, fig4, fig_convergence
from paper_figs.run.cache import Cache
from functools import partial

from paper_figs.run import config as _config
from paper_figs.run.config import tiny_config

# The planning tests below are about the tasks of one packing per z: the presets with K_s = 1.
# Sampling on K_s > 1 packings (the presets' default) is tested in tests/test_packing_average.py.
default_config = partial(_config.default_config, sample_packings=1)
quick_config = partial(_config.quick_config, sample_packings=1)
from paper_figs.errors import ConfigError
from paper_figs.run.executors import make_executor
from paper_figs.report import FigureResult, fmt
from paper_figs.run.codecs import decode_sample, encode_sample, packing_from_payload
from analysis import tau_m_spread, tau_m_spread_fit
from paper_figs.run.plan import Need, Tau, plan_packings, plan_samples, plan_spread_packings, resolve
from paper_figs.sweeps import spread_packings_table

MODULES = {"fig1": fig1, "fig2": fig2, "fig3": fig3, "fig4": fig4, "convergence": fig_convergence}


def fake_tau_m(config, factor=0.9):
    # 0.9 x 2(z-4)/z: no absolute tau of Figs. 2, 3 coincides with a fraction of tau_m
    return {float(z): factor * 2 * (z - 4) / z for z in config.z_values}


def needs_of(mod, config, **overrides) -> list:
    """The sampled ensembles figure module ``mod`` asks for, with its settings for ``config``."""
    return cli.figure_tasks(mod, config, cli.figure_settings(mod, config, overrides))


def plan(names, config, factor=0.9):
    needs = [n for name in names for n in needs_of(MODULES[name], config)]
    return plan_samples(config, needs, fake_tau_m(config, factor))


# --------------------------------------------------------------------- planning

def test_fig4_alone_plans_one_task_per_z_and_tau_with_only_zeff():
    cfg = default_config()
    tasks, index, notes = plan(["fig4"], cfg)
    assert len(tasks) == len(cfg.z_values) * len(cfg.tau_fractions) == 40
    assert all(t.observables == frozenset({"zeff"}) for t in tasks)
    assert sum(t.endpoint for t in tasks) == len(cfg.z_values)     # tau = tau_m: the optimal face
    assert notes == []


def test_union_of_needs_is_deduplicated_and_carries_the_union_of_observables():
    cfg = default_config()
    t4, _, _ = plan(["fig4"], cfg)
    t14, idx, _ = plan(["fig1", "fig4"], cfg)
    assert len(t14) == len(t4)               # fig1's sweep and snapshot points are fig4's points
    snap = [t for t in t14 if "snapshot" in t.observables]
    assert len(snap) == len(fig1.Settings().network_z)
    assert all(t.observables == {"zeff", "snapshot"} for t in snap)
    assert all("zeff" in t.observables for t in t14)
    # every need maps to a planned point
    points = {t.point for t in t14}
    assert set(idx.values()) == points


def test_each_figure_requests_only_what_it_draws():
    cfg = default_config()
    assert {o for t in plan(["fig3"], cfg)[0] for o in t.observables} == {"fbar"}
    assert {o for t in plan(["fig2"], cfg)[0] for o in t.observables} == {"hist"}
    assert {o for t in plan(["convergence"], cfg)[0] for o in t.observables} == set()
    t2 = plan(["fig2"], cfg)[0]
    assert {t.packing.z for t in t2} == {5.0} and len(t2) == 4   # fig2c's tau = 0.2 is in fig2b
    t3 = plan(["fig3"], cfg)[0]
    assert {t.packing.z for t in t3} == {5.0, 6.0}
    assert [p.z for p in plan_packings(cfg, needs_of(fig3, cfg))] == [5.0, 6.0]


def test_all_figures_count_and_quick_is_smaller():
    cfg = default_config()
    tasks, _, notes = plan(list(MODULES), cfg)
    # 40 sweep points + fig2 (0.1, 0.2, 0.3 at z=5, 0 is shared) + fig3 (z=5: same as fig2;
    # z=6: 0.2, 0.4, 0.5, and 0.6 capped to 0.97 tau_m = 0.582) + the convergence ladder
    # (one task per point: warm-up then one continued rung per budget)
    assert len(tasks) == 40 + 3 + 4 + 2
    ladder = [t for t in tasks if t.ladder]
    assert len(ladder) == 2 and all(t.replicate == 1 for t in ladder)
    assert all(t.ladder == tuple(b * cfg.time_per_task for b in fig_convergence.Settings().budgets)
               for t in ladder)
    assert all(t.target_rel_error == cfg.target_rel_error for t in tasks)
    # every task carries the continuation cap (the optimal face at tau_m is sampled
    # too, when it is not a point); the first pass is time_per_task
    assert all(t.time_budget == cfg.time_per_task and t.max_time == cfg.max_time_per_task
               for t in tasks)
    assert notes == ["z = 6: tau = 0.6 is not below 0.97 tau_m = 0.582: capped to 0.97 tau_m"]
    # an absolute tau equal to a fraction of tau_m is one ensemble, not two
    coincide, _, _ = plan(list(MODULES), cfg, factor=1.0)   # tau_m(6) = 2/3: 0.4 = 0.6 tau_m
    assert len(coincide) == len(tasks) - 2
    q, _, _ = plan(list(MODULES), quick_config())
    assert len(q) < len(tasks)
    # and its worst-case sampling budget (every task up to its cap) is a small fraction
    cap = lambda ts: sum(t.max_time + sum(t.ladder) for t in ts)  # noqa: E731
    assert cap(q) < cap(tasks) / 20


def test_absolute_tau_beyond_the_cap_is_capped_and_reported():
    t, exact, note = resolve(Tau.abs(0.9), tau_m=0.5, cap=0.97)
    assert t == pytest.approx(0.485) and not exact and "capped" in note
    assert resolve(Tau.frac(1.0), 0.5, 0.97) == (0.5, True, "")
    assert resolve(Tau.frac(0.5), 0.5, 0.97) == (0.25, False, "")


def test_bad_needs_and_configs_are_named_errors():
    with pytest.raises(ConfigError, match="unknown observables"):
        Need(5.0, Tau.abs(0.1), frozenset({"histogram"}))
    with pytest.raises(ConfigError, match="z = 7.5"):
        plan_packings(default_config(), [Need(7.5, Tau.abs(0.0))])
    with pytest.raises(ConfigError, match="time_per_task"):
        default_config(time_per_task=0)
    with pytest.raises(ConfigError, match="z_values"):
        default_config(z_values=(3.5,))


# ------------------------------------------------ build with injected task functions

PACKED = []


def dummy_packing(task):
    PACKED.append(task)
    n = 8
    return {"positions": np.zeros((n, 2)), "radii": np.ones(n), "box": np.ones(2), "meta_json": "{}",
            "z_reached": task.z, "n_contacts": 20, "n_particles": n, "n_rattlers": 0,
            "tau_min": -0.3, "tau_max": 2 * (task.z - 4) / task.z, "f_at_tau_max": np.ones(20),
            "z_backbone_max": 4.0, "z_vertex_max": 3.9, "zero_in_interval": True,
            "yield_status": "OPTIMAL", "packing_seconds": 0.0,
            "yield_seconds": 0.0, "cpu_seconds": 0.0}


SAMPLED = []


def fake_result(L2: float, L2_stderr: float, dim: int):
    """A SampleResult with the given size (what the dummy task functions return)."""
    from polytope.sampling import SampleResult

    z = np.zeros(3)
    return SampleResult(method="dummy", chains=2, dim=dim, n_steps=10, n_samples=10, mean=z, var=z,
                        mean_stderr=z, mean_sq_distance=L2, mean_sq_distance_stderr=L2_stderr,
                        ess=1000.0, rhat=1.0, converged=True, stopped_by="n_steps", wall_time=0.01,
                        cpu_time=0.01, max_eq_residual=0.0, min_x=0.0)


def dummy_sample(task, packing):
    SAMPLED.append((task.packing.z, task.tau, task.observables))
    # the optimal face at tau_m is a point here: L = 0 exactly
    res = fake_result(0.0, 0.0, 0) if task.endpoint else fake_result(
        100.0 * (1 - (task.tau / task.tau_m) ** 2), 1.0, 3)
    return {**encode_sample(res), "tau": task.tau, "tau_m": task.tau_m, "z_reached": task.packing.z,
            "warnings": "", "passes": 1, "pass1_rhat": 1.0, "burn_in_cut_short": False,
            "sampler_cpu_time": 0.01, "sampler_wall_time": 0.01, "cpu_time": 0.01, "wall_time": 0.01}


def dummy_module(real):
    """A figure module with the real module's tasks and settings but a trivial compute and draw."""
    def compute(config, settings, data):
        vals = [data.get(n).L for n in real.tasks(config, settings)]
        return FigureResult(tables={"t": pd.DataFrame({"L": vals})}, max_rel_error=0.01,
                            max_rel_error_what="dummy")

    def layout(fig):
        return {"a": fig.add_subplot(1, 1, 1)}

    def draw(res, axes):
        axes["a"].plot(res.tables["t"]["L"])

    mod = types.SimpleNamespace(NAME=real.NAME, TITLE=real.TITLE, FIGSIZE=(2, 2), Settings=real.Settings,
                                tasks=real.tasks, compute=compute, layout=layout, draw=draw)
    if hasattr(real, "packings"):
        mod.packings = real.packings
    return mod


def run_dummy(names, tmp_path, cfg=None, modules=None):
    SAMPLED.clear()
    PACKED.clear()
    cfg = cfg or tiny_config()
    mods = modules or {n: dummy_module(MODULES[n]) for n in names}
    with make_executor(1) as ex:
        return cli.build(names, cfg, out_dir=tmp_path / "out", cache=Cache(tmp_path / "cache"), executor=ex,
                         figures=mods, packing_fn=dummy_packing, sample_fn=dummy_sample)


def test_subset_build_computes_only_the_needed_tasks(tmp_path):
    cfg = tiny_config()
    s = run_dummy(["fig3"], tmp_path, cfg)
    assert s.exit_code == 0 and s.statuses[0].state == "built"
    s3 = fig3.Settings.preset("tiny")
    want = set(zip(s3.z, s3.tau))
    assert {(z, round(t, 9)) for z, t, _ in SAMPLED} == want
    assert all(o == {"fbar"} for _, _, o in SAMPLED)
    assert s.n_packing_tasks == 2 and s.n_sample_tasks == len(want)
    assert (tmp_path / "out" / "fig3_t.csv").exists() and (tmp_path / "out" / "report.md").exists()


def test_second_build_comes_from_the_cache_and_a_superset_is_reused(tmp_path):
    run_dummy(["fig1", "fig4"], tmp_path)
    n_first = len(SAMPLED)
    assert n_first == len(plan(["fig1", "fig4"], tiny_config())[0])
    s = run_dummy(["fig4"], tmp_path)       # fig4's points were computed with zeff+snapshot
    assert SAMPLED == [] and s.n_computed == 0
    s = run_dummy(["fig4", "fig2"], tmp_path)    # only fig2's points are new (they carry hist)
    assert len(SAMPLED) == len(needs_of(fig2, tiny_config())) == 2
    # both fig2 points (tau = 0, 0.2 = 0.5 tau_m here) are fig4 points: one run serves both
    assert all(o == {"hist", "zeff"} for _, _, o in SAMPLED)
    assert s.n_sample_tasks == len(plan(["fig4"], tiny_config())[0])


# -------------------------------------------------------------------- command line

def test_help_documents_every_option(capsys):
    with pytest.raises(SystemExit) as e:
        cli.parse_args(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for opt in ("--quick", "--out", "--seed", "--jobs", "--scheduler", "--cache-dir", "--no-cache",
                "--time-per-task", "--max-time-per-task", "--rounding", "--spread-packings", "fig1",
                "convergence"):
        assert opt in out


@pytest.mark.parametrize("argv", [["fig9"], ["--jobs", "0"], ["--time-per-task", "-1"],
                                  ["--max-time-per-task", "0"],
                                  ["--time-per-task", "50", "--max-time-per-task", "40"],
                                  ["--spread-packings", "-1"], ["--spread-packings", "2.5"]])
def test_bad_command_lines_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as e:
        cli.parse_args(argv)
    assert e.value.code == 2


def test_fmt_keeps_nonfinite_values_visible():
    assert fmt(None) == "\u2014" and fmt(float("nan")) == "nan" and fmt(3) == "3"
    assert fmt(0.123456) == "0.1235"


# ------------------------------------------------------------ real end-to-end build

NUMBER = re.compile(r"(?<![\w.])[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?(?![\w.])")


def _infinite_errors(text: str):
    """``(line, True)`` for each report line with an infinite error: in a table, an ``inf`` in a
    column whose header names an error; elsewhere any ``inf``."""
    lines = text.splitlines()
    header = None
    for i, line in enumerate(lines):
        if line.startswith("|"):
            if i + 1 < len(lines) and lines[i + 1].startswith("|---"):
                header = [c.strip() for c in line.strip().strip("|").split("|")]
                continue
            if line.startswith("|---") or header is None:
                continue
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            errs = [c for h, c in zip(header, cells) if "err" in h.lower() or "sem" in h.lower()]
            # a row that flags its own run (a column ok / converged saying no) may carry inf
            flagged = any(h.lower() in ("ok", "converged") and c.lower() in ("no", "false")
                          for h, c in zip(header, cells))
            if not flagged and any(re.fullmatch(r"[-+]?inf", c) for c in errs):
                yield line, True
        else:
            header = None
            if re.search(r"\binf\b", line):
                yield line, True


def test_end_to_end_tiny_build_writes_every_file_with_finite_numbers(tmp_path):
    """The whole chain (packings, LPs, sampling, analysis, figures) at N = 64."""
    cfg = tiny_config()
    out = tmp_path / "figs"
    cache = Cache(tmp_path / "cache")
    with make_executor(1) as ex:
        s = cli.build(list(cli.FIGURE_NAMES), cfg, out_dir=out, cache=cache, executor=ex)
    st = {x.name: x for x in s.statuses}
    assert {n: x.state for n, x in st.items()} == {n: "built" for n in cli.FIGURE_NAMES}, \
        {n: x.reason() for n, x in st.items()}
    for n in cli.FIGURE_NAMES:
        for ext in ("png", "pdf"):
            p = out / f"{n}.{ext}"
            assert p.exists() and p.stat().st_size > 0, p
        assert list(out.glob(f"{n}_*.csv")), n          # one CSV per table
    text = (out / "report.md").read_text()
    assert not re.search(r"\b(nan|NaN)\b", text)
    # an infinite error is the sampler's verdict on a run that did not converge: it may
    # appear only on a line that flags that run (ok = NO) or an UNCERTAIN result; an
    # infinite value of a parameter (mu = inf, Coulomb friction without bound) is no error
    for line, bad in _infinite_errors(text):
        assert line.rstrip().endswith("| NO |") or "UNCERTAIN" in line or "unbounded" in line, line
    # (the git commit is a hash, which may read as a float: 743e728)
    numbers_text = "\n".join(ln for ln in text.splitlines() if "**git commit**" not in ln)
    nums = [float(x) for x in NUMBER.findall(numbers_text)]
    assert len(nums) > 200 and all(math.isfinite(x) for x in nums)
    assert "sketch" not in text and not re.search(r"[Pp]anel \([a-e]\)[^\n]{0,60}left out", text)  # all drawn
    for n in cli.FIGURE_NAMES:
        assert re.search(rf"^- {n}: built from \d+ ensemble", text, re.M), n
    # the summary and the claims table come first, each uncertain result is listed once
    heads = [h for h in re.findall(r"^#+ .*$", text, re.M)]
    assert heads[1] == "## Summary" and heads[2] == "### The paper's claims against this build"
    unc = re.findall(r"^- UNCERTAIN.*$", text, re.M)
    assert len(unc) == len(set(unc)) and text.count("UNCERTAIN") == len(unc)
    assert re.search(r"^- \*\*git commit\*\*: ", text, re.M) and "**numpy**" in text
    # one tidy CSV per table: a header, no column without a value
    for st_ in s.statuses:
        for name, df in st_.result.tables.items():
            if not len(df.columns):       # an empty table (e.g. no fit possible) has no CSV
                assert not (out / f"{st_.name}_{name}.csv").exists()
                continue
            d = pd.read_csv(out / f"{st_.name}_{name}.csv")
            assert len(d.columns) and not d.isna().all().any(), (st_.name, name)
    # the numbers the figures plot are finite, with finite errors
    L = pd.read_csv(out / "fig4_a_L_of_tau.csv")
    assert np.all(np.isfinite(L["L"].to_numpy()))
    assert np.all(L.loc[~L["exact"].astype(bool), "L_stderr"] > 0)     # never a zero error
    assert np.all(L.loc[L["exact"].astype(bool), "L"] == 0)
    # at tau_m: the optimal face, L = 0 exactly only when it is a single network
    ep = L[L["endpoint"].astype(bool)]
    ex = ep["exact"].astype(bool)
    assert len(ep) == len(cfg.z_values)
    assert np.all(ex == (ep["dim"].fillna(0) == 0)) and np.all((ep["L"] > 0) == ~ex)
    f3 = pd.read_csv(out / "fig3_ab_fbar.csv")
    assert np.all(np.isfinite(f3["fbar"].to_numpy()))
    # the tau_m spread: main + 2 extra packings per z; LP only, except where the yield figure
    # samples the face at tau_m on them (then they are packings of its ensembles)
    from paper_figs import fig_yield

    sampled_z = fig_yield.z_values(cfg, fig_yield.Settings.preset("tiny"))
    assert s.n_extra_packing_tasks == (len(cfg.z_values) - len(sampled_z)) * cfg.spread_packings
    per = pd.read_csv(out / "fig4_tau_m_spread_packings.csv")
    sp = pd.read_csv(out / "fig4_tau_m_spread.csv")
    assert list(sp["n_packings"]) == [1 + cfg.spread_packings] * len(cfg.z_values)
    assert len(set(per["seed"])) == 1 + cfg.spread_packings
    assert np.all(sp["tau_m_sd"] > 0) and np.all(np.isfinite(sp["tau_m_ratio_sem"]))
    for z in cfg.z_values:     # the main packing's tau_m is the one of the packings table
        assert sp.loc[sp["z_target"] == z, "tau_m_main"].iloc[0] == pytest.approx(
            per.loc[(per["z_target"] == z) & (per["role"] == "main"), "tau_m_exact"].iloc[0], rel=1e-12)
    assert "fig4 / tau_m_spread" in text and "fig4 / tau_m_spread_fit" in text
    # a rerun is served from the cache entirely
    with make_executor(1) as ex:
        s2 = cli.build(["fig4"], cfg, out_dir=tmp_path / "again", cache=Cache(tmp_path / "cache"), executor=ex)
    assert s2.n_computed == 0 and s2.statuses[0].state == "built"
    # --spread-packings 0: the old Fig. 4 (no extra packing, no spread tables, the other
    # tables unchanged), from the same cached ensembles
    with make_executor(1) as ex:
        s3 = cli.build(["fig4"], cfg.replace(spread_packings=0), out_dir=tmp_path / "nospread",
                       cache=Cache(tmp_path / "cache"), executor=ex)
    assert s3.n_computed == 0 and s3.n_extra_packing_tasks == 0 and s3.statuses[0].state == "built"
    t0, t2 = s3.statuses[0].result.tables, s2.statuses[0].result.tables
    assert not any(k.startswith("tau_m_spread") for k in t0)
    assert set(t2) == set(t0) | {"tau_m_spread", "tau_m_spread_fit", "tau_m_spread_packings"}
    for k in t0:
        pd.testing.assert_frame_equal(t0[k], t2[k])


# ------------------------------------------------- continuation, ladder, scheduling

def test_cap_and_rounding_are_validated_keyed_and_set_from_the_command_line(monkeypatch):
    with pytest.raises(ConfigError, match="max_time_per_task"):
        default_config(time_per_task=100.0, max_time_per_task=50.0)
    with pytest.raises(ConfigError, match="rounding"):
        default_config(rounding=3)
    cfg = default_config()
    assert cfg.max_time_per_task >= cfg.time_per_task and cfg.rounding is None
    needs = needs_of(fig4, cfg)
    base = plan_samples(cfg, needs, fake_tau_m(cfg))[0]
    for change in (dict(max_time_per_task=400.0), dict(rounding="pilot")):
        other = plan_samples(cfg.replace(**change), needs, fake_tau_m(cfg))[0]
        # every ensemble gets a new key (a stored result is never reused for a
        # different cap or rounding), the optimal faces at tau_m included
        assert all(a.key != b.key for a, b in zip(base, other))
    seen = {}
    monkeypatch.setattr(cli, "build", lambda names, config, **kw: seen.setdefault("c", config) and
                        types.SimpleNamespace(report=None, wall_seconds=0.0, statuses=[], exit_code=0))
    cli.main(["--no-cache", "--out", "/nonexistent-unused", "--jobs", "1", "--max-time-per-task", "500",
              "--rounding", "pilot"])
    assert seen["c"].max_time_per_task == 500.0 and seen["c"].rounding == "pilot"
    seen.clear()
    cli.main(["--no-cache", "--jobs", "1", "--time-per-task", "400"])   # the cap follows a longer first pass
    assert seen["c"].time_per_task == 400.0 and seen["c"].max_time_per_task == 400.0


def test_tasks_are_submitted_longest_first(tmp_path):
    run_dummy(["fig4"], tmp_path)
    cfg = tiny_config()
    tasks = {(t.packing.z, round(t.tau, 9)): t for t in plan(["fig4"], cfg, factor=1.0)[0]}
    order = [tasks[(z, round(t, 9))].cost_hint() for z, t, _ in SAMPLED if (z, round(t, 9)) in tasks]
    assert len(order) == len(SAMPLED) and order == sorted(order, reverse=True)


@pytest.fixture(scope="module")
def tiny_packing():
    from paper_figs.run.plan import PackingTask
    from paper_figs.run.workers import run_packing_task
    return run_packing_task(PackingTask(64, 5.0, 0))


def _sample_task(cfg, pk, frac=0.5):
    tm = {5.0: float(pk["tau_max"])}
    tasks, index, _ = plan_samples(cfg, [Need(5.0, Tau.frac(frac), frozenset({"zeff"}))], tm)
    return tasks[0]


def test_a_first_pass_that_did_not_converge_is_continued_exactly(tiny_packing, monkeypatch):
    """150 steps x 2 chains cannot reach ESS 400 (ESS <= 300): the first pass is not
    converged by construction; the continuation (cap 20 x) must be the sampler's exact
    continuation of that pass, with the estimate from the continued segment."""
    import polytope
    import yielding
    from paper_figs.run.workers import run_sample_task

    calls = []
    real = polytope.sample

    def spy(P, *a, **kw):
        calls.append(dict(kw))
        return real(P, *a, **kw)

    monkeypatch.setattr(polytope, "sample", spy)
    # the build's unrounded walk (no near-yield rounding) at 0.5 tau_m
    cfg = tiny_config(n_steps=150, time_per_task=0.6, max_time_per_task=12.0, near_yield_rounding=None)
    t = _sample_task(cfg, tiny_packing)
    assert t.n_steps == 150 and t.max_steps == 3000 and t.rounding is None
    pay = run_sample_task(t, tiny_packing)
    res = decode_sample(pay)
    assert len(calls) == 2 and pay["passes"] == 2 and not pay["pass1_converged"]
    assert calls[0]["rounding"] is None       # the build's own rule: unrounded, not the library's "auto"
    assert calls[1]["state"] is not None and calls[1]["n_steps"] == 3000 - 150
    assert res.n_steps == 2850 and pay["n_steps_total"] == 3000
    # the same two calls by hand, with the task's seed: bit-identical estimate
    monkeypatch.setattr(polytope, "sample", real)
    net = yielding.contact_network(packing_from_payload(tiny_packing))
    P = yielding.force_space(net, t.tau, interval=(tiny_packing["tau_min"], tiny_packing["tau_max"]))
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r1 = real(P, t.method, chains=t.chains, n_steps=150, rng=np.random.default_rng(t.sampler_seed),
                  rounding=None)
        r2 = real(P, state=r1.state, chains=t.chains, n_steps=2850)
    assert not r1.converged
    assert res.mean_sq_distance == r2.mean_sq_distance
    assert res.mean_sq_distance_stderr == r2.mean_sq_distance_stderr
    assert res.converged == r2.converged and res.rhat == r2.rhat
    assert res.converged and math.isfinite(res.mean_sq_distance_stderr)   # 2850 more steps suffice here
    # a converged first pass is not continued; the rounding option reaches the first pass only
    calls.clear()
    monkeypatch.setattr(polytope, "sample", spy)
    pay = run_sample_task(_sample_task(tiny_config(rounding="pilot"), tiny_packing), tiny_packing)
    assert pay["passes"] == 1 and decode_sample(pay).converged and len(calls) == 1
    assert calls[0]["rounding"] == "pilot"
    # by default the ensembles from near_yield_from tau_m on (not at tau_m) get the Dikin rounding
    cfg = tiny_config()
    assert [_sample_task(cfg, tiny_packing, f).rounding for f in (0.2, 0.5, 0.99, 1.0)] == \
        [None, "dikin", "dikin", None]


def test_a_larger_cap_continues_the_stored_first_pass_and_reuses_converged_ones(tmp_path, tiny_packing,
                                                                                 monkeypatch):
    """Raising the cap recomputes nothing that converged in its first pass and continues
    the stored first pass of the others (bit-identical to a run with that cap from scratch)."""
    from paper_figs.run.execute import execute
    from paper_figs.run.workers import run_sample_task

    calls = []
    real = run_sample_task

    def counting(task, pk, *resume):
        calls.append((task.tau, bool(resume)))
        return real(task, pk, *resume)

    cfg = tiny_config(n_steps=150, max_time_per_task=12.0)     # first pass 150 steps: never converged
    easy = _sample_task(tiny_config(), tiny_packing, 0.5)         # 6000 steps: converges
    hard = _sample_task(cfg, tiny_packing, 0.5)
    hard2 = _sample_task(cfg.replace(max_time_per_task=24.0), tiny_packing, 0.5)
    easy2 = _sample_task(tiny_config(max_time_per_task=3.0), tiny_packing, 0.5)
    assert hard.first_pass_key == hard2.first_pass_key and hard.key != hard2.key
    cache = Cache(tmp_path / "c")
    with make_executor(1) as ex:
        run = lambda ts: execute(ts, counting, ex, cache, args_for=lambda t: (tiny_packing,))  # noqa: E731
        a = run([easy, hard])
        assert calls == [(easy.tau, False), (hard.tau, False)]
        assert a[easy.key].payload["passes"] == 1 and a[hard.key].payload["passes"] == 2
        calls.clear()
        b = run([easy2, hard2])
        # the converged first pass serves the new cap from the cache; the other is resumed
        assert b[easy2.key].cached and calls == [(hard.tau, True)]
        p = b[hard2.key].payload
        r = decode_sample(p)
        assert p["passes"] == 2 and r.n_steps == 6000 - 150 and p["n_steps_total"] == 6000
    with make_executor(1) as ex:
        fresh = decode_sample(execute([hard2], real, ex, Cache(None, enabled=False),
                                      args_for=lambda t: (tiny_packing,))[hard2.key].payload)
    assert fresh.mean_sq_distance == r.mean_sq_distance and fresh.rhat == r.rhat and fresh.ess == r.ess
    # a corrupt stored first pass is detected and sampled again, never trusted
    f = next((tmp_path / "c").glob(f"{hard.first_pass_key}.*"))
    f.write_bytes(f.read_bytes()[:-20])
    calls.clear()
    hard3 = _sample_task(cfg.replace(max_time_per_task=30.0), tiny_packing, 0.5)
    with make_executor(1) as ex:
        execute([hard3], counting, ex, cache, args_for=lambda t: (tiny_packing,))
    assert calls == [(hard.tau, False)] and cache.stats.corrupt == 1


def test_ladder_rungs_continue_the_chains_and_their_errors_fall_like_one_over_sqrt_t(tiny_packing):
    from paper_figs.run.workers import run_sample_task

    cfg = tiny_config()
    tasks, _, _ = plan_samples(cfg, needs_of(fig_convergence, cfg, budgets=(0.25, 1.0)),
                               {5.0: float(tiny_packing["tau_max"])})
    (t,) = tasks
    assert t.ladder_steps == (1500, 6000) and t.replicate == 1
    pay = run_sample_task(t, tiny_packing)
    assert list(pay["ladder_n_steps"]) == [1500, 6000]
    assert np.all(pay["ladder_converged"] == 1.0)
    e = pay["ladder_L2_stderr"]
    # 4x the samples: half the error; the Geyer ESS estimate of each rung scatters by
    # ~10-15 % (ESS ~ 2000-10000 here), so the ratio is checked to 0.5 +- 0.15
    assert abs(e[1] / e[0] - 0.5) < 0.15, e
    # the rungs estimate the same L^2 within their errors (4 sigma)
    assert abs(pay["ladder_L2"][1] - pay["ladder_L2"][0]) < 4 * np.hypot(*e)


def test_which_first_passes_are_continued_and_with_what_budget():
    from paper_figs.run.workers import _burn_in_cut_short, _continuation_budget

    cfg = default_config()
    t = plan_samples(cfg, needs_of(fig4, cfg), fake_tau_m(cfg))[0][1]
    st = object()
    assert _continuation_budget(t, True, st, 100, 50.0) is None            # converged: done
    assert _continuation_budget(t, False, None, 100, 50.0) is None         # nothing to continue
    assert _continuation_budget(t, False, st, 100, 90.5) == dict(time_budget=300.0 - 90.5,
                                                                 target_rel_error=cfg.target_rel_error)
    assert _continuation_budget(t, False, st, 100, 295.0) is None          # < 0.1 x 90 s left
    ts = plan_samples(tiny_config(), needs_of(fig4, tiny_config()), fake_tau_m(tiny_config()))[0][1]
    assert _continuation_budget(ts, False, st, 6000, 0.0) == dict(n_steps=6000)   # cap 2 x 6000 steps
    res = lambda c, s=st: types.SimpleNamespace(state=s, counters=c)  # noqa: E731
    assert _burn_in_cut_short(res({"burn_in_stopped_by": "time_budget"}))
    assert not _burn_in_cut_short(res({"burn_in_stopped_by": "rhat"}))
    assert not _burn_in_cut_short(res({}, None))          # a single point: no burn-in


# ------------------------------------------- packing-to-packing spread of tau_m (Fig. 4d)

def test_spread_seeds_are_distinct_from_the_master_seed_and_each_other_and_prefix_stable():
    for seed in (0, 1, 7, 12345):
        cfg = default_config(seed=seed)
        s = cfg.spread_seeds()
        assert len(s) == cfg.spread_packings == 8
        assert len(set(s)) == 8 and seed not in s
        assert all(isinstance(x, int) and 0 <= x < 2**32 for x in s)
        # the first 3 of 8 are the 3 of a smaller build: cached packings are reused
        assert cfg.replace(spread_packings=3).spread_seeds() == s[:3]
        assert cfg.replace(spread_packings=0).spread_seeds() == ()
    # derived from the master seed: another master seed gives other packings
    assert set(default_config(seed=0).spread_seeds()).isdisjoint(default_config(seed=1).spread_seeds())
    assert quick_config().spread_packings == 3 and default_config().spread_packings == 8


def test_spread_packing_tasks_are_ordinary_packings_with_their_own_seeds_and_keys():
    cfg = default_config()
    s4 = fig4.Settings()
    extra = fig4.packings(cfg, s4)
    main = plan_packings(cfg, fig4.tasks(cfg, s4))
    assert len(extra) == len(cfg.z_values) * cfg.spread_packings == 40
    assert all((t.N, t.potential) == (cfg.N, cfg.potential) for t in extra)
    for m in main:
        at_z = [t for t in extra if t.z == m.z]
        assert len(at_z) == cfg.spread_packings
        seeds = [t.seed for t in at_z]
        assert m.seed == cfg.seed and m.seed not in seeds and len(set(seeds)) == len(seeds)
        # distinct content keys (cache entries) and distinct random streams
        assert len({t.key for t in at_z} | {m.key}) == len(at_z) + 1
        assert len({tuple(t.rng_seed()) for t in at_z} | {tuple(m.rng_seed())}) == len(at_z) + 1
    assert fig4.packings(cfg.replace(spread_packings=0), s4) == []
    with pytest.raises(ConfigError, match="spread_packings"):
        default_config(spread_packings=-1)
    with pytest.raises(ConfigError, match="spread_packings"):
        default_config(spread_packings=1.5)


def test_extra_packings_are_scheduled_only_when_fig4_is_built(tmp_path):
    cfg = tiny_config()            # 2 extra packings per z
    s = run_dummy(["fig2"], tmp_path, cfg)
    assert [(t.z, t.seed) for t in PACKED] == [(fig2.Settings.preset("tiny").z, cfg.seed)]
    assert s.n_packing_tasks == 1 and s.n_extra_packing_tasks == 0
    s = run_dummy(["fig3"], tmp_path / "b", cfg)
    assert all(t.seed == cfg.seed for t in PACKED) and s.n_extra_packing_tasks == 0
    s = run_dummy(["fig4", "fig2"], tmp_path / "c", cfg)
    nz, k = len(cfg.z_values), cfg.spread_packings
    assert s.n_packing_tasks == nz * (1 + k) and s.n_extra_packing_tasks == nz * k
    assert sorted((t.z, t.seed) for t in PACKED) == sorted(
        [(float(z), cfg.seed) for z in cfg.z_values] + [(float(z), x) for z in cfg.z_values
                                                        for x in cfg.spread_seeds()])
    # nothing is sampled on the extra packings
    assert {(z, round(t, 9)) for z, t, _ in SAMPLED} == {(t.packing.z, round(t.tau, 9)) for t in s.sample_tasks}
    assert all(t.packing.seed == cfg.seed for t in s.sample_tasks)
    # a second build finds them in the cache
    s = run_dummy(["fig4"], tmp_path / "c", cfg)
    assert PACKED == [] and s.n_computed == 0
    # --spread-packings 0: one packing per z
    s = run_dummy(["fig4"], tmp_path / "d", cfg.replace(spread_packings=0))
    assert s.n_packing_tasks == nz and s.n_extra_packing_tasks == 0
    assert all(t.seed == cfg.seed for t in PACKED)


def test_spread_packings_option_reaches_the_config(monkeypatch):
    seen = {}
    monkeypatch.setattr(cli, "build", lambda names, config, **kw: seen.setdefault("c", config) and
                        types.SimpleNamespace(report=None, wall_seconds=0.0, statuses=[], exit_code=0))
    cli.main(["--no-cache", "--jobs", "1", "--spread-packings", "0", "fig4"])
    assert seen.pop("c").spread_packings == 0
    cli.main(["--no-cache", "--jobs", "1", "--quick", "--spread-packings", "5", "fig4"])
    assert seen.pop("c").spread_packings == 5
    cli.main(["--no-cache", "--jobs", "1", "--quick", "fig4"])
    assert seen.pop("c").spread_packings == 3
    cli.main(["--no-cache", "--jobs", "1", "fig4"])
    assert seen.pop("c").spread_packings == 8


def _spread_payload(task):
    """A packing payload whose yield interval varies with the seed (known answers)."""
    r = np.random.default_rng(task.rng_seed())
    z = task.z + 0.03 * r.standard_normal()
    tau_m = 0.9 * 2 * (z - 4) / z * (1 + 0.05 * r.standard_normal())
    tau_min = r.uniform(-0.6, 0.3) * tau_m           # about a quarter of the intervals miss 0
    return {"z_reached": z, "n_particles": 60, "n_contacts": int(round(30 * z)), "tau_min": tau_min,
            "tau_max": tau_m, "z_vertex_max": 3.9 + 0.02 * r.standard_normal(), "z_backbone_max": 4.0,
            "zero_in_interval": bool(tau_min <= 0),
            "yield_status": "OPTIMAL", "f_at_tau_max": np.ones(3), "packing_seconds": 1.0,
            "yield_seconds": 0.1}


def _spread_data(cfg, drop=()):
    data = cli.BuildData(cfg)
    for t in plan_packings(cfg, fig4.tasks(cfg, fig4.Settings())):
        data.packings[float(t.z)] = _spread_payload(t)
    for i, t in enumerate(plan_spread_packings(cfg)):
        if i in drop:
            data.packing_errors[t.key] = "PackingError: did not jam"
        else:
            data.by_key[t.key] = _spread_payload(t)
    return data


def test_spread_table_columns_and_arithmetic_against_numpy():
    cfg = default_config(spread_packings=5)
    data = _spread_data(cfg)
    per, problems = spread_packings_table(cfg, data)
    assert problems == []
    assert len(per) == len(cfg.z_values) * 6
    assert (per.groupby("z_target")["role"].apply(list) == [["main"] + ["extra"] * 5] * 5).all()
    summ = tau_m_spread(per)
    cols = ["z_target", "n_packings", "z_mean", "tau_m_main", "tau_m_mean", "tau_m_sd", "tau_m_sem",
            "tau_m_ratio_mean", "tau_m_ratio_sem", "tau_min_mean", "tau_min_sd", "z_vertex_mean",
            "z_vertex_sd", "frac_zero_in_interval", "tau_m_pred_mean", "tau_m_pred_sd"]
    assert list(summ.columns) == cols
    assert list(summ["z_target"]) == list(cfg.z_values) and (summ["n_packings"] == 6).all()
    fits = []
    for row in summ.itertuples():
        main = [plan_packings(cfg, [Need(row.z_target, Tau.frac(0))])[0]]
        tasks = main + [t for t in plan_spread_packings(cfg) if t.z == row.z_target]
        pays = [_spread_payload(t) for t in tasks]
        z = np.array([p["z_reached"] for p in pays])
        tm = np.array([p["tau_max"] for p in pays])
        pred = 2 * (z - 4) / z
        ratio = tm / pred
        n = len(pays)
        assert row.z_mean == pytest.approx(z.mean(), rel=1e-12)
        assert row.tau_m_main == pays[0]["tau_max"]
        assert row.tau_m_mean == pytest.approx(tm.mean(), rel=1e-12)
        assert row.tau_m_sd == pytest.approx(np.std(tm, ddof=1), rel=1e-12)
        assert row.tau_m_sem == pytest.approx(np.std(tm, ddof=1) / np.sqrt(n), rel=1e-12)
        assert row.tau_m_ratio_mean == pytest.approx(ratio.mean(), rel=1e-12)
        assert row.tau_m_ratio_sem == pytest.approx(np.std(ratio, ddof=1) / np.sqrt(n), rel=1e-12)
        tmin = np.array([p["tau_min"] for p in pays])
        assert row.tau_min_mean == pytest.approx(tmin.mean(), rel=1e-12)
        assert row.tau_min_sd == pytest.approx(np.std(tmin, ddof=1), rel=1e-12)
        ze = np.array([p["z_vertex_max"] for p in pays])
        assert row.z_vertex_mean == pytest.approx(ze.mean(), rel=1e-12)
        assert row.z_vertex_sd == pytest.approx(np.std(ze, ddof=1), rel=1e-12)
        assert row.frac_zero_in_interval == pytest.approx(np.mean(tmin <= 0), abs=1e-15)
        assert row.tau_m_pred_mean == pytest.approx(pred.mean(), rel=1e-12)
        fits.append((pred, tm, np.full(n, np.std(tm, ddof=1))))
    # the fractions checked above are not all trivially 0 or 1
    assert ((summ["frac_zero_in_interval"] > 0) & (summ["frac_zero_in_interval"] < 1)).any()
    # the fit over every packing, each weighted by its z's packing sd: closed form
    x, y, e = (np.concatenate(a) for a in zip(*fits))
    w = 1 / e**2
    A = np.sum(w * x * y) / np.sum(w * x * x)
    fit = tau_m_spread_fit(per, summ).iloc[0]
    assert fit["A"] == pytest.approx(A, rel=1e-10)
    assert fit["A_stderr"] == pytest.approx(1 / np.sqrt(np.sum(w * x * x)), rel=1e-10)
    assert fit["chi2"] == pytest.approx(np.sum(w * (y - A * x) ** 2), rel=1e-8)
    assert fit["n_points"] == 30 and fit["dof"] == 29 and fit["n_z"] == 5
    assert abs(fit["A"] - 0.9) < 5 * fit["A_stderr_scaled"]     # the 0.9 the payloads were made with


def test_a_failed_extra_packing_is_left_out_and_reported():
    cfg = default_config(spread_packings=3)
    data = _spread_data(cfg, drop=(0,))          # the first extra packing at the first z
    per, problems = spread_packings_table(cfg, data)
    summ = tau_m_spread(per)
    assert list(summ["n_packings"]) == [3, 4, 4, 4, 4]
    assert len(problems) == 1 and "did not jam" in problems[0] and f"z={cfg.z_values[0]:g}" in problems[0]


def test_a_packing_without_a_finite_yield_interval_is_left_out_of_the_spread(tiny_packing):
    """The main packing's row carries its payload's z_vertex and zero_in_interval (the
    yield_stress values); an extra packing whose LP gave no interval is reported, not averaged."""
    import yielding
    from paper_figs.run.plan import PackingTask

    ys = yielding.yield_stress(yielding.contact_network(packing_from_payload(tiny_packing)))
    assert tiny_packing["z_vertex_max"] == ys.z_vertex_max
    assert tiny_packing["z_backbone_max"] == ys.z_backbone_max
    assert bool(tiny_packing["zero_in_interval"]) == ys.contains_zero
    cfg = tiny_config(z_values=(5.0,), spread_packings=1)
    data = cli.BuildData(cfg)
    data.packings[5.0] = tiny_packing
    (t,) = plan_spread_packings(cfg)
    data.by_key[t.key] = dict(tiny_packing, tau_max=float("nan"), yield_status="ERROR")
    per, problems = spread_packings_table(cfg, data)
    assert len(per) == 1 and per["role"].tolist() == ["main"]
    assert per["z_vertex_at_tau_m"].iloc[0] == ys.z_vertex_max
    assert per["zero_in_interval"].iloc[0] == ys.contains_zero
    assert len(problems) == 1 and "no finite yield interval" in problems[0]
    assert isinstance(t, PackingTask) and t.seed != cfg.seed



@pytest.mark.parametrize("argv", [["--version"], ["scaling", "--version"], ["spread", "--version"]])
def test_every_command_line_prints_the_package_version(argv, capsys):
    from paper_figs.__main__ import main as entry
    from paper_figs.run.cache import package_version

    with pytest.raises(SystemExit) as e:
        entry(argv)
    assert e.value.code == 0 and package_version() in capsys.readouterr().out
