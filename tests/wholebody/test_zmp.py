"""ZMP from the sole forces and the support polygon."""

from __future__ import annotations

import numpy as np
import pytest

from hoapstack.hal.types import SOLE_FORCE_ORDER
from hoapstack.wholebody.zmp import SoleGeometry, SupportPolygon, zmp_from_forces


@pytest.fixture(scope="module")
def sensors(model, crouched):
    return SoleGeometry.from_model(model, crouched, model.standing_base(crouched))


def test_zmp_is_the_point_of_zero_horizontal_moment(sensors):
    """For any non-negative forces the vertical forces have no moment about the computed ZMP."""
    rng = np.random.default_rng(1)
    for _ in range(20):
        f = rng.uniform(0, 10, 8)
        p, total = zmp_from_forces(f, sensors.points)
        moment = (f[:, None] * (sensors.points - p)).sum(axis=0)  # sum f_i (s_i - p)
        assert np.allclose(moment, 0.0, atol=1e-12)
        assert total == pytest.approx(f.sum())


def test_single_sensor_and_no_contact(sensors):
    """All force on one sensor puts the ZMP on it; no force gives no ZMP; pulls count as 0."""
    f = np.zeros(8)
    f[SOLE_FORCE_ORDER.index("r_fsr_fr")] = 5.0
    f[0] = -3.0  # a sensor cannot pull
    p, _ = zmp_from_forces(f, sensors.points)
    assert np.allclose(p, sensors.points[SOLE_FORCE_ORDER.index("r_fsr_fr")])
    assert zmp_from_forces(np.zeros(8), sensors.points)[0] is None


def test_sensor_points_come_from_the_model_frames(model, crouched, sensors):
    """The sensor points are the l_fsr_*/r_fsr_* frames on the ground, in SOLE_FORCE_ORDER."""
    base = model.standing_base(crouched)
    for k, name in enumerate(SOLE_FORCE_ORDER):
        assert np.allclose(sensors.points[k], model.frame_position(name, crouched, base)[:2])
    p, _ = zmp_from_forces(np.ones(8), sensors.points)
    assert np.allclose(p, 0.0, atol=1e-12)  # uniform load: the soles' midpoint


def test_polygon_margin_shrink_and_project(sensors):
    """Margins are edge distances; a shrunk polygon moves each edge in; projection lands inside."""
    poly = sensors.polygon()
    assert poly.margin(np.zeros(2)) == pytest.approx(0.047)  # half the sole length
    assert poly.margin(np.array([0.057, 0.0])) == pytest.approx(-0.010)
    inner = poly.shrunk(0.01)
    assert inner.margin(np.zeros(2)) == pytest.approx(0.037)
    for v in inner.vertices:
        assert poly.margin(v) == pytest.approx(0.01)
    for pt in ([0.2, 0.0], [0.2, 0.3], [-0.1, -0.1]):
        q = poly.project(np.array(pt))
        assert poly.margin(q) == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError):
        SupportPolygon(np.zeros((2, 2)))
