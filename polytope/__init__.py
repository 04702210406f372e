"""Geometry of polytopes {x : A x = b, x >= 0}: affine hull, LPs, projection, sampling."""

from . import errors
from .lp import BACKENDS, LPResult, LPStatus, solve_lp
from .qp import QPResult, project_nonneg
from .polytope import AffineHull, ChebyshevResult, FacetBounds, OptimalFace, Polytope, ProjectionResult
from .sampling import (ChainState, LabelHistogram, LabelMean, SampleResult, SamplerGeometry,
                       Threshold, sample)

__all__ = [
    "errors",
    "BACKENDS", "LPResult", "LPStatus", "solve_lp", "QPResult", "project_nonneg",
    "AffineHull", "ChebyshevResult", "FacetBounds", "OptimalFace", "Polytope", "ProjectionResult",
    "sample", "SampleResult", "ChainState", "SamplerGeometry", "LabelHistogram", "LabelMean", "Threshold",
]
