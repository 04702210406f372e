"""Validation helper of :mod:`paper_figs`: one scalar check for configuration values.

Every scalar of a :class:`~paper_figs.run.config.RunConfig` (and the executor's
``jobs``) goes through :func:`check_value`, so a bad value gets the same kind
of message, naming the field and the value, whichever field it is.  Read-only
arrays come from :func:`polytope._checks.readonly` (no copy of it here).
"""

from __future__ import annotations

import math
import numbers

from ..errors import ConfigError

__all__ = ["check_value"]


def _range_text(integer: bool, lo, hi, lo_open: bool, hi_open: bool) -> str:
    if lo is not None and hi is not None:
        return (f"{'be an integer in' if integer else 'lie in'} {'(' if lo_open else '['}{lo:g}, "
                f"{hi:g}{')' if hi_open else ']'}")
    kind = "be an integer " if integer else "be "
    if lo is not None:
        return f"{kind}{'>' if lo_open else '>='} {lo:g}"
    if hi is not None:
        return f"{kind}{'<' if hi_open else '<='} {hi:g}"
    return "be an integer" if integer else "be a finite number"


def check_value(name: str, value, *, integer: bool = False, lo=None, hi=None, lo_open: bool = False,
                hi_open: bool = False, suffix: str = "", error: type = ConfigError):
    """Validate one scalar configuration value and return it as ``int`` or ``float``.

    Parameters
    ----------
    name : str
        The field's name, used in the message.
    value : object
        What was given.
    integer : bool
        Accept only integral values (``3`` or ``3.0``, not ``3.5``, nan or a bool).
    lo, hi : number, optional
        Bounds, closed unless `lo_open` / `hi_open`.
    suffix : str
        Appended to the range in the message (a unit: ``" seconds"``).
    error : type
        Exception class raised.

    Examples
    --------
    >>> check_value("N", 64.0, integer=True, lo=8)
    64
    >>> check_value("N", float("nan"), integer=True, lo=8)
    Traceback (most recent call last):
    ...
    paper_figs.errors.ConfigError: N must be an integer, got N=nan
    >>> check_value("tau_cap", 1.0, lo=0, hi=1, lo_open=True, hi_open=True)
    Traceback (most recent call last):
    ...
    paper_figs.errors.ConfigError: tau_cap must lie in (0, 1), got 1.0
    """
    real = (not isinstance(value, bool) and isinstance(value, numbers.Real)
            and math.isfinite(float(value)))
    if integer and not (real and int(value) == value):
        raise error(f"{name} must be an integer, got {name}={value!r}")
    v = (int(value) if integer else float(value)) if real else None
    if v is None or (lo is not None and (v <= lo if lo_open else v < lo)) or (
            hi is not None and (v >= hi if hi_open else v > hi)):
        raise error(f"{name} must {_range_text(integer, lo, hi, lo_open, hi_open)}{suffix}, got {value!r}")
    return v
