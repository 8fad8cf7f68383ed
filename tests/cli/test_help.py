"""Help cannot drift from the code (issue 14).

Every command's help is walked. Each default it shows, the ``[default: X]`` of
:mod:`workbench.cli.cmdline` as well as the words ``(default X)``, ``(default: X)`` and
``X (default)``, must be listed in :func:`expected_defaults`, which takes the value from where the
default really lives (the config dataclass, the use case's signature); the few defaults that live only
in the command line are listed as such. The choices an option offers, as ``<a|b>`` or named in its
help, are the real ones.
"""

from __future__ import annotations

import inspect
import re
import typing
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from workbench.cli import app
from workbench.cli.cmdline import Command, Group

# "(default 0.3)", "(default: login name)", "[env var: X; default: Y]", "(repeatable; default: every run)"
_DEFAULT_WORDS = re.compile(r"(?:[(\[]|; )default:? ([^;\])]+)")
# "run (default) or random"
_MARKED_DEFAULT = re.compile(r"([\w./<>-]+) \(default\)")
_CHOICES = re.compile(r"<([^<>]*\|[^<>]*)>")


def _walk(group: Group, path: str) -> Iterator[tuple[str, Command]]:
    for name, sub in sorted(group.commands.items()):
        sub_path = f"{path} {name}".strip()
        if isinstance(sub, Group):
            yield from _walk(sub, sub_path)
        else:
            yield sub_path, sub


def commands() -> list[tuple[str, Command]]:
    """(command path, command) for every command of ``workbench``, groups expanded."""
    return list(_walk(app, ""))


def help_texts() -> dict[tuple[str, str], tuple[str, str]]:
    """(command, option or argument; "" for the command's own text) -> (what it is shown as, its help)."""
    out: dict[tuple[str, str], tuple[str, str]] = {}
    for path, cmd in commands():
        out[(path, "")] = (path, " ".join(cmd.help.split()))
        for param in cmd.params:
            out[(path, param.key)] = (param.shown(), param.help_text())
    return out


def test_the_help_a_user_sees_is_the_help_these_tests_read() -> None:
    """What ``--help`` prints carries each parameter's text, default and choices as read above."""
    for path, cmd in commands():
        shown = " ".join(cmd.parser(f"workbench {path}").format_help().split())
        for param in cmd.params:
            assert " ".join(param.help_text().split()) in shown, (path, param.key)
            assert param.key in shown if param.is_flag else param.shown() in shown, (path, param.key)


def shown_defaults() -> dict[tuple[str, str], list[str]]:
    """(command, option) -> every default its help shows, in words or in brackets."""
    out: dict[tuple[str, str], list[str]] = {}
    for key, (_shown, text) in help_texts().items():
        found = [d.strip() for d in _DEFAULT_WORDS.findall(text)] + _MARKED_DEFAULT.findall(text)
        if found:
            out[key] = sorted(found)
    return out


def default_of(func: Callable[..., Any], name: str) -> object:
    """The default of parameter ``name`` of ``func``."""
    default = inspect.signature(func).parameters[name].default
    assert default is not inspect.Parameter.empty, f"{func.__qualname__}({name}) has no default"
    return default


def default_profile() -> str:
    """The name of the feature profile used when none is given."""
    from workbench.app.perception import load_perception_config
    from workbench.features import PROFILES

    [name] = [n for n, cfg in PROFILES.items() if cfg == load_perception_config(None).features]
    return name


def expected_defaults(paths: list[str]) -> dict[tuple[str, str], list[object]]:
    """Where each default the help shows really comes from."""
    from workbench.analysis import FitConfig
    from workbench.app.config import DEFAULT_STORE
    from workbench.app.export import ExportSetup
    from workbench.app.ingest import ingest
    from workbench.app.label import export_labels, serve_labels
    from workbench.app.model import fit_model, predict, prepare_dataset
    from workbench.app.perception import compute_features
    from workbench.app.replay import ReplaySetup
    from workbench.app.report import ReportConfig, make_report
    from workbench.app.simulate import run_demo
    from workbench.sim import SimConfig
    from workbench.sim.campaign import simulate_campaign

    fit = FitConfig()
    cli_only = {  # defaults that live only in the command line: nothing else to agree with
        ("simulate", "--runs"): [90],  # the study's 90 experiments (sim.CampaignConfig)
        ("demo", "--runs"): [90],
        ("demo", "--out"): ["reports/demo"],
        ("query", "--format"): ["table"],
    }
    described = {  # defaults told in words; the test below checks what the words claim
        ("ingest", "--topics"): ["every PointCloud2 and WrenchStamped"],
        ("features", "--runs"): ["every run"],
        ("label history", "run"): ["all runs"],
        ("label export", "--out"): ["standard output"],
        # the format of a file written follows its suffix (core.format_for) unless --format says
        ("export", "--format"): ["from the suffix"],
        ("dataset", "--format"): ["from the suffix"],
        ("label export", "--format"): ["from the suffix of --out"],
        # no --model: the store's latest registered model (app.model.resolve_model)
        ("predict", "--model"): ["the store's latest model"],
        ("report", "--model"): ["the store's latest model"],
        # evaluate: the latest model of --model-store, which is the evaluated store unless given
        ("evaluate", "--model"): ["its latest model"],
        ("evaluate", "--model-store"): ["--store"],
        ("report", "--out"): ["reports/<store name>/"],
        ("replay", "--param"): ["physics.mu_static"],  # app.replay.run_replay's literal
        ("export-mcap", "--full"): ["the store's viewing copy"],  # app.export: the clouds table
    }
    real: dict[tuple[str, str], list[object]] = {
        ("ingest", "--jobs"): [default_of(ingest, "jobs")],
        ("ingest", "--profile"): [default_profile()],
        ("features", "--profile"): [default_profile()],
        ("features", "--jobs"): [default_of(compute_features, "jobs")],
        ("features", "--frames-per-task"): [default_of(compute_features, "frames_per_task")],
        ("config show", "--profile"): [default_profile()],
        ("simulate", "--format"): [SimConfig().format],
        ("simulate", "--seed"): [default_of(simulate_campaign, "seed")],
        ("simulate", "--jobs"): [default_of(simulate_campaign, "jobs")],
        ("demo", "--jobs"): [default_of(run_demo, "jobs")],
        ("demo", "--seed"): [default_of(run_demo, "seed")],
        ("fit", "--split"): [fit.split],
        ("fit", "--test-size"): [fit.test_size],
        ("fit", "--estimator"): [fit.estimator],
        ("report", "--format"): [default_of(make_report, "fmt")],
        ("report", "--max-traces"): [ReportConfig().max_traces],
        ("label serve", "--port"): [default_of(serve_labels, "port")],
        ("label serve", "--host"): ["this machine only", default_of(serve_labels, "host")],
        ("replay", "--jobs"): [ReplaySetup().jobs],
        ("replay", "--out"): [ReplaySetup().out],
        ("replay", "--seed"): [ReplaySetup().seed],
        ("replay", "--objective"): [ReplaySetup().objective],
        ("export-mcap", "--format"): [default_of(ExportSetup, "fmt")],
    }
    # fit writes no file unless --out (the model is registered in the store); predict, report and the
    # dataset and export formats have no default value, their help says what is used instead
    assert default_of(fit_model, "out") is None
    assert default_of(predict, "model_path") is None
    assert default_of(make_report, "model_path") is None
    assert default_of(prepare_dataset, "fmt") is None
    assert default_of(export_labels, "fmt") == "csv"  # what label export writes on standard output
    texts = help_texts()
    for path in paths:  # options every command of a kind shares
        if (path, "--store") in texts:
            real[(path, "--store")] = [DEFAULT_STORE]
        if (path, "--author") in texts:
            described[(path, "--author")] = ["login name"]
        if (path, "--cluster") in texts:  # app.cluster.cluster_address: the flag, [cluster] address, None
            described[(path, "--cluster")] = ["the config file's cluster address, else this machine"]
    return {**cli_only, **described, **real}


def test_every_default_the_help_shows_is_the_real_one() -> None:
    paths = [p for p, _c in commands()]
    expected = {k: sorted(str(v) for v in vs) for k, vs in expected_defaults(paths).items()}
    shown = shown_defaults()
    unlisted = sorted(set(shown) - set(expected))
    assert not unlisted, f"help shows defaults this test does not know the source of: {unlisted}"
    gone = sorted(set(expected) - set(shown))
    assert not gone, f"help no longer shows these defaults (update the test): {gone}"
    wrong = {k: (shown[k], expected[k]) for k in shown if shown[k] != expected[k]}
    assert not wrong, f"help (shown, real): {wrong}"


def test_the_defaults_told_in_words_say_what_the_code_does() -> None:
    from workbench.app.config import IngestConfig
    from workbench.app.label import serve_labels
    from workbench.app.report import default_report_dir
    from workbench.label import is_loopback
    from workbench.replay import CALIBRATABLE

    assert IngestConfig().topics == ()  # no topics named: every PointCloud2 and WrenchStamped
    from workbench.app.perception import compute_features

    # `features --frames-per-task` and ingest's [ingest] frames_per_task batch alike by default
    assert IngestConfig().frames_per_task == default_of(compute_features, "frames_per_task")
    assert is_loopback(str(default_of(serve_labels, "host")))
    assert default_report_dir(Path("somewhere/campaign")) == Path("reports/campaign")
    assert "physics.mu_static" in CALIBRATABLE
    from workbench.core import format_for

    assert [format_for(Path(f"x{s}")) for s in (".parquet", ".pq", ".csv", ".json")] == [
        "parquet", "parquet", "csv", "json"]


def _choices(key: tuple[str, str]) -> list[str]:
    shown, _text = help_texts()[key]
    [found] = _CHOICES.findall(shown)
    return found.split("|")


def test_the_choices_of_an_option_are_the_real_ones() -> None:
    from workbench.analysis import DatasetFormat, SplitKind
    from workbench.app.label import ExportKind
    from workbench.report import ReportFormat
    from workbench.sim import BagFormatName
    from workbench.store import ExportFormat

    real = {
        ("export", "--format"): ExportFormat,
        ("simulate", "--format"): BagFormatName,
        ("dataset", "--format"): DatasetFormat,
        ("fit", "--split"): SplitKind,
        ("report", "--format"): ReportFormat,
        ("label export", "--format"): ExportKind,
    }
    for key, literal in real.items():
        assert _choices(key) == list(typing.get_args(literal)), key


@pytest.mark.parametrize("path", ["ingest", "features", "config show"])
def test_the_feature_profiles_named_in_help_are_the_real_ones(path: str) -> None:
    from workbench.features import PROFILES

    _shown, text = help_texts()[(path, "--profile")]
    assert all(name in text for name in PROFILES), text


def test_replay_help_names_every_parameter_it_can_calibrate() -> None:
    from workbench.replay import CALIBRATABLE

    _shown, text = help_texts()[("replay", "--param")]
    assert all(name in text for name in CALIBRATABLE), text


def test_fit_help_names_every_estimator_and_no_stale_model() -> None:
    from workbench.analysis import ESTIMATORS

    texts = help_texts()
    _shown, text = texts[("fit", "--estimator")]
    assert all(name in text for name in ESTIMATORS), text
    assert "BayesianRidge" not in texts[("fit", "")][1]


def test_info_json_help_says_it_prints_one_array() -> None:
    _shown, text = help_texts()[("info", "--json")]
    assert "array" in text
