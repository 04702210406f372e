"""Uniform sampling of polytopes ``{x : A x = b, x >= 0}`` (MCMC).

Entry point :func:`sample`; kernels in :mod:`polytope.sampling.kernels`.
"""

from .driver import dispersed_starts, sample
from .geometry import SamplerGeometry, build_geometry
from .kernels import KERNELS, Kernel, register_kernel
from .observables import BatchMeans, LabelHistogram, LabelMean, Moments, Threshold
from .result import ChainState, HistogramResult, LabelMeanResult, SampleResult, ThresholdResult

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
]
