"""ROS 2 bags (MCAP storage) of a run's logs, for ros2 bag, Foxglove and PlotJuggler.

Written with the ``rosbags`` library (pure Python; no ROS installation needed), one bag per
logged flight, messages at the logged rate, stamped with the simulation time (s from 0), MCAP
chunks compressed with zstd. Frames: ``world`` (the z-up root tools such as Foxglove's 3D panel
expect: x east, y north, z up), ``world_ned`` (x north, y east, z down; aphi's world),
``base_link_frd`` (the body: forward, right, down), ``ft_sensor`` (the F/T sensor frame
``F_S``) and ``tool_tip``.

Topics (``type``: content):

* ``/aphi/pose`` (``geometry_msgs/msg/PoseStamped``): the true pose, ``world_ned``;
* ``/aphi/pose_estimated`` (``PoseStamped``): the pose the controller saw;
* ``/aphi/twist`` (``geometry_msgs/msg/TwistStamped``): velocity and angular velocity,
  ``world_ned``;
* ``/tf`` (``tf2_msgs/msg/TFMessage``): ``world_ned -> base_link_frd``, the true pose;
* ``/tf_static`` (``TFMessage``, once at the start, transient-local): ``world -> world_ned``
  and, with the run's configuration, ``base_link_frd -> ft_sensor`` (the sensor's origin
  ``d_s_body_m`` and ``R_sensor_to_body``) and ``ft_sensor -> tool_tip`` (``d_l_sensor_m``);
* ``/aphi/wrench/{true, controller, ft_com, observer, momentum}``
  (``geometry_msgs/msg/WrenchStamped``): the true external wrench at the CoM, the one the
  controller used, the F/T pipeline's at the CoM and both observers', ``world_ned``;
* ``/aphi/wrench/{ft_raw, ft_filtered, ft_unbiased}`` (``WrenchStamped``): the F/T stages,
  ``ft_sensor``, about ``P_S``;
* ``/aphi/imu`` (``sensor_msgs/msg/Imu``): the IMU sample (estimated-state runs only);
* ``/aphi/signals`` (``aphi_msgs/msg/Signals``, a message type of this module whose definition
  the bag carries): every other logged signal as a named ``float64`` field, the log's column
  name in lower case (``h_d``, ``u_0``, ``rotor_speed_2``; units and frames on the log schema
  page, :mod:`aphi.sim.log_schema`).

Torques logged in the body frame (``w_*``: ``[f world, tau body]``) are rotated into
``world_ned`` with the true attitude so that force and torque share the message's frame. The
IMU message carries ``a_m`` and ``w_m`` (body) with ``orientation_covariance[0] = -1`` (no
orientation) and, with the run's configuration, the diagonal covariances of the IMU's white
noise per sample (``sensing.imu``; the biases are not in them).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from aphi.model.frames import quats_from_euler, rotations_zyx
from aphi.sim.log import SimLog

__all__ = ["ROSBAG_TOPICS", "SIGNALS_TYPE", "SIGNAL_EXCLUDE", "signal_labels",
           "signals_msgdef", "write_rosbag"]

ROOT, WORLD, BODY, SENSOR, TIP = "world", "world_ned", "base_link_frd", "ft_sensor", "tool_tip"
SIGNALS_TYPE = "aphi_msgs/msg/Signals"
NED_IN_ENU: tuple[float, ...] = (0.0, 0.0, 0.0, float(np.sqrt(0.5)), float(np.sqrt(0.5)),
                                 0.0, 0.0)
"""``world -> world_ned``: no translation, the rotation by pi about ``(1, 1, 0)/sqrt(2)``
(``[x, y, z, qx, qy, qz, qw]``), which maps NED components to ENU ones (x east = y_ned,
y north = x_ned, z up = -z_ned)."""
POSE = "geometry_msgs/msg/PoseStamped"
TWIST = "geometry_msgs/msg/TwistStamped"
WRENCH = "geometry_msgs/msg/WrenchStamped"
TF = "tf2_msgs/msg/TFMessage"
IMU = "sensor_msgs/msg/Imu"

# wrench topics: (topic, log signal, frame, rotate the torque from the body into the world)
WRENCH_TOPICS = (
    ("/aphi/wrench/true", "w_ext", WORLD, True),
    ("/aphi/wrench/controller", "w_ctrl", WORLD, True),
    ("/aphi/wrench/ft_raw", "ft_raw", SENSOR, False),
    ("/aphi/wrench/ft_filtered", "ft_filtered", SENSOR, False),
    ("/aphi/wrench/ft_unbiased", "ft_unbiased", SENSOR, False),
    ("/aphi/wrench/ft_com", "ft_com", WORLD, True),
    ("/aphi/wrench/observer", "w_observer", WORLD, True),
    ("/aphi/wrench/momentum", "w_momentum", WORLD, True),
)
ROSBAG_TOPICS = {"/aphi/pose": POSE, "/aphi/pose_estimated": POSE, "/aphi/twist": TWIST,
                 "/tf": TF, "/tf_static": TF, **{t: WRENCH for t, *_ in WRENCH_TOPICS},
                 "/aphi/imu": IMU, "/aphi/signals": SIGNALS_TYPE}
"""Topic -> message type of a bag (``/aphi/imu`` only for runs on the estimated state)."""
SIGNAL_EXCLUDE = ("t", "p", "v", "eta", "omega", "q_meas", "imu",
                  *(s for _, s, *_ in WRENCH_TOPICS))
"""Signals carried by the typed topics, left out of ``/aphi/signals``."""


def _quaternions(eta: np.ndarray) -> np.ndarray:
    """``[x, y, z, w]`` (ROS order) of the attitude of each row of ``eta``."""
    return quats_from_euler(eta)[:, [1, 2, 3, 0]]


def _signals(log: SimLog) -> list[str]:
    return [n for n in log.names if n not in SIGNAL_EXCLUDE]


def signal_labels(log: SimLog) -> list[str]:
    """Field names of ``/aphi/signals``, in order: the log's column names (``name`` or
    ``name_j`` for component ``j`` of a vector signal) in lower case, as ROS 2 field names
    must be."""
    out = []
    for name in _signals(log):
        v = log[name]
        out += [name] if v.ndim == 1 else [f"{name}_{j}" for j in range(v.shape[1])]
    labels = [x.lower() for x in out]
    if len(set(labels)) != len(labels):
        raise ValueError("two logged columns differ only in case; the bag cannot name both")
    return labels


def signals_msgdef(labels: list[str]) -> str:
    """The ROS 2 message definition of ``/aphi/signals`` (a header and one ``float64`` per
    signal)."""
    return "std_msgs/Header header\n" + "".join(f"float64 {x}\n" for x in labels)


def _signal_matrix(log: SimLog) -> np.ndarray:
    cols = [log[n].reshape(len(log), -1) for n in _signals(log)]
    return np.hstack(cols) if cols else np.zeros((len(log), 0))


def _static_transforms(cfg: Any) -> list[tuple[str, str, tuple[float, ...]]]:
    """``(parent, child, [x, y, z, qx, qy, qz, qw])`` of the fixed frames."""
    out: list[tuple[str, str, tuple[float, ...]]] = [(ROOT, WORLD, NED_IN_ENU)]
    if cfg is not None:
        from scipy.spatial.transform import Rotation

        tool = cfg.vehicle.tool
        qs = Rotation.from_matrix(np.asarray(tool.R_sensor_to_body)).as_quat()  # x, y, z, w
        out.append((BODY, SENSOR, (*map(float, tool.d_s_body_m), *map(float, qs))))
        out.append((SENSOR, TIP, (*map(float, tool.d_l_sensor_m), 0.0, 0.0, 0.0, 1.0)))
    return out


def write_rosbag(log: SimLog, path: Path, cfg: Any | None = None) -> Path:
    """Write ``log`` as a ROS 2 bag (MCAP) into the new folder ``path`` (``metadata.yaml`` and
    the ``.mcap`` file). ``cfg``: the run's configuration (:class:`aphi.config.AphiConfig`),
    for the sensor's and the tool's frames and the IMU's covariances. Callers write into an
    output folder that is completed atomically (:class:`aphi.report.outputs.OutputFolder`)."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    labels = signal_labels(log)
    ts.register(get_types_from_msg(signals_msgdef(labels), SIGNALS_TYPE))
    T: Any = ts.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    Point, Quat, Vec = (T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"],
                        T["geometry_msgs/msg/Vector3"])
    n = len(log)
    t = log.t
    ns = np.round(t * 1e9).astype(np.int64)
    eta, p = log["eta"], log["p"]
    R = rotations_zyx(eta)
    quat = _quaternions(eta)
    q_meas = log["q_meas"]
    quat_m = _quaternions(np.nan_to_num(q_meas[:, 3:6]))
    omega_w = np.einsum("kij,kj->ki", R, log["omega"])
    wrenches = []
    for topic, name, frame, rotate in WRENCH_TOPICS:
        wr = np.array(log[name], dtype=float)
        if rotate:
            wr[:, 3:6] = np.einsum("kij,kj->ki", R, wr[:, 3:6])
        wrenches.append((topic, frame, wr))
    imu = log["imu"]
    has_imu = bool(np.all(np.isfinite(imu)))
    values = _signal_matrix(log)
    Signals = T[SIGNALS_TYPE]
    cov_acc, cov_gyro = np.zeros(9), np.zeros(9)
    if cfg is not None:
        cov_acc[[0, 4, 8]] = cfg.sensing.imu.acc_noise_std_mps2 ** 2
        cov_gyro[[0, 4, 8]] = cfg.sensing.imu.gyro_noise_std_radps ** 2
    cov_none = np.zeros(9)
    cov_none[0] = -1.0
    zero = QosTime(sec=0, nsec=0)
    latched = Qos(history=QosHistory.KEEP_LAST, depth=1, reliability=QosReliability.RELIABLE,
                  durability=QosDurability.TRANSIENT_LOCAL, deadline=zero, lifespan=zero,
                  liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=zero,
                  avoid_ros_namespace_conventions=False)

    writer = Writer(Path(path), version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with writer as bag:
        conns = {topic: bag.add_connection(
                     topic, typ, typestore=ts,
                     offered_qos_profiles=[latched] if topic == "/tf_static" else [])
                 for topic, typ in ROSBAG_TOPICS.items()
                 if topic != "/aphi/imu" or has_imu}

        def put(topic: str, msg: Any, k: int) -> None:
            typ = ROSBAG_TOPICS[topic]
            bag.write(conns[topic], int(ns[k]), ts.serialize_cdr(msg, typ))

        if n:
            t0 = Time(sec=int(ns[0] // 1_000_000_000), nanosec=int(ns[0] % 1_000_000_000))
            put("/tf_static", T[TF](transforms=[
                T["geometry_msgs/msg/TransformStamped"](
                    header=Header(stamp=t0, frame_id=parent), child_frame_id=child,
                    transform=T["geometry_msgs/msg/Transform"](
                        translation=Vec(x=x[0], y=x[1], z=x[2]),
                        rotation=Quat(x=x[3], y=x[4], z=x[5], w=x[6])))
                for parent, child, x in _static_transforms(cfg)]), 0)
        for k in range(n):
            stamp = Time(sec=int(ns[k] // 1_000_000_000), nanosec=int(ns[k] % 1_000_000_000))
            hw = Header(stamp=stamp, frame_id=WORLD)
            pose = T["geometry_msgs/msg/Pose"](
                position=Point(x=p[k, 0], y=p[k, 1], z=p[k, 2]),
                orientation=Quat(x=quat[k, 0], y=quat[k, 1], z=quat[k, 2], w=quat[k, 3]))
            put("/aphi/pose", T[POSE](header=hw, pose=pose), k)
            put("/aphi/pose_estimated", T[POSE](header=hw, pose=T["geometry_msgs/msg/Pose"](
                position=Point(x=q_meas[k, 0], y=q_meas[k, 1], z=q_meas[k, 2]),
                orientation=Quat(x=quat_m[k, 0], y=quat_m[k, 1], z=quat_m[k, 2],
                                 w=quat_m[k, 3]))), k)
            v = log["v"][k]
            put("/aphi/twist", T[TWIST](header=hw, twist=T["geometry_msgs/msg/Twist"](
                linear=Vec(x=v[0], y=v[1], z=v[2]),
                angular=Vec(x=omega_w[k, 0], y=omega_w[k, 1], z=omega_w[k, 2]))), k)
            tf = T["geometry_msgs/msg/TransformStamped"](
                header=hw, child_frame_id=BODY,
                transform=T["geometry_msgs/msg/Transform"](
                    translation=Vec(x=p[k, 0], y=p[k, 1], z=p[k, 2]),
                    rotation=Quat(x=quat[k, 0], y=quat[k, 1], z=quat[k, 2], w=quat[k, 3])))
            put("/tf", T[TF](transforms=[tf]), k)
            for topic, frame, wv in wrenches:
                put(topic, T[WRENCH](
                    header=Header(stamp=stamp, frame_id=frame),
                    wrench=T["geometry_msgs/msg/Wrench"](
                        force=Vec(x=wv[k, 0], y=wv[k, 1], z=wv[k, 2]),
                        torque=Vec(x=wv[k, 3], y=wv[k, 4], z=wv[k, 5]))), k)
            if has_imu:
                put("/aphi/imu", T[IMU](
                    header=Header(stamp=stamp, frame_id=BODY),
                    orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0),
                    orientation_covariance=cov_none,
                    angular_velocity=Vec(x=imu[k, 3], y=imu[k, 4], z=imu[k, 5]),
                    angular_velocity_covariance=cov_gyro,
                    linear_acceleration=Vec(x=imu[k, 0], y=imu[k, 1], z=imu[k, 2]),
                    linear_acceleration_covariance=cov_acc), k)
            put("/aphi/signals", Signals(header=hw, **dict(zip(labels, map(float, values[k]),
                                                              strict=True))), k)
    return Path(path)
