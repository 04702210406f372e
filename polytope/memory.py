"""Memory known in advance: estimates checked against a limit before allocating.

Every large array of the package (a dense hull basis or projector, kept
samples, a pilot pool) is checked by :func:`check_fits` before it is
allocated, so a request that cannot fit fails at once with
:class:`polytope.errors.MemoryLimitError` naming the estimate and the limit,
instead of swapping or being killed half-way.

The limit is, in order of precedence:

1. :func:`set_limit` (``None`` restores the default),
2. the environment variable ``POLYTOPE_MEMORY_LIMIT`` (bytes, or a number
   with a unit: ``"4GB"``, ``"512MB"``),
3. :data:`DEFAULT_FRACTION` of the machine's physical memory.

Examples
--------
>>> from polytope import memory
>>> memory.parse_bytes("4GB"), memory.parse_bytes("512 MB"), memory.parse_bytes(1e9)
(4000000000.0, 512000000.0, 1000000000.0)
>>> memory.set_limit("1 GB")
>>> memory.check_fits("a dense projector (n = 20000)", 8 * 20000**2)
Traceback (most recent call last):
...
polytope.errors.MemoryLimitError: a dense projector (n = 20000): needs an estimated 3.20 GB, more than the memory limit of 1.00 GB
>>> memory.set_limit(None)
"""

from __future__ import annotations

import os
import re

from .errors import MemoryLimitError

__all__ = ["DEFAULT_FRACTION", "physical_bytes", "limit_bytes", "set_limit", "parse_bytes",
           "check_fits", "fits"]

#: Share of the physical memory that the package's large arrays may take by default.
DEFAULT_FRACTION = 0.8

_UNITS = {"": 1.0, "b": 1.0, "kb": 1e3, "mb": 1e6, "gb": 1e9, "tb": 1e12,
          "kib": 2.0 ** 10, "mib": 2.0 ** 20, "gib": 2.0 ** 30, "tib": 2.0 ** 40}
_override: float | None = None


def parse_bytes(value) -> float:
    """Bytes from a number or a string such as ``"4GB"``, ``"3.5 GiB"``, ``"2e9"``.

    Raises
    ------
    ValueError
        If the value is not a positive size.
    """
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        out = float(value)
    else:
        m = re.fullmatch(r"\s*([0-9.eE+-]+)\s*([A-Za-z]*)\s*", str(value))
        if m is None or m.group(2).lower() not in _UNITS:
            raise ValueError(f"memory limit: cannot read {value!r} as a size (e.g. '4GB', '512MB', 2e9)")
        try:
            out = float(m.group(1)) * _UNITS[m.group(2).lower()]
        except ValueError as e:
            raise ValueError(f"memory limit: cannot read {value!r} as a size") from e
    if not out > 0 or out != out or out == float("inf"):
        raise ValueError(f"memory limit: must be a positive finite size, got {value!r}")
    return out


def physical_bytes() -> float:
    """Physical memory of this machine (bytes); 8 GB if the system does not say."""
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 8e9


def limit_bytes() -> float:
    """The memory limit in force (bytes): see the module docstring for its sources."""
    if _override is not None:
        return _override
    env = os.environ.get("POLYTOPE_MEMORY_LIMIT")
    if env:
        return parse_bytes(env)
    return DEFAULT_FRACTION * physical_bytes()


def set_limit(value) -> None:
    """Set the memory limit for this process (``None``: back to the default)."""
    global _override
    _override = None if value is None else parse_bytes(value)


def fits(nbytes: float) -> bool:
    """Whether an allocation of ``nbytes`` is within the limit."""
    return float(nbytes) <= limit_bytes()


def check_fits(what: str, nbytes: float, hint: str = "") -> None:
    """Raise :class:`MemoryLimitError` if ``nbytes`` exceeds the limit.

    Parameters
    ----------
    what : str
        What would be allocated, with its size parameters (for the message).
    nbytes : float
        Estimated bytes.
    hint : str
        What the user can do instead (appended to the message).
    """
    limit = limit_bytes()
    if float(nbytes) > limit:
        raise MemoryLimitError(what, nbytes, limit, hint)
