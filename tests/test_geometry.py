"""The support polygon's geometry: the hull keeps every true corner whatever the rounding noise."""

import numpy as np
import pytest

from hoapstack.geometry import convex_hull, polygon_margin
from hoapstack.wholebody.zmp import SupportPolygon


def _area(polygon: np.ndarray) -> float:
    """Shoelace formula: A = 1/2 sum (x_i y_{i+1} - x_{i+1} y_i); positive for CCW."""
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


@pytest.mark.parametrize("seed", range(50))
def test_two_soles_with_rounding_noise_keep_all_four_outer_corners(seed):
    """Eight sole corners side by side (two feet 94 mm x 62 mm, 16 mm apart), each coordinate
    off by ~1e-17 m as forward kinematics leaves them: the hull is the 94 x 140 mm rectangle.
    Before the points were snapped to a grid, about a third of such draws lost a corner."""
    xs, ys = (-0.047, 0.047), (-0.07, -0.008, 0.008, 0.07)
    corners = np.array([[x, y] for x in xs for y in ys])
    noisy = corners + np.random.default_rng(seed).normal(0.0, 1e-17, corners.shape)
    hull = convex_hull(noisy)
    assert len(hull) == 4
    assert _area(hull) == pytest.approx(0.094 * 0.14, rel=1e-9)
    # the centre's margin is the half-width to the nearest edge: 47 mm
    assert polygon_margin(np.zeros(2), hull) == pytest.approx(0.047, abs=1e-9)


def test_hull_drops_interior_and_collinear_points():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5], [0.5, 0.0]], float)
    hull = convex_hull(square)
    assert len(hull) == 4
    assert _area(hull) == pytest.approx(1.0)


def test_support_polygon_gives_the_polygon_margin():
    """SupportPolygon (normals made once, for per-tick use: the controller's and the fall
    detector's) agrees with polygon_margin inside, on and outside a convex polygon."""
    rng = np.random.default_rng(3)
    polygon = convex_hull(rng.uniform(-0.1, 0.1, (12, 2)))
    edges = SupportPolygon(polygon)
    for p in rng.uniform(-0.15, 0.15, (200, 2)):
        assert edges.margin(np.array([*p, 0.3])) == pytest.approx(polygon_margin(p, polygon),
                                                                  abs=1e-15)
    assert edges.margin(polygon[0]) == pytest.approx(0.0, abs=1e-15)
