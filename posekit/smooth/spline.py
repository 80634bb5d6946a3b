"""The ``"spline"`` method of :func:`posekit.smooth.smooth` (internal): a robust penalised fit on SO(3) × R³.

The unknowns are the smoothed poses ``X_k`` at the frame times ``t_k``. Rotation and position each minimise

``E = Σ_i ρ(z_i) + λ_j Σ_k |α_{k+1} − α_k|² / h̃_k + λ_v Σ_k |ω_k|² h_k``

(the data residual ``d_i = log(R_i ⊗ X_i*)``, world frame, weighted by the frame's information; the discrete
angular velocity ``ω_k = log(X_{k+1} ⊗ X_k*) / h_k`` and acceleration ``α_k = (ω_k − ω_{k−1}) / h̄_k``), by
Gauss-Newton with exact SO(3) Jacobians inside iteratively reweighted least squares (:func:`irls`), each step a
banded Cholesky solve in linear time (:mod:`posekit.smooth._kernels`). Position is the same fit in R³. The
strength may differ from frame to frame; by default it is chosen per frame by local GCV (:func:`local_strength`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .. import quat as Q
from ..errors import PosekitError
from ..pose import Pose
from ..sync import nearest
from ..trajectory import Trajectory
from . import _kernels as K
from .result import MethodOutput
from .robust import OUTLIER_Z, contrast, joint_z, noise, robust_weights, scalar_information, scale
from .strength import gcv

__all__ = ["Channel", "Problem", "State", "terms", "lams", "irls", "local_strength", "grid", "smooth_spline", "TAU_CAP",
           "TAU_MAX", "HUBER_ITERS"]

VEL_MOVING = 1e-4  # up to the jerk cap, the velocity weight is this share of (τ/10)² (lams): a trace, which keeps
# the system positive definite where fewer than three frames carry weight; a full one biases the ends of fast motion
VEL_FACTOR = 10.0  # the velocity term's time constant is strength / VEL_FACTOR
HUBER_ITERS = 15  # cap on the Huber iterations before the Tukey weights are fixed
FLOOR_STEP = 0.05  # residual scales below this share of the median frame-to-frame motion count as this
FLOOR_ROT = 1e-6  # rad, absolute floor
FLOOR_POS = 1e-8  # times the extent of the positions, absolute floor
TAU_CAP = 150.0  # the jerk term's strength stops at this many frame spacings (conditioning) ...
TAU_MAX = 3000.0  # ... past it the velocity term's alone grows, up to this many (lams): where the camera stands still
STABLE_PAST = 50.0  # past this many frame spacings of jerk strength the scalar system is factored by Givens QR
EXACT = 1e-3  # data whose GCV noise is below this share of the median frame-to-frame motion are exact
MIN_SPACING = 0.25  # the penalty treats closer frames as this share of the median spacing apart
GROSS = 0.5 * math.pi  # a frame further than this from every prediction of its neighbours starts rejected
PILOT_ITERS = 4  # Huber iterations of the pilot fit the strengths are scored from (then its Tukey weights, one step)
PILOT = 1.5  # the pilot fit's strength, frame spacings
GRID = 25  # strengths scored, geometric from 0.3 frame spacings to TAU_CAP (or 10 times the duration)
LOCAL_HALF = 100  # local GCV sums over ±100 frames around each frame (and blends the choice over as many)
LOCAL_GAIN = 0.005  # a window's own strength counts as far as it beats the whole block's by this share of GCV
BLOCK = 49152  # longer trajectories are smoothed in blocks of this many frames ...
MARGIN = 3072  # ... each fitted with this many frames of context on either side (memory stays bounded)
SEAM = 256  # two blocks' fits are crossfaded over this many frames either side of where they meet
RAMP = 8.0  # a per-frame strength changing by this factor within ±2 LOCAL_HALF frames is a ramp (_sharpen) ...
STEP_STRIDE = 8  # ... whose step is searched every this many frames, then frame by frame around the best ...
STEP_MARGIN = 600  # ... each candidate fitted with this many frames of context either side of the ramp's region
PLATEAU = 0.5  # ... between plateaus: log τ varies by at most this share of log RAMP on either side ...
STEP_SHIFT = 3  # ... and moved this many frames into the ramp's short side (GCV places it to ±3 frames)
STEP_GAIN = 2.0  # a step must beat the ramp's GCV by this many times log(candidates) / observations
STILL_MARGIN = 6.0  # a window is still if a constant's GCV is within 1 + STILL_MARGIN log(m) / m of the curve's


@dataclass(frozen=True)
class Channel:
    """One half of the problem (rotation on SO(3) or position in R³) with its data and information: every frame's
    information is ``w0[i] · I`` (isotropic; see :func:`posekit.smooth.robust.information`)."""

    kind: str  # "rot" or "pos"
    data: np.ndarray  # (n, 4) unit quaternions or (n, 3) positions
    w0: np.ndarray  # (n,) scalar information without robust weights
    wbar: float  # mean scalar information over valid frames (of the whole trajectory)


Strength = float | np.ndarray  # seconds: one for every frame, or (n,) per frame; inf: one constant pose


@dataclass(frozen=True)
class Problem:
    """A spline problem: both channels, the penalty's time axis ``t`` ``(n,)`` (seconds), which frames carry data
    (``valid``), the typical spacing ``dtbar`` (s), the residual-scale ``floors`` (rotation, position), the position
    scale that makes position steps comparable with radians, the loss and the IRLS tolerance."""

    rot: Channel
    pos: Channel
    t: np.ndarray
    valid: np.ndarray
    dtbar: float
    floors: tuple[float, float]
    pos_scale: float
    loss: str
    tol: float
    unit: tuple[float, float] = (1.0, 1.0)  # the information is w0 times this (robust.information)
    start: np.ndarray | None = None  # (n,) weights every IRLS pass starts from (default: valid)
    coef: tuple[np.ndarray, np.ndarray] | None = None  # penalty_coefficients of t (computed when None)

    def coefficients(self) -> tuple[np.ndarray, np.ndarray]:
        """The penalty's coefficients at ``t`` (:func:`posekit.smooth._kernels.penalty_coefficients`)."""
        return self.coef if self.coef is not None else coefficients(self.t)


def coefficients(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(jc (n, 7), vc (n-1,))``: the penalty's coefficients at times ``t`` ``(n,)``
    (:func:`posekit.smooth._kernels.penalty_coefficients`)."""
    n = len(t)
    jc = np.empty((n, 7))
    vc = np.empty(max(n - 1, 0))
    K.penalty_coefficients(t, jc, vc)
    return jc, vc


@dataclass(frozen=True)
class State:
    """An IRLS state: the path ``X`` ``(n, 4)``, ``x`` ``(n, 3)``, robust weights ``u`` and joint residuals ``z``
    ``(n,)``, the global robust scales, the iterations run so far and whether the last pass converged."""

    X: np.ndarray
    x: np.ndarray
    u: np.ndarray
    z: np.ndarray
    sig_r: float = 1.0
    sig_p: float = 1.0
    iterations: int = 0
    converged: bool = False


def terms(ch: Channel, est: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The linearisation of ``ch`` at ``est``: steps ``v`` ``(n-1, 3)``, Jacobian blocks ``A``, ``B``
    ``(n-1, 3, 3)`` and data residuals ``d`` ``(n, 3)`` (see :func:`posekit.smooth._kernels.assemble`)."""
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


def lams(tau: Strength, n: int, wbar: float, dtbar: float) -> tuple[np.ndarray, np.ndarray]:
    """The penalty's weights ``(lam_j (n,), lam_v (n-1,))`` at strength ``tau`` (seconds, one or ``(n,)`` per frame).

    Up to ``c = TAU_CAP`` frame spacings, ``λ_j = τ⁶ w̄ / Δt`` and ``λ_v = ε (τ/10)² w̄ / Δt`` with
    ``ε = VEL_MOVING = 1e-4``: on evenly weighted data the transfer function is then
    ``H(ω) = 1 / (1 + ε (ω τ / 10)² + (ω τ)⁶)`` (the jerk penalty's ω⁶ against the data's weight ``w̄ / Δt`` per
    second). The velocity term is only a trace there: it keeps the system positive definite where fewer than three
    frames carry weight (the jerk penalty alone leaves any quadratic in time free). A full one, ``ε = 1``, pulls the
    velocity at the ends of the path towards zero: a boundary layer of about ``V τ / 50`` on motion at speed ``V``
    (0.7 m at the ends of a 20 m/s drive smoothed at 1.67 s), where the jerk penalty leaves motion of constant
    velocity, or acceleration, unbiased up to the last frame.

    Past ``c`` the jerk weight stays at ``c⁶`` (a larger one leaves the banded system too ill-conditioned for
    float64 even with the systems factored by Givens QR past ``STABLE_PAST``, :func:`_stable`: the Gauss-Newton
    steps of IRLS keep Cholesky, whose relative error is 3e-3 to 6e-3 at 150 spacings, and the convergence their
    own correction reaches slows as that error grows) and the velocity weight grows by ``(τ² − c²) / 10²`` ``w̄ /
    Δt``: ``H(ω) ≈ 1 / (1 + (ω τ / 10)² + (ω c)⁶)``, a first-order low-pass whose time constant ``τ / 10`` is
    the smoothing's length, for a camera that stands still (its velocity is zero, so the pull to zero biases
    nothing).

    A per-frame strength weights each jerk residual by the smallest (capped) strength of the four frames it joins
    (entry ``k``: frames ``k − 1 .. k + 2``), so that where the strength steps from short to long (a shake that
    stops) no residual ties the short side's last frame to the long side at the long strength. The velocity term's
    trace takes the smallest capped strength for all steps, plus, on a step between two frames whose strengths are
    past ``c``, ``(τ² − c²) / 10²`` of the smaller. A jerk weight that varies along the path leaves motion of
    constant acceleration unbiased (its jerk is zero, whatever the weight), but a varying velocity weight does not:
    the fit moves velocity from the frames where it is penalised more to those where it is penalised less, and so
    lags a steady pan. So only strengths past ``c`` vary it, and :func:`_choose` gives those only to frames whose
    whole neighbourhood stands still.
    """
    cap = TAU_CAP * dtbar
    if np.ndim(tau) == 0:
        tm = np.full(max(n - 1, 0), min(float(tau), cap))
        v2 = np.full(max(n - 1, 0), VEL_MOVING * min(float(tau), cap) ** 2 + max(float(tau) ** 2 - cap**2, 0.0))
    else:
        tau_a = np.asarray(tau, dtype=np.float64)
        tj = np.minimum(tau_a, cap)
        tm = _joined(tj)
        v2 = VEL_MOVING * float(tj.min()) ** 2 + np.maximum(np.minimum(tau_a[:-1], tau_a[1:]) ** 2 - cap**2, 0.0)
    lam_v = v2 * (wbar / (dtbar * VEL_FACTOR**2))
    lam_j = np.zeros(n)
    lam_j[: n - 1] = tm**6 * (wbar / dtbar)
    return lam_j, lam_v


def _joined(tj: np.ndarray) -> np.ndarray:
    """``(n-1,)``: entry ``k`` the smallest of ``tj`` ``(n,)`` over the frames ``k-1 .. k+2`` (cut short at the
    ends) that the jerk residual ``κ_k`` joins."""
    pad = np.concatenate([tj[:1], tj, tj[-1:], tj[-1:]])
    return np.minimum(np.minimum(pad[:-3], pad[1:-2]), np.minimum(pad[2:-1], pad[3:]))[: len(tj) - 1]


def _singular(bad: int, t: np.ndarray, per: int) -> PosekitError:
    k = bad // per
    lo, hi = max(k - 3, 0), min(k + 4, len(t))
    h = float(np.diff(t[lo:hi]).min()) if hi - lo > 1 else float("nan")
    return PosekitError(
        f"smooth: the normal equations are singular near frame {k} (t = {float(t[k]):.9g} s): too little data "
        f"there, or timestamps too close together for the strength (closest spacing {h:.3g} s)"
    )


def _gn_step(
    ch: Channel, est: np.ndarray, w: np.ndarray, t: np.ndarray, tau: Strength, dtbar: float, stable: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One exact Gauss-Newton step (the full 3x3 Jacobian blocks) with frame information ``w`` ``(n,)``: returns
    ``(eps (3n,), L band (3n, P+1), d (n, 3))``. ``stable``: the factor by Givens QR
    (:func:`posekit.smooth._kernels.qr_rotation`; see :func:`_stable`), else by Cholesky.

    ``tau = inf`` fits one constant pose (the weighted mean): ``L`` is then the Cholesky factor of ``Σ wᵢ I``
    repeated on every frame's diagonal block (so the selected inverse gives ``(Σ wᵢ)⁻¹ I`` everywhere).
    """
    n = est.shape[0]
    if np.ndim(tau) == 0 and math.isinf(float(tau)):
        return _mean_step(ch, est, w)
    v, A, B, d = terms(ch, est)
    lam_j, lam_v = lams(tau, n, ch.wbar, dtbar)
    band = np.zeros((3 * n, K.P + 1))
    rhs = np.zeros(3 * n)
    K.assemble(v, A, B, d, np.ascontiguousarray(w[:, None, None] * np.eye(3)), t, lam_j, lam_v, band, rhs)
    bad = K.qr_rotation(A, B, w, t, lam_j, lam_v, band) if stable else K.cholesky_band(band, K.P)
    if bad >= 0:
        raise _singular(bad, t, 3)
    K.solve_band(band, K.P, rhs)
    return rhs, band, d


def _iso_step(ch: Channel, est: np.ndarray, w: np.ndarray, t: np.ndarray, lam: tuple[np.ndarray, np.ndarray],
              coef: tuple[np.ndarray, np.ndarray] | None = None, stable: bool = False
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The solution step of the linear problem ``ch`` (positions, or a developed rotation path: identity Jacobians)
    from ``est`` (:func:`posekit.smooth._kernels.assemble_iso`): ``(eps (n, 3), L band (n, 4), d (n, 3))``.
    ``stable``: the factor by Givens QR (:func:`posekit.smooth._kernels.qr_iso`), for strong strengths
    (:func:`_stable`) where a one-shot solve or the selected inverse must be accurate; else by Cholesky (IRLS: each
    Gauss-Newton step corrects the last one's error)."""
    n = est.shape[0]
    band = np.empty((n, 4))
    rhs = np.empty((n, 3))
    v = np.ascontiguousarray(np.diff(est, axis=0))
    d = np.ascontiguousarray(ch.data - est)
    jc, vc = coef if coef is not None else coefficients(t)
    K.assemble_iso(d, v, w, jc, vc, lam[0], lam[1], band, rhs)
    bad = K.qr_iso(w, jc, vc, lam[0], lam[1], band) if stable else K.cholesky_band(band, 3)
    if bad >= 0:
        raise _singular(bad, t, 1)
    K.solve_band3(band, 3, rhs)
    return rhs, band, d


def _stable(tau: Strength, dtbar: float) -> bool:
    """Whether the scalar system at strength ``tau`` (seconds, one or per frame) is factored by Givens QR: where the
    jerk term's strength passes ``STABLE_PAST`` frame spacings somewhere. There the banded Cholesky factor of the
    assembled matrix loses the square of the condition (a solve's relative error is 4e-6 at 50 spacings and 3e-3 to
    6e-3 at 150, the selected inverse's up to 1e-2); the QR factor of the least-squares rows loses its square root
    (1e-9 and 1e-6)."""
    return float(np.max(tau)) > STABLE_PAST * dtbar


def _step(ch: Channel, est: np.ndarray, w: np.ndarray, t: np.ndarray, tau: Strength, dtbar: float,
          lam: tuple[np.ndarray, np.ndarray] | None, coef: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """The Gauss-Newton correction ``(n, 3)`` of ``ch`` at ``est``: for positions the scalar system (exact, the three
    axes decouple), for rotations the exact one with the full Jacobian blocks (the isotropic Hessian misses how the
    steps between frames turn with the path, a coupling the strong jerk weight makes large: iterated, it diverges),
    and for a constant pose (``lam`` ``None``) the weighted mean."""
    if lam is not None and ch.kind == "pos":
        return _iso_step(ch, est, w, t, lam, coef)[0]
    return _gn_step(ch, est, w, t, tau, dtbar)[0].reshape(-1, 3)


def _mean_step(ch: Channel, est: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
    total = float(w.sum())
    if not total > 0:
        raise PosekitError("smooth: no frame with non-zero weight to average")
    mean = (w @ d) / total
    if ch.kind == "rot":
        # est -> ref is a left step by to_ref; then apply mean: composing small steps, exact via quaternions
        tgt = np.empty((1, 4))
        K.apply_step(np.ascontiguousarray(ref[:1]), np.ascontiguousarray(mean[None]), 1.0, tgt)
        eps = np.empty((n, 3))
        K.data_residuals(est, np.ascontiguousarray(np.broadcast_to(tgt, est.shape)), eps)
    else:
        eps = to_ref + mean
    band = np.zeros((3 * n, K.P + 1))
    band[:, 0] = math.sqrt(total)
    return np.ascontiguousarray(eps.reshape(-1)), band, d


def _update(ch: Channel, est: np.ndarray, eps: np.ndarray) -> np.ndarray:
    e = eps.reshape(-1, 3)
    if ch.kind == "rot":
        out = np.empty_like(est)
        K.apply_step(est, np.ascontiguousarray(e), 1.0, out)
        return out
    return est + e


def _static_terms(ch: Channel, est: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    """Weighted residual sum of squares and smoother trace (3) of one constant pose fitted to ``ch``."""
    _, _, d = _mean_step(ch, est, w)
    # d is relative to the common reference; the fit is the reference moved by the weighted mean of d
    e = d - (w @ d) / float(w.sum())
    return float(w @ np.einsum("ni,ni->n", e, e)), 3.0


def irls(pb: Problem, taus: tuple[Strength, Strength], st: State, max_iter: int, huber_iters: int = HUBER_ITERS,
         until_weights: bool = False, weights: tuple[np.ndarray, np.ndarray] | None = None) -> State:
    """IRLS at fixed strengths ``taus`` (rotation, position; seconds, one each or ``(n,)`` per frame) from the path
    of ``st``, at most ``max_iter`` iterations. ``tukey``: Huber IRLS to convergence (a convex problem; at most
    ``HUBER_ITERS`` iterations), then Tukey weights computed once from the Huber residuals and kept while
    Gauss-Newton finishes (a one-step redescending estimator: a rejected frame cannot keep itself rejected through
    the gap its rejection opens). ``huber_iters`` caps the Huber iterations (the pilot fit takes few).
    ``until_weights``: stop as soon as the robust weights are final (the Tukey weights fixed, or IRLS converged);
    ``weights`` ``(u, z)``: start with these robust weights and joint residuals, fixed, and only finish the fit."""
    rot, pos, t, valid, loss = pb.rot, pb.pos, pb.t, pb.valid, pb.loss
    n = len(t)
    X, x = st.X, st.x
    lam = [None if (np.ndim(tau) == 0 and math.isinf(float(tau))) else lams(tau, n, ch.wbar, pb.dtbar)
           for tau, ch in zip(taus, (rot, pos), strict=True)]
    # every pass starts unweighted (but for the gross frames, see _gross): no rejection carried over from another
    # strength
    u = valid.astype(np.float64) if pb.start is None else pb.start.copy()
    phase = "huber" if loss in ("tukey", "huber") else loss
    converged = False
    z_used = np.zeros(n)
    if weights is not None:
        u, z_used = weights[0].copy(), weights[1]
        phase = "fixed"
    sig_r, sig_p = (st.sig_r, st.sig_p) if weights is not None else (1.0, 1.0)
    it = 0
    huber_it = 0
    sq_r, sq_p = np.sqrt(rot.w0), np.sqrt(pos.w0)
    coef = pb.coefficients()
    for it in range(max_iter):  # noqa: B007 - `it` counts the iterations reported
        eps_r = _step(rot, X, u * rot.w0, t, taus[0], pb.dtbar, lam[0], coef)
        X = _update(rot, X, eps_r)
        eps_p = _step(pos, x, u * pos.w0, t, taus[1], pb.dtbar, lam[1], coef)
        x = _update(pos, x, eps_p)
        step = max(float(np.abs(eps_r).max(initial=0.0)), float(np.abs(eps_p).max(initial=0.0)) / pb.pos_scale)
        if phase == "fixed":
            if step < pb.tol:
                converged = True
                break
            continue
        if rot.kind == "rot":
            d_r = np.empty((n, 3))
            K.data_residuals(X, rot.data, d_r)
        else:  # a developed rotation path (the pilot fit)
            d_r = rot.data - X
        s_r = np.empty(n)
        K.row_norms(np.ascontiguousarray(d_r), s_r)
        s_r *= sq_r
        s_p = np.empty(n)
        K.distances(pos.data, x, s_p)
        s_p *= sq_p
        sig_r, loc_r = scale(s_r, valid, pb.floors[0])
        sig_p, loc_p = scale(s_p, valid, pb.floors[1])
        z = contrast(np.sqrt((s_r / loc_r) ** 2 + (s_p / loc_p) ** 2), valid)
        z_used = z
        u_new = robust_weights(z, phase)
        u_new[~valid] = 0.0
        du = float(np.abs(u_new - u).max(initial=0.0))
        u = u_new
        if phase == "huber":
            huber_it += 1
        settled = step < pb.tol * 1e3 and du < 1e-3
        if loss == "tukey" and phase == "huber" and (settled or huber_it >= huber_iters):
            u = robust_weights(z, "tukey")
            u[~valid] = 0.0
            phase = "fixed"
            if until_weights:
                break
            continue
        if step < pb.tol and du < 1e-3:
            converged = True
            break
    return State(X, x, u, z_used, sig_r, sig_p, st.iterations + it + 1, converged)


def _undevelop(lin: Problem, X0: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """A developed rotation path ``Y`` ``(n, 3)`` of :func:`_pilot`'s problem ``lin`` back on the group: each start
    frame ``X0`` ``(n, 4)`` moved by its residual, ``exp(Y_k − θ_k) ⊗ X0_k``."""
    X = np.empty_like(X0)
    K.apply_step(X0, np.ascontiguousarray(Y - lin.rot.data), 1.0, X)
    return X


@dataclass(frozen=True)
class Globals:
    """What every block of a trajectory shares: the scalar information ``(n,)`` per channel, the penalty's time axis
    ``(n,)``, the typical spacing, the floors, the position scale, the information unit (see :class:`Problem`)."""

    wr: np.ndarray
    wp: np.ndarray
    wbar: tuple[float, float]
    t: np.ndarray
    dtbar: float
    floors: tuple[float, float]
    pos_scale: float
    unit: tuple[float, float]


def _globals(traj: Trajectory, q: np.ndarray, base_w: np.ndarray) -> Globals:
    """The shared quantities of :class:`Globals` for ``traj`` (unwrapped float64 quaternions ``q``) with frame
    weights ``base_w``."""
    t_in = traj.timestamps
    n = len(t_in)
    wr, wp, unit = scalar_information(traj, base_w)
    valid = base_w > 0
    wr_bar, wp_bar = float(np.mean(wr[valid])), float(np.mean(wp[valid]))
    tv = t_in[valid]
    # typical spacing of the frames that carry data: the median, so that a gap in the recording does not count
    dtbar = float(np.median(np.diff(tv))) if len(tv) > 1 else float(t_in[-1] - t_in[0]) / (n - 1)
    # the penalty's time axis: spacings below a quarter of the typical one count as that (near-duplicate
    # timestamps would otherwise make the difference quotients, and the normal equations, blow up)
    t = np.concatenate([[0.0], np.cumsum(np.maximum(np.diff(t_in), MIN_SPACING * dtbar))]) + t_in[0]
    p = traj.positions
    pv = p[valid]
    extent = float((pv.max(axis=0) - pv.min(axis=0)).max()) if valid.any() else 0.0
    # scale floors: a small share of the typical motion between frames (noise-free data must not make the
    # curve's own small bias look like outliers), and never below a tiny absolute level
    step_r = np.empty((n - 1, 3))
    K.relative_steps(q, step_r)
    med_r = float(np.median(np.linalg.norm(step_r, axis=1)))
    del step_r
    med_p = float(np.median(np.linalg.norm(np.diff(p, axis=0), axis=1)))
    floors = (
        max(FLOOR_STEP * med_r, FLOOR_ROT) * math.sqrt(wr_bar),
        max(FLOOR_STEP * med_p, FLOOR_POS * max(extent, 1e-3)) * math.sqrt(wp_bar),
    )
    return Globals(np.asarray(wr, np.float64), np.asarray(wp, np.float64), (wr_bar, wp_bar), t, dtbar, floors,
                   max(extent, 1e-9), unit)


def _problem(g: Globals, q: np.ndarray, p: np.ndarray, base_w: np.ndarray, sl: slice, loss: str,
             tol: float) -> Problem:
    """The spline problem of the frames ``sl`` (quaternions ``q`` unwrapped float64, positions ``p`` float64, frame
    weights ``base_w``, all ``(n, ...)`` of the whole trajectory) with the shared quantities ``g``."""
    t = np.ascontiguousarray(g.t[sl])
    return Problem(Channel("rot", np.ascontiguousarray(q[sl]), g.wr[sl], g.wbar[0]),
                   Channel("pos", np.ascontiguousarray(p[sl]), g.wp[sl], g.wbar[1]), t, base_w[sl] > 0,
                   g.dtbar, g.floors, g.pos_scale, loss, tol, g.unit, coef=coefficients(t))


def _window_sum(a: np.ndarray, half: int) -> np.ndarray:
    """Sums of ``a`` ``(..., n)`` over the frames ``i - half .. i + half`` (cut short at the ends)."""
    flat = np.ascontiguousarray(a, dtype=np.float64).reshape(-1, a.shape[-1])
    out = np.empty_like(flat)
    K.window_sums(flat, half, out)
    return out.reshape(a.shape)


def grid(duration: float, dtbar: float) -> np.ndarray:
    """The strengths scored (seconds): ``GRID`` of them, geometric from 0.3 frame spacings to the smaller of
    ``TAU_CAP`` spacings and ten times the ``duration``."""
    lo, hi = 0.3 * dtbar, min(max(10.0 * duration, 2 * dtbar), TAU_CAP * dtbar)
    return np.exp(np.linspace(math.log(lo), math.log(hi), GRID))


def _developed(ch: Channel, est: np.ndarray) -> tuple[Channel, np.ndarray]:
    """The rotation channel ``ch`` at the path ``est`` ``(n, 4)`` as a curve in R³ for scoring strengths: the path
    developed into ``θ_k = Σ_{j<k} log(X_{j+1} ⊗ X_j*)`` (world frame, the steps the penalty sees) and the data as
    ``θ_i + log(R_i ⊗ X_i*)``. The penalty on the developed curve is the rotation penalty at ``est`` (the same steps
    between frames); the two differ to first order only by how the Jacobians turn along the path, which moves the
    residuals and traces that choose the strength, not the choice (the fit itself is then exact)."""
    theta = _develop(est)
    d = np.empty_like(theta)
    K.data_residuals(est, ch.data, d)
    return replace(ch, kind="pos", data=theta + d), theta


def _develop(X: np.ndarray) -> np.ndarray:
    """The path ``X`` ``(n, 4)`` developed into R³: ``θ_0 = 0``, ``θ_k = Σ_{j<k} log(X_{j+1} ⊗ X_j*)`` ``(n, 3)``."""
    n = len(X)
    steps = np.empty((max(n - 1, 0), 3))
    K.relative_steps(X, steps)
    theta = np.zeros((n, 3))
    np.cumsum(steps, axis=0, out=theta[1:])
    return theta


def _scores(chs: list[Channel], ests: list[np.ndarray], w: np.ndarray, t: np.ndarray, dtbar: float,
            taus: np.ndarray, coef: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame weighted squared residuals ``(len(chs), len(taus), n)`` and smoother-trace contributions
    ``(len(taus), n)`` of the fits at each strength of ``taus``, for channels that share their information ``w``
    ``(n,)`` and mean information (one factorisation serves them all), from the pilot paths ``ests``: positions
    exactly (one step of the linear problem), rotations on the developed path (:func:`_developed`)."""
    n = len(t)
    ds, vs = [], []
    for ch, est in zip(chs, ests, strict=True):
        if ch.kind == "rot":
            ch, est = _developed(ch, est)
        ds.append(ch.data - est)
        vs.append(np.diff(est, axis=0))
    d = np.ascontiguousarray(np.concatenate(ds, axis=1))
    v = np.ascontiguousarray(np.concatenate(vs, axis=1))
    del ds, vs
    rss = np.empty((len(chs), len(taus), n))
    tr = np.empty((len(taus), n))
    band = np.empty((n, 4))
    rhs = np.empty_like(d)
    Z = np.empty((n, 4))
    r = np.empty((n, len(chs)))
    jc, vc = coef if coef is not None else coefficients(t)
    Pv, Pj = np.empty((n, 4)), np.empty((n, 4))
    gv, gj = np.empty_like(d), np.empty_like(d)
    K.score_setup(d, v, jc, vc, Pv, Pj, gv, gj)
    for g, tau in enumerate(taus):
        lam_j, lam_v = lams(float(tau), 4, chs[0].wbar, dtbar)  # one value each (the strength is the same for all)
        bad = K.score_fits(d, w, jc, vc, Pv, Pj, gv, gj, float(lam_j[1]), float(lam_v[0]),
                           _stable(float(tau), dtbar), band, rhs, Z, r, tr[g])
        if bad >= 0:
            raise _singular(bad, t, 1)
        rss[:, g] = r.T
    return rss, tr


def _argmin_log(score: np.ndarray, lg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per column of ``score`` ``(G, n)`` over the grid ``lg`` ``(G,)`` (log strengths, evenly spaced): the grid
    index of the minimum ``(n,)`` and the minimum refined by a parabola through it and its neighbours (``log τ``)."""
    n = score.shape[1]
    j = np.argmin(score, axis=0)
    cols = np.arange(n)
    jj = np.clip(j, 1, len(lg) - 2)
    a, b, c = score[jj - 1, cols], score[jj, cols], score[jj + 1, cols]
    curv = a - 2.0 * b + c
    with np.errstate(divide="ignore", invalid="ignore"):
        off = np.where(curv > 0, 0.5 * (a - c) / curv, 0.0)
    inner = (j > 0) & (j < len(lg) - 1)
    return j, np.where(inner, lg[jj] + np.clip(off, -1.0, 1.0) * (lg[1] - lg[0]), lg[j])


def _choose(rss: np.ndarray, tr: np.ndarray, w: np.ndarray, taus: np.ndarray, exact: float,
            y: np.ndarray | None = None, dtbar: float = 1.0, half: int = LOCAL_HALF) -> np.ndarray:
    """The per-frame strength ``(n,)`` from the scores of :func:`_scores` of one channel, whose data (developed, for
    rotations) are ``y`` ``(n, 3)`` (``None``: no strength past the grid; see :func:`local_strength`)."""
    n = rss.shape[1]
    lg = np.log(taus)
    # the whole stretch's own choice: GCV over all its frames
    m_all = max(3.0 * float((w > 0).sum()), 1.0)
    R_all, T_all = rss.sum(axis=1), tr.sum(axis=1)
    whole = (R_all / m_all) / np.maximum(1.0 - T_all / m_all, 1e-9) ** 2
    _, log_all = _argmin_log(whole[:, None], lg)
    m = np.maximum(_window_sum(3.0 * (w > 0), half), 1.0)
    # running sums of non-negative terms: clamp the last-bit rounding that can leave a sum of zeros at -1e-30
    R, T = np.maximum(_window_sum(rss, half), 0.0), np.maximum(_window_sum(tr, half), 0.0)
    score = (R / m) / np.maximum(1.0 - T / m, 1e-9) ** 2
    j, log_tau = _argmin_log(score, lg)
    cols = np.arange(n)
    # a window's own minimum is noisy (a few hundred observations): it replaces the whole stretch's choice only as far
    # as it scores clearly better there than that choice does (by LOCAL_GAIN and more, fully from twice that)
    at_all = _interp_rows(score, lg, float(log_all[0]))
    gain = 1.0 - score[j, cols] / np.maximum(at_all, 1e-300)
    trust = np.clip((gain - LOCAL_GAIN) / LOCAL_GAIN, 0.0, 1.0)
    log_tau = log_all[0] + trust * (log_tau - log_all[0])
    implied = np.sqrt(R[j, cols] / np.maximum(m - T[j, cols], 1.0))
    log_tau = np.where(implied < exact, lg[0], log_tau)
    ones = _window_sum(np.ones(n), half)
    # where the camera stands still the smoothing may go past the grid (and the jerk cap), by the velocity term alone
    # (lams), which would lag motion next to where it applies: only frames whose every neighbour within ±2 half has
    # a still window get it, so that after the blend below it reaches no frame whose own window saw motion
    past = np.zeros(n)
    if y is not None and taus[-1] >= TAU_CAP * dtbar * (1.0 - 1e-9):
        still = _still(y, w, score[j, cols], m, half)
        if still.any():
            deep = _window_min(still.astype(np.float64), 2 * half) > 0.0
            past[deep] = math.log(TAU_MAX * dtbar) - log_tau[deep]
    for _ in range(2):
        log_tau = _window_sum(log_tau, half) / ones
        if past.any():
            past = _window_sum(past, half) / ones
    return np.exp(log_tau + past)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """The runs ``[a, c)`` of ``True`` in ``mask`` ``(n,)``, in order."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist(), strict=True))


def _sharpen(ch: Channel, est: np.ndarray, w: np.ndarray, t: np.ndarray, dtbar: float, tau: np.ndarray,
             coef: tuple[np.ndarray, np.ndarray], half: int = LOCAL_HALF) -> np.ndarray:
    """The per-frame strength ``tau`` ``(n,)`` (seconds) of :func:`_choose` with each of its ramps replaced by a
    step where the motion changes, if GCV prefers it.

    Windows of ``±half`` frames cannot see where inside them the motion changes, and the blend spreads the change
    further: where a shake stops and the camera stands still, the strength climbs from the shake's to the still camera's
    over some 400 frames, and the still frames next to the shake keep most of their noise. A ramp is a stretch where
    ``log τ`` changes by more than ``log RAMP`` within ``±2 half`` frames; its search region reaches ``2 half`` frames
    further either side, and must lie inside the recording with a plateau at either end (``log τ`` varying by at most
    ``PLATEAU log RAMP`` over those ``2 half`` frames): a step between two regimes of motion, not a strength that drifts
    along a steady one (on the odometry of tests/data/tf_example, whose chosen position strength climbs from 0.3 s to
    3 s over 350 frames of steady driving, a step made the positions 15 % worse). For every candidate frame ``b`` of the
    region (every ``STEP_STRIDE``-th, then each frame around the best), the region's strength becomes a step at ``b``
    from the strength at its start to that at its end (where the ramp had blended towards the other side; the region's
    own variation beyond either end's value stays), and the problem ``ch`` (positions, or the rotations developed along
    the pilot path) is fitted once from ``est`` at information ``w`` ``(n,)`` over the region and ``STEP_MARGIN`` frames
    of context either side; GCV over the region's frames scores it (residuals and the selected inverse's trace). The
    best step replaces the ramp when it beats the ramp's own GCV by more than the selection's chance gain, ``STEP_GAIN
    log(candidates) / m`` (``m`` the region's observations), moved ``STEP_SHIFT`` frames into the short side: GCV places
    a change to about ±3 frames (4498 to 4504 for a shake that stops at frame 4500, four seeds and both channels), and a
    still frame left at the shake's strength keeps all its noise, tens of times the error of its smoothed neighbours,
    while a shake frame given the still camera's strength loses only its own motion, about the error its segment has
    anyway. A constant strength (``inf``) and trajectories too short for a ramp are returned as they are."""
    n = len(t)
    span = 2 * half
    if n <= 2 * span + 4 or not np.all(np.isfinite(tau)):
        return tau
    lt = np.log(tau)
    change = np.zeros(n)
    change[span:n - span] = lt[2 * span:] - lt[:n - 2 * span]
    out = lt.copy()
    stepped = False
    for a, c in _runs(np.abs(change) > math.log(RAMP)):
        lo, hi = a - span, c + span
        if lo < 0 or hi > n or max(np.ptp(lt[lo:a]), np.ptp(lt[c:hi])) > PLATEAU * math.log(RAMP):
            continue
        region = _ramp_step(ch, est, w, t, dtbar, out, lo, hi, coef)
        if region is not None:
            out[lo:hi] = region
            tau = tau if stepped else tau.copy()
            tau[lo:hi] = np.exp(region)
            stepped = True
    return tau


def _ramp_step(ch: Channel, est: np.ndarray, w: np.ndarray, t: np.ndarray, dtbar: float, lt: np.ndarray, lo: int,
               hi: int, coef: tuple[np.ndarray, np.ndarray]) -> np.ndarray | None:
    """The step that replaces the ramp ``lt[lo:hi]`` of the log strengths ``lt`` ``(n,)`` (see :func:`_sharpen`),
    ``(hi - lo,)``, or ``None`` when it does not beat the ramp by the search's chance gain."""
    n = len(t)
    jc, vc = coef
    rising = bool(lt[hi - 1] > lt[lo])
    first, last = float(lt[lo]), float(lt[hi - 1])
    ramp = lt[lo:hi]
    s0, s1 = max(lo - STEP_MARGIN, 0), min(hi + STEP_MARGIN, n)
    sub = replace(ch, data=ch.data[s0:s1], w0=ch.w0[s0:s1])
    e_sub, w_sub, t_sub, c_sub = est[s0:s1], w[s0:s1], t[s0:s1], (jc[s0:s1], vc[s0:s1 - 1])
    r0, r1 = lo - s0, hi - s0
    w_reg = w_sub[r0:r1]
    m = max(3.0 * float((w_reg > 0).sum()), 4.0)
    frames = np.arange(lo, hi)

    def score(region: np.ndarray) -> float:
        prof = np.exp(np.concatenate([lt[s0:lo], region, lt[hi:s1]]))
        eps, L, d = _iso_step(sub, e_sub, w_sub, t_sub, lams(prof, s1 - s0, ch.wbar, dtbar), c_sub,
                              stable=_stable(prof, dtbar))
        Z = np.zeros_like(L)
        K.selinv_band(L, 3, Z)
        e = (d - eps)[r0:r1]
        return gcv(float(w_reg @ np.einsum("ni,ni->n", e, e)), float(3.0 * (w_reg @ Z[r0:r1, 0])), m)

    def step(b: int) -> np.ndarray:
        # each side takes its end's strength where the ramp had blended towards the other side; beyond that
        # (the region's own variation past either end's value) the ramp's strengths stay
        side = frames < b
        if rising:
            return np.where(side, np.minimum(ramp, first), np.maximum(ramp, last))
        return np.where(side, np.maximum(ramp, first), np.minimum(ramp, last))

    coarse = list(range(lo, hi + 1, STEP_STRIDE))
    b0 = coarse[int(np.argmin([score(step(b)) for b in coarse]))]
    fine = list(range(max(b0 - STEP_STRIDE + 1, lo), min(b0 + STEP_STRIDE, hi + 1)))
    scores = [score(step(b)) for b in fine]
    k = int(np.argmin(scores))
    if scores[k] < score(lt[lo:hi]) * (1.0 - STEP_GAIN * math.log(len(coarse) + len(fine)) / m):
        return step(min(max(fine[k] + (-STEP_SHIFT if rising else STEP_SHIFT), lo), hi))
    return None


def _still(y: np.ndarray, w: np.ndarray, curve: np.ndarray, m: np.ndarray, half: int) -> np.ndarray:
    """Frames ``(n,)`` whose window ``±half`` one constant explains: GCV of the window's weighted mean of ``y``
    ``(n, 3)`` (3 parameters; weights ``w`` ``(n,)``, ``m`` ``(n,)`` observations) against ``curve`` ``(n,)``, the
    window's GCV at its chosen strength, the constant winning unless the curve beats it by more than the margin
    ``1 + STILL_MARGIN log(m) / m``: twice the margin of :func:`_static_wins`, which judges a whole trajectory (the
    best of a window's strengths beats a constant by up to 4 % by chance on a few hundred observations)."""
    yc = y - (w @ y) / max(float(w.sum()), 1e-300)  # centred: the window sums below cancel less
    s0 = _window_sum(w, half)
    s1 = _window_sum(np.ascontiguousarray((w[:, None] * yc).T), half)
    s2 = _window_sum(w * np.einsum("ni,ni->n", yc, yc), half)
    rss = np.maximum(s2 - np.einsum("in,in->n", s1, s1) / np.maximum(s0, 1e-300), 0.0)
    const = (rss / m) / np.maximum(1.0 - 3.0 / m, 1e-9) ** 2
    return (s0 > 0) & (const <= curve * (1.0 + STILL_MARGIN * np.log(m) / m))


def _window_min(a: np.ndarray, half: int) -> np.ndarray:
    """Minima of ``a`` ``(n,)`` over the frames ``i - half .. i + half`` (cut short at the ends), in O(n): the
    van Herk / Gil-Werman running minimum over blocks of ``2 half + 1``."""
    n, width = len(a), 2 * half + 1
    blocks = -(-(n + 2 * half) // width)
    padded = np.full(blocks * width, np.inf)
    padded[half: half + n] = a
    rows = padded.reshape(blocks, width)
    ahead = np.minimum.accumulate(rows, axis=1).ravel()  # from each block's start
    behind = np.minimum.accumulate(rows[:, ::-1], axis=1)[:, ::-1].ravel()  # to each block's end
    return np.minimum(behind[:n], ahead[width - 1: width - 1 + n])


def _interp_rows(score: np.ndarray, lg: np.ndarray, x: float) -> np.ndarray:
    """``score`` ``(G, n)`` interpolated linearly in ``lg`` at ``x`` for every column ``(n,)``."""
    k = int(np.clip(np.searchsorted(lg, x) - 1, 0, len(lg) - 2))
    f = (x - lg[k]) / (lg[k + 1] - lg[k])
    return (1.0 - f) * score[k] + f * score[k + 1]


def local_strength(ch: Channel, est: np.ndarray, w: np.ndarray, t: np.ndarray, dtbar: float, taus: np.ndarray,
                   exact: float, half: int = LOCAL_HALF) -> np.ndarray:
    """The strength ``(n,)`` (seconds) of every frame of ``ch``, chosen by local GCV around ``est`` (a pilot fit).

    For each strength of ``taus`` (the grid), one fit from ``est`` at information ``w`` ``(n,)`` (the pilot's robust
    weights times the frames' information; rotations on the developed path) gives each frame's weighted squared
    residual ``r_i`` and its share of the smoother's trace ``h_i`` (the diagonal of the hat matrix, from the selected
    inverse). Around each frame ``i``, over the frames ``j`` within ``±half``: ``GCV_i(τ) = (Σ r_j / m_i) /
    (1 − Σ h_j / m_i)²`` (``m_i`` three observations per frame that counts), minimised over the grid and refined by a
    parabola in ``log τ``. That window's choice replaces the choice of GCV over all the frames only as far as it
    scores better than it there: not below a gain of ``LOCAL_GAIN``, fully from twice that (a window of a few
    hundred observations has a noisy minimum; on a recording whose motion does not change, the whole recording's
    choice is the better estimate). Where the noise the best fit implies, ``sqrt(Σ r / (m − Σ h))``, is below
    ``exact`` the data are taken as exact and the weakest strength is used. Frames whose every neighbour within
    ``±2 half`` has a still window (:func:`_still`: one constant explains it as well as the curve) get ``TAU_MAX``
    frame spacings when the grid reaches ``TAU_CAP``: past the jerk cap by the velocity term alone (:func:`lams`).
    The choice is then blended: ``log τ`` averaged twice over ``±half`` frames (a triangular window), so the
    strength follows the motion smoothly, and where it climbs or falls steeply (a ramp) the ramp becomes a step
    where the motion changes, if GCV prefers it (:func:`_sharpen`). Rotations are scored on the data developed
    along ``est`` (:func:`_developed`).
    """
    if ch.kind == "rot":
        ch, est = _developed(ch, est)
    coef = coefficients(t)
    rss, tr = _scores([ch], [est], w, t, dtbar, taus, coef)
    return _sharpen(ch, est, w, t, dtbar, _choose(rss[0], tr, w, taus, exact, ch.data, dtbar, half), coef, half)


def _static_wins(ch: Channel, est: np.ndarray, w: np.ndarray, t: np.ndarray, dtbar: float, tau: np.ndarray,
                 coef: tuple[np.ndarray, np.ndarray] | None = None) -> bool:
    """Whether one constant pose explains all the frames of ``ch`` better than the curve at the per-frame strengths
    ``tau``: GCV of the constant (3 parameters) against GCV of the curve (scored as in :func:`_scores`), the constant
    winning unless the curve beats it by more than a BIC-like margin ``1 + 3 log(m) / m``. Judged on the whole
    trajectory, so the decision holds for every frame it is applied to."""
    m = max(3.0 * float((w > 0).sum()), 4.0)
    static = _static_terms(ch, est, w)
    if ch.kind == "rot":
        ch, est = _developed(ch, est)
    eps, L, d = _iso_step(ch, est, w, t, lams(tau, len(t), ch.wbar, dtbar), coef, stable=_stable(tau, dtbar))
    Z = np.zeros_like(L)
    K.selinv_band(L, 3, Z)
    e = d - eps
    curve = (float(w @ np.einsum("ni,ni->n", e, e)), float(3.0 * (w @ Z[:, 0])))
    return gcv(*static, m) <= gcv(*curve, m) * (1.0 + 3.0 * math.log(m) / m)


def _gross(q: np.ndarray, t: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Frames more than 90° from every prediction their valid neighbours make, and those predictions.

    Each valid frame is predicted from its valid neighbours at constant angular velocity: by SLERP between the
    previous and the next, and by extrapolation from the two before and from the two after. A frame far from all
    three (``GROSS`` radians) disagrees with its neighbours by more than the linearised fit can handle: near π the
    smoothing penalty on ``log(X_{k+1} ⊗ X_k*)`` saturates (the angle cannot exceed π), so a frame the fit starts
    at, or is pulled to in an unweighted first step, can hold the curve there and push its neighbours out as
    outliers instead. Such a frame starts from its closest prediction with weight 0; after the first step its
    weight comes from its residual like every frame's. Returns ``(mask (n,), start quats (n, 4))``.
    """
    vi = np.flatnonzero(valid)
    start = q.copy()
    mask = np.zeros(len(q), dtype=bool)
    if len(vi) < 4:
        return mask, start
    qv, tv = q[vi], t[vi]
    if _surely_near(qv, tv):
        return mask, start

    def along(a: np.ndarray, b: np.ndarray, s: np.ndarray) -> np.ndarray:
        # a ⊗ (a* ⊗ b)^s along the shorter arc (s outside [0, 1] extrapolates)
        rel = Q.canonical(Q.multiply(Q.conjugate(a), b))
        return Q.multiply(a, Q.power(rel, s))

    m = len(vi)
    preds = np.full((3, m, 4), np.nan)
    preds[0, 1:-1] = along(qv[:-2], qv[2:], (tv[1:-1] - tv[:-2]) / (tv[2:] - tv[:-2]))
    preds[1, 2:] = along(qv[:-2], qv[1:-1], (tv[2:] - tv[:-2]) / (tv[1:-1] - tv[:-2]))
    preds[2, :-2] = along(qv[2:], qv[1:-1], (tv[2:] - tv[:-2]) / (tv[2:] - tv[1:-1]))
    ang = np.full((3, m), np.inf)
    have = ~np.isnan(preds[..., 0])
    ang[have] = Q.angle_between(preds[have], np.broadcast_to(qv, (3, m, 4))[have])
    best = np.argmin(ang, axis=0)
    far = ang[best, np.arange(m)] > GROSS
    mask[vi[far]] = True
    start[vi[far]] = preds[best[far], np.flatnonzero(far)]
    return mask, start


def _angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation angles ``angle(a* ⊗ b)`` ``(k,)`` in ``[0, π]`` of quaternions ``a``, ``b`` ``(k, 4)`` (any norm), by
    numpy (``2 atan2(|v|, |w|)``), for :func:`_surely_near`'s bound."""
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    w = np.einsum("ki,ki->k", a, b)
    v = a[:, :1] * b[:, 1:] - b[:, :1] * a[:, 1:] - np.cross(a[:, 1:], b[:, 1:])
    return 2.0 * np.arctan2(np.linalg.norm(v, axis=1), np.abs(w))


def _surely_near(qv: np.ndarray, tv: np.ndarray) -> bool:
    """True when :func:`_gross` would find no frame: an upper bound of every frame's distance to one of its
    predictions is below ``GROSS`` (by 1e-6 rad, far beyond the rounding of either computation). The prediction
    ``a ⊗ (a* ⊗ b)^s`` is at most ``|s| angle(a, b)`` from ``a`` (the geodesic of SO(3)), so by the triangle
    inequality at most ``|s| angle(a, b) + angle(a, q_i)`` from frame ``i``. Bounded by numpy, so a path without
    gross frames (nearly every path) does not compile the quaternion kernels the predictions take (a first run's
    compile time); any doubt (times not increasing, non-finite factors, a bound near ``GROSS``) returns False and the
    exact test decides.
    """
    m = len(qv)
    if not (np.all(np.isfinite(qv)) and np.all(np.diff(tv) > 0.0)):
        return False
    with np.errstate(all="ignore"):
        th1 = _angles(qv[:-1], qv[1:])  # neighbours: th1[k] = angle(q_k, q_{k+1})
        th2 = _angles(qv[:-2], qv[2:])  # second neighbours
        h = np.diff(tv)
        bound = np.full((3, m), np.inf)
        # SLERP between the previous and the next frame: from q_{i-1}, s = (t_i - t_{i-1}) / (t_{i+1} - t_{i-1})
        bound[0, 1:-1] = np.abs(h[:-1] / (tv[2:] - tv[:-2])) * th2 + th1[:-1]
        # from the two before: from q_{i-2} along (q_{i-2}, q_{i-1}), s = (t_i - t_{i-2}) / (t_{i-1} - t_{i-2})
        bound[1, 2:] = np.abs((tv[2:] - tv[:-2]) / h[:-1]) * th1[:-1] + th2
        # from the two after: from q_{i+2} along (q_{i+2}, q_{i+1}), s = (t_{i+2} - t_i) / (t_{i+2} - t_{i+1})
        bound[2, :-2] = np.abs((tv[2:] - tv[:-2]) / h[1:]) * th1[1:] + th2
        best = np.where(np.isnan(bound), np.inf, bound).min(axis=0)
    return bool(np.all(best <= GROSS - 1e-6))


def _posterior(pb: Problem, st: State, taus: tuple[Strength, Strength]) -> np.ndarray:
    """Posterior covariance ``(n, 6, 6)`` (rotation block, position block) at the final weights: the diagonal
    blocks of the inverse normal equations (exact Jacobians; for positions the scalar system, whose inverse is the
    same on each axis) times the squared robust noise scale; past ``STABLE_PAST`` spacings factored by Givens QR
    (:func:`_stable`)."""
    n = len(pb.t)
    cov = np.zeros((n, 6, 6))
    w = st.u * pb.rot.w0
    _, L, _ = _gn_step(pb.rot, st.X, w, pb.t, taus[0], pb.dtbar, stable=_stable(taus[0], pb.dtbar))
    Z = np.zeros_like(L)
    K.selinv_band(L, K.P, Z)
    del L
    blocks = np.empty((n, 3, 3))
    K.diag_blocks(Z, blocks)
    del Z
    cov[:, :3, :3] = blocks * st.sig_r**2
    del blocks
    w = st.u * pb.pos.w0
    if np.ndim(taus[1]) == 0 and math.isinf(float(taus[1])):
        zp = np.full(n, 1.0 / float(w.sum()))
    else:
        _, Lp, _ = _iso_step(pb.pos, st.x, w, pb.t, lams(taus[1], n, pb.pos.wbar, pb.dtbar), pb.coefficients(),
                             stable=_stable(taus[1], pb.dtbar))
        Zp = np.zeros_like(Lp)
        K.selinv_band(Lp, 3, Zp)
        zp = Zp[:, 0]
    for a in range(3):
        cov[:, 3 + a, 3 + a] = zp * st.sig_p**2
    return cov


@dataclass(frozen=True)
class Fit:
    """A block's fit: its state, the per-frame strengths ``(n,)`` (rotation, position; seconds, inf: constant) and
    the posterior covariance ``(n, 6, 6)`` (``None`` when not asked for)."""

    st: State
    tau_r: np.ndarray
    tau_p: np.ndarray
    cov: np.ndarray | None


def _pilot(pb: Problem, X0: np.ndarray, max_iter: int) -> tuple[Problem, State, np.ndarray]:
    """The pilot fit the strengths are scored from: robust IRLS at ``PILOT`` frame spacings (``PILOT_ITERS`` Huber
    iterations, then one step at their Tukey weights), with the rotations developed into R³ (:func:`_developed`:
    ``θ_k = Σ_{j<k} log(X0_{j+1} ⊗ X0_j*)`` of the start path ``X0`` ``(n, 4)``), so the pilot is a linear problem
    like the positions', solved by the scalar system. To first order the developed data are the path plus each frame's
    own residual (the sum of steps telescopes), so the residuals, robust weights and strengths come out as on the
    group; the frames that start rejected (``_gross``) stay rejected. Returns the developed problem, the pilot's state
    in it and the pilot path back on the group ``(n, 4)``: each start frame moved by its residual,
    ``exp(θ̂_k − θ_k) ⊗ X0_k``."""
    n = len(pb.t)
    y = _develop(X0)
    keep = pb.valid if pb.start is None else pb.start > 0
    lin = replace(pb, rot=replace(pb.rot, kind="pos", data=y), valid=keep, start=None)
    st = State(y.copy(), np.ascontiguousarray(pb.pos.data).copy(), keep.astype(np.float64), np.zeros(n))
    pilot = irls(lin, (PILOT * pb.dtbar, PILOT * pb.dtbar), st, min(max_iter, PILOT_ITERS + 1), PILOT_ITERS)
    return lin, pilot, _undevelop(lin, X0, pilot.X)


def _fit_block(pb: Problem, taus: tuple[float, float] | None, taus_grid: np.ndarray, max_iter: int,
               whole: bool, covariance: bool = True) -> Fit:
    """The spline fit of one block (or of the whole trajectory, ``whole``): from the data (gross frames from their
    neighbours' prediction, with weight 0 at first; frames without data from their nearest frame with data), IRLS at
    the strengths ``taus``, or at per-frame strengths chosen by local GCV around a pilot fit."""
    valid = pb.valid
    n = len(pb.t)
    gross, X0 = _gross(pb.rot.data, pb.t, valid)
    if gross.any():
        pb = replace(pb, start=(valid & ~gross).astype(np.float64))
    near = np.flatnonzero(valid)[nearest(pb.t[valid], pb.t)]
    st = State(np.ascontiguousarray(X0[near]), np.ascontiguousarray(pb.pos.data[near]), valid.astype(float),
               np.zeros(n))
    if taus is not None:
        st = irls(pb, taus, st, max_iter)
        chosen: tuple[Strength, Strength] = taus
    else:
        lin, pilot, X_pilot = _pilot(pb, st.X, max_iter)
        # the strengths are scored on the data developed along the pilot path, not along the start path (the raw
        # data): developing noisy steps adds their commutators, a random walk (0.2° over 1,000 frames at 1° of
        # noise) that a constant cannot follow, so still stretches would look as if they moved
        rot_dev, theta = _developed(pb.rot, X_pilot)
        chs, ests = [rot_dev, pb.pos], [theta, pilot.x]
        ws = [pilot.u * ch.w0 for ch in chs]
        exacts = [EXACT * f / FLOOR_STEP for f in pb.floors]
        if np.array_equal(ws[0], ws[1]) and chs[0].wbar == chs[1].wbar:  # no covariance: one factorisation
            rss, tr = _scores(chs, ests, ws[0], pb.t, pb.dtbar, taus_grid, pb.coefficients())
            scored = [(rss[0], tr), (rss[1], tr)]
        else:
            scored = []
            for k in range(2):
                rss, tr = _scores([chs[k]], [ests[k]], ws[k], pb.t, pb.dtbar, taus_grid, pb.coefficients())
                scored.append((rss[0], tr))
        per: list[Strength] = []
        for k in range(2):
            tau = _choose(scored[k][0], scored[k][1], ws[k], taus_grid, exacts[k], chs[k].data, pb.dtbar)
            tau = _sharpen(chs[k], ests[k], ws[k], pb.t, pb.dtbar, tau, pb.coefficients())
            if whole and _static_wins((pb.rot, pb.pos)[k], (X_pilot, pilot.x)[k], ws[k], pb.t, pb.dtbar, tau,
                                      pb.coefficients()):
                per.append(math.inf)
            else:
                per.append(tau)
        del scored
        chosen = (per[0], per[1])
        if gross.any():
            # frames far from every prediction: their weights must come from their residuals on the group
            st = irls(pb, chosen, replace(pilot, X=X_pilot), max_iter)
        else:
            # the robust weights by IRLS on the developed path (linear, cheap), then the exact fit at those weights
            hub = irls(lin, chosen, pilot, max_iter, until_weights=True)
            st = irls(pb, chosen, State(_undevelop(lin, st.X, hub.X), hub.x, hub.u, hub.z, hub.sig_r, hub.sig_p,
                                        hub.iterations), max_iter, weights=(hub.u, hub.z))
    cov = _posterior(pb, st, chosen) if covariance else None
    full = [np.full(n, float(c)) if np.ndim(c) == 0 else np.asarray(c, np.float64) for c in chosen]
    return Fit(st, full[0], full[1], cov)


def smooth_spline(traj: Trajectory, taus: tuple[float, float] | None, base_w: np.ndarray, loss: str, tol: float,
                  max_iter: int, out_times: np.ndarray | None, covariance: bool = True) -> MethodOutput:
    """The spline method on ``traj`` (frames with ``base_w > 0`` carry data) at strengths ``taus`` (or chosen per
    frame by local GCV when ``None``), resampled at ``out_times`` when given.

    Up to ``BLOCK`` frames are fitted at once. Longer trajectories are fitted block by block, each block of
    ``BLOCK`` frames with ``MARGIN`` frames of context on either side (its own data, weights and strengths there),
    keeping the block's own frames, and crossfading two blocks' fits over ``SEAM`` frames either side of where they
    meet (:func:`_crossfade`). The fit's influence decays as ``exp(−t / 2τ)`` for the jerk term (``τ`` at most
    ``TAU_CAP`` frames: 300) and as ``exp(−t / (τ / 10))`` for the velocity term (``τ`` at most ``TAU_MAX``
    frames: 300), so ``MARGIN`` frames from its block's edge (e^-10 of either) a fit is that of the whole trajectory
    but for the block's own robust scale and strengths; the memory the fit needs stays that of one block."""
    n = len(traj)
    if n < 3:
        return smooth_short(traj, taus, base_w, out_times)
    q_in = np.ascontiguousarray(Q.unwrap(traj.quats.astype(np.float64)))
    work = traj.replace(world_from_cam=Pose(q_in, traj.positions))
    p_in = np.ascontiguousarray(traj.positions, dtype=np.float64)
    g = _globals(work, q_in, base_w)
    if taus is not None:
        cap = TAU_MAX * g.dtbar
        taus = (min(taus[0], cap), min(taus[1], cap))
    taus_grid = grid(float(g.t[-1] - g.t[0]), g.dtbar)
    X = np.empty((n, 4))
    x = np.empty((n, 3))
    u = np.empty(n)
    z = np.empty(n)
    tau_r = np.empty(n)
    tau_p = np.empty(n)
    cov = np.empty((n, 6, 6)) if covariance else None
    iterations = 0
    converged = True
    tail: tuple | None = None  # the previous block's fit over the next seam's crossfade
    for b0 in range(0, n, BLOCK):
        b1 = min(b0 + BLOCK, n)
        lo, hi = max(b0 - MARGIN, 0), min(b1 + MARGIN, n)
        if hi - lo < 3:
            lo = max(hi - 3, 0)
        pb = _problem(g, q_in, p_in, base_w, slice(lo, hi), loss, tol)
        fit = _fit_block(pb, taus, taus_grid, max_iter, whole=(lo == 0 and hi == n), covariance=covariance)
        keep = slice(b0 - lo, b1 - lo)
        X[b0:b1], x[b0:b1], u[b0:b1], z[b0:b1] = fit.st.X[keep], fit.st.x[keep], fit.st.u[keep], fit.st.z[keep]
        tau_r[b0:b1], tau_p[b0:b1] = fit.tau_r[keep], fit.tau_p[keep]
        if cov is not None and fit.cov is not None:
            cov[b0:b1] = fit.cov[keep]
        if tail is not None:  # crossfade the two blocks' fits over ±SEAM frames around b0
            zone = slice(b0 - SEAM, min(b0 + SEAM, n))
            mine = slice(zone.start - lo, zone.stop - lo)
            here = (fit.st.X[mine], fit.st.x[mine], fit.tau_r[mine], fit.tau_p[mine],
                    None if fit.cov is None else fit.cov[mine])
            _crossfade(tail, here, X, x, tau_r, tau_p, cov, zone)
        tail = None
        if b1 < n:
            zone = slice(b1 - SEAM, min(b1 + SEAM, n))
            mine = slice(zone.start - lo, zone.stop - lo)
            tail = (fit.st.X[mine].copy(), fit.st.x[mine].copy(), fit.tau_r[mine].copy(), fit.tau_p[mine].copy(),
                    None if fit.cov is None else fit.cov[mine].copy())
        iterations += fit.st.iterations
        converged = converged and fit.st.converged
        del fit, pb
    valid = base_w > 0
    out = traj.replace(world_from_cam=Pose(Q.unwrap(X), x), covariance=cov)
    if out_times is not None:
        out = resample(out, out_times)
    # the noise as reported: the robust scale of the final residuals, without the floors the fit works with
    _, sig_r, sig_p = joint_z(X, x, q_in, p_in, g.wr, g.wp, valid)
    return MethodOutput(
        out, _typical(tau_r), _typical(tau_p), np.flatnonzero((z > OUTLIER_Z) & valid), u,
        noise(sig_r, sig_p, g.wr, g.wp, valid, g.unit if traj.covariance is not None else None), iterations,
        converged, np.column_stack([tau_r, tau_p]),
    )


def _crossfade(before: tuple, after: tuple, X: np.ndarray, x: np.ndarray, tau_r: np.ndarray, tau_p: np.ndarray,
               cov: np.ndarray | None, zone: slice) -> None:
    """Blend two blocks' fits over the frames ``zone`` (``before``: the earlier block's, ``after``: the later one's;
    each ``(X, x, tau_r, tau_p, cov)`` over the zone) into the outputs: weights rising smoothly from 0 to 1
    (``3s² − 2s³``) from the earlier fit to the later, SLERP for the rotations, linear for positions and covariances,
    geometric for the strengths. Two fits of the same frames differ by a small share of their own error (each block
    has its own robust scale and strengths); the blend leaves no step where one block's frames end."""
    m = zone.stop - zone.start
    s = (np.arange(m) + 0.5) / m
    wgt = s * s * (3.0 - 2.0 * s)
    qa, qb = before[0][:m], after[0][:m]
    rel = Q.canonical(Q.multiply(Q.conjugate(qa), qb))
    X[zone] = Q.multiply(qa, Q.power(rel, wgt))
    x[zone] = (1.0 - wgt)[:, None] * before[1][:m] + wgt[:, None] * after[1][:m]
    tau_r[zone] = np.exp((1.0 - wgt) * np.log(before[2][:m]) + wgt * np.log(after[2][:m]))
    tau_p[zone] = np.exp((1.0 - wgt) * np.log(before[3][:m]) + wgt * np.log(after[3][:m]))
    if cov is not None and before[4] is not None and after[4] is not None:
        cov[zone] = (1.0 - wgt)[:, None, None] * before[4][:m] + wgt[:, None, None] * after[4][:m]


def _typical(tau: np.ndarray) -> float:
    """The strength reported as one number: the median of the per-frame strengths (inf when all are)."""
    return float(np.median(tau))


def smooth_short(traj: Trajectory, taus: tuple[float, float] | None, base_w: np.ndarray,
                 out_times: np.ndarray | None) -> MethodOutput:
    """One or two frames: too short to smooth (nothing to fit a curve's acceleration to); kept as they are."""
    out = traj.replace(world_from_cam=Pose(Q.unwrap(traj.quats.astype(np.float64)), traj.positions))
    if out_times is not None:
        out = _resample_short(out, out_times)
    return MethodOutput(out, taus[0] if taus else 0.0, taus[1] if taus else 0.0, np.zeros(0, np.int64), base_w > 0)


def resample(smoothed: Trajectory, t_out: np.ndarray) -> Trajectory:
    """The smoothed frames resampled at ``t_out`` by C2 curves through them (:class:`posekit.interp.RotationSpline`,
    natural cubic :class:`posekit.interp.PositionCurve`); the covariance of the nearest frame goes along."""
    from ..interp import PositionCurve, RotationSpline

    t = smoothed.timestamps
    q = RotationSpline(t, smoothed.quats, extrapolate=True)(t_out)
    p = PositionCurve(t, smoothed.positions, kind="natural", extrapolate=True)(t_out)
    cov = None if smoothed.covariance is None else smoothed.covariance[nearest(t, t_out)]
    return Trajectory(t_out, Pose(Q.unwrap(q.astype(np.float64)), p), covariance=cov)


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
