"""Issue 28, metrics: the new alignments (posyaw, scale, origin, so3, align_frames), the RPE options (seconds,
all pairs, pairs from the reference, a time range), the KITTI odometry metric and rpg's relative error over
sub-trajectories.

Where evo has the option, posekit must give evo 1.38.1's figures on the real files of tests/data/ to 1e-6 relative
(``tests/data/evo_reference_options.json``, made by ``scripts/evo_reference_options.py``). Where evo has nothing
(KITTI, rpg segments, posyaw), a second implementation written here from the definitions (loops over 4x4 matrices,
no posekit code) and cases worked by hand (a straight drive with a known drift) are the references.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run_main

from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.evaluate import align, ape, evaluate, kitti, parse_lengths, posyaw_fit, rpe, segments
from posekit.io import read_trajectory
from posekit.pose import Pose
from posekit.trajectory import Trajectory

DATA = Path(__file__).resolve().parent / "data"
EVO = json.loads((DATA / "evo_reference_options.json").read_text())
STATS = ("rmse", "mean", "median", "std", "min", "max", "sse")


def _pair(key: str) -> tuple[Trajectory, Trajectory]:
    entry = EVO["pairs"][key]
    if key == "kitti":
        times = DATA / entry["times"]
        return read_trajectory(DATA / entry["est"], times=times), read_trajectory(DATA / entry["ref"], times=times)
    return read_trajectory(DATA / entry["est"]), read_trajectory(DATA / entry["ref"])


_PAIRS: dict[str, tuple[Trajectory, Trajectory]] = {}


def _cached(key: str) -> tuple[Trajectory, Trajectory]:
    if key not in _PAIRS:
        _PAIRS[key] = _pair(key)
    return _PAIRS[key]


CASES = [(key, name) for key, entry in EVO["pairs"].items() for name in entry["cases"]]


# ---------------------------------------------------------------------------------------------- evo's figures
def test_the_stored_evo_figures_cover_every_option_evo_has():
    names = {name for _, name in CASES}
    flags = " ".join(EVO["pairs"]["tum"]["cases"][n]["trans"]["command"] for n in names)
    for flag in ("--align_origin", "--n_to_align", " -s ", "--all_pairs", "--pairs_from_reference", "--t_start",
                 "--t_end", "--delta_tol", "-as"):
        assert flag in flags + " ", flag
    assert EVO["evo"] == "1.38.1" and set(EVO["pairs"]) == {"tum", "euroc_vs_tum", "kitti"}


@pytest.mark.parametrize(("key", "name"), CASES)
def test_equals_evo_on_real_files(key, name):
    case = EVO["pairs"][key]["cases"][name]
    est, ref = _cached(key)
    opts = dict(case["posekit"])
    if case["trans"]["command"].startswith("evo_ape"):
        res = ape(est, ref, **opts)
    else:
        res = rpe(est, ref, **opts)
    for ours, theirs in ((res.trans_m, case["trans"]), (res.rot_deg, case["rot_deg"])):
        assert ours.size == theirs["pairs"], theirs["command"]
        st = {"rmse": np.sqrt(np.mean(ours**2)), "mean": ours.mean(), "median": np.median(ours), "std": ours.std(),
              "min": ours.min(), "max": ours.max(), "sse": np.sum(ours**2)}
        # the KITTI files hold float32-rounded matrices, which evo and posekit make orthonormal differently:
        # there the smallest errors (~1e-3 m) differ by up to ~3e-9 m, below the files' own float32 resolution
        # (~6e-8 m on metre-sized values): a 1e-7 floor (m, deg) for that pair
        floor = 1e-7 if key == "kitti" else 1e-12
        for k in STATS:
            assert st[k] == pytest.approx(theirs[k], rel=1e-6, abs=floor), (theirs["command"], k)


def test_full_statistics_include_sse():
    est, ref = _cached("tum")
    st = ape(est, ref, align="scale").trans_stats.to_full_dict()
    case = EVO["pairs"]["tum"]["cases"]["ape_scale"]["trans"]
    assert list(st) == list(STATS)
    assert all(st[k] == pytest.approx(case[k], rel=1e-6) for k in STATS)


# ---------------------------------------------------------------------------------------------- helpers
def _traj(t: np.ndarray, pos: np.ndarray, quats: np.ndarray | None = None) -> Trajectory:
    q = np.tile([1.0, 0, 0, 0], (len(t), 1)) if quats is None else quats
    return Trajectory(t, Pose(q, pos))


def _rand_path(rng: np.random.Generator, n: int = 120, scale: float = 1.0) -> Trajectory:
    t = np.arange(n) * 0.1
    pos = np.cumsum(rng.normal(scale=0.3 * scale, size=(n, 3)), axis=0)
    q = Q.random(n, rng=rng) if hasattr(Q, "random") else None
    if q is None:
        q = rng.normal(size=(n, 4))
        q /= np.linalg.norm(q, axis=1, keepdims=True)
    return _traj(t, pos, q)


def _mat(q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """4x4 world_from_cam from [w, x, y, z] and a centre, written out (Rodrigues-free: the quaternion formula)."""
    w, x, y, z = q / np.linalg.norm(q)
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def _angle(R: np.ndarray) -> float:
    return math.acos(max(min(0.5 * (np.trace(R[:3, :3]) - 1.0), 1.0), -1.0))


def _rz(a: float) -> np.ndarray:
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1.0]])


def _rx(a: float) -> np.ndarray:
    return np.array([[1.0, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])


def _ry(a: float) -> np.ndarray:
    return np.array([[math.cos(a), 0, math.sin(a)], [0, 1.0, 0], [-math.sin(a), 0, math.cos(a)]])


# ---------------------------------------------------------------------------------------------- posyaw
def test_posyaw_equals_a_brute_force_4dof_least_squares():
    rng = np.random.default_rng(1)
    src = rng.normal(size=(40, 3)) * [3, 2, 0.5]
    theta, t = 0.7, np.array([1.0, -2.0, 0.3])
    dst = src @ _rz(theta).T + t + rng.normal(scale=0.05, size=src.shape)
    R, tr = posyaw_fit(src, dst)

    def cost(a: float) -> float:  # translation at its optimum for this yaw
        Rz = _rz(a)
        tt = dst.mean(0) - Rz @ src.mean(0)
        return float(np.sum((dst - src @ Rz.T - tt) ** 2))

    grid = np.linspace(-math.pi, math.pi, 20001)
    a0 = grid[np.argmin([cost(a) for a in grid])]
    lo, hi = a0 - 1e-3, a0 + 1e-3
    for _ in range(100):  # golden-section refinement
        m1, m2 = lo + 0.382 * (hi - lo), lo + 0.618 * (hi - lo)
        lo, hi = (lo, m2) if cost(m1) < cost(m2) else (m1, hi)
    best = 0.5 * (lo + hi)
    assert R == pytest.approx(_rz(best), abs=1e-7)
    assert tr == pytest.approx(dst.mean(0) - _rz(best) @ src.mean(0), abs=1e-7)
    assert R[2] == pytest.approx([0, 0, 1]) and R[:, 2] == pytest.approx([0, 0, 1])


def test_posyaw_leaves_roll_pitch_that_se3_absorbs():
    """An estimate tilted by 3° of roll (a gravity error) and turned by 40° of yaw: posyaw removes the yaw and
    leaves the tilt in the APE, se3 absorbs both."""
    rng = np.random.default_rng(2)
    n = 200
    t = np.arange(n) * 0.1
    s = np.linspace(0, 4 * math.pi, n)
    ref_pos = np.column_stack([10 * np.cos(s), 6 * np.sin(s), 2 * np.sin(0.5 * s)])
    ref_q = Q.from_matrix(np.stack([_rz(a) for a in s]))
    ref = _traj(t, ref_pos, ref_q)
    R_err = _rz(math.radians(40)) @ _rx(math.radians(3))  # est_world_from_ref_world
    est_pos = ref_pos @ R_err.T + [5, -1, 2] + rng.normal(scale=1e-3, size=(n, 3))
    est_q = Q.multiply(Q.from_matrix(R_err), ref_q)
    est = _traj(t, est_pos, est_q)
    e_posyaw = ape(est, ref, align="posyaw")
    e_se3 = ape(est, ref, align="se3")
    assert np.median(e_posyaw.rot_deg) == pytest.approx(3.0, abs=0.05)  # the roll stays
    assert e_posyaw.trans_stats.rmse > 0.1  # and the tilted path shows in the positions
    assert e_se3.rot_stats.max < 0.05 and e_se3.trans_stats.rmse < 3e-3
    # the figures are the 4-DoF closed form's: yaw from C = Σ (p - p̄)(q - q̄)ᵀ, then t = q̄ - R p̄
    pc, qc = est_pos - est_pos.mean(0), ref_pos - ref_pos.mean(0)
    C = pc.T @ qc
    yaw = math.atan2(C[0, 1] - C[1, 0], C[0, 0] + C[1, 1])
    Rz = _rz(yaw)
    tz = ref_pos.mean(0) - Rz @ est_pos.mean(0)
    want = np.linalg.norm(est_pos @ Rz.T + tz - ref_pos, axis=1)
    assert e_posyaw.trans_m == pytest.approx(want, abs=1e-9)
    al = align(est, ref, "posyaw")
    assert al.rotation == pytest.approx(Rz, abs=1e-12) and al.translation == pytest.approx(tz, abs=1e-9)


def test_posyaw_on_one_frame_uses_the_orientation_as_rpg():
    ref = _traj(np.arange(5.0), np.arange(15.0).reshape(5, 3))
    q = Q.from_matrix(_rz(0.5) @ _rx(0.2))
    est = _traj(np.arange(5.0), np.arange(15.0).reshape(5, 3) @ _rz(0.5).T, np.tile(q, (5, 1)))
    al = align(est, ref, "posyaw", align_frames=1)
    C = Q.to_matrix(q) @ np.eye(3)
    assert al.rotation == pytest.approx(_rz(math.atan2(C[0, 1] - C[1, 0], C[0, 0] + C[1, 1])), abs=1e-12)
    assert al.frames == 1
    assert al.apply(est).positions[0] == pytest.approx(ref.positions[0], abs=1e-12)


# ---------------------------------------------------------------------------------------------- other alignments
def test_scale_origin_so3_alignments_by_hand():
    rng = np.random.default_rng(3)
    ref = _rand_path(rng, 60)
    # scale: an estimate at half the scale about the origin gets s = 2 and errors 0
    est = _traj(ref.timestamps, ref.positions * 0.5, ref.quats)
    al = align(est, ref, "scale")
    assert al.scale == pytest.approx(2.0) and al.rotation == pytest.approx(np.eye(3))
    assert ape(est, ref, align="scale").trans_stats.max < 1e-9
    # origin: the first poses coincide after it
    R = _rz(0.3) @ _ry(-0.2)
    est = _traj(ref.timestamps, ref.positions @ R.T + [1, 2, 3], Q.multiply(Q.from_matrix(R), ref.quats))
    e = ape(est, ref, align="origin")
    assert e.trans_m[0] < 1e-12 and e.rot_deg[0] < 1e-6 and e.trans_stats.max < 1e-9
    # so3: a rotation about the origin only; a translated estimate keeps its offset
    est = _traj(ref.timestamps, ref.positions @ R.T, Q.multiply(Q.from_matrix(R), ref.quats))
    al = align(est, ref, "so3")
    assert al.translation == pytest.approx(np.zeros(3)) and al.rotation == pytest.approx(R.T, abs=1e-9)
    assert ape(est, ref, align="so3").trans_stats.max < 1e-9


def test_align_frames_fits_on_the_first_frames_only():
    rng = np.random.default_rng(4)
    ref = _rand_path(rng, 80)
    pos = ref.positions.copy()
    pos[40:] += [5.0, 0, 0]  # the second half is off; fitting on the first 40 leaves it in the errors
    est = _traj(ref.timestamps, pos, ref.quats)
    e = ape(est, ref, align="se3", align_frames=40)
    assert e.trans_m[:40].max() < 1e-9 and e.trans_m[40:] == pytest.approx(5.0)
    assert align(est, ref, "se3", align_frames=500).frames == 80  # more than there are: all
    with pytest.raises(PosekitError, match="align_frames: the 'origin' alignment fits nothing"):
        align(est, ref, "origin", align_frames=3)
    with pytest.raises(PosekitError, match="align_frames: expected a whole number of frames ≥ 1, got 0"):
        align(est, ref, "se3", align_frames=0)
    with pytest.raises(PosekitError, match="align: se3 alignment needs at least 3 associated frames, got 2"):
        align(est, ref, "se3", align_frames=2)
    with pytest.raises(PosekitError, match="or a 4-DoF / partial alignment: posyaw, scale, origin, so3"):
        align(est, ref, "affine")


# ---------------------------------------------------------------------------------------------- RPE options
def test_rpe_seconds_consecutive_and_all_pairs():
    rng = np.random.default_rng(5)
    n = 101
    t = 100.0 + np.arange(n) * 0.1  # 10 Hz
    ref = _rand_path(rng, n).replace(timestamps=t)
    r = rpe(ref, ref, delta=1.0, delta_unit="seconds")
    assert r.pairs[:3].tolist() == [[0, 10], [10, 20], [20, 30]] and len(r.pairs) == 10  # 1 s, not 11 frames
    r = rpe(ref, ref, delta=1.0, delta_unit="seconds", all_pairs=True, delta_tol=0.05)
    assert len(r.pairs) == n - 10 and (np.diff(r.pairs, axis=1) == 10).all()
    # uneven stamps: a 0.25 s gap; the all-pairs partner is the nearest stamp to t_i + delta within 10 %
    t2 = np.concatenate([np.arange(10) * 0.1, 1.15 + np.arange(10) * 0.1])
    tr = _traj(t2, np.zeros((20, 3)))
    pairs = rpe(tr, tr, delta=0.5, delta_unit="seconds", all_pairs=True).pairs
    for i, j in pairs:
        dts = t2[i + 1:] - t2[i]
        k = i + 1 + int(np.argmin(np.abs(dts - 0.5)))
        assert j == k and abs(t2[j] - t2[i] - 0.5) <= 0.05 + 1e-12
    assert 5 not in pairs[:, 0]  # 0.5 s after 0.5 s is 1.0 s: the nearest stamp, 1.15 s, is 0.15 s off


def test_rpe_all_pairs_frames_and_pairs_from_reference_by_hand():
    rng = np.random.default_rng(6)
    ref = _rand_path(rng, 30)
    est = _traj(ref.timestamps, ref.positions * 2.0, ref.quats)  # twice the path: different meter pairs
    assert rpe(est, ref, delta=3, all_pairs=True).pairs.tolist() == [[i, i + 3] for i in range(27)]
    step = np.linalg.norm(np.diff(ref.positions, axis=0), axis=1)
    d = 2.0 * step.mean()
    on_ref = rpe(est, ref, delta=d, delta_unit="meters", pairs_from="reference").pairs
    on_est = rpe(est, ref, delta=d, delta_unit="meters").pairs
    # by hand on the reference: accumulate the path until it reaches d
    ids, acc = [0], 0.0
    for k, s in enumerate(step, start=1):
        acc += s
        if acc >= d:
            ids.append(k)
            acc = 0.0
    assert on_ref.tolist() == [[a, b] for a, b in zip(ids, ids[1:])]
    assert len(on_est) > len(on_ref)
    with pytest.raises(PosekitError, match="pairs_from: expected one of estimate, reference, got 'both'"):
        rpe(est, ref, pairs_from="both")


def test_time_range_drops_reference_frames_outside():
    rng = np.random.default_rng(7)
    ref = _rand_path(rng, 50)
    r = rpe(ref, ref, t_start=1.0, t_end=2.0)
    assert len(r.association) == 11 and r.association.ref_index[0] == 10
    e = ape(ref, ref, t_start=3.05)
    assert e.timestamps[0] == pytest.approx(3.1)
    with pytest.raises(PosekitError, match="t_start: 3.000000 s is after t_end 2.000000 s"):
        ape(ref, ref, t_start=3.0, t_end=2.0)
    with pytest.raises(PosekitError, match="no reference frame within 10.000000..11.000000 s"):
        ape(ref, ref, t_start=10.0, t_end=11.0)


# ---------------------------------------------------------------------------------------------- KITTI
def _kitti_reference(est: list[np.ndarray], gt: list[np.ndarray]) -> list[tuple[int, float, float, float, float]]:
    """The devkit's calcSequenceErrors, written from its definition with plain loops."""
    dist = [0.0]
    for i in range(1, len(gt)):
        dist.append(dist[-1] + float(np.linalg.norm(gt[i][:3, 3] - gt[i - 1][:3, 3])))
    out = []
    for first in range(0, len(gt), 10):
        for length in (100, 200, 300, 400, 500, 600, 700, 800):
            last = next((i for i in range(first, len(dist)) if dist[i] > dist[first] + length), -1)
            if last == -1:
                continue
            d_gt = np.linalg.inv(gt[first]) @ gt[last]
            d_es = np.linalg.inv(est[first]) @ est[last]
            err = np.linalg.inv(d_es) @ d_gt
            speed = length / (0.1 * (last - first + 1))
            out.append((first, length, _angle(err) / length, float(np.linalg.norm(err[:3, 3])) / length, speed))
    return out


def _drive(rng: np.random.Generator, n: int = 1400, noise: bool = True) -> tuple[Trajectory, Trajectory]:
    """A car at 1 m a frame (10 m/s at 10 Hz) on a curvy road; the estimate with a drifting heading."""
    t = np.arange(n) * 0.1
    heading = 0.6 * np.sin(np.arange(n) / 150.0)
    pos = np.column_stack([np.cumsum(np.cos(heading)), np.cumsum(np.sin(heading)), 0.02 * np.sin(np.arange(n) / 40)])
    q = Q.from_matrix(np.stack([_rz(h) for h in heading]))
    gt = _traj(t, pos, q)
    h2 = heading + np.cumsum(rng.normal(scale=2e-4, size=n)) if noise else heading + 1e-4 * np.arange(n)
    step = np.linalg.norm(np.diff(pos, axis=0), axis=1) * 1.01
    pos2 = np.vstack([pos[:1], pos[:1] + np.cumsum(step[:, None] * np.column_stack(
        [np.cos(h2[1:]), np.sin(h2[1:]), np.zeros(n - 1)]), axis=0)])
    pos2[:, 2] = pos[:, 2]
    est = _traj(t, pos2, Q.from_matrix(np.stack([_rz(h) for h in h2])))
    return est, gt


def test_kitti_equals_a_second_implementation():
    rng = np.random.default_rng(8)
    est, gt = _drive(rng)
    res = kitti(est, gt)
    E = [_mat(q, p) for q, p in zip(est.quats, est.positions, strict=True)]
    G = [_mat(q, p) for q, p in zip(gt.quats, gt.positions, strict=True)]
    want = _kitti_reference(E, G)
    assert len(want) == res.trans_err.size > 300
    assert res.first_frame.tolist() == [w[0] for w in want] and res.length_m.tolist() == [w[1] for w in want]
    assert res.rot_err == pytest.approx([w[2] for w in want], rel=1e-6, abs=1e-12)
    assert res.trans_err == pytest.approx([w[3] for w in want], rel=1e-9)
    assert res.speed_mps == pytest.approx([w[4] for w in want], rel=1e-12)
    d = res.to_dict()
    assert d["trans_pct"] == pytest.approx(100 * np.mean([w[3] for w in want]), rel=1e-9)
    assert d["rot_deg_per_100m"] == pytest.approx(np.degrees(np.mean([w[2] for w in want])) * 100, rel=1e-6)
    assert d["segments"] == len(want) and list(d["lengths"]) == ["100", "200", "300", "400", "500", "600", "700",
                                                                   "800"]
    for key, row in d["lengths"].items():
        sel = [w for w in want if w[1] == float(key)]
        assert row["segments"] == len(sel)
        assert row["trans_pct"] == pytest.approx(100 * np.mean([w[3] for w in sel]), rel=1e-9)
    # the devkit's speed rows: segments within 2 m/s of 2, 4, ..., 24 m/s, at least 3 of them
    assert set(d["speeds"]) == {str(v) for v in range(2, 25, 2)
                                if sum(abs(w[4] - v) < 2.0 for w in want) >= 3}
    assert d["speeds"]["10"]["speed_kmh"] == pytest.approx(36.0)


def test_kitti_straight_drive_with_a_known_drift():
    """A straight 1,000 m drive at 1 m a frame; the estimate travels 2 % too far, and turns 0.001 rad about z per
    frame more than the truth. Each segment's error follows by hand."""
    n = 1001
    t = np.arange(n) * 0.1
    gt = _traj(t, np.column_stack([np.arange(n, dtype=float), np.zeros(n), np.zeros(n)]))
    est = _traj(t, np.column_stack([1.02 * np.arange(n), np.zeros(n), np.zeros(n)]))
    res = kitti(est, gt)
    # the segment of length L from frame f ends at the first frame beyond f + L: f + L + 1, so |t| = 0.02 (L + 1)
    assert res.last_frame.tolist() == (res.first_frame + res.length_m.astype(int) + 1).tolist()
    assert res.trans_err == pytest.approx(0.02 * (res.length_m + 1) / res.length_m, rel=1e-12)
    assert res.rot_err == pytest.approx(np.zeros(res.rot_err.size), abs=1e-12)
    n_seg = sum(len(range(0, n - L - 1, 10)) for L in range(100, 801, 100))
    assert res.trans_err.size == n_seg
    # a yaw drift only (same positions): the error is the yaw gap over L frames + 1
    yaw = 0.001 * np.arange(n)
    est2 = _traj(t, gt.positions, Q.from_matrix(np.stack([_rz(a) for a in yaw])))
    res2 = kitti(est2, gt)
    assert res2.rot_err == pytest.approx(0.001 * (res2.length_m + 1) / res2.length_m, rel=1e-9)
    assert res2.to_dict()["rot_deg_per_100m"] == pytest.approx(
        np.degrees(np.mean(0.001 * (res2.length_m + 1) / res2.length_m)) * 100, rel=1e-9)


def test_kitti_refuses_a_short_path():
    tr = _traj(np.arange(10.0), np.column_stack([np.arange(10.0), np.zeros(10), np.zeros(10)]))
    with pytest.raises(PosekitError, match=r"kitti: the reference's path \(9.0 m over 10 associated frames\)"):
        kitti(tr, tr)


def test_eval_kitti_json_on_kitti_format_files(tmp_path, capsys):
    """``posekit eval EST REF --kitti --json`` on KITTI files without times (frame by frame)."""
    rng = np.random.default_rng(9)
    est, gt = _drive(rng, n=1000)
    for name, tr in (("est.txt", est), ("gt.txt", gt)):
        rows = np.concatenate([np.concatenate([Q.to_matrix(tr.quats), tr.positions[:, :, None]], axis=2)
                               .reshape(-1, 12)])
        (tmp_path / name).write_text("".join(" ".join(f"{v:.9e}" for v in r) + "\n" for r in rows))
    code, out, err = run_main(["eval", str(tmp_path / "est.txt"), str(tmp_path / "gt.txt"), "--kitti", "--json"],
                              capsys)
    assert code == 0, err
    k = json.loads(out)["kitti"]
    E = [_mat(q, p) for q, p in zip(est.quats, est.positions, strict=True)]
    G = [_mat(q, p) for q, p in zip(gt.quats, gt.positions, strict=True)]
    want = _kitti_reference(E, G)
    assert k["segments"] == len(want)
    assert k["trans_pct"] == pytest.approx(100 * np.mean([w[3] for w in want]), rel=1e-6)
    assert k["rot_deg_per_100m"] == pytest.approx(np.degrees(np.mean([w[2] for w in want])) * 100, rel=1e-5)
    assert set(k) == {"trans_pct", "rot_deg_per_100m", "segments", "lengths", "speeds"}


# ---------------------------------------------------------------------------------------------- rpg segments
def _rpg_reference(est: Trajectory, gt: Trajectory, length: float) -> dict[str, list[float]]:
    """rpg_trajectory_evaluation's compute_relative_error, written from its definition with plain loops."""
    G = [_mat(q, p) for q, p in zip(gt.quats, gt.positions, strict=True)]
    E = [_mat(q, p) for q, p in zip(est.quats, est.positions, strict=True)]
    dist = [0.0]
    for i in range(1, len(G)):
        dist.append(dist[-1] + float(np.linalg.norm(G[i][:3, 3] - G[i - 1][:3, 3])))
    out: dict[str, list[float]] = {k: [] for k in ("trans_m", "trans_pct", "rot_deg", "yaw_deg", "gravity_deg")}
    for i, d in enumerate(dist):
        best, err = -1, 0.2 * length
        for j in range(i, len(dist)):
            if abs(dist[j] - (d + length)) < err:
                best, err = j, abs(dist[j] - (d + length))
        if best == -1:
            continue
        e_c = np.linalg.inv(np.linalg.inv(G[i]) @ G[best]) @ (np.linalg.inv(E[i]) @ E[best])
        rot = np.eye(4)
        rot[:3, :3] = E[best][:3, :3]
        e_w = rot @ e_c @ np.linalg.inv(rot)
        R = e_w[:3, :3]
        yaw = math.atan2(R[1, 0], R[0, 0])  # R = Rz(yaw) Ry(pitch) Rx(roll)
        pitch = math.asin(-R[2, 0])
        roll = math.atan2(R[2, 1], R[2, 2])
        tn = float(np.linalg.norm(e_c[:3, 3]))
        out["trans_m"].append(tn)
        out["trans_pct"].append(tn / length * 100)
        out["rot_deg"].append(math.degrees(_angle(e_c)))
        out["yaw_deg"].append(abs(math.degrees(yaw)))
        out["gravity_deg"].append(math.degrees(math.hypot(pitch, roll)))
    return out


def test_segments_equal_a_second_implementation():
    rng = np.random.default_rng(10)
    est, gt = _drive(rng, n=300)
    # tilt the estimate's orientations a little (a gravity part) besides the heading drift
    tilt = Q.from_matrix(np.stack([_rx(a) for a in np.linspace(0, 0.02, 300)]))
    est = est.replace(world_from_cam=Pose(Q.multiply(est.quats, tilt), est.positions))
    res = segments(est, gt, [20, "50%"])
    assert [s.length_m for s in res.segments][0] == 20.0
    assert res.segments[1].length_m == pytest.approx(0.5 * res.path_m)
    for seg in res.segments:
        want = _rpg_reference(est, gt, seg.length_m)
        assert seg.pairs.shape[0] == len(want["trans_m"]) > 10
        for k, v in want.items():
            assert getattr(seg, k) == pytest.approx(v, rel=1e-6, abs=1e-7), k
        assert seg.rot_deg_per_m == pytest.approx(np.array(want["rot_deg"]) / seg.length_m, rel=1e-6, abs=1e-9)


def test_segments_straight_drive_with_a_known_drift():
    """A straight drive along x at 1 m a frame. An estimate 5 % too long: over a sub-trajectory of L m the
    translation error is 5 % of L, no rotation error. An estimate on the true positions whose heading drifts by
    0.01°/m: the yaw error is 0.01° L, none of it gravity (roll/pitch)."""
    n = 201
    t = np.arange(n) * 0.1
    x = np.arange(n, dtype=float)
    gt = _traj(t, np.column_stack([x, np.zeros(n), np.zeros(n)]))
    est = _traj(t, np.column_stack([1.05 * x, np.zeros(n), np.zeros(n)]))
    res = segments(est, gt, [10, 50])
    for seg in res.segments:
        L = int(seg.length_m)
        # by hand: frame i pairs with i + L while that exists, else with the last frame while it is within 0.2 L
        want = [(i, i + L) if i + L < n else (i, n - 1) for i in range(n) if i + L < n or L - (n - 1 - i) < 0.2 * L]
        assert seg.pairs.tolist() == [list(p) for p in want]
        span = np.array([j - i for i, j in want], dtype=float)
        assert seg.trans_m == pytest.approx(0.05 * span, rel=1e-9)
        assert seg.trans_pct == pytest.approx(0.05 * span / L * 100, rel=1e-9)
        assert seg.rot_deg.max() < 1e-9 and seg.yaw_deg.max() < 1e-9
    yaw = np.radians(0.01) * x
    est2 = _traj(t, gt.positions, Q.from_matrix(np.stack([_rz(a) for a in yaw])))
    for seg in segments(est2, gt, [10, 50]).segments:
        span = np.diff(seg.pairs, axis=1)[:, 0].astype(float)  # metres between the pair's frames
        assert seg.yaw_deg == pytest.approx(0.01 * span, rel=1e-6)
        assert seg.rot_deg == pytest.approx(0.01 * span, rel=1e-6)
        assert seg.rot_deg_per_m == pytest.approx(0.01 * span / seg.length_m, rel=1e-6)
        assert seg.gravity_deg.max() < 1e-9
    d = res.to_dict()
    assert list(d["lengths"]) == ["10", "50"] and d["lengths"]["10"]["trans_pct"]["median"] == pytest.approx(5.0)
    assert set(d["lengths"]["10"]) == {"length_m", "pairs", "trans_m", "trans_pct", "rot_deg", "rot_deg_per_m",
                                       "yaw_deg", "gravity_deg"}


def test_segment_lengths_parsing():
    assert parse_lengths(None) == ("10%", "20%", "30%", "40%", "50%")
    assert parse_lengths("10,20,30%") == ("10%", "20%", "30%")
    assert parse_lengths("5, 10") == ("5", "10")
    assert parse_lengths("5,10%") == ("5%", "10%")
    assert parse_lengths([2.5, "10%"]) == ("2.5", "10%")
    with pytest.raises(PosekitError, match="segments: expected a length > 0 m or a percentage in"):
        parse_lengths("0")
    with pytest.raises(PosekitError, match="segments: expected a length > 0 m or a percentage in"):
        parse_lengths("150%")
    with pytest.raises(PosekitError, match="segments: expected a number, got 'ten'"):
        parse_lengths("ten")


def test_evaluate_json_carries_kitti_segments_and_options():
    rng = np.random.default_rng(11)
    est, gt = _drive(rng, n=900)
    d = evaluate(est, gt, align="posyaw", align_frames=100, kitti=True, segments=True, all_pairs=True,
                 pairs_from="reference", t_end=80.0).to_dict()
    assert d["align"] == "posyaw" and d["align_frames"] == 100 and d["all_pairs"] is True
    assert d["pairs_from"] == "reference" and d["t_end"] == 80.0
    assert set(d["segments"]["lengths"]) == {f"{p * d['segments']['path_m'] / 100:g}" for p in (10, 20, 30, 40, 50)}
    assert d["kitti"]["segments"] > 0 and "700" in d["kitti"]["lengths"]
    plain = evaluate(est, gt).to_dict()
    assert "kitti" not in plain and "segments" not in plain and "align_frames" not in plain


def test_eval_kitti_on_the_drive_files_equals_a_second_implementation(capsys):
    """The KITTI-format drive of tests/data/ (read here with numpy.loadtxt, not posekit's reader)."""
    gt_m = np.loadtxt(DATA / "drive-gt.kitti.txt").reshape(-1, 3, 4)
    est_m = np.loadtxt(DATA / "drive-odom_a.kitti.txt").reshape(-1, 3, 4)

    def full(m: np.ndarray) -> np.ndarray:
        # the file's 9 digits leave R off orthonormal by ~1e-9, which moves acos(trace) by ~1e-6 rad at the small
        # angles of a segment: project onto the nearest rotation (SVD) first, as posekit's reader does
        u, _, vt = np.linalg.svd(m[:, :3])
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = u @ vt, m[:, 3]
        return T

    want = _kitti_reference([full(m) for m in est_m], [full(m) for m in gt_m])
    code, out, err = run_main(["eval", str(DATA / "drive-odom_a.kitti.txt"), str(DATA / "drive-gt.kitti.txt"),
                               "--kitti", "--json"], capsys)
    assert code == 0, err
    k = json.loads(out)["kitti"]
    assert k["segments"] == len(want) == 243
    assert k["trans_pct"] == pytest.approx(100 * np.mean([w[3] for w in want]), rel=1e-7)
    assert k["rot_deg_per_100m"] == pytest.approx(np.degrees(np.mean([w[2] for w in want])) * 100, rel=1e-5)
    for L in range(100, 801, 100):
        sel = [w for w in want if w[1] == L]
        assert k["lengths"][str(L)]["segments"] == len(sel)
        assert k["lengths"][str(L)]["trans_pct"] == pytest.approx(100 * np.mean([w[3] for w in sel]), rel=1e-7)
    assert set(k["speeds"]) == {str(v) for v in range(2, 25, 2) if sum(abs(w[4] - v) < 2.0 for w in want) >= 3}


@pytest.mark.parametrize("name", ["ape_origin", "ape_sim3_n200", "ape_se3_time_range", "rpe_pairs_from_reference_all_m",
                                  "rpe_all_pairs_deg", "rpe_scale_m"])
def test_eval_command_line_equals_evo(name, capsys):
    """The eval options reach the API: posekit eval --json on the TUM pair against evo's stored figures."""
    case = EVO["pairs"]["tum"]["cases"][name]
    flags = {"align": "--align", "align_frames": "--align-frames", "delta": "--delta", "delta_unit": "--delta-unit",
             "pairs_from": "--pairs-from", "t_start": "--t-start", "t_end": "--t-end", "delta_tol": "--delta-tol"}
    argv = ["eval", str(DATA / EVO["pairs"]["tum"]["est"]), str(DATA / EVO["pairs"]["tum"]["ref"]), "--json"]
    for k, v in case["posekit"].items():
        argv += ["--all-pairs"] if k == "all_pairs" else [flags[k], repr(v) if isinstance(v, float) else str(v)]
    code, out, err = run_main(argv, capsys)
    assert code == 0, err
    d = json.loads(out)
    part = d["ape"] if name.startswith("ape") else d["rpe"]
    for ours, theirs in ((part["trans_m"], case["trans"]), (part["rot_deg"], case["rot_deg"])):
        for k in ("rmse", "mean", "median", "max"):
            assert ours[k] == pytest.approx(theirs[k], rel=1e-6), (theirs["command"], k)
    assert (d["pairs"] if name.startswith("ape") else d["rpe_pairs"]) == case["trans"]["pairs"]
