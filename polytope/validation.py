"""Validation of arguments at a public boundary: one helper per kind, for every package.

:func:`check_scalar` judges one number, :func:`check_array` one array, and
:func:`readonly` freezes an array the package hands out.  ``polytope``,
``yielding``, ``analysis`` and ``paper_figs`` all use these three and no copy
of them; each passes its own error class (a ``ValueError`` subclass of its
``errors.py``) and, where its messages are worded its own way, a message
template, so that a bad value gets the same rules everywhere: bools, strings,
complex numbers, nan and inf are refused wherever a finite real is asked for,
and the message names the argument, what was wanted and what was received,
without NumPy reprs (``-0.52``, not ``np.float64(-0.52)``).
"""

from __future__ import annotations

import numbers

import numpy as np

from .errors import PolytopeError

__all__ = ["check_scalar", "check_array", "readonly", "plain"]


def readonly(a, dtype=None):
    """`a` as an ndarray marked read-only (``None`` passes through).

    The array is not copied when it already is an ndarray of `dtype` (or of
    any dtype when `dtype` is None): callers hand over arrays they own.

    Examples
    --------
    >>> a = readonly([1.0, 2.0])
    >>> a.flags.writeable
    False
    """
    if a is None:
        return None
    a = np.asarray(a, dtype=dtype)
    a.setflags(write=False)
    return a


def plain(value):
    """`value` for a message: NumPy scalars as the Python number they hold.

    Examples
    --------
    >>> plain(np.float64(-0.52)), plain(np.int64(3)), plain("x")
    (-0.52, 3, 'x')
    """
    if isinstance(value, np.generic):
        return value.item()
    return value


def _range_words(lo, hi, lo_open: bool, hi_open: bool) -> list:
    words = []
    if lo is not None:
        words.append(f"{'>' if lo_open else '>='} {plain(lo)}")
    if hi is not None:
        words.append(f"{'<' if hi_open else '<='} {plain(hi)}")
    return words


def _outside(v, lo, hi, lo_open: bool, hi_open: bool):
    """Boolean (array) of the values of `v` outside the bounds."""
    bad = np.zeros(np.shape(v), dtype=bool)
    if lo is not None:
        bad |= (v <= lo) if lo_open else (v < lo)
    if hi is not None:
        bad |= (v >= hi) if hi_open else (v > hi)
    return bad


def check_scalar(name: str, value, *, kind: str = "float", lo=None, hi=None,
                 lo_open: bool = False, hi_open: bool = False, allow_none: bool = False,
                 integral_float: bool = False, error: type = PolytopeError,
                 message: str | None = None, type_message: str | None = None):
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
    integral_float : bool
        With ``kind="int"``, also accept a finite float of integral value
        (``3.0``; a number read from a command line or a JSON file).
    error : type
        Exception class raised (the calling package's own ``ValueError`` subclass).
    message : str, optional
        The message, formatted with ``name``, ``value`` (plain, see :func:`plain`)
        and ``type`` (the type's name); default: "{name} must be <what>; got <value>".
    type_message : str, optional
        The message used instead when `value` is not a number of the right kind
        at all (a string, a bool, a complex number, a non-integral float for
        ``kind="int"``); default `message`.

    Returns
    -------
    int or float or None

    Examples
    --------
    >>> check_scalar("chains", 4, kind="int", lo=1)
    4
    >>> check_scalar("N", 64.0, kind="int", integral_float=True)
    64
    >>> check_scalar("eps", 0.0, lo=0.0, lo_open=True)
    Traceback (most recent call last):
    ...
    polytope.errors.PolytopeError: eps must be a finite real number > 0.0; got 0.0
    >>> check_scalar("tol", -1, message="{name} must be >= 0, got {name}={value!r}", lo=0)
    Traceback (most recent call last):
    ...
    polytope.errors.PolytopeError: tol must be >= 0, got tol=-1
    """
    if value is None and allow_none:
        return None
    if kind not in ("int", "float"):
        raise ValueError(f"kind must be 'int' or 'float'; got {kind!r}")
    want = "an integer" if kind == "int" else "a finite real number"
    rng = _range_words(lo, hi, lo_open, hi_open)
    shown = plain(value)
    default = (f"{name} must be {want}{' ' + ' and '.join(rng) if rng else ''}"
               f"{' or None' if allow_none else ''}; got {shown!r}")

    def fail(wrong_type: bool):
        template = type_message if (wrong_type and type_message is not None) else message
        if template is not None:
            return error(template.format(name=name, value=shown, type=type(value).__name__))
        return error(f"{default} ({type(value).__name__})" if wrong_type else default)

    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise fail(True)
    if kind == "int":
        if isinstance(value, numbers.Integral):
            v = int(value)
        elif integral_float and np.isfinite(float(value)) and float(value).is_integer():
            v = int(value)
        else:
            raise fail(True)
    else:
        v = float(value)
        if not np.isfinite(v):
            raise fail(False)
    if _outside(v, lo, hi, lo_open, hi_open):
        raise fail(False)
    return v


def _as_array(name, value, dtype, copy: bool, error):
    if np.iscomplexobj(value) and not np.issubdtype(np.dtype(dtype), np.complexfloating):
        # the cast would drop the imaginary part with only a ComplexWarning
        raise error(f"{name} must hold real numbers; got complex values")
    try:
        return np.array(value, dtype=dtype, copy=True) if copy else np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as e:
        raise error(f"{name} must be an array of {np.dtype(dtype).name} numbers; "
                    f"got {type(value).__name__} ({e})") from e


def _check_shape(name, a, ndim, shape, error) -> None:
    if ndim is not None and a.ndim != ndim:
        raise error(f"{name} must be {ndim}-dimensional; got shape {a.shape}")
    if shape is None:
        return
    want = tuple(shape)
    ok = a.ndim == len(want) and all(w is None or w == s for w, s in zip(want, a.shape))
    if not ok:
        text = "(" + ", ".join("any" if w is None else str(w) for w in want) + ("," if len(want) == 1 else "") + ")"
        raise error(f"{name} must have shape {text}; got {a.shape}")


def check_array(name: str, value, *, dtype=np.float64, ndim: int | None = None, shape=None,
                finite: bool = True, allow_inf: bool = False, lo=None, hi=None,
                lo_open: bool = False, hi_open: bool = False, copy: bool = False,
                frozen: bool = False, error: type = PolytopeError) -> np.ndarray:
    """Validate one array argument and return it as an ndarray of `dtype`.

    Parameters
    ----------
    name : str
        The argument's name, used in the message.
    value : array_like
        What the caller passed (never modified).
    dtype : dtype
        Conversion target (default float64).  Complex input is refused for a
        real `dtype` (a cast would drop the imaginary part).
    ndim : int, optional
        Required number of dimensions.
    shape : tuple of (int or None), optional
        Required shape; ``None`` entries match any length (``(None, 2)``).
    finite : bool
        Refuse nan and inf (with `allow_inf`, refuse nan only).
    allow_inf : bool
        Accept infinite entries (e.g. an unknown standard error) but not nan.
    lo, hi : number, optional
        Bounds on every entry, closed unless `lo_open` / `hi_open`.
    copy : bool
        Return a private copy (the caller's array is never changed either way).
    frozen : bool
        Mark the result read-only (a copy is taken first unless `copy`).
    error : type
        Exception class raised.

    Returns
    -------
    ndarray

    Examples
    --------
    >>> check_array("radii", [0.5, 0.7], ndim=1, lo=0, lo_open=True)
    array([0.5, 0.7])
    >>> check_array("positions", [[0.0, 1.0]], shape=(None, 2)).shape
    (1, 2)
    >>> check_array("radii", [0.5, -0.52], lo=0, lo_open=True)
    Traceback (most recent call last):
    ...
    polytope.errors.PolytopeError: radii must be > 0 everywhere; entry 1 is -0.52
    """
    a = _as_array(name, value, dtype, copy or frozen, error)
    _check_shape(name, a, ndim, shape, error)
    if a.size and np.issubdtype(a.dtype, np.floating):
        bad = np.isnan(a) if (allow_inf or not finite) else ~np.isfinite(a)
        if (finite or allow_inf) and bad.any():
            i = int(np.flatnonzero(bad.ravel())[0])
            raise error(f"{name} must be {'free of nan' if allow_inf else 'finite'}; "
                        f"entry {_index(a, i)} is {plain(a.ravel()[i])!r}")
    if a.size and (lo is not None or hi is not None):
        out = _outside(a, lo, hi, lo_open, hi_open)
        if out.any():
            i = int(np.flatnonzero(out.ravel())[0])
            raise error(f"{name} must be {' and '.join(_range_words(lo, hi, lo_open, hi_open))} "
                        f"everywhere; entry {_index(a, i)} is {plain(a.ravel()[i])!r}")
    if frozen:
        a.setflags(write=False)
    return a


def _index(a, flat: int):
    """The index of flat position `flat` of `a`, as a plain int or tuple of ints."""
    if a.ndim == 1:
        return flat
    return tuple(int(k) for k in np.unravel_index(flat, a.shape))
