"""Strong strengths, kept accurate and followed where the motion changes (issue 15): the Givens QR factors that
replace Cholesky past 50 frame spacings, the kernels rewritten for speed (the same bits as before), the rotations
scored on data developed along the pilot path, and ramps of the per-frame strength turned into steps.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from posekit import quat as Q
from posekit.smooth import _kernels as K
from posekit.smooth import smooth, spline

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))
from bench_smooth import at_speed, four_segments, segment_rmse  # noqa: E402

FPS = 30.0


def _times(n: int, rng: np.random.Generator) -> np.ndarray:
    return np.cumsum(rng.uniform(0.6, 1.4, n)) / FPS


def _lower(L: np.ndarray) -> np.ndarray:
    """The lower-triangular matrix ``(N, N)`` of a band ``(N, p+1)`` (``L[r, r - c]`` at ``(r, c)``)."""
    N, w = L.shape
    M = np.zeros((N, N))
    for k in range(w):
        idx = np.arange(k, N)
        M[idx, idx - k] = L[k:, k]
    return M


def _dense(band: np.ndarray) -> np.ndarray:
    """The symmetric matrix ``(N, N)`` of a lower band ``(N, p+1)``."""
    M = _lower(band)
    return M + M.T - np.diag(np.diag(M))


def _iso_rows(w: np.ndarray, jc: np.ndarray, vc: np.ndarray, lam_j: np.ndarray, lam_v: np.ndarray) -> np.ndarray:
    """The least-squares rows ``(rows, n)`` whose normal matrix assemble_iso builds, written out densely."""
    n = len(w)
    rows = [np.sqrt(w[i]) * np.eye(n)[i] for i in range(n)]
    for k in range(n - 1):
        r = np.zeros(n)
        r[k], r[k + 1] = 1.0, -1.0
        rows.append(math.sqrt(lam_v[k] * vc[k]) * r)
    for k in range(1, n - 2):
        r = np.zeros(n)
        r[k - 1: k + 3] = jc[k, :4]
        rows.append(math.sqrt(lam_j[k]) * r)
    return np.array(rows)


def _iso_system(n: int, spacings: float, seed: int) -> tuple:
    rng = np.random.default_rng(seed)
    t = _times(n, rng)
    jc, vc = spline.coefficients(t)
    w = rng.uniform(0.5, 2.0, n)
    w[n // 3: n // 3 + 6] = 0.0  # a gap
    lam_j, lam_v = spline.lams(spacings / FPS, n, 1.0, 1.0 / FPS)
    band = np.empty((n, 4))
    K.assemble_iso(np.zeros((n, 3)), np.zeros((n - 1, 3)), w, jc, vc, lam_j, lam_v, band, np.empty((n, 3)))
    return w, jc, vc, lam_j, lam_v, band


@pytest.mark.parametrize("spacings", [2.0, 50.0, 150.0])
def test_the_scalar_qr_factor_is_that_of_the_assembled_matrix(spacings: float) -> None:
    w, jc, vc, lam_j, lam_v, band = _iso_system(300, spacings, 1)
    L = np.empty((300, 4))
    assert K.qr_iso(w, jc, vc, lam_j, lam_v, L) == -1
    assert np.all(L[:, 0] > 0)
    Ld = _lower(L)
    M = _dense(band)
    assert np.abs(Ld @ Ld.T - M).max() < 1e-14 * np.abs(M).max()


def test_the_rotation_qr_factor_is_that_of_the_assembled_matrix() -> None:
    rng = np.random.default_rng(2)
    n = 120
    t = _times(n, rng)
    X = Q.from_rotvec(np.column_stack([0.3 * np.sin(t), 0.2 * np.cos(0.7 * t), 0.9 * t]))
    R = Q.multiply(Q.from_rotvec(rng.normal(0, 0.01, (n, 3))), X)
    w = rng.uniform(0.5, 2.0, n)
    w[40:45] = 0.0
    v, A, B, d = np.empty((n - 1, 3)), np.empty((n - 1, 3, 3)), np.empty((n - 1, 3, 3)), np.empty((n, 3))
    K.rotation_terms(X, R, v, A, B, d)
    for spacings in (3.0, 150.0):
        lam_j, lam_v = spline.lams(spacings / FPS, n, 1.0, 1.0 / FPS)
        band = np.zeros((3 * n, K.P + 1))
        K.assemble(v, A, B, d, np.ascontiguousarray(w[:, None, None] * np.eye(3)), t, lam_j, lam_v, band,
                   np.zeros(3 * n))
        L = np.empty_like(band)
        assert K.qr_rotation(A, B, w, t, lam_j, lam_v, L) == -1
        Ld, M = _lower(L), _dense(band)
        assert np.abs(Ld @ Ld.T - M).max() < 1e-14 * np.abs(M).max()


def test_at_the_cap_the_qr_selected_inverse_is_accurate_and_cholesky_s_is_not() -> None:
    """At 150 frame spacings: the diagonal of M⁻¹ (the smoother's trace, the posterior) from the QR factor agrees
    with a dense QR of the rows to 1e-5 (3e-6 measured, partly the reference's own error); from the Cholesky factor
    of the assembled matrix it is off by more than 1e-4 (why the strong strengths take QR). At 20 spacings both
    agree."""
    n = 400
    for spacings, chol_off in ((20.0, False), (150.0, True)):
        w, jc, vc, lam_j, lam_v, band = _iso_system(n, spacings, 3)
        Rd = np.linalg.qr(_iso_rows(w, jc, vc, lam_j, lam_v), mode="r")
        Ri = np.linalg.solve(Rd, np.eye(n))
        ref = np.einsum("ij,ij->i", Ri, Ri)  # diag((RᵀR)⁻¹)
        L = np.empty((n, 4))
        K.qr_iso(w, jc, vc, lam_j, lam_v, L)
        Z = np.zeros((n, 4))
        K.selinv_band(L, 3, Z)
        assert np.abs(Z[:, 0] / ref - 1.0).max() < 1e-5
        C = band.copy()
        assert K.cholesky_band(C, 3) == -1
        Zc = np.zeros((n, 4))
        K.selinv_band(C, 3, Zc)
        assert (np.abs(Zc[:, 0] / ref - 1.0).max() > 1e-4) == chol_off


def test_a_singular_system_is_reported_by_the_qr_factor_too() -> None:
    """No data and no velocity term: the jerk penalty alone leaves every quadratic free, and the QR factor reports a
    zero pivot (a row index) rather than a factor; with the velocity term and one frame of data it factors."""
    n = 12
    t = np.arange(n) / FPS
    jc, vc = spline.coefficients(t)
    L = np.empty((n, 4))
    assert 0 <= K.qr_iso(np.zeros(n), jc, vc, np.ones(n), np.zeros(n - 1), L) < n
    w = np.zeros(n)
    w[5] = 1.0
    assert K.qr_iso(w, jc, vc, np.ones(n), np.full(n - 1, 1e-3), L) == -1


@pytest.mark.parametrize("n", [1, 2, 3, 5, 8, 9, 57, 500])
@pytest.mark.parametrize("m", [3, 6])
@pytest.mark.parametrize("stable", [False, True])
def test_the_fused_score_is_the_separate_kernels_bit_for_bit(n: int, m: int, stable: bool) -> None:
    """score_fits in two sweeps gives the same bits as the assembly, the factor (cholesky_band, or qr_iso for strong
    strengths), solve_band3 and selinv_band run one after the other (uneven spacings, weights with zeros)."""
    rng = np.random.default_rng(n + m)
    t = _times(n, rng)
    jc, vc = spline.coefficients(t)
    d = rng.normal(size=(n, m))
    v = rng.normal(size=(n - 1, m)) * 0.01
    w = rng.uniform(0.0, 2.0, n)
    if n > 4:
        w[n // 2] = 0.0
    Pv, Pj = np.empty((n, 4)), np.empty((n, 4))
    gv, gj = np.empty_like(d), np.empty_like(d)
    K.score_setup(d, v, jc, vc, Pv, Pj, gv, gj)
    lj, lv = 1e3, 1e-2
    band, rhs, Z = np.empty((n, 4)), np.empty_like(d), np.empty((n, 4))
    rss, tr = np.empty((n, m // 3)), np.empty(n)
    assert K.score_fits(d, w, jc, vc, Pv, Pj, gv, gj, lj, lv, stable, band, rhs, Z, rss, tr) == -1
    B = lv * Pv + lj * Pj
    B[:, 0] += w
    x = w[:, None] * d + lv * gv - lj * gj
    if stable:
        assert K.qr_iso(w, jc, vc, np.full(n, lj), np.full(n - 1, lv), B) == -1
    else:
        assert K.cholesky_band(B, 3) == -1
    K.solve_band3(B, 3, x)
    Zs = np.zeros((n, 4))
    K.selinv_band(B, 3, Zs)
    e = d - x
    assert np.array_equal(rhs, x)
    assert np.array_equal(tr, 3.0 * w * Zs[:, 0])
    for g in range(m // 3):
        assert np.array_equal(rss[:, g], w * ((e[:, 3 * g]**2 + e[:, 3 * g + 1]**2) + e[:, 3 * g + 2]**2))


def _cholesky_loops(band: np.ndarray, p: int) -> int:
    """The banded Cholesky by the general row loop (any half-width) for every row, as it ran for the rotation system
    before the fixed-bound rows."""
    n = band.shape[0]
    inv = np.empty(n)
    for i in range(n):
        s = K._chol_row(band, inv, i, p)
        if not s > 0.0:
            return i
        band[i, 0] = math.sqrt(s)
        inv[i] = 1.0 / band[i, 0]
    return -1


@pytest.mark.parametrize("N", [5, 12, 13, 60])
def test_the_wide_cholesky_and_solve_are_the_row_loops_bit_for_bit(N: int) -> None:
    """cholesky_band and solve_band at the rotation system's half-width P (fixed loop bounds) give the bits of the
    plain row loops, and solve the dense system."""
    rng = np.random.default_rng(N)
    band = rng.normal(size=(N, K.P + 1)) * 0.1
    band[:, 0] = 3.0
    fast, slow = band.copy(), band.copy()
    assert K.cholesky_band(fast, K.P) == _cholesky_loops(slow, K.P) == -1
    assert np.array_equal(fast, slow)
    b = rng.normal(size=N)
    x = b.copy()
    K.solve_band(fast, K.P, x)
    Ld = _lower(slow)
    y = np.empty(N)
    for i in range(N):  # L y = b, then Lᵀ x = y, row by row, each sum taken term by term in column order
        acc = b[i]
        for k in range(max(0, i - K.P), i):
            acc -= Ld[i, k] * y[k]
        y[i] = acc / Ld[i, i]
    ref = np.empty(N)
    for i in range(N - 1, -1, -1):
        acc = y[i]
        for k in range(i + 1, min(N, i + K.P + 1)):
            acc -= Ld[k, i] * ref[k]
        ref[i] = acc / Ld[i, i]
    assert np.array_equal(x, ref)
    np.testing.assert_allclose(_dense(band) @ x, b, atol=1e-12)


def test_a_bad_pivot_is_found_at_the_same_row_by_the_wide_cholesky() -> None:
    rng = np.random.default_rng(5)
    band = rng.normal(size=(40, K.P + 1)) * 0.01
    band[:, 0] = 1.0
    band[25, 0] = -1.0
    assert K.cholesky_band(band.copy(), K.P) == _cholesky_loops(band.copy(), K.P) == 25


def _still_middles(seg: np.ndarray) -> np.ndarray:
    idx = np.arange(len(seg))
    return ((seg == 0) & (idx < 1100)) | ((seg == 3) & (idx >= 4900))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_still_stretches_get_the_largest_rotation_strength(seed: int) -> None:
    """Four segments (still / pan / shake / still): the rotation strength of every frame at least 400 frames from
    any motion is the largest, 3000 spacings. Scored on the raw data developed (the commutators of the noise steps
    add up to a random walk of about 0.2° per 1,000 frames), seed 3's last still segment fell to 40 spacings in
    places."""
    _, noisy, seg = four_segments(seed=seed)
    spf = smooth(noisy, covariance=False).strength_per_frame
    assert np.all(spf[_still_middles(seg), 0] == pytest.approx(spline.TAU_MAX / FPS))
    assert np.all(spf[(seg == 2) & (np.arange(len(seg)) % 1500 > 20) & (np.arange(len(seg)) % 1500 < 1480)]
                  < 3.0 / FPS)


def test_a_shake_that_stops_gets_a_step_in_strength_not_a_ramp(monkeypatch) -> None:
    """Where the shake stops (frame 4500), the strength steps from the shake's to the still camera's within a few
    frames (the ramp of the blended local choice reaches across some 400), and the still segment after the shake
    comes out better than with the ramp kept."""
    truth, noisy, seg = four_segments(seed=0)
    res = smooth(noisy, covariance=False)
    spf = res.strength_per_frame
    assert np.all(spf[4440:4490] < 3.0 / FPS)
    assert np.all(spf[4520:4700] > spline.TAU_CAP / FPS)
    monkeypatch.setattr(spline, "_sharpen", lambda ch, est, w, t, dtbar, tau, coef, half=100: tau)
    ramp = smooth(noisy, covariance=False)
    assert np.any(ramp.strength_per_frame[4520:4700] < 10.0 / FPS)  # without the step: still climbing there
    after = segment_rmse(res, truth, seg)[3]
    kept = segment_rmse(ramp, truth, seg)[3]
    assert np.all(after < 0.8 * kept), (after, kept)


def test_a_steady_motion_has_no_ramp_to_sharpen(monkeypatch) -> None:
    """Motion that does not change (3,000 frames at constant speed): no strength ramps, so the steps change
    nothing."""
    _, noisy = at_speed(3000, 1.0, seed=6)
    res = smooth(noisy, covariance=False)
    calls: list[int] = []
    original = spline._sharpen

    def spy(*args: object, **kwargs: object) -> np.ndarray:
        out = original(*args, **kwargs)  # type: ignore[arg-type]
        calls.append(int(np.array_equal(out, args[5])))  # type: ignore[arg-type]
        return out

    monkeypatch.setattr(spline, "_sharpen", spy)
    again = smooth(noisy, covariance=False)
    assert calls == [1, 1]
    assert np.array_equal(again.strength_per_frame, res.strength_per_frame)


def test_a_strength_that_drifts_along_a_steady_motion_is_left_alone(monkeypatch) -> None:
    """Real odometry (tests/data: the TF chain of tf_example.bag, 517 poses at 10 Hz, with noise added): the position
    strength climbs from 0.2 s to 1.9 s along steady driving, a ramp without a plateau at its end, so no step is
    taken. Taken anyway (the plateau test off), the step made the positions worse against the bag's own chain."""
    from posekit.evaluate import evaluate
    from posekit.io import read_trajectory, ros

    data = Path(__file__).resolve().parent / "data"
    truth = ros.read_bag(data / "tf_example.bag", "/tf:odom.base_link")
    est = read_trajectory(data / "tf_example-odom.base_link-perturbed.tum")
    res = smooth(est)
    monkeypatch.setattr(spline, "_ramp_step", lambda *a, **k: None)
    assert np.array_equal(smooth(est).strength_per_frame, res.strength_per_frame)
    monkeypatch.undo()
    monkeypatch.setattr(spline, "PLATEAU", math.inf)
    forced = smooth(est)
    assert not np.array_equal(forced.strength_per_frame, res.strength_per_frame)
    ape = [float(np.sqrt(np.mean(evaluate(r.trajectory, truth, align="se3").ape.trans_m ** 2))) for r in (res, forced)]
    assert ape[0] < 0.9 * ape[1], ape
