"""Benchmark of the batch mode (issue 12): a folder of sequences through ``posekit smooth``.

Side by side in one run, each a fresh ``python -m posekit`` process (so start-up counts, as it does for a user):

- the reference: the sequential shell loop, one ``posekit smooth FILE -o OUT`` process per file (timed on
  ``--shell-sample`` files and scaled to all of them when that is fewer: its cost per file is constant);
- ``posekit smooth DIR -o OUT --jobs 1`` (one process, sequences one after the other);
- ``--jobs 2`` (two worker processes, one thread each) and ``--scheduler local:2`` (a Dask LocalCluster of
  two single-threaded workers started for the run);
- the per-sequence overhead: ``--tiny`` sequences of 10 poses with ``--jobs 2`` (``--strength 0.3``: the
  batch's cost, not the strength selection's), as the wall time per sequence
  (start-up included) and as the marginal cost (the time of 2 x tiny sequences minus that of tiny, per extra
  sequence).

The sequences are noisy camera paths (as ``bench_smooth.py``: sums of sinusoids, 30 Hz jittered stamps, 1 deg
rotation and 5 mm position noise, 1 % outliers, random quaternion signs), TUM files, smoothed with the default
robust spline (strength by GCV). CPU seconds are the run's process tree's (``RUSAGE_CHILDREN``), which other
load on the machine disturbs less than the wall time. The outputs of ``--jobs 1``, ``--jobs 2`` and
``local:2`` are compared byte for byte.

Targets (2 cores): ``--jobs 2`` >= 1.7x and ``local:2`` >= 1.5x faster than ``--jobs 1``; overhead < 50 ms per
sequence with ``--jobs``. Defaults are the issue's sizes (200 sequences of 5,000 poses: several minutes);
``python scripts/bench_batch.py --sequences 40`` is a quicker run. ``main()`` returns the markdown.
"""

from __future__ import annotations

import argparse
import filecmp
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _bench import machine, table  # noqa: E402

import posekit.quat as Q  # noqa: E402
from posekit.io import write_trajectory  # noqa: E402
from posekit.pose import Pose  # noqa: E402
from posekit.trajectory import Trajectory  # noqa: E402


def make_noisy(n: int, seed: int) -> Trajectory:
    """A noisy camera path of ``n`` poses (module docstring)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 30.0 + rng.uniform(-0.2, 0.2, n) / 30.0
    t[0] = 0.0
    t = np.maximum.accumulate(t) + np.arange(n) * 1e-9
    f, a, ph = rng.uniform(0.005, 0.1, (3, 3)), rng.uniform(0.1, 0.4, (3, 3)), rng.uniform(0, 2 * np.pi, (3, 3))
    rv = np.sum(a * np.sin(2 * np.pi * f * t[:, None, None] + ph), axis=1)
    pos = np.sum(rng.uniform(0.05, 0.3, (3, 3)) * np.sin(2 * np.pi * f * t[:, None, None] + ph), axis=1)
    q = Q.multiply(Q.from_rotvec(rng.normal(0, np.deg2rad(1.0) / np.sqrt(3), (n, 3))), Q.from_rotvec(rv))
    k = max(1, n // 100)
    idx = rng.choice(n, k, replace=False)
    ax = rng.normal(size=(k, 3))
    q[idx] = Q.multiply(Q.from_rotvec(ax / np.linalg.norm(ax, axis=1, keepdims=True) * np.deg2rad(15)), q[idx])
    q *= np.where(rng.random(n) < 0.5, -1.0, 1.0)[:, None]
    return Trajectory(t, Pose(q, pos + rng.normal(0, 0.005 / np.sqrt(3), (n, 3))))


def _posekit(*args: str) -> tuple[float, float]:
    """Run ``python -m posekit ARGS``; (wall seconds, CPU seconds of its process tree)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "posekit", *args], env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise RuntimeError(f"posekit {' '.join(args)} failed ({done.returncode}): {done.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def _same_tree(a: Path, b: Path) -> bool:
    fa = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    fb = sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    return fa == fb and all(filecmp.cmp(a / p, b / p, shallow=False) for p in fa)


def main(sequences: int = 200, poses: int = 5000, shell_sample: int = 20, tiny: int = 200) -> str:
    work = Path(tempfile.mkdtemp(prefix="posekit_bench_batch_"))
    try:
        data, small = work / "data", work / "tiny"
        data.mkdir()
        small.mkdir()
        for i in range(sequences):
            write_trajectory(data / f"seq{i:04d}.tum", make_noisy(poses, seed=i))
        for i in range(2 * tiny):
            write_trajectory(small / f"t{i:04d}.tum", make_noisy(10, seed=10_000 + i))
        half = work / "tiny_half"
        half.mkdir()
        for p in sorted(small.iterdir())[:tiny]:
            shutil.copy(p, half / p.name)
        _posekit("smooth", str(data / "seq0000.tum"), "-o", str(work / "warm.tum"), "-q")  # numba's disk cache

        files = sorted(data.iterdir())[: max(1, min(shell_sample, sequences))]
        (work / "loop").mkdir()
        shell_wall = shell_cpu = 0.0
        for f in files:
            w, c = _posekit("smooth", str(f), "-o", str(work / "loop" / f.name), "-q")
            shell_wall += w
            shell_cpu += c
        scale = sequences / len(files)
        runs = {}
        for label, extra in (("--jobs 1", ["--jobs", "1"]), ("--jobs 2", ["--jobs", "2"]),
                             ("--scheduler local:2", ["--scheduler", "local:2"])):
            out = work / label.replace(" ", "_").replace(":", "").lstrip("-")
            runs[label] = (*_posekit("smooth", str(data), "-o", str(out), "-q", *extra), out)
        same = all(_same_tree(runs["--jobs 1"][2], r[2]) for r in runs.values())
        loop_same = all(filecmp.cmp(work / "loop" / f.name, runs["--jobs 1"][2] / f.name, shallow=False)
                        for f in files)
        # a fixed strength: the overhead of the batch, not the strength selection on 10 poses
        tiny_args = ("-q", "--jobs", "2", "--strength", "0.3")
        t_half, _ = _posekit("smooth", str(half), "-o", str(work / "tiny_out1"), *tiny_args)
        t_full, _ = _posekit("smooth", str(small), "-o", str(work / "tiny_out2"), *tiny_args)
    finally:
        shutil.rmtree(work, ignore_errors=True)

    base = runs["--jobs 1"][0]
    shell_total = shell_wall * scale
    rows = [[
        "shell loop (one process per file)" + (f", {len(files)} files timed, x{scale:.3g}" if scale != 1 else ""),
        f"{shell_total:.1f}", f"{shell_cpu * scale:.1f}", f"{1000 * shell_total / sequences:.0f}",
        f"{base / shell_total:.2f}x", "1.00x", "reference",
    ]]
    targets = {"--jobs 1": "", "--jobs 2": ">= 1.7x", "--scheduler local:2": ">= 1.5x"}
    for label, (wall, cpu, _) in runs.items():
        rows.append([f"`posekit smooth DIR {label}`", f"{wall:.1f}", f"{cpu:.1f}", f"{1000 * wall / sequences:.0f}",
                     f"{base / wall:.2f}x", f"{shell_total / wall:.2f}x", targets[label]])
    per_seq = 1000 * t_full / (2 * tiny)
    marginal = 1000 * (t_full - t_half) / tiny
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    lines = [
        f"{sequences} sequences of {poses:,} poses (TUM files) through `posekit smooth` (default robust spline, "
        f"strength by GCV); {machine()}; load average at the end {load} (other processes share the cores, so the "
        "ratios are only as good as the machine was quiet).",
        "",
        table(["run", "wall s", "CPU s", "ms / sequence", "speed-up vs --jobs 1", "vs shell loop", "target"], rows),
        "",
        f"Outputs of --jobs 1, --jobs 2 and local:2 identical byte for byte: {'yes' if same else 'NO'}; "
        f"the shell loop's outputs are the same bytes: {'yes' if loop_same else 'NO'}.",
        "",
        table(["per-sequence overhead, 10-pose sequences, --jobs 2", "ms", "target"], [
            [f"wall time / sequence ({2 * tiny} sequences, start-up included)", f"{per_seq:.1f}", "< 50"],
            [f"marginal ({tiny} more sequences)", f"{marginal:.1f}", "< 50"],
        ]),
    ]
    return "\n".join(lines).rstrip() + "\n"


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sequences", type=int, default=200)
    ap.add_argument("--poses", type=int, default=5000)
    ap.add_argument("--shell-sample", type=int, default=20, help="files the shell loop is timed on")
    ap.add_argument("--tiny", type=int, default=200, help="10-pose sequences of the overhead runs (x2)")
    a = ap.parse_args()
    print(main(a.sequences, a.poses, a.shell_sample, a.tiny))
