r"""The yield surface: q_m(theta)/p in every direction, fabric anisotropy, the general bound, mu_macro.

Beyond the paper, which imposes one stress state on isotropic fabrics.  For every z of the
build, ``n_packings`` packings per pure-shear preparation strain (``strains``; 0: the
isotropic packings, :func:`yielding.generate_packing` ``shear_strain``), each network's
fabric (:func:`analysis.fabric_tensor`, branch-length weighted: anisotropy ``a``, direction
``theta_c``) and its exact yield surface ``t_m(theta) = q_m/p`` by LP
(:func:`yielding.yield_surface`), frictionless and at each ``mus``:

(a) ``t_m(theta)`` in polar form, isotropic and sheared preparations, one packing per z;
(b) the yield surface's second harmonic (relative amplitude ``t_2/t_0`` and phase) against the
    fabric's ``a`` and ``theta_c``, per packing;
(c) the truncated-series bound for a fabric (:func:`analysis.fabric_bound_aligned`, both
    readings) against the exact ``t_m`` along (``+a``) and across (``-a``) the fabric;
(d) ``mu_macro = q_m/p`` (the direction mean ``t_0`` of the surface) against z for each
    preparation and mu, the packing mean with its two-level error
    (:func:`analysis.packing_mean`), with the isotropic frictionless ``2(z - 4)/z``.

Snoeijer et al., PRL 96, 098001 (2006), doi:10.1103/PhysRevLett.96.098001.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import ClassVar

from .errors import ConfigError
from .run.figure import FigureResult, FigureSettings
from .run.plan import PackingTask

NAME = "surface"
TITLE = "The yield surface q_m(theta)/p: fabric anisotropy, the general bound and mu_macro(z)"
FIGSIZE = (14, 8.5)


@dataclass(frozen=True)
class Settings(FigureSettings):
    """What the yield-surface figure computes (LP only: no sampling).

    Attributes
    ----------
    N : int or None
        Disks per packing; None: the build's N.
    strains : tuple of float
        Pure-shear preparation strains (``shear_strain`` of the generator); 0 is isotropic.
    n_packings : int
        Packings per (z, strain): seeds ``config.seed + k``.
    n_theta : int
        Directions of the yield surface in ``[0, pi)`` (a multiple of 4, so that pi/4 is one).
    mus : tuple of float
        Contact friction coefficients of the frictional surfaces (finite, > 0).
    """

    PRESETS: ClassVar[dict] = {
        "quick": {"N": 128, "n_packings": 3, "n_theta": 12, "strains": (0.0, 0.1), "mus": (0.3,)},
        "tiny": {"N": 64, "n_packings": 2, "n_theta": 8, "strains": (0.0, 0.1), "mus": (0.3,)},
    }
    N: int | None = None
    strains: tuple[float, ...] = (0.0, 0.1, -0.1)
    n_packings: int = 4
    n_theta: int = 36
    mus: tuple[float, ...] = (0.3, 1.0)

    def __post_init__(self):
        if self.N is not None:
            object.__setattr__(self, "N", int(self.N))
        if self.n_theta < 4 or self.n_theta % 4:
            raise ConfigError(f"surface.n_theta must be a multiple of 4 (pi/4 among the directions); "
                              f"got n_theta={self.n_theta}")
        if self.n_packings < 1:
            raise ConfigError(f"surface.n_packings must be >= 1; got n_packings={self.n_packings}")
        if not self.strains or 0.0 not in self.strains:
            raise ConfigError(f"surface.strains must hold 0 (the isotropic packings); got strains={self.strains}")
        bad = [m for m in self.mus if not 0.0 < m < float("inf")]
        if bad:
            raise ConfigError(f"surface.mus must be finite and > 0 (mu = 0 is always drawn); got {bad}")


@dataclass(frozen=True)
class SurfaceTask:
    """One packing (isotropic or sheared), its fabric and its yield surfaces (LPs)."""

    N: int
    z: float
    strain: float
    seed: int
    potential: str
    n_theta: int
    mus: tuple

    def inputs(self) -> dict:
        return {"kind": "yield_surface", "N": int(self.N), "z": float(self.z), "strain": float(self.strain),
                "seed": int(self.seed), "potential": self.potential, "n_theta": int(self.n_theta),
                "mus": [float(m) for m in self.mus]}

    @property
    def key(self) -> str:
        from .run.cache import task_key

        return task_key(self.inputs())

    def label(self) -> str:
        return f"yield surface N={self.N} z={self.z:g} strain={self.strain:g} seed={self.seed}"

    def cost_hint(self) -> float:
        return 0.002 * self.N * self.n_theta * (1 + 2 * len(self.mus))

    def rng_seed(self) -> list:
        # strain 0: the build's packing seed (PackingTask), so isotropic packings are the build's own
        base = PackingTask(int(self.N), float(self.z), int(self.seed), self.potential).rng_seed()
        return base if self.strain == 0.0 else base + [int(round(abs(self.strain) * 1e6)), int(self.strain > 0)]

    def run(self) -> dict:
        import numpy as np
        import yielding
        from analysis.angular import fabric_tensor

        w0, c0 = time.perf_counter(), time.process_time()
        pk = yielding.generate_packing(int(self.N), z=float(self.z), potential=self.potential,
                                       rng=np.random.default_rng(self.rng_seed()), shear_strain=float(self.strain))
        net = yielding.contact_network(pk)
        fab, raw = fabric_tensor(net).iloc[0], fabric_tensor(net, weighted=False).iloc[0]
        tc = float(fab["direction"])
        grid = np.arange(self.n_theta) * np.pi / self.n_theta
        s0 = yielding.yield_surface(net, np.concatenate([grid, [tc, tc + np.pi / 2]]))
        sig = yielding.stress_rows(net) @ net.md_forces         # the load the prepared packing holds
        out = dict(z_reached=float(net.z), n_contacts=int(net.n_contacts), n_particles=int(net.n_particles),
                   phi_eff=float(pk.meta["phi_eff"]), a=float(fab["anisotropy"]), theta_c=tc,
                   a_stderr=float(fab["anisotropy_stderr"]), a_unweighted=float(raw["anisotropy"]),
                   theta_c_unweighted=float(raw["direction"]),
                   t_md=float(np.hypot((sig[0] - sig[1]) / 2, sig[2]) / ((sig[0] + sig[1]) / 2)),
                   theta_md=float(np.mod(np.arctan2(sig[2], (sig[0] - sig[1]) / 2) / 2, np.pi)),
                   theta=grid, t_mu0=s0.t_max[:-2], t_along=float(s0.t_max[-2]), t_across=float(s0.t_max[-1]),
                   status=" ".join(s0.status))
        for m in self.mus:
            sm = yielding.yield_surface(net, grid, mu=float(m))
            out[f"t_mu{m:g}"] = sm.t_max
            out["status"] += " " + " ".join(sm.status)
        out.update(wall_time=time.perf_counter() - w0, cpu_time=time.process_time() - c0)
        return out


def _n(config, s) -> int:
    return int(config.N if s.N is None else s.N)


def tasks(config, settings) -> list:
    """No sampled ensembles: every result is an LP of an own task."""
    return []


def _surface_tasks(config, s) -> list:
    return [SurfaceTask(_n(config, s), float(z), float(e), int(config.seed) + k, config.potential, int(s.n_theta),
                        tuple(float(m) for m in s.mus))
            for z in config.z_values for e in s.strains for k in range(s.n_packings)]


def own_tasks(config, settings, data) -> list:
    """One task per (z, strain, packing): the packing, its fabric, its yield surfaces."""
    return _surface_tasks(config, settings)


def _per_packing(config, s, data):
    """One row per (packing, mu): fabric, the surface's harmonics, the LP along/across the fabric, bounds."""
    import numpy as np
    import pandas as pd
    import yielding
    from analysis.fabric_bound import fabric_bound_aligned

    rows, curves = [], []
    for t in _surface_tasks(config, s):
        p = data.own_result(t)
        th = np.asarray(p["theta"], dtype=float)
        base = dict(N=t.N, z_target=t.z, z=float(p["z_reached"]), strain=t.strain, seed=t.seed,
                    a=float(p["a"]), a_stderr=float(p["a_stderr"]), theta_c=float(p["theta_c"]),
                    a_unweighted=float(p["a_unweighted"]), t_md=float(p["t_md"]), theta_md=float(p["theta_md"]))
        for m in (0.0,) + tuple(s.mus):
            tm = np.asarray(p[f"t_mu{m:g}"], dtype=float)
            surf = yielding.YieldSurface(th, tm, np.zeros(th.size, int), ("OPTIMAL",) * th.size)
            t0, t2, ph = surf.harmonics(2)
            row = dict(base, mu=m, t_mean=t0, t2=t2, t2_rel=t2 / t0, phase=float(np.mod(ph, np.pi)),
                       t_min=float(tm.min()), t_max=float(tm.max()),
                       t_45=float(tm[int(np.argmin(np.abs(th - np.pi / 4)))]),
                       all_optimal=all(x == "OPTIMAL" for x in str(p["status"]).split()))
            if m == 0.0:
                a = row["a"]
                row.update(t_along=float(p["t_along"]), t_across=float(p["t_across"]),
                           bound_minor_along=fabric_bound_aligned(a), bound_minor_across=fabric_bound_aligned(-a),
                           bound_free_along=fabric_bound_aligned(a, reading="free"),
                           bound_free_across=fabric_bound_aligned(-a, reading="free"))
            rows.append(row)
            curves.append(pd.DataFrame(dict(N=t.N, z_target=t.z, strain=t.strain, seed=t.seed, mu=m,
                                            theta=th, theta_deg=np.degrees(th), t_m=tm)))
    return pd.DataFrame(rows), pd.concat(curves, ignore_index=True)


def _harmonic_fit(per) -> dict:
    r"""The yield surface's second harmonic against the fabric's, as vectors: ``h = kappa A``.

    ``h = (t_2/t_0) e^{2i phase}`` of ``t_m(theta)``, ``A = a e^{2i theta_c}`` of the fabric, and
    ``kappa = sum h A* / sum |A|^2`` (complex least squares through 0 over the packings): ``Re
    kappa`` is the amplitude ratio, ``arg(kappa)/2`` the phase offset.  The disorder's own
    harmonic, random in direction, averages out of the vectors (it would bias the moduli).
    """
    import numpy as np

    h = per["t2_rel"].to_numpy(float) * np.exp(2j * per["phase"].to_numpy(float))
    A = per["a"].to_numpy(float) * np.exp(2j * per["theta_c"].to_numpy(float))
    n, s2 = h.size, float(np.sum(np.abs(A) ** 2))
    kappa = complex(np.sum(h * np.conj(A)) / s2)
    se = float(np.sqrt(np.sum(np.abs(h - kappa * A) ** 2) / (2 * (n - 1)) / s2)) if n > 1 else float("inf")
    return dict(kappa=kappa.real, kappa_stderr=se, kappa_im=kappa.imag, n_packings=n,
                phase_offset=float(np.angle(kappa) / 2), phase_offset_stderr=se / (2 * abs(kappa)),
                corr=float(np.corrcoef(per["a"], per["t2_rel"])[0, 1]) if n > 2 else 0.0)


def _lattices():
    """Perfect square and triangular crystals (touching disks): t_m(theta), whose fabric has no
    second harmonic (a = 0) but strong higher ones."""
    import numpy as np
    import pandas as pd
    import yielding

    sq = np.array([(i + 0.5, j + 0.5) for j in range(6) for i in range(6)], dtype=float)
    tri = np.array([(i + 0.5 * (j % 2), j * np.sqrt(3) / 2) for j in range(6) for i in range(6)])
    rows = []
    for name, pos, box in (("square", sq, [6.0, 6.0]), ("triangular", tri, [6.0, 3 * np.sqrt(3)])):
        net = yielding.contact_network(yielding.Packing(pos, np.full(len(pos), 0.5), box))
        th = np.arange(24) * np.pi / 24
        t = yielding.yield_surface(net, th).t_max
        rows += [dict(lattice=name, theta=x, theta_deg=np.degrees(x), t_m=y) for x, y in zip(th, t)]
    return pd.DataFrame(rows)


def _mean_table(per):
    """The packing means of mu_macro and the fabric per (z, strain, mu), with the two-level error."""
    import numpy as np
    from analysis import packing_mean

    out = packing_mean(per, ["t_mean", "t_min", "t_45", "a", "z"], by=("N", "z_target", "strain", "mu"),
                       stderr={"t_mean": None, "t_min": None, "t_45": None, "a": None, "z": None})
    zbar = out[out["quantity"] == "z"].set_index(["z_target", "strain", "mu"])["mean"]
    out["ref_2_z_minus_4_over_z"] = [2 * (zbar[k] - 4) / zbar[k] for k in
                                     zip(out["z_target"], out["strain"], out["mu"])]
    return out[out["quantity"] != "z"].reset_index(drop=True).replace({np.inf: np.nan}).dropna(axis=1, how="all")


def _bound_tables(s):
    """The bound's curves against a (aligned, frictionless) and its isotropic values at each mu."""
    import numpy as np
    import pandas as pd
    from analysis.fabric_bound import fabric_bound, fabric_bound_aligned

    a = np.linspace(-0.2, 0.2, 41)
    curve = pd.DataFrame(dict(a=a, minor_axis=[fabric_bound_aligned(x) for x in a],
                              free=[fabric_bound_aligned(x, reading="free") for x in a]))
    iso = pd.DataFrame([dict(mu=m, reading=r, t_bound=fabric_bound(0.0, mu=m, reading=r).t_max)
                        for m in (0.0,) + tuple(s.mus) for r in ("minor_axis", "free")])
    return curve, iso


def _bound_check(per0):
    """Per packing: the LP along and across the fabric against the two bounds."""
    cols = ["N", "z_target", "z", "strain", "seed", "a", "t_along", "t_across", "t_max", "bound_minor_along",
            "bound_minor_across", "bound_free_along", "bound_free_across"]
    d = per0[cols].copy()
    d["ratio_minor_along"] = d["t_along"] / d["bound_minor_along"]
    d["ratio_free_along"] = d["t_along"] / d["bound_free_along"]
    d["holds_minor"] = (d["t_along"] <= d["bound_minor_along"]) & (d["t_across"] <= d["bound_minor_across"])
    d["holds_free"] = (d["t_along"] <= d["bound_free_along"]) & (d["t_across"] <= d["bound_free_across"])
    # the bound is largest along the fabric: no direction of the LP surface may exceed it there
    d["max_below_free"] = d["t_max"] <= d["bound_free_along"]
    return d


def _friction_check(per, iso):
    """Per packing and mu: the direction mean of t_m(theta) (where the fabric enters the bound only at
    second order in a) against the isotropic fabric's truncated bound at that mu."""
    b = iso.pivot(index="mu", columns="reading", values="t_bound")
    d = per[["N", "z_target", "z", "strain", "seed", "mu", "a", "t_mean", "t_max"]].copy()
    d["bound_minor"] = d["mu"].map(b["minor_axis"])
    d["bound_free"] = d["mu"].map(b["free"])
    d["holds_minor"] = d["t_mean"] <= d["bound_minor"]
    d["holds_free"] = d["t_mean"] <= d["bound_free"]
    return d


def _verdict(value, err, target, *, n_sigma: float = 3.0) -> str:
    """``yes`` within n_sigma errors of target, ``approximately`` within the report's margin, else ``no``
    (the report's verdicts, :data:`paper_figs.numbers.APPROX_MARGIN`)."""
    import math

    from .report import APPROX_MARGIN

    if math.isfinite(err) and abs(value - target) <= n_sigma * err:
        return "yes"
    return "approximately" if abs(value - target) <= APPROX_MARGIN * max(abs(target), 1e-12) else "no"


def _claims(check, fit, iso, means, lat, fric):
    """The claims of the figure: the bound's isotropic limit, where it holds and fails, the fabric's imprint."""
    import pandas as pd

    def row(claim, expected, measured, error, agree, K):
        return dict(claim=claim, expected=expected, measured=measured, error=error, K=K, agree=agree)

    K = int(check.groupby(["z_target", "strain"]).size().min())
    two = float(iso[(iso["mu"] == 0) & (iso["reading"] == "minor_axis")]["t_bound"].iloc[0])
    sq = float(lat[(lat["lattice"] == "square")]["t_m"].max())
    rows = [row("isotropic truncated bound (minor-axis reading) = the paper's 2/3", 2 / 3, two, 1e-9,
                "yes" if abs(two - 2 / 3) < 1e-6 else "no", 1),
            row("exact t_m <= truncated bound along and across the fabric (free reading): share of packings",
                1.0, float(check["holds_free"].mean()), 0.0, "yes" if check["holds_free"].all() else "no", K),
            row("exact t_m <= truncated bound (minor-axis reading): share of packings", 1.0,
                float(check["holds_minor"].mean()), 0.0, "yes" if check["holds_minor"].all() else "no", K),
            row("a crystal's higher fabric harmonics break the truncation: square lattice max t_m (a = 0)",
                1.0, sq, 1e-8, "yes" if abs(sq - 1) < 1e-7 else "no", 1),
            row("t_m(theta) follows the fabric: Re kappa of h = kappa A, > 0", 0.0, fit["kappa"],
                fit["kappa_stderr"], "yes" if fit["kappa"] > 3 * fit["kappa_stderr"] else "no", fit["n_packings"]),
            row("the yield surface's major direction is the fabric's: phase offset", 0.0, fit["phase_offset"],
                fit["phase_offset_stderr"], _verdict(fit["phase_offset"], fit["phase_offset_stderr"], 0.0),
                fit["n_packings"])]
    for m, g in fric[fric["mu"] > 0].groupby("mu"):
        rows.append(row(f"direction-mean t_m <= truncated bound at mu = {m:g} (free reading): share of packings",
                        1.0, float(g["holds_free"].mean()), 0.0, "yes" if g["holds_free"].all() else "no", K))
    iso0 = means[(means["quantity"] == "t_45") & (means["strain"] == 0) & (means["mu"] == 0)]
    for r in iso0.itertuples():
        rows.append(row(f"isotropic tau_m ~ 2(z-4)/z at z = {r.z_target:g}", r.ref_2_z_minus_4_over_z, r.mean,
                        r.mean_error, _verdict(r.mean, r.mean_error, r.ref_2_z_minus_4_over_z), int(r.K)))
    return pd.DataFrame(rows)


def compute(config, settings, data) -> FigureResult:
    """The tables of the four panels from the own tasks' payloads."""
    import pandas as pd

    s = settings
    per, curves = _per_packing(config, s, data)
    per0 = per[per["mu"] == 0.0]
    fit = _harmonic_fit(per0)
    fits = pd.DataFrame([dict(z_target="all", **fit)] + [dict(z_target=f"{z:g}", **_harmonic_fit(g))
                                                          for z, g in per0.groupby("z_target")])
    means = _mean_table(per)
    curve, iso = _bound_tables(s)
    check = _bound_check(per0)
    lat = _lattices()
    fric = _friction_check(per, iso)
    uncertain = [f"yield surface of z = {r.z_target:g}, strain {r.strain:g}, seed {r.seed}, mu = {r.mu:g}: "
                 "an LP did not end optimal" for r in per.itertuples() if not r.all_optimal]
    notes = [
        f"N = {_n(config, s)}, {s.n_packings} packings per (z, strain), {s.n_theta} directions in [0, pi); "
        f"preparation: quasi-static pure shear at constant area to strain e (box L e^-e x L e^e, "
        f"compressing x), then z reached again; e = 0 the isotropic generator.",
        "Fabric: branch-length-weighted a, theta_c (analysis.fabric_tensor); t_2/t_0 and phase: the second "
        "harmonic of t_m(theta) by least squares (YieldSurface.harmonics).",
        f"Second harmonic against fabric, as vectors h = kappa A over {fit['n_packings']} packings: Re kappa = "
        f"{fit['kappa']:.3g} +- {fit['kappa_stderr']:.2g}, Im kappa = {fit['kappa_im']:.2g}, phase offset "
        f"{fit['phase_offset']:.3g} +- {fit['phase_offset_stderr']:.2g} rad; per z Re kappa = "
        + ", ".join(f"{r.kappa:.3g} +- {r.kappa_stderr:.2g} (z = {r.z_target})" for r in fits.iloc[1:].itertuples())
        + "; the minor-axis bound's own ratio is 5/24 = 0.208.",
        "Bound: the paper's truncated series with the fabric's second harmonic (analysis.fabric_bound); "
        "mu_macro: the direction mean t_0 of t_m(theta); errors: two-level over packings (analysis.packing_mean).",
    ]
    tables = {"a_surfaces": curves, "b_harmonics": per0.drop(columns=[c for c in per0 if c.startswith("bound_")]),
              "b_fit": fits, "c_bound_check": check, "c_bound_curve": curve, "c_bound_iso": iso,
              "c_lattices": lat, "c_bound_friction": fric, "d_mu_macro": means, "per_packing": per,
              "claims": _claims(check, fit, iso, means, lat, fric)}
    return FigureResult(tables=tables, notes=notes, uncertain=uncertain, extra=dict(fit=fit, fits=fits))


def _polar(ax, curves, strain, title):
    import numpy as np
    from matplotlib import colormaps

    d = curves[(curves["strain"] == strain) & (curves["mu"] == 0.0)]
    zs = sorted(d["z_target"].unique())
    for i, z in enumerate(zs):
        e = d[(d["z_target"] == z) & (d["seed"] == d["seed"].min())]
        th = np.concatenate([e["theta"], e["theta"] + np.pi, e["theta"].iloc[:1] + 2 * np.pi])
        r = np.concatenate([e["t_m"], e["t_m"], e["t_m"].iloc[:1]])
        ax.plot(th, r, "-", color=colormaps["viridis"](i / max(1, len(zs) - 1)), lw=1.2, label=rf"$z = {z:g}$")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=6, loc="lower left", bbox_to_anchor=(-0.15, -0.15))


def _draw_harmonics(ax_amp, ax_ph, per0, fits):
    import numpy as np
    from matplotlib import colormaps

    zs = sorted(per0["z_target"].unique())
    marks = dict(zip(sorted(per0["strain"].unique()), "ovs^D"))
    for i, z in enumerate(zs):
        col = colormaps["viridis"](i / max(1, len(zs) - 1))
        for e, mk in marks.items():
            d = per0[(per0["z_target"] == z) & (per0["strain"] == e)]
            dphi = np.mod(d["phase"] - d["theta_c"] + np.pi / 2, np.pi) - np.pi / 2
            ax_amp.plot(d["a"], d["t2_rel"], mk, ms=3, color=col)
            ax_ph.plot(d["a"], np.degrees(dphi), mk, ms=3, color=col)
        k = fits[fits["z_target"] == f"{z:g}"].iloc[0]
        a = np.linspace(0, float(per0[per0["z_target"] == z]["a"].max()), 5)
        ax_amp.plot(a, k["kappa"] * a, "-", lw=1, color=col, label=rf"$z = {z:g}$: Re $\kappa = {k['kappa']:.2g}$")
    for e, mk in marks.items():
        ax_ph.plot([], [], mk, color="0.3", ms=3, label=f"strain {e:g}")
    fit = fits.iloc[0]
    a = np.linspace(0, float(per0["a"].max()) * 1.1, 10)
    ax_amp.plot(a, 5 / 24 * a, "k:", lw=1, label=r"bound's $5a/24$")
    ax_amp.set_xlabel(r"fabric anisotropy $a$")
    ax_amp.set_ylabel(r"$t_2 / t_0$ of $t_m(\theta)$")
    ax_amp.set_title(r"(b) second harmonic of $t_m(\theta)$ against the fabric (lines: $h = \kappa A$)", fontsize=9)
    ax_amp.legend(fontsize=7)
    off, se = np.degrees(fit["phase_offset"]), np.degrees(fit["phase_offset_stderr"])
    ax_ph.axhline(0.0, color="k", lw=0.8, ls="--")
    ax_ph.axhspan(off - se, off + se, color="0.8", label=rf"offset ${off:.1f} \pm {se:.1f}$ deg")
    ax_ph.set_ylim(-90, 90)
    ax_ph.set_xlabel(r"fabric anisotropy $a$")
    ax_ph.set_ylabel(r"major direction of $t_m(\theta)$ $-\ \theta_c$ (deg)")
    ax_ph.set_title(r"(b') phase of the yield surface's harmonic against the fabric direction", fontsize=9)
    ax_ph.legend(fontsize=7)


def _draw_bound(ax, check, curve, lat):
    from matplotlib import colormaps

    zs = sorted(check["z_target"].unique())
    for i, z in enumerate(zs):
        d = check[check["z_target"] == z]
        col = colormaps["viridis"](i / max(1, len(zs) - 1))
        ax.plot(d["a"], d["t_along"], "o", ms=3, color=col, label=rf"LP, $z = {z:g}$")
        ax.plot(-d["a"], d["t_across"], "s", ms=3, mfc="none", color=col)
    ax.plot(curve["a"], curve["minor_axis"], "k-", lw=1, label="bound, minor-axis reading")
    ax.plot(curve["a"], curve["free"], "k--", lw=1, label="bound, positivity alone")
    for name, mk in (("square", "*"), ("triangular", "^")):
        t = lat[lat["lattice"] == name]["t_m"]
        ax.plot([0.0, 0.0], [t.min(), t.max()], mk, ms=8, color="C3", mfc="none", label=f"{name} crystal, min/max")
    ax.axhline(1.0, color="0.5", lw=0.8, ls=":")
    ax.set_xlabel(r"$\pm a$ (dots: loaded along the fabric, squares: across)")
    ax.set_ylabel(r"$q_m / p$")
    ax.set_title("(c) the truncated-series bound for a fabric against the exact LP", fontsize=9)
    ax.set_xlim(-0.25, 0.25)
    ax.legend(fontsize=6, ncol=2, loc="upper left", bbox_to_anchor=(0.0, 0.93))


def _draw_mu_macro(ax, means, iso):
    import numpy as np

    d = means[means["quantity"] == "t_mean"]
    for i, ((e, m), g) in enumerate(d.groupby(["strain", "mu"])):
        g = g.sort_values("z_target")
        err = np.where(np.isfinite(g["mean_error"]), g["mean_error"], 0.0)
        ax.errorbar(g["z_target"], g["mean"], yerr=err, fmt="o-" if e == 0 else "s--", ms=4, capsize=2,
                    color=f"C{i}", label=rf"strain {e:g}, $\mu = {m:g}$")
    zz = np.linspace(4.0, float(d["z_target"].max()) + 0.2, 50)
    ax.plot(zz, 2 * (zz - 4) / zz, "k--", lw=1, label=r"$2(z-4)/z$")
    for r in iso[iso["reading"] == "minor_axis"].itertuples():
        ax.axhline(r.t_bound, color="0.6", lw=0.7, ls=":")
        ax.text(4.02, r.t_bound, rf"bound, $\mu = {r.mu:g}$", fontsize=6, color="0.4", va="bottom")
    ax.set_xlabel(r"$z$")
    ax.set_ylabel(r"$\mu_{macro} = q_m/p$ (direction mean)")
    ax.set_title(r"(d) macroscopic friction (dotted: the bound at each $\mu$)", fontsize=9)
    ax.legend(fontsize=6)


def layout(fig) -> dict:
    """Polar panels (a) for the isotropic and the most sheared preparations, (b, b'), (c), (d)."""
    fig.set_layout_engine("tight")
    gs = fig.add_gridspec(2, 3)
    return {"a_iso": fig.add_subplot(gs[0, 0], projection="polar"),
            "a_aniso": fig.add_subplot(gs[0, 1], projection="polar"),
            "b_amp": fig.add_subplot(gs[0, 2]), "b_phase": fig.add_subplot(gs[1, 0]),
            "c": fig.add_subplot(gs[1, 1]), "d": fig.add_subplot(gs[1, 2])}


def draw(result: FigureResult, axes: dict) -> None:
    """Draw the figure into the panels of :func:`layout`."""
    t = result.tables
    curves = t["a_surfaces"]
    strains = sorted(curves["strain"].unique(), key=abs)
    _polar(axes["a_iso"], curves, 0.0, r"(a) $q_m(\theta)/p$, isotropic packings")
    _polar(axes["a_aniso"], curves, strains[-1], rf"(a) $q_m(\theta)/p$, sheared to strain {strains[-1]:g}")
    _draw_harmonics(axes["b_amp"], axes["b_phase"], t["b_harmonics"], t["b_fit"])
    _draw_bound(axes["c"], t["c_bound_check"], t["c_bound_curve"], t["c_lattices"])
    _draw_mu_macro(axes["d"], t["d_mu_macro"], t["c_bound_iso"])
    axes["c"].figure.suptitle(rf"The yield surface of jammed disk networks ($N = {int(curves['N'].iloc[0])}$): "
                              "fabric, the general bound, macroscopic friction", fontsize=10)
