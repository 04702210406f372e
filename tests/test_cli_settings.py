"""Figure settings from the command line: ``--set [FIGURE.]FIELD=VALUE``, their errors, ``--help``
and the report header; through a stand-in figure of the figure protocol and through the real
figures that define ``Settings``."""

import dataclasses
import types
from dataclasses import dataclass
from typing import ClassVar

import pandas as pd
import pytest

from paper_figs import cli
from paper_figs.errors import ConfigError
from paper_figs.run.config import tiny_config
from paper_figs.run.figure import FigureResult, FigureSettings

SEEN = []


@dataclass(frozen=True)
class DemoSettings(FigureSettings):
    PRESETS: ClassVar[dict] = {"tiny": {"n_bins": 4}, "quick": {"n_bins": 8}}
    n_bins: int = 16
    mus: tuple = (0.0, 1.0)
    label: str = "paper"
    cap: int | None = None


def demo_module(name="demo", settings=DemoSettings):
    """A figure of the protocol (paper_figs.run.figure) that needs no task and records its settings."""
    def compute(config, s, data):
        SEEN.append(s)
        return FigureResult(tables={"t": pd.DataFrame({"n_bins": [s.n_bins]})})

    def layout(fig):
        return {"a": fig.add_subplot(1, 1, 1)}

    def draw(res, axes):
        axes["a"].plot([0, 1], [0, 1])

    return types.SimpleNamespace(NAME=name, TITLE=f"{name} stand-in", FIGSIZE=(2, 2), Settings=settings,
                                 tasks=lambda config, s: [], compute=compute, layout=layout, draw=draw)


@dataclass(frozen=True)
class OtherSettings(FigureSettings):
    n_bins: int = 32
    width: float = 1.0


@pytest.fixture
def demo_figures(monkeypatch):
    """``demo`` and ``other`` (both with ``n_bins``) as the command line's only figures."""
    mods = {"demo": demo_module(), "other": demo_module("other", OtherSettings)}
    monkeypatch.setattr(cli, "FIGURE_NAMES", tuple(mods))
    monkeypatch.setattr(cli, "DEFAULT_FIGURES", ("demo",))
    monkeypatch.setattr(cli, "figure_modules", lambda names=tuple(mods): {n: mods[n] for n in names})
    SEEN.clear()
    return mods


def run_main(tmp_path, *argv):
    return cli.main([*argv, "--out", str(tmp_path / "out"), "--no-cache", "--jobs", "1", "--no-progress"])


# ------------------------------------------------------------------ parsing the items

def test_set_items_go_to_the_named_figure_or_to_every_figure_with_the_field(demo_figures):
    f = demo_figures
    assert cli.settings_overrides(["demo.n_bins=8"], f) == {"demo": {"n_bins": "8"}}
    assert cli.settings_overrides(["n_bins=8"], f) == {"demo": {"n_bins": "8"}, "other": {"n_bins": "8"}}
    assert cli.settings_overrides(["width=2", "width=3"], f) == {"other": {"width": "3"}}   # the last wins
    assert cli.settings_overrides(["mus=0,0.5,inf"], f) == {"demo": {"mus": "0,0.5,inf"}}
    s = cli.figure_settings(f["demo"], tiny_config(), {"mus": "0,0.5,inf", "cap": "none", "label": "x=y"})
    assert s.mus == (0.0, 0.5, float("inf")) and s.cap is None and s.n_bins == 4 and s.label == "x=y"


@pytest.mark.parametrize("item, words", [
    ("bogus=1", ["no requested figure has a setting 'bogus'", "demo: n_bins, mus, label, cap",
                 "other: n_bins, width"]),
    ("demo.width=1", ["figure demo has no setting 'width'", "other: n_bins, width"]),
    ("fig9.n_bins=1", ["'fig9' is not a requested figure"]),
    ("n_bins", ["expected [FIGURE.]FIELD=VALUE"]),
])
def test_unknown_settings_are_named_errors_listing_the_settings(demo_figures, item, words):
    with pytest.raises(ConfigError) as e:
        cli.settings_overrides([item], demo_figures)
    assert all(w in str(e.value) for w in words), str(e.value)


def test_a_field_of_a_figure_not_requested_is_an_error(demo_figures):
    with pytest.raises(ConfigError, match="no requested figure has a setting 'width'.*demo: n_bins"):
        cli.settings_overrides(["width=2"], {"demo": demo_figures["demo"]})


# ------------------------------------------------------------------ through the command line

def test_set_reaches_the_figure_and_the_report_header(demo_figures, tmp_path):
    assert run_main(tmp_path, "demo", "other", "--set", "demo.n_bins=8", "--set", "mus=0,inf") == 0
    demo, other = SEEN
    assert (demo.n_bins, demo.mus, other.n_bins) == (8, (0.0, float("inf")), 32)
    report = (tmp_path / "out" / "report.md").read_text()
    assert ("**figure settings**: preset 'paper'; changed by --set: demo: n_bins = 8 (preset 16), "
            "mus = (0.0, inf) (preset (0.0, 1.0))") in report
    assert (tmp_path / "out" / "demo.png").exists() and (tmp_path / "out" / "demo.pdf").exists()


def test_the_report_header_says_when_the_preset_is_unchanged(demo_figures, tmp_path):
    assert run_main(tmp_path, "demo") == 0
    assert SEEN[0].n_bins == 16
    assert "**figure settings**: preset 'paper', unchanged" in (tmp_path / "out" / "report.md").read_text()


@pytest.mark.parametrize("argv, words", [
    (["--set", "bogus=1"], ["bogus", "settings of the requested figures: demo: n_bins, mus, label, cap"]),
    (["--set", "demo.n_bins=abc"], ["settings of demo", "n_bins", "'abc' is not an integer"]),
    (["--set", "demo.mus=0,x"], ["mus", "'x' is not a number"]),
])
def test_bad_settings_exit_2_before_any_task(demo_figures, tmp_path, capsys, argv, words):
    assert run_main(tmp_path, "demo", *argv) == 2
    err = capsys.readouterr().err
    assert all(w in err for w in words), err
    assert SEEN == [] and not (tmp_path / "out" / "report.md").exists()


def test_help_lists_every_figures_settings_and_the_studies(demo_figures, capsys):
    with pytest.raises(SystemExit) as e:
        cli.parse_args(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "--set [FIGURE.]FIELD=VALUE" in out
    assert "demo:\n  n_bins = 16  (tiny 4, quick 8)\n  mus = (0.0, 1.0)\n" in out
    assert "other:\n  n_bins = 32\n  width = 1.0" in out
    for cmd in ("spread", "sweep", "scaling"):
        assert f"\n  {cmd} " in out


def test_the_package_help_lists_the_studies(capsys):
    with pytest.raises(SystemExit):
        cli.parse_args(["--help"])
    out = capsys.readouterr().out
    assert all(f"\n  {cmd} " in out for cmd in cli.STUDY_COMMANDS) and "figure settings" in out


# ------------------------------------------------------------------ the real figures

def _real_with_settings():
    mods = cli.figure_modules(cli.FIGURE_NAMES)
    return {n: m for n, m in mods.items() if getattr(m, "Settings", None) is not None}


def _text(v, sep=",") -> str:
    """Command-line text of a settings value (a tuple of records: records joined by ',', entries by ':')."""
    if isinstance(v, tuple):
        return sep.join(_text(x, ":") for x in v)
    return ("true" if v else "false") if isinstance(v, bool) else ("none" if v is None else str(v))


def test_set_reaches_the_settings_of_every_real_figure_that_has_them(monkeypatch):
    real = _real_with_settings()
    if not real:
        pytest.skip("no figure module defines Settings")
    cfg = tiny_config()
    for name, mod in real.items():
        s0 = mod.Settings.preset(cfg.name)
        for f in dataclasses.fields(mod.Settings):
            v = getattr(s0, f.name)
            if isinstance(v, (tuple, bool, int, float, str)):
                over = cli.settings_overrides([f"{name}.{f.name}={_text(v)}"], {name: mod})
                assert getattr(cli.figure_settings(mod, cfg, over[name]), f.name) == v, (name, f.name)
    seen = {}
    monkeypatch.setattr(cli, "build", lambda *a, **kw: seen.update(kw) or types.SimpleNamespace(
        report=None, wall_seconds=0.0, statuses=[], exit_code=0))
    name, mod = next(iter(real.items()))
    field = dataclasses.fields(mod.Settings)[0].name
    text = _text(getattr(mod.Settings.preset("paper"), field))
    assert cli.main([name, "--no-cache", "--jobs", "1", "--set", f"{name}.{field}={text}"]) == 0
    assert seen["settings"] == {name: {field: text}}


def test_a_tuple_of_records_is_set_with_colons_and_checked_at_once():
    from paper_figs import fig_tails
    mods = {"tails": fig_tails}
    over = cli.settings_overrides(["tails.levels=1e-4:3, none:2"], mods)
    assert cli.figure_settings(fig_tails, tiny_config(), over["tails"]).levels == ((1e-4, 3), (None, 2))
    with pytest.raises(ConfigError, match=r"setting levels: '1e-4' is not 2 values joined by ':'"):
        fig_tails.Settings.preset("tiny", levels="1e-4")
    with pytest.raises(ConfigError, match=r"tails: levels: only the last level \(and it must\) reaches the floor"):
        fig_tails.Settings.preset("tiny", levels="1e-4:3")
    with pytest.raises(ConfigError, match=r"levels: every level needs m >= 2 draws"):
        fig_tails.Settings.preset("tiny", levels="1e-4:1,none:2")
