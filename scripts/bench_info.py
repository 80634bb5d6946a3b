"""Benchmark: ``posekit info BAG`` (one pass) against reading one topic of the same bag, in one run.

The bag: tests/tf_bag_maker.py's robot, a ROS 2 MCAP bag folder (rosbags' writer) with a TF tree of 40 frames
(12 dynamic links at 10-50 Hz, 27 static ones: 156 chains ``/tf:ANCESTOR.DESCENDANT``) and one PoseStamped topic,
``--seconds`` long (10 s: a 0.5 MB ``.mcap``). Timed in this process, medians of ``--repeat`` runs after a
warm-up, the runs of the three interleaved so that a busy machine slows them alike:

* ``posekit.io.info.describe(bag)``: what ``posekit info BAG`` computes (every topic's and chain's figures, the
  tree);
* ``posekit.io.ros.read_bag(bag, "/tf:map.cam_left_optical")``: one TF chain (which must read every TF message);
* ``read_bag(bag, "/ground_truth")``: the one PoseStamped topic.

With ``--old`` also the way ``posekit info`` worked before issue 28 (one ``describe(bag, topic=T)`` per topic, each
reading the bag again), once. ``main()`` returns the markdown.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _bench import machine  # noqa: E402
from tf_bag_maker import make_tf_bag  # noqa: E402

from posekit.io import ros  # noqa: E402
from posekit.io.info import describe  # noqa: E402

CHAIN = "/tf:map.cam_left_optical"


def _old_info(bag: Path) -> None:
    for t in ros.list_pose_topics(bag):
        describe(bag, topic=t.name)


def main(seconds: float = 10.0, repeat: int = 9, old: bool = False) -> str:
    folder = Path(tempfile.mkdtemp(prefix="posekit_bench_info_"))
    try:
        bag = make_tf_bag(folder / "robot", seconds=seconds)
        (mcap,) = bag.glob("*.mcap")
        size = mcap.stat().st_size
        runs = {"info": lambda: describe(bag), "chain": lambda: ros.read_bag(bag, CHAIN),
                "topic": lambda: ros.read_bag(bag, "/ground_truth")}
        for fn in runs.values():  # imports and typestores outside the timing
            fn()
        times: dict[str, list[float]] = {k: [] for k in runs}
        for _ in range(repeat):
            for key, fn in runs.items():
                t0 = time.perf_counter()
                fn()
                times[key].append(time.perf_counter() - t0)
        med = {k: sorted(v)[len(v) // 2] for k, v in times.items()}
        t_old = None
        if old:
            t0 = time.perf_counter()
            _old_info(bag)
            t_old = time.perf_counter() - t0
        info = describe(bag)
        n_topics = len(info.topics)
        n_frames = len(info.tf_trees[0]["frames"]) if info.tf_trees else 0
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    rows = [
        f"### info: `posekit info` on a ROS 2 MCAP bag ({size / 1e6:.2f} MB, TF tree of {n_frames} frames, "
        f"{n_topics} topics and chains) against reading one topic (median of {repeat}, interleaved)",
        "",
        machine(),
        "",
        "| what | s | / one TF chain |",
        "| --- | ---: | ---: |",
        f"| `describe(bag)` (`posekit info BAG`: every topic and chain, the tree) | {med['info']:.4f} | "
        f"{med['info'] / med['chain']:.2f} |",
        f"| `read_bag(bag, \"{CHAIN}\")` (one TF chain) | {med['chain']:.4f} | 1.00 |",
        f"| `read_bag(bag, \"/ground_truth\")` (one PoseStamped topic) | {med['topic']:.4f} | "
        f"{med['topic'] / med['chain']:.2f} |",
    ]
    if t_old is not None:
        rows.append(f"| before issue 28: one `describe(bag, topic=T)` per topic (once) | {t_old:.3f} | "
                    f"{t_old / med['chain']:.1f} |")
    rows += ["", "A TF chain needs every `/tf` and `/tf_static` message deserialized (rosbags), which is most of "
             "either time; `info` does that once and then computes the chains from the tree in memory."]
    table = "\n".join(rows) + "\n"
    print(table)
    return table


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=9)
    ap.add_argument("--old", action="store_true", help="also time the per-topic way (slow: ~20 s)")
    args = ap.parse_args()
    main(args.seconds, args.repeat, args.old)
