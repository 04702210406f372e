"""``python -m paper_figs``: build the paper's figures, or run a study.

``python -m paper_figs [FIGURE ...] [options]`` builds figures (``--help``);
``python -m paper_figs spread|sweep|scaling ...`` runs a study
(:data:`paper_figs.cli.STUDY_COMMANDS`: :mod:`paper_figs.studies`,
:mod:`paper_figs.finite_size`) on the same tasks, cache and executors
(``python -m paper_figs spread --help``).
"""

import os

# Pin BLAS/OpenMP/numba pools to one thread per process *before* numpy loads:
# parallelism comes from worker processes, one per core.  Spawned workers
# re-import this module as __mp_main__, so they get the same setting.  A value
# the user exported explicitly is kept.
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
           "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")


def main(argv=None) -> int:
    """Dispatch: a study command first (``spread``, ``sweep``, ``scaling``), else the figure build."""
    import sys

    from paper_figs.cli import STUDY_COMMANDS, run_study
    from paper_figs.cli import main as build

    args = sys.argv[1:] if argv is None else list(argv)
    if args and args[0] in STUDY_COMMANDS:
        return run_study(args)
    return build(args)


if __name__ == "__main__":
    import sys

    sys.exit(main())
