"""The figure protocol: what a figure module declares, and its settings.

A figure is a module with

``NAME``, ``TITLE``
    Its command-line name and its title in the report.
``FIGSIZE``
    ``(width, height)`` in inches of the matplotlib figure the command line makes.
``Settings``
    A frozen dataclass derived from :class:`FigureSettings`: every number the
    figure chooses (which z, which tau, how many bins, its own tasks' budgets),
    with the paper's values as defaults and the reduced runs' values in
    ``PRESETS``.  ``python -m paper_figs FIG --set FIELD=VALUE`` overrides any field.
``tasks(config, settings) -> list[Need]``
    The sampled ensembles it draws (:class:`~paper_figs.run.plan.Need`).
``packings(config, settings) -> list[PackingTask]`` (optional)
    Extra packings it draws on, LP only (the tau_m spread).
``own_tasks(config, settings, data) -> list`` (optional)
    Tasks of its own (LPs, slices, windowed runs), run after the packings
    through the same executor and cache; ``data`` holds the packings.
``compute(config, settings, data) -> FigureResult``
    Its tables (tidy DataFrames), notes, uncertain results and whatever
    ``draw`` needs besides the tables; no files, no drawing.
``layout(fig) -> dict[str, Axes]``
    Its panels, laid out on a ``matplotlib.figure.Figure`` it is given.
``draw(result, axes) -> None``
    Draws the result into those axes; it neither creates figures, nor
    chooses a backend, nor saves files (the command line does all three), so
    a panel can be drawn into a user's own axes.

:mod:`paper_figs.cli` is the only caller of this protocol.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from typing import ClassVar

from ..errors import ConfigError

__all__ = ["FigureSettings", "FigureResult", "parse_setting", "settings_help"]


@dataclass
class FigureResult:
    """What a figure's ``compute`` returns.

    Attributes
    ----------
    tables : dict str -> pandas.DataFrame
        Tidy tables (one per panel); each written to ``<fig>_<table>.csv``
        and, when short, into the report.
    max_rel_error : float or None
        Largest relative standard error of any plotted estimate.
    max_rel_error_what : str
        Which estimate it is.
    notes : list of str
        Remarks printed under the figure (left-out panels, capped tau...).
    uncertain : list of str
        Results that must not be read as certain.
    extra : dict
        Anything ``draw`` needs besides the tables (networks to draw...).
    files : dict str -> callable
        Data files besides the tables: relative path -> ``write(path) -> list
        of written paths``; the command line decides whether and where
        (Fig. 1's sampled networks).
    """

    tables: dict = field(default_factory=dict)
    max_rel_error: float | None = None
    max_rel_error_what: str = ""
    notes: list = field(default_factory=list)
    uncertain: list = field(default_factory=list)
    extra: dict = field(default_factory=dict)
    files: dict = field(default_factory=dict)


@dataclass(frozen=True)
class FigureSettings:
    """Base of a figure's settings.

    A subclass is a frozen dataclass whose defaults are the paper's values;
    ``PRESETS`` maps the name of a reduced run (``"quick"``, ``"tiny"``) to the
    fields that differ from them.  Fields hold plain values (float, int,
    bool, str, or tuples of them) so that they can be set from a command line
    and enter task inputs as they are.

    Examples
    --------
    >>> @dataclass(frozen=True)
    ... class S(FigureSettings):
    ...     PRESETS: ClassVar[dict] = {"quick": {"n_bins": 8}}
    ...     n_bins: int = 16
    ...     mus: tuple = (0.0, 1.0)
    >>> S.preset("quick").n_bins, S.preset("paper").n_bins
    (8, 16)
    >>> S.preset("paper", mus="0, 0.5, inf").mus
    (0.0, 0.5, inf)
    """

    PRESETS: ClassVar[dict] = {}

    @classmethod
    def preset(cls, name: str, **overrides):
        """The settings of run ``name`` (``"paper"`` or a key of ``PRESETS``), with overrides.

        Overrides may be values or command-line text (parsed by the field's type).
        """
        base = dict(cls.PRESETS.get(name, {}))
        names = {f.name for f in dataclasses.fields(cls)}
        for k, v in overrides.items():
            if k not in names:
                raise ConfigError(f"{cls.__name__} has no setting {k!r}; settings: {', '.join(sorted(names))}")
            base[k] = parse_setting(cls, k, v) if isinstance(v, str) else v
        return cls(**base)

    def replace(self, **changes):
        """A copy with ``changes`` (values or command-line text)."""
        parsed = {k: parse_setting(type(self), k, v) if isinstance(v, str) else v for k, v in changes.items()}
        return dataclasses.replace(self, **parsed)

    def as_dict(self) -> dict:
        """The fields as a plain dict."""
        return dataclasses.asdict(self)


def _field_type(cls, name: str):
    hints = typing.get_type_hints(cls)
    return hints.get(name, str)


def _scalar(text: str, kind, name: str):
    t = text.strip()
    try:
        if kind is bool:
            if t.lower() in ("1", "true", "yes", "on"):
                return True
            if t.lower() in ("0", "false", "no", "off"):
                return False
            raise ValueError(t)
        if kind is int:
            return int(t)
        if kind is float:
            return math.inf if t.lower() in ("inf", "infinity") else float(t)
    except ValueError as e:
        want = {bool: "true or false", int: "an integer", float: "a number"}[kind]
        raise ConfigError(f"setting {name}: {text!r} is not {want}") from e
    return t


def _record_kinds(cls, name: str):
    """Entry types of a tuple-of-records field (from its default's records; None entries read as float)."""
    default = {f.name: f.default for f in dataclasses.fields(cls)}.get(name)
    if not (isinstance(default, tuple) and default and all(isinstance(r, tuple) for r in default)):
        return None
    width = len(default[0])
    kinds = []
    for i in range(width):
        seen = [type(r[i]) for r in default if len(r) == width and r[i] is not None]
        kinds.append(seen[0] if seen else float)
    return tuple(kinds)


def _record(text: str, kinds: tuple, name: str) -> tuple:
    values = text.split(":")
    if len(values) != len(kinds):
        raise ConfigError(f"setting {name}: {text.strip()!r} is not {len(kinds)} values joined by ':' "
                          f"(e.g. {':'.join('1' for _ in kinds)})")
    return tuple(None if v.strip().lower() == "none" else _scalar(v, k, name) for v, k in zip(values, kinds))


def _element_kind(cls, name: str):
    """Element type of a tuple field: from its annotation, else from its default's first entry."""
    hint = _field_type(cls, name)
    args = typing.get_args(hint)
    if args and args[0] is not Ellipsis and isinstance(args[0], type):
        return args[0]
    default = {f.name: f.default for f in dataclasses.fields(cls)}.get(name)
    if isinstance(default, tuple) and default:
        return type(default[0]) if not isinstance(default[0], bool) else bool
    return float


def parse_setting(cls, name: str, text: str):
    """Parse command-line ``text`` for field ``name`` of settings class ``cls``.

    Tuples are comma-separated (``0,0.5,inf``); a tuple of records (a field
    whose default holds tuples, such as ``((1e-5, 8), (None, 3))``) takes
    each record's values joined by ``:`` (``1e-5:8,none:3``); floats accept
    ``inf``; bools accept true/false, yes/no, 1/0; an optional field (``int |
    None``) and a record's entry accept ``none``.

    Raises
    ------
    ConfigError
        Text that is not a value of the field's type; the message names the
        field and the text.

    Examples
    --------
    >>> @dataclass(frozen=True)
    ... class S(FigureSettings):
    ...     mus: tuple[float, ...] = (0.0, 1.0)
    ...     cap: int | None = None
    ...     levels: tuple = ((1e-5, 8), (None, 3))
    >>> parse_setting(S, "mus", "0, 0.5, inf"), parse_setting(S, "cap", "12"), parse_setting(S, "cap", "none")
    ((0.0, 0.5, inf), 12, None)
    >>> parse_setting(S, "levels", "1e-3:4, none:2")
    ((0.001, 4), (None, 2))
    >>> parse_setting(S, "cap", "twelve")
    Traceback (most recent call last):
    ...
    paper_figs.errors.ConfigError: setting cap: 'twelve' is not an integer
    """
    hint = _field_type(cls, name)
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    if len(args) < len(typing.get_args(hint)):       # an optional field: "none" is None
        if text.strip().lower() == "none":
            return None
        hint = args[0] if len(args) == 1 else str
    origin = typing.get_origin(hint) or hint
    if origin is tuple:
        parts = [p for p in text.split(",") if p.strip()]
        kinds = _record_kinds(cls, name)
        if kinds is not None:
            return tuple(_record(p, kinds, name) for p in parts)
        kind = _element_kind(cls, name)
        return tuple(_scalar(p, kind, name) for p in parts)
    if hint in (int, float, bool, str):
        return _scalar(text, hint, name)
    default = {f.name: f.default for f in dataclasses.fields(cls)}.get(name)
    return _scalar(text, type(default) if default is not None else str, name)


def settings_help(name: str, cls) -> str:
    """One line per field of ``cls``: its name, the paper's value and the presets' values."""
    lines = [f"{name}:"]
    paper = cls()
    for f in dataclasses.fields(cls):
        presets = ", ".join(f"{p} {v[f.name]!r}" for p, v in cls.PRESETS.items() if f.name in v)
        typed = ""
        if _record_kinds(cls, f.name) is not None:
            typed = "  [typed " + ",".join(":".join("none" if v is None else f"{v:g}" if isinstance(v, float) else str(v)
                                                    for v in r) for r in getattr(paper, f.name)) + "]"
        lines.append(f"  {f.name} = {getattr(paper, f.name)!r}" + (f"  ({presets})" if presets else "") + typed)
    return "\n".join(lines)
