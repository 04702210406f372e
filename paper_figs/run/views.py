"""A finished ensemble as figures and studies read it: :class:`SampleView`.

It wraps a :class:`~paper_figs.run.plan.SampleTask`, the payload its worker
returned and whether it came from the cache, and decodes the sampler's result
and the streamed observables on first use.  :attr:`SampleView.uncertain`
says why an ensemble must not be read as certain (R-hat, convergence,
warnings), for the report and the studies alike.
"""

from __future__ import annotations

import math
from functools import cached_property

__all__ = ["SampleView"]


class SampleView:
    """A finished ensemble as the figures see it: its task, its payload, the sampler's result."""

    def __init__(self, task, payload: dict, cached: bool):
        self.task = task
        self.p = payload
        self.cached = cached

    z = property(lambda s: float(s.task.packing.z))
    tau = property(lambda s: float(s.task.tau))
    tau_m = property(lambda s: float(s.task.tau_m))
    endpoint = property(lambda s: bool(s.task.endpoint))

    @cached_property
    def result(self):
        """The :class:`polytope.sampling.SampleResult` of the ensemble (:func:`paper_figs.run.codecs.decode_sample`)."""
        from .codecs import decode_sample

        return decode_sample(self.p)

    @property
    def exact(self) -> bool:
        """True when the force space is a single network (L = 0 exactly, no sampling error)."""
        return self.result.dim == 0

    def observable(self, name: str):
        """What the figures read of observable ``name`` (:data:`paper_figs.run.observables.REGISTRY`)."""
        from .observables import REGISTRY

        return REGISTRY[name].decode(self.p, self.result)

    @property
    def tau_frac(self) -> float:
        """tau / tau_m (nan when tau_m is not positive)."""
        return self.tau / self.tau_m if self.tau_m > 0 else float("nan")

    @property
    def L(self) -> float:
        """L = sqrt(mean_sq_distance), the size of the force space (the sampler's estimate)."""
        return self.result.L

    @property
    def L_stderr(self) -> float:
        """The sampler's standard error of L."""
        return self.result.L_stderr

    @property
    def rel_err_L(self):
        """Relative standard error of L (None for a single network)."""
        if self.exact:
            return None
        return self.L_stderr / self.L if self.L > 0 else float("inf")

    @property
    def uncertain(self) -> str:
        """Why this ensemble must not be read as certain ('' if it may)."""
        if self.exact:
            return ""
        r = self.result
        why = []
        if not math.isfinite(float(r.mean_sq_distance_stderr)):
            why.append("no finite error estimate (the sampler's verdict: not converged)")
        if not (r.rhat <= 1.01):
            why.append(f"R-hat = {r.rhat:.4g} > 1.01")
        if not r.converged:
            why.append("converged = False (R-hat >= 1.01 or ESS < 400)")
        elif self.p["warnings"]:
            # a converged run that still raised warnings (e.g. a NumericalWarning
            # from an LP inside the task) is reported, not silently plotted
            why.append(f"warnings: {str(self.p['warnings'])[:300]}")
        return "; ".join(why)

    def describe(self, main_seed: int | None = None) -> str:
        """``z, tau (tau / tau_m)``; with ``main_seed`` also the packing's seed when it is another."""
        s = f"z = {self.z:g}, tau = {self.tau:.4g} ({self.tau_frac:.3g} tau_m)"
        if main_seed is not None and int(self.task.packing.seed) != int(main_seed):
            s += f", packing seed {self.task.packing.seed}"
        return s
