"""A backend from another package: DART that says it was built.

Installed, it registers as ``testdart`` through the ``hoapstack.backends`` entry point.
Each time one is configured it appends its process id to the file named by the
environment variable :data:`MARK_ENV` (when set), so that a test can prove which
processes built it (spawned rollout workers included).
"""

from __future__ import annotations

import os

from hoapstack.hal.dart.backend import DartBackend

MARK_ENV = "HOAPSTACK_TESTBACKEND_MARK"


class TestBackend(DartBackend):
    """:class:`DartBackend` that marks every configure with its pid."""

    __test__ = False  # not a pytest test class
    name = "testdart"

    def _on_configure(self) -> None:
        super()._on_configure()
        mark = os.environ.get(MARK_ENV)
        if mark:
            with open(mark, "a") as fh:
                fh.write(f"{os.getpid()}\n")
