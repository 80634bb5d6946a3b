"""Smoothing camera trajectories: robust, self-tuning and uncertainty-aware.

:func:`smooth` turns jittery per-frame ``world_from_cam`` poses into a smooth camera path, keeping the input
timestamps (or resampling at ``fps``). Three methods:

``"spline"`` (default)
    A robust penalised fit on SO(3) × R³. The unknowns are the smoothed poses ``X_k`` at the frame times
    ``t_k`` (jittered timestamps are used as they are). Rotation and position each minimise

    ``E = Σ_i ρ(z_i) + λ_j Σ_k |α_{k+1} − α_k|² / h̃_k + λ_v Σ_k |ω_k|² h_k``,

    with the data residual ``d_i = log(R_i ⊗ X_i*)`` (rotation vector, world frame, the convention of
    :class:`~posekit.trajectory.Trajectory`'s covariance) weighted by the frame's information (``weights`` times
    the inverse mean variance per axis of its covariance block, when there is one), the discrete world-frame
    angular velocity
    ``ω_k = log(X_{k+1} ⊗ X_k*) / h_k`` and acceleration ``α_k = (ω_k − ω_{k−1}) / h̄_k`` (``h_k = t_{k+1} − t_k``,
    ``h̄_k = (h_{k−1} + h_k)/2``, ``h̃_k = (h̄_k + h̄_{k+1})/2``). So the penalty is ``λ_j ∫ |d²ω/dt²|² dt +
    λ_v ∫ |ω|² dt``: a natural quintic smoothing spline (Reinsch's construction one order up, C4 in the limit),
    written on the group. Penalising the jerk rather than the acceleration leaves the acceleration free at the
    ends of the path (a cubic spline forces it to zero there, which biases the end frames of a turning camera)
    and gives a flatter pass band. Position is the same fit in R³. It is solved by Gauss-Newton with exact
    SO(3) Jacobians (``J_l⁻¹``, ``J_r⁻¹``) inside iteratively reweighted least squares, each step a banded
    Cholesky solve (3 unknowns per frame, half-band 11) in linear time (:mod:`posekit._smooth_kernels`).

    The strength ``τ`` (seconds) is the time constant of the smoother: on evenly weighted data its transfer
    function is ``H(ω) = 1 / (1 + (ω τ / 10)² + (ω τ)⁶)``: motion slower than ``1/τ`` rad/s passes, faster
    wiggles are removed. ``λ_j = τ⁶ w̄ / Δt`` and ``λ_v = (τ/10)² w̄ / Δt`` (``w̄`` the mean frame information,
    ``Δt`` the median frame spacing). The small velocity term makes the infinitely stiff limit the weighted mean
    pose instead of a quadratic in time, so a static camera converges to the average of its poses; on moving
    paths it changes the result by ``O((ωτ/10)²)``. Strengths are capped at 50 frame spacings
    (conditioning); when a constant pose explains the data best (GCV with a BIC-like margin), the strength is
    ``inf`` and the output is the robust weighted mean (a static camera, or a static position).

``"window"``
    A robust, time-windowed average of the neighbouring poses of each frame: Gaussian weights in time of
    standard deviation ``τ`` (truncated at ``±3τ``), times the frame's weight, times robust weights
    (Cauchy IRLS, scale the weighted median angle / distance, 8 rounds) around the weighted mean: rotations by
    :func:`posekit.average.average_rotations` (Markley) per round, camera centres by the same IRLS in R³. The
    window's mean is then moved to the frame's time along the window's own rate (a weighted least-squares line
    in the tangent space at the mean, the local-linear correction), so that turns and the ends of the path are
    not averaged into a lag. Simple and local; the spline is the better smoother.

``"squad"``
    Key poses every ``τ`` seconds, each a robust average (as ``"window"``) of the frames within ``±τ`` of the
    key, at the kernel-weighted mean time of those frames, joined by SQUAD (rotation) and a natural cubic
    spline (position).

``strength=None`` chooses ``τ`` from the data, separately for rotation and position, by generalised
cross-validation (Craven & Wahba 1979): ``GCV(τ) = (RSS/m) / (1 − tr(H)/m)²``, ``m`` the number of
observations, ``H`` the smoother ("hat") matrix, its trace from the selected inverse of the banded system
(Takahashi's recurrence), at the robust weights, alternated with IRLS until the choice settles (≤ 4 passes).
Long trajectories are scored on 4 evenly spaced chunks of 1,500 frames, so the choice has a fixed cost.
For ``window`` / ``squad`` the same criterion uses the kernel's self-weight (window) or three parameters per
key (squad) as the trace, over a grid of strengths.

Robustness: each frame's joint residual ``z_i = sqrt((s_rot/σ_rot)² + (s_pos/σ_pos)²)`` (``s`` the
Mahalanobis residual norms, ``σ`` robust scales ``median(s) / 1.538``, the median of a χ with 3 degrees of
freedom; the local scale is the larger of the global one and a running median over ±12 frames; ``z`` is
further divided by the median ``z`` of the ±3 neighbouring frames over 2.5 where that is larger, so that only
frames that disagree with their neighbours count as outliers) gets the Huber weight ``min(1, 3.5 / z)`` until
IRLS settles (at most 15 iterations); then, once, Tukey's ``(1 − (z/9)²)²`` for ``z < 9`` and 0 beyond is
computed from those Huber residuals and kept while Gauss-Newton finishes (a one-step redescending estimator:
a rejected frame cannot keep itself rejected through the gap its rejection opens). Frames with ``z > 9`` are
reported as outliers. Residual scales are floored at 5 % of the median frame-to-frame motion, so that on
noise-free data the curve's own tiny bias is not taken for outliers.

Roughness (:func:`roughness`): the RMS over frames of the finite-difference angular acceleration
``|ω_k − ω_{k−1}| / h̄_k`` (rad/s²) and of the camera-centre acceleration (m/s², position units per s²).

Output covariance (``spline``): the diagonal blocks of the inverse of the final normal equations, times the
squared robust noise scale: an approximate posterior covariance of each smoothed pose, in the convention of
:mod:`posekit.trajectory` (rotation block first; rotation-position cross terms zero).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np

from . import _smooth_kernels as K
from . import quat as Q
from ._checks import as_float_array, as_weights
from .errors import PosekitError
from .pose import Pose
from .trajectory import Trajectory, TrajectoryView, as_trajectory

__all__ = ["smooth", "smooth_trajectory", "SmoothResult", "Roughness", "roughness", "METHODS", "LOSSES"]

METHODS = ("spline", "window", "squad")
LOSSES = ("tukey", "huber", "cauchy", "l2")

_ORDER = 3  # 3: jerk penalty (quintic smoothing spline, the default); 2: acceleration (cubic)
_ASSEMBLE = K.assemble_jerk if _ORDER == 3 else K.assemble
_BAND = K.P3 if _ORDER == 3 else K.P
_VEL_FACTOR = 10.0  # the velocity term's time constant is strength / _VEL_FACTOR
_CHI3_MEDIAN = 1.5382  # median of a chi distribution with 3 degrees of freedom
_HUBER_K = 3.5
_TUKEY_C = 9.0
_CAUCHY_C = 4.0
_OUTLIER_Z = 9.0
_HUBER_ITERS = 15  # cap on the Huber iterations before the Tukey weights are fixed
_LOCAL_HALF = 12
_FLOOR_STEP = 0.05  # residual scales below this share of the median frame-to-frame motion count as this
_FLOOR_ROT = 1e-6  # rad, absolute floor
_FLOOR_POS = 1e-8  # times the extent of the positions, absolute floor
_LOCAL_STRIDE = 5
_CONTRAST_HALF = 3
_Z_TYPICAL = 2.5  # about the median of a chi with 6 degrees of freedom (2.31)
_GCV_FRAMES = 6000
_GCV_CHUNKS = 4
_GCV_GRID = 9
_GCV_GOLDEN = 7
_TAU_CAP = 50.0 if _ORDER == 3 else 300.0  # strengths are capped at this many frame spacings (conditioning)
_EXACT = 1e-3  # data whose GCV noise is below this share of the median frame-to-frame motion are exact
_MIN_SPACING = 0.25  # the penalty treats closer frames as this share of the median spacing apart


class Roughness(NamedTuple):
    """RMS finite-difference accelerations: ``rotation`` in rad/s², ``position`` in (position units)/s²."""

    rotation: float
    position: float


@dataclass(frozen=True)
class SmoothResult(TrajectoryView):
    """What :func:`smooth` returns. It stands for its smoothed trajectory (a
    :class:`~posekit.trajectory.TrajectoryView`): ``result.quats``, ``result.timestamps``, ... are the
    trajectory's, and ``write_trajectory``, ``evaluate`` and ``plot`` take the result as they take a Trajectory.

    Attributes:
        trajectory: the smoothed :class:`~posekit.trajectory.Trajectory` (input timestamps, or the resampled
            ones when ``fps`` is given), quaternions sign-continuous, ``names`` and ``extras`` kept when the
            timestamps are kept, and (method ``"spline"``) a posterior covariance ``(N, 6, 6)``
            (block-diagonal: rotation, position), scaled by the estimated noise.
        strength: rotation time constant ``τ`` in seconds (chosen, or as given after the cap); ``inf`` when a
            constant orientation fitted best (a camera that does not turn).
        strength_position: position time constant in seconds (chosen separately; ``inf``: a constant position).
        outliers: ``(K,)`` int indices of the input frames judged outliers (ascending).
        weights: ``(N_in,)`` final robust weights per input frame in ``[0, 1]`` (0 for ``weights == 0``).
        roughness_before / roughness_after: :class:`Roughness` of the input / output (see :func:`roughness`).
        method: the method used.
        noise_rotation: robust estimate of the per-axis rotation noise about the smoothed path, radians (at the
            mean information of the frames when weights or a covariance make them differ).
        noise_position: the same for position (position units).
        covariance_scale: when a covariance weighted the fit, ``(rotation, position)``: how many times the
            covariance's standard deviations the residuals about the smoothed path are (near 1 when the
            covariance is right and the motion is smooth at the chosen strength; real shake that the path keeps
            out counts as residual); ``None`` without a covariance.
        iterations: IRLS iterations run (all passes).
        converged: whether the last IRLS pass met its tolerance.
    """

    trajectory: Trajectory
    strength: float
    strength_position: float
    outliers: np.ndarray
    weights: np.ndarray
    roughness_before: Roughness
    roughness_after: Roughness
    method: str = "spline"
    noise_rotation: float = float("nan")
    noise_position: float = float("nan")
    covariance_scale: tuple[float, float] | None = None
    iterations: int = 0
    converged: bool = True

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready summary (no per-frame arrays except the outlier indices); an infinite strength (a constant
        pose fitted best) is ``None``."""
        return {
            "method": self.method,
            "frames": len(self.trajectory),
            "strength_s": self.strength if math.isfinite(self.strength) else None,
            "strength_position_s": self.strength_position if math.isfinite(self.strength_position) else None,
            "outliers": [int(i) for i in self.outliers],
            "roughness_before": {"rotation_rad_s2": self.roughness_before.rotation,
                                 "position_s2": self.roughness_before.position},
            "roughness_after": {"rotation_rad_s2": self.roughness_after.rotation,
                                "position_s2": self.roughness_after.position},
            "noise_rotation_deg": math.degrees(self.noise_rotation) if np.isfinite(self.noise_rotation) else None,
            "noise_position": self.noise_position if np.isfinite(self.noise_position) else None,
            "covariance_scale": None if self.covariance_scale is None else
            {"rotation": self.covariance_scale[0], "position": self.covariance_scale[1]},
            "iterations": self.iterations,
            "converged": self.converged,
        }


# ---------------------------------------------------------------------------------------------- roughness
def _angular_velocity(q: np.ndarray, t: np.ndarray) -> np.ndarray:
    v = np.empty((len(t) - 1, 3))
    A = np.empty((len(t) - 1, 3, 3))
    B = np.empty_like(A)
    d = np.empty((len(t), 3))
    K.rotation_terms(q, q, v, A, B, d)
    return v / np.diff(t)[:, None]


def roughness(trajectory: Trajectory) -> Roughness:
    """RMS angular acceleration (rad/s²) and camera-centre acceleration (units/s²) of ``trajectory``.

    With ``ω_k = log(q_{k+1} ⊗ q_k*) / h_k`` (world frame, sign-safe), the angular acceleration at interior
    frame ``k`` is ``(ω_k − ω_{k−1}) / h̄_k``, ``h̄_k = (h_{k−1} + h_k)/2``; likewise for positions. The RMS is
    over the ``N − 2`` interior frames (0 for fewer than 3 frames).
    """
    trajectory = as_trajectory(trajectory)
    n = len(trajectory)
    if n < 3:
        return Roughness(0.0, 0.0)
    t = trajectory.timestamps
    q = np.ascontiguousarray(trajectory.quats, dtype=np.float64)
    hb = 0.5 * (t[2:] - t[:-2])
    w = _angular_velocity(q, t)
    a_rot = np.linalg.norm(np.diff(w, axis=0), axis=1) / hb
    vel = np.diff(trajectory.positions.astype(np.float64), axis=0) / np.diff(t)[:, None]
    a_pos = np.linalg.norm(np.diff(vel, axis=0), axis=1) / hb
    return Roughness(float(np.sqrt(np.mean(a_rot**2))), float(np.sqrt(np.mean(a_pos**2))))


# ---------------------------------------------------------------------------------------------- validation
def _check_strength(strength: Any) -> tuple[float, float] | None:
    if strength is None:
        return None
    if isinstance(strength, (tuple, list)) and len(strength) == 2:
        vals = tuple(strength)
    elif isinstance(strength, (tuple, list, np.ndarray)) and np.ndim(strength) > 0:
        raise PosekitError(f"strength: expected a number of seconds or a pair (rotation, position), got {strength!r}")
    else:
        vals = (strength, strength)
    out = []
    for v in vals:
        if isinstance(v, bool):
            raise PosekitError(f"strength: expected seconds (a positive number), got {v!r}")
        try:
            f = float(v)
        except (TypeError, ValueError):
            raise PosekitError(f"strength: expected seconds (a positive number) or None, got {v!r}") from None
        if not (np.isfinite(f) and f > 0):
            raise PosekitError(f"strength: must be a positive finite number of seconds, got {v!r}")
        out.append(f)
    return out[0], out[1]


def _information(trajectory: Trajectory, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame information matrices ``(N, 3, 3)`` for rotation and position (times ``weights``): ``weights · I``,
    or with a covariance ``weights · 3 / tr(Σ_block) · I`` (after checking each block is positive definite)."""
    n = len(trajectory)
    cov = trajectory.covariance
    if cov is None:
        eye = np.broadcast_to(np.eye(3), (n, 3, 3))
        wr = weights[:, None, None] * eye
        return np.ascontiguousarray(wr), np.ascontiguousarray(wr)
    out = []
    for part, sl in (("rotation", slice(0, 3)), ("position", slice(3, 6))):
        block = cov[:, sl, sl]
        block = 0.5 * (block + np.swapaxes(block, 1, 2))
        ev = np.linalg.eigvalsh(block)
        bad = np.flatnonzero(~(ev[:, 0] > 0))
        if bad.size:
            i = int(bad[0])
            raise PosekitError(
                f"trajectory.covariance: the {part} block of frame {i} is not positive definite "
                f"(smallest eigenvalue {ev[i, 0]:.3g})"
            )
        # isotropic: the frame's information is 1 / (mean variance per axis). The shapes of the marginal blocks of
        # a PnP covariance are unreliable (rotation and position errors there are correlated at |ρ| ≈ 0.99, so a
        # marginal block is nearly singular); the per-frame magnitudes are what tells good frames from bad.
        info = 3.0 / np.trace(block, axis1=1, axis2=2)
        out.append(np.ascontiguousarray(np.eye(3) * (info * weights)[:, None, None]))
    return out[0], out[1]


# ---------------------------------------------------------------------------------------------- spline core
@dataclass
class _Channel:
    """One half of the problem (rotation on SO(3) or position in R³) with its data and information."""

    kind: str  # "rot" or "pos"
    data: np.ndarray  # (n, 4) unit quaternions or (n, 3) positions
    W0: np.ndarray  # (n, 3, 3) information without robust weights
    wbar: float  # mean scalar information over valid frames


def _terms(ch: _Channel, est: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    n = est.shape[0]
    if ch.kind == "rot":
        v = np.empty((max(n - 1, 0), 3))
        A = np.empty((max(n - 1, 0), 3, 3))
        B = np.empty_like(A)
        d = np.empty((n, 3))
        K.rotation_terms(est, ch.data, v, A, B, d)
    else:
        v = np.ascontiguousarray(np.diff(est, axis=0))
        A = np.ascontiguousarray(np.broadcast_to(np.eye(3), (max(n - 1, 0), 3, 3)))
        B = A
        d = np.ascontiguousarray(ch.data - est)
    return v, A, B, d


def _lams(tau: float, wbar: float, dtbar: float) -> tuple[float, float]:
    return tau ** (2 * _ORDER) * wbar / dtbar, (tau / _VEL_FACTOR) ** 2 * wbar / dtbar


def _gn_step(
    ch: _Channel, est: np.ndarray, W: np.ndarray, t: np.ndarray, tau: float, dtbar: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """One Gauss-Newton step: returns ``(eps (3n,), L band, d (n, 3), cost)``.

    ``tau = inf`` fits one constant pose (the weighted mean): ``L`` is then the Cholesky factor of ``Σ Wᵢ``
    repeated on every frame's diagonal block (so the selected inverse gives ``(Σ Wᵢ)⁻¹`` everywhere).
    """
    n = est.shape[0]
    if math.isinf(tau):
        return _mean_step(ch, est, W)
    v, A, B, d = _terms(ch, est)
    lam_a, lam_v = _lams(tau, ch.wbar, dtbar)
    band = np.zeros((3 * n, _BAND + 1))
    rhs = np.zeros(3 * n)
    cost = _ASSEMBLE(v, A, B, d, W, t, lam_a, lam_v, band, rhs)
    bad = K.cholesky_band(band, _BAND)
    if bad >= 0:
        k = bad // 3
        lo, hi = max(k - 3, 0), min(k + 4, n)
        h = float(np.diff(t[lo:hi]).min()) if hi - lo > 1 else float("nan")
        raise PosekitError(
            f"smooth: the normal equations are singular near frame {k} (t = {float(t[k]):.9g} s): too little data "
            f"there, or timestamps too close together for the strength (closest spacing {h:.3g} s)"
        )
    K.solve_band(band, _BAND, rhs)
    return rhs, band, d, cost


def _mean_step(ch: _Channel, est: np.ndarray, W: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    n = est.shape[0]
    ref = np.ascontiguousarray(np.broadcast_to(est[n // 2], est.shape))
    if ch.kind == "rot":
        d = np.empty((n, 3))
        K.data_residuals(ref, ch.data, d)
        # from est to the common reference, then the mean correction
        to_ref = np.empty((n, 3))
        K.data_residuals(ref, est, to_ref)
    else:
        d = np.ascontiguousarray(ch.data - ref)
        to_ref = ref - est
    S = W.sum(axis=0)
    try:
        Lc = np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        raise PosekitError("smooth: no frame with non-zero weight to average") from None
    mean = np.linalg.solve(S, np.einsum("nij,nj->i", W, d))
    if ch.kind == "rot":
        # est -> ref is a left step by to_ref; then apply mean: composing small steps, exact via quaternions
        tgt = np.empty((1, 4))
        K.apply_step(np.ascontiguousarray(ref[:1]), np.ascontiguousarray(mean[None]), 1.0, tgt)
        eps = np.empty((n, 3))
        K.data_residuals(est, np.ascontiguousarray(np.broadcast_to(tgt, est.shape)), eps)
    else:
        eps = to_ref + mean
    band = np.zeros((3 * n, _BAND + 1))
    for a in range(3):
        for b in range(a + 1):
            band[a::3, a - b] = Lc[a, b]
    cost = float(np.einsum("ni,nij,nj->", d, W, d))
    return np.ascontiguousarray(eps.reshape(-1)), band, d, cost


def _update(ch: _Channel, est: np.ndarray, eps: np.ndarray) -> np.ndarray:
    e = eps.reshape(-1, 3)
    if ch.kind == "rot":
        out = np.empty_like(est)
        K.apply_step(est, np.ascontiguousarray(e), 1.0, out)
        return out
    return est + e


def _fit_terms(ch: _Channel, est: np.ndarray, W: np.ndarray, t: np.ndarray, tau: float, dtbar: float):
    """Weighted residual sum of squares and trace of the smoother matrix of one GN step at strength ``tau``."""
    eps, L, d, _ = _gn_step(ch, est, W, t, tau, dtbar)
    if math.isinf(tau):
        # d is relative to the common reference; the fit is the reference moved by the weighted mean of d
        mean = np.linalg.solve(W.sum(axis=0), np.einsum("nij,nj->i", W, d))
        e = d - mean
        return float(np.einsum("ni,nij,nj->", e, W, e)), 3.0
    Z = np.zeros_like(L)
    K.selinv_band(L, _BAND, Z)
    return K.fit_terms(d, eps, W, Z)


def _chunks(n: int) -> list[slice]:
    """Frames that GCV looks at: all of them up to ``_GCV_FRAMES``, else evenly spaced contiguous chunks."""
    if n <= _GCV_FRAMES:
        return [slice(0, n)]
    size = _GCV_FRAMES // _GCV_CHUNKS
    starts = np.linspace(0, n - size, _GCV_CHUNKS).astype(int)
    return [slice(int(a), int(a) + size) for a in starts]


def _select_tau(parts: list[tuple[_Channel, np.ndarray, np.ndarray, np.ndarray]], dtbar: float, lo: float,
                hi: float, exact: float = 0.0) -> float:
    """Minimise GCV over log τ in [lo, hi]: a coarse grid, then golden-section refinement.

    ``parts`` are ``(channel, estimate, robust-weighted information, times)`` of one or more separate stretches of
    the trajectory (long trajectories are scored on a few evenly spaced chunks): their residual sums and traces
    add up into one GCV score. GCV has no minimum worth the name on exact data; when the noise it implies,
    ``sqrt(RSS / (m − tr H))``, is below ``exact`` (a thousandth of the typical motion between frames), the data
    are taken as exact and the weakest strength ``lo`` is returned.
    """
    m = 3.0 * float(sum(int((p[2][:, 0, 0] + p[2][:, 1, 1] + p[2][:, 2, 2] > 0).sum()) for p in parts))
    m = max(m, 4.0)

    terms: dict[float, tuple[float, float]] = {}

    def score(tau: float) -> float:
        rss = tr = 0.0
        for sub, e, Ws, ts in parts:
            a, b = _fit_terms(sub, e, Ws, ts, tau, dtbar)
            rss += a
            tr += b
        terms[tau] = (rss, tr)
        return (rss / m) / max(1.0 - tr / m, 1e-9) ** 2

    grid = np.exp(np.linspace(math.log(lo), math.log(hi), _GCV_GRID))
    scores = np.array([score(float(g)) for g in grid])
    j = int(np.argmin(scores))
    a = math.log(grid[max(j - 1, 0)])
    b = math.log(grid[min(j + 1, len(grid) - 1)])
    gr = (math.sqrt(5) - 1) / 2
    c, dd = b - gr * (b - a), a + gr * (b - a)
    fc, fd = score(math.exp(c)), score(math.exp(dd))
    for _ in range(_GCV_GOLDEN):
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
    if score(math.inf) <= best[0] * (1.0 + 3.0 * math.log(m) / m):
        return math.inf  # a constant pose explains the data best (a static camera)
    rss, tr = terms[math.exp(best[1])]
    if math.sqrt(rss / max(m - tr, 1.0)) < exact:
        return lo  # exact data: interpolate
    return math.exp(best[1])


def _mahalanobis(d: np.ndarray, W0: np.ndarray) -> np.ndarray:
    return np.sqrt(np.maximum(np.einsum("ni,nij,nj->n", d, W0, d), 0.0))


def _scale(s: np.ndarray, valid: np.ndarray, floor: float) -> tuple[float, np.ndarray]:
    """Global robust scale ``median(s) / 1.538`` and the local one (running median over ±12 valid frames)."""
    sv = np.ascontiguousarray(s[valid])
    glob = max(float(np.median(sv)) / _CHI3_MEDIAN, floor)
    loc = np.empty_like(sv)
    K.running_median(sv, _LOCAL_HALF, _LOCAL_STRIDE, loc)
    full = np.full(s.shape, glob)
    full[valid] = np.maximum(loc / _CHI3_MEDIAN, glob)
    return glob, full


def _contrast(z: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Scale joint residuals down where their close neighbours (±3 valid frames) are large too.

    An outlier is a frame that disagrees with its neighbours; a run of large residuals (the bias of a strong
    fit where the path turns, or at its ends) is the curve's doing, and rejecting it would feed on itself.
    """
    out = np.zeros_like(z)
    zv = np.ascontiguousarray(z[valid])
    nb = np.empty_like(zv)
    K.running_median(zv, _CONTRAST_HALF, 1, nb)
    out[valid] = zv * np.minimum(1.0, _Z_TYPICAL / np.maximum(nb, 1e-300))
    return out


def _robust_weights(z: np.ndarray, loss: str) -> np.ndarray:
    if loss == "l2":
        return np.ones_like(z)
    if loss == "huber":
        return np.minimum(1.0, _HUBER_K / np.maximum(z, 1e-300))
    if loss == "cauchy":
        return 1.0 / (1.0 + (z / _CAUCHY_C) ** 2)
    u = 1.0 - (z / _TUKEY_C) ** 2
    return np.where(u > 0, u * u, 0.0)


@dataclass
class _State:
    X: np.ndarray
    x: np.ndarray
    u: np.ndarray
    z: np.ndarray
    sig_r: float
    sig_p: float
    iterations: int = 0
    converged: bool = False


def _irls(
    rot: _Channel,
    pos: _Channel,
    t: np.ndarray,
    valid: np.ndarray,
    taus: tuple[float, float],
    dtbar: float,
    st: _State,
    loss: str,
    max_iter: int,
    tol: float,
    floors: tuple[float, float],
    pos_scale: float,
) -> _State:
    """IRLS at fixed strengths. ``tukey``: Huber IRLS to convergence (a convex problem), then Tukey weights
    computed once from the Huber residuals and kept while Gauss-Newton finishes (a one-step redescending
    estimator: a rejected frame cannot keep itself rejected through the gap its rejection opens)."""
    X, x = st.X, st.x
    u = valid.astype(np.float64)  # every pass starts unweighted: no rejection carried over from another strength
    phase = "huber" if loss in ("tukey", "huber") else loss
    converged = False
    z_used = np.zeros(len(t))
    sig_r = sig_p = 1.0
    it = 0
    huber_it = 0
    for it in range(max_iter):  # noqa: B007 - `it` counts the iterations reported
        Wr = np.ascontiguousarray(u[:, None, None] * rot.W0)
        Wp = np.ascontiguousarray(u[:, None, None] * pos.W0)
        eps_r, _, _, _ = _gn_step(rot, X, Wr, t, taus[0], dtbar)
        X = _update(rot, X, eps_r)
        eps_p, _, _, _ = _gn_step(pos, x, Wp, t, taus[1], dtbar)
        x = _update(pos, x, eps_p)
        step = max(float(np.abs(eps_r).max(initial=0.0)), float(np.abs(eps_p).max(initial=0.0)) / pos_scale)
        if phase == "fixed":
            if step < tol:
                converged = True
                break
            continue
        d_r = np.empty((len(t), 3))
        K.data_residuals(X, rot.data, d_r)
        s_r = _mahalanobis(d_r, rot.W0)
        s_p = _mahalanobis(pos.data - x, pos.W0)
        sig_r, loc_r = _scale(s_r, valid, floors[0])
        sig_p, loc_p = _scale(s_p, valid, floors[1])
        z = _contrast(np.sqrt((s_r / loc_r) ** 2 + (s_p / loc_p) ** 2), valid)
        z_used = z
        u_new = _robust_weights(z, phase)
        u_new[~valid] = 0.0
        du = float(np.abs(u_new - u).max(initial=0.0))
        u = u_new
        if phase == "huber":
            huber_it += 1
        settled = step < tol * 1e3 and du < 1e-3
        if loss == "tukey" and phase == "huber" and (settled or huber_it >= _HUBER_ITERS):
            u = _robust_weights(z, "tukey")
            u[~valid] = 0.0
            phase = "fixed"
            continue
        if step < tol and du < 1e-3:
            converged = True
            break
    return _State(X, x, u, z_used, sig_r, sig_p, st.iterations + it + 1, converged)


def _spline(
    traj: Trajectory,
    strength: tuple[float, float] | None,
    base_w: np.ndarray,
    loss: str,
    tol: float,
    max_iter: int,
) -> tuple[_State, tuple[float, float], np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """Run the robust spline on ``traj`` (frames with ``base_w > 0`` carry data); also returns the per-frame
    scalar information ``(N,)`` of rotation and position."""
    t_in = traj.timestamps
    n = len(t_in)
    q = np.ascontiguousarray(_unwrap(traj.quats))
    p = np.ascontiguousarray(traj.positions.astype(np.float64))
    Wr0, Wp0 = _information(traj, base_w)
    valid = base_w > 0
    wr_bar = float(np.mean(np.trace(Wr0[valid], axis1=1, axis2=2))) / 3
    wp_bar = float(np.mean(np.trace(Wp0[valid], axis1=1, axis2=2))) / 3
    rot = _Channel("rot", q, Wr0, wr_bar)
    pos = _Channel("pos", p, Wp0, wp_bar)
    tv = t_in[valid]
    # typical spacing of the frames that carry data: the median, so that a gap in the recording does not count
    dtbar = float(np.median(np.diff(tv))) if len(tv) > 1 else float(t_in[-1] - t_in[0]) / (n - 1)
    # the penalty's time axis: spacings below a quarter of the typical one count as that (near-duplicate
    # timestamps would otherwise make the difference quotients, and the normal equations, blow up)
    t = np.concatenate([[0.0], np.cumsum(np.maximum(np.diff(t_in), _MIN_SPACING * dtbar))]) + t_in[0]
    extent = float(np.ptp(p[valid], axis=0).max()) if valid.any() else 0.0
    pos_scale = max(extent, 1e-9)
    # scale floors: a small share of the typical motion between frames (noise-free data must not make the
    # curve's own small bias look like outliers), and never below a tiny absolute level
    step_r = np.empty((n, 3))
    K.data_residuals(np.ascontiguousarray(q[np.r_[0, 0 : n - 1]]), q, step_r)
    med_r = float(np.median(np.linalg.norm(step_r[1:], axis=1)))
    med_p = float(np.median(np.linalg.norm(np.diff(p, axis=0), axis=1)))
    floors = (
        max(_FLOOR_STEP * med_r, _FLOOR_ROT) * math.sqrt(wr_bar),
        max(_FLOOR_STEP * med_p, _FLOOR_POS * max(extent, 1e-3)) * math.sqrt(wp_bar),
    )
    # start from the data; frames without data start from their nearest frame with data
    near = np.flatnonzero(valid)[_nearest(tv, t)]
    X0, x0 = np.ascontiguousarray(q[near]), np.ascontiguousarray(p[near])
    st = _State(X0, x0, valid.astype(float), np.zeros(n), 1.0, 1.0)
    if strength is not None:
        taus = (min(strength[0], _TAU_CAP * dtbar), min(strength[1], _TAU_CAP * dtbar))
        st = _irls(rot, pos, t, valid, taus, dtbar, st, loss, max_iter, tol, floors, pos_scale)
    else:
        duration = float(t[-1] - t[0])
        lo, hi = 0.3 * dtbar, min(max(10.0 * duration, 2 * dtbar), _TAU_CAP * dtbar)
        taus = (1.5 * dtbar, 1.5 * dtbar)
        whole = n <= _GCV_FRAMES
        chunks = [slice(0, n)] if whole else _chunks(n)
        subs = [
            (_Channel("rot", q[sl], Wr0[sl], wr_bar), _Channel("pos", p[sl], Wp0[sl], wp_bar), t[sl], valid[sl],
             _State(X0[sl], x0[sl], valid[sl].astype(float), np.zeros(sl.stop - sl.start), 1.0, 1.0))
            for sl in chunks
        ]
        done = False
        iters = 0
        for _outer in range(4):
            passes = [
                _irls(r_, p_, t_, v_, taus, dtbar, s_, loss, min(max_iter, 12), tol, floors, pos_scale)
                for r_, p_, t_, v_, s_ in subs
            ]
            iters += sum(ps.iterations - s_[4].iterations for ps, s_ in zip(passes, subs, strict=True))
            subs = [(r_, p_, t_, v_, ps) for (r_, p_, t_, v_, _), ps in zip(subs, passes, strict=True)]
            new = []
            for k in range(2):
                parts = []
                for r_, p_, t_, _v, s_ in subs:
                    ch = (r_, p_)[k]
                    W = np.ascontiguousarray(s_.u[:, None, None] * ch.W0)
                    parts.append((ch, (s_.X, s_.x)[k], W, t_))
                new.append(_select_tau(parts, dtbar, lo, hi, _EXACT * floors[k] / _FLOOR_STEP))
            done = all(a == b or abs(math.log(a / b)) < 0.05 for a, b in zip(new, taus, strict=True))
            taus = (new[0], new[1])
            if done:
                break
        last = subs[0][4]
        if whole and done and last.converged:
            st = _State(last.X, last.x, last.u, last.z, last.sig_r, last.sig_p, iters, True)
        else:
            st = _State(last.X, last.x, last.u, last.z, 1.0, 1.0, iters) if whole else replace(st, iterations=iters)
            st = _irls(rot, pos, t, valid, taus, dtbar, st, loss, max_iter, tol, floors, pos_scale)
    # posterior covariance blocks at the final weights
    covs = []
    for ch, est, tau, sig in ((rot, st.X, taus[0], st.sig_r), (pos, st.x, taus[1], st.sig_p)):
        W = np.ascontiguousarray(st.u[:, None, None] * ch.W0)
        _, L, _, _ = _gn_step(ch, est, W, t, tau, dtbar)
        Z = np.zeros_like(L)
        K.selinv_band(L, _BAND, Z)
        blocks = np.empty((n, 3, 3))
        K.diag_blocks(Z, blocks)
        covs.append(blocks * sig**2)
    return st, taus, covs[0], covs[1], (Wr0[:, 0, 0], Wp0[:, 0, 0])


# ---------------------------------------------------------------------------------------------- public API
def smooth(
    trajectory: Trajectory,
    method: str = "spline",
    strength: float | tuple[float, float] | None = None,
    weights: Any = None,
    *,
    loss: str = "tukey",
    fps: float | None = None,
    tol: float = 1e-7,
    max_iter: int = 50,
) -> SmoothResult:
    """Smooth a jittery trajectory into a camera path.

    Args:
        trajectory: the noisy :class:`~posekit.trajectory.Trajectory` (``N >= 1`` frames, ``world_from_cam``);
            quaternion signs may be arbitrary (the sequence is unwrapped first). A per-frame ``covariance``
            (see :mod:`posekit.trajectory`) weights each frame by ``3 / tr(Σ)`` of its rotation block and of its
            position block (the inverse mean variance per axis): frames with larger uncertainty pull less. The
            blocks' shapes and the rotation-position cross terms are not used (PnP covariances couple the two
            so strongly that a marginal block's shape misleads).
        method: ``"spline"`` (default), ``"window"`` or ``"squad"`` (see the module docstring).
        strength: time constant ``τ`` in seconds (a number, or a pair ``(rotation, position)``), or ``None`` to
            choose it from the data by generalised cross-validation. Larger is smoother. Values above 50 median
            frame spacings are capped there (the banded system's conditioning); ``SmoothResult.strength`` reports
            the value used.
        weights: optional ``(N,)`` non-negative per-frame weights multiplying the information (0 ignores a
            frame, whose pose is then filled in by the curve). Only their ratios matter.
        loss: robust loss for the spline: ``"tukey"`` (default; three Huber iterations first), ``"huber"``,
            ``"cauchy"`` or ``"l2"`` (no down-weighting).
        fps: if given, the output is resampled at ``t_0 + k / fps`` over the input's time span (C2 curves through
            the smoothed frames: :class:`posekit.interp.RotationSpline` and a natural cubic spline for positions).
        tol: convergence tolerance on the largest IRLS step (radians; position steps relative to the extent).
        max_iter: iteration cap of each IRLS pass.

    Returns:
        :class:`SmoothResult` with the smoothed trajectory, the strength used, outlier frames, robust weights
        and the roughness (RMS angular and positional acceleration) before and after.
    """
    trajectory = as_trajectory(trajectory)
    if not isinstance(method, str) or method not in METHODS:
        raise PosekitError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    if not isinstance(loss, str) or loss not in LOSSES:
        raise PosekitError(f"loss: expected one of {', '.join(LOSSES)}, got {loss!r}")
    taus = _check_strength(strength)
    n = len(trajectory)
    if n == 0:
        raise PosekitError("trajectory: has no frames")
    base_w = np.ones(n) if weights is None else np.array(as_weights(weights, (n,), "weights"), dtype=np.float64)
    if not (base_w > 0).any():
        raise PosekitError("weights: all weights are zero; at least one frame must count")
    if not (isinstance(max_iter, (int, np.integer)) and max_iter >= 1):
        raise PosekitError(f"max_iter: expected a positive integer, got {max_iter!r}")
    tol_f = float(as_float_array(tol, "tol"))
    if not (np.isfinite(tol_f) and tol_f > 0):
        raise PosekitError(f"tol: expected a positive number, got {tol!r}")
    out_times = None
    if fps is not None:
        fps_f = float(as_float_array(fps, "fps"))
        if not (np.isfinite(fps_f) and fps_f > 0):
            raise PosekitError(f"fps: expected a positive number of frames per second, got {fps!r}")
        t = trajectory.timestamps
        count = int(math.floor((t[-1] - t[0]) * fps_f + 1e-9)) + 1
        if count > 10_000_000:
            raise PosekitError(f"fps: {fps!r} would give {count} output frames (more than 10 million)")
        out_times = t[0] + np.arange(count) / fps_f
    before = roughness(trajectory)
    if method == "spline":
        res = _smooth_spline(trajectory, taus, base_w, loss, tol_f, int(max_iter), out_times)
    else:
        res = _smooth_windowed(trajectory, method, taus, base_w, loss, out_times)
    traj_out, tau_r, tau_p, outliers, u, extra = res
    return SmoothResult(
        trajectory=traj_out,
        strength=float(tau_r),
        strength_position=float(tau_p),
        outliers=np.asarray(outliers, dtype=np.int64),
        weights=np.asarray(u, dtype=np.float64),
        roughness_before=before,
        roughness_after=roughness(traj_out),
        method=method,
        noise_rotation=float(extra.get("noise_rotation", float("nan"))),
        noise_position=float(extra.get("noise_position", float("nan"))),
        covariance_scale=extra.get("covariance_scale"),
        iterations=int(extra.get("iterations", 0)),
        converged=bool(extra.get("converged", True)),
    )


def smooth_trajectory(
    trajectory: Trajectory,
    method: str = "spline",
    strength: float | tuple[float, float] | None = None,
    weights: Any = None,
    **kwargs: Any,
) -> Trajectory:
    """``smooth(...).trajectory``: the smoothed :class:`~posekit.trajectory.Trajectory` only."""
    return smooth(trajectory, method, strength, weights, **kwargs).trajectory


def _smooth_spline(
    traj: Trajectory,
    taus: tuple[float, float] | None,
    base_w: np.ndarray,
    loss: str,
    tol: float,
    max_iter: int,
    out_times: np.ndarray | None,
) -> tuple[Trajectory, float, float, np.ndarray, np.ndarray, dict[str, Any]]:
    n = len(traj)
    q_in = np.ascontiguousarray(_unwrap(traj.quats))
    if n < 3:
        # too short to smooth: nothing to fit a curve's acceleration to
        out = traj.replace(world_from_cam=Pose(q_in, traj.positions))
        if out_times is not None:
            out = _resample_short(out, out_times)
        return out, taus[0] if taus else 0.0, taus[1] if taus else 0.0, np.zeros(0, np.int64), base_w > 0, {}
    work = traj.replace(world_from_cam=Pose(q_in, traj.positions))
    st, taus_used, cov_r, cov_p, info = _spline(work, taus, base_w, loss, tol, max_iter)
    cov = np.zeros((n, 6, 6))
    cov[:, :3, :3] = cov_r
    cov[:, 3:, 3:] = cov_p
    X = _unwrap(st.X)
    out = traj.replace(world_from_cam=Pose(X, st.x), covariance=cov)
    if out_times is not None:
        out = _resample(out, out_times)
    outliers = np.flatnonzero((st.z > _OUTLIER_Z) & (base_w > 0))
    valid = base_w > 0
    wr, wp = info
    # the noise as reported: the robust scale of the final residuals, without the floors the fit works with
    _, sig_r, sig_p = _joint_z(st.X, st.x, q_in, work.positions.astype(np.float64), wr, wp, valid)
    extra = {
        **_noise(sig_r, sig_p, wr, wp, valid, traj.covariance is not None),
        "iterations": st.iterations,
        "converged": st.converged,
    }
    return out, taus_used[0], taus_used[1], outliers, st.u, extra


def _noise(
    sig_r: float, sig_p: float, wr: np.ndarray, wp: np.ndarray, valid: np.ndarray, has_covariance: bool
) -> dict[str, Any]:
    """The robust residual scales ``sig_*`` (residuals whitened by each frame's information) in data units:
    divided by the root of the mean per-axis information ``wr`` / ``wp`` ``(N,)`` (rotation, position) of the
    data frames (``valid``), so radians and position units whatever the weights; with a covariance, ``sig_*``
    themselves are how many times the covariance's standard deviation the residuals are."""
    info = (float(np.mean(wr[valid])), float(np.mean(wp[valid])))
    out: dict[str, Any] = {
        "noise_rotation": sig_r / math.sqrt(info[0]),
        "noise_position": sig_p / math.sqrt(info[1]),
    }
    if has_covariance:
        out["covariance_scale"] = (float(sig_r), float(sig_p))
    return out


def _resample(smoothed: Trajectory, t_out: np.ndarray) -> Trajectory:
    """The smoothed frames resampled at ``t_out`` by C2 curves through them (:class:`posekit.interp.RotationSpline`,
    natural cubic :class:`posekit.interp.PositionCurve`); the covariance of the nearest frame goes along."""
    from .interp import PositionCurve, RotationSpline

    t = smoothed.timestamps
    q = RotationSpline(t, smoothed.quats, extrapolate=True)(t_out)
    p = PositionCurve(t, smoothed.positions, kind="natural", extrapolate=True)(t_out)
    cov = None if smoothed.covariance is None else smoothed.covariance[_nearest(t, t_out)]
    return Trajectory(t_out, Pose(_unwrap(q), p), covariance=cov)


def _unwrap(q: np.ndarray) -> np.ndarray:
    """:func:`posekit.quat.unwrap` in float64 (which returns an empty array for a single quaternion)."""
    q = np.asarray(q, dtype=np.float64)
    return np.ascontiguousarray(q.copy() if q.shape[0] < 2 else Q.unwrap(q))


def _nearest(t_in: np.ndarray, t: np.ndarray) -> np.ndarray:
    j = np.clip(np.searchsorted(t_in, t), 0, len(t_in) - 1)
    jm = np.clip(j - 1, 0, len(t_in) - 1)
    return np.where(np.abs(t_in[jm] - t) < np.abs(t_in[j] - t), jm, j)


def _resample_short(traj: Trajectory, t_out: np.ndarray) -> Trajectory:
    """Linear (SLERP) resampling for trajectories of one or two frames."""
    t = traj.timestamps
    if len(t) == 1:
        return Trajectory(t_out, Pose(np.repeat(traj.quats, len(t_out), 0), np.repeat(traj.positions, len(t_out), 0)))
    s = np.clip((t_out - t[0]) / (t[1] - t[0]), 0.0, 1.0)
    q0, q1 = traj.quats[0], traj.quats[1]
    rel = Q.multiply(Q.conjugate(q0), q1)
    qs = Q.multiply(q0, Q.power(np.broadcast_to(rel, (len(s), 4)), s))
    ps = traj.positions[0] + s[:, None] * (traj.positions[1] - traj.positions[0])
    return Trajectory(t_out, Pose(qs, ps))


# ---------------------------------------------------------------------------------------------- window, squad
_WINDOW_SIGMAS = 3.0  # the window method's Gaussian is cut at ±3 standard deviations
_AVG_LOSS = {"tukey": "cauchy", "cauchy": "cauchy", "huber": "huber"}
_AVG_IRLS = 8


def _scalar_information(traj: Trajectory, base_w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame scalar weights for rotation and position: ``weights / (mean variance per axis)``."""
    if traj.covariance is None:
        return base_w, base_w
    Wr, Wp = _information(traj, base_w)  # validates the blocks
    return np.trace(Wr, axis1=1, axis2=2) / 3, np.trace(Wp, axis1=1, axis2=2) / 3


def _weighted_median(x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted median along the last axis of ``x`` ``(G, M)`` with weights ``w`` ``(G, M)`` (zero weights drop)."""
    order = np.argsort(np.where(w > 0, x, np.inf), axis=1)
    xs = np.take_along_axis(x, order, axis=1)
    cw = np.cumsum(np.take_along_axis(w, order, axis=1), axis=1)
    k = np.argmax(cw >= 0.5 * cw[:, -1:], axis=1)
    return np.take_along_axis(xs, k[:, None], axis=1)[:, 0]


def _robust_point_mean(pts: np.ndarray, w: np.ndarray, loss: str, iters: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Weighted robust mean of ``pts`` ``(G, M, 3)`` with weights ``(G, M)``: IRLS from the weighted mean, scale
    the weighted median distance (Huber: weight ``min(1, s/d)``; Cauchy: ``1/(1 + (d/s)²)``). Returns the means
    ``(G, 3)`` and the final robust weights ``(G, M)``."""
    tot = np.maximum(w.sum(axis=1), 1e-300)
    mean = np.einsum("gm,gmk->gk", w, pts) / tot[:, None]
    rw = np.ones_like(w)
    if loss == "l2":
        return mean, rw
    for _ in range(iters):
        dist = np.linalg.norm(pts - mean[:, None], axis=2)
        scale = np.maximum(_weighted_median(dist, w), 1e-12)[:, None]
        rw = _avg_weights(dist / scale, loss)
        ww = w * rw
        mean = np.einsum("gm,gmk->gk", ww, pts) / np.maximum(ww.sum(axis=1), 1e-300)[:, None]
    return mean, rw


def _windows(t: np.ndarray, centres: np.ndarray, half: float) -> tuple[np.ndarray, np.ndarray]:
    """Index ``(G, M)`` of the frames within ``±half`` of each centre, and the mask of real entries."""
    lo = np.searchsorted(t, centres - half, side="left")
    hi = np.searchsorted(t, centres + half, side="right")
    width = int(max(1, (hi - lo).max(initial=1)))
    idx = lo[:, None] + np.arange(width)[None, :]
    mask = idx < hi[:, None]
    return np.minimum(idx, len(t) - 1), mask


def _window_means(
    q: np.ndarray, p: np.ndarray, t: np.ndarray, wr: np.ndarray, wp: np.ndarray, centres: np.ndarray, tau: float,
    loss: str, kernel: str, robust: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Robust kernel-weighted averages around ``centres``: quats ``(G, 4)``, positions ``(G, 3)`` and the kernel's
    mean time ``(G,)``."""
    from .average import average_rotations

    half = _WINDOW_SIGMAS * tau if kernel == "gauss" else tau
    idx, mask = _windows(t, centres, half)
    u = (t[idx] - centres[:, None]) / tau
    k = np.exp(-0.5 * u * u) if kernel == "gauss" else np.maximum(0.0, 1.0 - np.abs(u))
    k = np.where(mask, k, 0.0)
    kr, kp = k * wr[idx], k * wp[idx]
    ok = (kr.sum(axis=1) > 0) & (kp.sum(axis=1) > 0)
    if not ok.all():  # an empty window (a long gap): use the frame nearest to its centre
        j = _nearest(t, centres[~ok])
        idx[~ok] = j[:, None]
        kr[~ok], kp[~ok] = 0.0, 0.0
        kr[~ok, 0], kp[~ok, 0] = 1.0, 1.0
    qw = q[idx]
    quats = average_rotations(qw, kr, method="markley", axis=1)
    rw = np.ones_like(kr)
    if robust and loss != "l2":
        # robust IRLS around the weighted (Markley) mean: weights k ψ(θ)/θ with θ the angle to the mean and
        # the scale s the weighted median angle (Cauchy: 1/(1 + (θ/s)²); Huber: min(1, s/θ))
        for _ in range(_AVG_IRLS):
            th = Q.angle_between(qw, quats[:, None, :])
            s = np.maximum(_weighted_median(th, kr), 1e-9)[:, None]
            rw = _avg_weights(th / s, loss)
            quats = average_rotations(qw, kr * rw, method="markley", axis=1)
    pos, pw = _robust_point_mean(p[idx], kp, loss if robust else "l2")
    tmean = (kr * t[idx]).sum(axis=1) / kr.sum(axis=1)
    if kernel == "gauss":
        # local-linear: move each window's mean along the window's own rate to the window's centre time, so that
        # a turning or moving camera is not averaged into a lag (nor pulled inwards at the ends of the path)
        dq = Q.to_rotvec(Q.multiply(qw, Q.conjugate(quats)[:, None, :]))
        quats = Q.multiply(Q.from_rotvec(_linear_shift(dq, t[idx], kr * rw, centres)), quats)
        pos = pos + _linear_shift(p[idx] - pos[:, None, :], t[idx], kp * pw, centres)
    return quats, pos, tmean


def _avg_weights(r: np.ndarray, loss: str) -> np.ndarray:
    """Robust IRLS weights of normalised residuals ``r`` (Huber: ``min(1, 1/r)``; Cauchy: ``1/(1 + r²)``)."""
    if _AVG_LOSS[loss] == "huber":
        return np.minimum(1.0, 1.0 / np.maximum(r, 1e-300))
    return 1.0 / (1.0 + r * r)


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


def _joint_z(X: np.ndarray, x: np.ndarray, q: np.ndarray, p: np.ndarray, wr: np.ndarray, wp: np.ndarray,
             valid: np.ndarray) -> tuple[np.ndarray, float, float]:
    d = np.empty((len(q), 3))
    K.data_residuals(np.ascontiguousarray(X), np.ascontiguousarray(q), d)
    s_r = np.linalg.norm(d, axis=1) * np.sqrt(wr)
    s_p = np.linalg.norm(p - x, axis=1) * np.sqrt(wp)
    sig_r, loc_r = _scale(s_r, valid, 1e-12)
    sig_p, loc_p = _scale(s_p, valid, 1e-12)
    return _contrast(np.sqrt((s_r / loc_r) ** 2 + (s_p / loc_p) ** 2), valid), sig_r, sig_p


def _smooth_windowed(
    traj: Trajectory,
    method: str,
    taus: tuple[float, float] | None,
    base_w: np.ndarray,
    loss: str,
    out_times: np.ndarray | None,
) -> tuple[Trajectory, float, float, np.ndarray, np.ndarray, dict[str, Any]]:
    """The ``window`` and ``squad`` methods (see the module docstring)."""
    t = traj.timestamps
    n = len(t)
    q = _unwrap(traj.quats)
    p = np.ascontiguousarray(traj.positions, dtype=np.float64)
    wr, wp = _scalar_information(traj, base_w)
    valid = base_w > 0
    if n < 3:
        return _smooth_spline(traj, taus, base_w, loss, 1e-7, 50, out_times)
    tv = t[valid]
    dtbar = float(np.median(np.diff(tv))) if len(tv) > 1 else float(t[-1] - t[0]) / (n - 1)
    duration = float(t[-1] - t[0])

    def run(tau_r: float, tau_p: float, at: np.ndarray, robust: bool = True) -> tuple[np.ndarray, np.ndarray]:
        if method == "window":
            qa, _, _ = _window_means(q, p, t, wr, wp, at, tau_r, loss, "gauss", robust)
            _, pa, _ = _window_means(q, p, t, wr, wp, at, tau_p, loss, "gauss", robust)
            return qa, pa
        return _squad_curve(q, p, t, wr, wp, at, tau_r, tau_p, loss, duration, robust)

    if taus is None:
        # GCV over a grid, scored at the frames of (at most) the first _GCV_FRAMES frames
        sl = slice(0, min(n, _GCV_FRAMES))
        lo, hi = 1.0 * dtbar, min(max(duration / 2, 2 * dtbar), 60 * dtbar)
        grid = np.geomspace(lo, hi, 10)
        best = []
        for kind in range(2):
            scores = []
            for g in grid:
                qa, pa = run(float(g), float(g), t[sl], robust=False)
                scores.append(_window_gcv(kind, qa, pa, q[sl], p[sl], t[sl], wr[sl], wp[sl], valid[sl], float(g),
                                          method, dtbar))
            best.append(float(grid[int(np.argmin(scores))]))
        taus = (best[0], best[1])
    at = t if out_times is None else out_times
    X, x = run(taus[0], taus[1], at)
    X = _unwrap(X)
    if out_times is None:
        Xf, xf = X, x
    else:
        Xf, xf = run(taus[0], taus[1], t)
    z, sig_r, sig_p = _joint_z(Xf, xf, q, p, wr, wp, valid)
    u = _robust_weights(z, "tukey")
    u[~valid] = 0.0
    outliers = np.flatnonzero((z > _OUTLIER_Z) & valid)
    if out_times is None:
        out = traj.replace(world_from_cam=Pose(X, x), covariance=None)
    else:
        out = Trajectory(out_times, Pose(X, x))
    extra = _noise(sig_r, sig_p, wr, wp, valid, traj.covariance is not None)
    return out, taus[0], taus[1], outliers, u, extra


def _window_gcv(kind: int, qa: np.ndarray, pa: np.ndarray, q: np.ndarray, p: np.ndarray, t: np.ndarray,
                wr: np.ndarray, wp: np.ndarray, valid: np.ndarray, tau: float, method: str, dtbar: float) -> float:
    """GCV of a window/squad fit with the robust down-weighting of frames far off (Tukey on the joint residual)."""
    if kind == 0:
        d = np.empty((len(q), 3))
        K.data_residuals(np.ascontiguousarray(qa), np.ascontiguousarray(q), d)
        r2 = np.sum(d * d, axis=1) * wr
    else:
        r2 = np.sum((p - pa) ** 2, axis=1) * wp
    s = np.sqrt(r2)
    glob, _ = _scale(s, valid, 1e-300)
    uw = _robust_weights(s / glob, "tukey") * valid
    m = 3.0 * float((uw > 0).sum())
    # trace of the smoother: the self-weight of each frame in its own average (Gaussian window), or about three
    # parameters per key (squad keys every τ)
    if method == "window":
        own = 1.0 / (math.sqrt(2 * math.pi) * tau / dtbar)
        tr = 3.0 * own * float((uw > 0).sum())
    else:
        tr = 3.0 * (float(t[-1] - t[0]) / tau + 1.0)
    rss = float((uw * r2).sum())
    return (rss / max(m, 1.0)) / max(1.0 - tr / max(m, 1.0), 1e-9) ** 2


def _squad_curve(
    q: np.ndarray, p: np.ndarray, t: np.ndarray, wr: np.ndarray, wp: np.ndarray, at: np.ndarray,
    tau_r: float, tau_p: float, loss: str, duration: float, robust: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Key poses every τ (robust triangular-window averages at their kernel-mean times), joined by SQUAD
    (:class:`posekit.interp.Squad`) and a natural cubic spline (:class:`posekit.interp.PositionCurve`)."""
    from .interp import PositionCurve, Squad

    out_q = out_p = None
    for which, tau in ((0, tau_r), (1, tau_p)):
        count = max(2, int(math.ceil(duration / tau)) + 1)
        centres = t[0] + np.linspace(0.0, duration, count)
        qa, pa, tm = _window_means(q, p, t, wr, wp, centres, (centres[1] - centres[0]), loss, "tri", robust)
        order = np.argsort(tm)
        tm, qa, pa = tm[order], qa[order], pa[order]
        keep = np.concatenate([[True], np.diff(tm) > 1e-9 * max(duration, 1.0)])
        tm, qa, pa = tm[keep], qa[keep], pa[keep]
        if len(tm) < 2:
            tm = np.array([t[0], t[-1]])
            qa, pa = np.repeat(qa[:1], 2, 0), np.repeat(pa[:1], 2, 0)
        if which == 0:
            out_q = Squad(tm, Q.unwrap(qa), extrapolate=True)(at)
        else:
            out_p = PositionCurve(tm, pa, kind="natural", extrapolate=True)(at)
    assert out_q is not None and out_p is not None  # the loop sets both
    return out_q, out_p
