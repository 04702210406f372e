"""The yield-surface figure: settings, its own tasks, and a tiny build end to end."""

from __future__ import annotations

import numpy as np
import pytest
from _tiny_build import tiny_figure

from paper_figs import fig_surface
from paper_figs.errors import ConfigError
from paper_figs.run.config import tiny_config
from paper_figs.run.plan import PackingTask


def test_tasks_cover_every_z_strain_and_packing_and_the_isotropic_ones_are_the_build_s():
    cfg = tiny_config()
    s = fig_surface.Settings.preset("tiny")
    tasks = fig_surface.own_tasks(cfg, s, None)
    assert len({t.key for t in tasks}) == len(tasks) == len(cfg.z_values) * len(s.strains) * s.n_packings
    iso = [t for t in tasks if t.strain == 0.0]
    # strain 0 draws the build's own packing seeds: the same packings as the other figures at that N
    assert all(t.rng_seed() == PackingTask(t.N, t.z, t.seed, t.potential).rng_seed() for t in iso)
    sheared = {tuple(t.rng_seed()) for t in tasks if t.strain != 0.0}
    assert sheared.isdisjoint(tuple(t.rng_seed()) for t in iso)
    other = fig_surface.own_tasks(cfg, s.replace(n_theta=12), None)
    assert {t.key for t in tasks}.isdisjoint(t.key for t in other)
    assert fig_surface.tasks(cfg, s) == [] and {t.N for t in tasks} == {64}


@pytest.mark.parametrize("changes, match", [(dict(n_theta=10), "multiple of 4"), (dict(n_packings=0), ">= 1"),
                                            (dict(strains=(0.1,)), "must hold 0"),
                                            (dict(mus=(0.0,)), "finite and > 0")])
def test_bad_settings_name_the_field(changes, match):
    with pytest.raises(ConfigError, match=match):
        fig_surface.Settings(**changes)


def test_the_vector_fit_recovers_a_known_imprint_of_the_fabric():
    import pandas as pd

    rng = np.random.default_rng(5)
    a, tc = rng.uniform(0.02, 0.2, 40), rng.uniform(0, np.pi, 40)
    h = 1.5 * a * np.exp(2j * (tc + 0.1)) + 0.01 * (rng.standard_normal(40) + 1j * rng.standard_normal(40))
    per = pd.DataFrame(dict(a=a, theta_c=tc, t2_rel=np.abs(h), phase=np.mod(np.angle(h) / 2, np.pi)))
    fit = fig_surface._harmonic_fit(per)
    for value, truth, se in ((fit["kappa"], 1.5 * np.cos(0.2), fit["kappa_stderr"]),
                             (fit["phase_offset"], 0.1, fit["phase_offset_stderr"])):
        assert abs(value - truth) < 4 * se


@pytest.mark.slow
def test_tiny_surface_build(tmp_path):
    st = tiny_figure("surface", fig_surface, tmp_path, tiny_config())
    t = st.result.tables
    per = t["per_packing"]
    assert set(per["mu"]) == {0.0, 0.3} and per["all_optimal"].all()
    # friction contains the frictionless networks: its surface is never lower, packing by packing
    p0, p3 = (per[per["mu"] == m].set_index(["z_target", "strain", "seed"]) for m in (0.0, 0.3))
    assert np.all(p3["t_min"] >= p0["t_min"] - 1e-9)
    c = t["c_bound_check"]
    assert np.all(c["t_along"] <= 1 + 1e-9)                       # the untruncated bound, for every network
    claims = t["claims"]
    assert claims.iloc[0]["agree"] == "yes" and claims.iloc[3]["agree"] == "yes"
