"""Cases shared by the benchmark scripts: packings, force spaces, output helpers.

Packings and force spaces are generated once and cached in
``benchmarks/out/cache/`` under names that hold everything that determines
them (N, target z, seed, ``z_tol``; tau / tau_m for a force space), so every
script that asks for the same case reads the same file. ``benchmarks/out/`` is
not tracked: delete it to regenerate everything.
"""

from __future__ import annotations

import argparse
import csv
import pickle
import shlex
import sys
import time
from pathlib import Path

import yielding
from yielding.io import atomic_write

OUT = Path(__file__).resolve().parent / "out"
CACHE = OUT / "cache"

#: Target z of the six packings of the paper's figures.
SIX_Z = (4.1, 4.25, 4.5, 5.0, 5.5, 6.0)
#: The two N = 1024 force spaces of the sampler comparisons, as (z, tau / tau_m).
SAMPLER_CASES = ((5.0, 0.0), (6.0, 0.9))


def packing_path(N: int, z: float, seed: int, *, z_tol: float | None = None) -> Path:
    """Cache file of the WCA packing ``generate_packing(N, z=z, rng=seed[, z_tol=z_tol])``."""
    tol = "" if z_tol is None else f"_ztol{z_tol:g}"
    return CACHE / f"packing_N{N}_z{z:g}_seed{seed}{tol}.npz"


def packing(N: int, z: float, seed: int, *, z_tol: float | None = None):
    """The WCA packing of ``N`` disks at target ``z``, generated once and cached.

    Parameters
    ----------
    N, z, seed
        Passed to :func:`yielding.generate_packing` as ``N, z=z, rng=seed``.
    z_tol : float, optional
        ``generate_packing``'s ``z_tol`` (its default when None).

    Returns
    -------
    (yielding.Packing, float)
        The packing and the seconds spent generating it now (0.0 when read
        from the cache).

    Raises
    ------
    yielding.errors.YieldingError
        As ``generate_packing`` (e.g. the target z is not reached).
    """
    path = packing_path(N, z, seed, z_tol=z_tol)
    if path.exists():
        return yielding.load_packing(path), 0.0
    CACHE.mkdir(parents=True, exist_ok=True)
    kw = {} if z_tol is None else {"z_tol": z_tol}
    t = time.perf_counter()
    pk = yielding.generate_packing(N, z=z, rng=seed, **kw)
    seconds = time.perf_counter() - t
    yielding.write_packing(path, pk)
    text = f"{seconds!r}\n"
    atomic_write(generation_time_path(path), lambda fh: fh.write(text.encode()))
    return pk, seconds


def generation_time_path(path: Path) -> Path:
    """Side file of a cached packing holding the wall seconds its generation took."""
    return path.with_suffix(".seconds")


def generation_seconds(N: int, z: float, seed: int, *, z_tol: float | None = None) -> float | None:
    """Wall seconds the cached packing took to generate (None if not recorded)."""
    p = generation_time_path(packing_path(N, z, seed, z_tol=z_tol))
    try:
        return float(p.read_text())
    except (OSError, ValueError):
        return None


def case_seed(N: int, z: float) -> int:
    """Default packing seed of a force-space case: ``int(1000 z) + N``."""
    return int(1000 * z) + N


def force_space_case(N: int, z: float, tau_frac: float, *, seed: int | None = None):
    """``F_tau`` at ``tau = tau_frac * tau_max`` of one cached packing, with its hull.

    The polytope (hull included) is pickled in :data:`CACHE`; a pickle that no
    longer loads (written by another layout of the package's classes) is
    rebuilt.

    Parameters
    ----------
    N, z : int, float
        Disks and target z of the packing (:func:`packing`).
    tau_frac : float
        ``tau / tau_max`` with ``tau_max = yielding.yield_stress(net).tau_max``.
    seed : int, optional
        Packing seed (default :func:`case_seed`).

    Returns
    -------
    (polytope.Polytope, dict)
        ``F_tau`` and ``{"tau", "tau_max", "z" (reached), "n_particles"}``.
    """
    seed = case_seed(N, z) if seed is None else seed
    path = CACHE / f"F_N{N}_z{z:g}_t{tau_frac:g}_seed{seed}.pkl"
    if path.exists():
        try:
            with open(path, "rb") as fh:
                return pickle.load(fh)
        except (pickle.UnpicklingError, AttributeError, ImportError, EOFError):
            pass
    pk, _ = packing(N, z, seed)
    net = yielding.contact_network(pk)
    ys = yielding.yield_stress(net)
    tau = tau_frac * ys.tau_max
    F = yielding.force_space(net, tau, interval=ys)
    F.hull  # noqa: B018  (cached_property: computed once, pickled with F)
    info = {"tau": float(tau), "tau_max": float(ys.tau_max), "z": float(net.z),
            "n_particles": int(net.n_particles)}
    path.parent.mkdir(parents=True, exist_ok=True)
    blob = pickle.dumps((F, info))
    atomic_write(path, lambda fh: fh.write(blob))
    return F, info


def parse_cases(text: str) -> tuple[tuple[float, float], ...]:
    """``"5:0,6:0.9"`` -> ``((5.0, 0.0), (6.0, 0.9))``: (z, tau / tau_m) pairs."""
    return tuple(tuple(float(v) for v in c.split(":")) for c in text.split(",") if c)


def case_label(N: int, z: float, tau_frac: float) -> str:
    """``N1024_z6_tau0.9tau_m``: the name of a force-space case in tables."""
    return f"N{N}_z{z:g}_tau{tau_frac:g}tau_m"


def split_method(method: str) -> tuple[str, dict]:
    """``"chr_pilot"`` -> ``("chr", {"rounding": "pilot"})``; other names unchanged."""
    if method.endswith("_pilot"):
        return method[:-len("_pilot")], {"rounding": "pilot"}
    return method, {}


def write_csv(path: Path, rows: list[dict]) -> None:
    """Rows (dicts) as CSV; the columns are the union of the rows' keys, in order."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(dict.fromkeys(k for r in rows for k in r)))
        w.writeheader()
        w.writerows(rows)


def command_line(script: str, argv=None) -> str:
    """The command that ran ``benchmarks/<script>.py``, for the reports."""
    args = sys.argv[1:] if argv is None else list(argv)
    return " ".join(["OMP_NUM_THREADS=1 python -m", f"benchmarks.{script}", shlex.join(args)]).strip()


def argument_parser(script: str, doc: str) -> argparse.ArgumentParser:
    """The parser of ``python -m benchmarks.<script>``, described by ``doc``'s first line."""
    from paper_figs.run.cache import package_version

    ap = argparse.ArgumentParser(prog=f"python -m benchmarks.{script}", description=doc.split("\n")[0])
    ap.add_argument("--version", action="version", version=f"%(prog)s {package_version()}")
    return ap
