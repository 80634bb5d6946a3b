"""Benchmark of the batch mode (issues 12 and 30): folders of sequences through ``posekit smooth`` and ``eval``.

Side by side in one run, each a fresh ``python -m posekit`` process (so start-up counts, as it does for a user),
each timed ``--repeat`` times (the median is reported):

- ``posekit smooth DIR -o OUT --jobs 1`` (the reference: one process, sequences one after the other);
- ``--jobs 2`` (two worker processes, one thread each), ``--scheduler local:2`` (a Dask LocalCluster of two
  single-threaded workers started for the run) and the default ``--jobs`` (its execution mode, from ``--json``:
  in this process or on every core, and why);
- the issue's batch shapes: 24 sequences x 5,000 poses and 8 x 50,000 (``--shapes``), and light batches where the
  default must not be slower than ``--jobs 1``: 3 tiny files (50 poses), and ``posekit eval`` of two estimates
  against their references;
- the worker start-up, by start method (fork, forkserver, spawn): the seconds from starting a pool of two workers
  until the later of them began its first task, as :func:`posekit.batch.run` reports it
  (``BatchResult.execution["worker_startup_s"]``), on a function that does nothing.

The sequences come from :func:`make_walk`, a generator of this script (not posekit.synth's, not the
sinusoids of ``bench_smooth.py``): a hand-held camera whose angular velocity and velocity are random walks,
30 Hz stamps with 3 % dropped frames and 1 ms jitter, Student-t (4 dof) noise of 0.5 deg and 4 mm, 2 % outliers
(10-40 deg, 5-50 cm), random quaternion signs; TUM files, smoothed with the default robust spline (strength by
GCV). CPU seconds are the run's process tree's (``RUSAGE_CHILDREN``), which other load on the machine disturbs
less than the wall time. The outputs of ``--jobs 1``, ``--jobs 2``, ``local:2`` and the default are compared
byte for byte.

Targets (2 cores, issue 30): ``--jobs 2`` >= 1.7x and ``local:2`` >= 1.5x faster than ``--jobs 1`` on both
shapes; the default never slower than ``--jobs 1``. The load average is printed with the tables: on a shared
machine the speed-ups are only as good as the machine was quiet. ``main()`` returns the markdown.
"""

from __future__ import annotations

import argparse
import filecmp
import json
import os
import resource
import shutil
import statistics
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
from posekit import batch  # noqa: E402
from posekit.io import write_trajectory  # noqa: E402
from posekit.pose import Pose  # noqa: E402
from posekit.trajectory import Trajectory  # noqa: E402


def make_walk(n: int, seed: int) -> Trajectory:
    """A noisy hand-held camera path of ``n`` poses with outliers (module docstring)."""
    rng = np.random.default_rng(seed)
    dt = rng.choice([1 / 30, 2 / 30], size=n, p=[0.97, 0.03])
    t = np.concatenate([[0.0], np.cumsum(dt[1:])]) + rng.uniform(-1e-3, 1e-3, n)
    t = np.maximum.accumulate(t) + np.arange(n) * 1e-9
    t[0] = 0.0
    w = np.cumsum(rng.normal(0, 0.02, (n, 3)), axis=0)  # angular velocity (rad/s), a bounded random walk
    w = 0.3 * np.tanh(w - np.linspace(0, 1, n)[:, None] * w[-1])
    steps = Q.from_rotvec(w * np.gradient(t)[:, None])
    q = np.empty((n, 4))
    q[0] = Q.from_rotvec(rng.normal(0, 1, 3))
    for i in range(1, n):
        q[i] = Q.multiply(q[i - 1], steps[i])
    v = 0.5 * np.tanh(np.cumsum(rng.normal(0, 0.01, (n, 3)), axis=0))  # velocity (m/s)
    p = np.cumsum(v * np.gradient(t)[:, None], axis=0)
    q = Q.multiply(Q.from_rotvec(rng.standard_t(4, (n, 3)) * np.deg2rad(0.5)), q)
    p = p + rng.standard_t(4, (n, 3)) * 0.004
    k = max(1, n // 50)
    idx = rng.choice(n, k, replace=False)
    ax = rng.normal(size=(k, 3))
    ax /= np.linalg.norm(ax, axis=1, keepdims=True)
    q[idx] = Q.multiply(Q.from_rotvec(ax * np.deg2rad(rng.uniform(10, 40, (k, 1)))), q[idx])
    d = rng.normal(size=(k, 3))
    p[idx] += d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(0.05, 0.5, (k, 1))
    q *= np.where(rng.random(n) < 0.5, -1.0, 1.0)[:, None]
    return Trajectory(t, Pose(q, p))


def _posekit(*args: str) -> tuple[float, float, str]:
    """Run ``python -m posekit ARGS``; (wall seconds, CPU seconds of its process tree, stdout)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "posekit", *args], env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise RuntimeError(f"posekit {' '.join(args)} failed ({done.returncode}): {done.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, done.stdout


def _same_tree(a: Path, b: Path) -> bool:
    fa = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    fb = sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    return fa == fb and all(filecmp.cmp(a / p, b / p, shallow=False) for p in fa)


def _noop(path: str, output: str | None) -> None:
    """A batch function that does nothing: what is left is the workers' start-up."""
    return None


def worker_startup(files: list[str], repeat: int) -> dict[str, float]:
    """Median worker start-up (seconds) of a two-worker pool by start method, as batch.run reports it."""
    out: dict[str, float] = {}
    chosen = batch._start_method
    try:
        for method in ("fork", "forkserver", "spawn"):
            batch._start_method = lambda m=method: m  # type: ignore[misc]
            vals = []
            for _ in range(repeat):
                res = batch.run(_noop, files, jobs=2)
                vals.append(float(res.execution["worker_startup_s"]))
            out[method] = statistics.median(vals)
    finally:
        batch._start_method = chosen  # type: ignore[assignment]
    return out


RUNS = (("--jobs 1", ["--jobs", "1"]), ("--jobs 2", ["--jobs", "2"]), ("--scheduler local:2", ["--scheduler",
        "local:2"]), ("default --jobs", []))


def _timed(args: list[str], out: Path, repeat: int) -> tuple[float, float, dict]:
    walls, cpus, execution = [], [], {}
    for _ in range(repeat):
        shutil.rmtree(out, ignore_errors=True)
        wall, cpu, stdout = _posekit(*args, "-o", str(out), "-q", "--json")
        walls.append(wall)
        cpus.append(cpu)
        execution = json.loads(stdout).get("execution", {})
    return statistics.median(walls), statistics.median(cpus), execution


def _mode(ex: dict) -> str:
    if not ex:
        return ""
    m = ex.get("mode", "")
    if m == "processes":
        return f"{ex.get('workers')} processes ({ex.get('start_method')})"
    return str(m)


def main(shapes: tuple[tuple[int, int], ...] = ((24, 5000), (8, 50000)), repeat: int = 3) -> str:
    work = Path(tempfile.mkdtemp(prefix="posekit_bench_batch_"))
    load_before = os.getloadavg()
    try:
        data: dict[tuple[int, int], Path] = {}
        for m, n in shapes:
            d = work / f"walk_{m}x{n}"
            d.mkdir()
            for i in range(m):
                write_trajectory(d / f"seq{i:03d}.tum", make_walk(n, seed=1000 * m + i))
            data[(m, n)] = d
        tiny = work / "tiny"
        tiny.mkdir()
        for i in range(3):
            write_trajectory(tiny / f"t{i}.tum", make_walk(50, seed=7 + i))
        est, ref = work / "est", work / "ref"
        est.mkdir()
        ref.mkdir()
        for i in range(2):
            truth = make_walk(2000, seed=90 + i)
            write_trajectory(ref / f"s{i}.tum", truth)
            noisy = make_walk(2000, seed=190 + i)
            write_trajectory(est / f"s{i}.tum", Trajectory(truth.timestamps, Pose(noisy.quats, noisy.positions)))
        first = next(iter(data.values()))
        _posekit("smooth", str(sorted(first.iterdir())[0]), "-o", str(work / "warm.tum"), "-q")  # numba's cache
        _posekit("eval", str(est / "s0.tum"), str(ref / "s0.tum"), "-q")

        rows, same_all = [], True
        for (m, n), d in data.items():
            res = {}
            for label, extra in RUNS:
                out = work / f"out_{m}x{n}_{label.replace(' ', '_').replace(':', '').lstrip('-')}"
                res[label] = (*_timed(["smooth", str(d), *extra], out, repeat), out)
            base = res["--jobs 1"][0]
            same = all(_same_tree(res["--jobs 1"][3], r[3]) for r in res.values())
            same_all &= same
            targets = {"--jobs 1": "", "--jobs 2": ">= 1.7x", "--scheduler local:2": ">= 1.5x",
                       "default --jobs": ">= 1.0x"}
            for label, (wall, cpu, ex, _) in res.items():
                rows.append([f"{m} x {n:,}", f"`{label}`", f"{wall:.2f}", f"{cpu:.2f}", f"{base / wall:.2f}x",
                             targets[label], _mode(ex)])
        light = []
        for what, args in (("smooth, 3 files of 50 poses", ["smooth", str(tiny)]),
                           ("eval, 2 estimates of 2,000 poses", ["eval", str(est), "--ref", str(ref)])):
            one = _timed(args + ["--jobs", "1"], work / "light1", repeat) if what.startswith("smooth") else \
                _timed_eval(args + ["--jobs", "1"], repeat)
            dflt = _timed(args, work / "light2", repeat) if what.startswith("smooth") else _timed_eval(args, repeat)
            light.append([what, f"{one[0]:.2f}", f"{dflt[0]:.2f}", f"{one[0] / dflt[0]:.2f}x", ">= 1.0x",
                          _mode(dflt[2]), dflt[2].get("reason", "")])
        startup = worker_startup([str(p) for p in sorted(tiny.iterdir())[:2]], repeat)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    load_after = os.getloadavg()
    fmt = ", ".join
    lines = [
        f"Batches of noisy sequences (`make_walk`) through `posekit smooth` (default robust spline, strength by "
        f"GCV), each run a fresh process, median of {repeat}; {machine()}; load average before "
        f"{fmt(f'{x:.2f}' for x in load_before)}, after {fmt(f'{x:.2f}' for x in load_after)} (other processes "
        "share the cores, so the ratios are only as good as the machine was quiet).",
        "",
        table(["batch", "run", "wall s", "CPU s", "speed-up vs --jobs 1", "target", "execution"], rows),
        "",
        f"Outputs of --jobs 1, --jobs 2, local:2 and the default identical byte for byte: "
        f"{'yes' if same_all else 'NO'}.",
        "",
        table(["light batch", "--jobs 1 s", "default s", "default vs --jobs 1", "target", "execution", "why"],
              light),
        "",
        table(["worker start-up (2 workers, a function doing nothing)", "seconds"],
              [[f"`{k}`", f"{v:.3f}"] for k, v in startup.items()]),
    ]
    return "\n".join(lines).rstrip() + "\n"


def _timed_eval(args: list[str], repeat: int) -> tuple[float, float, dict]:
    walls, cpus, execution = [], [], {}
    for _ in range(repeat):
        wall, cpu, stdout = _posekit(*args, "-q", "--json", "--align", "none")
        walls.append(wall)
        cpus.append(cpu)
        execution = json.loads(stdout).get("execution", {})
    return statistics.median(walls), statistics.median(cpus), execution


def _shape(text: str) -> tuple[int, int]:
    m, _, n = text.lower().partition("x")
    return int(m), int(n)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--shapes", type=_shape, nargs="+", default=[(24, 5000), (8, 50000)],
                    help="batch shapes SEQUENCESxPOSES (default: 24x5000 8x50000)")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each configuration (the median is reported)")
    a = ap.parse_args()
    print(main(tuple(a.shapes), a.repeat))
