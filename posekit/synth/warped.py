"""A second, independent ChArUco image formation, for tests and benchmarks of the estimators.

It shares no code with :mod:`posekit.synth.render` (the renderer the estimator was developed on) and imports only
numpy and cv2. Per frame:

1. OpenCV's own board image, ``cv2.aruco.CharucoBoard.generateImage`` (``px_per_square`` pixels a square, a white
   margin of ``margin`` squares), drawn as ``black + (white − black) · board / 255`` grey levels.
2. ``cv2.warpPerspective`` (``INTER_LINEAR``) of that image onto a pinhole canvas rendered at ``supersample``
   (default 2) times the output resolution, with the plane homography ``H = K [r₁ r₂ t]`` of the pose
   ``cam_from_world = (rvec, tvec)`` (world = the board's frame); then ``cv2.resize(..., INTER_AREA)`` down to
   output resolution.
3. With distortion, ``cv2.remap`` (bilinear) of the canvas to the distorted image: each output pixel samples the
   canvas at its undistorted (ideal) position, ``cv2.undistortPoints`` iterated to 1e-12.
4. ``cv2.GaussianBlur`` (``blur_sigma`` px), Gaussian noise (``noise_sigma`` grey levels), rounding to ``uint8``.

Pixel conventions are OpenCV's (integer coordinates are pixel centres): board point ``(X, Y)`` (metres) is
at texel ``(m + X·s − ½, m + Y·s − ½)`` of the board image (``m`` the margin in texels, ``s`` texels per metre), and
supersampled pixel ``U`` has its centre at output coordinate ``(U + ½)/k − ½``.

The ground truth is the pose given to :meth:`WarpedCharuco.render`; :func:`orbit_poses` draws a set of poses that
look at the board from varied distances and angles.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .targets import make_board  # the board of the scene-folder target (its frame), not an image formation

__all__ = ["WarpedCharuco", "orbit_poses"]


def orbit_poses(
    target: dict[str, Any],
    n: int,
    seed: int = 0,
    distance: tuple[float, float] = (0.3, 0.7),
    tilt_deg: tuple[float, float] = (0.0, 50.0),
    roll_deg: float = 25.0,
    look_jitter: float = 0.15,
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` random ``cam_from_world`` poses ``(rvecs (n, 3), tvecs (n, 3))`` looking at a charuco board.

    The camera sits at ``distance`` metres (uniform) from a look-at point within ``look_jitter`` board widths of the
    board's centre, ``tilt_deg`` degrees off the board's normal (uniform, random azimuth), with a random roll of at
    most ``roll_deg`` degrees about its optical axis. Board frame: x right, y down, z into the board, so the camera
    is on the board's −z side. Draws from ``np.random.default_rng([seed, 4242])``.
    """
    import cv2

    rng = np.random.default_rng([int(seed), 4242])
    sx, sy, L = int(target["squares_x"]), int(target["squares_y"]), float(target["square_length"])
    centre = np.array([sx * L / 2, sy * L / 2, 0.0])
    rvecs, tvecs = np.zeros((n, 3)), np.zeros((n, 3))
    for i in range(n):
        look = centre + np.array([*(rng.uniform(-1, 1, 2) * look_jitter * sx * L), 0.0])
        tilt = np.radians(rng.uniform(*tilt_deg))
        az = rng.uniform(0, 2 * np.pi)
        d = rng.uniform(*distance)
        direction = np.array([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), -np.cos(tilt)])
        c = look + d * direction
        z = (look - c) / np.linalg.norm(look - c)  # optical axis (camera z) in board coordinates
        x = np.array([1.0, 0.0, 0.0]) - z[0] * z
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        roll = np.radians(rng.uniform(-roll_deg, roll_deg))
        x, y = np.cos(roll) * x + np.sin(roll) * y, -np.sin(roll) * x + np.cos(roll) * y
        R_cw = np.stack([x, y, z])  # rows: camera axes in board coordinates
        rvecs[i] = cv2.Rodrigues(R_cw)[0].ravel()
        tvecs[i] = -R_cw @ c
    return rvecs, tvecs


class WarpedCharuco:
    """Renders a charuco board seen by a camera, as described in the module docstring.

    Args:
        target: a charuco target dict (``squares_x``, ``squares_y``, ``square_length``, ``marker_length``,
            ``dictionary``, optional ``legacy``).
        K: ``(3, 3)`` intrinsics; dist: ``(5,)`` OpenCV distortion ``[k1, k2, p1, p2, k3]``; width, height: pixels.
        px_per_square: board image resolution; margin: white border (squares); supersample: warp resolution factor.
        black, white, background: grey levels (0..255) of the black squares, the white paper and the background.
    """

    def __init__(
        self,
        target: dict[str, Any],
        K: np.ndarray,
        dist: np.ndarray,
        width: int,
        height: int,
        *,
        px_per_square: int = 160,
        margin: float = 0.5,
        supersample: int = 2,
        black: float = 30.0,
        white: float = 220.0,
        background: float = 110.0,
    ):
        import cv2

        self.board = make_board(target)
        self.K = np.asarray(K, np.float64).reshape(3, 3)
        self.dist = np.asarray(dist, np.float64).reshape(-1)
        self.width, self.height = int(width), int(height)
        self.k = int(supersample)
        self.background = float(background)
        sx, sy = int(target["squares_x"]), int(target["squares_y"])
        m = int(round(margin * px_per_square))
        size = (sx * px_per_square + 2 * m, sy * px_per_square + 2 * m)
        img = self.board.generateImage(size, marginSize=m, borderBits=1)
        self.texture = (black + (white - black) * img.astype(np.float32) / 255.0).astype(np.float32)
        s = px_per_square / float(target["square_length"])
        # board metres -> texel centres (texel i covers [i, i + 1] in edge coordinates)
        self.board_to_texel = np.array([[s, 0.0, m - 0.5], [0.0, s, m - 0.5], [0.0, 0.0, 1.0]])
        self.maps: tuple[np.ndarray, np.ndarray] | None = None
        self.canvas_from_ideal = np.eye(3)  # ideal (pinhole) output pixel -> 1x canvas pixel
        self.canvas_size = (self.width, self.height)
        if np.any(self.dist != 0):
            u, v = np.meshgrid(np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64))
            pts = np.stack([u.ravel(), v.ravel()], -1).reshape(-1, 1, 2)
            crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
            und = cv2.undistortPoints(pts, self.K, self.dist, R=None, P=self.K, criteria=crit).reshape(-1, 2)
            lo = np.floor(und.min(axis=0)) - 4
            hi = np.ceil(und.max(axis=0)) + 4
            self.canvas_from_ideal = np.array([[1.0, 0.0, -lo[0]], [0.0, 1.0, -lo[1]], [0.0, 0.0, 1.0]])
            self.canvas_size = (int(hi[0] - lo[0]), int(hi[1] - lo[1]))
            mx = (und[:, 0] - lo[0]).astype(np.float32).reshape(self.height, self.width)
            my = (und[:, 1] - lo[1]).astype(np.float32).reshape(self.height, self.width)
            self.maps = (mx, my)
        k = self.k
        o = (k - 1) / 2.0
        self.super_from_canvas = np.array([[k, 0.0, o], [0.0, k, o], [0.0, 0.0, 1.0]])

    def render_clean(self, rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
        """The image of pose ``cam_from_world = (rvec, tvec)`` before blur and noise, float32 ``(height, width)``."""
        import cv2

        R, _ = cv2.Rodrigues(np.asarray(rvec, np.float64).reshape(3, 1))
        t = np.asarray(tvec, np.float64).reshape(3)
        H = self.K @ np.column_stack([R[:, 0], R[:, 1], t])  # board (X, Y, 1) -> ideal pixel
        M = self.super_from_canvas @ self.canvas_from_ideal @ H @ np.linalg.inv(self.board_to_texel)
        wc, hc = self.canvas_size
        big = cv2.warpPerspective(self.texture, M, (wc * self.k, hc * self.k), flags=cv2.INTER_LINEAR,
                                  borderMode=cv2.BORDER_CONSTANT, borderValue=self.background)
        img = cv2.resize(big, (wc, hc), interpolation=cv2.INTER_AREA) if self.k > 1 else big
        if self.maps is not None:
            img = cv2.remap(img, self.maps[0], self.maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                            borderValue=self.background)
        return img

    def render(
        self, rvec: np.ndarray, tvec: np.ndarray, blur_sigma: float = 0.0, noise_sigma: float = 0.0,
        rng: np.random.Generator | None = None,
    ) -> np.ndarray:
        """The ``uint8`` ``(height, width)`` image of pose ``cam_from_world = (rvec, tvec)``: Gaussian blur of
        ``blur_sigma`` px, then Gaussian noise of ``noise_sigma`` grey levels drawn from ``rng``."""
        import cv2

        img = self.render_clean(rvec, tvec)
        if blur_sigma > 0:
            img = cv2.GaussianBlur(img, (0, 0), float(blur_sigma))
        out = img.astype(np.float64)
        if noise_sigma > 0:
            out += (rng if rng is not None else np.random.default_rng()).normal(0.0, float(noise_sigma), out.shape)
        return np.clip(np.rint(out), 0, 255).astype(np.uint8)
