"""Targets: the ChArUco board and the textured room, their validation and their textures.

``charuco``: OpenCV's ``cv2.aruco.CharucoBoard`` with its own frame (x right, y down along the printed board,
z = x × y into the board, object points at z = 0). Fields (scene.json / spec):
``squares_x``, ``squares_y`` (int ≥ 2), ``square_length``, ``marker_length`` (metres, marker < square),
``dictionary`` (a ``cv2.aruco.DICT_*`` name), optional ``legacy`` (bool, default false) and, for the renderer
only, ``margin`` (white border around the squares, in squares, default 0.5).

``textured-room``: a closed box ``size = [sx, sy, sz]`` metres centred at the world origin, world y down
(floor at ``y = +sy/2``), its six inside faces covered by procedural textures (``texture_seed``,
``texture_px_per_m``, default 200) rich in blobs, corners and edges at many scales for SIFT / ORB.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import PosekitError
from ._fields import FieldReader, aruco_dictionary

__all__ = ["validate_target", "make_board", "board_texture", "RoomWall", "room_walls", "wall_texture", "target_points"]

TARGET_TYPES = ("charuco", "textured-room")


def validate_target(r: FieldReader, *, known_only: bool = True) -> dict[str, Any]:
    """Validate a ``target`` object and return a clean dict (unknown fields are kept as given).

    ``known_only=False`` accepts target types other than ``charuco`` / ``textured-room`` with only ``type`` checked
    (readers of scene folders ignore what they do not know).
    """
    out: dict[str, Any] = dict(r.obj)
    kind = r.string("type", choices=TARGET_TYPES if known_only else None)
    if kind == "charuco":
        sx = r.integer("squares_x", lo=2)
        sy = r.integer("squares_y", lo=2)
        sq = r.number("square_length", positive=True)
        mk = r.number("marker_length", positive=True)
        if not mk < sq:
            raise r.fail("marker_length", f"must be smaller than square_length ({sq:g})", r.obj["marker_length"])
        name = r.string("dictionary")
        dictionary = aruco_dictionary(name, r.source, r.name("dictionary"))
        n_markers = (sx * sy) // 2
        if dictionary.bytesList.shape[0] < n_markers:
            raise r.fail(
                "dictionary",
                f"has {dictionary.bytesList.shape[0]} markers, a {sx}x{sy} board needs {n_markers}",
                name,
            )
        legacy = r.boolean("legacy", False)
        margin = r.number("margin", 0.5, nonneg=True, hi=5.0)
        out.update(squares_x=sx, squares_y=sy, square_length=sq, marker_length=mk, dictionary=name, legacy=legacy)
        if r.has("margin"):
            out["margin"] = margin
    elif kind == "textured-room":
        size = r.numbers("size", 3, positive=True)
        out["size"] = size
        out["texture_seed"] = r.integer("texture_seed", 0, lo=0)
        out["texture_px_per_m"] = r.number("texture_px_per_m", 200.0, positive=True, hi=2000.0)
    return out


def make_board(target: dict[str, Any]) -> Any:
    """The ``cv2.aruco.CharucoBoard`` of a validated charuco target dict."""
    import cv2

    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, target["dictionary"]))
    board = cv2.aruco.CharucoBoard(
        (int(target["squares_x"]), int(target["squares_y"])),
        float(target["square_length"]),
        float(target["marker_length"]),
        dictionary,
    )
    board.setLegacyPattern(bool(target.get("legacy", False)))
    return board


def board_texture(target: dict[str, Any], px_per_square: int) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV's own board image with a white margin, float32 in [0, 1], and ``T`` (3x3) board metres → texel.

    Texel ``(i, j)`` covers ``[i − 0.5, i + 0.5]``; the board's origin (its top-left square corner) is the texel
    edge at ``margin_px − 0.5``: ``u = margin_px + x · px_per_square / square_length − 0.5``.
    """
    board = make_board(target)
    sx, sy = int(target["squares_x"]), int(target["squares_y"])
    margin_px = int(round(float(target.get("margin", 0.5)) * px_per_square))
    size = (sx * px_per_square + 2 * margin_px, sy * px_per_square + 2 * margin_px)
    img = board.generateImage(size, marginSize=margin_px, borderBits=1)
    if img.shape != (size[1], size[0]):
        raise PosekitError(f"board image: expected {size}, OpenCV returned {img.shape[::-1]}")
    s = px_per_square / float(target["square_length"])
    T = np.array([[s, 0.0, margin_px - 0.5], [0.0, s, margin_px - 0.5], [0.0, 0.0, 1.0]])
    return img.astype(np.float32) / 255.0, T


@dataclass(frozen=True)
class RoomWall:
    """One inside face of the room: points ``origin + a·u + b·v`` for ``a ∈ [0, length_u]``, ``b ∈ [0, length_v]``.

    ``index`` is ``2·axis + (0 for the +axis face, 1 for the −axis face)``.
    """

    index: int
    origin: np.ndarray
    u: np.ndarray
    v: np.ndarray
    length_u: float
    length_v: float


def room_walls(size: Any) -> list[RoomWall]:
    """The six faces of a box of extents ``size = (sx, sy, sz)`` centred at the origin, in label order."""
    hx, hy, hz = (0.5 * float(s) for s in size)
    ex, ey, ez = np.eye(3)
    spec = [
        ((hx, -hy, hz), -ez, ey, 2 * hz, 2 * hy),  # +x
        ((-hx, -hy, -hz), ez, ey, 2 * hz, 2 * hy),  # -x
        ((-hx, hy, hz), ex, -ez, 2 * hx, 2 * hz),  # +y (floor)
        ((-hx, -hy, -hz), ex, ez, 2 * hx, 2 * hz),  # -y (ceiling)
        ((-hx, -hy, hz), ex, ey, 2 * hx, 2 * hy),  # +z
        ((hx, -hy, -hz), -ex, ey, 2 * hx, 2 * hy),  # -z
    ]
    return [RoomWall(i, np.array(o, float), u, v, lu, lv) for i, (o, u, v, lu, lv) in enumerate(spec)]


def wall_texture(wall: RoomWall, px_per_m: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Procedural texture of one wall, float32 in [0, 1], and ``T`` (3x3) wall metres ``(a, b)`` → texel.

    Layers (all from ``np.random.default_rng([seed, wall.index])``): multi-octave value noise, then filled
    circles, rectangles and polygons of random grey levels and sizes from 4 cm to 60 cm, then line segments.
    """
    import cv2

    rng = np.random.default_rng([int(seed), int(wall.index), 9173])
    w = max(8, int(round(wall.length_u * px_per_m)))
    h = max(8, int(round(wall.length_v * px_per_m)))
    img = np.full((h, w), 0.5, np.float32)
    for octave in (4, 16, 64):
        cells = rng.uniform(-1, 1, (max(2, h * octave // w + 1), octave)).astype(np.float32)
        img += 0.12 * cv2.resize(cells, (w, h), interpolation=cv2.INTER_CUBIC)
    area = wall.length_u * wall.length_v
    n = int(np.clip(area * 40, 60, 1500))
    shift = 4  # sub-pixel drawing precision bits
    scale = float(1 << shift)
    kinds = rng.integers(0, 4, n)
    for k in range(n):
        grey = float(rng.uniform(0.0, 1.0))
        r_m = float(np.exp(rng.uniform(np.log(0.04), np.log(0.6))))
        r = max(2.0, r_m * px_per_m)
        cx, cy = rng.uniform(0, w), rng.uniform(0, h)
        if kinds[k] == 0:
            cv2.circle(img, (int(cx * scale), int(cy * scale)), int(r * scale), grey, -1, cv2.LINE_AA, shift)
        elif kinds[k] in (1, 2):
            m = 3 + int(rng.integers(0, 4)) if kinds[k] == 2 else 4
            if kinds[k] == 2:
                ang = np.sort(rng.uniform(0, 2 * np.pi, m))
            else:
                ang = np.arange(4) * np.pi / 2 + rng.uniform(0, 2)
            rad = r * (rng.uniform(0.5, 1.0, m) if kinds[k] == 2 else np.ones(4))
            pts = np.stack([cx + rad * np.cos(ang), cy + rad * np.sin(ang)], -1)
            cv2.fillPoly(img, [np.round(pts * scale).astype(np.int32)], grey, cv2.LINE_AA, shift)
        else:
            theta = rng.uniform(0, np.pi)
            d = np.array([np.cos(theta), np.sin(theta)]) * r
            p0 = np.round((np.array([cx, cy]) - d) * scale).astype(int)
            p1 = np.round((np.array([cx, cy]) + d) * scale).astype(int)
            thick = int(rng.integers(4, 10))
            cv2.line(img, (int(p0[0]), int(p0[1])), (int(p1[0]), int(p1[1])), grey, thick, cv2.LINE_AA, shift)
    np.clip(img, 0.0, 1.0, out=img)
    T = np.array([[px_per_m, 0.0, -0.5], [0.0, px_per_m, -0.5], [0.0, 0.0, 1.0]])
    return img, T


def target_points(target: dict[str, Any]) -> np.ndarray:
    """Known 3D points of a target in its frame: a charuco board's chessboard corners ``(M, 3)``, metres."""
    if target.get("type") != "charuco":
        raise PosekitError(f"target.type: expected 'charuco', got {target.get('type')!r}")
    return np.asarray(make_board(target).getChessboardCorners(), dtype=np.float64).reshape(-1, 3)

