"""The blurred-corner model of the ChArUco estimator, on images from the independent image formation
(:mod:`posekit.synth.warped`: OpenCV's board image warped, no code shared with posekit's renderer)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from posekit.errors import PosekitError
from posekit.estimate import from_scene
from posekit.estimate.charuco import CharucoEstimator, correlated_covariance, neighbour_matrices, plain_opencv_pose
from posekit.estimate.corners import CornerModel
from posekit.synth import read_scene
from posekit.synth.scene import write_scene_json
from posekit.synth.warped import WarpedCharuco, orbit_poses

TARGET = {"type": "charuco", "squares_x": 8, "squares_y": 6, "square_length": 0.035, "marker_length": 0.026,
          "dictionary": "DICT_5X5_100"}
W, H = 640, 480
K = np.array([[560.0, 0.0, 319.5], [0.0, 560.0, 239.5], [0.0, 0.0, 1.0]])
BARREL = np.array([-0.25, 0.08, 0.0, 0.0, 0.0])


def _angle_deg(rvec_a, R_b) -> float:
    R = cv2.Rodrigues(np.asarray(rvec_a, np.float64))[0]
    return float(np.degrees(np.arccos(np.clip((np.trace(R @ R_b.T) - 1) / 2, -1, 1))))


def _frames(dist, blur, noise, n, seed):
    w = WarpedCharuco(TARGET, K, dist, W, H)
    rvecs, tvecs = orbit_poses(TARGET, n, seed, distance=(0.3, 0.55))
    rng = np.random.default_rng(seed)
    return w, rvecs, tvecs, [w.render(rvecs[i], tvecs[i], blur, noise, rng) for i in range(n)]


def test_warped_images_agree_with_opencv_detector_and_ground_truth():
    """OpenCV's own detector, on sharp noiseless warped images, finds the corners where the poses put them."""
    for dist in (np.zeros(5), BARREL):
        w, rvecs, tvecs, images = _frames(dist, 0.0, 0.0, 3, 1)
        det = cv2.aruco.CharucoDetector(w.board)
        err = []
        for img, r, t in zip(images, rvecs, tvecs, strict=True):
            corners, ids, _, _ = det.detectBoard(img)
            assert ids is not None and len(ids) >= 20
            truth, _ = cv2.projectPoints(np.asarray(w.board.getChessboardCorners())[ids.ravel()], r, t, K, dist)
            err.append(corners.reshape(-1, 2) - truth.reshape(-1, 2))
        e = np.concatenate(err)
        assert np.median(np.linalg.norm(e, axis=1)) < 0.15, np.median(np.linalg.norm(e, axis=1))
        assert np.all(np.abs(e.mean(axis=0)) < 0.04), e.mean(axis=0)


@pytest.mark.parametrize("blur, noise", [(0.0, 1.0), (1.2, 3.0)])
def test_corner_fits_beat_the_detector_and_measure_blur_and_noise(blur, noise):
    w, rvecs, tvecs, images = _frames(np.zeros(5), blur, noise, 3, 2)
    det = cv2.aruco.CharucoDetector(w.board)
    model = CornerModel(w.board, TARGET["square_length"], TARGET["marker_length"], 5)
    obj_all = np.asarray(w.board.getChessboardCorners(), np.float64)
    e_det, e_fit, blurs, noises = [], [], [], []
    for img, r, t in zip(images, rvecs, tvecs, strict=True):
        corners, ids, _, _ = det.detectBoard(img)
        ids = ids.ravel()
        obj, pts = obj_all[ids], corners.reshape(-1, 2).astype(np.float64)
        _, r0, t0 = cv2.solvePnP(obj, pts, K, np.zeros(5), flags=cv2.SOLVEPNP_SQPNP)
        fit = model.fit(img, ids, obj, pts, r0, t0, K, np.zeros(5))
        truth = cv2.projectPoints(obj, r, t, K, np.zeros(5))[0].reshape(-1, 2)
        assert fit.ok.mean() > 0.8
        e_det.append(np.linalg.norm(pts - truth, axis=1))
        e_fit.append(np.linalg.norm(fit.points - truth, axis=1)[fit.ok])
        blurs.append(fit.blur_px)
        noises.append(fit.noise)
    rms_det = np.sqrt(np.mean(np.concatenate(e_det) ** 2))
    rms_fit = np.sqrt(np.mean(np.concatenate(e_fit) ** 2))
    assert rms_fit < 0.5 * rms_det, (rms_fit, rms_det)
    # fitted blur: the Gaussian plus the pixel's own footprint (a box: variance 1/12, and the 2x supersampling)
    assert np.all(np.abs(np.array(blurs) - np.sqrt(blur**2 + 1 / 12)) < 0.2), blurs
    assert np.all(np.abs(np.array(noises) / noise - 1) < 0.35), noises


@pytest.fixture(scope="module")
def warped_scene(tmp_path_factory):
    """A scene folder (barrel lens, blur 1.0, noise 3) from the warped image formation, with ground truth."""
    from posekit import Pose, Trajectory
    from posekit.io.tum import write_tum

    root = tmp_path_factory.mktemp("warped") / "scene"
    (root / "images").mkdir(parents=True)
    _, rvecs, tvecs, images = _frames(BARREL, 1.0, 3.0, 8, 3)
    names = [f"images/{i:06d}.png" for i in range(len(images))]
    for name, img in zip(names, images, strict=True):
        cv2.imwrite(str(root / name), img)
    stamps = np.arange(len(images)) / 10.0
    write_tum(root / "groundtruth.tum", Trajectory(stamps, Pose.from_rvec_tvec(rvecs, tvecs).inverse()))
    camera = {"width": W, "height": H, "fx": 560.0, "fy": 560.0, "cx": 319.5, "cy": 239.5, "dist": BARREL.tolist()}
    write_scene_json(root, camera, list(zip(names, stamps, strict=True)), TARGET)
    return root, rvecs, images


def test_estimator_on_independent_images_beats_plain_opencv(warped_scene):
    root, rvecs, images = warped_scene
    res = from_scene(root, cross_check=False)
    assert res.n_estimated == len(images)
    R_true = [cv2.Rodrigues(r)[0] for r in rvecs]
    est = CharucoEstimator(TARGET, K, BARREL, W, H, cross_check=False)
    ours, plain = [], []
    for i, img in enumerate(images):
        p = plain_opencv_pose(img, est.board, K, BARREL)
        assert p is not None
        plain.append(_angle_deg(p[0], R_true[i]))
        q_cw = res.trajectory.world_from_cam[i].inverse()
        ours.append(_angle_deg(cv2.Rodrigues(q_cw.rotation_matrix)[0], R_true[i]))
    assert np.median(ours) <= 0.75 * np.median(plain), (np.median(ours), np.median(plain))
    frames = res.to_dict()["frames"]
    assert all(f["corners"] in ("model", "plain") for f in frames)
    assert sum(f["corners"] == "model" for f in frames) >= 6
    for f, d in zip(frames, res.frames, strict=True):
        assert (d.corners == "model") == (d.rms_model_px <= d.rms_plain_px)
        assert abs(f["blur_px"] - np.sqrt(1.0 + 1 / 12)) < 0.2 and abs(f["noise_grey"] / 3.0 - 1) < 0.35
    json.dumps(res.to_dict())


def test_poor_model_fits_fall_back_to_the_plain_pose(warped_scene, monkeypatch):
    """Where the model's corners fit the board worse than the detector's, the frame takes the plain pose: the
    plain OpenCV pipeline's (same detector, SQPnP, LM)."""
    root, rvecs, images = warped_scene
    real_fit = CornerModel.fit
    rng = np.random.default_rng(0)

    def spoiled(self, *args, **kwargs):
        out = real_fit(self, *args, **kwargs)
        out.points = out.points + rng.normal(0, 0.5, out.points.shape)  # far worse than any corner detector
        return out

    monkeypatch.setattr(CornerModel, "fit", spoiled)
    est = CharucoEstimator(TARGET, K, BARREL, W, H, cross_check=False)
    for img in images[:3]:
        diag, rvec, tvec, _ = est.estimate(img)
        assert diag.ok and diag.corners == "plain" and diag.rms_model_px > diag.rms_plain_px
        p = plain_opencv_pose(img, est.board, K, BARREL)
        assert _angle_deg(rvec, cv2.Rodrigues(p[0])[0]) < 1e-5
        assert np.allclose(tvec, p[1], atol=1e-7)


def test_model_options_are_checked():
    from posekit.errors import PosekitError

    with pytest.raises(PosekitError, match=r"options: model_window must be in \[2, 20\] pixels, got 1"):
        CharucoEstimator(TARGET, K, np.zeros(5), W, H, model_window=1)
    with pytest.raises(PosekitError, match=r"options: model_max_chi2 must be > 1, got 0.5"):
        CharucoEstimator(TARGET, K, np.zeros(5), W, H, model_max_chi2=0.5)
    with pytest.raises(PosekitError, match=r"options: corner_model expects bool"):
        CharucoEstimator(TARGET, K, np.zeros(5), W, H, corner_model=1)


def test_corner_model_off_is_the_old_subpix_path(warped_scene):
    root, _, _ = warped_scene
    r = from_scene(read_scene(root), corner_model=False, cross_check=False)
    assert {f.corners for f in r.frames} == {"subpix"}


# the inner corners of an 8x6 board, in squares
GRID = np.stack(np.meshgrid(np.arange(1, 8), np.arange(1, 6)), -1).reshape(-1, 2).astype(float)


def _jacobian(seed):
    rng = np.random.default_rng(seed)
    obj = np.column_stack([GRID * 0.035, np.zeros(len(GRID))])
    rvec = np.array([0.3, -0.2, 0.1]) + rng.normal(0, 0.05, 3)
    tvec = np.array([-0.14, -0.1, 0.4])
    cam = np.array([[700.0, 0, 399.5], [0, 700.0, 299.5], [0, 0, 1]])
    _, jac = cv2.projectPoints(obj, rvec, tvec, cam, np.zeros(5))
    return jac[:, :6]


def _dense(J, r, grid, length=1.0, z_min=1.5):
    """The same estimate with the (2n, 2n) matrices written out (the definitions in the docstring)."""
    n2 = len(r)
    A = np.linalg.inv(J.T @ J)
    M = np.eye(n2) - J @ A @ J.T
    d2 = np.sum((grid[:, None] - grid[None]) ** 2, -1)
    N = np.kron(((d2 > 0.5) & (d2 < 1.5)).astype(float), np.eye(2))
    G = np.kron(np.exp(-d2 / (2 * length**2)) - np.eye(len(grid)), np.eye(2))
    b1, b2, a11 = r @ r, r @ N @ r, np.trace(M)
    q0 = np.sum(N * M) / a11
    T = (N - q0 * np.eye(n2)) @ M
    z = (b2 - q0 * b1) / (b1 / a11 * np.sqrt(2 * np.trace(T @ T)))
    if z <= z_min:
        return b1 / a11 * A, b1 / a11, 0.0, z
    MGM = M @ G @ M
    a12, a22 = np.trace(MGM), np.sum(N * MGM)
    q = b2 / b1
    rho = float(np.clip((q * a11 - np.sum(N * M)) / (a22 - q * a12), 0, 0.9))
    s2 = b1 / (a11 + rho * a12)
    Se = s2 * (np.eye(n2) + rho * G)
    return A @ J.T @ Se @ J @ A, s2, rho, z


def _draws(J, rho0, sigma, k, rng):
    n = len(GRID)
    _, G = neighbour_matrices(GRID)
    L = np.linalg.cholesky(np.kron(np.eye(n) + rho0 * G, np.eye(2)))
    A = np.linalg.inv(J.T @ J)
    for _ in range(k):
        e = sigma * (L @ rng.standard_normal(2 * n))
        dx = A @ J.T @ e  # the linearised least-squares pose error
        yield dx, e - J @ dx


def test_correlated_covariance_agrees_with_the_dense_formulas():
    J = _jacobian(0)
    rng = np.random.default_rng(1)
    seen = set()
    for rho0 in (0.0, 0.6):
        for _, r in _draws(J, rho0, 0.1, 20, rng):
            got, want = correlated_covariance(J, r, GRID), _dense(J, r, GRID)
            np.testing.assert_allclose(got[0], want[0], rtol=1e-9, atol=0)
            np.testing.assert_allclose(got[1:], want[1:], rtol=1e-9, atol=1e-12)
            seen.add(got[2] > 0)
    assert seen == {True, False}  # both branches were taken
    # the board's matrices given instead of the grid: the same result
    np.testing.assert_array_equal(correlated_covariance(J, r, None, matrices=neighbour_matrices(GRID))[0],
                                  correlated_covariance(J, r, GRID)[0])
    with pytest.raises(PosekitError, match="grid is needed"):
        correlated_covariance(J, r, None)


def test_correlated_covariance_is_consistent_where_errors_are_correlated():
    """Errors drawn from σ² (I + ρ₀ G) with known ρ₀; the pose error is the linearised least-squares one, so its
    true covariance is known; NEES over 6 (the pose's dimension) is 1 for a consistent covariance."""
    J = _jacobian(2)
    rng = np.random.default_rng(3)
    for rho0 in (0.0, 0.5):
        nees, nees_iid, rhos = [], [], []
        for dx, r in _draws(J, rho0, 0.1, 400, rng):
            cov, s2, rho, _ = correlated_covariance(J, r, GRID)
            nees.append(dx @ np.linalg.solve(cov, dx))
            nees_iid.append(dx @ np.linalg.solve(r @ r / (len(r) - 6) * np.linalg.inv(J.T @ J), dx))
            rhos.append(rho)
        nees, nees_iid, rhos = np.mean(nees) / 6, np.mean(nees_iid) / 6, np.array(rhos)
        if rho0 == 0:
            # independent errors: the test rarely fires (one-sided 1.5 sd) and the covariance stays σ² (JᵀJ)⁻¹
            assert 0.85 < nees < 1.15 and 0.85 < nees_iid < 1.15, (nees, nees_iid)
            assert np.mean(rhos > 0) < 0.15, np.mean(rhos > 0)
        else:
            # correlated errors: σ² (JᵀJ)⁻¹ is far too small; the measured correlation brings the NEES near 1
            assert nees_iid > 2.0, nees_iid
            assert 0.8 < nees < 1.45, nees
            assert 0.3 < rhos.mean() < 0.6, rhos.mean()


def test_normal_cdf_and_pdf_of_the_kernel_match_erfc_and_exp():
    """The corner kernel's Φ and φ (cubic Hermite in a table) against math.erfc and the Gaussian, off the nodes."""
    import math

    from posekit.estimate._corner_kernels import _SAT, _cdf_pdf

    z = np.linspace(-_SAT + 1e-3, _SAT - 1e-3, 20001) + 1e-4  # off the table's nodes
    cdf = np.array([_cdf_pdf(float(t))[0] for t in z])
    pdf = np.array([_cdf_pdf(float(t))[1] for t in z])
    np.testing.assert_allclose(cdf, [0.5 * math.erfc(-t / math.sqrt(2)) for t in z], atol=5e-9, rtol=0)
    np.testing.assert_allclose(pdf, np.exp(-0.5 * z * z) / math.sqrt(2 * math.pi), atol=5e-9, rtol=0)
    assert _cdf_pdf(_SAT + 0.1) == (1.0, 0.0) and _cdf_pdf(-_SAT - 0.1) == (0.0, 0.0)


def test_quadratic_maps_recover_an_exact_quadratic():
    """Local coordinates made exactly quadratic in the pixel offsets: the least-squares map returns the
    coefficients that made them, for every corner."""
    from posekit.estimate._corner_kernels import quadratic_maps

    rng = np.random.default_rng(3)
    n, m = 4, 25
    d = rng.normal(scale=4.0, size=(n, m, 2))
    true = rng.normal(size=(n, 12))
    du, dv = d[..., 0], d[..., 1]
    basis = np.stack([np.ones_like(du), du, dv, du * du, du * dv, dv * dv], -1)  # (n, m, 6)
    # the kernel takes one set of local points shared by all corners: solve for offsets that map onto them
    local = rng.normal(size=(m, 2))
    coef = np.empty((n, 12))
    for k in range(n):
        exact = np.stack([basis[k] @ true[k, :6], basis[k] @ true[k, 6:]], -1)
        d1 = d[k:k + 1]
        out = np.empty((1, 12))
        quadratic_maps(d1, exact, out)
        np.testing.assert_allclose(out[0], true[k], atol=1e-9)
    quadratic_maps(d, local, coef)  # a generic target: the normal equations' solution, per corner
    for k in range(n):
        sol = np.linalg.lstsq(basis[k], local, rcond=None)[0]
        np.testing.assert_allclose(coef[k, :6], sol[:, 0], atol=1e-9)
        np.testing.assert_allclose(coef[k, 6:], sol[:, 1], atol=1e-9)
