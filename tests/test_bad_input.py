"""Bad input to every public function raises a named error.

Each case asserts the error class (a class of ``<pkg>/errors.py``) and that
the message names what was wrong and the value received. A second part checks
that no call leaves a file half-written: a save or cache write that fails
midway (failure injected) leaves the previous file intact and no temporary
file behind.
"""

from __future__ import annotations

import os
from pathlib import Path
from types import SimpleNamespace as NS

import numpy as np
import pytest

import analysis as an
import polytope
from analysis.errors import InvalidInputError
from paper_figs.errors import ConfigError
from polytope import Polytope
from polytope.errors import (InfeasiblePolytopeError, InvalidPolytopeError, SamplingError,
                             StartPointError, UnboundedPolytopeError)
from yielding import (Packing, contact_network, force_balance_matrix, force_space,
                      force_space_free_shear, force_space_stress, generate_packing,
                      load_packing, stress_tensor, write_packing, yield_stress)
from yielding.errors import (DegenerateGeometryError, EmptyForceSpaceError, EmptyNetworkError,
                             InfeasibleStressError, InvalidNetworkError, InvalidOptionError,
                             InvalidPackingError, InvalidStressError, InvalidTypeError,
                             PackingGenerationError)

DATA = Path(__file__).parent / "data"
NAN, INF = float("nan"), float("inf")
#: tau values that are not a finite real number, and what the message must show
BAD_TAUS = [(NAN, "nan"), (INF, "inf"), (-INF, "-inf"), ("0.1", "'0.1'"), (0.1 + 0j, r"\(0.1\+0j\)"),
            (None, "None"), (True, "True"), ([0.1], r"\[0.1\]")]


@pytest.fixture(scope="module")
def packing():
    return load_packing(DATA / "force_packing_N128_z4.50_seed2.npz")


@pytest.fixture(scope="module")
def net(packing):
    return contact_network(packing)


@pytest.fixture(scope="module")
def ys(net):
    return yield_stress(net)


def _pos_radii(packing):
    return np.array(packing.positions), np.array(packing.radii), np.array(packing.box)


# ------------------------------------------------------------------ Packing
@pytest.mark.parametrize("field, value, match", [
    ("positions", "nan", r"positions must be finite; entry \(3, 0\) is nan"),
    ("positions", "inf", r"positions must be finite; entry \(3, 0\) is inf"),
    ("positions", "complex", r"positions must hold real numbers; got complex values"),
    ("positions", "text", r"positions must be an array of float64 numbers; got str .*'abc'"),
    ("radii", "nan", r"radii must be finite; entry 3 is nan"),
    ("radii", "inf", r"radii must be finite; entry 3 is inf"),
    ("radii", "negative", r"radii must be > 0.0 everywhere; entry 3 is -0.5"),
    ("radii", "zero", r"radii must be > 0.0 everywhere; entry 3 is 0.0"),
    ("box", "nan", r"box must be finite; entry 0 is nan"),
    ("box", "zero", r"box must be > 0.0 everywhere; entry 0 is 0.0"),
    ("box", "negative", r"box must be > 0.0 everywhere; entry 0 is -"),
])
def test_packing_bad_arrays(packing, field, value, match):
    pos, radii, box = _pos_radii(packing)
    arr = {"positions": pos, "radii": radii, "box": box}[field]
    if value == "nan":
        arr[3 if field != "box" else 0] = NAN
    elif value == "inf":
        arr[3 if field != "box" else 0] = INF
    elif value == "negative":
        if field == "radii":
            arr[3] = -0.5
        else:
            arr[0] = -arr[0]
    elif value == "zero":
        arr[3 if field != "box" else 0] = 0.0
    kw = {"positions": pos, "radii": radii, "box": box}
    if value == "complex":
        kw[field] = arr + 1j
    elif value == "text":
        kw[field] = "abc"
    with pytest.raises(InvalidPackingError, match=match):
        Packing(**kw)


def test_packing_needs_two_disks():
    with pytest.raises(InvalidPackingError, match="N >= 2 disks, got N = 1"):
        Packing([[0.0, 0.0]], [0.5], [10.0, 10.0])
    with pytest.raises(InvalidPackingError, match="N >= 2 disks, got N = 0"):
        Packing(np.zeros((0, 2)), np.zeros(0), [10.0, 10.0])


@pytest.mark.parametrize("body, match", [
    ("# box 10 10\n1 1 0.5\n2 2 nan\n", r"line 3: radius must be finite and > 0, got r=nan"),
    ("# box 10 10\n1 1 0.5\n2 2 -0.5\n", r"line 3: radius must be finite and > 0, got r=-0.5"),
    ("# box 10 10\n1 1 0.5\n2 2 0\n", r"line 3: radius must be finite and > 0, got r=0.0"),
    ("# box 10 10\n1 1 0.5\ninf 2 0.5\n", r"line 3: position must be finite, got x=inf"),
    ("# box 10 10\n1 1 0.5\n", r"a packing needs N >= 2 disks, found 1 data line"),
    ("# box nan 10\n1 1 0.5\n2 2 0.5\n", r"line 1: box must be finite and > 0, got \[nan, 10.0\]"),
    ("1 1 0.5\n2 2 0.5\n", r"no '# box Lx Ly' header line"),
])
def test_load_packing_text_bad_values(tmp_path, body, match):
    p = tmp_path / "bad.txt"
    p.write_text(body)
    with pytest.raises(InvalidPackingError, match=match):
        load_packing(p)


def test_load_packing_npz_with_nan(tmp_path, packing):
    pos, radii, box = _pos_radii(packing)
    pos[5, 1] = NAN
    p = tmp_path / "bad.npz"
    np.savez(p, positions=pos, radii=radii, box=box)
    with pytest.raises(InvalidPackingError, match=r"bad.npz: positions must be finite; entry \(5, 1\) is nan"):
        load_packing(p)


# ------------------------------------------------------- generate_packing
@pytest.mark.parametrize("kwargs, match", [
    (dict(N=1, z=5.0), r"N must be an integer >= 16, got N=1$"),
    (dict(N=NAN, z=5.0), r"N must be an integer >= 16, got N=nan"),
    (dict(N="64", z=5.0), r"N must be an integer >= 16, got N='64'"),
    (dict(N=64, z=NAN), r"z must be a finite coordination number in \(0, 12\), got z=nan"),
    (dict(N=64, z=INF), r"z must be a finite coordination number in \(0, 12\), got z=inf"),
    (dict(N=64, z="5"), r"z must be a real number, got z='5' \(str\)"),
    (dict(N=64, z=5 + 1j), r"z must be a real number, got z=\(5\+1j\) \(complex\)"),
    (dict(N=64, phi=-1.0), r"phi must be finite and > 0, got phi=-1.0"),
    (dict(N=64, phi=NAN), r"phi must be finite and > 0, got phi=nan"),
    (dict(N=64, z=5.0, z_tol=NAN), r"z_tol must be > 0, got z_tol=nan"),
    (dict(N=64, z=5.0, potential=None), r"potential must be one of .*, got potential=None"),
])
def test_generate_packing_bad_arguments(kwargs, match):
    with pytest.raises(InvalidOptionError, match=match):
        generate_packing(**kwargs)


def test_generate_packing_below_jamming_is_a_named_error():
    with pytest.raises(PackingGenerationError, match=r"z = 3.5 is not reachable: z jumps from"):
        generate_packing(16, z=3.5, rng=0)


# ------------------------------------------------------- contact_network
def test_contact_network_not_a_packing(packing):
    with pytest.raises(InvalidTypeError, match="packing must be a yielding.Packing, got ndarray"):
        contact_network(np.array(packing.positions))
    with pytest.raises(TypeError):       # still a TypeError for callers that catch that
        contact_network(None)


@pytest.mark.parametrize("tol, match", [(NAN, "tol=nan"), (-1e-3, "tol=-0.001"), ("a", "tol='a'"),
                                        (1j, "tol=1j"), (INF, "tol=inf")])
def test_contact_network_bad_tol(packing, tol, match):
    with pytest.raises(InvalidOptionError, match=r"tol must be a relative tolerance in \[0, 0.1\), got " + match):
        contact_network(packing, tol=tol)


def test_contact_network_coincident_centres(packing):
    pos, radii, box = _pos_radii(packing)
    pos[1] = pos[0] + 1e-12
    with pytest.raises(DegenerateGeometryError, match=r"disks 0 and 1 have \(nearly\) coincident centres"):
        contact_network(Packing(pos, radii, box, dict(packing.meta)))


@pytest.fixture(scope="module")
def empty_net():
    """Two disks that do not touch: every disk is a rattler, no contact."""
    net = contact_network(Packing([[0.0, 0.0], [5.0, 5.0]], [0.5, 0.5], [20.0, 20.0]))
    assert net.n_contacts == 0 and net.n_particles == 0
    return net


@pytest.mark.parametrize("fn", [
    lambda n: force_space(n, 0.0), force_space_free_shear, lambda n: force_space_stress(n, np.eye(2) / 2),
    yield_stress, force_balance_matrix])
def test_empty_contact_list(empty_net, fn):
    with pytest.raises(EmptyNetworkError, match="the contact network has 0 contacts and 0 non-rattler"):
        fn(empty_net)


def test_net_forces_bad_input(net):
    f = np.ones(net.n_contacts)
    f[7] = NAN
    with pytest.raises(InvalidNetworkError, match=r"f must be finite; entry 7 is nan"):
        net.net_forces(f)
    with pytest.raises(InvalidNetworkError, match=rf"f must have shape \({net.n_contacts},\); got \(3,\)"):
        net.net_forces(np.ones(3))
    with pytest.raises(InvalidNetworkError, match="f must hold real numbers; got complex values"):
        net.net_forces(np.ones(net.n_contacts) * 1j)


# ------------------------------------------------------------ force spaces
@pytest.mark.parametrize("tau, shown", BAD_TAUS)
def test_force_space_tau_not_a_finite_number(net, ys, tau, shown):
    with pytest.raises(InvalidStressError, match=r"tau must be a finite real number; got " + shown):
        force_space(net, tau, interval=ys)


@pytest.mark.parametrize("frac", [1.0001, -3.0])
def test_force_space_infeasible_stress_names_tau_and_interval(net, ys, frac):
    tau = frac * ys.tau_m
    with pytest.raises(InfeasibleStressError) as info:
        force_space(net, tau, interval=ys)
    e = info.value
    assert e.tau == tau and e.tau_max == ys.tau_max and e.tau_min == ys.tau_min
    assert f"tau = {tau!r} is outside the feasible interval [{ys.tau_min:.12g}, {ys.tau_max:.12g}]" in str(e)


@pytest.mark.parametrize("interval, match", [
    ((NAN, 1.0), r"interval must be finite with tau_min <= tau_max; got \(nan, 1.0\)"),
    ((0.5, -0.5), r"got \(0.5, -0.5\)"),
    ("ab", r"interval must hold two real numbers; got 'ab'"),
    (3.0, r"interval must be a YieldStress or a pair"),
])
def test_force_space_bad_interval(net, interval, match):
    with pytest.raises(InvalidStressError, match=match):
        force_space(net, 0.0, interval=interval)


@pytest.mark.parametrize("sigma, match", [
    ([[NAN, 0.0], [0.0, 0.5]], r"sigma must be finite; entry \(0, 0\) is nan"),
    ([[INF, 0.0], [0.0, 0.5]], r"sigma must be finite; entry \(0, 0\) is inf"),
    (np.eye(2) * (0.5 + 1j), r"sigma must hold real numbers; got complex values"),
    ("x", r"sigma must be an array of float64 numbers; got str .*'x'"),
    ([1.0, 2.0, 3.0], r"sigma must have shape \(2, 2\); got \(3,\)"),
    ([[0.5, 0.2], [0.0, 0.5]], r"sigma must be symmetric .*sigma_xy = .*0.2.*sigma_yx = .*0.0"),
])
def test_force_space_stress_bad_sigma(net, sigma, match):
    with pytest.raises(InvalidStressError, match=match):
        force_space_stress(net, sigma)


def test_force_space_stress_infeasible_is_empty_then_named_errors(net):
    # a shear stress far beyond tau_m: the polytope is built, is empty, and
    # everything asked of it says so with a named error
    P = force_space_stress(net, [[0.5, 10.0], [10.0, 0.5]])
    assert P.is_empty and P.dim == -1
    with pytest.raises(InfeasiblePolytopeError, match="the polytope is empty"):
        P.chebyshev_center()
    with pytest.raises(InfeasiblePolytopeError, match="is empty: nothing to sample"):
        polytope.sample(P, n_steps=10)


def test_network_with_nan_field_is_refused(net):
    import dataclasses
    bad = np.array(net.normal)
    bad[4] = NAN
    broken = dataclasses.replace(net, normal=bad)
    with pytest.raises(InvalidNetworkError, match=r"network.normal must be finite; entry \(4, 0\) is nan"):
        force_space_free_shear(broken)
    with pytest.raises(InvalidNetworkError, match="network must be a ContactNetwork"):
        force_space(None, 0.0, interval=(0.0, 0.0))


def test_stress_tensor_nan_forces(net):
    f = np.ones(net.n_contacts)
    f[2] = INF
    with pytest.raises(InvalidNetworkError, match=r"f must be finite; entry 2 is inf"):
        stress_tensor(net, f)


# ------------------------------------------------------------ yield_stress
@pytest.mark.parametrize("kw, exc, match", [
    (dict(zero_tol=NAN), InvalidOptionError, r"zero_tol must be a finite non-negative number; got nan"),
    (dict(zero_tol="a"), InvalidOptionError, r"zero_tol must be a finite non-negative number; got 'a'"),
    (dict(zero_tol=-1.0), InvalidOptionError, r"zero_tol .* got -1.0"),
    (dict(cross_check_rtol=NAN), InvalidOptionError, r"cross_check_rtol must be .*; got nan"),
    (dict(cross_check="scipy"), InvalidOptionError, r"cross_check must be a sequence .* got the string 'scipy'"),
    (dict(backend="foo"), InvalidPolytopeError, r"backend must be one of .*, got backend='foo'"),
    (dict(cross_check=("foo",)), InvalidPolytopeError, r"got backend='foo'"),
])
def test_yield_stress_bad_options(net, kw, exc, match):
    with pytest.raises(exc, match=match):
        yield_stress(net, **kw)


def test_yield_stress_empty_force_space_says_why():
    net = contact_network(load_packing(DATA / "force_empty_N256.npz"))
    with pytest.raises(EmptyForceSpaceError, match=r"feasible sigma_xx - sigma_yy is \[.*\], which excludes 0"):
        yield_stress(net)


# ---------------------------------------------------------------- Polytope
@pytest.mark.parametrize("A, b, match", [
    ([[1.0, NAN]], [1.0], r"A must be finite, got A\[0, 1\]=nan"),
    ([[1.0, INF]], [1.0], r"A must be finite, got A\[0, 1\]=inf"),
    ([[1.0, 1.0]], [INF], r"b must be finite; entry 0 is inf"),
    ([[1.0, 1.0]], [NAN], r"b must be finite; entry 0 is nan"),
    ([[1.0, 1.0]], ["a"], r"b must be an array of float64 numbers; got list"),
    ([[1.0, 1j]], [1.0], r"A must hold real numbers; got complex values"),
    ([1.0, 1.0], [1.0], r"A must be 2-dimensional; got shape \(2,\)"),
    ([[1.0, 1.0]], [1.0, 2.0], r"b must have shape \(1,\) .* got b with shape \(2,\)"),
    (np.zeros((1, 0)), [1.0], r"A must have at least one column, got A with shape \(1, 0\)"),
])
def test_polytope_bad_arrays(A, b, match):
    with pytest.raises(InvalidPolytopeError, match=match):
        Polytope(A, b)


def test_polytope_bad_tol():
    with pytest.raises(InvalidPolytopeError, match=r"tol must be a finite real number > 0.0 and < 1.0; got nan"):
        Polytope([[1.0, 1.0]], [1.0], tol=NAN)


@pytest.fixture(scope="module")
def simplex():
    return Polytope([[1.0, 1.0, 1.0]], [1.0])


@pytest.mark.parametrize("method", ["maximize", "minimize"])
@pytest.mark.parametrize("c, match", [
    ([NAN, 0, 0], r"c must be finite; entry 0 is nan"), ([0, INF, 0], r"c must be finite; entry 1 is inf"),
    ([1, 0], r"c must have shape \(3,\); got \(2,\)"), ("abc", r"c must be an array of float64 numbers; got str")])
def test_polytope_objective(simplex, method, c, match):
    with pytest.raises(InvalidPolytopeError, match=match):
        getattr(simplex, method)(c)


@pytest.mark.parametrize("call, match", [
    (lambda P: P.maximize([1, 0, 0], backend="x"), r"backend must be one of .*, got backend='x'"),
    (lambda P: P.chebyshev_center(backend=3), r"got backend=3"),
    (lambda P: P.facet_bounds(backend=None), r"got backend=None"),
    (lambda P: P.contains([NAN, 0, 0]), r"x must be finite; entry 0 is nan"),
    (lambda P: P.contains([1, 0, 0], tol=NAN), r"tol must be a finite real number >= 0.0; got nan"),
    (lambda P: P.residuals([INF, 0, 0]), r"x must be finite; entry 0 is inf"),
    (lambda P: P.project([0, NAN, 0]), r"x must be finite; entry 1 is nan"),
    (lambda P: P.projection([1, 0, 0], eps=NAN), r"eps must be a finite real number > 0.0; got nan"),
    (lambda P: P.projection([1, 0, 0], max_iter=0), r"max_iter must be an integer >= 1; got 0"),
])
def test_polytope_methods_bad_input(simplex, call, match):
    with pytest.raises(InvalidPolytopeError, match=match):
        call(simplex)


def test_empty_polytope_named_errors():
    E = Polytope([[1.0, 1.0]], [-1.0])
    assert E.is_empty and E.dim == -1
    assert E.maximize([1.0, 0.0]).status is polytope.LPStatus.INFEASIBLE
    for call in (E.chebyshev_center, E.facet_bounds, lambda: E.project([0.0, 0.0])):
        with pytest.raises(InfeasiblePolytopeError, match="empty"):
            call()
    with pytest.raises(InfeasiblePolytopeError, match=r"the polytope \(n=2\) is empty"):
        polytope.sample(E)


def test_unbounded_polytope_refused_by_sample():
    U = Polytope([[1.0, -1.0]], [0.0])
    assert U.chebyshev_center().status is polytope.LPStatus.UNBOUNDED
    with pytest.raises(UnboundedPolytopeError, match="is unbounded"):
        polytope.sample(U, n_steps=10)


# ---------------------------------------------------------- polytope.sample
@pytest.mark.parametrize("kw, exc, match", [
    (dict(P=None), SamplingError, r"P must be a polytope.Polytope; got NoneType"),
    (dict(chains=0), SamplingError, r"chains must be an integer >= 1 or None; got 0"),
    (dict(n_steps=10.5), SamplingError, r"n_steps must be an integer >= 0 or None; got 10.5 \(float\)"),
    (dict(time_budget=NAN), SamplingError, r"time_budget must be a finite real number > 0.0 or None; got nan"),
    (dict(time_budget=-1.0), SamplingError, r"time_budget must be .*; got -1.0"),
    (dict(time_budget="1"), SamplingError, r"time_budget must be a finite real number > 0.0 or None; got '1' \(str\)"),
    (dict(time_budget=1j), SamplingError, r"time_budget must be a finite real number > 0.0 or None; got 1j \(complex\)"),
    (dict(target_rel_error=INF), SamplingError, r"target_rel_error must be a finite real number > 0.0 or None; got inf"),
    (dict(method="xx"), SamplingError, r"method must be 'auto' or one of .*; got 'xx'"),
    (dict(state=[NAN, 0.0, 0.0]), StartPointError, r"start points must be finite"),
    (dict(state=[2.0, 0.0, 0.0]), StartPointError, r"start point 0 is outside the polytope"),
    (dict(rounding=np.full((2, 2), NAN), n_steps=10), SamplingError, r"rounding matrix must be finite"),
])
def test_sample_bad_arguments(simplex, kw, exc, match):
    P = kw.pop("P", simplex)
    with pytest.raises(exc, match=match):
        polytope.sample(P, **kw)


# ---------------------------------------------------------------- analysis
@pytest.fixture(scope="module")
def fake_result():
    return NS(mean_sq_distance=1.0, mean_sq_distance_stderr=0.01, rhat=1.0, ess=1000.0,
              converged=True, dim=10, n_samples=100, n_steps=1000, chains=4, method="chr",
              cpu_time=1.0, wall_time=1.0, observables={}, mean=np.ones(40), mean_stderr=np.full(40, 0.01))


PHI = np.linspace(0, np.pi, 40, endpoint=False)
FBAR = NS(mean=np.ones(40), stderr=np.full(40, 0.01))


@pytest.mark.parametrize("tau, shown", BAD_TAUS[:5])
@pytest.mark.parametrize("call", [
    lambda r, t: an.size_row(r, t),
    lambda r, t: an.fit_b2(FBAR, PHI, t),
    lambda r, t: an.fourier_coefficients(FBAR, PHI, tau=t),
    lambda r, t: an.fbar_truncated(PHI, t, 0.1),
    lambda r, t: an.min_over_phi(t, 0.1),
    lambda r, t: an.ellipse_L(0.1, 1.0, t),
])
def test_analysis_tau_not_a_finite_number(fake_result, call, tau, shown):
    with pytest.raises(InvalidInputError, match=r"(tau|tau_m) must be finite, a real number; got " + shown):
        call(fake_result, tau)


@pytest.mark.parametrize("call, match", [
    (lambda: an.default_taus(NAN), r"tau_m must be finite and > 0; got nan"),
    (lambda: an.default_taus("0.1"), r"tau_m must be finite and > 0; got '0.1' \(str\)"),
    (lambda: an.ellipse_L(np.array([0.1, NAN]), 1.0, 0.5), r"tau must be finite"),
    (lambda: an.ellipse_L(0.1, 1.0, -0.5), r"ellipse_L needs L_m >= 0 and tau_m > 0; got L_m=1.0, tau_m=-0.5"),
    (lambda: an.fit_ellipse(np.array([0, 0.1, 0.2]), np.array([1, NAN, 0.5]), np.full(3, 0.01)),
     r"L2 must be finite; entry 1 is nan$"),
    (lambda: an.fit_ellipse(np.array([0, 0.1, 0.2]), np.array([1, 0.9, 0.5]), np.full(3, 0.01), tau_m_exact=NAN),
     r"tau_m_exact must be finite, a real number; got nan"),
    (lambda: an.tau_m_prediction(NAN), r"z must be finite"),
    (lambda: an.tau_m_prediction(0.0), r"z must be > 0"),
    (lambda: an.L_m_prediction(NAN, 5.0), r"N must be finite"),
    (lambda: an.L_m_prediction(-5, 5.0), r"N must be > 0"),
    (lambda: an.threshold_name(NAN), r"threshold must be finite"),
    (lambda: an.z_eff_from_counts(NAN, 0.1, 10, 5), r"n_broken must be finite"),
    (lambda: an.pool_chunks([]), r"pool_chunks needs at least one result"),
    (lambda: an.angle_labels(np.array([0.1, NAN]), 8), r"phi must be finite; entry 1 is nan$"),
    (lambda: an.angle_labels(PHI, "8"), r"n_bins must be an integer >= 1; got '8'"),
    (lambda: an.force_edges(NAN), r"f_max must be finite and > zero_threshold=0.001; got nan"),
    (lambda: an.force_edges(zero_threshold=INF), r"zero_threshold must be finite and > 0; got inf"),
    (lambda: an.fbar_binned(NS(mean=np.full(8, NAN), stderr=np.ones(8)), PHI[:8]), r"fbar.mean is not finite"),
    (lambda: an.limit_curve(np.array([NAN])), r"phi must be finite"),
    (lambda: an.fit_proportional([1, 2, NAN], [1, 2, 3]), r"x must be finite; entry 2 is nan$"),
    (lambda: an.combine_estimates([1.0, NAN], [0.1, 0.1]), r"values must be finite; entry 1 is nan$"),
    (lambda: an.combine_estimates([], []), r"values must hold at least one estimate; got none"),
    (lambda: an.threshold_observables((NAN,)), r"thresholds must be finite"),
    (lambda: an.size_from_l2(-1.0, 0.1), r"L2 must be >= 0.0 everywhere; entry 0 is -1.0$"),
    (lambda: an.size_sweep([]), r"size_sweep needs at least one"),
    (lambda: an.convergence_table([]), r"convergence_table needs at least one result"),
])
def test_analysis_bad_input(call, match):
    with pytest.raises(InvalidInputError, match=match):
        call()


def test_analysis_nan_in_a_sample_result(fake_result):
    bad = NS(**{**vars(fake_result), "mean_sq_distance": NAN})
    with pytest.raises(InvalidInputError, match=r"L2 must be finite"):
        an.size_row(bad, 0.1)
    with pytest.raises(InvalidInputError, match=r"result has no attribute 'mean_sq_distance' .*NoneType"):
        an.size_row(None, 0.1)
    with pytest.raises(InvalidInputError, match=r"forces must be finite; entry 0 is nan$"):
        an.z_eff_from_forces(np.array([NAN, 1.0]),
                             NS(n_contacts=2, n_particles=1, pairs=np.array([[0, 1], [0, 1]])))


# ---------------------------------------------------- paper_figs CLI options
@pytest.mark.parametrize("argv, match", [
    (["--time-per-task", "nan"], "--time-per-task must be > 0 seconds, got nan"),
    (["--time-per-task", "inf"], "--time-per-task must be > 0 seconds, got inf"),
    (["--time-per-task", "-1"], "--time-per-task must be > 0 seconds, got -1.0"),
    (["--time-per-task", "abc"], "invalid float value: 'abc'"),
    (["--jobs", "0"], "--jobs must be >= 1, got 0"),
    (["--jobs", "1.5"], "invalid int value: '1.5'"),
    (["--seed", "-3"], "--seed must be >= 0, got -3"),
    (["--seed", "nan"], "invalid int value: 'nan'"),
    (["fig9"], r"unknown figure\(s\) \['fig9'\]"),
])
def test_paper_figs_cli_bad_options(capsys, argv, match):
    from paper_figs.cli import parse_args
    with pytest.raises(SystemExit) as info:
        parse_args(argv)
    assert info.value.code == 2          # argparse's "bad options" exit status
    import re
    assert re.search(match, capsys.readouterr().err)


@pytest.mark.parametrize("kw, match", [
    (dict(N=NAN), r"N must be an integer >= 8; got nan \(float\)"),
    (dict(N=4), r"N must be an integer >= 8; got 4$"),
    (dict(chains=NAN), r"chains must be an integer >= 1; got nan \(float\)"),
    (dict(seed=-1), r"seed must be an integer >= 0; got -1$"),
    (dict(z_values=(NAN,)), r"z_values entries must be a finite real number > 4.0 and <= 7.0; got nan"),
    (dict(tau_fractions=(0.0, NAN)), r"tau_fractions entries must be a finite real number >= 0.0 and <= 1.0; got nan"),
    (dict(time_per_task=INF), r"time_per_task must be > 0 seconds; got inf"),
    (dict(target_rel_error=NAN), r"target_rel_error must be a finite real number > 0.0 and < 1.0; got nan"),
])
def test_paper_figs_config_bad_values(kw, match):
    from paper_figs.run.config import default_config
    with pytest.raises(ConfigError, match=match):
        default_config(**kw)


def test_paper_figs_main_returns_2_on_bad_cache_dir(tmp_path, capsys):
    from paper_figs.cli import main
    f = tmp_path / "a_file"
    f.write_text("x")
    assert main(["--cache-dir", str(f / "sub"), "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    assert "cache_dir" in capsys.readouterr().err


# ------------------------------------------------- no half-written files
def _leftovers(d: Path, keep):
    return sorted(p.name for p in d.iterdir() if p.name not in keep)


@pytest.mark.parametrize("suffix", [".npz", ".txt"])
def test_failed_packing_save_keeps_the_old_file(tmp_path, monkeypatch, packing, suffix):
    path = tmp_path / f"p{suffix}"
    write_packing(path, packing)
    before = path.read_bytes()
    other = Packing(np.array(packing.positions) * 0.5, packing.radii, packing.box)

    def boom(fd):
        raise OSError("injected: disk full")

    # the failure comes after the new content was written to the temporary file
    monkeypatch.setattr(os, "fsync", boom)
    with pytest.raises(OSError, match="injected"):
        write_packing(path, other)
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert load_packing(path) == packing
    assert _leftovers(tmp_path, {path.name}) == []


def test_failed_packing_save_midway_keeps_the_old_file(tmp_path, monkeypatch, packing):
    path = tmp_path / "p.npz"
    write_packing(path, packing)
    before = path.read_bytes()

    def half_write(fh, **arrays):     # writes some bytes, then fails
        fh.write(b"PK\x03\x04partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez", half_write)
    with pytest.raises(KeyboardInterrupt):
        write_packing(path, packing)
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert _leftovers(tmp_path, {path.name}) == []


def test_failed_cache_write_keeps_the_old_entry(tmp_path, monkeypatch):
    from paper_figs.run.cache import Cache
    cache = Cache(tmp_path / "c")
    inputs = {"kind": "test", "x": 1}
    final = cache.store("k" * 40, inputs, {"a": np.arange(3.0)})
    before = final.read_bytes()

    def boom(src, dst):
        raise OSError("injected: rename failed")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="injected"):
        cache.store("k" * 40, inputs, {"a": np.arange(5.0)})
    monkeypatch.undo()
    assert final.read_bytes() == before
    assert _leftovers(cache.root, {final.name}) == []
    fresh = Cache(tmp_path / "c")
    assert np.array_equal(fresh.load("k" * 40, inputs)["a"], np.arange(3.0))
