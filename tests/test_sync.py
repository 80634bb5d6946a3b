"""Tests of posekit.sync: matching frames by time or name, grouping, interpolation at times, frame-by-frame averages
and the duplicate-stamp policy. Expected values are worked out by hand from the documented rules (binary-exact
times, so that every comparison is exact)."""

from __future__ import annotations

import types
import warnings

import numpy as np
import pytest

from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.pose import Pose
from posekit.sync import (
    Duplicates,
    DuplicateTimestampsWarning,
    StampReport,
    apply_stamp_policy,
    average_trajectories,
    group_frames,
    interpolate_at,
    match_frames,
    match_nearest,
    nearest,
)
from posekit.trajectory import Trajectory

Z = [0.0, 0.0, 1.0]


def rot_z(deg):
    return Q.from_axis_angle(Z, np.asarray(deg, dtype=float), degrees=True)


# ---------------------------------------------------------------------------------------------- nearest
def test_nearest_known_answers_and_the_tie_rule():
    t = [0.0, 1.0, 2.0, 4.0]
    got = nearest(t, [-5.0, 0.0, 0.25, 0.5, 0.75, 1.5, 3.0, 3.5, 9.0])
    assert got.tolist() == [0, 0, 0, 0, 1, 1, 2, 3, 3]  # 0.5, 1.5 and 3.0 are ties: the earlier time
    assert got.dtype == np.intp
    assert nearest(t, np.array([[0.9, 2.6], [4.0, -1.0]])).tolist() == [[1, 2], [3, 0]]
    assert nearest([7.0], [0.0, 7.0, 100.0]).tolist() == [0, 0, 0]
    assert nearest(t, 2.75).shape == () and int(nearest(t, 2.75)) == 2
    for bad in ([], [[0.0, 1.0]]):
        with pytest.raises(PosekitError, match="times: expected a non-empty 1-D array of times, got shape"):
            nearest(bad, [0.0])


def test_match_nearest_returns_absolute_differences_in_order():
    ia, ib, dt = match_nearest([0.0, 1.0, 2.0, 3.0], [1.25, 2.5], 0.5)
    # the second array is the shorter: each of its times pairs into the first (2.5 is a tie: the earlier, 2.0)
    assert ia.tolist() == [1, 2] and ib.tolist() == [0, 1] and dt.tolist() == [0.25, 0.5]
    assert ia.dtype == np.intp and ib.dtype == np.intp
    ia, ib, dt = match_nearest([0.0, 1.0], [5.0, 6.0, 7.0], 0.5)
    assert ia.size == ib.size == dt.size == 0


# ---------------------------------------------------------------------------------------------- match_frames
def test_match_frames_by_name_and_by_time():
    a = Trajectory([0.0, 1.0, 2.0, 3.0], Pose.identity(4), names=["a", "b", "c", "d"])
    b = Trajectory([10.0, 11.0, 12.0], Pose.identity(3), names=["d", "x", "b"])
    ia, ib = match_frames(a, b)
    assert ia.tolist() == [1, 3] and ib.tolist() == [2, 0]  # in a's order, whatever the times
    assert ia.dtype == np.intp and ib.dtype == np.intp
    # without names on one side: by time, within 1 µs by default
    c = Trajectory([1.0 + 5e-7, 2.5, 3.0 - 2e-6], Pose.identity(3))
    ia, ib = match_frames(a, c)
    assert ia.tolist() == [1] and ib.tolist() == [0]
    ia, ib = match_frames(a, c, tolerance=1e-5)
    assert ia.tolist() == [1, 3] and ib.tolist() == [0, 2]
    assert ia.dtype == np.intp and ib.dtype == np.intp
    ia, ib = match_frames(a, Trajectory([0.0], Pose.identity(1), names=["zz"]))  # no name in common
    assert ia.size == ib.size == 0 and ia.dtype == np.intp and ib.dtype == np.intp
    ia, ib = match_frames(c, a, tolerance=0.5)
    assert ia.tolist() == [0, 1, 2] and ib.tolist() == [1, 2, 3]  # 2.5: the tie takes the earlier frame
    # exactly at the tolerance is a match (|dt| <= tolerance)
    assert match_frames(Trajectory([0.5], Pose.identity(1)), a, tolerance=0.5)[1].tolist() == [0]
    class Empty(types.SimpleNamespace):  # a Trajectory has at least one frame; match_frames takes any such object
        def __len__(self):
            return 0

    empty = Empty(names=None, timestamps=np.zeros(0))
    for x, y in ((a, empty), (empty, c)):
        ia, ib = match_frames(x, y)
        assert ia.size == 0 and ib.size == 0 and ia.dtype == np.intp and ib.dtype == np.intp


# ---------------------------------------------------------------------------------------------- group_frames
def test_group_frames_known_answer():
    g = group_frames([[0.0, 1.0, 2.0], [0.0078125, 1.03125, 2.0], [1.0]], tolerance=0.015625)
    # 0 and 0.0078125 group; 1.0 (inputs 0 and 2) groups, 1.03125 is past the tolerance from 1.0: alone; 2.0 twice
    assert g.member.tolist() == [[0, 0, -1], [1, -1, 0], [-1, 1, -1], [2, 2, -1]]
    assert g.count.tolist() == [2, 2, 1, 2]
    assert g.times.tolist() == [0.00390625, 1.0, 1.03125, 2.0]
    assert g.member.dtype == np.int64


def test_group_frames_measures_from_the_first_frame_and_takes_one_frame_per_input():
    # 0.75 is within 0.5 of 0.5 but not of the group's first frame 0.0
    g = group_frames([[0.0], [0.5], [0.75]], tolerance=0.5)
    assert g.member.tolist() == [[0, 0, -1], [-1, -1, 0]] and g.times.tolist() == [0.25, 0.75]
    # a second frame of the same input starts a new group even inside the tolerance
    g = group_frames([[0.0, 0.25]], tolerance=1.0)
    assert g.member.tolist() == [[0], [1]] and g.count.tolist() == [1, 1]
    # equal times: input order decides which is first; tolerance 0 groups equal times only
    g = group_frames([[1.0], [1.0], [1.0 + 2**-20]], tolerance=0.0)
    assert g.member.tolist() == [[0, 0, -1], [-1, -1, 0]]


# ---------------------------------------------------------------------------------------------- interpolate_at
def test_interpolate_at_known_answers():
    traj = Trajectory([0.0, 1.0], Pose(rot_z([0.0, 90.0]), [[0.0, 0, 0], [2.0, 4.0, -2.0]]))
    out = interpolate_at(traj, [0.25, 0.5], method="slerp")
    assert Q.angle_between(out.quats, rot_z([22.5, 45.0])).max() < 1e-12
    np.testing.assert_allclose(out.positions, [[0.5, 1.0, -0.5], [1.0, 2.0, -1.0]], atol=1e-15)
    with pytest.raises(PosekitError, match="outside"):
        interpolate_at(traj, [2.0], method="slerp")
    ext = interpolate_at(traj, [2.0], method="slerp", extrapolate=True)
    assert Q.angle_between(ext.quats, rot_z([180.0])).max() < 1e-12
    np.testing.assert_allclose(ext.positions, [[4.0, 8.0, -4.0]], atol=1e-14)
    # a constant turn rate about one axis and a straight line are reproduced by the C1 and C2 curves as well
    t = np.arange(6, dtype=float)
    line = Trajectory(t, Pose(rot_z(10.0 * t), np.outer(t, [1.0, -1.0, 0.5])))
    for method in ("squad", "spline"):
        out = interpolate_at(line, [0.5, 2.25, 4.75], method=method)
        assert np.rad2deg(Q.angle_between(out.quats, rot_z([5.0, 22.5, 47.5]))).max() < 1e-9, method
        np.testing.assert_allclose(out.positions, np.outer([0.5, 2.25, 4.75], [1.0, -1.0, 0.5]), atol=1e-12)
    with pytest.raises(PosekitError, match="method: unknown method 'cubic'"):
        interpolate_at(traj, [0.5], method="cubic")
    # the default is Squad (C1): the same numbers as method="squad", not those of the C2 spline
    x = [0.5, 2.25, 4.75]
    turn = Q.from_rotvec(np.column_stack([np.sin(t), 0.3 * t**2, 0 * t]))
    bend = Trajectory(t, Pose(turn, np.outer(t**2, [1.0, 0, 0])))
    default = interpolate_at(bend, x)
    np.testing.assert_array_equal(default.quats, interpolate_at(bend, x, method="squad").quats)
    assert np.abs(default.quats - interpolate_at(bend, x, method="spline").quats).max() > 1e-6


# ---------------------------------------------------------------------------------------------- average_trajectories
def test_average_trajectories_known_answer():
    a = Trajectory([0.0, 1.0, 2.0], Pose(rot_z([0.0, 10.0, 20.0]), [[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]]))
    b = Trajectory([0.0078125, 1.0], Pose(rot_z([40.0, 50.0]), [[2.0, 2, 0], [3.0, 0, 4]]))
    for method in ("markley", "chordal", "geodesic"):
        res = average_trajectories([a, b], method=method, tolerance=0.015625)
        # two equal-weight rotations about one axis average to the half-way rotation; positions to the mean
        assert np.rad2deg(Q.angle_between(res.trajectory.quats, rot_z([20.0, 30.0, 20.0]))).max() < 1e-9, method
        np.testing.assert_allclose(res.trajectory.positions, [[1.0, 1, 0], [2.0, 0, 2], [2.0, 0, 0]], atol=1e-12)
        np.testing.assert_array_equal(res.trajectory.timestamps, [0.00390625, 1.0, 2.0])
        assert res.member.tolist() == [[0, 0], [1, 1], [2, -1]]
        assert res.frames_in_all == 2 and res.members == [3, 2]
        assert res.method == method and res.loss is None
    both = average_trajectories([a, b], tolerance=0.015625, require_all=True)
    np.testing.assert_array_equal(both.trajectory.timestamps, [0.00390625, 1.0])
    assert both.frames_in_all == 2 and both.members == [2, 2]
    robust = average_trajectories([a, b, a], method="robust", tolerance=0.015625)
    assert robust.loss == "cauchy" and robust.method == "robust"
    huber = average_trajectories([a, a], method="robust", loss="huber")
    assert huber.loss == "huber" and Q.angle_between(huber.trajectory.quats, a.quats).max() < 1e-9
    np.testing.assert_allclose(huber.trajectory.positions, a.positions, atol=1e-12)
    # the loss is used: with one input 60° off, Huber and Cauchy weigh it differently; markley is the plain mean
    off = a.replace(world_from_cam=Pose(Q.multiply(rot_z(60.0), a.quats), a.positions))
    three = [a, a.replace(world_from_cam=Pose(Q.multiply(rot_z(2.0), a.quats), a.positions)), off]
    got = {k: average_trajectories(three, method=m, loss=lo).trajectory.quats
           for k, m, lo in (("h", "robust", "huber"), ("c", "robust", "cauchy"), ("m", "markley", None))}
    assert np.rad2deg(Q.angle_between(got["h"], got["c"])).min() > 1e-3
    assert np.rad2deg(Q.angle_between(got["m"], a.quats)).min() > 15.0  # the plain mean is pulled ~20° off


def test_average_trajectories_errors():
    a = Trajectory([0.0, 1.0], Pose.identity(2))
    with pytest.raises(PosekitError, match="^trajectories: expected at least one trajectory$"):
        average_trajectories([])
    with pytest.raises(PosekitError, match="^loss: loss applies to method 'robust', not method 'markley'$"):
        average_trajectories([a], loss="huber")
    with pytest.raises(PosekitError, match="^method: unknown method 'mean'"):
        average_trajectories([a], method="mean")
    with pytest.raises(PosekitError, match="^loss: unknown loss 'l1'"):
        average_trajectories([a], method="robust", loss="l1")
    with pytest.raises(PosekitError, match=r"^trajectories\[1\]: expected a posekit.Trajectory"):
        average_trajectories([a, "a.tum"])
    with pytest.raises(PosekitError, match=r"^average: no frame is in all 2 inputs within tolerance 0\.01 s$"):
        average_trajectories([a, Trajectory([0.5], Pose.identity(1))], require_all=True)


# ---------------------------------------------------------------------------------------------- duplicate policy
def rows():
    """Six rows with stamps 0, 1, 1, 1, 2, 2 (two runs of repeats), rotations about z by 0..50°, positions x = row."""
    t = np.array([0.0, 1.0, 1.0, 1.0, 2.0, 2.0])
    r = np.arange(6, dtype=float)
    return t, rot_z(10.0 * r), np.outer(r, [1.0, 0.0, 0.0])


def test_duplicates_first_last_mean():
    t, q, p = rows()
    names = [f"f{i}" for i in range(6)]
    cov = np.arange(6, dtype=float)[:, None, None] * np.ones((6, 6, 6)) + np.diag(np.arange(6.0))
    extras = {"n": np.arange(6), "tag": np.array(list("abcdef")), "xy": np.column_stack([np.arange(6), -np.arange(6)])}
    kw = dict(covariance=cov, names=names, extras=extras, warn=False)
    first, rep = apply_stamp_policy(t, q, p, duplicates="first", **kw)
    np.testing.assert_array_equal(first.timestamps, [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(first.positions[:, 0], [0.0, 1.0, 4.0])
    assert first.names == ["f0", "f1", "f4"] and first.extras["n"].tolist() == [0, 1, 4]
    np.testing.assert_array_equal(first.covariance[:, 0, 0], [0.0, 1.0, 4.0])
    assert rep == StampReport("<input>", Duplicates.FIRST, 3, "row 2", 0)
    last, rep = apply_stamp_policy(t, q, p, duplicates=Duplicates.LAST, **kw)
    np.testing.assert_array_equal(last.positions[:, 0], [0.0, 3.0, 5.0])
    assert last.names == ["f0", "f3", "f5"] and last.extras["tag"].tolist() == ["a", "d", "f"]
    assert Q.angle_between(last.quats, rot_z([0.0, 30.0, 50.0])).max() < 1e-12
    mean, rep = apply_stamp_policy(t, q, p, duplicates="mean", **kw)
    np.testing.assert_allclose(mean.positions[:, 0], [0.0, 2.0, 4.5], atol=1e-15)
    assert np.rad2deg(Q.angle_between(mean.quats, rot_z([0.0, 20.0, 45.0]))).max() < 1e-9
    np.testing.assert_allclose(mean.covariance[:, 0, 0], [0.0, 2.0, 4.5])
    np.testing.assert_allclose(mean.covariance[:, 5, 5], [5.0, 7.0, 9.5])  # per element: i + 5 on the last diagonal
    np.testing.assert_allclose(mean.extras["xy"], [[0.0, 0.0], [2.0, -2.0], [4.5, -4.5]])
    # a row without repeats is kept as read, not re-averaged (an average of one rotation is only close to it)
    qr = Q.random(4, np.random.default_rng(175))
    kept, _ = apply_stamp_policy([0.0, 1.0, 1.0, 2.0], qr, np.zeros((4, 3)), duplicates="mean", warn=False)
    read, _ = apply_stamp_policy([0.0, 1.0, 1.0, 2.0], qr, np.zeros((4, 3)), duplicates="first", warn=False)
    np.testing.assert_array_equal(kept.quats[[0, 2]], read.quats[[0, 2]])
    assert mean.names == ["f0", "f1", "f4"]  # the first name of each run
    np.testing.assert_allclose(mean.extras["n"], [0.0, 2.0, 4.5])  # numeric extras averaged (as floats)
    assert mean.extras["tag"].tolist() == ["a", "b", "e"]  # others: the first
    assert rep.policy is Duplicates.MEAN and rep.dropped == 3


def test_duplicates_without_repeats_and_empty_input():
    t = np.array([0.0, 0.5, 2.0])
    traj, rep = apply_stamp_policy(t, rot_z([0.0, 1.0, 2.0]), np.zeros((3, 3)), duplicates="mean")
    np.testing.assert_array_equal(traj.timestamps, t)
    assert rep == StampReport("<input>", Duplicates.MEAN, 0, None, 0)
    assert rep.message() == "<input>: "
    assert Q.angle_between(traj.quats, rot_z([0.0, 1.0, 2.0])).max() == 0.0


def test_duplicates_error_and_decreasing_stamps_name_the_rows():
    t, q, p = rows()
    where = lambda i: f"f.tum:{i + 3}"  # noqa: E731 - a file whose data start on line 3
    with pytest.raises(PosekitError, match=r"^f\.tum:5: duplicate timestamp 1\.0 \(also at f\.tum:4\); timestamps "
                                           r"must increase \(duplicates='error'; use first, last or mean to repair\)$"):
        apply_stamp_policy(t, q, p, duplicates="error", where=where)
    back = np.array([0.0, 2.0, 1.0, 3.0])
    with pytest.raises(PosekitError, match=r"^f\.tum:5: decreasing timestamp 1\.0 \(previous 2\.0 at f\.tum:4\); "
                                           r"timestamps must not decrease \(sort them with --sort, or sort=True\)$"):
        apply_stamp_policy(back, rot_z([0.0, 1, 2, 3]), np.zeros((4, 3)), where=where)
    with pytest.raises(PosekitError, match="^row 2: decreasing timestamp"):
        apply_stamp_policy(back, rot_z([0.0, 1, 2, 3]), np.zeros((4, 3)))
    # the first decrease is named, not an earlier repeat or small step
    with pytest.raises(PosekitError, match=r"^row 4: decreasing timestamp 0\.5 \(previous 1\.5 at row 3\)"):
        apply_stamp_policy([0.0, 1.0, 1.0, 1.5, 0.5], rot_z([0.0, 1, 2, 3, 4]), np.zeros((5, 3)))
    with pytest.raises(PosekitError, match="^timestamps: "):
        apply_stamp_policy(["a", "b"], rot_z([0.0, 1]), np.zeros((2, 3)))
    with pytest.raises(PosekitError, match="^timestamps: "):
        apply_stamp_policy([0.0, np.nan, 2.0], rot_z([0.0, 1, 2]), np.zeros((3, 3)))
    with pytest.raises(PosekitError, match="^duplicates: unknown duplicates 'keep'"):
        apply_stamp_policy(t, q, p, duplicates="keep")


def test_sort_is_stable_and_reported():
    t = np.array([2.0, 0.0, 1.0, 0.0, 3.0])
    r = np.arange(5, dtype=float)
    with pytest.warns(DuplicateTimestampsWarning) as rec:
        traj, rep = apply_stamp_policy(t, rot_z(10.0 * r), np.outer(r, [1.0, 0, 0]), sort=True, source="s.csv",
                                       where=lambda i: f"s.csv:{i + 1}", names=list("abcde"))
    # sorted: 0.0 (row 1), 0.0 (row 3), 1.0 (row 2), 2.0 (row 0), 3.0 (row 4); first of the repeated 0.0: row 1
    np.testing.assert_array_equal(traj.timestamps, [0.0, 1.0, 2.0, 3.0])
    assert traj.names == ["b", "c", "a", "e"]
    np.testing.assert_array_equal(traj.positions[:, 0], [1.0, 2.0, 0.0, 4.0])
    assert rep == StampReport("s.csv", Duplicates.FIRST, 1, "s.csv:4", 3)  # rows 0, 1 and 3 moved
    assert len(rec) == 1 and rec[0].message.report == rep
    assert str(rec[0].message) == rep.message() == (
        "s.csv: sorted 3 out-of-order line(s); 1 line(s) repeat an earlier timestamp (first at s.csv:4); "
        "kept the first of each repeated stamp (duplicates='first')")
    assert rep.to_dict() == {"policy": "first", "dropped": 1, "first_repeat": "s.csv:4", "sorted": 3}
    # sorted only: the message says so and nothing else
    _, rep = apply_stamp_policy([1.0, 0.0], rot_z([0.0, 1.0]), np.zeros((2, 3)), sort=True, warn=False)
    assert rep.message() == "<input>: sorted 2 out-of-order line(s)"


@pytest.mark.parametrize(("policy", "verb"), [("last", "kept the last"), ("mean", "averaged")])
def test_stamp_report_messages(policy, verb):
    t, q, p = rows()
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        _, rep = apply_stamp_policy(t, q, p, duplicates=policy, source="x.tum")
    assert [type(w.message) for w in rec] == [DuplicateTimestampsWarning]
    assert rep.message() == (f"x.tum: 3 line(s) repeat an earlier timestamp (first at row 2); {verb} of each "
                             f"repeated stamp (duplicates={policy!r})")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        apply_stamp_policy(t, q, p, duplicates=policy, warn=False)
        apply_stamp_policy([0.0, 1.0], rot_z([0.0, 1.0]), np.zeros((2, 3)))  # nothing to report: no warning


def test_no_rows_is_an_error_naming_the_timestamps():
    with pytest.raises(PosekitError, match="^timestamps: expected at least 1 times, got 0$"):
        apply_stamp_policy(np.zeros(0), np.zeros((0, 4)), np.zeros((0, 3)))


def test_sort_keeps_file_order_among_equal_stamps():
    """100 rows, 20 stamps 5 times each, shuffled: sorted stably, ``first`` keeps the earliest row of each stamp in
    file order and ``last`` the latest (numpy's default quicksort would reorder equal stamps)."""
    rng = np.random.default_rng(174)
    t = np.repeat(np.arange(20.0), 5)
    rng.shuffle(t)
    r = np.arange(100, dtype=float)
    p = np.outer(r, [1.0, 0, 0])
    for policy, pick in (("first", np.argmax), ("last", lambda m: 99 - np.argmax(m[::-1]))):
        traj, _ = apply_stamp_policy(t, rot_z(r), p, sort=True, duplicates=policy, warn=False)
        want = [pick(t == s) for s in range(20)]
        np.testing.assert_array_equal(traj.positions[:, 0], want)


def test_integer_rows_are_averaged_as_floats():
    """Rows given as integers (positions, covariance) are read as float64: the mean of 1, 2, 3 is 2 and of 4, 5 is
    4.5 (an integer array would truncate it to 4)."""
    t, q, _ = rows()
    p = [[i, 0, 0] for i in range(6)]
    cov = [np.eye(6, dtype=int) * i for i in range(6)]
    mean, _ = apply_stamp_policy(t, q, p, duplicates="mean", covariance=cov, warn=False)
    np.testing.assert_array_equal(mean.positions[:, 0], [0.0, 2.0, 4.5])
    np.testing.assert_array_equal(mean.covariance[:, 0, 0], [0.0, 2.0, 4.5])
