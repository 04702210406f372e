"""Speed, accuracy and stability studies of the package (not part of it).

Each study is a module run from the repository root,
``OMP_NUM_THREADS=1 python -m benchmarks.<name> [options]`` (``--help`` lists
the options); shared cases and the packing cache are in
:mod:`benchmarks.common`. Results go to ``benchmarks/out/`` (not tracked)
and, for some studies, to a Markdown report beside the script. pytest does
not collect this folder (``testpaths`` in pyproject.toml), and the
distribution does not ship it.
"""
