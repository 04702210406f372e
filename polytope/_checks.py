"""Validation helpers of the ``polytope`` package: read-only arrays and scalar arguments.

Every module of ``polytope`` (``sampling`` included) uses these two and no copy of
them, so a frozen value is frozen the same way everywhere and a bad scalar gets
the same message whichever function received it.
"""

from __future__ import annotations

import numbers

import numpy as np

from .errors import PolytopeError


def readonly(a, dtype=None):
    """`a` as an ndarray marked read-only (``None`` passes through).

    The array is not copied when it already is an ndarray of `dtype` (or of
    any dtype when `dtype` is None): callers hand over arrays they own.
    """
    if a is None:
        return None
    a = np.asarray(a, dtype=dtype)
    a.setflags(write=False)
    return a


def check_scalar(name: str, value, *, kind: str = "float", lo=None, hi=None,
                 lo_open: bool = False, hi_open: bool = False, allow_none: bool = False,
                 error: type = PolytopeError):
    """Validate one scalar argument and return it as ``int`` or ``float``.

    Parameters
    ----------
    name : str
        The argument's name, used in the message.
    value : object
        What the caller passed.
    kind : {"int", "float"}
        ``"int"`` accepts Python and NumPy integers (not bools); ``"float"`` any
        finite real number (not bools, strings, complex, nan or inf).
    lo, hi : number, optional
        Bounds, closed unless `lo_open` / `hi_open`.
    allow_none : bool
        Return ``None`` for ``None`` instead of refusing it.
    error : type
        Exception class raised (the calling package's own ``ValueError`` subclass).

    Examples
    --------
    >>> check_scalar("chains", 4, kind="int", lo=1)
    4
    >>> check_scalar("eps", 0.0, lo=0.0, lo_open=True)
    Traceback (most recent call last):
    ...
    polytope.errors.PolytopeError: eps must be a finite real number > 0.0; got 0.0
    """
    if value is None and allow_none:
        return None
    want = "an integer" if kind == "int" else "a finite real number"
    rng = []
    if lo is not None:
        rng.append(f"{'>' if lo_open else '>='} {lo}")
    if hi is not None:
        rng.append(f"{'<' if hi_open else '<='} {hi}")
    what = f"{name} must be {want}{' ' + ' and '.join(rng) if rng else ''}" \
           f"{' or None' if allow_none else ''}; got {value!r}"
    wrong_type = error(f"{what} ({type(value).__name__})")
    if isinstance(value, (bool, np.bool_)):
        raise wrong_type
    if kind == "int":
        if not isinstance(value, numbers.Integral):
            raise wrong_type
        v = int(value)
    elif kind == "float":
        if not isinstance(value, numbers.Real):
            raise wrong_type
        v = float(value)
        if not np.isfinite(v):
            raise error(what)
    else:
        raise ValueError(f"kind must be 'int' or 'float'; got {kind!r}")
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise error(what)
    if hi is not None and (v >= hi if hi_open else v > hi):
        raise error(what)
    return v
