"""Benchmark of ``posekit regress``'s scene cache: a suite run twice on a fresh cache, time excluding the estimator.

The suite is the issue's example size: ``charuco_default`` and ``charuco_hard``, 30 frames at 400x300 each, run
with the built-in ``posekit:charuco`` estimator (in-process). The first run renders both scenes into an empty
cache; the second (a new :class:`~posekit.regress.SceneCache`, as a new process would) finds them there and only
reads them back. Each run's time without the estimator is the run's wall time minus the estimator's (the
:class:`~posekit.regress.SceneResult` timings); the target is a second run under 10 % of the first. Numba's
renderer kernels are compiled before timing (a tiny render), so the first run is not charged for compilation.
Every figure is the median of ``--repeats`` runs of the pair (default 3), each on its own fresh cache.

Run: ``PYTHONPATH=. python scripts/bench_regress.py [--frames 30] [--size 400x300] [--repeats 3]``
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from _bench import machine, table  # noqa: E402


def _one_pair(frames: int, size: tuple[int, int]) -> dict[str, float]:
    from posekit.regress import SceneCache, run_suite, suite_from_dict

    doc = {"scenes": [{"spec": s, "frames": frames, "size": list(size), "min_estimated": 0.0}
                      for s in ("charuco_default", "charuco_hard")]}
    suite = suite_from_dict(doc)
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for run in ("first", "second"):
            cache = SceneCache(tmp)  # a new object each time: nothing remembered in memory
            t0 = time.perf_counter()
            result = run_suite(suite, "posekit:charuco", cache=cache)
            wall = time.perf_counter() - t0
            est = sum(s.timings["estimate"] for s in result.scenes)
            assert all(s.rendered == (run == "first") for s in result.scenes)
            out[f"{run}_wall"] = wall
            out[f"{run}_estimator"] = est
            out[f"{run}_without"] = wall - est
            out[f"{run}_scene"] = sum(s.timings["scene"] for s in result.scenes)
    return out


def main(argv: list[str] | None = None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--size", default="400x300")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    size = tuple(int(v) for v in args.size.split("x"))
    assert len(size) == 2

    from posekit.regress import SceneCache
    from posekit.synth import load_spec

    with tempfile.TemporaryDirectory() as tmp:  # compile the renderer's kernels outside the timing
        SceneCache(tmp).get(load_spec(ROOT / "synthetic_data" / "charuco_default.json").reduced(size=(64, 48),
                                                                                                 frames=2))
    runs = [_one_pair(args.frames, size) for _ in range(args.repeats)]  # type: ignore[arg-type]
    med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
    ratio = med["second_without"] / med["first_without"]
    rows = [
        ["first (renders)", f"{med['first_wall']:.2f}", f"{med['first_estimator']:.2f}",
         f"{med['first_without']:.3f}", f"{med['first_scene']:.3f}"],
        ["second (cached)", f"{med['second_wall']:.2f}", f"{med['second_estimator']:.2f}",
         f"{med['second_without']:.3f}", f"{med['second_scene']:.3f}"],
    ]
    lines = [
        f"Suite: charuco_default + charuco_hard, {args.frames} frames at {args.size} each, estimator "
        f"posekit:charuco; median of {args.repeats} pairs of runs on fresh caches. Machine: {machine()}.",
        "",
        table(["run", "wall s", "estimator s", "without estimator s", "render / cache check s"], rows),
        "",
        f"Second run without the estimator: **{100 * ratio:.2f} %** of the first (target < 10 %).",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    print(main())
