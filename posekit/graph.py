"""Rotation averaging on a view graph: absolute rotations of the nodes from relative rotations on its edges.

:func:`rotation_graph` takes edges ``(i, j)`` carrying ``cam_j_from_cam_i`` and returns every node's rotation
relative to node 0 (chordal initialisation, then robust IRLS in the tangent space; Chatterjee & Govindu,
ICCV 2013 / TPAMI 2018). :func:`connected_components` gives the graph's components (the feature pipeline
uses it to report frames off the main graph).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from . import quat as Q
from ._checks import as_float_array, as_quat, as_weights
from .average import _HUGE, _TINY, _check_iter_args, _project_so3
from .choices import RobustLoss, choose
from .errors import PosekitError

__all__ = ["rotation_graph", "RotationGraphResult", "connected_components"]


# ---------------------------------------------------------------------------------------------- view graph
@dataclass(frozen=True)
class RotationGraphResult:
    """Result of :func:`rotation_graph`.

    Attributes:
        cam_from_ref: ``(N, 4)`` unit quaternions, canonical: ``cam_from_ref[i] = R_i R_0⁻¹`` with ``R_i`` the
            ``cam_i_from_world`` rotation, so node 0 is the identity (the reference frame is camera 0's).
        residuals_rad: ``(E,)`` edge residual angles ``d(Q_e, R_j R_i⁻¹)`` of the result, radians.
        inlier_mask: ``(E,)`` bool, ``residuals_rad <= scale_rad`` (and weight > 0).
        iterations: IRLS iterations taken (all scale stages together).
        converged: whether the last IRLS stage met ``tol``.
        chordal_init: ``(N, 4)`` the chordal initial solution, same convention as ``cam_from_ref``.
        scale_rad: the robust scale used in the last stage, radians.
    """

    cam_from_ref: np.ndarray
    residuals_rad: np.ndarray
    inlier_mask: np.ndarray
    iterations: int
    converged: bool
    chordal_init: np.ndarray
    scale_rad: float = float("nan")


# Above this many nodes the linear systems are solved by preconditioned conjugate gradients (sparse, O(E) per
# product) instead of dense LAPACK; CG also avoids multi-threaded BLAS, which crawls on a loaded machine.
_DENSE_MAX_NODES = 50
# A graph of more nodes than this with too few edges to connect them (E < N - 1) is refused from the counts alone;
# smaller ones get their components listed (which takes O(N) memory).
_LIST_COMPONENTS_MAX = 1_000_000
_MIN_REL_WEIGHT = 1e-12  # edge weights below this fraction of the largest count as zero


def connected_components(n: int, src: np.ndarray, dst: np.ndarray) -> list[np.ndarray]:
    """Connected components (sorted node lists, ordered by smallest node) by label propagation."""
    label = np.arange(n)
    while True:
        low = np.minimum(label[src], label[dst])
        new = label.copy()
        np.minimum.at(new, src, low)
        np.minimum.at(new, dst, low)
        new = new[new]  # pointer jumping
        if np.array_equal(new, label):
            break
        label = new
    roots = np.unique(label)
    return [np.flatnonzero(label == r) for r in roots]


def _fmt_component(c: np.ndarray, limit: int = 10) -> str:
    items = ", ".join(str(int(i)) for i in c[:limit])
    return f"[{items}{', ...' if c.size > limit else ''}]" + (f" ({c.size} nodes)" if c.size > limit else "")


def _validate_graph(edges: Any, relative_quats: Any, weights: Any, n_nodes: Any):
    try:
        e = np.asarray(edges)
    except (ValueError, TypeError) as exc:  # ragged nesting, or not a sequence at all
        raise PosekitError(
            f"edges: expected an integer array of shape (E, 2), got {type(edges).__name__} ({exc})"
        ) from None
    if e.ndim != 2 or e.shape[1] != 2:
        raise PosekitError(f"edges: expected an integer array of shape (E, 2), got shape {e.shape}")
    if e.shape[0] == 0:
        raise PosekitError("edges: the graph has no edges")
    if e.dtype.kind not in "iu":
        if e.dtype.kind == "f" and (np.abs(e) < 2.0**62).all() and (e == np.round(e)).all():
            e = e.astype(np.int64)
        else:
            raise PosekitError(f"edges: expected integer node indices, got dtype {e.dtype}")
    e = e.astype(np.int64)
    rq = as_quat(relative_quats, "relative_quats")
    if rq.shape != (e.shape[0], 4):
        raise PosekitError(f"relative_quats: expected shape ({e.shape[0]}, 4), one per edge, got shape {rq.shape}")
    if (e < 0).any():
        k = int(np.flatnonzero((e < 0).any(axis=1))[0])
        raise PosekitError(f"edges: negative node index in edge {k}: {e[k].tolist()}")
    if n_nodes is None:
        n = int(e.max()) + 1
    else:
        if isinstance(n_nodes, bool) or not isinstance(n_nodes, (int, np.integer)) or n_nodes < 1:
            raise PosekitError(f"n_nodes: expected a positive integer, got {n_nodes!r}")
        n = int(n_nodes)
        if (e >= n).any():
            k = int(np.flatnonzero((e >= n).any(axis=1))[0])
            raise PosekitError(f"edges: node index out of range in edge {k}: {e[k].tolist()} (n_nodes = {n})")
    if n > e.shape[0] + 1 and n > _LIST_COMPONENTS_MAX:  # before anything of size n is allocated (10**12, say)
        raise PosekitError(
            f"graph is disconnected: {n} nodes (node indices up to {n - 1}) but only {e.shape[0]} edges, and a "
            f"connected graph of {n} nodes needs at least {n - 1}"
        )
    loops = np.flatnonzero(e[:, 0] == e[:, 1])
    if loops.size:
        k = int(loops[0])
        raise PosekitError(f"edges: self-loop in edge {k}: {e[k].tolist()}")
    rq = rq.astype(np.float64, copy=False)
    with np.errstate(all="ignore"):
        n2 = np.einsum("ij,ij->i", rq, rq)
    badq = np.flatnonzero(~(np.isfinite(rq).all(axis=1) & (n2 > _TINY) & (n2 < _HUGE)))
    if badq.size:
        k = int(badq[0])
        raise PosekitError(f"relative_quats: edge {k} has a zero or non-finite quaternion {rq[k].tolist()}")
    Qn = rq / np.sqrt(n2)[:, None]
    if weights is None:
        w = np.ones(e.shape[0])
    else:
        wa = as_float_array(weights, "weights")
        if wa.shape != (e.shape[0],):
            raise PosekitError(f"weights: expected shape ({e.shape[0]},), one per edge, got shape {wa.shape}")
        w = np.array(as_weights(wa, (e.shape[0],), "weights"), dtype=np.float64)
        top = w.max()
        if not top > 0:
            raise PosekitError("weights: all edge weights are zero")
        # only the ratios matter: scaled to a largest of 1 (1e300 works), and weights below _MIN_REL_WEIGHT of the
        # largest are dropped, since the linear systems cannot resolve them (they would be singular in floating point)
        w = np.where(w >= _MIN_REL_WEIGHT * top, w / top, 0.0)
    if n < 2:
        raise PosekitError(f"n_nodes: a view graph needs at least 2 nodes, got {n}")
    live = w > 0
    comps = connected_components(n, e[live, 0], e[live, 1])
    if len(comps) > 1:
        shown = ", ".join(_fmt_component(c) for c in comps[:5])
        more = f", ... ({len(comps)} components)" if len(comps) > 5 else ""
        raise PosekitError(f"graph is disconnected: components {shown}{more}")
    return e, Qn, w, n


def _pcg(matvec, b: np.ndarray, diag: np.ndarray, tol: float = 1e-13, max_iter: int | None = None):
    """Jacobi-preconditioned conjugate gradients for a symmetric ``matvec``; the columns of ``b`` (n, k) are solved
    together. Returns ``(x, ok)``; ``ok`` is False when a direction of non-positive curvature shows up (the
    operator is not positive definite) or the iteration cap is hit."""
    x = np.zeros_like(b)
    r = b.copy()
    z = r / diag[:, None]
    p = z.copy()
    rz = np.einsum("ik,ik->k", r, z)
    bnorm = np.sqrt(np.einsum("ik,ik->k", b, b))
    bnorm = np.where(bnorm > 0, bnorm, 1.0)
    for _ in range(max_iter or 10 * b.shape[0]):
        if (np.sqrt(np.einsum("ik,ik->k", r, r)) <= tol * bnorm).all():
            return x, True
        Ap = matvec(p)
        pAp = np.einsum("ik,ik->k", p, Ap)
        active = rz > 0
        if (pAp[active] <= 0).any():
            return x, False
        alpha = np.where(active, rz / np.where(active, pAp, 1.0), 0.0)
        x += alpha * p
        r -= alpha * Ap
        z = r / diag[:, None]
        rz_new = np.einsum("ik,ik->k", r, z)
        beta = np.where(active, rz_new / np.where(active, rz, 1.0), 0.0)
        p = z + beta * p
        rz = rz_new
    return x, bool((np.sqrt(np.einsum("ik,ik->k", r, r)) <= 1e3 * tol * bnorm).all())


def _chordal_graph(e: np.ndarray, Qm: np.ndarray, w: np.ndarray, n: int) -> np.ndarray:
    """argmin Σ wₑ ‖R_j − Qₑ R_i‖_F² over 3x3 matrices with R_0 = I, each block projected to SO(3): (N, 3, 3)."""
    i, j = e[:, 0], e[:, 1]
    deg = np.bincount(i, w, n) + np.bincount(j, w, n)
    wQ = w[:, None, None] * Qm
    wQt = np.ascontiguousarray(np.swapaxes(wQ, 1, 2))
    if n <= _DENSE_MAX_NODES:
        A: np.ndarray = np.zeros((n, n, 3, 3))
        A[np.arange(n), np.arange(n)] = deg[:, None, None] * np.eye(3)
        np.add.at(A, (j, i), -wQ)
        np.add.at(A, (i, j), -wQt)
        A = A.transpose(0, 2, 1, 3).reshape(3 * n, 3 * n)
        rhs = -A[3:, :3]  # R_0 = I moved to the right-hand side
        X = np.linalg.solve(A[3:, 3:], rhs).reshape(n - 1, 3, 3)
        X = np.concatenate([np.eye(3)[None], X])
    else:

        def full(Xf: np.ndarray) -> np.ndarray:  # (N, 3, 3) -> A X
            Y = deg[:, None, None] * Xf
            cj = -np.einsum("eab,ebc->eac", wQ, Xf[i])
            ci = -np.einsum("eab,ebc->eac", wQt, Xf[j])
            Y += _scatter(j, cj, n) + _scatter(i, ci, n)
            return Y

        def mv(p: np.ndarray) -> np.ndarray:
            Xf = p.reshape(n, 3, 3).copy()
            Xf[0] = 0
            Y = full(Xf)
            Y[0] = 0
            return Y.reshape(3 * n, 3)

        X0 = np.zeros((n, 3, 3))
        X0[0] = np.eye(3)
        b = -full(X0)
        b[0] = 0
        dg = np.repeat(np.where(np.arange(n) == 0, 1.0, deg), 3)
        X = _pcg(mv, b.reshape(3 * n, 3), dg)[0].reshape(n, 3, 3)
        X[0] = np.eye(3)
    return _project_so3(X)


def _scatter(idx: np.ndarray, vals: np.ndarray, n: int) -> np.ndarray:
    """``out[k] = Σ_{e: idx[e] = k} vals[e]`` for vals of shape (E, ...)."""
    flat = vals.reshape(vals.shape[0], -1)
    out = np.stack([np.bincount(idx, flat[:, c], n) for c in range(flat.shape[1])], axis=1)
    return out.reshape((n,) + vals.shape[1:])


def _edge_residuals(R: np.ndarray, e: np.ndarray, Qn: np.ndarray) -> np.ndarray:
    """Rotation vectors ``log(R_j⁻¹ Qₑ R_i)`` (E, 3) (zero for a consistent edge)."""
    return Q.to_rotvec(Q.multiply(Q.conjugate(R[e[:, 1]]), Q.multiply(Qn, R[e[:, 0]])))


def _laplacian_solve(e: np.ndarray, phi: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    """Solve L_φ x = b with x_0 = 0 (L_φ the weighted graph Laplacian), b (N, 3)."""
    i, j = e[:, 0], e[:, 1]
    deg = np.bincount(i, phi, n) + np.bincount(j, phi, n)
    if n <= _DENSE_MAX_NODES:
        L = np.zeros((n, n))
        L[np.arange(n), np.arange(n)] = deg
        np.add.at(L, (i, j), -phi)
        np.add.at(L, (j, i), -phi)
        x = np.zeros((n, 3))
        x[1:] = np.linalg.solve(L[1:, 1:], b[1:])
        return x

    def mv(p: np.ndarray) -> np.ndarray:
        p = p.copy()
        p[0] = 0
        d = phi[:, None] * (p[i] - p[j])
        y = _scatter(i, d, n) - _scatter(j, d, n)
        y[0] = 0
        return y

    bb = b.copy()
    bb[0] = 0
    return _pcg(mv, bb, np.where(np.arange(n) == 0, 1.0, np.maximum(deg, 1e-300)))[0]


def _to_reference(R: np.ndarray) -> np.ndarray:
    """``canonical(R_i R_0⁻¹)`` with node 0 exactly the identity."""
    out = Q.canonical(Q.normalize(Q.multiply(R, Q.conjugate(R[0]))))
    out[0] = [1.0, 0.0, 0.0, 0.0]
    return out


def _default_graph_scale(R: np.ndarray, e: np.ndarray, Qn: np.ndarray, live: np.ndarray) -> float:
    """3 × the median residual angle of the live edges, floored at 1e-6 rad."""
    r = np.linalg.norm(_edge_residuals(R, e[live], Qn[live]), axis=1)
    return max(3.0 * float(np.median(r)), 1e-6)


def rotation_graph(
    edges: Any,
    relative_quats: Any,
    weights: Any = None,
    n_nodes: int | None = None,
    *,
    loss: str = "cauchy",
    scale: float | None = None,
    max_iter: int = 100,
    tol: float = 1e-10,
) -> RotationGraphResult:
    """Absolute rotations of the nodes of a view graph from relative rotations on its edges.

    Args:
        edges: ``(E, 2)`` integer node indices; edge ``e = (i, j)`` carries ``relative_quats[e]``.
        relative_quats: ``(E, 4)`` quaternions ``[w, x, y, z]`` of ``cam_j_from_cam_i = R_j R_i⁻¹``, where
            ``R_i`` is ``cam_i_from_world``. Any norm or sign.
        weights: ``(E,)`` non-negative edge weights (default 1); a zero-weight edge is ignored, and so is one whose
            weight is below 1e-12 of the largest (the linear systems cannot resolve it). Only the ratios matter.
        n_nodes: number of nodes ``N`` (default ``edges.max() + 1``); every node must be connected.
        loss: ``"cauchy"`` (default) or ``"huber"``, the robust loss ρ of the refinement.
        scale: robust scale ``s`` in radians (Cauchy ``ρ = s²/2 · log(1 + r²/s²)``, Huber corner ``s``). Default:
            3 × the median edge residual of the chordal solution, re-estimated once the same way from the
            refined solution when that is smaller by more than a third (a second stage from the first one's
            result); floored at 1e-6 rad. Edges with residual ``≤ s`` are reported as inliers.
        max_iter: IRLS iteration cap per stage. tol: stop when every node's update is at most ``tol`` rad.

    Method (Chatterjee & Govindu, ICCV 2013 / TPAMI 2018):

    1. chordal initialisation: ``argmin Σ wₑ ‖R_j − Qₑ R_i‖_F²`` over 3x3 matrices with ``R_0 = I`` (a sparse
       linear least-squares problem, solved densely up to 50 nodes and by preconditioned conjugate gradients
       beyond), each block then projected to SO(3) by SVD;
    2. robust refinement of ``f = Σ wₑ ρ(|dₑ|)``, ``dₑ = log(R_j⁻¹ Qₑ R_i)`` (world-frame residual): IRLS with
       weights ``φₑ = wₑ ρ'(|dₑ|)/|dₑ|`` solves the weighted graph-Laplacian system
       ``min Σ φₑ |dₑ + x_i − x_j|²`` (``x_0 = 0``) and updates ``R_i ← R_i exp(x_i)``, until
       ``max |x_i| ≤ tol``. Each iteration first tries the Newton step with the per-edge
       curvature ``ρ'' ûûᵀ + ψ (I − ûûᵀ)`` instead of ``ψ I`` and keeps it when that system is positive
       definite and the step lowers ``f`` (plain IRLS crawls where Cauchy's curvature flattens). The fixed
       point is a stationary point of ``f`` (the gradient of the linearisation is exact).

    Returns:
        :class:`RotationGraphResult`. Non-convergence is reported by ``converged = False``, not raised.

    Raises:
        PosekitError: bad shapes, non-integer / negative / out-of-range node indices, self-loops, zero or
            non-finite quaternions, bad weights, a disconnected graph (the message lists its components).
    """
    choose(RobustLoss, loss, "loss")
    tol_f, max_iter = _check_iter_args(tol, max_iter)
    e, Qn, w, n = _validate_graph(edges, relative_quats, weights, n_nodes)
    if scale is not None:
        if isinstance(scale, bool) or not isinstance(scale, (int, float, np.floating)) or not (0 < scale < np.inf):
            raise PosekitError(f"scale: expected a positive number of radians, got {scale!r}")
    Qm = Q.to_matrix(Qn)
    R = Q.from_matrix(_chordal_graph(e, Qm, w, n))
    init = _to_reference(R)
    live = w > 0
    s = float(scale) if scale is not None else _default_graph_scale(R, e, Qn, live)
    total = 0
    converged = False
    for stage in range(2):
        R, it, converged = _irls_graph(R, e, Qn, w, n, loss, s, tol_f, max_iter)
        total += it
        if scale is not None or stage == 1:
            break
        s_new = _default_graph_scale(R, e, Qn, live)
        if not s_new < s * (2.0 / 3.0):
            break
        s = s_new
    R = _to_reference(R)
    res = np.linalg.norm(_edge_residuals(R, e, Qn), axis=1)
    return RotationGraphResult(
        cam_from_ref=R,
        residuals_rad=res,
        inlier_mask=(res <= s) & live,
        iterations=total,
        converged=converged,
        chordal_init=init,
        scale_rad=s,
    )


def _graph_loss(r: np.ndarray, loss: str, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ρ(r), ψ = ρ'(r)/r, ρ''(r)) per edge."""
    if loss == "cauchy":
        t2 = (r / s) ** 2
        return 0.5 * s * s * np.log1p(t2), 1.0 / (1.0 + t2), (1.0 - t2) / (1.0 + t2) ** 2
    inside = r <= s
    rho = np.where(inside, 0.5 * r * r, s * r - 0.5 * s * s)
    return rho, np.where(inside, 1.0, s / np.maximum(r, _TINY)), inside.astype(np.float64)


def _newton_solve(e: np.ndarray, He: np.ndarray, phi: np.ndarray, b: np.ndarray, n: int):
    """Solve Σₑ Bₑᵀ Hₑ Bₑ x = b (Bₑ x = x_i − x_j, x_0 = 0) for x (N, 3); ok = False if not positive definite."""
    i, j = e[:, 0], e[:, 1]
    if n <= _DENSE_MAX_NODES:
        H = np.zeros((n, n, 3, 3))
        np.add.at(H, (i, i), He)
        np.add.at(H, (j, j), He)
        np.add.at(H, (i, j), -He)
        np.add.at(H, (j, i), -He)
        H = H.transpose(0, 2, 1, 3).reshape(3 * n, 3 * n)[3:, 3:]
        try:
            np.linalg.cholesky(H)
        except np.linalg.LinAlgError:
            return None, False
        x = np.zeros((n, 3))
        x[1:] = np.linalg.solve(H, b[1:].reshape(-1)).reshape(n - 1, 3)
        return x, True

    def mv(p: np.ndarray) -> np.ndarray:
        xx = p.reshape(n, 3).copy()
        xx[0] = 0
        d = np.einsum("eab,eb->ea", He, xx[i] - xx[j])
        y = _scatter(i, d, n) - _scatter(j, d, n)
        y[0] = 0
        return y.reshape(3 * n, 1)

    bb = b.copy()
    bb[0] = 0
    deg = np.bincount(i, phi, n) + np.bincount(j, phi, n)
    diag = np.repeat(np.where(np.arange(n) == 0, 1.0, np.maximum(deg, _TINY)), 3)
    x, ok = _pcg(mv, bb.reshape(3 * n, 1), diag)
    return x.reshape(n, 3), ok


def _irls_graph(R, e, Qn, w, n, loss, s, tol, max_iter):
    """Minimise Σ wₑ ρ(|log(R_j⁻¹ Qₑ R_i)|) from R (node 0 fixed); returns (R, iterations, converged)."""
    i, j = e[:, 0], e[:, 1]

    def evaluate(Rc):
        d = _edge_residuals(Rc, e, Qn)
        r = np.linalg.norm(d, axis=1)
        rho, psi, d2 = _graph_loss(r, loss, s)
        return float(np.sum(w * rho)), d, r, psi, d2

    f, d, r, psi, d2 = evaluate(R)
    for it in range(1, max_iter + 1):
        phi = w * psi
        b = _scatter(j, phi[:, None] * d, n) - _scatter(i, phi[:, None] * d, n)
        step = None
        # Newton: per-edge Hessian ρ'' ûûᵀ + ψ (I − ûûᵀ) of ρ(|dₑ + x_i − x_j|), taken when positive definite and
        # lowering the cost; otherwise the IRLS (Laplacian) step below.
        u = d / np.maximum(r, _TINY)[:, None]
        He = w[:, None, None] * (
            (d2 - psi)[:, None, None] * u[:, :, None] * u[:, None, :] + psi[:, None, None] * np.eye(3)
        )
        x, ok = _newton_solve(e, He, phi, b, n)
        if ok:
            R_try = Q.multiply(R, Q.from_rotvec(x))
            trial = evaluate(R_try)
            if trial[0] <= f + 1e-12 * abs(f):
                step = x
        if step is None:
            step = _laplacian_solve(e, phi, b, n)
            R_try = Q.multiply(R, Q.from_rotvec(step))
            trial = evaluate(R_try)
        R = R_try
        f, d, r, psi, d2 = trial
        if float(np.max(np.linalg.norm(step, axis=1))) <= tol:
            return R, it, True
    return R, max_iter, False
