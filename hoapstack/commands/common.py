"""Argument types, the backend options and output helpers shared by the subcommands.

The backend options are not written here: :func:`add_backend_arguments` offers, as
``--flag``, every config field that a registered backend marks with
:func:`hoapstack.hal.config.option` (a flag several backends share is added once), and
:func:`backend_options` turns the given ones into the chosen backend's config fields,
refusing one that backend does not have.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from typing import TYPE_CHECKING, Any

import numpy as np

from hoapstack.argtypes import finite_float, positive_float, positive_int, unit_fraction
from hoapstack.commands import UsageError
from hoapstack.hal.config import CLI, cli_fields
from hoapstack.hal.exceptions import HalError

if TYPE_CHECKING:
    from hoapstack.cluster.executors import ExecutorChoice

# The executors (the learning package, multiprocessing) and the backend registry (entry
# points) are imported by the functions that use them: `hoapstack info` needs neither.

__all__ = ["UsageError", "finite_float", "positive_float", "positive_int"]  # re-exported

BACKEND_FLAGS = "backend_flags"  # the parsed args' attribute: dest -> (flag, backends)


def spread_m(text: str) -> float:
    """argparse type: an initial CoM offset range along psi, within [0, 0.02] m."""
    value = finite_float(text)
    if not 0.0 <= value <= 0.02:
        raise argparse.ArgumentTypeError(f"must be within [0, 0.02] m, got {text!r}")
    return value


def to_jsonable(value: Any) -> Any:
    """numpy arrays and scalars -> lists and numbers, recursively; NaN and inf -> None.

    Strict JSON has no NaN: a figure that could not be measured prints as null.
    """
    if isinstance(value, dict):
        return {k: to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def print_json(obj: dict[str, Any]) -> None:
    """One strict JSON object on stdout."""
    json.dump(to_jsonable(obj), sys.stdout, allow_nan=False)
    sys.stdout.write("\n")


def add_executor_arguments(p: argparse.ArgumentParser) -> None:
    """``--executor local|ray``, ``--ray-address`` and ``--ray-cpus-per-worker``."""
    from hoapstack.cluster.executors import EXECUTORS

    p.add_argument("--executor", choices=EXECUTORS, default="local",
                   help="local: processes on this machine (default); ray: actors on a Ray "
                        "cluster (pip install \"hoapstack[cluster]\")")
    p.add_argument("--ray-address", metavar="ADDR",
                   help="with --executor ray: auto (default; or $RAY_ADDRESS), HOST:PORT of "
                        "the head, or ray://HOST:PORT")
    p.add_argument("--ray-cpus-per-worker", type=positive_float, default=1.0,
                   help="CPUs each Ray rollout actor reserves (default 1)")


def executor_choice(args: argparse.Namespace) -> ExecutorChoice:
    """The checked executor of ``args`` (a missing Ray is a usage error, exit 2).

    Raises:
        UsageError: ``--ray-address`` without ``--executor ray``, or Ray not installed.
        ExecutorError: the Ray address is unreachable (exit 1).
    """
    from hoapstack.cluster.executors import ExecutorChoice, MissingExtra

    if args.ray_address is not None and args.executor != "ray":
        raise UsageError("--ray-address needs --executor ray")
    choice = ExecutorChoice(args.executor, args.ray_address, args.ray_cpus_per_worker)
    try:
        choice.check()
    except MissingExtra as err:
        raise UsageError(str(err)) from None
    return choice


def _argparse_kwargs(f: dataclasses.Field, cli: dict[str, Any]) -> dict[str, Any]:
    """``add_argument`` keywords of a config field: a flag for a bool, else a typed value."""
    kwargs = {k: v for k, v in cli.items() if k not in ("help", "flag")}
    if isinstance(f.default, bool):
        return {"action": "store_true"} | kwargs
    if "type" not in kwargs and "choices" not in kwargs:
        if isinstance(f.default, float):
            kwargs["type"] = finite_float
        elif isinstance(f.default, int):
            kwargs["type"] = int
    return kwargs


def add_backend_arguments(p: argparse.ArgumentParser, default: str = "dart") -> None:
    """``--backend`` and the options of every registered backend's config.

    A backend whose class cannot be imported offers no options here (choosing it fails
    with the import error); a flag the command already has is not offered again.
    """
    from hoapstack.hal.registry import config_class, names

    p.add_argument("--backend", choices=names(), default=default,
                   help=f"robot backend (default {default})")
    offered: dict[str, tuple[str, list[str], dataclasses.Field]] = {}
    for name in names():
        try:
            fields = cli_fields(config_class(name))
        except HalError:
            continue
        for f in fields:
            flag = f.metadata[CLI].get("flag") or "--" + f.name.replace("_", "-")
            if f.name in offered:
                offered[f.name][1].append(name)
            elif flag not in p._option_string_actions:
                offered[f.name] = (flag, [name], f)
    group = p.add_argument_group("backend options")
    for dest, (flag, backends, f) in offered.items():
        cli = f.metadata[CLI]
        group.add_argument(flag, dest=dest, default=None,
                           help=f"{', '.join(backends)}: {cli['help']}",
                           **_argparse_kwargs(f, cli))
    p.set_defaults(**{BACKEND_FLAGS: {dest: flag for dest, (flag, _, _) in offered.items()}})


def add_model_error_argument(p: argparse._ActionsContainer,
                             default: str | None = "nominal") -> None:
    """``--model-error PRESET``: the controller's model is wrong (the paper's section 6);
    ``default`` None tells a command whether it was given (nominal when not)."""
    from hoapstack.model_errors import PRESETS

    p.add_argument("--model-error", choices=tuple(PRESETS), default=default,
                   metavar="PRESET",
                   help="make the controller's model wrong, the robot stays nominal (the "
                        f"paper's experiment): {', '.join(PRESETS)}; for errors of the "
                        "simulated robot see --plant-error")


def add_zmp_feedback_argument(p: argparse._ActionsContainer, default: str) -> None:
    """``--zmp-feedback BETA``: the task's controller's share of measured-ZMP feedback."""
    p.add_argument("--zmp-feedback", type=unit_fraction, metavar="BETA",
                   help="beta of the controller's ZMP compensation, the share of measured-ZMP "
                        "feedback in [0, 1] (1: the paper's pure measured-ZMP law; default: "
                        f"{default})")


def backend_options(args: argparse.Namespace) -> dict[str, Any]:
    """The config fields of ``args.backend`` that were given on the command line.

    Raises:
        UsageError: an option given that ``args.backend`` does not have (named, exit 2).
        HalError: a value the backend's config refuses (exit 1).
    """
    from hoapstack.hal.registry import config_class, make_config

    known = {f.name for f in dataclasses.fields(config_class(args.backend))}
    out = {}
    for dest, flag in getattr(args, BACKEND_FLAGS).items():
        value = getattr(args, dest)
        if value is None:
            continue
        if dest not in known:
            raise UsageError(f"{flag} is not an option of backend {args.backend!r}")
        out[dest] = value
    make_config(args.backend, **out)  # a refused value fails now, in one line
    return out
