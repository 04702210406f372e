"""A figure's own tasks (friction, tails, ...): run after the packings through the build's
executor and cache, read back on a second build, a failure failing that figure only."""

import types
from dataclasses import dataclass

import numpy as np
import pandas as pd

from paper_figs.run.config import tiny_config
from paper_figs.report import FigureResult

from test_paper_figs import MODULES, dummy_module, run_dummy
@dataclass(frozen=True)
class _OwnTask:
    """A figure's own task: twice the packing's tau_m, or a failure on request."""

    z: float
    packing_key: str
    fail: bool = False

    def inputs(self) -> dict:
        return {"kind": "test-own", "z": self.z, "packing": self.packing_key, "fail": self.fail}

    @property
    def key(self) -> str:
        from paper_figs.run.cache import task_key
        return task_key(self.inputs())

    def label(self) -> str:
        return f"own z={self.z:g}"

    def run(self, packing: dict) -> dict:
        if self.fail:
            raise ValueError("asked to fail")
        return {"twice_tau_m": 2.0 * float(packing["tau_max"]), "cpu_time": 0.5, "wall_time": 0.5}


def own_module(fail_at=None):
    from paper_figs.run.plan import PackingTask

    def pk(config, z):
        return PackingTask.of(config, z)

    def own_tasks(config, settings, data):
        return [_OwnTask(float(z), pk(config, z).key, fail=(z == fail_at)) for z in config.z_values]

    def compute(config, settings, data):
        rows = [{"z": t.z, "twice": data.own_result(t)["twice_tau_m"],
                 "tau_m": data.packing_of(pk(config, t.z))["tau_max"]} for t in own_tasks(config, settings, data)]
        return FigureResult(tables={"own": pd.DataFrame(rows)})

    def layout(fig):
        return {"a": fig.add_subplot(1, 1, 1)}

    def draw(res, axes):
        axes["a"].plot(res.tables["own"]["twice"])
    return types.SimpleNamespace(NAME="own", TITLE="own tasks", FIGSIZE=(2, 2), tasks=lambda config, s: [],
                                 packings=lambda config, s: [pk(config, z) for z in config.z_values],
                                 own_tasks=own_tasks, compute=compute, layout=layout, draw=draw)


def test_a_figure_runs_its_own_tasks_through_the_cache(tmp_path):
    cfg = tiny_config()
    s = run_dummy(["own"], tmp_path, cfg, modules={"own": own_module()})
    st = s.statuses[0]
    assert s.exit_code == 0 and st.state == "built", st.error
    t = st.result.tables["own"]
    np.testing.assert_allclose(t["twice"], 2 * t["tau_m"], rtol=0, atol=0)
    assert st.n_tasks == len(cfg.z_values) and st.task_cpu_seconds == 0.5 * len(cfg.z_values)
    s = run_dummy(["own"], tmp_path, cfg, modules={"own": own_module()})
    assert s.statuses[0].n_cached == len(cfg.z_values)     # read back, not run again


def test_a_failed_own_task_fails_its_figure_only(tmp_path):
    cfg = tiny_config()
    z_bad = cfg.z_values[-1]
    s = run_dummy(["own", "fig3"], tmp_path, cfg, modules={"own": own_module(fail_at=z_bad),
                                                           "fig3": dummy_module(MODULES["fig3"])})
    st = {x.name: x for x in s.statuses}
    assert st["fig3"].state == "built"
    assert st["own"].state == "failed" and "asked to fail" in st["own"].error and f"z={z_bad:g}" in st["own"].error
