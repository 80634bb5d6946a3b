"""Choosing the smoothing strength by generalised cross-validation (internal to :mod:`posekit.smooth`).

``GCV(τ) = (RSS/m) / (1 − tr(H)/m)²`` (Craven & Wahba 1979): ``m`` the number of observations (3 per frame that
counts), ``RSS`` the weighted residual sum of squares of the fit at strength ``τ``, ``H`` the smoother ("hat")
matrix. The spline sums it over windows of frames (:func:`posekit.smooth.spline.local_strength`); :func:`local_gcv`
scores the window and SQUAD fits, whose trace is the kernel's self-weight (window) or three parameters per key
(SQUAD).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from . import _kernels as K
from .robust import robust_weights, scale

__all__ = ["gcv", "local_gcv", "GCV_FRAMES"]

GCV_FRAMES = 6000  # the window and SQUAD methods score their strength at (at most) this many frames, spread evenly


def gcv(rss: float, tr: float, m: float) -> float:
    """``(rss/m) / (1 − tr/m)²``, the denominator floored at 1e-9."""
    return (rss / m) / max(1.0 - tr / m, 1e-9) ** 2


def local_gcv(kind: int, qa: np.ndarray, pa: np.ndarray, q: np.ndarray, p: np.ndarray, wr: np.ndarray,
              wp: np.ndarray, valid: np.ndarray, trace: Callable[[float], float]) -> float:
    """GCV of a window / SQUAD fit ``qa`` ``(N, 4)``, ``pa`` ``(N, 3)`` of the data ``q``, ``p`` (``kind`` 0:
    rotation, 1: position) with scalar information ``wr``, ``wp`` ``(N,)``, the frames far off down-weighted (Tukey
    on the residual over its robust scale). ``trace(frames)`` is the smoother's trace given the number of frames
    that count."""
    if kind == 0:
        d = np.empty((len(q), 3))
        K.data_residuals(np.ascontiguousarray(qa), np.ascontiguousarray(q), d)
        r2 = np.sum(d * d, axis=1) * wr
    else:
        r2 = np.sum((p - pa) ** 2, axis=1) * wp
    s = np.sqrt(r2)
    glob, _ = scale(s, valid, 1e-300)
    uw = robust_weights(s / glob, "tukey") * valid
    count = float((uw > 0).sum())
    m = max(3.0 * count, 1.0)
    return gcv(float((uw * r2).sum()), trace(count), m)
