"""Issue 30, a cheap first run of ``posekit average`` and ``posekit interpolate``: they compile only the kernels
their path runs (one iteration kernel per loss, shared by rotations and positions; curve values without the rates;
the loss's own member pass), with one signature per kernel, and the numpy stand-ins that spare a short run a
compile (the bucket grid, the distances) give the kernels' values bit for bit. No timings here
(scripts/bench_firstrun.py measures them)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import posekit
import posekit._average_kernels as AK
import posekit._interp_kernels as IK
import posekit._kernels as K
import posekit.quat as Q
from posekit.average import _distances, average_poses, average_rotations
from posekit.interp import GRID_NUMPY_MAX, PositionCurve, Squad, _grid
from posekit.pose import Pose

ROOT = Path(posekit.__file__).resolve().parents[1]


def _times(rng: np.random.Generator, n: int, kind: str) -> np.ndarray:
    if kind == "jitter":
        return np.cumsum(1.0 + 0.9 * rng.uniform(-1, 1, n)) / 30.0 + 1e9  # epoch-like stamps
    if kind == "geometric":  # spacing over many orders of magnitude
        return np.cumsum(np.exp(rng.uniform(-20, 5, n)))
    return np.sort(rng.uniform(-1e3, 1e3, n))


@pytest.mark.parametrize("n", [2, 3, 17, 300, GRID_NUMPY_MAX])
@pytest.mark.parametrize("kind", ["jitter", "geometric", "random"])
def test_the_numpy_grid_is_the_kernel_grid(n: int, kind: str) -> None:
    t = _times(np.random.default_rng(n), n, kind)
    assert np.all(np.diff(t) > 0)
    kernel = np.empty(n, dtype=np.int64)
    IK.make_grid(t, kernel)
    got = _grid(t)
    assert got.dtype == np.int64 and got.shape == (n,)
    np.testing.assert_array_equal(got, kernel)


def test_long_key_sequences_still_use_the_grid_kernel() -> None:
    t = _times(np.random.default_rng(5), GRID_NUMPY_MAX + 1, "jitter")
    kernel = np.empty(t.shape[0], dtype=np.int64)
    IK.make_grid(t, kernel)
    np.testing.assert_array_equal(_grid(t), kernel)


@pytest.mark.parametrize("G, n", [(1, 1), (300, 3), (7, 1000)])
def test_the_numpy_distances_are_the_kernel_distances(G: int, n: int) -> None:
    rng = np.random.default_rng(G * n)
    t3 = rng.normal(size=(G, n, 3)) * np.exp(rng.uniform(-30, 30, (G, n, 1)))
    mean = rng.normal(size=(G, 3))
    want = np.empty((G, n))
    AK.distances(t3, mean, want)
    np.testing.assert_array_equal(_distances(t3, mean), want)


def test_rotations_and_positions_share_one_iteration_kernel_per_loss() -> None:
    """The L1 median of rotations and the geometric median of positions run the same compiled kernel, with one
    signature, whether the inputs are writable or read-only."""
    rng = np.random.default_rng(30)
    q = Q.random((5, 4), rng)
    t = rng.normal(size=(5, 4, 3))
    for writable in (True, False):
        qq, tt = q.copy(), t.copy()
        qq.flags.writeable = tt.flags.writeable = writable
        p = average_poses(Pose(qq, tt), method="median", axis=0)
        assert p.quat.shape == (4, 4)
        average_rotations(qq, method="median", axis=0)
    kernel = AK._iterate_kernel(AK.L1)
    assert len(kernel.signatures) == 1
    # the other losses have kernels of their own, made on first use
    average_poses(Pose(q, t), method="robust", loss="huber", axis=0)
    assert AK._iterate_kernel(AK.HUBER) is not kernel and len(AK._iterate_kernel(AK.HUBER).signatures) == 1


def test_read_only_keys_do_not_compile_a_second_normalize() -> None:
    rng = np.random.default_rng(31)
    n = Q.NUMPY_MAX + 1  # the kernel side
    t = np.cumsum(rng.uniform(0.5, 1.5, n))
    q = Q.random(n, rng)
    Squad(t, q)
    before = set(K.normalize.signatures)
    assert before
    ro_q, ro_p = q.copy(), rng.normal(size=(n, 3))
    ro_q.flags.writeable = ro_p.flags.writeable = False
    Squad(t, ro_q)(t[:5])
    PositionCurve(t, ro_p)(t[:5])
    new = set(K.normalize.signatures) - before
    assert not new, new
    assert all(not a.readonly for s in IK.hermite_values.signatures for a in s if hasattr(a, "readonly"))


def test_squad_values_and_rates_are_the_dispatched_kernels() -> None:
    rng = np.random.default_rng(32)
    t = np.cumsum(rng.uniform(0.5, 1.5, 30))
    c = Squad(t, Q.random(30, rng))
    x = np.sort(rng.uniform(t[0], t[-1], 200))
    for d in (0, 1, 2):
        out = np.empty((x.shape[0], 4 if d == 0 else 3))
        args = (c.times, c._grid, c._seg, x, out)
        K_, buf = np.empty(IK._QBLOCK, dtype=np.int64), np.empty((IK._QBLOCK, c._seg.shape[1]))
        bad = IK.squad_values(*args, False, K_, buf) if d == 0 else IK.squad_rates(*args, d, False, K_, buf)
        assert bad == -1
        np.testing.assert_array_equal(c(x, d), out)


# what the default `posekit average` of three small files compiles (it resamples every input with Squad and a
# Hermite curve, takes the L1 median of orientations and the geometric median of centres, and Markley's average)
NEEDED = ["squad_values", "hermite_values", "_make_iterate.locals.iterate", "_make_rot_pass.locals.rot_pass",
          "_make_vec_pass.locals.vec_pass", "moments"]
NOT_NEEDED = ["squad_rates", "hermite_rates", "make_grid", "distances", "slerp_curve", "spline_rates",
              "angle_between_far"]


def test_the_default_average_compiles_only_its_path(tmp_path: Path) -> None:
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        from bench_batch import make_walk
    finally:
        sys.path.remove(str(ROOT / "scripts"))
    from posekit.io import write_trajectory

    for i in range(3):
        write_trajectory(tmp_path / f"s{i}.tum", make_walk(300, seed=500 + i))
    cache = tmp_path / "cache"
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "POSEKIT_CACHE_DIR")}
    env.update(NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(ROOT))
    done = subprocess.run([sys.executable, "-m", "posekit", "average", "s0.tum", "s1.tum", "s2.tum", "-o", "m.tum",
                           "-q"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    names = {p.name.split(".py3")[0].rsplit("-", 1)[0] for p in cache.rglob("*.nbi")}
    stems = {n.split(".", 1)[1] for n in names}  # without the module
    for k in NEEDED:
        assert k in stems, (k, sorted(stems))
    for k in NOT_NEEDED:
        assert k not in stems, (k, sorted(stems))
    # one member pass per kind: the L1 pass only (one index file each, with one entry: the other losses not built)
    rot = next(cache.rglob("*_make_rot_pass.locals.rot_pass*.nbi"))
    assert len(list(rot.parent.glob(rot.name.replace(".nbi", ".*.nbc")))) == 1


def _awkward_quats(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4)) * np.exp(rng.uniform(-40, 40, (n, 1)))
    q[::7] = 0.0
    q[1::7, 1:] = -0.0  # signed zeros
    q[2::7] *= 1e150  # squares beyond the float range
    q[3::7, 0] = 1.0
    return q


def test_the_numpy_product_is_the_kernel_product() -> None:
    rng = np.random.default_rng(33)
    a, b = _awkward_quats(rng, 700), _awkward_quats(rng, 700)[::-1].copy()
    want = np.empty(a.size)
    with np.errstate(all="ignore"):
        nbad = K.multiply(a.reshape(-1), b.reshape(-1), want)
    got = Q._multiply_numpy(a, b, (700,))
    np.testing.assert_array_equal(got.view(np.int64), want.reshape(700, 4).view(np.int64))  # bits, signed zeros
    assert nbad == int(np.count_nonzero(~np.isfinite(got[:, 0])))
    # broadcasting, and the public function on the numpy side
    q = Q.random((3, 5), rng)
    one = Q.random(5, rng)
    np.testing.assert_array_equal(Q.multiply(q, one), Q._multiply_numpy(q, one, (3, 5)))


def test_the_numpy_normalize_is_the_kernel_normalize() -> None:
    rng = np.random.default_rng(34)
    q = _awkward_quats(rng, 700)
    want = np.empty(q.size)
    nbad = K.normalize(q.reshape(-1), want, 1e-300, 1e300)
    got, nbad_np = Q._normalize_numpy(q)
    np.testing.assert_array_equal(got.view(np.int64), want.reshape(700, 4).view(np.int64))
    assert nbad_np == nbad > 0
    good = Q.random((4, 6), rng) * 3.0
    np.testing.assert_array_equal(Q._normalized(good, "quats"), Q._normalize_numpy(good)[0])
    np.testing.assert_array_equal(Q.normalize(good), Q._normalize_numpy(good)[0])
    with pytest.raises(posekit.errors.PosekitError, match=r"quats: .*not a rotation"):
        Q._normalized(np.zeros((2, 4)), "quats")


def test_the_numpy_side_is_for_short_float64_batches_only() -> None:
    assert not Q._numpy_side(K.normalize, Q.NUMPY_MAX + 1, np.float64)
    assert not Q._numpy_side(K.normalize, 10, np.float32)
