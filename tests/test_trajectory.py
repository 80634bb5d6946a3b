"""posekit.trajectory: the Trajectory container, checked against hand-derived answers.

Each value asserted here comes from outside the code under test: a closed form worked out by hand in the
comment beside it (a natural cubic spline through three points, a Catmull-Rom Hermite that reproduces a
quadratic, a camera centre ``−Rᵀt``), a selection done with plain numpy indexing, or an invariant.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from contract_helpers import z_rotations

from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.pose import Pose
from posekit.trajectory import MAX_RESAMPLED, Trajectory, TrajectoryView, as_trajectory


def _traj(n: int = 4, seed: int = 0, **kwargs) -> Trajectory:
    rng = np.random.default_rng(seed)
    q = Q.canonical(Q.random(n, rng))
    return Trajectory.from_arrays(np.arange(n, dtype=float) * 0.5, q, rng.normal(size=(n, 3)), **kwargs)


# ---------------------------------------------------------------- construction and validation
def test_pose_type_and_batch_shape_are_checked_by_name():
    with pytest.raises(PosekitError, match=r"world_from_cam: expected a posekit.Pose, got list"):
        Trajectory([0.0, 1.0], [[1, 0, 0, 0], [1, 0, 0, 0]])
    pose = Pose(Q.identity(3), np.zeros((3, 3)))
    with pytest.raises(PosekitError, match=r"expected batch shape \(2,\) to match the timestamps, got \(3,\)"):
        Trajectory([0.0, 1.0], pose)


def test_covariance_shape_values_and_finiteness():
    n = 3
    with pytest.raises(PosekitError, match=r"covariance: expected shape \(3, 6, 6\), got \(3, 6\)"):
        _traj(n, covariance=np.zeros((n, 6)))
    bad = np.tile(np.eye(6), (n, 1, 1))
    bad[1, 2, 2] = np.nan
    with pytest.raises(PosekitError, match="covariance"):
        _traj(n, covariance=bad)
    ints = np.tile(np.eye(6, dtype=np.int64) * 2, (n, 1, 1))
    tr = _traj(n, covariance=ints)
    assert tr.covariance is not None and tr.covariance.dtype == np.float64
    np.testing.assert_array_equal(tr.covariance, ints.astype(float))


def test_names_and_extras_are_checked_and_normalised():
    with pytest.raises(PosekitError, match=r"names: expected 3 names, got 2"):
        _traj(3, names=["a", "b"])
    tr = _traj(3, names=[10, 11, 12], extras={5: [1, 2, 3]})
    assert tr.names == ["10", "11", "12"]
    assert list(tr.extras) == ["5"]
    np.testing.assert_array_equal(tr.extras["5"], [1, 2, 3])
    with pytest.raises(PosekitError, match=r"extras\['k'\]: expected first dimension 3, got shape \(2,\)"):
        _traj(3, extras={"k": [1, 2]})
    with pytest.raises(PosekitError, match=r"extras\['s'\]: expected first dimension 3, got shape \(\)"):
        _traj(3, extras={"s": 7.0})
    assert _traj(2).names is None and _traj(2).extras == {} and _traj(2).covariance is None


def test_has_times_is_a_bool():
    assert _traj(2).has_times is True
    tr = _traj(2, has_times=0)
    assert tr.has_times is False and type(tr.has_times) is bool


def test_from_cam_from_world_stores_the_inverse():
    # cam_from_world: R = 90° about z, t = (1, 2, 3). The camera centre is −Rᵀ t; Rᵀ maps (x, y, z) to (y, −x, z),
    # so −Rᵀ t = −(2, −1, 3) = (−2, 1, −3); world_from_cam's rotation is Rᵀ: −90° about z.
    cfw = Pose(z_rotations([90.0]), [[1.0, 2.0, 3.0]])
    tr = Trajectory.from_cam_from_world([0.0], cfw)
    np.testing.assert_allclose(tr.positions, [[-2.0, 1.0, -3.0]], atol=1e-15)
    assert Q.angle_between(tr.quats, z_rotations([-90.0]))[0] < 1e-12
    np.testing.assert_allclose(tr.cam_from_world.translation, [[1.0, 2.0, 3.0]], atol=1e-15)


def test_views_and_duration():
    q = z_rotations([0.0, 10.0, 20.0])
    p = np.arange(9.0).reshape(3, 3)
    tr = Trajectory.from_arrays([1.0, 1.5, 4.25], q, p)
    np.testing.assert_allclose(tr.quats, q, atol=1e-15)  # Pose normalises: equal to the last bit or so
    np.testing.assert_array_equal(tr.positions, p)
    assert tr.duration == 3.25 and isinstance(tr.duration, float)
    assert len(tr) == 3


# ---------------------------------------------------------------- selection and copies
def test_getitem_selects_every_field_the_same_way():
    n = 5
    cov = np.arange(n * 36, dtype=float).reshape(n, 6, 6)
    tr = _traj(n, covariance=cov, names=list("abcde"), extras={"e": np.arange(n) * 10}, has_times=False)
    for index, rows in [(1, [1]), (-1, [4]), (-2, [3]), (slice(1, 4), [1, 2, 3]), (np.array([0, 3]), [0, 3]),
                        (np.array([True, False, True, False, False]), [0, 2]), (np.int64(2), [2])]:
        sub = tr[index]
        assert isinstance(sub, Trajectory)
        np.testing.assert_array_equal(sub.timestamps, tr.timestamps[rows])
        np.testing.assert_array_equal(sub.quats, tr.quats[rows])
        np.testing.assert_array_equal(sub.positions, tr.positions[rows])
        np.testing.assert_array_equal(sub.covariance, cov[rows])
        assert sub.names == [list("abcde")[i] for i in rows]
        np.testing.assert_array_equal(sub.extras["e"], np.array(rows) * 10)
        assert sub.has_times is False


def test_replace_copies_and_refuses_unknown_fields():
    tr = _traj(3, names=["x", "y", "z"])
    moved = tr.replace(timestamps=tr.timestamps + 100.0)
    np.testing.assert_array_equal(moved.timestamps, [100.0, 100.5, 101.0])
    np.testing.assert_array_equal(tr.timestamps, [0.0, 0.5, 1.0])  # the original is untouched
    assert moved.names == ["x", "y", "z"] and moved.has_times is True
    np.testing.assert_array_equal(moved.quats, tr.quats)
    assert tr.replace(has_times=False).has_times is False
    with pytest.raises(PosekitError, match=r"replace: unknown field\(s\) \['colour', 'size'\]"):
        tr.replace(size=1, colour=2)


def test_unwrapped_puts_neighbours_in_one_hemisphere():
    q = z_rotations([0.0, 30.0, 60.0, 90.0])
    flipped = q * np.array([1, -1, 1, -1])[:, None]
    tr = Trajectory.from_arrays(np.arange(4.0), flipped, np.ones((4, 3)))
    un = tr.unwrapped()
    np.testing.assert_allclose(un.quats, q, atol=0)  # the first sign is kept, the others follow it
    np.testing.assert_array_equal(un.positions, np.ones((4, 3)))
    np.testing.assert_array_equal(tr.quats, flipped)


# ---------------------------------------------------------------- interpolation
def test_interpolate_checks_method_length_and_range():
    tr = _traj(3)
    with pytest.raises(PosekitError, match=r"method: expected one of \['slerp', 'spline', 'squad'\], got 'cubic'"):
        tr.interpolate([0.1], method="cubic")
    with pytest.raises(PosekitError, match="method: expected one of"):
        tr.interpolate([0.1], method=3)  # type: ignore[arg-type]
    with pytest.raises(PosekitError, match=r"interpolate: needs a trajectory of at least 2 frames, got 1"):
        tr[:1].interpolate([0.0])
    for method in ("slerp", "squad", "spline"):
        with pytest.raises(PosekitError):
            tr.interpolate([1.5], method=method)
    with pytest.raises(PosekitError, match="query_times"):
        tr.interpolate([0.5, 0.2])


@pytest.mark.parametrize("method", ["slerp", "squad", "spline"])
def test_interpolate_reproduces_the_knots_and_drops_per_frame_data(method):
    tr = _traj(5, covariance=np.tile(np.eye(6), (5, 1, 1)), names=list("abcde"), extras={"e": np.arange(5)})
    out = tr.interpolate(tr.timestamps, method=method)
    assert Q.angle_between(out.quats, tr.quats).max() < 1e-9
    np.testing.assert_allclose(out.positions, tr.positions, atol=1e-12)
    assert out.covariance is None and out.names is None and out.extras == {}


def test_slerp_halves_the_angle_and_interpolates_centres_linearly():
    tr = Trajectory.from_arrays([0.0, 2.0], z_rotations([0.0, 80.0]), [[0.0, 0.0, 0.0], [4.0, -2.0, 6.0]])
    out = tr.interpolate([0.5, 1.0], method="slerp")
    assert Q.angle_between(out.quats, z_rotations([20.0, 40.0])).max() < 1e-12
    np.testing.assert_allclose(out.positions, [[1.0, -0.5, 1.5], [2.0, -1.0, 3.0]], atol=1e-14)


def test_squad_centres_are_catmull_rom_with_chord_slopes_at_the_ends():
    # c(t) = t² at t = 0, 1, 2, 3. Inside, the tangent (c[k+1] − c[k−1]) / 2 is the exact derivative 2t, so the
    # Hermite cubic on [1, 2] reproduces t²: c(1.5) = 2.25. On [0, 1] the end tangent is the chord slope 1 and the
    # inner one is 2: the Hermite basis at s = ½ (h00 = h01 = ½, h10 = ⅛, h11 = −⅛) gives ½·1 + ⅛·1 − ⅛·2 = 0.375.
    t = np.arange(4.0)
    p = np.stack([t * t, np.zeros(4), -(t * t)], -1)
    tr = Trajectory.from_arrays(t, Q.identity(4), p)
    out = tr.interpolate([0.5, 1.5], method="squad")
    np.testing.assert_allclose(out.positions[:, 0], [0.375, 2.25], atol=1e-14)
    np.testing.assert_allclose(out.positions[:, 2], [-0.375, -2.25], atol=1e-14)


def test_spline_centres_are_the_natural_cubic_spline():
    # Through (0, 0), (1, 1), (2, 0) with zero end curvature: M0 = M2 = 0 and M0 + 4 M1 + M2 = 6 (0 − 2 + 0), so
    # M1 = −3; at t = ½: ½·0 + ½·1 + ((½)³ − ½) M1 / 6 = 0.5 + 0.1875 = 0.6875.
    tr = Trajectory.from_arrays([0.0, 1.0, 2.0], Q.identity(3), [[0, 0, 0], [1, 0, 0], [0, 0, 0]])
    out = tr.interpolate([0.5, 1.5], method="spline")
    np.testing.assert_allclose(out.positions[:, 0], [0.6875, 0.6875], atol=1e-14)


def test_extrapolate_continues_the_end_intervals():
    tr = Trajectory.from_arrays([0.0, 1.0], z_rotations([0.0, 10.0]), [[0.0, 0, 0], [1.0, 0, 0]])
    out = tr.interpolate([1.5, 2.0], method="slerp", extrapolate=True)
    np.testing.assert_allclose(out.positions[:, 0], [1.5, 2.0], atol=1e-14)
    assert Q.angle_between(out.quats, z_rotations([15.0, 20.0])).max() < 1e-12


# ---------------------------------------------------------------- resampling
@pytest.mark.parametrize("fps", [0, -1.0, float("nan"), float("inf"), True])
def test_resample_refuses_a_bad_rate(fps):
    with pytest.raises(PosekitError, match=r"fps: expected a positive finite number of frames per second"):
        _traj(3).resample(fps)


@pytest.mark.parametrize("fps", ["fast", None, [30]])
def test_resample_refuses_a_rate_that_is_not_a_number(fps):
    with pytest.raises(PosekitError, match=r"fps: expected a positive number of frames per second, got"):
        _traj(3).resample(fps)


def test_resample_times():
    tr = Trajectory.from_arrays([0.0, 1.0], Q.identity(2), np.zeros((2, 3)))
    np.testing.assert_allclose(tr.resample(10).timestamps, np.arange(11) / 10, atol=1e-15)
    assert tr.resample(10).timestamps[-1] == 1.0
    np.testing.assert_array_equal(tr.resample(3).timestamps, [0.0, 1 / 3, 2 / 3, 1.0])
    # 0.3 s at 10 fps: 0.1 * 3 = 0.30000000000000004 > 0.3 is placed on the last time
    tr3 = Trajectory.from_arrays([0.0, 0.3], Q.identity(2), np.zeros((2, 3)))
    out = tr3.resample(10)
    assert len(out) == 4 and out.timestamps[-1] == 0.3
    # 1 s at 1.5 fps: samples at 0 and 2/3 only (the next, 4/3, is after the end)
    np.testing.assert_allclose(tr.resample(1.5).timestamps, [0.0, 2 / 3], atol=1e-15)
    with pytest.raises(PosekitError, match=r"resample: needs a trajectory of at least 2 frames, got 1"):
        tr[:1].resample(10)


def test_resample_refuses_too_many_frames_before_allocating(monkeypatch):
    tr = Trajectory.from_arrays([0.0, 1.0], Q.identity(2), np.zeros((2, 3)))
    message = f"would give {MAX_RESAMPLED + 1:.6g} frames (more than 10,000,000)"
    with pytest.raises(PosekitError, match=re.escape(message)):
        tr.resample(MAX_RESAMPLED)
    with pytest.raises(PosekitError, match=r"would give 1e\+300 frames"):
        tr.resample(1e300)
    import posekit.trajectory as T

    monkeypatch.setattr(T, "MAX_RESAMPLED", 10)
    assert len(tr.resample(9)) == 10  # 0, 1/9, ..., 1: exactly the cap is allowed
    with pytest.raises(PosekitError, match=r"would give 11 frames \(more than 10\)"):
        tr.resample(10)


def test_resample_uses_the_method():
    t = np.arange(4.0)
    tr = Trajectory.from_arrays(t, Q.identity(4), np.stack([t * t, 0 * t, 0 * t], -1))
    np.testing.assert_allclose(tr.resample(2, method="squad").positions[1, 0], 0.375, atol=1e-14)
    np.testing.assert_allclose(tr.resample(2, method="slerp").positions[1, 0], 0.5, atol=1e-14)


# ---------------------------------------------------------------- text and views
def test_repr():
    tr = Trajectory.from_arrays([0.25, 2.5], Q.identity(2), np.zeros((2, 3)))
    assert repr(tr) == "Trajectory(2 frames, t = 0.25 .. 2.5 s)"
    with_cov = tr.replace(covariance=np.zeros((2, 6, 6)))
    assert repr(with_cov) == "Trajectory(2 frames, t = 0.25 .. 2.5 s, with covariance)"


class _Result(TrajectoryView):
    def __init__(self, trajectory: Trajectory):
        self.trajectory = trajectory


def test_trajectory_view_stands_for_its_trajectory():
    tr = _traj(3)
    view = _Result(tr)
    np.testing.assert_array_equal(view.timestamps, tr.timestamps)
    np.testing.assert_array_equal(view.quats, tr.quats)
    np.testing.assert_array_equal(view.positions, tr.positions)
    assert view.world_from_cam is tr.world_from_cam
    np.testing.assert_array_equal(view.cam_from_world.translation, tr.cam_from_world.translation)
    np.testing.assert_array_equal(view.cam_from_world.quat, tr.cam_from_world.quat)
    assert as_trajectory(view) is tr and as_trajectory(tr) is tr


def test_as_trajectory_names_what_it_got():
    with pytest.raises(PosekitError, match=r"^trajectory: expected a posekit.Trajectory, got int$"):
        as_trajectory(3)
    with pytest.raises(PosekitError, match=r"^reference: expected a posekit.Trajectory, got dict$"):
        as_trajectory({}, "reference")


def test_more_messages_and_kwargs():
    with pytest.raises(PosekitError, match=r"^timestamps: must be strictly increasing"):
        Trajectory.from_arrays([0.0, 0.0], Q.identity(2), np.zeros((2, 3)))
    with pytest.raises(PosekitError, match=r"^covariance: expected real numbers, got an array of dtype <U3$"):
        _traj(2, covariance="big")
    bad = np.tile(np.eye(6), (3, 1, 1))
    bad[1, 4, 5] = np.inf
    with pytest.raises(PosekitError, match=r"^covariance: contains NaN or infinity at index 1$"):
        _traj(3, covariance=bad)
    cfw = Pose(Q.identity(2), np.zeros((2, 3)))
    tr = Trajectory.from_cam_from_world([0.0, 1.0], cfw, names=["a", "b"], has_times=False)
    assert tr.names == ["a", "b"] and tr.has_times is False
    assert _traj(3)[1:].has_times is True and _traj(3)[0].has_times is True
    assert repr(_traj(3)) == "Trajectory(3 frames, t = 0 .. 1 s)"


def test_resample_slow_rates_and_the_message_span():
    tr = Trajectory.from_arrays([10.0, 14.0], Q.identity(2), np.zeros((2, 3)))
    np.testing.assert_array_equal(tr.resample(0.5).timestamps, [10.0, 12.0, 14.0])
    with pytest.raises(PosekitError, match=r"^fps: 1e\+300 over the 4 s of the trajectory would give 4e\+300 frames"):
        tr.resample(1e300)


def test_float32_covariance_is_stored_as_float64():
    cov32 = np.tile(np.eye(6, dtype=np.float32) * np.float32(0.1), (2, 1, 1))
    tr = _traj(2, covariance=cov32)
    assert tr.covariance is not None and tr.covariance.dtype == np.float64
    np.testing.assert_array_equal(tr.covariance, cov32.astype(np.float64))
