"""posekit.batch and the batch mode of the commands: input expansion and output mirroring, eval's pairing,
results and errors per sequence, resume, summaries (mean / median rows recomputed here), the same bytes with
--jobs 1, --jobs 2 and a Dask LocalCluster, no dask -> exit 2 with the install hint."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import statistics
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import REPO, run_main

from posekit import batch
from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.evaluate import evaluate
from posekit.io import read_trajectory, write_trajectory
from posekit.pose import Pose
from posekit.smooth import smooth
from posekit.trajectory import Trajectory


def make_traj(n: int, seed: int) -> Trajectory:
    """A jittery 30 Hz camera path (1 degree, 5 mm noise) of ``n`` frames."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 30.0
    rv = np.column_stack([0.3 * np.sin(0.4 * t), 0.2 * np.sin(0.3 * t + 1), 0.25 * np.cos(0.35 * t)])
    c = np.column_stack([0.2 * np.sin(0.3 * t), 0.1 * np.cos(0.2 * t), 0.05 * t])
    q = Q.multiply(Q.from_rotvec(rng.normal(0, np.deg2rad(1.0) / math.sqrt(3), (n, 3))), Q.from_rotvec(rv))
    return Trajectory(t, Pose(q, c + rng.normal(0, 0.005 / math.sqrt(3), (n, 3))))


@pytest.fixture()
def tree(tmp_path: Path) -> Path:
    """runs/a.tum, runs/b.txt (TUM), runs/sub/c.csv (EuRoC), runs/sub/deeper/d.json, plus files that are not
    trajectories: runs/times.txt, runs/notes.md, runs/scene.json, runs/.hidden.tum."""
    runs = tmp_path / "runs"
    (runs / "sub" / "deeper").mkdir(parents=True)
    write_trajectory(runs / "a.tum", make_traj(40, 1))
    write_trajectory(runs / "b.txt", make_traj(40, 2), format="tum")
    write_trajectory(runs / "sub" / "c.csv", make_traj(40, 3))
    write_trajectory(runs / "sub" / "deeper" / "d.json", make_traj(40, 4))
    (runs / "times.txt").write_text("0.0\n0.1\n0.2\n")
    (runs / "notes.md").write_text("# notes\n")
    (runs / "scene.json").write_text('{"camera": {}}')
    write_trajectory(runs / ".hidden.tum", make_traj(5, 5))
    return runs


# ---------------------------------------------------------------------------------------------- inputs
def test_expand_folder_glob_and_recursive(tree: Path, monkeypatch) -> None:
    monkeypatch.chdir(tree.parent)
    assert batch.expand_inputs(["runs"]) == [("runs/a.tum", "a.tum"), ("runs/b.txt", "b.txt")]
    rels = [rel for _, rel in batch.expand_inputs(["runs"], recursive=True)]
    assert rels == ["a.tum", "b.txt", "sub/c.csv", "sub/deeper/d.json"]
    # a glob is expanded by posekit; its relative names start below its fixed part
    assert batch.expand_inputs(["runs/*/c.csv"]) == [("runs/sub/c.csv", "sub/c.csv")]
    assert [rel for _, rel in batch.expand_inputs(["runs/**/*.json"], recursive=True)] == ["sub/deeper/d.json"]
    # a file named itself is its file name; named twice (a file and a pattern matching it) it is one sequence
    assert batch.expand_inputs(["runs/a.tum", "runs/a.*"]) == [("runs/a.tum", "a.tum")]
    assert batch.expand_inputs(["runs/sub"], recursive=True, exclude=["runs/sub/deeper"]) == [
        ("runs/sub/c.csv", "c.csv")]


def test_expand_errors_name_the_input(tree: Path, monkeypatch) -> None:
    monkeypatch.chdir(tree.parent)
    with pytest.raises(PosekitError, match="nothing.tum: no such file or folder"):
        batch.expand_inputs(["nothing.tum"])
    with pytest.raises(PosekitError, match=r"runs/\*\.kitti: the pattern matches no trajectory"):
        batch.expand_inputs(["runs/*.kitti"])
    (tree / "empty").mkdir()
    with pytest.raises(PosekitError, match=r"runs/empty: the folder holds no trajectory file \(sub-folders"):
        batch.expand_inputs(["runs/empty"])
    write_trajectory(tree / "sub" / "a.tum", make_traj(10, 9))
    with pytest.raises(PosekitError, match="two inputs with the relative name 'a.tum'"):
        batch.expand_inputs(["runs/a.tum", "runs/sub/a.tum"])


def test_is_batch_keeps_the_single_forms(tree: Path, tmp_path: Path) -> None:
    assert not batch.is_batch([str(tree / "a.tum")])
    assert not batch.is_batch(["-"])
    assert not batch.is_batch([str(tmp_path / "missing.tum")])  # the single form reports it as today
    assert batch.is_batch([str(tree)]) and batch.is_batch([str(tree / "*.tum")])
    assert batch.is_batch([str(tree / "a.tum")], recursive=True)
    assert batch.is_batch([str(tree / "a.tum"), str(tree / "b.txt")])
    model = tmp_path / "model"  # a COLMAP model folder is one sequence
    model.mkdir()
    (model / "images.txt").write_text("")
    assert not batch.is_batch([str(model)])


@pytest.mark.parametrize(("rel", "to", "folder", "expected"), [
    ("a/b.txt", None, False, "out/a/b.txt"),
    ("a/b.txt", "tum", False, "out/a/b.txt"),      # .txt stays .txt for TUM and KITTI
    ("a/b.txt", "euroc", False, "out/a/b.csv"),
    ("a/b.tum", "json", False, "out/a/b.json"),
    ("a/b.tum", "colmap", False, "out/a/b"),       # a model folder
    ("x.v1/b.csv", "kitti", False, "out/x.v1/b.kitti"),
    ("seq.v2", "tum", True, "out/seq.v2.tum"),    # an input folder keeps its whole name
    ("b.mcap", "rosbag", False, "out/b.mcap"),
])
def test_output_path(rel: str, to: str | None, folder: bool, expected: str) -> None:
    assert batch.output_path(rel, "out", to, is_folder=folder) == expected


def test_pairing_by_relative_path_or_stem_and_never_a_guess(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    for rel in ("ref/x/seq1.tum", "ref/seq2.txt", "ref/deep/seq3.tum", "ref/p/seq4.tum", "ref/q/seq4.tum"):
        Path(rel).parent.mkdir(parents=True, exist_ok=True)
        write_trajectory(rel, make_traj(10, 0), format="tum")
    est = [("e/x/seq1.tum", "x/seq1.tum"), ("e/seq2.tum", "seq2.tum"), ("e/a/seq3.csv", "a/seq3.csv"),
           ("e/seq4.tum", "seq4.tum"), ("e/seq5.tum", "seq5.tum")]
    got = batch.pair_references(est, "ref")
    assert got[0] == ("ref/x/seq1.tum", None)       # same relative path
    assert got[1] == ("ref/seq2.txt", None)         # same relative path but the extension
    assert got[2] == ("ref/deep/seq3.tum", None)    # same stem, the only one
    assert got[3][0] is None and "2 references in ref match its name" in got[3][1]
    assert got[4][0] is None and "no reference in ref" in got[4][1] and "'seq5'" in got[4][1]
    assert batch.pair_references(est[:2], "ref/seq2.txt") == [("ref/seq2.txt", None)] * 2  # one file for all


def test_plan_refuses_overwriting_inputs_and_output_clashes(tree: Path, monkeypatch) -> None:
    monkeypatch.chdir(tree.parent)
    with pytest.raises(PosekitError, match="is the input"):
        batch.plan("smooth", ["runs/a.tum", "runs/b.txt"], "runs")
    write_trajectory("runs/a.csv", make_traj(10, 0))
    with pytest.raises(PosekitError, match=r"both would write out/a\.tum"):
        batch.plan("convert", ["runs/a.tum", "runs/a.csv"], "out", to="tum")
    with pytest.raises(PosekitError, match="output: smooth writes one output per sequence"):
        batch.plan("smooth", ["runs"], None)
    with pytest.raises(PosekitError, match="unknown command 'smoothe'"):
        batch.plan("smoothe", ["runs"], "out")
    with pytest.raises(PosekitError, match="smooth takes no option 'align'"):
        batch.run("smooth", ["runs"], jobs=1, output="out", options={"align": "se3"})
    with pytest.raises(PosekitError, match="method: unknown method 'spine'"):
        batch.run("smooth", ["runs"], jobs=1, output="out", options={"method": "spine"})
    with pytest.raises(PosekitError, match="jobs: expected a whole number"):
        batch.run("smooth", ["runs"], jobs=0, output="out")
    assert not Path("out").exists()


# ---------------------------------------------------------------------------------------------- run
def test_run_in_process_results_errors_and_summary(tree: Path, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tree / "broken.tum").write_text("0 0 0 0 0 0 0 1\n0.1 0 0 0 0 0 0 2\n")  # quaternion of norm 2 on line 2
    seen = []
    res = batch.run("smooth", ["runs"], jobs=1, output="out", recursive=True, options={"strength": 0.3},
                    progress=lambda r, done, total: seen.append((r.name, done, total)))
    names = [s.name for s in res.sequences]
    assert names == ["a.tum", "b.txt", "broken.tum", "sub/c.csv", "sub/deeper/d.json"]
    assert [s.status for s in res.sequences] == ["ok", "ok", "failed", "ok", "ok"]
    assert res.failed[0].error.startswith("runs/broken.tum:2:") and "norm" in res.failed[0].error
    assert seen == [(n, i + 1, 5) for i, n in enumerate(names)]
    assert not Path("out/broken.tum").exists()
    for s in res.succeeded:  # each output is what smooth() and write_trajectory give for that input
        direct = smooth(read_trajectory(s.input), strength=0.3)
        write_trajectory(tmp_path / ("direct" + Path(s.output).suffix), direct.trajectory,
                         format="tum" if s.output.endswith(".txt") else None)
        assert Path(s.output).read_bytes() == (tmp_path / ("direct" + Path(s.output).suffix)).read_bytes()
        assert s.figures["frames"] == 40 and s.figures["strength_s"] == pytest.approx(0.3)
        assert s.figures["outliers"] == len(direct.outliers)
        assert s.figures["roughness_after_rotation_rad_s2"] == direct.roughness_after.rotation
    # the summary: rows, then means and medians of the successful rows (recomputed here)
    res.write_summary("s.csv")
    rows = list(csv.DictReader(io.StringIO(Path("s.csv").read_text())))
    assert [r["sequence"] for r in rows] == names + ["mean", "median"]
    assert rows[2]["status"] == "failed" and "norm" in rows[2]["error"] and rows[2]["frames"] == ""
    for key in ("noise_rotation_deg", "roughness_before_position_s2", "iterations"):
        vals = [float(r[key]) for r in rows[:5] if r["status"] == "ok"]
        assert float(rows[5][key]) == pytest.approx(statistics.fmean(vals), rel=1e-12)
        assert float(rows[6][key]) == pytest.approx(statistics.median(vals), rel=1e-12)
    assert rows[5]["converged"] == ""  # booleans are not averaged
    res.write_summary("s.json")
    d = json.loads(Path("s.json").read_text())
    assert (d["sequences"], d["ok"], d["failed"], d["skipped"]) == (5, 4, 1, 0)
    assert d["mean"]["frames"] == 40 and [r["sequence"] for r in d["rows"]] == names
    with pytest.raises(PosekitError, match=r"expected a \.csv or \.json file"):
        res.write_summary("s.txt")


def test_resume_skips_up_to_date_outputs_only(tree: Path, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    first = batch.run("convert", ["runs"], jobs=1, output="out", to="json")
    assert [s.status for s in first.sequences] == ["ok", "ok"]
    stamp = os.stat("out/a.json").st_mtime_ns
    again = batch.run("convert", ["runs"], jobs=1, output="out", to="json", resume=True)
    assert [s.status for s in again.sequences] == ["skipped", "skipped"]
    assert os.stat("out/a.json").st_mtime_ns == stamp
    later = os.stat("out/a.json").st_mtime + 10
    os.utime(tree / "a.tum", (later, later))  # the input changed after its output was written
    third = batch.run("convert", ["runs"], jobs=1, output="out", to="json", resume=True)
    assert [s.status for s in third.sequences] == ["ok", "skipped"]
    assert third.summary()["rows"][1]["frames"] is None and third.summary()["mean"]["frames"] == 40


def figures_of(path: str, output: str | None, scale: float = 1.0) -> dict:
    """A user function for batch.run: the frame count and the scaled path length."""
    tr = read_trajectory(path)
    return {"frames": len(tr), "length": {"m": scale * float(np.linalg.norm(np.diff(tr.positions, axis=0),
                                                                            axis=1).sum())}}


def test_run_a_function_on_two_processes(tree: Path, monkeypatch) -> None:
    monkeypatch.chdir(tree.parent)
    res = batch.run(figures_of, ["runs"], jobs=2, recursive=True, options={"scale": 2.0})
    assert res.where == "2 local processes" and not res.failed
    for s in res.sequences:
        p = read_trajectory(s.input).positions
        assert s.figures["frames"] == 40
        assert s.figures["length_m"] == pytest.approx(2 * sum(np.linalg.norm(p[i + 1] - p[i]) for i in range(39)))
    with pytest.raises(PosekitError, match="cannot be sent to worker processes"):
        batch.run(lambda path, output: None, ["runs"], jobs=2)
    bad = batch.run(lambda path, output: {"x": [1, 2]}, ["runs/a.tum"], jobs=1)
    assert "figure 'x' is a list" in bad.failed[0].error


# ---------------------------------------------------------------------------------------------- CLI
def _rows_without_paths(path: Path) -> list[dict]:
    rows = list(csv.DictReader(io.StringIO(path.read_text())))
    return [{k: v for k, v in r.items() if k not in ("input", "output")} for r in rows]


def test_cli_same_bytes_with_jobs_1_jobs_2_and_a_local_dask_cluster(tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    for i in range(4):
        Path(f"runs/g{i % 2}").mkdir(parents=True, exist_ok=True)
        write_trajectory(f"runs/g{i % 2}/s{i}.tum", make_traj(150, 10 + i))
    lines = Path("runs/g0/s0.tum").read_text().splitlines(keepends=True)
    Path("runs/g0/s0.tum").write_text("".join(lines[:5] + lines[4:5] + lines[5:]))  # one repeated line
    Path("runs/g1/bad.tum").write_text("0 0 0 0 0 0 0 1\n0.1 0 0 0 nan 0 0 1\n")
    outs = {}
    for tag, extra in (("j1", ["--jobs", "1"]), ("j2", ["--jobs", "2"]), ("dask", ["--scheduler", "local:2"])):
        code, out, err = run_main(["smooth", "runs", "-r", "-o", f"out_{tag}", "--summary", f"{tag}.csv", "-q",
                                   *extra], capsys)
        assert code == 1, err  # one sequence failed; the others were written
        assert "failed: runs/g1/bad.tum:" in err and "repeat an earlier timestamp" in err  # and a warning line
        outs[tag] = sorted(p.relative_to(f"out_{tag}").as_posix() for p in Path(f"out_{tag}").rglob("*"))
    assert outs["j1"] == ["g0", "g0/s0.tum", "g0/s2.tum", "g1", "g1/s1.tum", "g1/s3.tum"]
    for tag in ("j2", "dask"):
        assert outs[tag] == outs["j1"]
        for rel in outs["j1"]:
            if rel.endswith(".tum"):
                assert Path(f"out_{tag}/{rel}").read_bytes() == Path(f"out_j1/{rel}").read_bytes(), (tag, rel)
        assert _rows_without_paths(Path(f"{tag}.csv")) == _rows_without_paths(Path("j1.csv"))
    rows = _rows_without_paths(Path("j1.csv"))
    assert [r["sequence"] for r in rows] == ["g0/s0.tum", "g0/s2.tum", "g1/bad.tum", "g1/s1.tum", "g1/s3.tum",
                                             "mean", "median"]
    assert rows[2]["status"] == "failed" and rows[2]["duplicates_dropped"] == ""
    assert rows[0]["duplicates_dropped"] == "1" and rows[1]["duplicates_dropped"] == "0"


def test_cli_eval_pairs_by_name_and_reports_the_unmatched(tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    for name, seed in (("a", 1), ("b", 2), ("c", 3)):
        truth = make_traj(60, 100 + seed)
        Path("gt").mkdir(exist_ok=True)
        if name != "c":
            write_trajectory(f"gt/{name}.txt", truth, format="tum")
        offset = Q.from_rotvec([0.01 * seed, 0, 0])  # a fixed camera-frame rotation and a fixed shift
        noisy = Trajectory(truth.timestamps, Pose(Q.multiply(truth.quats, offset), truth.positions + 0.01 * seed))
        Path("est/x").mkdir(parents=True, exist_ok=True)
        write_trajectory(f"est/x/{name}.tum", noisy)
    code, out, err = run_main(["eval", "est", "-r", "--ref", "gt", "--align", "none", "--json", "-q", "-j", "1"],
                              capsys)
    assert code == 1
    assert "failed: x/c.tum: no reference in gt" in err
    d = json.loads(out)
    assert (d["ok"], d["failed"]) == (2, 1)
    rows = {r["sequence"]: r for r in d["rows"]}
    assert rows["x/a.tum"]["ref"] == "gt/a.txt" and rows["x/c.tum"]["ref"] is None
    for name, seed in (("a", 1), ("b", 2)):  # every frame off by 0.01*seed rad and 0.01*seed*(1,1,1) m
        for stat in ("rmse", "median", "max"):
            assert rows[f"x/{name}.tum"][f"ape_rot_deg_{stat}"] == pytest.approx(math.degrees(0.01 * seed), rel=1e-7)
            assert rows[f"x/{name}.tum"][f"ape_trans_m_{stat}"] == pytest.approx(0.01 * seed * math.sqrt(3),
                                                                                rel=1e-9)
    assert d["mean"]["ape_rot_deg_max"] == pytest.approx(math.degrees(0.015), rel=1e-7)
    assert d["median"]["pairs"] == 60
    # the single form, run with --summary, gives evaluate()'s figures
    code, out, err = run_main(["eval", "est/x/a.tum", "gt/a.txt", "--summary", "one.json", "-q"], capsys)
    assert code == 0, err
    row = json.loads(Path("one.json").read_text())["rows"][0]
    direct = evaluate(read_trajectory("est/x/a.tum"), read_trajectory("gt/a.txt")).to_dict()
    assert row["ape_trans_m_median"] == direct["ape"]["trans_m"]["median"] and row["sequence"] == "a.tum"


def test_cli_convert_interpolate_estimate_batches(tree: Path, tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, _, err = run_main(["convert", "runs", "-r", "-o", "conv", "--to", "kitti", "-q", "-j", "1"], capsys)
    assert code == 0, err
    got = sorted(p.relative_to("conv").as_posix() for p in Path("conv").rglob("*.kitti"))
    assert got == ["a.kitti", "sub/c.kitti", "sub/deeper/d.kitti"]  # b.txt stays .txt, in KITTI's 12 numbers
    assert len(Path("conv/b.txt").read_text().splitlines()[0].split()) == 12
    np.testing.assert_allclose(read_trajectory("conv/sub/c.kitti").positions,
                               read_trajectory("runs/sub/c.csv").positions, atol=1e-6)
    code, _, err = run_main(["convert", "runs/a.tum", "runs/b.txt", "conv2"], capsys)  # no -o: not guessed
    assert code == 2 and "need -o OUTPUT_FOLDER" in err
    code, out, err = run_main(["interpolate", "runs/*.t*", "-o", "fast", "--fps", "60", "--json", "-q", "-j", "1"],
                              capsys)
    assert code == 0, err
    d = json.loads(out)
    assert [(r["sequence"], r["frames_in"]) for r in d["rows"]] == [("a.tum", 40), ("b.txt", 40)]
    for r in d["rows"]:  # 39 spacings of 1/30 s resampled at 60 fps: 78 steps
        t = read_trajectory(r["output"]).timestamps
        assert r["frames_out"] == len(t) and 78 <= len(t) <= 79
        np.testing.assert_allclose(np.diff(t), 1 / 60, atol=1e-9)

    traj = read_trajectory("runs/a.tum")
    calls = []

    class FakeResult:
        trajectory = traj
        frames = [object()] * 3

        def to_dict(self, frames=True):
            return {"n_frames": 3, "n_estimated": 3, "n_failed": 0,
                    "rms_reprojection_px": {"median": 0.25, "max": 0.5}}

    def from_scene(scene_dir, method="charuco", progress=None):
        calls.append((Path(scene_dir).name, method, progress))
        return FakeResult()

    monkeypatch.setitem(sys.modules, "posekit.estimate", types.SimpleNamespace(from_scene=from_scene))
    for s in ("scenes/s1", "scenes/s2", "scenes/notes"):
        Path(s).mkdir(parents=True)
    Path("scenes/s1/scene.json").write_text("{}")
    Path("scenes/s2/scene.json").write_text("{}")
    code, out, err = run_main(["estimate", "scenes", "-o", "est", "--method", "features", "-j", "1", "--json",
                               "-q"], capsys)
    assert code == 0, err
    assert calls == [("s1", "features", False), ("s2", "features", False)]
    assert sorted(os.listdir("est")) == ["s1.json", "s2.json"]
    assert json.loads(out)["mean"]["rms_reprojection_px_max"] == 0.5


def test_cli_batch_usage_errors_exit_2(tree: Path, tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    cases = [
        (["smooth", "runs", "-o", "o", "--jobs", "2", "--scheduler", "local:2"], "give one"),
        (["smooth", "runs", "-o", "o", "--scheduler", "host:8786"], "--scheduler: expected a scheduler address"),
        (["smooth", "runs", "-o", "o", "--scheduler", "local:0"], "local:N with N a whole number"),
        (["smooth", "runs", "-o", "o", "--plot", "p.png"], "--plot: plots one input"),
        (["smooth", "runs", "-o", "-"], "a batch writes files"),
        (["smooth", "runs", "-o", "o", "--summary", "s.txt"], r"expected a .csv or .json file"),
        (["eval", "runs", "-r"], "need --ref FILE|DIR"),
        (["eval", "runs", "--ref", "runs", "--resume"], "--resume: eval writes no outputs"),
        (["smooth", "runs/nothing*", "-o", "o"], "the pattern matches no trajectory"),
    ]
    for argv, msg in cases:
        code, _, err = run_main(argv, capsys)
        assert code == 2, (argv, err)
        assert msg in err and err.count("\n") == 1 and "Traceback" not in err, (argv, err)
    assert not Path("o").exists()


def test_scheduler_without_dask_exits_2_with_the_install_hint(tree: Path) -> None:
    code = ("import sys\nsys.modules['distributed'] = None\nsys.modules['dask'] = None\n"
            "from posekit.cli import main\nmain(['smooth', 'runs', '-o', 'out', '--scheduler', 'local:2'])\n")
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    done = subprocess.run([sys.executable, "-c", code], cwd=tree.parent, env=env, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2, done.stderr
    assert "needs dask.distributed, which is not installed; install the dask extra: pip install 'posekit[dask]'" \
        in done.stderr
    assert not (tree.parent / "out").exists()


# ---------------------------------------------------------------------------------------------- faults
def test_a_dask_worker_killed_mid_run(tmp_path: Path, monkeypatch) -> None:
    """A real scheduler and two worker processes on 127.0.0.1; one worker is killed (SIGKILL) while it holds
    tasks. The run finishes, every output is whole and the same bytes as a sequential run's, the summary is the
    sequential run's, and no temporary file is left."""
    import logging
    import signal

    from distributed import Client, LocalCluster

    def too_long(signum, frame):
        raise TimeoutError("the fault test ran past 120 s")

    monkeypatch.chdir(tmp_path)
    Path("runs").mkdir()
    for i in range(8):
        write_trajectory(f"runs/s{i}.tum", make_traj(300, 50 + i))
    sequential = batch.run("smooth", ["runs"], jobs=1, output="seq")
    previous = signal.signal(signal.SIGALRM, too_long)
    signal.alarm(120)
    try:
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None, silence_logs=logging.CRITICAL) as cluster, Client(cluster) as client:
            assert all(addr.startswith("tcp://127.0.0.1:") for addr in client.scheduler_info()["workers"])
            pids = client.run(os.getpid)
            killed: list[tuple[str, int]] = []

            def kill_one(result, done, total):
                if done == 2 and not killed:
                    busy = [a for a, keys in client.processing().items() if keys and a in pids]
                    assert busy, "no worker holds a task at the kill"
                    os.kill(pids[busy[0]], signal.SIGKILL)
                    killed.append((busy[0], len(client.processing()[busy[0]])))

            res = batch.run("smooth", ["runs"], client=client, output="dask", progress=kill_one)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    assert killed and killed[0][1] >= 1
    assert [s.status for s in res.sequences] == ["ok"] * 8, [s.error for s in res.failed]
    for s in sequential.sequences:
        assert Path("dask", s.name).read_bytes() == Path(s.output).read_bytes(), s.name
        assert len(read_trajectory(Path("dask", s.name))) == 300
    assert sorted(os.listdir("dask")) == sorted(os.listdir("seq"))  # no temporary file left
    strip = [{k: v for k, v in r.items() if k != "output"} for r in res.summary()["rows"]]
    assert strip == [{k: v for k, v in r.items() if k != "output"} for r in sequential.summary()["rows"]]
    assert res.summary()["mean"] == sequential.summary()["mean"]
    assert res.summary()["median"] == sequential.summary()["median"]


def test_readme_two_commands_smooth_and_evaluate_a_folder(tmp_path: Path, capsys, monkeypatch) -> None:
    """The README's first "Many sequences" block as written (in this process, with --jobs 1 -q appended)."""
    import re
    import shlex

    readme = (REPO / "README.md").read_text(encoding="utf-8")
    block = re.search(r"## Many sequences.*?```bash\n(.*?)```", readme, re.S).group(1)
    lines = [ln for ln in block.splitlines() if ln.strip()]
    assert len(lines) == 2
    monkeypatch.chdir(tmp_path)
    for i, sub in enumerate(("day1/a", "day1/b", "day2/a")):
        truth = make_traj(90, 200 + i)
        Path("runs", sub).parent.mkdir(parents=True, exist_ok=True)
        Path("groundtruth", sub).parent.mkdir(parents=True, exist_ok=True)
        write_trajectory(f"groundtruth/{sub}.txt", Trajectory(truth.timestamps, Pose(Q.from_rotvec(
            np.column_stack([0.3 * np.sin(0.4 * truth.timestamps), 0.2 * np.sin(0.3 * truth.timestamps + 1),
                             0.25 * np.cos(0.35 * truth.timestamps)])), truth.positions)), format="tum")
        write_trajectory(f"runs/{sub}.tum", truth)
    for line in lines:
        argv = shlex.split(line)
        assert argv[0] == "posekit"
        code, _, err = run_main(argv[1:] + ["--jobs", "1", "-q"], capsys)
        assert code == 0, (line, err)
    rows = list(csv.DictReader(io.StringIO(Path("eval.csv").read_text())))
    assert [r["sequence"] for r in rows] == ["day1/a.tum", "day1/b.tum", "day2/a.tum", "mean", "median"]
    assert [r["ref"] for r in rows[:3]] == ["groundtruth/day1/a.txt", "groundtruth/day1/b.txt",
                                           "groundtruth/day2/a.txt"]
    raw = [evaluate(read_trajectory(f"runs/{s}.tum"), read_trajectory(f"groundtruth/{s}.txt"), align="se3")
           for s in ("day1/a", "day1/b", "day2/a")]
    for r, e in zip(rows, raw, strict=False):  # smoothing the jitter brings the frame-to-frame error down
        assert float(r["rpe_rot_deg_rmse"]) < e.rpe.rot_stats.rmse
    assert len(list(csv.DictReader(io.StringIO(Path("smooth.csv").read_text())))) == 5


def test_single_form_with_batch_options_writes_the_format_of_out(tree: Path, tmp_path: Path, capsys,
                                                                  monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, _, err = run_main(["smooth", "runs/a.tum", "-o", "a.csv", "--summary", "one.json", "-q",
                             "--strength", "0.3"], capsys)
    assert code == 0, err
    assert Path("a.csv").read_text().lower().startswith("#timestamp")  # EuRoC, as `posekit smooth a.tum -o a.csv`
    code, _, err = run_main(["smooth", "runs/a.tum", "-o", "plain.csv", "-q", "--strength", "0.3"], capsys)
    assert code == 0 and Path("plain.csv").read_bytes() == Path("a.csv").read_bytes()
    row = json.loads(Path("one.json").read_text())["rows"][0]
    assert (row["sequence"], row["output"], row["frames"]) == ("a.tum", "a.csv", 40)
