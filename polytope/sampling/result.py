"""Result types of :func:`polytope.sampling.sample` and their array codec.

:func:`encode_result` / :func:`decode_result` (and :func:`encode_state` /
:func:`decode_state` for a chain state alone) turn the types into flat dicts
of numpy arrays that ``np.savez`` stores without pickling, and back,
bit-exactly.  The codec follows the dataclass fields, so a new field needs
no codec edit.
"""

from __future__ import annotations

import json
import typing
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields
from functools import cache

import numpy as np

from polytope.validation import readonly
from polytope.errors import SamplingError

__all__ = [
    "SampleResult",
    "ChainState",
    "HistogramResult",
    "LabelMeanResult",
    "ThresholdResult",
    "encode_result",
    "decode_result",
    "encode_state",
    "decode_state",
]


@dataclass(frozen=True, eq=False)
class ChainState:
    """Everything needed to continue a run exactly.

    ``sample(P, method, state=res.state, n_steps=N)`` continues every chain
    where it stopped, with the same (frozen) kernel parameters, kernel
    counters, rounding map and pilot mean; N steps then N more equals 2N
    steps with the same seed.

    Attributes
    ----------
    method : str
    x : (chains, n) float64
        Current points (all n coordinates).
    rng_states : tuple of dict
        ``bit_generator.state`` of every chain's generator.
    bit_generator : str
        Name of the bit generator class (``"PCG64"``).
    kernel_params : tuple of dict
        Frozen parameters of every chain's kernel (e.g. the ball walk's
        radius): ``Kernel(geom, **p)`` rebuilds it.
    kernel_states : tuple of dict
        Counters of every chain's kernel (``Kernel.init_state``, e.g. the
        global step counter ``steps_done`` that aligns the direction products
        of ``har`` and ``ball``).
    T : (D, D) float64 or None
        Rounding map in hull coordinates.
    pilot_mean : (n,) float64
        Mean at the end of burn-in: centre of the trace ``g = |x - m|^2``.
    thin : int
    block_samples : int
        Driver block length in kept samples (re-syncs happen on block
        boundaries of the chain's own sample counter).
    samples_done : int
        Kept samples per chain since the end of burn-in (all runs).
    dim : int
    metric : (n_free,) float64 or None
        Diagonal metric of a geometry without a basis (the Dikin rounding:
        ``SamplerGeometry.metric``).
    """

    method: str
    x: np.ndarray
    rng_states: tuple
    bit_generator: str
    kernel_params: tuple
    kernel_states: tuple
    T: np.ndarray | None
    pilot_mean: np.ndarray
    thin: int
    block_samples: int
    samples_done: int
    dim: int
    metric: np.ndarray | None = None

    @property
    def chains(self) -> int:
        return int(self.x.shape[0])


@dataclass(frozen=True, eq=False)
class HistogramResult:
    """Per-label histogram of coordinate values (see ``LabelHistogram``).

    Attributes
    ----------
    name : str
    edges : (n_bins + 1,)
    counts : (n_labels, n_bins) int64
        Over all chains, kept samples and coordinates of each label.
    underflow, overflow : (n_labels,) int64
    n_per_label : (n_labels,) int
        Coordinates (of all n) carrying each label.
    n_samples : int
        Kept samples over all chains.
    density : (n_labels, n_bins) float
        ``counts / (n_samples * n_per_label * bin_width)`` (integrates to the
        in-range fraction).  nan for labels with no coordinate.
    density_stderr : (n_labels, n_bins) float
        Batch-means standard error of ``density``.
    """

    name: str
    edges: np.ndarray
    counts: np.ndarray
    underflow: np.ndarray
    overflow: np.ndarray
    n_per_label: np.ndarray
    n_samples: int
    density: np.ndarray
    density_stderr: np.ndarray


@dataclass(frozen=True, eq=False)
class LabelMeanResult:
    """Per-label mean of the coordinates (see ``LabelMean``).

    Attributes
    ----------
    name : str
    mean : (n_labels,) float
        Expectation of the per-sample mean of the coordinates with that label.
    stderr : (n_labels,) float
        Batch-means standard error.
    n_per_label : (n_labels,) int
    """

    name: str
    mean: np.ndarray
    stderr: np.ndarray
    n_per_label: np.ndarray


@dataclass(frozen=True, eq=False)
class ThresholdResult:
    """Expected number of coordinates below a threshold (see ``Threshold``).

    Attributes
    ----------
    name : str
    threshold : float
    mean : float
    stderr : float
        Batch-means standard error.
    """

    name: str
    threshold: float
    mean: float
    stderr: float


@dataclass(frozen=True, eq=False)
class SampleResult:
    """Outcome of a uniform-sampling run (all arrays read-only).

    Attributes
    ----------
    method : str
    chains : int
    dim : int
    n_steps : int
        Kernel steps per chain after burn-in in this call.
    n_samples : int
        Kept (thinned) samples per chain that entered the estimates.
    mean, var, mean_stderr : (n,) float
        Per-coordinate mean, sample variance (pooled over chains, ddof=1,
        about the pooled mean; *not* corrected for autocorrelation, so that
        results can be pooled exactly from ``(n_samples, mean, var)``) and
        the batch-means standard error of the mean (implicit zeros: 0, 0, 0).
    mean_sq_distance : float
        Estimate of E|X - X'|^2 for two independent uniform points (L^2 of a
        force space): ``2 sum_c (var_c (N - 1) / N + Var^(mean_c))`` with
        ``N = chains * n_samples`` and ``Var^(mean_c)`` the between-chain
        estimate of the variance of the pooled mean (one chain: batch
        means).  Free of the ``O(L^2 / ESS)`` low bias of ``2 sum var``
        (kept in ``counters["mean_sq_distance_uncorrected"]``); see
        :mod:`polytope.sampling.estimates` and
        :func:`polytope.sampling.observables.unbiased_variance`.
    mean_sq_distance_stderr : float
        Monte Carlo standard error (delta method, see
        :mod:`polytope.sampling.estimates`); ``inf`` when ``converged`` is
        False (so are all other errors).
    ess : float
        Bulk effective sample size of the trace ``g = |x - m|^2``.
    rhat : float
        Rank-normalised split R-hat of ``g`` (max of bulk and folded).
    converged : bool
        ``rhat < 1.01 and ess >= 400``.
    stopped_by : str
        ``"n_steps"``, ``"time_budget"`` or ``"target_rel_error"``.
    wall_time, cpu_time : float, seconds
        ``cpu_time`` is this process's (with ``jobs > 1`` the workers' CPU
        time is not included).
    max_eq_residual : float
        ``max |A x - b| / max(1, |b|_inf)`` over the final chain points.
    min_x : float
        Smallest coordinate of the final chain points.
    observables : dict[str, HistogramResult | LabelMeanResult | ThresholdResult]
    state : ChainState or None
        For continuation (None when ``dim == 0``).
    samples : (chains, k, n) or None
        Kept samples (full-length networks), only with ``keep_samples=True``
        (all of them, ``k = n_samples``) or ``max_keep`` (``k <= max_keep``,
        evenly spread over the main phase by thinning by halving).
    sample_index : (chains, k) int64 or None
        With ``samples``: the main-phase sample number (0 to ``n_samples -
        1``, this call) of every kept sample.
    traces : dict[str, ndarray]
        Per-sample traces of this call's main phase, per chain: ``"g"``, the
        statistic ``|x - m|^2`` whose R-hat and ESS are reported, ``(chains,
        n_draws)``; every ``Threshold`` observable's count ``(chains,
        n_draws)``; every ``LabelMean``'s label means ``(chains, n_draws,
        n_labels)`` (``LabelHistogram`` has none).  Draw ``j`` is sample
        ``j * trace_stride``: at most 2^16 draws per chain are held (fewer
        for very wide traces, :func:`polytope.sampling.chains.trace_rows`),
        longer runs are thinned by halving.  :meth:`to_arviz` wraps them.
    trace_stride : int
        Main-phase samples per draw of ``traces`` (a power of 2).
    warnings : tuple of str
    counters : dict
        Kernel counters summed over chains (steps, accepted, ...; ``max_*``
        are maxima), ``max_resync_correction``, and ``setup_time`` /
        ``setup_cpu_time`` (s, before the first kernel step),
        ``burn_in_time`` / ``burn_in_cpu_time`` (s), ``burn_in_steps``
        (steps per chain actually done, minimum over chains),
        ``burn_in_steps_planned``, ``burn_in_rhat``, ``burn_in_stopped_by``
        (``"rhat"``: chains agreed; ``"burn_in"``: a fixed ``burn_in`` done;
        ``"max_doublings"``; ``"time_budget"``; ``"none"``: no burn-in),
        ``burn_in`` (the kernel counters of burn-in), ``rounding`` (the map:
        ``"none"``, ``"pilot"``, ``"ellipsoid"``, ``"matrix"`` or ``"state"``)
        and ``mean_sq_distance_uncorrected`` (``2 sum var``, the estimate
        before the bias correction).  CPU times are of this process only
        (not of workers when ``jobs > 1``).
    """

    method: str
    chains: int
    dim: int
    n_steps: int
    n_samples: int
    mean: np.ndarray
    var: np.ndarray
    mean_stderr: np.ndarray
    mean_sq_distance: float
    mean_sq_distance_stderr: float
    ess: float
    rhat: float
    converged: bool
    stopped_by: str
    wall_time: float
    cpu_time: float
    max_eq_residual: float
    min_x: float
    observables: dict = field(default_factory=dict)
    state: ChainState | None = None
    samples: np.ndarray | None = None
    sample_index: np.ndarray | None = None
    traces: dict = field(default_factory=dict)
    trace_stride: int = 1
    warnings: tuple = ()
    counters: dict = field(default_factory=dict)

    @property
    def L(self) -> float:
        """``sqrt(mean_sq_distance)``."""
        return float(np.sqrt(self.mean_sq_distance))

    @property
    def L_stderr(self) -> float:
        """Standard error of ``L`` (delta method: ``se(L^2) / (2 L)``)."""
        L = self.L
        return float(self.mean_sq_distance_stderr / (2 * L)) if L > 0 else 0.0

    def to_arviz(self, label_coords=None):
        """The traces as an ``arviz.InferenceData`` (its ``posterior`` group).

        One variable per entry of ``traces`` (dims ``chain``, ``draw`` and,
        for a ``LabelMean``, ``<name>_label``); the attributes give the
        method and ``trace_stride``.  A label without coordinates (an empty
        angle bin: its trace is NaN) is left out, so that ArviZ's diagnostics
        see only variables that exist.  ArviZ is an optional dependency.

        Parameters
        ----------
        label_coords : mapping name -> (n_labels,) array_like, optional
            Coordinates of the label dimension of a ``LabelMean`` trace, e.g.
            the angle-bin centres (:func:`analysis.to_arviz` gives them);
            default the label numbers ``0 .. n_labels - 1``.

        Raises
        ------
        ImportError
            ArviZ is not installed (``pip install arviz``).
        SamplingError
            The result holds no traces (``dim == 0``, or decoded from an
            encoding written before traces were stored).

        Examples
        --------
        >>> import numpy as np
        >>> from polytope import Polytope
        >>> from polytope.sampling import sample
        >>> res = sample(Polytope(np.ones((1, 3)), np.ones(1)), "chr", n_steps=4000, rng=0)
        >>> idata = res.to_arviz()  # doctest: +SKIP
        >>> idata.posterior["g"].shape  # doctest: +SKIP
        (4, 2000)
        """
        try:
            import warnings

            with warnings.catch_warnings():
                # ArviZ announces its refactor with a FutureWarning on import
                warnings.simplefilter("ignore", FutureWarning)
                import arviz
        except ImportError as e:
            raise ImportError("SampleResult.to_arviz needs ArviZ: pip install arviz "
                              "(or the package's 'arviz' extra)") from e
        if not self.traces:
            raise SamplingError("to_arviz: this result holds no traces (dim == 0, or decoded from an "
                                "encoding written before traces were stored)")
        post, dims, coords = self._arviz_posterior(dict(label_coords or {}))
        idata = arviz.from_dict(posterior=post, dims=dims, coords=coords)
        idata.posterior.attrs.update(method=self.method, trace_stride=int(self.trace_stride),
                                     n_samples=int(self.n_samples))
        return idata

    def _arviz_posterior(self, label_coords: dict) -> tuple:
        """``(posterior arrays, dims, coords)`` of :meth:`to_arviz`: empty labels dropped."""
        unknown = sorted(set(label_coords) - {k for k, v in self.traces.items() if v.ndim == 3})
        if unknown:
            raise SamplingError(f"to_arviz: label_coords names {unknown}, which are not label traces "
                                f"(those are {sorted(k for k, v in self.traces.items() if v.ndim == 3)})")
        post, dims, coords = {}, {}, {}
        for k, v in self.traces.items():
            v = np.asarray(v)
            if v.ndim != 3:
                post[k] = v
                continue
            c = np.arange(v.shape[2]) if k not in label_coords else np.asarray(label_coords[k])
            if c.shape != (v.shape[2],):
                raise SamplingError(f"to_arviz: label_coords[{k!r}] must have {v.shape[2]} entries; got {c.shape}")
            keep = ~np.all(np.isnan(v), axis=(0, 1))
            post[k], dims[k], coords[f"{k}_label"] = v[:, :, keep], [f"{k}_label"], c[keep]
        return post, dims, coords


    def save(self, path):
        """Write the result to ``path`` (``.npz``, compressed): every field, observable, trace and
        the chain state, exactly (:func:`encode_result`); :meth:`load` reads it back."""
        from pathlib import Path

        path = Path(path)
        if path.suffix != ".npz":
            raise SamplingError(f"SampleResult.save: the file must end in .npz; got {path.name!r}")
        tmp = path.with_name(path.name + ".part.npz")
        np.savez_compressed(tmp, **encode_result(self))
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path) -> "SampleResult":
        """The result :meth:`save` wrote (a continued run from its ``state`` is exact)."""
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except (OSError, ValueError) as e:
            raise SamplingError(f"SampleResult.load: {path} is not a readable .npz ({e})") from e
        return decode_result(arrays)


# --------------------------------------------------------------------------
# codec: results <-> flat dicts of numpy arrays
# --------------------------------------------------------------------------
#: key prefixes of the chain state and of the observables
STATE_PREFIX = "state."
OBS_PREFIX = "obs."
TRACES_PREFIX = "traces."
_TYPE_KEY = "type"
_OBSERVABLE_RESULTS = {c.__name__: c for c in (HistogramResult, LabelMeanResult, ThresholdResult)}


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"cannot encode a {type(o).__name__} as JSON")


def _encode_value(key: str, v) -> np.ndarray:
    """One field as an array: arrays as they are, scalars 0-d, containers as JSON text."""
    if isinstance(v, np.ndarray):
        return np.array(v)
    if isinstance(v, (bool, np.bool_)):
        return np.array(bool(v))
    if isinstance(v, (int, np.integer)):
        return np.array(int(v), dtype=np.int64)
    if isinstance(v, (float, np.floating)):
        return np.array(float(v), dtype=np.float64)
    if isinstance(v, str):
        return np.array(v)
    if isinstance(v, (tuple, list, dict)):
        # Python's JSON keeps ints exact (PCG64's 128-bit words) and writes
        # floats by repr (exact round trip, nan and inf included)
        return np.array(json.dumps(v, default=_json_default))
    raise SamplingError(f"encode: field {key!r} has a value of type {type(v).__name__}, "
                        "which has no array form")


@cache
def _field_types(cls) -> dict:
    """``{field name: (type, may be None)}`` from the annotations of a dataclass."""
    out = {}
    for name, tp in typing.get_type_hints(cls).items():
        args = typing.get_args(tp)
        optional = type(None) in args
        if optional:
            tp = next(a for a in args if a is not type(None))
        out[name] = (tp, optional)
    return out


def _decode_value(key: str, tp, a):
    a = np.asarray(a)
    if tp is np.ndarray:
        return readonly(np.array(a))
    if a.ndim != 0:
        raise SamplingError(f"decode: {key!r} must be a 0-d array; got shape {a.shape}")
    v = a[()]
    if tp in (tuple, dict):
        v = json.loads(str(v))
        return tuple(v) if tp is tuple else v
    return tp(v)


def _encode_fields(obj, prefix: str, skip=()) -> dict:
    return {prefix + f.name: _encode_value(prefix + f.name, getattr(obj, f.name))
            for f in fields(obj) if f.name not in skip and getattr(obj, f.name) is not None}


def _decode_fields(cls, arrays: Mapping, prefix: str, skip=()) -> dict:
    """Keyword arguments of ``cls`` from ``arrays[prefix + field]`` (absent: None or the default)."""
    types = _field_types(cls)
    kw = {}
    for f in fields(cls):
        if f.name in skip:
            continue
        key = prefix + f.name
        tp, optional = types[f.name]
        if key in arrays:
            kw[f.name] = _decode_value(key, tp, arrays[key])
        elif optional:
            kw[f.name] = None
        elif f.default is MISSING and f.default_factory is MISSING:
            raise SamplingError(f"decode: {cls.__name__} needs the key {key!r}, which is missing")
    return kw


def encode_state(st: ChainState | None) -> dict[str, np.ndarray]:
    """A chain state as a flat dict of numpy arrays (``{}`` for None).

    Keys are ``"state.<field>"``; arrays are copied, scalars become 0-d
    arrays and tuples of dicts (generator states, kernel parameters and
    counters) JSON text, so ``np.savez(..., allow_pickle=False)`` stores the
    dict and :func:`decode_state` reads it back bit-exactly.

    Examples
    --------
    >>> import numpy as np
    >>> from polytope import Polytope
    >>> from polytope.sampling import sample
    >>> P = Polytope(np.ones((1, 3)), np.ones(1))
    >>> res = sample(P, "chr", n_steps=4000, rng=0)
    >>> arrays = encode_state(res.state)
    >>> sorted(arrays)[:3]
    ['state.bit_generator', 'state.block_samples', 'state.dim']
    >>> st = decode_state(arrays)
    >>> a = sample(P, state=st, n_steps=2000)
    >>> b = sample(P, state=res.state, n_steps=2000)
    >>> bool(np.array_equal(a.state.x, b.state.x))
    True
    """
    return {} if st is None else _encode_fields(st, STATE_PREFIX)


def decode_state(arrays: Mapping[str, np.ndarray]) -> ChainState | None:
    """The :class:`ChainState` stored by :func:`encode_state` (None if it stored None).

    Keys other than ``"state.*"`` are ignored, so ``arrays`` may be a whole
    :func:`encode_result` dict or an ``np.load`` of one.

    Examples
    --------
    >>> decode_state({}) is None
    True
    """
    if not any(str(k).startswith(STATE_PREFIX) for k in arrays):
        return None
    return ChainState(**_decode_fields(ChainState, arrays, STATE_PREFIX))


def encode_result(res: SampleResult) -> dict[str, np.ndarray]:
    """A :class:`SampleResult` as a flat dict of numpy arrays.

    Keys: the field names for the scalars, arrays, ``warnings`` and
    ``counters`` (JSON text) and ``samples`` / ``sample_index`` (absent
    when not kept); ``"traces.<name>"`` for every trace;
    ``"obs.<name>.<field>"`` and ``"obs.<name>.type"`` (the result class)
    for every observable; :func:`encode_state` of ``res.state`` (absent for
    ``dim == 0``).  Every value is a numpy array that
    ``np.savez(..., allow_pickle=False)`` stores exactly.

    Examples
    --------
    >>> import io
    >>> import numpy as np
    >>> from polytope import Polytope
    >>> from polytope.sampling import Threshold, sample
    >>> P = Polytope(np.ones((1, 3)), np.ones(1))
    >>> res = sample(P, "chr", n_steps=4000, rng=0, observables=[Threshold(0.2, name="small")])
    >>> arrays = encode_result(res)
    >>> str(arrays["obs.small.type"]), arrays["ess"].shape
    ('ThresholdResult', ())
    >>> buf = io.BytesIO()
    >>> np.savez(buf, **arrays)
    >>> _ = buf.seek(0)
    >>> back = decode_result(np.load(buf, allow_pickle=False))
    >>> back.mean_sq_distance == res.mean_sq_distance, back.observables["small"].mean == res.observables["small"].mean
    (True, True)
    """
    out = _encode_fields(res, "", skip=("observables", "state", "traces"))
    for name, v in res.traces.items():
        out[TRACES_PREFIX + name] = np.array(v)
    for name, r in res.observables.items():
        pre = f"{OBS_PREFIX}{name}."
        out[pre + _TYPE_KEY] = np.array(type(r).__name__)
        out.update(_encode_fields(r, pre))
    out.update(encode_state(res.state))
    return out


def decode_result(arrays: Mapping[str, np.ndarray]) -> SampleResult:
    """The :class:`SampleResult` stored by :func:`encode_result`.

    Observables come back as their own result types, ``counters`` as a dict,
    ``warnings`` as a tuple, arrays read-only.  Keys that are not fields
    (nor ``"obs.*"`` / ``"state.*"`` / ``"traces.*"``) are ignored, so a
    payload may carry its own entries beside the codec's.  An encoding
    written before traces were stored decodes with ``traces == {}``,
    ``trace_stride == 1`` and ``sample_index`` None.

    Examples
    --------
    >>> import numpy as np
    >>> from polytope import Polytope
    >>> from polytope.sampling import sample
    >>> P = Polytope(np.ones((1, 3)), np.ones(1))
    >>> res = sample(P, "chr", n_steps=4000, rng=0, keep_samples=True)
    >>> back = decode_result(encode_result(res))
    >>> bool(np.array_equal(back.samples, res.samples)), back.counters == res.counters
    (True, True)
    """
    obs = {}
    tail = "." + _TYPE_KEY
    for key in arrays:
        key = str(key)
        if key.startswith(OBS_PREFIX) and key.endswith(tail):
            name = key[len(OBS_PREFIX):-len(tail)]
            kind = str(np.asarray(arrays[key])[()])
            if kind not in _OBSERVABLE_RESULTS:
                raise SamplingError(f"decode: {key!r} names {kind!r}, not one of {sorted(_OBSERVABLE_RESULTS)}")
            cls = _OBSERVABLE_RESULTS[kind]
            obs[name] = cls(**_decode_fields(cls, arrays, f"{OBS_PREFIX}{name}."))
    traces = {str(k)[len(TRACES_PREFIX):]: readonly(np.array(arrays[k])) for k in arrays
              if str(k).startswith(TRACES_PREFIX)}
    kw = _decode_fields(SampleResult, arrays, "", skip=("observables", "state", "traces"))
    return SampleResult(**kw, observables=obs, traces=traces, state=decode_state(arrays))
