"""Every file format of :mod:`yielding`: packings in and out, and force networks to files.

Packings
--------
:func:`read_packing` is the one entry point for reading a 2D disk packing
into a :class:`~yielding.Packing` (ready for :func:`yielding.contact_network`),
:func:`write_packing` for writing one; the format is chosen by ``format`` or
the file name:

``"npz"``               NumPy's archive (``*.npz``): arrays ``positions``
                        (N, 2) float64, ``radii`` (N,) float64, ``box`` (2,)
                        float64 and ``meta`` (0-d unicode string holding the
                        meta dict as JSON); loaded with ``allow_pickle=False``
``"text"``              the package's text format (any other suffix, with a
                        ``# box`` line): see below
``"lammps"``            a LAMMPS dump (``*.dump``, ``*.lammpstrj``): the
                        ``ITEM: BOX BOUNDS`` (orthogonal box; x and y bounds,
                        z ignored) and ``ITEM: ATOMS`` with columns ``x y``
                        (or ``xu yu``, or scaled ``xs ys``) and ``radius`` or
                        ``diameter`` (``id`` optional: rows are sorted by it)
``"extxyz"``            extended XYZ (``*.xyz``, ``*.extxyz``): ``Lattice``
                        (rectangular in x-y), ``Properties`` with ``pos`` and
                        a ``radius`` (or ``radii``, ``diameter``) column; read
                        with :mod:`ase.io` when it is installed (the ``io``
                        extra), by a small parser of this subset otherwise
``"csv"``               comma-separated with a header naming the columns:
                        ``x, y`` and one of ``r, radius, diameter``; ``id``
                        optional (rows sorted by it), other columns ignored;
                        the box from a ``# box Lx Ly`` line above the header
                        or from ``box=``
``"xyr"``               text, one disk per line ``x y r`` (``#`` comment
                        lines ignored but ``# box``, ``# meta``); the box
                        from such a line or from ``box=``
``"gsd"``               HOOMD-blue's GSD (``*.gsd``, read only, with the
                        ``gsd`` package of the ``io`` extra): a 2D frame's
                        ``configuration.box`` (orthogonal) and
                        ``particles.position``, ``particles.diameter``

The text format: UTF-8, one disk per line as three numbers ``x y r``
separated by white space. Lines starting with ``#`` are comments, except two
header lines: ``# box Lx Ly`` (required, exactly once) and ``# meta {...}``
(optional, the meta dict as one line of JSON). Blank lines are ignored.
Example::

    # yielding packing (x y r per line)
    # box 10 10
    # meta {"potential": "harmonic"}
    1.25 3.5 0.5
    2.25 3.5 0.5

:func:`load_packing` reads the package's own two formats (and hands the
suffixes of the others to :func:`read_packing`); a text file read by it must
have its ``# box`` line.

Positions are taken relative to the box's lower corner (``xlo, ylo`` of a
LAMMPS dump; recorded in ``meta["origin"]`` when non-zero). Whether the file
declares the box periodic is recorded in ``meta["periodic"]`` (LAMMPS
boundary flags ``p``, extxyz ``pbc``): :func:`yielding.contact_network` uses
periodic minimum images, so for a box with walls build the network with
:meth:`yielding.ContactNetwork.from_contacts` (``box=None``, contacts from
:func:`yielding.contact_pairs`, the grains at the walls as ``boundary``).
Every writer uses 17 significant digits, so a write/read round trip
reproduces every float64 of positions, radii and box exactly, and writes
atomically (:func:`atomic_write`): a failed write leaves an existing file
intact. The meta travels with the packing in every format (a LAMMPS dump's
first line ``# yielding meta {...}``, extxyz ``yielding_<key>=`` entries for
the scalar ones, ``# meta`` lines of text, CSV and xyr), so its potential,
and with it the contact network, survives a round trip. Text formats may be
gzip, bz2 or xz compressed (by magic number; the format is that of the
suffix before ``.gz``, ``.bz2``, ``.xz``).

Every reader checks the box against the disks (:func:`check_box`): an error
where it cannot be right (disks more than a box length outside it, a
packing fraction above :data:`PHI_IMPOSSIBLE`), a
:class:`~yielding.errors.PackingWarning` where it is doubtful.

A malformed file raises :class:`~yielding.errors.InvalidPackingError` (a
``ValueError``; :class:`~yielding.errors.InvalidFileError` with ``.path``,
``.line`` and ``.problem`` for the formats of other programs) naming the
file, the line and the problem.

Force networks
--------------
:func:`write_networks` writes sampled force networks on one contact network
(e.g. ``SampleResult.samples``, ``(chains, k, n_contacts)``) as ``*.npz``
(arrays ``pairs (n, 2)``, ``phi (n,)``, ``forces (K, n)``, ``chain (K,)``,
``sample (K,)`` and, when known, ``positions``, ``radii``, ``box``,
``boundary``) or as a tidy ``*.csv`` edge list with columns
``i, j, phi, force, sample, chain``, one row per contact per network.
:func:`read_networks` reads either back exactly into a :class:`ForceNetworks`.
"""

from __future__ import annotations

import io as _stdio
import json
import math
import os
import shlex
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from polytope.validation import check_array, readonly

from .errors import InvalidFileError, InvalidNetworkError, InvalidOptionError, InvalidPackingError
from .packing import Packing

__all__ = ["read_packing", "write_packing", "check_box", "COMPRESSION", "PHI_IMPOSSIBLE", "PHI_DOUBTFUL", "load_packing", "read_npz", "write_npz", "read_text",
           "write_text", "atomic_write", "read_lammps_dump", "write_lammps_dump",
           "read_extxyz", "write_extxyz", "read_csv", "write_csv", "read_xyr", "write_xyr", "read_gsd",
           "ForceNetworks", "write_networks", "read_networks", "FORMATS", "format_of"]

#: Packing file formats and the file-name suffixes that select them.
FORMATS = {"npz": (".npz",), "text": (".txt", ".dat"), "lammps": (".dump", ".lammpstrj"),
           "extxyz": (".xyz", ".extxyz"), "csv": (".csv",), "xyr": (".xyr",), "gsd": (".gsd",)}
_G = "%.17g"


#: Compression suffixes read transparently (the format is that of the suffix before them).
COMPRESSION = {".gz": "gzip", ".bz2": "bz2", ".xz": "lzma"}
_MAGIC = ((b"\x1f\x8b", "gzip"), (b"BZh", "bz2"), (b"\xfd7zXZ\x00", "lzma"))


def _suffix(path) -> str:
    """The suffix naming the format: ``pk.dump.gz`` -> ``.dump``."""
    p = Path(path)
    return Path(p.stem).suffix.lower() if p.suffix.lower() in COMPRESSION else p.suffix.lower()


def _read_bytes(path: Path) -> bytes:
    """The file's bytes, decompressed when it is gzip, bz2 or xz (by its magic number)."""
    import importlib

    data = path.read_bytes()
    for magic, module in _MAGIC:
        if data.startswith(magic):
            try:
                return importlib.import_module(module).decompress(data)
            except (OSError, EOFError, ValueError) as e:
                raise InvalidFileError(path, None, f"a damaged {module} file ({e})") from e
    return data


def _text(path: Path) -> str:
    try:
        return _read_bytes(path).decode("utf-8")
    except UnicodeDecodeError as e:
        raise InvalidFileError(path, None, f"not a UTF-8 text file ({e})") from e


def format_of(path, format: str | None = None) -> str:
    """The packing format of ``path``: ``format`` if given, else from the suffix.

    A compression suffix (``.gz``, ``.bz2``, ``.xz``) is looked through:
    ``pk.dump.gz`` is a LAMMPS dump. A suffix that names no format means
    text: ``"text"`` if the file has a ``# box`` line, else ``"xyr"``.
    """
    if format is not None:
        if format not in FORMATS:
            raise InvalidOptionError(f"format must be one of {sorted(FORMATS)}, got {format!r}")
        return format
    suffix = _suffix(path)
    for name, suffixes in FORMATS.items():
        if suffix in suffixes and name != "text":
            return name
    return "text" if _has_box_line(Path(path)) else "xyr"


def _has_box_line(path: Path) -> bool:
    try:
        text = _read_bytes(path).decode("utf-8", errors="replace")
    except FileNotFoundError:
        raise
    except (OSError, InvalidFileError):
        return False
    return any(line.strip().startswith("#") and line.strip()[1:].split()[:1] == ["box"]
               for line in text.splitlines())


# ------------------------------------------------------------------ the package's own formats

_TEXT_HEADER = "# yielding packing (x y r per line)"


def atomic_write(path, write) -> None:
    """Write a file through ``write(fh)`` atomically.

    Parameters
    ----------
    path : str or path-like
        Target file (its directory must exist).
    write : callable
        ``write(fh)`` writes the content to the binary file object ``fh``.

    Notes
    -----
    The data go to a temporary file in the target's directory, are flushed and
    fsync'ed, and the temporary file is moved onto ``path`` with
    :func:`os.replace` (atomic on POSIX and Windows): a failure at any point
    leaves an existing file at ``path`` untouched and no partial file behind.
    """
    path = Path(path)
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


def write_npz(path, packing: Packing) -> Path:
    """Write a packing as a NumPy archive (format in the module docstring); atomic."""
    path = Path(path)
    meta_json = json.dumps(dict(packing.meta), allow_nan=True)
    atomic_write(path, lambda fh: np.savez(fh, positions=packing.positions, radii=packing.radii,
                                           box=packing.box, meta=np.array(meta_json)))
    return path


def write_text(path, packing: Packing) -> Path:
    """Write a packing in the package's text format (``# box``, ``# meta``, ``x y r`` lines, 17 digits)."""
    meta_json = json.dumps(dict(packing.meta), allow_nan=True)
    lines = [_TEXT_HEADER, f"# box {packing.box[0]:.17g} {packing.box[1]:.17g}", f"# meta {meta_json}"]
    data = np.column_stack([packing.positions, packing.radii])
    lines.extend(f"{x:.17g} {y:.17g} {r:.17g}" for x, y, r in data)
    return _write_file(path, "\n".join(lines) + "\n")


def load_packing(path) -> Packing:
    """Read a packing in the package's own formats: ``*.npz``, or text with a ``# box`` line.

    The reader of :func:`write_npz` and :func:`write_text` (what
    :func:`write_packing` writes for those suffixes). A LAMMPS dump
    (``*.dump``, ``*.lammpstrj``), extxyz (``*.xyz``, ``*.extxyz``) or CSV
    (``*.csv``) file is handed to :func:`read_packing`; every other suffix is
    read as the text format, whose ``# box`` line is then required (for
    header-less ``x y r`` text use ``read_packing(path, box=...)``).

    Parameters
    ----------
    path : str or path-like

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
    suffix = _suffix(path)
    if suffix in FORMATS["npz"]:
        return read_npz(path)
    if any(suffix in FORMATS[k] for k in ("lammps", "extxyz", "csv")):
        return read_packing(path)
    return read_text(path)


def read_npz(path) -> Packing:
    """Read a packing written by :func:`write_npz`."""
    path = Path(path)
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


def read_text(path) -> Packing:
    """Read a packing in the package's text format (module docstring); the ``# box`` line is required."""
    path = Path(path)
    text = _text(path)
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
    check_box(data[:, :2], data[:, 2], np.array(box), where=f"{path}: line {box_line}")
    try:
        return Packing(data[:, :2], data[:, 2], np.array(box), meta)
    except InvalidPackingError as e:
        raise InvalidPackingError(f"{path}: {e}") from e


def _parse_float(s: str, where: str, name: str) -> float:
    try:
        return float(s)
    except ValueError as e:
        raise InvalidPackingError(f"{where}: {name} = {s!r} is not a number") from e


def read_packing(path, *, format: str | None = None, box=None, frame: int = -1) -> Packing:
    """Read a 2D disk packing from a file of any supported format.

    Parameters
    ----------
    path : str or path-like
    format : {"npz", "text", "lammps", "extxyz", "csv", "xyr", "gsd"}, optional
        Default: from the suffix (see :func:`format_of`).
    box : (2,) array_like of float, or float, optional
        The box ``(Lx, Ly)`` of formats that may lack one (``"csv"``,
        ``"xyr"``); refused for the others.
    frame : int
        Frame of a multi-frame LAMMPS dump or extxyz file (default the last).

    Returns
    -------
    Packing

    Raises
    ------
    InvalidFileError
        A malformed file (message: file, line, problem).
    FileNotFoundError
        No such file.

    Examples
    --------
    >>> import tempfile, pathlib, numpy as np
    >>> from yielding import Packing
    >>> from yielding.io import read_packing, write_packing
    >>> pk = Packing([[0.5, 0.5], [1.5, 0.5]], [0.5, 0.5], (4.0, 3.0))
    >>> with tempfile.TemporaryDirectory() as d:
    ...     p = write_packing(pathlib.Path(d) / "pk.dump", pk)
    ...     back = read_packing(p)
    >>> bool(np.array_equal(back.positions, pk.positions)), back.box.tolist()
    (True, [4.0, 3.0])
    """
    path = Path(path)
    fmt = format_of(path, format)
    if box is not None and fmt not in ("csv", "xyr"):
        raise InvalidOptionError(f"box= is only for the csv and xyr formats; {path} is {fmt!r} "
                                 "and holds its own box")
    if fmt == "npz":
        return read_npz(path)
    if fmt == "text":
        return read_text(path)
    if fmt == "lammps":
        return read_lammps_dump(path, frame=frame)
    if fmt == "extxyz":
        return read_extxyz(path, frame=frame)
    if fmt == "csv":
        return read_csv(path, box=box)
    if fmt == "gsd":
        return read_gsd(path, frame=frame)
    return read_xyr(path, box=box)


def write_packing(path, packing: Packing, *, format: str | None = None) -> Path:
    """Write a packing in any supported format (by ``format`` or the suffix).

    Parameters
    ----------
    path : str or path-like
        Target file; parent directories must exist. A suffix that names no
        format means the package's text format; ``"xyr"`` needs
        ``format="xyr"`` or the suffix ``.xyr``.
    packing : Packing
    format : {"npz", "text", "lammps", "extxyz", "csv", "xyr"}, optional

    Returns
    -------
    Path
        The path written.

    Notes
    -----
    Numbers are written with 17 significant digits: :func:`read_packing`
    gives back positions, radii and box bit for bit (the xyr format holds no
    box: pass it back as ``box=``). The write is atomic (:func:`atomic_write`).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from yielding import Packing
    >>> pk = Packing([[0.5, 0.5], [1.5, 0.5]], [0.5, 0.5], (4.0, 3.0), {"seed": 1})
    >>> with tempfile.TemporaryDirectory() as d:
    ...     back = read_packing(write_packing(pathlib.Path(d) / "pk.txt", pk))
    >>> back == pk
    True
    """
    path = Path(path)
    if format is not None:
        fmt = format_of(path, format)
    else:
        fmt = next((k for k, v in FORMATS.items() if path.suffix.lower() in v), "text")
    if path.suffix.lower() in COMPRESSION:
        raise InvalidOptionError(f"{path}: writing compressed files is not supported; write "
                                 f"{path.with_suffix('')} and compress it")
    if not isinstance(packing, Packing):
        raise InvalidPackingError(f"packing must be a yielding.Packing, got {type(packing).__name__}")
    if fmt == "gsd":
        raise InvalidOptionError(f"{path}: the gsd format is read only; write npz, a LAMMPS dump or "
                                 "extxyz (or the gsd package's own gsd.hoomd.open)")
    writer = {"npz": write_npz, "text": write_text, "lammps": write_lammps_dump,
              "extxyz": write_extxyz, "csv": write_csv, "xyr": write_xyr}[fmt]
    return writer(path, packing)


def _write_file(path, text: str) -> Path:
    path = Path(path)
    data = text.encode("utf-8")
    atomic_write(path, lambda fh: fh.write(data))
    return path


def _lines(path: Path) -> list[str]:
    return _text(path).splitlines()


def _number(path, line: int, s: str, what: str) -> float:
    try:
        return float(s)
    except ValueError as e:
        raise InvalidFileError(path, line, f"{what} = {s!r} is not a number") from e


def _packing(path, line, positions, radii, box, meta, *, data_lines=None, wrapped: bool = True) -> Packing:
    """The Packing of parsed arrays; a bad value becomes an InvalidFileError of the file.

    ``data_lines[k]`` is the file line of disk k (errors name it; else ``line``); ``wrapped``:
    the positions are wrapped into the box (unwrapped LAMMPS columns are not), so their extent
    is checked against it.
    """
    def at(k):
        return int(data_lines[k]) if data_lines is not None else line

    if positions.shape[0] < 2:
        raise InvalidFileError(path, line, f"a packing needs N >= 2 disks, found {positions.shape[0]}")
    bad = np.flatnonzero(~(np.isfinite(radii) & (radii > 0)))
    if bad.size:
        raise InvalidFileError(path, at(bad[0]), f"radius of disk {bad[0]} must be finite and > 0, "
                                                 f"got {float(radii[bad[0]])!r}")
    bad = np.flatnonzero(~np.all(np.isfinite(positions), axis=1))
    if bad.size:
        raise InvalidFileError(path, at(bad[0]), f"position of disk {bad[0]} must be finite, "
                                                 f"got {[float(v) for v in positions[bad[0]]]}")
    try:
        check_box(positions, radii, box, where=str(path), wrapped=wrapped)
        return Packing(positions, radii, box, meta)
    except InvalidPackingError as e:
        raise InvalidFileError(path, line, str(e).removeprefix(f"{path}: ")) from e


#: Packing fraction above which a box cannot be right (the disks would cover it twice over).
PHI_IMPOSSIBLE = 2.0
#: Packing fractions outside which a box is doubtful for a jammed 2D packing (a warning).
PHI_DOUBTFUL = (0.5, 1.0)
#: Fewest disks for which the doubtful cases are warned of.
DOUBT_MIN_N = 16


def check_box(positions, radii, box, *, where: str = "packing", wrapped: bool = True) -> None:
    r"""Check a box against the disks it holds: an error where it cannot be right, a warning where
    it is doubtful.

    Parameters
    ----------
    positions : (N, 2) float
        Centres relative to the box's lower corner.
    radii : (N,) float
    box : (2,) float
    where : str
        Names the source in messages (a file and line).
    wrapped : bool
        The positions should lie in the box (not unwrapped coordinates).

    Raises
    ------
    InvalidPackingError
        Positions more than one box length outside the box (a box too small; for unwrapped
        coordinates pass ``wrapped=False``), or a packing fraction above
        :data:`PHI_IMPOSSIBLE`.

    Warns
    -----
    PackingWarning
        For N >= :data:`DOUBT_MIN_N` disks: a packing fraction outside :data:`PHI_DOUBTFUL`,
        positions outside the box by more than a diameter, or disks spanning less than 3/4 of a
        box side (a box too big).
    """
    import warnings

    from .errors import PackingWarning

    pos = np.asarray(positions, dtype=np.float64)
    r = np.asarray(radii, dtype=np.float64)
    b = np.broadcast_to(np.asarray(box, dtype=np.float64), (2,))
    lo, hi = pos.min(axis=0), pos.max(axis=0)
    size = f"{b[0]:.6g} x {b[1]:.6g}"
    span = f"{lo[0]:.6g}..{hi[0]:.6g} x {lo[1]:.6g}..{hi[1]:.6g}"
    if wrapped and np.any((lo < -b) | (hi >= 2 * b)):
        raise InvalidPackingError(f"{where}: the disks lie at {span}, more than one box length outside "
                                  f"the box {size}: the box is too small (or the coordinates are unwrapped)")
    phi = float(np.pi * np.sum(r ** 2) / (b[0] * b[1]))
    if phi > PHI_IMPOSSIBLE:
        raise InvalidPackingError(f"{where}: packing fraction {phi:.3g} in the box {size}: the disks would "
                                  f"cover it {phi:.2g} times; the box is too small")
    doubts = []
    if r.size < DOUBT_MIN_N:         # a few disks (an example, a test) are no jammed packing to judge
        return
    if not PHI_DOUBTFUL[0] <= phi <= PHI_DOUBTFUL[1]:
        doubts.append(f"packing fraction {phi:.3g} (a jammed 2D packing has about 0.84)")
    d = 2.0 * float(r.max())
    if wrapped and np.any((lo < -d) | (hi > b + d)):
        doubts.append(f"disks at {span}, outside the box {size} by more than a diameter")
    if np.any(hi - lo + d < 0.75 * b):
        doubts.append(f"the disks span only {span} of the box {size} (a box too big leaves every grain "
                      "a rattler)")
    if doubts:
        warnings.warn(f"{where}: the box may be wrong: " + "; ".join(doubts), PackingWarning, stacklevel=3)


def _box_of(path, box) -> np.ndarray:
    if box is None:
        raise InvalidFileError(path, None, "the file holds no box: pass box=(Lx, Ly) "
                                           "(or add a '# box Lx Ly' line)")
    b = check_array("box", box, lo=0.0, lo_open=True, copy=True, error=InvalidOptionError)
    b = np.array([b, b]) if b.ndim == 0 else b
    return check_array("box", b, shape=(2,), error=InvalidOptionError)


def _sorted_by_id(path, line, ids, *arrays):
    """Arrays reordered by increasing integer id (ids must be unique integers)."""
    if np.any(ids != np.round(ids)):
        raise InvalidFileError(path, line, "the id column must hold integers")
    if np.unique(ids).size != ids.size:
        raise InvalidFileError(path, line, "the id column holds a repeated id")
    order = np.argsort(ids, kind="stable")
    return [a[order] for a in arrays]


# ------------------------------------------------------------------ table rows

def _table(path, rows: list[tuple[int, str]], ncol: int, split=str.split, use=None) -> np.ndarray:
    """Float table of ``rows`` (line number, text), ``ncol`` fields each; columns ``use`` (all)."""
    use = list(range(ncol)) if use is None else list(use)
    out = np.empty((len(rows), len(use)))
    for k, (ln, text) in enumerate(rows):
        fields = split(text)
        if len(fields) != ncol:
            raise InvalidFileError(path, ln, f"expected {ncol} fields, got {len(fields)}: {text.strip()!r:.80}")
        for a, c in enumerate(use):
            try:
                out[k, a] = float(fields[c])
            except ValueError as e:
                raise InvalidFileError(path, ln, f"field {c + 1} = {fields[c].strip()!r} is not a number") from e
    return out


# ------------------------------------------------------------------ LAMMPS dump

_LAMMPS_XY = (("x", "y", False), ("xu", "yu", False), ("xs", "ys", True), ("xsu", "ysu", True))


def _lammps_frames(path: Path, lines: list[str]) -> list[dict]:
    """Headers of every frame: timestep, n, bounds, flags, columns, first atom line index."""
    frames, k = [], 0
    cur: dict = {}
    while k < len(lines):
        line = lines[k].strip()
        if not line or line.startswith("#"):      # comments: this package's '# yielding meta {...}'
            k += 1
            continue
        if not line.startswith("ITEM:"):
            raise InvalidFileError(path, k + 1, f"expected an 'ITEM:' line, got {line!r:.80}")
        item = line[5:].strip()
        if item.startswith("TIMESTEP"):
            cur = {"timestep": int(_number(path, k + 2, _at(path, lines, k + 1), "timestep"))}
            k += 2
        elif item.startswith("NUMBER OF ATOMS"):
            n = _number(path, k + 2, _at(path, lines, k + 1), "number of atoms")
            if n != int(n) or n < 0:
                raise InvalidFileError(path, k + 2, f"number of atoms must be a count, got {n!r}")
            cur["n"] = int(n)
            k += 2
        elif item.startswith("BOX BOUNDS"):
            k = _lammps_box(path, lines, k, item, cur)
        elif item.startswith("ATOMS"):
            if "n" not in cur or "bounds" not in cur:
                raise InvalidFileError(path, k + 1, "ITEM: ATOMS before NUMBER OF ATOMS and BOX BOUNDS")
            cur["columns"] = item[5:].split()
            cur["start"] = k + 1
            frames.append(cur)
            k += 1 + cur["n"]
            if k > len(lines):
                raise InvalidFileError(path, len(lines), f"the file ends inside ITEM: ATOMS "
                                                         f"({cur['n']} atoms announced)")
        else:
            raise InvalidFileError(path, k + 1, f"unknown item {line!r:.80}")
    if not frames:
        raise InvalidFileError(path, None, "no 'ITEM: ATOMS' section: not a LAMMPS dump")
    return frames


def _at(path, lines, k) -> str:
    if k >= len(lines):
        raise InvalidFileError(path, k, "the file ends after an ITEM line")
    return lines[k].strip()


def _lammps_box(path, lines, k, item, cur) -> int:
    """Parse ``ITEM: BOX BOUNDS [flags]`` and its three lines into ``cur``; next line index."""
    words = item.split()[2:]
    if any(w in ("xy", "xz", "yz") for w in words):
        raise InvalidFileError(path, k + 1, "a triclinic box is not supported (orthogonal boxes only)")
    flags = [w for w in words if w not in ("abc", "origin")]
    bounds = []
    for d in range(3):
        fields = _at(path, lines, k + 1 + d).split()
        if len(fields) != 2:
            raise InvalidFileError(path, k + 2 + d, f"box bounds need 'lo hi', got {' '.join(fields)!r:.60}")
        bounds.append([_number(path, k + 2 + d, s, "box bound") for s in fields])
    for d in range(2):
        lo, hi = bounds[d]
        if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
            raise InvalidFileError(path, k + 2 + d, f"box bounds must be finite with hi > lo, got {lo!r} {hi!r}")
    cur["bounds"] = bounds[:2]
    cur["periodic"] = [len(flags) > d and flags[d] == "pp" for d in range(2)]
    return k + 4


def read_lammps_dump(path, *, frame: int = -1) -> Packing:
    """Read one frame of a 2D LAMMPS dump (format in the module docstring).

    Returns a :class:`Packing` with ``meta`` ``{"timestep", "periodic"}``
    (and ``"origin"`` when the box's lower corner is not 0).
    """
    path = Path(path)
    lines = _lines(path)
    frames = _lammps_frames(path, lines)
    try:
        fr = frames[frame]
    except (IndexError, TypeError) as e:
        raise InvalidOptionError(f"frame = {frame!r}: {path} has {len(frames)} frame(s)") from e
    cols = [c.lower() for c in fr["columns"]]
    head = fr["start"]
    names = next(((x, y, s) for x, y, s in _LAMMPS_XY if x in cols and y in cols), None)
    if names is None:
        raise InvalidFileError(path, head, f"ITEM: ATOMS needs x y (or xu yu, xs ys) columns, got {cols}")
    size = next((c for c in ("radius", "diameter") if c in cols), None)
    if size is None:
        raise InvalidFileError(path, head, f"ITEM: ATOMS needs a radius or diameter column, got {cols}")
    data = _table(path, [(head + 1 + a, lines[head + a]) for a in range(fr["n"])], len(cols))
    lo = np.array([fr["bounds"][0][0], fr["bounds"][1][0]])
    box = np.array([fr["bounds"][0][1], fr["bounds"][1][1]]) - lo
    xy = data[:, [cols.index(names[0]), cols.index(names[1])]]
    pos = xy * box if names[2] else xy - lo
    r = data[:, cols.index(size)] * (0.5 if size == "diameter" else 1.0)
    if "id" in cols:
        pos, r = _sorted_by_id(path, head, data[:, cols.index("id")], pos, r)
    meta = {**_comment_meta(path, lines), "timestep": fr["timestep"] if "timestep" in fr else None,
            "periodic": fr["periodic"]}
    if np.any(lo != 0):
        meta["origin"] = lo.tolist()
    elif "origin" in meta:
        del meta["origin"]
    lines_of = np.arange(head + 1, head + 1 + fr["n"])
    if "id" in cols:
        lines_of = lines_of[np.argsort(data[:, cols.index("id")], kind="stable")]
    return _packing(path, head, pos, r, box, meta, data_lines=lines_of, wrapped=not names[0].endswith("u"))


_META_COMMENT = "# yielding meta "


def _comment_meta(path, lines) -> dict:
    """The meta dict of a ``# yielding meta {...}`` comment line (written by this package), or {}."""
    for k, line in enumerate(lines):
        if line.startswith(_META_COMMENT):
            try:
                meta = json.loads(line[len(_META_COMMENT):])
            except json.JSONDecodeError as e:
                raise InvalidFileError(path, k + 1, f"'# yielding meta' is not valid JSON ({e})") from e
            if not isinstance(meta, dict):
                raise InvalidFileError(path, k + 1, "'# yielding meta' must be a JSON object")
            return meta
    return {}


def _dump_flags(meta) -> str:
    """LAMMPS boundary flags of x, y (from ``meta["periodic"]``: ``pp`` or ``ff``) and z (``pp``)."""
    per = meta.get("periodic") or [True, True]
    return " ".join("pp" if bool(p) else "ff" for p in list(per)[:2]) + " pp"


def write_lammps_dump(path, packing: Packing, *, timestep: int = 0, meta: bool = True) -> Path:
    """Write a packing as a one-frame LAMMPS dump: ``id type x y z radius``, box ``[0, L)``, periodic
    (``ff`` walls in x or y where ``meta["periodic"]`` says so).

    With ``meta`` (default) a first line ``# yielding meta {...}`` keeps the packing's meta (its
    potential above all) for :func:`read_lammps_dump`; LAMMPS' own ``read_dump`` and most
    readers skip to ``ITEM: TIMESTEP``, but ``meta=False`` writes a dump without it.
    """
    L = packing.box
    z_hi = 2.0 * float(packing.radii.max())
    head = [_META_COMMENT + json.dumps(dict(packing.meta), allow_nan=True)] if meta else []
    out = head + ["ITEM: TIMESTEP", str(int(timestep)), "ITEM: NUMBER OF ATOMS", str(packing.n),
           f"ITEM: BOX BOUNDS {_dump_flags(packing.meta)}", f"0 {L[0]:.17g}", f"0 {L[1]:.17g}",
           f"{-z_hi:.17g} {z_hi:.17g}", "ITEM: ATOMS id type x y z radius"]
    out += [f"{k + 1} 1 {x:.17g} {y:.17g} 0 {r:.17g}"
            for k, ((x, y), r) in enumerate(zip(packing.positions, packing.radii))]
    return _write_file(path, "\n".join(out) + "\n")


# ------------------------------------------------------------------ extended XYZ

def _ase_read(path: Path, frame: int):
    """``(positions (N, 3), radii, cell, pbc, info, None)`` through ase.io, or None without ase."""
    try:
        import ase.io
    except ImportError:
        return None
    text = _text(path)                       # decompressed: ase reads the text, whatever the file
    try:
        atoms = ase.io.read(_stdio.StringIO(text), index=frame, format="extxyz")
    except Exception as e:  # ase raises many types; the hand parser below names the line
        _extxyz_by_hand(path, frame)
        raise InvalidFileError(path, None, f"ase.io could not read it as extxyz: {e}") from e
    cell = np.asarray(atoms.cell.array, dtype=np.float64)
    arrays = {k.lower(): v for k, v in atoms.arrays.items()}
    radii = _radius_column(path, 2, arrays)
    return np.asarray(atoms.positions, dtype=np.float64), radii, cell, list(atoms.pbc), dict(atoms.info), None


def _radius_column(path, line, arrays: dict) -> np.ndarray:
    for name, factor in (("radius", 1.0), ("radii", 1.0), ("diameter", 0.5)):
        if name in arrays:
            return np.asarray(arrays[name], dtype=np.float64).reshape(-1) * factor
    raise InvalidFileError(path, line, f"no radius, radii or diameter column among {sorted(arrays)}")


def _extxyz_properties(path, line: int, spec: str) -> list[tuple[str, str, int]]:
    fields = spec.split(":")
    if len(fields) % 3:
        raise InvalidFileError(path, line, f"Properties must be name:type:count triples, got {spec!r:.80}")
    props = []
    for a in range(0, len(fields), 3):
        name, typ, cnt = fields[a:a + 3]
        if typ not in ("S", "R", "I", "L") or not cnt.isdigit():
            raise InvalidFileError(path, line, f"bad Properties entry {':'.join(fields[a:a + 3])!r}")
        props.append((name.lower(), typ, int(cnt)))
    return props


def _extxyz_by_hand(path: Path, frame: int):
    """The subset of extxyz this package writes: ``(positions (N, 3), radii, cell, pbc, info, k)``
    (``k``: the 0-based line of the frame's atom count)."""
    lines = _lines(path)
    starts, k = [], 0
    while k < len(lines):
        if not lines[k].strip():
            k += 1
            continue
        n = _number(path, k + 1, lines[k].strip(), "number of atoms")
        if n != int(n) or n < 0:
            raise InvalidFileError(path, k + 1, f"number of atoms must be a count, got {lines[k].strip()!r}")
        starts.append((k, int(n)))
        k += 2 + int(n)
        if k > len(lines):
            raise InvalidFileError(path, len(lines), f"the file ends inside a frame of {int(n)} atoms")
    if not starts:
        raise InvalidFileError(path, None, "empty file: no extxyz frame")
    try:
        k, n = starts[frame]
    except (IndexError, TypeError) as e:
        raise InvalidOptionError(f"frame = {frame!r}: {path} has {len(starts)} frame(s)") from e
    try:
        info = dict(t.split("=", 1) for t in shlex.split(lines[k + 1]) if "=" in t)
    except ValueError as e:
        raise InvalidFileError(path, k + 2, f"comment line is not key=value pairs ({e})") from e
    info = {a if a.lower().startswith(EXTXYZ_META_PREFIX) else a.lower(): b for a, b in info.items()}
    if "lattice" not in info:
        raise InvalidFileError(path, k + 2, "no Lattice=\"...\" on the comment line: the box is unknown")
    cell = [_number(path, k + 2, s, "Lattice entry") for s in info["lattice"].split()]
    if len(cell) != 9:
        raise InvalidFileError(path, k + 2, f"Lattice needs 9 numbers, got {len(cell)}")
    props = _extxyz_properties(path, k + 2, info.get("properties", "species:S:1:pos:R:3"))
    width = sum(c for _, _, c in props)
    rows = [lines[k + 2 + a].split() for a in range(n)]
    for a, row in enumerate(rows):
        if len(row) != width:
            raise InvalidFileError(path, k + 3 + a, f"expected {width} fields, got {len(row)}")
    arrays, col = {}, 0
    for name, typ, cnt in props:
        if typ == "R":
            block = [(k + 3 + a, " ".join(r[col:col + cnt])) for a, r in enumerate(rows)]
            arrays[name] = _table(path, block, cnt)
        col += cnt
    if "pos" not in arrays or arrays["pos"].shape[1] != 3:
        raise InvalidFileError(path, k + 2, "Properties lack pos:R:3")
    pbc = [s.upper() in ("T", "TRUE", "1") for s in info.get("pbc", "T T T").split()]
    return arrays["pos"], _radius_column(path, k + 2, arrays), np.array(cell).reshape(3, 3), pbc, info, k


def read_extxyz(path, *, frame: int = -1, use_ase: bool | None = None) -> Packing:
    """Read one frame of an extended XYZ file (format in the module docstring).

    ``use_ase``: True requires :mod:`ase`, False uses the package's parser of
    the subset it writes, None (default) uses ase when it is importable. The
    z coordinate must be the same for every disk; ``meta["periodic"]`` is the
    x and y entries of ``pbc``.
    """
    path = Path(path)
    got = None
    if use_ase is not False:
        got = _ase_read(path, frame)
        if got is None and use_ase:
            raise ImportError("read_extxyz(use_ase=True) needs ase: pip install ase "
                              "(or pip install 'sheared-force-networks[io]')")
    pos, radii, cell, pbc, info, start = got if got is not None else _extxyz_by_hand(path, frame)
    if np.any(cell[:2, 2] != 0) or cell[0, 1] != 0 or cell[1, 0] != 0:
        raise InvalidFileError(path, 2, f"the lattice must be rectangular in x-y (vectors (Lx, 0, 0), "
                                        f"(0, Ly, 0)), got {cell[:2].tolist()}")
    if not (cell[0, 0] > 0 and cell[1, 1] > 0):
        raise InvalidFileError(path, 2, f"no box: Lattice=\"...\" is missing or gives sides "
                                        f"{cell[0, 0]!r}, {cell[1, 1]!r}")
    if pos.shape[0] and np.ptp(pos[:, 2]) != 0:
        raise InvalidFileError(path, None, "not a 2D packing: the z coordinates differ")
    meta = {**_extxyz_meta(info), "periodic": [bool(p) for p in pbc[:2]]}
    return _packing(path, None, pos[:, :2], radii, np.array([cell[0, 0], cell[1, 1]]), meta,
                    data_lines=None if start is None else start + 3 + np.arange(pos.shape[0]))


#: Prefix of the comment-line keys that carry the scalar entries of ``meta`` in extxyz.
EXTXYZ_META_PREFIX = "yielding_"


def _extxyz_value(v):
    """A meta value from an extxyz info entry (ase's typed values or the hand parser's strings)."""
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v)
    t = str(v)
    if t in ("T", "True", "true"):
        return True
    if t in ("F", "False", "false"):
        return False
    for cast in (int, float):
        try:
            return cast(t)
        except ValueError:
            pass
    return t


def _extxyz_meta(info: dict) -> dict:
    n = len(EXTXYZ_META_PREFIX)
    return {k[n:]: _extxyz_value(v) for k, v in info.items() if k.lower().startswith(EXTXYZ_META_PREFIX)}


def _extxyz_meta_text(meta) -> str:
    """`` yielding_<key>=<value>`` for the scalar entries of meta (lists and dicts are not kept)."""
    out = []
    for k, v in meta.items():
        if isinstance(v, bool):
            out.append(f"{EXTXYZ_META_PREFIX}{k}={'T' if v else 'F'}")
        elif isinstance(v, (int, float)):
            out.append(f"{EXTXYZ_META_PREFIX}{k}={v!r}")
        elif isinstance(v, str) and v and not any(c in v for c in "\"'\\=\n"):
            out.append(f'{EXTXYZ_META_PREFIX}{k}="{v}"' if " " in v else f"{EXTXYZ_META_PREFIX}{k}={v}")
    return "".join(" " + t for t in out)


def write_extxyz(path, packing: Packing) -> Path:
    """Write a packing as one extxyz frame (``species pos radius``, pbc T T F), 17 digits.

    The scalar entries of ``meta`` (the potential, phi, seed...) go on the comment line as
    ``yielding_<key>=<value>``; lists and dicts are not kept.
    """
    L = packing.box
    lz = 2.0 * float(packing.radii.max())
    head = (f'Lattice="{L[0]:.17g} 0 0 0 {L[1]:.17g} 0 0 0 {lz:.17g}" '
            'Properties=species:S:1:pos:R:3:radius:R:1 pbc="T T F"' + _extxyz_meta_text(packing.meta))
    out = [str(packing.n), head]
    out += [f"X {x:.17g} {y:.17g} 0 {r:.17g}" for (x, y), r in zip(packing.positions, packing.radii)]
    return _write_file(path, "\n".join(out) + "\n")


# ------------------------------------------------------------------ GSD (HOOMD-blue)

def read_gsd(path, *, frame: int = -1) -> Packing:
    """Read one frame of a HOOMD-blue GSD file (needs the ``gsd`` package: the ``io`` extra).

    The frame must be 2D (``configuration.dimensions == 2``, or every z equal) in an orthogonal
    box (tilts 0); positions are taken relative to the lower corner ``-L/2``, radii are half of
    ``particles.diameter``. GSD stores float32: the packing holds those values exactly, not the
    float64 ones of the simulation, so rebuild a contact network with a tolerance that covers
    float32 round-off (``contact_network(..., tol=1e-6)``). ``meta``: ``{"timestep",
    "periodic": [True, True]}`` (HOOMD boxes are periodic).
    """
    path = Path(path)
    try:
        import gsd.hoomd
    except ImportError as e:
        raise ImportError("read_gsd needs the gsd package: pip install gsd "
                          "(or pip install 'sheared-force-networks[io]')") from e
    try:
        with gsd.hoomd.open(str(path), "r") as traj:
            n = len(traj)
            fr = traj[frame]
    except IndexError as e:
        raise InvalidOptionError(f"frame = {frame!r}: {path} has {n} frame(s)") from e
    except (OSError, RuntimeError, ValueError, KeyError) as e:
        raise InvalidFileError(path, None, f"not a readable GSD file ({e})") from e
    box = np.asarray(fr.configuration.box, dtype=np.float64)
    if np.any(box[3:] != 0):
        raise InvalidFileError(path, None, f"a tilted box (xy, xz, yz = {box[3:].tolist()}) is not supported")
    pos = np.asarray(fr.particles.position, dtype=np.float64)
    if fr.configuration.dimensions != 2 and pos.shape[0] and np.ptp(pos[:, 2]) != 0:
        raise InvalidFileError(path, None, "not a 2D packing: the z coordinates differ")
    radii = 0.5 * np.asarray(fr.particles.diameter, dtype=np.float64)
    meta = {"timestep": int(fr.configuration.step), "periodic": [True, True]}
    return _packing(path, None, pos[:, :2] + 0.5 * box[:2], radii, box[:2], meta)


# ------------------------------------------------------------------ CSV and xyr

def _comment_box(path, lines) -> tuple[np.ndarray | None, dict, int]:
    """``# box`` and ``# meta`` comment lines before the data; index of the first other line."""
    box, meta, k = None, {}, 0
    while k < len(lines) and (not lines[k].strip() or lines[k].lstrip().startswith("#")):
        word, _, rest = lines[k].strip()[1:].strip().partition(" ")
        if word == "box":
            fields = rest.split()
            if len(fields) != 2:
                raise InvalidFileError(path, k + 1, f"'# box' needs two numbers 'Lx Ly', got {rest!r:.60}")
            box = np.array([_number(path, k + 1, s, "box") for s in fields])
        elif word == "meta":
            try:
                meta = json.loads(rest)
            except json.JSONDecodeError as e:
                raise InvalidFileError(path, k + 1, f"'# meta' is not valid JSON ({e})") from e
        k += 1
    return box, meta, k


def _resolve_box(path, in_file, given):
    if in_file is not None and given is not None and not np.array_equal(in_file, _box_of(path, given)):
        raise InvalidFileError(path, None, f"the file's '# box' {in_file.tolist()} differs from "
                                           f"box={given!r}")
    return _box_of(path, in_file if in_file is not None else given)


def read_csv(path, *, box=None) -> Packing:
    """Read a CSV packing: a header naming ``x, y`` and ``r``/``radius``/``diameter`` (``id`` optional).

    Read with pandas: the delimiter is detected (comma, semicolon, tab, ...), quoted fields are
    taken whole, blank and ``#`` lines below the header are skipped; ``# box`` and ``# meta`` lines
    above the header give the box and meta (as :func:`write_csv` writes them). A bad value names
    its line.
    """
    path = Path(path)
    lines = _lines(path)
    file_box, meta, k = _comment_box(path, lines)
    if k >= len(lines):
        raise InvalidFileError(path, None, "no header line naming the columns")
    body = [(a + 1, t) for a, t in enumerate(lines) if a > k and t.strip() and not t.lstrip().startswith("#")]
    df = _csv_frame(path, k + 1, lines[k], body)
    cols = [str(c).strip().lower() for c in df.columns]
    for need in ("x", "y"):
        if need not in cols:
            raise InvalidFileError(path, k + 1, f"the header must name an {need!r} column, got {cols}")
    size = next((c for c in ("r", "radius", "diameter") if c in cols), None)
    if size is None:
        raise InvalidFileError(path, k + 1, f"the header must name an r, radius or diameter column, got {cols}")
    df.columns = cols
    line_of = np.array([ln for ln, _ in body], dtype=int)
    num = {c: _csv_numbers(path, df[c], c, line_of) for c in ("x", "y", size) + (("id",) if "id" in cols else ())}
    pos, r = np.column_stack([num["x"], num["y"]]), num[size] * (0.5 if size == "diameter" else 1.0)
    if "id" in cols:
        pos, r, line_of = _sorted_by_id(path, k + 1, num["id"], pos, r, line_of)
    return _packing(path, None, pos, r, _resolve_box(path, file_box, box), meta, data_lines=line_of)


def _csv_frame(path, header_line: int, header: str, body):
    """The table of the header and data lines, every field as text (pandas, delimiter sniffed)."""
    import csv
    import re

    import pandas as pd

    text = "\n".join([header] + [t for _, t in body]) + "\n"
    try:
        return pd.read_csv(_stdio.StringIO(text), sep=None, engine="python", dtype=str, keep_default_na=False,
                           skipinitialspace=True)
    except (pd.errors.ParserError, csv.Error, ValueError) as e:
        m = re.search(r"line (\d+)", str(e))
        n = int(m.group(1)) if m else None
        line = None if n is None else (header_line if n <= 1 else body[min(n - 2, len(body) - 1)][0])
        msg = re.sub(r"\s*in line \d+", "", str(e)).strip()
        raise InvalidFileError(path, line, f"not a table pandas can read: {msg}") from e


def _csv_numbers(path, column, name: str, line_of) -> np.ndarray:
    """The column as float64; a field that is not a number names its line."""
    import pandas as pd

    text = column.astype(str).str.strip()
    values = pd.to_numeric(text, errors="coerce").to_numpy(dtype=np.float64)
    bad = np.flatnonzero(np.isnan(values) & ~text.str.lower().isin(["nan"]).to_numpy())
    if bad.size:
        raise InvalidFileError(path, int(line_of[bad[0]]), f"{name} = {text.iloc[bad[0]]!r} is not a number")
    return values


def write_csv(path, packing: Packing) -> Path:
    """Write ``# box``, ``# meta`` lines, then ``id,x,y,radius`` rows (17 digits)."""
    L = packing.box
    out = [f"# box {L[0]:.17g} {L[1]:.17g}", f"# meta {json.dumps(dict(packing.meta))}", "id,x,y,radius"]
    out += [f"{k},{x:.17g},{y:.17g},{r:.17g}"
            for k, ((x, y), r) in enumerate(zip(packing.positions, packing.radii))]
    return _write_file(path, "\n".join(out) + "\n")


def read_xyr(path, *, box=None) -> Packing:
    """Read text of one disk per line ``x y r``; ``#`` lines are comments, except ``# box Lx Ly``
    and ``# meta {...}`` above the data (as :func:`write_xyr` writes); ``box`` is required when
    the file has no ``# box`` line."""
    path = Path(path)
    lines = _lines(path)
    file_box, meta, _ = _comment_box(path, lines)
    rows = [(a + 1, s) for a, s in enumerate(lines) if s.strip() and not s.lstrip().startswith("#")]
    data = _table(path, rows, 3) if rows else np.zeros((0, 3))
    return _packing(path, None, data[:, :2], data[:, 2], _resolve_box(path, file_box, box), meta,
                    data_lines=np.array([ln for ln, _ in rows], dtype=int))


def write_xyr(path, packing: Packing) -> Path:
    """Write ``x y r`` lines (17 digits) after two comment lines, ``# box Lx Ly`` and ``# meta {...}``
    (a reader of plain ``x y r`` text skips them; :func:`read_xyr` takes both back)."""
    L = packing.box
    out = [f"# box {L[0]:.17g} {L[1]:.17g}", f"# meta {json.dumps(dict(packing.meta), allow_nan=True)}"]
    out += [f"{x:.17g} {y:.17g} {r:.17g}" for (x, y), r in zip(packing.positions, packing.radii)]
    return _write_file(path, "\n".join(out) + "\n")


# ------------------------------------------------------------------ force networks

_CSV_COLUMNS = ("i", "j", "phi", "force", "sample", "chain")


@dataclass(frozen=True, eq=False)
class ForceNetworks:
    """Force networks on one contact network, as written by :func:`write_networks`.

    Attributes
    ----------
    pairs : (n, 2) int
        Contacts ``(i, j)`` (packing indices).
    phi : (n,) float
        Contact angles in ``[0, pi)``.
    forces : (K, n) float
        One force network per row.
    chain, sample : (K,) int
        Chain and sample number of each network.
    positions : (N, 2) float or None
    radii : (N,) float or None
    box : (2,) float or None
        None when not stored (the CSV edge list; a network without periodicity).
    boundary : (k,) int or None
        Boundary grains of the network (npz only).
    """

    pairs: np.ndarray
    phi: np.ndarray
    forces: np.ndarray
    chain: np.ndarray
    sample: np.ndarray
    positions: np.ndarray | None = None
    radii: np.ndarray | None = None
    box: np.ndarray | None = None
    boundary: np.ndarray | None = None

    @property
    def n_networks(self) -> int:
        return int(self.forces.shape[0])

    @property
    def n_contacts(self) -> int:
        return int(self.pairs.shape[0])


def _network_forces(network, forces) -> tuple[np.ndarray, tuple]:
    """Forces as (K, n) float64 and the leading shape ((chains, k), (k,) or ())."""
    try:
        pairs = np.asarray(network.pairs)
        n = int(pairs.shape[0])
        np.asarray(network.phi)
    except (AttributeError, IndexError) as e:
        raise InvalidNetworkError(f"network must be a ContactNetwork, got {type(network).__name__}") from e
    f = check_array("forces", forces, finite=False, error=InvalidNetworkError)
    if f.ndim not in (1, 2, 3) or f.shape[-1] != n:
        raise InvalidNetworkError(f"forces must have shape (chains, k, {n}), (k, {n}) or ({n},) for "
                                  f"a network of {n} contacts; got shape {f.shape}")
    f = check_array("forces", f, error=InvalidNetworkError)
    return f.reshape(-1, n), f.shape[:-1]


def _labels(name, given, lead: tuple, default) -> np.ndarray:
    K = int(np.prod(lead)) if lead else 1
    if given is None:
        return default.reshape(-1).astype(np.int64)
    a = np.asarray(given)
    if a.size != K or not np.issubdtype(a.dtype, np.integer) or a.shape not in (lead, (K,)):
        raise InvalidNetworkError(f"{name} must be {K} integers of shape {lead} or ({K},), got "
                                  f"shape {a.shape}, dtype {a.dtype}")
    return a.reshape(-1).astype(np.int64)


def write_networks(path, network, forces, *, chain=None, sample=None) -> Path:
    """Write force networks on a contact network as ``*.npz`` or a ``*.csv`` edge list.

    Parameters
    ----------
    path : str or path-like
        ``*.npz`` (arrays: see the module docstring) or ``*.csv`` (columns
        ``i, j, phi, force, sample, chain``; one row per contact per network,
        network after network). Parent directories must exist.
    network : ContactNetwork
    forces : SampleResult, or (chains, k, n) or (k, n) or (n,) array_like of float
        Force networks: a result's kept samples (``keep_samples`` or
        ``max_keep``), numbered by its ``sample_index`` (the main-phase sample
        each one is), or an array such as ``SampleResult.samples``.
    chain, sample : array_like of int, optional
        Chain and sample number of each network, shaped like the leading axes
        of ``forces`` (or flat). Default: the chain axis index (0 without
        one) and, for a SampleResult, its ``sample_index``, else the position
        along the ``k`` axis.

    Returns
    -------
    Path

    Examples
    --------
    >>> import tempfile, pathlib, numpy as np
    >>> from yielding import contact_network, generate_packing
    >>> from yielding.io import read_networks, write_networks
    >>> net = contact_network(generate_packing(32, z=5.0, rng=1))
    >>> f = np.random.default_rng(0).random((2, 3, net.n_contacts))
    >>> with tempfile.TemporaryDirectory() as d:
    ...     back = read_networks(write_networks(pathlib.Path(d) / "nets.csv", net, f))
    >>> bool(np.array_equal(back.forces, f.reshape(6, -1))), back.chain.tolist()
    (True, [0, 0, 0, 1, 1, 1])
    """
    path = Path(path)
    if hasattr(forces, "samples") and hasattr(forces, "sample_index"):       # a SampleResult
        if forces.samples is None:
            raise InvalidNetworkError("write_networks: the SampleResult kept no samples (sample with "
                                      "keep_samples=True or max_keep=k)")
        if sample is None and forces.sample_index is not None:
            sample = np.asarray(forces.sample_index)
        forces = forces.samples
    f, lead = _network_forces(network, forces)
    chains, k = (lead if len(lead) == 2 else (1, lead[0] if lead else 1))
    chain = _labels("chain", chain, lead, np.repeat(np.arange(chains), k))
    sample = _labels("sample", sample, lead, np.tile(np.arange(k), chains))
    pairs = np.asarray(network.pairs, dtype=np.int64)
    phi = np.asarray(network.phi, dtype=np.float64)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        arrays = dict(pairs=pairs, phi=phi, forces=f, chain=chain, sample=sample)
        for name in ("positions", "radii", "box", "boundary"):
            v = getattr(network, name, None)
            if v is not None:
                arrays[name] = np.asarray(v)
        atomic_write(path, lambda fh: np.savez(fh, **arrays))
    elif suffix == ".csv":
        atomic_write(path, lambda fh: _write_edge_list(fh, pairs, phi, f, chain, sample))
    else:
        raise InvalidOptionError(f"path must end in .npz or .csv, got {str(path)!r}")
    return path


def _write_edge_list(fh, pairs, phi, f, chain, sample) -> None:
    """CSV rows network by network (one block of n rows each), floats with 17 digits."""
    fh.write((",".join(_CSV_COLUMNS) + "\n").encode())
    n = pairs.shape[0]
    for q in range(f.shape[0]):
        buf = _stdio.StringIO()
        block = [f"{i},{j},{p:.17g},{x:.17g},{sample[q]},{chain[q]}"
                 for (i, j), p, x in zip(pairs.tolist(), phi.tolist(), f[q].tolist())]
        buf.write("\n".join(block) + ("\n" if n else ""))
        fh.write(buf.getvalue().encode())


def read_networks(path) -> ForceNetworks:
    """Read force networks written by :func:`write_networks` (``*.npz`` or ``*.csv``), exactly."""
    path = Path(path)
    if path.suffix.lower() == ".npz":
        return _read_networks_npz(path)
    if path.suffix.lower() == ".csv":
        return _read_edge_list(path)
    raise InvalidOptionError(f"path must end in .npz or .csv, got {str(path)!r}")


def _read_networks_npz(path: Path) -> ForceNetworks:
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in ("pairs", "phi", "forces", "chain", "sample") if k not in z.files]
            if missing:
                raise InvalidFileError(path, None, f"npz archive lacks the array(s) {missing}")
            a = {k: z[k] for k in z.files}
    except InvalidFileError:
        raise
    except (OSError, ValueError) as e:
        raise InvalidFileError(path, None, f"not a readable npz archive ({e})") from e
    n = a["pairs"].shape[0] if a["pairs"].ndim == 2 else -1
    K = a["forces"].shape[0] if a["forces"].ndim == 2 else -1
    if (n < 0 or a["pairs"].shape[1] != 2 or a["phi"].shape != (n,) or a["forces"].shape != (K, n)
            or a["chain"].shape != (K,) or a["sample"].shape != (K,)):
        raise InvalidFileError(path, None, "inconsistent shapes: " + ", ".join(
            f"{k} {a[k].shape}" for k in ("pairs", "phi", "forces", "chain", "sample")))
    return ForceNetworks(**{k: readonly(v) for k, v in a.items() if k in ForceNetworks.__annotations__})


def _read_edge_list(path: Path) -> ForceNetworks:
    lines = _lines(path)
    if not lines or tuple(c.strip() for c in lines[0].split(",")) != _CSV_COLUMNS:
        raise InvalidFileError(path, 1, f"the header must be {','.join(_CSV_COLUMNS)!r}, got "
                                        f"{(lines[0] if lines else '')!r:.80}")
    rows = [(a + 1, s) for a, s in enumerate(lines) if a > 0 and s.strip()]
    t = _table(path, rows, 6, split=lambda s: s.split(","))
    for c in (0, 1, 4, 5):
        bad = np.flatnonzero(t[:, c] != np.round(t[:, c]))
        if bad.size:
            raise InvalidFileError(path, rows[bad[0]][0], f"column {_CSV_COLUMNS[c]} must be an integer")
    ij = t[:, :2].astype(np.int64)
    again = np.flatnonzero(np.all(ij == ij[0], axis=1))[1:] if len(rows) else []
    n = int(again[0]) if len(again) else len(rows)
    if n == 0 or len(rows) % n:
        raise InvalidFileError(path, None, f"{len(rows)} rows are not whole networks of {n} contacts")
    blocks = t.reshape(-1, n, 6)
    for q in range(1, blocks.shape[0]):
        same = (np.array_equal(blocks[q, :, :3], blocks[0, :, :3])
                and np.all(blocks[q, :, 4:] == blocks[q, 0, 4:]))
        if not same:
            raise InvalidFileError(path, rows[q * n][0], f"network {q} (rows from here) does not list "
                                                         "the contacts of the first in the same order")
    if not np.all(blocks[0, :, 4:] == blocks[0, 0, 4:]):
        raise InvalidFileError(path, 2, "sample and chain change inside the first network")
    return ForceNetworks(pairs=readonly(ij[:n].copy()), phi=readonly(t[:n, 2].copy()),
                         forces=readonly(blocks[:, :, 3].copy()),
                         chain=readonly(blocks[:, 0, 5].astype(np.int64)),
                         sample=readonly(blocks[:, 0, 4].astype(np.int64)))

