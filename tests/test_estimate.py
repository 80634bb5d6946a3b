"""posekit.estimate: covariance conversion, the ChArUco and feature pipelines, pycolmap cross-checks, errors."""

from __future__ import annotations

import copy
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.estimate import EstimateResult, from_scene
from posekit.estimate._geometry import (
    left_jacobian,
    normalised_errors,
    rotation_errors,
    world_from_cam_covariance,
)
from posekit.estimate.charuco import CharucoEstimator
from posekit.estimate.features import relative_rotation, select_by_triangles
from posekit.synth import read_scene, render_scene

DATA = Path(__file__).resolve().parents[1] / "synthetic_data"

CHARUCO = {
    "name": "estimate-test",
    "seed": 21,
    "camera": {"width": 640, "height": 480, "fx": 560.0, "fy": 560.0},
    "target": {
        "type": "charuco",
        "squares_x": 7,
        "squares_y": 5,
        "square_length": 0.04,
        "marker_length": 0.03,
        "dictionary": "DICT_4X4_50",
    },
    "motion": {
        "type": "orbit",
        "frames": 10,
        "fps": 20.0,
        "distance": 0.4,
        "tilt_deg": {"start": 20.0, "amplitude": 10.0},
        "azimuth_deg": [0.0, 300.0],
        # the look-at point leaves the board for the middle frames: the board is then out of the image
        "look_offset": {"x": {"amplitude": 0.4, "cycles": 0.5}},
        "shake": {"rotation_deg": 0.2},
    },
    "degradations": {"noise_sigma": 2.0},
}


@pytest.fixture(scope="module")
def board_scene(tmp_path_factory):
    return render_scene(CHARUCO, tmp_path_factory.mktemp("est") / "board")


@pytest.fixture(scope="module")
def board_result(board_scene):
    calls = []

    def progress(iterable, total):
        calls.append(total)
        return iterable

    result = from_scene(board_scene, method="charuco", progress=progress)
    assert calls == [10]
    return result


# ---------------------------------------------------------------------------------------------- covariance maths
def test_left_jacobian_first_order():
    rng = np.random.default_rng(1)
    for _ in range(5):
        r = rng.normal(size=3) * rng.uniform(0.1, 2.5)
        d = rng.normal(size=3) * 1e-6
        lhs = Q.from_rotvec(r + d)
        rhs = Q.multiply(Q.from_rotvec(left_jacobian(r) @ d), Q.from_rotvec(r))
        assert np.degrees(Q.angle_between(lhs, rhs)) < 1e-9
    assert np.allclose(left_jacobian(np.zeros(3)), np.eye(3))


def test_covariance_conversion_matches_monte_carlo():
    """Sample (rvec, tvec) of cam_from_world from a covariance and measure posekit's [δθ, δc] exactly."""
    rng = np.random.default_rng(2)
    rvec = np.array([0.4, -1.1, 0.3])
    tvec = np.array([0.05, -0.02, 0.45])
    A = rng.normal(size=(6, 6))
    cov_rt = (A @ A.T + np.eye(6)) * 1e-8
    samples = rng.multivariate_normal(np.zeros(6), cov_rt, size=40000)
    q_cw = Q.from_rotvec(rvec)
    q_cw_s = Q.from_rotvec(rvec + samples[:, :3])
    q_wc, q_wc_s = Q.conjugate(q_cw), Q.conjugate(q_cw_s)
    c = -Q.rotate(q_wc, tvec)
    c_s = -Q.rotate(q_wc_s, tvec + samples[:, 3:])
    dtheta = Q.to_rotvec(Q.multiply(q_wc_s, Q.conjugate(q_wc)))  # R_s = exp(δθ) R  (world-frame, left)
    err = np.concatenate([dtheta, c_s - c], axis=1)
    empirical = np.cov(err.T)
    predicted = world_from_cam_covariance(cov_rt, rvec, tvec)
    scale = np.sqrt(np.outer(np.diag(predicted), np.diag(predicted)))
    assert np.max(np.abs(empirical - predicted) / scale) < 0.05
    # the naive copy (no conversion) is far off: the test can tell
    assert np.max(np.abs(empirical - cov_rt) / scale) > 0.3


vec3 = st.tuples(*[st.floats(-1.0, 1.0, allow_nan=False)] * 3).map(np.array)


@settings(max_examples=40, deadline=None)
@given(r=vec3, t=vec3, d=st.tuples(vec3, vec3))
def test_covariance_conversion_is_the_linearised_error_map(r, t, d):
    """For a rank-one covariance δδᵀ the converted covariance is eeᵀ with e the exact posekit error of δ."""
    rvec = r * 2.5
    tvec = t + np.array([0.0, 0.0, 2.0])
    delta = np.concatenate(d)
    if np.linalg.norm(delta) < 1e-3:
        delta = np.ones(6)
    delta = 1e-6 * delta / np.linalg.norm(delta)
    q_wc = Q.conjugate(Q.from_rotvec(rvec))
    q_wc2 = Q.conjugate(Q.from_rotvec(rvec + delta[:3]))
    e = np.concatenate([
        Q.to_rotvec(Q.multiply(q_wc2, Q.conjugate(q_wc))),
        -Q.rotate(q_wc2, tvec + delta[3:]) + Q.rotate(q_wc, tvec),
    ])
    C = world_from_cam_covariance(np.outer(delta, delta), rvec, tvec)
    assert np.allclose(C, np.outer(e, e), rtol=0, atol=1e-5 * float(e @ e))


# ---------------------------------------------------------------------------------------------- ChArUco
def test_charuco_result_shape_and_contents(board_scene, board_result, record_property):
    scene = read_scene(board_scene)
    r = board_result
    assert isinstance(r, EstimateResult) and r.method == "charuco"
    assert [f.name for f in r.frames] == scene.names
    ok = [f.name for f in r.frames if f.ok]
    assert r.trajectory.names == ok and set(r.failures) == set(scene.names) - set(ok)
    n = len(r.trajectory)
    assert 4 <= n <= 8, f"{n} frames estimated: the board should leave the image in the middle frames"
    assert r.trajectory.covariance.shape == (n, 6, 6)
    assert np.allclose(r.trajectory.covariance, np.swapaxes(r.trajectory.covariance, 1, 2))
    assert np.all(np.linalg.eigvalsh(r.trajectory.covariance) > 0)
    for key in ("rms_reprojection_px", "n_points"):
        assert r.trajectory.extras[key].shape == (n,)
    assert np.all(r.trajectory.extras["n_points"] >= 6)
    assert np.all(r.trajectory.extras["rms_reprojection_px"] < 1.0)
    f0 = next(f for f in r.frames if f.ok)
    assert f0.ids.shape == (f0.n_points,) and f0.image_points.shape == (f0.n_points, 2)
    assert set(f0.times) >= {"read", "detect", "solve", "refine", "check"}
    err = rotation_errors(r.trajectory, scene.groundtruth)
    record_property("board_scene_median_rotation_deg", float(np.median(err)))
    assert np.median(err) < 0.05, f"median rotation error {np.median(err):.4f} deg"
    pos = np.linalg.norm(r.trajectory.positions - scene.groundtruth[[scene.names.index(k) for k in ok]].positions,
                         axis=1)
    assert np.median(pos) < 1e-3


def test_charuco_failures_are_named_with_reasons(board_result):
    r = board_result
    assert r.failures, "expected frames without the board"
    for name, reason in r.failures.items():
        assert reason.startswith(("board not found", "too few corners", "corners collinear")), reason
        diag = next(f for f in r.frames if f.name == name)
        assert not diag.ok and diag.reason == reason
    d = r.to_dict()
    text = json.dumps(d)  # JSON-able
    assert d["n_frames"] == 10 and d["n_failed"] == len(r.failures) and d["failed"] == r.failures
    assert d["rms_reprojection_px"]["median"] <= d["rms_reprojection_px"]["max"] < 1.0
    assert d["disagreements"] == [] and "images/000000.png" in text
    assert len(d["frames"]) == 10 and all("reason" in f for f in d["frames"])


def test_charuco_covariance_is_consistent(board_scene, board_result, record_property):
    scene = read_scene(board_scene)
    nees = normalised_errors(board_result.trajectory, scene.groundtruth)
    record_property("board_scene_nees_mean", float(nees.mean()))
    assert 0.3 < nees.mean() < 3.0, f"mean normalised error {nees.mean():.2f} (1 = consistent)"


def test_pycolmap_cross_check_agrees_and_flags_disagreement(board_scene, board_result):
    ok = [f for f in board_result.frames if f.ok]
    assert all(f.colmap_rotation_deg is not None and f.colmap_rotation_deg < 0.01 for f in ok)
    assert all(f.colmap_position_m < 1e-4 for f in ok)
    # pycolmap's covariance (return_covariance=True) agrees with ours after its quaternion-tangent factor 4 sigma^2
    ratios = np.array([f.colmap_cov_ratio for f in ok])
    assert np.all(np.abs(ratios - 1) < 0.05), ratios
    scene = read_scene(board_scene)
    cam = scene.camera
    est = CharucoEstimator(scene.target, cam.K, cam.dist, cam.width, cam.height)
    f = ok[0]
    from posekit.estimate import read_image

    diag, rvec, tvec, _ = est.estimate(read_image(scene, f.index), f.name, f.index, f.timestamp)
    assert est.cross_check(diag, rvec, tvec) is None
    bad = (Q.to_rotvec(Q.multiply(Q.from_axis_angle([0, 1, 0], np.radians(0.3)), Q.from_rotvec(rvec))))
    dis = est.cross_check(diag, bad, tvec)
    assert dis is not None and dis["rotation_deg"] == pytest.approx(0.3, abs=0.01)


def test_ippe_and_sqpnp_agree(board_scene, board_result):
    ippe = from_scene(board_scene, pnp="ippe", cross_check=False)
    assert ippe.trajectory.names == board_result.trajectory.names
    ang = np.degrees(Q.angle_between(ippe.trajectory.quats, board_result.trajectory.quats))
    assert np.max(ang) < 1e-3


def test_subpix_refinement_is_used_and_helps(board_scene, board_result):
    scene = read_scene(board_scene)
    plain = from_scene(board_scene, subpix=False, cross_check=False)
    e_ref = np.median(rotation_errors(board_result.trajectory, scene.groundtruth))
    e_plain = np.median(rotation_errors(plain.trajectory, scene.groundtruth))
    assert e_ref < e_plain, (e_ref, e_plain)


@pytest.mark.parametrize(
    "options, match",
    [
        ({"min_corner": 6}, r"options: unknown option\(s\) \['min_corner'\] for method 'charuco'"),
        ({"min_corners": "6"}, r"options: min_corners expects int, got '6'"),
        ({"min_corners": 3}, r"options: min_corners must be >= 4"),
        ({"pnp": "epnp"}, r"options: pnp expects 'sqpnp' or 'ippe', got 'epnp'"),
        ({"cross_check": 1}, r"options: cross_check expects bool"),
        ({"detector": "slow"}, r"options: detector expects 'fast' or 'opencv'"),
    ],
)
def test_charuco_option_errors(board_scene, options, match):
    with pytest.raises(PosekitError, match=match):
        from_scene(board_scene, **options)


def test_method_and_target_errors(board_scene, tmp_path):
    with pytest.raises(PosekitError, match=r"method: expected one of 'charuco', 'features', got 'aruco'"):
        from_scene(board_scene, method="aruco")
    with pytest.raises(PosekitError, match=r"options: unknown option\(s\) \['pnp'\] for method 'features'"):
        from_scene(board_scene, method="features", pnp="ippe")
    scene = shutil.copytree(board_scene, tmp_path / "other")
    data = json.loads((scene / "scene.json").read_text())
    data["target"] = {"type": "textured-room", "size": [4, 3, 4]}
    (scene / "scene.json").write_text(json.dumps(data))
    with pytest.raises(PosekitError, match=r"target\.type: method 'charuco' needs a charuco target"):
        from_scene(scene)


def test_unreadable_and_wrong_size_images_name_file_and_field(board_scene, tmp_path):
    scene = shutil.copytree(board_scene, tmp_path / "broken")
    (scene / "images" / "000003.png").write_bytes(b"not a png at all")
    with pytest.raises(PosekitError, match=r"scene\.json: frames\[3\]\.file: image .*000003\.png cannot be decoded"):
        from_scene(scene)
    import cv2

    cv2.imwrite(str(scene / "images" / "000003.png"), np.zeros((10, 12), np.uint8))
    with pytest.raises(PosekitError, match=r"frames\[3\]\.file: image .*000003\.png is 12x10, camera"):
        from_scene(scene)
    (scene / "images" / "000003.png").write_bytes(b"")
    with pytest.raises(PosekitError, match=r"frames\[3\]\.file: .*cannot be decoded"):
        from_scene(scene, method="features")


def test_unknown_dictionary_in_scene(board_scene, tmp_path):
    scene = shutil.copytree(board_scene, tmp_path / "dict")
    data = json.loads((scene / "scene.json").read_text())
    data["target"]["dictionary"] = "DICT_4X4_51"
    (scene / "scene.json").write_text(json.dumps(data))
    with pytest.raises(PosekitError, match=r"scene\.json: target\.dictionary: unknown ArUco dictionary 'DICT_4X4_51'"):
        from_scene(scene)


# ---------------------------------------------------------------------------------------------- features
def _two_views(rng, baseline, planar=False, n=300, noise=0.3):
    K = np.array([[400.0, 0, 319.5], [0, 400.0, 239.5], [0, 0, 1]])
    if planar:
        X = np.column_stack([rng.uniform(-2, 2, n), rng.uniform(-1.5, 1.5, n), np.full(n, 3.0)])
        X = X @ Q.to_matrix(Q.from_axis_angle([1, 0, 0], 0.3)).T + [0, 0, 0.5]
    else:
        X = np.column_stack([rng.uniform(-2, 2, n), rng.uniform(-1.5, 1.5, n), rng.uniform(2, 6, n)])
    q = Q.from_rotvec(rng.normal(size=3) * 0.06)
    R = Q.to_matrix(q)
    t = rng.normal(size=3)
    t *= baseline / np.linalg.norm(t)
    x1 = X @ K.T
    x2 = (X @ R.T + t) @ K.T
    p1 = x1[:, :2] / x1[:, 2:] + rng.normal(scale=noise, size=(n, 2))
    p2 = x2[:, :2] / x2[:, 2:] + rng.normal(scale=noise, size=(n, 2))
    return p1, p2, K, R


def test_relative_rotation_small_baselines_never_twisted():
    rng = np.random.default_rng(5)
    errs = []
    for baseline in (0.002, 0.01, 0.05, 0.3):
        for _ in range(4):
            p1, p2, K, R = _two_views(rng, baseline)
            out = relative_rotation(p1, p2, K)
            errs.append(np.degrees(np.arccos(np.clip((np.trace(out["R"] @ R.T) - 1) / 2, -1, 1))))
    assert max(errs) < 0.5, errs


def test_relative_rotation_planar_scene_offers_the_right_hypothesis():
    rng = np.random.default_rng(6)
    for _ in range(4):
        p1, p2, K, R = _two_views(rng, 0.2, planar=True)
        out = relative_rotation(p1, p2, K)
        assert any(lab.startswith("H") for lab in out["labels"])
        best = min(np.degrees(np.arccos(np.clip((np.trace(c @ R.T) - 1) / 2, -1, 1))) for c in out["candidates"])
        assert best < 0.3


def test_select_by_triangles_picks_consistent_hypotheses():
    rng = np.random.default_rng(7)
    n = 12
    truth = Q.random(n, rng)  # cam_from_world
    cands, wrong_first = {}, set()
    for i in range(n):
        for j in range(i + 1, min(n, i + 4)):
            rel = Q.multiply(truth[j], Q.conjugate(truth[i]))
            bad = Q.multiply(Q.from_rotvec(rng.normal(size=3) * 0.08), rel)
            if rng.uniform() < 0.4:
                cands[(i, j)] = np.stack([bad, rel])
                wrong_first.add((i, j))
            else:
                cands[(i, j)] = np.stack([rel, bad])
    pick = select_by_triangles(cands)
    chosen = {e: cands[e][k] for e, k in pick.items()}
    for (i, j), q in chosen.items():
        rel = Q.multiply(truth[j], Q.conjugate(truth[i]))
        assert np.degrees(Q.angle_between(q, rel)) < 1e-6, (i, j)
    assert wrong_first  # the test exercised a change of pick


@pytest.fixture(scope="module")
def room_scene(tmp_path_factory):
    return render_scene(DATA / "textured_room.json", tmp_path_factory.mktemp("room") / "room",
                        size=(320, 240), frames=16)


def test_features_orb_and_result_fields(room_scene, record_property):
    scene = read_scene(room_scene)
    r = from_scene(room_scene, method="features", detector="orb", max_features=1500, ransac_px=2.0, cross_check=False)
    assert r.method == "features" and r.chained is not None
    assert r.trajectory.covariance is None and np.all(r.trajectory.positions == 0)
    assert np.allclose(r.trajectory.quats[0], [1, 0, 0, 0]) or np.allclose(r.trajectory.quats[0], [-1, 0, 0, 0])
    err = rotation_errors(r.trajectory, scene.groundtruth, align=True)
    record_property("room_orb_median_deg", float(np.median(err)))
    # ORB is much weaker than SIFT where one wall fills the view (its matches rarely leave the plane, so the
    # planar two-fold ambiguity survives); it must still track the sweep (random rotations would be ~100 deg off).
    # Measured: 9.25 deg (OpenCV 5.1, this scene); the bound leaves room for other OpenCV builds, not for a worse
    # pipeline (25 deg passed a pipeline twice as bad)
    assert np.median(err) < 14.0, np.median(err)
    assert all(p["used"] or p.get("reason") for p in r.pairs)
    json.dumps(r.to_dict())


def test_features_option_errors(room_scene):
    with pytest.raises(PosekitError, match=r"options: detector expects 'sift' or 'orb', got 'surf'"):
        from_scene(room_scene, method="features", detector="surf")
    with pytest.raises(PosekitError, match=r"options: window must be >= 1"):
        from_scene(room_scene, method="features", window=0)
    with pytest.raises(PosekitError, match=r"options: ratio must be in \(0, 1\]"):
        from_scene(room_scene, method="features", ratio=1.5)


def test_features_reports_frames_it_cannot_link(room_scene, tmp_path):
    scene = Path(shutil.copytree(room_scene, tmp_path / "blank"))
    import cv2

    cv2.imwrite(str(scene / "images" / "000005.png"), np.full((240, 320), 128, np.uint8))
    r = from_scene(scene, method="features", cross_check=False)
    assert "images/000005.png" in r.failures and "too few features" in r.failures["images/000005.png"]
    assert len(r.trajectory) == 15 and "images/000005.png" not in r.trajectory.names
    assert copy.copy(r.to_dict()["failed"]) == r.failures
    # the view graph bridges the blank frame with the wider pairs; chaining consecutive pairs stops there
    assert r.chained.names == [f"images/{i:06d}.png" for i in range(5)]
    err = rotation_errors(r.trajectory, read_scene(room_scene).groundtruth, align=True)
    assert np.median(err) < 1.0


def test_progress_protocol_errors(board_scene):
    with pytest.raises(PosekitError, match=r"progress: expected None, a bool or a callable"):
        from_scene(board_scene, progress=3)
    with pytest.raises(PosekitError, match=r"spec_or_path: expected a SceneSpec, a path or a dict, got int"):
        render_scene(5, "/nonexistent/never")


def test_features_frames_off_the_main_graph_are_reported_by_name(room_scene, tmp_path):
    import cv2

    scene_dir = tmp_path / "room"
    shutil.copytree(room_scene, scene_dir)
    scene = read_scene(scene_dir)
    blank = np.full((240, 320), 128, np.uint8)
    for k in (6, 7, 8, 9):  # no features there, and a gap wider than the matching window (3): two pieces
        cv2.imwrite(str(scene_dir / scene.frames[k].file), blank)
    r = from_scene(scene_dir, method="features", window=3, cross_check=False)
    names = [f.file for f in scene.frames]
    for k in (6, 7, 8, 9):
        assert r.failures[names[k]].startswith("too few features"), r.failures
    # two pieces of six frames (0-5 and 10-15): the tie goes to the one with the earliest frame
    kept = [n for n in names if n not in r.failures]
    assert kept == names[:6]
    for k in range(10, 16):
        assert r.failures[names[k]] == f"not connected to the view graph of {names[0]}"
    assert r.trajectory.names == kept
    assert not r.frames[12].ok and r.frames[2].ok


# ---------------------------------------------------------------------------------------------- gaps (issue 17)
def test_features_pycolmap_relative_pose_cross_check(room_scene):
    """With ``cross_check=True`` every used pair is also solved by pycolmap's ``estimate_relative_pose``: the pair's
    ``colmap_deg`` is the angle between the two solutions, most pairs agree (the median is below 1°; OpenCV's RANSAC
    draws from its global RNG, so a few pairs land on the other planar solution depending on the tests run before),
    exactly the pairs beyond the 0.5° limit are reported as disagreements, the trajectory's relative rotations
    follow the ground truth's (median below 1°),
    and a limit below every difference flags each used pair."""
    import cv2

    cv2.setRNGSeed(0)
    scene = read_scene(room_scene)
    r = from_scene(room_scene, method="features", window=1, cross_check=True)
    used = [p for p in r.pairs if p["used"]]
    assert len(used) >= 10
    diffs = np.array([p["colmap_deg"] for p in used])
    assert np.isfinite(diffs).all() and np.median(diffs) < 1.0
    beyond = {f"{p['pair'][0]} -> {p['pair'][1]}": p["colmap_deg"] for p in used if p["colmap_deg"] > 0.5}
    assert {k: v["rotation_deg"] for k, v in r.disagreements.items()} == beyond
    gt = {n: q for n, q in zip(scene.groundtruth.names or [f.file for f in scene.frames], scene.groundtruth.quats,
                               strict=True)}
    est = dict(zip(r.trajectory.names, r.trajectory.quats, strict=True))
    rel_err = []
    for p in used:
        a, b = p["pair"]
        if a in est and b in est:  # cam_b_from_cam_a of the estimate against the ground truth's
            rel_est = Q.multiply(Q.conjugate(est[b]), est[a])
            rel_gt = Q.multiply(Q.conjugate(gt[b]), gt[a])
            rel_err.append(float(np.rad2deg(Q.angle_between(rel_est, rel_gt))))
    assert len(rel_err) >= 10 and np.median(rel_err) < 1.0, rel_err
    strict = from_scene(room_scene, method="features", window=1, cross_check=True,
                        disagreement_deg=float(diffs.min()) / 2)
    flagged = {f"{p['pair'][0]} -> {p['pair'][1]}" for p in strict.pairs if p["used"]}
    assert set(strict.disagreements) == flagged
    assert all(d["rotation_deg"] > float(diffs.min()) / 2 for d in strict.disagreements.values())


@pytest.mark.parametrize(("dist", "model"), [([0.0] * 5, "PINHOLE"), ([-0.2, 0.05, 1e-3, -2e-3, 0.0], "OPENCV"),
                                             ([-0.2, 0.05, 1e-3, -2e-3, 0.02], "FULL_OPENCV")])
def test_colmap_camera_projects_as_opencv_does(dist, model):
    """The pycolmap camera of an OpenCV camera (k3 ≠ 0: FULL_OPENCV) projects points where cv2.projectPoints does,
    0.5 px apart (COLMAP's pixel centres)."""
    import cv2

    from posekit.estimate.colmap import colmap_camera

    K = np.array([[500.0, 0, 319.5], [0, 480.0, 239.5], [0, 0, 1]])
    cam = colmap_camera(K, np.array(dist), 640, 480)
    assert cam.model.name == model
    rng = np.random.default_rng(17)
    pts = np.column_stack([rng.uniform(-0.6, 0.6, (50, 2)), np.ones(50)]) * rng.uniform(1, 5, (50, 1))
    cv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), K, np.array(dist))
    np.testing.assert_allclose(np.asarray(cam.img_from_cam(pts)) - 0.5, cv.reshape(-1, 2), atol=1e-6)
