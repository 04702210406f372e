"""A one-figure build at the test suite's tiny size (shared by the figure tests)."""

from paper_figs import cli
from paper_figs.run.cache import Cache
from paper_figs.run.config import tiny_config
from paper_figs.run.executors import make_executor


def tiny_figure(name, module, out_dir, config=None):
    """Build figure ``name`` (its ``module``) in-process, assert it built with a PNG and a PDF; its status."""
    cfg = tiny_config() if config is None else config
    with make_executor(1) as ex:
        summary = cli.build([name], cfg, out_dir=out_dir, cache=Cache(None), executor=ex, figures={name: module})
    st = summary.statuses[0]
    assert st.state == "built", st.error
    assert {".png", ".pdf"} <= {p.suffix for p in st.files}
    return st
