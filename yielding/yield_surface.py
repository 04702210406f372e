r"""The yield surface of a contact network: the largest deviatoric stress in every direction, by LP.

Snoeijer et al. (PRL 96, 098001 (2006)) impose one stress state, ``sigma_xx =
sigma_yy = 1/2``, ``sigma_xy = tau/2``: a deviator whose principal axes are at 45
degrees.  A general symmetric stress at the same pressure is

    sigma = p (I + t D(theta)),      p = (sigma_xx + sigma_yy)/2 = 1/2,
    D(theta) = [[cos 2 theta, sin 2 theta], [sin 2 theta, -cos 2 theta]],

with ``t = q / p`` the ratio of the deviator ``q`` (half the principal stress
difference) to the pressure, and ``theta`` the direction of the major
principal stress (the compressive axis, in [0, pi)).  The paper's tau is
``t`` at ``theta = pi/4``.

For each theta the force networks that balance every grain at pressure
1/2 with the deviator along ``D(theta)`` (its component along
``D(theta + pi/4)`` zero) form a polytope ``F_theta``; over it ``t`` ranges over
``[-t_m(theta + pi/2), t_m(theta)]``, two LPs
(:func:`yielding.interval_lp.solve_interval`, as :func:`yielding.yield_stress`
solves them).  ``t_m(theta) = q_m(theta)/p`` is the macroscopic yield
criterion of the network in direction theta: for an isotropic fabric it is
the same in every direction up to the disorder of one packing; a fabric
anisotropy makes it depend on theta.

:func:`yield_surface`
    ``t_m(theta)`` for the requested directions, with the optimal face's
    support at each end.
:class:`YieldSurface`
    the result; ``.table()`` is a tidy pandas table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from polytope.lp import LPStatus
from polytope.validation import check_array, readonly

from .balance import constrained_space, stress_rows_dense
from .errors import EmptyForceSpaceError, InvalidOptionError
from .interval_lp import solve_interval

__all__ = ["YieldSurface", "yield_surface", "deviator_direction", "DEFAULT_DIRECTIONS"]

#: Directions of the major principal stress (radians) sampled by default: 36 in [0, pi).
DEFAULT_DIRECTIONS = np.arange(36) * np.pi / 36


def deviator_direction(theta) -> np.ndarray:
    """``D(theta)``: the unit deviator whose major principal axis is at angle theta (2 x 2)."""
    c, s = np.cos(2.0 * theta), np.sin(2.0 * theta)
    return np.array([[c, s], [s, -c]])


@dataclass(frozen=True)
class YieldSurface:
    """``t_m(theta) = q_m / p`` of one network over directions theta (module docstring).

    Attributes
    ----------
    theta : (k,) float
        Directions of the major principal stress, radians in [0, pi).
    t_max : (k,) float
        ``q_m(theta) / p``: the largest ratio of deviator to pressure in
        direction theta (nan where its LP did not end optimal, inf if
        unbounded).
    n_support : (k,) int
        Positive coordinates (> 1e-9 of the mean) at the optimal vertex: contacts
        carrying force when frictionless; normal and tangential parts with friction.
    status : tuple of str
        LP status of each direction.
    """

    theta: np.ndarray
    t_max: np.ndarray
    n_support: np.ndarray
    status: tuple

    def table(self):
        """Tidy pandas table: ``theta, theta_deg, t_max, n_support, status``."""
        import pandas as pd

        return pd.DataFrame(dict(theta=self.theta, theta_deg=np.degrees(self.theta), t_max=self.t_max,
                                 n_support=self.n_support, status=list(self.status)))

    def harmonics(self, k: int = 2):
        """``(mean, amplitude, phase)`` of the ``cos(k theta)`` harmonic of ``t_max`` (least squares
        over the directions; phase in radians, the direction of the largest ``t_max`` of that
        harmonic).  For a 2D fabric the leading anisotropy is k = 2."""
        ok = np.isfinite(self.t_max)
        th, t = self.theta[ok], self.t_max[ok]
        X = np.column_stack([np.ones_like(th), np.cos(k * th), np.sin(k * th)])
        a0, a, b = np.linalg.lstsq(X, t, rcond=None)[0]
        return float(a0), float(np.hypot(a, b)), float(np.arctan2(b, a) / k)


def _direction_space(network, rows, theta):
    """``F_theta`` and the objective ``t = q/p`` over it (module docstring)."""
    c, s = np.cos(2.0 * theta), np.sin(2.0 * theta)
    dev_a = 0.5 * (rows[0] - rows[1])                 # (sigma_xx - sigma_yy)/2
    extra = np.vstack([rows[0] + rows[1],             # sigma_xx + sigma_yy = 1: p = 1/2
                       -s * dev_a + c * rows[2]])     # no deviator along D(theta + pi/4)
    F = constrained_space(network, extra, np.array([1.0, 0.0]))
    return F, 2.0 * (c * dev_a + s * rows[2])         # t = q / p with p = 1/2


def _space_maker(network, mu):
    """``theta -> (F_theta, objective)``, frictionless or at friction ``mu``."""
    if mu is None:
        rows = stress_rows_dense(network)
        return lambda theta: _direction_space(network, rows, theta)
    from .friction import frictional_direction_space

    if not (isinstance(mu, (int, float)) and 0.0 <= float(mu) < np.inf):
        raise InvalidOptionError(f"mu must be a finite friction coefficient >= 0 for yield_surface; got mu={mu!r} "
                                 "(at mu = inf the surface may be unbounded: see frictional_yield_stress)")
    return lambda theta: frictional_direction_space(network, float(mu), theta)


def yield_surface(network, thetas=None, *, mu: float | None = None, backend: str = "highs") -> YieldSurface:
    r"""The largest ratio ``t_m(theta) = q_m / p`` of deviator to pressure in every direction theta.

    Parameters
    ----------
    network : ContactNetwork
    thetas : (k,) array_like of float, optional
        Directions of the major principal stress in radians (taken modulo
        pi); default :data:`DEFAULT_DIRECTIONS` (36 in [0, pi)).  Each LP pair
        at theta also gives ``t_m(theta + pi/2)`` (the opposite end), used
        when that direction is requested too.
    mu : float, optional
        Coulomb friction coefficient (finite, >= 0): the surface of the
        frictional force space (:func:`yielding.friction.frictional_direction_space`;
        the network needs radii); None: frictionless.
    backend : {"highs", "scipy", "cvxpy"}

    Returns
    -------
    YieldSurface

    Raises
    ------
    EmptyForceSpaceError
        No repulsive network balances every grain at the isotropic stress.
    InvalidOptionError
        Bad directions.

    Notes
    -----
    ``t_m(pi/4)`` is the paper's tau_m (:func:`yielding.yield_stress`,
    ``tau_max``) and ``t_m(3 pi/4)`` its ``-tau_min``: the two LPs are the
    same, posed in the rotated frame.

    Examples
    --------
    >>> import numpy as np
    >>> from yielding import contact_network, generate_packing, yield_stress
    >>> net = contact_network(generate_packing(64, z=5.5, rng=3))
    >>> ys, surf = yield_stress(net), yield_surface(net, [np.pi / 4, 3 * np.pi / 4])
    >>> bool(np.allclose(surf.t_max, [ys.tau_max, -ys.tau_min], rtol=1e-7))
    True
    """
    th = DEFAULT_DIRECTIONS if thetas is None else check_array("thetas", thetas, ndim=1, error=InvalidOptionError)
    if th.size == 0:
        raise InvalidOptionError("thetas must hold at least one direction")
    th = np.mod(th, np.pi)
    space = _space_maker(network, mu)
    t, support, status, done = np.full(th.size, np.nan), np.zeros(th.size, dtype=np.int64), [""] * th.size, {}
    for k, theta in enumerate(th):
        base = round(float(np.mod(theta, np.pi / 2)), 12)          # theta and theta + pi/2 share the LPs
        if base not in done:
            F, obj = space(base)
            iv = solve_interval(F, obj, scale=obj.size, backend=backend)
            if LPStatus.INFEASIBLE in (iv.lower.status, iv.upper.status):
                raise EmptyForceSpaceError("no repulsive force network balances every grain at the "
                                           "isotropic pressure p = 1/2 (yield_surface)")
            done[base] = iv
        iv = done[base]
        end, sign = (iv.upper, 1.0) if np.isclose(theta, base, atol=1e-12) else (iv.lower, -1.0)
        t[k] = sign * end.value
        status[k] = end.status.name
        if end.x is not None:
            x = np.asarray(end.x)
            support[k] = int(np.sum(x > 1e-9 * max(float(x.mean()), 1e-300)))
    return YieldSurface(theta=readonly(th.copy()), t_max=readonly(t), n_support=readonly(support),
                        status=tuple(status))
