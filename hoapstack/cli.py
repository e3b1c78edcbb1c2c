"""The ``hoapstack`` command: one entry point, thin subcommands.

Example::

    hoapstack info --json

Each subcommand lives in ``hoapstack/commands/<name>.py`` and provides
``register(subparsers)``, which adds its parser and sets ``func(args) -> int``.
Only the subcommand that runs is imported: ``hoapstack --help`` lists the others by the
first line of their module's docstring, read from the file, so that it does not load
DART, Zenoh, pinocchio or numba (a whole-parser build took about 2 s on 2 cores).
Errors that hoapstack raises on purpose (:class:`~hoapstack.HoapError`) and bad
usage end in one line on stderr and a non-zero exit code, never a traceback.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import importlib.util
import logging
import sys
import tokenize
from typing import cast

from hoapstack.commands import UsageError
from hoapstack.deploy.errors import InsecureBus
from hoapstack.exceptions import HoapError

SUBCOMMANDS: dict[str, str] = {
    name: f"hoapstack.commands.{name}"
    for name in ("info", "sim", "bench", "plot", "emulate", "train", "eval", "sweep", "deploy",
                 "replay", "robustness", "results")
} | {
    name: f"hoapstack.commands.deployment.{name}" for name in ("estop", "status", "certs", "log")
}
"""Subcommand name -> the module that provides ``register(subparsers)``."""
EXIT_USAGE, EXIT_ERROR = 2, 1


class _Parser(argparse.ArgumentParser):
    """argparse that reports bad usage in one line instead of usage + error."""

    def error(self, message: str):
        raise UsageError(f"{self.prog}: {message} (see --help)")


def summary(where: str) -> str | None:
    """The first line of module ``where``'s docstring without importing it, None if the
    module does not exist; ``"``hoapstack sim``: run a backend ..."`` -> ``"run a backend ..."``."""
    spec = importlib.util.find_spec(where)
    if spec is None or spec.origin is None:
        return None
    with tokenize.open(spec.origin) as source:  # the docstring is the file's first token
        first = next(t for t in tokenize.generate_tokens(source.readline)
                     if t.type == tokenize.STRING)
    line = ast.literal_eval(first.string).strip().splitlines()[0].split("``: ", 1)[-1]
    return line if line.endswith("...") else line.removesuffix(".")


class _LazySubcommands(argparse._SubParsersAction):
    """Subparsers that import a subcommand's module only when that subcommand is chosen.

    Until then each name maps to None (so argparse accepts it) and ``--help`` shows its
    :func:`summary`; :meth:`load` swaps the placeholder for the module's own parser.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._modules: dict[str, str] = {}

    def add_lazy(self, name: str, where: str, help: str) -> None:
        self._modules[name] = where
        self._name_parser_map[name] = None
        self._choices_actions.append(self._ChoicesPseudoAction(name, (), help))

    def load(self, name: str) -> argparse.ArgumentParser:
        """The parser of subcommand ``name``, its module imported and registered now."""
        if name in self._modules:
            where = self._modules.pop(name)
            del self._name_parser_map[name]
            self._choices_actions = [a for a in self._choices_actions if a.dest != name]
            importlib.import_module(where).register(self)
        return self._name_parser_map[name]

    def __call__(self, parser, namespace, values, option_string=None):
        if values:
            self.load(values[0])
        super().__call__(parser, namespace, values, option_string)


def build_parser() -> argparse.ArgumentParser:
    """The ``hoapstack`` parser; a subcommand's own options are added when it is parsed."""
    parser = _Parser(prog="hoapstack", description=__doc__.splitlines()[0])
    from hoapstack import __version__

    parser.add_argument("--version", action="version", version=f"hoapstack {__version__}")
    parser.register("action", "lazy_parsers", _LazySubcommands)
    sub = cast(_LazySubcommands, parser.add_subparsers(
        dest="command", metavar="COMMAND", parser_class=_Parser, action="lazy_parsers"))
    for name, where in SUBCOMMANDS.items():
        line = summary(where)
        if line is not None:  # None: not built yet
            sub.add_lazy(name, where, line)
    return parser


class _StderrLines(logging.Handler):
    """Log records as plain lines on the ``sys.stderr`` of the moment they are logged."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            sys.stderr.write(self.format(record) + "\n")
            sys.stderr.flush()
        except Exception:
            self.handleError(record)


def show_progress_lines() -> None:
    """Show the runtime's INFO lines (a slow set-up saying what it does) on stderr, once per
    process; the other packages' INFO lines stay as quiet as before."""
    runtime = logging.getLogger("hoapstack.runtime")
    if not any(isinstance(h, _StderrLines) for h in runtime.handlers):
        runtime.addHandler(_StderrLines())
        runtime.setLevel(logging.INFO)


def main(argv: list[str] | None = None) -> int:
    show_progress_lines()
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if not getattr(args, "func", None):
            parser.print_help()
            return EXIT_USAGE
        return int(args.func(args) or 0)
    except (UsageError, InsecureBus) as err:  # InsecureBus: a bus exposure not allowed
        print(f"error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except HoapError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_ERROR
    except BrokenPipeError:  # output piped into `head`: not an error of ours
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
