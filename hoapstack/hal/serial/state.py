"""What the host knows of the HOAP-2: the latest STATE report in SI units.

The device clock is a u32 of microseconds (it wraps after 71.6 minutes); it is
unwrapped into seconds, and joint velocities come from successive reports by a
backward difference over the device's own stamps,

.. math::

    \\dot q_k = \\frac{q_k - q_{k-1}}{t_k - t_{k-1}},

so a late or retried report does not distort them (the host's arrival times
never enter). A report answering a command already answered is a duplicate
(a retry crossed a late answer) and is ignored.
"""

from __future__ import annotations

import numpy as np

from hoapstack.calibration import Calibration
from hoapstack.hal.exceptions import HalError
from hoapstack.hal.wire import protocol as P


class DeviceState:
    """The latest STATE, decoded.

    Args:
        calibration: maps the report's counts to angles [rad], model order.
    """

    def __init__(self, calibration: Calibration):
        self.calibration = calibration
        self.reset()

    def reset(self) -> None:
        """Forget every report (a new session starts from none)."""
        n = len(self.calibration.joint_names)
        self.report: P.StateReport | None = None
        self.fresh = False
        self.t, self._wraps = 0.0, 0
        self.q, self.dq = np.zeros(n), np.zeros(n)

    @property
    def status(self) -> P.Status:
        """Status bits of the latest report (none before the first)."""
        return P.Status(self.report.status if self.report is not None else 0)

    def take(self, s: P.StateReport) -> bool:
        """Take a report; False (and nothing changes) for a duplicate."""
        last = self.report
        if last is not None and s.ack == last.ack:
            return False
        if last is not None:
            self._wraps += s.t_us < last.t_us
        t = (self._wraps * 2**32 + s.t_us) * 1e-6
        q = self.calibration.from_counts(np.asarray(s.counts))
        if last is not None and t > self.t:
            self.dq = (q - self.q) / (t - self.t)
        self.q, self.t = q, t
        self.report, self.fresh = s, True
        return True

    def sensors(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Sole forces [N], gyro [rad/s], accel [m/s^2] from the raw report."""
        s = self.report
        if s is None:
            raise HalError("no STATE report received yet: configure the backend first")
        return (np.asarray(s.forces, float) * P.FORCE_LSB, np.asarray(s.gyro, float) * P.GYRO_LSB,
                np.asarray(s.accel, float) * P.ACCEL_LSB)
