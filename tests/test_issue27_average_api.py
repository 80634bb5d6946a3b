"""Issue 27, parts 3 and 5: ``posekit average`` of differently timed and framed trajectories, and the API without traps.

* ``posekit.sync.average_at_times`` / ``posekit average``: inputs resampled at common times by posekit's
  interpolation (never joined by nearest stamp, never extrapolated, not across gaps), aligned onto the reference,
  outlier inputs reported and left out, each frame's input count in the output; the fr1_xyz pair end to end.
* ``Quaternion`` operators with arrays, tuples and vectors; ``@``; numpy integers and argument checks that raise
  :class:`posekit.PosekitError`; ``slerp`` / ``nlerp`` / ``average_rotations`` / the curves returning a
  ``Quaternion`` when given one.

Every test fails on the code before the issue (nearest-stamp averaging, element-wise ``==``, ``q * array`` as a batch
of reals, bare numpy errors).
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run_main

import posekit
from posekit import Pose, PosekitError, Quaternion, Trajectory, sync
from posekit import quat as Q
from posekit.interp import PositionCurve, RotationSpline, Slerp, Squad
from posekit.io import read_trajectory, write_trajectory

DATA = Path(__file__).resolve().parent / "data"
GT = DATA / "freiburg1_xyz-groundtruth.txt"
EST = DATA / "freiburg1_xyz-rgbdslam.txt"


def rot_z(deg):
    return Q.from_axis_angle([0.0, 0.0, 1.0], np.asarray(deg, dtype=float), degrees=True)


def _path(t: np.ndarray) -> Trajectory:
    """A smooth hand-held-like path: turning about three axes, moving on a curve (seconds, metres)."""
    rv = np.column_stack([0.3 * np.sin(0.7 * t), 0.2 * np.sin(0.5 * t + 1), 0.25 * np.cos(0.6 * t)])
    c = np.column_stack([0.5 * np.sin(0.4 * t), 0.3 * np.cos(0.3 * t), 0.1 * t])
    return Trajectory(t, Pose(Q.from_rotvec(rv), c))


def _noisy(tr: Trajectory, rng: np.random.Generator, deg: float, m: float) -> Trajectory:
    n = len(tr)
    jitter = Q.from_rotvec(rng.normal(0.0, np.radians(deg) / np.sqrt(3), (n, 3)))
    return tr.replace(world_from_cam=Pose(Q.multiply(jitter, tr.quats), tr.positions + rng.normal(0.0, m, (n, 3))))


def _moved(tr: Trajectory, pose: Pose, scale: float = 1.0) -> Trajectory:
    """``tr`` in another world frame (and scale): ``p ↦ R (s p) + t``, ``R_i ↦ R R_i``."""
    p = scale * tr.positions @ Q.to_matrix(pose.quat).T + pose.translation
    return tr.replace(world_from_cam=Pose(Q.multiply(pose.quat, tr.quats), p))


def _average(*args, **kw):
    """sync.average_at_times with its AverageWarnings collected: (result, [messages])."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = sync.average_at_times(*args, **kw)
    return res, [str(w.message) for w in caught if issubclass(w.category, sync.AverageWarning)]


# ---------------------------------------------------------------------------------------------- resampling
def test_inputs_at_different_rates_have_the_same_members_in_every_frame():
    """100 Hz and 30 Hz (clock 4 ms off) of one path: nearest-stamp joining alternated between 1 and 2 members;
    resampled at the reference's times every frame inside both spans has both, and the frame-to-frame error of
    the average is about half the noisier input's, not above it."""
    rng = np.random.default_rng(27)
    truth = _path(np.arange(0.0, 12.0, 0.01))
    ref = _noisy(truth, rng, 0.2, 0.001)
    slow_truth = _path(np.arange(0.504, 11.5, 1 / 30))
    slow = _noisy(slow_truth, rng, 1.0, 0.005)
    res, msgs = _average([ref, slow])
    count = res.trajectory.extras[sync.INPUTS_AVERAGED]
    np.testing.assert_array_equal(res.trajectory.timestamps, ref.timestamps)  # the reference's times, all of them
    inside = (ref.timestamps >= slow.timestamps[0]) & (ref.timestamps <= slow.timestamps[-1])
    np.testing.assert_array_equal(count, np.where(inside, 2, 1))
    assert count.dtype == np.int64 and np.count_nonzero(np.diff(count)) == 2  # once in, once out
    assert res.members == [len(ref), int(inside.sum())] and res.frames_in_all == int(inside.sum())
    assert msgs == [] and res.left_out == []
    # outside the slow input's span the average is the reference itself (nothing extrapolated)
    out = ~inside
    assert Q.angle_between(res.trajectory.quats[out], ref.quats[out]).max() < 1e-12
    np.testing.assert_allclose(res.trajectory.positions[out], ref.positions[out], atol=1e-12)
    # inside: the slow input interpolated at the reference's times (its own times untouched)
    s = slow.interpolate(ref.timestamps[inside])
    want = posekit.average_poses(Pose(np.stack([ref.quats[inside], s.quats], 1),
                                      np.stack([ref.positions[inside], s.positions], 1)), axis=1)
    assert Q.angle_between(res.trajectory.quats[inside], want.quat).max() < 1e-12
    # the error from frame to frame is no worse than the better input's (today's joining: 1.28x the worse one's)
    step = np.linalg.norm(np.diff(res.trajectory.positions - truth.positions, axis=0), axis=1)
    step_slow = np.linalg.norm(np.diff(slow.positions - slow_truth.positions, axis=0), axis=1)
    assert np.sqrt(np.mean(step[inside[1:]] ** 2)) < 0.5 * np.sqrt(np.mean(step_slow**2))


def test_known_answer_and_no_extrapolation_nor_interpolation_across_gaps():
    """A: 0..10° about z over 0..1 s at 10 Hz, centres on a line. B: the same motion 20° further on and 1 m
    along x, at other times, from 0.25 s to 0.85 s with a gap from 0.4 to 0.7 s. Constant-rate turns and
    straight lines are interpolated exactly, so the average is A turned by 10° and moved by 0.5 m where B
    has a pose, and A itself elsewhere."""
    ta = np.linspace(0.0, 1.0, 11)
    a = Trajectory(ta, Pose(rot_z(10 * ta), np.outer(ta, [0.0, 2.0, 0.0])))
    tb = np.array([0.25, 0.3, 0.35, 0.4, 0.7, 0.75, 0.8, 0.85])
    b = Trajectory(tb, Pose(rot_z(10 * tb + 20), np.outer(tb, [0.0, 2.0, 0.0]) + [1.0, 0.0, 0.0]))
    for interpolation in ("slerp", "squad"):
        res, _ = _average([a, b], interpolation=interpolation, max_gap=0.2)
        have = np.isin(np.arange(11), [3, 4, 7, 8])  # 0.3, 0.4, 0.7, 0.8 s; not 0.5, 0.6 (in the gap)
        np.testing.assert_array_equal(res.available[:, 1], have)
        np.testing.assert_array_equal(res.trajectory.extras[sync.INPUTS_AVERAGED], 1 + have)
        want_q = rot_z(10 * ta + 10 * have)
        assert np.rad2deg(Q.angle_between(res.trajectory.quats, want_q)).max() < 1e-9, interpolation
        np.testing.assert_allclose(res.trajectory.positions, a.positions + np.outer(have, [0.5, 0, 0]), atol=1e-12)
        assert res.inputs[1].frames == 4 and res.interpolation == interpolation
    # with no gap limit the gap is interpolated (0.5 and 0.6 s), still not beyond the span
    res, _ = _average([a, b], max_gap=np.inf)
    np.testing.assert_array_equal(np.flatnonzero(res.available[:, 1]), [3, 4, 5, 6, 7, 8])
    # the default limit is 5 median frame intervals of the input (0.25 s here): the 0.3 s gap stays empty
    res, _ = _average([a, b])
    np.testing.assert_array_equal(np.flatnonzero(res.available[:, 1]), [3, 4, 7, 8])
    # other common times; the reference (A) is interpolated there too, and only A covers 0.05 s
    res, _ = _average([a, b], times=[0.05, 0.3, 0.77])
    np.testing.assert_array_equal(res.trajectory.extras[sync.INPUTS_AVERAGED], [1, 2, 2])
    assert np.rad2deg(Q.angle_between(res.trajectory.quats, rot_z([0.5, 13.0, 17.7]))).max() < 1e-9


def test_align_brings_inputs_in_other_frames_and_scales_onto_the_reference():
    rng = np.random.default_rng(5)
    truth = _path(np.arange(0.0, 8.0, 0.02))
    ref = _noisy(truth, rng, 0.3, 0.002)
    other = _path(np.arange(0.013, 7.9, 0.05))
    frame = Pose(Q.from_axis_angle([0.2, 1.0, 0.3], 70, degrees=True), [0.5, -1.0, 2.0])
    mono = _moved(other, frame, scale=0.3)  # a monocular estimate: another world frame and scale
    for align, scale in (("sim3", 1 / 0.3), ("se3", 1.0)):
        res, _ = _average([ref, mono], align=align)
        rep = res.inputs[1]
        assert rep.scale == pytest.approx(scale, rel=1e-3) and res.align == align
        assert np.rad2deg(Q.angle_between(Q.from_matrix(rep.rotation), Q.conjugate(frame.quat))) < 1.0
    res, _ = _average([ref, mono], align="sim3")
    assert np.rad2deg(Q.angle_between(res.trajectory.quats, truth.quats)).max() < 1.0
    assert np.rad2deg(res.inputs[1].rotation_residual_rad) < 0.5  # half the reference's noise
    # without alignment the two disagree by tens of degrees: reported (two inputs cannot tell who is wrong)
    res, msgs = _average([ref, mono], names=["ref.tum", "mono.tum"])
    assert res.left_out == [] and len(msgs) == 2
    assert msgs[1].startswith("mono.tum: disagrees with the consensus by a median 35") and "align='se3'" in msgs[1]
    assert "with 2 inputs no outlier can be told apart" in msgs[1]
    np.testing.assert_array_equal(res.inputs[0].rotation, np.eye(3))  # the reference is not moved
    assert res.inputs[0].scale == 1.0 and res.align == "none"


def test_an_input_far_beyond_the_others_is_left_out_with_a_warning_or_kept_on_request():
    rng = np.random.default_rng(11)
    truth = _path(np.arange(0.0, 6.0, 0.01))
    a = _noisy(truth, rng, 0.5, 0.003)
    b = _noisy(_path(np.arange(0.005, 6.0, 1 / 30)), rng, 0.5, 0.003)
    c = _noisy(_path(np.arange(0.002, 5.9, 0.04)), rng, 0.5, 0.003)
    bad = _moved(_path(np.arange(0.0, 6.0, 0.05)), Pose(rot_z(74.0), [0.0, 0.3, 0.0]))  # another frame
    res, msgs = _average([a, b, c, bad], names=["a", "b", "c", "orb"])
    assert res.left_out == [3] and [r.outlier for r in res.inputs] == [False, False, False, True]
    assert [r.used for r in res.inputs] == [True, True, True, False]
    assert len(msgs) == 1 and msgs[0].startswith("orb: left out: its median residual to the consensus, ")
    assert "is more than 5 times the inputs' median" in msgs[0]
    assert res.members[3] == 0 and res.inputs[3].frames > 0
    assert np.rad2deg(res.inputs[3].rotation_residual_rad) > 60
    assert np.rad2deg(Q.angle_between(res.trajectory.quats, truth.quats)).max() < 1.0  # (74 deg / 4 if averaged)
    assert res.to_dict()["left_out"] == [3]
    kept, msgs = _average([a, b, c, bad], keep_outliers=True)
    assert kept.left_out == [] and kept.inputs[3].outlier and msgs[0].startswith("trajectories[3]: kept")
    assert np.rad2deg(Q.angle_between(kept.trajectory.quats, truth.quats)).max() > 10  # pulled
    # the factor is the rule's: far enough above every residual, nothing is an outlier
    loose, msgs = _average([a, b, c, bad], outlier_factor=1e6)
    assert loose.left_out == [] and len(msgs) == 1 and "disagrees" in msgs[0]
    # three inputs that agree: none left out, no warning
    fine, msgs = _average([a, b, c])
    assert fine.left_out == [] and msgs == []


def test_average_at_times_argument_checks():
    a = Trajectory([0.0, 1.0, 2.0], Pose(rot_z([0.0, 1.0, 2.0]), np.eye(3)))
    b = Trajectory([5.0, 6.0], Pose.identity(2))
    cases = [
        (dict(trajectories=[]), r"^trajectories: expected at least one trajectory$"),
        (dict(align="sim2"), r"^align: unknown align 'sim2'"),
        (dict(interpolation="cubic"), r"^interpolation: unknown interpolation 'cubic'"),
        (dict(outlier_factor=1.0), r"^outlier_factor: expected a number above 1, got 1.0$"),
        (dict(outlier_factor="5"), r"^outlier_factor: expected a positive finite real number"),
        (dict(max_gap=0.0), r"^max_gap: expected a positive finite real number, got 0.0$"),
        (dict(names=["a"]), r"^names: expected 2 names, one per trajectory, got 1$"),
        (dict(loss="huber"), r"^loss: loss applies to method 'robust', not method 'markley'$"),
        (dict(times=[1.0, 0.5]), r"^times: must be strictly increasing"),
        (dict(keep_outliers=np.ones(2)), r"^keep_outliers: expected True or False"),
        (dict(align="se3"), r"^align: trajectories\[1\] has a pose at 0 of the common times the reference has; "
                            r"se3 alignment needs at least 3$"),
        (dict(require_all=True), r"^average: no common time has a pose from all 2 used inputs$"),
        (dict(times=[3.0, 4.0]), r"^average: no common time has a pose from any used input$"),
    ]
    for kw, match in cases:
        trajs = kw.pop("trajectories", [a, b])
        with pytest.raises(PosekitError, match=match):
            sync.average_at_times(trajs, **kw)


# ---------------------------------------------------------------------------------------------- the command
def _two_estimates(tmp_path: Path, rng: np.random.Generator) -> tuple[Path, Path, Path, Trajectory]:
    truth = _path(np.arange(0.0, 5.0, 0.01))
    ref, fast = tmp_path / "ref.tum", tmp_path / "b.tum"
    write_trajectory(ref, _noisy(truth, rng, 0.3, 0.002))
    write_trajectory(fast, _noisy(_path(np.arange(0.3, 4.0, 1 / 30)), rng, 0.6, 0.004))
    orb = tmp_path / "orb.tum"
    write_trajectory(orb, _moved(_path(np.arange(0.0, 5.0, 0.05)), Pose(rot_z(74.0), [1.0, 0, 0]), 0.5))
    return ref, fast, orb, truth


def test_cli_average_counts_inputs_per_frame_and_reports_residuals(tmp_path: Path, capsys) -> None:
    ref, b, orb, truth = _two_estimates(tmp_path, np.random.default_rng(3))
    c = tmp_path / "c.tum"
    write_trajectory(c, _noisy(_path(np.arange(0.02, 5.0, 0.04)), np.random.default_rng(4), 0.4, 0.003))
    code, out, err = run_main(["average", str(ref), str(b), str(c), str(orb), "-o", str(tmp_path / "m.json"),
                               "--json"], capsys)
    assert code == 0, err
    d = json.loads(out)
    assert d["reference"] == str(ref) and d["times"] == "reference" and d["align"] == "none"
    assert d["left_out"] == [str(orb)] and d["frames"] == 500
    assert [r["input"] for r in d["per_input"]] == [str(ref), str(b), str(c), str(orb)]
    assert [r["used"] for r in d["per_input"]] == [True, True, True, False] and d["per_input"][3]["outlier"]
    assert d["per_input"][3]["residual_rotation_deg"]["median"] > 60
    # 1 (only the reference, before c starts), 2, 3 (b too, from 0.3 s to 4 s), 2, 1 (after c ends)
    assert d["inputs_averaged"]["max"] == 3 and d["inputs_averaged"]["changes"] == 4
    assert err.count("posekit: warning: ") == 1 and f"posekit: warning: {orb}: left out: " in err
    mean = read_trajectory(tmp_path / "m.json")
    count = mean.extras[sync.INPUTS_AVERAGED]
    frames = [r["frames"] for r in d["per_input"]]
    assert count.dtype == np.int64 and d["members"] == [500, frames[1], frames[2], 0]
    assert sum(d["members"]) == count.sum() and d["per_input"][3]["frames"] == 496  # its span ends at 4.95 s
    # EuRoC CSV carries the count as a column, read back as int64; --keep-outliers keeps the fourth input
    code, out, err = run_main(["average", str(ref), str(b), str(c), str(orb), "-o", str(tmp_path / "m.csv"),
                               "--keep-outliers", "-q"], capsys)
    assert code == 0, err
    head = (tmp_path / "m.csv").read_text().splitlines()[0]
    assert head.endswith(", q_z [], inputs_averaged []")
    back = read_trajectory(tmp_path / "m.csv")
    assert back.extras[sync.INPUTS_AVERAGED].dtype == np.int64 and back.extras[sync.INPUTS_AVERAGED].max() == 4
    assert "kept (keep_outliers)" in err
    # --times, --align, --interpolation, --require-all; stderr summary names what it did
    times = tmp_path / "times.txt"
    times.write_text("\n".join(f"{x:.3f}" for x in np.arange(0.5, 3.5, 0.25)) + "\n")
    code, out, err = run_main(["average", str(ref), str(b), "-o", str(tmp_path / "t.json"), "--times", str(times),
                               "--align", "se3", "--interpolation", "slerp", "--require-all"], capsys)
    assert code == 0, err
    at = read_trajectory(tmp_path / "t.json")
    np.testing.assert_allclose(at.timestamps, np.arange(0.5, 3.5, 0.25), atol=1e-12)
    assert (at.extras[sync.INPUTS_AVERAGED] == 2).all()
    assert f"wrote {tmp_path / 't.json'} (12 frames at the times of {times}, averaged from 2 of 2 inputs (2..2 " in err
    # bad options exit 2 in the CLI's words
    for args, message in ((["--outlier-factor", "1"], "--outlier-factor: expected a number above 1, got 1.0"),
                          (["--align", "se3", "--times", str(times)], None),
                          (["--max-gap", "0"], "--max-gap: expected a positive number of seconds, got 0.0")):
        code, out, err = run_main(["average", str(ref), str(orb), "-o", str(tmp_path / "x.tum"), *args], capsys)
        if message is None:
            assert code == 0, err
        else:
            assert code == 2 and message in err


def test_cli_average_help_names_the_reference_and_every_option() -> None:
    from click.testing import CliRunner

    from posekit.cli import cli

    text = " ".join(CliRunner().invoke(cli, ["average", "--help"]).output.split())
    for needle in ("--times", "--align [none|se3|sim3]", "--interpolation [squad|slerp|spline]", "--max-gap S",
                   "--outlier-factor K", "--keep-outliers", "--require-all", "the first IN (the reference)",
                   "inputs_averaged", "--kitti-times"):
        assert needle in text, needle
    assert "--tolerance" not in text  # nothing is joined by nearest stamp any more


def test_fr1_xyz_average_has_no_alternating_jitter_and_halves_the_estimates_rpe(tmp_path: Path, capsys) -> None:
    """The workflow on the real files: the motion-capture track (100 Hz) averaged with the RGB-D SLAM estimate
    (30 Hz), end to end through the command line; the README's figures."""

    def rpe(path: Path, *extra: str) -> dict:
        code, out, err = run_main(["eval", str(path), str(GT), "--json", *extra], capsys)
        assert code == 0, err
        return json.loads(out)

    own = rpe(EST)
    assert own["pairs"] == 785 and own["rpe"]["trans_m"]["rmse"] == pytest.approx(0.005764, abs=1e-6)
    figures = {}
    for name, args in (("none", []), ("se3", ["--align", "se3"]), ("at_est", ["--times", str(EST)])):
        out_path = tmp_path / f"{name}.json"
        code, out, err = run_main(["average", str(GT), str(EST), "-o", str(out_path), "--json", *args], capsys)
        assert code == 0, err
        d = json.loads(out)
        assert d["left_out"] == [] and d["warnings"] == []
        count = read_trajectory(out_path).extras[sync.INPUTS_AVERAGED]
        assert np.count_nonzero(np.diff(count)) == 2 and d["inputs_averaged"]["changes"] == 2  # no alternation
        e = rpe(out_path)
        figures[name] = (e["pairs"], e["rpe"]["trans_m"]["rmse"], e["rpe"]["rot_deg"]["rmse"])
    # the target: at most half the estimate's own RPE rmse (nearest-stamp joining gave 1.28x, 7.37 mm)
    for name in ("none", "se3"):
        pairs, trans, rot = figures[name]
        assert pairs == 3000 and trans <= 0.5 * own["rpe"]["trans_m"]["rmse"]
        assert rot <= 0.5 * own["rpe"]["rot_deg"]["rmse"]
    # the README's figures (mm, degrees)
    assert round(figures["none"][1] * 1e3, 2) == 0.86 and round(figures["none"][2], 3) == 0.072
    assert round(figures["se3"][1] * 1e3, 2) == 0.84 and round(figures["se3"][2], 3) == 0.077
    assert figures["at_est"][0] == 785
    assert round(figures["at_est"][1] * 1e3, 2) == 3.12 and round(figures["at_est"][2], 3) == 0.198


# ---------------------------------------------------------------------------------------------- Quaternion operators
def test_quaternion_times_an_array_is_refused_saying_what_to_write():
    q = Quaternion.random(3, rng=np.random.default_rng(1))
    for expr, match in (
        (lambda: q * np.array([1.0, 0.0, 0.0]), r"^Quaternion \* ndarray of shape \(3,\): multiply by a Quaternion "
                                                r"\(Quaternion\(array\) for \(\.\.\., 4\) quaternions \[w, x, y, z\], "
                                                r"Quaternion\.real\(array\) for a batch of real numbers\), or use "
                                                r"q\.rotate\(v\) \(or q @ v\) for vectors$"),
        (lambda: np.array([1.0, 0.0, 0.0]) * q, r"^ndarray of shape \(3,\) \* Quaternion: multiply by a Quaternion"),
        (lambda: q * (1, 0, 0, 0), r"^Quaternion \* tuple of shape \(4,\): "),
        (lambda: q + [1.0, 2.0, 3.0], r"^Quaternion \+ list of shape \(3,\): the other operand must be a Quaternion"),
        (lambda: [1.0, 2.0, 3.0] - q, r"^list of shape \(3,\) - Quaternion: "),
        (lambda: q / np.ones(3), r"^Quaternion / ndarray of shape \(3,\): divide by a real number"),
        (lambda: 2.0 / np.ones((3, 1)) / q, r"^ndarray of shape \(3, 1\) / Quaternion: "),
    ):
        with pytest.raises(PosekitError, match=match) as err:
            expr()
        assert isinstance(err.value, TypeError)  # an unsupported operand, as Python's own errors
    # what to write instead gives the numbers wanted
    w = np.random.default_rng(2).random(3)
    np.testing.assert_array_equal(np.asarray(q * Quaternion.real(w)), np.asarray(q) * w[:, None])
    np.testing.assert_allclose(q.rotate([1.0, 0, 0]), Q.rotate(np.asarray(q), [1.0, 0, 0]), atol=1e-15)
    # real numbers stay operands: Python's, numpy's, 0-d arrays
    for s in (2, 2.0, np.float64(2.0), np.int64(2), np.array(2.0)):
        np.testing.assert_array_equal(np.asarray(q * s), 2 * np.asarray(q))
        np.testing.assert_array_equal(np.asarray(s * q), 2 * np.asarray(q))
    assert (Quaternion(np.ones(4, np.float32)) * np.array(2.0, np.float32)).dtype == np.float32


@pytest.mark.parametrize("shape", [(), (5,), (2, 3)])
def test_equality_with_non_quaternions_compares_quaternions_never_components(shape):
    rng = np.random.default_rng(3)
    base = Q.random(shape, rng)
    q = Quaternion(base)
    eq = q == tuple(base.reshape(-1, 4)[0])  # a tuple is read as one quaternion [w, x, y, z]
    assert np.shape(eq) == shape and np.asarray(eq).dtype == bool and np.asarray(eq).reshape(-1)[0]
    np.testing.assert_array_equal(q == base, np.ones(shape, bool))  # a (..., 4) array: quaternions
    np.testing.assert_array_equal(q != base, np.zeros(shape, bool))
    assert Quaternion.identity() == (1, 0, 0, 0) and (1, 0, 0, 0) == Quaternion.identity()
    assert isinstance(Quaternion.identity() == (1, 0, 0, 0), np.bool_)
    assert np.array([1.0, 0, 0, 0]) == Quaternion.identity()
    for other in ((1, 0, 0), [1.0, 2.0], np.zeros(3), "1", None, [[1, 0], [0]]):  # no quaternions: not equal
        assert (q == other) is False and (q != other) is True, other
    assert (Quaternion.identity() == np.nan) == np.False_  # NaN equals nothing, and == does not raise


def test_matmul_rotates_vectors_and_refuses_quaternions():
    rng = np.random.default_rng(4)
    for shape in ((), (6,), (2, 3)):
        q = Quaternion(Q.random(shape, rng))
        v = rng.normal(size=shape + (3,))
        np.testing.assert_array_equal(q @ v, q.rotate(v))
        np.testing.assert_allclose(q @ v, np.einsum("...ij,...j->...i", q.to_matrix(), v), atol=1e-14)
    q = Quaternion.from_axis_angle([0, 0, 1], 90, degrees=True)
    np.testing.assert_allclose(q @ [1.0, 0.0, 0.0], [0, 1, 0], atol=1e-15)
    for expr, match in ((lambda: q @ q, r"^Quaternion @ Quaternion: @ rotates vectors \(q @ v = q\.rotate\(v\)\); "
                                        r"the product of two quaternions is q \* p$"),
                        (lambda: np.ones(3) @ q, r"^ndarray of shape \(3,\) @ Quaternion: write q @ v"),
                        (lambda: q @ [1.0, 2.0], r"^Quaternion @ list of shape \(2,\): q @ v rotates vectors of "
                                                 r"shape \(\.\.\., 3\)$"),
                        (lambda: q @ np.array(["a", "b", "c"]), r"of real numbers, got dtype <U1$"),
                        (lambda: q**q, r"^Quaternion \*\* Quaternion: the exponent is a real number"),
                        (lambda: q / q, r"^Quaternion / Quaternion is ambiguous")):
        with pytest.raises(PosekitError, match=match):
            expr()
    with pytest.raises(TypeError, match="unsupported operand"):
        q @ "v"  # noqa: B018


# ---------------------------------------------------------------------------------------------- argument checks
def test_numpy_integers_are_shapes_and_seeds():
    assert Q.random(np.int64(3)).shape == (3, 4)
    np.testing.assert_array_equal(Q.random(np.int64(3), rng=np.int64(7)), Q.random(3, rng=7))
    np.testing.assert_array_equal(Q.random((np.int32(2), 3), rng=7), Q.random((2, 3), rng=7))
    np.testing.assert_array_equal(Q.identity(np.int64(2)), [[1, 0, 0, 0], [1, 0, 0, 0]])
    assert Quaternion.random(np.int64(2), rng=np.uint8(3)).shape == (2,)
    assert Quaternion.identity(np.int16(4)).shape == (4,)
    assert Q.random([2], rng=np.random.SeedSequence(1)).shape == (2, 4)


BAD_CALLS = [
    (lambda: Q.random(-1), r"^shape: expected a non-negative integer or a tuple of them, got -1$"),
    (lambda: Q.random(2.5), r"^shape: expected a non-negative integer or a tuple of them, got 2.5$"),
    (lambda: Q.random((2, "a")), r"^shape: "),
    (lambda: Q.random(True), r"^shape: "),
    (lambda: Q.random(2, rng="x"), r"^rng: expected a numpy.random.Generator, a non-negative integer seed or None"),
    (lambda: Q.random(2, rng=-3), r"^rng: "),
    (lambda: Q.random(2, rng=1.5), r"^rng: "),
    (lambda: Q.identity(None), r"^shape: "),
    (lambda: Q.identity(2, dtype="quaternion"), r"^dtype: expected a numpy dtype, got 'quaternion'$"),
    (lambda: Q.from_matrix(np.eye(3), orthonormal_tol="x"), r"^orthonormal_tol: expected a non-negative finite"),
    (lambda: Q.from_matrix(np.eye(3), orthonormal_tol=None), r"^orthonormal_tol: "),
    (lambda: Q.from_axis_angle([0, 0, 1], 1.0, degrees=np.ones(2)), r"^degrees: expected True or False"),
    (lambda: Q.to_euler([1.0, 0, 0, 0], "xyz", degrees=np.ones(2)), r"^degrees: "),
    (lambda: Q.from_euler("xyz", [0.0, 0, 0], degrees=np.ones(2)), r"^degrees: "),
    (lambda: Q.to_axis_angle([1.0, 0, 0, 0], degrees=np.ones(3)), r"^degrees: "),
    (lambda: RotationSpline([0.0, 1, 2], Q.random(3, rng=0), max_iter="50"), r"^max_iter: expected an integer >= 0"),
    (lambda: RotationSpline([0.0, 1, 2], Q.random(3, rng=0), max_iter=2.5), r"^max_iter: "),
    (lambda: Squad([0.0, 1, 2], Q.random(3, rng=0), extrapolate=np.ones(2)), r"^extrapolate: expected True or False"),
    (lambda: PositionCurve([0.0, 1, 2], np.zeros((3, 3)), kind=np.array(["linear"])), r"^kind: expected one of"),
    (lambda: PositionCurve([0.0, 1, 2], np.zeros((3, 3)), extrapolate=np.ones(2)), r"^extrapolate: "),
    (lambda: posekit.average_rotations(Q.random(3, rng=0), return_spread=np.ones(2)), r"^return_spread: "),
    (lambda: Quaternion.random(-2), r"^shape: "),
    (lambda: Quaternion.identity(1.5), r"^shape: "),
    (lambda: Quaternion(1, 0, 0, 0).is_unit(tol="x"), r"^tol: expected a non-negative finite real number"),
    (lambda: Quaternion(1, 0, 0, 0).is_pure(tol=[1e-3]), r"^tol: "),
    (lambda: Quaternion.from_matrix(np.eye(3), orthonormal_tol=[1]), r"^orthonormal_tol: "),
    (lambda: Quaternion(1, 0, 0, 0).__array__(np.float32, copy=False), r"^Quaternion: converting float64 to float32"),
    (lambda: Quaternion(1, 0, 0, 0) ** np.array(["a"]), r"^q \*\* t: t: expected real numbers, got an array"),
]


@pytest.mark.parametrize("call, match", BAD_CALLS, ids=[str(i) for i in range(len(BAD_CALLS))])
def test_argument_checks_raise_posekit_error_naming_the_argument(call, match):
    with pytest.raises(PosekitError, match=match):
        call()


def test_no_public_function_lets_a_bare_numpy_error_through():
    """Junk of every kind in every argument of the public functions of quat, quaternion, interp and average:
    whatever is refused is refused with a PosekitError (Python's TypeError of an unsupported operand aside)."""
    junk = ["x", None, object(), np.int64(3), -1, 2.5, (2, "a"), [1, 2], True, np.float64(1.5), {}, 1j,
            np.array(["a"]), np.array([[1, 2], [3, 4]]), np.nan]
    q1, v, t3, keys = np.array([1.0, 0, 0, 0]), np.array([1.0, 0, 0]), [0.0, 1.0, 2.0], Q.random(3, rng=0)
    calls = {
        "identity": lambda b: Q.identity(b), "identity.dtype": lambda b: Q.identity((), b),
        "random": lambda b: Q.random(b), "random.rng": lambda b: Q.random(2, b),
        "from_matrix.tol": lambda b: Q.from_matrix(np.eye(3), b), "from_matrix.R": lambda b: Q.from_matrix(b),
        "from_axis_angle": lambda b: Q.from_axis_angle(v, 1.0, b), "to_euler": lambda b: Q.to_euler(q1, b),
        "from_euler": lambda b: Q.from_euler(b, v), "unwrap": lambda b: Q.unwrap(keys, b),
        "power": lambda b: Q.power(q1, b), "multiply": lambda b: Q.multiply(q1, b), "rotate": lambda b: Q.rotate(q1, b),
        "slerp.t": lambda b: posekit.slerp(q1, q1, b), "slerp.q": lambda b: posekit.nlerp(q1, b, 0.5),
        "Slerp.times": lambda b: Slerp(b, keys), "Slerp.quats": lambda b: Slerp(t3, b),
        "Slerp.call": lambda b: Slerp(t3, keys)(b), "Slerp.derivative": lambda b: Slerp(t3, keys)(0.5, b),
        "Slerp.extrapolate": lambda b: Slerp(t3, keys, extrapolate=b),
        "RotationSpline.max_iter": lambda b: RotationSpline(t3, keys, max_iter=b),
        "PositionCurve.kind": lambda b: PositionCurve(t3, np.zeros((3, 3)), b),
        "PositionCurve.points": lambda b: PositionCurve(t3, b),
        "average.quats": lambda b: posekit.average_rotations(b),
        "average.weights": lambda b: posekit.average_rotations(keys, b),
        "average.method": lambda b: posekit.average_rotations(keys, method=b),
        "average.axis": lambda b: posekit.average_rotations(keys, axis=b),
        "average.spread": lambda b: posekit.average_rotations(keys, return_spread=b),
        "average.loss": lambda b: posekit.average_rotations(keys, method="robust", loss=b),
        "average.scale": lambda b: posekit.average_rotations(keys, method="robust", scale=b),
        "average.tol": lambda b: posekit.average_rotations(keys, method="geodesic", tol=b),
        "average.max_iter": lambda b: posekit.average_rotations(keys, method="geodesic", max_iter=b),
        "average_poses": lambda b: posekit.average_poses(b),
        "Quaternion": lambda b: Quaternion(b), "Quaternion.parts": lambda b: Quaternion(b, 0, 0, 0),
        "Quaternion.identity": lambda b: Quaternion.identity(b), "Quaternion.random": lambda b: Quaternion.random(b),
        "is_unit": lambda b: Quaternion(q1).is_unit(b), "is_pure": lambda b: Quaternion(q1).is_pure(b),
        "Quaternion.from_matrix": lambda b: Quaternion.from_matrix(np.eye(3), b),
        "Quaternion.slerp": lambda b: Quaternion(q1).slerp(q1, b), "dot": lambda b: Quaternion(q1).dot(b),
        "angle_to": lambda b: Quaternion(q1).angle_to(b), "method.rotate": lambda b: Quaternion(q1).rotate(b),
        "Quaternion.to_euler": lambda b: Quaternion(q1).to_euler(b), "real": lambda b: Quaternion.real(b),
        "pure": lambda b: Quaternion.pure(b), "from_xyzw": lambda b: Quaternion.from_xyzw(b),
        "*": lambda b: Quaternion(q1) * b, "r*": lambda b: b * Quaternion(q1), "+": lambda b: Quaternion(q1) + b,
        "/": lambda b: Quaternion(q1) / b, "**": lambda b: Quaternion(q1) ** b, "@": lambda b: Quaternion(q1) @ b,
        "==": lambda b: Quaternion(q1) == b,
    }
    leaks = []
    for name, fn in calls.items():
        for b in junk:
            try:
                fn(b)
            except PosekitError:
                pass
            except TypeError as e:  # an operand Python itself refuses (a str, None, an object, a dict, complex)
                python_own = "unsupported operand" in str(e) or "can't multiply sequence" in str(e)
                if not (name in ("*", "r*", "+", "/", "**", "@") and python_own):
                    leaks.append(f"{name}({b!r}): {type(e).__name__}: {e}")
            except Exception as e:  # noqa: BLE001 - what the test looks for
                leaks.append(f"{name}({b!r}): {type(e).__name__}: {e}")
    assert not leaks, "\n".join(leaks)


# ---------------------------------------------------------------------------------------------- Quaternion in, out
@pytest.mark.parametrize("shape", [(), (4,), (2, 3)])
def test_slerp_nlerp_and_average_return_a_quaternion_when_given_one(shape):
    rng = np.random.default_rng(6)
    a, b = Q.random(shape, rng), Q.random(shape, rng)
    t = rng.random(shape)
    for fn in (posekit.slerp, posekit.nlerp):
        want = fn(a, b, t)
        assert type(want) is np.ndarray
        for q0, q1 in ((Quaternion(a), Quaternion(b)), (Quaternion(a), b), (a, Quaternion(b))):
            got = fn(q0, q1, t)
            assert isinstance(got, Quaternion) and got.shape == shape
            np.testing.assert_array_equal(np.asarray(got), want)
    np.testing.assert_array_equal(np.asarray(Quaternion(a).slerp(Quaternion(b), t)), posekit.slerp(a, b, t))
    group = Q.random(shape + (5,), rng)
    mean = posekit.average_rotations(Quaternion(group), axis=len(shape))
    assert isinstance(mean, Quaternion) and mean.shape == shape
    np.testing.assert_array_equal(np.asarray(mean), posekit.average_rotations(group, axis=len(shape)))
    mean32, spread = posekit.average_rotations(Quaternion(group.astype(np.float32)), axis=len(shape),
                                               method="robust", return_spread=True)
    assert isinstance(mean32, Quaternion) and mean32.dtype == np.float32 and type(spread) is np.ndarray
    assert type(posekit.average_rotations(group, axis=len(shape))) is np.ndarray


@pytest.mark.parametrize("cls", [Slerp, Squad, RotationSpline])
def test_curves_built_from_a_quaternion_give_quaternions(cls):
    rng = np.random.default_rng(7)
    times = np.cumsum(rng.uniform(0.5, 1.5, 6))
    keys = Q.multiply(Q.random((), rng), Q.from_rotvec(np.cumsum(rng.normal(scale=0.3, size=(6, 3)), axis=0)))
    x = rng.uniform(times[0], times[-1], (2, 3))
    by_array, by_quaternion = cls(times, keys), cls(times, Quaternion(keys))
    got = by_quaternion(x)
    assert isinstance(got, Quaternion) and got.shape == (2, 3)
    np.testing.assert_array_equal(np.asarray(got), by_array(x))
    assert type(by_array(x)) is np.ndarray
    rate = by_quaternion(x, derivative=1)  # angular velocities are vectors, not quaternions
    assert type(rate) is np.ndarray and rate.shape == (2, 3, 3)
