"""A recorded DART run read back with the mcap library's own reader and the ROS 2 decoder."""

from __future__ import annotations

import json
from collections import Counter, defaultdict

import numpy as np
import pinocchio as pin
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from hoapstack.deploy.record import channels as ch
from hoapstack.deploy.record.logs.export import load_arrays
from hoapstack.deploy.record.logs.info import info
from hoapstack.deploy.record.recorder import MODES, Recorder, RecorderConfig
from hoapstack.geometry import polygon_margin
from hoapstack.paths import default_urdf, description_hash

pytestmark = pytest.mark.timeout(120)


@pytest.fixture(scope="module")
def decoded(recorded):
    """topic -> list of (sequence, log_time, decoded message), via mcap + mcap_ros2."""
    out = defaultdict(list)
    with open(recorded.path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, obj in reader.iter_decoded_messages():
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            out[channel.topic].append((message.sequence, message.log_time, obj))
    return out


def test_every_channel_has_a_schema_and_decodes(recorded, decoded):
    with open(recorded.path, "rb") as f:
        summary = make_reader(f).get_summary()
    topics = {c.topic for c in summary.channels.values()}
    assert {*ch.TICK_TOPICS, ch.TF, ch.ROBOT_DESCRIPTION, ch.STATE, ch.COMMAND,
            ch.COMMAND_RECEIPT, ch.STATUS, ch.EVENTS, ch.ROSOUT} <= topics
    for c in summary.channels.values():
        assert c.schema_id in summary.schemas, c.topic
        assert summary.schemas[c.schema_id].encoding == "ros2msg"
        assert decoded[c.topic], f"{c.topic}: nothing decoded"


def test_no_tick_lost_counts_equal_ticks(recorded, decoded):
    n = recorded.ticks
    assert recorded.stats["dropped_ticks"] == 0 and recorded.stats["lost_ticks"] == 0
    for topic in ch.TICK_TOPICS:
        rows = decoded[topic]
        assert len(rows) == n, topic
        assert [r[0] for r in rows] == list(range(n))          # MCAP sequence
        assert [r[2].seq for r in rows] == list(range(n))      # header seq = tick
    assert len(decoded[ch.TF]) == n // 10
    assert len(decoded[ch.STATE]) == recorded.states
    assert len(decoded[ch.COMMAND]) == len(decoded[ch.COMMAND_RECEIPT]) == recorded.commands
    out = info(recorded.path)
    assert out["gaps"] == 0
    rates = {c["topic"]: c["rate_hz"] for c in out["channels"]}
    assert rates["/joints"] == pytest.approx(1000, rel=1e-3)
    assert rates["/tf"] == pytest.approx(100, rel=1e-2)


def test_recorded_values_are_what_the_loop_saw(recorded, decoded):
    joints = decoded[ch.JOINTS]
    sensors = decoded[ch.SENSORS]
    for k, frame in recorded.frames.items():
        j, s = joints[k][2], sensors[k][2]
        assert j.t == frame.t
        np.testing.assert_array_equal(j.position, frame.q)
        np.testing.assert_array_equal(j.target_applied, recorded.applied[k].q_target)
        np.testing.assert_array_equal(s.sole_forces, frame.sole_forces)
        np.testing.assert_array_equal(s.com_true, frame.truth.com)


def test_the_recording_shows_the_robot_standing(recorded):
    """The physics in the file: ZMP inside the polygon, CoM height held, feet loaded."""
    a = load_arrays(recorded.path)
    from hoapstack.deploy.record.logs.plot import support_polygon

    polygon = support_polygon(a["joints.position"][0])
    margins = np.array([polygon_margin(z, polygon) for z in a["control.zmp"][::50]])
    assert (margins > 0.005).all()  # ZMP inside the support polygon throughout
    # the plot's polygon is the controller's: the recorded margin agrees
    np.testing.assert_allclose(margins, a["control.zmp_margin"][::50], atol=1e-6)
    z = a["sensors.com_true"][:, 2]
    assert z.min() > 0.95 * z[0]
    total = a["sensors.sole_forces"].sum(axis=1)
    assert total.min() > 0.5 * total.mean()
    # the clamps did not move the targets of a standing robot
    np.testing.assert_allclose(a["joints.target_applied"], a["joints.target_sent"], atol=1e-9)


def test_controller_internals_decode_and_are_what_moved_the_controller(recorded, decoded, model):
    """/control's IP PID terms and the arm's null-space q', through the ROS 2 decoder.

    The terms are the ones integrated: the objective ZMP moved by dt (P + I + D) each tick
    it stayed inside the polygon. The arm part moves neither the CoM nor the feet: the
    primary task's Jacobian at the measured posture maps it to ~0.
    """
    from hoapstack.wholebody.ik.com_ik import task_jacobian
    from hoapstack.wholebody.kinematics import Kinematics

    ctrl = [m for _, _, m in decoded[ch.CONTROL]]
    joints = [m for _, _, m in decoded[ch.JOINTS]]
    zd = np.array([c.zmp_desired for c in ctrl])
    pid = np.array([np.r_[c.pid_p, c.pid_i, c.pid_d] for c in ctrl])  # (n, 6)
    step = np.diff(zd, axis=0)
    summed = 1e-3 * (pid[1:, 0:2] + pid[1:, 2:4] + pid[1:, 4:6])
    np.testing.assert_allclose(step[10:], summed[10:], atol=1e-12)
    assert np.abs(pid[10:, 0:2]).max() > 1e-5 and np.abs(pid[10:, 4:6]).max() > 1e-5
    arm = np.array([c.arm_velocity for c in ctrl])
    ff = np.array([j.velocity_ff for j in joints])
    assert np.abs(arm[10:]).max() > 1e-6  # the fist hold is a live task
    kin = Kinematics(model)
    for k in (200, 1200, 2200):
        kin.update(np.array(joints[k].position))
        J = task_jacobian(kin)
        # the CoM and feet rows see the arm part ~0 (damped pseudo-inverse: not exactly)
        assert np.linalg.norm(J @ arm[k]) < 1e-3 * max(np.linalg.norm(J @ ff[k]), 1e-3), k


def test_urdf_attachment_description_and_metadata(recorded, decoded):
    urdf = default_urdf().read_text()
    with open(recorded.path, "rb") as f:
        reader = make_reader(f)
        attachments = list(reader.iter_attachments())
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert [a.name for a in attachments] == ["robot_description.urdf"]
    assert attachments[0].data.decode() == urdf
    assert decoded[ch.ROBOT_DESCRIPTION][0][2].data == urdf
    rec = metadata["recording"]
    assert rec["urdf_sha256"] == description_hash(default_urdf())
    assert rec["robot_id"] == "hoap2" and rec["policy_sha256"] == "none"
    for key in ("software_version", "git_revision", "host", "command_line",
                "calibration_sha256", "schema.hoapstack_msgs/msg/JointTick"):
        assert rec[key], key
    assert json.loads(metadata["configuration"]["controller"]) == "wholebody"


def test_events_reach_rosout_and_commands_carry_their_age(decoded):
    (log,) = decoded[ch.ROSOUT]
    assert log[2].level == 20 and log[2].msg == "halfway" and log[2].name == "test"
    ages = [r[2].age for r in decoded[ch.COMMAND_RECEIPT]]
    assert ages == pytest.approx([0.003] * len(ages), abs=1e-9)
    # a command is recorded at its receipt time, published at its stamp
    assert Counter(r[2].accepted for r in decoded[ch.COMMAND_RECEIPT]) == {True: len(ages)}


def test_transforms_place_the_soles_on_the_floor(recorded, decoded, model):
    """Chaining /tf from world to each sole gives the model's pose: the soles at z ~ 0."""
    seq, _, tf = decoded[ch.TF][120]
    pose = {t.child_frame_id: (t.header.frame_id, t.transform) for t in tf.transforms}
    joints = decoded[ch.JOINTS][seq * 10][2]
    base = decoded[ch.SENSORS][seq * 10][2].base_pose

    def world(frame: str) -> pin.SE3:
        parent, tr = pose[frame]
        local = pin.XYZQUATToSE3(np.array([tr.translation.x, tr.translation.y,
                                           tr.translation.z, tr.rotation.x, tr.rotation.y,
                                           tr.rotation.z, tr.rotation.w]))
        return local if parent == "world" else world(parent) * local

    q, placed = np.array(joints.position), pin.XYZQUATToSE3(np.array(base))
    for sole in ("l_sole", "r_sole"):
        got = world(sole)
        np.testing.assert_allclose(got.homogeneous,
                                   model.frame_placement(sole, q, placed).homogeneous,
                                   atol=1e-9)
        assert abs(got.translation[2]) < 0.01  # on the floor


@pytest.mark.parametrize("mode", MODES)
def test_every_mode_records_every_tick_as_given(mode, tmp_path, model, mock_ticks):
    ticks = mock_ticks(1500)
    path = tmp_path / f"{mode}.mcap"
    with Recorder(path, model, RecorderConfig(mode=mode)) as rec:
        for frame, cmd, applied in ticks:
            rec.tick(frame, cmd, applied)
    assert rec.close()["dropped_ticks"] == 0
    a = load_arrays(path)
    assert a["joints.seq"].tolist() == list(range(1500))
    np.testing.assert_array_equal(a["joints.position"], [f.q for f, _, _ in ticks])
    np.testing.assert_array_equal(a["sensors.accel"], [f.accel for f, _, _ in ticks])
    assert info(path)["gaps"] == 0


def test_plot_and_export_commands(recorded, tmp_path):
    from hoapstack.deploy.record.logs.export import export_npz
    from hoapstack.deploy.record.logs.plot import plot

    out = plot(recorded.path, tmp_path / "run.png")
    assert (tmp_path / "run.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert out["ticks"] == recorded.ticks and out["zmp_min_margin_m"] > 0.005
    shapes = export_npz(recorded.path, tmp_path / "run.npz")
    with np.load(tmp_path / "run.npz") as data:
        assert data["joints.position"].shape == (recorded.ticks, 21) == tuple(
            shapes["joints.position"])
        assert json.loads(str(data["metadata"]))["recording"]["robot_id"] == "hoap2"


@pytest.mark.parametrize("robot_id", ["hoap2", "a", "x" * 32])
def test_fast_encoder_gives_the_wire_bytes(robot_id):
    """The recorder's one-struct encoder and the wire codec agree, byte for byte."""
    from hoapstack.deploy.record.log_messages import TICK_TYPES, FastEncoder, field_sizes

    rng = np.random.default_rng(len(robot_id))
    for cls in TICK_TYPES:
        enc = FastEncoder(cls, robot_id)
        values, kwargs = [], {}
        for name, kind, count in field_sizes(cls):
            if kind == "float64":
                v = rng.normal(size=count).tolist()
                kwargs[name] = tuple(v) if count > 1 else v[0]
            else:
                v = [int(rng.integers(0, 2 if kind == "bool" else 2 ** 16))]
                kwargs[name] = bool(v[0]) if kind == "bool" else v[0]
            values += v
        msg = cls(robot_id, 12345, 6.5, **kwargs)
        data = enc.encode(12345, 6.5, list(values))
        assert data == msg.encode(), cls.NAME
        assert cls.decode(data) == msg
        assert enc.decode(data)[3:] == pytest.approx(values)
