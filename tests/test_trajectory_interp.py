"""Tests of Trajectory.interpolate / Trajectory.resample (orientation curves + matching position curves)."""

from __future__ import annotations

import numpy as np
import pytest

import posekit.quat as Q
from posekit.errors import PosekitError
from posekit.interp import PositionCurve, RotationSpline, Slerp, Squad
from posekit.pose import Pose
from posekit.trajectory import Trajectory

METHODS = {"slerp": (Slerp, "linear"), "squad": (Squad, "hermite"), "spline": (RotationSpline, "natural")}


def random_trajectory(rng, n, jitter=0.5, step=0.5):
    times = 10.0 + np.cumsum(1.0 + jitter * rng.uniform(-1, 1, n)) / 30.0
    q = Q.multiply(Q.random((), rng), Q.from_rotvec(np.cumsum(rng.normal(scale=step, size=(n, 3)), axis=0)))
    positions = np.cumsum(rng.normal(scale=0.1, size=(n, 3)), axis=0)
    return Trajectory(times, Pose(q, positions))


def test_slerp_method_against_pycolmap():
    """pycolmap.interpolate_camera_poses slerps the cam_from_world rotation (which is the inverse of slerping
    world_from_cam: slerp commutes with inversion) and interpolates the cam_from_world *translation* linearly,
    which is not the linear path of the camera centre that posekit takes."""
    import pycolmap

    rng = np.random.default_rng(0)
    n = 2001
    traj = Trajectory(np.arange(n) * 0.5, Pose(Q.random(n, rng), rng.normal(size=(n, 3))))
    s = rng.random(n - 1)
    query = traj.timestamps[:-1] + 0.5 * s
    ours = traj.interpolate(query, method="slerp")
    cam_from_world = traj.cam_from_world.to_pycolmap()
    rot, trans = [], []
    for k in range(n - 1):
        r = pycolmap.interpolate_camera_poses(cam_from_world[k], cam_from_world[k + 1], float(s[k]))
        rot.append(np.asarray(r.rotation.quat))
        trans.append(np.asarray(r.translation))
    colmap_q = Q.from_xyzw(np.array(rot))
    colmap_t = np.array(trans)
    # rotation: the same, to 1e-10 (up to the sign of the quaternion)
    ours_cw = ours.cam_from_world
    assert float(Q.angle_between(ours_cw.quat, colmap_q).max()) < 1e-10
    np.testing.assert_allclose(np.abs(np.sum(ours_cw.quat * colmap_q, axis=-1)), 1.0, atol=1e-12)
    # what pycolmap computes for the translation: linear in t_cw
    t_cw = traj.cam_from_world.translation
    np.testing.assert_allclose(colmap_t, (1 - s)[:, None] * t_cw[:-1] + s[:, None] * t_cw[1:], atol=1e-12)
    # posekit: linear in the camera centre
    c = traj.positions
    np.testing.assert_allclose(ours.positions, (1 - s)[:, None] * c[:-1] + s[:, None] * c[1:], atol=1e-12)
    # the two differ in general ...
    assert np.abs(ours_cw.translation - colmap_t).max() > 1e-2
    # ... and agree when the orientation does not change (then t_cw = -R c is linear in c)
    still = Trajectory(traj.timestamps, Pose(np.broadcast_to(traj.quats[0], (n, 4)), traj.positions))
    mine = still.interpolate(query, method="slerp").cam_from_world
    cfw = still.cam_from_world.to_pycolmap()
    theirs = np.array(
        [np.asarray(pycolmap.interpolate_camera_poses(cfw[k], cfw[k + 1], float(s[k])).translation) for k in range(50)]
    )
    np.testing.assert_allclose(mine.translation[:50], theirs, atol=1e-10)


@pytest.mark.parametrize("method", sorted(METHODS))
def test_interpolate_uses_the_matching_curves(method):
    rng = np.random.default_rng(1)
    traj = random_trajectory(rng, 40)
    query = np.sort(rng.uniform(traj.timestamps[0], traj.timestamps[-1], 300))
    out = traj.interpolate(query, method=method)
    assert isinstance(out, Trajectory) and len(out) == 300
    np.testing.assert_array_equal(out.timestamps, query)
    cls, kind = METHODS[method]
    np.testing.assert_allclose(out.quats, cls(traj.timestamps, traj.quats)(query), atol=1e-15)
    np.testing.assert_allclose(out.positions, PositionCurve(traj.timestamps, traj.positions, kind)(query), atol=1e-15)
    # through the keys
    keys = traj.interpolate(traj.timestamps, method=method)
    assert float(Q.angle_between(keys.quats, traj.quats).max()) < 1e-12
    np.testing.assert_allclose(keys.positions, traj.positions, atol=1e-12)


def test_interpolate_smoothness_of_positions():
    """Finite-difference velocity of the interpolated centres on either side of each interior key: the two
    one-sided estimates (at key -/+ 1.5 eps) differ by at most 3 eps max|acceleration| plus rounding for a C1
    curve, by the size of the velocity change for the piecewise-linear one."""
    rng = np.random.default_rng(2)
    traj = random_trajectory(rng, 30, jitter=0.7)
    inner = traj.timestamps[1:-1]
    eps = 1e-6
    dense = np.linspace(traj.timestamps[0], traj.timestamps[-1], 20001)
    for method, (_, kind) in METHODS.items():
        before = traj.interpolate(np.stack([inner - 2 * eps, inner - eps], 1).ravel(), method).positions
        after = traj.interpolate(np.stack([inner + eps, inner + 2 * eps], 1).ravel(), method).positions
        jump = np.abs((after[1::2] - after[0::2]) / eps - (before[1::2] - before[0::2]) / eps).max()
        acc = np.abs(PositionCurve(traj.timestamps, traj.positions, kind)(dense, derivative=2)).max()
        if method == "slerp":
            assert jump > 1e-1  # piecewise linear: the velocity jumps
        else:
            assert jump < 4 * eps * acc + 1e-6  # C1 cubic Hermite, C2 spline


def test_interpolate_drops_per_frame_data_and_validates():
    rng = np.random.default_rng(3)
    base = random_trajectory(rng, 6)
    traj = base.replace(
        covariance=np.broadcast_to(np.eye(6), (6, 6, 6)), names=[f"{i}.png" for i in range(6)],
        extras={"n_corners": np.arange(6)},
    )
    out = traj.interpolate(traj.timestamps[:3] + 0.001)
    assert out.covariance is None and out.names is None and out.extras == {}
    with pytest.raises(PosekitError, match=r"method: expected one of \['slerp', 'spline', 'squad'\], got 'cubic'"):
        traj.interpolate(traj.timestamps, method="cubic")
    with pytest.raises(PosekitError, match=r"query_times: .* is outside the key range"):
        traj.interpolate([traj.timestamps[-1] + 1.0])
    with pytest.raises(ValueError, match=r"query_times: must be strictly increasing; duplicate time at index 1"):
        traj.interpolate([traj.timestamps[1], traj.timestamps[1]])
    with pytest.raises(PosekitError, match=r"needs a trajectory of at least 2 frames, got 1"):
        traj[:1].interpolate(traj.timestamps[:1])
    ext = traj.interpolate([traj.timestamps[0] - 0.01, traj.timestamps[-1] + 0.01], method="slerp", extrapolate=True)
    assert np.isfinite(ext.positions).all()
    # linear extrapolation of the centre along the end segments
    c, t = traj.positions, traj.timestamps
    np.testing.assert_allclose(ext.positions[1], c[-1] + 0.01 * (c[-1] - c[-2]) / (t[-1] - t[-2]), atol=1e-12)


def test_resample():
    rng = np.random.default_rng(4)
    traj = random_trajectory(rng, 50)
    t0, t1 = traj.timestamps[0], traj.timestamps[-1]
    for fps in (7.0, 30, 120.5):
        out = traj.resample(fps)
        k = np.arange(len(out))
        np.testing.assert_allclose(out.timestamps, t0 + k / fps, atol=1e-12)
        assert out.timestamps[-1] <= t1 and t1 - out.timestamps[-1] < 1 / fps
        assert len(out) == int(np.floor((t1 - t0) * fps + 1e-9)) + 1
        np.testing.assert_allclose(out.quats, Squad(traj.timestamps, traj.quats)(out.timestamps), atol=1e-15)
    # an exact multiple of the frame period reaches the last timestamp
    even = Trajectory(np.linspace(0.0, 2.0, 5), Pose(Q.random(5, rng), rng.normal(size=(5, 3))))
    out = even.resample(10, method="spline")
    assert len(out) == 21 and out.timestamps[-1] == 2.0
    assert float(Q.angle_between(out.quats[::5], even.quats).max()) < 1e-12
    for bad in (0, -5.0, np.nan, np.inf, "fast", True):
        with pytest.raises(PosekitError, match=r"fps: expected a positive"):
            traj.resample(bad)
    with pytest.raises(PosekitError, match=r"method"):
        traj.resample(30, method="linear")
