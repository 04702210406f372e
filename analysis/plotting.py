"""Plot helpers for the analysis tables: ``plot_x(df, ax=None) -> Axes``.

matplotlib is imported inside each function (never ``pyplot`` at import
time of the library); with ``ax=None`` a new figure is made with
``matplotlib.figure.Figure`` (no global pyplot state).
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_p_phi_f", "plot_fbar", "plot_b2", "plot_size", "plot_scaling", "plot_z_eff",
           "plot_convergence"]


def _axes(ax):
    if ax is not None:
        return ax
    from matplotlib.figure import Figure  # noqa: PLC0415
    return Figure(figsize=(4.0, 3.2)).add_subplot()


def plot_p_phi_f(density, ax=None, *, labels=None, log=False):
    """``P_phi(f)`` curves, one per angle bin (``density`` from :func:`p_phi_f`).

    labels : sequence of int, optional
        Angle-bin labels to draw (default all).
    """
    ax = _axes(ax)
    sel = density if labels is None else density[density["label"].isin(labels)]
    for lab, g in sel.groupby("label"):
        ax.errorbar(g["f"], g["density"], yerr=g["density_stderr"], lw=1, capsize=0,
                    label=rf"$\phi={g['phi'].iloc[0] / np.pi:.2f}\pi$")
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
