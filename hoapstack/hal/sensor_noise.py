"""Seeded sensor noise: what a real robot's encoders, IMU and sole sensors add to the truth.

Each tick a backend calls :meth:`SensorNoise.draw` once (one tick, one draw, however often
its frame is read), then :meth:`SensorNoise.apply` on the readings of that tick:

.. math::

    y_{meas} = y + \\sigma_y\\, n, \\qquad n \\sim \\mathcal N(0, 1)

for q (21 encoders, ``encoder_noise``), the gyro and the accelerometer (3 each) and the
eight sole sensors, with the standard deviations of a
:class:`~hoapstack.hal.plant_errors.PlantErrors`. Every tick draws the same 35 standard
normal numbers from a ``numpy`` generator seeded by ``noise_seed``, whatever the
deviations: the same seed gives the same noise tick by tick, and a reading whose deviation
is 0 is left exactly as it was.
"""

from __future__ import annotations

import numpy as np

from hoapstack.hal.plant_errors import N_JOINTS, N_SOLE, PlantErrors

_SLICES = {"q": slice(0, N_JOINTS), "gyro": slice(N_JOINTS, N_JOINTS + 3),
           "accel": slice(N_JOINTS + 3, N_JOINTS + 6),
           "forces": slice(N_JOINTS + 6, N_JOINTS + 6 + N_SOLE)}
_N = N_JOINTS + 6 + N_SOLE


class SensorNoise:
    """The noise of one run of a plant (module docstring); a new one restarts the stream.

    Args:
        plant: the deviations and the seed.
    """

    def __init__(self, plant: PlantErrors):
        self._rng = np.random.default_rng(plant.noise_seed)
        sigma = np.zeros(_N)
        sigma[_SLICES["q"]] = plant.encoder_noise
        sigma[_SLICES["gyro"]] = plant.gyro_noise
        sigma[_SLICES["accel"]] = plant.accel_noise
        sigma[_SLICES["forces"]] = plant.sole_force_noise
        self._sigma = sigma
        self._noise = np.zeros(_N)
        self.ticks = 0

    def draw(self) -> None:
        """The noise of the next tick."""
        self._noise = self._sigma * self._rng.standard_normal(_N)
        self.ticks += 1

    def part(self, name: str) -> np.ndarray:
        """This tick's noise on "q", "gyro", "accel" or "forces" (a view, read it only)."""
        return self._noise[_SLICES[name]]

    def apply(self, q: np.ndarray, forces: np.ndarray, gyro: np.ndarray, accel: np.ndarray
              ) -> tuple[np.ndarray, ...]:
        """The readings plus this tick's noise: new read-only arrays (q, forces, gyro, accel)."""
        out = []
        for name, value in (("q", q), ("forces", forces), ("gyro", gyro), ("accel", accel)):
            a = np.asarray(value, dtype=float) + self.part(name)
            a.setflags(write=False)
            out.append(a)
        return tuple(out)
