"""The HOAP-2 URDF through pinocchio and DART: one robot, the spec's figures."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from hoapstack.exceptions import ModelError, UnknownName
from hoapstack.geometry import polygon_margin
from hoapstack.hal.dart.loader import load_skeleton
from hoapstack.model import Hoap2Model

KEY_POINTS_Q0 = {  # the spec's key points at q = 0, torso frame [m]
    "l_hip_yaw_link": (-0.034, 0.039, -0.055),
    "r_hip_yaw_link": (-0.034, -0.039, -0.055),
    "l_shank": (-0.034, 0.039, -0.155),     # knee
    "r_shank": (-0.034, -0.039, -0.155),
    "l_ankle_link": (-0.034, 0.039, -0.255),
    "r_ankle_link": (-0.034, -0.039, -0.255),
    "l_shoulder_pitch_link": (-0.034, 0.0995, 0.090),
    "r_shoulder_pitch_link": (-0.034, -0.0995, 0.090),
    "l_forearm": (0.067, 0.0995, 0.090),    # elbow
    "r_forearm": (0.067, -0.0995, 0.090),
    "r_fist": (0.213, -0.0995, 0.090),
    "l_fist": (0.213, 0.0995, 0.090),
}


def dart_crouched(model, q, base):
    """A DART skeleton in the given posture and torso placement."""
    import dartpy as dart

    skel = load_skeleton(model.urdf_path)
    iso = dart.math.Isometry3()
    iso.set_rotation(base.rotation)
    iso.set_translation(base.translation)
    skel.getRootJoint().setPositions(dart.dynamics.FreeJoint.convertToPositions(iso))
    for name, value in zip(model.joint_names, q, strict=True):
        skel.getDof(name).setPosition(value)
    return skel


def test_same_joints_and_mass_in_pinocchio_and_dart(model):
    """Both loaders see the same 21 driven joints and the same total mass (6.9-7.4 kg)."""
    skel = load_skeleton(model.urdf_path)
    dofs = [skel.getDof(i).getName() for i in range(skel.getNumDofs())]
    driven = [d for d in dofs if not d.startswith("rootJoint")]
    assert sorted(driven) == sorted(model.joint_names)
    assert len(driven) == 21
    assert 6.9 <= model.total_mass <= 7.4
    assert skel.getMass() == pytest.approx(model.total_mass, abs=1e-9)


def test_same_crouched_com_in_pinocchio_and_dart(model, crouched):
    """The crouched-stance CoM agrees between pinocchio and DART within 1e-6 m."""
    base = model.standing_base(crouched)
    skel = dart_crouched(model, crouched, base)
    np.testing.assert_allclose(skel.getCOM(), model.com(crouched, base), atol=1e-6)


def test_same_sole_placement_in_pinocchio_and_dart(model, crouched):
    """DART's foot bodies sit where pinocchio puts them (so sensor offsets transfer)."""
    base = model.standing_base(crouched)
    skel = dart_crouched(model, crouched, base)
    for foot in ("l_foot", "r_foot"):
        dart_pos = skel.getBodyNode(foot).getWorldTransform().translation()
        np.testing.assert_allclose(dart_pos, model.frame_position(foot, crouched, base), atol=1e-9)


@pytest.mark.parametrize("frame", sorted(KEY_POINTS_Q0))
def test_key_points_at_zero(model, frame):
    """Forward kinematics at q = 0 matches the spec's key points within 1 mm."""
    pos = model.frame_position(frame, np.zeros(21))
    np.testing.assert_allclose(pos, KEY_POINTS_Q0[frame], atol=1e-3)


@pytest.mark.parametrize("side", ["l", "r"])
def test_sole_bottom_and_corners_at_zero(model, side):
    """Sole bottoms at z = -0.2955; the sensor corners span the 0.094 x 0.062 m sole."""
    q = np.zeros(21)
    sole = model.frame_position(f"{side}_sole", q)
    assert sole[2] == pytest.approx(-0.2955, abs=1e-3)
    corners = np.array([model.frame_position(f"{side}_fsr_{t}", q)
                        for t in ("fl", "fr", "rl", "rr")])
    assert np.ptp(corners[:, 0]) == pytest.approx(0.094, abs=1e-9)
    assert np.ptp(corners[:, 1]) == pytest.approx(0.062, abs=1e-9)
    np.testing.assert_allclose(corners[:, 2], -0.2955, atol=1e-9)
    np.testing.assert_allclose(corners.mean(axis=0), sole, atol=1e-9)


def test_inertias_positive_definite_and_triangle(model):
    """Every body inertia is positive definite and satisfies the triangle inequality."""
    for jid in range(1, model.pin_model.njoints):
        inertia = model.pin_model.inertias[jid]
        eig = np.linalg.eigvalsh(inertia.inertia)
        assert inertia.mass > 0
        assert eig.min() > 0, model.pin_model.names[jid]
        a, b, c = eig
        assert a + b >= c and a + c >= b and b + c >= a, model.pin_model.names[jid]


def test_dart_inertias_positive_definite(model):
    """DART's body inertias are positive definite too (none near singular)."""
    skel = load_skeleton(model.urdf_path)
    for i in range(skel.getNumBodyNodes()):
        body = skel.getBodyNode(i)
        eig = np.linalg.eigvalsh(body.getInertia().getMoment())
        assert eig.min() > 1e-7, body.getName()


def test_crouched_com_inside_support_polygon(model, crouched):
    """Crouched stance, soles flat on z = 0: both soles on the ground, CoM >= 1 cm inside."""
    base = model.standing_base(crouched)
    corners = model.sole_corners(crouched, base)
    np.testing.assert_allclose(corners[:, 2], 0.0, atol=1e-9)
    polygon = model.support_polygon(crouched, base)
    com = model.com(crouched, base)
    assert polygon_margin(com, polygon) >= 0.01
    assert 0.25 < com[2] < 0.28        # spec: about 0.266 m
    assert base.translation[2] == pytest.approx(0.282, abs=0.003)


def test_support_polygon_is_the_sole_hull(model, crouched):
    """The double-support polygon is the rectangle spanned by both soles' outer corners."""
    base = model.standing_base(crouched)
    polygon = model.support_polygon(crouched, base)
    assert len(polygon) == 4
    assert np.ptp(polygon[:, 1]) == pytest.approx(0.078 + 0.062, abs=1e-6)
    assert np.ptp(polygon[:, 0]) == pytest.approx(0.094, abs=1e-6)
    outside = polygon.mean(axis=0) + np.array([0.06, 0.0])
    assert polygon_margin(outside, polygon) < 0


def _random_q(model, rng):
    lo, hi = np.maximum(model.lower, -1.0), np.minimum(model.upper, 1.0)
    return rng.uniform(lo, hi)


def test_com_jacobian_matches_finite_differences(model):
    """J_C q' equals the finite-difference CoM velocity."""
    rng = np.random.default_rng(0)
    for _ in range(3):
        q = _random_q(model, rng)
        J = model.com_jacobian(q)
        h = 1e-6
        fd = np.stack([(model.com(q + h * e) - model.com(q - h * e)) / (2 * h)
                       for e in np.eye(21)], axis=1)
        np.testing.assert_allclose(J, fd, atol=1e-7)


@pytest.mark.parametrize("frame", ["l_sole", "r_sole", "r_fist"])
def test_frame_jacobians_match_finite_differences(model, frame):
    """Linear and angular parts of sole and fist Jacobians match finite differences."""
    rng = np.random.default_rng(1)
    q = _random_q(model, rng)
    J = model.frame_jacobian(frame, q)
    h = 1e-6
    fd = np.zeros((6, 21))
    for i, e in enumerate(np.eye(21)):
        plus = model.frame_placement(frame, q + h * e)
        minus = model.frame_placement(frame, q - h * e)
        fd[:3, i] = (plus.translation - minus.translation) / (2 * h)
        # world-aligned angular velocity: log(R+ R-^T) / 2h
        fd[3:, i] = pin.log3(plus.rotation @ minus.rotation.T) / (2 * h)
    np.testing.assert_allclose(J, fd, atol=1e-6)


def test_unknown_names_list_the_valid_ones(model):
    """Asking for a joint or frame that does not exist names the valid choices."""
    with pytest.raises(UnknownName, match="l_knee"):
        model.joint_index("l_kne")
    with pytest.raises(UnknownName, match="unknown frame 'nose'"):
        model.frame_id("nose")


def test_missing_or_broken_urdf_is_a_model_error(tmp_path):
    """A missing file, a non-URDF and a URDF without the HOAP-2 joints are clear ModelErrors."""
    with pytest.raises(ModelError, match="not found"):
        Hoap2Model(tmp_path / "none.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'/><joint")
    with pytest.raises(ModelError):
        Hoap2Model(bad)
    small = tmp_path / "small.urdf"
    small.write_text("<robot name='x'><link name='a'><inertial><mass value='1'/>"
                     "<inertia ixx='1' iyy='1' izz='1' ixy='0' ixz='0' iyz='0'/></inertial>"
                     "</link></robot>")
    with pytest.raises(ModelError, match="expected 21"):
        Hoap2Model(small)


@pytest.mark.parametrize("name, shift_mm", [("body_com_x_plus_1cm", 3.43),
                                            ("wholebody_com_x_plus_1cm", 10.0)])
def test_body_com_model_errors_move_the_whole_body_com(model, crouched, name, shift_mm):
    """The paper's "body mass 0.01 m biased in x", both readings: the torso link's CoM
    (the whole-body CoM moves 3.4 mm) and the whole-body CoM itself (10 mm in world x, in
    the crouched stance, nothing in y or z); the total mass unchanged."""
    q, base = crouched, model.standing_base(crouched)
    wrong = Hoap2Model(error=name)
    shift = 1e3 * (wrong.com(q, base) - model.com(q, base))
    assert shift[0] == pytest.approx(shift_mm, abs=0.05)
    assert abs(shift[1]) < 1e-9
    assert abs(shift[2]) < (0.05 if name.startswith("wholebody") else 0.2)
    assert wrong.total_mass == pytest.approx(model.total_mass)
