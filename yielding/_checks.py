"""Validation helpers of :mod:`yielding`: read-only arrays and scalar arguments.

Both are the ``polytope`` package's own (:mod:`polytope._checks`), so a frozen
value is frozen the same way in both packages and a scalar is judged by the
same rules (bools, strings, complex, nan and inf are refused); only the error
class and the message are ``yielding``'s.
"""

from __future__ import annotations

import numbers

from polytope._checks import check_scalar, readonly

from .errors import InvalidOptionError

__all__ = ["readonly", "check_real"]


def check_real(name: str, value, message: str, *, type_message: str | None = None,
               kind: str = "float", lo=None, hi=None, lo_open: bool = False,
               hi_open: bool = False, error: type = InvalidOptionError):
    """Validate one scalar argument; return it as ``float`` (``int`` for ``kind="int"``).

    Parameters
    ----------
    name : str
        The argument's name.
    value : object
        What the caller passed.
    message : str
        Message of the error, formatted with ``name``, ``value`` and ``type``
        (the type's name), e.g. ``"{name} must be > 0, got {name}={value!r}"``.
    type_message : str, optional
        Message used instead when `value` is not a number of the right kind
        at all (a string, a bool, a complex number...); default `message`.
    kind, lo, hi, lo_open, hi_open
        As for :func:`polytope._checks.check_scalar`: ``"float"`` accepts any
        finite real number, ``"int"`` any integer; bounds are closed unless
        open.
    error : type
        Exception class raised.

    Examples
    --------
    >>> check_real("tol", 1e-9, "{name} must be in [0, 0.1), got {name}={value!r}",
    ...            lo=0.0, hi=0.1, hi_open=True)
    1e-09
    >>> check_real("N", 8, "{name} must be an integer >= 16, got {name}={value!r}",
    ...            kind="int", lo=16)
    Traceback (most recent call last):
    ...
    yielding.errors.InvalidOptionError: N must be an integer >= 16, got N=8
    """
    try:
        return check_scalar(name, value, kind=kind, lo=lo, hi=hi, lo_open=lo_open,
                            hi_open=hi_open, error=error)
    except error as e:
        number = numbers.Integral if kind == "int" else numbers.Real
        wrong_type = isinstance(value, bool) or not isinstance(value, number)
        template = type_message if (wrong_type and type_message is not None) else message
        raise error(template.format(name=name, value=value, type=type(value).__name__)) from e
