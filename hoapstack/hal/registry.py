"""The one backend registry: a name -> the backend class, and through it its config dataclass.

Example::

    from hoapstack.hal.registry import make_backend
    robot = make_backend("dart", realtime=True)

A backend is registered as ``"module:Class"`` so that asking for the mock never
imports DART (and the serial backend never needs it). The built-in backends are
listed in :data:`BUILTIN`; another installed package adds its own through the
``hoapstack.backends`` entry-point group (``name = "package.module:Class"`` in its
``[project.entry-points."hoapstack.backends"]``), and :func:`register` adds one at run
time. Each class names its frozen config dataclass in ``config_class``
(:mod:`hoapstack.hal.config`); the command line builds its options from that.
"""

from __future__ import annotations

import importlib
from importlib.metadata import entry_points
from typing import Any

from hoapstack.hal.backend import Backend
from hoapstack.hal.config import BackendConfig, check_fields
from hoapstack.hal.exceptions import HalError, UnknownBackend
from hoapstack.model import Hoap2Model

ENTRY_POINT_GROUP = "hoapstack.backends"

BUILTIN: dict[str, str] = {
    "mock": "hoapstack.hal.mock:MockBackend",
    "dart": "hoapstack.hal.dart.backend:DartBackend",
    "hoap2": "hoapstack.hal.serial.backend:SerialBackend",
}

_registered: dict[str, str] = {}


def _all() -> dict[str, str]:
    """Built-in, then installed (entry points), then run-time registrations."""
    found = dict(BUILTIN)
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        found.setdefault(ep.name, ep.value)
    return found | _registered


def register(name: str, target: str) -> None:
    """Register ``"module:Class"`` under ``name`` for this process (replaces an earlier one).

    Spawned worker processes see the built-in and installed backends by themselves; a
    run-time registration reaches them through :func:`target` (pass it along).
    """
    if ":" not in target:
        raise HalError(f"backend target must be 'module:Class', got {target!r}")
    _registered[name] = target


def names() -> tuple[str, ...]:
    """The registered backend names."""
    return tuple(_all())


def target(name: str) -> str:
    """The ``"module:Class"`` registered under ``name``."""
    known = _all()
    try:
        return known[name]
    except KeyError:
        raise UnknownBackend(name, known) from None


def backend_class(name: str) -> type[Backend]:
    """The class registered under ``name`` (imports its module)."""
    where = target(name)
    module, _, cls_name = where.partition(":")
    try:
        cls = getattr(importlib.import_module(module), cls_name)
    except (ImportError, AttributeError) as err:
        raise HalError(f"backend {name!r} ({where}) cannot be loaded: {err}") from err
    if not (isinstance(cls, type) and issubclass(cls, Backend)):
        raise HalError(f"backend {name!r} ({where}) is not a hoapstack Backend")
    return cls


def config_class(name: str) -> type[BackendConfig]:
    """The frozen config dataclass of the backend registered under ``name``."""
    return backend_class(name).config_class


def make_backend(name: str, model: Hoap2Model | None = None,
                 config: BackendConfig | None = None, **fields: Any) -> Backend:
    """A new, unconfigured backend.

    Args:
        name: a registered name ("mock", "dart", "hoap2", or an installed one).
        model: the nominal :class:`~hoapstack.model.Hoap2Model`; the default when None.
        config: the backend's config; its defaults when None.
        **fields: config fields overriding ``config``; an unknown one is an error naming it.

    Raises:
        UnknownBackend: ``name`` is not registered (the message lists the valid names).
        HalError: an option the backend does not have, or one it refuses.
    """
    return backend_class(name)(model, config, **fields)


def make_config(name: str, **fields: Any) -> BackendConfig:
    """The config of backend ``name`` with ``fields`` set, validated, without a backend.

    Raises:
        UnknownBackend: ``name`` is not registered.
        HalError: a field the backend does not have (named), or a value it refuses.
    """
    cls = config_class(name)
    check_fields(cls, fields, name)
    return cls(**fields)
