"""Issue 30, a cheap first run of ``posekit smooth``: up to ``posekit.smooth._kernels.SMALL`` frames (unless the
process has the kernel already) the smoother's entry points use numpy or a general kernel that the fit compiles
anyway instead of their specialised kernels, and a path without gross frames skips the quaternion kernels of the
gross-frame test (a bound by numpy decides). Each pair gives the same bits: checked here entry by entry (the numpy
side forced, the compiled twin called directly) and on whole fits. No timings here (scripts/bench_firstrun.py
measures them)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from posekit import quat as Q
from posekit.pose import Pose
from posekit.smooth import _kernels as K
from posekit.smooth import smooth, spline
from posekit.trajectory import Trajectory

SIZES = [0, 1, 2, 3, 4, 5, 8, 57, 300]


@pytest.fixture
def numpy_side(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every entry point takes its numpy (or general-kernel) side, whatever this process compiled before."""
    monkeypatch.setattr(K, "_compiled", lambda kernel, n: False)


def _times(n: int, rng: np.random.Generator) -> np.ndarray:
    return np.cumsum(rng.uniform(0.6, 1.4, n)) / 30.0


def _same(a: object, b: object) -> None:
    """Equal bits (NaNs included), arrays or scalars."""
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b), strict=True)


@pytest.mark.parametrize("n", SIZES)
def test_penalty_coefficients_by_numpy_are_the_kernels_bits(n: int, numpy_side: None) -> None:
    t = _times(n, np.random.default_rng(n))
    got = (np.full((n, 7), np.nan), np.full(max(n - 1, 0), np.nan))
    want = (np.full((n, 7), np.nan), np.full(max(n - 1, 0), np.nan))
    K.penalty_coefficients(t, *got)
    K._penalty_coefficients(t, *want)
    _same(got[0], want[0])
    _same(got[1], want[1])


@pytest.mark.parametrize("n", [n for n in SIZES if n > 0])
@pytest.mark.parametrize("m", [3, 6])
def test_assembly_and_score_setup_by_numpy_are_the_kernels_bits(n: int, m: int, numpy_side: None) -> None:
    rng = np.random.default_rng(10 * n + m)
    t = _times(n, rng)
    jc, vc = spline.coefficients(t)
    d = rng.normal(size=(n, m))
    v = rng.normal(size=(max(n - 1, 0), m)) * 0.01
    w = rng.uniform(0.0, 2.0, n)
    w[rng.random(n) < 0.1] = 0.0
    lam_j = rng.uniform(0.0, 1e4, n)
    lam_v = rng.uniform(0.0, 1e-2, max(n - 1, 0))
    lam_v[rng.random(len(lam_v)) < 0.2] = 0.0
    bands = np.full((2, n, 4), np.nan)
    rhss = np.full((2, n, m), np.nan)
    cost = K.assemble_iso(d, v, w, jc, vc, lam_j, lam_v, bands[0], rhss[0])
    cost_k = K._assemble_iso(d, v, w, jc, vc, lam_j, lam_v, bands[1], rhss[1])
    _same(bands[0], bands[1])
    _same(rhss[0], rhss[1])
    assert cost == cost_k and isinstance(cost, float)
    parts = [[np.full((n, 4), np.nan), np.full((n, 4), np.nan), np.full((n, m), np.nan), np.full((n, m), np.nan)]
             for _ in range(2)]
    K.score_setup(d, v, jc, vc, *parts[0])
    K._score_setup(d, v, jc, vc, *parts[1])
    for a, b in zip(*parts, strict=True):
        _same(a, b)


@pytest.mark.parametrize("n", [n for n in SIZES if n > 0])
@pytest.mark.parametrize("m", [3, 6])
@pytest.mark.parametrize("stable", [False, True])
def test_a_small_score_is_the_fused_kernels_bits(n: int, m: int, stable: bool, numpy_side: None) -> None:
    rng = np.random.default_rng(100 * n + m + stable)
    t = _times(n, rng)
    jc, vc = spline.coefficients(t)
    d = rng.normal(size=(n, m))
    v = rng.normal(size=(max(n - 1, 0), m)) * 0.01
    w = rng.uniform(0.0, 2.0, n)
    if n > 4:
        w[n // 2] = 0.0
    Pv, Pj = np.empty((n, 4)), np.empty((n, 4))
    gv, gj = np.empty_like(d), np.empty_like(d)
    K.score_setup(d, v, jc, vc, Pv, Pj, gv, gj)
    outs = []
    for fused in (False, True):
        band, rhs, Z = np.empty((n, 4)), np.empty_like(d), np.empty((n, 4))
        rss, tr = np.full((n, m // 3), np.nan), np.full(n, np.nan)
        if fused:  # what score_fits runs past SMALL frames
            if stable:
                assert K.qr_iso(w, jc, vc, np.full(n, 1e3), np.full(n - 1, 1e-2), band) == -1
            bad = K._score_sweeps(d, w, Pv, Pj, gv, gj, 1e3, 1e-2, stable, band, rhs, Z, rss, tr)
        else:
            bad = K.score_fits(d, w, jc, vc, Pv, Pj, gv, gj, 1e3, 1e-2, stable, band, rhs, Z, rss, tr)
        assert bad == -1
        outs.append((band, rhs, rss, tr))
    for a, b in zip(*outs, strict=True):
        _same(a, b)


def test_a_small_score_reports_the_fused_kernels_bad_pivot(numpy_side: None) -> None:
    n = 40
    t = _times(n, np.random.default_rng(3))
    jc, vc = spline.coefficients(t)
    d = np.zeros((n, 3))
    v = np.zeros((n - 1, 3))
    w = np.zeros(n)  # no information and no penalty: the first pivot is zero
    Pv, Pj = np.empty((n, 4)), np.empty((n, 4))
    gv, gj = np.empty_like(d), np.empty_like(d)
    K.score_setup(d, v, jc, vc, Pv, Pj, gv, gj)
    args = [np.empty((n, 4)), np.empty_like(d), np.empty((n, 4)), np.empty((n, 1)), np.empty(n)]
    small = K.score_fits(d, w, jc, vc, Pv, Pj, gv, gj, 0.0, 0.0, False, *args)
    fused = K._score_sweeps(d, w, Pv, Pj, gv, gj, 0.0, 0.0, False,
                            *[np.empty((n, 4)), np.empty_like(d), np.empty((n, 4)), np.empty((n, 1)), np.empty(n)])
    assert small == fused == 0


@pytest.mark.parametrize("n", [1, 2, 5, 12, 13, 40])
def test_the_general_cholesky_at_the_rotation_width_is_the_wide_kernels_bits(n: int, numpy_side: None) -> None:
    rng = np.random.default_rng(n)
    N = 3 * n
    band = np.zeros((N, K.P + 1))
    band[:, 0] = 4.0 * K.P + rng.uniform(1.0, 2.0, N)
    band[:, 1:] = rng.normal(size=(N, K.P)) * 0.3
    a, b = band.copy(), band.copy()
    assert K.cholesky_band(a, K.P) == K._cholesky_wide(b) == -1  # cholesky_band: the general kernel at this size
    _same(a, b)
    x, y = rng.normal(size=N), None
    y = x.copy()
    K.solve_band(a, K.P, x)
    K._solve_any(b, K.P, y)
    _same(x, y)
    bad = band.copy()
    bad[N // 2, 0] = -1.0
    assert K.cholesky_band(bad.copy(), K.P) == K._cholesky_wide(bad.copy())


@pytest.mark.parametrize("n", SIZES)
def test_norms_and_window_sums_by_numpy_are_the_kernels_bits(n: int, numpy_side: None) -> None:
    rng = np.random.default_rng(n + 7)
    d = rng.normal(size=(n, 3)) * np.exp(rng.normal(size=(n, 1)) * 5)
    x = rng.normal(size=(n, 3))
    got, want = np.full(n, np.nan), np.full(n, np.nan)
    K.row_norms(d, got)
    K._row_norms(d, want)
    _same(got, want)
    K.distances(d, x, got)
    K._distances(d, x, want)
    _same(got, want)
    a = rng.normal(size=(5, n)) * np.exp(rng.normal(size=(5, n)) * 3)
    if n:
        a[0, 0] = -0.0
    for half in (0, 1, 3, 100):
        s1, s2 = np.full((5, n), np.nan), np.full((5, n), np.nan)
        K.window_sums(a, half, s1)
        K._window_sums(a, half, s2)
        _same(s1, s2)


@pytest.mark.parametrize("half,stride", [(12, 5), (3, 1), (5, 2), (12, 1)])
@pytest.mark.parametrize("n", [1, 2, 7, 24, 25, 26, 300])
def test_a_small_running_median_is_the_networks(half: int, stride: int, n: int, numpy_side: None) -> None:
    rng = np.random.default_rng(n + half + stride)
    for x in (rng.exponential(size=n), np.round(rng.exponential(size=n), 1), np.full(n, 0.5)):
        got, want = np.full(n, np.nan), np.full(n, np.nan)
        K.running_median(x, half, stride, got)
        K._running_median(x, half, stride, want)
        _same(got, want)


def _walk(n: int, seed: int, gross: int = 0) -> Trajectory:
    """A noisy camera path (a random walk in rotation and position) with ``gross`` frames turned far round."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.7, 1.3, n)) / 30.0
    rv = np.cumsum(rng.normal(scale=0.02, size=(n, 3)), axis=0) + rng.normal(scale=0.01, size=(n, 3))
    pos = np.cumsum(rng.normal(scale=0.01, size=(n, 3)), axis=0) + rng.normal(scale=0.003, size=(n, 3))
    q = Q.from_rotvec(rv)
    for i in rng.choice(np.arange(2, n - 2), size=gross, replace=False):
        q[i] = Q.multiply(Q.from_rotvec([0.0, 2.6, 0.0]), q[i])
        pos[i] += 0.5
    return Trajectory(t, Pose(q, pos))


@pytest.mark.parametrize("gross", [0, 2])
def test_a_small_fit_is_bit_for_bit_the_one_with_every_specialised_kernel(gross: int,
                                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    traj = _walk(150, seed=40 + gross, gross=gross)
    with monkeypatch.context() as mp:
        mp.setattr(K, "_compiled", lambda kernel, n: False)  # numpy and the general kernels
        first = smooth(traj)
    monkeypatch.setattr(K, "_compiled", lambda kernel, n: True)  # every entry point takes its specialised kernel
    monkeypatch.setattr(spline, "_surely_near", lambda qv, tv: False)  # and the exact gross-frame test
    second = smooth(traj)
    _same(first.trajectory.quats, second.trajectory.quats)
    _same(first.trajectory.positions, second.trajectory.positions)
    _same(first.trajectory.covariance, second.trajectory.covariance)
    _same(first.weights, second.weights)
    _same(first.outliers, second.outliers)
    _same(first.strength_per_frame, second.strength_per_frame)
    assert (first.iterations, first.noise_rotation, first.noise_position) == (
        second.iterations, second.noise_rotation, second.noise_position)
    if gross:
        assert len(first.outliers) >= gross


def _exact_gross(q: np.ndarray, t: np.ndarray, valid: np.ndarray, monkeypatch: pytest.MonkeyPatch
                 ) -> tuple[np.ndarray, np.ndarray]:
    with monkeypatch.context() as mp:
        mp.setattr(spline, "_surely_near", lambda qv, tv: False)
        return spline._gross(q, t, valid)


@pytest.mark.parametrize("seed", range(6))
def test_the_gross_frame_bound_never_skips_a_gross_frame(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(seed)
    n = 60
    t = np.cumsum(rng.uniform(0.2, 1.8, n)) / 30.0
    step = [0.01, 0.3, 0.6, 0.9][seed % 4]  # up to fast turns: bounds near and past 90°
    q = Q.unwrap(Q.from_rotvec(np.cumsum(rng.normal(scale=step, size=(n, 3)), axis=0)))
    if seed % 2:
        q[rng.choice(n, size=3, replace=False)] = Q.from_rotvec(rng.normal(scale=2.0, size=(3, 3)))
    valid = rng.random(n) > 0.1
    want = _exact_gross(q, t, valid, monkeypatch)
    got = spline._gross(q, t, valid)
    _same(got[0], want[0])
    _same(got[1], want[1])
    vi = np.flatnonzero(valid)
    if spline._surely_near(q[vi], t[vi]):
        assert not want[0].any()


def test_the_bound_passes_a_smooth_path_and_fails_a_gross_frame() -> None:
    # the test above can fail: the bound takes an ordinary path (no quaternion kernels) and refuses a far frame
    n = 50
    t = np.arange(n) / 30.0
    q = Q.from_rotvec(np.outer(np.arange(n), [0.0, 0.0, 0.02]))
    assert spline._surely_near(q, t)
    q2 = q.copy()
    q2[20] = Q.multiply(Q.from_rotvec([math.pi * 0.9, 0.0, 0.0]), q[20])
    assert not spline._surely_near(q2, t)
    assert spline._gross(q2, t, np.ones(n, dtype=bool))[0][20]
    assert not spline._surely_near(q, np.concatenate([t[:10], t[9:-1]]))  # a repeated stamp: no bound, exact test


def test_an_entry_point_takes_its_kernel_past_small_or_once_the_process_has_it(monkeypatch: pytest.MonkeyPatch
                                                                                ) -> None:
    class Fake:
        signatures: list = []

    assert not K._compiled(Fake, K.SMALL) and K._compiled(Fake, K.SMALL + 1)
    Fake.signatures = ["(float64[:],)"]
    assert K._compiled(Fake, 10)
    calls = []
    monkeypatch.setattr(K, "_row_norms", type("Spy", (), {"signatures": [], "__call__": lambda self, d, out:
                                                          calls.append(len(d))})())
    K.row_norms(np.ones((5, 3)), np.empty(5))
    K.row_norms(np.ones((K.SMALL + 1, 3)), np.empty(K.SMALL + 1))
    assert calls == [K.SMALL + 1]  # the small one by numpy
