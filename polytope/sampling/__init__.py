"""Uniform sampling of polytopes ``{x : A x = b, x >= 0}`` (MCMC).

Entry point :func:`sample` (:mod:`.driver`, which calls the phases in
:mod:`.options`, :mod:`.starts`, :mod:`.burn_in`, :mod:`.main_rounds` and
:mod:`.assemble`); chains in :mod:`.chains`; kernels in :mod:`.kernels`; the
result types and their array codec (:func:`encode_result`, :func:`decode_result`,
:func:`encode_state`, :func:`decode_state`) in :mod:`.result`.  A result
carries the per-chain traces its diagnostics use (``SampleResult.traces``,
``SampleResult.to_arviz()`` with the optional ArviZ) and, when asked, kept
samples (all, or at most ``max_keep`` per chain, evenly spread).
"""

from .driver import sample
from .starts import dispersed_starts
from .geometry import SamplerGeometry, build_geometry
from .kernels import KERNELS, Kernel, register_kernel
from .observables import BatchMeans, LabelHistogram, LabelMean, Moments, Threshold
from .result import (ChainState, HistogramResult, LabelMeanResult, SampleResult, ThresholdResult,
                     decode_result, decode_state, encode_result, encode_state)
from .windowed import WindowedMarginal, window_polytope, windowed_marginal

__all__ = [
    "sample",
    "dispersed_starts",
    "SamplerGeometry",
    "build_geometry",
    "KERNELS",
    "Kernel",
    "register_kernel",
    "Moments",
    "BatchMeans",
    "LabelHistogram",
    "LabelMean",
    "Threshold",
    "SampleResult",
    "ChainState",
    "HistogramResult",
    "LabelMeanResult",
    "ThresholdResult",
    "encode_result",
    "decode_result",
    "encode_state",
    "decode_state",
    "WindowedMarginal",
    "window_polytope",
    "windowed_marginal",
]
