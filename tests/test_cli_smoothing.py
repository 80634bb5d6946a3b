"""The `posekit smooth`, `posekit average` and `posekit demo` commands: help with an example, end to end through
subprocess, one JSON object with --json, exit status 2 with a one-line error on bad input (no output left),
refusal of output == input."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run_main, run_posekit
from click.testing import CliRunner

from posekit import quat as Q
from posekit.cli import cli
from posekit.io import read_trajectory, write_trajectory
from posekit.pose import Pose
from posekit.trajectory import Trajectory


def _truth(n: int, seed: int) -> Trajectory:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 30.0 + rng.uniform(-0.2, 0.2, n) / 30.0
    t[0] = 0.0
    s = 2 * np.pi * t
    rv = np.column_stack([0.3 * np.sin(0.07 * s), 0.2 * np.sin(0.05 * s + 1), 0.25 * np.cos(0.06 * s)])
    c = np.column_stack([0.2 * np.sin(0.05 * s), 0.1 * np.cos(0.04 * s), 0.05 * t])
    return Trajectory(t, Pose(Q.from_rotvec(rv), c))


def _noisy(
    truth: Trajectory, seed: int, rot_deg: float = 1.0, pos_m: float = 0.005, outlier: bool = True
) -> Trajectory:
    rng = np.random.default_rng(seed)
    n = len(truth)
    q = Q.multiply(Q.from_rotvec(rng.normal(0, np.deg2rad(rot_deg) / math.sqrt(3), (n, 3))), truth.quats)
    if outlier:
        q[n // 3] = Q.multiply(Q.from_rotvec([0.0, np.deg2rad(15.0), 0.0]), q[n // 3])  # one outlier frame
    q *= np.where(rng.random(n) < 0.5, -1.0, 1.0)[:, None]
    return Trajectory(truth.timestamps, Pose(q, truth.positions + rng.normal(0, pos_m / math.sqrt(3), (n, 3))))


def _rms_deg(a: Trajectory, b: Trajectory) -> float:
    return float(np.sqrt(np.mean(np.rad2deg(Q.angle_between(a.quats, b.quats)) ** 2)))


@pytest.fixture()
def noisy_files(tmp_path: Path) -> tuple[Path, Path, Trajectory]:
    truth = _truth(300, seed=1)
    write_trajectory(tmp_path / "truth.tum", truth)
    write_trajectory(tmp_path / "noisy.tum", _noisy(truth, seed=2))
    return tmp_path / "noisy.tum", tmp_path / "truth.tum", truth


# ---------------------------------------------------------------------------------------------- help
@pytest.mark.parametrize("name", ["smooth", "average", "demo"])
def test_help_has_an_example(name: str) -> None:
    result = CliRunner().invoke(cli, [name, "--help"])
    assert result.exit_code == 0, result.output
    assert "Example" in result.output and f"posekit {name}" in result.output


# ---------------------------------------------------------------------------------------------- smooth
def test_smooth_end_to_end_with_json(noisy_files, tmp_path: Path) -> None:
    noisy_path, _, truth = noisy_files
    res = run_posekit("smooth", str(noisy_path), "-o", "smooth.tum", "--json", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    lines = res.stdout.strip().splitlines()
    assert len(lines) == 1
    d = json.loads(lines[0])
    assert d["method"] == "spline" and d["frames"] == 300 and d["output"] == "smooth.tum"
    assert d["outliers"] == [100]
    assert d["strength_s"] > 0 and d["roughness_after"]["rotation_rad_s2"] < d["roughness_before"]["rotation_rad_s2"]
    out = read_trajectory(tmp_path / "smooth.tum")
    noisy = read_trajectory(noisy_path)
    np.testing.assert_allclose(out.timestamps, noisy.timestamps, atol=1e-9)
    assert _rms_deg(out, truth) < _rms_deg(noisy, truth) / 4


def test_smooth_methods_fps_plot_and_summary(noisy_files, tmp_path: Path, capsys) -> None:
    noisy_path, _, truth = noisy_files
    for method in ("window", "squad"):
        code, out, err = run_main(["smooth", str(noisy_path), "-o", str(tmp_path / f"{method}.tum"), "--method",
                                   method, "--strength", "0.3"], capsys)
        assert code == 0, err
        assert f"{method}, strength 0.3 s" in err and out == ""
        assert _rms_deg(read_trajectory(tmp_path / f"{method}.tum"), truth) < 0.5
    code, out, err = run_main(["smooth", str(noisy_path), "-o", str(tmp_path / "r.tum"), "--fps", "10", "--plot",
                               str(tmp_path / "r.png"), "--quiet"], capsys)
    assert code == 0, err
    assert err == "" and out == ""
    r = read_trajectory(tmp_path / "r.tum")
    np.testing.assert_allclose(np.diff(r.timestamps), 0.1, atol=1e-6)
    assert (tmp_path / "r.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_smooth_reports_the_strength_per_frame_in_json_the_output_and_the_plot(noisy_files, tmp_path: Path,
                                                                             capsys) -> None:
    """Issue 15: --json carries a strength per input frame, a posekit JSON output carries them as columns with the
    posterior covariance (TUM has no room for either: the posterior is not computed for it), --plot draws them."""
    noisy_path, _, _ = noisy_files
    code, out, err = run_main(["smooth", str(noisy_path), "-o", str(tmp_path / "s.json"), "--json", "--plot",
                               str(tmp_path / "s.png")], capsys)
    assert code == 0, err
    d = json.loads(out)
    rot, pos = d["strength_per_frame_s"]["rotation"], d["strength_per_frame_s"]["position"]
    assert len(rot) == len(pos) == 300 and all(v > 0 for v in rot + pos)
    assert d["strength_range_s"]["rotation"] == [min(rot), max(rot)]
    assert d["strength_s"] == pytest.approx(float(np.median(rot)))
    saved = read_trajectory(tmp_path / "s.json")
    np.testing.assert_allclose(saved.extras["strength_rotation_s"], rot, rtol=1e-15)
    np.testing.assert_allclose(saved.extras["strength_position_s"], pos, rtol=1e-15)
    assert saved.covariance is not None and saved.covariance.shape == (300, 6, 6)
    assert (tmp_path / "s.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    code, _, err = run_main(["smooth", str(noisy_path), "-o", str(tmp_path / "s.tum"), "--quiet"], capsys)
    assert code == 0, err
    tum = read_trajectory(tmp_path / "s.tum")
    np.testing.assert_allclose(tum.positions, saved.positions, atol=1e-9)  # the same path, without the posterior


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--strength", "-1"], "--strength: expected a positive number of seconds, got -1.0"),
        (["--fps", "0"], "--fps: expected a positive frame rate, got 0.0"),
        (["--json", "-o", "-"], "the trajectory and --json cannot both go to stdout"),
        (["--plot", "OUT"], "--plot: .* is the same file as the output"),
        (["--method", "window", "--loss", "tukey"], "loss: loss 'tukey' does not go with method 'window'"),
    ],
)
def test_smooth_bad_options_exit_2(noisy_files, tmp_path: Path, capsys, args: list[str], message: str) -> None:
    noisy_path, _, _ = noisy_files
    out = tmp_path / "o.tum"
    default_out = [] if "-o" in args else ["-o", str(out)]  # -o given twice is an error of its own
    argv = ["smooth", str(noisy_path), *default_out] + [str(out) if a == "OUT" else a for a in args]
    code, stdout, err = run_main(argv, capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and re.search(message, err), err
    assert err.startswith("posekit smooth: error: ")
    assert not out.exists()


def test_smooth_refuses_to_overwrite_its_input_and_reports_bad_files(noisy_files, tmp_path: Path, capsys) -> None:
    noisy_path, _, _ = noisy_files
    before = noisy_path.read_bytes()
    code, _, err = run_main(["smooth", str(noisy_path), "-o", str(noisy_path)], capsys)
    assert code == 2 and "output is the same file as the input" in err
    assert noisy_path.read_bytes() == before
    bad = tmp_path / "bad.tum"
    bad.write_text("0.0 0 0 0 0 0 0 1\n0.1 0 0 zero 0 0 0 1\n")
    code, _, err = run_main(["smooth", str(bad), "-o", str(tmp_path / "x.tum")], capsys)
    assert code == 2 and "bad.tum:2:" in err and "zero" in err
    assert len(err.strip().splitlines()) == 1
    code, _, err = run_main(["smooth", str(tmp_path / "missing.tum"), "-o", str(tmp_path / "x.tum")], capsys)
    assert code == 2 and "missing.tum" in err
    assert not (tmp_path / "x.tum").exists()


def test_smooth_static_camera_json_has_null_strength(tmp_path: Path, capsys) -> None:
    rng = np.random.default_rng(7)
    n = 200
    q = Q.multiply(Q.from_rotvec(rng.normal(0, 0.01, (n, 3))), Q.from_rotvec([0.1, 0.2, 0.3]))
    write_trajectory(tmp_path / "static.tum", Trajectory(np.arange(n) / 30.0, Pose(q, rng.normal(0, 0.001, (n, 3)))))
    code, out, err = run_main(["smooth", str(tmp_path / "static.tum"), "-o", str(tmp_path / "s.tum"), "--json"], capsys)
    assert code == 0, err
    d = json.loads(out)
    assert d["strength_s"] is None and d["strength_position_s"] is None
    s = read_trajectory(tmp_path / "s.tum")
    assert np.rad2deg(Q.angle_between(s.quats[0], s.quats)).max() < 1e-6


def test_smooth_reads_stdin_and_writes_stdout(noisy_files, tmp_path: Path) -> None:
    noisy_path, _, truth = noisy_files
    res = run_posekit("smooth", "-", "-o", "-", "--quiet", cwd=tmp_path, stdin=noisy_path.read_text())
    assert res.returncode == 0, res.stderr
    (tmp_path / "piped.tum").write_text(res.stdout)
    assert _rms_deg(read_trajectory(tmp_path / "piped.tum"), truth) < 0.3


# ---------------------------------------------------------------------------------------------- average
def test_average_resamples_at_the_reference_times_and_beats_each_input(tmp_path: Path, capsys) -> None:
    truth = _truth(200, seed=5)
    paths = []
    for k in range(3):
        est = _noisy(truth, seed=10 + k, outlier=False)
        shifted = est.replace(timestamps=est.timestamps + 0.002 * (k - 1))  # clocks 2 ms apart
        if k == 2:
            shifted = shifted[np.arange(200) % 10 != 0]  # this one misses every tenth frame
        paths.append(tmp_path / f"est{k}.tum")
        write_trajectory(paths[-1], shifted)
    code, out, err = run_main(["average", *map(str, paths), "-o", str(tmp_path / "mean.tum"),
                               "--method", "robust", "--json"], capsys)
    assert code == 0, err
    d = json.loads(out)
    # at the first input's times: the second starts 2 ms later, the third 2 ms later still and misses its frame 0
    assert d["frames"] == 200 and d["frames_in_all"] == 198 and d["members"] == [200, 199, 198]
    assert d["method"] == "robust" and d["loss"] == "cauchy"
    mean = read_trajectory(tmp_path / "mean.tum")
    np.testing.assert_allclose(mean.timestamps, truth.timestamps, atol=2e-3)
    err_mean = _rms_deg(mean, truth)
    for p in paths[:2]:
        assert err_mean < 0.75 * _rms_deg(read_trajectory(p), truth)
    # only the frames every input has
    code, out, err = run_main(["average", *map(str, paths), "-o", str(tmp_path / "all.tum"),
                               "--require-all", "--json"], capsys)
    assert code == 0, err
    assert json.loads(out)["frames"] == 198
    # a gap limit below the frame interval interpolates nothing: the clocks 2 ms apart never meet
    code, out, err = run_main(["average", *map(str, paths), "-o", str(tmp_path / "none.tum"), "--max-gap",
                               "0.001", "--require-all"], capsys)
    assert code == 2 and "no common time has a pose from all 3 used inputs" in err
    assert not (tmp_path / "none.tum").exists()


def test_average_bad_input_exit_2(tmp_path: Path, capsys) -> None:
    truth = _truth(20, seed=6)
    write_trajectory(tmp_path / "a.tum", truth)
    code, _, err = run_main(["average", str(tmp_path / "a.tum"), "-o", str(tmp_path / "a.tum")], capsys)
    assert code == 2 and "output is the same file as the input" in err
    code, _, err = run_main(["average", str(tmp_path / "a.tum"), "-o", str(tmp_path / "b.tum"), "--max-gap", "-1"],
                            capsys)
    assert code == 2 and "--max-gap: expected a positive number of seconds, got -1.0" in err
    code, _, err = run_main(["average", str(tmp_path / "a.tum"), "-o", str(tmp_path / "b.tum"), "--method", "mode"],
                            capsys)
    assert code == 2 and "mode" in err
    code, _, err = run_main(["average", str(tmp_path / "a.tum"), "-o", str(tmp_path / "b.tum"), "--loss", "huber"],
                            capsys)
    assert code == 2 and "--loss applies to --method robust, not --method markley" in err
    assert not (tmp_path / "b.tum").exists()


def test_average_loss_option_reaches_the_estimator(tmp_path: Path, capsys) -> None:
    """A coherent wrong estimate in one of three inputs: huber is pulled towards it, cauchy is not."""
    truth = _truth(60, seed=7)
    paths = []
    for k in range(3):
        est = _noisy(truth, seed=20 + k, outlier=False)
        if k == 0:  # one input 20 degrees off everywhere (a wrong calibration, say)
            est = est.replace(world_from_cam=Pose(Q.multiply(Q.from_rotvec([0.0, 0.0, np.deg2rad(20.0)]),
                                                               est.quats), est.positions))
        paths.append(tmp_path / f"e{k}.tum")
        write_trajectory(paths[-1], est)
    code, _, err = run_main(["average", *map(str, paths[1:]), "-o", str(tmp_path / "good.tum")], capsys)
    assert code == 0, err
    good = read_trajectory(tmp_path / "good.tum")  # the mean of the two right inputs
    off = {}
    for loss in ("cauchy", "huber"):
        code, out, err = run_main(["average", *map(str, paths), "-o", str(tmp_path / f"{loss}.tum"), "--method",
                                   "robust", "--loss", loss, "--keep-outliers", "--json"], capsys)
        assert code == 0, err
        assert json.loads(out)["loss"] == loss
        off[loss] = _rms_deg(read_trajectory(tmp_path / f"{loss}.tum"), good)
    assert off["cauchy"] < 0.2 and off["huber"] > 3 * off["cauchy"], off  # measured: 0.09 and 0.62 deg


# ---------------------------------------------------------------------------------------------- demo
def test_demo_end_to_end(tmp_path: Path) -> None:
    res = run_posekit("demo", "-o", "out", "--quiet", cwd=tmp_path, timeout=120)
    assert res.returncode == 0, res.stderr
    text = res.stdout
    rows = {m.group(1): (float(m.group(2)), float(m.group(3)), float(m.group(4)))
            for m in re.finditer(r"^(rotation RMSE \(deg\)|position RMSE \(mm\))\s+([\d.]+)\s+([\d.]+)\s+([\d.]+)x$",
                                 text, re.M)}
    assert set(rows) == {"rotation RMSE (deg)", "position RMSE (mm)"}, text
    for raw, smoothed, gain in rows.values():
        assert smoothed < raw and gain >= 2.0
        assert gain == pytest.approx(raw / smoothed, rel=0.02)
    for name in ("estimate.json", "smoothed.json", "trajectories.png", "errors_raw.png", "errors_smoothed.png",
                 "scene/groundtruth.tum", "scene/scene.json"):
        assert (tmp_path / "out" / name).is_file(), name
        if not name.startswith("scene/"):
            assert f"out/{name}" in text
    smoothed = read_trajectory(tmp_path / "out" / "smoothed.json")
    raw = read_trajectory(tmp_path / "out" / "estimate.json")
    assert raw.covariance is not None and len(smoothed) == len(raw)


def test_smooth_refuses_an_unknown_figure_format_before_writing(tmp_path, capsys):
    """`smooth --plot p.jpg`: exit 2 naming the extension, and no output written."""
    src = Path(__file__).parent / "data" / "nerf_fixture_truth.tum"
    out = tmp_path / "s.tum"
    code, _, err = run_main(["smooth", str(src), "-o", str(out), "--plot", str(tmp_path / "p.jpg")], capsys)
    assert code == 2
    assert "--plot" in err and ".jpg" in err
    assert not out.exists()
