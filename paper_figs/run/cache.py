"""Content-keyed, verified on-disk cache of computed ensembles and packings.

Every task result is a flat mapping ``str -> numpy array | scalar | str | None``.
It is stored under a key that hashes the task's inputs (canonical JSON) together
with the installed package version (``importlib.metadata.version(
"sheared-force-networks")``), a content hash of the package's own source files
(every ``*.py`` of ``polytope``, ``yielding``, ``analysis`` and ``paper_figs``,
:func:`source_hash`) and the cache schema, so that a changed input, a new
release or an edited source file (an editable install keeps its version
string) never reuses an old result.

File layout (one file per entry)::

    b"SFNCACHE1\\n" | body length (8 bytes, big endian) | sha256(body) (32 bytes)
    | body (an ``.npz`` archive, ``allow_pickle=False``) | b"\\nSFNEND\\n"

Writes go to a temporary file in the same directory, are flushed and fsync'ed,
then moved into place with :func:`os.replace` (atomic on POSIX), so a reader
never sees a partial file under the final name.  Reads verify the magic, the
length, the checksum, the end sentinel and the stored inputs; a file that fails
any check is deleted and reported as a miss, so it is recomputed, never trusted.

Sample results carry a *tag*, the sorted set of observables they contain
(``"fbar+zeff"``; ``"base"`` when only the always-on moments are there).  A
lookup for a set of observables accepts any entry whose tag is a superset: a
fig3 build can reuse the ensemble a fig3+fig4 build already computed.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import io
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import CacheError

__all__ = ["Cache", "CacheStats", "task_key", "input_seed", "package_version", "source_hash",
           "source_digest", "SOURCE_PACKAGES", "encode", "decode", "MAGIC", "SCHEMA",
           "SAMPLE_ESTIMATOR"]

MAGIC = b"SFNCACHE1\n"
END = b"\nSFNEND\n"
#: Bump when the layout of stored results changes.  2: a sampled ensemble
#: stores the sampler's whole result (:mod:`paper_figs.run.codecs`), the packing
#: names its coordinations z_backbone / z_vertex, and tau = tau_m is sampled
#: on the optimal face.
SCHEMA = 2
#: Version of the sampler's estimators, salted into the key of every sampled
#: ensemble (``inputs["kind"] == "sample"``; packings are unaffected): bump
#: when ``polytope.sample`` computes a stored quantity differently, so that a
#: result of the old estimator is never reused.  2: ``mean_sq_distance`` with
#: the O(1/ESS) bias correction, and every batch-means error from at most
#: 16 batches per chain.
SAMPLE_ESTIMATOR = 2
_INPUTS = "__inputs__"
_NONE = "__none__"


@functools.lru_cache(maxsize=1)
def package_version() -> str:
    """Installed version of ``sheared-force-networks`` (``"unknown"`` if not installed), read once
    per process: a reinstall during a build must not change the keys of its running tasks."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("sheared-force-networks")
    except PackageNotFoundError:
        return "unknown"


#: Packages whose source files key every cache entry (:func:`source_hash`).
SOURCE_PACKAGES = ("polytope", "yielding", "analysis", "paper_figs")


def _source_roots() -> dict:
    """Directory of each package of :data:`SOURCE_PACKAGES` (found without importing it)."""
    roots = {}
    for name in SOURCE_PACKAGES:
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.submodule_search_locations:
            roots[name] = Path(list(spec.submodule_search_locations)[0])
    return roots


def source_digest(roots: dict) -> str:
    """sha256 (hex) of every ``*.py`` under each ``roots[name]``: names, relative paths, bytes.

    Files are taken in sorted order of their path relative to their package,
    and each enters as its path and length before its bytes, so moving,
    renaming or editing any file changes the digest.
    """
    h = hashlib.sha256()
    for name in sorted(roots):
        root = Path(roots[name])
        for f in sorted(root.rglob("*.py"), key=lambda p: p.relative_to(root).as_posix()):
            data = f.read_bytes()
            h.update(f"{name}/{f.relative_to(root).as_posix()}\0{len(data)}\0".encode())
            h.update(data)
    return h.hexdigest()


@functools.lru_cache(maxsize=1)
def source_hash() -> str:
    """Content hash of the package's source files, computed once per process.

    The digest (:func:`source_digest`) of every ``*.py`` of
    :data:`SOURCE_PACKAGES` as found on ``sys.path``, so that results
    computed by edited code (same version string) are not reused. A file
    edited while the process runs does not change it (nor the code already
    imported); ``source_hash.cache_clear()`` recomputes it.
    """
    return source_digest(_source_roots())


def _canonical(obj):
    """JSON-able canonical form of task inputs (floats by repr, so 0.1 != 0.1000001)."""
    if isinstance(obj, dict):
        return {str(k): _canonical(v) for k, v in sorted(obj.items(), key=lambda kv: str(kv[0]))}
    if isinstance(obj, (list, tuple)):
        return [_canonical(v) for v in obj]
    if isinstance(obj, (frozenset, set)):
        return sorted(_canonical(v) for v in obj)
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return repr(float(obj))
    if obj is None or isinstance(obj, str):
        return obj
    raise TypeError(f"task inputs must be JSON-like (dict, list, str, int, float, bool, None); "
                    f"got {type(obj).__name__}: {obj!r}")


def task_key(inputs: dict, *, version: str | None = None, source: str | None = None) -> str:
    """Content key of a task: sha256 of its canonical inputs, package version,
    source hash and schema.

    Sampled ensembles (``inputs["kind"] == "sample"``) also key on
    :data:`SAMPLE_ESTIMATOR`.

    Parameters
    ----------
    inputs : dict
        JSON-like description of everything the result depends on.
    version : str, optional
        Package version to key on (default: the installed one).
    source : str, optional
        Source hash to key on (default: :func:`source_hash`, this process's
        source files).

    Returns
    -------
    str
        40 hexadecimal digits.
    """
    doc = {"inputs": _canonical(inputs), "version": version or package_version(),
           "source": source or source_hash(), "schema": SCHEMA}
    if isinstance(inputs, dict) and inputs.get("kind") == "sample":
        doc["estimator"] = SAMPLE_ESTIMATOR
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:40]


def input_seed(inputs: dict) -> int:
    """A 60-bit seed from a task's inputs alone (not the package version or cache schema).

    Sampler streams then stay the same when only the cache format or the
    version changes, so a rebuilt cache reproduces the same ensembles.
    """
    doc = json.dumps(_canonical(inputs), sort_keys=True).encode()
    return int(hashlib.sha256(doc).hexdigest()[:15], 16)


def encode(payload: dict, inputs: dict) -> bytes:
    """Serialise a flat result mapping (and its inputs) into the verified file format."""
    arrays, nones = {}, []
    for k, v in payload.items():
        if not isinstance(k, str) or k.startswith("__"):
            raise TypeError(f"payload keys must be str not starting with '__', got {k!r}")
        if v is None:
            nones.append(k)
            continue
        a = np.asarray(v)
        if a.dtype == object:
            raise TypeError(f"payload[{k!r}] has dtype object (not storable without pickle)")
        arrays[k] = a
    arrays[_INPUTS] = np.asarray(json.dumps(_canonical(inputs), sort_keys=True))
    arrays[_NONE] = np.asarray(nones, dtype=str)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    body = buf.getvalue()
    return MAGIC + len(body).to_bytes(8, "big") + hashlib.sha256(body).digest() + body + END


class CorruptEntry(Exception):
    """Internal: a cache file failed verification."""


def decode(blob: bytes) -> tuple[dict, dict]:
    """Inverse of :func:`encode`; raises :class:`CorruptEntry` on any inconsistency."""
    head = len(MAGIC) + 8 + 32
    if len(blob) < head + len(END) or not blob.startswith(MAGIC):
        raise CorruptEntry("bad magic or truncated header")
    n = int.from_bytes(blob[len(MAGIC):len(MAGIC) + 8], "big")
    digest = blob[len(MAGIC) + 8:head]
    if len(blob) != head + n + len(END) or not blob.endswith(END):
        raise CorruptEntry(f"length mismatch: header says {n} body bytes, file has {len(blob) - head - len(END)}")
    body = blob[head:head + n]
    if hashlib.sha256(body).digest() != digest:
        raise CorruptEntry("checksum mismatch")
    try:
        with np.load(io.BytesIO(body), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as e:  # a corrupt archive with a valid checksum is still corrupt
        raise CorruptEntry(f"unreadable archive: {e}") from e
    try:
        inputs = json.loads(str(arrays.pop(_INPUTS)))
        nones = [str(s) for s in arrays.pop(_NONE)]
    except KeyError as e:
        raise CorruptEntry(f"missing field {e}") from e
    out = {}
    for k, a in arrays.items():
        out[k] = a.item() if a.ndim == 0 else a
    for k in nones:
        out[k] = None
    return out, inputs


@dataclass
class CacheStats:
    """Counters of one build (hits, misses, corrupt files deleted, entries written)."""

    hits: int = 0
    misses: int = 0
    corrupt: int = 0
    written: int = 0
    corrupt_files: list = field(default_factory=list)


class Cache:
    """Directory of verified, content-keyed task results.

    Parameters
    ----------
    root : path-like or None
        Cache directory (created if needed).  ``None`` or ``enabled=False``:
        every lookup misses and nothing is written (``--no-cache``).
    enabled : bool
        See ``root``.
    """

    SUFFIX = ".sfn"

    def __init__(self, root, *, enabled: bool = True):
        self.enabled = bool(enabled) and root is not None
        self.root = Path(root) if root is not None else None
        self.stats = CacheStats()
        if self.enabled:
            try:
                self.root.mkdir(parents=True, exist_ok=True)
            except OSError as e:
                raise CacheError(f"cache_dir {str(self.root)!r} cannot be created: {e}") from e
            if not self.root.is_dir():
                raise CacheError(f"cache_dir {str(self.root)!r} is not a directory")

    @staticmethod
    def tag_of(observables) -> str:
        """File tag of a set of observable names (``"base"`` for the empty set)."""
        names = sorted(set(observables))
        for s in names:
            if not s.isidentifier() or "+" in s or "." in s:
                raise ValueError(f"observable names must be identifiers, got {s!r}")
        return "+".join(names) if names else "base"

    def path(self, key: str, tag: str) -> Path:
        """File of entry ``key`` with tag ``tag``."""
        return self.root / f"{key}.{tag}{self.SUFFIX}"

    def load(self, key: str, inputs: dict, observables=frozenset()):
        """Return a stored result for ``key`` carrying at least ``observables``, or None.

        Corrupt or partial files (and files whose stored inputs differ from
        ``inputs``) are deleted and counted in ``stats.corrupt``.
        """
        if not self.enabled:
            self.stats.misses += 1
            return None
        need = set(observables)
        want = _canonical(inputs)
        candidates = []
        for p in self.root.glob(f"{key}.*{self.SUFFIX}"):
            tag = p.name[len(key) + 1:-len(self.SUFFIX)]
            have = set() if tag == "base" else set(tag.split("+"))
            if need <= have:
                candidates.append((len(have), p))
        for _, p in sorted(candidates):
            try:
                payload, stored_inputs = decode(p.read_bytes())
                if stored_inputs != want:
                    raise CorruptEntry("stored inputs differ from the key's inputs")
            except (CorruptEntry, OSError) as e:
                self.stats.corrupt += 1
                self.stats.corrupt_files.append((p.name, str(e)))
                try:
                    p.unlink()
                except OSError:
                    pass
                continue
            self.stats.hits += 1
            return payload
        self.stats.misses += 1
        return None

    def store(self, key: str, inputs: dict, payload: dict, observables=frozenset()) -> Path | None:
        """Write ``payload`` atomically (tmp file + fsync + os.replace); return its path."""
        if not self.enabled:
            return None
        blob = encode(payload, inputs)
        from yielding.io import atomic_write

        final = self.path(key, self.tag_of(observables))
        atomic_write(final, lambda fh: fh.write(blob))
        self.stats.written += 1
        return final
