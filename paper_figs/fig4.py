r"""Fig. 4: size of the force space and yielding.

(a) L(tau) for every z with the ellipse fits ``(L/L_m)^2 + (tau/tau_m)^2 = 1``;
(b) the force space shrinking as tau -> tau_m: a real three-dimensional
slice of F (balanced repulsive networks with sigma_xx = sigma_yy = 1/2, tau
free) of one packing, through an interior point of F_0 and the LP vertex
that carries tau_m, cut by constant-tau planes into the polygons F_tau of
that slice (:class:`SliceTask`, :func:`yielding.force_space_slice`); (c) L_m against
``sqrt(N (z - 4))``; (d) tau_m (ellipse fit, and the exact LP value) against
``2 (z - 4)/z``; (e) z_eff(tau).  Points of an ensemble that did not
converge are drawn hollow without error bars; the legends give the reached
z of each packing (the target z is in the tables).

Snoeijer et al., PRL 96, 098001 (2006), doi:10.1103/PhysRevLett.96.098001.

Draws on: the ensembles at tau = f tau_m for every z and every f of
``config.tau_fractions`` with the ``zeff`` observable (L comes from the
always-on moments).  At tau = tau_m, F_tau is the optimal face of the yield
LP (:func:`yielding.force_space`): L there is that face's own size, sampled
when the face has dim > 0 and exactly 0 when it is a single network.  The
ellipse fits use the points below tau_m only.

Beyond the paper (one packing per z there): ``config.spread_packings`` extra
packings per z (:func:`packings`; their exact yield interval only, no
sampling) give the packing-to-packing spread of the exact tau_m.  Panel (d)
then also draws the mean over the main and the extra packings with the
packing standard deviation as error bar, the table ``tau_m_spread`` gives it
per z (:func:`analysis.tau_m_spread`), ``tau_m_spread_packings`` lists every
packing, and ``tau_m_spread_fit`` fits ``tau_m = a 2(z-4)/z`` over the
per-packing values with the packing spread of each z as their error
(:func:`analysis.tau_m_spread_fit`).

With ``config.sample_packings`` = K_s > 1 the sweep of panel (a) is sampled on
K_s packings per z (:meth:`~paper_figs.run.config.RunConfig.sample_seeds`: the
build's own and the first extra ones) and drawn as the packing mean at each
tau / tau_m (:func:`analysis.packing_mean`), with
the two-level error of the mean as error bar; ``a_L_of_tau`` and ``a_ellipse_fits``
hold every packing (column ``seed``), ``a_L_of_tau_mean`` and
``a_ellipse_fits_mean`` the means.  Panels (c, d, e) use the build's own
packing; ``config.single_packing`` draws (a) from it too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from .errors import ConfigError
from .report import max_rel
from .run.figure import FigureResult, FigureSettings
from .run.plan import Need, PackingBoundTask, PackingTask, Tau, on_packings, plan_spread_packings
from .sweeps import bar_note, spread_packings_table, sweep

NAME = "fig4"
TITLE = "L(tau) with ellipse fits, the shrinking force space, L_m and tau_m scalings, z_eff(tau)"
OBSERVABLES = frozenset({"zeff"})
FIGSIZE = (13, 8.2)

#: Constant-tau cuts of the slice of panel (b), from tau_0 to tau_m.
SLICE_CUTS = 9


@dataclass(frozen=True)
class Settings(FigureSettings):
    """What Fig. 4 chooses beyond the build's sweep.

    Attributes
    ----------
    slice_z : float
        Target z of the packing whose force space panel (b) slices (the
        z of Fig. 2); the middle z of the build when it is not built.
    slice_cuts : int
        Constant-tau cuts of the slice, from tau_0 to tau_m.
    chi2_dof_uncertain : float
        An ellipse fit with a larger chi2/dof is reported as uncertain.
    """

    PRESETS: ClassVar[dict] = {"quick": {}, "tiny": {}}
    slice_z: float = 5.0
    slice_cuts: int = SLICE_CUTS
    chi2_dof_uncertain: float = 3.0

    def __post_init__(self):
        if int(self.slice_cuts) < 2:
            raise ConfigError(f"fig4: slice_cuts must be >= 2, got {self.slice_cuts}")


def tasks(config, settings) -> list:
    """One ensemble per (z, tau fraction) on each of the ``config.sample_packings`` packings per
    z (:func:`paper_figs.run.plan.on_packings`), measuring z_eff (no histograms, no fbar)."""
    return on_packings(config, [Need(float(z), Tau.frac(f), OBSERVABLES) for z in config.z_values
                                for f in config.tau_fractions])


def packings(config, settings) -> list:
    """The extra packings of the tau_m spread: ``config.spread_packings`` per z (LP only).

    Returns
    -------
    list of PackingTask
        Empty when ``config.spread_packings == 0``.
    """
    return plan_spread_packings(config)


def slice_z(config, settings) -> float:
    """z of the packing whose force space panel (b) slices: ``settings.slice_z`` if built, else
    the middle z."""
    zs = [float(z) for z in config.z_values]
    return float(settings.slice_z) if float(settings.slice_z) in zs else zs[len(zs) // 2]


def own_tasks(config, settings, data) -> list:
    """One :class:`SliceTask` on the main packing at :func:`slice_z` (panel b)."""
    return [SliceTask(PackingTask.of(config, slice_z(config, settings)), int(settings.slice_cuts),
                      int(config.seed))]


@dataclass(frozen=True)
class SliceTask(PackingBoundTask):
    """Panel (b): a three-dimensional slice of the force space F of one packing.

    The slice is the affine 3-space through an interior point ``x_0`` of F_0
    (tau = 0, or the middle of the interval if 0 is outside it), the LP vertex
    ``v_m`` that carries tau_m, and two random unit directions ``d_1, d_2``
    along which force balance and the whole stress stay fixed:
    ``x(t, u, w) = x_0 + t (v_m - x_0) + u d_1 + w d_2``.  tau grows linearly
    with t from tau_0 to tau_m, and at fixed t the slice of F_tau is the
    polygon ``{(u, w) : x(t, u, w) >= 0}``, a convex polygon that shrinks to
    the single network ``v_m`` at t = 1 (``u, w`` in units of force, as L).
    """

    packing: PackingTask
    n_cuts: int = SLICE_CUTS
    seed: int = 0
    kind = "force_space_slice"

    def inputs(self) -> dict:
        return {"kind": self.kind, "packing": self.packing.inputs(), "n_cuts": int(self.n_cuts),
                "seed": int(self.seed)}

    def label(self) -> str:
        return f"force-space slice N={self.packing.N} z={self.packing.z:g}"

    def cost_hint(self) -> float:
        return 1.0

    def run(self, payload) -> dict:
        """The polygons of the slice (flat payload: vertices concatenated, ``offsets``)."""
        import time

        t0, c0 = time.perf_counter(), time.process_time()
        out = slice_payload(payload, self.n_cuts, rng=self.seed)
        out.update(cpu_time=time.process_time() - c0, wall_time=time.perf_counter() - t0)
        return out


def slice_payload(payload, n_cuts: int = SLICE_CUTS, *, rng=None) -> dict:
    """Panel (b)'s slice of a packing payload (:func:`yielding.force_space_slice`), flat.

    Parameters
    ----------
    payload : dict
        A packing payload (:func:`paper_figs.run.workers.run_packing_task`): its
        network, yield interval and the LP vertex at tau_m.
    n_cuts : int
    rng : seed or Generator
        Picks the two in-plane directions.

    Returns
    -------
    dict
        ``tau (n_cuts,)``, ``t (n_cuts,)``, ``offsets (n_cuts + 1,)``, ``u, w`` (vertices of
        cut k in ``offsets[k]:offsets[k+1]``; a cut at tau_m holds the single point (0, 0)),
        ``rms_radius (n_cuts,)`` (RMS distance of each polygon's area from its centroid),
        ``tau_0, tau_m, z, n_contacts, residual`` (largest |balance and stress| of the
        directions), ``available`` (0 when the LP gave no vertex at tau_m).
    """
    import numpy as np
    import yielding

    from .run.codecs import network_from_payload

    v_m = payload.get("f_at_tau_max")
    tau_min, tau_m = float(payload["tau_min"]), float(payload["tau_max"])
    base = dict(tau_m=tau_m, z=float(payload["z_reached"]), n_contacts=int(payload["n_contacts"]))
    if v_m is None or not (math.isfinite(tau_min) and math.isfinite(tau_m)) or tau_m <= tau_min:
        return dict(base, available=0, tau=np.zeros(0), t=np.zeros(0), offsets=np.zeros(1, int),
                    u=np.zeros(0), w=np.zeros(0), rms_radius=np.zeros(0), tau_0=float("nan"),
                    residual=float("nan"))
    sl = yielding.force_space_slice(network_from_payload(payload), (tau_min, tau_m), int(n_cuts),
                                    vertex=np.asarray(v_m, float), rng=rng)
    V = sl.vertices
    return dict(base, available=1, tau=np.array(sl.tau), t=np.array(sl.t), offsets=sl.offsets,
                u=V[:, 0], w=V[:, 1], rms_radius=np.array(sl.rms_radius), tau_0=sl.tau_0,
                residual=sl.residual)


def slice_table(p) -> "object":
    """One row per cut of panel (b): ``tau, tau_over_tau_m, n_vertices, rms_radius``."""
    import numpy as np
    import pandas as pd

    if not int(p["available"]):
        return pd.DataFrame()
    off = np.asarray(p["offsets"], int)
    return pd.DataFrame(dict(z=float(p["z"]), tau=np.asarray(p["tau"], float),
                             tau_over_tau_m=np.asarray(p["tau"], float) / float(p["tau_m"]),
                             n_vertices=np.diff(off), rms_radius=np.asarray(p["rms_radius"], float)))


def _packing_sweeps(config, data, nds) -> tuple:
    """Fig. 4(a) on every sampled packing: ``(size rows, ellipse rows, fits, uncertain)``.

    ``fits`` maps ``(z, seed)`` to the :class:`~analysis.ellipse.EllipseFit`;
    the rows carry ``seed``, ``main`` (the build's own packing) and
    ``tau_frac`` (tau / tau_m rounded, the column the packing mean groups by).
    """
    sizes, rows, fits, uncertain = [], [], {}, []
    for seed in config.sample_seeds():
        for z in config.z_values:
            pk = data.packing(z, seed)
            table, fit, views = sweep(config, data, z, nds, seed)
            main = seed == int(config.seed)
            table["main"] = main
            table["tau_frac"] = table["tau_over_tau_m"].round(6)
            sizes.append(table)
            fits[(float(z), seed)] = fit
            rows.append(fit.table(params=dict(N=config.N, N_particles=int(pk["n_particles"]),
                                              z=float(pk["z_reached"]), z_target=float(z), seed=seed,
                                              main=main)))
            uncertain += [f"{v.describe(config.seed)}: {v.uncertain}" for v in views if v.uncertain]
            if pk["yield_status"] != "OPTIMAL":
                uncertain.append(f"z = {z:g}, packing seed {seed}: tau_m LP status {pk['yield_status']}")
    return sizes, rows, fits, uncertain


def _zeff_tables(config, data, nds):
    """z_eff(tau) of the build's own packing of every z, each row marked ``converged``."""
    import pandas as pd
    from analysis.tau_sweep import z_eff_table

    zeffs = []
    for z in config.z_values:
        pk = data.packing(z)
        views = sweep(config, data, z, nds)[2]
        ze = z_eff_table([(v.tau, v.result) for v in views], data.network(z),
                         params=dict(z_target=float(z), z_reached=float(pk["z_reached"])))
        ok = {round(v.tau, 12): _view_ok(v) for v in views}
        ze["converged"] = [ok.get(round(t, 12), True) for t in ze["tau"]]
        zeffs.append(ze)
    return pd.concat(zeffs, ignore_index=True)


def _mean_tables(size, ell) -> tuple:
    """The packing means of panel (a) (:func:`analysis.packing_mean`).

    ``L`` and ``tau`` per ``(z, tau_frac)`` over the sampled packings (at a
    fixed tau / tau_m of each packing; tau exact, so its ``sd`` is the packing
    spread of the x position); ``L_m`` and ``tau_m_fit`` per ``z_target``, the
    per-packing fits with their Birge-scaled errors as sampling errors (the
    unscaled ones for a fit without degrees of freedom, where the Birge factor
    is undefined).
    """
    from analysis.packing_average import packing_mean

    L_mean = packing_mean(size, ["L", "tau"], by=("z", "tau_frac"), ok="ok", stderr={"tau": None})
    fits = ell.assign(**{f"{q}_stderr_used": ell[f"{q}_stderr_scaled"].fillna(ell[f"{q}_stderr"])
                         for q in ("L_m", "tau_m_fit")})
    fit_mean = packing_mean(fits, ["L_m", "tau_m_fit"], by=("z_target",),
                            stderr={"L_m": "L_m_stderr_used", "tau_m_fit": "tau_m_fit_stderr_used"})
    return L_mean, fit_mean


def compute(config, settings, data) -> FigureResult:
    import numpy as np
    import pandas as pd
    from analysis.coordination import DEFAULT_THRESHOLD
    from analysis.paper_scalings import fit_scalings, scaling_table, tau_m_spread, tau_m_spread_fit

    nds = tasks(config, settings)
    sizes, rows, fits_all, uncertain = _packing_sweeps(config, data, nds)
    fits = {z: f for (z, seed), f in fits_all.items() if seed == int(config.seed)}
    zeff = _zeff_tables(config, data, nds)
    size = pd.concat(sizes, ignore_index=True)
    size["ok"] = size["exact"].astype(bool) | (size["converged"].fillna(False).astype(bool)
                                               & np.isfinite(size["L_stderr"].astype(float)))
    ell = pd.concat(rows, ignore_index=True)
    L_mean, fit_mean = _mean_tables(size, ell)
    size["K_s"] = ell["K_s"] = int(config.sample_packings)
    scal = scaling_table(ell[ell["main"]].drop(columns=["seed", "main", "K_s"]).reset_index(drop=True))
    laws = fit_scalings(scal)
    tables_over = _scaling_over_packings(ell) if int(config.sample_packings) > 1 else {}
    zref = zeff[np.isclose(zeff["threshold"], DEFAULT_THRESHOLD)].reset_index(drop=True)
    sampled = size[~size["exact"].astype(bool)]
    what = [f"L at z = {r.z:g}, tau = {r.tau:.3g}, packing seed {r.seed}" for r in sampled.itertuples()]
    mre, mwhat = max_rel(sampled["L"], sampled["L_stderr"], what)
    for r in ell.itertuples():
        if r.chi2_dof > settings.chi2_dof_uncertain:
            who = "" if r.main else f", packing seed {r.seed}"
            uncertain.append(f"ellipse fit at z = {r.z_target:g}{who}: chi2/dof = {r.chi2_dof:.3g} "
                             "(the ellipse law is only approximate here; use the scaled errors)")
    tables_spread = {}
    if int(config.spread_packings) > 0:
        per, problems = spread_packings_table(config, data)
        uncertain.extend(problems)
        summ = tau_m_spread(per)
        tables_spread = {"tau_m_spread": summ, "tau_m_spread_fit": tau_m_spread_fit(per, summ),
                         "tau_m_spread_packings": per}
    slice_p = data.own_result(own_tasks(config, settings, data)[0])
    tables_slice = {"b_slice": slice_table(slice_p)} if int(slice_p["available"]) else {}
    if not tables_slice:
        uncertain.append(f"panel (b): no LP vertex at tau_m for z = {slice_z(config, settings):g}: "
                         "no slice drawn")
    notes = _notes(config, settings, bool(tables_spread))
    if tables_over:
        notes.append(f"cd_scaling_mean: per z the mean over the K_s = {int(config.sample_packings)} sampled "
                     "packings of L_m / sqrt(N'(z-4)) (each packing's own non-rattler N' and z) with its "
                     "two-level error; cd_scaling_mean_fit: one A over z from those means, the claim of the "
                     "report's table.")
    return FigureResult(
        tables={"a_L_of_tau": size, "a_L_of_tau_mean": L_mean, "a_ellipse_fits": ell,
                "a_ellipse_fits_mean": fit_mean, **tables_slice, "cd_scaling": scal,
                "cd_scaling_fits": laws, **tables_over, "e_z_eff": zref, "e_z_eff_all_thresholds": zeff, **tables_spread},
        max_rel_error=mre, max_rel_error_what=mwhat, notes=notes, uncertain=uncertain,
        extra={"fits": fits, "slice": slice_p, "N": int(config.N), "K": int(config.sample_packings),
               "single_packing": bool(config.single_packing) or int(config.sample_packings) == 1})


def _scaling_over_packings(ell) -> dict:
    """``cd_scaling_mean``: per z the packing mean of ``L_m / sqrt(N'(z-4))`` (each packing's own
    N' and z, its Birge-scaled fit error as sampling error) with its two-level error, and
    ``cd_scaling_mean_fit``: one A over z from those means (:func:`analysis.fit_proportional`),
    with the chi2 that says whether one A describes every z."""
    import numpy as np
    import pandas as pd
    from analysis.errors import FitError
    from analysis.packing_average import packing_mean
    from analysis.paper_scalings import fit_proportional, scaling_table

    per = scaling_table(ell.drop(columns=["main", "K_s"], errors="ignore"))
    se = per["L_m_stderr_scaled"].fillna(per["L_m_stderr"]) / per["L_m_pred"]
    per = per.assign(L_m_ratio_stderr=se)
    m = packing_mean(per, "L_m_ratio", by=("z_target",))
    use = m[np.isfinite(m["mean_error"]) & (m["mean_error"] > 0)]
    try:
        f = fit_proportional(np.ones(len(use)), use["mean"], use["mean_error"],
                             what="L_m / sqrt(N(z-4)) over packing means")
        fit = pd.DataFrame([dict(law="L_m = A sqrt(N(z-4))", K_min=int(use["K"].min()), **f)])
    except FitError:
        fit = pd.DataFrame()
    return {"cd_scaling_mean": m, "cd_scaling_mean_fit": fit}


def _notes(config, settings, spread: bool) -> list:
    """The report's remarks under Fig. 4."""
    from analysis.coordination import DEFAULT_THRESHOLD

    notes = ["Panel (b): a real three-dimensional slice of the force space F of the packing at "
             f"z = {slice_z(config, settings):g} (through an interior point of F at tau = 0 and the LP vertex "
             "that carries tau_m, and two random directions along which balance and stress stay "
             "fixed), cut at constant tau; b_slice gives the RMS radius of each cut, which falls to "
             "0 at tau_m as L does.",
             "At tau = tau_m, F_tau is the optimal face of the yield LP: L there (endpoint = yes) is "
             "the face's own size, sampled when the face has dim > 0 and 0 exactly when it is a "
             "single network (exact = yes). The ellipse fits use the points below tau_m only and "
             "are compared with the LP tau_m.",
             f"z_eff (panel e, the paper's definition): 2 (contacts with f >= {DEFAULT_THRESHOLD:g} "
             "x the mean force) / (all non-rattler particles), averaged over the ensemble; the "
             "sensitivity table gives it at other thresholds.",
             "Panels (c, d) draw the Birge-scaled errors of L_m and tau_m^fit "
             "(L_m_stderr_scaled, tau_m_fit_stderr_scaled: the fit's error times "
             "sqrt(max(1, chi2/dof))); the unscaled ones are in the table too. They are the fits of "
             "the build's own packing of each z (cd_scaling); a_ellipse_fits holds the fit of every "
             "sampled packing and a_ellipse_fits_mean their packing mean.",
             _panel_a_note(config)]
    if spread:
        notes.append(
            f"Beyond the paper: tau_m_spread combines the exact (LP) tau_m of the main packing and "
            f"{int(config.spread_packings)} extra packing(s) per z (same N, z, potential; other seeds; "
            "never sampled). sd: packing standard deviation (ddof = 1); sem = sd / sqrt(n_packings); "
            "tau_m_ratio = tau_m / (2(z-4)/z) with each packing's own z; z_vertex = 2 (contacts "
            "with f > 1e-6) / (all non-rattler particles) at the LP vertex that carries tau_m (the "
            "particles left without force-carrying contacts counted); frac_zero_in_interval: the share of "
            "packings whose [tau_min, tau_m] contains tau = 0. Panel (d) draws the mean with the sd "
            "as error bar, and the fit with its Birge-scaled error A_stderr_scaled. tau_m_spread_fit "
            "fits every packing's tau_m with its z's sd as error; cd_scaling_fits fits the main "
            "packing of each z only.")
    return notes


def _panel_a_note(config) -> str:
    """Which L(tau) panel (a) draws and what its error bars hold."""
    K = int(config.sample_packings)
    if K > 1 and config.single_packing:
        return (f"Panel (a) draws the build's own packing of each z (--single-packing); its error bars are "
                f"that packing's sampling errors. a_L_of_tau has every one of the K_s = {K} sampled packings "
                "per z (column seed) and a_L_of_tau_mean their mean at each tau / tau_m (tau_frac).")
    txt = bar_note(K, "Panel (a), L(tau)")
    if K > 1:
        txt += (" Each point is at a fixed tau / tau_m of each packing (tau_frac): x is the packing mean of "
                "tau with its sd as horizontal bar; the curve is the ellipse with the packing means of the "
                "fitted L_m and tau_m (a_ellipse_fits_mean). a_L_of_tau has every packing (column seed).")
    return txt


def _view_ok(v) -> bool:
    from .fig2 import converged_view

    return converged_view(v)


def _scaled(scal, name: str):
    """Birge-scaled standard error column ``<name>_stderr_scaled`` (unscaled if absent)."""
    col = f"{name}_stderr_scaled"
    return scal[col] if col in scal else scal[f"{name}_stderr"]


def _draw_L(ax, res, col):
    if res.extra.get("single_packing", True):
        _draw_L_single(ax, res, col)
    else:
        _draw_L_mean(ax, res, col)
    ax.set_xlabel(r"$\tau$")
    ax.set_ylabel(r"$L$")
    K = int(res.extra.get("K", 1))
    what = "" if res.extra.get("single_packing", True) else rf"; mean of {K} packings (two-level error)"
    ax.set_title(r"(a) size of $\mathbf{F}_\tau$; curves: $(L/L_m)^2 + (\tau/\tau_m)^2 = 1$" + what,
                 fontsize=9)
    ax.legend(fontsize=7)


def _draw_L_single(ax, res, col):
    """Panel (a) from the build's own packing of each z, with its sampling errors."""
    import numpy as np
    from analysis.ellipse import ellipse_L
    from analysis.plotting import errorbar_converged

    size = res.tables["a_L_of_tau"]
    if "main" in size:
        size = size[size["main"].astype(bool)]
    for z in sorted(size["z"].unique()):
        d = size[size["z"] == z]
        errorbar_converged(ax, d["tau"], d["L"], d["L_stderr"], d["ok"], fmt="o", ms=4, color=col[z],
                           capsize=2, label=f"$z = {d['z_reached'].iloc[0]:.2f}$")
        f = res.extra["fits"][z]
        t = np.linspace(0, f.tau_m, 200)
        ax.plot(t, ellipse_L(t, f.L_m, f.tau_m), "-", color=col[z], lw=1)


def _draw_L_mean(ax, res, col):
    """Panel (a) as packing means: L +- sem at the mean tau +- sd of each tau / tau_m; the ellipse of
    the mean fitted L_m and tau_m."""
    import numpy as np
    from analysis.ellipse import ellipse_L
    from analysis.packing_average import mean_rows
    from analysis.plotting import errorbar_converged

    m = res.tables["a_L_of_tau_mean"]
    L, tau = mean_rows(m, "L"), mean_rows(m, "tau")
    fm = res.tables["a_ellipse_fits_mean"]
    Lm, tm = mean_rows(fm, "L_m").set_index("z_target"), mean_rows(fm, "tau_m_fit").set_index("z_target")
    zr = res.tables["a_L_of_tau"].groupby("z")["z_reached"].mean()
    for z in sorted(L["z"].unique()):
        sel = (L["z"] == z).to_numpy()
        x, xe = tau.loc[sel, "mean"].to_numpy(float), tau.loc[sel, "sd"].to_numpy(float)
        y = L.loc[sel, "mean"].to_numpy(float)
        # the horizontal bars (packing sd of tau) apart: the vertical ones follow convergence
        ax.errorbar(x, y, xerr=np.nan_to_num(xe), fmt="none", color=col[z], lw=0.8, capsize=0)
        errorbar_converged(ax, x, y, L.loc[sel, "mean_error"], L.loc[sel, "converged"], fmt="o", ms=4, color=col[z],
                           capsize=2, label=rf"$z = {zr[z]:.2f}$ (mean of {int(L.loc[sel, 'K'].max())})")
        a, b = float(Lm.loc[z, "mean"]), float(tm.loc[z, "mean"])
        if np.isfinite(a) and np.isfinite(b) and b > 0:
            t = np.linspace(0, b, 200)
            ax.plot(t, ellipse_L(t, a, b), "-", color=col[z], lw=1)


def draw_slice(ax, p) -> None:
    """Panel (b): the cuts of the slice as stacked polygons, tau upwards (a 3D axes)."""
    import matplotlib
    import numpy as np
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    off = np.asarray(p["offsets"], int)
    u, w, tau = (np.asarray(p[k], float) for k in ("u", "w", "tau"))
    tm = float(p["tau_m"])
    for k in range(len(tau)):
        uu, ww = u[off[k]:off[k + 1]], w[off[k]:off[k + 1]]
        c = matplotlib.colormaps["viridis"](tau[k] / tm if tm > 0 else 0.0)
        if len(uu) >= 3:
            verts = [list(zip(uu, ww, np.full(len(uu), tau[k])))]
            ax.add_collection3d(Poly3DCollection(verts, facecolor=c, edgecolor="k", lw=0.4, alpha=0.55))
        else:
            ax.scatter(uu, ww, tau[k], color="k", s=12, depthshade=False)
    r = float(np.max(np.abs(np.r_[u, w]))) if u.size else 1.0
    ax.set_xlim(-r, r)
    ax.set_ylim(-r, r)
    ax.set_zlim(float(tau.min()), tm)
    ax.set_xlabel("$u$", fontsize=8, labelpad=-6)
    ax.set_ylabel("$w$", fontsize=8, labelpad=-6)
    ax.set_zlabel(r"$\tau$", fontsize=8, labelpad=-4)
    ax.tick_params(labelsize=6, pad=-2)
    ax.view_init(elev=18, azim=-60)


def _draw_Lm(ax, scal):
    import numpy as np

    x = scal["L_m_pred"]
    ax.errorbar(x, scal["L_m"], yerr=_scaled(scal, "L_m"), fmt="o", mfc="none", color="k", capsize=2,
                label=r"$L_m$ (ellipse fit)")
    xx = np.linspace(0, 1.05 * float(np.max(x)), 10)
    ax.plot(xx, xx, "-", color="C3", label=r"$\sqrt{N(z-z_c)}$")
    ax.set_xlabel(r"$\sqrt{N(z-z_c)}$ ($N$: non-rattlers)")
    ax.set_ylabel(r"$L_m$")
    ax.set_title(r"(c) $L_m \approx \sqrt{N(z-z_c)}$", fontsize=9)
    ax.legend(fontsize=7)


def _draw_taum(ax, res, scal):
    import numpy as np

    x = scal["tau_m_pred"]
    sp = res.tables.get("tau_m_spread")
    spread = sp is not None and len(sp) > 0
    ax.errorbar(x, scal["tau_m_fit"], yerr=_scaled(scal, "tau_m_fit"), fmt="o", mfc="none", color="k",
                capsize=2, label=r"$\tau_m$ (ellipse fit)")
    ax.plot(x, scal["tau_m_exact"], "x", color="C0",
            label=r"$\tau_m$ (exact LP), main packing" if spread else r"$\tau_m$ (exact LP)")
    xx = np.linspace(0, 1.05 * float(np.max(x)), 10)
    ax.plot(xx, xx, "-", color="C3", label=r"$2(z-z_c)/z$")
    if spread:
        ns = sorted(set(int(n) for n in sp["n_packings"]))
        n_lab = str(ns[0]) if len(ns) == 1 else f"{ns[0]}-{ns[-1]}"
        # x: the mean of each packing's own 2(z-4)/z (its z scatters a little too)
        ax.errorbar(sp["tau_m_pred_mean"], sp["tau_m_mean"], yerr=sp["tau_m_sd"], xerr=sp["tau_m_pred_sd"],
                    fmt="s", ms=4, color="C2", capsize=3, zorder=3,
                    label=rf"$\tau_m$ (exact LP), mean of {n_lab} packings $\pm$ sd")
        fit = res.tables["tau_m_spread_fit"].iloc[0]
        ax.plot(xx, fit["A"] * xx, "--", color="C2", lw=1,
                label=rf"fit $a\,2(z-z_c)/z$: $a = {fit['A']:.3f} \pm {fit['A_stderr_scaled']:.3f}$")
        fit_top = scal["tau_m_fit"] + np.nan_to_num(_scaled(scal, "tau_m_fit"), posinf=0.0)
        top = max(float(np.max(xx)), float(np.nanmax(sp["tau_m_mean"] + sp["tau_m_sd"])),
                  float(np.nanmax(fit_top)))
        ax.set_ylim(-0.03 * top, 1.12 * top)
    ax.set_title(r"(d) $\tau_m \approx 2(z-z_c)/z$", fontsize=9)
    ax.legend(fontsize=6, loc="upper left")
    ax.set_xlabel(r"$2(z-z_c)/z$")
    ax.set_ylabel(r"$\tau_m$")


def _draw_zeff(ax, zeff, col_of):
    from analysis.plotting import errorbar_converged

    for z in sorted(zeff["z_target"].unique()):
        d = zeff[zeff["z_target"] == z].sort_values("tau")
        zr = float(d["z_reached"].iloc[0])
        ax.plot(d["tau"], d["z_eff"], "-", color=col_of(z), lw=0.8)
        errorbar_converged(ax, d["tau"], d["z_eff"], d["z_eff_stderr"], d["converged"], fmt="o", ms=3,
                           color=col_of(z), capsize=2, label=f"$z = {zr:.2f}$")
    ax.axhline(4.0, color="gray", ls=":", lw=1)
    ax.set_xlabel(r"$\tau$")
    ax.set_ylabel(r"$z_{\mathrm{eff}}$")
    thr = f"{zeff['threshold'].iloc[0]:g}" if len(zeff) else ""
    ax.set_title(rf"(e) $z_{{\mathrm{{eff}}}}$ drops to $z_c = 4$ at $\tau_m$ "
                 rf"($f < {thr}\,\langle f\rangle$ broken)", fontsize=9)
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + 0.45 * (hi - lo))       # room for the legend above the curves
    ax.legend(fontsize=6, loc="upper center", ncol=3)


def layout(fig) -> dict:
    """The panels on ``fig``: ``"a"`` (L(tau), two columns wide), ``"b"`` (the slice, 3D),
    ``"c"`` (L_m), ``"d"`` (tau_m), ``"e"`` (z_eff)."""
    gs = fig.add_gridspec(2, 3, hspace=0.32, wspace=0.28)
    return {"a": fig.add_subplot(gs[0, 0:2]), "b": fig.add_subplot(gs[0, 2], projection="3d"),
            "c": fig.add_subplot(gs[1, 0]), "d": fig.add_subplot(gs[1, 1]), "e": fig.add_subplot(gs[1, 2])}


def draw(result: FigureResult, axes: dict) -> None:
    """Draw Fig. 4 into the panels of :func:`layout`."""
    import matplotlib

    size = result.tables["a_L_of_tau"]
    size = size[size["main"].astype(bool)] if "main" in size else size
    cmap = matplotlib.colormaps["viridis"]
    zs = sorted(size["z"].unique())
    col = {z: cmap(i / max(1, len(zs) - 1)) for i, z in enumerate(zs)}
    _draw_L(axes["a"], result, col)
    ax = axes["b"]
    p = result.extra.get("slice")
    if p is not None and int(p["available"]):
        draw_slice(ax, p)
        ax.set_title(rf"(b) slices of $\mathbf{{F}}_\tau$ shrinking as $\tau \to \tau_m$"
                     "\n" rf"($z = {float(p['z']):.2f}$, 3D slice of $\mathbf{{F}}$)", fontsize=9)
    else:
        ax.set_title("(b) no LP vertex at the yield stress: no slice", fontsize=9)
    scal = result.tables["cd_scaling"]
    _draw_Lm(axes["c"], scal)
    _draw_taum(axes["d"], result, scal)
    _draw_zeff(axes["e"], result.tables["e_z_eff"], lambda z: col.get(z, "k"))
    ax.figure.suptitle(rf"Size of the force space and yielding, $N = {result.extra['N']}$", fontsize=11)
