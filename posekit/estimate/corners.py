"""ChArUco corners from a model of what the camera sees: a blurred checkerboard corner, fitted per corner.

Each corner is fitted over a small window (Duda & Frese, "Accurate detection and localization of checkerboard
corners for calibration", BMVC 2018, extended to the black marker borders around a ChArUco corner): the ideal board
pattern near the corner, mapped into the image by a local quadratic fit of the current pose's projection (lens
distortion and perspective included), blurred by an isotropic Gaussian of ``σ`` pixels, with a local black level
``B`` and contrast ``C``; the four marker-border lines next to the corner are free (a board image puts its markers
on whole pixels, up to half a pixel of the image from their nominal place). The unknowns per corner are its
image position, ``σ, B, C`` and those lines; nothing about blur or noise comes from the user. The model and its
Gauss-Newton fit are in :mod:`posekit.estimate._corner_kernels`.

Pixels used: a ``(2R + 1)²`` window around the projected corner, inside the square-to-marker pattern the model
describes and kept ``margin`` pixels (``2.5 σ₀ + 1``) clear of the markers' data bits.

From the fits: the image's blur (median ``σ``), its noise (grey levels: from the differences of the residuals of
neighbouring pixels where the model is flat, blind to a misfit of the levels) and per corner a ``χ²`` (its
residual variance over the image's noise variance) and the predicted standard deviation of its position. A corner
whose residual variance exceeds ``max_chi2`` times the median corner's is not used (occlusion, glare).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["CornerFit", "CornerModel"]

_GRID = np.linspace(-1.5, 1.5, 5)
_LOCAL = np.stack(np.meshgrid(_GRID, _GRID), -1).reshape(-1, 2)  # (25, 2) local board points, (0, 0) at index 12


@dataclass
class CornerFit:
    """Result of :meth:`CornerModel.fit` for ``n`` corners.

    Attributes:
        points: ``(n, 2)`` refined pixel positions (the input positions where ``ok`` is False).
        ok: ``(n,)`` the fit converged, moved less than the window and explains its pixels (``chi2 <= max_chi2``).
        sigma: ``(n,)`` fitted blur (px, NaN where the fit failed); chi2: ``(n,)`` residual variance / noise².
        std_px: ``(n,)`` predicted standard deviation of each position (px, isotropic equivalent).
        blur_px: the image's blur (median σ over the good fits); noise: its noise (grey levels).
    """

    points: np.ndarray
    ok: np.ndarray
    sigma: np.ndarray
    chi2: np.ndarray
    std_px: np.ndarray
    blur_px: float
    noise: float


class CornerModel:
    """The corner model of one ChArUco board.

    Args:
        board: the ``cv2.aruco.CharucoBoard``; square_length, marker_length: metres; marker_bits: the
            dictionary's marker size (bits per side, without the one-bit black border).
        window: half-width ``R`` of the fit window (px). sigma0: starting blur (px), also sizes the margin.
        max_chi2: corners whose residual variance exceeds this many times the image's noise variance are not used.
    """

    def __init__(self, board: Any, square_length: float, marker_length: float, marker_bits: int,
                 window: int = 6, sigma0: float = 1.0, max_chi2: float = 3.0, iterations: int = 8):
        self.L = float(square_length)
        self.g = 0.5 * (float(square_length) - float(marker_length))
        self.bw = float(marker_length) / (int(marker_bits) + 2)
        self.window = int(window)
        self.sigma0 = float(sigma0)
        self.max_chi2 = float(max_chi2)
        self.iterations = int(iterations)
        self.prior = (2.0 / 0.25) ** 2  # marker lines: 0.25 px standard deviation against 2 grey levels of noise
        self.eps = _white_quadrant_sign(board, self.L)

    def fit(self, image: np.ndarray, ids: np.ndarray, obj: np.ndarray, start: np.ndarray, rvec: np.ndarray,
            tvec: np.ndarray, K: np.ndarray, dist: np.ndarray) -> CornerFit:
        """Fit the corners ``ids`` (object points ``obj`` ``(n, 3)``) around the pose ``cam_from_world =
        (rvec, tvec)``; ``start`` ``(n, 2)`` are the positions returned where a fit fails."""
        import cv2

        from ._corner_kernels import fit_corners, quadratic_maps

        n = len(ids)
        g = self.g
        ex = np.array([1.0, 0.0, 0.0])
        ey = np.array([0.0, 1.0, 0.0]) * self.eps[ids][:, None]
        local = _LOCAL
        pts3 = obj[:, None, :] + g * (local[None, :, 0, None] * ex + local[None, :, 1, None] * ey[:, None, :])
        proj, _ = cv2.projectPoints(pts3.reshape(-1, 3), rvec, tvec, K, dist)
        proj = proj.reshape(n, len(local), 2)
        centre = proj[:, 12].copy()
        coef = np.empty((n, 12))
        quadratic_maps(proj - centre[:, None, :], local, coef)  # pixel offset -> local, x: coef[:, :6], y: [:, 6:]
        jq = coef.reshape(n, 2, 6)[:, :, 1:3].copy()  # ∂(x, y)/∂q at the corner
        pscale = 1.0 / np.linalg.norm(jq, axis=2)  # pixels per gap, across each line
        margin = 2.5 * self.sigma0 + 1.0
        lim = np.empty((n, 4))
        lim[:, 0:2] = (self.L - g) / g - margin / pscale
        lim[:, 2:4] = (g + self.bw) / g - margin / pscale
        R = self.window
        cen = np.rint(centre).astype(np.int64)
        out = np.zeros((n, 10))
        cov = np.zeros((n, 3))
        img = np.ascontiguousarray(image, dtype=np.uint8)
        fit_corners(img, cen, centre, coef, np.ascontiguousarray(jq.reshape(n, 4)),
                    np.ascontiguousarray(pscale), lim, R, self.sigma0, 0.2, 4.0, self.prior, self.iterations, 2e-3, out,
                    cov)
        good = out[:, 7] >= 0
        dof = np.maximum(out[:, 6] - 9, 1)
        var = out[:, 5] / dof
        n_flat = out[good, 9].sum()
        # the image's noise: the residuals where the model is flat (pure noise), else all residuals
        if n_flat >= 50:
            noise2 = float(out[good, 8].sum() / n_flat)
        else:
            noise2 = float(np.median(var[good])) if good.any() else float("nan")
        # a corner whose fit explains its pixels much worse than the others' (occlusion, glare, a wrong corner)
        ref = float(np.median(var[good])) if good.any() else float("nan")
        with np.errstate(divide="ignore", invalid="ignore"):  # noise2 = 0 on a noise-free image
            chi2 = np.where(good, var / noise2, np.inf)
        ok = good & (var <= self.max_chi2 * ref)
        points = np.asarray(start, np.float64).copy()
        points[ok] = centre[ok] + out[ok, :2]
        std = np.sqrt(np.maximum(np.maximum(var, noise2) * 0.5 * (cov[:, 0] + cov[:, 2]), 0.0))
        sigma = np.where(good, out[:, 2], np.nan)
        blur = float(np.median(sigma[ok])) if ok.any() else float("nan")
        return CornerFit(points, ok, sigma, chi2, np.where(good, std, np.nan), blur, float(np.sqrt(noise2)))


def _white_quadrant_sign(board: Any, square_length: float) -> np.ndarray:
    """Per ChArUco corner id: +1 where the square at board (+x, +y) of the corner is white, else −1."""
    sx, sy = board.getChessboardSize()
    px = 20
    img = board.generateImage((sx * px, sy * px), marginSize=0, borderBits=1)
    obj = np.asarray(board.getChessboardCorners(), np.float64).reshape(-1, 3)
    u = np.rint(obj[:, 0] / square_length * px + 1).astype(int)
    v = np.rint(obj[:, 1] / square_length * px + 1).astype(int)
    return np.where(img[v, u] > 127, 1.0, -1.0)
