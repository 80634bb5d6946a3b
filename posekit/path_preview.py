"""Previews of a :class:`~posekit.camera_path.CameraPath`: a matplotlib figure (:func:`plot_camera_path`, PNG,
PDF or SVG by the file's extension) and a self-contained interactive 3D page (:func:`html_camera_path`, plotly
with plotly.js inline, so the page needs no network). Both draw the path of the camera centres, a camera frustum
(the image rectangle at a depth of 4 % of the path's extent, with its field of view and aspect) every few frames,
and the keyframes, numbered.
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Any

import numpy as np

from . import quat as Q
from .errors import PosekitError
from .io._common import atomic_write_bytes, atomic_write_text

__all__ = ["frustum_lines", "plot_camera_path", "html_camera_path", "PLOT_SUFFIXES"]

PLOT_SUFFIXES = (".png", ".pdf", ".svg")


def _every(n: int, count: int) -> int:
    return max(1, int(round(n / count)))


def frustum_lines(path: Any, every: int | None = None, depth: float | None = None) -> np.ndarray:
    """Line segments of camera frustums ``(M, 2, 3)``: for every ``every``-th frame (default ~24 along the path),
    the four edges from the centre to the image corners at ``depth`` (default 4 % of the path's extent) and the
    four sides of the image rectangle (OpenCV camera: +z forward, +y down)."""
    c = path.positions
    n = len(c)
    step = every or _every(n, 24)
    extent = float(np.ptp(c, axis=0).max()) if n > 1 else 1.0
    d = depth or 0.04 * (extent if extent > 0 else 1.0)
    w, h = path.size
    idx = np.arange(0, n, step)
    segs = []
    for i in idx:
        th = np.tan(np.radians(path.fov_deg[i]) / 2) * d
        tw = th * w / h
        corners = np.array([[-tw, -th, d], [tw, -th, d], [tw, th, d], [-tw, th, d]])
        world = Q.rotate(path.quats[i], corners) + c[i]
        for j in range(4):
            segs.append([c[i], world[j]])
            segs.append([world[j], world[(j + 1) % 4]])
    return np.array(segs).reshape(-1, 2, 3)


def _keys(path: Any) -> np.ndarray | None:
    return None if path.keyframes is None else path.keyframes.positions


def plot_camera_path(path: Any, out: str | os.PathLike[str], title: str | None = None) -> Path:
    """Draw ``path`` (a CameraPath) in 3D with frustums and keyframes; ``out``'s extension picks PNG, PDF or SVG.
    Written atomically."""
    suffix = Path(out).suffix.lower()
    if suffix not in PLOT_SUFFIXES:
        raise PosekitError(f"{out}: a plot is written as {', '.join(PLOT_SUFFIXES)} (by the extension), "
                           f"got {suffix or 'no extension'!r}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(8, 7))
    try:
        ax = fig.add_subplot(projection="3d")
        c = path.positions
        loop = np.concatenate([c, c[:1]]) if path.loop else c
        ax.plot(loop[:, 0], loop[:, 1], loop[:, 2], color="tab:blue", lw=1.5, label=f"path ({len(c)} frames)")
        for seg in frustum_lines(path):
            ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color="0.45", lw=0.6)
        ax.scatter(*c[0], color="tab:green", s=30, label="first frame")
        k = _keys(path)
        if k is not None:
            ax.scatter(k[:, 0], k[:, 1], k[:, 2], color="tab:red", s=40, depthshade=False, label="keyframes")
            for i, p in enumerate(k):
                ax.text(p[0], p[1], p[2], f" {i}", color="tab:red", fontsize=9)
        lo, hi = c.min(axis=0), c.max(axis=0)
        mid, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-9) * 1.1
        ax.set_xlim(mid[0] - half, mid[0] + half)
        ax.set_ylim(mid[1] - half, mid[1] + half)
        ax.set_zlim(mid[2] - half, mid[2] + half)
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.set_zlabel("z")
        ax.set_title(title or f"camera path: {len(c)} frames at {path.fps:g} fps, {path.duration:.3g} s")
        ax.legend(loc="upper left", fontsize=8)
        buf = io.BytesIO()
        fig.savefig(buf, format=suffix[1:], dpi=110)
    finally:
        plt.close(fig)
    return atomic_write_bytes(out, buf.getvalue())


def html_camera_path(path: Any, out: str | os.PathLike[str], title: str | None = None) -> Path:
    """A self-contained interactive 3D page of ``path`` (plotly, plotly.js inline): traces ``path``,
    ``frustums`` and ``keyframes``. Written atomically."""
    import plotly.graph_objects as go

    c = path.positions
    loop = np.concatenate([c, c[:1]]) if path.loop else c
    fig = go.Figure()
    fig.add_trace(go.Scatter3d(x=loop[:, 0], y=loop[:, 1], z=loop[:, 2], mode="lines", name="path",
                               line={"color": "royalblue", "width": 4},
                               hovertext=[f"frame {i}, t = {t:.3f} s" for i, t in
                                          enumerate(np.concatenate([path.timestamps, path.timestamps[:1]])
                                                    if path.loop else path.timestamps)]))
    segs = frustum_lines(path)
    pts = np.full((len(segs) * 3, 3), np.nan)
    pts[0::3], pts[1::3] = segs[:, 0], segs[:, 1]
    fig.add_trace(go.Scatter3d(x=pts[:, 0], y=pts[:, 1], z=pts[:, 2], mode="lines", name="frustums",
                               line={"color": "gray", "width": 2}, connectgaps=False))
    k = _keys(path)
    if k is not None:
        fig.add_trace(go.Scatter3d(x=k[:, 0], y=k[:, 1], z=k[:, 2], mode="markers+text", name="keyframes",
                                   text=[str(i) for i in range(len(k))], marker={"color": "crimson", "size": 5}))
    fig.update_layout(title=title or f"posekit camera path: {len(c)} frames at {path.fps:g} fps",
                      scene={"aspectmode": "data"}, margin={"l": 0, "r": 0, "t": 40, "b": 0})
    return atomic_write_text(out, fig.to_html(include_plotlyjs=True, full_html=True))
