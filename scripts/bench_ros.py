"""Benchmark: read 100,000 ``geometry_msgs/PoseStamped`` messages from an MCAP bag, posekit vs evo, in one run.

The file: a ROS 2 bag folder with MCAP storage (``metadata.yaml`` + one ``.mcap``), written once with rosbags'
``rosbag2.Writer`` (messages from :func:`posekit.io.ros.encode_pose_stamped_cdr`, byte-identical to rosbags'
serializer). Timed on that same folder:

* posekit: :func:`posekit.io.ros.read_bag` of the folder, and of the bare ``.mcap`` file inside it (median of
  ``--repeat`` runs after one warm-up, in this process);
* evo 1.38.1: ``evo.tools.file_interface.read_bag_trajectory`` with a ``rosbags.rosbag2.Reader`` (what
  ``evo_ape bag2`` does), run in a throwaway venv through ``scripts/_evo_driver.py bench-read``, timed inside that
  process (median of ``--repeat`` after one warm-up), so neither side pays the other's start-up.

Without the venv the table says so and how to make it::

    python3 -m venv /tmp/evo_venv && /tmp/evo_venv/bin/pip install evo==1.38.1

``main()`` returns the markdown.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _bench import machine, median_time  # noqa: E402

from posekit import quat as Q  # noqa: E402
from posekit.io import ros  # noqa: E402

EVO_VENV = Path(os.environ.get("POSEKIT_EVO_VENV", "/tmp/evo_venv"))
DRIVER = Path(__file__).resolve().parent / "_evo_driver.py"
HOW = "python3 -m venv /tmp/evo_venv && /tmp/evo_venv/bin/pip install evo==1.38.1"


def make_bag(folder: Path, n: int) -> Path:
    """A ROS 2 MCAP bag folder ``folder/poses`` with ``n`` PoseStamped messages on ``/pose`` at 200 Hz."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    rng = np.random.default_rng(0)
    ns = 1_700_000_000 * 10**9 + np.arange(n, dtype=np.int64) * 5_000_000
    xyz = rng.normal(scale=10, size=(n, 3))
    q = Q.to_xyzw(Q.canonical(Q.random(n, rng)))
    raws = ros.encode_pose_stamped_cdr(ns, xyz, q, "map")
    bag = folder / "poses"
    store = get_typestore(Stores.LATEST)
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/pose", ros.POSE_STAMPED, typestore=store)
        for t, raw in zip(ns.tolist(), raws, strict=True):
            w.write(conn, t, raw)
    return bag


def evo_time(bag: Path, repeat: int) -> tuple[float | None, str]:
    py = EVO_VENV / "bin" / "python"
    if not py.exists():
        return None, f"no evo venv at {EVO_VENV} (make it with `{HOW}`, or point POSEKIT_EVO_VENV at one)"
    out = subprocess.run([str(py), str(DRIVER), "bench-read", str(bag), "/pose", str(repeat)],
                         capture_output=True, text=True)
    if out.returncode != 0:
        return None, f"evo failed: {out.stderr.strip().splitlines()[-1] if out.stderr.strip() else out.returncode}"
    res = json.loads(out.stdout.strip().splitlines()[-1])
    version = subprocess.run([str(py), "-c", "from importlib.metadata import version; print(version('evo'))"],
                             capture_output=True, text=True).stdout.strip()
    return float(res["seconds"]), f"evo {version}, {res['poses']:,} poses"


def main(n: int = 100_000, repeat: int = 3) -> str:
    folder = Path(tempfile.mkdtemp(prefix="posekit_bench_ros_"))
    try:
        bag = make_bag(folder, n)
        (mcap,) = bag.glob("*.mcap")
        size = mcap.stat().st_size
        ros.read_bag(bag)  # imports, typestores and numba kernels outside the timing
        t_dir = median_time(lambda: ros.read_bag(bag), repeat=repeat, warmup=0)
        t_file = median_time(lambda: ros.read_bag(mcap), repeat=repeat, warmup=0)
        assert len(ros.read_bag(mcap)) == n
        t_evo, evo_note = evo_time(bag, repeat)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    rows = [
        f"### ros: read {n:,} PoseStamped messages from an MCAP bag ({size / 1e6:.1f} MB), posekit vs evo "
        f"(median of {repeat})",
        "",
        machine(),
        "",
        "| reader | what | s | evo / this |",
        "| --- | --- | ---: | ---: |",
    ]
    ratio = (lambda t: f"{t_evo / t:.1f}") if t_evo else (lambda t: "—")
    rows.append(f"| posekit `read_bag` | the ROS 2 bag folder | {t_dir:.3f} | {ratio(t_dir)} |")
    rows.append(f"| posekit `read_bag` | the bare `.mcap` file in it | {t_file:.3f} | {ratio(t_file)} |")
    if t_evo is not None:
        rows.append(f"| evo `read_bag_trajectory` | the ROS 2 bag folder ({evo_note}) | {t_evo:.3f} | 1.0 |")
    else:
        rows.append(f"| evo `read_bag_trajectory` | not measured: {evo_note} | — | — |")
    rows += ["", "Both produce float seconds, positions and quaternions for every message; posekit also keeps the "
             "integer-ns stamps and applies its duplicate policy."]
    table = "\n".join(rows) + "\n"
    print(table)
    return table


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    main(args.n, args.repeat)
