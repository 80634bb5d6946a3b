"""A ROS 2 MCAP bag with a robot's TF tree of 40 frames, written with rosbags' own writer and serializer.

Shared by tests/test_issue28_info.py and scripts/bench_info.py (which puts this folder on ``sys.path``).

The tree (``/tf`` dynamic, ``/tf_static`` static), over ``seconds`` of time from ``EPOCH``::

    map -> odom                      dynamic, 10 Hz (the robot's drift)
    odom -> base_link                dynamic, 50 Hz (a circle of radius 5 m, one turn per 20 s)
    base_link -> wheel_{fl,fr,rl,rr} dynamic, 50 Hz, the four in one TFMessage
    base_link -> arm_base            static
    arm_base -> arm_link1 -> ... -> arm_link6   dynamic, 25 Hz, the six in one TFMessage
    arm_link6 -> gripper             static
    base_link -> base_footprint, imu_link, gps_link -> antenna, lidar_mount -> lidar,
                 camera_rig -> cam_{left,right,rgb,depth} -> cam_*_optical, radar_{front,rear},
                 ultrasonic_1..8     static

and a ``geometry_msgs/msg/PoseStamped`` topic ``/ground_truth`` in ``map`` at 50 Hz.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

EPOCH_NS = 1_714_741_164 * 10**9
TF = "tf2_msgs/msg/TFMessage"
POSE = "geometry_msgs/msg/PoseStamped"
WHEELS = ("wheel_fl", "wheel_fr", "wheel_rl", "wheel_rr")
ARM = tuple(f"arm_link{k}" for k in range(1, 7))
CAMS = ("cam_left", "cam_right", "cam_rgb", "cam_depth")


def static_links() -> list[tuple[str, str]]:
    """The (parent, child) pairs of ``/tf_static``."""
    links = [("base_link", "arm_base"), ("arm_link6", "gripper"), ("base_link", "base_footprint"),
             ("base_link", "imu_link"), ("base_link", "gps_link"), ("gps_link", "antenna"),
             ("base_link", "lidar_mount"), ("lidar_mount", "lidar"), ("base_link", "camera_rig"),
             ("base_link", "radar_front"), ("base_link", "radar_rear")]
    links += [("camera_rig", c) for c in CAMS] + [(c, c + "_optical") for c in CAMS]
    links += [("base_link", f"ultrasonic_{k}") for k in range(1, 9)]
    return links


def dynamic_links() -> list[tuple[str, str, float]]:
    """The (parent, child, rate Hz) of ``/tf``."""
    out = [("map", "odom", 10.0), ("odom", "base_link", 50.0)]
    out += [("base_link", w, 50.0) for w in WHEELS]
    out += [(a, b, 25.0) for a, b in zip(("arm_base",) + ARM[:-1], ARM, strict=True)]
    return out


def _q_axis(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """``(N, 4)`` ROS ``x, y, z, w`` quaternions of ``angle`` (N,) rad about the unit ``axis`` (3,)."""
    h = 0.5 * np.asarray(angle, dtype=np.float64)
    return np.column_stack([np.outer(np.sin(h), axis), np.cos(h)])


def make_tf_bag(path: Path, seconds: float = 10.0) -> Path:
    """Write the bag (module docstring) as a ROS 2 bag folder ``path`` with MCAP storage; returns ``path``."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.LATEST)
    T = store.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    V3, Qt = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    Tr, TS, TFM = T["geometry_msgs/msg/Transform"], T["geometry_msgs/msg/TransformStamped"], T[TF]
    Pt, Pose, PS = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Pose"], T[POSE]

    def header(ns: int, frame: str):
        return Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=frame)

    def ts(ns: int, parent: str, child: str, xyz, q):
        return TS(header=header(ns, parent), child_frame_id=child,
                  transform=Tr(translation=V3(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
                               rotation=Qt(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))))

    z, y = np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])
    records: list[tuple[int, str, bytes]] = []

    def stamps(rate: float) -> np.ndarray:
        return EPOCH_NS + (np.arange(int(seconds * rate)) * (10**9 / rate)).astype(np.int64)

    # map -> odom: a slow drift
    ns = stamps(10.0)
    s = (ns - EPOCH_NS) / 1e9
    q = _q_axis(z, 0.002 * s)
    for i, t in enumerate(ns.tolist()):
        records.append((t, "/tf", store.serialize_cdr(TFM(transforms=[ts(t, "map", "odom", [0.01 * s[i], 0, 0], q[i])]),
                                                      TF)))
    # odom -> base_link (a circle) and the wheels, 50 Hz
    ns = stamps(50.0)
    s = (ns - EPOCH_NS) / 1e9
    phi = 2 * np.pi * s / 20.0
    q_base = _q_axis(z, phi + np.pi / 2)
    q_wheel = _q_axis(y, 3.0 * s)
    wheel_xyz = {"wheel_fl": (0.3, 0.25, 0), "wheel_fr": (0.3, -0.25, 0), "wheel_rl": (-0.3, 0.25, 0),
                 "wheel_rr": (-0.3, -0.25, 0)}
    gt = []
    for i, t in enumerate(ns.tolist()):
        xyz = (5 * np.cos(phi[i]), 5 * np.sin(phi[i]), 0.0)
        records.append((t, "/tf", store.serialize_cdr(TFM(transforms=[ts(t, "odom", "base_link", xyz, q_base[i])]),
                                                      TF)))
        records.append((t + 1000, "/tf", store.serialize_cdr(
            TFM(transforms=[ts(t, "base_link", w, wheel_xyz[w], q_wheel[i]) for w in WHEELS]), TF)))
        qq = q_base[i]
        gt.append((t + 2000, "/ground_truth", store.serialize_cdr(PS(
            header=header(t, "map"), pose=Pose(position=Pt(x=xyz[0], y=xyz[1], z=0.0),
                                               orientation=Qt(x=qq[0], y=qq[1], z=qq[2], w=qq[3]))), POSE)))
    records += gt
    # the arm, 25 Hz
    ns = stamps(25.0)
    s = (ns - EPOCH_NS) / 1e9
    for i, t in enumerate(ns.tolist()):
        parents = ("arm_base",) + ARM[:-1]
        trs = [ts(t, p, c, (0, 0, 0.2), _q_axis(z, [0.3 * np.sin(s[i] + k)])[0])
               for k, (p, c) in enumerate(zip(parents, ARM, strict=True))]
        records.append((t + 3000, "/tf", store.serialize_cdr(TFM(transforms=trs), TF)))
    # the static links: one message holding them all, at the start
    rng = np.random.default_rng(28)
    static = [ts(EPOCH_NS, p, c, rng.normal(scale=0.3, size=3), _q_axis(z, [rng.uniform(-np.pi, np.pi)])[0])
              for p, c in static_links()]
    records.append((EPOCH_NS, "/tf_static", store.serialize_cdr(TFM(transforms=static), TF)))
    records.sort(key=lambda r: r[0])
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {"/tf_static": w.add_connection("/tf_static", TF, typestore=store),
                 "/tf": w.add_connection("/tf", TF, typestore=store),
                 "/ground_truth": w.add_connection("/ground_truth", POSE, typestore=store)}
        for t, topic, raw in records:
            w.write(conns[topic], t, raw)
    return path
