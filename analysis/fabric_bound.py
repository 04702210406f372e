r"""The paper's truncated-series bound on q/p for an anisotropic fabric and Coulomb friction.

Snoeijer et al. (PRL 96, 098001 (2006), doi:10.1103/PhysRevLett.96.098001, Eqs. 2-4) bound
the shear stress of an isotropic fabric by requiring that the angle-resolved mean force
``fbar(phi)``, truncated at its second harmonic, stay non-negative: ``tau_m <= 2/3``
(:func:`analysis.second_order_bound`).  The paper ends by saying that the same argument with
"fabric anisotropy and frictional forces" gives bounds "for the completely general case";
this module carries it out.

:func:`fabric_bound`
    ``t_b = q/p`` at the bound for a fabric of anisotropy ``a`` and direction ``theta_c``,
    the major principal stress at ``theta``, contact friction ``mu``; with the optimal
    ``fbar_n``, ``fbar_t``.
:func:`fabric_bound_aligned`
    The closed forms for ``theta = theta_c`` without friction.
:func:`fabric_bound_surface`
    ``t_b(theta)`` over directions, as a tidy table: the bound's yield surface.
:data:`READINGS`
    ``"minor_axis"`` (the paper's reading: fbar is smallest on the minor axis; 2/3 for an
    isotropic fabric) and ``"free"`` (positivity alone; ``1/sqrt 2``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import optimize

from ._common import as_finite_real, as_float_array, as_positive_int
from .errors import FitError, InvalidInputError

__all__ = ["FabricBound", "fabric_bound", "fabric_bound_aligned", "fabric_bound_surface", "READINGS",
           "untruncated_bound"]

#: The two readings of the truncation argument (see :func:`fabric_bound`).
READINGS = ("minor_axis", "free")
# mean over psi of trig polynomials of degree < 16 is exact on 16 equispaced points
_QUAD = 2.0 * np.pi * np.arange(16) / 16
_GRID = 2.0 * np.pi * np.arange(2048) / 2048


def _basis(psi) -> np.ndarray:
    """``(1, cos psi, sin psi, cos 2psi, sin 2psi)`` for each psi: (k, 5)."""
    p = np.atleast_1d(np.asarray(psi, dtype=float))
    return np.column_stack([np.ones_like(p), np.cos(p), np.sin(p), np.cos(2 * p), np.sin(2 * p)])


def _basis_dd(psi) -> np.ndarray:
    """Second derivative of :func:`_basis` in psi."""
    p = np.atleast_1d(np.asarray(psi, dtype=float))
    return np.column_stack([np.zeros_like(p), -np.cos(p), -np.sin(p), -4 * np.cos(2 * p), -4 * np.sin(2 * p)])


@dataclass(frozen=True)
class FabricBound:
    """The bound at one direction (:func:`fabric_bound`).

    Attributes
    ----------
    t_max : float
        ``q/p`` at the bound: the optimum of the cutting-plane LP, a relaxation, so never below the
        truncated problem's own optimum.  Adding the final violation (over mu with friction) to
        fbar_n's constant term makes it feasible, so it is above that optimum by O(tol / min(mu, 1))
        with the free reading; with the minor-axis reading the repair must vanish at the fourth-order
        zero on the minor axis, and the excess is O(sqrt(tol)).
    theta, anisotropy, fabric_direction, mu : float
        The direction of the major principal stress, the fabric's ``a`` and ``theta_c``,
        the friction coefficient.
    reading : str
    fbar_n, fbar_t : (5,) float
        Fourier coefficients of the optimal ``fbar_n(phi)``, ``fbar_t(phi)`` on
        ``(1, cos 2phi, sin 2phi, cos 4phi, sin 4phi)`` (``fbar_t`` zero without friction).
    violation : float
        Largest violation of a positivity (or minor-axis) constraint at the end (<= tol).
    n_iter : int
        Cutting-plane iterations.
    """

    t_max: float
    theta: float
    anisotropy: float
    fabric_direction: float
    mu: float
    reading: str
    fbar_n: np.ndarray
    fbar_t: np.ndarray
    violation: float
    n_iter: int

    def curve(self, phi) -> tuple[np.ndarray, np.ndarray]:
        """``(fbar_n(phi), fbar_t(phi))`` of the optimum."""
        E = _basis(2.0 * np.asarray(phi, dtype=float))
        return E @ self.fbar_n, E @ self.fbar_t


def _check(anisotropy, theta, fabric_direction, mu, reading):
    a = as_finite_real(anisotropy, "anisotropy", lo=-1.0, hi=1.0, lo_open=True, hi_open=True,
                       must="in (-1, 1) (the angle density 1 + a cos 2(phi - theta_c) must stay positive)")
    th = as_finite_real(theta, "theta")
    tc = as_finite_real(fabric_direction, "fabric_direction")
    m = as_finite_real(mu, "mu", lo=0.0, must="a finite friction coefficient >= 0")
    if reading not in READINGS:
        raise InvalidInputError(f"reading must be one of {READINGS}; got reading={reading!r}")
    return a, th, tc, m


def _stress_rows(a, psi_c, psi_t, friction: bool):
    """Rows of ``2p``, ``2q`` along ``D(theta)`` and along ``D(theta + pi/4)`` on the coefficients."""
    E = _basis(_QUAD)
    w = 1.0 + a * np.cos(_QUAD - psi_c)

    def mean(h):
        return (h[:, None] * E).mean(axis=0)
    g0, rc, rs = mean(w), mean(w * np.cos(_QUAD)), mean(w * np.sin(_QUAD))
    c, s = np.cos(psi_t), np.sin(psi_t)
    along = [rc * c + rs * s] + ([-rs * c + rc * s] if friction else [])
    perp = [rs * c - rc * s] + ([rc * c + rs * s] if friction else [])
    zero = [np.zeros(5)] if friction else []
    return np.concatenate([g0] + zero), np.concatenate(along), np.concatenate(perp)


def _cut_rows(psi, mu: float, friction: bool, psi_m: float | None):
    """``A_ub`` rows (``A x <= 0``) of the constraints at the angles ``psi``."""
    E = _basis(psi)
    if friction:    # mu fbar_n +- fbar_t >= 0
        rows = [np.hstack([-mu * E, -E]), np.hstack([-mu * E, E])]
    else:
        rows = [-E]
    if psi_m is not None:   # fbar_n(psi) >= fbar_n(psi_m)
        d = -(E - _basis(psi_m))
        rows.append(np.hstack([d, np.zeros_like(d)]) if friction else d)
    return np.vstack(rows)


_GRID_BASIS = _basis(_GRID)


def _violation(x, mu: float, friction: bool, psi_m: float | None, n_cuts: int = 4) -> tuple[float, list]:
    """The largest constraint violation over psi and the angles of (up to `n_cuts`) violated local
    maxima of the violation, each refined by Brent: ``(violation, [psi, ...])``."""
    fm = float((_basis(psi_m) @ x[:5])[0]) if psi_m is not None else 0.0

    def worst(E):
        fn = E @ x[:5]
        vals = [mu * fn + E @ x[5:], mu * fn - E @ x[5:]] if friction else [fn]
        if psi_m is not None:
            vals.append(fn - fm)
        return -np.min(vals, axis=0)
    v = worst(_GRID_BASIS)
    h = _GRID[1]
    peaks = np.flatnonzero((v >= np.roll(v, 1)) & (v >= np.roll(v, -1)))
    best, cuts = -np.inf, []
    for i in peaks[np.argsort(v[peaks])[::-1][:n_cuts]]:
        r = optimize.minimize_scalar(lambda p: -float(worst(_basis(p))[0]), bounds=(_GRID[i] - h, _GRID[i] + h),
                                     method="bounded", options={"xatol": 1e-13})
        best = max(best, float(-r.fun))
        if -r.fun > 0:
            cuts.append(float(np.mod(r.x, 2 * np.pi)))
    return best, cuts


def fabric_bound(anisotropy: float, theta: float = np.pi / 4, *, fabric_direction: float = 0.0,
                 mu: float = 0.0, reading: str = "minor_axis", tol: float = 1e-9,
                 max_iter: int = 300) -> FabricBound:
    r"""The largest ``q/p`` allowed by ``fbar >= 0`` truncated at second order, for any fabric and mu.

    Parameters
    ----------
    anisotropy : float
        ``a`` in ``(-1, 1)``: the contact-angle density ``rho(phi) = pi^-1 [1 + a cos
        2(phi - theta_c)]`` (:func:`analysis.fabric_tensor`; ``a < 0`` is the fabric turned by
        90 degrees).
    theta : float
        Direction of the major principal stress (radians); default pi/4, the paper's shear.
    fabric_direction : float
        ``theta_c``, the fabric's major direction (radians).
    mu : float
        Contact friction coefficient, ``|fbar_t| <= mu fbar_n`` (0: frictionless).
    reading : {"minor_axis", "free"}
        ``"minor_axis"``: fbar_n is also smallest on the minor axis of the stress
        (``theta + pi/2``), the reading that gives the paper's Eq. (4); ``"free"``:
        positivity alone.
    tol : float
        Largest constraint violation accepted at the end (HiGHS runs at 1e-10).

    Returns
    -------
    FabricBound

    Raises
    ------
    InvalidInputError
        ``|anisotropy| >= 1``, a non-finite angle, ``mu < 0``, an unknown reading.
    FitError
        The cutting planes did not converge in `max_iter` iterations.

    Notes
    -----
    *The stress of a fabric.*  Eq. (2) of the paper with an angle density ``rho(phi)``
    and a tangential mean force ``fbar_t`` (along ``t = (-sin phi, cos phi)``), the prefactor
    set to 1, is ``sigma = int_0^pi dphi rho [fbar_n n n + fbar_t (n t + t n)/2]``.  With
    ``psi = 2 phi``, ``pi rho = 1 + a cos(psi - psi_c)``, ``psi_c = 2 theta_c`` and
    ``<.>`` the mean over ``psi``:

    .. math::

        2p = \langle \pi\rho\, \bar f_n \rangle, \qquad
        \sigma_{xx} - \sigma_{yy} + 2 i \sigma_{xy}
            = \langle \pi\rho\, (\bar f_n + i \bar f_t)\, e^{i\psi} \rangle = 2 q\, e^{2 i\theta},

    so ``t = q/p`` is the modulus of the first harmonic of ``pi rho (fbar_n + i fbar_t)``
    over the mean of ``pi rho fbar_n`` (the paper's Eq. 3 is ``a = 0``, ``fbar_t = 0``:
    ``fbar = 1 + 2 tau sin 2phi + ...`` gives ``t = tau`` at ``theta = pi/4``).  *The truncation.*  ``fbar_n`` and ``fbar_t`` are kept to second order,
    ``sum_{k <= 2} [alpha_k cos k psi + beta_k sin k psi]`` (the paper's Eq. 3: harmonics
    above ``cos 4 phi`` are dropped).  Unlike the isotropic case the fabric couples the
    harmonics: ``pi rho fbar`` has a third, and ``a`` enters both ``p`` (through
    ``fbar``'s first harmonic) and ``q`` (through its zeroth and second).  *The bound.*
    Repulsion ``fbar_n >= 0`` and Coulomb ``|fbar_t| <= mu fbar_n`` (a mean of
    ``|f_t| <= mu f_n``) at every psi, ``2p = 1`` and no deviator along ``D(theta + pi/4)``
    make ``max 2q`` a linear program in the 10 coefficients with a constraint per angle,
    solved by cutting planes (each iteration adds the most violated angles); with
    ``"minor_axis"`` ``fbar_n(psi) >= fbar_n(psi_m)``, ``fbar_n(psi_m) >= 0`` and
    ``fbar_n''(psi_m) >= 0`` at ``psi_m = 2 theta + pi`` are added.

    *Closed forms* (``mu = 0``, :func:`fabric_bound_aligned`).  Isotropic (``a = 0``):
    ``fbar = 1 + 2t cos(psi - 2theta) + b cos 2(psi - 2theta)``; the minor-axis reading gives
    ``t = 2/3`` at ``b = 1/3`` (Eq. 4), positivity alone ``1/sqrt 2`` at ``b = 1/2``.  Aligned
    (``theta = theta_c``), ``c = cos(psi - psi_c)``: by symmetry ``fbar`` is a quadratic in
    ``c`` non-negative on ``[-1, 1]``,

    .. math::

        t = \frac{f_1 + a f_0 + a f_2/2}{2 f_0 + a f_1}
        \quad (\bar f = f_0 + f_1 c + f_2 \cos 2(\psi - \psi_c)),

    a linear-fractional function maximal on an extreme ray of that cone: ``(1 + c)^2`` for
    the minor-axis reading, ``t = (8 + 7a) / (12 + 8a)``; ``(c - c_0)^2`` for the free one,
    ``t = (a c_0^2 - 2 c_0 + 3a/4) / (2 c_0^2 - 2 a c_0 + 1)`` at
    ``c_0 = [a - sqrt(12 a^4 - 39 a^2 + 32)] / (8 - 4 a^2)``.  Both reduce to 2/3 and
    ``1/sqrt 2`` at ``a = 0``; to first order in ``a`` the minor-axis bound is
    ``2/3 + (5/36) a cos 2(theta - theta_c)``.  *Without truncation* the only bound is
    ``t <= sqrt(1 + mu^2)`` (:func:`untruncated_bound`), which holds for every network
    exactly.  The truncated bound is not a theorem about networks: a network whose
    fbar has strong higher harmonics can exceed it (a square lattice reaches ``t = 1``).

    Examples
    --------
    >>> round(fabric_bound(0.0).t_max, 6), round(fabric_bound(0.0, reading="free").t_max, 6)
    (0.666667, 0.707107)
    >>> b = fabric_bound(0.3, 0.0)                   # loaded along the fabric
    >>> bool(abs(b.t_max - fabric_bound_aligned(0.3)) < 1e-7)
    True
    """
    a, th, tc, m = _check(anisotropy, theta, fabric_direction, mu, reading)
    x, viol, it, value = _cutting_planes(a, th, tc, m, reading, tol, max_iter)
    return FabricBound(t_max=value, theta=th, anisotropy=a, fabric_direction=tc, mu=m, reading=reading,
                       fbar_n=x[:5], fbar_t=x[5:], violation=viol, n_iter=it)


def _cutting_planes(a, th, tc, m, reading, tol, max_iter):
    """The semi-infinite LP of :func:`fabric_bound`: ``(x (10,), violation, iterations, t)``."""
    friction = m > 0.0
    psi_t = 2.0 * th
    psi_m = np.mod(psi_t + np.pi, 2 * np.pi) if reading == "minor_axis" else None
    g0, along, perp = _stress_rows(a, 2.0 * tc, psi_t, friction)
    nv = along.size
    A = [_cut_rows(_GRID[::32], m, friction, psi_m)]
    if psi_m is not None:
        extra = np.vstack([-_basis(psi_m), -_basis_dd(psi_m)])
        A.append(np.hstack([extra, np.zeros_like(extra)]) if friction else extra)
    bound = 4.0 * (1.0 + m) / (1.0 - abs(a))          # |coefficients| <= 2 <|f|> <= 2 (1 + mu) / (1 - |a|)
    for it in range(1, max_iter + 1):
        Aub = np.vstack(A)
        res = optimize.linprog(-along, A_ub=Aub, b_ub=np.zeros(Aub.shape[0]), A_eq=np.vstack([g0, perp]),
                               b_eq=[1.0, 0.0], bounds=[(-bound, bound)] * nv, method="highs",
                               options={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10})
        if res.status != 0:
            raise FitError(f"fabric_bound: LP failed at iteration {it}: {res.message}")
        viol, psis = _violation(res.x, m, friction, psi_m)
        if viol <= tol:
            return np.concatenate([res.x, np.zeros(10 - nv)]), float(max(viol, 0.0)), it, float(-res.fun)
        A.append(_cut_rows(psis, m, friction, psi_m))
    raise FitError(f"fabric_bound did not converge in {max_iter} iterations (violation {viol:.3g} > tol {tol:.3g})")


def fabric_bound_aligned(anisotropy: float, *, reading: str = "minor_axis") -> float:
    """The frictionless bound loaded along the fabric (``theta = theta_c``), in closed form.

    ``(8 + 7a) / (12 + 8a)`` (minor-axis reading) or the free reading's maximum over
    ``(c - c_0)^2`` (:func:`fabric_bound`, Notes); ``a < 0`` is the load across the fabric.

    Examples
    --------
    >>> fabric_bound_aligned(0.0), round(fabric_bound_aligned(0.0, reading="free") ** 2, 12)
    (0.6666666666666666, 0.5)
    """
    a, _, _, _ = _check(anisotropy, 0.0, 0.0, 0.0, reading)
    if reading == "minor_axis":
        return (8.0 + 7.0 * a) / (12.0 + 8.0 * a)
    c0 = (a - np.sqrt(12 * a ** 4 - 39 * a ** 2 + 32)) / (8.0 - 4.0 * a ** 2)
    return float((a * c0 ** 2 - 2 * c0 + 0.75 * a) / (2 * c0 ** 2 - 2 * a * c0 + 1))


def untruncated_bound(mu: float = 0.0) -> float:
    """``sqrt(1 + mu^2)``: the bound on q/p of every network, fabric and truncation aside.

    ``|sigma_xx - sigma_yy + 2i sigma_xy| <= V^-1 sum_c |r_c| |f_n + i f_t| <= sqrt(1 + mu^2) tr sigma``
    since ``|f_t| <= mu f_n``; a square lattice loaded along its bonds reaches 1 at mu = 0.
    """
    m = as_finite_real(mu, "mu", lo=0.0, must="a finite friction coefficient >= 0")
    return float(np.hypot(1.0, m))


def fabric_bound_surface(anisotropy: float, fabric_direction: float = 0.0, thetas=None, *, mu: float = 0.0,
                         reading: str = "minor_axis", n_theta: int = 36) -> pd.DataFrame:
    """The bound's yield surface ``t_b(theta)`` as a tidy table.

    Parameters
    ----------
    anisotropy, fabric_direction, mu, reading
        As for :func:`fabric_bound`.
    thetas : (k,) array_like of float, optional
        Directions (radians); default `n_theta` equispaced in ``[0, pi)``.

    Returns
    -------
    DataFrame
        ``theta, theta_deg, t_bound, anisotropy, fabric_direction, mu, reading``.
    """
    th = (np.arange(as_positive_int(n_theta, "n_theta")) * np.pi / n_theta if thetas is None
          else as_float_array(thetas, "thetas"))
    t = [fabric_bound(anisotropy, float(x), fabric_direction=fabric_direction, mu=mu, reading=reading).t_max
         for x in th]
    return pd.DataFrame(dict(theta=th, theta_deg=np.degrees(th), t_bound=t, anisotropy=float(anisotropy),
                             fabric_direction=float(fabric_direction), mu=float(mu), reading=reading))
