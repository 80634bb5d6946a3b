"""The ``"spline"`` method of :func:`posekit.smooth.smooth` (internal): a robust penalised fit on SO(3) × R³.

The unknowns are the smoothed poses ``X_k`` at the frame times ``t_k``. Rotation and position each minimise

``E = Σ_i ρ(z_i) + λ_j Σ_k |α_{k+1} − α_k|² / h̃_k + λ_v Σ_k |ω_k|² h_k``

(the data residual ``d_i = log(R_i ⊗ X_i*)``, world frame, weighted by the frame's information; the discrete
angular velocity ``ω_k = log(X_{k+1} ⊗ X_k*) / h_k`` and acceleration ``α_k = (ω_k − ω_{k−1}) / h̄_k``), by
Gauss-Newton with exact SO(3) Jacobians inside iteratively reweighted least squares (:func:`irls`), each step a
banded Cholesky solve in linear time (:mod:`posekit.smooth._kernels`). Position is the same fit in R³. The
strength is chosen by GCV (:mod:`posekit.smooth.strength`), alternated with IRLS until the choice settles.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from .. import quat as Q
from ..errors import PosekitError
from ..pose import Pose
from ..sync import nearest
from ..trajectory import Trajectory
from . import _kernels as K
from .result import MethodOutput
from .robust import OUTLIER_Z, contrast, information, joint_z, mahalanobis, noise, robust_weights, scale
from .strength import GCV_FRAMES, chunks, select_tau, static_wins

__all__ = ["Channel", "Problem", "State", "terms", "irls", "smooth_spline", "TAU_CAP", "HUBER_ITERS"]

VEL_FACTOR = 10.0  # the velocity term's time constant is strength / VEL_FACTOR
HUBER_ITERS = 15  # cap on the Huber iterations before the Tukey weights are fixed
FLOOR_STEP = 0.05  # residual scales below this share of the median frame-to-frame motion count as this
FLOOR_ROT = 1e-6  # rad, absolute floor
FLOOR_POS = 1e-8  # times the extent of the positions, absolute floor
TAU_CAP = 50.0  # strengths are capped at this many frame spacings (conditioning)
EXACT = 1e-3  # data whose GCV noise is below this share of the median frame-to-frame motion are exact
MIN_SPACING = 0.25  # the penalty treats closer frames as this share of the median spacing apart
GROSS = 0.5 * math.pi  # a frame further than this from every prediction of its neighbours starts rejected
GCV_PASSES = 4  # strength choice and IRLS alternate at most this many times
GCV_MAX_ITER = 12  # IRLS iterations per pass while the strength is being chosen


@dataclass(frozen=True)
class Channel:
    """One half of the problem (rotation on SO(3) or position in R³) with its data and information."""

    kind: str  # "rot" or "pos"
    data: np.ndarray  # (n, 4) unit quaternions or (n, 3) positions
    W0: np.ndarray  # (n, 3, 3) information without robust weights
    wbar: float  # mean scalar information over valid frames

    def part(self, sl: slice) -> Channel:
        return replace(self, data=self.data[sl], W0=self.W0[sl])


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
    unit: tuple[float, float] = (1.0, 1.0)  # the information is W0 times this (robust.information)
    start: np.ndarray | None = None  # (n,) weights every IRLS pass starts from (default: valid)

    def part(self, sl: slice) -> Problem:
        """The same problem on the frames ``sl`` (strength selection scores chunks of long trajectories)."""
        return replace(self, rot=self.rot.part(sl), pos=self.pos.part(sl), t=self.t[sl], valid=self.valid[sl],
                       start=None if self.start is None else self.start[sl])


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


def _lams(tau: float, wbar: float, dtbar: float) -> tuple[float, float]:
    # λ_j = τ⁶ w̄ / Δt and λ_v = (τ/10)² w̄ / Δt: on evenly weighted data the transfer function is then
    # H(ω) = 1 / (1 + (ω τ / 10)² + (ω τ)⁶) (the jerk penalty's ω⁶ against the data's weight w̄ / Δt per second)
    return tau**6 * wbar / dtbar, (tau / VEL_FACTOR) ** 2 * wbar / dtbar


def _gn_step(
    ch: Channel, est: np.ndarray, W: np.ndarray, t: np.ndarray, tau: float, dtbar: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One Gauss-Newton step: returns ``(eps (3n,), L band, d (n, 3))``.

    ``tau = inf`` fits one constant pose (the weighted mean): ``L`` is then the Cholesky factor of ``Σ Wᵢ``
    repeated on every frame's diagonal block (so the selected inverse gives ``(Σ Wᵢ)⁻¹`` everywhere).
    """
    n = est.shape[0]
    if math.isinf(tau):
        return _mean_step(ch, est, W)
    v, A, B, d = terms(ch, est)
    lam_j, lam_v = _lams(tau, ch.wbar, dtbar)
    band = np.zeros((3 * n, K.P + 1))
    rhs = np.zeros(3 * n)
    K.assemble(v, A, B, d, W, t, lam_j, lam_v, band, rhs)
    bad = K.cholesky_band(band, K.P)
    if bad >= 0:
        k = bad // 3
        lo, hi = max(k - 3, 0), min(k + 4, n)
        h = float(np.diff(t[lo:hi]).min()) if hi - lo > 1 else float("nan")
        raise PosekitError(
            f"smooth: the normal equations are singular near frame {k} (t = {float(t[k]):.9g} s): too little data "
            f"there, or timestamps too close together for the strength (closest spacing {h:.3g} s)"
        )
    K.solve_band(band, K.P, rhs)
    return rhs, band, d


def _mean_step(ch: Channel, est: np.ndarray, W: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
    band = np.zeros((3 * n, K.P + 1))
    for a in range(3):
        for b in range(a + 1):
            band[a::3, a - b] = Lc[a, b]
    return np.ascontiguousarray(eps.reshape(-1)), band, d


def _update(ch: Channel, est: np.ndarray, eps: np.ndarray) -> np.ndarray:
    e = eps.reshape(-1, 3)
    if ch.kind == "rot":
        out = np.empty_like(est)
        K.apply_step(est, np.ascontiguousarray(e), 1.0, out)
        return out
    return est + e


def _fit_terms(ch: Channel, est: np.ndarray, W: np.ndarray, t: np.ndarray, tau: float,
               dtbar: float) -> tuple[float, float]:
    """Weighted residual sum of squares and trace of the smoother matrix of one GN step at strength ``tau``."""
    eps, L, d = _gn_step(ch, est, W, t, tau, dtbar)
    if math.isinf(tau):
        # d is relative to the common reference; the fit is the reference moved by the weighted mean of d
        mean = np.linalg.solve(W.sum(axis=0), np.einsum("nij,nj->i", W, d))
        e = d - mean
        return float(np.einsum("ni,nij,nj->", e, W, e)), 3.0
    Z = np.zeros_like(L)
    K.selinv_band(L, K.P, Z)
    return K.fit_terms(d, eps, W, Z)


def irls(pb: Problem, taus: tuple[float, float], st: State, max_iter: int) -> State:
    """IRLS at fixed strengths ``taus`` (rotation, position; seconds) from the path of ``st``, at most
    ``max_iter`` iterations. ``tukey``: Huber IRLS to convergence (a convex problem; at most ``HUBER_ITERS``
    iterations), then Tukey weights computed once from the Huber residuals and kept while Gauss-Newton finishes
    (a one-step redescending estimator: a rejected frame cannot keep itself rejected through the gap its
    rejection opens)."""
    rot, pos, t, valid, loss = pb.rot, pb.pos, pb.t, pb.valid, pb.loss
    X, x = st.X, st.x
    # every pass starts unweighted (but for the gross frames, see _gross): no rejection carried over from another
    # strength
    u = valid.astype(np.float64) if pb.start is None else pb.start.copy()
    phase = "huber" if loss in ("tukey", "huber") else loss
    converged = False
    z_used = np.zeros(len(t))
    sig_r = sig_p = 1.0
    it = 0
    huber_it = 0
    for it in range(max_iter):  # noqa: B007 - `it` counts the iterations reported
        Wr = np.ascontiguousarray(u[:, None, None] * rot.W0)
        Wp = np.ascontiguousarray(u[:, None, None] * pos.W0)
        eps_r, _, _ = _gn_step(rot, X, Wr, t, taus[0], pb.dtbar)
        X = _update(rot, X, eps_r)
        eps_p, _, _ = _gn_step(pos, x, Wp, t, taus[1], pb.dtbar)
        x = _update(pos, x, eps_p)
        step = max(float(np.abs(eps_r).max(initial=0.0)), float(np.abs(eps_p).max(initial=0.0)) / pb.pos_scale)
        if phase == "fixed":
            if step < pb.tol:
                converged = True
                break
            continue
        d_r = np.empty((len(t), 3))
        K.data_residuals(X, rot.data, d_r)
        s_r = mahalanobis(d_r, rot.W0)
        s_p = mahalanobis(pos.data - x, pos.W0)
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
        if loss == "tukey" and phase == "huber" and (settled or huber_it >= HUBER_ITERS):
            u = robust_weights(z, "tukey")
            u[~valid] = 0.0
            phase = "fixed"
            continue
        if step < pb.tol and du < 1e-3:
            converged = True
            break
    return State(X, x, u, z_used, sig_r, sig_p, st.iterations + it + 1, converged)


def _problem(traj: Trajectory, base_w: np.ndarray, loss: str, tol: float) -> Problem:
    """The spline problem of ``traj`` (unwrapped float64 quaternions) with frame weights ``base_w``."""
    t_in = traj.timestamps
    n = len(t_in)
    q = np.ascontiguousarray(traj.quats)
    p = np.ascontiguousarray(traj.positions.astype(np.float64))
    Wr0, Wp0, unit = information(traj, base_w)
    valid = base_w > 0
    wr_bar = float(np.mean(np.trace(Wr0[valid], axis1=1, axis2=2))) / 3
    wp_bar = float(np.mean(np.trace(Wp0[valid], axis1=1, axis2=2))) / 3
    tv = t_in[valid]
    # typical spacing of the frames that carry data: the median, so that a gap in the recording does not count
    dtbar = float(np.median(np.diff(tv))) if len(tv) > 1 else float(t_in[-1] - t_in[0]) / (n - 1)
    # the penalty's time axis: spacings below a quarter of the typical one count as that (near-duplicate
    # timestamps would otherwise make the difference quotients, and the normal equations, blow up)
    t = np.concatenate([[0.0], np.cumsum(np.maximum(np.diff(t_in), MIN_SPACING * dtbar))]) + t_in[0]
    extent = float(np.ptp(p[valid], axis=0).max()) if valid.any() else 0.0
    # scale floors: a small share of the typical motion between frames (noise-free data must not make the
    # curve's own small bias look like outliers), and never below a tiny absolute level
    step_r = np.empty((n, 3))
    K.data_residuals(np.ascontiguousarray(q[np.r_[0, 0 : n - 1]]), q, step_r)
    med_r = float(np.median(np.linalg.norm(step_r[1:], axis=1)))
    med_p = float(np.median(np.linalg.norm(np.diff(p, axis=0), axis=1)))
    floors = (
        max(FLOOR_STEP * med_r, FLOOR_ROT) * math.sqrt(wr_bar),
        max(FLOOR_STEP * med_p, FLOOR_POS * max(extent, 1e-3)) * math.sqrt(wp_bar),
    )
    return Problem(Channel("rot", q, Wr0, wr_bar), Channel("pos", p, Wp0, wp_bar), t, valid, dtbar, floors,
                   max(extent, 1e-9), loss, tol, unit)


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


def _choose_taus(pb: Problem, st0: State, max_iter: int) -> tuple[State, tuple[float, float]]:
    """Strengths by GCV alternated with IRLS (at most ``GCV_PASSES`` passes), then the final IRLS at them."""
    n, dtbar = len(pb.t), pb.dtbar
    duration = float(pb.t[-1] - pb.t[0])
    lo, hi = 0.3 * dtbar, min(max(10.0 * duration, 2 * dtbar), TAU_CAP * dtbar)
    taus = (1.5 * dtbar, 1.5 * dtbar)
    whole = n <= GCV_FRAMES
    subs = [(pb.part(sl), State(st0.X[sl], st0.x[sl], st0.u[sl], st0.z[sl])) for sl in chunks(n)]
    done = False
    iters = 0
    for _outer in range(GCV_PASSES):
        passes = [irls(sp, taus, ss, min(max_iter, GCV_MAX_ITER)) for sp, ss in subs]
        iters += sum(ps.iterations - ss.iterations for ps, (_, ss) in zip(passes, subs, strict=True))
        subs = [(sp, ps) for (sp, _), ps in zip(subs, passes, strict=True)]
        new = []
        for k in range(2):
            fits = []
            for sp, ss in subs:
                ch = (sp.rot, sp.pos)[k]
                fits.append((ch, (ss.X, ss.x)[k], np.ascontiguousarray(ss.u[:, None, None] * ch.W0), sp.t))
            m = max(3.0 * float(sum(int((W[:, 0, 0] + W[:, 1, 1] + W[:, 2, 2] > 0).sum()) for _, _, W, _ in fits)),
                    4.0)

            def fit(tau: float, fits: list = fits) -> tuple[float, float]:
                rss = tr = 0.0
                for ch, e, W, ts in fits:
                    a, b = _fit_terms(ch, e, W, ts, tau, dtbar)
                    rss += a
                    tr += b
                return rss, tr

            confirm = None if whole else _whole_check(pb, st0, k)
            new.append(select_tau(fit, m, lo, hi, EXACT * pb.floors[k] / FLOOR_STEP, confirm))
        done = all(_same_strength(a, b) for a, b in zip(new, taus, strict=True))
        taus = (new[0], new[1])
        if done:
            break
    last = subs[0][1]
    if whole and done and last.converged:
        return replace(last, iterations=iters, converged=True), taus
    st = State(last.X, last.x, last.u, last.z, iterations=iters) if whole else replace(st0, iterations=iters)
    return irls(pb, taus, st, max_iter), taus


def _whole_check(pb: Problem, st0: State, k: int) -> Callable[[float], bool]:
    """For channel ``k`` (0 rotation, 1 position) of a trajectory scored on chunks: whether a constant pose also
    beats the curve at a strength on *all* frames (one Gauss-Newton step from the start, the start weights, GCV with
    the same margin). A few slowly moving chunks can each look static while the whole path moves; choosing the
    constant for it then collapses the result (issue 15: 43° RMSE from 700,000 frames on)."""
    ch = (pb.rot, pb.pos)[k]
    est = (st0.X, st0.x)[k]
    u = pb.valid.astype(np.float64) if pb.start is None else pb.start
    W = np.ascontiguousarray(u[:, None, None] * ch.W0)
    m = max(3.0 * float((u > 0).sum()), 4.0)

    def fit(tau: float) -> tuple[float, float]:
        return _fit_terms(ch, est, W, pb.t, tau, pb.dtbar)

    return lambda tau: static_wins(fit, m, tau)


def _same_strength(a: float, b: float) -> bool:
    """Whether two strengths (seconds, ``inf`` for a constant pose) agree: within 5 % in log space, or both
    infinite. A finite strength never agrees with ``inf`` (their log-space distance is infinite)."""
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(math.log(a) - math.log(b)) < 0.05


def _posterior(pb: Problem, st: State, taus: tuple[float, float]) -> np.ndarray:
    """Posterior covariance ``(n, 6, 6)`` (rotation block, position block) at the final weights: the diagonal
    blocks of the inverse normal equations times the squared robust noise scale."""
    n = len(pb.t)
    cov = np.zeros((n, 6, 6))
    for k, (ch, est, tau, sig) in enumerate(((pb.rot, st.X, taus[0], st.sig_r), (pb.pos, st.x, taus[1], st.sig_p))):
        W = np.ascontiguousarray(st.u[:, None, None] * ch.W0)
        _, L, _ = _gn_step(ch, est, W, pb.t, tau, pb.dtbar)
        Z = np.zeros_like(L)
        K.selinv_band(L, K.P, Z)
        blocks = np.empty((n, 3, 3))
        K.diag_blocks(Z, blocks)
        cov[:, 3 * k : 3 * k + 3, 3 * k : 3 * k + 3] = blocks * sig**2
    return cov


def smooth_short(traj: Trajectory, taus: tuple[float, float] | None, base_w: np.ndarray,
                 out_times: np.ndarray | None) -> MethodOutput:
    """One or two frames: too short to smooth (nothing to fit a curve's acceleration to); kept as they are."""
    out = traj.replace(world_from_cam=Pose(Q.unwrap(traj.quats.astype(np.float64)), traj.positions))
    if out_times is not None:
        out = _resample_short(out, out_times)
    return MethodOutput(out, taus[0] if taus else 0.0, taus[1] if taus else 0.0, np.zeros(0, np.int64), base_w > 0)


def smooth_spline(traj: Trajectory, taus: tuple[float, float] | None, base_w: np.ndarray, loss: str, tol: float,
                  max_iter: int, out_times: np.ndarray | None) -> MethodOutput:
    """The spline method on ``traj`` (frames with ``base_w > 0`` carry data) at strengths ``taus`` (or chosen by
    GCV when ``None``), resampled at ``out_times`` when given."""
    n = len(traj)
    if n < 3:
        return smooth_short(traj, taus, base_w, out_times)
    q_in = Q.unwrap(traj.quats.astype(np.float64))
    work = traj.replace(world_from_cam=Pose(q_in, traj.positions))
    pb = _problem(work, base_w, loss, tol)
    valid = pb.valid
    # start from the data (gross frames from their neighbours' prediction, with weight 0 at first); frames without
    # data start from their nearest frame with data
    gross, X0 = _gross(pb.rot.data, traj.timestamps, valid)
    if gross.any():
        pb = replace(pb, start=(valid & ~gross).astype(np.float64))
    near = np.flatnonzero(valid)[nearest(traj.timestamps[valid], pb.t)]
    st = State(np.ascontiguousarray(X0[near]), np.ascontiguousarray(pb.pos.data[near]), valid.astype(float),
               np.zeros(n))
    if taus is not None:
        cap = TAU_CAP * pb.dtbar
        taus = (min(taus[0], cap), min(taus[1], cap))
        st = irls(pb, taus, st, max_iter)
    else:
        st, taus = _choose_taus(pb, st, max_iter)
    out = traj.replace(world_from_cam=Pose(Q.unwrap(st.X), st.x), covariance=_posterior(pb, st, taus))
    if out_times is not None:
        out = resample(out, out_times)
    # the noise as reported: the robust scale of the final residuals, without the floors the fit works with
    wr, wp = pb.rot.W0[:, 0, 0], pb.pos.W0[:, 0, 0]
    _, sig_r, sig_p = joint_z(st.X, st.x, q_in, work.positions.astype(np.float64), wr, wp, valid)
    return MethodOutput(
        out, taus[0], taus[1], np.flatnonzero((st.z > OUTLIER_Z) & valid), st.u,
        noise(sig_r, sig_p, wr, wp, valid, pb.unit if traj.covariance is not None else None), st.iterations,
        st.converged,
    )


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
