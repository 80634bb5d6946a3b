"""Issue 30: batch start-up. The default --jobs stays in this process for a small batch and says why in --json;
workers are forked from this process where that is safe (else forkserver, else spawn), with the same bytes out
whatever the start method; the worker start-up is measured and reported. No timed asserts (scripts/bench_batch.py
measures the speed)."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from posekit import batch
from posekit.cli import main
from posekit.io import write_trajectory
from posekit.pose import Pose
from posekit.quat import from_rotvec
from posekit.trajectory import Trajectory


def make_traj(n: int, seed: int) -> Trajectory:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 30.0
    q = from_rotvec(np.cumsum(rng.normal(0, 0.02, (n, 3)), axis=0))
    return Trajectory(t, Pose(q, np.cumsum(rng.normal(0, 0.01, (n, 3)), axis=0)))


def run_main(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        main(argv)
        code = 0
    except SystemExit as exc:
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def tiny(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.chdir(tmp_path)
    Path("runs").mkdir()
    for i in range(3):
        write_trajectory(f"runs/s{i}.tum", make_traj(40, 30 + i))
    return tmp_path / "runs"


def _tasks(folder: Path) -> list[batch.Task]:
    return batch.plan("smooth", [str(folder)], str(folder.parent / "out"))


def test_the_default_jobs_stays_in_this_process_for_a_small_batch(tiny: Path, monkeypatch) -> None:
    tasks = _tasks(tiny)
    monkeypatch.setattr(batch, "default_jobs", lambda: 2)
    n, reason, work = batch.choose_workers("smooth", tasks, None)
    assert n == 1 and reason.startswith("a small batch") and work is not None and 0 < work < 0.1
    assert batch.choose_workers("smooth", tasks[:1], None)[:2] == (1, "one sequence")
    assert batch.choose_workers("smooth", tasks, 1)[:2] == (1, "jobs=1")
    assert batch.choose_workers("smooth", tasks, 2)[:2] == (2, "jobs=2")
    assert batch.choose_workers("smooth", tasks, 8)[0] == 3  # never more processes than sequences
    assert batch.choose_workers(_noop, tasks, None)[0] == 2  # a function's work is not estimated
    # much work: every core
    monkeypatch.setattr(batch, "estimate_work", lambda command, tasks: 30.0)
    n, reason, work = batch.choose_workers("smooth", tasks, None)
    assert (n, work) == (2, 30.0) and "every core" in reason
    monkeypatch.setattr(batch, "default_jobs", lambda: 1)
    assert batch.choose_workers("smooth", tasks, None)[:2] == (1, "one core")


def test_the_work_estimate_grows_with_the_inputs(tmp_path: Path) -> None:
    write_trajectory(tmp_path / "a.tum", make_traj(100, 1))
    write_trajectory(tmp_path / "b.tum", make_traj(1000, 2))
    small = batch.estimate_work("smooth", [batch.Task("a", str(tmp_path / "a.tum"))])
    large = batch.estimate_work("smooth", [batch.Task("b", str(tmp_path / "b.tum"))])
    assert 0 < small < large
    assert batch.estimate_work("eval", [batch.Task("b", str(tmp_path / "b.tum"))]) < large  # eval is lighter
    assert batch.estimate_work("smooth", [batch.Task("x", str(tmp_path / "missing.tum"))]) > 0  # no size: no error


def test_cli_json_says_how_the_run_went_and_the_summary_does_not(tiny: Path, capsys) -> None:
    code, out, err = run_main(["smooth", "runs", "-o", "o_default", "--json", "-q", "--summary", "s.json"], capsys)
    assert code == 0, err
    ex = json.loads(out)["execution"]
    assert ex["mode"] == "in-process" and ex["workers"] == 1 and ex["start_method"] is None
    assert ex["reason"].startswith("a small batch") and ex["estimated_work_s"] > 0
    assert "execution" not in json.loads(Path("s.json").read_text())  # the summary does not depend on it
    code, out, err = run_main(["smooth", "runs", "-o", "o_j2", "--json", "-q", "--jobs", "2"], capsys)
    assert code == 0, err
    ex = json.loads(out)["execution"]
    assert ex["mode"] == "processes" and ex["workers"] == 2 and ex["reason"] == "jobs=2"
    assert ex["start_method"] in ("fork", "forkserver", "spawn") and ex["worker_startup_s"] > 0
    code, out, err = run_main(["smooth", "runs", "-o", "o_j1", "--json", "-q", "--jobs", "1"], capsys)
    assert json.loads(out)["execution"]["reason"] == "jobs=1"
    for name in ("s0.tum", "s1.tum", "s2.tum"):
        assert Path("o_default", name).read_bytes() == Path("o_j1", name).read_bytes() == \
            Path("o_j2", name).read_bytes()


def test_cli_json_on_dask(tiny: Path, capsys) -> None:
    code, out, err = run_main(["smooth", "runs", "-o", "o_dask", "--json", "-q", "--scheduler", "local:1"], capsys)
    assert code == 0, err
    ex = json.loads(out)["execution"]
    assert ex["mode"] == "dask" and ex["workers"] == 1 and ex["worker_startup_s"] is None
    run_main(["smooth", "runs", "-o", "o_j1", "-q", "--jobs", "1"], capsys)
    assert Path("o_dask", "s1.tum").read_bytes() == Path("o_j1", "s1.tum").read_bytes()


def _noop(path: str, output: str | None) -> dict:
    return {"pid_is_int": True}


@pytest.mark.parametrize("method", ["fork", "forkserver", "spawn"])
def test_every_start_method_gives_the_same_bytes(tiny: Path, monkeypatch, method: str) -> None:
    if method not in __import__("multiprocessing").get_all_start_methods():
        pytest.fail(f"{method} is not available on this platform")  # this suite runs on Linux
    one = batch.run("smooth", [str(tiny)], jobs=1, output="one")
    monkeypatch.setattr(batch, "_start_method", lambda: method)
    two = batch.run("smooth", [str(tiny)], jobs=2, output=method)
    assert two.execution["start_method"] == method and two.execution["mode"] == "processes"
    assert two.execution["worker_startup_s"] > 0
    assert not two.failed, [s.error for s in two.failed]
    for s in one.sequences:
        assert Path(method, s.name).read_bytes() == Path(s.output).read_bytes()
    assert [s.figures for s in two.sequences] == [s.figures for s in one.sequences]


def test_fork_only_where_it_is_safe() -> None:
    """In a fresh process on Linux with only its main thread: fork; with another thread running: not fork."""
    code = ("import threading, sys; from posekit import batch; a = batch._start_method(); "
            "e = threading.Event(); t = threading.Thread(target=e.wait); t.start(); b = batch._start_method(); "
            "e.set(); t.join(); print(a, b)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    a, b = done.stdout.split()
    assert a == ("fork" if sys.platform.startswith("linux") else a) and b != "fork"
    # in this process: a thread running rules fork out
    e = threading.Event()
    t = threading.Thread(target=e.wait)
    t.start()
    try:
        assert batch._start_method() != "fork"
    finally:
        e.set()
        t.join()


WORKER_COMPILES = '''
import os, sys
os.environ["NUMBA_NUM_THREADS"] = "2"  # numba loaded here, before the batch sets one thread for its workers
import numba
del os.environ["NUMBA_NUM_THREADS"]
from posekit import batch

def compile_here(path, output):
    f = numba.njit(lambda x: x + 1)  # compiling in the worker re-reads numba's settings
    return {"y": f(1), "threads": numba.get_num_threads()}

if __name__ == "__main__":
    res = batch.run(compile_here, sys.argv[1:], jobs=2)
    print(res.execution["start_method"], [s.error or s.figures for s in res.sequences])
'''


def test_a_forked_worker_compiles_after_its_parent_loaded_numba(tiny: Path) -> None:
    """A worker forked from a process whose numba was configured for more threads still compiles (numba would
    refuse a thread count that changed under it), with one thread."""
    Path("worker_compiles.py").write_text(WORKER_COMPILES)
    done = subprocess.run([sys.executable, "worker_compiles.py", "runs/s0.tum", "runs/s1.tum"], capture_output=True,
                          text=True, timeout=180)
    assert done.returncode == 0, done.stderr[-2000:]
    method, _, rest = done.stdout.strip().partition(" ")
    assert method == ("fork" if sys.platform.startswith("linux") else method)
    assert rest == str([{"y": 2, "threads": 1}] * 2), rest


def test_a_process_with_opencv_threads_does_not_fork_and_forced_forks_finish(tiny: Path, monkeypatch) -> None:
    """OpenCV starts a thread pool: a process that loaded it starts its workers from a forkserver, and a worker
    forked anyway (as the start-method test forces) leaves OpenCV's pool alone instead of waiting on it."""
    import cv2

    cv2.setNumThreads(2)
    cv2.GaussianBlur(np.zeros((2000, 2000), np.float32), (31, 31), 5.0)  # the pool runs
    assert batch._start_method() != "fork"
    monkeypatch.setattr(batch, "_start_method", lambda: "fork")
    res = batch.run("smooth", [str(tiny)], jobs=2, output="forked")
    assert res.execution["start_method"] == "fork" and not res.failed
