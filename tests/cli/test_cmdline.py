"""The command-line framework (cli.cmdline): what a user types is parsed as the annotations say, and
every mistake is a usage error (exit 2) that names the option and the reason."""

from __future__ import annotations

import enum
from pathlib import Path
from typing import Annotated, Any

import pytest

from workbench.cli.cmdline import Argument, CommandLineError, Group, Option
from workbench.cli.testing import CliRunner


class Colour(enum.StrEnum):
    red = "red"
    dark_blue = "dark-blue"


def _app(seen: dict[str, Any]) -> Group:
    app = Group("tool", help="A tool.")

    @app.command()
    def take(
        paths: Annotated[list[Path], Argument(help="Inputs.")],
        store: Annotated[Path, Option("--store", envvar="TOOL_STORE", help="Store.")] = Path("st"),
        jobs: Annotated[int, Option("--jobs", min=1, help="Workers.")] = 1,
        tags: Annotated[list[str] | None, Option("--tag", help="Repeatable.")] = None,
        ratio: Annotated[float | None, Option("--ratio", help="A number.")] = None,
        colour: Annotated[Colour, Option("--colour", help="A colour.")] = Colour.red,
        valid: Annotated[bool | None, Option("--valid/--invalid", help="Keep or drop.")] = None,
        window: Annotated[tuple[str, str] | None, Option("--window", help="START END.")] = None,
        force: Annotated[bool, Option("--force", help="Do it again.")] = False,
    ) -> int:
        """Take inputs."""
        seen.update(paths=paths, store=store, jobs=jobs, tags=tags, ratio=ratio, colour=colour, valid=valid,
                    window=window, force=force)
        return 3

    @app.command("must")
    def must_(out: Annotated[Path, Option("--out", help="Where.")], run: Annotated[str | None, Argument(
            help="A run.")] = None) -> None:
        """Needs --out."""
        seen.update(out=out, run=run)

    sub = Group("sub", help="Sub commands.")

    @sub.command("do-it")
    def do_it(name: Annotated[str, Argument(help="Name.")]) -> int:
        """Do it."""
        seen.update(name=name)
        return 0

    app.add_group(sub, "sub")
    return app


def _run(args: list[str]) -> tuple[Any, dict[str, Any]]:
    seen: dict[str, Any] = {}
    res = CliRunner().invoke(_app(seen), args)
    return res, seen


def test_values_are_parsed_as_their_annotations_say_and_options_mix_with_arguments() -> None:
    res, seen = _run(["take", "a", "--jobs", "2", "b", "--tag", "x", "--tag", "y", "--ratio", "0.5",
                      "--colour", "dark-blue", "--invalid", "--window", "1", "2.5", "--force"])
    assert res.exit_code == 3, res.output
    assert seen == {"paths": [Path("a"), Path("b")], "store": Path("st"), "jobs": 2, "tags": ["x", "y"],
                    "ratio": 0.5, "colour": Colour.dark_blue, "valid": False, "window": ("1", "2.5"),
                    "force": True}


def test_defaults_and_the_environment_fill_what_is_not_given(monkeypatch: pytest.MonkeyPatch) -> None:
    res, seen = _run(["take", "a"])
    assert res.exit_code == 3
    assert (seen["store"], seen["jobs"], seen["tags"], seen["valid"], seen["force"]) == (Path("st"), 1, None,
                                                                                          None, False)
    monkeypatch.setenv("TOOL_STORE", "/elsewhere")
    assert _run(["take", "a"])[1]["store"] == Path("/elsewhere")
    assert _run(["take", "a", "--store", "here"])[1]["store"] == Path("here")  # the flag wins


def test_nested_groups_and_optional_arguments() -> None:
    res, seen = _run(["sub", "do-it", "n1"])
    assert (res.exit_code, seen) == (0, {"name": "n1"})
    res, seen = _run(["must", "--out", "o"])
    assert (res.exit_code, seen) == (0, {"out": Path("o"), "run": None})


USAGE = {
    "unknown command": (["tkae", "a"], "No such command 'tkae'. (did you mean take?)"),
    "unknown option": (["take", "a", "--jbos", "2"], "No such option: --jbos (did you mean --jobs?)"),
    "abbreviated option": (["take", "a", "--sto", "x"], "No such option: --sto"),
    "not an integer": (["take", "a", "--jobs", "two"], "Invalid value for '--jobs': 'two' is not a valid "
                       "integer."),
    "below the minimum": (["take", "a", "--jobs", "0"], "Invalid value for '--jobs': 0 is not in the range "
                          "x>=1."),
    "not a choice": (["take", "a", "--colour", "green"], "'green' is not one of 'red', 'dark-blue'"),
    "not a number": (["take", "a", "--ratio", "half"], "'half' is not a valid number"),
    "missing argument": (["take"], "Missing argument 'PATHS'."),
    "missing option": (["must"], "Missing option '--out'."),
    "missing value": (["take", "a", "--jobs"], "--jobs"),
    "extra argument": (["sub", "do-it", "n1", "n2"], "Got unexpected extra argument (n2)"),
    "unknown root option": (["--verbose", "take"], "No such option: --verbose"),
}


@pytest.mark.parametrize("case", USAGE, ids=list(USAGE))
def test_a_mistake_is_a_usage_error_naming_the_reason(case: str) -> None:
    args, reason = USAGE[case]
    res, seen = _run(args)
    assert res.exit_code == 2, res.output
    assert seen == {}  # the command did not run
    assert reason in res.stderr
    assert res.stderr.startswith("Usage: tool")
    assert "--help' for help." in res.stderr


def test_the_usage_error_is_raised_for_standalone_mode_false() -> None:
    res = CliRunner().invoke(_app({}), ["take", "a", "--jobs", "0"], standalone_mode=False)
    assert isinstance(res.exception, CommandLineError)


def test_help_lists_every_parameter_with_its_default_choices_and_environment() -> None:
    res, seen = _run(["take", "--help"])
    assert res.exit_code == 0
    assert seen == {}
    text = " ".join(res.stdout.split())
    for shown in ("Usage: tool take [OPTIONS] PATHS...", "Take inputs.", "--store PATH",
                  "[env var: TOOL_STORE; default: st]", "--jobs INTEGER Workers. [x>=1; default: 1]",
                  "--colour <red|dark-blue>", "[default: red]", "--valid", "--invalid", "--window TEXT TEXT",
                  "PATHS Inputs. [required]"):
        assert shown in text, shown
    root = _run(["--help"])[0].stdout
    assert "take" in root
    assert "Take inputs." in root
    assert "Sub commands." in root
    assert _run([])[0].stdout == root  # no arguments: the help
    assert "do-it" in _run(["sub"])[0].stdout


def test_a_value_after_double_dash_is_an_argument_even_when_it_looks_like_help() -> None:
    res, seen = _run(["take", "--", "--help"])
    assert res.exit_code == 3
    assert seen["paths"] == [Path("--help")]


def test_an_annotation_the_command_line_cannot_parse_is_refused_when_the_command_is_built() -> None:
    app = Group("tool")

    @app.command()
    def odd(x: Annotated[dict[str, int], Option("--x", help="?")]) -> None:
        """Odd."""

    with pytest.raises(TypeError, match="cannot parse"):
        CliRunner().invoke(app, ["odd", "--x", "1"], catch_exceptions=False)
