"""Markov kernels of the uniform samplers, registered in :data:`KERNELS`.

Importing this package registers ``"chr"``, ``"har"`` and ``"ball"``, and
``"billiard"`` if ``kernels/billiard.py`` is present.
"""

from .base import KERNELS, Kernel, register_kernel
from . import chr as _chr  # noqa: F401  (registers "chr")

try:  # optional kernels: each module registers itself on import
    from . import har as _har  # noqa: F401
except ImportError:  # pragma: no cover
    pass
try:
    from . import ball as _ball  # noqa: F401
except ImportError:  # pragma: no cover
    pass
try:
    from . import billiard as _billiard  # noqa: F401
except ImportError as _e:  # pragma: no cover - written in parallel (issue 5)
    if getattr(_e, "name", None) not in (__name__ + ".billiard",):
        raise

__all__ = ["KERNELS", "Kernel", "register_kernel"]
