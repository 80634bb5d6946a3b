"""Benchmark of the first run after installing (issue 30): each of ``posekit smooth``, ``average``, ``interpolate``
and ``eval`` on a small file, in a fresh process, with an EMPTY numba cache, then again once cached.

Two installs, each with its own empty cache (so the benchmark never wipes the caches others use):

- the checkout, with ``NUMBA_CACHE_DIR`` pointed at a scratch folder (numba's setting; posekit's kernels go there);
- a read-only install: a copy of the package with every write permission bit removed, run with ``PYTHONPATH``
  and no ``NUMBA_CACHE_DIR``, so its kernels go to the user cache folder (``$XDG_CACHE_HOME/posekit/<tag>``,
  pointed at a scratch folder too). Root ignores permission bits, but posekit treats such a folder as read-only.

Per command: the wall time of the first run (every kernel it uses compiled), of the second (every kernel loaded
from the cache), and the number of kernels it compiled (index files written). The inputs are 300-pose noisy
camera paths (a random walk with outliers, as ``bench_batch.py``'s ``make_walk``), TUM files. Target: each first
run at most 5 s. ``main()`` returns the markdown; ``--repeat`` takes the median of several first runs (each with
a fresh empty cache).
"""

from __future__ import annotations

import argparse
import os
import shutil
import stat
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _bench import machine, table  # noqa: E402
from bench_batch import make_walk  # noqa: E402

from posekit.io import write_trajectory  # noqa: E402


def _commands(d: Path) -> dict[str, list[str]]:
    a, b, c = (str(d / f"s{i}.tum") for i in range(3))
    return {
        "smooth": ["smooth", a, "-o", str(d / "out_smooth.tum")],
        "average": ["average", a, b, c, "-o", str(d / "out_average.tum")],
        "interpolate": ["interpolate", a, "--fps", "60", "-o", str(d / "out_interp.tum")],
        "eval": ["eval", a, b],
    }


def _run(args: list[str], env: dict[str, str], cwd: Path) -> float:
    """Wall seconds of ``python -m posekit ARGS -q`` run in ``cwd`` (not the checkout: ``-m`` puts the working
    folder first on the path)."""
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "posekit", *args, "-q"], env=env, cwd=cwd, capture_output=True,
                          text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(f"posekit {' '.join(args)} failed ({done.returncode}): {done.stderr[-2000:]}")
    return wall


def _read_only(root: Path) -> None:
    for p in [root, *root.rglob("*")]:
        p.chmod(p.stat().st_mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))


def _writable_again(root: Path) -> None:
    for p in [root, *root.rglob("*")]:
        p.chmod(p.stat().st_mode | stat.S_IWUSR)


def _count(folder: Path) -> int:
    return sum(1 for _ in folder.rglob("*.nbi")) if folder.exists() else 0


def main(repeat: int = 1) -> str:
    work = Path(tempfile.mkdtemp(prefix="posekit_bench_firstrun_"))
    load_before = os.getloadavg()
    rows = []
    try:
        data = work / "data"
        data.mkdir()
        for i in range(3):
            write_trajectory(data / f"s{i}.tum", make_walk(300, seed=500 + i))
        cmds = _commands(data)
        site = work / "site"
        shutil.copytree(ROOT / "posekit", site / "posekit", ignore=shutil.ignore_patterns("__pycache__"))
        _read_only(site)
        base = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "POSEKIT_CACHE_DIR")}
        installs = {
            "checkout, NUMBA_CACHE_DIR": lambda cache: dict(base, NUMBA_CACHE_DIR=str(cache),
                                                            PYTHONPATH=str(ROOT)),
            "read-only install, user cache folder": lambda cache: dict(base, XDG_CACHE_HOME=str(cache),
                                                                       PYTHONPATH=str(site),
                                                                       PYTHONDONTWRITEBYTECODE="1"),
        }
        for install, make_env in installs.items():
            for name, args in cmds.items():
                firsts, cached, compiled = [], [], 0
                for r in range(repeat):
                    cache = work / f"cache_{len(rows)}_{r}"
                    env = make_env(cache)
                    firsts.append(_run(args, env, data))
                    compiled = _count(cache)
                    cached.append(_run(args, env, data))
                    if install.startswith("read-only"):
                        assert _count(site) == 0, "the read-only install was written to"
                first = statistics.median(firsts)
                rows.append([install, f"`posekit {name}`", f"{first:.2f}", f"{statistics.median(cached):.2f}",
                             str(compiled), "<= 5" + (" ok" if first <= 5.0 else " MISSED")])
    finally:
        _writable_again(work)
        shutil.rmtree(work, ignore_errors=True)
    load_after = os.getloadavg()
    fmt = ", ".join
    return "\n".join([
        f"First run of each command on a small file (300 poses; `average` of three) with an empty numba cache, "
        f"then once cached; fresh processes, median of {repeat}; {machine()}; load average before "
        f"{fmt(f'{x:.2f}' for x in load_before)}, after {fmt(f'{x:.2f}' for x in load_after)}.",
        "",
        table(["install", "command", "first run s", "once cached s", "kernels compiled", "target s"], rows),
    ]) + "\n"


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=1, help="first runs of each command (the median is reported)")
    print(main(ap.parse_args().repeat))
