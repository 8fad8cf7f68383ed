"""``workbench config``: print the default config file, check a file, print its JSON Schema.

Registered by :mod:`workbench.cli.main` with ``app.add_group(config_app, name="config")``; the
work is :mod:`workbench.app.configfile`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

from workbench.cli.cmdline import Argument, Group, Option, echo
from workbench.cli.common import EXIT_OK

__all__ = ["config_app"]

config_app = Group(
    name="config",
    help="The TOML config file: print every default, check a file, print its JSON Schema.",
    no_args_is_help=True,
)


@config_app.command("show")
def show(
    profile: Annotated[str | None, Option("--profile", help="Feature profile for [features]: paper "
                                          "(default) or study-code.")] = None,
    section: Annotated[list[str] | None, Option("--section", help="Only these tables (repeatable).")]
    = None,
) -> int:
    """Print a complete config file holding every default value (start a project's file from it)."""
    from workbench.app.configfile import default_toml

    echo(default_toml(profile, tuple(section or ())), nl=False)
    return EXIT_OK


@config_app.command("check")
def check(
    path: Annotated[Path, Argument(help="TOML config file.", metavar="FILE")],
) -> int:
    """Load every table of FILE and report the first problem (unknown table or key, type, range)."""
    from workbench.app.configfile import check_config

    loaded = check_config(path)
    echo(f"{path}: ok ({len(loaded)} tables checked)")
    return EXIT_OK


@config_app.command("schema")
def schema() -> int:
    """Print the JSON Schema of the config file (also in schemas/config/)."""
    from workbench.app.configfile import config_schema

    echo(json.dumps(config_schema(), indent=2))
    return EXIT_OK
