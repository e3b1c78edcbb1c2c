"""The one backend registry: backend names -> classes, imported on first use.

Example::

    from hoapstack.hal.registry import make_backend
    robot = make_backend("dart", realtime=True)

A backend is registered as ``"module:Class"`` so that asking for the mock
never imports DART (and the serial backend never needs it). Adding a backend
is one line in :data:`BACKENDS` (or :func:`register` at run time). The class
is called as ``Class(model, **options)``.
"""

from __future__ import annotations

import importlib

from hoapstack.hal.exceptions import UnknownBackend

BACKENDS: dict[str, str] = {
    "mock": "hoapstack.hal.mock:MockBackend",
    "dart": "hoapstack.hal.dart.backend:DartBackend",
    "hoap2": "hoapstack.hal.serial.backend:Hoap2Backend",
}


def register(name: str, target: str) -> None:
    """Register ``"module:Class"`` under ``name`` (replaces an earlier entry)."""
    if ":" not in target:
        raise ValueError(f"backend target must be 'module:Class', got {target!r}")
    BACKENDS[name] = target


def names() -> tuple[str, ...]:
    """The registered backend names."""
    return tuple(BACKENDS)


def backend_class(name: str):
    """The class registered under ``name`` (imports its module)."""
    try:
        target = BACKENDS[name]
    except KeyError:
        raise UnknownBackend(name, BACKENDS) from None
    module, _, cls = target.partition(":")
    return getattr(importlib.import_module(module), cls)


def make_backend(name: str, model=None, **options):
    """A new, unconfigured backend.

    Args:
        name: a registered name ("mock", "dart", ...).
        model: the nominal :class:`~hoapstack.model.Hoap2Model`; each backend loads the
            default when None.
        **options: passed to the backend's constructor.

    Raises:
        UnknownBackend: ``name`` is not registered (the message lists the valid names).
    """
    return backend_class(name)(model, **options)
