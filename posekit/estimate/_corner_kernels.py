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
# Abramowitz & Stegun 7.1.26: erf(x) = 1 − (a₁t + … + a₅t⁵) e^(−x²), t = 1/(1 + p x), |error| ≤ 1.5e-7
_P = 0.3275911
_A1, _A2, _A3, _A4, _A5 = 0.254829592, -0.284496736, 1.421413741, -1.453152027, 1.061405429


@_jit
def _cdf_pdf(z: float) -> tuple[float, float]:
    """(Φ(z), φ(z)), one exp."""
    if z > _SAT:
        return 1.0, 0.0
    if z < -_SAT:
        return 0.0, 0.0
    e = math.exp(-0.5 * z * z)
    x = abs(z) * _INV_SQRT2
    t = 1.0 / (1.0 + _P * x)
    tail = 0.5 * t * (_A1 + t * (_A2 + t * (_A3 + t * (_A4 + t * _A5)))) * e  # = 1 − Φ(|z|)
    return (1.0 - tail if z >= 0 else tail), _INV_SQRT2PI * e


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
def _accumulate(img, c0, c1, R, mask, x0, y0, jq, p1, p2, th, prior, A, b, res, isflat):
    """Cost Σ r² + prior at the parameters ``th`` (NP,), with JᵀJ (A) and Jᵀr (b) (the prior included);
    res, isflat: each pixel's residual and whether the model is flat there. Local coordinates are linear in δ:
    (x, y)(q − δ) = (x₀, y₀)(q) − jq δ. The prior pulls each marker line to its nominal place (1 gap):
    ``prior · ((m − 1) p)²`` in grey levels² (p: pixels per gap across that line)."""
    g = np.zeros(8)
    cost = 0.0
    for i in range(NP):
        b[i] = 0.0
        for j in range(NP):
            A[i, j] = 0.0
    J = np.zeros(NP)
    P = 2 * R + 1
    dx, dy, B, C, s = th[0], th[1], th[2], th[3], th[4]
    m1, m2, m3, m4 = th[5] * p1, th[6] * p1, th[7] * p2, th[8] * p2
    sx = jq[0] * dx + jq[1] * dy
    sy = jq[2] * dx + jq[3] * dy
    # dI/dδ = C (dP/du du/dδ + dP/dv dv/dδ), du/dδ = −p₁ ∂x/∂q, dv/dδ = −p₂ ∂y/∂q
    j00, j01, j10, j11 = p1 * jq[0], p1 * jq[1], p2 * jq[2], p2 * jq[3]
    for idx in range(P * P):
        if not mask[idx]:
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
        J[0] = -C * (g[0] * j00 + g[1] * j10)
        J[1] = -C * (g[0] * j01 + g[1] * j11)
        J[2] = 1.0
        J[3] = Pm
        J[4] = C * g[2]
        J[5] = C * g[3] * p1
        J[6] = C * g[4] * p1
        J[7] = C * g[5] * p2
        J[8] = C * g[6] * p2
        for i in range(NP):
            b[i] += J[i] * r
            for j in range(i + 1):
                A[i, j] += J[i] * J[j]
    for i in range(4):
        p = p1 if i < 2 else p2
        w = prior * p * p
        A[5 + i, 5 + i] += w
        b[5 + i] += w * (1.0 - th[5 + i])
        cost += w * (th[5 + i] - 1.0) ** 2
    for i in range(NP):
        for j in range(i + 1, NP):
            A[i, j] = A[j, i]
    return cost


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
        cost = _accumulate(img, c0, c1, R, mask, x0, y0, jq[k], p1, p2, th, prior, A, b, res, isflat)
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
            ncost = _accumulate(img, c0, c1, R, mask, x0, y0, jq[k], p1, p2, th, prior, A, b, res, isflat)
            steps += 1
            if ncost > cost * (1.0 + 1e-9):  # worse: back, damp, try again
                th[:] = prev
                lam = max(lam * 100.0, 1e-3)
                cost = _accumulate(img, c0, c1, R, mask, x0, y0, jq[k], p1, p2, th, prior, A, b, res, isflat)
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
