"""Subcommands of the ``hoapstack`` CLI, one module each (see :mod:`hoapstack.cli`).

:class:`UsageError` lives here, not in :mod:`.common`, so that the ``hoapstack`` parser can
raise it without importing what the subcommands share (numpy, the HAL).
"""

from __future__ import annotations

from hoapstack.exceptions import HoapError


class UsageError(HoapError):
    """Bad command-line usage (exit code 2)."""
