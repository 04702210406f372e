"""Every figure of Snoeijer et al., PRL 96, 098001 (2006), end to end: ``python -m paper_figs``.

doi:10.1103/PhysRevLett.96.098001

One module per figure (:mod:`~paper_figs.fig1` ... :mod:`~paper_figs.fig4`,
:mod:`~paper_figs.fig_yield`, :mod:`~paper_figs.fig_convergence`, ...), each
following the figure protocol of :mod:`~paper_figs.run.figure`: frozen
``Settings`` with the paper's values and presets (``--set FIELD=VALUE``), the
ensembles it draws, ``compute`` to tidy tables and ``draw`` into axes it is
given.  :mod:`paper_figs.cli` is the command line and the build: it merges
the figures' needs into de-duplicated tasks (:mod:`~paper_figs.run.plan`), runs
them with the content-keyed, verified cache of :mod:`~paper_figs.run.cache`
in front (:mod:`~paper_figs.run.execute`, locally or on Dask through
:mod:`~paper_figs.run.executors`; one task is :mod:`~paper_figs.run.workers`),
lays out, draws and saves every figure, and writes ``report.md``
(:mod:`~paper_figs.report`).  The studies (:mod:`~paper_figs.studies`,
:mod:`~paper_figs.finite_size`) run on the same tasks through
:mod:`~paper_figs.run.study`.

This package imports nothing heavy at import time (no numpy): spawned worker
processes pin their BLAS threads before numpy loads.
"""

__all__ = ["main", "build"]


def main(argv=None) -> int:
    """Run the command line (see ``python -m paper_figs --help``)."""
    from .cli import main as _main

    return _main(argv)


def build(*args, **kwargs):
    """See :func:`paper_figs.cli.build`."""
    from .cli import build as _build

    return _build(*args, **kwargs)


def __getattr__(name):
    # __version__ lazily: importing the other packages here would load numpy before the workers
    # pin their threads
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            return version("sheared-force-networks")
        except PackageNotFoundError:
            return "unknown"
    raise AttributeError(f"module 'paper_figs' has no attribute {name!r}")
