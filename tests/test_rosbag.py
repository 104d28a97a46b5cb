"""ROS 2 bag export, read back with an independent MCAP reader (``mcap`` +
``mcap-ros2-support``, not the writer's library): topics, message types, timestamps and values
against the Parquet log."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from aphi.cli import app
from aphi.report.rosbag import ROSBAG_TOPICS
from aphi.sim.log import SimLog

mcap_reader = pytest.importorskip("mcap.reader")
mcap_ros2 = pytest.importorskip("mcap_ros2.decoder")

runner = CliRunner()


def _read(bag_dir):
    files = list(bag_dir.glob("*.mcap"))
    assert len(files) == 1
    out: dict[str, list] = {}
    types: dict[str, str] = {}
    with files[0].open("rb") as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[mcap_ros2.DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            types[channel.topic] = schema.name
            out.setdefault(channel.topic, []).append((message.log_time, decoded))
    return types, out


def _rotation(eta):
    f, t, p = eta
    cf, sf, ct, st, cp, sp = np.cos(f), np.sin(f), np.cos(t), np.sin(t), np.cos(p), np.sin(p)
    return np.array([[cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
                     [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
                     [-st, ct * sf, ct * cf]])


def _quat_rotation(q):
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


@pytest.fixture(scope="module")
def run_and_bags(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bag")
    args = ["run", "hover-push", "--out", str(tmp / "hp"), "--rosbag",
            "--set", "experiments.hover_push.duration_s=1.5",
            "--set", "sensing.wrench_source='ft_sensor'"]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["export", str(tmp / "hp"), "--format", "rosbag2"])
    assert res.exit_code == 0, res.output
    return tmp


def test_run_time_bags_and_export_agree(run_and_bags):
    tmp = run_and_bags
    meta = json.loads((tmp / "hp" / "metrics.json").read_text())
    assert meta["rosbags"] == ["rosbag2/log_small", "rosbag2/log_big"]
    for stem in ("log_small", "log_big"):
        a = _read(tmp / "hp" / "rosbag2" / stem)
        b = _read(tmp / "hp-rosbag2" / stem)
        assert a[0] == b[0]
        assert {k: len(v) for k, v in a[1].items()} == {k: len(v) for k, v in b[1].items()}


def test_bag_topics_types_stamps_and_values_match_the_log(run_and_bags):
    tmp = run_and_bags
    log = SimLog.from_parquet(tmp / "hp" / "log_small.parquet")
    types, msgs = _read(tmp / "hp-rosbag2" / "log_small")
    expected = {k: v for k, v in ROSBAG_TOPICS.items() if k != "/aphi/imu"}
    assert types == expected
    n = len(log)
    for topic, rows in msgs.items():
        if topic == "/tf_static":
            continue
        assert len(rows) == n, topic
        stamps = np.array([r[0] for r in rows]) * 1e-9
        np.testing.assert_allclose(stamps, log.t, atol=1e-9)
    for k in (0, n // 3, n - 1):
        R = _rotation(log["eta"][k])
        pose = msgs["/aphi/pose"][k][1].pose
        np.testing.assert_array_equal([pose.position.x, pose.position.y, pose.position.z],
                                      log["p"][k])
        o = pose.orientation
        np.testing.assert_allclose(_quat_rotation([o.x, o.y, o.z, o.w]), R, atol=1e-12)
        hdr = msgs["/aphi/pose"][k][1].header
        assert hdr.frame_id == "world_ned"
        assert hdr.stamp.sec + 1e-9 * hdr.stamp.nanosec == pytest.approx(log.t[k], abs=1e-9)
        tw = msgs["/aphi/twist"][k][1].twist
        np.testing.assert_array_equal([tw.linear.x, tw.linear.y, tw.linear.z], log["v"][k])
        np.testing.assert_allclose([tw.angular.x, tw.angular.y, tw.angular.z],
                                   R @ log["omega"][k], atol=1e-12)
        tf = msgs["/tf"][k][1].transforms[0]
        assert (tf.header.frame_id, tf.child_frame_id) == ("world_ned", "base_link_frd")
        w = msgs["/aphi/wrench/ft_raw"][k][1]
        assert w.header.frame_id == "ft_sensor"
        np.testing.assert_array_equal(
            [w.wrench.force.x, w.wrench.force.y, w.wrench.force.z, w.wrench.torque.x,
             w.wrench.torque.y, w.wrench.torque.z], log["ft_raw"][k])
        w = msgs["/aphi/wrench/true"][k][1].wrench
        np.testing.assert_array_equal([w.force.x, w.force.y, w.force.z], log["w_ext"][k, :3])
        np.testing.assert_allclose([w.torque.x, w.torque.y, w.torque.z],
                                   R @ log["w_ext"][k, 3:], atol=1e-12)
        sig = msgs["/aphi/signals"][k][1]              # named fields, decoded by the reader
        for field, value in (("h_d", log["H_d"][k]), ("u_0", log["u"][k, 0]),
                             ("rotor_speed_2", log["rotor_speed"][k, 2]),
                             ("tank_actuator_unpaid_j", log["tank_actuator_unpaid_J"][k])):
            np.testing.assert_array_equal(getattr(sig, field), value)     # NaN equals NaN
        assert sig.header.frame_id == "world_ned"
    # the push is in the bag: the true wrench peaks at the push's 3 N
    fz = np.array([m[1].wrench.force.z for m in msgs["/aphi/wrench/true"]])
    assert fz.max() == pytest.approx(3.0, rel=1e-3)


def _chunk_compressions(bag_dir) -> set[str]:
    from mcap.records import ChunkIndex

    (f,) = bag_dir.glob("*.mcap")
    with f.open("rb") as fh:
        summary = mcap_reader.make_reader(fh).get_summary()
    assert summary is not None
    return {c.compression for c in summary.chunk_indexes if isinstance(c, ChunkIndex)}


def _apply(x, point):
    """A transform ``[x, y, z, qx, qy, qz, qw]`` applied to ``point`` (child -> parent)."""
    return _quat_rotation(x[3:]) @ np.asarray(point, dtype=float) + np.asarray(x[:3])


def test_every_frame_hangs_from_a_z_up_root_and_the_chunks_are_zstd(run_and_bags):
    from aphi import load_config

    tmp = run_and_bags
    _, msgs = _read(tmp / "hp-rosbag2" / "log_small")
    assert _chunk_compressions(tmp / "hp-rosbag2" / "log_small") == {"zstd"}
    (static,) = msgs["/tf_static"]
    edges = {tf.child_frame_id: (tf.header.frame_id, [
        tf.transform.translation.x, tf.transform.translation.y, tf.transform.translation.z,
        tf.transform.rotation.x, tf.transform.rotation.y, tf.transform.rotation.z,
        tf.transform.rotation.w]) for tf in static[1].transforms}
    edges.update({tf.child_frame_id: (tf.header.frame_id, None)
                  for tf in msgs["/tf"][0][1].transforms})
    used = {m.header.frame_id for rows in msgs.values() for _, m in rows if hasattr(m, "header")}
    for frame in used | set(edges):
        seen = [frame]
        while seen[-1] != "world":
            assert seen[-1] in edges, (frame, seen)             # a complete tf tree
            seen.append(edges[seen[-1]][0])
    # the root is z-up: north (NED x) is ENU y, down (NED z) is ENU -z
    ned = edges["world_ned"][1]
    np.testing.assert_allclose(_apply(ned, [1, 0, 0]), [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(_apply(ned, [0, 0, 1]), [0, 0, -1], atol=1e-15)
    # the tool tip from the CoM through the sensor: d_s + R_S^B d_l (the paper's Fig. 3)
    tip = _apply(edges["ft_sensor"][1], _apply(edges["tool_tip"][1], [0, 0, 0]))
    tool = load_config("paper").vehicle.tool
    np.testing.assert_allclose(tip, tool.d_s_body_m + tool.R_sensor_to_body @ tool.d_l_sensor_m,
                               atol=1e-12)
    np.testing.assert_allclose(tip, [0.1414, -0.1414, -0.2], atol=1e-4)


def test_the_imu_carries_its_noise_as_covariance(tmp_path):
    from aphi import load_config
    from aphi.config import with_stack
    from aphi.report.rosbag import write_rosbag
    from aphi.sim import Scenario, simulate

    cfg = with_stack(load_config("paper"), "realistic")
    log = simulate(cfg, Scenario.hover(cfg, 0.05))
    write_rosbag(log, tmp_path / "bag", cfg)
    types, msgs = _read(tmp_path / "bag")
    assert types["/aphi/imu"] == "sensor_msgs/msg/Imu"
    imu = msgs["/aphi/imu"][0][1]
    a, g = cfg.sensing.imu.acc_noise_std_mps2, cfg.sensing.imu.gyro_noise_std_radps
    np.testing.assert_array_equal(imu.linear_acceleration_covariance,
                                  np.diag([a * a] * 3).ravel())
    np.testing.assert_array_equal(imu.angular_velocity_covariance,
                                  np.diag([g * g] * 3).ravel())
    assert imu.orientation_covariance[0] == -1.0
    assert {"/tf_static", "/aphi/signals"} <= set(types)


def test_export_refuses_a_folder_that_is_not_a_run(tmp_path):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "notes.txt").write_text("hello")
    res = runner.invoke(app, ["export", str(tmp_path / "x")])
    assert res.exit_code == 2
    assert "not a folder written by `aphi run`" in " ".join(res.output.split())
    res = runner.invoke(app, ["export", str(tmp_path / "x"), "--format", "bag1"])
    assert res.exit_code == 2
    assert not (tmp_path / "x-rosbag2").exists()


def test_the_shipped_foxglove_layout_plots_what_the_bag_holds(run_and_bags):
    """Every message path of the layout (``/topic.field.field``) names a topic of the bag and
    fields its decoded messages have."""
    from pathlib import Path

    layout = json.loads((Path(__file__).resolve().parents[1] / "docs" / "assets" /
                         "aphi-foxglove-layout.json").read_text())
    _, msgs = _read(run_and_bags / "hp-rosbag2" / "log_small")
    paths = [p["value"] for panel in layout["configById"].values()
             for p in panel.get("paths", [])]
    assert len(paths) >= 8
    for path in paths:
        topic, *fields = path.split(".")
        assert topic in msgs, path
        value = msgs[topic][0][1]
        for f in fields:
            value = getattr(value, f)
        assert isinstance(value, float), path
    assert layout["configById"]["3D!aphi"]["followTf"] == "base_link_frd"
