"""Options of :func:`~polytope.sampling.sample`: checked once, at the public boundary.

:func:`validate_options` turns the arguments of ``sample`` into one frozen
:class:`SampleOptions` (method resolved, chains counted, a continued
:class:`~.result.ChainState` checked against the polytope and the explicit
arguments); :func:`check_rng` refuses a generator that cannot seed the chains.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from polytope.errors import InfeasiblePolytopeError, SamplingError, StartPointError
from polytope.validation import check_array, check_scalar, readonly

from .geometry import check_dense_basis_fits
from .kernels import KERNELS
from .observables import OBSERVABLE_TYPES
from .result import ChainState

__all__ = ["SampleOptions", "validate_options", "check_rng", "needs_basis", "no_basis", "metric_rounding",
           "DEFAULT_CHAINS", "BUILTIN_TARGETS"]

#: default number of chains of a fresh run
DEFAULT_CHAINS = 4
#: stopping targets that are not observables
BUILTIN_TARGETS = ("mean_sq_distance", "L")


@dataclass(frozen=True, eq=False)
class SampleOptions:
    """The arguments of :func:`sample`, validated (see its Parameters).

    ``method`` is resolved (never ``"auto"``) and ``chains`` is a number;
    ``state`` is a :class:`ChainState` to continue (None for a fresh run) and
    ``starts`` the user's start points ``(chains, n)`` (None: dispersed).
    """

    method: str
    chains: int
    dim: int
    n_steps: int | None
    burn_in: int | None
    thin: int | None
    time_budget: float | None
    target_rel_error: float | None
    target: str
    observables: tuple
    rounding: object
    state: ChainState | None
    starts: np.ndarray | None
    keep_samples: bool
    jobs: int
    progress: bool
    options: dict = field(default_factory=dict)
    max_keep: int | None = None

    @property
    def continuing(self) -> bool:
        return self.state is not None

    @property
    def keeps(self) -> bool:
        """Whether kept samples are returned (``keep_samples`` or ``max_keep``)."""
        return self.keep_samples or self.max_keep is not None

    @property
    def rounding_name(self) -> str:
        """How the directions are rounded, as ``counters["rounding"]`` reports it."""
        if self.continuing:
            return "state"
        if self.rounding is None:
            return "none"
        return self.rounding if isinstance(self.rounding, str) else "matrix"


def _check_observables(observables, target: str) -> tuple:
    specs = tuple(observables or ())
    for o in specs:
        if not isinstance(o, OBSERVABLE_TYPES):
            raise SamplingError(f"observables: expected LabelHistogram, LabelMean or Threshold; got {o!r}")
    names = [o.name for o in specs]
    if len(set(names)) != len(names):
        raise SamplingError(f"observables: names must be unique; got {names}")
    if target not in BUILTIN_TARGETS:
        allowed = [o.name for o in specs if not hasattr(o, "edges")]
        if target not in allowed:
            raise SamplingError(
                f"target must be 'mean_sq_distance', 'L' or the name of a LabelMean/Threshold "
                f"observable {allowed}; got {target!r}"
            )
    return specs


def _check_rounding(rounding):
    if isinstance(rounding, str):
        if rounding not in ("auto", "pilot", "ellipsoid", "dikin"):
            raise SamplingError(f"rounding must be 'auto', None, 'pilot', 'ellipsoid', 'dikin' or a (D, D) "
                                f"array; got {rounding!r}")
        return rounding
    if rounding is None:
        return None
    try:
        return readonly(np.array(rounding, dtype=np.float64))
    except (TypeError, ValueError) as e:
        raise SamplingError(f"rounding must be 'auto', None, 'pilot', 'ellipsoid', 'dikin' or a (D, D) "
                            f"array; got {type(rounding).__name__}") from e


def _check_state(state: ChainState, P, dim: int, method: str, chains, thin) -> None:
    """A continued state must match the polytope and the explicit arguments."""
    if method not in ("auto", state.method):
        raise SamplingError(f"method={method!r} differs from the state's method {state.method!r}")
    if chains is not None and chains != state.chains:
        raise SamplingError(f"chains={chains} differs from the state's {state.chains} chains "
                            "(leave chains=None to continue all of them)")
    if thin is not None and thin != state.thin:
        raise SamplingError(f"thin={thin} differs from the state's thin={state.thin}")
    if state.x.ndim != 2 or state.x.shape[1] != P.n or state.dim != dim:
        raise StartPointError(
            f"state: chain state for n={state.x.shape[-1]}, dim={state.dim} does not match "
            f"the polytope (n={P.n}, dim={dim})"
        )
    per_chain = {"rng_states": state.rng_states, "kernel_params": state.kernel_params,
                 "kernel_states": state.kernel_states}
    for name, v in per_chain.items():
        if len(v) != state.chains:
            raise SamplingError(f"state: {name} holds {len(v)} entries for {state.chains} chains")


def _check_starts(state, n: int, chains: int) -> np.ndarray:
    Xs = check_array("state: start points", state, finite=False, error=StartPointError)  # finite: check_inside
    if Xs.ndim == 1:
        Xs = np.broadcast_to(Xs, (chains, Xs.size))
    if Xs.shape != (chains, n):
        raise StartPointError(f"state: start points must have shape ({n},) or ({chains}, {n}); got {Xs.shape}")
    return Xs


def no_basis(hull) -> bool:
    """Whether the hull has no dense basis (a large polytope: x-space geometry only)."""
    return getattr(hull, "basis", None) is None


def needs_basis(method: str, rounding, state=None) -> bool:
    """Whether the sampler moves along an orthonormal basis of the hull or uses a rounding map."""
    T = getattr(state, "T", None)
    asks = rounding is not None and not (isinstance(rounding, str) and rounding == "auto")
    return bool(KERNELS[method].needs_basis or asks or T is not None)


def metric_rounding(hull, method: str, rounding, state=None) -> bool:
    """Whether the Dikin rounding (``"dikin"`` or ``"auto"``) of a hull without a basis is
    applied as a diagonal metric (:func:`~polytope.sampling.rounding.dikin_metric`): no
    basis is then built for it.  The billiard walk runs on such a metric."""
    if state is not None and getattr(state, "T", None) is not None:
        return False
    return (no_basis(hull) and isinstance(rounding, str) and rounding in ("dikin", "auto")
            and KERNELS[method].diagonal_metric)


def _check_basis_needs(hull, method: str, rounding, state=None) -> None:
    """On a hull without a basis, check that the basis a method or rounding needs fits memory.

    The basis is then computed on demand (:func:`~polytope.sampling.geometry.dense_basis`);
    one that cannot fit is refused here, before any sampling, naming what asked for it.
    """
    if not no_basis(hull) or hull.dim < 1 or not needs_basis(method, rounding, state):
        return
    if metric_rounding(hull, method, rounding, state) and not KERNELS[method].needs_basis:
        return
    what = f"method={method!r}" if KERNELS[method].needs_basis else "a rounding map"
    check_dense_basis_fits(hull, what)


def check_rng(rng) -> None:
    """Refuse an ``rng`` that cannot seed the chains' generators, naming what to pass.

    The chains' generators are spawned from ``numpy.random.default_rng(rng)``,
    which takes None, an int seed, a ``SeedSequence``, a ``BitGenerator``
    or a ``Generator``; a legacy ``RandomState`` has no spawnable seed.

    Examples
    --------
    >>> check_rng(np.random.RandomState(0))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    polytope.errors.SamplingError: rng: a legacy numpy.random.RandomState ...; pass numpy.random.default_rng(seed) ...
    """
    if isinstance(rng, np.random.RandomState):
        raise SamplingError("rng: a legacy numpy.random.RandomState cannot seed the chains' generators; "
                            "pass numpy.random.default_rng(seed) or an int seed")
    try:
        np.random.default_rng(rng)
    except (TypeError, ValueError) as e:
        raise SamplingError(f"rng must be None, an int seed >= 0, a numpy.random.SeedSequence or a "
                            f"numpy.random.Generator (numpy.random.default_rng(seed)); got {rng!r}") from e


def validate_options(P, method="auto", *, chains=None, n_steps=None, burn_in=None, thin=None,
                     time_budget=None, target_rel_error=None, target="mean_sq_distance",
                     observables=(), rounding=None, state=None, keep_samples=False, max_keep=None,
                     jobs=1, progress=False, options=None) -> SampleOptions:
    """Check the arguments of :func:`sample` once; return them as a frozen record.

    Computes the affine hull of ``P`` (its dimension, and whether it has a
    dense basis, decide ``"auto"``).

    Raises
    ------
    SamplingError
        A bad argument (named in the message, with what was received), an
        explicit ``chains`` / ``thin`` / ``method`` that disagrees with the
        continued ``state``, or a method or rounding that needs a basis of
        the hull when it has none (large polytopes: use ``"billiard"``).
    StartPointError
        Start points or a chain state of the wrong shape.
    InfeasiblePolytopeError
        ``P`` is empty.
    """
    ints = {name: check_scalar(name, v, kind="int", lo=lo, allow_none=name != "jobs", error=SamplingError)
            for name, v, lo in (("chains", chains, 1), ("n_steps", n_steps, 0), ("burn_in", burn_in, 0),
                                ("thin", thin, 1), ("jobs", jobs, 1), ("max_keep", max_keep, 1))}
    if not (hasattr(P, "hull") and hasattr(P, "A") and hasattr(P, "b")):
        raise SamplingError(f"P must be a polytope.Polytope; got {type(P).__name__}")
    reals = {name: check_scalar(name, v, kind="float", lo=0.0, lo_open=True, allow_none=True,
                                error=SamplingError)
             for name, v in (("time_budget", time_budget), ("target_rel_error", target_rel_error))}
    specs = _check_observables(observables, target)
    rounding = _check_rounding(rounding)
    options = dict(options or {})
    hull = P.hull
    if hull.empty:
        raise InfeasiblePolytopeError(f"the polytope (n={P.n}) is empty: nothing to sample")
    chains, starts = ints["chains"], None
    if isinstance(state, ChainState):
        _check_state(state, P, hull.dim, method, chains, ints["thin"])
        if options:
            raise SamplingError("options cannot be changed when continuing from a ChainState")
        method, chains = state.method, state.chains
    else:
        chains = DEFAULT_CHAINS if chains is None else chains
        if method == "auto":
            method = "billiard" if ((hull.dim > 50 or no_basis(hull)) and "billiard" in KERNELS) else "chr"
        if state is not None:
            starts = _check_starts(state, P.n, chains)
        state = None
    if method not in KERNELS:
        raise SamplingError(f"method must be 'auto' or one of {sorted(KERNELS)}; got {method!r}")
    _check_basis_needs(hull, method, rounding, state)
    return SampleOptions(
        method=method, chains=chains, dim=int(hull.dim), n_steps=ints["n_steps"], burn_in=ints["burn_in"],
        thin=ints["thin"], time_budget=reals["time_budget"], target_rel_error=reals["target_rel_error"],
        target=target, observables=specs, rounding=rounding, state=state, starts=starts,
        keep_samples=bool(keep_samples), jobs=ints["jobs"], progress=bool(progress), options=options,
        max_keep=ints["max_keep"],
    )
