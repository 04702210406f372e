"""Periodic packings of disks: the :class:`Packing` value and its file formats.

A packing is ``N >= 2`` disks with centres ``positions (N, 2)`` and radii
``radii (N,)`` in a periodic rectangle ``[0, Lx) x [0, Ly)`` (``box = (Lx, Ly)``).
Lengths are in the unit of the radii (the generator uses small radius 0.5, so
``sigma = R_i + R_j = 1`` for two small disks). ``meta`` is a dict of JSON
values: for generated packings the potential (``"wca"`` or ``"harmonic"``),
``range_factor`` (the potential's range in units of ``R_i + R_j``), ``phi``,
``phi_eff``, ``z_target``, ``z``, ``seed``, ``energy``, ``max_force_ratio`` ...
(see :func:`yielding.generate_packing`).

File formats
------------
``Packing.save(path)`` writes, and ``load_packing(path)`` reads, two formats,
chosen by the file name: ``*.npz`` is NumPy's archive, anything else is text.

* ``.npz``: arrays ``positions`` (N, 2) float64, ``radii`` (N,) float64,
  ``box`` (2,) float64 and ``meta`` (0-d unicode string holding the meta dict
  as JSON). Loaded with ``allow_pickle=False``.
* text: UTF-8, one disk per line as three numbers ``x y r`` separated by
  white space. Lines starting with ``#`` are comments, except two header
  lines: ``# box Lx Ly`` (required, exactly once) and ``# meta {...}``
  (optional, the meta dict as one line of JSON). Blank lines are ignored.
  Numbers are written with 17 significant digits (``%.17g``), so a save/load
  round trip reproduces every float64 exactly. Example::

      # yielding packing (x y r per line)
      # box 10 10
      # meta {"potential": "harmonic"}
      1.25 3.5 0.5
      2.25 3.5 0.5

A malformed file raises :class:`~yielding.errors.InvalidPackingError` (a
``ValueError``) naming the file, the line number and the problem.
"""

from __future__ import annotations

import json
import math
import os
import types
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ._checks import readonly
from .errors import InvalidPackingError

__all__ = ["Packing", "load_packing"]

_TEXT_HEADER = "# yielding packing (x y r per line)"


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

    # -- files ------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """Write the packing to ``path`` (``*.npz``: NumPy archive; else text).

        Parameters
        ----------
        path : str or path-like
            Target file; its suffix chooses the format (see the module
            docstring). Parent directories must exist. The write is atomic
            (temporary file in the same directory, then ``os.replace``): if it
            fails, an existing file at ``path`` is left intact.

        Returns
        -------
        Path
            The path written.
        """
        path = Path(path)
        meta_json = json.dumps(dict(self.meta), allow_nan=True)
        if path.suffix.lower() == ".npz":
            def write(fh):
                np.savez(fh, positions=self.positions, radii=self.radii, box=self.box,
                         meta=np.array(meta_json))
        else:
            lines = [_TEXT_HEADER,
                     f"# box {self.box[0]:.17g} {self.box[1]:.17g}",
                     f"# meta {meta_json}"]
            data = np.column_stack([self.positions, self.radii])
            lines.extend(f"{x:.17g} {y:.17g} {r:.17g}" for x, y, r in data)
            text = ("\n".join(lines) + "\n").encode("utf-8")

            def write(fh):
                fh.write(text)
        atomic_write(path, write)
        return path


def _normalised_fields(positions, radii, box, meta) -> dict[str, Any]:
    """The fields of a :class:`Packing` from its constructor's arguments.

    Float64 private copies, validated (the message names the argument and the
    bad value), positions wrapped into the box, every array read-only, and
    meta as a read-only mapping of JSON values.
    """
    pos = _as_float_array(positions, "positions")
    radii = _as_float_array(radii, "radii")
    box = _as_float_array(box, "box")
    if box.ndim == 0:
        box = np.array([box, box], dtype=np.float64)
    if box.shape != (2,):
        raise InvalidPackingError(f"box must have shape (2,) (Lx, Ly), got shape {box.shape}")
    if not np.all(np.isfinite(box)) or np.any(box <= 0):
        raise InvalidPackingError(f"box must be finite and > 0, got box = {box.tolist()}")
    if pos.ndim != 2 or pos.shape[1] != 2:
        raise InvalidPackingError(f"positions must have shape (N, 2), got shape {pos.shape}")
    n = pos.shape[0]
    if n < 2:
        raise InvalidPackingError(f"a packing needs N >= 2 disks, got N = {n}")
    if radii.shape != (n,):
        raise InvalidPackingError(
            f"radii must have shape (N,) = ({n},) to match positions, got shape {radii.shape}")
    bad = np.flatnonzero(~np.all(np.isfinite(pos), axis=1))
    if bad.size:
        raise InvalidPackingError(
            f"positions must be finite: positions[{bad[0]}] = {pos[bad[0]].tolist()} "
            f"({bad.size} non-finite rows)")
    bad = np.flatnonzero(~np.isfinite(radii) | ~(radii > 0))
    if bad.size:
        raise InvalidPackingError(
            f"radii must be finite and > 0: radii[{bad[0]}] = {float(radii[bad[0]])!r} "
            f"({bad.size} bad values)")
    wrapped = np.mod(pos, box)
    # np.mod of a tiny negative number can round to exactly L.
    wrapped[wrapped >= box] = 0.0
    return {"positions": readonly(wrapped), "radii": readonly(radii.copy()),
            "box": readonly(box.copy()), "meta": _normalise_meta(meta)}


def atomic_write(path: Path, write) -> None:
    """Write a file through ``write(fh)`` atomically.

    The data go to a temporary file in the target's directory, are flushed and
    fsync'ed, and the temporary file is moved onto ``path`` with
    :func:`os.replace` (atomic on POSIX and Windows): a failure at any point
    leaves an existing file at ``path`` untouched and no partial file behind.
    """
    import tempfile

    fd, tmp = tempfile.mkstemp(dir=path.parent if str(path.parent) else ".",
                               prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _as_float_array(a, name: str) -> np.ndarray:
    # complex input would be cast with only a ComplexWarning: a silent wrong number
    if np.iscomplexobj(a):
        raise InvalidPackingError(f"{name} must be real numbers, got complex values {a!r:.80}")
    try:
        return np.array(a, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InvalidPackingError(f"{name} must be an array of numbers, got {a!r:.80}") from e


def load_packing(path: str | os.PathLike) -> Packing:
    """Read a packing written by :meth:`Packing.save` (or by hand, text format).

    Parameters
    ----------
    path : str or path-like
        ``*.npz`` or a text file (format in the module docstring). A LAMMPS
        dump (``*.dump``, ``*.lammpstrj``), extxyz (``*.xyz``, ``*.extxyz``)
        or CSV (``*.csv``, with a ``# box`` line) file is read by
        :func:`yielding.read_packing`.

    Returns
    -------
    Packing

    Raises
    ------
    InvalidPackingError
        (a ``ValueError``) for a malformed file; the message names the file,
        the line (text format) or the array (npz) and the problem.
    FileNotFoundError
        If the file does not exist.
    """
    path = Path(path)
    if path.suffix.lower() == ".npz":
        return _load_npz(path)
    from .io import FORMATS

    if any(path.suffix.lower() in FORMATS[k] for k in ("lammps", "extxyz", "csv")):
        from .io import read_packing

        return read_packing(path)
    return _load_text(path)


def _load_npz(path: Path) -> Packing:
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in ("positions", "radii", "box") if k not in z.files]
            if missing:
                raise InvalidPackingError(f"{path}: npz archive lacks the array(s) {missing}")
            arrays = {k: z[k] for k in ("positions", "radii", "box")}
            meta_json = str(z["meta"][()]) if "meta" in z.files else "{}"
    except InvalidPackingError:
        raise
    except (OSError, ValueError) as e:
        raise InvalidPackingError(f"{path}: not a readable npz archive ({e})") from e
    try:
        meta = json.loads(meta_json)
    except json.JSONDecodeError as e:
        raise InvalidPackingError(f"{path}: array 'meta' is not valid JSON ({e})") from e
    try:
        return Packing(arrays["positions"], arrays["radii"], arrays["box"], meta)
    except InvalidPackingError as e:
        raise InvalidPackingError(f"{path}: {e}") from e


def _load_text(path: Path) -> Packing:
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise InvalidPackingError(f"{path}: not a UTF-8 text file ({e})") from e
    box = None
    box_line = 0
    meta: dict = {}
    rows: list[tuple[float, float, float]] = []
    for k, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        where = f"{path}: line {k}"
        if line.startswith("#"):
            body = line[1:].strip()
            word, _, rest = body.partition(" ")
            if word == "box":
                if box is not None:
                    raise InvalidPackingError(f"{where}: second '# box' line (first on line {box_line})")
                fields = rest.split()
                if len(fields) != 2:
                    raise InvalidPackingError(
                        f"{where}: '# box' needs two numbers 'Lx Ly', got {raw.strip()!r}")
                box = [_parse_float(s, where, "box") for s in fields]
                if not all(math.isfinite(v) and v > 0 for v in box):
                    raise InvalidPackingError(f"{where}: box must be finite and > 0, got {box}")
                box_line = k
            elif word == "meta":
                try:
                    meta = json.loads(rest)
                except json.JSONDecodeError as e:
                    raise InvalidPackingError(f"{where}: '# meta' is not valid JSON ({e})") from e
                if not isinstance(meta, dict):
                    raise InvalidPackingError(f"{where}: '# meta' must be a JSON object, got {rest!r:.60}")
            continue
        fields = line.split()
        if len(fields) != 3:
            raise InvalidPackingError(
                f"{where}: expected 3 numbers 'x y r', got {len(fields)} field(s): {line!r:.80}")
        x, y, r = (_parse_float(s, where, name) for s, name in zip(fields, "xyr"))
        if not (math.isfinite(x) and math.isfinite(y)):
            raise InvalidPackingError(f"{where}: position must be finite, got x={x!r}, y={y!r}")
        if not (math.isfinite(r) and r > 0):
            raise InvalidPackingError(f"{where}: radius must be finite and > 0, got r={r!r}")
        rows.append((x, y, r))
    if box is None:
        raise InvalidPackingError(
            f"{path}: no '# box Lx Ly' header line (for header-less 'x y r' text use "
            "yielding.read_packing(path, box=(Lx, Ly)))")
    if len(rows) < 2:
        raise InvalidPackingError(f"{path}: a packing needs N >= 2 disks, found {len(rows)} data line(s)")
    data = np.array(rows, dtype=np.float64)
    try:
        return Packing(data[:, :2], data[:, 2], np.array(box), meta)
    except InvalidPackingError as e:
        raise InvalidPackingError(f"{path}: {e}") from e


def _parse_float(s: str, where: str, name: str) -> float:
    try:
        return float(s)
    except ValueError as e:
        raise InvalidPackingError(f"{where}: {name} = {s!r} is not a number") from e
