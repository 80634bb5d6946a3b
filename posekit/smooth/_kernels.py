"""Compiled loops behind :mod:`posekit.smooth`'s spline (numba, cached on disk).

The spline solves banded normal equations: 3 unknowns per frame (a rotation-vector correction or a position
correction), coupled by the jerk penalty to the three neighbours on either side (a jerk residual spans four
frames). Interleaving the unknowns (index ``3 k + axis``) makes that a symmetric banded matrix of half-bandwidth
``P = 11``, stored as its lower band ``band[r, r - c] = M[r, c]`` for ``0 <= r - c <= P`` (:func:`assemble`).
The solvers here are a banded Cholesky factorisation (``O(n P²)``), banded forward/back substitution
(``O(n P)``), and the selected inverse inside the band (Takahashi's recurrence, ``O(n P²)``), which gives the
diagonal blocks of ``M⁻¹`` for the trace of the smoother matrix (GCV) and for the posterior covariance. All run
in linear time.

A first run compiles every kernel it calls (numba, seconds each), so the entry points choose in Python: a kernel
calls another only where the callee is small (a callee's machine code is compiled again into each caller's), and up
to :data:`SMALL` frames an entry point uses numpy or a general kernel the fit compiles anyway wherever that gives
the same bits (issue 30: a cheap first run).
"""

from __future__ import annotations

import math
import os
from typing import Any

import numba as nb
import numpy as np

from .._batch import jit as _jit

_row = nb.njit(cache=True, nogil=True, fastmath=False, error_model="numpy", inline="always")  # one row of a loop
# helpers only kernels call: without numba's Python- and C-callable wrappers (most of a small helper's compile time;
# the machine code is the same). Calling one from Python crashes the interpreter, so they stay private.
_hjit = nb.njit(cache=True, nogil=True, fastmath=False, error_model="numpy",  # type: ignore[call-overload]
                no_cpython_wrapper=True, no_cfunc_wrapper=True)  # (numba's stubs lack these two options)

P = 11  # half-bandwidth: a jerk residual couples four consecutive frames (3 unknowns each, interleaved)
# Up to this many frames (unless this process has the kernel already: _compiled), the entry points that have a
# general twin or a numpy equivalent with the same bits use it
# (cholesky_band at P, score_fits, score_setup, assemble_iso, penalty_coefficients, running_median, window_sums,
# row_norms, distances): the specialised kernels are faster only on long inputs, and a small file's first run then
# compiles fewer kernels (numba compiles each on its first call; `posekit smooth` of 300 poses compiled 41 kernels
# in about 11 s, now 16 in about 4 s). tests/test_smooth_firstrun.py checks every pair bit for bit.
SMALL = 2000


def _compiled(kernel: Any, n: int) -> bool:
    """Whether an entry point runs its specialised kernel on ``n`` frames: past :data:`SMALL`, where this process has
    that kernel already, or where the kernel is in the disk cache (an earlier run compiled it: loading it costs
    milliseconds); the same bits either way. So only a first run, or runs that never met a long input, take the
    numpy side."""
    return n > SMALL or bool(kernel.signatures) or _cached(kernel)


def _cached(kernel: Any) -> bool:
    """Whether numba's disk cache holds an index for ``kernel`` (numba's own file, ``<name>-<line>.pyXY.nbi``)."""
    try:
        return os.path.exists(kernel._cache._cache_file._index_path)
    except AttributeError:  # another numba's internals: take the numpy side, the same bits
        return False


# ---------------------------------------------------------------------------------------------- banded algebra
@_row
def _chol_row(band, inv, i, p):
    """Row ``i`` of :func:`cholesky_band` (any half-width ``p``) up to its pivot: the row's entries left of the
    diagonal, and the pivot's square ``s`` returned (the caller checks ``s > 0`` and takes the root)."""
    j0 = max(0, i - p)
    for j in range(j0, i):
        s = band[i, i - j]
        for k in range(max(j0, j - p), j):
            s -= band[i, i - k] * band[j, j - k]
        band[i, i - j] = s * inv[j]
    s = band[i, 0]
    for k in range(j0, i):
        x = band[i, i - k]
        s -= x * x
    return s


@_row
def _chol_row3(band, inv, i):
    """:func:`_chol_row` for half-width 3 and ``i >= 3``, unrolled."""
    a3 = band[i, 3] * inv[i - 3]
    a2 = (band[i, 2] - a3 * band[i - 2, 1]) * inv[i - 2]
    a1 = (band[i, 1] - a3 * band[i - 1, 2] - a2 * band[i - 1, 1]) * inv[i - 1]
    band[i, 3] = a3
    band[i, 2] = a2
    band[i, 1] = a1
    return band[i, 0] - a1 * a1 - a2 * a2 - a3 * a3


@_row
def _selinv_row(L, Z, i, p, n):
    """Row ``i`` of :func:`selinv_band` by the general recurrence (``Z`` known below row ``i``)."""
    kmax = min(n - 1, i + p)
    lii = L[i, 0]
    for j in range(kmax, i - 1, -1):
        s = 0.0
        for k in range(i + 1, kmax + 1):
            zkj = Z[k, k - j] if k >= j else Z[j, j - k]  # Z[k, j] with symmetric access
            s += L[k, k - i] * zkj
        if j == i:
            Z[i, 0] = (1.0 / lii - s) / lii
        else:
            Z[j, j - i] = -s / lii


@_row
def _selinv_row3(L, Z, i):
    """:func:`_selinv_row` for half-width 3 with rows ``i+1 .. i+3`` of ``Z`` known, unrolled."""
    r = 1.0 / L[i, 0]
    l1, l2, l3 = L[i + 1, 1], L[i + 2, 2], L[i + 3, 3]
    z11, z22, z33 = Z[i + 1, 0], Z[i + 2, 0], Z[i + 3, 0]
    z21, z32, z31 = Z[i + 2, 1], Z[i + 3, 1], Z[i + 3, 2]
    a1 = -r * (l1 * z11 + l2 * z21 + l3 * z31)
    a2 = -r * (l1 * z21 + l2 * z22 + l3 * z32)
    a3 = -r * (l1 * z31 + l2 * z32 + l3 * z33)
    Z[i + 1, 1] = a1
    Z[i + 2, 2] = a2
    Z[i + 3, 3] = a3
    Z[i, 0] = r * (r - (l1 * a1 + l2 * a2 + l3 * a3))


def cholesky_band(band: np.ndarray, p: int) -> int:
    """In-place Cholesky ``M = L Lᵀ`` of a lower band ``band`` ``(n, p + 1)`` (half-width ``p``); returns -1 or the
    first row whose pivot is not > 0.

    Row by row; each pivot's reciprocal is kept, so a row's entries are multiplied by it rather than divided (one
    division per row instead of one per entry, off the chain of dependent operations). Chooses the kernel in Python
    (:func:`_cholesky_wide` for the rotation system's half-width :data:`P` past :data:`SMALL` frames, else
    :func:`_cholesky_any`), so that neither kernel's machine code is compiled again inside the other's (a first run's
    compile time)."""
    if p == P and _compiled(_cholesky_wide, band.shape[0] // 3):
        return int(_cholesky_wide(band))
    return int(_cholesky_any(band, p))  # the same bits as _cholesky_wide (tests/test_smooth_firstrun.py)


@_jit
def _cholesky_any(band, p):
    """:func:`cholesky_band` for any half-width ``p`` (``p = 3`` unrolled from the fourth row on)."""
    n = band.shape[0]
    inv = np.empty(n)
    last = n if p != 3 else min(n, 3)  # p = 3 (the scalar penalty): the rows from the fourth on are unrolled
    for i in range(n):
        s = _chol_row(band, inv, i, p) if i < last else _chol_row3(band, inv, i)
        if not (s > 0.0):
            return i
        d = math.sqrt(s)
        band[i, 0] = d
        inv[i] = 1.0 / d
    return -1


@_jit
def _cholesky_wide(band):
    """:func:`cholesky_band` for the rotation system's half-width ``P``, a constant here: from row ``P`` on, each row
    is worked in a local copy with every loop bound fixed (3.5 times faster), the same operations in the same order
    as the general loop, so the same bits."""
    p = P
    n = band.shape[0]
    inv = np.empty(n)
    for i in range(min(p, n)):
        s = _chol_row(band, inv, i, p)
        if not (s > 0.0):
            return i
        d = math.sqrt(s)
        band[i, 0] = d
        inv[i] = 1.0 / d
    row = np.empty(p + 1)
    for i in range(p, n):
        for q in range(p + 1):
            row[q] = band[i, q]
        for jj in range(p, 0, -1):  # column j = i - jj; its entries k = j - q, q = p - jj .. 1
            j = i - jj
            s = row[jj]
            for q in range(p - jj, 0, -1):
                s -= row[jj + q] * band[j, q]
            row[jj] = s * inv[j]
        s = row[0]
        for q in range(p, 0, -1):
            x = row[q]
            s -= x * x
        if not (s > 0.0):
            return i
        d = math.sqrt(s)
        row[0] = d
        inv[i] = 1.0 / d
        for q in range(p + 1):
            band[i, q] = row[q]
    return -1


def solve_band(L: np.ndarray, p: int, b: np.ndarray) -> None:
    """Solve ``L Lᵀ x = b`` in place (``b`` is ``(n,)``) given the banded Cholesky factor ``L`` ``(n, p + 1)``:
    :func:`_solve_wide` for the half-width :data:`P`, else :func:`_solve_any` (chosen in Python, as
    :func:`cholesky_band`)."""
    if p == P:
        _solve_wide(L, b)
    else:
        _solve_any(L, p, b)


@_jit
def _solve_any(L, p, b):
    """:func:`solve_band` for any half-width ``p``."""
    n = L.shape[0]
    for i in range(n):
        s = b[i]
        for k in range(max(0, i - p), i):
            s -= L[i, i - k] * b[k]
        b[i] = s / L[i, 0]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for k in range(i + 1, min(n, i + p + 1)):
            s -= L[k, k - i] * b[k]
        b[i] = s / L[i, 0]


@_jit
def _solve_wide(L, b):
    """:func:`solve_band` for the half-width ``P``, a constant here (the loops from row ``P`` on have fixed bounds),
    the same operations in the same order."""
    p = P
    n = L.shape[0]
    for i in range(min(p, n)):
        s = b[i]
        for k in range(0, i):
            s -= L[i, i - k] * b[k]
        b[i] = s / L[i, 0]
    for i in range(p, n):
        s = b[i]
        for q in range(p, 0, -1):
            s -= L[i, q] * b[i - q]
        b[i] = s / L[i, 0]
    for i in range(n - 1, max(n - 1 - p, -1), -1):
        s = b[i]
        for k in range(i + 1, n):
            s -= L[k, k - i] * b[k]
        b[i] = s / L[i, 0]
    for i in range(n - 1 - p, -1, -1):
        s = b[i]
        for q in range(1, p + 1):
            s -= L[i + q, q] * b[i + q]
        b[i] = s / L[i, 0]


@_jit
def selinv_band(L, p, Z):
    """Entries of ``M⁻¹`` inside the band (``Z[r, r - c]``, ``r >= c``), from ``M = L Lᵀ``.

    Takahashi's recurrence, bottom row first: for ``j >= i``,
    ``Z_ji = δ_ij / L_ii² - (1 / L_ii) Σ_{k=i+1}^{i+p} L_ki Z_kj`` (``Z`` symmetric); for ``p = 3`` (the scalar
    penalty) unrolled.
    """
    n = L.shape[0]
    top = n - 4 if (p == 3 and n >= 4) else -1  # rows below this by the general recurrence, the rest unrolled
    for i in range(n - 1, top, -1):
        _selinv_row(L, Z, i, p, n)
    for i in range(top, -1, -1):  # p = 3, unrolled: rows i+1 .. i+3 of Z are known
        _selinv_row3(L, Z, i)


# ---------------------------------------------------------------------------------------------- SO(3) helpers
@_hjit
def _log_rel(a, b, i, j, out):
    """Rotation vector of ``a[i] ⊗ b[j]*`` (shortest: the sign is chosen so that w >= 0), into ``out``."""
    aw, ax, ay, az = a[i, 0], a[i, 1], a[i, 2], a[i, 3]
    bw, bx, by, bz = b[j, 0], -b[j, 1], -b[j, 2], -b[j, 3]
    w = aw * bw - ax * bx - ay * by - az * bz
    x = aw * bx + ax * bw + ay * bz - az * by
    y = aw * by - ax * bz + ay * bw + az * bx
    z = aw * bz + ax * by - ay * bx + az * bw
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    nv = math.sqrt(x * x + y * y + z * z)
    if nv < 1e-8:
        f = 2.0 / w if w > 0 else 2.0
    else:
        f = 2.0 * math.atan2(nv, w) / nv
    out[0] = f * x
    out[1] = f * y
    out[2] = f * z


@_hjit
def _jl_inv(vx, vy, vz, sgn, out):
    """``J_l⁻¹(s v)`` for ``s = sgn`` (``J_r⁻¹(v) = J_l⁻¹(-v)``): ``I - ½[sv]× + c [v]×²``."""
    th2 = vx * vx + vy * vy + vz * vz
    th = math.sqrt(th2)
    if th < 1e-4:
        c = 1.0 / 12.0 + th2 / 720.0
    else:
        c = 1.0 / th2 - (1.0 + math.cos(th)) / (2.0 * th * math.sin(th))
    hx, hy, hz = -0.5 * sgn * vx, -0.5 * sgn * vy, -0.5 * sgn * vz
    # [v]×² = v vᵀ - |v|² I
    out[0, 0] = 1.0 + c * (vx * vx - th2)
    out[1, 1] = 1.0 + c * (vy * vy - th2)
    out[2, 2] = 1.0 + c * (vz * vz - th2)
    out[0, 1] = -hz + c * vx * vy
    out[1, 0] = hz + c * vx * vy
    out[0, 2] = hy + c * vx * vz
    out[2, 0] = -hy + c * vx * vz
    out[1, 2] = -hx + c * vy * vz
    out[2, 1] = hx + c * vy * vz


@_jit
def rotation_terms(X, Q, v, A, B, d):
    """Linearisation of the rotation problem at the estimate ``X`` ``(n, 4)`` for data ``Q`` ``(n, 4)``.

    ``v[k] = log(X[k+1] ⊗ X[k]*)``, ``A[k] = J_l⁻¹(v[k])``, ``B[k] = J_r⁻¹(v[k])``, ``d[i] = log(Q[i] ⊗ X[i]*)``.
    """
    n = X.shape[0]
    for k in range(n - 1):
        _log_rel(X, X, k + 1, k, v[k])
        _jl_inv(v[k, 0], v[k, 1], v[k, 2], 1.0, A[k])
        _jl_inv(v[k, 0], v[k, 1], v[k, 2], -1.0, B[k])
    for i in range(n):
        _log_rel(Q, X, i, i, d[i])


def row_norms(d: np.ndarray, out: np.ndarray) -> None:
    """``out[i] = |d[i]|`` of ``d`` ``(n, 3)``: ``numpy.linalg.norm(d, axis=1)``, bit for bit, without its
    temporaries past :data:`SMALL` rows (:func:`_row_norms`)."""
    if _compiled(_row_norms, d.shape[0]):
        _row_norms(d, out)
    else:
        out[:] = np.linalg.norm(d, axis=1)


def distances(p: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    """``out[i] = |p[i] − x[i]|`` of ``p``, ``x`` ``(n, 3)``: ``numpy.linalg.norm(p - x, axis=1)``, bit for bit
    (compiled past :data:`SMALL` rows: :func:`_distances`)."""
    if _compiled(_distances, p.shape[0]):
        _distances(p, x, out)
    else:
        out[:] = np.linalg.norm(p - x, axis=1)


@_jit
def _row_norms(d, out):
    """:func:`row_norms`, compiled."""
    for i in range(d.shape[0]):
        a, b, c = d[i, 0], d[i, 1], d[i, 2]
        out[i] = math.sqrt(a * a + b * b + c * c)


@_jit
def _distances(p, x, out):
    """:func:`distances`, compiled."""
    for i in range(p.shape[0]):
        a, b, c = p[i, 0] - x[i, 0], p[i, 1] - x[i, 1], p[i, 2] - x[i, 2]
        out[i] = math.sqrt(a * a + b * b + c * c)


@_jit
def data_residuals(X, Q, d):
    """``d[i] = log(Q[i] ⊗ X[i]*)`` only."""
    for i in range(X.shape[0]):
        _log_rel(Q, X, i, i, d[i])


@_jit
def apply_step(X, eps, scale, out):
    """``out[i] = exp(scale · eps[i]) ⊗ X[i]`` (left, world-frame perturbation), normalised."""
    for i in range(X.shape[0]):
        ex, ey, ez = scale * eps[i, 0], scale * eps[i, 1], scale * eps[i, 2]
        th = math.sqrt(ex * ex + ey * ey + ez * ez)
        if th < 1e-8:
            s = 0.5
            c = 1.0
        else:
            s = math.sin(0.5 * th) / th
            c = math.cos(0.5 * th)
        pw, px, py, pz = c, s * ex, s * ey, s * ez
        qw, qx, qy, qz = X[i, 0], X[i, 1], X[i, 2], X[i, 3]
        w = pw * qw - px * qx - py * qy - pz * qz
        x = pw * qx + px * qw + py * qz - pz * qy
        y = pw * qy - px * qz + py * qw + pz * qx
        z = pw * qz + px * qy - py * qx + pz * qw
        nn = math.sqrt(w * w + x * x + y * y + z * z)
        out[i, 0] = w / nn
        out[i, 1] = x / nn
        out[i, 2] = y / nn
        out[i, 3] = z / nn


# ---------------------------------------------------------------------------------------------- normal equations
@_hjit
def _add_stencil(band, rhs, first, Gs, m, rho, lam):
    """Add ``lam · Gᵀ G`` and ``−lam · Gᵀ ρ`` of one residual whose Jacobian blocks ``Gs[0..m-1]`` act on frames
    ``first .. first + m - 1`` (lower band only). Callers pass ``m`` as ``Gs.shape[0]``, not a literal: one
    compiled signature for both stencils instead of one per literal value."""
    for x in range(m):
        rx = 3 * (first + x)
        for y in range(x + 1):
            cy = 3 * (first + y)
            for i in range(3):
                r = rx + i
                jmax = 3 if x > y else i + 1
                for j in range(jmax):
                    c = cy + j
                    band[r, r - c] += lam * (Gs[x, 0, i] * Gs[y, 0, j] + Gs[x, 1, i] * Gs[y, 1, j]
                                             + Gs[x, 2, i] * Gs[y, 2, j])
        for i in range(3):
            rhs[rx + i] -= lam * (Gs[x, 0, i] * rho[0] + Gs[x, 1, i] * rho[1] + Gs[x, 2, i] * rho[2])


@_jit
def assemble(v, A, B, d, W, t, lam_j, lam_v, band, rhs):
    """Gauss-Newton normal equations ``band · ε = rhs`` (lower band, half-width :data:`P`) and the current cost.

    Inputs: ``v`` ``(n-1, 3)`` relative steps ``v_k`` (``log(X_{k+1} ⊗ X_k*)``, or ``x_{k+1} − x_k``), their
    Jacobian blocks ``A``, ``B`` ``(n-1, 3, 3)``, data residuals ``d`` ``(n, 3)``, information ``W`` ``(n, 3, 3)``,
    times ``t`` ``(n,)`` (seconds), the jerk and velocity weights ``lam_j`` ``(n,)`` (entry ``k`` weights ``κ_k``) and
    ``lam_v`` ``(n-1,)`` (entry ``k`` weights ``ν_k``). ``band`` ``(3n, P+1)`` and ``rhs`` ``(3n,)`` are overwritten.

    Cost ``Σ dᵢᵀ Wᵢ dᵢ + lam_j Σ_k |κ_k|² + lam_v Σ_k |ν_k|²`` with ``ω_k = v_k / h_k``, the accelerations
    ``α_k = (ω_k − ω_{k−1}) / h̄_k`` at the frames (``h̄_k = (h_{k−1} + h_k) / 2``), the jerk residual
    ``κ_k = sqrt(h̃_k) (α_{k+1} − α_k) / h̃_k`` (``h̃_k = (h̄_k + h̄_{k+1}) / 2``, so ``Σ |κ|² ≈ ∫ |d²ω/dt²|² dt``)
    and ``ν_k = v_k / sqrt(h_k)`` (``Σ |ν|² ≈ ∫ |ω|² dt``). A correction ``ε`` (``3 k + axis``) changes ``v_k`` by
    ``A_k ε_{k+1} − B_k ε_k`` and ``d_i`` by ``−ε_i``.
    """
    n = d.shape[0]
    band[:, :] = 0.0
    rhs[:] = 0.0
    cost = 0.0
    for i in range(n):
        for a in range(3):
            s = 0.0
            for b in range(3):
                s += W[i, a, b] * d[i, b]
                if a >= b:
                    band[3 * i + a, a - b] += W[i, a, b]
            rhs[3 * i + a] += s
            cost += d[i, a] * s
    rho = np.empty(3)
    Gv = np.empty((2, 3, 3))
    for k in range(n - 1):
        if not lam_v[k] > 0.0:
            continue
        ish = 1.0 / math.sqrt(t[k + 1] - t[k])
        for a in range(3):
            rho[a] = v[k, a] * ish
            for b in range(3):
                Gv[0, a, b] = -B[k, a, b] * ish
                Gv[1, a, b] = A[k, a, b] * ish
            cost += lam_v[k] * rho[a] * rho[a]
        _add_stencil(band, rhs, k, Gv, Gv.shape[0], rho, lam_v[k])
    Gs = np.empty((4, 3, 3))
    for k in range(1, n - 2):
        _, _, _, _, em, e0, ep = _jerk_coefficients(t, k)
        for a in range(3):
            rho[a] = em * v[k - 1, a] + e0 * v[k, a] + ep * v[k + 1, a]
            cost += lam_j[k] * rho[a] * rho[a]
            for b in range(3):
                Gs[0, a, b] = -em * B[k - 1, a, b]
                Gs[1, a, b] = em * A[k - 1, a, b] - e0 * B[k, a, b]
                Gs[2, a, b] = e0 * A[k, a, b] - ep * B[k + 1, a, b]
                Gs[3, a, b] = ep * A[k + 1, a, b]
        _add_stencil(band, rhs, k - 1, Gs, Gs.shape[0], rho, lam_j[k])
    return cost


@_hjit
def _fold_row(Rb, row, c0, p):
    """Givens rotations that fold ``row`` (entries on the columns ``c0 .. c0 + p``; a work array of ``N + p + 1``)
    into the upper band ``Rb`` (``Rb[j, k] = R[j, j + k]``, half-width ``p``), so that ``RᵀR`` gains
    ``rowᵀ row``. Rows must come in an order that keeps every earlier row's last column at most ``p`` past the
    first column of any later one (true of the penalty's rows frame by frame), so nothing leaves the band."""
    for j in range(c0, c0 + p + 1):
        b = row[j]
        if b == 0.0:
            continue
        a = Rb[j, 0]
        r = math.sqrt(a * a + b * b)  # no overflow: entries are at most sqrt(λ_j) ~ 1e7 times the data's
        c, s = a / r, b / r
        Rb[j, 0] = r
        row[j] = 0.0
        for k in range(1, p + 1):
            x, y = Rb[j, k], row[j + k]
            Rb[j, k] = c * x + s * y
            row[j + k] = c * y - s * x


@_hjit
def _band_from_r(Rb, p, L):
    """``L`` ``(N, p+1)`` (lower band, as :func:`cholesky_band` leaves it) from the upper band ``Rb``; returns -1 or
    the first row whose pivot is zero."""
    N = L.shape[0]
    for j in range(N):
        if not (Rb[j, 0] > 0.0):
            return j
    L[:, :] = 0.0
    for j in range(N):
        for k in range(p + 1):
            if j + k < N:
                L[j + k, k] = Rb[j, k]
    return -1


@_jit
def qr_rotation(A, B, w, t, lam_j, lam_v, L):
    """The factor ``L`` ``(3n, P+1)`` of the Gauss-Newton matrix :func:`assemble` builds (scalar information
    ``w`` ``(n,)``: every frame's is ``w_i I``; Jacobian blocks ``A``, ``B`` ``(n-1, 3, 3)``; times ``t``; weights
    ``lam_j``, ``lam_v``), ``M = L Lᵀ``, by Givens rotations of its least-squares rows (see :func:`qr_iso`): the
    selected inverse of a strong strength's system is then good to about the square root of its condition.
    Returns -1 or the first row whose pivot is zero."""
    n = w.shape[0]
    N = 3 * n
    p = P
    Rb = np.zeros((N + p + 1, p + 1))
    row = np.zeros(N + 2 * p + 2)
    Gs = np.empty((4, 3, 3))
    for i in range(n):
        if w[i] > 0.0:
            sw = math.sqrt(w[i])
            for a in range(3):
                row[3 * i + a] = sw
                _fold_row(Rb, row, 3 * i + a, p)
        if i >= 1:
            k = i - 1
            if lam_v[k] > 0.0:
                sc = math.sqrt(lam_v[k]) / math.sqrt(t[k + 1] - t[k])
                for a in range(3):
                    for b in range(3):
                        row[3 * k + b] = -B[k, a, b] * sc
                        row[3 * k + 3 + b] = A[k, a, b] * sc
                    _fold_row(Rb, row, 3 * k, p)
        if 2 <= i <= n - 2:
            k = i - 1
            if lam_j[k] > 0.0:
                _, _, _, _, em, e0, ep = _jerk_coefficients(t, k)
                sl = math.sqrt(lam_j[k])
                for a in range(3):
                    for b in range(3):
                        Gs[0, a, b] = -em * B[k - 1, a, b]
                        Gs[1, a, b] = em * A[k - 1, a, b] - e0 * B[k, a, b]
                        Gs[2, a, b] = e0 * A[k, a, b] - ep * B[k + 1, a, b]
                        Gs[3, a, b] = ep * A[k + 1, a, b]
                for a in range(3):
                    for x in range(4):
                        for b in range(3):
                            row[3 * (k - 1 + x) + b] = sl * Gs[x, a, b]
                    _fold_row(Rb, row, 3 * (k - 1), p)
    return _band_from_r(Rb, p, L)


@_jit
def fit_terms(d, eps, W, Z):
    """Weighted residual sum ``Σ (dᵢ - εᵢ)ᵀ Wᵢ (dᵢ - εᵢ)`` and smoother trace ``Σ tr(Z_ii Wᵢ)``."""
    n = d.shape[0]
    rss = 0.0
    tr = 0.0
    e = np.empty(3)
    for i in range(n):
        for a in range(3):
            e[a] = d[i, a] - eps[3 * i + a]
        for a in range(3):
            for b in range(3):
                rss += e[a] * W[i, a, b] * e[b]
                r = 3 * i + a
                c = 3 * i + b
                z = Z[r, r - c] if r >= c else Z[c, c - r]
                tr += z * W[i, b, a]
    return rss, tr


@_jit
def diag_blocks(Z, out):
    """The 3x3 diagonal blocks ``out[i] = (M⁻¹)_{ii}`` from the selected inverse ``Z``."""
    for i in range(out.shape[0]):
        for a in range(3):
            for b in range(3):
                r = 3 * i + a
                c = 3 * i + b
                out[i, a, b] = Z[r, r - c] if r >= c else Z[c, c - r]


@_hjit
def _median7(p0, p1, p2, p3, p4, p5, p6):
    """The median of seven numbers by Devillard's 13-exchange network (``opt_med7``)."""
    p0, p5 = min(p0, p5), max(p0, p5)
    p0, p3 = min(p0, p3), max(p0, p3)
    p1, p6 = min(p1, p6), max(p1, p6)
    p2, p4 = min(p2, p4), max(p2, p4)
    p0, p1 = min(p0, p1), max(p0, p1)
    p3, p5 = min(p3, p5), max(p3, p5)
    p2, p6 = min(p2, p6), max(p2, p6)
    p2, p3 = min(p2, p3), max(p2, p3)
    p3, p6 = min(p3, p6), max(p3, p6)
    p4, p5 = min(p4, p5), max(p4, p5)
    p1, p4 = min(p1, p4), max(p1, p4)
    p1, p3 = min(p1, p3), max(p1, p3)
    p3, p4 = min(p3, p4), max(p3, p4)
    return p3


@_hjit
def _median25(p0, p1, p2, p3, p4, p5, p6, p7, p8, p9, p10, p11,
              p12, p13, p14, p15, p16, p17, p18, p19, p20, p21, p22, p23, p24):
    """The median of 25 numbers by a selection network of 113 compare-exchanges (89 full),
    generated by ``scripts/median_network.py`` (Batcher's odd-even merge sort, pruned to the
    median; checked there on every 0-1 input)."""
    p0, p1 = min(p0, p1), max(p0, p1)
    p2, p3 = min(p2, p3), max(p2, p3)
    p4, p5 = min(p4, p5), max(p4, p5)
    p6, p7 = min(p6, p7), max(p6, p7)
    p8, p9 = min(p8, p9), max(p8, p9)
    p10, p11 = min(p10, p11), max(p10, p11)
    p12, p13 = min(p12, p13), max(p12, p13)
    p14, p15 = min(p14, p15), max(p14, p15)
    p16, p17 = min(p16, p17), max(p16, p17)
    p18, p19 = min(p18, p19), max(p18, p19)
    p20, p21 = min(p20, p21), max(p20, p21)
    p22, p23 = min(p22, p23), max(p22, p23)
    p0, p2 = min(p0, p2), max(p0, p2)
    p1, p3 = min(p1, p3), max(p1, p3)
    p4, p6 = min(p4, p6), max(p4, p6)
    p5, p7 = min(p5, p7), max(p5, p7)
    p8, p10 = min(p8, p10), max(p8, p10)
    p9, p11 = min(p9, p11), max(p9, p11)
    p12, p14 = min(p12, p14), max(p12, p14)
    p13, p15 = min(p13, p15), max(p13, p15)
    p16, p18 = min(p16, p18), max(p16, p18)
    p17, p19 = min(p17, p19), max(p17, p19)
    p20, p22 = min(p20, p22), max(p20, p22)
    p21, p23 = min(p21, p23), max(p21, p23)
    p1, p2 = min(p1, p2), max(p1, p2)
    p5, p6 = min(p5, p6), max(p5, p6)
    p9, p10 = min(p9, p10), max(p9, p10)
    p13, p14 = min(p13, p14), max(p13, p14)
    p17, p18 = min(p17, p18), max(p17, p18)
    p21, p22 = min(p21, p22), max(p21, p22)
    p0, p4 = min(p0, p4), max(p0, p4)
    p1, p5 = min(p1, p5), max(p1, p5)
    p2, p6 = min(p2, p6), max(p2, p6)
    p3, p7 = min(p3, p7), max(p3, p7)
    p8, p12 = min(p8, p12), max(p8, p12)
    p9, p13 = min(p9, p13), max(p9, p13)
    p10, p14 = min(p10, p14), max(p10, p14)
    p11, p15 = min(p11, p15), max(p11, p15)
    p16, p20 = min(p16, p20), max(p16, p20)
    p17, p21 = min(p17, p21), max(p17, p21)
    p18, p22 = min(p18, p22), max(p18, p22)
    p19, p23 = min(p19, p23), max(p19, p23)
    p2, p4 = min(p2, p4), max(p2, p4)
    p3, p5 = min(p3, p5), max(p3, p5)
    p10, p12 = min(p10, p12), max(p10, p12)
    p11, p13 = min(p11, p13), max(p11, p13)
    p18, p20 = min(p18, p20), max(p18, p20)
    p19, p21 = min(p19, p21), max(p19, p21)
    p1, p2 = min(p1, p2), max(p1, p2)
    p3, p4 = min(p3, p4), max(p3, p4)
    p5, p6 = min(p5, p6), max(p5, p6)
    p9, p10 = min(p9, p10), max(p9, p10)
    p11, p12 = min(p11, p12), max(p11, p12)
    p13, p14 = min(p13, p14), max(p13, p14)
    p17, p18 = min(p17, p18), max(p17, p18)
    p19, p20 = min(p19, p20), max(p19, p20)
    p21, p22 = min(p21, p22), max(p21, p22)
    p0, p8 = min(p0, p8), max(p0, p8)
    p1, p9 = min(p1, p9), max(p1, p9)
    p2, p10 = min(p2, p10), max(p2, p10)
    p3, p11 = min(p3, p11), max(p3, p11)
    p4, p12 = min(p4, p12), max(p4, p12)
    p5, p13 = min(p5, p13), max(p5, p13)
    p6, p14 = min(p6, p14), max(p6, p14)
    p7 = min(p7, p15)
    p16, p24 = min(p16, p24), max(p16, p24)
    p4, p8 = min(p4, p8), max(p4, p8)
    p5, p9 = min(p5, p9), max(p5, p9)
    p6, p10 = min(p6, p10), max(p6, p10)
    p7, p11 = min(p7, p11), max(p7, p11)
    p20, p24 = min(p20, p24), max(p20, p24)
    p2, p4 = min(p2, p4), max(p2, p4)
    p3, p5 = min(p3, p5), max(p3, p5)
    p6, p8 = min(p6, p8), max(p6, p8)
    p7, p9 = min(p7, p9), max(p7, p9)
    p10, p12 = min(p10, p12), max(p10, p12)
    p11, p13 = min(p11, p13), max(p11, p13)
    p18, p20 = min(p18, p20), max(p18, p20)
    p19, p21 = min(p19, p21), max(p19, p21)
    p22, p24 = min(p22, p24), max(p22, p24)
    p1, p2 = min(p1, p2), max(p1, p2)
    p3, p4 = min(p3, p4), max(p3, p4)
    p5, p6 = min(p5, p6), max(p5, p6)
    p7, p8 = min(p7, p8), max(p7, p8)
    p9, p10 = min(p9, p10), max(p9, p10)
    p11, p12 = min(p11, p12), max(p11, p12)
    p13 = min(p13, p14)
    p17, p18 = min(p17, p18), max(p17, p18)
    p19, p20 = min(p19, p20), max(p19, p20)
    p21, p22 = min(p21, p22), max(p21, p22)
    p23, p24 = min(p23, p24), max(p23, p24)
    p16 = max(p0, p16)
    p17 = max(p1, p17)
    p18 = max(p2, p18)
    p19 = max(p3, p19)
    p20 = max(p4, p20)
    p21 = max(p5, p21)
    p6 = min(p6, p22)
    p7 = min(p7, p23)
    p8 = min(p8, p24)
    p16 = max(p8, p16)
    p17 = max(p9, p17)
    p10 = min(p10, p18)
    p11 = min(p11, p19)
    p12 = min(p12, p20)
    p13 = min(p13, p21)
    p10 = max(p6, p10)
    p11 = max(p7, p11)
    p12 = min(p12, p16)
    p13 = min(p13, p17)
    p12 = max(p10, p12)
    p11 = min(p11, p13)
    p12 = max(p11, p12)
    return p12


def running_median(x: np.ndarray, half: int, stride: int, out: np.ndarray) -> None:
    """``out[i] = median(x[i-half : i+half+1])`` of ``x`` ``(n,)`` (window shifted inside at the ends), evaluated
    every ``stride`` frames and held in between. Past :data:`SMALL` frames compiled (:func:`_running_median`: median
    networks for the windows of 7 and 25), else by ``numpy.median`` (the same values: a median is one of the inputs,
    or the mean of two)."""
    n = x.shape[0]
    if _compiled(_running_median, n):
        _running_median(x, half, stride, out)
        return
    if n == 0:
        return
    w = min(2 * half + 1, n)
    centre = np.minimum(np.arange(0, n, stride) + stride // 2, n - 1)
    start = np.clip(centre - half, 0, n - w)
    med = np.median(np.lib.stride_tricks.sliding_window_view(x, w)[start], axis=1)
    out[:] = np.repeat(med, stride)[:n]


@_jit
def _running_median(x, half, stride, out):
    """:func:`running_median`, compiled."""
    n = x.shape[0]
    w = min(2 * half + 1, n)
    if w == 7 and stride == 1:  # the ±3 contrast window: a median-of-7 network (13 compare-exchanges)
        for i in range(n):
            a = min(max(i - 3, 0), n - 7)
            out[i] = _median7(x[a], x[a + 1], x[a + 2], x[a + 3], x[a + 4], x[a + 5], x[a + 6])
        return
    if w == 25:  # the ±12 local-scale window: a median-of-25 network (113 compare-exchanges, eight times faster
        # than sorting the window)
        for i0 in range(0, n, stride):
            i = min(i0 + stride // 2, n - 1)
            a = min(max(i - half, 0), n - 25)
            med = _median25(x[a], x[a + 1], x[a + 2], x[a + 3], x[a + 4], x[a + 5], x[a + 6], x[a + 7], x[a + 8],
                            x[a + 9], x[a + 10], x[a + 11], x[a + 12], x[a + 13], x[a + 14], x[a + 15], x[a + 16],
                            x[a + 17], x[a + 18], x[a + 19], x[a + 20], x[a + 21], x[a + 22], x[a + 23], x[a + 24])
            for j in range(i0, min(i0 + stride, n)):
                out[j] = med
        return
    buf = np.empty(w)
    for i0 in range(0, n, stride):
        i = min(i0 + stride // 2, n - 1)
        a = i - half
        if a < 0:
            a = 0
        if a + w > n:
            a = n - w
        for j in range(w):
            v = x[a + j]
            k = j - 1
            while k >= 0 and buf[k] > v:
                buf[k + 1] = buf[k]
                k -= 1
            buf[k + 1] = v
        if w % 2 == 1:
            med = buf[w // 2]
        else:
            med = 0.5 * (buf[w // 2 - 1] + buf[w // 2])
        for j in range(i0, min(i0 + stride, n)):
            out[j] = med


# ------------------------------------------------------------------------------------- scalar (position) system
@_hjit
def _jerk_coefficients(t, k):
    """The jerk residual ``κ_k``'s weights on the frames ``k-1 .. k+2`` and on the steps ``v_{k-1}, v_k, v_{k+1}``:
    ``κ_k = e_m v_{k-1} + e_0 v_k + e_p v_{k+1}`` with ``e_m = c_m / h_{k-1}``, ``e_0 = c_0 / h_k``,
    ``e_p = c_p / h_{k+1}`` (see :func:`assemble`), and ``g = (−e_m, e_m − e_0, e_0 − e_p, e_p)``."""
    hm = t[k] - t[k - 1]
    h0 = t[k + 1] - t[k]
    hp = t[k + 2] - t[k + 1]
    hb0 = 0.5 * (hm + h0)
    hb1 = 0.5 * (h0 + hp)
    hc = 0.5 * (hb0 + hb1)
    sq = math.sqrt(hc)
    cm = sq / (hb0 * hc)
    cp = sq / (hb1 * hc)
    c0 = -(cm + cp)
    em, e0, ep = cm / hm, c0 / h0, cp / hp
    return -em, em - e0, e0 - ep, ep, em, e0, ep


def penalty_coefficients(t: np.ndarray, jc: np.ndarray, vc: np.ndarray) -> None:
    """The penalty's difference coefficients at times ``t`` ``(n,)``, which every fit at those times shares:
    ``vc[k] = 1 / h_k`` ``(n-1,)`` for the velocity residual and, for the jerk residual ``κ_k`` ``(1 <= k <= n-3)``,
    ``jc[k] = (g_0, g_1, g_2, g_3, e_m, e_0, e_p)`` ``(n, 7)``: its weights on the four frames ``k-1 .. k+2`` and on
    the three steps ``v_{k-1}, v_k, v_{k+1}`` (see :func:`assemble`). Compiled past :data:`SMALL` frames
    (:func:`_penalty_coefficients`), else the same operations by numpy."""
    n = t.shape[0]
    if _compiled(_penalty_coefficients, n):
        _penalty_coefficients(t, jc, vc)
        return
    h = np.diff(t)
    vc[:] = 1.0 / h
    jc[:, :] = 0.0
    if n < 4:
        return
    hm, h0, hp = h[:-2], h[1:-1], h[2:]  # the jerk residuals k = 1 .. n-3 (:func:`_jerk_coefficients`)
    hb0 = 0.5 * (hm + h0)
    hb1 = 0.5 * (h0 + hp)
    hc = 0.5 * (hb0 + hb1)
    sq = np.sqrt(hc)
    cm = sq / (hb0 * hc)
    cp = sq / (hb1 * hc)
    c0 = -(cm + cp)
    em, e0, ep = cm / hm, c0 / h0, cp / hp
    for q, c in enumerate((-em, em - e0, e0 - ep, ep, em, e0, ep)):
        jc[1:n - 2, q] = c


@_jit
def _penalty_coefficients(t, jc, vc):
    """:func:`penalty_coefficients`, compiled."""
    n = t.shape[0]
    for k in range(n - 1):
        vc[k] = 1.0 / (t[k + 1] - t[k])
    jc[:, :] = 0.0
    for k in range(1, n - 2):
        c = _jerk_coefficients(t, k)
        for q in range(7):
            jc[k, q] = c[q]


def _seq_sum(*terms: np.ndarray) -> float:
    """``0.0 + t_0 + t_1 + ...`` over the terms' entries in order (C order, one array after the other), one addition
    at a time as a loop adds them (``numpy.cumsum`` is sequential; ``numpy.sum`` is pairwise)."""
    return float(np.cumsum(np.concatenate([np.zeros(1), *[t.ravel() for t in terms]]))[-1])


def _jerk_parts(jc: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, ...]:
    """The jerk residuals ``k = 1 .. n-3``: their frame weights ``g0 .. g3`` ``(n-3,)`` and residuals ``ρ`` ``(n-3, c)``
    at the steps ``v`` ``(n-1, c)`` (``e_m v_{k-1} + e_0 v_k + e_p v_{k+1}``, in that order)."""
    n = jc.shape[0]
    g0, g1, g2, g3, em, e0, ep = (jc[1:n - 2, q] for q in range(7))
    rho = em[:, None] * v[0:n - 3] + e0[:, None] * v[1:n - 2] + ep[:, None] * v[2:n - 1]
    return g0, g1, g2, g3, rho


def assemble_iso(d: np.ndarray, v: np.ndarray, w: np.ndarray, jc: np.ndarray, vc: np.ndarray, lam_j: np.ndarray,
                 lam_v: np.ndarray, band: np.ndarray, rhs: np.ndarray) -> float:
    """Normal equations ``band · ε = rhs`` of the linear (position) problem, and its cost: the energy of
    :func:`assemble` with identity Jacobian blocks, scalar information ``w`` ``(n,)`` (every frame's information is
    ``w_i I``) and a strength per residual: ``lam_j`` ``(n,)`` (entry ``k`` weights the jerk residual ``κ_k``,
    ``1 <= k <= n - 3``) and ``lam_v`` ``(n - 1,)`` (entry ``k`` weights ``ν_k``); ``jc``, ``vc`` the times'
    coefficients (:func:`penalty_coefficients`). ``d`` ``(n, 3)`` are the data residuals and ``v`` ``(n-1, 3)`` the
    steps of the current estimate. The three axes decouple into one scalar banded system of half-width 3 (``band``
    ``(n, 4)``, the same matrix for each axis) with the right-hand sides ``rhs`` ``(n, 3)``, so one Cholesky
    factorisation serves all three. ``d``, ``v`` and ``rhs`` may have any number of columns (problems sharing the
    information and the strengths: ``(n, 6)`` for two channels at once). ``band`` and ``rhs`` are overwritten.
    Compiled past :data:`SMALL` frames (:func:`_assemble_iso`), else the same operations by numpy: every entry gets its
    terms in the loops' order (a residual's rows from the highest offset down), the cost is summed one term at a
    time.
    """
    n = d.shape[0]
    if _compiled(_assemble_iso, n):
        return float(_assemble_iso(d, v, w, jc, vc, lam_j, lam_v, band, rhs))
    band[:, :] = 0.0
    band[:, 0] = w
    rhs[:, :] = w[:, None] * d
    terms = [w[:, None] * d * d]
    if n >= 2:
        c = lam_v * vc
        cv = c[:, None] * v
        band[1:, 0] += c
        band[1:, 1] -= c
        band[:-1, 0] += c
        rhs[1:] -= cv
        rhs[:-1] += cv
        terms.append(cv * v)
    if n >= 4:
        g0, g1, g2, g3, rho = _jerk_parts(jc, v)
        lam = lam_j[1:n - 2]
        terms.append(lam[:, None] * rho * rho)
        lr = lam[:, None] * rho
        band[3:, 0] += lam * g3 * g3
        band[3:, 1] += lam * g3 * g2
        band[3:, 2] += lam * g3 * g1
        band[3:, 3] += lam * g3 * g0
        band[2:n - 1, 0] += lam * g2 * g2
        band[2:n - 1, 1] += lam * g2 * g1
        band[2:n - 1, 2] += lam * g2 * g0
        band[1:n - 2, 0] += lam * g1 * g1
        band[1:n - 2, 1] += lam * g1 * g0
        band[0:n - 3, 0] += lam * g0 * g0
        rhs[3:] -= lr * g3[:, None]
        rhs[2:n - 1] -= lr * g2[:, None]
        rhs[1:n - 2] -= lr * g1[:, None]
        rhs[0:n - 3] -= lr * g0[:, None]
    return _seq_sum(*terms)


@_jit
def _assemble_iso(d, v, w, jc, vc, lam_j, lam_v, band, rhs):
    """:func:`assemble_iso`, compiled."""
    n = d.shape[0]
    m = d.shape[1]
    cost = 0.0
    for i in range(n):
        band[i, 0] = w[i]
        band[i, 1] = 0.0
        band[i, 2] = 0.0
        band[i, 3] = 0.0
        for a in range(m):
            rhs[i, a] = w[i] * d[i, a]
            cost += w[i] * d[i, a] * d[i, a]
    for k in range(n - 1):
        c = lam_v[k] * vc[k]
        band[k, 0] += c
        band[k + 1, 0] += c
        band[k + 1, 1] -= c
        for a in range(m):
            cost += c * v[k, a] * v[k, a]
            rhs[k, a] += c * v[k, a]
            rhs[k + 1, a] -= c * v[k, a]
    for k in range(1, n - 2):
        lam = lam_j[k]
        g0, g1, g2, g3 = jc[k, 0], jc[k, 1], jc[k, 2], jc[k, 3]
        em, e0, ep = jc[k, 4], jc[k, 5], jc[k, 6]
        band[k - 1, 0] += lam * g0 * g0
        band[k, 0] += lam * g1 * g1
        band[k, 1] += lam * g1 * g0
        band[k + 1, 0] += lam * g2 * g2
        band[k + 1, 1] += lam * g2 * g1
        band[k + 1, 2] += lam * g2 * g0
        band[k + 2, 0] += lam * g3 * g3
        band[k + 2, 1] += lam * g3 * g2
        band[k + 2, 2] += lam * g3 * g1
        band[k + 2, 3] += lam * g3 * g0
        for a in range(m):
            rho = em * v[k - 1, a] + e0 * v[k, a] + ep * v[k + 1, a]
            cost += lam * rho * rho
            lr = lam * rho
            rhs[k - 1, a] -= lr * g0
            rhs[k, a] -= lr * g1
            rhs[k + 1, a] -= lr * g2
            rhs[k + 2, a] -= lr * g3
    return cost


def solve_band3(L: np.ndarray, p: int, b: np.ndarray) -> None:
    """Solve ``L Lᵀ x = b`` in place for each column of ``b`` ``(n, c)`` given the banded factor ``L`` ``(n, p + 1)``
    (half-width ``p``; ``p = 3``, the scalar penalty's, is unrolled: :func:`_solve3_unrolled`, else
    :func:`_solve3_any`; chosen in Python, so that a run compiles only the one it uses)."""
    if p != 3 or L.shape[0] < 4:
        _solve3_any(L, p, b)
    else:
        _solve3_unrolled(L, b)


@_jit
def _solve3_any(L, p, b):
    """:func:`solve_band3` for any half-width ``p`` and any ``n``."""
    n = L.shape[0]
    m = b.shape[1]
    for i in range(n):
        r = 1.0 / L[i, 0]
        for a in range(m):
            s = b[i, a]
            for k in range(max(0, i - p), i):
                s -= L[i, i - k] * b[k, a]
            b[i, a] = s * r
    for i in range(n - 1, -1, -1):
        r = 1.0 / L[i, 0]
        for a in range(m):
            s = b[i, a]
            for k in range(i + 1, min(n, i + p + 1)):
                s -= L[k, k - i] * b[k, a]
            b[i, a] = s * r


@_jit
def _solve3_unrolled(L, b):
    """:func:`solve_band3` for the half-width 3 and ``n >= 4``."""
    n = L.shape[0]
    m = b.shape[1]
    for i in range(3):
        r = 1.0 / L[i, 0]
        for a in range(m):
            s = b[i, a]
            for k in range(0, i):
                s -= L[i, i - k] * b[k, a]
            b[i, a] = s * r
    for i in range(3, n):
        r = 1.0 / L[i, 0]
        l1, l2, l3 = L[i, 1], L[i, 2], L[i, 3]
        for a in range(m):
            b[i, a] = (b[i, a] - l1 * b[i - 1, a] - l2 * b[i - 2, a] - l3 * b[i - 3, a]) * r
    for i in range(n - 1, n - 4, -1):
        r = 1.0 / L[i, 0]
        for a in range(m):
            s = b[i, a]
            for k in range(i + 1, n):
                s -= L[k, k - i] * b[k, a]
            b[i, a] = s * r
    for i in range(n - 4, -1, -1):
        r = 1.0 / L[i, 0]
        u1, u2, u3 = L[i + 1, 1], L[i + 2, 2], L[i + 3, 3]
        for a in range(m):
            b[i, a] = (b[i, a] - u1 * b[i + 1, a] - u2 * b[i + 2, a] - u3 * b[i + 3, a]) * r


@_jit
def relative_steps(q, v):
    """``v[k] = log(q[k+1] ⊗ q[k]*)`` ``(n-1, 3)`` (world-frame rotation vectors between consecutive frames)."""
    for k in range(q.shape[0] - 1):
        _log_rel(q, q, k + 1, k, v[k])


def score_setup(d: np.ndarray, v: np.ndarray, jc: np.ndarray, vc: np.ndarray, Pv: np.ndarray, Pj: np.ndarray,
                gv: np.ndarray, gj: np.ndarray) -> None:
    """The strength-free parts of :func:`assemble_iso`'s system, for scoring many strengths: the velocity and jerk
    penalty matrices ``Pv``, ``Pj`` ``(n, 4)`` (lower band) and their gradients ``gv``, ``gj`` ``(n, c)`` at the
    steps ``v`` ``(n-1, c)``, so that strength ``(λ_j, λ_v)`` has the matrix ``diag(w) + λ_v Pv + λ_j Pj`` and the
    right-hand side ``w d + λ_v gv − λ_j gj``. Compiled past :data:`SMALL` frames (:func:`_score_setup`), else the
    same operations by numpy, in the loops' order for every entry (as :func:`assemble_iso`)."""
    n = d.shape[0]
    if _compiled(_score_setup, n):
        _score_setup(d, v, jc, vc, Pv, Pj, gv, gj)
        return
    Pv[:, :] = 0.0
    Pj[:, :] = 0.0
    gv[:, :] = 0.0
    gj[:, :] = 0.0
    if n >= 2:
        cv = vc[:, None] * v
        Pv[1:, 0] += vc
        Pv[1:, 1] -= vc
        Pv[:-1, 0] += vc
        gv[1:] -= cv
        gv[:-1] += cv
    if n >= 4:
        g0, g1, g2, g3, rho = _jerk_parts(jc, v)
        Pj[3:, 0] += g3 * g3
        Pj[3:, 1] += g3 * g2
        Pj[3:, 2] += g3 * g1
        Pj[3:, 3] += g3 * g0
        Pj[2:n - 1, 0] += g2 * g2
        Pj[2:n - 1, 1] += g2 * g1
        Pj[2:n - 1, 2] += g2 * g0
        Pj[1:n - 2, 0] += g1 * g1
        Pj[1:n - 2, 1] += g1 * g0
        Pj[0:n - 3, 0] += g0 * g0
        gj[3:] += g3[:, None] * rho
        gj[2:n - 1] += g2[:, None] * rho
        gj[1:n - 2] += g1[:, None] * rho
        gj[0:n - 3] += g0[:, None] * rho


@_jit
def _score_setup(d, v, jc, vc, Pv, Pj, gv, gj):
    """:func:`score_setup`, compiled."""
    n = d.shape[0]
    m = d.shape[1]
    Pv[:, :] = 0.0
    Pj[:, :] = 0.0
    gv[:, :] = 0.0
    gj[:, :] = 0.0
    for k in range(n - 1):
        c = vc[k]
        Pv[k, 0] += c
        Pv[k + 1, 0] += c
        Pv[k + 1, 1] -= c
        for a in range(m):
            gv[k, a] += c * v[k, a]
            gv[k + 1, a] -= c * v[k, a]
    for k in range(1, n - 2):
        g0, g1, g2, g3 = jc[k, 0], jc[k, 1], jc[k, 2], jc[k, 3]
        em, e0, ep = jc[k, 4], jc[k, 5], jc[k, 6]
        Pj[k - 1, 0] += g0 * g0
        Pj[k, 0] += g1 * g1
        Pj[k, 1] += g1 * g0
        Pj[k + 1, 0] += g2 * g2
        Pj[k + 1, 1] += g2 * g1
        Pj[k + 1, 2] += g2 * g0
        Pj[k + 2, 0] += g3 * g3
        Pj[k + 2, 1] += g3 * g2
        Pj[k + 2, 2] += g3 * g1
        Pj[k + 2, 3] += g3 * g0
        for a in range(m):
            rho = em * v[k - 1, a] + e0 * v[k, a] + ep * v[k + 1, a]
            gj[k - 1, a] += g0 * rho
            gj[k, a] += g1 * rho
            gj[k + 1, a] += g2 * rho
            gj[k + 2, a] += g3 * rho


@_hjit
def _fold4(Rb, j, x0, x1, x2, x3):
    """:func:`_fold_row` for half-width 3 with the row's entries ``x0 .. x3`` (columns ``j .. j+3``) held in
    registers: the row's support moves one column right with each rotation and never leaves the band."""
    for _ in range(4):
        if x0 != 0.0:
            a = Rb[j, 0]
            r = math.sqrt(a * a + x0 * x0)  # no overflow: entries are at most sqrt(λ_j) ~ 1e7 times the data's
            c, s = a / r, x0 / r
            y1, y2, y3 = Rb[j, 1], Rb[j, 2], Rb[j, 3]
            Rb[j, 0] = r
            Rb[j, 1] = c * y1 + s * x1
            Rb[j, 2] = c * y2 + s * x2
            Rb[j, 3] = c * y3 + s * x3
            x1, x2, x3 = c * x1 - s * y1, c * x2 - s * y2, c * x3 - s * y3
        x0, x1, x2, x3 = x1, x2, x3, 0.0
        j += 1


def qr_iso(w: np.ndarray, jc: np.ndarray, vc: np.ndarray, lam_j: np.ndarray, lam_v: np.ndarray, L: np.ndarray) -> int:
    """The factor ``L`` ``(n, 4)`` (lower band, half-width 3; as :func:`cholesky_band` leaves it) of the matrix
    :func:`assemble_iso` assembles, ``M = L Lᵀ``, computed as the triangular factor of the least-squares rows whose
    normal matrix ``M`` is (``√w_i`` on frame ``i``; ``√(λ_v vc)`` times the step ``ν_k``; ``√λ_j`` times the jerk
    residual ``κ_k``) by Givens rotations, without forming ``M``: a backward-stable factor, so its error grows with the
    square root of ``M``'s condition rather than the condition (at 150 frame spacings of jerk strength the selected
    inverse is then good to about 1e-6 instead of 1e-2). The rows come frame by frame (seven rotations per frame);
    about twice the work of :func:`cholesky_band` and the assembly. Returns -1 or the first row whose pivot is zero
    (the matrix is singular). The rotations are compiled (:func:`_qr_iso_rows`); the band is copied out by numpy
    (:func:`_band_from_r`'s moves)."""
    n = w.shape[0]
    Rb = np.zeros((n + 4, 4))
    _qr_iso_rows(w, jc, vc, lam_j, lam_v, Rb)
    N = L.shape[0]
    bad = np.flatnonzero(~(Rb[:N, 0] > 0.0))
    if bad.size:
        return int(bad[0])
    L[:, :] = 0.0
    for k in range(min(4, N)):
        L[k:, k] = Rb[:N - k, k]
    return -1


@_jit
def _qr_iso_rows(w, jc, vc, lam_j, lam_v, Rb):
    """:func:`qr_iso`'s Givens rotations into the upper band ``Rb`` ``(n + 4, 4)`` (zeros on entry)."""
    n = w.shape[0]
    for i in range(n):
        if w[i] > 0.0:
            _fold4(Rb, i, math.sqrt(w[i]), 0.0, 0.0, 0.0)
        if i >= 1:
            k = i - 1
            c = lam_v[k] * vc[k]
            if c > 0.0:
                sc = math.sqrt(c)
                _fold4(Rb, k, sc, -sc, 0.0, 0.0)
        if 2 <= i <= n - 2:
            k = i - 1
            if lam_j[k] > 0.0:
                sl = math.sqrt(lam_j[k])
                _fold4(Rb, k - 1, sl * jc[k, 0], sl * jc[k, 1], sl * jc[k, 2], sl * jc[k, 3])


@_jit
def _score_sweeps(d, w, Pv, Pj, gv, gj, lam_j, lam_v, factored, band, rhs, Z, rss, tr):
    """:func:`score_fits` in two sweeps over the frames instead of five: assembly, Cholesky factor (unless
    ``factored``: ``band`` then holds the factor already) and forward substitution row by row; back substitution,
    selected inverse and residuals back up. The same operations in the same order as :func:`cholesky_band`,
    :func:`solve_band3` and :func:`selinv_band`, so the same bits, 2.4 times faster."""
    n = d.shape[0]
    m = d.shape[1]
    inv = np.empty(n)
    for i in range(n):
        if not factored:
            for q in range(4):
                band[i, q] = lam_v * Pv[i, q] + lam_j * Pj[i, q]
            band[i, 0] += w[i]
        for a in range(m):
            rhs[i, a] = w[i] * d[i, a] + lam_v * gv[i, a] - lam_j * gj[i, a]
        if not factored:
            s = _chol_row(band, inv, i, 3) if i < 3 else _chol_row3(band, inv, i)
            if not (s > 0.0):
                return i
            dg = math.sqrt(s)
            band[i, 0] = dg
            inv[i] = 1.0 / dg
        r = 1.0 / band[i, 0]
        if i < 3:
            for a in range(m):
                s = rhs[i, a]
                for k in range(0, i):
                    s -= band[i, i - k] * rhs[k, a]
                rhs[i, a] = s * r
        else:
            l1, l2, l3 = band[i, 1], band[i, 2], band[i, 3]
            for a in range(m):
                rhs[i, a] = (rhs[i, a] - l1 * rhs[i - 1, a] - l2 * rhs[i - 2, a] - l3 * rhs[i - 3, a]) * r
    Z[:, :] = 0.0
    L = band
    for i in range(n - 1, -1, -1):
        r = 1.0 / L[i, 0]
        if i > n - 4:
            for a in range(m):
                s = rhs[i, a]
                for k in range(i + 1, n):
                    s -= L[k, k - i] * rhs[k, a]
                rhs[i, a] = s * r
            _selinv_row(L, Z, i, 3, n)
        else:
            u1, u2, u3 = L[i + 1, 1], L[i + 2, 2], L[i + 3, 3]
            for a in range(m):
                rhs[i, a] = (rhs[i, a] - u1 * rhs[i + 1, a] - u2 * rhs[i + 2, a] - u3 * rhs[i + 3, a]) * r
            _selinv_row3(L, Z, i)
        for g in range(m // 3):
            s = 0.0
            for c in range(3 * g, 3 * g + 3):
                e = d[i, c] - rhs[i, c]
                s += e * e
            rss[i, g] = w[i] * s
        tr[i] = 3.0 * w[i] * Z[i, 0]
    return -1


def score_fits(d: np.ndarray, w: np.ndarray, jc: np.ndarray, vc: np.ndarray, Pv: np.ndarray, Pj: np.ndarray,
               gv: np.ndarray, gj: np.ndarray, lam_j: float, lam_v: float, stable: bool, band: np.ndarray,
               rhs: np.ndarray, Z: np.ndarray, rss: np.ndarray, tr: np.ndarray) -> int:
    """One fit of the linear (position) problem at one strength (jerk weight ``lam_j``, velocity weight ``lam_v``,
    the same for every residual), for scoring it, from :func:`score_setup`'s parts: factors and solves for the step,
    and writes each frame's weighted squared residual after the step ``rss`` ``(n, c)`` for each of ``c`` problems
    sharing one matrix (``d`` ``(n, 3 c)``: three columns each) and its share of the smoother's trace ``tr`` ``(n,)``
    (``3 w_i (M⁻¹)_ii``, the same for each problem, from the selected inverse ``Z``). ``stable``: factor by
    :func:`qr_iso` from the times' coefficients ``jc``, ``vc`` (strong strengths), else by Cholesky
    (:func:`_score_sweeps`). ``band``, ``rhs`` ``(n, 3 c)`` and ``Z`` ``(n, 4)`` are work arrays. Returns the first
    bad pivot row, or -1. Python calling the two kernels (not a kernel calling them), so that their machine code is
    not compiled a second time into a caller's (a first run's compile time). Up to :data:`SMALL` frames the same
    operations run as numpy and the kernels the fits compile anyway (:func:`_cholesky_any`, :func:`solve_band3`,
    :func:`selinv_band`): the same bits."""
    n = d.shape[0]
    if not _compiled(_score_sweeps, n):
        return _score_small(d, w, jc, vc, Pv, Pj, gv, gj, float(lam_j), float(lam_v), bool(stable), band, rhs, Z,
                            rss, tr)
    if stable:
        bad = qr_iso(w, jc, vc, np.full(n, float(lam_j)), np.full(max(n - 1, 0), float(lam_v)), band)
        if bad >= 0:
            return int(bad)
    return int(_score_sweeps(d, w, Pv, Pj, gv, gj, float(lam_j), float(lam_v), bool(stable), band, rhs, Z, rss, tr))


def _score_small(d: np.ndarray, w: np.ndarray, jc: np.ndarray, vc: np.ndarray, Pv: np.ndarray, Pj: np.ndarray,
                 gv: np.ndarray, gj: np.ndarray, lam_j: float, lam_v: float, stable: bool, band: np.ndarray,
                 rhs: np.ndarray, Z: np.ndarray, rss: np.ndarray, tr: np.ndarray) -> int:
    """:func:`score_fits` one step after the other (:func:`_score_sweeps`'s operations in its order, so its bits)."""
    n = d.shape[0]
    if stable:
        bad = qr_iso(w, jc, vc, np.full(n, lam_j), np.full(max(n - 1, 0), lam_v), band)
    else:
        band[:, :] = lam_v * Pv + lam_j * Pj
        band[:, 0] += w
        bad = _cholesky_any(band, 3)
    if bad >= 0:
        return int(bad)
    rhs[:, :] = w[:, None] * d + lam_v * gv - lam_j * gj
    solve_band3(band, 3, rhs)
    Z[:, :] = 0.0
    selinv_band(band, 3, Z)
    e = d - rhs
    e *= e
    for g in range(rss.shape[1]):
        rss[:, g] = w * (e[:, 3 * g] + e[:, 3 * g + 1] + e[:, 3 * g + 2])
    tr[:] = 3.0 * w * Z[:, 0]
    return -1


def window_sums(a: np.ndarray, half: int, out: np.ndarray) -> None:
    """``out[r, i] = Σ a[r, j]`` over ``j = i - half .. i + half`` (cut short at the ends), for ``a`` ``(R, n)``: a
    running sum along each row (from 0.0, adding the frame that enters the window, then subtracting the one that
    leaves). Compiled past :data:`SMALL` frames (:func:`_window_sums`), else the same additions in the same order by
    ``numpy.cumsum`` (sequential) over each row's sequence of increments."""
    R, n = a.shape
    if _compiled(_window_sums, n):
        _window_sums(a, half, out)
        return
    if n == 0:
        return
    m0 = min(half + 1, n)
    i = np.arange(1, n)
    enter, leave = i + half < n, i - half - 1 >= 0
    inc = np.empty((R, n - 1, 2))
    inc[:, :, 0] = a[:, np.minimum(i + half, n - 1)]
    inc[:, :, 1] = -a[:, np.maximum(i - half - 1, 0)]  # s - x is s + (-x), bit for bit
    keep = np.stack([enter, leave], axis=1).reshape(-1)
    seq = np.concatenate([np.zeros((R, 1)), a[:, :m0], inc.reshape(R, -1)[:, keep]], axis=1)
    at = m0 + np.concatenate([[0], np.cumsum(enter.astype(np.int64) + leave.astype(np.int64))])
    out[:, :] = np.cumsum(seq, axis=1)[:, at]


@_jit
def _window_sums(a, half, out):
    """:func:`window_sums`, compiled."""
    R, n = a.shape
    for r in range(R):
        s = 0.0
        for j in range(min(half + 1, n)):
            s += a[r, j]
        out[r, 0] = s
        for i in range(1, n):
            if i + half < n:
                s += a[r, i + half]
            if i - half - 1 >= 0:
                s -= a[r, i - half - 1]
            out[r, i] = s
