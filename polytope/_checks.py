"""Former home of the validation helpers: they live in :mod:`polytope.validation`."""

from .validation import check_scalar, readonly

__all__ = ["check_scalar", "readonly"]
