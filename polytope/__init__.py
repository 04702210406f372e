"""Geometry of polytopes {x : A x = b, x >= 0}: affine hull, LPs, projection, sampling."""

from . import errors
from .lp import BACKENDS, LPResult, LPStatus, solve_lp
from .qp import QPResult, project_nonneg
from .hull import AffineHull, ChebyshevResult
from .facets import FacetBounds
from .polytope import OptimalFace, Polytope, ProjectionResult
from .sampling import (ChainState, LabelHistogram, LabelMean, SampleResult, SamplerGeometry,
                       Threshold, sample)
from .sampling.result import decode_result, decode_state, encode_result, encode_state

__all__ = [
    "errors",
    "BACKENDS", "LPResult", "LPStatus", "solve_lp", "QPResult", "project_nonneg",
    "AffineHull", "ChebyshevResult", "FacetBounds", "OptimalFace", "Polytope", "ProjectionResult",
    "sample", "SampleResult", "ChainState", "SamplerGeometry", "LabelHistogram", "LabelMean", "Threshold",
    "encode_result", "decode_result", "encode_state", "decode_state",
]

def _installed_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("sheared-force-networks")
    except PackageNotFoundError:
        return "unknown"


#: Version of the installed distribution ``sheared-force-networks`` (one for its four packages).
__version__ = _installed_version()
