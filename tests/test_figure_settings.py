"""The settings of Figs. 1, 3, 4, the approach to yield and the convergence figure: their presets
ask for the ensembles the run configurations asked for, bad settings are refused, and every
figure lays its panels out on a figure it is given."""

from __future__ import annotations

import pytest
from matplotlib.figure import Figure

from paper_figs import fig1, fig3, fig4, fig_convergence, fig_yield
from paper_figs.errors import ConfigError
from paper_figs.run.config import default_config, quick_config, tiny_config
from paper_figs.run.plan import Need, Tau

#: The points each run asked for before they were settings of the figures (z, tau or tau/tau_m).
FIG1_POINTS = {"paper": ((4.5, 0.0), (5.0, 0.6), (6.0, 0.9)), "quick": ((4.5, 0.0), (5.0, 0.5), (6.0, 0.8)),
               "tiny": ((5.0, 0.0), (5.0, 0.5), (6.0, 0.5))}
FIG3_TAUS = {"paper": ((5.0, (0.0, 0.1, 0.2, 0.3)), (6.0, (0.0, 0.2, 0.4, 0.5, 0.6))),
             "quick": ((5.0, (0.0, 0.2, 0.3)), (6.0, (0.0, 0.3, 0.6))),
             "tiny": ((5.0, (0.0, 0.2)), (6.0, (0.0, 0.3)))}
LADDER = {"paper": (((5.0, 0.0), (5.0, 0.8)), (0.0625, 0.125, 0.25, 0.5)),
          "quick": (((5.0, 0.0),), (0.25, 0.5, 1.0)), "tiny": (((5.0, 0.0),), (0.5, 1.0))}
YIELD_EPS = {"paper": (1.0, 0.4, 0.2, 0.1, 0.05, 0.01, 0.003, 0.001, 1e-4, 1e-5, 1e-6),
             "quick": (1.0, 0.05, 0.01, 0.001, 1e-4, 1e-6),
             "tiny": (1.0, 0.5, 0.01)}
CONFIGS = {"paper": default_config, "quick": quick_config, "tiny": tiny_config}


@pytest.mark.parametrize("run", sorted(CONFIGS))
def test_presets_ask_for_the_ensembles_of_each_run(run):
    cfg = CONFIGS[run](sample_packings=1)       # the needs of one packing; K_s > 1 repeats them per packing
    snaps = [n for n in fig1.tasks(cfg, fig1.Settings.preset(run)) if "snapshot" in n.observables]
    assert snaps == [Need(z, Tau.frac(f), frozenset({"snapshot"})) for z, f in FIG1_POINTS[run]]
    assert fig1.Settings.preset(run).draw_window == (0.5 if run == "paper" else 1.0)
    assert fig3.tasks(cfg, fig3.Settings.preset(run)) == [
        Need(z, Tau.abs(t), fig3.OBSERVABLES) for z, taus in FIG3_TAUS[run] for t in taus]
    points, budgets = LADDER[run]
    assert fig_convergence.tasks(cfg, fig_convergence.Settings.preset(run)) == [
        Need.of(z, Tau.frac(f), replicate=1, ladder=budgets) for z, f in points]
    zs = [float(z) for z in cfg.z_values if z >= 4.5]
    fr = sorted({round(1.0 - e, 12) for e in YIELD_EPS[run]} | {1.0})
    # the eps ladder on the build's own packing, then the face at tau_m on each extra packing
    assert fig_yield.tasks(cfg, fig_yield.Settings.preset(run)) == [
        Need(z, Tau.frac(f), fig_yield.OBSERVABLES) for z in zs for f in fr] + [
        Need.of(z, Tau.frac(1.0), fig_yield.OBSERVABLES, seed=s) for s in cfg.spread_seeds() for z in zs]
    s4 = fig4.Settings.preset(run)
    (t,) = fig4.own_tasks(cfg, s4, None)
    assert (t.packing.z, t.n_cuts) == (5.0, fig4.SLICE_CUTS)


def test_settings_are_set_from_text_and_bad_ones_are_refused():
    s = fig_yield.Settings.preset("paper", z="5, 6", eps_fit="0.05")
    assert s.z == (5.0, 6.0) and s.eps_fit == 0.05
    assert fig_yield.z_values(default_config(), s) == (5.0, 6.0)
    assert fig_yield.z_values(default_config(z_values=(4.25,)), fig_yield.Settings()) == (4.25,)
    with pytest.raises(ConfigError, match=r"z entries \[5.25\] are not among"):
        fig_yield.z_values(default_config(), s.replace(z="5.25"))
    with pytest.raises(ConfigError, match="eps entries must lie in"):
        fig_yield.Settings(eps=(0.0, 0.5))
    with pytest.raises(ConfigError, match="pair up"):
        fig1.Settings.preset("paper", network_z="5, 6")
    with pytest.raises(ConfigError, match="draw_window"):
        fig1.Settings(draw_window=0.0)
    with pytest.raises(ConfigError, match="at most 2 distinct z"):
        fig3.Settings(z=(4.5, 5.0, 6.0), tau=(0.0, 0.0, 0.0))
    with pytest.raises(ConfigError, match="pair up"):
        fig_convergence.Settings(z=(5.0,))
    with pytest.raises(ConfigError, match="budgets must be > 0"):
        fig_convergence.Settings(budgets=(0.5, 0.0))
    with pytest.raises(ConfigError, match="slice_cuts"):
        fig4.Settings(slice_cuts=1)
    # a slice at a z the build does not have falls back to its middle z
    assert fig4.slice_z(tiny_config(), fig4.Settings(slice_z=4.5)) == 6.0


@pytest.mark.parametrize("mod, keys", [(fig1, "abcd"), (fig3, "abcdef"), (fig4, "abcde"),
                                       (fig_yield, "abcd"), (fig_convergence, ["error"])])
def test_layout_builds_the_panels_on_the_given_figure(mod, keys):
    fig = Figure(figsize=mod.FIGSIZE)
    axes = mod.layout(fig)
    assert list(axes) == list(keys)
    assert all(ax.figure is fig for ax in axes.values()) and len(fig.axes) == len(keys)


def test_yield_ladder_on_several_packings_and_faces_on_every_packing():
    cfg = default_config(sample_packings=3)
    s = fig_yield.Settings.preset("tiny", z="5", packings=2)
    needs = fig_yield.tasks(cfg, s)
    seeds = {n.seed for n in needs if n.tau != Tau.frac(1.0)}
    assert seeds == {None, cfg.sample_seeds()[1]}
    faces = {n.seed for n in needs if n.tau == Tau.frac(1.0)}
    assert faces == {None, *cfg.spread_seeds()}
    with pytest.raises(ConfigError, match="packings = 4 but the build samples"):
        fig_yield.tasks(cfg, s.replace(packings=4))
    with pytest.raises(ConfigError, match="packings must be an integer"):
        fig_yield.Settings(packings=0)
