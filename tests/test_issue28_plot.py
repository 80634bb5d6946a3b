"""issue 28: figures for a paper — plot modes, the APE colour map, error against time / index / distance,
roll/pitch/yaw about the world's up axis, speeds that near-duplicate stamps cannot spike, PNG / PDF / SVG by the
extension, and the options ``posekit plot`` and ``posekit eval --plot`` share.

Expected values are worked by hand (a car that turns 90° in KITTI's y-down world; a spin at a known rate with two
stamps 0.1 ms apart; a straight reference with 1 m steps), or come from the files' own magic bytes.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run_main

from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.evaluate import evaluate
from posekit.io import write_trajectory
from posekit.io.registry import format_names
from posekit.plot import (
    UP_AXES,
    color_limits,
    default_up,
    error_abscissa,
    orientation_series,
    plot_errors,
    plot_evaluation,
    plot_trajectories,
    speed_pairs,
    up_frame,
)
from posekit.pose import Pose
from posekit.trajectory import Trajectory

MAGIC = {".png": b"\x89PNG\r\n\x1a\n", ".pdf": b"%PDF-", ".svg": b"<?xml"}
DATA = Path(__file__).parent / "data"


def car_kitti(n: int = 300, dt: float = 0.1) -> Trajectory:
    """A car in KITTI's world (the first camera's frame: x right, y down, z forward): 10 s straight, a 90° left
    turn (counter-clockwise seen from above, about up = −y) over 10 s, 10 s straight; 0.5 m a frame forward."""
    heading = np.clip((np.arange(n) - 100) / 100, 0, 1) * np.pi / 2
    q = Q.from_axis_angle(np.tile([0.0, -1.0, 0.0], (n, 1)), heading)
    fwd = Q.rotate(q, np.tile([0.0, 0.0, 1.0], (n, 1)))
    return Trajectory(np.arange(n) * dt, Pose(q, np.cumsum(0.5 * fwd, axis=0)))


def spin(n: int = 50, rate_deg: float = 30.0, dt: float = 0.01, near_dup_at: int | None = None) -> Trajectory:
    """A camera turning about z at ``rate_deg`` °/s on a circle, frames ``dt`` apart; with ``near_dup_at = k`` a
    frame 0.1 ms after frame k is inserted, its orientation off by 0.3° (the TUM RGB-D ground truth's pattern:
    naive differences give 0.3° / 0.1 ms = 3,000 °/s)."""
    t = np.arange(n) * dt
    ang = np.deg2rad(rate_deg) * t
    if near_dup_at is not None:
        t = np.insert(t, near_dup_at + 1, t[near_dup_at] + 1e-4)
        ang = np.insert(ang, near_dup_at + 1, ang[near_dup_at] + np.deg2rad(0.3))
    q = Q.from_axis_angle(np.tile([0.0, 0.0, 1.0], (len(t), 1)), ang)
    c = np.column_stack([np.cos(t), np.sin(t), 0.1 * t])
    return Trajectory(t, Pose(q, c))


def noisy_copy(ref: Trajectory, seed: int, scale: float = 0.05) -> Trajectory:
    rng = np.random.default_rng(seed)
    moved = ref.positions + rng.normal(scale=scale, size=ref.positions.shape)
    return ref.replace(world_from_cam=Pose(ref.quats, moved))


# ---------------------------------------------------------------------------------------------- up axis
def test_up_frame_is_a_rotation_with_z_along_up():
    for up in UP_AXES:
        A = up_frame(up)
        np.testing.assert_allclose(A @ A.T, np.eye(3), atol=0)
        assert np.linalg.det(A) == pytest.approx(1.0)
        want = np.zeros(3)
        want["xyz".index(up[-1])] = -1.0 if up.startswith("-") else 1.0
        np.testing.assert_array_equal(A[:, 2], want)
    with pytest.raises(PosekitError, match=r"up: expected one of x, -x, y, -y, z, -z, got 'w'"):
        up_frame("w")


def test_default_up_per_format():
    assert default_up("kitti") == "-y" and default_up("KITTI") == "-y" and default_up("colmap") == "-y"
    assert default_up("gltf") == "y"
    for name in ("tum", "euroc", "json", "rosbag", "nerfstudio", None):
        assert default_up(name) == "z"
    for name in format_names():  # every registered format has an up axis that up_frame takes
        up_frame(default_up(name))


def test_a_kitti_turn_shows_as_yaw_about_minus_y_and_not_about_z():
    car = car_kitti()
    s = orientation_series(car, up="-y")
    np.testing.assert_allclose(s["roll"], 0.0, atol=1e-9)
    np.testing.assert_allclose(s["pitch"], 0.0, atol=1e-9)
    heading = np.rad2deg(np.clip((np.arange(300) - 100) / 100, 0, 1) * np.pi / 2)
    np.testing.assert_allclose(s["yaw"], heading, atol=1e-9)
    # about z (the old panel) the same turn is all pitch, through the gimbal lock, and no yaw at all
    z = orientation_series(car, up="z")
    assert abs(z["pitch"][-1]) == pytest.approx(90.0, abs=1e-6) and np.abs(z["yaw"]).max() < 1e-6


@pytest.mark.parametrize("up", UP_AXES)
def test_a_turn_about_any_up_axis_is_yaw_alone(up):
    rng = np.random.default_rng(2800 + UP_AXES.index(up))
    axis = up_frame(up)[:, 2]
    yaw = rng.uniform(-170, 170, 40)
    q = Q.from_axis_angle(np.tile(axis, (40, 1)), np.deg2rad(yaw))
    s = orientation_series(Trajectory(np.arange(40.0), Pose(q, np.zeros((40, 3)))), up=up)
    np.testing.assert_allclose(s["yaw"], yaw, atol=1e-9)
    np.testing.assert_allclose(s["roll"], 0.0, atol=1e-9)
    np.testing.assert_allclose(s["pitch"], 0.0, atol=1e-9)


# ---------------------------------------------------------------------------------------------- speeds
def test_speed_pairs_step_over_near_duplicate_stamps():
    t = np.array([0.0, 0.01, 0.0101, 0.02, 0.03])
    i, j = speed_pairs(t)  # half the median spacing: 5 ms
    assert i.tolist() == [0, 1, 2, 3] and j.tolist() == [1, 3, 3, 4]
    i, j = speed_pairs(t, min_dt=0.015)
    assert i.tolist() == [0, 1, 2] and j.tolist() == [3, 4, 4]
    i, j = speed_pairs(np.arange(5.0) * 0.1, min_dt=0.1)  # a span equal to the spacing takes the next frame
    assert (j - i).tolist() == [1, 1, 1, 1]
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(PosekitError, match="min_dt: expected a positive number of seconds"):
            speed_pairs(t, min_dt=bad)
    assert [len(a) for a in speed_pairs(np.array([1.0]))] == [0, 0]


def test_no_angular_speed_spike_from_stamps_a_tenth_of_a_millisecond_apart():
    traj = spin(near_dup_at=20)
    naive = np.rad2deg(Q.angle_between(traj.quats[:-1], traj.quats[1:])) / np.diff(traj.timestamps)
    assert naive.max() > 2500  # the spike the issue saw
    s = orientation_series(traj)
    assert s["angular_speed"].max() < 70  # 30 °/s, plus the 0.3° offset over 10 ms at worst
    np.testing.assert_allclose(np.delete(s["angular_speed"], [19, 20, 21]), 30.0, rtol=1e-9)
    assert s["speed"].max() < 1.2  # the circle's 1.005 m/s
    # evenly spaced frames: the consecutive differences, as before
    even = orientation_series(spin())
    np.testing.assert_allclose(even["angular_speed"], 30.0, rtol=1e-9)
    np.testing.assert_allclose(even["t_mid"], spin().timestamps[:-1] + 0.005)


# ---------------------------------------------------------------------------------------------- colour map, axes
def test_color_limits():
    e = np.arange(101, dtype=float)
    assert color_limits(e) == (0.0, 100.0)
    assert color_limits(e, color_percentile=90) == (0.0, pytest.approx(90.0))
    assert color_limits(e, color_min=10, color_max=50) == (10.0, 50.0)
    lo, hi = color_limits(np.full(5, 2.0))
    assert lo == 2.0 and hi > 2.0
    with pytest.raises(PosekitError, match="give one of them"):
        color_limits(e, color_max=3, color_percentile=50)
    with pytest.raises(PosekitError, match=r"color_percentile: expected a percentile in \[0, 100\], got 101"):
        color_limits(e, color_percentile=101)
    with pytest.raises(PosekitError, match="the top 1 is below the bottom 5"):
        color_limits(e, color_min=5, color_max=1)


def test_error_against_time_index_and_distance():
    n = 20
    ref = Trajectory(np.arange(n) * 0.5 + 100.0, Pose(np.tile(Q.identity(), (n, 1)),
                                                       np.column_stack([np.arange(n), np.zeros(n), np.zeros(n)])))
    est = ref[3:]  # matched from the 4th reference pose on
    res = evaluate(est, ref, delta=2)
    x, xr, label = error_abscissa(res, ref, "distance")
    np.testing.assert_allclose(x, np.arange(n - 3))  # 1 m a step, from the first matched reference pose
    np.testing.assert_allclose(xr, np.arange(2, n - 3, 2))  # pairs (0, 2), (2, 4), ... (evo's), at j
    assert label == "distance along the reference [m]"
    x, xr, label = error_abscissa(res, ref, "time")
    np.testing.assert_allclose(x, 1.5 + 0.5 * np.arange(n - 3))  # seconds from the reference's first stamp
    x, xr, label = error_abscissa(res, ref, "index")
    assert x.tolist() == list(range(n - 3)) and label == "pair index"
    with pytest.raises(PosekitError, match="error_axis: expected one of time, index, distance"):
        error_abscissa(res, ref, "length")


# ---------------------------------------------------------------------------------------------- files
def test_every_figure_is_written_in_the_format_of_its_extension(tmp_path):
    ref = spin(n=60)
    est = noisy_copy(ref, 28)
    res = evaluate(est, ref, align="se3")
    writers = (lambda p: plot_trajectories({"ref": ref, "est": est}, p),
               lambda p: plot_trajectories(ref, p, mode="xy", strengths=(ref.timestamps, np.ones((60, 2)))),
               lambda p: plot_errors(res, p),
               lambda p: plot_evaluation(res, ref, p, mode="xz"))
    names = []
    for k, (write, suffix) in enumerate(zip(writers, (".pdf", ".svg", ".PDF", ".png"), strict=True)):
        out = write(tmp_path / f"f{k}{suffix}")
        assert out.read_bytes().startswith(MAGIC[suffix.lower()]), (k, suffix)
        names.append(out.name)
    # every writer, every format (the cheapest figure for the rest)
    for suffix in (".png", ".pdf", ".svg"):
        assert plot_errors(res, tmp_path / f"e{suffix}").read_bytes().startswith(MAGIC[suffix])
        names.append(f"e{suffix}")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(names)  # no temp files


def test_unknown_extension_is_a_clear_error_and_writes_nothing(tmp_path):
    ref = spin(n=10)
    res = evaluate(noisy_copy(ref, 3), ref)
    for name in ("x.jpg", "x", "x.png.bak"):
        with pytest.raises(PosekitError, match=r"unknown figure format .*; expected a path ending in .png, .pdf "
                                               r"or .svg"):
            plot_trajectories(ref, tmp_path / name)
        with pytest.raises(PosekitError, match="unknown figure format"):
            plot_evaluation(res, ref, tmp_path / name)
    assert list(tmp_path.iterdir()) == []


def test_pdf_and_svg_are_the_same_bytes_each_time(tmp_path):
    ref = spin(n=30)
    res = evaluate(noisy_copy(ref, 5), ref)
    a = plot_evaluation(res, ref, tmp_path / "a.pdf", mode="xy").read_bytes()
    assert a == plot_evaluation(res, ref, tmp_path / "b.pdf", mode="xy").read_bytes()
    a = plot_errors(res, tmp_path / "a.svg").read_bytes()
    assert a == plot_errors(res, tmp_path / "b.svg").read_bytes()


def test_evaluation_figure_has_the_colour_bar_and_the_dashed_reference(tmp_path):
    ref = spin(n=60)
    res = evaluate(noisy_copy(ref, 7), ref, align="se3")
    svg = plot_evaluation(res, ref, tmp_path / "e.svg", mode="xy", color_percentile=50,
                          labels=("my estimate", "truth")).read_text()
    for text in ("APE translation [m]", "path (xy), aligned se3", "my estimate", "truth", "RPE rotation",
                 "roll / pitch / yaw about z up", "speed", "angular speed", "x [m]", "y [m]"):
        assert f">{text}" in svg or text in svg, text
    assert "stroke-dasharray" in svg  # the reference, dashed
    # the colour bar extends past its top when the percentile cut the largest errors off
    plot_evaluation(res, ref, tmp_path / "e.png", color_max=float(np.max(res.ape.trans_m)) / 2)
    for bad, match in (({"mode": "zx"}, "mode: expected one of xy, xz, yz, xyz"),
                       ({"up": "q"}, "up: expected one of"), ({"dpi": 0}, r"dpi: expected dots per inch"),
                       ({"error_axis": "s"}, "error_axis: expected one of")):
        with pytest.raises(PosekitError, match=match):
            plot_evaluation(res, ref, tmp_path / "bad.png", **bad)
    with pytest.raises(PosekitError, match="expected a posekit.evaluate.EvalResult"):
        plot_evaluation(ref, ref, tmp_path / "bad.png")
    assert not (tmp_path / "bad.png").exists()


def test_png_size_follows_dpi(tmp_path):
    import matplotlib.image as mpimg

    ref = spin(n=20)
    img = mpimg.imread(plot_trajectories(ref, tmp_path / "a.png", dpi=50))
    assert img.shape[:2] == (450, 700)
    res = evaluate(noisy_copy(ref, 9), ref)
    img = mpimg.imread(plot_evaluation(res, ref, tmp_path / "b.png"))
    assert img.shape[:2] == (1300, 1300) and img[..., :3].std() > 0.05


# ---------------------------------------------------------------------------------------------- command line
def _pair(tmp_path: Path) -> tuple[Path, Path]:
    ref = spin(n=80)
    est = noisy_copy(ref, 11, scale=0.02)
    a, b = tmp_path / "est.tum", tmp_path / "ref.tum"
    write_trajectory(a, est)
    write_trajectory(b, ref)
    return a, b


def test_eval_plot_pdf_and_the_figure_options(tmp_path, capsys):
    est, ref = _pair(tmp_path)
    out = tmp_path / "x.pdf"
    code, _, err = run_main(["eval", str(est), str(ref), "--align", "se3", "--plot", str(out), "--plot-mode", "xy",
                             "--error-axis", "distance", "--color-percentile", "95", "--speed-min-dt", "0.02"],
                            capsys)
    assert code == 0, err
    assert out.read_bytes().startswith(b"%PDF-")
    svg = tmp_path / "x.svg"
    code, _, err = run_main(["eval", str(est), str(ref), "--plot", str(svg), "--up", "-y"], capsys)
    assert code == 0, err
    assert "about -y up" in svg.read_text() and "est.tum against ref.tum" in svg.read_text()
    # refused before any work: an unknown extension, figure options without --plot, two tops of the colour map
    for args, match in (
        (["--plot", str(tmp_path / "x.jpg")], r"--plot: .*x.jpg: unknown figure format '.jpg'"),
        (["--plot-mode", "xy"], r"--plot-mode: options of the figure; give --plot FILE too"),
        (["--plot", str(tmp_path / "y.png"), "--color-max", "1", "--color-percentile", "90"], "give one of them"),
    ):
        code, _, err = run_main(["eval", str(est), str(ref), *args], capsys)
        assert code == 2 and re.search(match, err), (args, err)
    assert not (tmp_path / "x.jpg").exists() and not (tmp_path / "y.png").exists()


def test_plot_command_modes_formats_and_against_a_reference(tmp_path, capsys):
    est, ref = _pair(tmp_path)
    for mode, suffix in (("xy", ".svg"), ("yz", ".pdf")):
        out = tmp_path / f"p_{mode}{suffix}"
        code, _, err = run_main(["plot", str(est), str(ref), "-o", str(out), "--plot-mode", mode], capsys)
        assert code == 0, err
        assert out.read_bytes().startswith(MAGIC[suffix])
    out = tmp_path / "vs.pdf"
    code, _, err = run_main(["plot", str(est), "--ref", str(ref), "--align", "se3", "-o", str(out),
                             "--color-max", "0.05"], capsys)
    assert code == 0, err
    assert out.read_bytes().startswith(b"%PDF-")
    for args, match in (
        ([str(est), "-o", str(tmp_path / "p.jpg")], "unknown figure format '.jpg'"),
        ([str(est), "-o", str(tmp_path / "p.png"), "--color-max", "1"], "--color-max: for the error figure"),
        ([str(est), "-o", str(tmp_path / "p.png"), "--align", "se3"], "--align: for a figure against a reference"),
        ([str(est), str(ref), "--ref", str(ref), "-o", str(tmp_path / "p.png")], "--ref: draws one TRAJ"),
        ([str(est), "-o", str(tmp_path / "p.png"), "--speed-min-dt", "0"], "--speed-min-dt: expected a positive"),
    ):
        code, _, err = run_main(["plot", *args], capsys)
        assert code == 2 and re.search(match, err), (args, err)
    assert not (tmp_path / "p.png").exists()


def test_plot_takes_the_up_axis_of_the_first_file_format(tmp_path, capsys, monkeypatch):
    import posekit.plot as plot_mod

    seen: list[dict] = []

    def spy(data, path, **kw):
        seen.append(kw)
        return Path(path)

    monkeypatch.setattr(plot_mod, "plot_trajectories", spy)
    car = car_kitti(n=20)
    kitti, tum = tmp_path / "car.kitti", tmp_path / "car.tum"
    write_trajectory(kitti, car, format="kitti")
    write_trajectory(tum, car)
    for args, up in (([str(kitti)], "-y"), ([str(tum)], "z"), ([str(kitti), "--up", "z"], "z"),
                     ([str(tum), "--up", "auto"], "z"), ([str(tum), "--up", "-Y"], "-y")):
        code, _, err = run_main(["plot", *args, "-o", str(tmp_path / "p.png")], capsys)
        assert code == 0, err
        assert seen[-1]["up"] == up, args


def test_batch_eval_refuses_figure_options(tmp_path, capsys):
    """A batch eval draws no figure: its options are refused (exit 2), not ignored."""
    from cli_helpers import run_main

    data = Path(__file__).parent / "data"
    folder = tmp_path / "est"
    folder.mkdir()
    (folder / "a.kitti.txt").write_bytes((data / "drive-odom_a.kitti.txt").read_bytes())
    code, _, err = run_main(["eval", str(folder), "--ref", str(data / "drive-gt.kitti.txt"), "--plot-mode", "xy"],
                            capsys)
    assert code == 2 and "--plot-mode" in err
