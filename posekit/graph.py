"""Rotation averaging on a view graph: absolute rotations of the nodes from relative rotations on its edges.

:func:`rotation_graph` takes edges ``(i, j)`` carrying ``cam_j_from_cam_i`` and returns every node's rotation
relative to a reference camera (or in the frame of known rotations): a chordal start, an L1 stage, robust IRLS
at a scale fitted to the data, a classification of the edges and a re-solve on the inliers (Chatterjee &
Govindu, ICCV 2013 / TPAMI 2018; Hartley, Trumpf, Dai & Li, IJCV 2013). :func:`connected_components` gives
the graph's components.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np

from . import _graph_kernels as GK
from . import quat as Q
from ._checks import as_float_array, as_quat, as_weights, check_iter_args
from ._linalg import HUGE, TINY, project_so3
from .choices import GraphLoss, choose
from .errors import PosekitError

__all__ = ["rotation_graph", "RotationGraphResult", "GraphWarning", "connected_components"]


class GraphWarning(UserWarning):
    """A view graph was solved only in part (nodes off the solved component(s), or off the inlier graph)."""


# ---------------------------------------------------------------------------------------------- result
@dataclass(frozen=True)
class RotationGraphResult:
    """Result of :func:`rotation_graph`.

    Attributes:
        cam_from_ref: ``(N, 4)`` unit quaternions ``[w, x, y, z]``, canonical (w >= 0): ``R_i R_ref⁻¹`` with
            ``R_i`` the ``cam_i_from_world`` rotation and ``ref`` the node ``ref_node``, which is therefore the
            identity. With ``known_rotations`` there is no reference node (``ref_node`` is None) and these are
            ``cam_i_from_world`` in the known rotations' frame. Rows of nodes that were not solved are NaN.
        solved: ``(N,)`` bool, the nodes solved (those of the solved component(s); see ``rotation_graph``).
        supported: ``(N,)`` bool, the solved nodes joined to the reference (or a known rotation) by inlier
            edges. A solved node without that support keeps its robust estimate, but no inlier confirms it.
        ref_node: the reference node, or None when known rotations fix the frame.
        residuals_rad: ``(E,)`` edge residual angles ``|log(R_j⁻¹ Qₑ R_i)|`` of the result, radians (NaN for an
            edge off the solved nodes).
        inlier_mask: ``(E,)`` bool: the edges of the final re-solve (residual at most ``inlier_threshold_rad``,
            weight > 0, both ends solved).
        iterations: IRLS iterations taken (every stage together).
        converged: whether the last IRLS stage met ``tol``.
        chordal_init: ``(N, 4)`` the chordal start, same convention as ``cam_from_ref``.
        scale_rad: the robust loss's scale ``s`` of the last stage, radians.
        noise_rad: the inlier noise ``σ`` the scale came from (per axis, radians): ``s = 2 σ``.
        inlier_threshold_rad: the classification threshold ``√χ²₃(0.99) σ = 3.368 σ``, radians.
        component_sizes: sizes of the graph's connected components (edges of weight > 0), largest first.
        covariance: ``(N, 3, 3)`` or None: each solved node's rotation covariance (rad²) from the final
            system, of the perturbation ``δ`` in the reference frame, ``cam_from_ref_true = cam_from_ref ⊗
            exp(δ)`` (equivalently ``ref_from_cam_true = exp(−δ) ref_from_cam``, a left, reference-frame
            perturbation of the camera's orientation); zero for fixed nodes, NaN for unsolved ones. Asked for
            with ``covariance=True``.
        variance_factor: the a-posteriori variance of unit weight ``σ₀²`` that scales ``covariance``.
        seconds: wall time of the call.
    """

    cam_from_ref: np.ndarray
    residuals_rad: np.ndarray
    inlier_mask: np.ndarray
    iterations: int
    converged: bool
    chordal_init: np.ndarray
    scale_rad: float = float("nan")
    solved: np.ndarray | None = None
    supported: np.ndarray | None = None
    ref_node: int | None = 0
    noise_rad: float = float("nan")
    inlier_threshold_rad: float = float("nan")
    component_sizes: tuple[int, ...] = ()
    covariance: np.ndarray | None = None
    variance_factor: float = float("nan")
    seconds: float = float("nan")

    @property
    def residuals_deg(self) -> np.ndarray:
        """``(E,)`` the edge residual angles in degrees."""
        return np.degrees(self.residuals_rad)

    @property
    def outlier_mask(self) -> np.ndarray:
        """``(E,)`` bool: edges between solved nodes that the classification rejected."""
        return self.solved_edges & ~self.inlier_mask

    @property
    def solved_edges(self) -> np.ndarray:
        """``(E,)`` bool: edges whose two ends were solved (their residual is defined)."""
        return np.isfinite(self.residuals_rad)


# ---------------------------------------------------------------------------------------------- tuning
_L1_ITERS = 20  # L1 stage: IRLS steps at most (it is a start; the robust stages finish the job)
_L1_TOL = 1e-4  # ... and it stops once the RMS node step is below this, radians
_L1_DELTA = 1e-4  # ... with residuals floored here (radians) in the weights 1/|d|
_L1_RTOL = 0.3  # ... and rough steps: a linear solve stops at this residual (it starts the robust stages)
_SCALE_PER_SIGMA = 2.0  # the robust scale s in units of the fitted inlier noise σ
_INLIER_PER_SIGMA = math.sqrt(11.344866730144373)  # √χ²₃(0.99): 99 % of Gaussian inliers fall within
_SCALE_STAGES = 4  # robust stages at most, each re-fitting σ from the last one's residuals
_SCALE_SETTLED = 0.05  # ... until σ moves by less than this fraction
_SIGMA_FLOOR = 1e-9  # radians
# radians: the stages that only fit the scale stop once the RMS node step is below this (the inliers' re-solve
# goes to tol); the first one, from the L1 stage's wider scale, sooner
_STAGE_TOL = 1e-4
_FIRST_STAGE_TOL = 1e-3
_MAX_STRETCH = 64.0  # a robust step is tried at 2x, 4x, ... up to this many times its length while the cost falls
# conjugate gradients stop at this residual relative to the right-hand side. An IRLS step's right-hand side is the
# gradient, which vanishes at the solution, so an inexact step still converges to the exact fixed point (the
# robust stages also check every step against the cost); the chordal start is solved to _PCG_RTOL_START.
_PCG_RTOL = 1e-2
_PCG_RTOL_START = 1e-10
_MIN_REL_WEIGHT = 1e-12  # edge weights below this fraction of the largest count as zero
_PHI_FLOOR = 1e-12  # IRLS weights are kept above this fraction of the largest (a robust weight never disconnects)
# A graph of more nodes than this with too few edges to connect them is refused from the counts alone
_LIST_COMPONENTS_MAX = 1_000_000
# the sparse factor is used when its flops (block size 1) stay below this many times the system's non-zero blocks
# (measured: about 2,000 on a 10,000-camera path with 1,000 loop closures, 800 on Madrid's 394 photos, 39,000 on
# a random graph of 2,000 nodes and 20,000 edges, where conjugate gradients converge in a few dozen steps) ...
_DIRECT_FLOPS_PER_NNZ = 5000.0
_DIRECT_MAX_NNZ_PER_NNZ = 40  # ... and its fill below this many times those blocks (the analysis stops beyond)
# conjugate-gradient steps preconditioned by an earlier factor before a new one is made: at least this many, up to
# half the solves that a factorisation costs, at most the cap; a factorisation costs as many solves as its flops
# over _FLOPS_PER_SOLVE_DIV times its non-zero blocks (from the analysis' counts, never from timings)
_REUSE_MAX_ITER = 2
_FLOPS_PER_SOLVE_DIV = 20.0
_REUSE_MAX_ITER_CAP = 40


# ---------------------------------------------------------------------------------------------- components
def connected_components(n: int, src: np.ndarray, dst: np.ndarray) -> list[np.ndarray]:
    """Connected components of the graph of ``n`` nodes and edges ``src[e] – dst[e]``: sorted node arrays,
    ordered by their smallest node."""
    label = np.arange(n)
    src = np.asarray(src, dtype=np.int64)
    dst = np.asarray(dst, dtype=np.int64)
    while True:
        low = np.minimum(label[src], label[dst])
        new = label.copy()
        np.minimum.at(new, src, low)
        np.minimum.at(new, dst, low)
        new = new[new]  # pointer jumping
        if np.array_equal(new, label):
            break
        label = new
    order = np.argsort(label, kind="stable")
    cuts = np.flatnonzero(np.diff(label[order])) + 1
    return np.split(order, cuts)


def _fmt_sizes(sizes: list[int], limit: int = 8) -> str:
    shown = ", ".join(str(s) for s in sizes[:limit])
    return shown + (f", ... ({len(sizes)} components)" if len(sizes) > limit else "")


# ---------------------------------------------------------------------------------------------- validation
def _validate_edges(edges: Any, relative_quats: Any, n_nodes: Any) -> tuple[np.ndarray, np.ndarray, int]:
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
    if n < 2:
        raise PosekitError(f"n_nodes: a view graph needs at least 2 nodes, got {n}")
    loops = np.flatnonzero(e[:, 0] == e[:, 1])
    if loops.size:
        k = int(loops[0])
        raise PosekitError(f"edges: self-loop in edge {k}: {e[k].tolist()}")
    return e, _unit_quats(rq, "relative_quats", "edge"), n


def _unit_quats(rq: np.ndarray, name: str, what: str) -> np.ndarray:
    rq = rq.astype(np.float64, copy=False)
    with np.errstate(all="ignore"):
        n2 = np.einsum("ij,ij->i", rq, rq)
    bad = np.flatnonzero(~(np.isfinite(rq).all(axis=1) & (n2 > TINY) & (n2 < HUGE)))
    if bad.size:
        k = int(bad[0])
        raise PosekitError(f"{name}: {what} {k} has a zero or non-finite quaternion {rq[k].tolist()}")
    return np.ascontiguousarray(rq / np.sqrt(n2)[:, None])


def _validate_weights(weights: Any, information: Any, m: int) -> tuple[np.ndarray, np.ndarray | None]:
    """Edge weights ``w`` (E,) scaled to a largest of 1, and the information's shapes ``Λ / (tr Λ / 3)``
    (E, 3, 3) or None; the information's size ``tr Λ / 3`` multiplies the weight."""
    w = np.ones(m)
    if weights is not None:
        wa = as_float_array(weights, "weights")
        if wa.shape != (m,):
            raise PosekitError(f"weights: expected shape ({m},), one per edge, got shape {wa.shape}")
        w = np.array(as_weights(wa, (m,), "weights"), dtype=np.float64)
    shape = None
    if information is not None:
        info = as_float_array(information, "information").astype(np.float64, copy=False)
        if info.shape != (m, 3, 3):
            raise PosekitError(f"information: expected shape ({m}, 3, 3), one per edge, got shape {info.shape}")
        bad = np.flatnonzero(~np.isfinite(info).all(axis=(1, 2)))
        if bad.size:
            raise PosekitError(f"information: edge {int(bad[0])} is not finite")
        asym = np.abs(info - np.swapaxes(info, 1, 2)).max(axis=(1, 2)) > 1e-9 * np.abs(info).max(axis=(1, 2))
        if asym.any():
            raise PosekitError(f"information: edge {int(np.flatnonzero(asym)[0])} is not symmetric")
        info = 0.5 * (info + np.swapaxes(info, 1, 2))
        ev = np.linalg.eigvalsh(info)
        notpd = np.flatnonzero(~(ev[:, 0] > 1e-12 * ev[:, 2]))
        if notpd.size:
            k = int(notpd[0])
            raise PosekitError(
                f"information: edge {k} is not positive definite (eigenvalues {ev[k].tolist()}); give an "
                f"information matrix with every eigenvalue > 0, or weight 0 to drop the edge"
            )
        size = np.trace(info, axis1=1, axis2=2) / 3.0
        shape = info / size[:, None, None]
        w = w * size
    top = w.max()
    if not top > 0:
        raise PosekitError("weights: all edge weights are zero")
    # only the ratios matter: scaled to a largest of 1 (1e300 works), and weights below _MIN_REL_WEIGHT of the
    # largest are dropped, since the linear systems cannot resolve them (they would be singular in floating point)
    w = np.where(w >= _MIN_REL_WEIGHT * top, w / top, 0.0)
    return w, shape


def _validate_known(known: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``known_rotations`` as (node indices (K,), unit quaternions (K, 4))."""
    if isinstance(known, dict):
        idx_raw: Any = list(known.keys())
        q_raw: Any = [known[k] for k in idx_raw]
    else:
        try:
            idx_raw, q_raw = known
        except (TypeError, ValueError):
            raise PosekitError(
                "known_rotations: expected a dict {node: quaternion} or a pair (nodes (K,), quaternions (K, 4))"
            ) from None
    idx = np.asarray(idx_raw)
    if idx.ndim != 1 or idx.size == 0 or idx.dtype.kind not in "iu":
        raise PosekitError(f"known_rotations: expected a non-empty 1-D array of integer nodes, got {idx_raw!r:.80}")
    idx = idx.astype(np.int64)
    if ((idx < 0) | (idx >= n)).any():
        k = int(np.flatnonzero((idx < 0) | (idx >= n))[0])
        raise PosekitError(f"known_rotations: node {int(idx[k])} is out of range (n_nodes = {n})")
    if np.unique(idx).size != idx.size:
        raise PosekitError("known_rotations: a node is given twice")
    q = as_quat(q_raw, "known_rotations")
    if q.shape != (idx.size, 4):
        raise PosekitError(f"known_rotations: expected {idx.size} quaternions (K, 4), got shape {q.shape}")
    return idx, _unit_quats(q, "known_rotations", "entry")


# ---------------------------------------------------------------------------------------------- linear solves
class _System:
    """The normal equations over the free nodes, with one sparsity pattern for every solve of a call.

    Where a sparse Cholesky factor is cheap enough (chains, trees, video, small dense clusters; the minimum-degree
    analysis predicts its flops), the systems are solved with it, and a factor is reused as the preconditioner of
    conjugate gradients for the next systems (IRLS changes the weights a little from one step to the next): a new
    factor is made only when that takes more than a few iterations. Elsewhere (random and dense graphs, whose
    Laplacians are well conditioned and whose factors fill in) conjugate gradients with a block-Jacobi
    preconditioner solve them, in memory linear in the edges."""

    def __init__(self, n_free: int, u: np.ndarray, ei: np.ndarray, ej: np.ndarray):
        from . import _sparse

        self.n = n_free
        a, b = u[ei], u[ej]
        both = (a >= 0) & (b >= 0)
        self.both = both
        self.src = np.ascontiguousarray(a[both])
        self.dst = np.ascontiguousarray(b[both])
        self.rowptr, self.col, self.eidx, self.tr = GK.rows_of_edges(n_free, self.src, self.dst)
        self.sym: Any = None
        self.fac: Any = None
        self.factorisations = 0
        self.pcg_iterations = 0
        self.reuse_max = _REUSE_MAX_ITER
        if n_free > 0:
            size = n_free + self.src.size
            sym = _sparse.analyse(n_free, self.src, self.dst, max_nnz_blocks=_DIRECT_MAX_NNZ_PER_NNZ * size + 10_000)
            if sym is not None and sym.flops <= _DIRECT_FLOPS_PER_NNZ * size:
                self.sym = sym

    def solve(self, diag: np.ndarray, off: np.ndarray, rhs: np.ndarray, rtol: float | None = None) -> np.ndarray:
        """``H x = rhs``: ``diag`` (n, bs, bs), ``off`` (E_free, bs, bs) the blocks ``H[src, dst]``, ``rhs``
        (n, bs, k)."""
        from . import _sparse

        rtol = _PCG_RTOL if rtol is None else rtol
        if self.sym is None:
            x, it = self._jacobi_pcg(diag, off, rhs, rtol)
            self.pcg_iterations += it
            return x
        if self.fac is not None and self.fac.bs == diag.shape[1]:
            reused = self._pcg_factor(diag, off, rhs, rtol)
            if reused is not None:
                return reused
        fac = _sparse.factor(self.sym, diag, off, self.src, self.dst)
        if fac is None:  # not positive definite in floating point: conjugate gradients say how far it gets
            return self._jacobi_pcg(diag, off, rhs, rtol)[0]
        self.factorisations += 1
        self.fac = fac
        x = fac.solve(rhs)
        # a reused factor may take about half as many conjugate-gradient steps as a new factor costs solves (from
        # the analysis' counts, not from timings: the result must not depend on the machine's load)
        ratio = self.sym.flops / (_FLOPS_PER_SOLVE_DIV * self.sym.nnz_blocks)
        self.reuse_max = int(min(_REUSE_MAX_ITER_CAP, max(_REUSE_MAX_ITER, 0.5 * ratio)))
        return x

    def _matvec(self, diag: np.ndarray, off: np.ndarray, x: np.ndarray, y: np.ndarray) -> None:
        GK.matvec(diag, self.rowptr, self.col, self.eidx, self.tr, off, x, y)

    def _jacobi_pcg(self, diag: np.ndarray, off: np.ndarray, rhs: np.ndarray, rtol: float) -> tuple[np.ndarray, int]:
        pinv = np.linalg.inv(diag)
        x, it, _ = GK.block_pcg(diag, self.rowptr, self.col, self.eidx, self.tr, off, rhs, pinv, rtol,
                                20 * self.n + 100, GK.matvec_threads(diag, self.col))
        return x, int(it)

    def _pcg_factor(self, diag: np.ndarray, off: np.ndarray, rhs: np.ndarray, rtol: float) -> np.ndarray | None:
        """Conjugate gradients from 0 preconditioned by the last factor (one solve a step); None when that takes
        over ``reuse_max`` steps, or when the residual's rate of fall after two or more steps says it would (the
        weights moved too far: time for a new factor, without spending the steps first)."""
        fac = self.fac
        bn = np.sqrt(np.einsum("iak,iak->k", rhs, rhs))
        live = bn > 0  # a zero right-hand side's solution is 0
        if not live.any():
            return np.zeros_like(rhs)
        bn = np.where(live, bn, 1.0)
        x = np.zeros_like(rhs)
        r = rhs.copy()
        ax = np.empty_like(rhs)
        z = fac.solve(r)
        p = z.copy()
        rz = np.einsum("iak,iak->k", r, z)
        for it in range(1, self.reuse_max + 1):
            self._matvec(diag, off, p, ax)
            pap = np.einsum("iak,iak->k", p, ax)
            if not (pap[live] > 0).all():
                return None
            alpha = np.where(live, rz / np.where(live, pap, 1.0), 0.0)
            x += alpha * p
            r -= alpha * ax
            rel = float(np.max(np.sqrt(np.einsum("iak,iak->k", r, r)) / bn))
            if rel <= rtol:
                self.pcg_iterations += it
                return x
            if it >= 2 and (rel >= 1.0 or it * math.log(rtol) / math.log(rel) > self.reuse_max):
                self.pcg_iterations += it  # at this rate it would not get there in reuse_max steps: a new factor
                return None
            z = fac.solve(r)
            rz_new = np.einsum("iak,iak->k", r, z)
            p = z + (rz_new / np.where(rz != 0, rz, 1.0)) * p
            rz = rz_new
        self.pcg_iterations += self.reuse_max
        return None

    def diag_inverse(self, diag: np.ndarray, off: np.ndarray) -> np.ndarray:
        """The diagonal blocks ``(n, bs, bs)`` of ``H⁻¹``."""
        from . import _sparse

        sym = self.sym
        bs = diag.shape[1]
        if sym is None:
            budget = int(2e9 / (8 * bs * bs))  # 2 GB of factor
            sym = _sparse.analyse(self.n, self.src, self.dst, max_nnz_blocks=budget)
            if sym is None:
                raise PosekitError(
                    f"covariance: the sparse factor of this graph's system ({self.n} free nodes, {self.src.size} "
                    f"edges between them) would need more than 2 GB; call rotation_graph without covariance=True"
                )
        fac = _sparse.factor(sym, diag, off, self.src, self.dst)
        if fac is None:
            raise PosekitError("covariance: the final system is not positive definite")
        return fac.diag_inverse()


# ---------------------------------------------------------------------------------------------- the solver
def _robust_weight(r: np.ndarray, loss: str, s: float) -> np.ndarray:
    """IRLS weight ``ψ(r) = ρ'(r) / r`` (1 at r = 0) of the robust loss with scale ``s``:
    Geman-McClure ``ρ = (s² r²/2) / (s² + r²)`` → ``ψ = s⁴ / (s² + r²)²``; Cauchy ``ρ = s²/2 · log(1 + r²/s²)``
    → ``ψ = 1 / (1 + r²/s²)``; Huber (corner ``s``) → ``ψ = min(1, s / r)``."""
    if loss == GraphLoss.GEMAN_MCCLURE:
        return (s * s / (s * s + r * r)) ** 2
    if loss == GraphLoss.CAUCHY:
        return 1.0 / (1.0 + (r / s) ** 2)
    return np.minimum(1.0, s / np.maximum(r, TINY))


def _robust_cost(r: np.ndarray, loss: str, s: float) -> np.ndarray:
    """The robust loss ``ρ(r)`` of :func:`_robust_weight`."""
    if loss == GraphLoss.GEMAN_MCCLURE:
        return 0.5 * s * s * r * r / (s * s + r * r)
    if loss == GraphLoss.CAUCHY:
        return 0.5 * s * s * np.log1p((r / s) ** 2)
    return np.where(r <= s, 0.5 * r * r, s * r - 0.5 * s * s)


class _Solver:
    def __init__(self, e, Qn, w, shape, n, u, q, progress):
        self.ei = np.ascontiguousarray(e[:, 0])
        self.ej = np.ascontiguousarray(e[:, 1])
        self.Qn, self.w, self.shape, self.n, self.u, self.q = Qn, w, shape, n, u, q
        self.n_free = int((u >= 0).sum())
        self.sys = _System(self.n_free, u, self.ei, self.ej)
        self.progress = progress
        self.d = np.zeros((e.shape[0], 3))
        self.r = np.zeros(e.shape[0])
        self.iterations = 0

    def residuals(self) -> None:
        """``d`` (E, 3), ``r`` (E,) plain angles, and ``rm`` (E,) the information-shaped ones."""
        GK.edge_residuals(self.q, self.ei, self.ej, self.Qn, self.d, self.r)
        if self.shape is None:
            self.rm = self.r
            self.shape_w = None
        else:
            # the information is given in camera j's frame (a left perturbation of Q_e); d is in the world frame:
            # Λ_world = R_jᵀ Λ R_j
            Rj = Q.to_matrix(self.q[self.ej])
            self.shape_w = np.einsum("eba,ebc,ecd->ead", Rj, self.shape, Rj)
            self.rm = np.sqrt(np.maximum(np.einsum("ea,eab,eb->e", self.d, self.shape_w, self.d), 0.0))

    def direction(self, phi: np.ndarray, rtol: float | None = None) -> np.ndarray | None:
        """The IRLS step ``x`` (n_free, 3) for per-edge weights ``phi`` (E,), or None when nothing is free."""
        n = self.n_free
        if n == 0:
            return None
        top = phi.max()
        phi = np.maximum(phi, _PHI_FLOOR * top) * (self.w > 0)
        both = self.sys.both
        if self.shape_w is None:
            diag = np.zeros(n)
            rhs = np.zeros((n, 3))
            GK.assemble_scalar(n, self.u, self.ei, self.ej, phi, self.d, diag, rhs)
            x = self.sys.solve(diag[:, None, None], -phi[both][:, None, None], rhs[:, None, :], rtol)
            return np.ascontiguousarray(x[:, 0, :])
        W = phi[:, None, None] * self.shape_w
        diag3 = np.zeros((n, 3, 3))
        rhs = np.zeros((n, 3))
        GK.assemble_block(n, self.u, self.ei, self.ej, W, self.d, diag3, rhs)
        return np.ascontiguousarray(self.sys.solve(diag3, -W[both], rhs[:, :, None], rtol)[:, :, 0])

    def robust(self, loss: str, s: float, stage: str, max_iter: int, tol: float) -> bool:
        """:meth:`irls` with the robust loss ``loss`` at scale ``s``, its steps checked against the loss."""
        return self.irls(partial(_robust_weight, loss=loss, s=s), stage, max_iter, tol,
                         cost=partial(_robust_cost, loss=loss, s=s))

    def irls(self, weight: Callable[[np.ndarray], np.ndarray], stage: str, max_iter: int, tol: float,
             cost: Callable[[np.ndarray], np.ndarray] | None = None, rtol: float | None = None) -> bool:
        """IRLS steps until the root mean square of the node steps is at most ``tol`` radians.
        With ``cost`` (ρ per edge), every step is checked against ``Σ wₑ ρ(rₑ)``: IRLS's quadratic majoriser
        overestimates the curvature of a redescending loss, and its plain steps crawl, at a linear rate. So, with
        scalar weights, each step after the first is the minimum of the cost's quadratic model on the plane of the
        IRLS step ``x`` and the last step taken ``p``, its curvatures ``[x p]ᵀ H [x p]`` from the gradient's
        changes along ``x`` and ``p`` (secants; a preconditioned nonlinear conjugate gradient with the IRLS matrix
        as the preconditioner, Nocedal & Wright, "Numerical Optimization", 2006, ch. 5), taken where it lowers the
        cost more than ``x`` (else ``x`` is taken). The first step (and every step with information matrices) is
        tried at 2x, 4x, ... its length while that lowers the cost."""
        self.residuals()
        prev: np.ndarray | None = None  # the last step taken
        subspace = cost is not None and self.shape_w is None
        for it in range(1, max_iter + 1):
            g0 = self._gradient(weight) if subspace and prev is not None else None  # for the plane's model
            x = self.direction(self.w * weight(self.rm), rtol)
            if x is None:
                return True
            self.iterations += 1
            base = self.q.copy()
            _, rms = GK.apply_step(self.q, self.u, x)
            self.residuals()
            if cost is not None:
                f = self._cost(cost)
                if g0 is not None and prev is not None:  # the plane's minimum, else the IRLS step as it is
                    step = self._subspace_step(base, x, prev, g0, weight, cost, f)
                    taken = x if step is None else step
                else:
                    taken = self._stretch(base, x, cost, f) * x
                prev = taken
                rms = float(np.sqrt(np.mean(np.einsum("ij,ij->i", taken, taken))))
            if self.progress is not None:
                self.progress(stage, it)
            if rms <= tol:
                return True
        return False

    def _cost(self, cost: Callable[[np.ndarray], np.ndarray]) -> float:
        return float(np.sum(self.w * cost(self.rm)))

    def _snapshot(self) -> tuple[Any, ...]:
        return (self.q.copy(), self.d.copy(), self.r.copy(), self.rm.copy(), self.shape_w)

    def _restore(self, keep: tuple[Any, ...]) -> None:
        self.q[:] = keep[0]
        self.d, self.r, self.rm, self.shape_w = keep[1], keep[2], keep[3], keep[4]

    def _move(self, base: np.ndarray, step: np.ndarray) -> None:
        """To ``base ⊕ step``, with its residuals."""
        self.q[:] = base
        GK.apply_step(self.q, self.u, step)
        self.residuals()

    def _stretch(self, base: np.ndarray, x: np.ndarray, cost: Callable[[np.ndarray], np.ndarray], f: float) -> float:
        """From ``base ⊕ x`` (cost ``f``): ``x`` tried at 2x, 4x, ... while the cost falls; returns the factor
        kept (the state is at ``base ⊕ ω x``)."""
        omega = 1.0
        while omega < _MAX_STRETCH:
            keep = self._snapshot()
            self._move(base, (2.0 * omega) * x)
            f2 = self._cost(cost)
            if not f2 < f:  # back to the last step that lowered the cost, and its residuals
                self._restore(keep)
                break
            f = f2
            omega *= 2.0
        return omega

    def _subspace_step(self, base: np.ndarray, x: np.ndarray, p: np.ndarray, g0: np.ndarray,
                       weight: Callable[[np.ndarray], np.ndarray], cost: Callable[[np.ndarray], np.ndarray],
                       f: float) -> np.ndarray | None:
        """From ``base ⊕ x`` (cost ``f``): the minimum ``a x + b p`` of the quadratic model on the plane of ``x`` and
        ``p``, with the gradient ``g0`` at ``base`` and the curvatures from the gradient's changes along ``x`` and
        ``p``. Returns the step with the state there when it lowers the cost below ``f``; else None, the state back
        at ``base ⊕ x``."""
        gx = self._gradient(weight)
        keep = self._snapshot()
        self._move(base, p)
        gp = self._gradient(weight)
        y1, y2 = gx - g0, gp - g0
        A = np.array([[_dot(x, y1), _dot(x, y2)], [_dot(p, y1), _dot(p, y2)]])
        A = 0.5 * (A + A.T)
        det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
        if A[0, 0] > 0 and det > 1e-12 * A[0, 0] * A[1, 1]:
            a = -np.linalg.solve(A, np.array([_dot(x, g0), _dot(p, g0)]))
            step = a[0] * x + a[1] * p
            self._move(base, step)
            if self._cost(cost) < f:
                return step
        self._restore(keep)
        return None

    def _gradient(self, weight: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """``∇ Σ wₑ ρ(rₑ)`` (n_free, 3) at the current residuals (scalar weights): minus the IRLS right-hand side
        for ``φ = w ψ(r)``."""
        n = self.n_free
        diag = np.zeros(n)
        rhs = np.zeros((n, 3))
        GK.assemble_scalar(n, self.u, self.ei, self.ej, self.w * weight(self.rm), self.d, diag, rhs)
        return -rhs


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """``Σ a b`` over two (n, 3) arrays, on this thread (numpy's ``vdot`` calls a threaded BLAS)."""
    return float(np.einsum("ij,ij->", a, b))


def _chordal(solver: _Solver, Qm: np.ndarray, R_fixed: np.ndarray) -> np.ndarray:
    """``argmin Σ wₑ ‖X_j − Qₑ X_i‖_F²`` over 3x3 matrices of the free nodes (fixed nodes at ``R_fixed``),
    each block projected to SO(3): (N, 3, 3)."""
    u, w, ei, ej = solver.u, solver.w, solver.ei, solver.ej
    n = solver.n_free
    a, b = u[ei], u[ej]
    diag = np.zeros((n, 3, 3))
    deg = np.bincount(a[a >= 0], w[a >= 0], n) + np.bincount(b[b >= 0], w[b >= 0], n)
    diag[:] = deg[:, None, None] * np.eye(3)
    wQ = w[:, None, None] * Qm
    rhs = np.zeros((n, 3, 3))
    jf = (b >= 0) & (a < 0)  # X_j free, X_i fixed: rhs_j += w Q X_i
    np.add.at(rhs, b[jf], wQ[jf] @ R_fixed[ei[jf]])
    fi = (a >= 0) & (b < 0)  # X_i free, X_j fixed: rhs_i += w Qᵀ X_j
    np.add.at(rhs, a[fi], np.swapaxes(wQ[fi], 1, 2) @ R_fixed[ej[fi]])
    off = -np.ascontiguousarray(np.swapaxes(wQ[solver.sys.both], 1, 2))  # H[i, j] = −w Qᵀ
    X = solver.sys.solve(diag, off, rhs, _PCG_RTOL_START)
    out = R_fixed.copy()
    free = u >= 0
    out[free] = project_so3(X[u[free]])
    return out


def rotation_graph(
    edges: Any,
    relative_quats: Any,
    weights: Any = None,
    n_nodes: int | None = None,
    *,
    information: Any = None,
    known_rotations: Any = None,
    loss: str = "geman-mcclure",
    scale: float | None = None,
    max_iter: int = 100,
    tol: float = 1e-6,
    covariance: bool = False,
    progress: Callable[[str, int], None] | None = None,
) -> RotationGraphResult:
    """Absolute rotations of the nodes of a view graph from relative rotations on its edges.

    Args:
        edges: ``(E, 2)`` integer node indices; edge ``e = (i, j)`` carries ``relative_quats[e]``.
        relative_quats: ``(E, 4)`` quaternions ``[w, x, y, z]`` of ``cam_j_from_cam_i = R_j R_i⁻¹``, where
            ``R_i`` is ``cam_i_from_world``. Any norm or sign.
        weights: ``(E,)`` non-negative edge weights (default 1), for example match or inlier counts: they
            multiply each edge's term. A zero-weight edge is ignored, and so is one whose weight is below 1e-12
            of the largest. Only the ratios matter.
        n_nodes: number of nodes ``N`` (default ``edges.max() + 1``).
        information: ``(E, 3, 3)`` symmetric positive-definite information matrices of the relative rotations:
            the inverse covariance of ``ε`` in ``Qₑ = exp(ε) ⊗ cam_j_from_cam_i``, a left perturbation in camera
            j's frame, rad⁻². Its shape ``Λ̂ = Λ / (tr Λ / 3)`` weighs the residual's axes
            (``rₑ = √(dₑᵀ Λ̂_world dₑ)``, the angle the robust loss sees) and its size ``tr Λ / 3`` multiplies
            the weight.
        known_rotations: rotations known beforehand (an IMU, an earlier reconstruction): a dict
            ``{node: quaternion}`` or a pair ``(nodes (K,), quaternions (K, 4))`` of ``cam_from_world``. They are
            held fixed, the result is in their frame, and there is no reference node.
        loss: the robust loss: ``"geman-mcclure"`` (default), ``"cauchy"`` or ``"huber"``.
        scale: the robust scale ``s`` in radians. Default: fitted to the data (below); given, it is used as is
            and the inlier noise is taken as ``σ = s / 2``.
        max_iter: IRLS iteration cap of each robust stage. tol: the last stage stops when the root mean square
            of the node steps is at most ``tol`` radians (IRLS converges linearly: the distance left is a few
            times the last step).
        covariance: also compute each node's rotation covariance from the final system (its sparse factor's
            selected inverse; refused when that factor would exceed 2 GB).
        progress: called as ``progress(stage, iteration)`` after every IRLS iteration (stages ``"l1"``,
            ``"robust"``, ``"inliers"``).

    Method:

    1. **Components.** Edges of weight > 0 make the graph. Without known rotations the largest connected
       component is solved, in the frame of its smallest node (``ref_node``); with known rotations every
       component holding one is. Nodes of any other component are reported unsolved (NaN rows,
       ``solved = False``) with a :class:`GraphWarning` that gives the components' sizes; nothing is dropped
       silently.
    2. **Chordal start** ``argmin Σ wₑ ‖X_j − Qₑ X_i‖_F²`` over 3x3 matrices, each then projected to SO(3)
       (Martinec & Pajdla, CVPR 2007; Hartley et al., IJCV 2013). Outliers spread uniformly over SO(3) average
       out of it (their mean rotation matrix is zero), and so do 180° flips about a fixed axis in random edges
       (``(I + F)/2`` projects to the identity); it needs no spanning tree, so no single bad edge decides a
       node.
    3. **L1 stage**: IRLS for ``min Σ wₑ |dₑ|`` (weights ``wₑ / max(|dₑ|, 1e-4)``), at most 20 steps, from
       which outliers no longer pull the estimate as L2 does (Chatterjee & Govindu's L1RA, ICCV 2013).
       ``dₑ = log(R_j⁻¹ Qₑ R_i)`` is the world-frame residual; each step solves the weighted graph-Laplacian
       system ``min Σ φₑ |dₑ + x_i − x_j|²`` and moves ``R_i ← R_i exp(x_i)``.
    4. **Robust stages** (IRLS with the loss ``ρ`` at scale ``s``, weights ``φₑ = wₑ ρ'(rₑ)/rₑ``; Geman-McClure
       as in Chatterjee & Govindu, TPAMI 2018). The scale is fitted to the residuals: an EM fit of a mixture
       of Gaussian inliers (rotation vectors ``N(0, σ² I₃)``, so Maxwell-distributed angles) and outliers
       uniform on SO(3) (angle density ``(1 − cos r)/π``) gives ``σ``, and ``s = 2 σ``. The outliers are a
       component of the model, not part of a spread, so ``σ`` does not grow with their share (measured: the
       same σ within 10 % at 0 %, 30 % and 50 % uniform outliers). After each stage ``σ`` is fitted again to
       the new residuals, until it moves by less than 5 % (at most 4 stages).
    5. **Classification and re-solve.** Edges with ``rₑ ≤ 3.368 σ`` (``√χ²₃(0.99)``: 99 % of Gaussian
       inliers) are inliers; the rest get weight zero and the robust IRLS runs again on the inliers. Nodes that
       the inliers do not join to the reference (or a known rotation) keep their estimate, flagged
       ``supported = False``.
    6. **Covariance** (``covariance=True``): ``σ₀² H⁻¹`` with ``H`` the final IRLS system and ``σ₀² = Σ φₑ rₑ² /
       (3 (E_in − N_free))`` the a-posteriori variance of unit weight, rotated into the reference frame.

    The linear systems are solved by a sparse Cholesky factorisation with a minimum-degree ordering where its
    fill is small (chains, trees, video), and by conjugate gradients with a block-Jacobi preconditioner
    elsewhere (random and dense graphs, whose Laplacians are well conditioned): memory linear in the edges.

    Returns:
        :class:`RotationGraphResult`. Non-convergence is reported by ``converged = False``, not raised.

    Raises:
        PosekitError: bad shapes, non-integer / negative / out-of-range node indices, self-loops, zero or
            non-finite quaternions, bad weights or information matrices, bad known rotations, bad options.
    """
    t0 = time.perf_counter()
    lo = choose(GraphLoss, loss, "loss")
    tol_f, max_iter = check_iter_args(tol, max_iter)
    e, Qn, n = _validate_edges(edges, relative_quats, n_nodes)
    w, shape = _validate_weights(weights, information, e.shape[0])
    if scale is not None:
        if isinstance(scale, bool) or not isinstance(scale, (int, float, np.floating)) or not (0 < scale < np.inf):
            raise PosekitError(f"scale: expected a positive number of radians, got {scale!r}")
    if not isinstance(covariance, (bool, np.bool_)):
        raise PosekitError(f"covariance: expected True or False, got {covariance!r}")
    known = _validate_known(known_rotations, n) if known_rotations is not None else None

    # 1. components
    live = w > 0
    comps = connected_components(n, e[live, 0], e[live, 1])
    comps.sort(key=lambda c: (-c.size, int(c[0])))
    sizes = tuple(int(c.size) for c in comps)
    solved = np.zeros(n, dtype=bool)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    ref_node: int | None
    if known is None:
        solved[comps[0]] = True
        ref_node = int(comps[0][0])
        fixed_nodes = np.array([ref_node])
    else:
        has = np.zeros(n, dtype=bool)
        has[known[0]] = True
        for c in comps:
            if has[c].any():
                solved[c] = True
        ref_node = None
        fixed_nodes = known[0]
        q[known[0]] = known[1]
    if not solved.all():
        left = [int(c.size) for c in comps if not solved[c[0]]]
        warnings.warn(
            f"view graph is not connected: components of {_fmt_sizes(list(sizes))} nodes; solved "
            f"{int(solved.sum())} of {n} nodes, {n - int(solved.sum())} in {len(left)} other component(s) left "
            f"unsolved (solved = False)" + ("" if known is None else "; no known rotation reaches them"),
            GraphWarning,
            stacklevel=2,
        )
    u = np.full(n, -1, dtype=np.int64)
    free = solved.copy()
    free[fixed_nodes] = False
    u[free] = np.arange(int(free.sum()))
    sel = solved[e[:, 0]] & solved[e[:, 1]]
    es, Qs, ws = e[sel], Qn[sel], w[sel]
    shp = None if shape is None else shape[sel]
    solver = _Solver(es, Qs, ws, shp, n, u, q, progress)

    # 2. chordal start
    R_fixed = Q.to_matrix(q)
    R0 = _chordal(solver, Q.to_matrix(Qs), R_fixed)
    q[:] = Q.from_matrix(R0)
    if known is not None:
        q[known[0]] = known[1]
    solver.q = q
    init = q.copy()

    # 3. L1
    solver.irls(lambda r: 1.0 / np.maximum(r, _L1_DELTA), "l1", _L1_ITERS, max(tol_f, _L1_TOL), rtol=_L1_RTOL)

    # 4. robust stages
    livs = ws > 0
    if scale is not None:
        sigma = float(scale) / _SCALE_PER_SIGMA
        s = float(scale)
        solver.robust(lo, s, "robust", max_iter, tol_f)
    else:
        sigma = _fit_sigma(solver.rm[livs])
        for stage in range(_SCALE_STAGES):
            s = _SCALE_PER_SIGMA * sigma
            stage_tol = max(tol_f, _FIRST_STAGE_TOL if stage == 0 else _STAGE_TOL)
            solver.robust(lo, s, "robust", max_iter, stage_tol)
            new = _fit_sigma(solver.rm[livs], sigma)
            settled = abs(new - sigma) <= _SCALE_SETTLED * sigma
            sigma = new
            if settled:
                break
        s = _SCALE_PER_SIGMA * sigma
    # nodes caught in a wrong basin (a node turned 180° whose flipped edges agree with it): local consensus
    # moves them where most of their edges agree, then the robust stage runs again from there
    thr = _INLIER_PER_SIGMA * sigma
    if _relocate(solver, thr):
        solver.robust(lo, s, "robust", max_iter, max(tol_f, _STAGE_TOL))

    # 5. classification and re-solve on the inliers
    inl = livs & (solver.rm <= thr)
    supported = _supported(n, es[inl], fixed_nodes, solved)
    unsupported_free = free & ~supported
    if unsupported_free.any():
        warnings.warn(
            f"{int(unsupported_free.sum())} solved node(s) have no inlier edge path to the "
            f"{'reference camera' if known is None else 'known rotations'}; they keep their robust estimate "
            f"(supported = False)",
            GraphWarning,
            stacklevel=2,
        )
        u2 = u.copy()
        u2[unsupported_free] = -1
        keep = u2 >= 0
        u2[keep] = np.arange(int(keep.sum()))
        done = solver.iterations
        solver = _Solver(es, Qs, ws * inl, shp, n, u2, q, progress)
        solver.iterations = done
    else:
        solver.w = ws * inl
    converged = solver.robust(lo, s, "inliers", max_iter, tol_f)
    total = solver.iterations
    cov = None
    var_factor = float("nan")
    if covariance:
        cov, var_factor = _covariance(solver, lo, s, thr, n, ref_node, q, solved)

    out = _in_reference(q, ref_node, solved)
    init_out = _in_reference(init, ref_node, solved)
    res = np.full(e.shape[0], np.nan)
    solver.residuals()
    res[sel] = solver.r
    inlier_mask = np.zeros(e.shape[0], dtype=bool)
    inlier_mask[sel] = inl
    return RotationGraphResult(
        cam_from_ref=out,
        residuals_rad=res,
        inlier_mask=inlier_mask,
        iterations=total,
        converged=converged,
        chordal_init=init_out,
        scale_rad=float(s),
        solved=solved,
        supported=supported,
        ref_node=ref_node,
        noise_rad=float(sigma),
        inlier_threshold_rad=float(thr),
        component_sizes=sizes,
        covariance=cov,
        variance_factor=var_factor,
        seconds=time.perf_counter() - t0,
    )


def _in_reference(q: np.ndarray, ref_node: int | None, solved: np.ndarray) -> np.ndarray:
    """``canonical(q_i ⊗ q_ref*)`` (N, 4), the reference node exactly the identity, unsolved rows NaN; without a
    reference node (known rotations fix the frame) ``q`` itself, canonical."""
    out = q if ref_node is None else Q.multiply(q, Q.conjugate(q[ref_node]))
    out = Q.canonical(Q.normalize(out))
    if ref_node is not None:
        out[ref_node] = [1.0, 0.0, 0.0, 0.0]
    out[~solved] = np.nan
    return out


def _relocate(solver: _Solver, thr: float) -> int:
    """:func:`GK.relocate_nodes` over the solver's graph (edges of weight > 0); returns the nodes moved."""
    n = solver.n
    ends = np.concatenate([solver.ei, solver.ej])
    order = np.argsort(ends, kind="stable")
    inc = np.ascontiguousarray(order % solver.ei.size)
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(ends, minlength=n), out=ptr[1:])
    moved = int(GK.relocate_nodes(solver.q, solver.u, solver.ei, solver.ej, solver.Qn, solver.w, ptr, inc,
                                  math.cos(0.5 * thr)))
    return moved


def _fit_sigma(r: np.ndarray, start: float | None = None) -> float:
    """The inlier noise σ (per axis, radians) of residual angles ``r`` by :func:`GK.maxwell_uniform_em`, started
    from the 25 % quantile (the inliers' median at 50 % outliers: ``1.54 σ`` for a Maxwell law) or ``start``."""
    if r.size == 0:
        return _SIGMA_FLOOR
    s0 = start if start is not None else float(np.quantile(r, 0.25)) / 1.54
    s0 = max(s0, _SIGMA_FLOOR)
    sigma, _ = GK.maxwell_uniform_em(np.ascontiguousarray(r, dtype=np.float64), s0, 500, 1e-6)
    return max(float(sigma), _SIGMA_FLOOR)


def _supported(n: int, e_in: np.ndarray, fixed: np.ndarray, solved: np.ndarray) -> np.ndarray:
    """Nodes joined to a fixed node by edges ``e_in``; the fixed nodes themselves count."""
    out = np.zeros(n, dtype=bool)
    if e_in.size:
        comps = connected_components(n, e_in[:, 0], e_in[:, 1])
        label = np.empty(n, dtype=np.int64)
        for k, c in enumerate(comps):
            label[c] = k
        good = np.zeros(len(comps), dtype=bool)
        good[label[fixed]] = True
        out = good[label]
    out[fixed] = True
    return out & solved


def _robust_slope(r: np.ndarray, loss: str, s: float) -> np.ndarray:
    """``r ψ'(r)`` of :func:`_robust_weight`'s ψ."""
    if loss == GraphLoss.GEMAN_MCCLURE:
        return -4.0 * s**4 * r * r / (s * s + r * r) ** 3
    if loss == GraphLoss.CAUCHY:
        t = (r / s) ** 2
        return -2.0 * t / (1.0 + t) ** 2
    return np.where(r <= s, 0.0, -s / np.maximum(r, TINY))


def _m_estimator_inflation(loss: str, scale_per_sigma: float, thr_per_sigma: float) -> float:
    """``κ / τ`` for Gaussian inliers (rotation vectors ``N(0, σ² I₃)``, σ = 1) kept up to ``thr_per_sigma``:
    ``κ = E[ψ² r²/3] / E[ψ + r ψ'/3]²`` the variance of the M-estimator's step against least squares' (Huber,
    Robust Statistics, 1981: ``E[η²] / E[η']²`` for the influence ``η(d) = ψ(|d|) d``), and
    ``τ = E[r²/3]`` the shrinking of the residuals' variance by the cut, both over the kept residuals
    (Maxwell density ``√(2/π) r² e^(−r²/2)``, integrated on a fine grid)."""
    r = np.linspace(0.0, thr_per_sigma, 4001)
    dens = r * r * np.exp(-0.5 * r * r)
    dens /= dens.sum()
    psi = _robust_weight(r, loss, scale_per_sigma)
    slope = psi + _robust_slope(r, loss, scale_per_sigma) / 3.0
    kappa = float(np.sum(dens * psi**2 * r**2) / 3.0 / np.sum(dens * slope) ** 2)
    tau = float(np.sum(dens * r * r) / 3.0)
    return kappa / tau


def _covariance(solver: _Solver, lo: str, s: float, thr: float, n: int, ref_node: int | None, q: np.ndarray,
                solved: np.ndarray) -> tuple[np.ndarray, float]:
    """Per-node covariance ``σ₀² κ/τ [H⁻¹]_ii`` with ``H = Σ_inliers wₑ Bₑ Λ̂ₑ Bₑᵀ`` the inliers' least-squares
    system, ``σ₀² = Σ wₑ rₑ² / (3 (E_in − N_free))`` their a-posteriori variance of unit weight and ``κ/τ`` the
    robust estimator's variance against least squares' on the kept Gaussian inliers
    (:func:`_m_estimator_inflation`; 1.41 for the default Geman-McClure at ``s = 2σ`` cut at ``3.368 σ``)."""
    solver.residuals()
    r = solver.rm
    inl = solver.w > 0
    nf = solver.n_free
    cov = np.full((n, 3, 3), np.nan)
    cov[solved] = 0.0
    m_in = int(inl.sum())
    dof = 3 * (m_in - nf)
    if dof <= 0 or nf == 0:
        return cov, float("nan")
    var_ls = float(np.sum((solver.w * r**2)[inl]) / dof)
    sig = math.sqrt(var_ls)  # the inliers' noise, per axis
    var = var_ls * _m_estimator_inflation(lo, s / sig, thr / sig)
    phi = solver.w.copy()
    both = solver.sys.both
    if solver.shape_w is None:
        diag = np.zeros(nf)
        rhs = np.zeros((nf, 3))
        GK.assemble_scalar(nf, solver.u, solver.ei, solver.ej, phi, solver.d, diag, rhs)
        inv = solver.sys.diag_inverse(diag[:, None, None], -phi[both][:, None, None])[:, 0, 0]
        blocks = inv[:, None, None] * np.eye(3)
    else:
        W = phi[:, None, None] * solver.shape_w
        diag3 = np.zeros((nf, 3, 3))
        rhs = np.zeros((nf, 3))
        GK.assemble_block(nf, solver.u, solver.ei, solver.ej, W, solver.d, diag3, rhs)
        blocks = solver.sys.diag_inverse(diag3, -W[both])
    free = solver.u >= 0
    C = var * blocks[solver.u[free]]
    if ref_node is not None:  # world-frame δ of R_i exp(δ) is R_ref δ in the reference frame
        Rr = Q.to_matrix(q[ref_node])
        C = Rr @ C @ Rr.T
    cov[free] = C
    return cov, var
