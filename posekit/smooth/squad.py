"""The ``"squad"`` method of :func:`posekit.smooth.smooth` (internal).

Key poses every ``τ`` seconds, each a robust average (as the window method's, with a triangular kernel of
half-width ``τ``) of the frames within ``±τ`` of the key, at the kernel-weighted mean time of those frames, joined
by SQUAD (rotation, :class:`posekit.interp.Squad`) and a natural cubic spline (position,
:class:`posekit.interp.PositionCurve`).
"""

from __future__ import annotations

import math

import numpy as np

from .. import quat as Q
from ..errors import PosekitError
from .window import LocalData, LocalMethod, window_means

__all__ = ["SQUAD", "check_keys", "MAX_KEYS_PER_FRAME"]

MAX_KEYS_PER_FRAME = 4  # a strength may ask for at most 4 keys per frame (plus 1,000): more cannot be supported


def check_keys(t: np.ndarray, tau: float) -> None:
    """Refuse a strength ``tau`` (s) whose keys every ``tau`` over the span of ``t`` ``(N,)`` would number more than
    ``4 N + 1000`` (keys between frames carry no data of their own), before anything is allocated.

    Raises:
        PosekitError: naming the strength, the span and the key count.
    """
    duration = float(t[-1] - t[0])
    keys = duration / tau + 1.0  # a float: inf when tau is tiny
    bound = MAX_KEYS_PER_FRAME * len(t) + 1000
    if not keys <= bound:
        raise PosekitError(
            f"strength: {tau:.3g} s over a span of {duration:.6g} s would give {keys:.3g} SQUAD keys, more than "
            f"{bound} ({MAX_KEYS_PER_FRAME} per frame + 1000); use a strength of at least "
            f"{duration / (bound - 1):.3g} s"
        )


def _keys(data: LocalData, tau: float, robust: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Key times ``(M,)`` (increasing, M ≥ 2), quats ``(M, 4)`` and positions ``(M, 3)`` about every ``tau`` s."""
    t, duration = data.t, data.duration
    count = max(2, int(math.ceil(duration / tau)) + 1)
    centres = t[0] + np.linspace(0.0, duration, count)
    qa, pa, tm = window_means(data, centres, (centres[1] - centres[0]), "tri", robust)
    order = np.argsort(tm)
    tm, qa, pa = tm[order], qa[order], pa[order]
    keep = np.concatenate([[True], np.diff(tm) > 1e-9 * max(duration, 1.0)])
    tm, qa, pa = tm[keep], qa[keep], pa[keep]
    if len(tm) < 2:
        tm = np.array([t[0], t[-1]])
        qa, pa = np.repeat(qa[:1], 2, 0), np.repeat(pa[:1], 2, 0)
    return tm, qa, pa


def _squad_curve(data: LocalData, at: np.ndarray, tau_r: float, tau_p: float,
                 robust: bool) -> tuple[np.ndarray, np.ndarray]:
    from ..interp import PositionCurve, Squad

    tm, qa, pa = _keys(data, tau_r, robust)
    out_q = Squad(tm, Q.unwrap(qa), extrapolate=True)(at)
    if tau_p != tau_r:  # one set of keys serves both channels when the strengths agree
        tm, qa, pa = _keys(data, tau_p, robust)
    return out_q, PositionCurve(tm, pa, kind="natural", extrapolate=True)(at)


def _squad_trace(tau: float, frames: float, times: np.ndarray, dtbar: float, share: float = 1.0) -> float:
    # about three parameters per key, keys every τ over the frames' span; scoring a ``share`` of the frames spread over
    # it, that share of those parameters' trace
    return 3.0 * (float(times[-1] - times[0]) / tau + 1.0) * share


def min_strength(t: np.ndarray) -> float:
    """The smallest strength (s) :func:`check_keys` accepts on frames at ``t`` ``(N,)``."""
    return float(t[-1] - t[0]) / (MAX_KEYS_PER_FRAME * len(t) + 999)


SQUAD = LocalMethod(_squad_curve, _squad_trace, min_strength)
