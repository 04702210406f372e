r"""The approach to yield: L(tau) and z_eff against ``eps = 1 - tau/tau_m`` down to 1e-3.

Beyond the paper, whose tau grids stop short of tau_m: for each z of
``Settings.z`` the ensembles at ``tau = (1 - eps) tau_m`` for every
``eps`` of ``Settings.eps``, and the optimal face of the yield LP at
``tau_m`` itself (a single network, or a face of dimension k > 0 sampled
like any force space).

(a) ``L`` against ``eps`` on log axes, with the face's own ``L_G`` (dashed)
    and the fitted ``L^2 - L_G^2 ~ eps^(2 alpha)``
    (:func:`analysis.force_space_size.approach_exponent`);
(b) ``z_eff`` (the paper's definition: 2 (contacts with ``f >= 1e-3``
    mean force) / (all non-rattler particles), ensemble mean) against
    ``eps``, with the two exact coordinations of the LP vertex at tau_m
    (``z_vertex``: over all non-rattlers; ``z_backbone``: over the particles
    that keep a force) at the left edge;
(c) ``alpha`` against z, with the ellipse law's 1/2 and the local cone's 1.

Snoeijer et al., PRL 96, 098001 (2006), doi:10.1103/PhysRevLett.96.098001.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from .errors import ConfigError
from .report import max_rel
from .run.figure import FigureResult, FigureSettings
from .run.plan import Need, Tau

NAME = "yield"
TITLE = "Approach to yield: L and z_eff against 1 - tau/tau_m, and the exponent of L"
OBSERVABLES = frozenset({"zeff"})
FIGSIZE = (13, 4.2)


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
    """

    PRESETS: ClassVar[dict] = {"quick": {"eps": (1.0, 0.05, 0.01, 0.001)},
                               "tiny": {"eps": (1.0, 0.5, 0.01)}}
    z: tuple[float, ...] = ()
    eps: tuple[float, ...] = (1.0, 0.4, 0.2, 0.1, 0.05, 0.01, 0.003, 0.001)
    eps_fit: float = 0.1

    def __post_init__(self):
        if not all(0.0 < float(e) <= 1.0 for e in self.eps):
            raise ConfigError(f"yield: eps entries must lie in (0, 1], got {self.eps}")
        if not 0.0 < float(self.eps_fit) <= 1.0:
            raise ConfigError(f"yield: eps_fit must lie in (0, 1], got {self.eps_fit}")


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


def tasks(config, settings) -> list:
    """One ensemble per (z, eps) of :func:`z_values` x ``settings.eps``, and the face at tau_m."""
    fr = sorted({_fraction(e) for e in settings.eps} | {1.0})
    return [Need(float(z), Tau.frac(f), OBSERVABLES) for z in z_values(config, settings) for f in fr]


def _views(config, settings, data, z):
    views = [data.get(n) for n in tasks(config, settings) if float(n.z) == float(z)]
    return sorted({v.task.key: v for v in views}.values(), key=lambda v: v.tau)


def _z_tables(config, settings, data, z):
    """``(size rows, z_eff rows, exponent row, problems)`` of one z."""
    import numpy as np
    from analysis.coordination import DEFAULT_THRESHOLD
    from analysis.errors import FitError
    from analysis.force_space_size import approach_exponent
    from analysis.tau_sweep import size_and_fit, z_eff_table

    pk = data.packing(z)
    tau_m = float(pk["tau_max"])
    views = _views(config, settings, data, z)
    params = dict(N=config.N, z_target=float(z), z=float(pk["z_reached"]))
    size, _ = size_and_fit([(v.tau, v.result) for v in views], tau_m, params)
    size["eps"] = 1.0 - size["tau"] / tau_m
    face = size[size["endpoint"]].iloc[0]
    size["face_dim"] = int(next(v.result.dim for v in views if v.tau == tau_m))
    size["converged"] = [bool(v.result.converged) or v.exact for v in views]
    zeff = z_eff_table([(v.tau, v.result) for v in views], data.network(z), params)
    zeff = zeff[np.isclose(zeff["threshold"], DEFAULT_THRESHOLD)].reset_index(drop=True)
    zeff["eps"] = 1.0 - zeff["tau"] / tau_m
    zeff["z_vertex"] = float(pk["z_vertex_max"])
    zeff["z_backbone"] = float(pk["z_backbone_max"])
    problems = [f"{v.describe()}: {v.uncertain}" for v in views if v.uncertain]
    below = size[~size["endpoint"]]
    try:
        ex = approach_exponent(below["eps"], below["L2"], below["L2_stderr"], L2_face=float(face["L2"]),
                               L2_face_stderr=float(face["L2_stderr"]) if np.isfinite(face["L2_stderr"]) else 0.0,
                               eps_max=settings.eps_fit, params=dict(params, face_dim=int(size["face_dim"].iloc[0]),
                                                            L_face=float(face["L"])))
    except FitError as e:
        problems.append(f"z = {z:g}: no exponent ({e})")
        ex = None
    if not np.isfinite(face["L2_stderr"]):
        problems.append(f"z = {z:g}: the face at tau_m was not sampled to convergence; L_G unknown")
    return size, zeff, ex, problems


def compute(config, settings, data) -> FigureResult:
    import pandas as pd

    sizes, zeffs, exps, uncertain = [], [], [], []
    for z in z_values(config, settings):
        s, ze, ex, probs = _z_tables(config, settings, data, float(z))
        sizes.append(s)
        zeffs.append(ze)
        uncertain.extend(probs)
        if ex is not None:
            exps.append(ex)
    size = pd.concat(sizes, ignore_index=True)
    zeff = pd.concat(zeffs, ignore_index=True)
    expo = pd.concat(exps, ignore_index=True) if exps else pd.DataFrame()
    sampled = size[~size["exact"].astype(bool)]
    mre, mwhat = max_rel(sampled["L"], sampled["L_stderr"],
                         [f"L at z = {r.z_target:g}, eps = {r.eps:.3g}" for r in sampled.itertuples()])
    notes = [
        "eps = 1 - tau/tau_m with the exact (LP) tau_m of each packing. At eps = 0 F_tau is the "
        "optimal face G of the yield LP: a single network (L_G = 0) or a face of dimension "
        "face_dim > 0, sampled like any force space.",
        f"alpha: weighted fit of ln(L^2 - L_G^2) = 2 alpha ln eps + c over the points with eps <= "
        f"{settings.eps_fit:g}. The ellipse law (L/L_m)^2 + (tau/tau_m)^2 = 1 predicts alpha = 1/2; a "
        "polytope near its face, cut by planes moving linearly towards it, gives alpha = 1.",
        "z_eff: 2 (contacts with f >= 1e-3 x the mean force) / (all non-rattler particles), "
        "ensemble mean. z_vertex (same particles) and z_backbone (particles that keep a force) "
        "are exact, at the LP vertex that carries tau_m (f > 1e-6).",
        "Hollow points did not converge (R-hat >= 1.01 or ESS < 400): drawn without error bars "
        "and left out of the fit.",
    ]
    return FigureResult(tables={"a_L_of_eps": size, "b_z_eff_of_eps": zeff, "c_exponent": expo},
                        max_rel_error=mre, max_rel_error_what=mwhat, notes=notes, uncertain=uncertain,
                        extra={"eps_fit": float(settings.eps_fit)})


def _points(ax, x, y, yerr, ok, color, label):
    """Converged points filled with error bars, the others hollow without."""
    import numpy as np

    ok = np.asarray(ok, bool)
    ax.errorbar(np.asarray(x)[ok], np.asarray(y)[ok], yerr=np.asarray(yerr)[ok], fmt="o", ms=4,
                color=color, capsize=2, label=label)
    if (~ok).any():
        ax.plot(np.asarray(x)[~ok], np.asarray(y)[~ok], "o", ms=5, mfc="none", color=color)


def _draw_size(ax, size, expo, col):
    import numpy as np

    for z in sorted(size["z_target"].unique()):
        d = size[(size["z_target"] == z) & ~size["endpoint"]].sort_values("eps")
        f = size[(size["z_target"] == z) & size["endpoint"]].iloc[0]
        _points(ax, d["eps"], d["L"], d["L_stderr"], d["converged"], col[z],
                rf"$z = {d['z'].iloc[0]:.2f}$, face dim {int(f['face_dim'])}")
        if f["L"] > 0:
            ax.axhline(f["L"], color=col[z], ls="--", lw=0.8)
        e = expo[expo["z_target"] == z] if len(expo) else expo
        if len(e):
            r = e.iloc[0]
            xx = np.geomspace(r["eps_min"], r["eps_max"], 20)
            ax.plot(xx, np.sqrt(r["L2_face"] + np.exp(r["log_prefactor"]) * xx ** (2 * r["alpha"])), "-",
                    color=col[z], lw=1)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.invert_xaxis()
    ax.set_xlabel(r"$1 - \tau/\tau_m$")
    ax.set_ylabel(r"$L$")
    ax.set_title(r"(a) $L$; dashed: face at $\tau_m$; lines: fits of $\alpha$", fontsize=9)
    ax.legend(fontsize=7)


def _draw_zeff(ax, zeff, col):
    import numpy as np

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


def _draw_alpha(ax, expo, eps_fit: float):
    if len(expo):
        ax.errorbar(expo["z"], expo["alpha"], yerr=expo["alpha_stderr_scaled"], fmt="o", color="k", capsize=3,
                    label=r"fitted $\alpha$ (error scaled by $\sqrt{\chi^2/\nu}$ when $> 1$)")
    else:
        ax.text(0.5, 0.75, "no exponent: fewer than two converged\npoints with "
                rf"$1-\tau/\tau_m \leq {eps_fit:g}$ at any $z$", transform=ax.transAxes, ha="center",
                va="center", fontsize=9)
    ax.axhline(0.5, color="C3", ls="--", lw=1, label="ellipse law: 1/2")
    ax.axhline(1.0, color="C0", ls=":", lw=1, label="local cone: 1")
    ax.set_xlabel(r"$z$")
    ax.set_ylabel(r"$\alpha$ in $L^2 - L_G^2 \sim (1-\tau/\tau_m)^{2\alpha}$")
    ax.set_title(r"(c) exponent of the approach to $\tau_m$", fontsize=9)
    ax.legend(fontsize=7)


def layout(fig) -> dict:
    """Three panels in a row: ``"a"`` (L), ``"b"`` (z_eff), ``"c"`` (the exponent)."""
    fig.set_layout_engine("tight")
    axs = fig.subplots(1, 3)
    return dict(zip("abc", axs))


def draw(result: FigureResult, axes: dict) -> None:
    """Draw the approach to yield into the panels of :func:`layout`."""
    import matplotlib

    size = result.tables["a_L_of_eps"]
    zs = sorted(size["z_target"].unique())
    cmap = matplotlib.colormaps["viridis"]
    col = {z: cmap(i / max(1, len(zs) - 1)) for i, z in enumerate(zs)}
    _draw_size(axes["a"], size, result.tables["c_exponent"], col)
    _draw_zeff(axes["b"], result.tables["b_z_eff_of_eps"], col)
    _draw_alpha(axes["c"], result.tables["c_exponent"], float(result.extra.get("eps_fit", Settings.eps_fit)))
    axes["a"].figure.suptitle(r"Approach to yield: the force space as $\tau \to \tau_m$", fontsize=10)
