"""Plot helpers for the analysis tables: ``plot_x(df, ax=None) -> Axes``.

matplotlib is imported inside each function (never ``pyplot`` at import
time of the library); with ``ax=None`` a new figure is made with
``matplotlib.figure.Figure`` (no global pyplot state).
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_p_phi_f", "plot_p_f", "plot_fbar", "plot_b2", "plot_size", "plot_scaling",
           "plot_z_eff", "plot_convergence", "errorbar_converged", "mark_principal_axes",
           "pi_ticks", "pi_label", "UNCONVERGED_LABEL", "plot_network"]

#: Legend text of the hollow markers :func:`errorbar_converged` draws.
UNCONVERGED_LABEL = "hollow: not converged (no error bar)"


def _axes(ax):
    if ax is not None:
        return ax
    from matplotlib.figure import Figure  # noqa: PLC0415
    return Figure(figsize=(4.0, 3.2)).add_subplot()


def errorbar_converged(ax, x, y, yerr, converged, *, color=None, label=None, fmt="o", **kw):
    """Points with error bars where ``converged``; hollow markers without error bars elsewhere.

    A run that did not converge has no honest error (the sampler reports
    an infinite one): its point is drawn hollow and without an error bar,
    and nothing about it enters the legend but the note
    :data:`UNCONVERGED_LABEL` (added once per axes). A point whose error is
    not finite is treated as not converged.

    Parameters
    ----------
    ax : matplotlib Axes
    x, y, yerr : (n,) array_like
        ``yerr`` may be None (no error bars at all).
    converged : (n,) array_like of bool
    color, label, fmt : passed to ``ax.errorbar`` (``label`` names the filled points)
    **kw : more keyword arguments of ``ax.errorbar`` (``ms``, ``capsize``, ``lw``...)

    Returns
    -------
    matplotlib Axes
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    ok = np.asarray(converged, dtype=bool).copy()
    err = None if yerr is None else np.asarray(yerr, dtype=float)
    if err is not None:
        ok &= np.isfinite(err)
    if ok.any():
        line = ax.errorbar(x[ok], y[ok], yerr=None if err is None else err[ok], fmt=fmt, color=color,
                           label=label, **kw)
        color = line[0].get_color()
    if (~ok).any():
        only_hollow = not ok.any()
        h, = ax.plot(x[~ok], y[~ok], fmt, mfc="white", color=color, ms=kw.get("ms", 5), lw=kw.get("lw"),
                     label=f"{label} (not converged)" if only_hollow and label else None, zorder=3)
        if not only_hollow and not getattr(ax, "_sfn_hollow_noted", False):
            # one neutral legend entry per axes explains every hollow marker
            ax.plot([], [], "o", mfc="white", color="0.35", label=UNCONVERGED_LABEL)
            ax._sfn_hollow_noted = True
    return ax


def mark_principal_axes(ax, *, text=True, fontsize=7, color="0.45"):
    """Vertical lines at the major (``phi = pi/4``) and minor (``3 pi/4``) axes of the shear."""
    for phi, name in ((np.pi / 4, "major"), (3 * np.pi / 4, "minor")):
        ax.axvline(phi, color=color, ls=(0, (4, 3)), lw=0.9, zorder=2)
        if text:
            ax.text(phi, 0.02, f" {name}", transform=ax.get_xaxis_transform(), rotation=90,
                    va="bottom", ha="left", fontsize=fontsize, color=color)
    return ax


def pi_ticks(ax, axis="x"):
    """Ticks at 0, pi/4, ..., pi labelled in multiples of pi (limits [0, pi])."""
    ticks = np.pi * np.arange(5) / 4
    labels = ["0", r"$\pi/4$", r"$\pi/2$", r"$3\pi/4$", r"$\pi$"]
    if axis == "x":
        ax.set_xticks(ticks, labels)
        ax.set_xlim(0, np.pi)
    else:
        ax.set_yticks(ticks, labels)
        ax.set_ylim(0, np.pi)
    return ax


def pi_label(phi, max_denominator=64) -> str:
    r"""An angle as a LaTeX multiple of pi: ``pi_label(3 * np.pi / 4) == r"3\pi/4"`` (no ``$``).

    Examples
    --------
    >>> import numpy as np
    >>> from analysis.plotting import pi_label
    >>> [pi_label(x) for x in (0.0, np.pi / 4, 3 * np.pi / 4, np.pi / 16, np.pi)]
    ['0', '\\pi/4', '3\\pi/4', '\\pi/16', '\\pi']
    """
    from fractions import Fraction  # noqa: PLC0415

    q = Fraction(float(phi) / np.pi).limit_denominator(max_denominator)
    if q == 0:
        return "0"
    num = "" if q.numerator == 1 else str(q.numerator)
    return rf"{num}\pi" if q.denominator == 1 else rf"{num}\pi/{q.denominator}"


def plot_p_f(density, ax=None, *, log=False, label=None, **kw):
    """Total ``P(f)`` (from :func:`p_f`), with its error band; log-scaled y with ``log=True``."""
    ax = _axes(ax)
    d = density.sort_values("f")
    line, = ax.plot(d["f"], d["density"], label=label, **kw)
    lo = np.maximum(d["density"] - d["density_stderr"], 1e-300 if log else -np.inf)
    ax.fill_between(d["f"], lo, d["density"] + d["density_stderr"], color=line.get_color(),
                    alpha=0.25, lw=0)
    ax.set_xlabel("$f$")
    ax.set_ylabel("$P(f)$")
    if log:
        ax.set_yscale("log")
    return ax


def plot_p_phi_f(density, ax=None, *, labels=None, log=False):
    """``P_phi(f)`` curves, one per angle bin (``density`` from :func:`p_phi_f`).

    labels : sequence of int, optional
        Angle-bin labels to draw (default all).
    """
    ax = _axes(ax)
    sel = density if labels is None else density[density["label"].isin(labels)]
    for lab, g in sel.groupby("label"):
        ax.errorbar(g["f"], g["density"], yerr=g["density_stderr"], lw=1, capsize=0,
                    label=rf"$\phi={g['phi'].iloc[0] / np.pi:.3g}\pi$")
    ax.set_xlabel("$f$")
    ax.set_ylabel(r"$P_\phi(f)$")
    if log:
        ax.set_yscale("log")
    ax.legend(fontsize="small")
    return ax


def plot_fbar(fbar, ax=None, *, fourier=None, bound=None):
    """``fbar(phi)`` with error bars (from :func:`fbar_binned`).

    fourier : one-row DataFrame from :func:`fourier_coefficients`, optional
        Draws the fitted series.
    bound : SecondOrderBound, optional
        Draws the limiting curve (dashed).
    """
    from .angular import fourier_basis, fourier_names  # noqa: PLC0415
    ax = _axes(ax)
    ax.errorbar(fbar["phi"] / np.pi, fbar["fbar"], yerr=fbar["fbar_stderr"], fmt="o", ms=3)
    phi = np.linspace(0, np.pi, 400)
    if fourier is not None:
        k = int(fourier["kmax"].iloc[0])
        coef = fourier[fourier_names(k)].iloc[0].to_numpy(float)
        ax.plot(phi / np.pi, fourier_basis(phi, k) @ coef, "-")
    if bound is not None:
        ax.plot(phi / np.pi, bound.curve(phi), "--k")
    ax.set_xlabel(r"$\phi/\pi$")
    ax.set_ylabel(r"$\bar f(\phi)$")
    return ax


def plot_b2(table, ax=None):
    """``b2(tau)`` with errors (from :func:`b2_sweep`)."""
    ax = _axes(ax)
    ax.errorbar(table["tau"], table["b2"], yerr=table["b2_stderr"], fmt="o-", ms=3)
    ax.set_xlabel(r"$\tau$")
    ax.set_ylabel("$b_2$")
    return ax


def plot_size(table, ax=None, *, fit=None):
    """``L(tau)`` with errors (from :func:`size_sweep`), optional ellipse fit."""
    from .ellipse import ellipse_L  # noqa: PLC0415
    ax = _axes(ax)
    ax.errorbar(table["tau"], table["L"], yerr=table["L_stderr"], fmt="o", ms=3)
    if fit is not None:
        t = np.linspace(0, fit.tau_m, 200)
        ax.plot(t, ellipse_L(t, fit.L_m, fit.tau_m), "-")
    ax.set_xlabel(r"$\tau$")
    ax.set_ylabel("$L$")
    return ax


def plot_scaling(table, ax=None, *, quantity="L_m"):
    """Measured ``L_m`` or ``tau_m`` against its prediction (from :func:`scaling_table`)."""
    ax = _axes(ax)
    pred = {"L_m": "L_m_pred", "tau_m_fit": "tau_m_pred", "tau_m_exact": "tau_m_pred"}[quantity]
    se = table.get(quantity + "_stderr")    # None for the exact LP tau_m
    ax.errorbar(table["z"], table[quantity], yerr=se, fmt="o", ms=3, label=quantity)
    ax.plot(table["z"], table[pred], "-", label="prediction")
    ax.set_xlabel("$z$")
    ax.set_ylabel(quantity)
    ax.legend(fontsize="small")
    return ax


def plot_z_eff(table, ax=None, *, threshold=None):
    """``z_eff(tau)`` (from :func:`z_eff_sweep`), one curve per threshold."""
    ax = _axes(ax)
    for t, g in table.groupby("threshold"):
        if threshold is not None and not np.isclose(t, threshold):
            continue
        ax.errorbar(g["tau"], g["z_eff"], yerr=g["z_eff_stderr"], fmt="o-", ms=3, label=f"{t:g}")
    ax.set_xlabel(r"$\tau$")
    ax.set_ylabel(r"$z_{\mathrm{eff}}$")
    ax.legend(title="threshold", fontsize="small")
    return ax


def plot_convergence(table, ax=None, *, fit=None):
    """Relative error of ``L`` against run time, log-log (from :func:`convergence_table`)."""
    ax = _axes(ax)
    ax.loglog(table["t"], table["rel_error"], "o", ms=3)
    if fit is not None:
        t = np.geomspace(table["t"].min(), table["t"].max(), 50)
        ax.loglog(t, float(fit["c_half"].iloc[0]) / np.sqrt(t), "-", label=r"$c/\sqrt{t}$")
        ax.legend(fontsize="small")
    ax.set_xlabel("run time (s)")
    ax.set_ylabel("relative error of $L$")
    return ax


def plot_network(net, forces, ax=None, *, window: float = 1.0, positions=None, max_width: float = 3.0,
                 color="k", disks: bool = False):
    """A force network on its grains: a segment between the centres of every contact, its width
    proportional to the contact force.

    Parameters
    ----------
    net : yielding.ContactNetwork
        The contact network (periodic or walled: ``net.branch`` gives every segment, so a contact
        across a periodic boundary is drawn where it leaves its grain).
    forces : (n_contacts,) array_like of float
        One force per contact (e.g. a sampled network ``result.samples[c, k]`` or
        ``net.md_forces``); forces <= 0 draw nothing.
    ax : matplotlib Axes, optional
        Drawn into (default: a new figure's axes, without pyplot).
    window : float
        The central fraction of the periodic box shown, in (0, 1] (1: the whole box).
    positions : (N, 2) array_like, optional
        Grain centres (default ``net.positions``).
    max_width : float
        Line width (points) of the largest force.
    color : matplotlib colour
    disks : bool
        Also draw the grains' outlines (needs ``net.radii``).

    Returns
    -------
    matplotlib Axes

    Raises
    ------
    AnalysisError
        Forces of the wrong shape, non-finite, or a network without positions.
    """
    from matplotlib.collections import LineCollection  # noqa: PLC0415

    from polytope.validation import check_array

    from .errors import InvalidInputError

    f = check_array("forces", forces, shape=(net.n_contacts,), error=InvalidInputError)
    pos = net.positions if positions is None else positions
    if pos is None:
        raise InvalidInputError("plot_network: the network has no positions; pass positions=")
    pos = check_array("positions", pos, shape=(net.n_total, 2), error=InvalidInputError)
    if not 0.0 < float(window) <= 1.0:
        raise InvalidInputError(f"window must be in (0, 1]; got {window!r}")
    ax = _axes(ax)
    j = np.asarray(net.pairs)[:, 1]
    a = pos[j]
    b = a + np.asarray(net.branch)          # branch = r_i - r_j (minimum image)
    if net.box is not None:
        box = np.asarray(net.box, dtype=float)
        lo = 0.5 * (1.0 - window) * box
    else:
        lo, box = pos.min(axis=0), np.ptp(pos, axis=0)
    hi = lo + window * box
    mid = 0.5 * (a + b)
    inside = np.all((mid >= lo) & (mid <= hi), axis=1) & (f > 0)
    lw = max_width * f / max(float(f.max()), 1e-300)
    ax.add_collection(LineCollection(np.stack([a, b], axis=1)[inside], linewidths=lw[inside], colors=color,
                                     capstyle="round"))
    if disks and net.radii is not None:
        from matplotlib.collections import EllipseCollection  # noqa: PLC0415

        d = 2.0 * np.asarray(net.radii)
        ax.add_collection(EllipseCollection(d, d, 0.0, units="xy", offsets=pos, offset_transform=ax.transData,
                                            facecolors="none", edgecolors="0.7", linewidths=0.5))
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    return ax
