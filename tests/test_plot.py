"""posekit.plot: figures are written as PNGs of the expected size with content; orientation series are right."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.evaluate import evaluate
from posekit.plot import orientation_series, plot_errors, plot_trajectories
from posekit.pose import Pose
from posekit.trajectory import Trajectory

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def spinning(n: int = 40, rate_deg: float = 30.0, dt: float = 0.1) -> Trajectory:
    t = np.arange(n) * dt
    q = Q.from_axis_angle(np.tile([0.0, 0.0, 1.0], (n, 1)), np.deg2rad(rate_deg) * t)
    c = np.column_stack([np.cos(t), np.sin(t), 0.1 * t])
    return Trajectory(t, Pose(q, c))


def read_png(path):
    import matplotlib.image as mpimg

    assert path.read_bytes()[:8] == PNG_MAGIC
    return mpimg.imread(path)


def test_orientation_series_known_answers():
    traj = spinning(rate_deg=30.0)
    s = orientation_series(traj)
    np.testing.assert_allclose(s["yaw"], 30.0 * traj.timestamps, atol=1e-9)  # unwrapped past 180
    np.testing.assert_allclose(s["pitch"], 0, atol=1e-9)
    np.testing.assert_allclose(s["roll"], 0, atol=1e-9)
    np.testing.assert_allclose(s["angular_speed"], 30.0, rtol=1e-9)
    expect = 30.0 * traj.timestamps
    expect = np.where(expect > 180, 360 - expect, expect)
    np.testing.assert_allclose(s["angle_to_first"], expect, atol=1e-9)
    np.testing.assert_allclose(s["t_mid"], traj.timestamps[:-1] + 0.05)


def test_plot_trajectories_writes_png_with_content(tmp_path):
    rng = np.random.default_rng(31)
    a = spinning()
    b = a.replace(world_from_cam=Pose(a.quats, a.positions + rng.normal(scale=0.05, size=a.positions.shape)))
    out = plot_trajectories({"truth": a, "noisy": b}, tmp_path / "p.png", axes_every=5)
    assert out == tmp_path / "p.png"
    img = read_png(out)
    assert img.shape[:2] == (900, 1400)
    assert img[..., :3].std() > 0.05  # not a blank page
    # a list and a single trajectory are accepted too
    one = plot_trajectories(a, tmp_path / "one.png")
    two = plot_trajectories([a, b], tmp_path / "two.png")
    assert read_png(one).shape == read_png(two).shape
    assert sorted(p.name for p in tmp_path.iterdir()) == ["one.png", "p.png", "two.png"]  # no temp files left


def test_plot_errors_writes_png(tmp_path):
    rng = np.random.default_rng(32)
    ref = spinning()
    est = ref.replace(world_from_cam=Pose(ref.quats, ref.positions + rng.normal(scale=0.02, size=(40, 3))))
    res = evaluate(est, ref, align="se3")
    img = read_png(plot_errors(res, tmp_path / "e.png"))
    assert img.shape[:2] == (700, 1200) and img[..., :3].std() > 0.05


def test_plot_validation(tmp_path):
    a = spinning(n=5)
    with pytest.raises(PosekitError, match="nothing to plot"):
        plot_trajectories({}, tmp_path / "x.png")
    with pytest.raises(PosekitError, match=r"trajectories\['a'\]: expected a posekit.Trajectory"):
        plot_trajectories({"a": np.zeros(3)}, tmp_path / "x.png")
    with pytest.raises(PosekitError, match="expected a dict of label -> Trajectory"):
        plot_trajectories(42, tmp_path / "x.png")
    with pytest.raises(PosekitError, match="axes_every: expected a whole number"):
        plot_trajectories(a, tmp_path / "x.png", axes_every=0)
    with pytest.raises(PosekitError, match="is a folder"):
        plot_trajectories(a, tmp_path)
    with pytest.raises(PosekitError, match="does not exist"):
        plot_trajectories(a, tmp_path / "no" / "x.png")
    with pytest.raises(PosekitError, match="expected a posekit.evaluate.EvalResult"):
        plot_errors(a, tmp_path / "x.png")
    assert list(tmp_path.iterdir()) == []


def test_import_plot_does_not_import_matplotlib():
    code = "import sys, posekit.plot; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_yaw_is_wrapped_for_long_turns():
    # 1000 degrees of yaw in 0.5-degree steps: the panel shows (-180, 180], never an unwrapped 1000
    from posekit.plot import orientation_series

    yaw = np.radians(np.arange(0, 1000, 0.5))
    q = Q.from_axis_angle([0, 0, 1], yaw[:, None] * np.ones((1, 1)))
    traj = Trajectory(np.arange(len(yaw)) / 30.0, Pose(q.reshape(-1, 4), np.zeros((len(yaw), 3))))
    ser = orientation_series(traj)
    assert ser["yaw"].max() <= 180.0 and ser["yaw"].min() > -180.0
    want = (np.degrees(yaw) + 180.0) % 360.0 - 180.0
    want = np.where(want <= -180.0, want + 360.0, want)
    np.testing.assert_allclose(np.where(np.isclose(ser["yaw"], 180.0), -180.0, ser["yaw"]),
                               np.where(np.isclose(want, 180.0), -180.0, want), atol=1e-9)
