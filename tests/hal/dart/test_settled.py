"""A world restored from the process's settled state runs bit for bit like a settled one."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from hoapstack.hal.dart.backend import DartBackend
from hoapstack.hal.dart.state import settled
from hoapstack.hal.dart.targets import BallConfig
from hoapstack.hal.types import JointCommand
from hoapstack.model import Hoap2Model


@pytest.fixture(scope="module")
def model():
    return Hoap2Model()


def _run(backend: DartBackend, ticks: int = 300) -> tuple[str, str, np.ndarray, frozenset, str]:
    """Configure, then wiggle the right arm and push the torso; the hashes at t = 0 and at
    the end, the first frame's sole forces and contacts, and whether it settled."""
    backend.configure()
    backend.activate()
    first = backend.read()
    start = backend.state_hash()
    q0 = np.array(backend.q_start)
    i = backend.model.joint_index("r_elbow")
    for k in range(ticks):
        q = q0.copy()
        q[i] += 0.3 * np.sin(2 * np.pi * 2.0 * k * 1e-3)
        backend.write(JointCommand(q))
        if k == 100:
            backend.push([3.0, 0.0, 0.0], 0.05)
        backend.step()
    end = backend.state_hash()
    backend.close()
    return start, end, first.sole_forces, first.truth.contacts, end


@pytest.mark.parametrize("fields", [{}, {"target": "car"}, {"plant_error": "reality_gap"},
                                    {"physics_dt": 0.0005}])
def test_a_restored_world_runs_like_a_settled_one(model, fields):
    settled.clear()
    fresh = _run(DartBackend(model, **fields))
    k = len(settled._CACHE)
    restored = _run(DartBackend(model, **fields))
    assert k == 1 and len(settled._CACHE) == 1  # the second configure found the first's
    assert fresh[0] == restored[0] and fresh[1] == restored[1]
    np.testing.assert_array_equal(fresh[2], restored[2])
    assert fresh[3] == restored[3] and {"l_foot", "r_foot"} <= fresh[3]


def test_another_world_is_settled_anew(model):
    """A configuration that differs (here the ball's place) gets its own settled state."""
    settled.clear()
    _run(DartBackend(model), ticks=1)
    moved = BallConfig(position=(0.2, -0.05, 0.2))
    _run(DartBackend(model, ball=moved), ticks=1)
    assert len(settled._CACHE) == 2
    keys = list(settled._CACHE)
    assert keys[0] != keys[1]


def test_the_implicit_servo_always_settles(model):
    settled.clear()
    backend = DartBackend(model, servo_model="implicit")
    backend.configure()
    backend.close()
    assert len(settled._CACHE) == 0


def test_a_configured_world_compiles_nothing_in_its_loop():
    """The HAL's kernels are compiled by configure (for the array layouts DART hands them,
    e.g. Eigen's Fortran-order rotations): ticks add no signature to any compiled kernel of
    hoapstack.hal. In a fresh interpreter, where no earlier test has compiled them."""
    script = """
import importlib, pkgutil
from numba.core.dispatcher import Dispatcher
import hoapstack.hal as hal
from hoapstack.hal.dart.backend import DartBackend
from hoapstack.wholebody.controller import Controller
modules = [importlib.import_module(m.name)
           for m in pkgutil.walk_packages(hal.__path__, "hoapstack.hal.")]
compiled = {f"{m.__name__}.{k}": v for m in modules for k, v in vars(m).items()
            if isinstance(v, Dispatcher)}
from hoapstack.hal import clamps
compiled |= {f"clamps.{f.py_func.__name__}": f for f in clamps.kernels()}  # made at first use
backend = DartBackend()
backend.configure()
backend.activate()
controller = Controller(backend.model)  # its commands carry a feed-forward rate
frame = backend.read()
controller.tick(frame)
before = {k: len(f.signatures) for k, f in compiled.items()}
for _ in range(30):
    backend.write(controller.tick(backend.read()))
    backend.step()
grew = [k for k, f in compiled.items() if len(f.signatures) != before[k]]
assert not grew, grew
assert len(compiled) >= 8, sorted(compiled)
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
