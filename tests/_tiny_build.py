"""A one-figure build at the test suite's tiny size (shared by the figure tests)."""

import os

from matplotlib.figure import Figure

from paper_figs import cli
from paper_figs.run.cache import Cache
from paper_figs.run.config import tiny_config
from paper_figs.run.executors import make_executor


def tiny_figure(name, module, out_dir, config=None):
    """Build figure ``name`` (its ``module``) in-process, assert it built with a PNG and a PDF, and
    that its result draws into the axes of a figure of one's own; its status."""
    cfg = tiny_config() if config is None else config
    with make_executor(1) as ex:
        summary = cli.build([name], cfg, out_dir=out_dir, cache=Cache(None), executor=ex, figures={name: module})
    st = summary.statuses[0]
    assert st.state == "built", st.error
    assert {".png", ".pdf"} <= {p.suffix for p in st.files}
    if hasattr(module, "layout"):
        draw_into_own_figure(module, st.result)
    return st


def draw_into_own_figure(module, result) -> dict:
    """Lay out a new ``Figure(figsize=module.FIGSIZE)`` and draw ``result`` into it: every panel
    on that figure, some panel drawn, no file written; the panels."""
    fig = Figure(figsize=module.FIGSIZE)
    axes = module.layout(fig)
    assert axes and all(ax.figure is fig for ax in axes.values())
    before = set(os.listdir("."))
    module.draw(result, axes)
    assert set(os.listdir(".")) == before
    assert any(ax.has_data() for ax in axes.values())
    assert fig.get_suptitle()
    return axes
