"""The ``hoapstack`` command: one entry point, thin subcommands.

Example::

    hoapstack info --json

Each subcommand lives in ``hoapstack/commands/<name>.py`` and provides
``register(subparsers)``, which adds its parser and sets ``func(args) -> int``.
Errors that hoapstack raises on purpose (:class:`~hoapstack.HoapError`) and bad
usage end in one line on stderr and a non-zero exit code, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from hoapstack.commands.common import UsageError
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


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="hoapstack", description=__doc__.splitlines()[0])
    from hoapstack import __version__

    parser.add_argument("--version", action="version", version=f"hoapstack {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for where in SUBCOMMANDS.values():
        try:
            module = importlib.import_module(where)
        except ModuleNotFoundError as err:
            if err.name == where:
                continue  # not built yet
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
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
