"""The paper's claims against a build: one row per claim, each a consistency check, a test, a
measured size or a derivation, with its criterion in words; and the verdicts of several builds
side by side.

Kinds of row (column ``kind``):

``consistency check``
    Follows from the constraints of the force space whatever the packing: the length-weighted
    Fourier moments ``(1, 2 tau, 0)`` (:func:`analysis.stress_fourier_identity`), at most
    ``2 N_p + 1`` non-zero forces at an LP vertex (``z_vertex <= 4 + 2/N_p``), ``tau < 1`` for
    frictionless disks (``|tau| = |sum f l sin 2phi| / sum f l <= 1`` for ``f >= 0``).  Its
    verdict is ``holds`` or ``FAILS`` (a bug, not physics).
``test``
    A physical claim of the paper, decided by the stated criterion on packing means with their
    two-level errors (:mod:`analysis.two_level`) where the figure samples several packings;
    rows on one packing say so.
``size``
    A law the paper calls approximate (the ellipse): its deviation is reported as a size (rms and
    largest, in %) against the paper's "approximate".
``derivation``
    A result of the theory's truncation (the 2/3 bound), computed, not measured.

Snoeijer, Ellenbroek, Vlugt and van Hecke, PRL 96, 098001 (2006), doi:10.1103/PhysRevLett.96.098001.
"""

from __future__ import annotations

import math

from .numbers import APPROX_MARGIN, fmt

__all__ = ["claims_table", "compare_claims", "COLUMNS", "CHECK", "TEST", "SIZE", "DERIVATION",
           "IDENTITY_TOL"]

CHECK, TEST, SIZE, DERIVATION = "consistency check", "test", "size", "derivation"
#: The columns of the claims table (report.md and claims.csv).
COLUMNS = ("claim", "kind", "paper", "package", "N", "K", "agree", "criterion")
#: Largest residual of the stress identity a consistency check accepts: the equality tolerance of
#: the force spaces (polytope.Polytope.contains); a sampled network's own is ~1e-13.
IDENTITY_TOL = 1e-9
#: The eps = 1 - tau/tau_m at which the sharpness of the drop of z_eff is reported.
SHARPNESS_EPS = (1e-2, 1e-3, 1e-4)
DASH = "\u2014"


def _verdict(value, err, target, *, margin=APPROX_MARGIN, n_sigma=3.0) -> str:
    """``yes`` within n_sigma errors of target, ``approximately`` within margin x |target|, else ``no``."""
    if value is None or not math.isfinite(value):
        return "no value"
    if err is not None and math.isfinite(err) and abs(value - target) <= n_sigma * err:
        return "yes"
    scale = abs(target) if target != 0 else 1.0
    return "approximately" if abs(value - target) <= margin * scale else "no"


def _pm(v, e, digits=3) -> str:
    if e is None or not math.isfinite(float(e)):
        return fmt(v, digits)
    return f"{fmt(v, digits)} \u00b1 {fmt(e, 2)}"


def _row(claim, kind, paper, package, N, agree, criterion, K=1) -> dict:
    return dict(claim=claim, kind=kind, paper=paper, package=package, N=N, K=K, agree=agree,
                criterion=criterion)


def _t_limit(K) -> float:
    """The |pull| of a packing mean over K packings that has the tail probability of 3 normal sigma
    (0.27 %, two-sided) under the t distribution with K - 1 degrees of freedom (3 for K = 1: a
    sampling error, normal)."""
    from scipy.stats import norm, t

    return float(t.ppf(norm.cdf(3.0), int(K) - 1)) if int(K) >= 2 else 3.0


def _k_text(K) -> str:
    """Packings per state point: one number, or the range ``lo-hi`` when it varies."""
    import numpy as np

    k = np.atleast_1d(np.asarray(K, dtype=int))
    return str(int(k.min())) if k.min() == k.max() else f"{int(k.min())}-{int(k.max())}"


def _holds(ok: bool) -> str:
    return "holds" if ok else "FAILS"


# ------------------------------------------------------------------ Fig. 4: scalings, ellipse, vertex

def _claims_scaling(t4, N) -> list:
    rows = [_tau_m_scaling_row(t4, N), _size_scaling_row(t4, N), _ellipse_row(t4, N)]
    return rows + _vertex_checks(t4, N)


def _tau_m_scaling_row(t4, N) -> dict:
    laws = t4["cd_scaling_fits"].set_index("law")
    if "tau_m_spread_fit" in t4 and len(t4["tau_m_spread_fit"]):
        f, sp = t4["tau_m_spread_fit"].iloc[0], t4["tau_m_spread"]
        K, A, e = int(sp["n_packings"].min()), float(f["A"]), float(f["A_stderr_scaled"])
        how = (f"A fitted to the exact tau_m (LP) of {int(sp['n_packings'].sum())} packings over {int(f['n_z'])} "
               f"z, each weighted by its z's packing sd (a two-level error without a sampling part; "
               f"chi2/dof {fmt(f['chi2_dof'], 3)})")
    else:
        f = laws.loc["tau_m_exact = A 2(z-4)/z"]
        K, A, e = 1, float(f["A"]), float("nan")
        how = "A fitted to the exact tau_m (LP) of one packing per z: no packing spread, no error"
    return _row("yield stress scaling", TEST, "tau_m ~ 2(z-4)/z (A = 1)", f"A = {_pm(A, e)}", N,
                _verdict(A, e, 1.0), f"yes if |A - 1| <= 3 sigma, approximately if within "
                f"{100 * APPROX_MARGIN:g} %; {how}", K)


def _size_scaling_row(t4, N) -> dict:
    """L_m ~ sqrt(N(z-4)) from the packing means over z (cd_scaling_mean_fit) when there are several
    packings, else from the build's own packing of each z."""
    crit = (f"yes if one A describes every z (chi2/dof <= 3) and |A - 1| <= 3 sigma, approximately if "
            f"within {100 * APPROX_MARGIN:g} %")
    m = t4.get("cd_scaling_mean_fit")
    if m is not None and len(m):
        f = m.iloc[0]
        A, K = float(f["A"]), int(f["K_min"])
        one_A = not (f["dof"] > 0 and f["chi2_dof"] > 3)
        e = float(f["A_stderr_scaled"]) if one_A else float("nan")
        agree = _verdict(A, e, 1.0) if one_A else "no (one A does not describe every z)"
        return _row("size scaling", TEST, "L_m ~ sqrt(N(z-4)) (A = 1)", f"A = {_pm(A, e)} (chi2/dof "
                    f"{fmt(f['chi2_dof'], 3)})", N, agree,
                    f"{crit}; packing means of L_m / sqrt(N'(z-4)) over {int(f['n_points'])} z with their "
                    "two-level errors", K)
    f = t4["cd_scaling_fits"].set_index("law").loc["L_m = A sqrt(N(z-4))"]
    A, e = float(f["A"]), float(f["A_stderr_scaled"])
    return _row("size scaling", TEST, "L_m ~ sqrt(N(z-4)) (A = 1)", f"A = {_pm(A, e)}", N, _verdict(A, e, 1.0),
                f"{crit}; ellipse-fit L_m of one packing per z ({int(f['n_points'])} z): no packing spread")


def ellipse_deviations(fits, points):
    """The deviation of every sampled packing's L(tau) from its own fitted ellipse.

    Parameters
    ----------
    fits : DataFrame
        Fig. 4's ``a_ellipse_fits`` (``z_target, seed, L_m, tau_m_fit, chi2_dof``).
    points : DataFrame
        Fig. 4's ``a_L_of_tau`` (``z`` the target z, ``seed, tau, L, L_stderr, endpoint``).

    Returns
    -------
    DataFrame
        One row per packing: ``z_target, seed, n_points``, ``rms`` and ``largest`` of
        ``|L - L_m sqrt(1 - (tau/tau_m)^2)| / L_m`` over its sampled points below the fitted tau_m,
        ``rms_stderr`` (the sampling errors of L propagated), ``chi2_dof``.
    """
    import numpy as np
    import pandas as pd

    out = []
    for f in fits.itertuples():
        p = points[np.isclose(points["z"], f.z_target) & (points["seed"] == f.seed)
                   & ~points["endpoint"].astype(bool)]
        p = p[np.isfinite(p["L"]) & (p["tau"] < f.tau_m_fit)]
        if not len(p) or not (np.isfinite(f.L_m) and f.L_m > 0):
            continue
        d = (p["L"].to_numpy(float) - f.L_m * np.sqrt(1.0 - (p["tau"].to_numpy(float) / f.tau_m_fit) ** 2)) / f.L_m
        s = p["L_stderr"].to_numpy(float) / f.L_m
        rms = float(np.sqrt(np.mean(d ** 2)))
        se = float(np.sqrt(np.sum((d * s) ** 2)) / (d.size * rms)) if rms > 0 else float("inf")
        out.append(dict(z_target=float(f.z_target), seed=f.seed, n_points=int(d.size), rms=rms, rms_stderr=se,
                        largest=float(np.abs(d).max()), chi2_dof=float(f.chi2_dof)))
    return pd.DataFrame(out)


def _ellipse_row(t4, N) -> dict:
    import numpy as np
    from analysis.packing_average import packing_mean

    dev = ellipse_deviations(t4["a_ellipse_fits"], t4["a_L_of_tau"])
    paper = "(L/L_m)^2 + (tau/tau_m)^2 = 1, approximately; most accurate for z < 5"
    if not len(dev):
        return _row("ellipse law", SIZE, paper, "no fit with points below tau_m", N, "no value", "a_ellipse_fits", DASH)
    m = packing_mean(dev, "rms", by=("z_target",), stderr={"rms": "rms_stderr"})
    big = dev.groupby("z_target")["largest"].max()
    parts = [f"z = {r.z_target:g}: rms {_pm(100 * r.mean, 100 * r.mean_error, 2)} %, largest "
             f"{fmt(100 * big[r.z_target], 2)} %" for r in m.itertuples()]
    c2 = dev["chi2_dof"].to_numpy(float)
    c2 = c2[np.isfinite(c2)]
    low, high = m[m["z_target"] < 5.0 - 1e-9]["mean"], m[m["z_target"] >= 5.0 - 1e-9]["mean"]
    order = (f"; mean rms {fmt(100 * low.mean(), 2)} % at z < 5 against {fmt(100 * high.mean(), 2)} % at z >= 5"
             if len(low) and len(high) else "")
    largest = float(dev["largest"].max())
    exact = ("untested: no fit has a degree of freedom" if not len(c2)
             else "not exact" if c2.max() > 3 else "exact within the errors")
    agree = f"approximately ({exact})" if largest <= APPROX_MARGIN else f"no ({exact})"
    chi = f"; chi2/dof of the fits {fmt(c2.min(), 3)} to {fmt(c2.max(), 3)}" if len(c2) else ""
    return _row("ellipse law", SIZE, paper, "; ".join(parts) + order + chi, N, agree,
                "the size of |L - L_ellipse| / L_m over each packing's sampled tau below its fitted tau_m "
                "(rms: packing mean with its two-level error; largest: over all packings); approximately "
                f"if the largest is within {100 * APPROX_MARGIN:g} %; exact if every fit has chi2/dof <= 3",
                _k_text(m["K"].to_numpy()))


def _vertex_checks(t4, N) -> list:
    """The counting bound on the LP vertex and tau < 1, over every packing whose tau_m the build solved."""
    import numpy as np

    per = t4.get("tau_m_spread_packings")
    if per is None or not len(per):
        return []
    zv, n_p = per["z_vertex_at_tau_m"].to_numpy(float), per["N_particles"].to_numpy(float)
    bound = 4.0 + 2.0 / n_p
    ok = bool(np.all(zv <= bound + 1e-12))
    top = float(np.max(zv - 4.0))
    tau = np.maximum(per["tau_m_exact"].to_numpy(float), -per["tau_min_exact"].to_numpy(float))
    K = _k_text(per.groupby("z_target").size().to_numpy())
    return [_row("z = 4 at the LP vertex (counting)", CHECK,
                 "z_c = 4 at tau_m (isostatic)", f"z_vertex(tau_m) = {fmt(zv.min(), 4)} to {fmt(zv.max(), 4)} over "
                 f"{zv.size} packings (largest z_vertex - 4 = {fmt(top, 3)})", N, _holds(ok),
                 "a vertex of F has at most rank(A) = 2 N_p + 1 non-zero forces, so z_vertex <= 4 + 2/N_p "
                 "for every packing (the yield LP's optimal vertex)", K),
            _row("tau_m < 1 (frictionless)", CHECK, "tau_m <= 2/3 (second-order bound)",
                 f"largest |tau| at the ends of the interval {fmt(float(tau.max()), 4)} over {tau.size} packings",
                 N, _holds(bool(np.all(tau < 1.0))),
                 "|tau| = |sum f l sin 2phi| / sum f l <= 1 for f >= 0, with equality only if every force "
                 "lay along phi = pi/4: the exact bound of frictionless disks", K)]


def _claims_yield_point(t4, N) -> list:
    import numpy as np

    every = t4["a_L_of_tau"]
    allp = every[every["endpoint"].astype(bool)]
    dims = "; ".join(f"z = {z:g}: " + ", ".join(str(int(d)) for d in g["dim"].fillna(0))
                     for z, g in allp.groupby("z"))
    Kz = allp.groupby("z").size().to_numpy()
    return [_row("F_tau at tau_m", TEST, "a single force network (L = 0)",
                 f"dimension of the optimal face per packing: {dims}", N,
                 "yes" if np.all(allp["dim"].fillna(0) == 0) else "no (a face on some packing)",
                 "yes if the optimal face of the yield LP has dimension 0 on every sampled packing "
                 "(a_L_of_tau, endpoint rows)", _k_text(Kz))]


# ------------------------------------------------------------------ the yield figure: z_eff near tau_m

def _claims_sharpness(ty, N) -> list:
    """z_eff at eps = 1e-2, 1e-3, 1e-4 (those the build has) and the share of the drop left there."""
    import numpy as np

    d = ty["b_z_eff_of_eps"]
    have = [e for e in SHARPNESS_EPS if np.isclose(d["eps"], e, rtol=1e-6, atol=0).any()]
    lacks = [e for e in SHARPNESS_EPS if e not in have]
    parts, sharp = [], []
    for z, g in d.groupby("z_target"):
        at = lambda e: g[np.isclose(g["eps"], e, rtol=1e-6, atol=0)]  # noqa: E731
        top, face = at(1.0), g[g["eps"] == 0]
        if not (len(top) and len(face)):
            continue
        z0, z1 = float(top["z_eff"].iloc[0]), float(face["z_eff"].iloc[0])
        drop = z0 - z1
        txt = [f"{fmt(z0, 4)} at tau = 0"]
        for e in have:
            r = at(e)
            v, se = float(r["z_eff"].iloc[0]), float(r["z_eff_stderr"].iloc[0])
            txt.append(f"{fmt(v, 4)} at eps = {e:g} ({fmt(100 * (v - z1) / drop, 2)} % of the drop left)")
            if e == SHARPNESS_EPS[0]:
                sharp.append(v - z1 - drop / 2 > 3 * se)
        txt.append(f"{fmt(z1, 4)} at tau_m")
        parts.append(f"z = {z:g}: " + ", ".join(txt))
    if not parts:
        return []
    missing = f"; no ensemble at eps = {', '.join(f'{e:g}' for e in lacks)} in this build" if lacks else ""
    agree = ("yes" if sharp and all(sharp) else "no") if len(sharp) == len(parts) else "no value"
    return [_row("z_eff at yield", TEST, "drops sharply to z_c = 4 at tau_m", "; ".join(parts) + missing, N, agree,
                 f"sharp: more than half of the drop from z_eff(tau = 0) to z_eff(tau_m) is left at eps = 1 - "
                 f"tau/tau_m = {SHARPNESS_EPS[0]:g} (by 3 sampling errors); f < "
                 f"{fmt(float(d['threshold'].iloc[0]))} <f> counts as broken; one packing per z (the yield figure's)")]


# ------------------------------------------------------------------ Fig. 3: the Fourier coefficients

def _claims_fourier(t3, N) -> list:
    d = t3["ef_fourier"]
    rows = _identity_check(d, N)
    d = d[d["converged"].astype(bool)]
    if not len(d):
        return rows + [_row("fbar Fourier series", TEST, "a_0 = 1, a_1 = 2 tau, b_1 = 0", "no converged ensemble",
                            N, "no value", "ef_fourier", DASH)]
    for col, target, claim, paper in (("a0", 1.0, "a_0", "a_0 = 1"),
                                      ("a1_over_2tau", 1.0, "a_1", "a_1 = 2 tau"),
                                      ("b1", 0.0, "b_1", "b_1 = 0 (symmetry of simple shear)")):
        r = _coefficient_row(d, col, target, claim, paper, N)
        if r is not None:
            rows.append(r)
    return rows + _b2_rows(t3, N)


def _identity_check(d, N) -> list:
    import numpy as np

    if "identity_residual" not in d:
        return []
    r = d["identity_residual"].to_numpy(float)
    K = _k_text(d.groupby(["z_target", "tau_target"]).size().to_numpy())
    return [_row("stress identity of fbar (length-weighted)", CHECK,
                 "a_0 = 1, a_1 = 2 tau, b_1 = 0 (from the stress, Eq. 2)",
                 f"largest |residual| {fmt(float(np.max(r)), 2)} over {r.size} ensembles", N,
                 _holds(bool(np.all(r <= IDENTITY_TOL))),
                 "the stress rows fix the moments of f l/<l>: (<g>, 2<g sin 2phi>, 2<g cos 2phi>) = (1, 2 tau, 0) "
                 f"for every force network (analysis.stress_fourier_identity); holds if within {IDENTITY_TOL:g}", K)]


def _coefficient_row(d, col, target, claim, paper, N):
    """A plain coefficient of the free fit against the paper's value, on packing means."""
    import numpy as np

    v, p, K, how = _fourier_pulls(d, col, target)
    ok = np.isfinite(v) & np.isfinite(p)
    if not ok.any():
        return None
    lim = _t_limit(int(np.min(K[ok])))
    what = "a_1/(2 tau)" if col == "a1_over_2tau" else claim
    value = f"{what} = {fmt(v[ok].min(), 4)} to {fmt(v[ok].max(), 4)}; largest |pull| {fmt(np.abs(p[ok]).max(), 3)}"
    parts = _deviation_parts(d, col)
    zs = ", ".join(f"{z:g}" for z in sorted(d["z_target"].unique()))
    return _row(f"fbar: {claim}", TEST, paper, value + parts, N, "yes" if np.abs(p[ok]).max() <= lim else "no",
                f"yes if every |pull| <= {fmt(lim, 3)} "
                f"(3 sigma{', t with K - 1 dof' if lim != 3.0 else ''}); the plain "
                f"regression over the contacts' own angles (not an identity: its length-weighted version is), "
                f"{int(ok.sum())} converged {how} at z = {zs}", _k_text(K[ok]))


def _deviation_parts(d, col) -> str:
    """``; of a_1/(2 tau) - 1: force-length ... , fabric ...`` from the packing means of the exact parts."""
    import numpy as np
    from analysis.packing_average import packing_mean

    base = {"a1_over_2tau": "a1", "a0": "a0", "b1": "b1"}[col]
    scale = "_over_2tau" if col == "a1_over_2tau" else ""
    cols = [f"{base}_corr{scale}", f"{base}_fabric{scale}"]
    if not set(cols) <= set(d.columns):
        return ""
    dd = d[np.isfinite(d[cols[0]].to_numpy(float))]
    if not len(dd):
        return ""
    if "seed" in dd and dd["seed"].nunique() > 1:
        m = packing_mean(dd, cols, by=("z_target", "tau_target"), stderr={c: None for c in cols})
        get = lambda c: m[m["quantity"] == c]["mean"].to_numpy(float)  # noqa: E731
    else:
        get = lambda c: dd[c].to_numpy(float)  # noqa: E731
    corr, fab = get(cols[0]), get(cols[1])
    pos, n = int(np.sum(dd[cols[0]] > 0)), len(dd)
    sign = ("positive in every ensemble" if pos == n else "negative in every ensemble" if pos == 0
            else f"positive in {pos} of {n} ensembles")
    name = {"a1_over_2tau": "a_1/(2 tau) - 1", "a0": "a_0 - 1", "b1": "b_1"}[col]
    return (f"; exactly {name} = fabric - force-length part, force-length {fmt(corr.min(), 3)} to "
            f"{fmt(corr.max(), 3)} ({sign}), fabric {fmt(fab.min(), 3)} to {fmt(fab.max(), 3)}")


def _fourier_pulls(d, col, target):
    """``(values, pulls, K per point, what the points are)``: per (z, tau) the packing mean of `col`
    with its two-level error when there are several packings, else every ensemble's own value."""
    import numpy as np
    from analysis.packing_average import packing_mean

    if "seed" not in d or d["seed"].nunique() < 2:
        v, e = d[col].to_numpy(float), d[f"{col}_stderr"].to_numpy(float)
        with np.errstate(divide="ignore", invalid="ignore"):
            return v, (v - target) / e, np.ones(v.size, int), "ensembles of one packing"
    m = packing_mean(d[np.isfinite(d[col].to_numpy(float))], col, by=("z_target", "tau_target"))
    v, e = m["mean"].to_numpy(float), m["mean_error"].to_numpy(float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return v, (v - target) / e, m["K"].to_numpy(int), "packing means (two-level errors)"


def _b2_claim_rows(t3):
    """``(b_2 rows with z_target, tau, b2, b2_stderr, converged, K; what they are)``: the packing means
    of ``cd_b2_mean`` (two-level error) when Fig. 3 was sampled on several packings, else the one
    packing's rows of ``cd_b2``."""
    import pandas as pd

    m = t3.get("cd_b2_mean")
    if m is None or not len(m) or int(m["K"].max()) < 2:
        b = t3["cd_b2"].copy()
        if "b2_stderr_scaled" in b:
            b["b2_stderr"] = b["b2_stderr_scaled"]
        b["K"] = 1
        return b, "the one packing's fit (its Birge-scaled error)"
    b, tau = m[m["quantity"] == "b2"], m[m["quantity"] == "tau"]
    tau = tau.set_index(["z_target", "tau_target"])["mean"]
    rows = pd.DataFrame(dict(z_target=b["z_target"].to_numpy(), b2=b["mean"].to_numpy(),
                             b2_stderr=b["mean_error"].to_numpy(), converged=b["converged"].to_numpy(),
                             K=b["K"].to_numpy(),
                             tau=[tau[(z, t)] for z, t in zip(b["z_target"], b["tau_target"])]))
    return rows, "packing means with their two-level errors"


def _b2_rows(t3, N) -> list:
    """One row per z: does b_2 grow from the smallest to the largest tau?"""
    b2, how = _b2_claim_rows(t3)
    b2 = b2[b2["converged"].astype(bool)]
    zs = sorted(b2["z_target"].unique())
    rows = []
    for z in zs:
        g = b2[b2["z_target"] == z].sort_values("tau")
        if len(g) < 2:
            continue
        lo, hi = g.iloc[0], g.iloc[-1]
        sig = math.hypot(hi["b2_stderr"], lo["b2_stderr"])
        n_sig = (hi["b2"] - lo["b2"]) / sig if sig > 0 else float("inf")
        paper = "b_2 grows with tau" + (", towards 1/3 (the limit curve)" if z == zs[-1] and len(zs) > 1 else "")
        rows.append(_row(f"fbar: b_2 at z = {z:g}", TEST, paper,
                         f"{_pm(lo['b2'], lo['b2_stderr'])} at tau = {fmt(lo['tau'], 3)}, "
                         f"{_pm(hi['b2'], hi['b2_stderr'])} "
                         f"at tau = {fmt(hi['tau'], 3)} ({fmt(n_sig, 3)} sigma)", N, "yes" if n_sig > 3 else "no",
                         f"grows: b_2 at the largest tau exceeds b_2 at the smallest by more than 3 sigma (sigma: "
                         f"the two errors in quadrature); the one-parameter fit to the angle bins, {how}",
                         _k_text(g["K"].to_numpy())))
    return rows


# ------------------------------------------------------------------ the bound and the largest z

def _claims_bound(t4, N) -> list:
    from analysis.angular import second_order_bound

    with_axis = second_order_bound(require_minor_axis_minimum=True)
    free = second_order_bound(require_minor_axis_minimum=False)
    rows = [_row("second-order bound", DERIVATION, "tau_m <= 2/3 (Eq. 4: b_2 = 1/3)",
                 f"the bound of the two-harmonic truncation 1 + 2 tau sin 2phi - b_2 cos 4phi >= 0: tau = "
                 f"{fmt(with_axis.tau_m, 6)} at b_2 = {fmt(with_axis.b2, 6)} if fbar is smallest on the minor axis; "
                 f"without that tau = {fmt(free.tau_m, 6)} (1/sqrt 2) at b_2 = {fmt(free.b2, 6)}. The exact bound of "
                 "frictionless disks is tau < 1 (row tau_m < 1)", DASH, "yes, with the condition",
                 "LP with cutting planes over phi (analysis.second_order_bound), both readings: a property of the "
                 "truncated series, not a measurement", DASH)]
    if t4 is not None and "tau_m_spread" in t4 and len(t4["tau_m_spread"]):
        sp = t4["tau_m_spread"].sort_values("z_target").iloc[-1]
        v, e, K = float(sp["tau_m_mean"]), float(sp["tau_m_sem"]), int(sp["n_packings"])
        where, how = f"z = {fmt(sp['z_mean'], 3)}", f"the mean exact tau_m (LP) of {K} packings, error sd/sqrt(K)"
    elif t4 is not None and "cd_scaling" in t4 and len(t4["cd_scaling"]):
        top = t4["cd_scaling"].sort_values("z").iloc[-1]
        v, e, K = float(top["tau_m_exact"]), float("nan"), 1
        where, how = f"z = {fmt(top['z'], 3)}", "the exact tau_m (LP) of one packing"
    else:
        return rows
    agree = ("approximately" if v <= 2 / 3 + 1e-9 and _verdict(v, e, 2 / 3) != "no"
             else ("no (above the bound)" if v > 2 / 3 else "no"))
    rows.append(_row("tau_m at the largest z", TEST, "close to 2/3 at z = 6", f"tau_m = {_pm(v, e, 4)} at {where}", N,
                     agree, f"approximately if within {100 * APPROX_MARGIN:g} % of 2/3 and not above it; {how}", K))
    return rows


# ------------------------------------------------------------------ Fig. 2: the force distributions

def _shape_word(flag, word: str) -> str:
    """``word``, ``not word``, or ``unknown`` for a run without finite errors (flag None or NaN)."""
    if flag is None or (isinstance(flag, float) and math.isnan(flag)):
        return f"{word}: unknown (not converged)"
    return word if bool(flag) else f"not {word}"


def _claims_distributions(t2, N, n_sigma: float) -> list:
    rows = []
    sh = t2["d_p_f_shape"].sort_values("tau")
    lo, hi = sh.iloc[0], sh.iloc[-1]
    known = "unknown" not in _shape_word(lo["peaked"], "") + _shape_word(hi["monotonic"], "")
    agree = ("yes" if bool(lo["peaked"]) and bool(hi["monotonic"]) else "no") if known else "no value"
    one = "one packing (Fig. 2 samples the build's own)"
    rows.append(_row("total P(f)", TEST, "peaked at tau = 0, monotonically decreasing at large tau",
                     f"tau = {fmt(lo['tau'], 3)}: {_shape_word(lo['peaked'], 'peaked')} (mode f = "
                     f"{fmt(lo['f_mode'], 3)}); tau = {fmt(hi['tau'], 3)}: "
                     f"{_shape_word(hi['monotonic'], 'monotonic')}", N, agree,
                     f"d_p_f_shape: a rise or fall counts beyond {n_sigma:g} standard errors; {one}"))
    if "c_shape" in t2 and len(t2["c_shape"]):
        cs = t2["c_shape"].set_index("axis")
        if {"major", "minor"} <= set(cs.index):
            ma, mi = cs.loc["major"], cs.loc["minor"]
            ok = ("unknown" not in _shape_word(ma["peaked"], "") + _shape_word(mi["monotonic"], "")
                  and bool(ma["peaked"]) and bool(mi["monotonic"]))
            rows.append(_row("P_phi(f) by direction", TEST, "peaked on the major axis, monotonic on the minor axis",
                             f"tau = {fmt(ma['tau'], 3)}: major axis {_shape_word(ma['peaked'], 'peaked')}, "
                             f"minor axis {_shape_word(mi['monotonic'], 'monotonic')}", N,
                             "yes" if ok else "no",
                             f"c_shape: the angle bins centred on pi/4 and 3pi/4, the same {n_sigma:g}-sigma "
                             f"rule; {one}"))
    return rows


# ------------------------------------------------------------------ the table, and builds side by side

def claims_table(statuses: list, *, N=None):
    """The paper's claims beside this build's values: one row per claim.

    Parameters
    ----------
    statuses : list of FigureStatus
        The figures of the build; claims whose figure was not built say so.
    N : int, optional
        Disks per packing (printed in every row).

    Returns
    -------
    pandas.DataFrame
        :data:`COLUMNS`: ``claim, kind`` (consistency check, test, size, derivation: see the
        module docstring), ``paper`` (its statement), ``package`` (the value measured here, with
        its error), ``N, K`` (packings per state point), ``agree`` (the verdict) and
        ``criterion`` (how the verdict is reached, in words).
    """
    import pandas as pd

    built = {st.name: st.result for st in statuses if st.state == "built" and st.result is not None}
    res = {name: r.tables for name, r in built.items()}
    rows = []
    for fig, fn in (("fig4", _claims_scaling), ("fig4", _claims_yield_point), ("yield", _claims_sharpness),
                    ("fig3", _claims_fourier), ("fig2", _claims_distributions)):
        if fig not in res:
            continue
        try:
            kw = {"n_sigma": built[fig].extra["n_sigma"]} if fn is _claims_distributions else {}
            rows += fn(res[fig], N, **kw)
        except (KeyError, IndexError, ValueError) as e:     # a table the figure did not produce
            rows.append(_row(fn.__name__.removeprefix("_claims_"), TEST, DASH, f"not available ({e})", N,
                             "no value", fig, DASH))
    rows += _claims_bound(res.get("fig4"), N)
    names = {"fig2": "P(f), P_phi(f)", "fig3": "fbar Fourier coefficients, b_2",
             "fig4": "tau_m, L_m, ellipse, the LP vertex", "yield": "z_eff at yield"}
    wanted = {st.name for st in statuses}
    for fig, what in names.items():
        if fig not in res and fig in wanted:
            rows.append(_row(what, TEST, DASH, f"{fig} not built", N, "no value", fig, DASH))
    return pd.DataFrame(rows, columns=list(COLUMNS))


def compare_claims(tables):
    """The verdicts of several builds' claims side by side, whether each holds in all of them, and why not.

    Parameters
    ----------
    tables : sequence of DataFrame
        :func:`claims_table` of each build (e.g. the ``claims.csv`` of ``--quick`` at N = 256 and
        of the full build at N = 1024).

    Returns
    -------
    DataFrame
        One row per claim (in the order of the builds): ``claim``, ``kind`` (from the first build
        that has it), per build ``N=<N>`` (its verdict and K), ``same verdict`` (``yes`` when every
        build gives the same verdict word, the text before any parenthesis, else ``no``; ``not in
        every build`` when a build lacks the claim) and ``why`` (for ``no``: each build's measured
        value, for the criterion to be read against).
    """
    import pandas as pd

    if len(tables) < 2:
        raise ValueError(f"compare_claims needs at least two claims tables; got {len(tables)}")
    out = pd.DataFrame({"claim": list(dict.fromkeys(c for t in tables for c in t["claim"]))})
    idx = [t.drop_duplicates("claim").set_index("claim") for t in tables]
    out["kind"] = [next((str(t.loc[c, "kind"]) for t in idx if "kind" in t and c in t.index), DASH)
                   for c in out["claim"]]
    cols = []
    for i, t in enumerate(tables):
        sizes = sorted({str(v) for v in t["N"].dropna() if str(v) not in (DASH, "-", "")})
        n = "/".join(sizes) if sizes else DASH
        cols.append(f"N={n}" if f"N={n}" not in cols else f"N={n} ({i + 1})")
        out[cols[-1]] = [f"{idx[i].loc[c, 'agree']} (K = {idx[i].loc[c, 'K']})" if c in idx[i].index else DASH
                         for c in out["claim"]]

    def same(row):       # the verdict's word: "approximately (not exact) (K = 4)" -> "approximately"
        v = [row[c] for c in cols]
        if DASH in v:
            return "not in every build"
        return "yes" if len({x.split(" (")[0] for x in v}) == 1 else "no"

    out["same verdict"] = out.apply(same, axis=1)
    value = lambda t, c: str(t.loc[c, "package"]) if "package" in t else "(no value recorded)"  # noqa: E731
    out["why"] = [("; ".join(f"{col}: {value(t, c)}" for col, t in zip(cols, idx)) if s == "no" else DASH)
                  for c, s in zip(out["claim"], out["same verdict"])]
    return out
