"""Every figure of Snoeijer et al., PRL 96, 098001 (2006), end to end: ``python -m paper_figs``.

doi:10.1103/PhysRevLett.96.098001

One module per figure (:mod:`~paper_figs.fig1` ... :mod:`~paper_figs.fig4`,
:mod:`~paper_figs.fig_convergence`), each declaring ``needs(config)`` (the
(z, tau, observables) ensembles it draws), optionally ``needs_packings(config)``
(extra packings, LP only: Fig. 4's spread of tau_m), ``compute(config, data)``
and ``draw(result, out_dir)``.  :mod:`~paper_figs.run.plan` merges the needs into
de-duplicated tasks, :mod:`~paper_figs.run.execute` runs them with the content-keyed,
verified cache of :mod:`~paper_figs.run.cache` in front, :mod:`~paper_figs.run.workers`
is what one task does (payloads laid out by :mod:`~paper_figs.run.codecs`, the
observables of :mod:`~paper_figs.run.observables`), :mod:`~paper_figs.run.executors`
runs them locally or on Dask, and :mod:`~paper_figs.report` writes ``report.md``.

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
