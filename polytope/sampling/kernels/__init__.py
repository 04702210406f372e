"""Markov kernels of the uniform samplers, registered in :data:`KERNELS`.

Importing this package registers ``"chr"``, ``"har"``, ``"ball"`` and
``"billiard"``; :mod:`.sparse` holds the billiard's sparse projector route.
"""

from .base import KERNELS, Kernel, register_kernel
# each module registers its kernel on import (in this order in KERNELS)
from . import chr as _chr  # noqa: F401
from . import har as _har  # noqa: F401
from . import ball as _ball  # noqa: F401
from . import billiard as _billiard  # noqa: F401

__all__ = ["KERNELS", "Kernel", "register_kernel"]
