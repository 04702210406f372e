"""Periodic packings of disks: the :class:`Packing` value.

A packing is ``N >= 2`` disks with centres ``positions (N, 2)`` and radii
``radii (N,)`` in a periodic rectangle ``[0, Lx) x [0, Ly)`` (``box = (Lx, Ly)``).
Lengths are in the unit of the radii (the generator uses small radius 0.5, so
``sigma = R_i + R_j = 1`` for two small disks). ``meta`` is a dict of JSON
values: for generated packings the potential (``"wca"`` or ``"harmonic"``),
``range_factor`` (the potential's range in units of ``R_i + R_j``), ``phi``,
``phi_eff``, ``z_target``, ``z``, ``seed``, ``energy``, ``max_force_ratio`` ...
(see :func:`yielding.generate_packing`).

The value knows nothing of files: :mod:`yielding.io` reads and writes it
(:func:`yielding.read_packing`, :func:`yielding.write_packing`), in the
package's own formats (``*.npz``, ``x y r`` text with a ``# box`` line) and
in other programs' (LAMMPS dumps, extended XYZ, CSV).
"""

from __future__ import annotations

import json
import types
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from polytope.validation import check_array, readonly

from .errors import InvalidPackingError

__all__ = ["Packing"]


def _json_value(v: Any, key: str) -> Any:
    """Convert numpy scalars/arrays to plain JSON values (meta must survive save/load)."""
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, Mapping):
        return {str(k): _json_value(x, f"{key}.{k}") for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_value(x, key) for x in v]
    if v is None or isinstance(v, (bool, int, float, str)):
        return v
    raise InvalidPackingError(
        f"meta[{key!r}] = {v!r} of type {type(v).__name__} is not a JSON value "
        "(allowed: None, bool, int, float, str, lists and dicts of these)")


def _normalise_meta(meta: Mapping[str, Any] | None) -> types.MappingProxyType:
    if meta is None:
        meta = {}
    if not isinstance(meta, Mapping):
        raise InvalidPackingError(f"meta must be a mapping, got {type(meta).__name__}")
    plain = {str(k): _json_value(v, str(k)) for k, v in meta.items()}
    # A JSON round trip here makes the in-memory meta identical to what a
    # save/load round trip returns (tuples become lists, keys strings).
    plain = json.loads(json.dumps(plain, allow_nan=True))
    return types.MappingProxyType(plain)


@dataclass(frozen=True, eq=False)
class Packing:
    """Disks in a periodic rectangular box.

    Parameters
    ----------
    positions : (N, 2) array_like of float
        Disk centres (length unit of the radii). Stored wrapped into
        ``[0, Lx) x [0, Ly)``.
    radii : (N,) array_like of float
        Disk radii, all > 0.
    box : (2,) array_like of float, or float
        Side lengths ``(Lx, Ly)`` of the periodic box, > 0 (a scalar means a
        square box).
    meta : dict, optional
        JSON-serialisable information (potential, phi, seed...). Stored as a
        read-only mapping.

    Raises
    ------
    InvalidPackingError
        Wrong shapes, NaN/inf, ``radii <= 0``, ``N < 2``, ``box <= 0``, or
        meta that is not JSON.

    Notes
    -----
    The arrays are private read-only float64 copies; the caller's arrays are
    never modified. Two packings compare equal when all arrays are
    bitwise-equal and the meta dicts are equal.
    """

    positions: np.ndarray
    radii: np.ndarray
    box: np.ndarray
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        # The constructor is the package's validation boundary for packings
        # (loaders and the generator go through it too): its own arguments
        # are replaced, once, by the validated read-only copies.
        for name, value in _normalised_fields(self.positions, self.radii, self.box,
                                              self.meta).items():
            object.__setattr__(self, name, value)

    # -- derived values ---------------------------------------------------
    @property
    def n(self) -> int:
        """Number of disks ``N``."""
        return int(self.radii.shape[0])

    @property
    def volume(self) -> float:
        """Box area ``Lx * Ly``."""
        return float(self.box[0] * self.box[1])

    @property
    def phi(self) -> float:
        """Packing fraction ``sum(pi R_i^2) / (Lx Ly)`` of the disks of radius ``R_i``."""
        return float(np.pi * np.sum(self.radii ** 2) / self.volume)

    def summary(self) -> str:
        """One-line description (N, box, phi and the main meta entries)."""
        keys = ("potential", "phi_eff", "z_target", "z", "n_rattlers", "max_force_ratio", "seed")
        extra = ", ".join(f"{k}={self.meta[k]!r}" for k in keys if k in self.meta)
        s = f"Packing(N={self.n}, box=({self.box[0]:.6g}, {self.box[1]:.6g}), phi={self.phi:.6g}"
        return s + (f", {extra})" if extra else ")")

    def __repr__(self) -> str:
        return self.summary()

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Packing):
            return NotImplemented
        return (np.array_equal(self.positions, other.positions)
                and np.array_equal(self.radii, other.radii)
                and np.array_equal(self.box, other.box)
                and dict(self.meta) == dict(other.meta))

    __hash__ = None  # type: ignore[assignment]

    def __reduce__(self):
        # the read-only meta mapping cannot be pickled; rebuild from a plain dict
        return (Packing, (np.array(self.positions), np.array(self.radii),
                          np.array(self.box), dict(self.meta)))


def _normalised_fields(positions, radii, box, meta) -> dict[str, Any]:
    """The fields of a :class:`Packing` from its constructor's arguments.

    Float64 private copies, validated (the message names the argument and the
    bad value), positions wrapped into the box, every array read-only, and
    meta as a read-only mapping of JSON values.
    """
    def arr(name, value, **kw):
        return check_array(name, value, error=InvalidPackingError, **kw)

    # every argument converted first (a non-number anywhere is named before any shape)
    pos = arr("positions", positions, finite=False, copy=True)
    radii = arr("radii", radii, finite=False, copy=True)
    box = arr("box", box, finite=False, copy=True)
    if box.ndim == 0:
        box = np.array([box, box], dtype=np.float64)
    box = arr("box", box, shape=(2,), lo=0.0, lo_open=True)
    pos = arr("positions", pos, shape=(None, 2), finite=False)
    n = pos.shape[0]
    if n < 2:
        raise InvalidPackingError(f"a packing needs N >= 2 disks, got N = {n}")
    radii = arr("radii", radii, shape=(n,), finite=False)
    pos = arr("positions", pos)
    radii = arr("radii", radii, lo=0.0, lo_open=True)
    wrapped = np.mod(pos, box)
    # np.mod of a tiny negative number can round to exactly L.
    wrapped[wrapped >= box] = 0.0
    return {"positions": readonly(wrapped), "radii": readonly(radii.copy()),
            "box": readonly(box.copy()), "meta": _normalise_meta(meta)}
