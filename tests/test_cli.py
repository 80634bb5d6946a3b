"""The posekit command line: --help everywhere, end to end through subprocess, exit status 2 with a one-line
error naming file and line on bad input (no output left, input untouched), stdin/stdout, refusal of
output == input."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import REPO, run_main, run_posekit
from click.testing import CliRunner

from posekit import quat as Q
from posekit.cli import _COMMANDS, cli
from posekit.errors import PosekitError
from posekit.io import read_trajectory, write_trajectory
from posekit.pose import Pose
from posekit.trajectory import Trajectory


def make_pair(folder: Path, seed: int = 41, n: int = 30) -> tuple[Path, Path]:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.1
    q = Q.from_rotvec(np.column_stack([np.sin(t), 0.3 * t, 0.1 * t]))
    c = np.column_stack([np.cos(t), np.sin(t), 0.1 * t])
    ref = Trajectory(t, Pose(q, c))
    est = Trajectory(t, Pose(Q.multiply(q, Q.from_rotvec(rng.normal(scale=0.01, size=(n, 3)))),
                             c + rng.normal(scale=0.01, size=(n, 3))))
    write_trajectory(folder / "ref.tum", ref)
    write_trajectory(folder / "est.tum", est)
    return folder / "est.tum", folder / "ref.tum"


# ---------------------------------------------------------------------------------------------- help
@pytest.mark.parametrize("name", ["synth", "estimate", "interpolate", "convert", "eval", "plot"])
def test_every_command_has_help_with_an_example(name):
    result = CliRunner().invoke(cli, [name, "--help"])
    assert result.exit_code == 0, result.output
    assert "Example" in result.output and f"posekit {name}" in result.output


def test_top_level_help_is_light():
    code = (
        "import sys\nfrom posekit.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
        "mods = ('numpy', 'numba', 'cv2', 'matplotlib', 'torch', 'pycolmap', 'tqdm')\n"
        "heavy = [m for m in mods if m in sys.modules]\n"
        "print('HEAVY', heavy)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO)
    assert "HEAVY []" in out.stdout
    for name in ("convert", "eval", "plot", "interpolate", "estimate", "synth"):
        assert name in out.stdout
    assert set(_COMMANDS) >= {"synth", "estimate", "interpolate", "convert", "eval", "plot"}


# ---------------------------------------------------------------------------------------------- end to end
def test_convert_eval_plot_end_to_end(tmp_path):
    est, ref = make_pair(tmp_path)
    (tmp_path / "cam.yaml").write_text("%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: "
                                       "!!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 500., 0., "
                                       "319.5, 0., 500., 239.5, 0., 0., 1. ]\n")  # a COLMAP output needs a camera
    for target in ("est.csv", "est.kitti", "est.json", "model"):
        extra = ["--to", "colmap", "--camera", "cam.yaml"] if target == "model" else []
        r = run_posekit("convert", "est.tum", target, *extra, cwd=tmp_path)
        assert r.returncode == 0, r.stderr
    back = run_posekit("convert", "model", "back.tum", "-q", cwd=tmp_path)
    assert back.returncode == 0 and back.stderr == ""
    a, b = read_trajectory(est), read_trajectory(tmp_path / "back.tum")
    np.testing.assert_allclose(a.positions, b.positions, atol=1e-8)
    assert np.rad2deg(Q.angle_between(a.quats, b.quats)).max() < 1e-6  # the COLMAP round trip keeps rotations too
    # every converted file reads back as the trajectory that went in (the input file is the expected value)
    for name, stamp_atol in (("est.csv", 1e-9), ("est.kitti", 1e-9), ("est.json", 0.0)):
        c = read_trajectory(tmp_path / name)
        assert len(c) == len(a), name
        np.testing.assert_allclose(c.timestamps, a.timestamps, atol=stamp_atol, err_msg=name)
        np.testing.assert_allclose(c.positions, a.positions, atol=1e-8, err_msg=name)
        assert np.rad2deg(Q.angle_between(c.quats, a.quats)).max() < 1e-6, name

    r = run_posekit("eval", "est.csv", "ref.tum", "--align", "se3", "--json", "--plot", "err.png", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 1
    d = json.loads(lines[0])
    assert d["pairs"] == 30
    for metric in ("ape", "rpe"):
        assert set(d[metric]) == {"rot_deg", "trans_m"}
        for key in ("rot_deg", "trans_m"):
            assert set(d[metric][key]) == {"rmse", "mean", "median", "max"}
    from posekit.evaluate import evaluate

    want = evaluate(read_trajectory(tmp_path / "est.csv"), read_trajectory(ref), align="se3").to_dict()
    assert d["ape"] == want["ape"] and d["rpe"] == want["rpe"]  # JSON floats round-trip exactly
    assert (tmp_path / "err.png").read_bytes()[:4] == b"\x89PNG"

    table = run_posekit("eval", "est.tum", "ref.tum", cwd=tmp_path)
    assert table.returncode == 0 and "APE rot [deg]" in table.stdout and "RPE trans [m]" in table.stdout

    p = run_posekit("plot", "est.tum", "ref.tum", "-o", "paths.png", "--labels", "est,ref", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "paths.png").read_bytes()[:4] == b"\x89PNG"


def test_stdin_stdout(tmp_path):
    est, _ = make_pair(tmp_path)
    r = run_posekit("convert", "-", "-", "--to", "euroc", cwd=tmp_path, stdin=est.read_text())
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("#timestamp [ns]")
    r2 = run_posekit("convert", "-", "x.json", "--from", "euroc", "-q", cwd=tmp_path, stdin=r.stdout)
    assert r2.returncode == 0, r2.stderr
    np.testing.assert_allclose(read_trajectory(tmp_path / "x.json").positions, read_trajectory(est).positions,
                               atol=1e-9)


def test_bad_input_through_subprocess_exit_2_one_line(tmp_path):
    bad = tmp_path / "bad.tum"
    content = "0 0 0 0 0 0 0 1\n1 0 0 0 0 0 1\n"
    bad.write_text(content)
    r = run_posekit("convert", "bad.tum", "out.csv", cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert "bad.tum:2: expected 8 values" in r.stderr
    assert not (tmp_path / "out.csv").exists() and bad.read_text() == content


# ---------------------------------------------------------------------------------------------- bad input, in process
BAD = [
    ("a.tum", "0 0 0 0 0 0 0 1\n1 0 0 x 0 0 0 1\n", r"a\.tum:2: 'x' is not a number"),
    ("a.tum", "0 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 3\n", r"a\.tum:2: quaternion has norm 3"),
    ("a.tum", "1 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n", r"a\.tum:2: duplicate timestamp"),
    ("a.tum", "1 0 0 0 0 0 0 1\n0 0 0 0 0 0 0 1\n", r"a\.tum:2: decreasing timestamp"),
    ("a.kitti", "1 0 0 0 0 1 0 0 0 0 3 0\n", r"a\.kitti:1: rotation part is not a rotation matrix"),
    ("a.csv", "1,0,0,0,1,0,0,0\n1,0,0,0,1,0,0,0\n", r"a\.csv:2: duplicate timestamp"),
    ("a.csv", "1,0,0,0,2,0,0,0\n", r"a\.csv:1: quaternion has norm 2"),
    ("a.json", '{"format": "posekit-trajectory",\n"version": 1,\n]', r"a\.json:3: invalid JSON"),
]


@pytest.mark.parametrize(("name", "content", "match"), BAD)
@pytest.mark.parametrize("command", ["convert", "eval", "plot"])
def test_bad_input_every_reader_command(tmp_path, capsys, monkeypatch, name, content, match, command):
    import re

    monkeypatch.chdir(tmp_path)
    Path(name).write_text(content)
    make_pair(tmp_path)
    argv = {
        "convert": ["convert", name, "out.tum"],
        "eval": ["eval", name, "ref.tum", "--plot", "out.png"],
        "plot": ["plot", name, "-o", "out.png"],
    }[command]
    if "duplicate timestamp" in match:  # repeated stamps are an error only by choice (the default keeps the first)
        argv += ["--duplicates", "error"]
    code, out, err = run_main(argv, capsys)
    assert code == 2
    assert re.search(match, err), err
    assert err.startswith(f"posekit {command}: error: ") and err.count("\n") == 1
    assert not Path("out.tum").exists() and not Path("out.png").exists()
    assert Path(name).read_text() == content


def test_output_equal_to_input_is_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    est, ref = make_pair(tmp_path)
    before = est.read_text()
    code, _, err = run_main(["convert", "est.tum", "./est.tum"], capsys)
    assert code == 2 and "same file as the input est.tum" in err
    os.link(est, tmp_path / "hard.tum")
    code, _, err = run_main(["convert", "est.tum", "hard.tum", "--to", "tum"], capsys)
    assert code == 2 and "same file as the input" in err
    code, _, err = run_main(["plot", "est.tum", "-o", "est.tum"], capsys)
    assert code == 2 and "same file as the input" in err
    code, _, err = run_main(["eval", "est.tum", "ref.tum", "--plot", "ref.tum"], capsys)
    assert code == 2 and "same file as the input" in err
    assert est.read_text() == before


def test_usage_errors_exit_2(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    make_pair(tmp_path)
    cases = [
        (["convert", "est.tum"], "Missing argument"),
        (["eval", "est.tum", "ref.tum", "--align", "affine"], "Invalid value for '--align'"),
        (["eval", "-", "-"], "cannot both be read from stdin"),
        (["eval", "est.tum", "ref.tum", "--delta", "1.5"], "whole number of frames"),
        (["plot", "est.tum", "ref.tum", "-o", "p.png", "--labels", "one"], "1 labels for 2 trajectories"),
        (["plot", "est.tum", "ref.tum", "-o", "p.png", "--labels", "a,a"], "labels must be distinct"),
        (["plot", "est.tum", "-o", "p.png", "--axes-every", "0"], "--axes-every"),
        (["interpolate", "est.tum", "-o", "i.tum"], "exactly one of --fps F or --times FILE"),
        (["interpolate", "est.tum", "-o", "i.tum", "--fps", "-3"], "positive frame rate"),
        (["convert", "est.tum", "out.xyz"], "cannot tell the format from the extension '.xyz'"),
        (["convert", "missing.tum", "out.tum"], "missing.tum: no such file"),
        (["estimate", "nowhere", "-o", "e.tum"], "nowhere: no such scene folder"),
        (["synth", "nospec.json", "-o", "scene"], "nospec.json: no such scene spec file"),
        (["eval", "est.tum", "ref.tum", "--offset", "100"], "no matching timestamps"),
    ]
    for argv, msg in cases:
        code, _, err = run_main(argv, capsys)
        assert code == 2, (argv, err)
        assert msg in err, (argv, err)
        assert "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["est.tum", "ref.tum"]


# ---------------------------------------------------------------------------------------------- wiring of the
# commands whose API other modules provide (posekit.synth, posekit.estimate, Trajectory.interpolate/resample):
# fakes with the fixed signatures stand in, so these test the command line's own work.
def test_interpolate_wiring(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    make_pair(tmp_path)
    calls = []

    def fake_interpolate(self, query_times, method="squad", extrapolate=False):
        calls.append(("interpolate", np.asarray(query_times).copy(), method, extrapolate))
        return self[: len(query_times)].replace(timestamps=np.asarray(query_times, dtype=float))

    def fake_resample(self, fps, method="squad"):
        calls.append(("resample", fps, method))
        return self[::2]

    monkeypatch.setattr(Trajectory, "interpolate", fake_interpolate, raising=False)
    monkeypatch.setattr(Trajectory, "resample", fake_resample, raising=False)
    code, _, err = run_main(["interpolate", "est.tum", "-o", "r.csv", "--fps", "5", "--method", "slerp", "-q"], capsys)
    assert code == 0, err
    assert calls[-1] == ("resample", 5.0, "slerp") and len(read_trajectory("r.csv")) == 15
    Path("times.txt").write_text("# query\n0.05\n0.15\n0.25\n")
    code, _, err = run_main(["interpolate", "est.tum", "-o", "i.tum", "--times", "times.txt"], capsys)
    assert code == 0, err
    assert calls[-1][0] == "interpolate" and calls[-1][2] == "squad" and calls[-1][3] is False
    np.testing.assert_allclose(calls[-1][1], [0.05, 0.15, 0.25])
    code, _, err = run_main(["interpolate", "est.tum", "-o", "x.tum", "--times", "times.txt", "--extrapolate"], capsys)
    assert code == 0 and calls[-1][3] is True
    code, _, _ = run_main(["interpolate", "est.tum", "-o", "j.tum", "--times", "ref.tum", "--method", "spline"], capsys)
    assert code == 0 and len(calls[-1][1]) == 30 and calls[-1][2] == "spline"  # a trajectory's timestamps
    import io

    monkeypatch.setattr(sys, "stdin", io.StringIO(Path("ref.tum").read_text()))  # a trajectory on stdin
    code, _, err = run_main(["interpolate", "est.tum", "-o", "s.tum", "--times", "-"], capsys)
    assert code == 0, err
    assert len(calls[-1][1]) == 30
    monkeypatch.setattr(sys, "stdin", io.StringIO("0.5\n0.7\n"))  # plain times on stdin
    code, _, err = run_main(["interpolate", "est.tum", "-o", "s2.tum", "--times", "-"], capsys)
    assert code == 0, err
    np.testing.assert_allclose(calls[-1][1], [0.5, 0.7])
    Path("bad_times.txt").write_text("0.1\n0.1\n")
    code, _, err = run_main(["interpolate", "est.tum", "-o", "k.tum", "--times", "bad_times.txt"], capsys)
    assert code == 2 and "bad_times.txt:2: duplicate timestamp" in err and not Path("k.tum").exists()


def test_estimate_and_synth_wiring(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    est, _ = make_pair(tmp_path)
    traj = read_trajectory(est)
    seen = {}

    class FakeResult:
        trajectory = traj

        def to_dict(self):
            return {"frames": len(traj), "failed": 0}

    def from_scene(scene_dir, method="charuco", progress=None):
        seen["estimate"] = (str(scene_dir), method)
        seen["estimate_progress"] = progress
        if callable(progress):
            seen["estimate_frames"] = list(progress(range(3), 3))
        return FakeResult()

    def render_scene(spec_path, out_dir, *, progress=None, **kwargs):
        seen["synth"] = (str(spec_path), str(out_dir), kwargs)
        (Path(out_dir) / "images").mkdir(parents=True)
        (Path(out_dir) / "images" / "000000.png").write_bytes(b"")
        return Path(out_dir)

    monkeypatch.setitem(sys.modules, "posekit.estimate", types.SimpleNamespace(from_scene=from_scene))
    monkeypatch.setitem(sys.modules, "posekit.synth", types.SimpleNamespace(render_scene=render_scene))
    Path("scene").mkdir()
    code, out, err = run_main(["estimate", "scene", "-o", "e.json", "--method", "features", "--json", "-q"], capsys)
    assert code == 0, err
    assert seen["estimate"] == ("scene", "features") and seen["estimate_progress"] is False  # --quiet
    assert json.loads(out) == {"frames": 30, "failed": 0}
    code, out, err = run_main(["estimate", "scene", "-o", "e2.tum"], capsys)
    assert code == 0 and out == "" and seen["estimate_frames"] == [0, 1, 2]  # the bar wraps the frame loop
    np.testing.assert_allclose(read_trajectory("e.json").positions, traj.positions)
    code, _, err = run_main(["estimate", "scene", "-o", "-", "--json"], capsys)
    assert code == 2 and "cannot both go to stdout" in err
    Path("spec.json").write_text("{}")
    code, out, err = run_main(["synth", "spec.json", "-o", "made", "--json", "-q", "--frames", "4", "--size", "64x48"],
                              capsys)
    assert code == 0, err
    assert seen["synth"] == ("spec.json", "made", {"frames": 4, "size": (64, 48)})
    assert json.loads(out) == {"scene": "made", "frames": 1}
    code, _, err = run_main(["synth", "spec.json", "-o", "m2", "--size", "64by48"], capsys)
    assert code == 2 and "WIDTHxHEIGHT" in err


def test_estimate_and_demo_with_no_frame_estimated(tmp_path, capsys, monkeypatch):
    """A scene where every frame fails: a PosekitError naming the scene, no output file (not a TypeError)."""
    monkeypatch.chdir(tmp_path)

    class NothingEstimated:
        trajectory = None
        frames = [object(), object()]
        n_estimated = 0

    def from_scene(scene_dir, method="charuco", progress=None):
        return NothingEstimated()

    def render_scene(spec_path, out_dir, *, progress=None, **kwargs):
        Path(out_dir).mkdir(parents=True)
        return Path(out_dir)

    monkeypatch.setitem(sys.modules, "posekit.estimate", types.SimpleNamespace(from_scene=from_scene))
    monkeypatch.setitem(sys.modules, "posekit.synth", types.SimpleNamespace(render_scene=render_scene))
    Path("scene").mkdir()
    code, _, err = run_main(["estimate", "scene", "-o", "e.tum"], capsys)
    assert code == 2 and "no frame of scene could be estimated (2 tried)" in err and not Path("e.tum").exists()
    code, _, err = run_main(["demo", "-o", "out", "-q"], capsys)
    assert code == 2 and "demo: only 0 frames were estimated" in err


def test_posekit_error_is_the_exception_type():
    with pytest.raises(PosekitError):
        from posekit.cli._common import check_not_input

        check_not_input("x.tum", ["x.tum"])


def test_eval_known_answers_through_the_command_line(tmp_path, capsys, monkeypatch):
    """A constant offset, a known rotation and a Sim3-scaled copy, checked on `posekit eval --json`."""
    monkeypatch.chdir(tmp_path)
    _, ref_path = make_pair(tmp_path)
    ref = read_trajectory(ref_path)

    def eval_json(traj: Trajectory, *options: str) -> dict:
        write_trajectory("case.json", traj)  # JSON: no rounding of the constructed poses
        code, out, err = run_main(["eval", "case.json", "ref.tum", "--json", *options], capsys)
        assert code == 0, err
        return json.loads(out)

    d = np.array([0.0, 0.3, 0.4])  # |d| = 0.5
    offset = eval_json(ref.replace(world_from_cam=Pose(ref.quats, ref.positions + d)))
    for k in ("rmse", "mean", "median", "max"):
        assert offset["ape"]["trans_m"][k] == pytest.approx(0.5, abs=2e-9)  # ref.tum is printed to 1e-9
        assert offset["rpe"]["trans_m"][k] == pytest.approx(0.0, abs=5e-9)
    assert offset["pairs"] == 30 and offset["align"] == "none"

    theta = 12.0
    g = Q.from_axis_angle([0.0, 1.0, 0.0], theta, degrees=True)
    rotated = eval_json(ref.replace(world_from_cam=Pose(Q.multiply(g, ref.quats), Q.rotate(g, ref.positions))))
    for k in ("rmse", "mean", "median", "max"):
        assert rotated["ape"]["rot_deg"][k] == pytest.approx(theta, abs=1e-6)
    assert rotated["rpe"]["rot_deg"]["max"] < 1e-6
    assert eval_json(ref.replace(world_from_cam=Pose(Q.multiply(g, ref.quats), Q.rotate(g, ref.positions))),
                     "--align", "se3")["ape"]["rot_deg"]["max"] < 1e-6

    s, t = 3.0, np.array([1.0, 2.0, 3.0])
    scaled = ref.replace(world_from_cam=Pose(Q.multiply(g, ref.quats), s * Q.rotate(g, ref.positions) + t))
    sim = eval_json(scaled, "--align", "sim3")
    assert sim["ape"]["trans_m"]["max"] < 1e-8 and sim["ape"]["rot_deg"]["max"] < 1e-6
    assert sim["scale"] == pytest.approx(1 / s, rel=1e-9)
    steps = np.linalg.norm(np.diff(ref.positions, axis=0), axis=1)
    raw = eval_json(scaled, "--align", "se3")  # rigid alignment: RPE translation is (s - 1) x each step
    assert raw["rpe"]["trans_m"]["max"] == pytest.approx((s - 1) * steps.max(), rel=1e-6)
    assert raw["rpe"]["trans_m"]["rmse"] == pytest.approx((s - 1) * np.sqrt(np.mean(steps**2)), rel=1e-6)


def test_bad_colmap_model_through_the_command_line(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    model = tmp_path / "sparse"
    model.mkdir()
    (model / "cameras.txt").write_text("1 SIMPLE_PINHOLE 640 480 500 320 240\n")
    images = "# images\n1 1 0 0 0 0 0 0 1 a.png\n\n2 0.5 0 0 0 1 0 0 1 b.png\n\n"
    (model / "images.txt").write_text(images)
    (model / "points3D.txt").write_text("")
    code, _, err = run_main(["convert", "sparse", "out.tum"], capsys)
    assert code == 2 and err.count("\n") == 1
    assert "images.txt:4: quaternion QW QX QY QZ has norm 0.5" in err
    assert not Path("out.tum").exists() and (model / "images.txt").read_text() == images


def test_bad_colmap_timestamps_sidecar_through_the_command_line(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    model = tmp_path / "sparse"
    model.mkdir()
    (model / "cameras.txt").write_text("1 SIMPLE_PINHOLE 640 480 500 320 240\n")
    (model / "images.txt").write_text("1 1 0 0 0 0 0 0 1 a.png\n\n2 1 0 0 0 1 0 0 1 b.png\n\n")
    (model / "points3D.txt").write_text("")
    sidecar = "# TIMESTAMP IMAGE_NAME\n0.25 a.png\n0.2x b.png\n"
    (model / "posekit_timestamps.txt").write_text(sidecar)
    code, _, err = run_main(["convert", "sparse", "out.tum"], capsys)
    assert code == 2 and err.count("\n") == 1
    assert "posekit_timestamps.txt:3: '0.2x' is not a number" in err
    assert not Path("out.tum").exists() and (model / "posekit_timestamps.txt").read_text() == sidecar


def test_print_json_converts_numpy_and_non_finite(capsys):
    from posekit.cli._common import print_json

    print_json({"a": np.float64("nan"), "b": np.arange(3), "c": [np.inf, 1.5], "d": np.int64(4), "e": Path("x")})
    out = capsys.readouterr().out
    assert out.count("\n") == 1
    assert json.loads(out) == {"a": None, "b": [0, 1, 2], "c": [None, 1.5], "d": 4, "e": "x"}


# ---------------------------------------------------------------------------------------------- the whole chain, for
# real (posekit.synth and posekit.estimate from the merged synth branch)
def test_synth_estimate_eval_end_to_end(tmp_path):
    spec = REPO / "synthetic_data" / "charuco_default.json"
    r = run_posekit("synth", str(spec), "-o", "scene", "--frames", "6", "--size", "400x300", "--json", "-q",
                    cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["frames"] == 6
    assert (tmp_path / "scene" / "scene.json").is_file() and (tmp_path / "scene" / "groundtruth.tum").is_file()

    r = run_posekit("estimate", "scene", "-o", "est.json", "--method", "charuco", "--json", "-q", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["n_estimated"] == 6
    est = read_trajectory(tmp_path / "est.json")
    assert len(est) == 6 and est.names is not None and est.covariance is not None  # JSON keeps them

    r = run_posekit("eval", "est.json", "scene/groundtruth.tum", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["pairs"] == 6 and d["ape"]["rot_deg"]["max"] < 1.0 and d["ape"]["trans_m"]["max"] < 0.01

    r = run_posekit("estimate", "scene", "-o", "scene/scene.json", cwd=tmp_path)
    assert r.returncode == 2 and "same file as the input" in r.stderr


def test_interpolate_end_to_end_through_subprocess(tmp_path):
    """The real Trajectory.interpolate/resample behind the command: keys kept, queries hit, bad range refused."""
    est, ref = make_pair(tmp_path)
    done = run_posekit("interpolate", est.name, "-o", "up.tum", "--fps", "30", "--method", "spline", "-q",
                       cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    up = read_trajectory(tmp_path / "up.tum")
    src = read_trajectory(est)
    np.testing.assert_allclose(up.timestamps[::3], src.timestamps, atol=1e-9)   # 30 fps from 10 fps keys
    assert Q.angle_between(up.quats[::3], src.quats).max() < 1e-8                # the curve passes the keys
    np.testing.assert_allclose(up.positions[::3], src.positions, atol=1e-8)
    (tmp_path / "times.txt").write_text("0.05\n1.234\n2.85\n")
    for method in ("slerp", "squad", "spline"):
        done = run_posekit("interpolate", est.name, "-o", f"at_{method}.tum", "--times", "times.txt",
                           "--method", method, cwd=tmp_path)
        assert done.returncode == 0, done.stderr
        np.testing.assert_allclose(read_trajectory(tmp_path / f"at_{method}.tum").timestamps, [0.05, 1.234, 2.85])
    (tmp_path / "late.txt").write_text("5.0\n")
    done = run_posekit("interpolate", est.name, "-o", "late.tum", "--times", "late.txt", cwd=tmp_path)
    assert done.returncode == 2 and "Traceback" not in done.stderr and not (tmp_path / "late.tum").exists()
