"""Compiled loops behind :mod:`posekit.graph` (numba, cached on disk): one pass over the edges each.

Nodes carry unit quaternions ``q_i`` (``[w, x, y, z]``, ``cam_i_from_world``); edge ``e = (i, j)`` carries
``Q_e = cam_j_from_cam_i``. Its residual is the world-frame rotation vector ``d_e = log(q_j* ⊗ Q_e ⊗ q_i)``
(zero on a consistent edge), and an update ``x`` moves each node to ``q_i ⊗ exp(x_i)``, so that to first order
``d_e`` becomes ``d_e + x_i − x_j``.

The linear systems are over the *free* nodes only: ``u[node]`` is a node's unknown index, or −1 for a node
held fixed (the reference camera, known rotations). They are made of ``bs x bs`` blocks (``bs`` 1 for scalar
weights, 3 for information matrices and the chordal start): a diagonal block per free node and, for each edge
between two free nodes, the block ``H[u_i, u_j] = off[e]`` (and its transpose at ``H[u_j, u_i]``).
:func:`block_pcg` solves them by conjugate gradients with a block-Jacobi preconditioner;
:mod:`posekit._sparse` factors them when the fill allows.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ._batch import jit
from ._interp_kernels import _qmul  # the Hamilton product of two 4-tuples

# the loops with no scatter run on numba's threads where the work is large enough to pay for them (one thread in
# batch workers, which set it so); below, one thread: on a busy machine a parallel loop over a small graph waits
# on its threads far longer than it works (measured on a loaded 2-core machine: 8 ms a call on Madrid's 23,000
# edges, against 0.1 ms on one thread)
_pjit = nb.njit(cache=True, nogil=True, parallel=True, fastmath=False, error_model="numpy")
_inline = nb.njit(cache=True, nogil=True, fastmath=False, error_model="numpy", inline="always")
_PARALLEL_MIN_WORK = 200_000  # edges (residuals) or stored blocks (products) from which the loops go parallel


@_inline
def _edge_residual(k, q, ei, ej, qe, d, r):
    i, j = ei[k], ej[k]
    tw, tx, ty, tz = _qmul((qe[k, 0], qe[k, 1], qe[k, 2], qe[k, 3]), (q[i, 0], q[i, 1], q[i, 2], q[i, 3]))
    w, x, y, z = _qmul((q[j, 0], -q[j, 1], -q[j, 2], -q[j, 3]), (tw, tx, ty, tz))
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    vn = math.sqrt(x * x + y * y + z * z)
    ang = 2.0 * math.atan2(vn, w)
    f = ang / vn if vn > 1e-150 else 2.0 / max(w, 1e-300)
    d[k, 0], d[k, 1], d[k, 2] = f * x, f * y, f * z
    r[k] = ang


@_pjit
def _edge_residuals_threads(q, ei, ej, qe, d, r):
    for k in nb.prange(ei.shape[0]):
        _edge_residual(k, q, ei, ej, qe, d, r)


@jit
def _edge_residuals_serial(q, ei, ej, qe, d, r):
    for k in range(ei.shape[0]):
        _edge_residual(k, q, ei, ej, qe, d, r)


def edge_residuals(q, ei, ej, qe, d, r):
    """``d[e] = log(q_j* ⊗ Q_e ⊗ q_i)`` (E, 3) and ``r[e] = |d[e]|`` (E,), radians in ``[0, π]``."""
    if ei.shape[0] >= _PARALLEL_MIN_WORK:
        _edge_residuals_threads(q, ei, ej, qe, d, r)
    else:
        _edge_residuals_serial(q, ei, ej, qe, d, r)


@jit
def apply_step(q, u, x):
    """``q_i ← normalize(q_i ⊗ exp(x[u_i]))`` for every free node (``u_i >= 0``); returns ``max |x|`` and the
    root mean square ``|x|`` over the free nodes."""
    big = 0.0
    tot = 0.0
    cnt = 0
    for i in range(q.shape[0]):
        k = u[i]
        if k < 0:
            continue
        vx, vy, vz = x[k, 0], x[k, 1], x[k, 2]
        th = math.sqrt(vx * vx + vy * vy + vz * vz)
        big = max(big, th)
        tot += th * th
        cnt += 1
        h = 0.5 * th
        s = math.sin(h) / th if th > 1e-150 else 0.5
        w, a, b, c = _qmul((q[i, 0], q[i, 1], q[i, 2], q[i, 3]), (math.cos(h), s * vx, s * vy, s * vz))
        nrm = math.sqrt(w * w + a * a + b * b + c * c)
        q[i, 0], q[i, 1], q[i, 2], q[i, 3] = w / nrm, a / nrm, b / nrm, c / nrm
    return big, math.sqrt(tot / max(cnt, 1))


@jit
def assemble_scalar(n_free, u, ei, ej, phi, d, diag, rhs):
    """Normal equations of ``min Σ φₑ |dₑ + x_i − x_j|²`` with scalar weights: ``diag`` (n_free,) the weighted
    degrees, ``rhs`` (n_free, 3) ``= Σ_{e→k} φₑ dₑ − Σ_{k→e} φₑ dₑ`` (fixed nodes contribute ``x = 0``)."""
    diag[:] = 0.0
    rhs[:] = 0.0
    for k in range(ei.shape[0]):
        p = phi[k]
        a, b = u[ei[k]], u[ej[k]]
        if a >= 0:
            diag[a] += p
            for c in range(3):
                rhs[a, c] -= p * d[k, c]
        if b >= 0:
            diag[b] += p
            for c in range(3):
                rhs[b, c] += p * d[k, c]


@jit
def assemble_block(n_free, u, ei, ej, W, d, diag, rhs):
    """As :func:`assemble_scalar` with a 3x3 weight ``W[e]`` per edge: ``diag`` (n_free, 3, 3), ``rhs``
    (n_free, 3) ``= Σ_{e→k} Wₑ dₑ − Σ_{k→e} Wₑ dₑ``."""
    diag[:] = 0.0
    rhs[:] = 0.0
    for k in range(ei.shape[0]):
        a, b = u[ei[k]], u[ej[k]]
        for r in range(3):
            wd = W[k, r, 0] * d[k, 0] + W[k, r, 1] * d[k, 1] + W[k, r, 2] * d[k, 2]
            if a >= 0:
                rhs[a, r] -= wd
                for c in range(3):
                    diag[a, r, c] += W[k, r, c]
            if b >= 0:
                rhs[b, r] += wd
                for c in range(3):
                    diag[b, r, c] += W[k, r, c]


@_inline
def _matvec_row(i, diag, rowptr, col, eidx, tr, off, x, y):
    bs = diag.shape[1]
    nk = x.shape[2]
    if bs == 1 and nk == 3:  # scalar weights, a rotation vector's three axes: one pass over the row
        d = diag[i, 0, 0]
        s0, s1, s2 = d * x[i, 0, 0], d * x[i, 0, 1], d * x[i, 0, 2]
        for t in range(rowptr[i], rowptr[i + 1]):
            j = col[t]
            a = off[eidx[t], 0, 0]
            s0 += a * x[j, 0, 0]
            s1 += a * x[j, 0, 1]
            s2 += a * x[j, 0, 2]
        y[i, 0, 0], y[i, 0, 1], y[i, 0, 2] = s0, s1, s2
        return
    for r in range(bs):
        for c in range(nk):
            s = 0.0
            for m in range(bs):
                s += diag[i, r, m] * x[i, m, c]
            for t in range(rowptr[i], rowptr[i + 1]):
                j = col[t]
                e = eidx[t]
                if tr[t]:
                    for m in range(bs):
                        s += off[e, m, r] * x[j, m, c]
                else:
                    for m in range(bs):
                        s += off[e, r, m] * x[j, m, c]
            y[i, r, c] = s


@_pjit
def _matvec_threads(diag, rowptr, col, eidx, tr, off, x, y):
    for i in nb.prange(diag.shape[0]):
        _matvec_row(i, diag, rowptr, col, eidx, tr, off, x, y)


@jit
def _matvec_serial(diag, rowptr, col, eidx, tr, off, x, y):
    for i in range(diag.shape[0]):
        _matvec_row(i, diag, rowptr, col, eidx, tr, off, x, y)


def matvec_threads(diag: np.ndarray, col: np.ndarray) -> bool:
    """Whether :func:`matvec` runs on numba's threads for this system."""
    return bool(col.shape[0] * diag.shape[1] * diag.shape[1] >= _PARALLEL_MIN_WORK)


def matvec(diag, rowptr, col, eidx, tr, off, x, y):
    """``y = H x`` for the block system (``x``, ``y`` (n, bs, k)) row by row: row ``i`` holds the blocks
    ``off[eidx[t]]`` (transposed where ``tr[t]``) at columns ``col[t]``, ``t`` in ``rowptr[i]:rowptr[i + 1]``
    (:func:`rows_of_edges`)."""
    if matvec_threads(diag, col):
        _matvec_threads(diag, rowptr, col, eidx, tr, off, x, y)
    else:
        _matvec_serial(diag, rowptr, col, eidx, tr, off, x, y)


def rows_of_edges(n: int, src: np.ndarray, dst: np.ndarray):
    """The row lists of :func:`matvec` for ``H[src[e], dst[e]] = off[e]`` and ``H[dst[e], src[e]] = off[e]ᵀ``:
    ``(rowptr (n + 1,), col, eidx, tr)``, each row's entries in edge order."""
    m = src.size
    rows = np.concatenate([src, dst])
    order = np.argsort(rows, kind="stable")
    col = np.concatenate([dst, src])[order]
    eidx = np.concatenate([np.arange(m), np.arange(m)])[order]
    tr = np.concatenate([np.zeros(m, dtype=np.bool_), np.ones(m, dtype=np.bool_)])[order]
    rowptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=n), out=rowptr[1:])
    return rowptr, np.ascontiguousarray(col), np.ascontiguousarray(eidx), np.ascontiguousarray(tr)


@jit
def _precondition(pinv, r, z):
    n, bs, nk = r.shape
    for i in range(n):
        for a in range(bs):
            for c in range(nk):
                s = 0.0
                for t in range(bs):
                    s += pinv[i, a, t] * r[i, t, c]
                z[i, a, c] = s


@jit
def _col_dot(a, b, c):
    """``Σ_i,r a[i, r, c] b[i, r, c]``: column ``c`` of two ``(n, bs, k)`` blocks of vectors."""
    s = 0.0
    for i in range(a.shape[0]):
        for r in range(a.shape[1]):
            s += a[i, r, c] * b[i, r, c]
    return s


@jit
def block_pcg(diag, rowptr, col, eidx, tr, off, b, pinv, rtol, max_iter, threads):
    """Conjugate gradients on ``H x = b`` (``b`` (n, bs, k), the ``k`` columns solved side by side) with the
    block-Jacobi preconditioner ``pinv`` (n, bs, bs) (the inverses of the diagonal blocks). Stops when every
    column's residual is at most ``rtol`` times its right-hand side. Returns ``(x, iterations, ok)``; ``ok`` is
    False when a direction of non-positive curvature shows up (H is not positive definite) or ``max_iter`` is
    reached first. ``threads``: the products on numba's threads (see :func:`matvec`)."""
    n, bs, nk = b.shape
    x = np.zeros_like(b)
    r = b.copy()
    z = np.empty_like(b)
    ap = np.empty_like(b)
    _precondition(pinv, r, z)
    p = z.copy()
    rz = np.zeros(nk)
    bn = np.zeros(nk)
    active = np.ones(nk, dtype=np.bool_)
    for c in range(nk):
        rz[c] = _col_dot(r, z, c)
        bn[c] = math.sqrt(_col_dot(b, b, c))
        if bn[c] == 0.0:
            active[c] = False
    for it in range(max_iter + 1):
        done = True
        for c in range(nk):
            if active[c]:
                if math.sqrt(_col_dot(r, r, c)) <= rtol * bn[c]:
                    active[c] = False
                else:
                    done = False
        if done:
            return x, it, True
        if it == max_iter:
            break
        if threads:
            _matvec_threads(diag, rowptr, col, eidx, tr, off, p, ap)
        else:
            _matvec_serial(diag, rowptr, col, eidx, tr, off, p, ap)
        for c in range(nk):
            if not active[c]:
                continue
            pap = _col_dot(p, ap, c)
            if not pap > 0.0:
                return x, it, False
            alpha = rz[c] / pap
            for i in range(n):
                for a in range(bs):
                    x[i, a, c] += alpha * p[i, a, c]
                    r[i, a, c] -= alpha * ap[i, a, c]
        _precondition(pinv, r, z)
        for c in range(nk):
            if not active[c]:
                continue
            s = _col_dot(r, z, c)
            beta = s / rz[c]
            rz[c] = s
            for i in range(n):
                for a in range(bs):
                    p[i, a, c] = z[i, a, c] + beta * p[i, a, c]
    return x, max_iter, False


@jit
def maxwell_uniform_em(r, sigma0, max_iter, rtol):
    """Fit a two-part mixture to residual angles ``r`` (radians, in ``[0, π]``): inliers whose rotation vector
    is ``N(0, σ² I₃)`` (so ``r`` is Maxwell distributed, density ``√(2/π) r² e^(−r²/2σ²) / σ³``) and outliers
    uniform on SO(3) (angle density ``(1 − cos r)/π``), by EM from ``σ = sigma0`` and an inlier share of 1/2,
    until σ moves by at most ``rtol`` of itself. Returns ``(σ, inlier share)``."""
    m = r.shape[0]
    r2 = np.empty(m)
    # the log-likelihood ratio inlier : outlier is a(r) − 3 log σ − r²/2σ² + log(π_in / π_out)
    a = np.empty(m)
    for k in range(m):
        x = r[k]
        r2[k] = x * x
        a[k] = 0.5 * math.log(2.0 / math.pi) + 2.0 * math.log(max(x, 1e-300)) \
            - math.log(max(1.0 - math.cos(x), 1e-300) / math.pi)
    s = sigma0
    pin = 0.5
    for _ in range(max_iter):
        num = 0.0
        den = 0.0
        c = math.log(pin / (1.0 - pin)) - 3.0 * math.log(s)
        h = 0.5 / (s * s)
        for k in range(m):
            t = a[k] + c - h * r2[k]
            g = 1.0 / (1.0 + math.exp(-t)) if t > -700.0 else 0.0
            num += g * r2[k]
            den += g
        if not den > 0.0:
            break
        s_new = max(math.sqrt(num / (3.0 * den)), 1e-12)
        pin = min(max(den / m, 1e-6), 1.0 - 1e-9)
        done = abs(s_new - s) <= rtol * s
        s = s_new
        if done:
            break
    return s, pin



@jit
def relocate_nodes(q, u, ei, ej, qe, w, ptr, inc, cos_half_thr):
    """One Gauss-Seidel sweep of local consensus over the free nodes: each incident edge ``e`` of node ``i``
    proposes ``q_i`` from its other end (``Q_e* ⊗ q_j`` for ``e = (i, j)``, ``Q_e ⊗ q_a`` for ``e = (a, i)``);
    the proposal with the largest weight of proposals within the threshold angle (``|⟨p, p'⟩| >= cos(θ/2)``)
    replaces ``q_i`` when that weight beats the current estimate's. ``ptr``, ``inc``: the incident edges of
    node ``i`` are ``inc[ptr[i]:ptr[i + 1]]``. Returns the number of nodes moved."""
    moved = 0
    deg_max = 0
    for i in range(q.shape[0]):
        deg_max = max(deg_max, ptr[i + 1] - ptr[i])
    cand = np.empty((deg_max, 4))
    cw = np.empty(deg_max)
    for i in range(q.shape[0]):
        if u[i] < 0:
            continue
        k = 0
        for t in range(ptr[i], ptr[i + 1]):
            e = inc[t]
            if w[e] <= 0.0:
                continue
            if ei[e] == i:
                j = ej[e]
                a, b, c, d = _qmul((qe[e, 0], -qe[e, 1], -qe[e, 2], -qe[e, 3]), (q[j, 0], q[j, 1], q[j, 2], q[j, 3]))
            else:
                j = ei[e]
                a, b, c, d = _qmul((qe[e, 0], qe[e, 1], qe[e, 2], qe[e, 3]), (q[j, 0], q[j, 1], q[j, 2], q[j, 3]))
            cand[k, 0], cand[k, 1], cand[k, 2], cand[k, 3] = a, b, c, d
            cw[k] = w[e]
            k += 1
        if k < 2:
            continue
        cur = 0.0
        for s in range(k):
            dot = abs(cand[s, 0] * q[i, 0] + cand[s, 1] * q[i, 1] + cand[s, 2] * q[i, 2] + cand[s, 3] * q[i, 3])
            if dot >= cos_half_thr:
                cur += cw[s]
        best = cur
        arg = -1
        for s in range(k):
            sup = 0.0
            for t in range(k):
                dot = abs(cand[s, 0] * cand[t, 0] + cand[s, 1] * cand[t, 1] + cand[s, 2] * cand[t, 2]
                          + cand[s, 3] * cand[t, 3])
                if dot >= cos_half_thr:
                    sup += cw[t]
            if sup > best:
                best = sup
                arg = s
        if arg >= 0:
            for c in range(4):
                q[i, c] = cand[arg, c]
            moved += 1
    return moved
