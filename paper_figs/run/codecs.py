"""Payload codecs: what a task's flat payload holds, and the objects it stands for.

Every task returns a flat mapping ``str -> array | scalar | str`` (what the
cache of :mod:`paper_figs.run.cache` stores, pickle-free).  Encoding and decoding
of each kind sit here side by side:

- a packing: its arrays and meta (``positions, radii, box, meta_json``) <->
  :class:`yielding.Packing` (and its :class:`yielding.ContactNetwork`);
- a sampled ensemble: the sampler's :class:`polytope.sampling.SampleResult`
  under the prefix :data:`RESULT` (``"result.mean"``, ``"result.obs.hist.counts"``,
  ``"result.state.x"``...), a thin wrapper of :func:`polytope.sampling.result.encode_result`
  / :func:`~polytope.sampling.result.decode_result`; the task's own entries
  (pass history, timings, the observables' extras) sit beside it, unprefixed.
"""

from __future__ import annotations

import json

__all__ = ["PACKING_FIELDS", "RESULT", "exact_row", "packing_arrays", "packing_from_payload",
           "network_from_payload", "encode_sample", "decode_sample"]

#: Payload entries that hold the packing itself.
PACKING_FIELDS = ("positions", "radii", "box", "meta_json")
#: Prefix of the sampler's result in a sample payload.
RESULT = "result."


def packing_arrays(packing) -> dict:
    """The payload entries of a :class:`yielding.Packing` (:data:`PACKING_FIELDS`)."""
    import numpy as np

    return {"positions": np.asarray(packing.positions), "radii": np.asarray(packing.radii),
            "box": np.asarray(packing.box), "meta_json": json.dumps(dict(packing.meta))}


def packing_from_payload(payload):
    """Inverse of :func:`packing_arrays`: the :class:`yielding.Packing` of a payload."""
    import numpy as np
    import yielding

    return yielding.Packing(positions=np.asarray(payload["positions"]), radii=np.asarray(payload["radii"]),
                            box=np.asarray(payload["box"]), meta=json.loads(payload["meta_json"]))


def network_from_payload(payload):
    """The contact network of the packing a payload holds."""
    import yielding

    return yielding.contact_network(packing_from_payload(payload))


def encode_sample(result) -> dict:
    """The payload entries of a :class:`polytope.sampling.SampleResult` (prefix :data:`RESULT`)."""
    from polytope.sampling.result import encode_result

    return {RESULT + k: v for k, v in encode_result(result).items()}


def decode_sample(payload):
    """Inverse of :func:`encode_sample`: the SampleResult stored in a payload.

    Accepts a payload as a worker returned it and as the cache gave it back
    (its 0-d arrays read as Python scalars).
    """
    import numpy as np
    from polytope.sampling.result import decode_result

    n = len(RESULT)
    return decode_result({k[n:]: np.asarray(v) for k, v in payload.items()
                          if k.startswith(RESULT) and v is not None})


def exact_row(pk: dict) -> dict:
    """The exact (LP) quantities of one packing payload, as a table row.

    ``z`` (reached), ``N_particles, n_contacts, tau_min_exact, tau_m_exact``,
    ``tau_m_pred = 2(z-4)/z`` and ``tau_m_ratio = tau_m_exact / tau_m_pred``
    with the packing's own reached z, ``z_backbone_at_tau_m, z_vertex_at_tau_m``
    (see :class:`yielding.YieldStress`), ``zero_in_interval, LP_status``.
    """
    from analysis.paper_scalings import tau_m_prediction

    z = float(pk["z_reached"])
    pred = float(tau_m_prediction(z))
    return dict(z=z, N_particles=int(pk["n_particles"]), n_contacts=int(pk["n_contacts"]),
                tau_min_exact=float(pk["tau_min"]), tau_m_exact=float(pk["tau_max"]), tau_m_pred=pred,
                tau_m_ratio=float(pk["tau_max"]) / pred, z_backbone_at_tau_m=float(pk["z_backbone_max"]),
                z_vertex_at_tau_m=float(pk["z_vertex_max"]), zero_in_interval=bool(pk["zero_in_interval"]),
                LP_status=str(pk["yield_status"]))
