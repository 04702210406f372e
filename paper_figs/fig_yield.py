r"""The approach to yield: L(tau) and z_eff against ``eps = 1 - tau/tau_m`` down to 1e-6.

Beyond the paper, whose tau grids stop short of tau_m: for each z of
``Settings.z`` and each of ``Settings.packings`` packings the ensembles at
``tau = (1 - eps) tau_m`` for every ``eps`` of ``Settings.eps``, and the
optimal face G of the yield LP at ``tau_m`` itself (a single network, or a
face of dimension k > 0 sampled like any force space) on every packing of the
build (its own and the ``spread_packings`` extra ones).

(a) ``L`` against ``eps`` on log axes, with the face's own ``L_G`` (dashed);
(b) ``z_eff`` (the paper's definition: 2 (contacts with ``f >= 1e-3``
    mean force) / (all non-rattler particles), ensemble mean) against
    ``eps``, with the two exact coordinations of the LP vertex at tau_m
    (``z_vertex``: over all non-rattlers; ``z_backbone``: over the particles
    that keep a force) at the left edge;
(c) the local exponent ``2 alpha(eps) = d ln(L^2 - L_G^2) / d ln eps``
    between consecutive eps (:func:`analysis.force_space_size.local_slopes`),
    per packing, filled where G is a vertex and hollow where k > 0, with the
    two limits of the geometry: 2 (the tangent cone of a vertex, below the
    gap to the next vertex) and 1 (a face with k > 0, whose bounding facets
    are oblique; also the ellipse law near its end point);
(d) the distribution of k over the packings of each z.

The fitted single exponent of ``L^2 - L_G^2 ~ eps^(2 alpha)`` over
``eps <= eps_fit`` (:func:`analysis.force_space_size.approach_exponent`) is
kept as a table; it mixes the two regimes wherever its window straddles the
crossover.

Snoeijer et al., PRL 96, 098001 (2006), doi:10.1103/PhysRevLett.96.098001.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from .errors import ConfigError
from .report import max_rel
from .run.figure import FigureResult, FigureSettings
from .run.plan import Need, PackingBoundTask, PackingTask, Tau

NAME = "yield"
TITLE = "Approach to yield: L and z_eff against 1 - tau/tau_m, and the exponent of L"
OBSERVABLES = frozenset({"zeff"})
FIGSIZE = (17, 4.2)


@dataclass(frozen=True)
class Settings(FigureSettings):
    """What the approach-to-yield figure samples and fits.

    Attributes
    ----------
    z : tuple of float
        z values of the figure (each one of the build's ``z_values``); empty:
        those from 4.5 up (all of them if none is), :func:`z_values`.
    eps : tuple of float
        ``1 - tau/tau_m`` of its ensembles, in (0, 1] (1: tau = 0); the face
        at tau_m is always added.
    eps_fit : float
        Points with ``eps <= eps_fit`` enter the fit of the exponent.
    packings : int
        Packings per z sampled along the whole eps ladder: the first of the
        build's :meth:`~paper_figs.run.config.RunConfig.sample_seeds` (its own
        packing first). The face at tau_m is taken on every packing of the
        build either way (panel d).
    """

    PRESETS: ClassVar[dict] = {"quick": {"eps": (1.0, 0.05, 0.01, 0.001, 1e-4, 1e-6)},
                               "tiny": {"eps": (1.0, 0.5, 0.01)}}
    z: tuple[float, ...] = ()
    eps: tuple[float, ...] = (1.0, 0.4, 0.2, 0.1, 0.05, 0.01, 0.003, 0.001, 1e-4, 1e-5, 1e-6)
    eps_fit: float = 0.1
    packings: int = 1

    def __post_init__(self):
        if not all(0.0 < float(e) <= 1.0 for e in self.eps):
            raise ConfigError(f"yield: eps entries must lie in (0, 1], got {self.eps}")
        if not 0.0 < float(self.eps_fit) <= 1.0:
            raise ConfigError(f"yield: eps_fit must lie in (0, 1], got {self.eps_fit}")
        if isinstance(self.packings, bool) or not isinstance(self.packings, int) or self.packings < 1:
            raise ConfigError(f"yield: packings must be an integer >= 1, got {self.packings!r}")


def z_values(config, settings) -> tuple:
    """z values of the figure: ``settings.z``, or those of ``config.z_values`` from 4.5 up (all of
    them if none is).

    Raises
    ------
    ConfigError
        An entry of ``settings.z`` that is not one of ``config.z_values``.
    """
    built = tuple(float(z) for z in config.z_values)
    if settings.z:
        missing = [z for z in settings.z if float(z) not in built]
        if missing:
            raise ConfigError(f"yield: z entries {missing} are not among the build's z_values = {built}")
        return tuple(float(z) for z in settings.z)
    return tuple(z for z in built if z >= 4.5) or built


def _fraction(eps: float) -> float:
    """tau / tau_m of ``eps`` (rounded as the planner rounds, so 1 - 0.1 meets fig4's 0.9)."""
    return round(1.0 - float(eps), 12)


def ladder_seeds(config, settings) -> tuple:
    """Seeds of the packings sampled along the eps ladder (None: the build's own packing).

    Raises
    ------
    ConfigError
        More packings asked for than the build samples (``config.sample_packings``).
    """
    seeds = config.sample_seeds()
    if settings.packings > len(seeds):
        raise ConfigError(f"yield: packings = {settings.packings} but the build samples "
                          f"sample_packings = {len(seeds)} per z; raise --packings")
    return (None,) + tuple(int(s) for s in seeds[1:settings.packings])


def face_seeds(config) -> tuple:
    """Seeds of every packing of the build per z (None: its own), whose faces at tau_m panel (d) counts."""
    return (None,) + tuple(int(s) for s in config.spread_seeds())


def tasks(config, settings) -> list:
    """One ensemble per (z, eps) on each ladder packing, and the face at tau_m on every packing."""
    fr = sorted({_fraction(e) for e in settings.eps} | {1.0})
    zs = z_values(config, settings)
    seeds = ladder_seeds(config, settings)
    ladder = [Need.of(z, Tau.frac(f), OBSERVABLES, seed=s) for s in seeds for z in zs for f in fr]
    faces = [Need.of(z, Tau.frac(1.0), OBSERVABLES, seed=s) for s in face_seeds(config)[1:] if s not in seeds
             for z in zs]
    return ladder + faces


@dataclass(frozen=True)
class VertexGapTask(PackingBoundTask):
    """The gap below tau_m over which F_tau is the yield vertex's cone (:func:`yielding.near_yield.vertex_gap`).

    One LP per contact carrying force at the vertex; where the optimal face
    is not a vertex the LP over the cone slice is unbounded and the payload
    says so (``is_vertex`` 0, ``eps_gap`` NaN).
    """

    packing: PackingTask
    kind = "yield_vertex_gap"

    def inputs(self) -> dict:
        return {"kind": self.kind, "packing": self.packing.inputs()}

    def label(self) -> str:
        return f"vertex gap N={self.packing.N} z={self.packing.z:g} seed={self.packing.seed}"

    def run(self, payload) -> dict:
        import time

        from types import SimpleNamespace

        from polytope.errors import LPError
        from yielding.near_yield import vertex_gap

        from .run.codecs import network_from_payload

        t0, c0 = time.perf_counter(), time.process_time()
        net = network_from_payload(payload)
        try:
            # the packing task's own yield LP: its vertex and tau_m, not solved again
            ys = SimpleNamespace(tau_max=float(payload["tau_max"]), f_max=payload["f_at_tau_max"])
            g = vertex_gap(net, interval=ys)
            out = dict(is_vertex=1, eps_gap=float(g.eps_gap), gap=float(g.gap), n_lp=int(g.n_lp))
        except LPError as e:
            if "UNBOUNDED" not in str(e):
                raise
            out = dict(is_vertex=0, eps_gap=float("nan"), gap=float("nan"), n_lp=0)
        out.update(cpu_time=time.process_time() - c0, wall_time=time.perf_counter() - t0)
        return out


def own_tasks(config, settings, data) -> list:
    """A :class:`VertexGapTask` on each ladder packing of each z."""
    return [VertexGapTask(PackingTask.of(config, z, seed=s)) for s in ladder_seeds(config, settings)
            for z in z_values(config, settings)]


def _views(config, settings, data, z, seed=None):
    fr = sorted({_fraction(e) for e in settings.eps} | {1.0})
    views = [data.get(Need.of(z, Tau.frac(f), OBSERVABLES, seed=seed)) for f in fr]
    return sorted({v.task.key: v for v in views}.values(), key=lambda v: v.tau)


def _z_tables(config, settings, data, z, seed=None):
    """``(size rows, z_eff rows, exponent row, local slopes, problems)`` of one z and packing."""
    import numpy as np
    from analysis.coordination import DEFAULT_THRESHOLD
    from analysis.errors import FitError
    from analysis.force_space_size import approach_exponent, local_slopes
    from analysis.tau_sweep import size_and_fit, z_eff_table

    pk = data.packing(z, seed)
    tau_m = float(pk["tau_max"])
    views = _views(config, settings, data, z, seed)
    params = dict(N=config.N, z_target=float(z), z=float(pk["z_reached"]),
                  seed=int(config.seed if seed is None else seed))
    size, _ = size_and_fit([(v.tau, v.result) for v in views], tau_m, params)
    size["eps"] = 1.0 - size["tau"] / tau_m
    face = size[size["endpoint"]].iloc[0]
    k = int(next(v.result.dim for v in views if v.tau == tau_m))
    size["face_dim"] = k
    size["converged"] = [bool(v.result.converged) or v.exact for v in views]
    zeff = z_eff_table([(v.tau, v.result) for v in views], data.network(z, seed), params)
    zeff = zeff[np.isclose(zeff["threshold"], DEFAULT_THRESHOLD)].reset_index(drop=True)
    zeff["eps"] = 1.0 - zeff["tau"] / tau_m
    zeff["z_vertex"] = float(pk["z_vertex_max"])
    zeff["z_backbone"] = float(pk["z_backbone_max"])
    problems = [f"{v.describe()}: {v.uncertain}" for v in views if v.uncertain]
    below = size[~size["endpoint"]]
    face_se = float(face["L2_stderr"]) if np.isfinite(face["L2_stderr"]) else 0.0
    se = np.where(below["converged"].to_numpy(bool), below["L2_stderr"].to_numpy(float), np.inf)
    gap = data.own_result(VertexGapTask(PackingTask.of(config, z, seed=seed)))
    slopes = local_slopes(below["eps"], below["L2"], se, L2_face=float(face["L2"]), L2_face_stderr=face_se,
                          params=dict(params, face_dim=k, eps_gap=float(gap["eps_gap"])))
    if bool(gap["is_vertex"]) != (k == 0):
        problems.append(f"z = {z:g}, seed {params['seed']}: the face at tau_m has dimension {k} but the cone "
                        f"LP says {'a vertex' if gap['is_vertex'] else 'not a vertex'}")
    try:
        ex = approach_exponent(below["eps"], below["L2"], below["L2_stderr"], L2_face=float(face["L2"]),
                               L2_face_stderr=face_se, eps_max=settings.eps_fit,
                               params=dict(params, face_dim=k, L_face=float(face["L"])))
    except FitError as e:
        problems.append(f"z = {z:g}: no exponent ({e})")
        ex = None
    if not np.isfinite(face["L2_stderr"]):
        problems.append(f"z = {z:g}: the face at tau_m was not sampled to convergence; L_G unknown")
    return size, zeff, ex, slopes, problems


def _face_table(config, data, z) -> list:
    """One row per packing of the build at ``z``: the dimension and L_G of its face at tau_m."""
    rows = []
    for s in face_seeds(config):
        v = data.get(Need.of(z, Tau.frac(1.0), OBSERVABLES, seed=s))
        pk = data.packing(z, s)
        rows.append(dict(N=config.N, z_target=float(z), z=float(pk["z_reached"]),
                         seed=int(config.seed if s is None else s), face_dim=int(v.result.dim), L_face=float(v.L),
                         z_vertex=float(pk["z_vertex_max"]), z_backbone=float(pk["z_backbone_max"])))
    return rows


def compute(config, settings, data) -> FigureResult:
    import pandas as pd

    sizes, zeffs, exps, slopes, faces, uncertain = [], [], [], [], [], []
    for z in z_values(config, settings):
        for seed in ladder_seeds(config, settings):
            s, ze, ex, sl, probs = _z_tables(config, settings, data, float(z), seed)
            sizes.append(s)
            zeffs.append(ze)
            slopes.append(sl)
            uncertain.extend(probs)
            if ex is not None:
                exps.append(ex)
        faces.extend(_face_table(config, data, float(z)))
    size = pd.concat(sizes, ignore_index=True)
    zeff = pd.concat(zeffs, ignore_index=True)
    expo = pd.concat(exps, ignore_index=True) if exps else pd.DataFrame()
    sampled = size[~size["exact"].astype(bool)]
    mre, mwhat = max_rel(sampled["L"], sampled["L_stderr"],
                         [f"L at z = {r.z_target:g}, seed {r.seed}, eps = {r.eps:.3g}" for r in sampled.itertuples()])
    return FigureResult(tables={"a_L_of_eps": size, "b_z_eff_of_eps": zeff, "c_local_slopes": pd.concat(slopes, ignore_index=True),
                                "c_exponent": expo, "d_face_dim": pd.DataFrame(faces)},
                        max_rel_error=mre, max_rel_error_what=mwhat, notes=_notes(settings), uncertain=uncertain,
                        extra={"eps_fit": float(settings.eps_fit)})


def _notes(settings) -> list:
    return [
        "eps = 1 - tau/tau_m with the exact (LP) tau_m of each packing. At eps = 0 F_tau is the "
        "optimal face G of the yield LP: a single network (k = 0, L_G = 0) or a face of dimension "
        "k = face_dim > 0, sampled like any force space.",
        "Local exponent 2 alpha(eps) = d ln(L^2 - L_G^2)/d ln eps between consecutive eps (table "
        "c_local_slopes; left empty where L^2 - L_G^2 is not 2 standard errors above zero). Geometry of the "
        "slice near G: at a vertex, F_tau is the slice of its tangent cone and L is linear in eps "
        "(2 alpha = 2) below the objective gap to the next vertex; on a face with k > 0 the facets "
        "bounding G are oblique to the shear and L^2 - L_G^2 is linear in eps (2 alpha = 1), as is the "
        "ellipse law (L/L_m)^2 + (tau/tau_m)^2 = 1 near its end point. A vertex with a second vertex "
        "close in tau looks like a face of dimension 1 above that gap.",
        f"c_exponent: one weighted fit of ln(L^2 - L_G^2) = 2 alpha ln eps + c over eps <= "
        f"{settings.eps_fit:g}; it mixes the two regimes where its window straddles their crossover.",
        "eps_gap (c_local_slopes, dotted lines in c): at a vertex, the largest eps at which F_tau is "
        "the scaled slice of the vertex's tangent cone, i.e. (tau_m - tau of the next vertex of F) / "
        "tau_m, from one LP per contact carrying force (yielding.near_yield.vertex_gap).",
        "d_face_dim: the dimension of the optimal face at tau_m on every packing of the build "
        "(LP face by an interior-point solve).",
        "z_eff: 2 (contacts with f >= 1e-3 x the mean force) / (all non-rattler particles), "
        "ensemble mean. z_vertex (same particles) and z_backbone (particles that keep a force) "
        "are exact, at the LP vertex that carries tau_m (f > 1e-6).",
        "Hollow points in (a) and (b) did not converge (R-hat >= 1.01 or ESS < 400): drawn without "
        "error bars and left out of the fit and the local exponents.",
    ]


def _points(ax, x, y, yerr, ok, color, label):
    """Converged points filled with error bars, the others hollow without."""
    import numpy as np

    ok = np.asarray(ok, bool)
    ax.errorbar(np.asarray(x)[ok], np.asarray(y)[ok], yerr=np.asarray(yerr)[ok], fmt="o", ms=4,
                color=color, capsize=2, label=label)
    if (~ok).any():
        ax.plot(np.asarray(x)[~ok], np.asarray(y)[~ok], "o", ms=5, mfc="none", color=color)


def _first_seed(df):
    """Rows of the first packing (the build's own) of each z."""
    first = df.groupby("z_target")["seed"].transform("first")
    return df[df["seed"] == first]


def _draw_size(ax, size, col):
    for z in sorted(size["z_target"].unique()):
        for i, (seed, g) in enumerate(size[size["z_target"] == z].groupby("seed", sort=False)):
            d = g[~g["endpoint"]].sort_values("eps")
            f = g[g["endpoint"]].iloc[0]
            _points(ax, d["eps"], d["L"], d["L_stderr"], d["converged"], col[z],
                    rf"$z = {d['z'].iloc[0]:.2f}$, face dim {int(f['face_dim'])}" if i == 0 else None)
            ax.plot(d["eps"], d["L"], "-", color=col[z], lw=0.6, alpha=0.6)
            if f["L"] > 0:
                ax.axhline(f["L"], color=col[z], ls="--", lw=0.8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.invert_xaxis()
    ax.set_xlabel(r"$1 - \tau/\tau_m$")
    ax.set_ylabel(r"$L$")
    ax.set_title(r"(a) $L$; dashed: $L_G$ of the face at $\tau_m$", fontsize=9)
    ax.legend(fontsize=7)


def _draw_zeff(ax, zeff, col):
    import numpy as np

    zeff = _first_seed(zeff)
    for z in sorted(zeff["z_target"].unique()):
        d = zeff[zeff["z_target"] == z].sort_values("eps")
        ok = np.isfinite(d["z_eff_stderr"].to_numpy(float))
        inner = d[d["eps"] > 0]
        _points(ax, inner["eps"], inner["z_eff"], inner["z_eff_stderr"], ok[d["eps"].to_numpy() > 0], col[z],
                rf"$z = {z:g}$")
        e0 = 0.5 * float(inner["eps"].min())
        ax.plot([e0], [d["z_vertex"].iloc[0]], "v", color=col[z], ms=6)
        ax.plot([e0], [d["z_backbone"].iloc[0]], "^", color=col[z], ms=6, mfc="none")
    ax.axhline(4.0, color="gray", ls=":", lw=1)
    ax.set_xscale("log")
    ax.invert_xaxis()
    ax.set_xlabel(r"$1 - \tau/\tau_m$")
    ax.set_ylabel(r"$z_{\mathrm{eff}}$")
    ax.set_title(r"(b) $z_{\mathrm{eff}}$ ($f \geq 10^{-3}\langle f\rangle$); at $\tau_m$: "
                 r"$\blacktriangledown$ $z_{\mathrm{vertex}}$, $\triangle$ $z_{\mathrm{backbone}}$", fontsize=9)
    ax.legend(fontsize=7)


def _draw_slopes(ax, slopes, col):
    """Local exponents per packing: filled where the face is a vertex, hollow where k > 0."""
    import numpy as np

    d = slopes[slopes["resolved"].astype(bool)] if len(slopes) else slopes
    for z in sorted(d["z_target"].unique()) if len(d) else ():
        for i, (seed, g) in enumerate(d[d["z_target"] == z].groupby("seed", sort=False)):
            vertex = int(g["face_dim"].iloc[0]) == 0
            jitter = 1.0 + 0.08 * (i - 0.5 * (g["seed"].nunique() - 1))
            ax.errorbar(g["eps_mid"] * jitter, g["slope"], yerr=g["slope_stderr"], fmt="o-", ms=4, lw=0.7,
                        color=col[z], mfc=col[z] if vertex else "none", capsize=2,
                        label=rf"$z = {g['z'].iloc[0]:.2f}$, $k = {int(g['face_dim'].iloc[0])}$")
            if vertex and np.isfinite(g["eps_gap"].iloc[0]):
                ax.axvline(float(g["eps_gap"].iloc[0]), color=col[z], ls=":", lw=1.2)
    ax.axhline(2.0, color="C0", ls=":", lw=1, label=r"vertex cone, below the gap: 2")
    ax.axhline(1.0, color="C3", ls="--", lw=1, label=r"face $k>0$ / ellipse law: 1")
    ax.set_xscale("log")
    ax.invert_xaxis()
    ax.set_ylim(0, 3)
    ax.set_xlabel(r"$1 - \tau/\tau_m$ (between consecutive points)")
    ax.set_ylabel(r"$2\alpha = d\ln(L^2 - L_G^2)/d\ln(1-\tau/\tau_m)$")
    ax.set_title(r"(c) $2\alpha$; filled: vertex (dotted: its gap), hollow: $k > 0$", fontsize=9)
    ax.legend(fontsize=6)
    if not len(d):
        ax.text(0.5, 0.5, "no resolved pair of points", transform=ax.transAxes, ha="center")


def _draw_faces(ax, faces, col):
    """Each packing's face dimension against z (jittered), with the share of vertices per z."""
    import numpy as np

    for z in sorted(faces["z_target"].unique()):
        k = faces.loc[faces["z_target"] == z, "face_dim"].to_numpy()
        jit = np.linspace(-0.08, 0.08, k.size) if k.size > 1 else np.zeros(1)
        ax.plot(z + jit, k, "o", color=col[z], ms=5, mfc="none")
        ax.plot([z - 0.15, z + 0.15], [np.median(k)] * 2, "-", color=col[z], lw=2)
        ax.annotate(f"{np.mean(k == 0):.0%} vertices", (z, max(k.max(), 1) * 1.05 + 0.3), ha="center",
                    fontsize=7, color=col[z])
    ax.set_xlabel(r"$z$ (target)")
    ax.set_ylabel(r"dimension $k$ of the optimal face at $\tau_m$")
    K = faces.groupby("z_target").size()
    ax.set_title(rf"(d) face at $\tau_m$ over {int(K.min())}-{int(K.max())} packings per z "
                 rf"(bar: median), N = {int(faces['N'].iloc[0])}" if K.min() != K.max() else
                 rf"(d) face at $\tau_m$ over {int(K.min())} packings per z (bar: median), "
                 rf"N = {int(faces['N'].iloc[0])}", fontsize=9)


def layout(fig) -> dict:
    """Four panels in a row: ``"a"`` (L), ``"b"`` (z_eff), ``"c"`` (local exponent), ``"d"`` (face dimension)."""
    fig.set_layout_engine("tight")
    axs = fig.subplots(1, 4)
    return dict(zip("abcd", axs))


def draw(result: FigureResult, axes: dict) -> None:
    """Draw the approach to yield into the panels of :func:`layout`."""
    import matplotlib

    size = result.tables["a_L_of_eps"]
    zs = sorted(size["z_target"].unique())
    cmap = matplotlib.colormaps["viridis"]
    col = {z: cmap(i / max(1, len(zs) - 1)) for i, z in enumerate(zs)}
    _draw_size(axes["a"], size, col)
    _draw_zeff(axes["b"], result.tables["b_z_eff_of_eps"], col)
    _draw_slopes(axes["c"], result.tables["c_local_slopes"], col)
    _draw_faces(axes["d"], result.tables["d_face_dim"], col)
    axes["a"].figure.suptitle(r"Approach to yield: the force space as $\tau \to \tau_m$", fontsize=10)
