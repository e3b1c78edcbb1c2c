"""Assemble an emulated HOAP-2 from one config: calibration, plant, firmware, fault, pty.

Example::

    config = EmulatorConfig("/tmp/hoap2", plant="dart", fault=FaultSpec("corrupt", 0.2))
    stats = serve(config, max_seconds=10.0)     # prints ``ready LINK -> PTY`` on stderr

    # the paper's hardware experiment: a toy car in front of a robot that is not the model,
    # its speed measured on the plant's truth and written to car.json when stopped
    config = EmulatorConfig("/tmp/hoap2", plant="dart", plant_error="reality_gap",
                            target="car", report=Path("car.json"))

:func:`build_emulator` makes the :class:`~hoapstack.hal.emulator.runner.Emulator`
(link created, not yet serving); :func:`serve` also runs it until SIGINT, SIGTERM
or ``max_seconds``. Both ``hoapstack emulate`` and ``python -m hoapstack.hal.emulator``
go through them.
"""

from __future__ import annotations

import math
import signal
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hoapstack.calibration import load_calibration
from hoapstack.hal.emulator.exceptions import EmulatorError
from hoapstack.hal.emulator.firmware import Firmware
from hoapstack.hal.emulator.plants import DartPlant, KinematicPlant
from hoapstack.hal.emulator.runner import Emulator, EmulatorStats, FaultSpec
from hoapstack.hal.emulator.target_watch import TargetWatch, write_report
from hoapstack.hal.plant_errors import resolve_plant
from hoapstack.hal.wire.protocol import PROTOCOL_VERSION
from hoapstack.model import Hoap2Model

PLANTS = ("kinematic", "dart")
TARGETS = ("ball", "car")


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
        plant_seed: seed of the DART plant's sensor noise (None: the preset's).
        target: what stands in front of the DART plant's fist: "ball" or "car".
        target_at: where it stands, the ball's centre or the car's bumper [m], world
            (None: the DART backend's default ball position).
        target_radius: the ball's (bumper's) radius [m] (None: the default).
        report: write what was measured of the target (:mod:`.target_watch`) to this
            JSON file when stopped (None: nothing).
    """

    link: Path
    plant: str = "kinematic"
    fault: FaultSpec = field(default_factory=FaultSpec)
    posture: str = "crouched"
    calibration: str | None = None
    protocol_version: int = PROTOCOL_VERSION
    plant_error: str = "nominal"
    plant_seed: int | None = None
    target: str = "ball"
    target_at: tuple[float, float, float] | None = None
    target_radius: float | None = None
    report: Path | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "link", Path(self.link))
        if self.plant not in PLANTS:
            raise EmulatorError(f"unknown plant {self.plant!r}; valid: {', '.join(PLANTS)}")
        if self.plant_error != "nominal" and self.plant != "dart":
            raise EmulatorError(f"--plant-error needs --plant dart (the {self.plant} plant "
                                f"has no masses or servos)")
        if self.target not in TARGETS:
            raise EmulatorError(f"unknown target {self.target!r}; valid: {', '.join(TARGETS)}")
        dart_only = {"--plant-seed": self.plant_seed is not None,
                     "--target": self.target != "ball", "--target-at": self.target_at is not None,
                     "--target-radius": self.target_radius is not None,
                     "--report": self.report is not None}
        for flag, given in dart_only.items():
            if given and self.plant != "dart":
                raise EmulatorError(f"{flag} needs --plant dart (the {self.plant} plant has "
                                    f"nothing in front of its fist)")
        if self.plant_seed is not None and self.plant_seed < 0:
            raise EmulatorError(f"--plant-seed must be >= 0, got {self.plant_seed}")
        if self.target_at is not None and (len(self.target_at) != 3 or not all(
                math.isfinite(v) for v in self.target_at)):
            raise EmulatorError(f"--target-at must be 3 finite numbers X,Y,Z [m], got "
                                f"{self.target_at}")
        if self.target_radius is not None and not self.target_radius > 0:
            raise EmulatorError(f"--target-radius must be > 0, got {self.target_radius}")
        resolve_plant(self.plant_error)  # an unknown preset fails before the link exists

    def dart_fields(self) -> dict[str, Any]:
        """The DART backend's fields beyond the posture: plant error (with the seed) and
        target."""
        from hoapstack.hal.dart.targets import BallConfig

        plant = resolve_plant(self.plant_error)
        if self.plant_seed is not None:
            plant = replace(plant, noise_seed=self.plant_seed)
        fields: dict[str, Any] = {"plant_error": plant, "target": self.target}
        ball = BallConfig()
        if self.target_at is not None:
            x, y, z = (float(v) for v in self.target_at)
            ball = replace(ball, position=(x, y, z))
        if self.target_radius is not None:
            ball = replace(ball, radius=float(self.target_radius))
        fields["ball"] = ball
        return fields


def build_emulator(config: EmulatorConfig) -> Emulator:
    """The emulator that ``config`` describes (link created, not yet serving)."""
    model = Hoap2Model()
    calibration = load_calibration(model.joint_names, config.calibration)
    q0 = calibration.posture(config.posture)
    dart = config.dart_fields() if config.plant == "dart" else {}
    plant = make_plant(config.plant, model, q0, config.posture, config.calibration,
                       watch=config.report is not None, **dart)
    try:
        return Emulator(config.link, Firmware(plant, model, calibration), config.fault,
                        config.protocol_version)
    except OSError as err:
        reason = err.strerror if err.filename else str(err)
        raise EmulatorError(f"cannot create link {config.link}: {reason}") from err


def make_plant(kind: str, model: Hoap2Model, q0: np.ndarray, posture: str = "crouched",
               calibration: str | None = None, plant_error: Any = "nominal",
               watch: bool = False, **dart: Any) -> KinematicPlant | DartPlant:
    """A kinematic plant in ``q0`` [rad], or the DART backend standing in ``posture``
    (differing from the model by ``plant_error``; ``dart``: more of its config fields, e.g.
    ``target="car"``), with a :class:`TargetWatch` on its ground truth if ``watch``."""
    if kind == "kinematic":
        return KinematicPlant(model, q0)
    try:
        from hoapstack.hal.dart.backend import DartBackend
    except ModuleNotFoundError as err:
        raise EmulatorError(f"the DART plant needs hoapstack.hal.dart.backend: {err}") from err
    fields = {"plant_error": plant_error} | dart
    backend = DartBackend(model, posture=posture, calibration=calibration, **fields)
    eye = TargetWatch(backend.config.target, backend.ball_mass()) if watch else None
    return DartPlant(backend, eye)


def serve(config: EmulatorConfig, max_seconds: float | None = None) -> EmulatorStats:
    """Build the emulator, say ``ready LINK -> PTY`` on stderr and serve until stopped.

    SIGINT and SIGTERM stop it cleanly (the link is removed); so does ``max_seconds`` [s].
    With ``config.report`` the target's measurement is written there on the way out.
    """
    emulator = build_emulator(config)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: emulator.stop())
    print(f"ready {emulator.link_path} -> {emulator.pty_name}", file=sys.stderr, flush=True)
    try:
        return emulator.run(max_seconds)
    finally:
        watch = getattr(emulator.firmware.plant, "watch", None)
        if config.report is not None and watch is not None:
            write_report(watch.report(), config.report)


def describe(stats: EmulatorStats) -> str:
    """One line saying what a run did."""
    return (f"emulator stopped: {stats.commands} commands, {stats.ticks} ticks, "
            f"{stats.dropped} dropped, {stats.corrupted} corrupted, {stats.delayed} delayed, "
            f"{stats.disconnects} disconnects")
