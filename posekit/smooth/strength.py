"""Choosing the smoothing strength by generalised cross-validation (internal to :mod:`posekit.smooth`).

``GCV(τ) = (RSS/m) / (1 − tr(H)/m)²`` (Craven & Wahba 1979): ``m`` the number of observations (3 per frame that
counts), ``RSS`` the weighted residual sum of squares of the fit at strength ``τ``, ``H`` the smoother ("hat")
matrix. :func:`select_tau` minimises it over ``log τ`` for the spline, whose fits report ``(RSS, tr H)`` (the
trace from the selected inverse of the banded system); :func:`local_gcv` scores the window and SQUAD fits, whose
trace is the kernel's self-weight (window) or three parameters per key (SQUAD).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from . import _kernels as K
from .robust import robust_weights, scale

__all__ = ["chunks", "gcv", "select_tau", "static_wins", "local_gcv", "GCV_FRAMES"]

GCV_FRAMES = 6000  # trajectories up to this many frames are scored whole ...
GCV_CHUNKS = 4  # ... longer ones on this many evenly spaced chunks of GCV_FRAMES / GCV_CHUNKS frames
GCV_GRID = 9  # coarse grid over log τ
GCV_GOLDEN = 7  # golden-section steps after it


def chunks(n: int) -> list[slice]:
    """Frames that GCV looks at: all ``n`` of them up to ``GCV_FRAMES``, else evenly spaced contiguous chunks."""
    if n <= GCV_FRAMES:
        return [slice(0, n)]
    size = GCV_FRAMES // GCV_CHUNKS
    starts = np.linspace(0, n - size, GCV_CHUNKS).astype(int)
    return [slice(int(a), int(a) + size) for a in starts]


def gcv(rss: float, tr: float, m: float) -> float:
    """``(rss/m) / (1 − tr/m)²``, the denominator floored at 1e-9."""
    return (rss / m) / max(1.0 - tr / m, 1e-9) ** 2


def select_tau(fit: Callable[[float], tuple[float, float]], m: float, lo: float, hi: float,
               exact: float = 0.0, confirm_static: Callable[[float], bool] | None = None) -> float:
    """Minimise GCV over ``log τ`` in ``[lo, hi]`` (seconds): a coarse grid, then golden-section refinement.

    ``fit(τ)`` returns ``(RSS, tr H)`` of the fit at strength ``τ`` (``τ = inf``: one constant pose), summed over
    the stretches scored; ``m`` is the number of observations. A constant pose wins (``inf`` is returned) unless a
    curve beats it by more than a BIC-like margin ``1 + 3 log(m) / m``. GCV has no minimum worth the name on exact
    data; when the noise the best fit implies, ``sqrt(RSS / (m − tr H))``, is below ``exact``, the data are taken as
    exact and the weakest strength ``lo`` is returned.
    """
    terms: dict[float, tuple[float, float]] = {}

    def score(tau: float) -> float:
        terms[tau] = fit(tau)
        return gcv(*terms[tau], m)

    grid = np.exp(np.linspace(math.log(lo), math.log(hi), GCV_GRID))
    scores = np.array([score(float(g)) for g in grid])
    j = int(np.argmin(scores))
    a = math.log(grid[max(j - 1, 0)])
    b = math.log(grid[min(j + 1, len(grid) - 1)])
    gr = (math.sqrt(5) - 1) / 2
    c, dd = b - gr * (b - a), a + gr * (b - a)
    fc, fd = score(math.exp(c)), score(math.exp(dd))
    for _ in range(GCV_GOLDEN):
        if fc < fd:
            b, dd, fd = dd, c, fc
            c = b - gr * (b - a)
            fc = score(math.exp(c))
        else:
            a, c, fc = c, dd, fd
            dd = a + gr * (b - a)
            fd = score(math.exp(dd))
    best = min([(fc, c), (fd, dd), (float(scores[j]), math.log(grid[j]))])
    # a constant pose (3 parameters) wins unless the curve beats it by more than a BIC-like margin
    if score(math.inf) <= best[0] * (1.0 + 3.0 * math.log(m) / m) and (
        confirm_static is None or confirm_static(math.exp(best[1]))
    ):
        return math.inf  # a constant pose explains the data best (a static camera)
    rss, tr = terms[math.exp(best[1])]
    if math.sqrt(rss / max(m - tr, 1.0)) < exact:
        return lo  # exact data: interpolate
    return math.exp(best[1])


def static_wins(fit: Callable[[float], tuple[float, float]], m: float, tau: float) -> bool:
    """Whether a constant pose beats the curve at strength ``tau`` by GCV with the BIC-like margin of
    :func:`select_tau`, ``fit`` and ``m`` those of the frames to be judged."""
    return gcv(*fit(math.inf), m) <= gcv(*fit(tau), m) * (1.0 + 3.0 * math.log(m) / m)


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
