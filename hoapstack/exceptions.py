"""Exceptions of hoapstack: one root, specific subclasses that carry their data.

Catch :class:`HoapError` to catch everything hoapstack raises on purpose; the
CLI turns it into a one-line message and a non-zero exit code.
"""

from __future__ import annotations


class HoapError(Exception):
    """Root of every error hoapstack raises on purpose."""


class ModelError(HoapError):
    """The robot description (URDF) is missing, malformed or inconsistent."""


class UnknownName(ModelError, KeyError):
    """A joint or frame name that the model does not have.

    Attributes:
        kind: "joint" or "frame".
        name: the name asked for.
        valid: the names that exist.
    """

    def __init__(self, kind: str, name: str, valid: list[str] | tuple[str, ...]):
        self.kind, self.name, self.valid = kind, name, tuple(valid)
        super().__init__(f"unknown {kind} {name!r}; valid: {', '.join(self.valid)}")

    def __str__(self) -> str:  # KeyError would quote the whole message
        return str(self.args[0])


class CalibrationError(HoapError):
    """A calibration file that is malformed or does not match the URDF.

    Attributes:
        path: the file, when there is one.
        joint: the joint the problem is about, when there is one.
        line: the line of a syntax error, when known.
    """

    def __init__(self, message: str, *, path: str | None = None, joint: str | None = None,
                 line: int | None = None):
        self.path, self.joint, self.line = path, joint, line
        where = f"{path}: " if path else ""
        super().__init__(f"{where}{message}")
