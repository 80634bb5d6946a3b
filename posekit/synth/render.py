"""The renderer: exact pinhole (+ OpenCV distortion) images of planar textured targets.

Conventions, which make the renders exact in OpenCV's sense:

* Output pixel ``(u, v)`` (integers are pixel centres) covers ``[u − ½, u + ½] × [v − ½, v + ½]``. Rendering is
  at ``k×`` (``render.supersample``): supersampled pixel ``U`` has its centre at ``u = (U + ½)/k − ½``, i.e.
  ``U = k·u + (k − 1)/2``; the ``k × k`` blocks are then averaged (a box filter = the pixel's area).
* A plane with texture is a homography: plane coordinates ``(a, b)`` (metres) map to camera coordinates
  ``X = [R u, R v, R (o − c)] · (a, b, 1)ᵀ`` and texels by ``T`` (texel ``(i, j)`` covers ``[i ± ½] × [j ± ½]``).
  A plane is drawn by one ``cv2.warpPerspective`` (bilinear) of its texture with ``S · K · H · T⁻¹`` onto an
  ideal pinhole canvas. With distortion, every supersampled output pixel is undistorted once per camera
  (``cv2.undistortPoints`` iterated to 1e-12) to its ideal position, the canvas is made large enough to hold all
  of them, and one ``cv2.remap`` per frame carries the canvas to the distorted output.
* Behind the camera: a ray ``d`` meets the plane in front of the camera iff ``(H⁻¹ d)_3 > 0``; when part of a
  quad is behind the camera, pixels failing the test are not painted by it, which is exact clipping of the quad
  at ``z = 0`` (a homography alone would also paint the mirrored part behind the camera).
* The textured room is convex and the camera inside it, so each ray hits exactly one face: the face with the
  smallest positive exit distance along the ray, computed per supersampled pixel.

Degradations, applied per frame after the box filter in this order: occluders (drawn at the supersampled
resolution, before the filter), Gaussian blur, ``gain · I + offset``, Gaussian noise (8-bit grey levels),
rounding to ``uint8``. Every random draw comes from ``np.random.default_rng([seed, stream, frame])``.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import PosekitError
from ..pose import Pose
from .motion import motion_trajectory
from .spec import CameraSpec, SceneSpec
from .targets import board_texture, room_walls, wall_texture

__all__ = ["Renderer", "render_images", "supersample_matrix"]


def supersample_matrix(k: int) -> np.ndarray:
    """``S`` mapping output pixel coordinates to supersampled ones: ``U = k·u + (k − 1)/2``."""
    o = (k - 1) / 2.0
    return np.array([[k, 0.0, o], [0.0, k, o], [0.0, 0.0, 1.0]])


@dataclass
class _Canvas:
    """The ideal (pinhole) supersampled canvas planes are drawn on, and the distortion map back to the output.

    ``SK`` maps ideal output pixels to canvas pixels (``S · K`` plus an offset that keeps every undistorted output
    sample inside the canvas). ``maps`` (distorted cameras only) gives, for each supersampled output pixel, its
    canvas position; ``rays`` (when needed) are the camera rays ``K_c⁻¹ (U, V, 1)`` of the canvas pixel centres.
    """

    size: tuple[int, int]
    SK: np.ndarray
    maps: tuple[np.ndarray, np.ndarray] | None = None
    rays: np.ndarray | None = None


def _make_canvas(camera: CameraSpec, k: int, need_rays: bool) -> _Canvas:
    import cv2

    S = supersample_matrix(k)
    ws, hs = camera.width * k, camera.height * k
    offset = np.eye(3)
    maps = None
    size = (ws, hs)
    if np.any(camera.dist_array != 0):
        U, V = np.meshgrid(np.arange(ws, dtype=np.float64), np.arange(hs, dtype=np.float64))
        pts = np.stack([(U.ravel() + 0.5) / k - 0.5, (V.ravel() + 0.5) / k - 0.5], -1).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
        und = cv2.undistortPoints(pts, camera.K, camera.dist_array, None, None, None, crit).reshape(-1, 2)
        ideal = np.column_stack([und, np.ones(len(und))]) @ (S @ camera.K).T
        lo = np.floor(ideal[:, :2].min(axis=0)) - 2
        hi = np.ceil(ideal[:, :2].max(axis=0)) + 3
        offset = np.array([[1.0, 0.0, -lo[0]], [0.0, 1.0, -lo[1]], [0.0, 0.0, 1.0]])
        size = (int(hi[0] - lo[0]), int(hi[1] - lo[1]))
        mx = (ideal[:, 0] - lo[0]).astype(np.float32).reshape(hs, ws)
        my = (ideal[:, 1] - lo[1]).astype(np.float32).reshape(hs, ws)
        maps = cv2.convertMaps(mx, my, cv2.CV_16SC2)
    cv = _Canvas(size, offset @ S @ camera.K, maps)
    if need_rays:
        cv.rays = _canvas_rays(cv)
    return cv


def _canvas_rays(cv: _Canvas) -> np.ndarray:
    wc, hc = cv.size
    U, V = np.meshgrid(np.arange(wc, dtype=np.float64), np.arange(hc, dtype=np.float64))
    p = np.stack([U.ravel(), V.ravel(), np.ones(U.size)], -1)
    return p @ np.linalg.inv(cv.SK).T


def _sample_plane(
    cv: _Canvas, tex: np.ndarray, T: np.ndarray, H_ray: np.ndarray, border: float, replicate: bool = False
) -> np.ndarray:
    """Texture ``tex`` (texel map ``T``) on the plane ``H_ray`` drawn on the canvas (float32): one bilinear
    ``cv2.warpPerspective`` with ``SK · H_ray · T⁻¹``."""
    import cv2

    mode = cv2.BORDER_REPLICATE if replicate else cv2.BORDER_CONSTANT
    M = cv.SK @ H_ray @ np.linalg.inv(T)
    return cv2.warpPerspective(tex, M, cv.size, flags=cv2.INTER_LINEAR, borderMode=mode, borderValue=border)


def _front_mask(cv: _Canvas, H_ray: np.ndarray) -> np.ndarray:
    """Canvas pixels whose rays meet the plane in front of the camera, ``(Hc, Wc)`` bool."""
    if cv.rays is None:
        cv.rays = _canvas_rays(cv)
    wc, hc = cv.size
    return (cv.rays @ np.linalg.inv(H_ray)[2] > 0).reshape(hc, wc)


def _to_output(cv: _Canvas, img: np.ndarray, border: float) -> np.ndarray:
    """Canvas → supersampled output image: identity without distortion, else ``cv2.remap`` through the
    precomputed distortion map (bilinear)."""
    import cv2

    if cv.maps is None:
        return img
    return cv2.remap(img, cv.maps[0], cv.maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                     borderValue=border)


class Renderer:
    """Renders the frames of a validated :class:`~posekit.synth.spec.SceneSpec`.

    ``Renderer(spec).groundtruth`` is the ``world_from_cam`` trajectory; ``render(i)`` returns frame ``i`` as a
    ``(height, width)`` ``uint8`` image.
    """

    def __init__(self, spec: SceneSpec):
        self.spec = spec
        self.groundtruth = motion_trajectory(spec.motion, spec.seed)
        self.k = int(spec.render["supersample"])
        self.kind = spec.target["type"]
        self.background = float(spec.render["background"])
        if self.kind == "charuco":
            self.tex, self.T = board_texture(spec.target, int(spec.render["px_per_square"]))
            self.cv = _make_canvas(spec.camera, self.k, need_rays=False)
            sx, sy = spec.target["squares_x"], spec.target["squares_y"]
            m = float(spec.target.get("margin", 0.5))
            L = spec.target["square_length"]
            self.corners = np.array([[-m, -m, 0], [sx + m, -m, 0], [sx + m, sy + m, 0], [-m, sy + m, 0]]) * L
        elif self.kind == "textured-room":
            self.walls = room_walls(spec.target["size"])
            ppm = float(spec.target["texture_px_per_m"])
            seed = int(spec.target["texture_seed"])
            self.textures = [wall_texture(w, ppm, seed) for w in self.walls]
            self.cv = _make_canvas(spec.camera, self.k, need_rays=True)
            self.half = 0.5 * np.asarray(spec.target["size"], float)
            c = self.groundtruth.positions
            if (np.abs(c) >= self.half - 1e-6).any():
                raise PosekitError(f"{spec.source or 'spec'}: motion: the camera leaves the textured room")
        else:  # pragma: no cover - validate_target rejects other types
            raise PosekitError(f"target.type: cannot render {self.kind!r}")

    def __len__(self) -> int:
        return len(self.groundtruth)

    def render_clean(self, index: int) -> np.ndarray:
        """Frame ``index`` before degradations, supersampled, float32 in [0, 1], shape ``(k·H, k·W)``."""
        wfc: Pose = self.groundtruth.world_from_cam[index]
        R_cw = wfc.rotation_matrix.T
        c = wfc.translation
        if self.kind == "charuco":
            H_ray = np.column_stack([R_cw[:, 0], R_cw[:, 1], -R_cw @ c])
            img = _sample_plane(self.cv, self.tex, self.T, H_ray, self.background)
            z = (self.corners - c) @ R_cw.T
            if (z[:, 2] <= 0).any():
                img[~_front_mask(self.cv, H_ray)] = self.background
            return _to_output(self.cv, img, self.background)
        return _to_output(self.cv, self._render_room(R_cw, c), self.background)

    def _render_room(self, R_cw: np.ndarray, c: np.ndarray) -> np.ndarray:
        cv = self.cv
        assert cv.rays is not None
        ws, hs = cv.size  # canvas size
        d = cv.rays @ R_cw  # world directions: R_wc d = (d^T R_cw)^T
        with np.errstate(divide="ignore", invalid="ignore"):
            bound = np.where(d > 0, self.half, -self.half)
            t = np.where(d != 0, (bound - c) / d, np.inf)
        axis = np.argmin(t, axis=1)
        neg = d[np.arange(len(d)), axis] < 0
        label = (2 * axis + neg).reshape(hs, ws)
        img = np.empty((hs, ws), np.float32)
        for wall, (tex, T) in zip(self.walls, self.textures, strict=True):
            sel = label == wall.index
            if not sel.any():
                continue
            H_ray = np.column_stack([R_cw @ wall.u, R_cw @ wall.v, R_cw @ (wall.origin - c)])
            img[sel] = _sample_plane(cv, tex, T, H_ray, 0.0, replicate=True)[sel]
        return img

    def render(self, index: int) -> np.ndarray:
        """Frame ``index`` with degradations, ``uint8`` ``(height, width)``."""
        import cv2

        deg = self.spec.degradations
        rng = np.random.default_rng([self.spec.seed, 303, int(index)])
        img = self.render_clean(index)
        occ = deg["occlusion"]
        if occ["probability"] > 0:
            for _ in range(occ["count"]):
                if rng.uniform() < occ["probability"]:
                    self._occlude(img, rng, occ["max_size"])
        cam = self.spec.camera
        if self.k > 1:
            img = cv2.resize(img, (cam.width, cam.height), interpolation=cv2.INTER_AREA)
        lo, hi = deg["blur_sigma"]
        sigma = rng.uniform(lo, hi) if hi > lo else lo
        if sigma > 0:
            img = cv2.GaussianBlur(img, (0, 0), sigma)
        gain = rng.uniform(*deg["gain"]) if deg["gain"][1] > deg["gain"][0] else deg["gain"][0]
        offset = rng.uniform(*deg["offset"]) if deg["offset"][1] > deg["offset"][0] else deg["offset"][0]
        out = img.astype(np.float64) * (255.0 * gain) + 255.0 * offset
        if deg["noise_sigma"] > 0:
            out += rng.normal(0.0, deg["noise_sigma"], out.shape)
        return np.clip(np.rint(out), 0, 255).astype(np.uint8)

    def _occlude(self, img: np.ndarray, rng: np.random.Generator, max_size: float) -> None:
        import cv2

        hs, ws = img.shape
        size = rng.uniform(0.3, 1.0) * max_size * min(hs, ws)
        centre = rng.uniform([0, 0], [ws, hs])
        m = int(rng.integers(3, 8))
        ang = np.sort(rng.uniform(0, 2 * np.pi, m))
        rad = size * rng.uniform(0.4, 0.7, m)
        pts = centre + np.stack([rad * np.cos(ang), rad * np.sin(ang)], -1)
        cv2.fillPoly(img, [np.round(pts).astype(np.int32)], float(rng.uniform(0.05, 0.95)))


def render_images(spec: SceneSpec, progress: Any = None) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(index, uint8 image)`` for every frame of ``spec`` (``progress`` wraps the index iterable)."""
    renderer = Renderer(spec)
    indices: Any = range(len(renderer))
    if progress is not None:
        indices = progress(indices, len(renderer))
    for i in indices:
        yield i, renderer.render(i)
