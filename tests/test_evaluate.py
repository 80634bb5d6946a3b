"""posekit.evaluate: association, Umeyama, APE / RPE against hand-computed answers, evo's own numbers, and
every validation branch."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.evaluate import (
    APEResult,
    ErrorStats,
    EvalResult,
    RPEResult,
    align,
    ape,
    associate,
    evaluate,
    rpe,
    umeyama,
)
from posekit.io import read_trajectory
from posekit.pose import Pose
from posekit.trajectory import Trajectory


def smooth_trajectory(n: int = 30, dt: float = 0.1) -> Trajectory:
    t = np.arange(n) * dt
    q = Q.from_rotvec(np.column_stack([0.5 * np.sin(t), 0.3 * t, 0.1 * np.cos(t)]))
    c = np.column_stack([np.cos(t), np.sin(t), 0.3 * t]) * 2.0
    return Trajectory(t, Pose(q, c))


def similarity(traj: Trajectory, q: np.ndarray, t: np.ndarray, s: float) -> Trajectory:
    """``x -> s R x + t`` on the centres, ``R_i -> R R_i`` on the orientations."""
    return traj.replace(world_from_cam=Pose(Q.multiply(q, traj.quats), s * Q.rotate(q, traj.positions) + t))


def se3_matrix(pose: Pose) -> np.ndarray:
    return pose.to_matrix()


def reference_errors(est: Trajectory, ref: Trajectory, pairs: list[tuple[int, int]]):
    """evo's loops over 4x4 matrices, written independently of posekit.evaluate (for equal-length inputs)."""
    P = se3_matrix(est.world_from_cam)
    Qm = se3_matrix(ref.world_from_cam)

    def angle_deg(R):
        return np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)))

    ape_rot = [angle_deg((np.linalg.inv(Qm[i]) @ P[i])[:3, :3]) for i in range(len(P))]
    ape_tr = [np.linalg.norm(P[i][:3, 3] - Qm[i][:3, 3]) for i in range(len(P))]
    rpe_rot, rpe_tr = [], []
    for i, j in pairs:
        E = np.linalg.inv(np.linalg.inv(Qm[i]) @ Qm[j]) @ (np.linalg.inv(P[i]) @ P[j])
        rpe_rot.append(angle_deg(E[:3, :3]))
        rpe_tr.append(np.linalg.norm(E[:3, 3]))
    return np.array(ape_rot), np.array(ape_tr), np.array(rpe_rot), np.array(rpe_tr)


# ---------------------------------------------------------------------------------------------- known answers
def test_constant_offset():
    ref = smooth_trajectory()
    d = np.array([0.3, -0.4, 1.2])  # |d| = 1.3
    est = ref.replace(world_from_cam=Pose(ref.quats, ref.positions + d))
    r = evaluate(est, ref)
    np.testing.assert_allclose(r.ape.trans_m, 1.3, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.ape.rot_deg, 0, atol=1e-6)
    np.testing.assert_allclose(r.rpe.trans_m, 0, atol=1e-12)  # relative motion unchanged
    d_all = r.to_dict()
    assert d_all["pairs"] == len(ref)
    assert d_all["ape"]["trans_m"] == pytest.approx({"rmse": 1.3, "mean": 1.3, "median": 1.3, "max": 1.3}, abs=1e-12)
    aligned = evaluate(est, ref, align="se3")
    assert aligned.to_dict()["ape"]["trans_m"]["max"] < 1e-9


def test_known_world_rotation():
    ref = smooth_trajectory()
    theta = np.deg2rad(7.5)
    g = Q.from_axis_angle([1.0, 2.0, 2.0], theta)
    est = similarity(ref, g, np.zeros(3), 1.0)
    r = evaluate(est, ref, align="none")
    np.testing.assert_allclose(r.ape.rot_deg, 7.5, atol=1e-9)  # Q_i^-1 G Q_i is a rotation by theta
    R = Q.to_matrix(g)
    np.testing.assert_allclose(r.ape.trans_m, np.linalg.norm(ref.positions @ R.T - ref.positions, axis=1), atol=1e-12)
    np.testing.assert_allclose(r.rpe.rot_deg, 0, atol=1e-6)
    np.testing.assert_allclose(r.rpe.trans_m, 0, atol=1e-12)
    r3 = evaluate(est, ref, align="se3")
    assert r3.ape.rot_deg.max() < 1e-6 and r3.ape.trans_m.max() < 1e-9
    np.testing.assert_allclose(r3.alignment.rotation, R.T, atol=1e-12)


def test_sim3_scaled_copy():
    rng = np.random.default_rng(21)
    ref = smooth_trajectory()
    s, g, t = 2.5, Q.random((), rng), np.array([1.0, -3.0, 0.5])
    est = similarity(ref, g, t, s)
    sim = evaluate(est, ref, align="sim3")
    assert sim.ape.trans_m.max() < 1e-9 and sim.ape.rot_deg.max() < 1e-6
    assert sim.alignment.scale == pytest.approx(1 / s, rel=1e-12)
    assert sim.to_dict()["scale"] == pytest.approx(1 / s, rel=1e-12)
    # without scale: RPE translation is |s - 1| times each relative step length
    r = rpe(est, ref, align="none")
    steps = np.linalg.norm(np.diff(ref.positions, axis=0), axis=1)
    np.testing.assert_allclose(r.trans_m, (s - 1) * steps, rtol=1e-10)
    np.testing.assert_allclose(r.rot_deg, 0, atol=1e-6)
    se3 = ape(est, ref, align="se3")
    assert se3.trans_m.max() > 0.1  # a rigid alignment cannot absorb the scale


def test_single_perturbed_frame_rpe():
    ref = smooth_trajectory(n=10)
    k, d = 4, np.array([0.0, 0.06, 0.08])
    pos = ref.positions.copy()
    pos[k] += d
    est = ref.replace(world_from_cam=Pose(ref.quats, pos))
    r = rpe(est, ref)
    expect = np.zeros(9)
    expect[[k - 1, k]] = 0.1
    np.testing.assert_allclose(r.trans_m, expect, atol=1e-12)
    np.testing.assert_array_equal(r.pairs, np.column_stack([np.arange(9), np.arange(1, 10)]))
    r2 = rpe(est, ref, delta=3)
    np.testing.assert_array_equal(r2.pairs, [[0, 3], [3, 6], [6, 9]])  # evo: consecutive, not all pairs
    np.testing.assert_allclose(r2.trans_m, [0.0, 0.0, 0.0], atol=1e-12)  # frame 4 is no pair's end
    pos[3] += d
    r3 = rpe(ref.replace(world_from_cam=Pose(ref.quats, pos)), ref, delta=3)
    np.testing.assert_allclose(r3.trans_m, [0.1, 0.1, 0.0], atol=1e-12)


def test_matches_independent_matrix_implementation():
    rng = np.random.default_rng(22)
    ref = smooth_trajectory(n=25)
    noisy = Pose(
        Q.multiply(ref.quats, Q.from_rotvec(rng.normal(scale=0.05, size=(25, 3)))),
        ref.positions + rng.normal(scale=0.05, size=(25, 3)),
    )
    est = ref.replace(world_from_cam=noisy)
    for delta in (1, 4):
        pairs = [(i, i + delta) for i in range(0, 25 - delta, delta)]
        a_rot, a_tr, r_rot, r_tr = reference_errors(est, ref, pairs)
        r = evaluate(est, ref, delta=delta)
        np.testing.assert_allclose(r.ape.rot_deg, a_rot, atol=1e-6)
        np.testing.assert_allclose(r.ape.trans_m, a_tr, atol=1e-12)
        np.testing.assert_allclose(r.rpe.rot_deg, r_rot, atol=1e-6)
        np.testing.assert_allclose(r.rpe.trans_m, r_tr, atol=1e-12)


# evo 1.38.1 on the files written by _write_oracle_files (seed 2024), RPE delta = 2 frames, max_dt = 0.01:
#   evo.core.sync.associate_trajectories(ref, est, max_diff=0.01); est.align(ref, correct_scale=align == "sim3");
#   metrics.APE / metrics.RPE(..., delta=2, delta_unit=Unit.frames) with PoseRelation.rotation_angle_deg and
#   PoseRelation.translation_part; (rmse, mean, median, max).
EVO_ORACLE = {
    "none": {
        ("ape", "rot_deg"): (1.8311966027048558, 1.6541869903308062, 1.6148723572638528, 3.931713474836239),
        ("rpe", "rot_deg"): (2.7432854691082738, 2.5737532021976732, 2.7850975347598066, 4.419207668868099),
        ("ape", "trans_m"): (0.5788084989751734, 0.5540189497033758, 0.53743299343022, 0.8402747108617267),
        ("rpe", "trans_m"): (0.11172323962100604, 0.10390675170954798, 0.10153003211241714, 0.21412516304542792),
    },
    "se3": {
        ("ape", "rot_deg"): (1.8566356615426363, 1.686238492867566, 1.7350497019098028, 3.8736099755593374),
        ("rpe", "rot_deg"): (2.743285469108274, 2.5737532021976732, 2.785097534759804, 4.4192076688681),
        ("ape", "trans_m"): (0.2837037717235365, 0.26978888145303503, 0.2766612040676318, 0.4224211988274491),
        ("rpe", "trans_m"): (0.11172323962100612, 0.10390675170954806, 0.10153003211241743, 0.21412516304542784),
    },
    "sim3": {
        ("ape", "rot_deg"): (1.8566356615426363, 1.686238492867566, 1.7350497019098028, 3.8736099755593374),
        ("rpe", "rot_deg"): (2.743285469108274, 2.5737532021976732, 2.785097534759804, 4.4192076688681),
        ("ape", "trans_m"): (0.05307956234839337, 0.04957496373070903, 0.04550878102059432, 0.08806141381420789),
        ("rpe", "trans_m"): (0.07037794904886296, 0.06504851820782542, 0.05579788321800978, 0.12169751002956182),
    },
}


def _write_oracle_files(folder) -> None:
    """The generator of EVO_ORACLE's input (plain numpy, seed 2024); TUM files with 12-15 decimals."""
    rng = np.random.default_rng(2024)
    n = 40
    t = np.arange(n) * 0.1
    ang = np.column_stack([0.4 * np.sin(t), 0.2 * t, 0.05 * t**2])
    p = np.column_stack([np.cos(t), np.sin(t), 0.2 * t])

    def quat_from_rotvec(v):
        th = np.linalg.norm(v, axis=1, keepdims=True)
        return np.hstack([np.cos(th / 2), np.sin(th / 2) * v / th])

    def mul(a, b):
        w1, x1, y1, z1 = a.T
        w2, x2, y2, z2 = b.T
        return np.column_stack([
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ])

    q_ref = quat_from_rotvec(ang + 1e-9)
    q_est = mul(q_ref, quat_from_rotvec(rng.normal(scale=0.02, size=(n, 3))))
    p_est = 1.3 * (p + rng.normal(scale=0.03, size=(n, 3))) + np.array([0.5, -0.2, 0.1])

    def save(name, tt, pp, qq):
        with open(folder / name, "w") as f:
            for ti, pi, qi in zip(tt, pp, qq, strict=True):
                f.write(f"{ti:.9f} {pi[0]:.12f} {pi[1]:.12f} {pi[2]:.12f} "
                        f"{qi[1]:.15f} {qi[2]:.15f} {qi[3]:.15f} {qi[0]:.15f}\n")

    save("ref.tum", t, p, q_ref)
    save("est.tum", t + 0.002, p_est, q_est)


@pytest.mark.parametrize("method", ["none", "se3", "sim3"])
def test_agrees_with_evo_numbers(tmp_path, method):
    _write_oracle_files(tmp_path)
    est, ref = read_trajectory(tmp_path / "est.tum"), read_trajectory(tmp_path / "ref.tum")
    d = evaluate(est, ref, align=method, max_dt=0.01, delta=2).to_dict()
    for (metric, key), want in EVO_ORACLE[method].items():
        got = d[metric][key]
        assert list(got) == ["rmse", "mean", "median", "max"]
        np.testing.assert_allclose([got[k] for k in ("rmse", "mean", "median", "max")], want, rtol=1e-9)


# ---------------------------------------------------------------------------------------------- association
def test_associate_nearest_within_max_dt_and_offset():
    ref = smooth_trajectory(n=20, dt=0.1)
    rng = np.random.default_rng(23)
    t_est = ref.timestamps[::2] + rng.uniform(-0.004, 0.004, 10)
    est = Trajectory(t_est, ref.world_from_cam[::2])
    a = associate(est, ref, max_dt=0.005)
    np.testing.assert_array_equal(a.est_index, np.arange(10))
    np.testing.assert_array_equal(a.ref_index, np.arange(0, 20, 2))
    assert len(a) == 10 and np.asarray(a).shape == (10, 2)
    assert [(int(i), int(j)) for i, j in a] == list(zip(range(10), range(0, 20, 2), strict=True))
    np.testing.assert_array_equal(a.ref_index, a.pairs[:, 1])
    np.testing.assert_array_equal(a[3], [3, 6])
    assert (a.dt <= 0.005).all()
    # shift the estimate by one reference frame
    b = associate(est, ref, max_dt=0.005, offset=0.1)
    np.testing.assert_array_equal(b.ref_index, np.arange(1, 20, 2))
    # a tolerance tighter than the jitter drops pairs
    c = associate(est, ref, max_dt=0.002)
    assert 0 < len(c) < 10 and (c.dt <= 0.002).all()


def test_associate_shorter_reference_matches_each_reference_frame():
    est = smooth_trajectory(n=20, dt=0.1)
    ref = Trajectory(est.timestamps[5:8] + 0.003, est.world_from_cam[5:8])
    a = associate(est, ref, max_dt=0.01)
    np.testing.assert_array_equal(a.ref_index, [0, 1, 2])
    np.testing.assert_array_equal(a.est_index, [5, 6, 7])


def test_associate_tie_takes_the_earlier_frame():
    ref = Trajectory([0.0, 1.0], Pose.identity(2))
    est = Trajectory([0.5], Pose.identity(1))
    assert associate(est, ref, max_dt=0.6).ref_index.tolist() == [0]


# ---------------------------------------------------------------------------------------------- umeyama / align
def test_umeyama_recovers_similarity():
    rng = np.random.default_rng(24)
    x = rng.normal(size=(15, 3))
    R = Q.to_matrix(Q.random((), rng))
    t, s = rng.normal(size=3), 0.37
    y = s * x @ R.T + t
    R2, t2, s2 = umeyama(x, y, with_scale=True)
    np.testing.assert_allclose(R2, R, atol=1e-12)
    np.testing.assert_allclose(t2, t, atol=1e-12)
    assert s2 == pytest.approx(s, rel=1e-12)
    R3, _, s3 = umeyama(x, y @ np.diag([1, 1, -1]), with_scale=False)  # a reflection: still a proper rotation
    assert np.linalg.det(R3) == pytest.approx(1.0) and s3 == 1.0


def test_align_returns_whole_aligned_estimate_and_unpacks():
    rng = np.random.default_rng(25)
    ref = smooth_trajectory()
    est = similarity(ref, Q.random((), rng), np.array([4.0, 0, 0]), 0.5)
    res = align(est, ref, "sim3")
    R, t, s = res
    assert s == pytest.approx(2.0, rel=1e-12)
    np.testing.assert_allclose(res.positions, ref.positions, atol=1e-9)
    assert Q.angle_between(res.quats, ref.quats).max() < 1e-9
    np.testing.assert_allclose(res.apply(est).positions, s * est.positions @ R.T + t, rtol=0, atol=1e-12)
    none = align(est, ref, "none")
    np.testing.assert_array_equal(none.positions, est.positions)


def test_result_types_and_stats():
    ref = smooth_trajectory()
    r = evaluate(ref, ref)
    assert isinstance(r, EvalResult) and isinstance(r.ape, APEResult) and isinstance(r.rpe, RPEResult)
    e = np.array([3.0, 4.0, 0.0, 1.0])
    st = ErrorStats.of(e)
    assert st.rmse == pytest.approx(np.sqrt(26 / 4)) and st.median == 2.0 and st.max == 4.0 and st.min == 0.0
    assert st.std == pytest.approx(np.std(e))
    assert set(st.to_dict()) == {"rmse", "mean", "median", "max"}
    assert st["rmse"] == st.rmse and set(st.to_dict(full=True)) == {"rmse", "mean", "median", "max", "min", "std"}
    with pytest.raises(KeyError):
        st["sse"]
    assert r.ape.trans_stats == r.ape.stats["trans_m"] and r.rpe.rot_stats == r.rpe.stats["rot_deg"]
    d = r.to_dict()
    assert {"pairs", "ape", "rpe"} <= set(d)
    assert set(d["ape"]) == {"rot_deg", "trans_m"} and set(d["rpe"]) == {"rot_deg", "trans_m"}


def test_rpe_delta_in_meters_and_degrees():
    ref = smooth_trajectory(n=30)
    r = rpe(ref, ref, delta=1.0, delta_unit="meters")
    assert r.pairs[0, 0] == 0 and (np.diff(r.pairs, axis=1) >= 1).all()
    steps = np.linalg.norm(np.diff(ref.positions, axis=0), axis=1)
    cum = np.concatenate([[0], np.cumsum(steps)])
    for i, j in r.pairs:
        assert cum[j] - cum[i] >= 1.0 - 1e-12 and cum[j - 1] - cum[i] < 1.0
    rd = rpe(ref, ref, delta=10.0, delta_unit="degrees")
    assert rd.pairs.shape[0] >= 2 and rd.rot_deg.max() < 1e-6


# ---------------------------------------------------------------------------------------------- validation
def test_validation_errors():
    ref = smooth_trajectory(n=10)
    with pytest.raises(PosekitError, match="align: expected one of none, se3, sim3, got 'affine'"):
        evaluate(ref, ref, align="affine")
    with pytest.raises(PosekitError, match="delta: expected a whole number of frames"):
        rpe(ref, ref, delta=1.5)
    with pytest.raises(PosekitError, match="delta: expected a whole number of frames"):
        rpe(ref, ref, delta=0)
    with pytest.raises(PosekitError, match="delta_unit: expected one of"):
        rpe(ref, ref, delta_unit="minutes")  # "seconds" is a unit since issue 28
    with pytest.raises(PosekitError, match="delta: an angle between poses is at most 180"):
        rpe(ref, ref, delta=200, delta_unit="degrees")
    with pytest.raises(PosekitError, match="delta: expected a positive"):
        rpe(ref, ref, delta=-1.0, delta_unit="meters")
    with pytest.raises(PosekitError, match="leaves no pair"):
        rpe(ref, ref, delta=10)
    with pytest.raises(PosekitError, match="max_dt: expected a finite non-negative number"):
        associate(ref, ref, max_dt=-1)
    with pytest.raises(PosekitError, match="offset: expected a number"):
        associate(ref, ref, offset="soon")
    with pytest.raises(PosekitError, match="no matching timestamps within max_dt"):
        associate(ref, ref.replace(timestamps=ref.timestamps + 100))
    with pytest.raises(PosekitError, match="est: expected a posekit.Trajectory"):
        ape(np.zeros(3), ref)
    with pytest.raises(PosekitError, match="se3 alignment needs at least 3 associated frames"):
        align(ref[:2], ref[:2], "se3")
    still = Trajectory(np.arange(5.0), Pose(Q.random(5, np.random.default_rng(26)), np.zeros((5, 3))))
    with pytest.raises(PosekitError, match="centres coincide"):
        align(still, still, "sim3")
    with pytest.raises(PosekitError, match=r"umeyama: expected two \(N, 3\) point sets"):
        umeyama(np.zeros((4, 3)), np.zeros((5, 3)))
    with pytest.raises(PosekitError, match="at least 2 point pairs"):
        umeyama(np.zeros((1, 3)), np.zeros((1, 3)))
    with pytest.raises(PosekitError, match="no values"):
        ErrorStats.of(np.array([]))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_est=st.integers(1, 25), n_ref=st.integers(1, 25),
       max_dt=st.floats(0.0, 0.2), offset=st.floats(-0.3, 0.3))
def test_associate_equals_evo_linear_search(seed, n_est, n_ref, max_dt, offset):
    """Brute force as evo's matching_time_indices: each frame of the shorter one, argmin over the other."""
    rng = np.random.default_rng(seed)
    t_est = np.cumsum(rng.uniform(0.01, 0.2, n_est))
    t_ref = np.cumsum(rng.uniform(0.01, 0.2, n_ref))
    est = Trajectory(t_est, Pose.identity(n_est))
    ref = Trajectory(t_ref, Pose.identity(n_ref))
    pairs = []
    if n_est > n_ref:
        for j, tr in enumerate(t_ref):
            d = np.abs((t_est + offset) - tr)
            i = int(np.argmin(d))
            if d[i] <= max_dt:
                pairs.append((i, j))
    else:
        for i, te in enumerate(t_est + offset):
            d = np.abs(t_ref - te)
            j = int(np.argmin(d))
            if d[j] <= max_dt:
                pairs.append((i, j))
    if not pairs:
        with pytest.raises(PosekitError, match="no matching timestamps"):
            associate(est, ref, max_dt=max_dt, offset=offset)
        return
    a = associate(est, ref, max_dt=max_dt, offset=offset)
    assert a.pairs.tolist() == [list(p) for p in pairs]


def test_an_alignment_stands_for_its_aligned_trajectory():
    rng = np.random.default_rng(27)
    ref = smooth_trajectory()
    est = similarity(ref, Q.random((), rng), np.array([0.0, 1.0, 0.0]), 1.7)
    aligned = align(est, ref, "sim3")
    assert ape(aligned, ref).trans_m.max() < 1e-9
    assert ape(aligned, ref).trans_m.max() == pytest.approx(ape(est, ref, align="sim3").trans_m.max(), abs=1e-12)


# ---------------------------------------------------------------------------------------------- gaps (issue 17)
def test_association_keeps_a_pair_exactly_max_dt_apart():
    """``dt <= max_dt`` is kept (evo's rule): binary-exact times 0.25 s apart pair at max_dt = 0.25, not at 0.125."""
    from posekit.sync import match_nearest

    ia, ib, dt = match_nearest([0.0, 1.0], [0.25, 1.5], 0.25)
    assert ia.tolist() == [0] and ib.tolist() == [0] and dt.tolist() == [0.25]
    est = Trajectory([0.0, 1.0, 2.0], Pose.identity(3))
    ref = Trajectory([0.25, 1.125, 2.5], Pose.identity(3))
    assert associate(est, ref, max_dt=0.25).pairs.tolist() == [[0, 0], [1, 1]]
    assert associate(est, ref, max_dt=0.125).pairs.tolist() == [[1, 1]]
    assert associate(est, ref, max_dt=0.0, offset=0.125).pairs.tolist() == [[1, 1]]


def test_association_of_equal_lengths_pairs_each_estimate_frame():
    """Equally long: each estimate frame takes its nearest reference frame (the estimate is 'the shorter'), so
    est [0, 1] with ref [0.75, 1] gives (0, 0), (1, 1); the other way round would give (1, 0), (1, 1)."""
    from posekit.sync import match_nearest

    ia, ib, _ = match_nearest([0.0, 1.0], [0.75, 1.0], 1.0)
    assert ia.tolist() == [0, 1] and ib.tolist() == [0, 1]
    ia, ib, _ = match_nearest([0.75, 1.0], [0.0, 1.0], 1.0)
    assert ia.tolist() == [0, 1] and ib.tolist() == [1, 1]
    # one longer than the other: each frame of the shorter one pairs (here the reference's)
    ia, ib, _ = match_nearest([0.0, 0.5, 1.0], [0.75, 1.0], 1.0)
    assert ia.tolist() == [1, 2] and ib.tolist() == [0, 1]


def test_rpe_pairs_by_distance_and_angle_come_from_the_estimate():
    """The estimate walks 1 m (turns 10°) per frame, the reference 2 m (5°): with delta 1.5 m (19.5°) the pairs are
    every second estimate frame, (0, 2), (2, 4), ..., where the estimate moved 2 m (20°) and the reference 4 m
    (10°): errors of 2 m (10°) each. Pairs from the reference would be every frame (every fourth)."""
    n = 10
    i = np.arange(n, dtype=float)
    line = Trajectory(i, Pose.identity(n))
    est = line.replace(world_from_cam=Pose(Q.identity(n), np.outer(i, [1.0, 0, 0])))
    ref = line.replace(world_from_cam=Pose(Q.identity(n), np.outer(i, [2.0, 0, 0])))
    r = rpe(est, ref, delta=1.5, delta_unit="meters")
    assert r.pairs.tolist() == [[0, 2], [2, 4], [4, 6], [6, 8]]
    np.testing.assert_allclose(r.trans_m, 2.0, atol=1e-12)
    np.testing.assert_allclose(r.rot_deg, 0.0, atol=1e-12)
    r = rpe(ref, est, delta=3.0, delta_unit="meters")
    assert r.pairs.tolist() == [[0, 2], [2, 4], [4, 6], [6, 8]]
    z = [0.0, 0.0, 1.0]
    est = line.replace(world_from_cam=Pose(Q.from_axis_angle(z, 10.0 * i, degrees=True), np.zeros((n, 3))))
    ref = line.replace(world_from_cam=Pose(Q.from_axis_angle(z, 5.0 * i, degrees=True), np.zeros((n, 3))))
    for delta, unit in ((19.5, "degrees"), (np.deg2rad(19.5), "radians")):
        r = rpe(est, ref, delta=delta, delta_unit=unit)
        assert r.pairs.tolist() == [[0, 2], [2, 4], [4, 6], [6, 8]]
        np.testing.assert_allclose(r.rot_deg, 10.0, atol=1e-9)
        np.testing.assert_allclose(r.trans_m, 0.0, atol=1e-12)
    assert rpe(ref, est, delta=19.5, delta_unit="degrees").pairs.tolist() == [[0, 4], [4, 8]]


# ---------------------------------------------------------------------------------------------- from the mutation run
def _line(n=6, step=1.0, t0=0.0):
    """n frames 1 s apart moving ``step`` m along x, turning 10° a frame about z (binary-exact times)."""
    i = np.arange(n, dtype=float)
    turn = Q.from_axis_angle([0, 0, 1.0], 10.0 * i, degrees=True)
    return Trajectory(t0 + i, Pose(turn, np.outer(step * i, [1, 0, 0])))


def test_every_function_names_the_trajectory_argument_it_rejects():
    t = _line()
    for fn in (associate, align, ape, rpe, evaluate):
        with pytest.raises(PosekitError, match="^est: expected a posekit.Trajectory"):
            fn("est.tum", t)
        with pytest.raises(PosekitError, match="^ref: expected a posekit.Trajectory"):
            fn(t, "ref.tum")


def test_defaults_no_alignment_max_dt_10_ms_consecutive_frames():
    ref = _line()
    moved = ref.replace(world_from_cam=Pose(ref.quats, ref.positions + [0.0, 3.0, 4.0]))  # 5 m off, same turns
    np.testing.assert_allclose(ape(moved, ref).trans_m, 5.0, atol=1e-12)  # align="none" by default
    r = evaluate(moved, ref)
    np.testing.assert_allclose(r.ape.trans_m, 5.0, atol=1e-12)
    assert r.rpe.pairs.tolist() == [[0, 1], [1, 2], [2, 3], [3, 4], [4, 5]]  # delta = 1 frame by default
    assert rpe(moved, ref).pairs.tolist() == r.rpe.pairs.tolist()
    np.testing.assert_allclose(align(moved, ref).translation, [0.0, -3.0, -4.0], atol=1e-12)  # se3 by default
    assert align(moved, ref).method == "se3" and r.align == "none"
    late = ref.replace(timestamps=ref.timestamps + 0.015)  # 15 ms: beyond the default max_dt of 10 ms
    for fn in (associate, align, ape, rpe, evaluate):
        with pytest.raises(PosekitError, match=r"no matching timestamps within max_dt = 0\.01 s"):
            fn(late, ref)
        fn(ref.replace(timestamps=ref.timestamps + 0.0078125), ref)  # 7.8 ms: within it
        fn(late, ref, max_dt=0.02)  # and a given max_dt reaches the association
    for fn in (align, ape, rpe, evaluate):  # the offset reaches the association
        fn(ref.replace(timestamps=ref.timestamps + 0.5), ref, offset=-0.5)


def test_no_alignment_is_the_identity_and_se3_needs_three_frames():
    ref = _line()
    moved = ref.replace(world_from_cam=Pose(Q.multiply(Q.from_axis_angle([1.0, 0, 0], 0.3), ref.quats),
                                            Q.rotate(Q.from_axis_angle([1.0, 0, 0], 0.3), ref.positions) + 1.0))
    none = align(moved, ref, "none")
    assert none.method == "none" and none.scale == 1.0
    np.testing.assert_array_equal(none.rotation, np.eye(3))
    np.testing.assert_array_equal(none.translation, np.zeros(3))
    np.testing.assert_array_equal(none.positions, moved.positions)
    se3 = align(moved, ref, "se3")
    assert se3.method == "se3" and ape(se3, ref).trans_m.max() < 1e-12
    for fn in (ape, rpe, evaluate):  # the method reaches the alignment
        r = fn(moved, ref, align="se3")
        assert r.alignment.method == "se3"
        assert (r.ape if fn is evaluate else r).trans_m.max() < 1e-12
    for m in ("se3", "sim3"):
        assert align(moved[:3], ref, m).method == m  # three frames are enough
        with pytest.raises(PosekitError, match=f"^align: {m} alignment needs at least 3 associated frames, got 2$"):
            align(moved[:2], ref, m)


def test_results_carry_their_inputs():
    ref = _line()
    est = ref.replace(timestamps=ref.timestamps + 0.0078125)
    a = ape(est, ref)
    np.testing.assert_array_equal(a.timestamps, est.timestamps)
    r = rpe(est, ref, delta=2.0, delta_unit="meters")
    assert r.delta == 2.0 and r.delta_unit == "meters" and len(r.association) == 6
    assert r.alignment.method == "none"
    assert r.pairs.tolist() == [[0, 2], [2, 4]]  # the path reaches exactly 2 m at frames 2 and 4 (>= delta)
    np.testing.assert_array_equal(r.timestamps, est.timestamps[[2, 4]])
    one = rpe(est[:3], ref, delta=2.0, delta_unit="meters")  # exactly one pair
    assert one.pairs.tolist() == [[0, 2]]
    d = evaluate(est, ref, align="se3", delta=2.0, delta_unit="meters", max_dt=0.0625).to_dict()
    assert set(d) == {"pairs", "ape", "rpe", "align", "scale", "max_dt", "rpe_pairs", "delta", "delta_unit"}
    assert (d["align"], d["scale"], d["max_dt"], d["rpe_pairs"], d["delta"], d["delta_unit"], d["pairs"]) == \
        ("se3", 1.0, 0.0625, 2, 2.0, "meters", 6)
    assert evaluate(est, ref, align="sim3").to_dict()["scale"] == pytest.approx(1.0, abs=1e-12)
    assert evaluate(est, ref).to_dict()["rpe_pairs"] == 5  # consecutive frames


def test_delta_validation_messages():
    t = _line()
    with pytest.raises(PosekitError, match="^delta: expected a number, got 'x'$"):
        rpe(t, t, delta="x", delta_unit="meters")
    with pytest.raises(PosekitError, match="^delta: expected a positive meter count, got 0$"):
        rpe(t, t, delta=0, delta_unit="meters")
    with pytest.raises(PosekitError, match="^delta: expected a positive degree count, got -1$"):
        rpe(t, t, delta=-1, delta_unit="degrees")
    with pytest.raises(PosekitError, match=r"^delta: an angle between poses is at most 3\.14159 radians, got 4$"):
        rpe(t, t, delta=4, delta_unit="radians")
    turn = Trajectory(np.arange(3.0), Pose(Q.from_axis_angle([0, 0, 1.0], [0.0, 90.0, 180.0], degrees=True),
                                           np.zeros((3, 3))))
    assert rpe(turn, turn, delta=180.0, delta_unit="degrees").pairs.tolist() == [[0, 2]]  # 180° itself is allowed
    with pytest.raises(PosekitError,
                       match="^delta_unit: expected one of frames, meters, degrees, radians, seconds, got 's'$"):
        rpe(t, t, delta_unit="s")
    with pytest.raises(PosekitError, match="^offset: expected a finite number, got nan$"):
        ape(t, t, offset=float("nan"))
    with pytest.raises(PosekitError, match="^max_dt: expected a finite non-negative number, got -1$"):
        ape(t, t, max_dt=-1)


def test_umeyama_edge_cases():
    with pytest.raises(PosekitError, match=r"^umeyama: expected two \(N, 3\) point sets, got \(3,\) and \(3,\)$"):
        umeyama(np.zeros(3), np.zeros(3))
    x = np.array([[0.0, 0, 0], [1.0, 2, 3]])
    R, t, s = umeyama(x, x + [1.0, 2, 3], with_scale=True)  # two points are enough (the rotation about them is free)
    np.testing.assert_allclose(s * x @ R.T + t, x + [1.0, 2, 3], atol=1e-12)
    assert s == pytest.approx(1.0)
    assert umeyama(x, 2 * x)[2] == 1.0 and umeyama(x, 2 * x, with_scale=True)[2] == pytest.approx(2.0)  # no scale
    with pytest.raises(PosekitError, match="^umeyama: the estimate's camera centres coincide; the sim3 scale is"):
        umeyama(np.ones((4, 3)), np.arange(12.0).reshape(4, 3), with_scale=True)


def test_association_array_and_error_stats_access():
    ref = _line()
    a = associate(ref, ref)
    assert np.asarray(a).dtype == np.intp
    f = np.asarray(a, dtype=np.float32)
    assert f.dtype == np.float32 and f.tolist() == [[i, i] for i in range(6)]
    st = ErrorStats.of(np.array([3.0, 4.0, 0.0, 1.0]))
    want = {"rmse": np.sqrt(26 / 4), "mean": 2.0, "median": 2.0, "max": 4.0, "min": 0.0, "std": np.sqrt(2.5)}
    for k, v in want.items():
        assert st[k] == pytest.approx(v, abs=1e-15), k
    with pytest.raises(KeyError, match="'p90'"):
        st["p90"]
    assert st.to_dict(full=True) == pytest.approx(want, abs=1e-15)
    assert set(st.to_dict()) == {"rmse", "mean", "median", "max"}
    with pytest.raises(PosekitError, match="^errors: no values to summarise$"):
        ErrorStats.of(np.array([]))
