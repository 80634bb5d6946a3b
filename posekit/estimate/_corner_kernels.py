"""Compiled kernel behind :mod:`posekit.estimate.corners`: the blurred ChArUco corner model fitted per corner.

Model (one corner, see :mod:`posekit.estimate.corners`): local board coordinates ``(x, y) = h(q − δ)`` of pixel
``q`` (``h``: the corner's pixel → board map, quadratic about the corner, lens distortion included, in units of the
square-to-marker gap ``g``, y flipped so that the (+, +) quadrant is white), pixel distances ``u = x·p₁``,
``v = y·p₂`` to the two board lines through the corner, and

    P(u, v; σ) = ½ (1 + E(u/σ) E(v/σ)) − Φ((u − p₁)/σ) Φ((v − p₂)/σ) − Φ((−u − p₁)/σ) Φ((−v − p₂)/σ)
    I(q) = B + C · P

with ``Φ`` the standard normal CDF and ``E(z) = 2Φ(z) − 1``: a checkerboard X-junction blurred by a Gaussian of
``σ`` pixels, plus the black borders of the two markers in the white squares (from ``x, y = 1``), each edge an
erf profile across its line (exact for a straight edge; the products are exact for orthogonal lines and
point-symmetric always). The four marker-border lines are free (``u = m₁ p₁``, ``u = −m₂ p₁``, ``v = m₃ p₂``,
``v = −m₄ p₂``, nominally ``m = 1``): a board image puts its markers on whole pixels, so on paper they sit up to
half a pixel of the image from their nominal place, and a fixed model would pull the corner towards them.
Parameters ``(δx, δy, B, C, σ, m₁…m₄)`` by Gauss-Newton with Levenberg damping.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_jit = nb.njit(cache=True, nogil=True, fastmath=True, error_model="numpy")

NP = 9  # parameters per corner: δx, δy, B, C, σ, and the four marker-border lines (m1..m4, local gap units)

_INV_SQRT2 = 0.7071067811865476
_INV_SQRT2PI = 0.3989422804014327
_SAT = 4.75  # |z| beyond which Φ is taken as 0 or 1 and φ as 0 (both within 1.1e-6)
# Φ and φ by cubic Hermite interpolation in a table of exact values (nodes every 1/32 on [−_SAT, _SAT], slopes
# φ and −zφ): interpolation error below 4e-9 for both, and no exp or division per call
_STEP = 1.0 / 32.0
_NODES = int(round(2 * _SAT / _STEP))


def _normal_table() -> np.ndarray:
    """``(nodes + 2, 4)``: per node ``z``, ``[Φ, h φ, φ, h (−z φ)]`` (``h``: the node step), as the kernel reads."""
    z = -_SAT + _STEP * np.arange(_NODES + 2)
    pdf = np.exp(-0.5 * z * z) * _INV_SQRT2PI
    cdf = np.array([0.5 * math.erfc(-float(t) * _INV_SQRT2) for t in z])
    return np.ascontiguousarray(np.stack([cdf, _STEP * pdf, pdf, _STEP * (-z * pdf)], 1))


_TABLE = _normal_table()


@_jit
def _cdf_pdf(z: float) -> tuple[float, float]:
    """(Φ(z), φ(z)) from :data:`_TABLE` (cubic Hermite between nodes)."""
    if z >= _SAT:
        return 1.0, 0.0
    if z <= -_SAT:
        return 0.0, 0.0
    t = (z + _SAT) * (1.0 / _STEP)
    i = int(t)
    f = t - i
    g = 1.0 - f
    h00 = (1.0 + 2.0 * f) * g * g
    h10 = f * g * g
    h01 = f * f * (3.0 - 2.0 * f)
    h11 = f * f * (f - 1.0)
    return (h00 * _TABLE[i, 0] + h10 * _TABLE[i, 1] + h01 * _TABLE[i + 1, 0] + h11 * _TABLE[i + 1, 1],
            h00 * _TABLE[i, 2] + h10 * _TABLE[i, 3] + h01 * _TABLE[i + 1, 2] + h11 * _TABLE[i + 1, 3])


@_jit
def _model(u: float, v: float, m1: float, m2: float, m3: float, m4: float, s: float, g: np.ndarray) -> float:
    """P and its derivatives. The marker borders' lines are at u = m1, u = −m2, v = m3, v = −m4 (pixels).
    g = [dP/du, dP/dv, dP/dσ, dP/dm1, dP/dm2, dP/dm3, dP/dm4, flat] (flat = 1 beyond 3 σ and 2 px of
    every line)."""
    a = u / s
    b = v / s
    Fa, fa = _cdf_pdf(a)
    Fb, fb = _cdf_pdf(b)
    Ea = 2.0 * Fa - 1.0
    Eb = 2.0 * Fb - 1.0
    P = 0.5 * (1.0 + Ea * Eb)
    du = fa * Eb
    dv = Ea * fb
    ds = -(a * fa * Eb + b * Ea * fb)
    zf = max(3.0, 2.0 / s)  # flat: 3 σ and 2 px from every line
    flat = abs(a) > zf and abs(b) > zf
    g[3] = 0.0
    g[4] = 0.0
    g[5] = 0.0
    g[6] = 0.0
    a1 = (u - m1) / s
    b1 = (v - m3) / s
    if a1 > -_SAT and b1 > -_SAT:
        Fa, ga = _cdf_pdf(a1)
        Fb, gb = _cdf_pdf(b1)
        P -= Fa * Fb
        du -= ga * Fb
        dv -= Fa * gb
        ds += a1 * ga * Fb + b1 * Fa * gb
        g[3] = ga * Fb / s
        g[5] = Fa * gb / s
        flat = flat and (a1 < -zf or b1 < -zf or (a1 > zf and b1 > zf))
    a2 = (-u - m2) / s
    b2 = (-v - m4) / s
    if a2 > -_SAT and b2 > -_SAT:
        Fa, ga = _cdf_pdf(a2)
        Fb, gb = _cdf_pdf(b2)
        P -= Fa * Fb
        du += ga * Fb
        dv += Fa * gb
        ds += a2 * ga * Fb + b2 * Fa * gb
        g[4] = ga * Fb / s
        g[6] = Fa * gb / s
        flat = flat and (a2 < -zf or b2 < -zf or (a2 > zf and b2 > zf))
    g[0] = du / s
    g[1] = dv / s
    g[2] = ds / s
    g[7] = 1.0 if flat else 0.0
    return P


@_jit
def _solve(A: np.ndarray, b: np.ndarray, n: int, x: np.ndarray) -> bool:
    """Solve the symmetric positive definite n x n system A x = b by Cholesky (A, b untouched)."""
    L = np.zeros((NP, NP))
    for i in range(n):
        for j in range(i + 1):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                if s <= 1e-300:
                    return False
                L[i, i] = math.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    y = np.zeros(NP)
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return True


@_jit
def _accumulate(img, c0, c1, R, mask, x0, y0, jq, p1, p2, th, prior, A, b, res, isflat, Jt):
    """Cost Σ r² + prior at the parameters ``th`` (NP,), with JᵀJ (A) and Jᵀr (b) (the prior included);
    res, isflat: each pixel's residual and whether the model is flat there; Jt: ``(NP, (2R + 1)²)`` work array
    (each pixel's Jacobian, zero where not used). Local coordinates are linear in δ:
    (x, y)(q − δ) = (x₀, y₀)(q) − jq δ. The prior pulls each marker line to its nominal place (1 gap):
    ``prior · ((m − 1) p)²`` in grey levels² (p: pixels per gap across that line)."""
    g = np.zeros(8)
    cost = 0.0
    P = 2 * R + 1
    dx, dy, B, C, s = th[0], th[1], th[2], th[3], th[4]
    m1, m2, m3, m4 = th[5] * p1, th[6] * p1, th[7] * p2, th[8] * p2
    sx = jq[0] * dx + jq[1] * dy
    sy = jq[2] * dx + jq[3] * dy
    # dI/dδ = C (dP/du du/dδ + dP/dv dv/dδ), du/dδ = −p₁ ∂x/∂q, dv/dδ = −p₂ ∂y/∂q
    j00, j01, j10, j11 = p1 * jq[0], p1 * jq[1], p2 * jq[2], p2 * jq[3]
    for idx in range(P * P):
        if not mask[idx]:
            res[idx] = 0.0
            for i in range(NP):
                Jt[i, idx] = 0.0
            continue
        iy = idx // P
        ix = idx - iy * P
        x = x0[idx] - sx
        y = y0[idx] - sy
        Pm = _model(x * p1, y * p2, m1, m2, m3, m4, s, g)
        r = float(img[c1 - R + iy, c0 - R + ix]) - (B + C * Pm)
        cost += r * r
        res[idx] = r
        isflat[idx] = g[7] > 0
        Jt[0, idx] = -C * (g[0] * j00 + g[1] * j10)
        Jt[1, idx] = -C * (g[0] * j01 + g[1] * j11)
        Jt[2, idx] = 1.0
        Jt[3, idx] = Pm
        Jt[4, idx] = C * g[2]
        Jt[5, idx] = C * g[3] * p1
        Jt[6, idx] = C * g[4] * p1
        Jt[7, idx] = C * g[5] * p2
        Jt[8, idx] = C * g[6] * p2
    # JᵀJ and Jᵀr as dot products over the pixels (contiguous rows: vectorised, the sums stay in registers)
    for i in range(NP):
        sb = 0.0
        for idx in range(P * P):
            sb += Jt[i, idx] * res[idx]
        b[i] = sb
        for j in range(i + 1):
            sa = 0.0
            for idx in range(P * P):
                sa += Jt[i, idx] * Jt[j, idx]
            A[i, j] = sa
            A[j, i] = sa
    for i in range(4):
        p = p1 if i < 2 else p2
        w = prior * p * p
        A[5 + i, 5 + i] += w
        b[5 + i] += w * (1.0 - th[5 + i])
        cost += w * (th[5 + i] - 1.0) ** 2
    return cost


@_jit
def quadratic_maps(d, local, coef):
    """Least-squares quadratic maps from pixel offsets to local board coordinates, per corner.

    Args:
        d: ``(n, m, 2)`` pixel offsets of ``m`` board points from each corner's projection; local: ``(m, 2)``
            their local board coordinates. coef: ``(n, 12)`` written: ``x = c₀ + c₁ du + c₂ dv + c₃ du² +
            c₄ du dv + c₅ dv²`` (``y``: ``c₆…c₁₁``), by the normal equations (Cholesky).
    """
    n, m = d.shape[0], d.shape[1]
    A = np.zeros((NP, NP))
    bx = np.zeros(NP)
    by = np.zeros(NP)
    cx = np.zeros(NP)
    cy = np.zeros(NP)
    row = np.zeros(6)
    for k in range(n):
        A[:, :] = 0.0
        bx[:] = 0.0
        by[:] = 0.0
        for p in range(m):
            du, dv = d[k, p, 0], d[k, p, 1]
            row[0], row[1], row[2], row[3], row[4], row[5] = 1.0, du, dv, du * du, du * dv, dv * dv
            for i in range(6):
                bx[i] += row[i] * local[p, 0]
                by[i] += row[i] * local[p, 1]
                for j in range(i + 1):
                    A[i, j] += row[i] * row[j]
        for i in range(6):
            for j in range(i):
                A[j, i] = A[i, j]
        ok = _solve(A, bx, 6, cx) and _solve(A, by, 6, cy)
        for i in range(6):
            coef[k, i] = cx[i] if ok else np.nan
            coef[k, 6 + i] = cy[i] if ok else np.nan


@_jit
def fit_corners(img, cen, centre, coef, jq, pscale, limits, R, sigma0, sigma_lo, sigma_hi, prior, iters, tol, out,
                cov):
    """Fit the corner model at every corner.

    Args:
        img: ``(H, W)`` uint8 image. cen: ``(n, 2)`` int64 window centres (pixels). centre: ``(n, 2)`` the
            corners' projections; coef: ``(n, 12)`` the pixel → local board map about them, quadratic in
            ``(du, dv) = q − centre``: ``x = c₀ + c₁ du + c₂ dv + c₃ du² + c₄ du dv + c₅ dv²`` (``y``: ``c₆…c₁₁``).
            jq: ``(n, 4)`` ``∂(x, y)/∂q`` at the corner (row-major 2x2).
            pscale: ``(n, 2)`` ``p₁, p₂`` (pixels per gap across each line). limits: ``(n, 4)``
            ``[x_max, y_max, x_data, y_data]``: pixels are used where ``|x| < x_max``, ``|y| < y_max`` and, in the
            white quadrants, not both ``|x| > x_data`` and ``|y| > y_data`` (clear of the markers' data bits).
            R: window half-width (pixels). sigma0: initial blur; sigma_lo, sigma_hi: its bounds. prior: weight of
            the marker lines' prior (grey levels² per pixel² of displacement). iters: at most
            this many Gauss-Newton steps; tol: stop when a step moves the corner less than this (px).
        out: ``(n, 10)`` written: ``δx, δy, σ, B, C, Σ r², pixels used, steps, Σ ½ Δr², pairs`` (the last two:
            differences of residuals between neighbouring flat pixels, for the noise)
            (``steps = −1``: no fit). cov: ``(n, 3)`` written: the ``δ`` block of ``(JᵀJ)⁻¹`` (xx, xy, yy), to be
            scaled by the noise variance.
    """
    n = cen.shape[0]
    H, W = img.shape
    P = 2 * R + 1
    A = np.zeros((NP, NP))
    Ad = np.zeros((NP, NP))
    b = np.zeros(NP)
    step = np.zeros(NP)
    th = np.zeros(NP)
    prev = np.zeros(NP)
    res = np.zeros(P * P)
    isflat = np.zeros(P * P, np.bool_)
    Jt = np.zeros((NP, P * P))
    mask = np.zeros(P * P, np.bool_)
    x0 = np.zeros(P * P)
    y0 = np.zeros(P * P)
    e = np.zeros(NP)
    col = np.zeros(NP)
    for k in range(n):
        c0, c1 = cen[k, 0], cen[k, 1]
        out[k, 7] = -1.0
        if c0 - R < 0 or c1 - R < 0 or c0 + R >= W or c1 + R >= H:
            continue
        h = coef[k]
        p1, p2 = pscale[k, 0], pscale[k, 1]
        m = 0
        lo_v = 255.0
        hi_v = 0.0
        for iy in range(P):
            qy = c1 - R + iy
            for ix in range(P):
                qx = c0 - R + ix
                du = qx - centre[k, 0]
                dv = qy - centre[k, 1]
                x = h[0] + h[1] * du + h[2] * dv + h[3] * du * du + h[4] * du * dv + h[5] * dv * dv
                y = h[6] + h[7] * du + h[8] * dv + h[9] * du * du + h[10] * du * dv + h[11] * dv * dv
                use = abs(x) < limits[k, 0] and abs(y) < limits[k, 1]
                if use and x * y > 0 and abs(x) > limits[k, 2] and abs(y) > limits[k, 3]:
                    use = False
                mask[iy * P + ix] = use
                isflat[iy * P + ix] = False
                x0[iy * P + ix] = x
                y0[iy * P + ix] = y
                if use:
                    m += 1
                    v = float(img[qy, qx])
                    lo_v = min(lo_v, v)
                    hi_v = max(hi_v, v)
        if m < 16 or hi_v - lo_v < 1.0:
            continue
        th[:] = 0.0
        th[2], th[3], th[4] = lo_v, hi_v - lo_v, sigma0  # the first (undamped) step solves for B, C (linear)
        th[5:] = 1.0
        cost = _accumulate(img, c0, c1, R, mask, x0, y0, jq[k], p1, p2, th, prior, A, b, res, isflat, Jt)
        lam = 0.0
        steps = 0
        ok = True
        for _ in range(iters):
            for i in range(NP):
                for j in range(NP):
                    Ad[i, j] = A[i, j]
                Ad[i, i] = A[i, i] * (1.0 + lam) + 1e-9
            if not _solve(Ad, b, NP, step):
                ok = False
                break
            # a step is at most half a pixel in position and a third of σ
            lim = max(abs(step[0]), abs(step[1])) / 0.5
            lim = max(lim, abs(step[4]) / (0.33 * th[4]), 1.0)
            prev[:] = th
            for i in range(NP):
                th[i] += step[i] / lim
            th[4] = min(max(th[4], sigma_lo), sigma_hi)
            ncost = _accumulate(img, c0, c1, R, mask, x0, y0, jq[k], p1, p2, th, prior, A, b, res, isflat, Jt)
            steps += 1
            if ncost > cost * (1.0 + 1e-9):  # worse: back, damp, try again
                th[:] = prev
                lam = max(lam * 100.0, 1e-3)
                cost = _accumulate(img, c0, c1, R, mask, x0, y0, jq[k], p1, p2, th, prior, A, b, res, isflat, Jt)
                if lam >= 1e2:
                    break
                continue
            cost = ncost
            lam = max(lam * 0.1, 1e-6)
            if abs(step[0]) + abs(step[1]) < tol * lim:
                break
        if not ok or abs(th[0]) > R or abs(th[1]) > R or th[3] <= 0:
            continue
        # δ block of (JᵀJ)⁻¹ at the solution
        good = True
        for j in range(2):
            for i in range(NP):
                e[i] = 1.0 if i == j else 0.0
            if not _solve(A, e, NP, col):
                good = False
                break
            if j == 0:
                cov[k, 0] = col[0]
                cov[k, 1] = col[1]
            else:
                cov[k, 2] = col[1]
        if not good:
            continue
        out[k, 0], out[k, 1], out[k, 2], out[k, 3], out[k, 4] = th[0], th[1], th[4], th[2], th[3]
        out[k, 5], out[k, 6], out[k, 7] = cost, m, steps
        # noise: differences of neighbouring flat pixels' residuals (blind to a misfit of the levels B, C)
        sd = 0.0
        nd = 0.0
        for idx in range(P * P):
            if not (mask[idx] and isflat[idx]):
                continue
            ix = idx % P
            if ix + 1 < P and mask[idx + 1] and isflat[idx + 1]:
                sd += 0.5 * (res[idx] - res[idx + 1]) ** 2
                nd += 1.0
            if idx + P < P * P and mask[idx + P] and isflat[idx + P]:
                sd += 0.5 * (res[idx] - res[idx + P]) ** 2
                nd += 1.0
        out[k, 8], out[k, 9] = sd, nd
