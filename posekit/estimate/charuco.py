"""ChArUco pose estimation, one frame at a time.

Pipeline per frame (``cv2`` throughout):

1. **detect**: ``cv2.aruco.CharucoDetector(board).detectBoard`` → ChArUco corners and their ids. No markers →
   ``"board not found"``; fewer than ``min_corners`` corners → ``"too few corners"``; collinear corners →
   ``"corners collinear"``.
2. **solve**: initial ``cam_from_world`` from SQPnP (``pnp="sqpnp"``, Terzakis & Lourakis 2020) or IPPE
   (``pnp="ippe"``, Collins & Bartoli 2014, the better of its two solutions).
3. **refine**: sub-pixel corners by ``cv2.cornerSubPix`` on a Gaussian-smoothed (``subpix_sigma`` px) copy of
   the image, with a search window sized from the initial pose so that it stays clear of the markers
   (half-width ``w = clip(gap − 1 − 2 σ, 3, 8)`` px, ``gap`` = the smallest projected distance from a corner to
   its markers, ``σ = subpix_sigma``; corners with ``gap − 1 − 2σ < 3`` px keep the detector's own sub-pixel
   position); then Levenberg-Marquardt (``cv2.solvePnPRefineLM``) on the reprojection error; corners whose
   residual exceeds ``max(outlier_px, 4 σ̂)`` are dropped and the pose refined again.
4. **covariance**: ``Σ_rt = (JᵀJ)⁻¹ Jᵀ Σ_e J (JᵀJ)⁻¹`` with ``J`` the reprojection Jacobian w.r.t. ``(rvec,
   tvec)`` from ``cv2.projectPoints`` and ``Σ_e`` the corner errors' covariance measured from the residuals by
   :func:`correlated_covariance`: ``σ² I`` (so ``Σ_rt = σ² (JᵀJ)⁻¹``, ``σ² = Σ r² / (2n − 6)``) unless the
   residuals of neighbouring corners are correlated beyond chance, then ``σ² (I + ρ G)`` with ``G`` a Gaussian
   of one square on the board; converted to posekit's ``world_from_cam`` convention by
   :func:`posekit.estimate._geometry.world_from_cam_covariance`.
5. **check** (``cross_check=True``): ``pycolmap.estimate_and_refine_absolute_pose`` on the same corners (with
   ``return_covariance=True``); the frame is a disagreement when the rotations differ by more than
   ``disagreement_deg`` or the camera centres by more than ``disagreement_rel`` times the camera's distance to
   the board origin. The rotation covariances are compared too (``FrameDiagnostics.colmap_cov_ratio``, 1 when
   they agree).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..errors import PosekitError
from .result import FrameDiagnostics

__all__ = ["CHARUCO_DEFAULTS", "CharucoEstimator", "correlated_covariance", "make_detector", "neighbour_matrices",
           "plain_opencv_pose"]

# Corners whose markers are closer than this (window half-width, pixels) keep the detector's sub-pixel position:
# a smaller window would reach into the markers, and smoothing would pull the corner towards them.
MIN_SUBPIX_WINDOW = 3

CHARUCO_DEFAULTS: dict[str, Any] = {
    "min_corners": 6,
    "pnp": "sqpnp",
    "subpix": True,
    "corner_model": True,
    "model_window": 6,
    "model_max_chi2": 3.0,
    "subpix_sigma": 1.0,
    "outlier_px": 1.5,
    "detector": "opencv",
    "cross_check": True,
    "disagreement_deg": 0.1,
    "disagreement_rel": 0.01,
}


def check_options(options: dict[str, Any], defaults: dict[str, Any], method: str) -> dict[str, Any]:
    """Merge ``options`` into ``defaults``; unknown names and wrong types raise naming the option."""
    unknown = sorted(set(options) - set(defaults))
    if unknown:
        raise PosekitError(f"options: unknown option(s) {unknown} for method {method!r} (known: {sorted(defaults)})")
    out = dict(defaults)
    for k, v in options.items():
        d = defaults[k]
        if isinstance(d, bool):
            ok = isinstance(v, bool)
        elif isinstance(d, int):
            ok = isinstance(v, (int, np.integer)) and not isinstance(v, bool)
        elif isinstance(d, float):
            ok = isinstance(v, (int, float, np.number)) and not isinstance(v, bool) and np.isfinite(v)
        else:
            ok = isinstance(v, type(d))
        if not ok:
            raise PosekitError(f"options: {k} expects {type(d).__name__}, got {v!r} ({type(v).__name__})")
        out[k] = type(d)(v) if not isinstance(d, str) else v
    return out


def make_detector(board: Any, kind: str = "opencv") -> Any:
    """``cv2.aruco.CharucoDetector`` for ``board``. ``"opencv"`` (default): OpenCV's parameters, so that where the
    sub-pixel step does not apply (small squares) the corners are exactly the plain pipeline's. ``"fast"``: two
    adaptive-threshold window sizes (7 and 27 px) instead of three (3, 13, 23): about 1.6x faster detection with
    the same detections on the scenes here, corners differing in the last digits."""
    import cv2

    dp = cv2.aruco.DetectorParameters()
    if kind == "fast":
        dp.adaptiveThreshWinSizeMin = 7
        dp.adaptiveThreshWinSizeMax = 27
        dp.adaptiveThreshWinSizeStep = 20
    elif kind != "opencv":
        raise PosekitError(f"options: detector expects 'fast' or 'opencv', got {kind!r}")
    return cv2.aruco.CharucoDetector(board, cv2.aruco.CharucoParameters(), dp)


def correlated_covariance(
    J: np.ndarray, r: np.ndarray, grid: np.ndarray | None, length: float = 1.0, z_min: float = 1.5,
    matrices: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, float, float, float]:
    """Pose covariance from reprojection residuals whose errors may be correlated between nearby corners.

    Model of the corner errors (pixels, the same for x and y, none between x and y):
    ``Σ_e = σ² (I + ρ G)``, ``G_ij = exp(−|g_i − g_j|² / (2 ℓ²))`` for ``i ≠ j`` (``g``: board grid positions,
    ``ℓ = length`` squares). The least-squares pose absorbs part of the errors, so the residuals ``r = M e``
    (``M = I − J (JᵀJ)⁻¹ Jᵀ``) have ``E[r rᵀ] = M Σ_e M``. ``σ²`` and ``ρ`` are solved from two moments of the
    residuals, ``rᵀr`` and ``rᵀ N r`` (``N``: pairs of board neighbours, same coordinate), against their
    expectations. ``ρ`` is used only where ``rᵀ N r`` exceeds its value under independent errors by more than
    ``z_min`` standard deviations (Gaussian quadratic form, ``Var = 2 σ⁴ tr((N − q₀ I) M)²``); otherwise
    ``ρ = 0`` and the result is the usual ``σ² (JᵀJ)⁻¹``, ``σ² = rᵀr / tr M``. ``ρ`` is clipped to [0, 0.9].

    Args:
        J: ``(2n, 6)`` Jacobian of the projections (x, y interleaved) w.r.t. ``(rvec, tvec)``; r: ``(2n,)``
            residuals (pixels, same order); grid: ``(n, 2)`` corner positions on the board in squares.
        matrices: ``(N, G)`` ``(n, n)`` per coordinate, if already at hand (:func:`neighbour_matrices` of
            ``grid``); ``grid`` is then not used.
    Returns:
        ``(Σ_rt (6, 6), σ² (px²), ρ, z)``.
    """
    # Everything is reduced to (n, n) per-coordinate and (6, 6) products: with P = J A Jᵀ (A = (JᵀJ)⁻¹),
    # M = I − P, tr M = 2n − 6, and traces of products with P are traces of A times Jᵀ X J.
    n = len(r) // 2
    A = np.linalg.inv(J.T @ J)
    Jx, Jy = J[0::2], J[1::2]
    rx, ry = r[0::2], r[1::2]
    b1 = float(r @ r)
    a11 = float(2 * n - 6)
    sigma2 = b1 / a11
    if matrices is None:
        if grid is None:
            raise PosekitError("correlated_covariance: grid is needed when matrices is not given")
        Nm, Gm = neighbour_matrices(grid, length)
    else:
        Nm, Gm = matrices
    n_pairs = float(Nm.sum())
    if b1 <= 0 or n_pairs == 0:
        return sigma2 * A, sigma2, 0.0, 0.0
    NJx, NJy = Nm @ Jx, Nm @ Jy
    JNJ = Jx.T @ NJx + Jy.T @ NJy
    AJNJ = A @ JNJ
    sum_NM = -float(np.trace(AJNJ))  # Σ N∘M (N has a zero diagonal)
    q0 = sum_NM / a11
    b2 = float(rx @ Nm @ rx + ry @ Nm @ ry)
    # tr((N − q₀I) M)² = tr(BB) − 2 tr(P BB) + tr(A JᵀBJ A JᵀBJ), B = N − q₀ I
    tr_BB = 2.0 * n_pairs + 2 * n * q0 * q0
    tr_PBB = float(np.trace(A @ (NJx.T @ NJx + NJy.T @ NJy))) - 2 * q0 * float(np.trace(AJNJ)) + 6 * q0 * q0
    Cq = AJNJ - q0 * np.eye(6)
    tr_TT = tr_BB - 2 * tr_PBB + float(np.sum(Cq * Cq.T))
    z = (b2 - q0 * b1) / (sigma2 * np.sqrt(2.0 * max(tr_TT, 1e-300)))
    if not z > z_min:
        return sigma2 * A, sigma2, 0.0, float(z)
    GJx, GJy = Gm @ Jx, Gm @ Jy
    AJGJ = A @ (Jx.T @ GJx + Jy.T @ GJy)
    a12 = -float(np.trace(AJGJ))  # tr(M G M) = tr(G M)
    # Σ N∘(M G M) = tr(NG) − 2 tr(A JᵀGNJ) + tr(A JᵀGJ A JᵀNJ)
    a22 = (2.0 * float(np.sum(Nm * Gm)) - 2.0 * float(np.trace(A @ (GJx.T @ NJx + GJy.T @ NJy)))
           + float(np.sum(AJGJ * AJNJ.T)))
    q = b2 / b1
    den = a22 - q * a12
    rho = float(np.clip((q * a11 - sum_NM) / den, 0.0, 0.9)) if den > 0 else 0.9
    sigma2 = b1 / (a11 + rho * a12)
    cov = sigma2 * (A + rho * AJGJ @ A)
    return cov, sigma2, rho, float(z)


def neighbour_matrices(grid: np.ndarray, length: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """``(N, G)`` ``(n, n)`` for board positions ``grid`` ``(n, 2)`` (squares): ``N_ij = 1`` for grid neighbours
    (distance 1), ``G_ij = exp(−|g_i − g_j|² / (2 length²))`` for ``i ≠ j``; both 0 on the diagonal."""
    d2 = np.sum((grid[:, None, :] - grid[None, :, :]) ** 2, axis=-1)
    N = ((d2 > 0.5) & (d2 < 1.5)).astype(np.float64)
    G = np.exp(-d2 / (2.0 * length * length))
    np.fill_diagonal(G, 0.0)
    return N, G


def plain_opencv_pose(image: np.ndarray, board: Any, K: np.ndarray, dist: np.ndarray, detector: Any = None) -> Any:
    """The plain OpenCV reference pipeline: default ``CharucoDetector`` + SQPnP + ``solvePnPRefineLM``.

    Returns ``(rvec, tvec, n_corners)`` of ``cam_from_world`` or ``None`` when fewer than 6 corners are found.
    """
    import cv2

    det = detector if detector is not None else cv2.aruco.CharucoDetector(board)
    corners, ids, _, _ = det.detectBoard(image)
    if ids is None or len(ids) < 6:
        return None
    obj = np.asarray(board.getChessboardCorners(), np.float64)[ids.ravel()]
    pts = corners.reshape(-1, 2).astype(np.float64)
    try:
        ok, rvec, tvec = cv2.solvePnP(obj, pts, K, dist, flags=cv2.SOLVEPNP_SQPNP)
    except cv2.error:  # SQPnP asserts on some near-degenerate corner sets (OpenCV 5.1)
        return None
    if not ok:
        return None
    rvec, tvec = cv2.solvePnPRefineLM(obj, pts, K, dist, rvec, tvec)
    return rvec.reshape(3), tvec.reshape(3), len(ids)


class CharucoEstimator:
    """Per-frame ChArUco pose estimator for one board and camera (see the module docstring).

    Args:
        target: a validated charuco target dict (scene.json's ``target``).
        K: ``(3, 3)`` intrinsics; dist: ``(5,)`` OpenCV distortion; width, height: image size (pixels).
        options: :data:`CHARUCO_DEFAULTS` overrides.
    """

    def __init__(self, target: dict[str, Any], K: np.ndarray, dist: np.ndarray, width: int, height: int, **options):
        from ..synth.targets import make_board

        if target.get("type") != "charuco":
            raise PosekitError(f"target.type: method 'charuco' needs a charuco target, got {target.get('type')!r}")
        self.options = check_options(options, CHARUCO_DEFAULTS, "charuco")
        if self.options["min_corners"] < 4:
            raise PosekitError(f"options: min_corners must be >= 4, got {self.options['min_corners']}")
        if self.options["pnp"] not in ("sqpnp", "ippe"):
            raise PosekitError(f"options: pnp expects 'sqpnp' or 'ippe', got {self.options['pnp']!r}")
        self.target = target
        self.board = make_board(target)
        self.detector = make_detector(self.board, self.options["detector"])
        self.object_points = np.asarray(self.board.getChessboardCorners(), np.float64).reshape(-1, 3)
        self.K = np.asarray(K, np.float64)
        self.dist = np.asarray(dist, np.float64).reshape(-1)
        self.width, self.height = int(width), int(height)
        self.gap = 0.5 * (float(target["square_length"]) - float(target["marker_length"]))
        self._neighbours, self._kernel = neighbour_matrices(self.object_points[:, :2] / float(target["square_length"]))
        self._colmap_camera = None
        if not 2 <= self.options["model_window"] <= 20:
            raise PosekitError(f"options: model_window must be in [2, 20] pixels, got {self.options['model_window']}")
        if not self.options["model_max_chi2"] > 1:
            raise PosekitError(f"options: model_max_chi2 must be > 1, got {self.options['model_max_chi2']}")
        self.corner_model = None
        if self.options["subpix"] and self.options["corner_model"]:
            from .corners import CornerModel

            self.corner_model = CornerModel(
                self.board, float(target["square_length"]), float(target["marker_length"]),
                int(self.board.getDictionary().markerSize), window=self.options["model_window"],
                max_chi2=self.options["model_max_chi2"],
            )

    # ------------------------------------------------------------------ stages
    def _subpix(self, image: np.ndarray, pts: np.ndarray, rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
        import cv2

        obj = self._obj
        ex = np.concatenate([obj, obj + [self.gap, 0, 0], obj + [0, self.gap, 0]])
        proj, _ = cv2.projectPoints(ex, rvec, tvec, self.K, self.dist)
        proj = proj.reshape(3, -1, 2)
        gap_px = np.min(np.linalg.norm(proj[1:] - proj[0], axis=-1), axis=0)
        reach = gap_px - 1.0 - 2.0 * self.options["subpix_sigma"]  # window + gradient + smoothing stay clear
        sel = reach >= MIN_SUBPIX_WINDOW
        if not sel.any():
            return pts
        win = int(np.clip(int(float(np.min(reach[sel]))), MIN_SUBPIX_WINDOW, 8))
        refined = pts.copy()
        refined[sel] = self._subpix_window(image, pts[sel], win)
        return refined

    def _subpix_window(self, image: np.ndarray, pts: np.ndarray, win: int) -> np.ndarray:
        import cv2

        R = win + 7
        P = 2 * R + 1
        h, w = image.shape
        c = np.rint(pts).astype(np.int64)
        o = np.arange(-R, R + 1)
        yy = np.clip(c[:, 1, None, None] + o[None, :, None], 0, h - 1)
        xx = np.clip(c[:, 0, None, None] + o[None, None, :], 0, w - 1)
        stack = image[yy, xx].astype(np.float32).reshape(-1, P)
        if self.options["subpix_sigma"] > 0:
            stack = cv2.GaussianBlur(stack, (0, 0), self.options["subpix_sigma"], borderType=cv2.BORDER_REFLECT)
        local = pts - (c - R)
        local[:, 1] += np.arange(len(pts)) * P
        crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 40, 1e-3)
        out = cv2.cornerSubPix(stack, local.astype(np.float32).reshape(-1, 1, 2), (win, win), (-1, -1), crit)
        out = out.reshape(-1, 2).astype(np.float64)
        out[:, 1] -= np.arange(len(pts)) * P
        refined = out + (c - R)
        # a corner that wandered off by more than the window is not trusted: keep the detector's position
        moved = np.linalg.norm(refined - pts, axis=1) > win
        refined[moved] = pts[moved]
        return refined

    def _refine_pose(
        self, obj: np.ndarray, pts: np.ndarray, rvec: np.ndarray, tvec: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """LM on the reprojection error with the outlier test: ``(rvec, tvec, keep (n,) bool, RMS px of kept)``."""
        import cv2

        opt = self.options
        rvec, tvec = rvec.copy(), tvec.copy()  # solvePnPRefineLM writes into its arguments
        keep = np.ones(len(obj), bool)
        for _ in range(3):
            rvec, tvec = cv2.solvePnPRefineLM(obj[keep], pts[keep], self.K, self.dist, rvec, tvec)
            proj, _ = cv2.projectPoints(obj, rvec, tvec, self.K, self.dist)
            res = np.linalg.norm(proj.reshape(-1, 2) - pts, axis=1)
            sigma_hat = np.median(res[keep]) / 1.1774
            new_keep = res <= max(opt["outlier_px"], 4.0 * sigma_hat)
            if np.array_equal(new_keep, keep) or new_keep.sum() < opt["min_corners"]:
                break
            keep = new_keep
        proj, _ = cv2.projectPoints(obj[keep], rvec, tvec, self.K, self.dist)
        rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - pts[keep]) ** 2, axis=1))))
        return rvec, tvec, keep, rms

    def estimate(
        self, image: np.ndarray, name: str = "", index: int = 0, timestamp: float = 0.0
    ) -> tuple[FrameDiagnostics, np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        """Estimate one frame: ``(diagnostics, rvec (3,), tvec (3,), covariance (6, 6))`` of ``cam_from_world``;
        the covariance is already in posekit's ``world_from_cam`` convention. Pose entries are ``None`` on failure
        (``diagnostics.reason`` says why)."""
        import cv2

        from ._geometry import world_from_cam_covariance

        diag = FrameDiagnostics(name=name, index=index, timestamp=float(timestamp))
        opt = self.options
        if image.ndim != 2:
            image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        t0 = time.perf_counter()
        corners, ids, _, marker_ids = self.detector.detectBoard(image)
        t1 = time.perf_counter()
        diag.times["detect"] = t1 - t0
        n_markers = 0 if marker_ids is None else len(marker_ids)
        n = 0 if ids is None else len(ids)
        diag.n_detected = n
        if n_markers == 0:
            diag.reason = "board not found (no markers detected)"
            return diag, None, None, None
        if n < opt["min_corners"]:
            diag.reason = f"too few corners ({n} < min_corners = {opt['min_corners']}; {n_markers} markers)"
            return diag, None, None, None
        ids = ids.ravel().astype(np.int64)
        if self.board.checkCharucoCornersCollinear(ids.reshape(-1, 1).astype(np.int32)):
            diag.reason = f"corners collinear ({n} corners on one line)"
            return diag, None, None, None
        self._obj = obj = self.object_points[ids]
        pts = corners.reshape(-1, 2).astype(np.float64)
        try:
            if opt["pnp"] == "sqpnp":
                ok, rvec, tvec = cv2.solvePnP(obj, pts, self.K, self.dist, flags=cv2.SOLVEPNP_SQPNP)
            else:
                n_sol, rvecs, tvecs, errs = cv2.solvePnPGeneric(obj, pts, self.K, self.dist, flags=cv2.SOLVEPNP_IPPE)
                ok = bool(n_sol)
                if ok:
                    best = int(np.argmin(np.asarray(errs).ravel()))
                    rvec, tvec = rvecs[best], tvecs[best]
        except cv2.error:  # SQPnP asserts on some near-degenerate corner sets (OpenCV 5.1)
            ok = False
        t2 = time.perf_counter()
        diag.times["solve"] = t2 - t1
        if not ok or float(tvec.ravel()[2]) <= 0:
            diag.reason = "pose not found (PnP failed)"
            return diag, None, None, None
        if self.corner_model is not None:
            tc = time.perf_counter()
            fit = self.corner_model.fit(image, ids, obj, pts, rvec, tvec, self.K, self.dist)
            diag.times["corners"] = time.perf_counter() - tc
            diag.blur_px, diag.noise_grey, diag.n_model = fit.blur_px, fit.noise, int(fit.ok.sum())
            plain = self._refine_pose(obj, pts, rvec, tvec)
            diag.corners = "plain"
            chosen = plain
            if fit.ok.sum() >= max(opt["min_corners"], len(ids) // 2):
                sel = np.flatnonzero(fit.ok)
                model = self._refine_pose(obj[sel], fit.points[sel], rvec, tvec)
                diag.rms_plain_px = plain[3]
                diag.rms_model_px = model[3]
                # the model's corners are kept where the board fits them better than the detector's
                if model[3] <= plain[3]:
                    keep_full = np.zeros(len(ids), bool)
                    keep_full[sel[model[2]]] = True
                    chosen = (model[0], model[1], keep_full, model[3])
                    pts = fit.points
                    diag.corners = "model"
            rvec, tvec, keep = chosen[0], chosen[1], chosen[2]
        else:
            if opt["subpix"]:
                pts = self._subpix(image, pts, rvec, tvec)
            diag.corners = "subpix" if opt["subpix"] else "detector"
            rvec, tvec, keep, _ = self._refine_pose(obj, pts, rvec, tvec)
        t3 = time.perf_counter()
        diag.times["refine"] = t3 - t2
        m = int(keep.sum())
        diag.n_points, diag.n_outliers = m, int(len(keep) - m)
        if m < opt["min_corners"]:
            diag.reason = f"too few corners after outlier rejection ({m} < min_corners = {opt['min_corners']})"
            return diag, None, None, None
        obj_k, pts_k = obj[keep], pts[keep]
        proj, jac = cv2.projectPoints(obj_k, rvec, tvec, self.K, self.dist)
        r = (proj.reshape(-1, 2) - pts_k).ravel()
        rms = float(np.sqrt(np.mean(np.sum(r.reshape(-1, 2) ** 2, axis=1))))
        if rms > 5.0:
            diag.reason = f"pose not found (reprojection RMS {rms:.2f} px after refinement)"
            return diag, None, None, None
        J = jac[:, :6]
        try:
            idk = ids[keep]
            mats = (self._neighbours[np.ix_(idk, idk)], self._kernel[np.ix_(idk, idk)])
            cov_rt, sigma2, rho, _ = correlated_covariance(J, r, obj_k[:, :2], matrices=mats)
        except np.linalg.LinAlgError:
            diag.reason = "degenerate geometry (singular normal equations)"
            return diag, None, None, None
        cov = world_from_cam_covariance(cov_rt, rvec, tvec)
        diag.times["covariance"] = time.perf_counter() - t3
        diag.ok = True
        diag.rms_px = rms
        diag.sigma_px = float(np.sqrt(sigma2))
        diag.error_correlation = rho
        diag.ids = ids[keep]
        diag.image_points = pts_k
        return diag, rvec.reshape(3), tvec.reshape(3), cov

    def cross_check(
        self, diag: FrameDiagnostics, rvec: np.ndarray, tvec: np.ndarray, covariance: np.ndarray | None = None
    ) -> dict[str, float] | None:
        """Run pycolmap on the frame's corners; fill ``diag.colmap_*``; return the disagreement or ``None``.

        With ``covariance`` (this frame's, posekit convention) also ``diag.colmap_cov_ratio``:
        ``tr Σ_θ / (4 σ² tr Σ_colmap,rot)``. pycolmap's rotation block is over its quaternion tangent
        (``δq ≈ [1, δ]``, i.e. ``δθ = 2 δ``) and unscaled by the pixel noise, hence ``4 σ²``; the trace is the same
        in every frame, so the ratio is 1 when the two covariances agree. pycolmap assumes independent corner
        errors: where ``diag.error_correlation`` is above 0 the ratio is above 1 by the correlation's share.
        """
        import cv2

        from .. import quat as Q
        from .colmap import colmap_absolute_pose, colmap_camera

        if self._colmap_camera is None:
            self._colmap_camera = colmap_camera(self.K, self.dist, self.width, self.height)
        t0 = time.perf_counter()
        assert diag.ids is not None and diag.image_points is not None
        out = colmap_absolute_pose(diag.image_points, self.object_points[diag.ids], self._colmap_camera)
        diag.times["check"] = time.perf_counter() - t0
        if out is None:
            diag.colmap_rotation_deg = float("inf")
            return {"rotation_deg": float("inf"), "position_rel": float("inf")}
        pose, col_cov, _ = out
        if covariance is not None and col_cov is not None and np.trace(col_cov[:3, :3]) > 0:
            diag.colmap_cov_ratio = float(
                np.trace(covariance[:3, :3]) / (4.0 * diag.sigma_px**2 * np.trace(col_cov[:3, :3]))
            )
        R, _ = cv2.Rodrigues(rvec)
        q = Q.from_matrix(R)
        ang = float(np.degrees(Q.angle_between(q, pose.quat)))
        c_ours = -R.T @ tvec
        c_col = pose.inverse().translation
        dc = float(np.linalg.norm(c_col - c_ours))
        diag.colmap_rotation_deg, diag.colmap_position_m = ang, dc
        rel = dc / max(float(np.linalg.norm(c_ours)), 1e-12)
        if ang > self.options["disagreement_deg"] or rel > self.options["disagreement_rel"]:
            return {"rotation_deg": ang, "position_m": dc, "position_rel": rel}
        return None
