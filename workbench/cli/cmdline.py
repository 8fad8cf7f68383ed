"""The command-line framework: commands are typed functions, parsed with the standard library's argparse.

A command is a function whose parameters are annotated ``Annotated[T, Option("--name", help=...)]`` or
``Annotated[T, Argument(help=...)]`` (the vocabulary of typer, which the CLI used before): the type
``T`` (``str``, ``int``, ``float``, ``bool``, ``Path``, an ``enum.Enum``, ``list[...]``,
``tuple[str, str]``, each optionally ``| None``) says how a value is parsed, the default says whether
it is required. :class:`Group` collects commands and sub-groups (``workbench label set``);
:meth:`Group.run` parses ``argv`` and calls the command, whose returned int is the exit status.

Why not typer: typer 0.29 validates every value through pydantic, and typer with its copy of click
costs 0.2-0.25 s of every command's start-up (issue 18: the fixed start-up of ``ingest`` is at most
0.4 s). argparse imports in about 10 ms, and a command's parser is built only when it runs (the root
help needs only the docstrings).

Usage errors (an unknown command or option, a bad or missing value) raise
:class:`CommandLineError` (a :class:`~workbench.core.UsageError`): the usage line, a hint and
``Error: <reason>``, exit status 2.
"""

from __future__ import annotations

import enum
import inspect
import os
import sys
import textwrap
import types
import typing
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from workbench.core.errors import UsageError

if TYPE_CHECKING:
    pass

__all__ = ["Argument", "Command", "CommandLineError", "Exit", "Group", "Option", "Param", "echo"]

def echo(text: object = "", err: bool = False, nl: bool = True) -> None:
    """Print ``text`` (and a newline unless ``nl=False``) to standard output, or error with ``err``;
    flushed, so that lines interleave with a progress display and with other processes' output."""
    stream = sys.stderr if err else sys.stdout
    stream.write(f"{text}\n" if nl else str(text))
    stream.flush()


class Exit(Exception):  # noqa: N818 (the name says what it does, as click's and typer's do)
    """Stop the command with ``code`` (0: success), printing nothing more."""

    def __init__(self, code: int = 0) -> None:
        super().__init__(code)
        self.exit_code = code


class CommandLineError(UsageError):
    """The command line itself is wrong (an unknown command or option, a bad or missing value): exit
    status 2, shown with the usage line and a hint."""

    def __init__(self, message: str, usage: str = "", prog: str = "") -> None:
        super().__init__(message)
        self.message, self.usage, self.prog = message, usage, prog

    def show(self) -> None:
        """Print the usage line, where to find help, and the reason, to standard error."""
        lines = [self.usage.rstrip()] if self.usage else []
        if self.prog:
            lines.append(f"Try '{self.prog} --help' for help.")
        lines += ["", f"Error: {self.message}"] if lines else [f"Error: {self.message}"]
        echo("\n".join(lines), err=True)


class Option:
    """An option of a command: ``Annotated[T, Option("--name", help=...)]``.

    ``"--yes/--no"`` declares a pair of flags for a ``bool | None`` (None when neither is given);
    ``min`` bounds a number; ``envvar`` is read when the option is not given; the default is shown
    in the help (``[default: X]``) unless it is None or False or ``show_default=False``."""

    def __init__(self, *decls: str, help: str = "", min: float | None = None,
                 envvar: str | None = None, metavar: str | None = None, show_default: bool = True,
                 callback: Callable[[Any], None] | None = None, is_eager: bool = False) -> None:
        self.decls, self.help, self.min, self.envvar = decls, help, min, envvar
        self.metavar, self.show_default = metavar, show_default
        self.callback, self.is_eager = callback, is_eager


class Argument:
    """A positional argument of a command: ``Annotated[T, Argument(help=...)]``; a ``list`` takes one
    or more values (any number when it has a default), a default makes it optional."""

    def __init__(self, help: str = "", metavar: str | None = None) -> None:
        self.help, self.metavar = help, metavar
        self.min: float | None = None


_MISSING: Any = inspect.Parameter.empty


@dataclass(frozen=True)
class Param:
    """One parameter of a command, resolved from its annotation and default."""

    name: str  # the function's parameter name
    kind: str  # "option" or "argument"
    decls: tuple[str, ...]  # option names ("--store"); for a flag pair the second is the "off" flag
    base: Any  # str, int, float, bool, Path or an Enum class
    multiple: bool  # list[...]: a repeatable option, or an argument taking several values
    arity: int  # values per occurrence (2 for tuple[str, str])
    default: Any
    info: Option | Argument

    @property
    def required(self) -> bool:
        return self.default is _MISSING

    @property
    def is_flag(self) -> bool:
        return self.kind == "option" and self.base is bool

    @property
    def key(self) -> str:
        """How the help and the tests name it: the first option name, or the argument's name."""
        return self.decls[0] if self.kind == "option" else self.name

    @property
    def metavar(self) -> str:
        if self.info.metavar:
            return self.info.metavar
        if isinstance(self.base, type) and issubclass(self.base, enum.Enum):
            return "<" + "|".join(str(m.value) for m in self.base) + ">"
        if self.kind == "argument":
            return self.name.upper().rstrip("_") + ("..." if self.multiple else "")
        return {int: "INTEGER", float: "FLOAT", Path: "PATH"}.get(self.base, "TEXT")

    def shown(self) -> str:
        """The parameter as the help shows it, e.g. ``--store PATH`` or ``--valid / --invalid``."""
        if self.kind == "argument":
            return self.metavar
        if self.is_flag:
            return " / ".join(self.decls)
        return f"{self.decls[0]} {' '.join([self.metavar] * self.arity)}"

    def help_text(self) -> str:
        """Its help with what the help adds: choices, range, environment variable, default, required."""
        info = self.info
        extra = []
        if info.min is not None:
            extra.append(f"x>={info.min:g}")
        if isinstance(info, Option) and info.envvar:
            extra.append(f"env var: {info.envvar}")
        shown_default = (isinstance(info, Option) and info.show_default) or self.kind == "argument"
        if (shown_default and not self.required and self.default is not None and self.default is not False
                and not self.is_flag):
            value = self.default.value if isinstance(self.default, enum.Enum) else self.default
            extra.append(f"default: {value}")
        if self.required:
            extra.append("required")
        return " ".join(info.help.split()) + (f"  [{'; '.join(extra)}]" if extra else "")

    def convert(self, value: str, opt: str) -> Any:
        """One value from the command line (or the environment) as the parameter's type."""
        base = self.base
        try:
            if isinstance(base, type) and issubclass(base, enum.Enum):
                return base(value)
            if base is int:
                number: float = int(value)
            elif base is float:
                number = float(value)
            else:
                return Path(value) if base is Path else value
        except ValueError:
            if isinstance(base, type) and issubclass(base, enum.Enum):
                choices = ", ".join(f"'{m.value}'" for m in base)
                raise CommandLineError(f"Invalid value for '{opt}': '{value}' is not one of {choices}.") \
                    from None
            kind = "integer" if base is int else "number"
            raise CommandLineError(f"Invalid value for '{opt}': '{value}' is not a valid {kind}.") from None
        if self.info.min is not None and number < self.info.min:
            raise CommandLineError(f"Invalid value for '{opt}': {value} is not in the range "
                                   f"x>={self.info.min:g}.")
        return number


def _resolve(func: Callable[..., Any]) -> list[Param]:
    """The parameters of a command function, from its (possibly string) annotations."""
    hints = typing.get_type_hints(func, include_extras=True)
    out = []
    for name, p in inspect.signature(func).parameters.items():
        hint = hints.get(name, str)
        info: Option | Argument | None = None
        if typing.get_origin(hint) is typing.Annotated:
            hint, *meta = typing.get_args(hint)
            info = next((m for m in meta if isinstance(m, (Option, Argument))), None)
        if info is None:
            info = Argument() if p.default is _MISSING else Option()
        base, multiple, arity = _shape(hint, func, name)
        if isinstance(info, Option):
            decls = info.decls or (f"--{name.strip('_').replace('_', '-')}",)
            decls = tuple(d for decl in decls for d in decl.split("/"))
            kind = "option"
        else:
            decls, kind = (), "argument"
        out.append(Param(name, kind, decls, base, multiple, arity, p.default, info))
    return out


def _shape(hint: Any, func: Callable[..., Any], name: str) -> tuple[Any, bool, int]:
    """(base type, multiple, arity) of an annotation: ``list[Path] | None`` -> (Path, True, 1)."""
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        [hint] = [a for a in args if a is not type(None)]
        args = typing.get_args(hint)
    origin = typing.get_origin(hint)
    if origin is list:
        return args[0], True, 1
    if origin is tuple:
        return args[0], False, len(args)
    if hint in (str, int, float, bool, Path) or (isinstance(hint, type) and issubclass(hint, enum.Enum)):
        return hint, False, 1
    raise TypeError(f"{func.__qualname__}({name}): the command line cannot parse {hint!r}")


def _help_width() -> int:
    import shutil

    return max(60, min(shutil.get_terminal_size().columns, 110))


def _first_line(doc: str | None) -> str:
    text = inspect.cleandoc(doc or "")
    return " ".join(text.split("\n\n")[0].split())


class _Parser:
    """The argparse parser of one command; usage errors become :class:`CommandLineError`."""

    def __init__(self, prog: str, help_text: str, params: Sequence[Param]) -> None:
        import argparse

        class Formatter(argparse.RawDescriptionHelpFormatter):
            """Wraps help at spaces only (``study-code`` stays whole); ``Usage:`` as in errors."""

            def _split_lines(self, text: str, width: int) -> list[str]:
                return textwrap.wrap(text, width, break_on_hyphens=False, break_long_words=False)

            def add_usage(self, usage: Any, actions: Any, groups: Any, prefix: str | None = None) -> None:
                super().add_usage(usage, actions, groups, "Usage: " if prefix is None else prefix)

        class Parser(argparse.ArgumentParser):
            def error(self, message: str) -> typing.NoReturn:
                raise CommandLineError(_reword(message), self.format_usage(), prog)

        self.prog = prog
        positional = [p.metavar if p.required else f"[{p.metavar}]" for p in params if p.kind == "argument"]
        self.parser = Parser(prog=prog, usage=" ".join([prog, "[OPTIONS]", *positional]),
                             description=help_text, allow_abbrev=False, formatter_class=Formatter,
                             add_help=False)
        # shown, never acted on: Command.run prints the help when --help comes before any "--"
        self.parser.add_argument("-h", "--help", dest="_help", action="store_true",
                                 help="Show this message and exit.")
        args_group = self.parser.add_argument_group("arguments") if any(
            p.kind == "argument" for p in params) else None
        for p in params:
            text = p.help_text().replace("%", "%%")
            if p.kind == "argument":
                nargs: Any = ("+" if p.required else "*") if p.multiple else (None if p.required else "?")
                assert args_group is not None
                args_group.add_argument(p.name, nargs=nargs, metavar=p.metavar.removesuffix("..."), help=text)
            elif p.is_flag and len(p.decls) == 2:
                on, off = p.decls
                self.parser.add_argument(on, dest=p.name, action="store_const", const=True, default=None,
                                         help=text)
                self.parser.add_argument(off, dest=p.name, action="store_const", const=False,
                                         default=None, help=f"The opposite of {on}.")
            elif p.is_flag:
                self.parser.add_argument(*p.decls, dest=p.name, action="store_const", const=True,
                                         default=None, help=text)
            else:
                self.parser.add_argument(*p.decls, dest=p.name, action="append" if p.multiple else "store",
                                         nargs=p.arity if p.arity > 1 else None, default=None,
                                         required=p.required, metavar=p.metavar, help=text)

    def format_help(self) -> str:
        return self.parser.format_help()

    def parse(self, args: list[str]) -> dict[str, Any]:
        # options may come between arguments (as click allows); after "--" everything is an argument,
        # which argparse's intermixed parsing loses, so that case is parsed in order
        parse = self.parser.parse_known_args if "--" in args else self.parser.parse_known_intermixed_args
        ns, extra = parse(args)
        if extra:
            unknown = [a for a in extra if a.startswith("-") and a != "-"]
            if unknown:
                hint = _did_you_mean(unknown[0], self._options())
                raise CommandLineError(f"No such option: {unknown[0]}{hint}",
                                 self.usage(), self.prog)
            raise CommandLineError(f"Got unexpected extra argument{'s' if len(extra) > 1 else ''} "
                             f"({' '.join(extra)})", self.usage(), self.prog)
        return {k: v for k, v in vars(ns).items() if k != "_help"}

    def _options(self) -> list[str]:
        return [o for a in self.parser._actions for o in a.option_strings]

    def usage(self) -> str:
        return self.parser.format_usage()


def _reword(message: str) -> str:
    """argparse's wording in the words a click user knows."""
    prefix = "the following arguments are required: "
    if message.startswith(prefix):
        missing = message.removeprefix(prefix).split(", ")
        options = [m for m in missing if m.startswith("-")]
        if options:
            return f"Missing option '{options[0]}'."
        return f"Missing argument '{missing[0]}'."
    return message[0].upper() + message[1:] if message else message


def _did_you_mean(word: str, choices: Sequence[str]) -> str:
    import difflib

    close = difflib.get_close_matches(word, choices, n=1, cutoff=0.6)
    return f" (did you mean {close[0]}?)" if close else ""


class Command:
    """A command: its function, its name and, resolved when first needed, its parameters."""

    def __init__(self, func: Callable[..., Any], name: str) -> None:
        self.func, self.name = func, name
        self._params: list[Param] | None = None

    @property
    def help(self) -> str:
        """The command's whole help text (its docstring)."""
        return inspect.cleandoc(self.func.__doc__ or "")

    @property
    def short_help(self) -> str:
        return _first_line(self.func.__doc__)

    @property
    def params(self) -> list[Param]:
        if self._params is None:
            self._params = _resolve(self.func)
        return self._params

    def parser(self, prog: str) -> _Parser:
        return _Parser(prog, self.help, self.params)

    def run(self, args: list[str], prog: str) -> Any:
        """Parse ``args`` and call the function: its return value (an exit status or None)."""
        parser = self.parser(prog)
        if "-h" in args or "--help" in args:
            help_at = min(args.index(a) for a in ("-h", "--help") if a in args)
            if "--" not in args[:help_at]:
                echo(parser.format_help(), nl=False)
                return 0
        parsed = parser.parse(args)
        try:
            kwargs = self._values(parsed, parser, prog)
        except CommandLineError as exc:
            if not exc.usage:
                exc.usage, exc.prog = parser.usage(), prog
            raise
        return self.func(**kwargs)

    def _values(self, parsed: dict[str, Any], parser: _Parser, prog: str) -> dict[str, Any]:
        kwargs = {}
        for p in self.params:
            value = parsed.get(p.name)
            opt = p.key if p.kind == "option" else p.metavar
            if p.kind == "argument":
                if value in (None, []):
                    value = None if p.required else p.default
                elif p.multiple:
                    value = [p.convert(v, opt) for v in value]
                else:
                    value = p.convert(value, opt)
            elif value is None:
                env = p.info.envvar if isinstance(p.info, Option) else None
                if env and os.environ.get(env):
                    one = p.convert(os.environ[env], opt)
                    value = [one] if p.multiple else one
                elif p.required:
                    raise CommandLineError(f"Missing option '{p.key}'.", parser.usage(), prog)
                else:
                    value = p.default
            elif not p.is_flag:
                if p.multiple:
                    value = [p.convert(v, opt) for v in value]
                elif p.arity > 1:
                    value = tuple(p.convert(v, opt) for v in value)
                else:
                    value = p.convert(value, opt)
            kwargs[p.name] = value
        return kwargs


class Group:
    """Commands and sub-groups under one name, with optional options of their own (the root's
    ``--traceback`` and ``--version``, given before the command)."""

    def __init__(self, name: str = "", help: str = "", no_args_is_help: bool = True) -> None:
        self.name, self.help_text, self.no_args_is_help = name, help, no_args_is_help
        self.commands: dict[str, Command | Group] = {}
        self._callback: Command | None = None

    @property
    def help(self) -> str:
        return self.help_text

    @property
    def short_help(self) -> str:
        return _first_line(self.help_text)

    def command(self, name: str | None = None) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
        """Decorator: register a function as the command ``name`` (default: its name, ``_`` -> ``-``)."""

        def register(func: Callable[..., Any]) -> Callable[..., Any]:
            cmd_name = name or func.__name__.strip("_").replace("_", "-")
            self.commands[cmd_name] = Command(func, cmd_name)
            return func

        return register

    def callback(self) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
        """Decorator: the group's own options (flags only), run before its command."""

        def register(func: Callable[..., Any]) -> Callable[..., Any]:
            self._callback = Command(func, self.name)
            return func

        return register

    def add_group(self, group: Group, name: str | None = None) -> None:
        """Add a sub-group of commands (``workbench label ...``)."""
        self.commands[name or group.name] = group

    def format_help(self, prog: str) -> str:
        lines = [f"Usage: {prog} [OPTIONS] COMMAND [ARGS]...", ""]
        if self.help_text:
            lines += [f"  {self.help_text}", ""]
        if self._callback is not None:
            lines.append("Options:")
            for p in self._callback.params:
                lines.append(f"  {p.shown():18} {p.help_text()}")
            lines.append(f"  {'--help':18} Show this message and exit.")
            lines.append("")
        lines.append("Commands:")
        width = max(len(n) for n in self.commands)
        for n, c in sorted(self.commands.items()):
            lines += textwrap.wrap(c.short_help, _help_width(), initial_indent=f"  {n:{width}}  ",
                                   subsequent_indent=" " * (width + 4))
        return "\n".join(lines) + "\n"

    def run(self, args: list[str], prog: str = "") -> Any:
        """Parse ``args`` (this group's options, a command name, its arguments) and run the command."""
        prog = prog or self.name
        usage = f"Usage: {prog} [OPTIONS] COMMAND [ARGS]..."
        args = list(args)
        flags = {d: p for p in (self._callback.params if self._callback else []) for d in p.decls}
        values: dict[str, Any] = {}
        while args and args[0].startswith("-"):
            opt = args.pop(0)
            if opt in ("-h", "--help"):
                echo(self.format_help(prog), nl=False)
                return 0
            if opt not in flags:
                raise CommandLineError(f"No such option: {opt}{_did_you_mean(opt, [*flags, '--help'])}",
                                 usage, prog)
            param = flags[opt]
            values[param.name] = opt == param.decls[0]
            callback = param.info.callback if isinstance(param.info, Option) else None
            if callback is not None:
                callback(values[param.name])
        if self._callback is not None:
            self._callback.func(**values)
        if not args:
            if self.no_args_is_help:
                echo(self.format_help(prog), nl=False)
                return 0
            raise CommandLineError("Missing command.", usage, prog)
        name, rest = args[0], args[1:]
        sub = self.commands.get(name)
        if sub is None:
            hint = _did_you_mean(name, list(self.commands))
            raise CommandLineError(f"No such command '{name}'.{hint}", usage, prog)
        return sub.run(rest, f"{prog} {name}")
