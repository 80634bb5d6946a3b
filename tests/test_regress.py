"""posekit.regress and ``posekit regress``: suite validation, estimators and how they fail, metrics with known
answers, thresholds, baselines, JUnit XML, the scene cache, and the README's "Regression tests" section as written.

Every scene here is one small render (``charuco_default``, 6 frames at 320x240; the README adds ``charuco_demo``),
shared through the session's scene cache (``posekit_scene_cache`` in conftest.py). The estimators with known
answers copy or transform the scene's ground truth, so the expected figures follow from the transformation alone.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import textwrap
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import REPO, run_main

import posekit
from posekit import Pose, Trajectory
from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.regress import (
    Estimate,
    PythonEstimator,
    SceneCache,
    compare_to_baseline,
    default_cache_dir,
    load_suite,
    measure,
    run_suite,
    suite_from_dict,
)
from posekit.synth import load_spec, read_scene

pytest_plugins = ["pytester"]

TINY = {"spec": "charuco_default", "frames": 6, "size": [320, 240]}
COPY_TRUTH = "cp {scene}/groundtruth.tum {output}"


def write_suite(folder: Path, scenes: list[dict], **top) -> Path:
    path = folder / "suite.json"
    path.write_text(json.dumps({**top, "scenes": scenes}))
    return path


def rotated_truth(angle_deg: float, axis=(0.3, -0.5, 0.8), keep: slice = slice(None)):
    """An in-process estimator: the scene's ground truth with every orientation turned by ``angle_deg`` about a
    fixed world axis (positions kept), so that every frame's APE rotation is exactly ``angle_deg``."""

    def estimate(scene_dir: Path) -> Trajectory:
        gt = read_scene(scene_dir).groundtruth[keep]
        turn = Q.from_axis_angle(axis, angle_deg, degrees=True)
        return gt.replace(world_from_cam=Pose(Q.multiply(turn, gt.quats), gt.positions))

    return PythonEstimator(estimate, label=f"truth turned {angle_deg} deg")


@pytest.fixture
def cache_root(posekit_scene_cache) -> str:
    return str(posekit_scene_cache.root)


def cli(argv, capsys, cache_root):
    return run_main(["regress", *argv, "--cache", cache_root, "--quiet"], capsys)


# ---------------------------------------------------------------------------------------------- suite files
BAD_SUITES = [
    ({}, r"suite\.json: scenes: missing required field"),
    ({"scenes": []}, r"scenes: expected a non-empty list of scene objects"),
    ({"scens": [], "scenes": [TINY]}, r"scens: unknown field \(known: description, estimator, scenes\)"),
    ({"scenes": [{}]}, r"scenes\[0\]\.spec: missing required field"),
    ({"scenes": [{**TINY, "maxx": {}}]}, r"scenes\[0\]\.maxx: unknown field \(known: spec, name, "),
    ({"scenes": [{**TINY, "frames": "6"}]}, r"scenes\[0\]\.frames: expected an integer, got \"6\""),
    ({"scenes": [{**TINY, "frames": 1}]}, r"scenes\[0\]\.frames: expected an integer >= 2"),
    ({"scenes": [{**TINY, "size": [320]}]}, r"scenes\[0\]\.size: expected \[width, height\] in whole pixels"),
    ({"scenes": [{**TINY, "size": [8, 8]}]}, r"scenes\[0\]\.size: expected width and height between 16"),
    ({"scenes": [{**TINY, "align": "affine"}]}, r"scenes\[0\]\.align: expected one of 'none', 'se3', 'sim3', 'so3'"),
    ({"scenes": [{**TINY, "max": []}]}, r"scenes\[0\]\.max: expected a JSON object"),
    ({"scenes": [{**TINY, "max": {"ape_rot_deg_rms": 1}}]},
     r"scenes\[0\]\.max\.ape_rot_deg_rms: unknown metric 'ape_rot_deg_rms'; expected \{ape,rpe\}"),
    ({"scenes": [{**TINY, "max": {"ape_rot_deg_p100": 1}}]}, r"max\.ape_rot_deg_p100: unknown metric"),
    ({"scenes": [{**TINY, "min": {"ape_yaw_deg_max": 1}}]}, r"scenes\[0\]\.min\.ape_yaw_deg_max: unknown metric"),
    ({"scenes": [{**TINY, "max": {"estimated": 1}}]}, r"checked by min_estimated"),
    ({"scenes": [{**TINY, "max": {"ape_rot_deg_rmse": "0.1"}}]}, r"max\.ape_rot_deg_rmse: expected a number"),
    ({"scenes": [{**TINY, "max": {"ape_rot_deg_rmse": -1}}]}, r"max\.ape_rot_deg_rmse: expected a number >= 0"),
    ({"scenes": [{**TINY, "max": {"nees_mean": 1}, "min": {"nees_mean": 2}}]}, r"lower bound 2 is above the upper"),
    ({"scenes": [{**TINY, "align": "se3", "max": {"nees_mean": 2}}]}, r"max\.nees_mean: nees_mean needs align"),
    ({"scenes": [{**TINY, "min_estimated": 1.5}]}, r"scenes\[0\]\.min_estimated: expected a number <= 1"),
    ({"scenes": [{**TINY, "min_estimated": True}]}, r"scenes\[0\]\.min_estimated: expected a number"),
    ({"scenes": [{**TINY, "timeout_s": 0}]}, r"scenes\[0\]\.timeout_s: expected a number > 0"),
    ({"scenes": [{**TINY, "spec": "no_such_scene"}]},
     r"scenes\[0\]\.spec: unknown spec 'no_such_scene'; known: .*charuco_default"),
    ({"scenes": [{**TINY, "spec": "missing/spec.json"}]}, r"scenes\[0\]\.spec: no such spec file"),
    ({"scenes": [{**TINY, "spec": 7}]}, r"scenes\[0\]\.spec: expected a string"),
    ({"scenes": [TINY, TINY]}, r"scenes\[1\]\.name: repeats the name of scenes\[0\]"),
    ({"scenes": [{**TINY, "estimator": "posekit:orb"}]}, r"estimator: unknown built-in estimator 'posekit:orb'"),
    ({"scenes": [{**TINY, "estimator": "true"}]}, r"scenes\[0\]\.estimator: the command must contain \{scene\}"),
    ({"scenes": [{**TINY, "estimator": {"python": "m:f", "command": "x"}}]}, r"exactly one of \"command\" and"),
    ({"scenes": [{**TINY, "estimator": {"python": "no_such_module_xyz:f"}}]},
     r"scenes\[0\]\.estimator\.python: importing 'no_such_module_xyz' failed: ModuleNotFoundError"),
    ({"scenes": [{**TINY, "estimator": 3}]}, r"scenes\[0\]\.estimator: expected \"posekit:charuco\""),
    ({"estimator": {"command": "x {scene} {output}", "output_format": "ply"}, "scenes": [TINY]},
     r"estimator\.command: output_format: expected one of tum"),
]


@pytest.mark.parametrize("doc, match", BAD_SUITES)
def test_bad_suite_files_name_the_field(doc, match, tmp_path):
    path = tmp_path / "suite.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(PosekitError, match=match):
        load_suite(path)


def test_suite_file_that_is_not_json_or_not_an_object(tmp_path):
    (tmp_path / "suite.json").write_text('{"scenes": [\n')
    with pytest.raises(PosekitError, match=r"suite\.json:2:1: invalid JSON"):
        load_suite(tmp_path / "suite.json")
    (tmp_path / "suite.json").write_text("[1]")
    with pytest.raises(PosekitError, match=r"top level: expected a JSON object"):
        load_suite(tmp_path / "suite.json")
    with pytest.raises(PosekitError, match=r"no such suite file"):
        load_suite(tmp_path / "none.json")


def test_suite_defaults_and_spec_paths(tmp_path):
    spec = tmp_path / "specs" / "mine.json"
    spec.parent.mkdir()
    shutil.copy(REPO / "synthetic_data" / "charuco_default.json", spec)
    suite = suite_from_dict({"scenes": [{"spec": "specs/mine.json", "max": {"ape_rot_deg_p90": 1}},
                                        {"spec": "charuco_default.json", "name": "n", "size": [400, 300]}]},
                            source="s.json", base_dir=tmp_path)
    a, b = suite.scenes
    assert a.name == "mine" and a.spec_path == spec and a.frames == 60 and a.size == (800, 600)
    assert (a.align, a.min_estimated, a.timeout_s, a.max_dt, a.estimator) == ("none", 1.0, 600.0, 0.01, None)
    assert b.name == "n" and b.spec_path == REPO / "synthetic_data" / "charuco_default.json"
    assert (b.spec.camera.width, b.spec.camera.height, b.spec.frames) == (400, 300, 60)


# ---------------------------------------------------------------------------------------------- metrics
def _truth(n: int = 10) -> Trajectory:
    rng = np.random.default_rng(3)
    return Trajectory(np.arange(n) / 30.0, Pose(Q.random(n, rng), rng.normal(size=(n, 3))))


def test_metrics_of_a_perfect_estimate_are_zero():
    gt = _truth()
    v = measure(gt, gt)
    assert len([k for k in v if k.startswith(("ape_", "rpe_"))]) == 16
    assert max(v[k] for k in v if k.startswith(("ape_", "rpe_"))) < 1e-9
    assert v["estimated"] == 1.0 and "nees_mean" not in v


def test_metrics_known_answers_per_frame_angles_and_percentiles():
    gt = _truth(10)
    angles = np.linspace(0.1, 1.0, 10)  # frame i turned by angles[i] degrees about a fixed world axis
    turned = Q.multiply(Q.from_axis_angle([1.0, 2.0, 2.0], angles, degrees=True), gt.quats)
    v = measure(gt.replace(world_from_cam=Pose(turned, gt.positions)), gt, percentiles=[90, 25])
    assert v["ape_rot_deg_max"] == pytest.approx(1.0, abs=1e-9)
    assert v["ape_rot_deg_median"] == pytest.approx(np.median(angles), abs=1e-9)
    assert v["ape_rot_deg_rmse"] == pytest.approx(np.sqrt(np.mean(angles**2)), abs=1e-9)
    assert v["ape_rot_deg_p90"] == pytest.approx(np.percentile(angles, 90), abs=1e-9)
    assert v["ape_rot_deg_p25"] == pytest.approx(np.percentile(angles, 25), abs=1e-9)
    assert v["ape_trans_m_max"] < 1e-12  # centres untouched
    # consecutive frames differ by 0.1 deg about one world axis: each RPE rotation is 0.1 deg
    assert v["rpe_rot_deg_max"] == pytest.approx(0.1, abs=1e-9) and v["rpe_rot_deg_mean"] == pytest.approx(0.1)


def test_metrics_alignments_absorb_what_they_should():
    gt = _truth(12)
    world = Pose(Q.from_axis_angle([0, 0, 1], 40, degrees=True), [1.0, -2.0, 0.5])
    moved = gt.replace(world_from_cam=world @ gt.world_from_cam)
    assert measure(moved, gt, "none")["ape_trans_m_max"] > 0.5
    se3 = measure(moved, gt, "se3")
    assert se3["ape_rot_deg_max"] < 1e-9 and se3["ape_trans_m_max"] < 1e-9
    scaled = moved.replace(world_from_cam=Pose(moved.quats, 2.0 * moved.positions))
    assert measure(scaled, gt, "se3")["ape_trans_m_max"] > 0.1
    sim3 = measure(scaled, gt, "sim3")
    assert sim3["ape_trans_m_max"] < 1e-9 and sim3["ape_rot_deg_max"] < 1e-9
    # orientations only (centres at the origin), in another world frame: so3 aligns the rotations away
    spin = Q.from_axis_angle([1, 1, 0], 25, degrees=True)
    only_rot = gt.replace(world_from_cam=Pose(Q.multiply(spin, gt.quats), np.zeros((12, 3))))
    assert measure(only_rot, gt, "none")["ape_rot_deg_max"] == pytest.approx(25)
    assert measure(only_rot, gt, "so3")["ape_rot_deg_max"] < 1e-9


def test_estimated_fraction_and_diagnostics():
    gt = _truth(10)
    v = measure(Estimate(gt[2:8], diagnostics={"n_points": 42, "rms_px": 0.25}), gt)
    assert v["estimated"] == pytest.approx(6 / 10)
    assert v["diag.n_points"] == 42 and v["diag.rms_px"] == 0.25
    with pytest.raises(PosekitError, match="no matching timestamps"):
        measure(gt.replace(timestamps=gt.timestamps + 100), gt)


# ---------------------------------------------------------------------------------------------- runs and checks
def test_thresholds_pass_and_fail_with_known_answers(posekit_scene_cache):
    suite = suite_from_dict({"scenes": [
        {**TINY, "name": "loose", "max": {"ape_rot_deg_max": 0.25, "rpe_rot_deg_max": 1e-6, "ape_trans_m_max": 1e-9}},
        {**TINY, "name": "tight", "max": {"ape_rot_deg_rmse": 0.15, "diag.n_points": 10},
         "min": {"ape_rot_deg_median": 0.19}}]})
    result = run_suite(suite, rotated_truth(0.2), cache=posekit_scene_cache)
    loose, tight = result.scenes
    assert loose.status == "pass" and [c.metric for c in loose.checks] == [
        "ape_rot_deg_max", "rpe_rot_deg_max", "ape_trans_m_max", "estimated"]
    assert loose.values["ape_rot_deg_max"] == pytest.approx(0.2, abs=1e-9)
    assert tight.status == "fail" and not result.passed
    assert result.failures() == [
        f"tight: ape_rot_deg_rmse = {tight.values['ape_rot_deg_rmse']:.6g} > 0.15 (max)",
        "tight: diag.n_points: not reported by the estimator (limit <= 10)",
    ]
    assert tight.values["ape_rot_deg_median"] >= 0.19  # the lower bound holds
    assert loose.scene_dir == tight.scene_dir  # one render for both
    rows = result.rows()
    assert ("tight", "ape_rot_deg_rmse", "0.2", "<= 0.15", "FAIL") in rows


def test_min_estimated_counts_the_frames_matched(posekit_scene_cache):
    suite = suite_from_dict({"scenes": [{**TINY, "name": "half", "min_estimated": 0.5},
                                        {**TINY, "name": "all"}]})
    result = run_suite(suite, rotated_truth(0.0, keep=slice(0, 3)), cache=posekit_scene_cache)
    half, full = result.scenes
    assert half.values["estimated"] == 0.5 and half.passed
    assert full.failures() == ["all: estimated = 0.5 < 1 (min_estimated)"]


def test_baseline_comparison_with_known_answers(posekit_scene_cache, tmp_path):
    suite = suite_from_dict({"scenes": [{**TINY, "name": "s", "max": {"ape_rot_deg_mean": 1.0}}]})
    base = run_suite(suite, rotated_truth(0.2), cache=posekit_scene_cache).to_baseline()
    base_file = tmp_path / "base.json"
    base_file.write_text(json.dumps(base))
    assert base["scenes"]["s"]["values"]["ape_rot_deg_mean"] == pytest.approx(0.2)
    ok = run_suite(suite, rotated_truth(0.21), cache=posekit_scene_cache, baseline=base_file, tolerance=0.1)
    assert ok.passed and [c.kind for c in ok.checks] == ["max", "estimated", "baseline", "baseline"]
    worse = run_suite(suite, rotated_truth(0.25), cache=posekit_scene_cache, baseline=base_file, tolerance=0.1)
    assert worse.failures() == ["s: ape_rot_deg_mean = 0.25 > 0.22 (baseline 0.2 +10%)"]
    # tolerance 0.3 lets 0.25 through; fewer frames than the baseline fail
    assert run_suite(suite, rotated_truth(0.25), cache=posekit_scene_cache, baseline=base_file,
                     tolerance=0.3).passed
    fewer = run_suite(suite, rotated_truth(0.2, keep=slice(0, 5)), cache=posekit_scene_cache)
    checks = compare_to_baseline(fewer, base, tolerance=0.1)
    assert [c.message() for c in checks if not c.passed] == ["s: estimated = 0.833333 < 0.9 (baseline 1 -10%)"]


# ---------------------------------------------------------------------------------------------- failing estimators
ESTIMATOR_SH = 'case "$2" in\n  */bad/*) {body} ;;\n  *) cp "$1/groundtruth.tum" "$2" ;;\nesac\n'
FAILURES = {
    "exits non-zero": ("echo 'boom: cannot open camera' >&2; exit 3", "exited with status 3",
                       "boom: cannot open camera"),
    "hangs": ("echo 'waiting for frames' >&2; sleep 60", "timed out after 1 s (killed)", "waiting for frames"),
    "writes nothing": ("echo 'all done' >&2", "exited with status 0 but wrote nothing to", "all done"),
    "writes a malformed file": ("echo 'not a pose' > \"$2\"", "wrote a malformed tum file: ", None),
    "is killed": ("kill -KILL $$", "exited with status 137 (killed by signal SIGKILL)", None),
}


@pytest.mark.parametrize("case", list(FAILURES))
def test_failing_estimator_is_a_failed_scene_and_the_others_still_run(case, tmp_path, capsys, monkeypatch,
                                                                     cache_root):
    body, reason, tail = FAILURES[case]
    (tmp_path / "est.sh").write_text(ESTIMATOR_SH.format(body=body))
    suite = write_suite(tmp_path, [{**TINY, "name": "good", "max": {"ape_rot_deg_max": 1e-6}},
                                   {**TINY, "name": "bad", "max": {"ape_rot_deg_max": 1e-6}, "timeout_s": 1},
                                   {**TINY, "name": "after", "max": {"ape_trans_m_max": 1e-6}}])
    monkeypatch.chdir(tmp_path)
    t0 = time.perf_counter()
    code, out, err = cli([str(suite), "--estimator", "sh est.sh {scene} {output}"], capsys, cache_root)
    assert time.perf_counter() - t0 < 30
    assert code == 1, err
    assert re.search(r"^good\s+ape_rot_deg_max\s+\S+\s+<= 1e-06\s+pass$", out, re.M), out
    assert re.search(r"^after\s+ape_trans_m_max\s+\S+\s+<= 1e-06\s+pass$", out, re.M), out
    assert re.search(rf"^bad\s+estimator\s+-\s+runs\s+ERROR: {re.escape(reason)}", out, re.M), out
    assert f"posekit regress: FAIL bad: estimator 'sh est.sh {{scene}} {{output}}' failed: {reason}" in err
    if tail:
        assert f"    | {tail}" in err
    assert "Traceback" not in out + err
    assert "1 of 3 scenes could not be estimated" in err


def test_in_process_estimator_failures(posekit_scene_cache, tmp_path, capsys):
    def raises(scene_dir):
        print("looking at", scene_dir)
        raise ValueError("no board in frame 3")

    def sleeps(scene_dir):
        while True:
            try:
                time.sleep(0.05)
            except Exception:  # noqa: BLE001 - a broad except must not swallow the timeout
                pass

    def wrong(scene_dir):
        return 42

    def late_frames(scene_dir):
        gt = read_scene(scene_dir).groundtruth
        return gt.replace(timestamps=gt.timestamps + 50)

    suite = suite_from_dict({"scenes": [{**TINY, "name": n, "timeout_s": 1} for n in ("a", "b", "c", "d", "ok")]})
    funcs = iter([raises, sleeps, wrong, late_frames, rotated_truth(0).function])
    calls = {}

    def dispatch(scene_dir):
        fn = next(funcs)
        calls[fn.__name__] = True
        return fn(scene_dir)

    t0 = time.perf_counter()
    result = run_suite(suite, dispatch, cache=posekit_scene_cache)
    assert time.perf_counter() - t0 < 20
    a, b, c, d, ok = result.scenes
    assert a.error == "raised ValueError: no board in frame 3"
    assert any("raise ValueError" in line for line in a.tail) and not any("posekit/regress.py" in ln for ln in a.tail)
    assert b.error == "timed out after 1 s (interrupted)"
    assert c.error == "returned int, expected a posekit.Trajectory or a posekit.regress.Estimate"
    assert d.error.startswith("its estimate cannot be evaluated: associate: no matching timestamps")
    assert ok.status == "pass" and [s.status for s in result.scenes] == ["error"] * 4 + ["pass"]
    assert capsys.readouterr().out == ""  # the estimator's prints are captured


def test_python_estimator_from_a_file_through_the_command_line(tmp_path, capsys, monkeypatch, cache_root):
    (tmp_path / "my_vo.py").write_text(textwrap.dedent("""
        from posekit.synth import read_scene

        def estimate(scene_dir):
            return read_scene(scene_dir).groundtruth

        def broken(scene_dir):
            return helper()

        def helper():
            raise RuntimeError("tracking lost")
        """))
    suite = write_suite(tmp_path, [{**TINY, "max": {"ape_rot_deg_max": 1e-9}}])
    monkeypatch.chdir(tmp_path)
    code, out, err = cli([str(suite), "--python", "my_vo.py:estimate"], capsys, cache_root)
    assert code == 0, err
    code, out, err = cli([str(suite), "--python", "my_vo:broken"], capsys, cache_root)
    assert code == 1
    assert "FAIL charuco_default: estimator 'my_vo:broken' failed: raised RuntimeError: tracking lost" in err
    assert 'in helper' in err and "posekit/regress.py" not in err


# ---------------------------------------------------------------------------------------------- command line
def test_cli_bad_input_exits_2_with_one_line(tmp_path, capsys, monkeypatch, cache_root):
    good = write_suite(tmp_path, [TINY])
    (tmp_path / "bad.json").write_text(json.dumps({"scenes": [{**TINY, "max": {"ape_rot_deg_rms": 1}}]}))
    (tmp_path / "junk_baseline.json").write_text(json.dumps({"format": "something-else", "scenes": {}}))
    (tmp_path / "other_frames.json").write_text(json.dumps({"format": "posekit-regress-baseline", "scenes": {
        "charuco_default": {"spec": "charuco_default", "frames": 30, "values": {"ape_rot_deg_rmse": 0.1}}}}))
    monkeypatch.chdir(tmp_path)
    cases = [
        (["bad.json", "--estimator", COPY_TRUTH], r"suite\.json|bad\.json: scenes\[0\]\.max\.ape_rot_deg_rms: unknown"),
        ([str(good)], r"scenes\[0\] \(charuco_default\): no estimator; give one \(--estimator or --python\)"),
        ([str(good), "--estimator", COPY_TRUTH, "--python", "m:f"], "give either --estimator or --python"),
        ([str(good), "--estimator", "posekit:orb"], "--estimator: unknown built-in estimator 'posekit:orb'"),
        ([str(good), "--estimator", "cp a b"], r"--estimator: the command must contain \{scene\} and \{output\}"),
        ([str(good), "--python", "nocolon"], "--python: expected MODULE:FUNCTION"),
        ([str(good), "--python", "json:nothing_here"], "--python: module 'json' has no attribute 'nothing_here'"),
        ([str(good), "--estimator", COPY_TRUTH, "--update-baseline"], "--update-baseline needs --baseline FILE"),
        ([str(good), "--estimator", COPY_TRUTH, "--baseline", "none.json"], "--baseline none.json: no such baseline"),
        ([str(good), "--estimator", COPY_TRUTH, "--baseline", "junk_baseline.json"],
         r"junk_baseline\.json: format: expected 'posekit-regress-baseline'"),
        ([str(good), "--estimator", COPY_TRUTH, "--baseline", "other_frames.json"],
         r"other_frames\.json: scenes\.charuco_default\.frames: the baseline was measured with frames = 30"),
        ([str(good), "--estimator", COPY_TRUTH, "--junit", "no/dir/r.xml"], "--junit no/dir/r.xml: output folder"),
        (["missing.json", "--estimator", COPY_TRUTH], "missing.json: no such suite file"),
    ]
    for argv, match in cases:
        code, out, err = cli(argv, capsys, cache_root)
        assert code == 2, (argv, out, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("posekit regress: error: "), (argv, err)
        assert re.search(match, lines[0]), (argv, lines[0])
    code, out, err = cli([str(good), "--estimator", COPY_TRUTH, "--tolerance", "-1"], capsys, cache_root)
    assert code == 2 and "--tolerance" in err


def test_cli_json_junit_and_baseline_round_trip(tmp_path, capsys, monkeypatch, cache_root):
    (tmp_path / "vo.py").write_text(textwrap.dedent("""
        import os
        from posekit import Pose, quat
        from posekit.synth import read_scene

        def estimate(scene_dir):
            gt = read_scene(scene_dir).groundtruth
            turn = quat.from_axis_angle([0, 0, 1], float(os.environ["TURN_DEG"]), degrees=True)
            return gt.replace(world_from_cam=Pose(quat.multiply(turn, gt.quats), gt.positions))
        """))
    suite = write_suite(tmp_path, [{**TINY, "name": "s", "max": {"ape_rot_deg_max": 0.5}},
                                   {**TINY, "name": "t", "max": {"ape_rot_deg_max": 0.25}}])
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("TURN_DEG", "0.2")
    argv = [str(suite), "--python", "vo.py:estimate", "--baseline", "base.json"]
    code, out, err = cli([*argv, "--update-baseline", "--junit", "r.xml"], capsys, cache_root)
    assert code == 0, err
    assert "wrote baseline base.json (2 scenes)" in err
    stored = json.loads((tmp_path / "base.json").read_text())
    assert stored["scenes"]["s"]["values"]["ape_rot_deg_max"] == pytest.approx(0.2, abs=1e-9)
    junit = ET.parse(tmp_path / "r.xml").getroot()
    assert (junit.get("tests"), junit.get("failures"), junit.get("errors")) == ("6", "0", "0")
    # 0.3 deg: scene t fails its threshold, both fail the baseline (0.3 > 0.22); --json prints one object
    monkeypatch.setenv("TURN_DEG", "0.3")
    code, out, err = cli([*argv, "--junit", "r.xml", "--json"], capsys, cache_root)
    assert code == 1
    doc = json.loads(out)
    assert out.count("\n") == 1 and doc["passed"] is False and doc["baseline"] == "base.json"
    assert doc["failures"] == ["s: ape_rot_deg_max = 0.3 > 0.22 (baseline 0.2 +10%)",
                               "t: ape_rot_deg_max = 0.3 > 0.25 (max)",
                               "t: ape_rot_deg_max = 0.3 > 0.22 (baseline 0.2 +10%)"]
    assert [s["status"] for s in doc["scenes"]] == ["fail", "fail"]
    assert "posekit regress: FAIL t: ape_rot_deg_max = 0.3 > 0.25 (max)" in err
    junit = ET.parse(tmp_path / "r.xml").getroot()
    assert (junit.get("tests"), junit.get("failures"), junit.get("errors")) == ("10", "3", "0")
    messages = [f.get("message") for f in junit.iter("failure")]
    assert "t: ape_rot_deg_max = 0.3 > 0.25 (max)" in messages
    props = {p.get("name"): p.get("value") for p in junit.iter("property")}
    assert float(props["ape_rot_deg_max"]) == pytest.approx(0.3)


def test_output_format_work_dir_and_the_command_line_estimator_wins(tmp_path, capsys, monkeypatch, cache_root,
                                                                  posekit_scene_cache):
    from posekit.io import write_trajectory

    gt = read_scene(posekit_scene_cache.scene("charuco_default", frames=6, size=(320, 240))).groundtruth
    write_trajectory(tmp_path / "truth.csv", gt, format="euroc")
    # the suite's own estimator would fail; the command line's replaces it
    suite = write_suite(tmp_path, [{**TINY, "max": {"ape_rot_deg_max": 1e-6, "ape_trans_m_max": 1e-6},
                                    "estimator": "sh -c 'exit 5' {scene} {output}"}])
    monkeypatch.chdir(tmp_path)
    copy = "sh -c 'cp truth.csv \"$1\"' {scene} {output}"
    code, out, err = cli([str(suite), "--estimator", copy, "--output-format", "euroc", "--work-dir", "work"], capsys,
                         cache_root)
    assert code == 0, err
    assert (tmp_path / "work" / "charuco_default" / "estimate.csv").is_file()
    code, out, err = cli([str(suite)], capsys, cache_root)
    assert code == 1 and "exited with status 5" in err


def test_in_process_timeout_from_another_thread(posekit_scene_cache):
    import threading

    def slow(scene_dir):
        time.sleep(3)
        return read_scene(scene_dir).groundtruth

    box = {}
    suite = suite_from_dict({"scenes": [{**TINY, "timeout_s": 0.5}]})
    worker = threading.Thread(target=lambda: box.setdefault("r", run_suite(suite, slow, cache=posekit_scene_cache)))
    worker.start()
    worker.join(20)
    assert box["r"].scenes[0].error == "timed out after 0.5 s (interrupted)"


def test_junit_reports_a_failed_estimator_as_an_error(tmp_path, capsys, monkeypatch, cache_root):
    suite = write_suite(tmp_path, [{**TINY, "name": "a"}, {**TINY, "name": "b"}])
    monkeypatch.chdir(tmp_path)
    code, out, err = cli([str(suite), "--estimator", "sh -c 'echo no luck >&2; exit 4' {scene} {output}",
                          "--junit", "r.xml", "--baseline", "b.json", "--update-baseline"], capsys, cache_root)
    assert code == 1
    assert not (tmp_path / "b.json").exists() and "baseline b.json not written: 2 scene(s) failed to run" in err
    root = ET.parse(tmp_path / "r.xml").getroot()
    assert root.get("errors") == "2"
    errors = list(root.iter("error"))
    assert [e.get("message") for e in errors] == ["exited with status 4"] * 2 and errors[0].text == "no luck"


def test_regress_help_has_an_example_and_loads_no_numpy():
    from click.testing import CliRunner

    from posekit.cli import cli as group

    result = CliRunner().invoke(group, ["regress", "--help"])
    assert result.exit_code == 0 and "Example" in result.output and "posekit regress" in result.output
    code = "import sys, posekit.cli.regress, posekit.testing.plugin; print('numpy' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO)
    assert done.stdout.strip() == "False"


# ---------------------------------------------------------------------------------------------- scene cache
def _small_spec(**changes):
    spec = load_spec(REPO / "synthetic_data" / "charuco_default.json")
    return spec.reduced(size=changes.pop("size", (64, 48)), frames=changes.pop("frames", 2))


def test_cache_key_depends_on_content_frames_size_and_version(tmp_path, monkeypatch):
    cache = SceneCache(tmp_path)
    base = cache.key(_small_spec())
    reformatted = tmp_path / "charuco_default.json"  # same content, other layout: the same key
    reformatted.write_text(json.dumps(json.loads((REPO / "synthetic_data" / "charuco_default.json").read_text()),
                                      indent=7, sort_keys=True))
    assert cache.key(load_spec(reformatted).reduced(size=(64, 48), frames=2)) == base
    assert cache.key(_small_spec(frames=3)) != base
    assert cache.key(_small_spec(size=(64, 64))) != base
    doc = json.loads(reformatted.read_text())
    doc["degradations"]["noise_sigma"] = 2.5
    reformatted.write_text(json.dumps(doc))
    assert cache.key(load_spec(reformatted).reduced(size=(64, 48), frames=2)) != base
    monkeypatch.setattr(posekit, "__version__", "99.0")
    assert cache.key(_small_spec()) != base


def test_cache_renders_once_and_a_failed_or_lost_render_leaves_no_half_scene(tmp_path, monkeypatch):
    import posekit.synth.scene as scene_mod

    spec = _small_spec()
    real = scene_mod.render_scene
    cache = SceneCache(tmp_path / "c")
    final = cache.folder(spec)

    # a render that dies half-way (after its first image) leaves nothing behind
    def dies(spec_, out, **kw):
        (Path(out) / "images").mkdir(parents=True)
        (Path(out) / "images" / "000000.png").write_bytes(b"partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(scene_mod, "render_scene", dies)
    with pytest.raises(KeyboardInterrupt):
        cache.get(spec)
    assert not final.exists() and list((tmp_path / "c").iterdir()) == []

    # the temporary folder of a killed run (old, or current) is never taken for the scene
    stale = tmp_path / "c" / f".tmp-{final.name}-killed"
    (stale / "images").mkdir(parents=True)
    fresh = tmp_path / "c" / f".tmp-{final.name}-running"
    fresh.mkdir()
    os.utime(stale, (time.time() - 3 * 86400, time.time() - 3 * 86400))
    monkeypatch.setattr(scene_mod, "render_scene", real)
    first = cache.get(spec)
    assert first.rendered and first.path == final and len(read_scene(final)) == 2
    assert not stale.exists() and fresh.exists()  # a day-old temporary folder is removed, a recent one kept
    again = SceneCache(tmp_path / "c").get(spec)  # a new process: reads the folder back, renders nothing
    assert not again.rendered and again.path == final

    # losing a race: another process renamed its complete scene into place first
    spec3 = _small_spec(frames=3)

    def other_process_wins(spec_, out, **kw):
        real(spec_, out, **kw)
        shutil.copytree(out, cache.folder(spec3))

    monkeypatch.setattr(scene_mod, "render_scene", other_process_wins)
    got = cache.get(spec3)
    assert got.path == cache.folder(spec3) and len(read_scene(got.path)) == 3
    assert sorted(p.name for p in (tmp_path / "c").iterdir() if p.name.startswith(".tmp-")) == [fresh.name]

    # a damaged cached scene is an error naming the folder, not silently re-rendered
    (final / "images" / "000001.png").unlink()
    with pytest.raises(PosekitError, match=rf"{re.escape(str(final))}: damaged cached scene .* delete this folder"):
        SceneCache(tmp_path / "c").get(spec)


def test_default_cache_dir_follows_xdg(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_cache_dir() == tmp_path / "xdg" / "posekit" / "scenes"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/ignored")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert default_cache_dir() == tmp_path / "home" / ".cache" / "posekit" / "scenes"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert default_cache_dir() == tmp_path / "home" / ".cache" / "posekit" / "scenes"
    assert SceneCache().root == default_cache_dir()


# ---------------------------------------------------------------------------------------------- the README
def _readme_files() -> tuple[dict[str, str], str]:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    section = re.search(r"\n## Regression tests\n(.*?)\n## ", text, re.S)
    assert section, "README.md has no 'Regression tests' section"
    files = dict((name, body) for _, name, body in re.findall(r"```(\w+) file=(\S+)\n(.*?)```", section.group(1),
                                                              re.S))
    assert set(files) >= {"estimator.py", "suite.json", "regress.sh", "test_my_estimator.py"}, sorted(files)
    return files, section.group(1)


def _readme_env(tmp_path: Path, cache_root: str) -> dict[str, str]:
    # the README's commands as a user runs them: `posekit` and `python` from this environment, the default user
    # cache (pointed at the session's, so that the scenes are shared with the other tests)
    xdg = tmp_path / "xdg"
    (xdg / "posekit").mkdir(parents=True)
    (xdg / "posekit" / "scenes").symlink_to(cache_root)
    return dict(os.environ, PYTHONPATH=str(REPO), XDG_CACHE_HOME=str(xdg),
                PATH=str(Path(sys.executable).parent) + os.pathsep + os.environ.get("PATH", ""))


def test_readme_regression_section_runs_as_written(tmp_path, cache_root):
    files, _ = _readme_files()
    for name in ("estimator.py", "suite.json"):
        (tmp_path / name).write_text(files[name])
    env = _readme_env(tmp_path, cache_root)
    lines = [ln for ln in files["regress.sh"].splitlines() if ln.strip()]
    assert len(lines) == 3
    outcomes = []
    for line in lines:
        argv = shlex.split(line, comments=True)
        run_env = dict(env)
        while "=" in argv[0] and not argv[0].startswith("-"):
            key, _, value = argv.pop(0).partition("=")
            run_env[key] = value
        if argv[0] == "posekit":
            argv = [sys.executable, "-m", "posekit", *argv[1:]]
        elif argv[0] == "python":
            argv = [sys.executable, *argv[1:]]
        done = subprocess.run(argv, cwd=tmp_path, env=run_env, capture_output=True, text=True, timeout=300)
        said = re.search(r"#\s*exit (\d+)", line)
        assert done.returncode == (int(said.group(1)) if said else 0), f"{line}\n{done.stdout}\n{done.stderr}"
        assert "Traceback" not in done.stderr, done.stderr
        outcomes.append(done)
    passing, noisy, xml_check = outcomes
    assert "posekit regress: all 7 checks passed on 2 scenes" in passing.stderr
    failed = re.findall(r"FAIL (\S+): (\w+) = ([\d.]+) > ([\d.]+) \(max\)", noisy.stderr)
    assert ("charuco_default", "ape_rot_deg_rmse") in [(s, m) for s, m, _, _ in failed], noisy.stderr
    # 0.5 deg on every frame, about random axes: the APE rmse is about 0.5 deg
    rmse = {s: float(v) for s, m, v, _ in failed if m == "ape_rot_deg_rmse"}
    assert all(0.4 < v < 0.6 for v in rmse.values()), rmse
    assert xml_check.stdout.split() == ["9", "0"]
    ET.parse(tmp_path / "report.xml")


def test_readme_pytest_example_runs_with_the_plugin_registered_twice(pytester, monkeypatch):
    """The README's test file, with posekit.testing.plugin both in its pytest_plugins and registered through a
    ``pytest11`` entry point named as the lead will add it to pyproject.toml (a fake dist-info here): pytest
    must load it once. Two tests ask for the same scene: the session renders it once, into one cache folder."""
    files, _ = _readme_files()
    pytester.makepyfile(test_my_estimator=files["test_my_estimator.py"] + textwrap.dedent("""

        def test_same_scene_again(posekit_scene):
            assert posekit_scene("charuco_default", frames=6, size=(320, 240)).is_dir()
        """))
    site = pytester.path / "site"
    dist = site / "posekit_fake_entry_point-1.0.dist-info"
    dist.mkdir(parents=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: posekit-fake-entry-point\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[pytest11]\nposekit.testing.plugin = posekit.testing.plugin\n")
    monkeypatch.syspath_prepend(str(site))
    from importlib.metadata import entry_points

    assert "posekit.testing.plugin" in [e.name for e in entry_points(group="pytest11")]
    cache = pytester.path / "cache"  # fresh: the session renders the scene once
    result = pytester.runpytest_inprocess("-p", "no:cacheprovider", "--posekit-cache", str(cache))
    result.assert_outcomes(passed=2)
    assert len([p for p in cache.iterdir() if not p.name.startswith(".")]) == 1
