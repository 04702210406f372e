"""Kernel contract shared by every sampling method.

A kernel advances **one** chain of a uniform sampler on a polytope
``{x in R^n_free : x >= 0, A_red x = b_red}`` written in the free coordinates
of its affine hull (see :class:`polytope.sampling.geometry.SamplerGeometry`).
The driver (:func:`polytope.sampling.sample`) owns everything else: start
points, burn-in, thinning, re-synchronisation, observables and diagnostics.

Contract
--------
Parameters, state and info are kept apart, as in blackjax:

- ``Kernel(geom, **params)`` precomputes whatever the method needs.  The
  parameters (:attr:`Kernel.params`) define the Markov kernel; only
  :meth:`Kernel.adapt` changes them, during burn-in, and they are frozen
  afterwards, so the post-burn-in chain is a time-homogeneous Markov chain.
- The chain's state is its point ``x`` plus the kernel's per-chain counters
  ``state`` (a dict from :meth:`Kernel.init_state`, e.g. the global step
  counter that aligns the direction products of ``har`` and ``ball``).  Both
  are advanced in place by ``run`` and kept by the driver, in a
  :class:`polytope.sampling.chains.WalkerState` during a call (apart from the
  :class:`~polytope.sampling.chains.Accumulators` it sums the samples into)
  and in :class:`polytope.sampling.result.ChainState` between calls.
- ``run(x, n_out, thin, rng, out, state) -> info`` advances ``x`` by
  ``n_out * thin`` kernel steps, writing every ``thin``-th iterate into
  ``out[k]`` (``k < n_out``), and returns what the steps did (counters).
  Random numbers are drawn from ``rng`` so that the stream consumed by one
  call of ``n_out`` outputs is exactly the stream consumed by two calls of
  ``a`` and ``n_out - a`` outputs (draw one fixed pattern per step from a
  single ``rng.random`` / ``rng.standard_normal`` call, never mix two calls
  whose sizes depend on the block length).
- ``adapt(counters, fraction, state)`` is called by the driver after each
  burn-in block only (``fraction`` = share of burn-in done); adaptive
  kernels tune their parameters there.
- ``params`` returns the parameters such that ``type(k)(geom, **k.params)``
  rebuilds an identical kernel.
- ``default_thin(geom)`` is the default number of steps per kept sample, and
  ``cost_per_step(geom)`` a rough flop count used to size driver blocks.
- ``prepare(geom, options)`` resolves the options against the geometry once,
  in the driver's process, before any chain moves (e.g. the billiard walk's
  route, checked against the memory limit); the resolved options are the
  chains' parameters.  Kernels with ``needs_basis`` (the default) refuse a
  geometry without an orthonormal basis (``geom.Q is None``).
- ``threads``: ``run`` spends its time in compiled code that releases the
  GIL, so the driver's ``jobs`` run chains as threads of one process,
  sharing the kernel's large arrays (the billiard's projector) instead of
  one copy per worker process.

New kernels register with :func:`register_kernel`.
"""

from __future__ import annotations

import numpy as np

KERNELS: dict[str, type["Kernel"]] = {}

#: status codes returned by compiled loops
_STATUS_OK = 0
_STATUS_UNBOUNDED = 1


def register_kernel(cls: type["Kernel"]) -> type["Kernel"]:
    """Class decorator: add a kernel to :data:`KERNELS` under ``cls.name``."""
    if not isinstance(getattr(cls, "name", None), str) or not cls.name:
        raise TypeError(f"kernel class {cls!r} needs a non-empty str `name`")
    KERNELS[cls.name] = cls
    return cls


class Kernel:
    """Base class of the Markov kernels (see module docstring for the contract).

    Parameters
    ----------
    geom : SamplerGeometry
        The polytope in free coordinates (``geom.W`` is the direction matrix
        ``Q T``, shape ``(n_free, D)``).
    **options
        Method-specific options; unknown ones raise ``TypeError``.
    """

    name: str = "base"
    #: ``run`` releases the GIL: ``jobs > 1`` runs chains as threads sharing one process
    threads: bool = False
    #: runs on a geometry with a diagonal metric (``SamplerGeometry.metric``: the
    #: Dikin rounding of a geometry without a basis)
    diagonal_metric: bool = False
    #: options accepted by ``__init__`` with their defaults
    option_defaults: dict = {}
    #: per-chain counters advanced by ``run`` / ``adapt`` (see :meth:`init_state`)
    state_defaults: dict = {}
    #: whether the kernel moves along ``geom.W = Q T`` (refuses a geometry without ``Q``)
    needs_basis: bool = True

    def __init__(self, geom, **options):
        unknown = set(options) - set(self.option_defaults)
        if unknown:
            raise TypeError(
                f"kernel {self.name!r} got unknown option(s) {sorted(unknown)}; "
                f"accepted: {sorted(self.option_defaults)}"
            )
        if self.needs_basis and getattr(geom, "Q", None) is None:
            geom.require_basis(f"method={self.name!r}")
        self.geom = geom
        self.options = {**self.option_defaults, **options}

    # -- the contract -------------------------------------------------------
    @classmethod
    def init_state(cls) -> dict:
        """Counters of a chain that has not moved yet (a new dict)."""
        return dict(cls.state_defaults)

    def _state(self, state: dict | None) -> dict:
        """``state``, or a fresh one when None (a chain at its first step)."""
        return self.init_state() if state is None else state

    def run(self, x: np.ndarray, n_out: int, thin: int,
            rng: np.random.Generator, out: np.ndarray, state: dict | None = None) -> dict:
        """Advance one chain in place; write every ``thin``-th iterate to ``out``.

        Parameters
        ----------
        x : (n_free,) float64, C-contiguous
            Current state, modified in place.
        n_out : int
            Number of kept iterates (``n_out * thin`` steps are taken).
        thin : int
            Steps per kept iterate (>= 1).
        rng : numpy.random.Generator
            The chain's generator (consumed in a chunk-invariant way).
        out : (>= n_out, n_free) float64
            Receives the kept iterates.
        state : dict, optional
            The chain's counters (:meth:`init_state`), advanced in place;
            None: a chain at its first step.

        Returns
        -------
        dict
            Counters, at least ``{"steps": n_out * thin}``.
        """
        raise NotImplementedError

    def adapt(self, counters: dict, fraction: float, state: dict | None = None) -> None:
        """Tune the parameters from one burn-in block's counters (default: nothing to tune).

        ``state`` is the chain's counters, as in :meth:`run`.
        """

    @property
    def params(self) -> dict:
        """Parameters that rebuild this kernel exactly (after tuning)."""
        return dict(self.options)

    @classmethod
    def prepare(cls, geom, options: dict, processes: int = 1) -> dict:
        """Options resolved against ``geom`` before the chains run (default: unchanged).

        ``processes`` is the number of processes that will run chains (each
        holds its own copy of whatever the kernel precomputes).

        Raises
        ------
        SamplingError
            The kernel needs a basis and ``geom`` has none.
        """
        if cls.needs_basis and getattr(geom, "Q", None) is None:
            geom.require_basis(f"method={cls.name!r}")
        return dict(options)

    @classmethod
    def default_thin(cls, geom) -> int:
        """Default number of kernel steps per kept sample."""
        return max(1, geom.D)

    @classmethod
    def cost_per_step(cls, geom) -> float:
        """Rough cost of one step in flops (sizes the driver's blocks)."""
        return float(max(1, geom.n_free))


def check_status(status: int, name: str) -> None:
    """Turn a status code returned by a compiled loop into a named error."""
    if status == _STATUS_OK:
        return
    from polytope.errors import UnboundedPolytopeError, SamplingError

    if status == _STATUS_UNBOUNDED:
        raise UnboundedPolytopeError(
            f"{name}: a chord of the polytope is unbounded (a direction with no "
            "bounding facet); the polytope must be bounded to be sampled uniformly"
        )
    raise SamplingError(f"{name}: compiled loop returned status {status}")


#: rows per matrix product when forming random directions ``Z W^T``
DIRECTION_BLOCK = 64
#: doubles per chunk of random directions (memory bound)
DIRECTION_CHUNK_DOUBLES = 1 << 20


def blocked_directions(W: np.ndarray, Z: np.ndarray, step0: int, block: int = DIRECTION_BLOCK) -> np.ndarray:
    """Directions ``Z W^T`` computed bit-reproducibly, whatever the chunking.

    BLAS products give results that depend (in the last bits) on the number of
    rows of the call and on a row's position in it, which would break "N steps
    then N more == 2N steps".  Here every product has exactly ``block`` rows,
    aligned to the chain's global step counter: the row of global step ``s``
    is always row ``s % block`` of a ``(block, D)`` product (unused rows zero).

    Parameters
    ----------
    W : (n, D)
    Z : (r, D)
        Random coefficients of ``r`` consecutive steps.
    step0 : int
        Global index of the first of those steps.

    Returns
    -------
    (r, n) array
    """
    r, D = Z.shape
    out = np.empty((r, W.shape[0]))
    WT = W.T
    i = 0
    buf = np.zeros((block, D))
    while i < r:
        g = step0 + i
        p0 = g % block
        m = min(block - p0, r - i)
        if p0 == 0 and m == block:
            out[i:i + m] = Z[i:i + m] @ WT
        else:
            buf[:] = 0.0
            buf[p0:p0 + m] = Z[i:i + m]
            out[i:i + m] = (buf @ WT)[p0:p0 + m]
        i += m
    return out


def gaussian_direction_chunks(W: np.ndarray, total: int, rng: np.random.Generator, step0: int):
    """Random numbers and directions of ``total`` steps, chunk by chunk.

    Per step one row ``z`` of ``rng.standard_normal((c, D + 1))`` (so blocks of
    k and k' steps consume the stream exactly as k + k'); ``z[:D]`` gives the
    direction ``W z[:D]``, formed by :func:`blocked_directions` aligned to the
    chain's global step counter ``step0``.

    Parameters
    ----------
    W : (n, D) float64
    total : int
        Steps to draw.
    rng : numpy.random.Generator
    step0 : int
        Global index of the first step.

    Yields
    ------
    s0 : int
        Index of the chunk's first step (0-based, within these ``total``).
    Z : (c, D + 1) float64
    dirs : (c, n) float64
    """
    n, D = W.shape
    # a multiple of the direction block: full aligned products inside a chunk
    chunk = max(1, DIRECTION_CHUNK_DOUBLES // max(n, D + 1) // DIRECTION_BLOCK) * DIRECTION_BLOCK
    s0 = 0
    while s0 < total:
        c = min(chunk, total - s0)
        Z = rng.standard_normal((c, D + 1))
        yield s0, Z, blocked_directions(W, Z[:, :D], step0 + s0)
        s0 += c
