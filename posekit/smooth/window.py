"""The ``"window"`` method of :func:`posekit.smooth.smooth`, and the driver it shares with ``"squad"`` (internal).

A robust, time-windowed average of the neighbouring poses of each frame: Gaussian weights in time of standard
deviation ``τ`` (truncated at ``±3τ``), times the frame's weight, times robust weights (Cauchy or Huber IRLS,
scale the weighted median angle / distance, 8 rounds) around the weighted mean: rotations by
:func:`posekit.average.average_rotations` (Markley) per round, camera centres by the same IRLS in R³. The window's
mean is then moved to the frame's time along the window's own rate (the local-linear correction).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .. import quat as Q
from ..pose import Pose
from ..sync import nearest
from ..trajectory import Trajectory
from .result import MethodOutput
from .robust import (
    OUTLIER_Z,
    avg_weights,
    joint_z,
    noise,
    robust_point_mean,
    robust_weights,
    scalar_information,
    weighted_median,
)
from .spline import smooth_short
from .strength import GCV_FRAMES, local_gcv

__all__ = ["LocalData", "LocalMethod", "window_means", "WINDOW", "smooth_local"]

WINDOW_SIGMAS = 3.0  # the window method's Gaussian is cut at ±3 standard deviations
AVG_IRLS = 8  # robust rounds of each window average
WINDOW_ENTRIES = 1 << 19  # (centre, frame) pairs in one block of window averages (a few dozen float64 work values each)
GCV_GRID = 10  # strengths tried, geometric from one frame spacing to min(duration / 2, 60 spacings)


@dataclass(frozen=True)
class LocalData:
    """The data of the window / SQUAD methods: unwrapped quaternions ``q`` ``(N, 4)``, positions ``p`` ``(N, 3)``,
    times ``t`` ``(N,)`` (s), scalar information ``wr``, ``wp`` ``(N,)``, the loss (``cauchy``, ``huber`` or ``l2``),
    the duration and the median spacing of the frames with data (s)."""

    q: np.ndarray
    p: np.ndarray
    t: np.ndarray
    wr: np.ndarray
    wp: np.ndarray
    loss: str
    duration: float
    dtbar: float


# curve(data, at, tau_rot, tau_pos, robust) -> (quats (G, 4), positions (G, 3)) at the times `at`
Curve = Callable[[LocalData, np.ndarray, float, float, bool], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class LocalMethod:
    """A local method: its ``curve`` and, for GCV, the trace of its smoother ``trace(tau, frames, times, dtbar,
    share)`` (strength ``tau`` s, the number of frames that count, their times ``(N,)``, the median spacing s, the
    share of all frames they are), and the smallest strength it supports on frames at ``times``
    (``min_strength(times)``, s; 0: any)."""

    curve: Curve
    trace: Callable[[float, float, np.ndarray, float, float], float]
    min_strength: Callable[[np.ndarray], float] = lambda times: 0.0


def windows(t: np.ndarray, centres: np.ndarray, half: float) -> tuple[np.ndarray, np.ndarray]:
    """Index ``(G, M)`` of the frames within ``±half`` of each centre, and the mask of real entries."""
    lo = np.searchsorted(t, centres - half, side="left")
    hi = np.searchsorted(t, centres + half, side="right")
    width = int(max(1, (hi - lo).max(initial=1)))
    idx = lo[:, None] + np.arange(width)[None, :]
    mask = idx < hi[:, None]
    return np.minimum(idx, len(t) - 1), mask


def window_means(data: LocalData, centres: np.ndarray, tau: float, kernel: str,
                 robust: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Robust kernel-weighted averages around ``centres`` ``(G,)``: quats ``(G, 4)``, positions ``(G, 3)`` and the
    kernel's mean time ``(G,)``. ``kernel``: ``"gauss"`` (standard deviation ``tau``, cut at ±3τ, with the
    local-linear correction) or ``"tri"`` (a triangle of half-width ``tau``).

    The windows are padded to the widest, so the centres are taken in blocks of at most ``WINDOW_ENTRIES``
    (centre, frame) pairs (at least one centre a block): memory stays bounded whatever the strength."""
    half = WINDOW_SIGMAS * tau if kernel == "gauss" else tau
    t = data.t
    width = np.searchsorted(t, centres + half, side="right") - np.searchsorted(t, centres - half, side="left")
    per = int(max(1, width.max(initial=1)))
    block = max(1, WINDOW_ENTRIES // per)
    if len(centres) <= block:
        return _window_means(data, centres, tau, half, kernel, robust)
    parts = [_window_means(data, centres[i : i + block], tau, half, kernel, robust)
             for i in range(0, len(centres), block)]
    return (np.concatenate([a for a, _, _ in parts]), np.concatenate([b for _, b, _ in parts]),
            np.concatenate([c for _, _, c in parts]))


def _window_means(data: LocalData, centres: np.ndarray, tau: float, half: float, kernel: str,
                  robust: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from ..average import average_rotations

    q, p, t = data.q, data.p, data.t
    loss = data.loss if robust else "l2"
    idx, mask = windows(t, centres, half)
    u = (t[idx] - centres[:, None]) / tau
    k = np.exp(-0.5 * u * u) if kernel == "gauss" else np.maximum(0.0, 1.0 - np.abs(u))
    k = np.where(mask, k, 0.0)
    kr, kp = k * data.wr[idx], k * data.wp[idx]
    empty_r, empty_p = ~(kr.sum(axis=1) > 0), ~(kp.sum(axis=1) > 0)
    if empty_r.any() or empty_p.any():
        # a window without data for a channel (a long gap, or frames of weight 0 only): that channel takes the frame
        # nearest to the window's centre among the frames with data for it, in a column of its own (weight 0 in the
        # other windows and for the other channel), so the other channel keeps its own average
        cols = [idx]
        for empty, w in ((empty_r, data.wr), (empty_p, data.wp)):
            have = np.flatnonzero(w > 0)
            if not have.size:  # no frame carries this channel: the nearest frame of all
                have = np.arange(len(t))
            col = np.zeros(len(centres), dtype=idx.dtype)
            col[empty] = have[nearest(t[have], centres[empty])]
            cols.append(col[:, None])
        idx = np.concatenate(cols, axis=1)
        kr = np.concatenate([kr, empty_r[:, None].astype(np.float64), np.zeros((len(centres), 1))], axis=1)
        kp = np.concatenate([kp, np.zeros((len(centres), 1)), empty_p[:, None].astype(np.float64)], axis=1)
    qw = q[idx]
    quats = average_rotations(qw, kr, method="markley", axis=1)
    rw = np.ones_like(kr)
    if loss != "l2":
        # robust IRLS around the weighted (Markley) mean: weights k ψ(θ)/θ with θ the angle to the mean and
        # the scale s the weighted median angle (Cauchy: 1/(1 + (θ/s)²); Huber: min(1, s/θ))
        for _ in range(AVG_IRLS):
            th = Q.angle_between(qw, quats[:, None, :])
            s = np.maximum(weighted_median(th, kr), 1e-9)[:, None]
            rw = avg_weights(th / s, loss)
            quats = average_rotations(qw, kr * rw, method="markley", axis=1)
    pos, pw = robust_point_mean(p[idx], kp, loss)
    tmean = (kr * t[idx]).sum(axis=1) / kr.sum(axis=1)
    if kernel == "gauss":
        # local-linear: move each window's mean along the window's own rate to the window's centre time, so that
        # a turning or moving camera is not averaged into a lag (nor pulled inwards at the ends of the path)
        dq = Q.to_rotvec(Q.multiply(qw, Q.conjugate(quats)[:, None, :]))
        quats = Q.multiply(Q.from_rotvec(_linear_shift(dq, t[idx], kr * rw, centres)), quats)
        pos = pos + _linear_shift(p[idx] - pos[:, None, :], t[idx], kp * pw, centres)
    return quats, pos, tmean


def _linear_shift(d: np.ndarray, tj: np.ndarray, w: np.ndarray, c: np.ndarray) -> np.ndarray:
    """``a + b (c − t̄)`` of the weighted least-squares line ``d ≈ a + b (t − t̄)`` in each window ``(G, M, 3)``."""
    sw = np.maximum(w.sum(axis=1), 1e-300)
    tbar = (w * tj).sum(axis=1) / sw
    dt = tj - tbar[:, None]
    a = np.einsum("gm,gmk->gk", w, d) / sw[:, None]
    sxx = (w * dt * dt).sum(axis=1)
    safe = sxx > 1e-12 * np.maximum((w * (tj - c[:, None]) ** 2).sum(axis=1), 1e-300)
    b = np.einsum("gm,gmk->gk", w * dt, d) / np.where(safe, sxx, 1.0)[:, None]
    b[~safe] = 0.0
    return a + b * (c - tbar)[:, None]


def _window_curve(data: LocalData, at: np.ndarray, tau_r: float, tau_p: float,
                  robust: bool) -> tuple[np.ndarray, np.ndarray]:
    qa, pa, _ = window_means(data, at, tau_r, "gauss", robust)
    if tau_p != tau_r:  # one pass gives both channels when the strengths agree
        _, pa, _ = window_means(data, at, tau_p, "gauss", robust)
    return qa, pa


def _window_trace(tau: float, frames: float, times: np.ndarray, dtbar: float, share: float = 1.0) -> float:
    # each frame's self-weight in its own Gaussian average, 1 / (√(2π) τ / Δt), three axes per frame (whatever share
    # of the frames is scored)
    own = 1.0 / (math.sqrt(2 * math.pi) * tau / dtbar)
    return 3.0 * own * frames


WINDOW = LocalMethod(_window_curve, _window_trace)


def smooth_local(traj: Trajectory, method: LocalMethod, taus: tuple[float, float] | None, base_w: np.ndarray,
                 loss: str, out_times: np.ndarray | None) -> MethodOutput:
    """The window or SQUAD method (``method``) on ``traj`` at strengths ``taus`` (or chosen by GCV over a grid when
    ``None``), resampled at ``out_times`` when given."""
    t = traj.timestamps
    n = len(t)
    wr, wp, unit = scalar_information(traj, base_w)  # validates a covariance
    if n < 3:
        return smooth_short(traj, taus, base_w, out_times)
    valid = base_w > 0
    tv = t[valid]
    data = LocalData(Q.unwrap(traj.quats.astype(np.float64)), np.ascontiguousarray(traj.positions, dtype=np.float64),
                     t, wr, wp, loss, float(t[-1] - t[0]),
                     float(np.median(np.diff(tv))) if len(tv) > 1 else float(t[-1] - t[0]) / (n - 1))
    q, p = data.q, data.p
    if taus is None:
        # GCV over a grid, scored at (at most) GCV_FRAMES frames spread evenly over the whole trajectory (so the
        # choice rests on all of it, not on its start); each grid point is fitted once, without robust weights, and
        # scored for rotation and position
        sl = np.unique(np.linspace(0, n - 1, min(n, GCV_FRAMES)).round().astype(np.int64))
        share = len(sl) / n  # the scored frames' share of all (a SQUAD key's parameters are shared by all its frames)
        dtbar = data.dtbar
        # the grid starts at the median spacing, or at the method's smallest strength when that is larger (SQUAD on
        # bursts of frames far apart: keys every median spacing would number millions)
        lo_tau = max(1.0 * dtbar, method.min_strength(t))
        grid = np.geomspace(lo_tau, max(min(max(data.duration / 2, 2 * dtbar), 60 * dtbar), lo_tau), GCV_GRID)
        scores = np.empty((2, len(grid)))
        for i, g in enumerate(grid):
            qa, pa = method.curve(data, t[sl], float(g), float(g), False)
            def trace(frames: float, tau: float = float(g)) -> float:
                return method.trace(tau, frames, t[sl], dtbar, share)

            for kind in range(2):
                scores[kind, i] = local_gcv(kind, qa, pa, q[sl], p[sl], wr[sl], wp[sl], valid[sl], trace)
        taus = (float(grid[int(np.argmin(scores[0]))]), float(grid[int(np.argmin(scores[1]))]))
    at = t if out_times is None else out_times
    X, x = method.curve(data, at, taus[0], taus[1], True)
    X = Q.unwrap(X.astype(np.float64))
    Xf, xf = (X, x) if out_times is None else method.curve(data, t, taus[0], taus[1], True)
    z, sig_r, sig_p = joint_z(Xf, xf, q, p, wr, wp, valid)
    u = robust_weights(z, "tukey")
    u[~valid] = 0.0
    if out_times is None:
        out = traj.replace(world_from_cam=Pose(X, x), covariance=None)
    else:
        out = Trajectory(out_times, Pose(X, x))
    return MethodOutput(out, taus[0], taus[1], np.flatnonzero((z > OUTLIER_Z) & valid), u,
                        noise(sig_r, sig_p, wr, wp, valid, unit if traj.covariance is not None else None))
