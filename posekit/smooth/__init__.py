"""Smoothing camera trajectories: robust, self-tuning and uncertainty-aware.

The package: :mod:`~posekit.smooth.spline` (the default method and its compiled kernels,
:mod:`~posekit.smooth._kernels`), :mod:`~posekit.smooth.window`, :mod:`~posekit.smooth.squad`,
:mod:`~posekit.smooth.strength` (GCV), :mod:`~posekit.smooth.robust` (robust weights and scales) and
:mod:`~posekit.smooth.result` (:class:`SmoothResult`, :class:`Roughness`). The public API is here.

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
    Cholesky solve (3 unknowns per frame, half-band 11) in linear time (:mod:`posekit.smooth.spline`,
    :mod:`posekit.smooth._kernels`).

    The strength ``τ`` (seconds) is the time constant of the smoother: on evenly weighted data its transfer
    function is ``H(ω) = 1 / (1 + (ω τ)⁶)``: motion slower than ``1/τ`` rad/s passes, faster wiggles are removed.
    ``λ_j = τ⁶ w̄ / Δt`` (``w̄`` the mean frame information, ``Δt`` the median frame spacing); up to the jerk cap of
    150 frame spacings the velocity term is a trace, ``λ_v = 10⁻⁴ (τ/10)² w̄ / Δt``, that keeps the system positive
    definite where fewer than three frames carry weight. So motion of constant velocity or
    acceleration is unbiased up to the last frame: a full velocity term (``(τ/10)²``, before 2026-12-20) pulled the
    ends towards standing still, by about ``V τ / 50`` at speed ``V`` (0.7 m at either end of a 20 m/s drive smoothed
    at 1.67 s). A camera that stands still is judged so (below) and converges to the average of its poses. The
    strength may vary along the path: a per-frame ``τ_k`` weights each jerk residual by the smallest strength of the
    four frames it joins, which leaves motion of constant acceleration unbiased whatever the variation; the velocity
    term takes the smallest ``τ`` (a varying velocity weight would lag a steady pan), and grows past the cap only where
    the camera stands still (below). When a constant pose explains the whole trajectory best (GCV with a BIC-like
    margin), the strength is ``inf`` and the output is the robust weighted mean (a static camera, or a static
    position). The cap is one of conditioning: the banded Cholesky factor of the assembled normal matrix loses the
    square of its condition, which grows as ``τ⁶`` (a solve's relative error is 4e-6 at 50 spacings, 3e-3 to 6e-3 at
    150; the selected inverse's up to 1e-2). Past 50 spacings every solve that must be right in one go (the fits
    each strength is scored by, their traces, the posterior covariance) is therefore factored by Givens QR of the
    least-squares rows, which loses only the square root (1e-9 for a solve, 1e-6 for the selected inverse at 150);
    the Gauss-Newton steps of IRLS keep Cholesky, as each step corrects the last one's error.

``"window"``
    A robust, time-windowed average of the neighbouring poses of each frame: Gaussian weights in time of standard
    deviation ``τ`` (truncated at ``±3τ``), times the frame's weight, times robust weights (Cauchy IRLS by default,
    or Huber; scale the weighted median angle / distance, 8 rounds) around the weighted mean: rotations by
    :func:`posekit.average.average_rotations` (Markley) per round, camera centres by the same IRLS in R³. The
    window's mean is then moved to the frame's time along the window's own rate (a weighted least-squares line in
    the tangent space at the mean, the local-linear correction), so that turns and the ends of the path are not
    averaged into a lag. Simple and local; the spline is the better smoother.

``"squad"``
    Key poses every ``τ`` seconds, each a robust average (as ``"window"``) of the frames within ``±τ`` of the
    key, at the kernel-weighted mean time of those frames, joined by SQUAD (rotation) and a natural cubic
    spline (position).

``strength=None`` (spline) chooses ``τ`` for every frame, separately for rotation and position, by local
generalised cross-validation (Craven & Wahba 1979; :func:`posekit.smooth.spline.local_strength`):

1. a pilot fit, robust IRLS at 1.5 frame spacings, with the rotations *developed* into R³ (``θ_k = Σ_{j<k}
   log(X_{j+1} ⊗ X_j*)``, the steps the penalty sees; to first order the developed data are the path plus each
   frame's own residual), so that it is a linear problem solved like the positions';
2. one fit at each of 25 strengths (geometric, 0.3 to 150 frame spacings) gives every frame's squared residual
   ``r_i`` and its share ``h_i`` of the smoother matrix's trace (from the selected inverse of the banded system,
   Takahashi's recurrence); without a covariance one factorisation serves both channels;
3. around each frame, over ±100 frames, ``GCV(τ) = (Σr/m) / (1 − Σh/m)²`` (``m`` the observations) is minimised
   (refined by a parabola in ``log τ``). A window's minimum is noisy (a few hundred observations), so it replaces
   the choice of GCV over the whole block only as far as it scores better there than that choice (from 0.5 % better
   in part, fully from 1 %). Frames whose every neighbour within ±200 frames has a window that one constant explains
   as well as the curve get 3,000 frame spacings (the velocity term alone grows past the jerk cap); ``log τ`` is
   then blended over ±100 frames twice (a triangular window). The rotations are scored on the data developed along
   the pilot path (developing the raw data would add the commutators of the noise steps, a random walk of 0.2° per
   1,000 frames at 1° of noise, which made still stretches look as if they moved);
4. where the blended strength climbs or falls by more than 8 times within ±200 frames between two plateaus (a
   ramp: a shake that stops, a pan that starts; not a strength that drifts along a steady motion), the ramp becomes a
   step from its smallest strength to its largest at the frame where GCV over
   the ramp's region is lowest (every frame tried; one fit each over the region and 600 frames of context), if that
   beats the ramp by more than the search's own chance gain: the frames next to a change get their own strength
   rather than a blend of both sides;
5. the robust weights at those strengths come from IRLS on the developed path, and the fit at those weights is the
   exact one on SO(3) (Gauss-Newton with the full Jacobians; frames more than 90° from every prediction take the
   exact IRLS throughout).

The strength so follows the motion: long where the camera is still, short where it shakes. Every decision is
applied only where it was scored: the constant-pose verdict (``inf``) is judged on all frames, and only for
trajectories fitted in one block. The strength of every frame is :attr:`SmoothResult.strength_per_frame` (and the
trajectory's ``extras`` ``strength_rotation_s`` / ``strength_position_s``, ``"strength_per_frame_s"`` in ``--json``,
a panel in ``--plot``); ``strength`` / ``strength_position`` are their medians. Trajectories longer than 49,152
frames are fitted in blocks of that many frames with 3,072 frames of context on either side, so the memory the fit
needs is that of one block; each block takes its own robust scale and GCV, and two blocks' fits are crossfaded over
the 256 frames either side of where they meet. For ``window`` / ``squad`` a criterion of the
same form uses the kernel's self-weight (window) or three parameters per key (squad) as the trace, over a grid of
strengths, one strength for the whole path (scored at up to 6,000 frames spread evenly over all of it).

A result whose noise about the path is more than 4 times the data's own noise level (from frame-to-frame
differences, :func:`posekit.smooth.robust.difference_noise`) warns (:class:`SmoothWarning`) and says so in
:attr:`SmoothResult.warnings` and ``noise_ratio`` (also in ``--json``).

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
import warnings
from typing import Any

import numpy as np

from .. import quat as Q
from .._checks import as_float_array, as_weights
from ..choices import SmoothLoss, SmoothMethod, names, smooth_loss
from ..errors import PosekitError
from ..trajectory import Trajectory, as_trajectory
from .result import MethodOutput, Roughness, SmoothResult, SmoothWarning, roughness
from .robust import difference_noise, unobserved_axes
from .spline import smooth_spline
from .squad import SQUAD, check_keys
from .window import WINDOW, smooth_local

__all__ = ["smooth", "smooth_trajectory", "SmoothResult", "SmoothWarning", "Roughness", "roughness", "METHODS",
           "LOSSES"]

METHODS = names(SmoothMethod)
LOSSES = names(SmoothLoss)
NOISE_FACTOR = 4.0  # a result whose noise is above the data's own level by more than this warns (SmoothWarning)
MAX_OUTPUT_FRAMES = 10_000_000  # smooth(fps=) refuses to resample to more frames than this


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


def _scalar(value: Any, name: str, what: str) -> float:
    arr = as_float_array(value, name)
    if arr.ndim != 0:
        raise PosekitError(f"{name}: expected {what} (a single number), got {value!r}")
    return float(arr)


def _check_choices(method: Any, loss: Any) -> tuple[SmoothMethod, SmoothLoss]:
    if not isinstance(method, str) or method not in METHODS:
        raise PosekitError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    if loss is not None and (not isinstance(loss, str) or loss not in LOSSES):
        raise PosekitError(f"loss: expected one of {', '.join(LOSSES)}, got {loss!r}")
    return smooth_loss(method, loss)  # refuses a loss the method does not support, naming both


def smooth(
    trajectory: Trajectory,
    method: str = "spline",
    strength: float | tuple[float, float] | None = None,
    weights: Any = None,
    *,
    loss: str | None = None,
    fps: float | None = None,
    tol: float = 1e-7,
    max_iter: int = 50,
    covariance: bool = True,
) -> SmoothResult:
    """Smooth a jittery trajectory into a camera path.

    Args:
        trajectory: the noisy :class:`~posekit.trajectory.Trajectory` (``N >= 1`` frames, ``world_from_cam``);
            quaternion signs may be arbitrary (the sequence is unwrapped first). A per-frame ``covariance``
            (see :mod:`posekit.trajectory`) weights each frame by ``3 / tr(Σ)`` of its rotation block and of its
            position block (the inverse mean variance per axis): frames with larger uncertainty pull less. The
            blocks' shapes and the rotation-position cross terms are not used (PnP covariances couple the two
            so strongly that a marginal block's shape misleads). A positive semi-definite block (zero rows and
            columns, as a 2D localiser such as AMCL writes for z, roll and pitch) means those axes were not
            observed: the weight is ``r / tr(Σ)`` over the block's ``r`` observed directions (no weight from the
            others; they are not read as exact), and the axes no frame observed keep zero rows and columns in the
            output covariance. A covariance that is not symmetric or has a negative eigenvalue beyond rounding
            raises :class:`~posekit.errors.PosekitError` naming the frame
            (:func:`posekit.smooth.robust.information`).
        method: ``"spline"`` (default), ``"window"`` or ``"squad"`` (see the module docstring).
        strength: time constant ``τ`` in seconds (a number, or a pair ``(rotation, position)``), or ``None`` to
            choose it from the data (spline: for every frame, by local generalised cross-validation; see the module
            docstring). Larger is smoother. Values above 50 median frame spacings are capped there (the banded
            system's conditioning); ``SmoothResult.strength`` reports the value used (the median when it varies)
            and ``SmoothResult.strength_per_frame`` every frame's.
        weights: optional ``(N,)`` non-negative per-frame weights multiplying the information (0 ignores a
            frame, whose pose is then filled in by the curve). Only their ratios matter.
        loss: robust loss against outlier frames (:class:`posekit.choices.SmoothLoss`), ``None`` for the method's
            default (:data:`posekit.choices.SMOOTH_LOSSES`). ``"spline"``: ``"tukey"`` (default; Huber iterations
            until IRLS settles, at most 15, then Tukey weights fixed from their residuals), ``"huber"``,
            ``"cauchy"`` or ``"l2"`` (no down-weighting). ``"window"`` and ``"squad"``: ``"cauchy"`` (default),
            ``"huber"`` or ``"l2"``; another loss raises :class:`~posekit.errors.PosekitError` naming both.
        fps: if given, the output is resampled at ``t_0 + k / fps`` over the input's time span (C2 curves through
            the smoothed frames: :class:`posekit.interp.RotationSpline` and a natural cubic spline for positions),
            at most 10 million frames.
        tol: convergence tolerance on the largest IRLS step (radians; position steps relative to the extent).
        max_iter: iteration cap of each IRLS pass.
        covariance: whether the spline computes the posterior covariance of the smoothed poses (``(N, 6, 6)``,
            288 bytes per pose); ``False`` leaves the output trajectory without one (``posekit smooth`` does so when
            the output format cannot store it).

    Returns:
        :class:`SmoothResult` with the smoothed trajectory, the strength used, outlier frames, robust weights
        and the roughness (RMS angular and positional acceleration) before and after.
    """
    trajectory = as_trajectory(trajectory)
    method_c, loss_c = _check_choices(method, loss)
    taus = _check_strength(strength)
    n = len(trajectory)
    if n == 0:
        raise PosekitError("trajectory: has no frames")
    base_w = np.ones(n) if weights is None else np.array(as_weights(weights, (n,), "weights"), dtype=np.float64)
    if not (base_w > 0).any():
        raise PosekitError("weights: all weights are zero; at least one frame must count")
    if not (isinstance(max_iter, (int, np.integer)) and max_iter >= 1):
        raise PosekitError(f"max_iter: expected a positive integer, got {max_iter!r}")
    tol_f = _scalar(tol, "tol", "a positive number")
    if not (np.isfinite(tol_f) and tol_f > 0):
        raise PosekitError(f"tol: expected a positive number, got {tol!r}")
    out_times = None
    if fps is not None:
        fps_f = _scalar(fps, "fps", "a positive number of frames per second")
        if not (np.isfinite(fps_f) and fps_f > 0):
            raise PosekitError(f"fps: expected a positive number of frames per second, got {fps!r}")
        t = trajectory.timestamps
        with np.errstate(over="ignore"):
            span = float(np.floor(float(t[-1] - t[0]) * fps_f + 1e-9)) + 1.0  # a float: inf for an absurd rate
        if span > MAX_OUTPUT_FRAMES:
            raise PosekitError(f"fps: {fps!r} would give {span:.4g} output frames (more than 10 million)")
        count = int(span)
        out_times = t[0] + np.arange(count) / fps_f
    if method_c is SmoothMethod.SQUAD and taus is not None:
        check_keys(trajectory.timestamps, min(taus))  # bound the key count before allocating
    before = roughness(trajectory)
    if method_c is SmoothMethod.SPLINE:
        res = smooth_spline(trajectory, taus, base_w, loss_c.value, tol_f, int(max_iter), out_times,
                            covariance=bool(covariance))
    else:
        local = WINDOW if method_c is SmoothMethod.WINDOW else SQUAD
        res = smooth_local(trajectory, local, taus, base_w, loss_c.value, out_times)
    ratio, notes = _noise_check(trajectory, base_w, res)
    per_frame = res.strengths if res.strengths is not None else np.column_stack(
        [np.full(n, float(res.strength)), np.full(n, float(res.strength_position))])
    out = res.trajectory
    if out.covariance is not None and trajectory.covariance is not None:
        # the axes no input frame observed (a 2D localiser's z, roll, pitch) stay unobserved: zero rows and columns
        blind = unobserved_axes(trajectory.covariance, base_w > 0)
        if blind.any():
            cov_out = out.covariance.copy()
            cov_out[:, blind, :] = 0.0
            cov_out[:, :, blind] = 0.0
            out = out.replace(covariance=cov_out)
    if out_times is None:
        out = out.replace(extras={**out.extras, "strength_rotation_s": per_frame[:, 0],
                                  "strength_position_s": per_frame[:, 1]})
    return SmoothResult(
        trajectory=out,
        strength=float(res.strength),
        strength_position=float(res.strength_position),
        outliers=np.asarray(res.outliers, dtype=np.int64),
        weights=np.asarray(res.weights, dtype=np.float64),
        roughness_before=before,
        roughness_after=roughness(res.trajectory),
        method=method_c.value,
        noise_rotation=float(res.noise.rotation),
        noise_position=float(res.noise.position),
        covariance_scale=res.noise.covariance_scale,
        iterations=int(res.iterations),
        converged=bool(res.converged),
        noise_ratio=ratio,
        warnings=notes,
        strength_per_frame=per_frame,
    )


def _noise_check(traj: Trajectory, base_w: np.ndarray, res: MethodOutput
                 ) -> tuple[tuple[float, float] | None, tuple[str, ...]]:
    """The noise about the path over the data's own (frame-to-frame) noise level, and a warning where they differ
    above it by more than NOISE_FACTOR (one channel or both)."""
    if len(traj) < 3 or not np.isfinite(res.noise.rotation):
        return None, ()
    q = np.ascontiguousarray(Q.unwrap(traj.quats.astype(np.float64)))
    d_r, d_p = difference_noise(q, traj.positions.astype(np.float64), base_w > 0)
    ratio = (res.noise.rotation / d_r if d_r > 0 else math.nan, res.noise.position / d_p if d_p > 0 else math.nan)
    notes = []
    for name, r, unit in (("rotation", ratio[0], "deg"), ("position", ratio[1], "")):
        # only the side where the result is worse than it says: the noise-free data a strength of a frame or two
        # interpolates, or frames of very unequal covariance, leave ratios well below 1 that are right
        if math.isfinite(r) and r > NOISE_FACTOR:
            noise = res.noise.rotation if name == "rotation" else res.noise.position
            data = d_r if name == "rotation" else d_p
            if name == "rotation":
                noise, data = math.degrees(noise), math.degrees(data)
            what = "removed motion as noise"
            notes.append(
                f"smooth: the {name} noise about the smoothed path ({noise:.3g}{unit}) is {r:.3g} times the data's own "
                f"noise level from frame-to-frame differences ({data:.3g}{unit}); the smoother probably {what}"
            )
    for note in notes:
        warnings.warn(note, SmoothWarning, stacklevel=3)
    return ratio, tuple(notes)


def smooth_trajectory(
    trajectory: Trajectory,
    method: str = "spline",
    strength: float | tuple[float, float] | None = None,
    weights: Any = None,
    **kwargs: Any,
) -> Trajectory:
    """``smooth(...).trajectory``: the smoothed :class:`~posekit.trajectory.Trajectory` only."""
    return smooth(trajectory, method, strength, weights, **kwargs).trajectory
