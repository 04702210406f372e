"""What one worker process does: build a packing and its yield interval, or sample one ensemble.

The task functions are top-level (picklable) and import the lower layers
(:mod:`yielding`, :mod:`polytope`, :mod:`analysis`) only when they run, so a
spawned worker pins its thread pools before numpy loads.  Their payloads are
laid out by :mod:`paper_figs.run.codecs`.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from dataclasses import dataclass

from . import codecs
from . import observables as obs

__all__ = ["run_packing_task", "run_sample_task", "first_pass_use"]


def _clock() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


# ------------------------------------------------------------------ packings

def _yield_entries(ys) -> dict:
    """Payload entries of a :class:`yielding.YieldStress` (the exact interval and tau_m's vertex)."""
    import numpy as np
    from polytope.lp import LPStatus

    # one status per end point; the worse of the two is reported (any status
    # other than OPTIMAL marks the packing as uncertain)
    bad = [s for s in (ys.status_min, ys.status_max) if s is not LPStatus.OPTIMAL]
    return dict(tau_min=float(ys.tau_min), tau_max=float(ys.tau_max),
                f_at_tau_max=None if ys.f_max is None else np.asarray(ys.f_max, dtype=float),
                z_backbone_max=float(ys.z_backbone_max), z_vertex_max=float(ys.z_vertex_max),
                n_eff_max=int(ys.n_eff_max), zero_in_interval=bool(ys.contains_zero),
                yield_status=bad[0].name if bad else LPStatus.OPTIMAL.name)


def run_packing_task(task, existing: dict | None = None) -> dict:
    """Generate the packing of ``task`` (or reuse ``existing``), its network and yield interval.

    Parameters
    ----------
    task : PackingTask
    existing : dict, optional
        A payload holding the packing (:data:`paper_figs.run.codecs.PACKING_FIELDS`,
        and optionally its ``packing_seconds``): only its network and yield
        interval are computed.

    Returns
    -------
    dict
        positions (N, 2), radii (N,), box (2,), meta_json, z_reached, n_contacts,
        n_particles, n_rattlers, tau_min, tau_max, f_at_tau_max (n_contacts,)
        (the LP vertex at tau_m); at that vertex ``z_backbone_max`` (contacts
        with f > 1e-6 over the particles that keep one) and ``z_vertex_max``
        (the same contacts over all non-rattler particles), n_eff_max (those
        contacts); zero_in_interval (tau_min <= 0 <= tau_max), yield_status,
        packing_seconds, yield_seconds (wall) and cpu_seconds.
    """
    import numpy as np
    import yielding

    w0, c0 = _clock()
    if existing is None:
        rng = np.random.default_rng(task.rng_seed())
        packing = yielding.generate_packing(int(task.N), z=float(task.z), potential=task.potential, rng=rng)
        pay = codecs.packing_arrays(packing)
    else:
        pay = {k: existing[k] for k in codecs.PACKING_FIELDS}
        packing = codecs.packing_from_payload(pay)
    w1 = time.perf_counter()
    net = yielding.contact_network(packing)
    pay.update(z_reached=float(net.z), n_contacts=int(net.n_contacts), n_particles=int(net.n_particles),
               n_rattlers=int(len(net.rattlers)))
    pay.update(_yield_entries(yielding.yield_stress(net)))
    pay.update(packing_seconds=float(w1 - w0) if existing is None else float(existing.get("packing_seconds", 0.0)),
               yield_seconds=float(time.perf_counter() - w1),
               cpu_seconds=float(time.process_time() - c0))
    return pay


# ------------------------------------------------------------------ ensembles

@dataclass(frozen=True)
class _Pass:
    """What one sampling call did (the pass history of a payload)."""

    converged: bool
    n_steps: int
    rhat: float
    ess: float
    wall: float
    cpu: float
    short_burn: bool

    @classmethod
    def of(cls, res, wall: float, cpu: float, short_burn: bool) -> "_Pass":
        """The pass that returned the SampleResult ``res``."""
        return cls(bool(res.converged), int(res.n_steps), float(res.rhat), float(res.ess), float(wall),
                   float(cpu), bool(short_burn))


def _burn_in_cut_short(res) -> bool:
    """True if the sampler says the time budget ended this run's burn-in early."""
    return res.state is not None and res.counters["burn_in_stopped_by"] == "time_budget"


def _first_pass_done(task, converged: bool, short_burn: bool) -> bool:
    """A first pass is the result when it converged, unless its burn-in was cut short and
    the task continues such passes (the report would flag its warning)."""
    return bool(converged) and not (short_burn and task.continue_short_burn_in)


def first_pass_use(task, payload: dict) -> str | None:
    """What a stored first pass of ``task`` is good for: ``"final"`` (it is the result),
    ``"resume"`` (continue its chains) or None (sample again)."""
    res = codecs.decode_sample(payload)
    if _first_pass_done(task, res.converged, bool(payload["burn_in_cut_short"])):
        return "final"
    return "resume" if res.state is not None else None


def _continuation_budget(task, converged: bool, state, steps_done: int,
                         elapsed: float) -> dict | None:
    """Keyword arguments of the continuation of a first pass that has not converged, or None.

    Seconds mode: the rest of ``task.max_time`` after the first pass's
    ``elapsed`` wall seconds (with the target-error stop); nothing if less
    than a tenth of the first-pass budget is left.  Steps mode (``n_steps``):
    ``max_steps - steps_done`` more steps.
    """
    if converged or state is None:
        return None
    if task.n_steps is not None:
        extra = int(task.max_steps or 0) - int(steps_done)
        return dict(n_steps=extra) if extra >= 1 else None
    left = float(task.max_time or 0.0) - float(elapsed)
    if left < 0.1 * float(task.time_budget):
        return None
    return dict(time_budget=left, target_rel_error=task.target_rel_error)


def _setup(task, packing_payload: dict):
    """``(P, base entries, labels, warnings)``: F_tau of the task's packing and what it records."""
    import yielding

    net = codecs.network_from_payload(packing_payload)
    labels = obs.phi_labels(net.phi, task.n_phi_bins) if obs.uses_labels(task.observables) else None
    # the exact interval was computed with the packing: passing it saves the two
    # LPs force_space would otherwise solve; at an end point of it force_space
    # returns the optimal face of the yield LP
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        P = yielding.force_space(net, float(task.tau), interval=(float(packing_payload["tau_min"]),
                                                                float(packing_payload["tau_max"])))
    base = {"tau": float(task.tau), "tau_m": float(task.tau_m), "z_reached": float(net.z),
            "n_contacts": int(net.n_contacts), "n_particles": int(net.n_particles)}
    return P, base, labels, [str(w.message) for w in caught]


def _runner(task, P, labels):
    """``run(**kw) -> (SampleResult, warnings)``: one call of the sampler on ``P``."""
    import polytope

    def run(**kw):
        # the sampler's warnings (not converged...) are recorded in the result and
        # reported as UNCERTAIN in the report; keep them out of the worker's stderr
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            r = polytope.sample(P, chains=task.chains, keep_samples=False, jobs=getattr(task, "jobs", 1), **kw)
        if r.dim == 0:
            # a single network (e.g. the optimal face at tau_m is a vertex): exact observables
            r = dataclasses.replace(r, observables=obs.at_point(task, r.mean, labels))
        return r, [str(w.message) for w in caught]
    return run


def _first_pass(task, run, labels, resume: dict | None):
    """``(result or None, warnings, _Pass, state)`` of the first pass: sampled, or the stored one."""
    import numpy as np

    if resume is not None:
        r = codecs.decode_sample(resume)
        p1 = _Pass.of(r, resume["sampler_wall_time"], resume["sampler_cpu_time"],
                      resume["burn_in_cut_short"])
        return None, [], p1, r.state
    kw = dict(method=task.method, n_steps=task.n_steps,
              time_budget=task.time_budget if task.n_steps is None else None,
              target_rel_error=task.target_rel_error if task.n_steps is None else None,
              observables=obs.specs_for(task, labels),
              # seeded from the first-pass inputs: the first pass does not depend on the cap
              rng=np.random.default_rng(task.sampler_seed))
    # the build's own rule (RunConfig.rounding, near_yield_rounding): None means no rounding here,
    # not the library default rounding="auto"
    kw["rounding"] = task.rounding
    s0 = time.perf_counter()
    res, caught = run(**kw)
    p1 = _Pass.of(res, time.perf_counter() - s0, res.cpu_time, _burn_in_cut_short(res))
    return res, caught, p1, res.state


def _payload(task, base: dict, res, caught: list, passes: list, setup: float) -> dict:
    """The payload of ``res`` (the last pass) with the pass history and the observables' extras."""
    d = dict(base)
    d.update(codecs.encode_sample(res))
    d.update(obs.encode(task, res))
    d.update(warnings=" | ".join(dict.fromkeys([*map(str, res.warnings), *caught])),
             sampler_wall_time=float(sum(p.wall for p in passes)),
             sampler_cpu_time=float(sum(p.cpu for p in passes)),
             passes=len(passes), n_steps_total=int(sum(p.n_steps for p in passes)),
             pass1_rhat=passes[0].rhat, pass1_ess=passes[0].ess,
             pass1_converged=passes[0].converged, pass1_wall_time=passes[0].wall,
             burn_in_cut_short=passes[-1].short_burn, setup_seconds=float(setup))
    return d


def _restamped(payload: dict, w0: float, c0: float) -> dict:
    """A stored payload as the result of this call (its own wall and CPU time)."""
    out = dict(payload)
    out.update(wall_time=time.perf_counter() - w0, cpu_time=time.process_time() - c0)
    return out


def run_sample_task(task, packing_payload: dict, resume: dict | None = None) -> dict:
    """Sample F_tau of one packing, measuring only ``task.observables`` (plus the moments).

    At an end point of the yield interval F_tau is the optimal face of the
    yield LP (:func:`yielding.force_space`): sampled like any force space, and
    a single network (``dim == 0``, L = 0 exactly) when the face is a vertex.
    A first pass (``time_per_task``) that has not converged is continued
    exactly up to the cap (see :func:`_continuation_budget`).  ``resume``, a
    stored first-pass payload that had not converged (with its chain state),
    skips the first pass and continues it.  When a continuation ran, the
    returned dict carries the first pass's own payload under
    ``"first_pass_payload"`` (:func:`paper_figs.run.execute.execute` stores it separately).

    Returns
    -------
    dict
        The sampler's result of the last pass under ``"result."``
        (:func:`paper_figs.run.codecs.decode_sample` reads it back); ``tau, tau_m,
        z_reached, n_contacts, n_particles``; ``warnings`` (the result's and
        those raised while building F_tau and sampling, joined); the
        observables' extras (``snapshot`` (n_contacts,)); the pass history
        ``passes`` (1 or 2), ``pass1_rhat``, ``pass1_ess``, ``pass1_converged``,
        ``pass1_wall_time`` (s), ``n_steps_total``, ``sampler_wall_time`` and
        ``sampler_cpu_time`` (s, all passes), ``burn_in_cut_short``,
        ``setup_seconds``; with a ladder, ``ladder_*`` arrays (n_rungs,);
        ``wall_time`` and ``cpu_time``: what this call cost.
    """
    w0, c0 = _clock()
    P, base, labels, setup_warnings = _setup(task, packing_payload)
    setup = time.perf_counter() - w0
    run = _runner(task, P, labels)
    res, caught, p1, state = _first_pass(task, run, labels, resume)
    caught = caught + setup_warnings
    more = _continuation_budget(task, _first_pass_done(task, p1.converged, p1.short_burn), state,
                                p1.n_steps, p1.wall)
    if more is None and res is None:
        # a stored first pass that cannot be continued within this cap: it is the result
        return _restamped(resume, w0, c0)
    passes, first_payload = [p1], None
    if more is not None:
        if res is not None:
            # the first pass as it stands, for the cache: a later build with a
            # larger cap continues it instead of sampling again
            first_payload = _payload(task, base, res, caught, [p1], setup)
            first_payload.update(wall_time=float(setup + p1.wall), cpu_time=float(p1.cpu))
        # exact continuation: same chains, generators, kernel options, rounding
        # map and pilot mean, no new burn-in; the estimate is the new segment's
        res2, caught2 = run(method=state.method, state=state, observables=obs.specs_for(task, labels), **more)
        if p1.converged and not res2.converged:
            # continued only for its short burn-in, and the new segment did not
            # reach the convergence test within the cap: the converged first pass stands
            if res is None:
                return _restamped(resume, w0, c0)
            first_payload = None
        else:
            res, caught = res2, caught2 + setup_warnings
            passes.append(_Pass.of(res2, res2.wall_time, res2.cpu_time, False))
    out = _payload(task, base, res, caught, passes, setup)
    if task.ladder:
        out.update(_ladder(task, res, run))
    w1, c1 = _clock()
    out.update(wall_time=w1 - w0, cpu_time=c1 - c0)
    if first_payload is not None:
        out["first_pass_payload"] = first_payload
    return out


def _ladder(task, res, run) -> dict:
    """Error against run time: continue ``res``'s chains once per rung of ``task.ladder``.

    Each rung runs its whole length (seconds, or kernel steps in steps mode)
    without the target-error stop and is estimated from its own samples only;
    consecutive rungs are nearly independent when a rung is much longer than
    the autocorrelation time.  Returns arrays ``ladder_*`` of shape (n_rungs,).
    """
    import numpy as np

    rows = []
    state = res.state
    for b in (task.ladder_steps if task.n_steps is not None else task.ladder):
        if state is None:      # dim 0: nothing to continue
            break
        kw = dict(n_steps=int(b)) if task.n_steps is not None else dict(time_budget=float(b))
        r, _ = run(method=res.method, state=state, **kw)
        rows.append((float(b), r.cpu_time, r.wall_time, r.mean_sq_distance, r.mean_sq_distance_stderr,
                     r.rhat, r.ess, float(r.converged), r.n_samples, r.n_steps))
        state = r.state
    cols = ("budget", "cpu_time", "wall_time", "L2", "L2_stderr", "rhat", "ess", "converged",
            "n_samples", "n_steps")
    arr = np.array(rows, dtype=float).reshape(len(rows), len(cols))
    return {f"ladder_{c}": arr[:, k].copy() for k, c in enumerate(cols)}
