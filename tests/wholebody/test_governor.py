"""The reference governor against numpy: the nearest admissible velocity, and any stream
of commands keeps the reference inside the shrunk polygon with bounded speed and
acceleration; a slow stream inside passes bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hoapstack.geometry import convex_hull
from hoapstack.wholebody.governor import (
    GovernorConfig,
    GovernorError,
    ReferenceGovernor,
    edge_bounds,
    nearest_admissible,
)
from hoapstack.wholebody.references import PSI_DIR, ComReference
from hoapstack.wholebody.zmp import SupportPolygon

FEET = SupportPolygon(np.array([[-0.047, -0.07], [0.047, -0.07], [0.047, 0.07],
                                [-0.047, 0.07]]))
"""HOAP-2's double-support polygon in the crouched stance (DART, the controller's)."""


def _rotated_feet() -> SupportPolygon:
    """The hull of two soles turned out by 0.3 rad and shifted: a hexagon, obtuse corners."""
    sole = np.array([[-0.047, -0.02], [0.047, -0.02], [0.047, 0.02], [-0.047, 0.02]])
    pts = []
    for side, turn in ((1, 0.3), (-1, -0.3)):
        c, s = math.cos(turn), math.sin(turn)
        pts += list(sole @ np.array([[c, s], [-s, c]]) + [0.01, side * 0.05])
    return SupportPolygon(convex_hull(np.array(pts)))


POLYGONS = {"feet": FEET, "turned-out": _rotated_feet()}
CFG = GovernorConfig()


# -- the oracle: Dykstra's alternating projections onto each bound's set -------------------
def dykstra(z: np.ndarray, v_prev: np.ndarray, v_max: float, r_acc: float,
            normals: np.ndarray, s: np.ndarray, rounds: int = 5000) -> np.ndarray:
    """The point of the intersection nearest z, by projecting on each set in turn."""
    def disk(c, r):
        return lambda p: c + (p - c) * min(1.0, r / max(np.linalg.norm(p - c), 1e-300))

    def half(n, b):
        return lambda p: p - max(n @ p - b, 0.0) * n

    sets = [disk(np.zeros(2), v_max), disk(v_prev, r_acc)]
    sets += [half(n, b) for n, b in zip(normals, s, strict=True)]
    x, inc = z.astype(float), [np.zeros(2) for _ in sets]
    for _ in range(rounds):
        x_old = x
        for i, proj in enumerate(sets):
            y = proj(x + inc[i])
            inc[i], x = x + inc[i] - y, y
        if np.linalg.norm(x - x_old) < 1e-15:
            break
    return x


def _admissible(v, v_prev, v_max, r_acc, normals, s, tol=1e-9) -> bool:
    return bool(np.linalg.norm(v) <= v_max + tol and np.linalg.norm(v - v_prev) <= r_acc + tol
                and np.all(normals @ v <= s + tol))


velocities = st.tuples(st.floats(-0.4, 0.4), st.floats(-0.4, 0.4)).map(np.array)


@settings(max_examples=60, deadline=None)
@given(v_c=velocities, v_prev=velocities, r_acc=st.floats(1e-4, 0.06),
       s=st.lists(st.floats(-0.02, 0.3), min_size=4, max_size=4).map(np.array))
def test_nearest_admissible_is_the_projection_dykstra_finds(v_c, v_prev, r_acc, s):
    """The compiled search returns an admissible velocity no farther from the command than
    an iterative projection's (when that converged to an admissible point) or any of 4000
    admissible points drawn at random; when it finds none, a dense grid finds none."""
    normals, v_max = FEET.normals, 0.2
    v, found = nearest_admissible(v_c, v_prev, v_max, r_acc, normals, s)
    if found:
        assert _admissible(v, v_prev, v_max, r_acc, normals, s)
        dist = np.linalg.norm(v - v_c)
        ref = dykstra(v_c, v_prev, v_max, r_acc, normals, s)
        if _admissible(ref, v_prev, v_max, r_acc, normals, s):
            assert dist <= np.linalg.norm(ref - v_c) + 1e-9
        rng = np.random.default_rng(0)
        angle, radius = rng.uniform(0, 2 * np.pi, 4000), r_acc * np.sqrt(rng.uniform(size=4000))
        pts = v_prev + radius[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
        ok = ((np.linalg.norm(pts, axis=1) <= v_max) & np.all(pts @ normals.T <= s, axis=1))
        assert np.all(np.linalg.norm(pts[ok] - v_c, axis=1) >= dist - 1e-9)
    else:
        g = np.linspace(-r_acc, r_acc, 81)
        grid = v_prev + np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
        assert not any(_admissible(p, v_prev, v_max, r_acc, normals, s, 0.0) for p in grid)


def test_edge_bounds_are_the_discrete_braking_curve():
    """s_k = sqrt(2 a h) - a dt / 2: braking by a dt per tick from s_k covers at most h."""
    a, dt = 0.7, 1e-3
    for h in (0.0, 1e-7, 1e-4, 0.003, 0.02):
        off = np.array([h])
        (w,) = edge_bounds(np.array([[1.0, 0.0]]), off, 0.0, 0.0, a, dt)
        assert w == pytest.approx(math.sqrt(2 * a * h) - a * dt / 2)
        travelled, speed = 0.0, w
        while speed > 0:
            travelled += speed * dt
            speed -= a * dt
        assert travelled <= h + 1e-15


# -- streams ---------------------------------------------------------------------------------
def run(gov: ReferenceGovernor, polygon: SupportPolygon, start: np.ndarray,
        commands: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, list]:
    """Anchor at ``start`` (a hold), then one command per tick: the references x_i the
    governor held before each tick, the governed velocities, and the returned refs."""
    gov.govern(ComReference.hold(start), polygon)
    xs, vs, outs = [], [], []
    for v_c in commands:
        xs.append(gov.position)
        out = gov.govern(ComReference("velocity", np.zeros(2), v_c, np.zeros(2)), polygon)
        vs.append(out.velocity)
        outs.append(out)
    return np.array(xs), np.array(vs), outs


segments = st.lists(st.tuples(st.floats(-0.35, 0.35), st.floats(-0.35, 0.35),
                              st.integers(1, 150)), min_size=1, max_size=12)


@settings(max_examples=60, deadline=None)
@given(segs=segments, where=st.tuples(st.floats(-1, 1), st.floats(-1, 1)),
       name=st.sampled_from(sorted(POLYGONS)))
def test_any_stream_keeps_the_reference_inside_with_bounded_speed_and_acceleration(
        segs, where, name):
    """Commands of any size and direction, held for any number of ticks: the reference
    never leaves the shrunk polygon, |v| <= v_max, each change is at most the credit
    (filling at a_max up to a_max T, emptied by the changes), and over any window
    |v(t2) - v(t1)| <= a_max (t2 - t1 + T)."""
    polygon, cfg = POLYGONS[name], CFG
    inner = polygon.shrunk(cfg.margin)
    c = inner.vertices.mean(axis=0)
    half = 0.5 * np.ptp(inner.vertices, axis=0)
    start = inner.project(c + np.array(where) * half)
    commands = [np.array([vx, vy]) for vx, vy, n in segs for _ in range(n)]
    gov = ReferenceGovernor(cfg)
    xs, vs, _ = run(gov, polygon, start, commands)
    ends = np.vstack([xs[1:], gov.position])
    assert min(inner.margin(x) for x in np.vstack([xs, ends])) >= -1e-12
    assert np.linalg.norm(vs, axis=1).max() <= cfg.v_max + 1e-12
    steps = np.linalg.norm(np.diff(np.vstack([np.zeros(2), vs]), axis=0), axis=1)
    credit = cfg.a_max * cfg.period  # at rest before the stream: the bucket is full
    for step in steps:
        credit = min(credit + cfg.a_max * cfg.dt, cfg.a_max * cfg.period)
        assert step <= credit + 1e-12
        credit = max(credit - step, 0.0)
    t = np.arange(len(vs)) * cfg.dt
    for i in range(0, len(vs), 37):
        spread = np.linalg.norm(vs[i:] - vs[i], axis=1)
        assert np.all(spread <= cfg.a_max * (t[i:] - t[i] + cfg.period) + 1e-12)
    assert gov.unstoppable_ticks == 0


def test_forward_then_sideways_at_full_speed_is_clipped_and_counted():
    """The worst in-bounds stream (0.2 m/s forward for 0.7 s, then sideways for 1.5 s)
    would carry the reference 0.44 m from the start: it stops in the shrunk polygon's
    corner and both commands count as clipped."""
    inner = FEET.shrunk(CFG.margin)
    fwd, side = np.array([0.2, 0.0]), np.array([0.0, 0.2])
    gov = ReferenceGovernor()
    xs, vs, _ = run(gov, FEET, np.zeros(2), [fwd] * 700 + [side] * 1500)
    assert min(inner.margin(x) for x in xs) >= -1e-12
    assert inner.margin(gov.position) < 1e-4  # it got to the corner and stays there
    assert gov.commands_clipped == 2 and gov.ticks_clipped > 1000
    assert np.linalg.norm(vs[-1]) < 1e-3


def test_a_slow_stream_inside_passes_bit_for_bit():
    """Steps within a_max T once per decision, well inside (the learned policy's kind of
    stream, 28 decisions of up to 0.04 m/s): every reference comes back as the very
    object passed in, and nothing is counted."""
    gov = ReferenceGovernor()
    gov.govern(ComReference.hold(np.array([0.0027, 0.0])), FEET)
    rng = np.random.default_rng(3)
    for j in range(28):
        a = 0.035 * math.sin(4 * math.pi * j / 28) + rng.uniform(-0.005, 0.005)
        ref = ComReference.along_psi(a)
        for _ in range(50):
            assert gov.govern(ref, FEET) is ref
    assert gov.summary() == {"commands_clipped": 0, "ticks_clipped": 0,
                             "unstoppable_ticks": 0}


def test_position_references_pass_and_anchor_the_governor():
    """Holds pass unchanged and place the reference: a command then starts from there."""
    gov = ReferenceGovernor()
    hold = ComReference.hold(np.array([0.02, 0.01]))
    assert gov.govern(hold, FEET) is hold and gov.govern(None, FEET) is None
    assert gov.position == pytest.approx([0.02, 0.01])
    out = gov.govern(ComReference.along_psi(0.2), FEET)
    assert np.linalg.norm(out.velocity) <= CFG.a_max * CFG.period + 1e-12  # a step of a T
    assert gov.commands_clipped == 1


@pytest.mark.parametrize("velocity", [np.array([0.1, 0.0]), np.array([np.nan, 0.0])])
def test_without_an_anchor_or_with_a_non_finite_command_the_reference_brakes_to_rest(
        velocity):
    """Nothing placed the reference, or the command is not a number: rest, counted."""
    gov = ReferenceGovernor()
    if not np.isfinite(velocity).all():
        gov.govern(ComReference.hold(np.zeros(2)), FEET)
    out = gov.govern(ComReference("velocity", np.zeros(2), velocity, np.zeros(2)), FEET)
    assert np.array_equal(out.velocity, np.zeros(2)) and gov.commands_clipped == 1


def test_bad_bounds_and_a_margin_that_leaves_no_polygon_are_refused():
    with pytest.raises(GovernorError, match="finite and positive"):
        GovernorConfig(a_max=0.0)
    with pytest.raises(GovernorError, match="margin must be finite"):
        GovernorConfig(margin=-0.01)
    gov = ReferenceGovernor(GovernorConfig(margin=0.05))
    gov.govern(ComReference.hold(np.zeros(2)), FEET)
    with pytest.raises(GovernorError, match="leaves no support polygon"):
        gov.govern(ComReference.along_psi(0.1), FEET)


def test_the_default_bounds_admit_the_learned_policys_steps():
    """examples/learned.npz's commands step by 0.0242 m/s at most per decision: within
    a_max T, with room (the deploy must equal eval's run)."""
    assert CFG.a_max * CFG.period >= 1.2 * 0.0242
    assert np.allclose(np.linalg.norm(PSI_DIR), 1.0)
