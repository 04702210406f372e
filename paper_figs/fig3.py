r"""Fig. 3: mean force per contact direction, fbar(phi), its Fourier coefficients and b_2(tau).

(a) fbar(phi) at z = 5 and (b) at z = 6 for several tau, each with the fit
``1 + 2 tau sin 2phi - b_2 cos 4phi`` (one free parameter b_2); (b) also the
limit curve ``1 + 4/3 sin 2phi - 1/3 cos 4phi`` of the second-order bound
(derived in :func:`analysis.angular.limit_curve`, not typed in here) and,
dotted, the optimum without the condition that fbar be smallest on the
minor axis (tau = 1/sqrt 2 at b_2 = 1/2).  (c, d) b_2(tau) at z = 5 and 6.
(e, f) The coefficients of the free fit
``fbar = a_0 + a_1 sin 2phi + b_1 cos 2phi + a_2 sin 4phi - b_2 cos 4phi``
over the contacts: the paper's ``a_0 = 1``, ``a_1 = 2 tau`` (drawn as
``a_1 / 2 tau``), ``b_1 = 0`` and b_2 against tau.

The points of (a, b) are the angle-bin means of the ``LabelMean`` observable
with the sampler's batch-means errors (bins centred on the principal axes);
the plotted curves are the weighted fits to those bins (``method="bins"``;
errors scaled by sqrt(chi2/dof) when it exceeds 1).  The per-contact
regression (``method="contacts"``, whose sandwich error holds the
contact-to-contact scatter) gives b_2 in (c, d) too and every coefficient of
(e, f).  An ensemble that did not converge is drawn hollow without error
bars, and its errors in the tables are infinite.

With ``config.sample_packings`` = K_s > 1, (a-d) are the means over K_s
packings per z at each requested tau (:func:`analysis.packing_mean`), with the sem
over packings as error bar (``ab_fbar_mean``, ``cd_b2_mean``; the
per-packing tables carry ``seed``); (e, f) are the build's own packing, and
``config.single_packing`` draws (a-d) from it too.

Snoeijer et al., PRL 96, 098001 (2006), doi:10.1103/PhysRevLett.96.098001.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from .errors import ConfigError
from .fig2 import converged_view
from .report import max_rel
from .run.figure import FigureResult, FigureSettings
from .run.plan import Need, Tau, on_packings

NAME = "fig3"
TITLE = "fbar(phi) at z = 5 and 6 with the b_2 fits; Fourier coefficients and b_2 against tau"
OBSERVABLES = frozenset({"fbar"})
#: columns of panels, one per z (the paper's z = 5 and 6)
N_COLUMNS = 2
FIGSIZE = (4.8 * N_COLUMNS, 10.5)
#: panel letters, along the rows
LETTERS = "abcdef"


@dataclass(frozen=True)
class Settings(FigureSettings):
    """What Fig. 3 samples.

    Attributes
    ----------
    z, tau : tuple of float
        The state points, paired: entry k is the ensemble at ``z[k]`` and the
        absolute ``tau[k]`` (capped below each packing's tau_m by the build).
        The columns of the figure are the distinct z in their order, at most
        ``N_COLUMNS``.
    chi2_dof_uncertain : float
        A b_2 fit with a larger chi2/dof is reported as uncertain.
    """

    PRESETS: ClassVar[dict] = {
        "quick": {"z": (5.0, 5.0, 5.0, 6.0, 6.0, 6.0), "tau": (0.0, 0.2, 0.3, 0.0, 0.3, 0.6)},
        "tiny": {"z": (5.0, 5.0, 6.0, 6.0), "tau": (0.0, 0.2, 0.0, 0.3)}}
    z: tuple[float, ...] = (5.0, 5.0, 5.0, 5.0, 6.0, 6.0, 6.0, 6.0, 6.0)
    tau: tuple[float, ...] = (0.0, 0.1, 0.2, 0.3, 0.0, 0.2, 0.4, 0.5, 0.6)
    chi2_dof_uncertain: float = 3.0

    def __post_init__(self):
        if len(self.z) != len(self.tau) or not self.z:
            raise ConfigError(f"fig3: z and tau pair up and must not be empty, got {len(self.z)} z and "
                              f"{len(self.tau)} tau")
        if len(self.columns()) > N_COLUMNS:
            raise ConfigError(f"fig3: at most {N_COLUMNS} distinct z (one column of panels each), got "
                              f"{list(self.columns())}")

    def columns(self) -> tuple:
        """The distinct z, in their order: one column of panels each."""
        return tuple(dict.fromkeys(float(z) for z in self.z))


def tasks(config, settings) -> list:
    """fbar at the absolute tau of each z, on each of the ``config.sample_packings`` packings per z."""
    return on_packings(config, [Need(float(z), Tau.abs(float(t)), OBSERVABLES)
                                for zc in settings.columns()
                                for z, t in zip(settings.z, settings.tau) if float(z) == zc])


def _no_errors_unless(df, ok: bool):
    """Every ``*_stderr*`` column infinite when the run did not converge (no honest error);
    ``converged`` appended as the last column."""
    if not ok:
        for c in [c for c in df.columns if "_stderr" in c]:
            df[c] = float("inf")
        for c in [c for c in df.columns if c.endswith("_pull")]:
            df[c] = float("nan")
    df["converged"] = ok
    return df


def fourier_row(result, net, tau: float, params: dict):
    """The free Fourier fit (kmax = 2, per contact) in the paper's terms: one row with ``a0,
    a1_over_2tau`` (tau > 0), ``b1``, ``b2`` (paper sign: minus the cos 4phi coefficient),
    ``a2``, each with ``_stderr`` (sandwich), and the pulls of ``a0 - 1, a1 - 2 tau, b1``.

    Beside them the stress identity (:func:`analysis.stress_fourier_identity`): the largest
    ``|residual|`` of the length-weighted moments ``(a0_w, a1_w, b1_w) = (1, 2 tau, 0)``
    (``identity_residual``, a check: rounding and the sampler's equality residual only), and the
    two exact parts of each plain coefficient's deviation, ``<c>_fabric`` and ``<c>_corr`` (the
    force-length correlation), ``a1 - 2 tau = a1_fabric - a1_corr``; for tau > 0 also
    ``a1_fabric_over_2tau`` and ``a1_corr_over_2tau``."""
    import pandas as pd
    from analysis.angular import fourier_coefficients, stress_fourier_identity

    f = fourier_coefficients(result, net, kmax=2, tau=tau, method="contacts").iloc[0]
    ident = stress_fourier_identity(result, net, tau=tau, kmax=2).iloc[0]
    row = dict(params)
    row.update(a0=f["a0"], a0_stderr=f["a0_stderr"],
               a1_over_2tau=f["a1"] / (2 * tau) if tau > 0 else float("nan"),
               a1_over_2tau_stderr=f["a1_stderr"] / (2 * tau) if tau > 0 else float("nan"),
               a1=f["a1"], a1_stderr=f["a1_stderr"], b1=f["b1"], b1_stderr=f["b1_stderr"],
               b2=-f["b2"], b2_stderr=f["b2_stderr"], a2=f["a2"], a2_stderr=f["a2_stderr"],
               a0_pull=f["da0_pull"], a1_pull=f["da1_pull"], b1_pull=f["db1_pull"],
               n_contacts=int(f["n_contacts"]))
    row["identity_residual"] = max(abs(float(ident[f"{c}_w_residual"])) for c in ("a0", "a1", "b1"))
    for c in ("a0", "a1", "b1"):
        row[f"{c}_fabric"], row[f"{c}_corr"] = float(ident[f"{c}_fabric"]), float(ident[f"{c}_corr"])
    for part in ("fabric", "corr"):
        row[f"a1_{part}_over_2tau"] = row[f"a1_{part}"] / (2 * tau) if tau > 0 else float("nan")
    return pd.DataFrame([row])


def _per_packing(config, settings, data) -> tuple:
    """``(fbar rows, b_2 rows, Fourier rows, uncertain)`` of every sampled packing.

    Each row carries ``z_target, seed, tau_target`` (the requested tau, which a
    packing may cap below its own tau_m) besides the reached z and tau.
    """
    import pandas as pd
    from analysis.angular import fbar_binned, fit_b2

    fb, b2, four, uncertain = [], [], [], []
    seen = set()
    for n in tasks(config, settings):
        v = data.get(n)
        if v.task.key in seen:  # two requested tau capped to the same value
            continue
        seen.add(v.task.key)
        seed = n.packing_seed(config)
        net = data.network(n.z, seed)
        r, ok = v.result, converged_view(v)
        p = dict(z_target=float(n.z), seed=seed, tau_target=float(n.tau.value), z=float(net.z), tau=v.tau,
                 tau_over_tau_m=v.tau_frac)
        fb.append(_no_errors_unless(fbar_binned(r, net, name="fbar", params=p), ok))
        row = fit_b2(r, net, v.tau, method="bins", name="fbar",
                     params=dict(z_target=float(n.z), seed=seed, tau_target=float(n.tau.value)))
        cont = fit_b2(r, net, v.tau, method="contacts", params=dict(z_target=float(n.z)))
        row["b2_contacts"] = float(cont["b2"].iloc[0])
        row["b2_contacts_stderr"] = float(cont["b2_stderr"].iloc[0])
        b2.append(_no_errors_unless(row, ok))
        four.append(_no_errors_unless(fourier_row(r, net, v.tau, p), ok))
        if v.uncertain:
            uncertain.append(f"{v.describe(config.seed)}: {v.uncertain}")
    cat = lambda x: pd.concat(x, ignore_index=True)  # noqa: E731
    return cat(fb), cat(b2), cat(four), uncertain


def _mean_tables(fbar, b2t) -> tuple:
    """The packing means of panels (a-d) (:func:`analysis.packing_mean`): ``fbar`` per
    ``(z_target, tau_target, phi)`` (phi: the bin centre); ``b2`` (the fit to the bins, its
    Birge-scaled error as sampling error), ``b2_contacts`` and ``tau`` per ``(z_target, tau_target)``."""
    from analysis.packing_average import packing_mean

    fbar_mean = packing_mean(fbar, "fbar", by=("z_target", "tau_target", "phi"), ok="converged")
    se = "b2_stderr_scaled" if "b2_stderr_scaled" in b2t else "b2_stderr"
    b2_mean = packing_mean(b2t, ["b2", "b2_contacts", "tau"], by=("z_target", "tau_target"), ok="converged",
                           stderr={"b2": se, "tau": None})
    return fbar_mean, b2_mean


def compute(config, settings, data) -> FigureResult:
    fbar, b2t, four, uncertain = _per_packing(config, settings, data)
    fbar_mean, b2_mean = _mean_tables(fbar, b2t)
    K = int(config.sample_packings)
    fbar["K_s"] = b2t["K_s"] = four["K_s"] = K
    for r in b2t.itertuples():
        if r.converged and r.dof > 0 and r.chi2 / r.dof > settings.chi2_dof_uncertain:
            who = "" if r.seed == config.seed else f", packing seed {r.seed}"
            uncertain.append(f"b_2 fit at z = {r.z_target:g}, tau = {r.tau:.3g}{who}: chi2/dof = "
                             f"{r.chi2 / r.dof:.3g} (one harmonic does not describe fbar; errors scaled)")
    single = bool(config.single_packing) or K == 1
    if single:
        main = fbar[fbar["seed"] == config.seed]
        what = [f"fbar at z = {r.z_target:g}, tau = {r.tau:.3g}, phi = {r.phi:.3f}" for r in main.itertuples()]
        mre, mwhat = max_rel(main["fbar"], main["fbar_stderr"], what)
    else:
        what = [f"mean fbar at z = {r.z_target:g}, tau = {r.tau_target:.3g}, phi = {r.phi:.3f}"
                for r in fbar_mean.itertuples()]
        mre, mwhat = max_rel(fbar_mean["mean"], fbar_mean["mean_error"], what)
    from .sweeps import bar_note

    drawn = ("Panels (a-d) draw the build's own packing of each z (--single-packing); its error bars are "
             f"its sampling errors; the means over the K_s = {K} packings are in ab_fbar_mean and cd_b2_mean."
             if K > 1 and single else bar_note(K, "Panels (a-d), fbar(phi) and b_2"))
    notes = [drawn,
             "Points: angle-bin means of fbar with the sampler's errors; curves: weighted fits of "
             "1 + 2 tau sin 2phi - b_2 cos 4phi to the bins (b2, b2_stderr_scaled); b2_contacts: "
             "the per-contact regression. ab_fbar, cd_b2 and ef_fourier have one row per packing (column "
             "seed; tau_target: the tau asked for, tau: the one sampled, capped below a packing's own "
             "tau_m); ab_fbar_mean and cd_b2_mean the means over packings at each tau_target (b2 with "
             "its Birge-scaled error as sampling error).",
             "ef_fourier: the free fit a_0 + a_1 sin 2phi + b_1 cos 2phi + a_2 sin 4phi - b_2 cos 4phi "
             "over the contacts' own angles (b2 in the paper's sign); errors are sandwich errors "
             "holding the contact-to-contact scatter. The stress constraints fix the length-weighted "
             "moments (a_0, a_1, b_1) of f l/<l> to (1, 2 tau, 0) exactly (identity_residual: a check); "
             "the plain coefficients differ from them by a fabric part and a force-length correlation "
             "part, exactly: a_1 - 2 tau = a1_fabric - a1_corr (analysis.stress_fourier_identity). "
             "Panels (e, f) draw the build's own packing.",
             "An ensemble that did not converge has infinite errors in these tables (converged = NO) "
             "and is drawn hollow without error bars; a mean over packings with one of them has no "
             "error bar either.",
             "Largest relative error is that of the plotted fbar points (b_2 itself can be ~0)."]
    return FigureResult(tables={"ab_fbar": fbar, "ab_fbar_mean": fbar_mean, "cd_b2": b2t,
                                "cd_b2_mean": b2_mean, "ef_fourier": four},
                        max_rel_error=mre, max_rel_error_what=mwhat, notes=notes, uncertain=uncertain,
                        extra={"zs": list(settings.columns()), "N": int(config.N), "K": K,
                               "single_packing": single, "seed": int(config.seed)})


def drawn_tables(res):
    """``(fbar, b2)`` as panels (a-d) draw them: the build's own packing (columns as in
    ``ab_fbar``, ``cd_b2``), or the packing means in the same columns (``fbar``,
    ``fbar_stderr`` = the bar, ``converged``; ``tau`` the mean tau of each tau_target)."""
    import pandas as pd
    from analysis.packing_average import mean_rows

    t = res.tables
    if res.extra.get("single_packing", True):
        seed = res.extra.get("seed")
        fb, b2 = t["ab_fbar"], t["cd_b2"]
        if seed is not None and "seed" in fb:
            fb, b2 = fb[fb["seed"] == seed], b2[b2["seed"] == seed]
        return fb, b2
    bm = t["cd_b2_mean"]
    tau = mean_rows(bm, "tau").set_index(["z_target", "tau_target"])["mean"]
    fm = t["ab_fbar_mean"]
    mean_tau = lambda d: [tau[(z, tt)] for z, tt in zip(d["z_target"], d["tau_target"])]  # noqa: E731
    fb = pd.DataFrame(dict(z_target=fm["z_target"], phi=fm["phi"], fbar=fm["mean"], fbar_stderr=fm["mean_error"],
                           converged=fm["converged"], tau=mean_tau(fm)))
    b, c = mean_rows(bm, "b2"), mean_rows(bm, "b2_contacts")
    b2 = pd.DataFrame(dict(z_target=b["z_target"], tau=mean_tau(b), b2=b["mean"], b2_stderr=b["mean_error"],
                           b2_contacts=c["mean"], b2_contacts_stderr=c["mean_error"],
                           converged=b["converged"] & c["converged"]))
    return fb, b2


def _draw_fbar(ax, res, z, draw_limit: bool):
    import numpy as np
    from analysis.angular import fbar_truncated, limit_curve
    from analysis.plotting import errorbar_converged, mark_principal_axes, pi_ticks

    fbar, b2 = drawn_tables(res)
    phi = np.linspace(0, np.pi, 300)
    d = fbar[fbar["z_target"] == z]
    for i, t in enumerate(sorted(d["tau"].unique())):
        di = d[d["tau"] == t].sort_values("phi")
        errorbar_converged(ax, di["phi"], di["fbar"], di["fbar_stderr"], di["converged"], fmt="o", ms=3,
                           color=f"C{i}", capsize=1.5, label=rf"$\tau = {t:.3g}$")
        row = b2[(b2["z_target"] == z) & np.isclose(b2["tau"], t)]
        if len(row):
            ls = "-" if bool(row["converged"].iloc[0]) else ":"
            ax.plot(phi, fbar_truncated(phi, t, float(row["b2"].iloc[0])), ls, color=f"C{i}", lw=1)
    if draw_limit:
        for req, ls in ((True, "k--"), (False, "k:")):
            lc = limit_curve(phi, require_minor_axis_minimum=req)
            t, b = float(lc["tau_m"].iloc[0]), float(lc["b2"].iloc[0])
            what = "bound" if req else "no minor-axis condition"
            ax.plot(lc["phi"], lc["fbar"], ls, lw=1.1, label=rf"{what}: $\tau = {t:.4g}$, $b_2 = {b:.4g}$")
    ax.axhline(0, color="gray", lw=0.5)
    mark_principal_axes(ax)
    pi_ticks(ax)
    ax.set_xlabel(r"$\phi$")
    ax.set_ylabel(r"$\bar f(\phi)$")
    ax.legend(fontsize=6, loc="upper right")


def _draw_b2(ax, res, z):
    from analysis.plotting import errorbar_converged

    d = drawn_tables(res)[1]
    d = d[d["z_target"] == z].sort_values("tau")
    se = d["b2_stderr_scaled"] if "b2_stderr_scaled" in d else d["b2_stderr"]
    ax.plot(d["tau"], d["b2"], "-", color="k", lw=0.6)
    errorbar_converged(ax, d["tau"], d["b2"], se, d["converged"], fmt="o", color="k", capsize=2, ms=4,
                       label="fit to angle bins")
    errorbar_converged(ax, d["tau"], d["b2_contacts"], d["b2_contacts_stderr"], d["converged"], fmt="s",
                       mfc="none", color="C3", capsize=2, ms=4, label="per-contact regression")
    ax.axhline(0, color="gray", lw=0.5)
    ax.set_xlabel(r"$\tau$")
    ax.set_ylabel(r"$b_2$")
    ax.legend(fontsize=6)


def _draw_coefficients(ax, res, z):
    import numpy as np
    from analysis.plotting import errorbar_converged

    d = res.tables["ef_fourier"]
    if res.extra.get("seed") is not None and "seed" in d:
        d = d[d["seed"] == res.extra["seed"]]
    d = d[d["z_target"] == z].sort_values("tau")
    for col, mk, lab in (("a0", "o", "$a_0$"), ("a1_over_2tau", "s", r"$a_1/2\tau$"),
                         ("b1", "^", "$b_1$"), ("b2", "D", "$b_2$")):
        ok = np.isfinite(d[col].to_numpy(float))
        errorbar_converged(ax, d["tau"][ok], d[col][ok], d[f"{col}_stderr"][ok], d["converged"][ok],
                           fmt=mk, ms=4, capsize=2, label=lab)
    ax.axhline(1, color="gray", lw=0.6, ls="--")
    ax.axhline(0, color="gray", lw=0.5)
    ax.set_xlabel(r"$\tau$")
    ax.set_ylabel("Fourier coefficient")
    ax.legend(fontsize=6, ncol=2)


def layout(fig) -> dict:
    """Three rows of panels, one column per z (``N_COLUMNS``): ``"a"``, ``"b"`` (fbar(phi)),
    ``"c"``, ``"d"`` (b_2(tau)), ``"e"``, ``"f"`` (the free fit's coefficients), lettered along
    the rows as in the paper."""
    fig.set_layout_engine("tight")
    axs = fig.subplots(3, N_COLUMNS, squeeze=False)
    return {LETTERS[row * N_COLUMNS + k]: axs[row, k] for row in range(3) for k in range(N_COLUMNS)}


def draw(result: FigureResult, axes: dict) -> None:
    """Draw Fig. 3 into the panels of :func:`layout`, one column per z of the result (a column
    without a z is left blank)."""
    zs = result.extra["zs"]
    nz, ncol = len(zs), len(axes) // 3
    ax = {(row, k): axes[LETTERS[row * ncol + k]] for row in range(3) for k in range(ncol)}
    for k, z in enumerate(zs):
        _draw_fbar(ax[0, k], result, z, draw_limit=k == nz - 1)
        ax[0, k].set_title(rf"({LETTERS[k]}) $\bar f(\phi)$, $z = {z:g}$", fontsize=10)
        _draw_b2(ax[1, k], result, z)
        ax[1, k].set_title(rf"({LETTERS[nz + k]}) $b_2(\tau)$, $z = {z:g}$", fontsize=10)
        _draw_coefficients(ax[2, k], result, z)
        ax[2, k].set_title(rf"({LETTERS[2 * nz + k]}) free fit, $z = {z:g}$: "
                           r"$a_0 = 1$, $a_1 = 2\tau$, $b_1 = 0$?", fontsize=10)
    for row in range(3):
        for k in range(nz, ncol):
            ax[row, k].set_visible(False)
    K = int(result.extra.get("K", 1))
    how = "" if result.extra.get("single_packing", True) else f"; (a-d): mean of {K} packings per z (two-level error)"
    ax[0, 0].figure.suptitle(rf"Mean force per contact direction $\bar f(\phi)$, $N = {result.extra['N']}$" + how,
                             fontsize=11)
