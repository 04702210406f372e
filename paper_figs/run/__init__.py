"""The machinery that runs the figures and studies: configuration, plan, cache, execution.

:mod:`~paper_figs.run.config` fixes the numbers of a build, :mod:`~paper_figs.run.plan`
turns what the figures need into de-duplicated, content-keyed tasks,
:mod:`~paper_figs.run.execute` runs them through the verified cache of
:mod:`~paper_figs.run.cache` on the executors of :mod:`~paper_figs.run.executors`
(in-process, a local process pool or Dask), :mod:`~paper_figs.run.workers` is what
one task does, with payloads laid out by :mod:`~paper_figs.run.codecs` and the
streamed observables of :mod:`~paper_figs.run.observables`.

Nothing here draws or knows a figure; nothing heavy is imported at import time.
"""

#: the modules are imported by name (``from paper_figs.run.plan import Need``); none is re-exported
__all__: list = []
