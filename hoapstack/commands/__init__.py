"""Subcommands of the ``hoapstack`` CLI, one module each (see :mod:`hoapstack.cli`)."""
