"""Start of a run: geometry, start points and one generator per chain.

:func:`start_chains` builds the sampler geometry (with the initial rounding
map), draws dispersed start points (:func:`dispersed_starts`) or checks the
user's, spawns the chains' generators and resolves the kernel options once; a
continued :class:`~.result.ChainState` brings all of it back exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from polytope.errors import StartPointError
from polytope.validation import check_array

from .chains import Accumulators, Chain, WalkerState
from .geometry import SamplerGeometry, build_geometry
from .kernels import KERNELS
from .options import SampleOptions, needs_basis
from .result import ChainState
from .rounding import AUTO_SPREAD, auto_rounding, rounding_matrix

__all__ = ["Start", "start_chains", "dispersed_starts", "check_inside", "BLOCK_WORK", "MAX_BLOCK_STEPS",
           "MAX_BLOCK_DOUBLES", "DEFAULT_BURN_SAMPLES", "START_FRACTION", "START_NUDGE", "START_LP_MAX"]

#: flops of kernel work per driver block; blocks are the unit of re-sync,
#: time checks and observable updates.
BLOCK_WORK = 2e8
#: re-sync at least every this many steps: incremental updates drift off the
#: hull by ~1e-16 |x| per step as a random walk, i.e. ~1e-13 after 1e6 steps.
MAX_BLOCK_STEPS = 1 << 20
#: memory of one block's output buffer (doubles)
MAX_BLOCK_DOUBLES = 1 << 21
#: default number of kept burn-in samples (per chain)
DEFAULT_BURN_SAMPLES = 200
#: fraction of the way from the Chebyshev centre to a random vertex for the
#: dispersed starts: stays at distance >= (1 - START_FRACTION) r_cheb from
#: every facet.
START_FRACTION = 0.5
#: above this many free coordinates the dispersed starts come from random directions,
#: not from LPs with random objectives (see :func:`dispersed_starts`)
START_LP_MAX = 5000
#: user start points are moved this fraction of the way to the Chebyshev centre
START_NUDGE = 1e-9


def dispersed_starts(P, geom: SamplerGeometry, chains: int, rng) -> np.ndarray:
    """Start points ``(chains, n_free)`` strictly inside ``P``.

    Chain 0 starts at the Chebyshev centre ``c``; chain k > 0 at
    ``c + START_FRACTION (v_k - c)`` with ``v_k`` the vertex maximising a
    random Gaussian linear functional (one LP each), or, above
    :data:`START_LP_MAX` free coordinates, the boundary point of a random
    direction of the hull from ``c`` (one projection each: an LP with a random
    objective took 35-49 s at 10 000 coordinates and over 10 minutes at 41 000).  By convexity these
    lie at distance >= ``(1 - START_FRACTION) r_cheb`` from every facet.
    """
    rng = np.random.default_rng(rng)
    c = np.asarray(geom.center, dtype=np.float64)
    out = np.empty((chains, geom.n_free))
    out[0] = c
    if geom.n_free > START_LP_MAX:
        for k in range(1, chains):
            out[k] = c + START_FRACTION * (_boundary_point(geom, c, rng) - c)
        out, _ = geom.resync(out)
        return np.maximum(out, 0.0)
    for k in range(1, chains):
        res = P.maximize(rng.standard_normal(P.n))
        if res.status.name == "OPTIMAL" and res.x is not None:
            v = np.asarray(res.x, dtype=np.float64)[geom.free]
            out[k] = c + START_FRACTION * (v - c)
        else:  # pragma: no cover - LP failure on a polytope with a centre
            out[k] = c
    out, _ = geom.resync(out)
    return np.maximum(out, 0.0)


def _boundary_point(geom: SamplerGeometry, c: np.ndarray, rng) -> np.ndarray:
    """Where the ray from ``c`` along a random direction of the hull leaves the polytope."""
    g = rng.standard_normal(geom.n_free)
    d = geom.Q @ (geom.Q.T @ g) if geom.Q is not None else geom.projector.project(g)
    neg = d < 0
    t = float(np.min(c[neg] / -d[neg])) if np.any(neg) else 0.0
    return c + t * d


#: Feasibility tolerance of a continued chain's stored points (:func:`check_inside`): the
#: drift of the billiard's incremental updates between re-syncs, not a start point's 1e-9.
STATE_TOL = 1e-7


def check_inside(P, geom, X, tol=1e-9) -> np.ndarray:
    """Raise ``StartPointError`` unless every row of ``X (chains, n)`` lies in P; return ``X``."""
    X = check_array("state: start points", X, error=StartPointError)
    scale = max(1.0, float(np.max(np.abs(geom.x0))) if geom.n_free else 1.0)
    for k, x in enumerate(X):
        eq, mn = P.residuals(x)
        fixed = float(np.max(np.abs(x[~geom.free]))) if (~geom.free).any() else 0.0
        if eq > tol or mn < -tol * scale or fixed > tol * scale:
            raise StartPointError(
                f"state: start point {k} is outside the polytope: relative equality residual "
                f"{eq:.3g} (tol {tol:g}), min coordinate {mn:.3g} (must be >= {-tol * scale:.3g}), "
                f"max |x| on coordinates fixed to 0: {fixed:.3g}"
            )
    return X


def _check_start_points(P, geom, X) -> np.ndarray:
    """Validate the user's start points ``X (chains, n)``; return them in free coordinates,
    re-synced and moved off the facets."""
    X = check_inside(P, geom, X)
    Xf, _ = geom.resync(np.ascontiguousarray(X[:, geom.free]))
    Xf = np.maximum(Xf, 0.0)
    # a start exactly on a facet is legal, but at a vertex CHR can be stuck for
    # ever (no coordinate direction enters the vertex cone): move a fraction
    # START_NUDGE of the way toward the Chebyshev centre (strictly inside)
    return np.ascontiguousarray(Xf + START_NUDGE * (geom.center - Xf))


@dataclass
class Start:
    """The chains at the start of burn-in and what stays fixed for the run."""

    geom: SamplerGeometry
    chains: list
    thin: int
    block_samples: int
    m: np.ndarray | None        # centre of the trace g (free coordinates); None: set by burn-in
    counter0: int               # the chains' sample counter after burn-in (block alignment)
    burn_steps: int
    rounding_name: str | None = None   # what rounding="auto" decided (counters["rounding"])


def _block_samples(kcls, geom: SamplerGeometry, thin: int) -> int:
    """Kept samples per driver block: ~BLOCK_WORK flops, <= MAX_BLOCK_STEPS steps and
    MAX_BLOCK_DOUBLES of output."""
    steps_blk = BLOCK_WORK / max(1.0, kcls.cost_per_step(geom))
    steps_blk = int(min(MAX_BLOCK_STEPS, max(thin, steps_blk)))
    return max(1, min(steps_blk // thin, MAX_BLOCK_DOUBLES // max(1, geom.n_free)))


def _generators(state: ChainState) -> list:
    out = []
    for st in state.rng_states:
        bg = getattr(np.random, state.bit_generator)()
        bg.state = st
        out.append(np.random.Generator(bg))
    return out


def _processes(opts: SampleOptions) -> int:
    """Processes that run chains (:class:`Runner`): each holds its own kernel arrays
    (one for a kernel whose chains run as threads)."""
    if KERNELS[opts.method].threads:
        return 1
    return max(1, min(opts.jobs, opts.chains))


#: Largest dense basis (bytes) that ``rounding="auto"`` builds to measure the Dikin spread.
AUTO_MAX_BASIS_BYTES = 1.0e9


def _geometry(P, opts: SampleOptions):
    """``(geometry, what rounding="auto" decided or None)``.

    With ``rounding="auto"`` on a fresh run whose hull has a dense basis, the Dikin spread is
    measured on a geometry with the basis; when no rounding is chosen the geometry is the one
    ``rounding=None`` builds, so the run is then exactly that of ``rounding=None``.
    """
    from .options import metric_rounding, no_basis

    if opts.state is None and metric_rounding(P.hull, opts.method, opts.rounding):
        return _metric_geometry(P, opts)
    if getattr(opts.state, "metric", None) is not None:
        return build_geometry(P), None       # the state's metric is applied by start_chains
    auto = isinstance(opts.rounding, str) and opts.rounding == "auto" and opts.state is None
    plain = needs_basis(opts.method, None if auto else opts.rounding, opts.state)
    if not auto:
        return build_geometry(P, need_basis=plain), None
    if no_basis(P.hull) and 8.0 * P.n * P.dim > AUTO_MAX_BASIS_BYTES:
        return (build_geometry(P, need_basis=plain),
                f"auto: none (the dense basis would take {8e-9 * P.n * P.dim:.1f} GB)")
    from polytope.errors import MemoryLimitError

    try:
        with_basis = build_geometry(P, need_basis=True)
    except MemoryLimitError:
        return build_geometry(P, need_basis=plain), "auto: none (the dense basis does not fit the memory limit)"
    T, what = auto_rounding(with_basis)
    if T is not None:
        return with_basis.with_rounding(T), what
    return (with_basis if plain else build_geometry(P, need_basis=False)), what


def _metric_geometry(P, opts: SampleOptions):
    """Geometry without a basis and the Dikin rounding as a diagonal metric (or none, for
    ``"auto"`` on a round body); what was decided."""
    from .rounding import dikin_metric

    geom = build_geometry(P)
    xc, spread = dikin_metric(geom, spread=opts.rounding == "auto")
    if opts.rounding == "auto" and not spread >= AUTO_SPREAD:
        return geom, f"auto: none (axis spread {spread:.3g} < {AUTO_SPREAD:g})"
    how = (f"auto: dikin (axis spread {spread:.3g} >= {AUTO_SPREAD:g})" if opts.rounding == "auto"
           else "dikin")
    return with_centre_metric(geom, xc), how + ", as the diagonal metric of the analytic centre (no basis)"


def with_centre_metric(geom, xc):
    """``geom`` walked in ``y = x / x_c``, centred at ``x_c`` (there ``y = 1``)."""
    import dataclasses

    return dataclasses.replace(geom, center=xc).with_metric(xc)


def start_chains(P, opts: SampleOptions, rng) -> Start:
    """Geometry (with the initial rounding map), start points and one generator per chain.

    A continued state brings everything back exactly (points, generators,
    kernel parameters and counters, rounding map, pilot mean, thin, block
    length); a fresh run draws dispersed starts (or checks the user's) and
    spawns the chains' generators from ``rng``.  The kernel options are
    resolved against the geometry by ``Kernel.prepare`` (which raises
    ``MemoryLimitError`` for a dense projector that does not fit).
    """
    geom, rounded = _geometry(P, opts)
    kcls = KERNELS[opts.method]
    rng = np.random.default_rng(rng)
    st = opts.state
    if st is not None:
        geom = geom.with_rounding(st.T)
        if getattr(st, "metric", None) is not None:
            geom = with_centre_metric(geom, st.metric)
        # the stored points are the chain: checked, then kept bit-exact. A chain's last point
        # carries the drift since its last re-sync (every ~16 trajectories, at random), which
        # near yield reaches a few 1e-9: checked against that bound, not a user's start tolerance
        X0 = np.ascontiguousarray(check_inside(P, geom, st.x, tol=STATE_TOL)[:, geom.free])
        rngs = _generators(st)
        params = [kcls.prepare(geom, p, processes=_processes(opts)) for p in st.kernel_params]
        kstates = [dict(k) for k in st.kernel_states]
        m = np.asarray(st.pilot_mean, dtype=np.float64)[geom.free]
        thin, block_samples, counter0 = st.thin, st.block_samples, st.samples_done
        burn = 0 if opts.burn_in is None else opts.burn_in
    else:
        # rounding="auto" was decided (and applied) by _geometry
        if geom.metric is not None:
            pass                      # the Dikin rounding as a diagonal metric (_geometry)
        elif isinstance(opts.rounding, str) and opts.rounding in ("ellipsoid", "dikin"):
            geom = geom.with_rounding(rounding_matrix(geom, opts.rounding))
        elif opts.rounding is not None and not isinstance(opts.rounding, str):
            geom = geom.with_rounding(opts.rounding)
        if opts.starts is not None:
            X0 = _check_start_points(P, geom, opts.starts)
        else:
            X0 = dispersed_starts(P, geom, opts.chains, rng)
        thin = opts.thin if opts.thin is not None else kcls.default_thin(geom)
        rngs = rng.spawn(opts.chains)
        # resolved once here (e.g. the billiard's route, checked against the
        # memory limit), so that every chain and worker runs the same kernel
        resolved = kcls.prepare(geom, opts.options, processes=_processes(opts))
        params = [dict(resolved) for _ in range(opts.chains)]
        kstates = [kcls.init_state() for _ in range(opts.chains)]
        m, counter0 = None, 0
        burn = DEFAULT_BURN_SAMPLES * thin if opts.burn_in is None else opts.burn_in
        block_samples = _block_samples(kcls, geom, thin)
    chs = [Chain(WalkerState(x=np.ascontiguousarray(X0[i].copy()), rng=rngs[i], params=params[i],
                             kstate=kstates[i]), Accumulators())
           for i in range(opts.chains)]
    return Start(geom=geom, chains=chs, thin=thin, block_samples=block_samples, m=m, rounding_name=rounded,
                 counter0=counter0, burn_steps=burn)
