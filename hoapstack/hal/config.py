"""Backend configuration: every backend is built from one frozen config dataclass.

Example::

    from hoapstack.hal.dart.world import DartConfig
    robot = DartBackend(config=DartConfig(realtime=True))
    robot = make_backend("dart", realtime=True)          # the same, through the registry

Each backend class names its config in ``config_class``; the registry builds a backend
from it and the command line builds its backend options from the config's fields
(:func:`option` marks the fields a user sets from the command line, with their help).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, TypeVar

from hoapstack.hal.exceptions import HalError

CLI = "cli"  # the metadata key of a field the command line offers

C = TypeVar("C", bound="BackendConfig")


def option(default: Any = None, *, help: str, flag: str | None = None,
           default_factory: Any = dataclasses.MISSING, **argparse: Any) -> Any:
    """A config field the command line offers as ``--flag`` (default: the field's name).

    Args:
        default: the field's default.
        help: one line for ``--help``.
        flag: the option's name when it is not ``--field-name``.
        default_factory: instead of ``default``, for mutable defaults.
        **argparse: extra ``add_argument`` keywords (``type``, ``choices``, ``metavar``).
    """
    metadata = {CLI: {"help": help, "flag": flag, **argparse}}
    if default_factory is not dataclasses.MISSING:
        return field(default_factory=default_factory, metadata=metadata)
    return field(default=default, metadata=metadata)


@dataclass(frozen=True, slots=True)
class BackendConfig:
    """What every backend takes.

    Attributes:
        max_step: cap on the change of a joint target per tick [rad] (the HAL's clamp).
    """

    max_step: float = 0.01


def with_fields(config: C, fields: dict[str, Any], backend: str) -> C:
    """``config`` with ``fields`` replaced; an unknown field is a one-line error naming it."""
    if not fields:
        return config
    check_fields(type(config), fields, backend)
    return dataclasses.replace(config, **fields)


def check_fields(config_class: type[BackendConfig], fields: dict[str, Any], backend: str) -> None:
    """A one-line error naming the ``fields`` that ``config_class`` does not have."""
    known = {f.name for f in dataclasses.fields(config_class)}
    unknown = sorted(set(fields) - known)
    if unknown:
        raise HalError(f"backend {backend!r} has no option {', '.join(map(repr, unknown))}; "
                       f"its options: {', '.join(sorted(known))}")


def cli_fields(config_class: type[BackendConfig]) -> list[dataclasses.Field]:
    """The fields of ``config_class`` that the command line offers."""
    return [f for f in dataclasses.fields(config_class) if CLI in f.metadata]
