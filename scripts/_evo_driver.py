"""The evo side of ``scripts/evo_reference.py`` and ``scripts/bench_ros.py``: run ONLY with the Python of a throwaway
venv that holds evo 1.38.1 (``python3 -m venv /tmp/evo_venv && /tmp/evo_venv/bin/pip install evo==1.38.1``),
never with the project's venv. It does not import posekit (its figures must not depend on posekit), and it imports
none of evo's own dependencies itself (evo brings them into that venv).

Subcommands (each prints one JSON object on stdout):

* ``make-data DATA``: writes, into ``DATA`` (tests/data), variants of the TUM pair ``freiburg1_xyz-groundtruth.txt``
  / ``freiburg1_xyz-rgbdslam.txt`` as other tools write them, with this file's own code (no posekit writer):
  an EuRoC CSV of the ground truth (integer-ns stamps from the TUM text's decimals, the header line, the TUM
  text's numbers reordered ``x y z qw qx qy qz`` untouched); KITTI files of the pairs that evo associates
  (``max_diff`` 0.01 s), 3x4 ``[R | t]`` row-major with every value rounded to float32 and printed as its shortest
  float32 repr (``0.99999994`` diagonals), and a ``times.txt`` (``%e`` seconds from the first stamp, as KITTI's);
  a ROS 1 bag and a ROS 2 MCAP bag folder with the two trajectories as ``geometry_msgs/PoseStamped`` topics
  ``/groundtruth`` and ``/rgbdslam`` (frame ``world``; exact stamps from the TUM text), written with rosbags'
  writers and serializers; and ``tf_example-odom.base_link-perturbed.tum``: the TF chain ``odom -> base_link`` of
  ``tf_example.bag`` (each dynamic ``odom -> base_footprint`` transform composed with the static
  ``base_footprint -> base_link`` by hand with numpy), moved by a constant offset and seeded noise.
* ``reference DATA``: evo's APE (align none and SE(3)) and RPE (delta 1 frame) of every pair, translation (m) and
  rotation angle (deg): rmse, mean, median, std, min, max, sse and the number of pairs; through evo's command line
  (``evo_ape`` / ``evo_rpe`` with ``--save_results``) for the file and bag pairs. For the TF pair evo's bag reader
  needs ``tf2_py`` (a ROS install; not on PyPI), so the chain is extracted as in ``make-data`` and handed to evo's
  own ``main_ape.ape`` / ``main_rpe.rpe`` after ``evo.core.sync.associate_trajectories`` (what its CLI calls).
* ``bench-read BAG TOPIC REPEAT``: evo's ``file_interface.read_bag_trajectory`` on a ROS 2 bag folder, timed inside
  this process (median of REPEAT runs after one warm-up), seconds.
"""

from __future__ import annotations

import io
import json
import subprocess
import sys
import tempfile
import time
from decimal import Decimal
from pathlib import Path

import numpy as np

GT, EST = "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt"
EUROC = "freiburg1_xyz-groundtruth.euroc.csv"
KITTI_GT, KITTI_EST, KITTI_TIMES = ("freiburg1_xyz-groundtruth.kitti.txt", "freiburg1_xyz-rgbdslam.kitti.txt",
                                    "freiburg1_xyz-kitti-times.txt")
BAG1, MCAP = "freiburg1_xyz.bag", "freiburg1_xyz_mcap"
TF_BAG, TF_EST = "tf_example.bag", "tf_example-odom.base_link-perturbed.tum"
TF_SEED = 0


# ---------------------------------------------------------------------------------------------- small helpers
def tum_rows(path: Path) -> list[list[str]]:
    """The data lines of a TUM file as their 8 text tokens."""
    rows = []
    for line in path.read_text().splitlines():
        if line.strip() and not line.lstrip().startswith("#"):
            rows.append(line.split())
    return rows


def ns_of(text: str) -> int:
    """Exact integer nanoseconds of a decimal seconds string."""
    v = Decimal(text) * 10**9
    if v != v.to_integral_value():
        raise ValueError(f"{text} has more than 9 decimals")
    return int(v)


def quat_matrix(q_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrices of unit quaternions ``[w, x, y, z]`` (Hamilton), ``(N, 4)`` -> ``(N, 3, 3)``."""
    q = q_wxyz / np.linalg.norm(q_wxyz, axis=-1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def matrix_quat(R: np.ndarray) -> np.ndarray:
    """``(N, 3, 3)`` rotation matrices -> ``[w, x, y, z]`` (w >= 0), by the largest-component branch (Shepperd)."""
    out = []
    for m in R:
        tr = np.trace(m)
        cands = [1 + tr, 1 + 2 * m[0, 0] - tr, 1 + 2 * m[1, 1] - tr, 1 + 2 * m[2, 2] - tr]
        k = int(np.argmax(cands))
        s = np.sqrt(cands[k]) * 2
        if k == 0:
            q = [s / 4, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
        elif k == 1:
            q = [(m[2, 1] - m[1, 2]) / s, s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
        elif k == 2:
            q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s]
        else:
            q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4]
        q = np.array(q)
        out.append(q if q[0] >= 0 else -q)
    return np.array(out)


def rotvec_matrix(v: np.ndarray) -> np.ndarray:
    """Rodrigues: rotation vectors ``(N, 3)`` -> ``(N, 3, 3)``."""
    th = np.linalg.norm(v, axis=-1)
    k = v / np.where(th > 0, th, 1)[:, None]
    K = np.zeros((len(v), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    s, c = np.sin(th)[:, None, None], np.cos(th)[:, None, None]
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def stamp_text(ns: int) -> str:
    return f"{ns // 10**9}.{ns % 10**9:09d}"


# ---------------------------------------------------------------------------------------------- TF chain
def tf_chain(bag: Path) -> tuple[list[int], np.ndarray, np.ndarray]:
    """``odom -> base_link`` of tf_example.bag: (stamps ns, (N, 3) positions, (N, 4) wxyz), each dynamic transform
    ``odom -> base_footprint`` composed with the static ``base_footprint -> base_link``."""
    from rosbags.rosbag1 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    with Reader(bag) as r:
        for c in r.connections:
            if c.msgtype == "tf2_msgs/msg/TFMessage":
                store.register(get_types_from_msg(c.msgdef.data, c.msgtype))
                break
        dyn, static = [], {}
        for c, _, raw in r.messages():
            for tr in store.deserialize_ros1(raw, c.msgtype).transforms:
                key = (tr.header.frame_id.lstrip("/"), tr.child_frame_id.lstrip("/"))
                row = (tr.header.stamp.sec * 10**9 + tr.header.stamp.nanosec,
                       [tr.transform.translation.x, tr.transform.translation.y, tr.transform.translation.z],
                       [tr.transform.rotation.w, tr.transform.rotation.x, tr.transform.rotation.y,
                        tr.transform.rotation.z])
                if c.topic == "/tf_static":
                    static[key] = row
                elif key == ("odom", "base_footprint"):
                    dyn.append(row)
    _, t2, q2 = static[("base_footprint", "base_link")]
    R2 = quat_matrix(np.array([q2]))[0]
    stamps = [d[0] for d in dyn]
    R1 = quat_matrix(np.array([d[2] for d in dyn]))
    t1 = np.array([d[1] for d in dyn])
    return stamps, t1 + R1 @ np.array(t2), matrix_quat(R1 @ R2)


# ---------------------------------------------------------------------------------------------- make-data
def make_data(data: Path) -> dict:
    gt, est = tum_rows(data / GT), tum_rows(data / EST)
    made = {}
    # EuRoC CSV of the ground truth
    lines = ["#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z []"]
    lines += [",".join([str(ns_of(r[0])), r[1], r[2], r[3], r[7], r[4], r[5], r[6]]) for r in gt]
    (data / EUROC).write_text("\n".join(lines) + "\n")
    made[EUROC] = f"EuRoC CSV of {GT}: integer ns stamps, header line, x y z qw qx qy qz as in the TUM text"
    # KITTI: the pairs evo associates, float32-rounded
    from evo.core import sync
    from evo.tools import file_interface

    ref, es = sync.associate_trajectories(file_interface.read_tum_trajectory_file(data / GT),
                                          file_interface.read_tum_trajectory_file(data / EST), max_diff=0.01)
    for name, traj in ((KITTI_GT, ref), (KITTI_EST, es)):
        R = quat_matrix(traj.orientations_quat_wxyz)
        M = np.concatenate([R, traj.positions_xyz[:, :, None]], axis=2).reshape(-1, 12).astype(np.float32)
        (data / name).write_text("".join(" ".join(str(v) for v in row) + "\n" for row in M))
    t0 = ref.timestamps[0]
    (data / KITTI_TIMES).write_text("".join(f"{t - t0:e}\n" for t in ref.timestamps))
    made[KITTI_GT] = (f"KITTI poses of the {ref.num_poses} {GT} poses that evo associates with {EST} (max_diff "
                      "0.01 s): row-major 3x4 [R | t], float32-rounded, shortest float32 repr")
    made[KITTI_EST] = f"as {KITTI_GT}, the matching {EST} poses (same count, same order)"
    made[KITTI_TIMES] = f"KITTI times.txt of both: seconds from the first associated {GT} stamp, '%e'"
    # bags: ROS 1 and ROS 2 MCAP (folder), PoseStamped /groundtruth and /rgbdslam
    _write_bags(data, {"/groundtruth": gt, "/rgbdslam": est})
    made[BAG1] = f"ROS 1 bag, geometry_msgs/PoseStamped /groundtruth ({GT}) and /rgbdslam ({EST}), frame 'world'"
    made[MCAP] = f"ROS 2 bag folder with MCAP storage (metadata.yaml + {MCAP}.mcap), the same two topics"
    # TF chain, perturbed
    stamps, pos, q = tf_chain(data / TF_BAG)
    rng = np.random.default_rng(TF_SEED)
    n = len(stamps)
    Rn = rotvec_matrix(rng.normal(scale=np.deg2rad(0.5), size=(n, 3))) @ quat_matrix(q)
    pn = pos + np.array([0.05, -0.02, 0.01]) + rng.normal(scale=0.01, size=(n, 3))
    qn = matrix_quat(Rn)
    rows = [f"{stamp_text(s)} {p[0]:.9f} {p[1]:.9f} {p[2]:.9f} {qq[1]:.12f} {qq[2]:.12f} {qq[3]:.12f} {qq[0]:.12f}"
            for s, p, qq in zip(stamps, pn, qn, strict=True)]
    (data / TF_EST).write_text("# timestamp tx ty tz qx qy qz qw\n" + "\n".join(rows) + "\n")
    made[TF_EST] = (f"TUM: the chain odom -> base_link of {TF_BAG} (dynamic odom -> base_footprint composed with the "
                    "static base_footprint -> base_link), centres moved by (0.05, -0.02, 0.01) m plus N(0, 1 cm) "
                    f"noise, rotations by left N(0, 0.5 deg) rotation-vector noise, numpy default_rng({TF_SEED})")
    return made


def _write_bags(data: Path, topics: dict[str, list[list[str]]]) -> None:
    import shutil

    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2
    from rosbags.typesys import Stores, get_typestore

    for ros1 in (True, False):
        store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.LATEST)
        T = store.types
        target = data / (BAG1 if ros1 else MCAP)
        if target.is_dir():
            shutil.rmtree(target)
        elif target.exists():
            target.unlink()
        writer = Writer1(target) if ros1 else Writer2(target, version=9, storage_plugin=StoragePlugin.MCAP)
        with writer as w:
            for topic, rows in topics.items():
                conn = w.add_connection(topic, "geometry_msgs/msg/PoseStamped", typestore=store)
                for seq, r in enumerate(rows):
                    ns = ns_of(r[0])
                    stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
                    hdr = T["std_msgs/msg/Header"]
                    header = hdr(seq=seq, stamp=stamp, frame_id="world") if ros1 else hdr(stamp=stamp,
                                                                                          frame_id="world")
                    v = [float(x) for x in r[1:]]
                    pose = T["geometry_msgs/msg/Pose"](
                        position=T["geometry_msgs/msg/Point"](x=v[0], y=v[1], z=v[2]),
                        orientation=T["geometry_msgs/msg/Quaternion"](x=v[3], y=v[4], z=v[5], w=v[6]))
                    msg = T["geometry_msgs/msg/PoseStamped"](header=header, pose=pose)
                    raw = (store.serialize_ros1 if ros1 else store.serialize_cdr)(msg, "geometry_msgs/msg/PoseStamped")
                    w.write(conn, ns, raw)


# ---------------------------------------------------------------------------------------------- reference
STATS = ("rmse", "mean", "median", "std", "min", "max", "sse")


def _stats(res) -> dict:
    out = {k: float(res.stats[k]) for k in STATS}
    out["pairs"] = int(len(res.np_arrays["error_array"]))
    return out


def _cli(tool: str, args: list[str], extra: list[str]) -> dict:
    from evo.tools import file_interface

    exe = str(Path(sys.executable).parent / tool)
    with tempfile.TemporaryDirectory() as tmp:
        z = Path(tmp) / "res.zip"
        cmd = [exe, *args, *extra, "--save_results", str(z), "--no_warnings", "--silent"]
        subprocess.run(cmd, check=True, capture_output=True, text=True)
        res = file_interface.load_res_file(z)
    out = _stats(res)
    out["command"] = " ".join([tool, *[Path(a).name if "/" in a and Path(a).exists() else a for a in args], *extra])
    return out


def reference(data: Path) -> dict:
    d = str(data)
    pairs = {
        "tum": ({"format": "tum", "ref": GT, "est": EST}, ["tum", f"{d}/{GT}", f"{d}/{EST}"]),
        "euroc_vs_tum": ({"format": "euroc ref, tum est", "ref": EUROC, "est": EST},
                         ["euroc", f"{d}/{EUROC}", f"{d}/{EST}"]),
        "kitti": ({"format": "kitti", "ref": KITTI_GT, "est": KITTI_EST, "times": KITTI_TIMES},
                  ["kitti", f"{d}/{KITTI_GT}", f"{d}/{KITTI_EST}"]),
        "ros1_bag": ({"format": "ROS 1 bag", "ref": BAG1, "ref_topic": "/groundtruth", "est": BAG1,
                      "est_topic": "/rgbdslam"}, ["bag", f"{d}/{BAG1}", "/groundtruth", "/rgbdslam"]),
        "ros2_mcap": ({"format": "ROS 2 bag folder, MCAP storage", "ref": MCAP, "ref_topic": "/groundtruth",
                       "est": MCAP, "est_topic": "/rgbdslam"}, ["bag2", f"{d}/{MCAP}", "/groundtruth", "/rgbdslam"]),
    }
    out: dict = {}
    for key, (meta, args) in pairs.items():
        entry = dict(meta)
        entry["ape"] = {
            align: {rel_name: _cli("evo_ape", args, ["-r", rel, *flags])
                    for rel_name, rel in (("trans", "trans_part"), ("rot_deg", "angle_deg"))}
            for align, flags in (("none", []), ("se3", ["-a"]))
        }
        entry["rpe"] = {rel_name: _cli("evo_rpe", args, ["-r", rel, "--delta", "1", "--delta_unit", "f"])
                        for rel_name, rel in (("trans", "trans_part"), ("rot_deg", "angle_deg"))}
        out[key] = entry
    out["tf_ros1_chain_vs_perturbed"] = _tf_reference(data)
    return out


def _tf_reference(data: Path) -> dict:
    from evo import main_ape, main_rpe
    from evo.core import metrics, sync
    from evo.core.trajectory import PoseTrajectory3D
    from evo.tools import file_interface

    stamps, pos, q = tf_chain(data / TF_BAG)
    times = np.array([s // 10**9 + (s % 10**9) * 1e-9 for s in stamps])  # as evo: sec + nanosec * 1e-9
    entry: dict = {"format": "ROS 1 bag TF chain ref, TUM est", "ref": TF_BAG, "ref_topic": "/tf:odom.base_link",
                   "est": TF_EST,
                   "note": "evo's TF reader needs tf2_py (ROS); the chain is composed by scripts/_evo_driver.py "
                           "(dynamic odom->base_footprint at its stamps, composed with the static "
                           "base_footprint->base_link), then evo's main_ape.ape / main_rpe.rpe after "
                           "sync.associate_trajectories(max_diff=0.01)"}

    def pair():
        ref = PoseTrajectory3D(pos.copy(), q.copy(), times.copy())
        est = file_interface.read_tum_trajectory_file(data / TF_EST)
        return sync.associate_trajectories(ref, est, max_diff=0.01)

    rels = (("trans", metrics.PoseRelation.translation_part), ("rot_deg", metrics.PoseRelation.rotation_angle_deg))
    entry["ape"] = {}
    for align in ("none", "se3"):
        entry["ape"][align] = {}
        for name, rel in rels:
            r, e = pair()
            entry["ape"][align][name] = _stats(main_ape.ape(r, e, rel, align=align == "se3"))
    entry["rpe"] = {}
    for name, rel in rels:
        r, e = pair()
        entry["rpe"][name] = _stats(main_rpe.rpe(r, e, rel, delta=1, delta_unit=metrics.Unit.frames))
    return entry


# ---------------------------------------------------------------------------------------------- bench
def bench_read(bag: str, topic: str, repeat: int) -> dict:
    from evo.tools import file_interface
    from rosbags.rosbag2 import Reader

    def once():
        with Reader(Path(bag)) as reader:
            return file_interface.read_bag_trajectory(reader, topic)

    traj = once()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        once()
        times.append(time.perf_counter() - t0)
    times.sort()
    return {"seconds": times[len(times) // 2], "poses": int(traj.num_poses), "repeat": repeat}


def main() -> None:
    cmd = sys.argv[1]
    if cmd == "make-data":
        out = make_data(Path(sys.argv[2]))
    elif cmd == "reference":
        out = reference(Path(sys.argv[2]))
    elif cmd == "bench-read":
        out = bench_read(sys.argv[2], sys.argv[3], int(sys.argv[4]))
    else:
        raise SystemExit(f"unknown subcommand {cmd!r}")
    buf = io.StringIO()
    json.dump(out, buf)
    print(buf.getvalue())


if __name__ == "__main__":
    main()
