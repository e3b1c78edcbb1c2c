"""The whole-body controller keeps the robot standing for 5 s through the protocol and emulator.

Two processes: the backend and the controller here, the emulator with its DART
plant in a child, a real pseudo-terminal between them.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from hoapstack.geometry import polygon_margin
from hoapstack.hal.emulator.process import EmulatorProcess
from hoapstack.hal.lifecycle import State
from hoapstack.hal.serial.backend import SerialBackend

pytestmark = pytest.mark.timeout(120)
TICKS = 5000


def _controller(backend):
    """The controller under test: the whole-body CoM/ZMP controller holding the CoM."""
    from hoapstack.runtime.scenario import make_sim_controller

    return make_sim_controller(backend, None)


def test_wholebody_stands_for_5_s_through_the_emulator(tmp_path, model, calibration):
    """Whole-body control over the pty for 5 s: the sole ZMP stays inside the support polygon,
    both feet loaded, and the DART ground truth shows the torso neither dropped nor moved."""
    weight = model.total_mass * 9.81
    with EmulatorProcess(tmp_path / "hoap2", plant="dart") as emu:
        backend = SerialBackend(model, port=str(emu.link), calibration=calibration, deadline=1.0,
                               device_deadline=5.0, timeout=0.02)
        with backend:
            backend.activate()
            controller = _controller(backend)
            frame = first = backend.read()
            margins, left, right = [], [], []
            for _ in range(TICKS):
                backend.write(controller(frame))
                backend.step()
                frame = backend.read()
                base = model.standing_base(frame.q)
                corners = model.sole_corners(frame.q, base)[:, :2]
                f = frame.sole_forces
                zmp = (f[:, None] * corners).sum(axis=0) / f.sum()
                margins.append(polygon_margin(zmp, model.support_polygon(frame.q, base)))
                left.append(f[:4].sum())
                right.append(f[4:].sum())
            assert backend.state is State.ACTIVE, backend.error_reason
            link = frame.link
            summary = controller.summary()
        emu.stop()
    truth = json.loads(emu.stdout)
    assert frame.t - first.t == pytest.approx(TICKS * 0.001, abs=1e-6)
    assert link["crc_errors"] == link["watchdog_trips"] == 0
    assert summary["safety_trip"] is None and summary["controller_ticks"] == TICKS
    assert summary["com_max_error_m"] < 0.005  # the controller's CoM estimate held its reference
    assert min(margins) > 0.005  # [m]: the measured ZMP never came near the polygon's edge
    assert min(left) > 0.2 * weight and min(right) > 0.2 * weight
    start = np.array(truth["start_truth"]["torso_pose"])
    end = np.array(truth["truth"]["torso_pose"])
    assert abs(end[2] - start[2]) < 0.005  # [m] torso height
    assert np.linalg.norm(np.array(truth["truth"]["com"]) - truth["start_truth"]["com"]) < 0.01
    assert {"l_foot", "r_foot"} <= set(truth["truth"]["contacts"])


def test_link_loss_holds_the_simulated_robot_standing(tmp_path, model, calibration):
    """Cable pulled for 0.5 s under a joint hold: the backend faults, the device holds on its own
    clock (the DART plant keeps running), the robot is still standing when control resumes."""
    from hoapstack.hal.exceptions import HalError
    from hoapstack.hal.wire.protocol import Status

    extra = ["--fault-after", "300", "--fault-duration", "0.5"]
    with EmulatorProcess(tmp_path / "hoap2", plant="dart", fault="disconnect",
                         extra=extra) as emu:
        backend = SerialBackend(model, port=str(emu.link), calibration=calibration, deadline=0.1,
                               device_deadline=0.15, timeout=0.02)
        with backend:
            backend.activate()
            hold = backend.hold_command()
            with pytest.raises(HalError, match="watchdog deadline"):
                for _ in range(2000):
                    backend.write(hold)
                    backend.step()
            backend.reconnect(attempts=60, wait=0.05)
            assert backend.device_status & Status.HOLDING
            backend.activate()
            hold = backend.hold_command()
            for _ in range(300):
                backend.write(hold)
                backend.step()
            assert backend.state is State.ACTIVE
            f = backend.read().sole_forces
        emu.stop()
    truth = json.loads(emu.stdout)
    assert truth["disconnects"] == 1
    # the plant ran on during the 0.5 s loss: its ticks are the emulator's wall clock, which a
    # loaded 2-core machine runs at a fraction of real time (96 ticks once in a rehearsal
    # with a second test run beside it), so "ran on" is a tenth of the loss, not a fifth
    assert truth["ticks"] - truth["commands"] > 50
    start = np.array(truth["start_truth"]["torso_pose"])
    end = np.array(truth["truth"]["torso_pose"])
    assert abs(end[2] - start[2]) < 0.005  # [m]: held, not collapsed
    assert {"l_foot", "r_foot"} <= set(truth["truth"]["contacts"])
    weight = model.total_mass * 9.81
    assert f[:4].sum() > 0.2 * weight and f[4:].sum() > 0.2 * weight
