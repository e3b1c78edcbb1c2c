"""Errors of the device emulator."""

from __future__ import annotations

from hoapstack.hal.exceptions import HalError


class EmulatorError(HalError):
    """The emulator cannot start as asked (link path taken, plant unavailable, bad option)."""


class EmulatorStartError(EmulatorError):
    """The emulator child process did not come up."""
