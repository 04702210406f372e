r"""Fig. 2: the geometry, angle-resolved force distributions P_phi(f) and the total P(f).

(a) The geometry: the shear stress on a square element, the principal axes
(major ``phi = pi/4``, minor ``3 pi/4``; compression along the major axis for
``tau > 0``) and the contact angle ``phi`` of a contact between two disks.
(b) P_phi(f) as density maps over (phi, f) at z = ``Settings.z`` for up to
four tau (``Settings.b_taus``); the weight of the near-zero peak (forces below
``zero_threshold``, the paper's black area) is the strip under each map, with
its own colour scale.  (c) P_phi(f) for the angle bins nearest
``Settings.c_phis`` at tau = ``Settings.c_tau``.  (d, e) The total P(f) over
all contacts at every tau, on linear and logarithmic axes: peaked at tau = 0,
monotonic near tau_m.

The angle bins are centred on the principal axes
(:func:`analysis.angular.angle_bin_offset`).  An ensemble that did not
converge is drawn hollow (or dashed) without error bars.

Snoeijer et al., PRL 96, 098001 (2006), doi:10.1103/PhysRevLett.96.098001.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from .report import max_rel
from .run.figure import FigureResult, FigureSettings
from .run.plan import Need, Tau

NAME = "fig2"
TITLE = "Geometry; angle-resolved force distributions P_phi(f) and the total P(f)"
OBSERVABLES = frozenset({"hist"})
#: the most maps panel (b) draws, one column each
N_MAPS = 4
FIGSIZE = (3.1 * N_MAPS, 8.4)


@dataclass(frozen=True)
class Settings(FigureSettings):
    """What Fig. 2 draws.

    Attributes
    ----------
    z : float
        Target z of the packing of every panel.
    b_taus : tuple of float
        Absolute tau of the maps of panel (b) (the first ``N_MAPS`` are drawn;
        capped below tau_m by the build).
    c_tau : float
        Absolute tau of panel (c).
    c_phis : tuple of float
        Contact angles (radians) whose nearest angle bins panel (c) draws.
    n_sigma : float
        Differences within ``n_sigma`` standard errors count as equal in the
        shape of P(f) (peaked or monotonic, :func:`p_f_shape`).
    visible_fraction : float
        The largest relative error is taken over the bins whose density is at
        least this fraction of the largest density of their angle bin (the
        visible part of the maps).
    """

    PRESETS: ClassVar[dict] = {"quick": {},
                               "tiny": {"b_taus": (0.0, 0.2), "c_phis": (0.785398, 2.356194)}}
    z: float = 5.0
    b_taus: tuple[float, ...] = (0.0, 0.1, 0.2, 0.3)
    c_tau: float = 0.2
    c_phis: tuple[float, ...] = (0.785398, 1.570796, 2.356194, 0.0)
    n_sigma: float = 2.0
    visible_fraction: float = 0.1


def tasks(config, settings) -> list:
    """Histograms at the tau of panel (b) and the tau of panel (c), at z = ``settings.z``."""
    taus = list(dict.fromkeys([*settings.b_taus, settings.c_tau]))
    return [Need(float(settings.z), Tau.abs(t), OBSERVABLES) for t in taus]


def converged_view(v) -> bool:
    """True when the ensemble has honest errors: a single network, or converged with a finite error."""
    import math

    return bool(v.exact or (v.result.converged and math.isfinite(float(v.result.mean_sq_distance_stderr))))


def p_f_shape(density, *, n_sigma: float = 2.0) -> dict:
    """Is the total P(f) peaked (a maximum at f > 0) or monotonic (non-increasing)?

    Parameters
    ----------
    density : pandas.DataFrame
        :func:`analysis.angular.p_f` density rows (the continuous part, f above
        the zero threshold) of one ensemble.
    n_sigma : float
        Differences within ``n_sigma`` standard errors count as equal.

    Returns
    -------
    dict
        ``f_mode`` (centre of the highest bin), ``p_first`` and ``p_mode`` (density
        in the first bin and at the mode), ``peaked`` (the mode exceeds the first
        bin by more than ``n_sigma`` errors of the difference), ``monotonic`` (no
        rise between neighbouring bins beyond ``n_sigma`` errors), both None when
        the errors are not finite (a run that did not converge).
    """
    import numpy as np

    d = density.sort_values("f")
    y = d["density"].to_numpy(float)
    se = d["density_stderr"].to_numpy(float)
    k = int(np.argmax(y))
    out = dict(f_mode=float(d["f"].iloc[k]), p_first=float(y[0]), p_mode=float(y[k]),
               peaked=None, monotonic=None)
    if not np.all(np.isfinite(se)):
        return out
    out["peaked"] = bool(k > 0 and y[k] - y[0] > n_sigma * np.hypot(se[k], se[0]))
    rise = np.diff(y) - n_sigma * np.hypot(se[1:], se[:-1])
    out["monotonic"] = bool(np.all(rise <= 0))
    return out


def _profiles(settings, n_bins: int, density):
    """Rows of panel (c): the angle bins whose centres are nearest to ``settings.c_phis``."""
    import numpy as np
    from analysis.angular import angle_bin_centres

    c = density[np.isclose(density["tau_requested"], settings.c_tau)]
    centres = angle_bin_centres(int(n_bins))
    # the bin whose centre is nearest to each requested phi (mod pi)
    want = sorted({int(np.argmin(np.abs(np.angle(np.exp(2j * (centres - p)))))) for p in settings.c_phis})
    return c[c["label"].isin(want)].reset_index(drop=True)


def _axis_shapes(prof, n_sigma: float):
    """Shape (:func:`p_f_shape`) of P_phi(f) in the angle bins centred on the major (pi/4) and
    minor (3 pi/4) axes, when panel (c) draws them: one row per axis."""
    import numpy as np
    import pandas as pd

    rows = []
    for name, phi in (("major", np.pi / 4), ("minor", 3 * np.pi / 4)):
        d = prof[np.isclose(prof["phi"], phi, atol=1e-9)]
        if len(d):
            rows.append(dict(axis=name, tau=float(d["tau"].iloc[0]), phi=phi,
                             converged=bool(d["converged"].iloc[0]), **p_f_shape(d, n_sigma=n_sigma)))
    return pd.DataFrame(rows)


def compute(config, settings, data) -> FigureResult:
    """The tables of panels (b)-(e) from the histograms of :func:`tasks`."""
    import pandas as pd
    from analysis.angular import p_f, p_phi_f

    s = settings
    z = float(s.z)
    dens, zero, totals, tzero, shapes, maps, uncertain = [], [], [], [], [], [], []
    for n in tasks(config, s):
        v = data.get(n)
        ok = converged_view(v)
        p = dict(z=z, tau=v.tau, tau_requested=n.tau.value, converged=ok)
        d, zw = p_phi_f(v.result, name="hist", params=p)
        pf, pz = p_f(v.result, name="hist", params=p)
        dens.append(d)
        zero.append(zw)
        totals.append(pf)
        tzero.append(pz)
        shapes.append(dict(z=z, tau=v.tau, tau_over_tau_m=v.tau_frac, converged=ok, **p_f_shape(pf, n_sigma=s.n_sigma)))
        maps.append((n.tau.value, v.tau, d, zw, ok))
        if v.uncertain:
            uncertain.append(f"{v.describe()}: {v.uncertain}")
    density = pd.concat(dens, ignore_index=True)
    zeros = pd.concat(zero, ignore_index=True)
    prof = _profiles(s, int(config.n_phi_bins), density)
    cshape = _axis_shapes(prof, s.n_sigma)
    # the largest relative error over the visible part of the maps: bins whose
    # density is at least visible_fraction of the largest density of their angle bin
    vis = density.groupby(["tau", "label"])["density"].transform("max")
    shown = density[density["density"] >= s.visible_fraction * vis]
    what = [f"P_phi(f) at tau = {r.tau:.3g}, phi = {r.phi:.3f}, f = {r.f:.2f}" for r in shown.itertuples()]
    mre, mwhat = max_rel(shown["density"], shown["density_stderr"], what)
    notes = [f"The near-zero peak is the weight of forces below {config.zero_threshold:g} (mean force 1), "
             "drawn as the strip under each map; the total P(f) of panels (d, e) leaves it out "
             "(its weight is the table d_p_f_zero_weight).",
             f"{int(config.n_phi_bins)} angle bins of width pi/{int(config.n_phi_bins)}, centred on the "
             "major axis pi/4 (and the minor axis 3pi/4 for an even number of bins).",
             "P(f) shape (table d_p_f_shape): peaked when the highest bin exceeds the first one by more "
             f"than {s.n_sigma:g} standard errors, monotonic when no bin rises above its left neighbour by "
             f"more than {s.n_sigma:g} standard errors.",
             f"Largest relative error: over bins with at least {100 * s.visible_fraction:g} % of the largest "
             "density of their angle bin (the visible part of the maps)."]
    return FigureResult(
        tables={"b_density": density, "b_zero_weight": zeros, "c_profiles": prof,
                "d_p_f": pd.concat(totals, ignore_index=True),
                "d_p_f_zero_weight": pd.concat(tzero, ignore_index=True),
                "d_p_f_shape": pd.DataFrame(shapes), "c_shape": cshape},
        max_rel_error=mre, max_rel_error_what=mwhat, notes=notes, uncertain=uncertain,
        extra={"maps": maps[:len(s.b_taus)][:N_MAPS], "z": z, "N": int(config.N),
               "tau_c": s.c_tau, "zero_threshold": float(config.zero_threshold), "n_sigma": float(s.n_sigma)})


# ------------------------------------------------------------------ drawing

def draw_geometry(ax) -> None:
    """Panel (a): shear on a square element, the principal axes and a contact angle phi."""
    import numpy as np
    from matplotlib.patches import Arc, Circle, FancyArrowPatch, Rectangle

    ax.add_patch(Rectangle((-1, -1), 2, 2, fill=False, lw=1.2))
    # tractions of tau > 0 (forces positive in compression): compression along phi = pi/4
    for (x0, y0), (dx, dy) in (((1.15, 0.6), (0, -1.2)), ((-1.15, -0.6), (0, 1.2)),
                               ((0.6, 1.15), (-1.2, 0)), ((-0.6, -1.15), (1.2, 0))):
        ax.add_patch(FancyArrowPatch((x0, y0), (x0 + dx, y0 + dy), arrowstyle="-|>", mutation_scale=12,
                                     color="C3", lw=1.4))
    for phi, name, c, ha in ((np.pi / 4, "major\n" r"$\phi=\pi/4$", "C0", "left"),
                             (3 * np.pi / 4, "minor\n" r"$\phi=3\pi/4$", "C2", "right")):
        sx = np.sign(np.cos(phi))     # the diagonal of the element along phi
        ax.plot([-sx, sx], [-1.0, 1.0], ls="--", color=c, lw=1)
        ax.text(1.08 * sx, 1.08, name, color=c, fontsize=7, ha=ha, va="bottom")
    # two disks in contact at angle phi0 from the x axis, in the lower quarter of the element
    phi0, ri, rj = np.deg2rad(30), 0.2, 0.15
    ci = np.array([-0.3, -0.72])
    cj = ci + (ri + rj) * np.array([np.cos(phi0), np.sin(phi0)])
    for c, rad in ((ci, ri), (cj, rj)):
        ax.add_patch(Circle(c, rad, fc="0.88", ec="k", lw=0.8, zorder=3))
    ax.plot(*zip(ci, cj), "k-", lw=1.2, zorder=4)
    ax.plot([ci[0], ci[0] + 0.62], [ci[1], ci[1]], "k:", lw=0.8, zorder=4)
    ax.add_patch(Arc(ci, 0.75, 0.75, theta1=0, theta2=np.rad2deg(phi0), lw=0.9, zorder=4))
    ax.text(ci[0] + 0.42, ci[1] + 0.05, r"$\phi$", fontsize=9, zorder=5)
    ax.text(0.0, -1.55, r"$\sigma_{xx}=\sigma_{yy}=\frac{1}{2}$, $\sigma_{xy}=\frac{\tau}{2}$",
            ha="center", va="top", fontsize=8)
    ax.set_xlim(-1.6, 1.6)
    ax.set_ylim(-1.9, 1.6)
    ax.set_aspect("equal")
    ax.axis("off")


def _periodic_mesh(ax, values, f_edges, n_bins, **kw):
    """``values (n_f, n_bins)`` over the angle bins of :func:`analysis.angular.angle_bin_edges`,
    the bin straddling 0 = pi drawn at both ends; x limited to [0, pi]."""
    import numpy as np
    from analysis.angular import angle_bin_edges

    e = angle_bin_edges(n_bins)
    m = ax.pcolormesh(e, f_edges, values, shading="flat", **kw)
    if e[0] > 0:
        ax.pcolormesh(e[-2:] - np.pi, f_edges, values[:, -1:], shading="flat", **kw)
    ax.set_xlim(0, np.pi)
    return m


def _draw_maps(axes, res, n_bins):
    """Panel (b): one map per tau over its strip of the near-zero weight, and the two colour bars.

    Map panels beyond the result's maps are hidden."""
    import numpy as np
    from analysis.plotting import mark_principal_axes, pi_ticks

    maps = res.extra["maps"]
    vmax = max(float(np.nanmax(d["density"])) for _, _, d, _, _ in maps)
    zmax = max(0.02, max(float(zw["zero_weight"].max()) for _, _, _, zw, _ in maps))
    im = imz = None
    for k, (_, tau, d, zw, ok) in enumerate(maps):
        ax = axes[f"b{k + 1}"]
        fs = np.sort(d["f"].unique())
        M = (d.pivot_table(index="f", columns="label", values="density")
             .reindex(index=fs, columns=range(n_bins)).to_numpy())
        f_edges = np.r_[np.sort(d["f_lo"].unique()), float(d["f_hi"].max())]
        im = _periodic_mesh(ax, M, f_edges, n_bins, cmap="magma_r", vmin=0, vmax=vmax)
        mark_principal_axes(ax, text=k == 0, color="0.15")
        ax.set_title(rf"(b{k + 1}) $\tau = {tau:.3g}$" + ("" if ok else " (not converged)"), fontsize=9)
        pi_ticks(ax)
        if k == 0:
            ax.set_ylabel("$f$")
        axz = axes[f"b{k + 1}_zero"]
        Z = zw.set_index("label")["zero_weight"].reindex(range(n_bins)).to_numpy()[None, :]
        imz = _periodic_mesh(axz, Z, [0, 1], n_bins, cmap="Greys", vmin=0, vmax=zmax)
        axz.set_yticks([])
        axz.set_xticks([])
        if k == 0:
            axz.set_ylabel(rf"$f<10^{{{np.log10(res.extra['zero_threshold']):.0f}}}$", rotation=0,
                           ha="right", va="center", fontsize=8)
    for k in range(len(maps), N_MAPS):
        axes[f"b{k + 1}"].set_visible(False)
        axes[f"b{k + 1}_zero"].set_visible(False)
    cax, zax = axes["b_colorbar"], axes["b_zero_colorbar"]
    cax.figure.colorbar(im, cax=cax, label=r"$P_\phi(f)$")
    cb = zax.figure.colorbar(imz, cax=zax, orientation="vertical")
    cb.set_label("weight", fontsize=7)
    cb.ax.tick_params(labelsize=6)


def _draw_profiles(ax, res):
    import numpy as np
    from analysis.plotting import errorbar_converged, pi_label

    prof = res.tables["c_profiles"]
    zrow = res.tables["b_zero_weight"]
    for lab in sorted(prof["label"].unique(), key=lambda k: float(prof.loc[prof["label"] == k, "phi"].iloc[0])):
        d = prof[prof["label"] == lab].sort_values("f")
        phi = float(d["phi"].iloc[0])
        axis = {pi_label(np.pi / 4): " (major)", pi_label(3 * np.pi / 4): " (minor)"}.get(pi_label(phi), "")
        zwt = zrow[np.isclose(zrow["tau_requested"], res.extra["tau_c"]) & (zrow["label"] == lab)]
        zw = f", $f\\approx0$: {float(zwt['zero_weight'].iloc[0]):.3f}" if len(zwt) else ""
        errorbar_converged(ax, d["f"], d["density"], d["density_stderr"], d["converged"], fmt="-o", ms=2,
                           lw=1, capsize=1.5, label=rf"$\phi = {pi_label(phi)}${axis}{zw}")
    ax.set_xlabel("$f$")
    ax.set_ylabel(r"$P_\phi(f)$")
    ax.set_title(rf"(c) $\tau = {res.extra['tau_c']:g}$", fontsize=9)
    ax.legend(fontsize=6)


def _draw_total(ax_lin, ax_log, res):
    import numpy as np
    from analysis.plotting import plot_p_f

    tot = res.tables["d_p_f"]
    taus = sorted(tot["tau"].unique())
    for i, t in enumerate(taus):
        d = tot[np.isclose(tot["tau"], t)]
        ok = bool(d["converged"].iloc[0])
        lab = rf"$\tau = {t:.3g}$" + ("" if ok else " (not converged)")
        for ax, log in ((ax_lin, False), (ax_log, True)):
            if ok:
                plot_p_f(d, ax, log=log, label=lab, color=f"C{i}", lw=1.2)
            else:   # no honest error: dashed, no band
                ax.plot(d["f"], d["density"], "--", color=f"C{i}", lw=1, label=lab)
    ax_lin.set_xlabel("$f$")
    ax_lin.set_ylabel("$P(f)$")
    ax_lin.set_title("(d) total $P(f)$, all contacts", fontsize=9)
    ax_lin.legend(fontsize=6)
    ax_log.set_yscale("log")
    ax_log.set_xlabel("$f$")
    ax_log.set_ylabel("$P(f)$")
    ax_log.set_title("(e) total $P(f)$, log scale", fontsize=9)


def layout(fig) -> dict:
    """The panels on ``fig``: ``b1``..``b4`` (maps) over ``b1_zero``..``b4_zero`` (their near-zero
    strips) with ``b_colorbar`` and ``b_zero_colorbar`` at the right, then ``a``, ``c``, ``d``, ``e``."""
    gs = fig.add_gridspec(3, N_MAPS + 1, height_ratios=[4, 0.35, 3.6], width_ratios=[1] * N_MAPS + [0.07],
                          hspace=0.42, wspace=0.3)
    axes = {}
    for k in range(N_MAPS):
        axes[f"b{k + 1}"] = fig.add_subplot(gs[0, k])
        axes[f"b{k + 1}_zero"] = fig.add_subplot(gs[1, k])
    axes["b_colorbar"] = fig.add_subplot(gs[0, N_MAPS])
    axes["b_zero_colorbar"] = fig.add_subplot(gs[1, N_MAPS])
    for k, name in enumerate("acde"):
        axes[name] = fig.add_subplot(gs[2, k])
    return axes


def draw(result: FigureResult, axes: dict) -> None:
    """Draw Fig. 2 into the panels of :func:`layout`."""
    n_bins = int(result.tables["b_density"]["label"].max()) + 1
    _draw_maps(axes, result, n_bins)
    draw_geometry(axes["a"])
    axes["a"].set_title("(a) geometry", fontsize=9)
    _draw_profiles(axes["c"], result)
    _draw_total(axes["d"], axes["e"], result)
    axes["a"].figure.suptitle(rf"Angle-resolved force distributions $P_\phi(f)$: $z = {result.extra['z']:g}$, "
                              rf"$N = {result.extra['N']}$", fontsize=11)
