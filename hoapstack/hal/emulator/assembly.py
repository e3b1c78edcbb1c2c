"""Assemble an emulated HOAP-2 from one config: calibration, plant, firmware, fault, pty.

Example::

    config = EmulatorConfig("/tmp/hoap2", plant="dart", fault=FaultSpec("corrupt", 0.2))
    stats = serve(config, max_seconds=10.0)     # prints ``ready LINK -> PTY`` on stderr

:func:`build_emulator` makes the :class:`~hoapstack.hal.emulator.runner.Emulator`
(link created, not yet serving); :func:`serve` also runs it until SIGINT, SIGTERM
or ``max_seconds``. Both ``hoapstack emulate`` and ``python -m hoapstack.hal.emulator``
go through them.
"""

from __future__ import annotations

import signal
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hoapstack.calibration import load_calibration
from hoapstack.hal.emulator.exceptions import EmulatorError
from hoapstack.hal.emulator.firmware import Firmware
from hoapstack.hal.emulator.plants import DartPlant, KinematicPlant
from hoapstack.hal.emulator.runner import Emulator, EmulatorStats, FaultSpec
from hoapstack.hal.plant_errors import resolve_plant
from hoapstack.hal.wire.protocol import PROTOCOL_VERSION
from hoapstack.model import Hoap2Model

PLANTS = ("kinematic", "dart")


@dataclass(frozen=True, slots=True)
class EmulatorConfig:
    """What the emulated HOAP-2 is and how its line misbehaves.

    Attributes:
        link: path of the symlink to the pty's slave side.
        plant: "kinematic" (perfect servos, static sole loads) or "dart" (physics).
        fault: the link fault to inject.
        posture: starting posture (a calibration posture name).
        calibration: the device's calibration file; the robot's when None.
        protocol_version: the version the firmware speaks (another one plays a
            mismatched firmware).
        plant_error: how the DART plant differs from the model
            (:mod:`hoapstack.hal.plant_errors` preset): a robot that is not the model.
    """

    link: Path
    plant: str = "kinematic"
    fault: FaultSpec = field(default_factory=FaultSpec)
    posture: str = "crouched"
    calibration: str | None = None
    protocol_version: int = PROTOCOL_VERSION
    plant_error: str = "nominal"

    def __post_init__(self) -> None:
        object.__setattr__(self, "link", Path(self.link))
        if self.plant not in PLANTS:
            raise EmulatorError(f"unknown plant {self.plant!r}; valid: {', '.join(PLANTS)}")
        if self.plant_error != "nominal" and self.plant != "dart":
            raise EmulatorError(f"--plant-error needs --plant dart (the {self.plant} plant "
                                f"has no masses or servos)")
        resolve_plant(self.plant_error)  # an unknown preset fails before the link exists


def build_emulator(config: EmulatorConfig) -> Emulator:
    """The emulator that ``config`` describes (link created, not yet serving)."""
    model = Hoap2Model()
    calibration = load_calibration(model.joint_names, config.calibration)
    q0 = calibration.posture(config.posture)
    plant = make_plant(config.plant, model, q0, config.posture, config.calibration,
                       config.plant_error)
    try:
        return Emulator(config.link, Firmware(plant, model, calibration), config.fault,
                        config.protocol_version)
    except OSError as err:
        reason = err.strerror if err.filename else str(err)
        raise EmulatorError(f"cannot create link {config.link}: {reason}") from err


def make_plant(kind: str, model: Hoap2Model, q0: np.ndarray, posture: str = "crouched",
               calibration: str | None = None, plant_error: str = "nominal"
               ) -> KinematicPlant | DartPlant:
    """A kinematic plant in ``q0`` [rad], or the DART backend standing in ``posture``
    (differing from the model by ``plant_error``)."""
    if kind == "kinematic":
        return KinematicPlant(model, q0)
    try:
        from hoapstack.hal.dart.backend import DartBackend
    except ModuleNotFoundError as err:
        raise EmulatorError(f"the DART plant needs hoapstack.hal.dart.backend: {err}") from err
    return DartPlant(DartBackend(model, posture=posture, calibration=calibration,
                                 plant_error=plant_error))


def serve(config: EmulatorConfig, max_seconds: float | None = None) -> EmulatorStats:
    """Build the emulator, say ``ready LINK -> PTY`` on stderr and serve until stopped.

    SIGINT and SIGTERM stop it cleanly (the link is removed); so does ``max_seconds`` [s].
    """
    emulator = build_emulator(config)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: emulator.stop())
    print(f"ready {emulator.link_path} -> {emulator.pty_name}", file=sys.stderr, flush=True)
    return emulator.run(max_seconds)


def describe(stats: EmulatorStats) -> str:
    """One line saying what a run did."""
    return (f"emulator stopped: {stats.commands} commands, {stats.ticks} ticks, "
            f"{stats.dropped} dropped, {stats.corrupted} corrupted, {stats.delayed} delayed, "
            f"{stats.disconnects} disconnects")
