"""The tails figure from the cached task payloads of one or more builds (sizes run as separate builds).

    python -m benchmarks.tails_assemble OUT CACHE_DIR [CACHE_DIR ...]

A build's cache keys every entry by the package's source hash, so a build run
after any source edit recomputes every task.  The cases of the tails figure
(N, tau, axis) are independent tasks: this script reads every ``tail_part``
entry of the given cache directories (``<build out>/.cache``), keeps for each
(N, tau, axis, part) the newest, checks that all parts of a case ran with the
same settings, and runs the figure's ``compute`` and ``draw`` on them, writing
``tails.png``, ``tails.pdf`` and one CSV per table into OUT.  The sizes at
tau = 0 and the sheared size are those found; the compute-only settings are
the figure's defaults.  Prints which settings differ between cases.
"""

from __future__ import annotations

import argparse
import dataclasses
import types
from pathlib import Path


def _entries(dirs) -> dict:
    """(N, tau_fraction, axis, part) -> (mtime, payload, inputs) of the newest tail part in ``dirs``."""
    from paper_figs.run.cache import Cache, CorruptEntry, decode

    out = {}
    for d in dirs:
        for p in Path(d).glob(f"*{Cache.SUFFIX}"):
            try:
                payload, inputs = decode(p.read_bytes())
            except (CorruptEntry, OSError):
                continue
            if inputs.get("kind") != "tail_part":
                continue
            key = (int(inputs["packing"]["N"]), float(inputs["tau_fraction"]), inputs["axis"], int(inputs["part"]))
            if key not in out or p.stat().st_mtime > out[key][0]:
                out[key] = (p.stat().st_mtime, payload, inputs)
    return out


def _settings(entries):
    """The figure's settings for the cases found (task fields from the cases' own inputs)."""
    from paper_figs.fig_tails import Settings

    def plain(v):          # the stored inputs are canonical JSON: floats as text, tuples as lists
        if isinstance(v, list):
            return tuple(plain(x) for x in v)
        return float(v) if isinstance(v, str) else v

    first = min(entries.values(), key=lambda e: e[2]["packing"]["N"])[2]["settings"]
    zero = sorted({k[0] for k in entries if k[2] == "all"})
    sheared = sorted({(k[0], k[1]) for k in entries if k[2] != "all"})
    kw = {k: plain(v) for k, v in first.items()}
    kw.update(Ns=tuple(zero))
    if sheared:
        kw.update(shear_N=sheared[0][0], shear_fraction=sheared[0][1])
    return Settings(**kw)


def main(argv=None) -> int:
    from matplotlib.figure import Figure

    from paper_figs import fig_tails
    from paper_figs.cli import save_figure
    from paper_figs.run.config import default_config

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("caches", nargs="+")
    a = ap.parse_args(argv)
    entries = _entries(a.caches)
    if not entries:
        raise SystemExit(f"no tail parts in {a.caches}")
    s = _settings(entries)
    first = min(entries.values(), key=lambda e: e[2]["packing"]["N"])[2]["settings"]
    for k, (_, _, inp) in sorted(entries.items()):
        diff = {f: v for f, v in inp["settings"].items() if v != first.get(f)}
        if diff:
            print(f"N = {k[0]}, tau = {k[1]:g}, {k[2]}, part {k[3]}: settings differ: {diff}")
    cases = fig_tails.cases(s)
    missing = [(N, tf, ax, p) for N, tf, ax in cases for p in range(s.parts) if (N, tf, ax, p) not in entries]
    if missing:
        raise SystemExit(f"parts missing: {missing}")
    by_task = {(N, tf, ax, p): entries[(N, tf, ax, p)][1] for N, tf, ax in cases for p in range(s.parts)}
    data = types.SimpleNamespace(
        packing_of=lambda task: None,
        own_result=lambda t: by_task[(t.packing.N, float(t.tau_fraction), t.axis, t.part)])
    config = dataclasses.replace(default_config(), seed=int(next(iter(entries.values()))[2]["packing"]["seed"]))
    res = fig_tails.compute(config, s, data)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=fig_tails.FIGSIZE)
    fig_tails.draw(res, fig_tails.layout(fig))
    save_figure(fig, out, fig_tails.NAME)
    for name, t in res.tables.items():
        t.to_csv(out / f"{fig_tails.NAME}_{name}.csv", index=False)
    print("\n".join(res.uncertain))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
