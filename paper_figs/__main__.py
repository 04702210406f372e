"""``python -m paper_figs``: build the paper's figures (``--help`` for the options)."""

import os

# Pin BLAS/OpenMP/numba pools to one thread per process *before* numpy loads:
# parallelism comes from worker processes, one per core.  Spawned workers
# re-import this module as __mp_main__, so they get the same setting.  A value
# the user exported explicitly is kept.
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
           "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

if __name__ == "__main__":
    import sys

    from paper_figs.cli import main

    sys.exit(main())
