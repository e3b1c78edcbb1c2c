"""Physical and timing constants, each defined once.

Everything that needs g, the control period or the physics step imports it from here.
"""

from __future__ import annotations

import numpy as np

GRAVITY = 9.81
"""Magnitude of the gravitational acceleration g [m/s^2]."""

GRAVITY_VECTOR = np.array([0.0, 0.0, -GRAVITY])
"""Gravity in the world frame (z up) [m/s^2]."""
GRAVITY_VECTOR.setflags(write=False)

TICK = 0.001
"""Control period [s]: the HOAP-2 servo loop and the whole-body controller run at 1 kHz."""

PHYSICS_DT = 0.0002
"""The default DART physics step [s]: five per control tick. ``--physics-dt 0.0005`` (two)
passes ``hoapstack bench fidelity`` against it; see docs/simulation.md for why it is not
the default of simulation, evaluation and deployment."""

TRAINING_PHYSICS_DT = 0.0005
"""The DART physics step training runs on unless told otherwise [s] (``train``, ``sweep``):
0.5 ms passes ``hoapstack bench fidelity`` against the 0.2 ms reference (push and punch
survive, ball momentum -0.02 %, eval of the shipped policy +0.5 %;
tests/runtime/test_servo_fidelity.py holds it) and trains 1.5x faster per core
(docs/speed.md). Learned policies are evaluated on the reference."""

REFERENCE_PHYSICS_DT = 0.0002
"""The reference fidelity's physics step [s] (what ``bench fidelity`` compares against),
whatever the default."""

SUBSTEPS = round(TICK / PHYSICS_DT)
"""Physics steps per control tick."""
