"""The Hamilton product kernel (posekit._kernels.multiply, explicit 2-lane vectors, streaming stores for large
results): bit for bit the scalar formula, on both store paths and both dtypes, with its NaN/infinity count."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from posekit import _kernels as K
from posekit import quat as Q
from posekit.errors import PosekitError

SIZES = [1, 3, 1000, K._STREAM_MIN - 1, K._STREAM_MIN + 3]


def formula(a, b):
    """The scalar Hamilton product in numpy, term by term in the kernel's order."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def aligned(n, offset=0):
    """A float64 output of 4n entries starting ``offset`` doubles after a 16-byte boundary."""
    buf = np.empty(4 * n + 4)
    start = (-buf.ctypes.data % 16) // 8 + offset
    return buf[start : start + 4 * n]


@pytest.mark.parametrize("n", SIZES)
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_bit_for_bit_the_scalar_formula(n, dtype):
    rng = np.random.default_rng(n)
    a = (rng.normal(size=(n, 4)) * np.exp(rng.uniform(-3, 3, (n, 1)))).astype(dtype)
    b = (rng.normal(size=(n, 4)) * np.exp(rng.uniform(-3, 3, (n, 1)))).astype(dtype)
    want = formula(a, b)
    assert want.dtype == dtype
    got = Q.multiply(a, b)
    assert got.dtype == dtype
    np.testing.assert_array_equal(got, want)
    if dtype == np.float64:
        for offset in (0, 1):  # 16-byte aligned output (streamed when large) and one that cannot be streamed
            out = aligned(n, offset)
            assert K.multiply(a.reshape(-1), b.reshape(-1), out) == 0
            np.testing.assert_array_equal(out.reshape(n, 4), want)
    ro_a, ro_b = a.copy(), b.copy()
    ro_a.setflags(write=False)
    ro_b.setflags(write=False)
    np.testing.assert_array_equal(Q.multiply(ro_a, ro_b), want)


def test_signed_zeros_and_special_products():
    z = np.array([[0.0, -0.0, 0.0, -0.0]])
    one = np.array([[1.0, 0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(np.signbit(Q.multiply(z, one)), np.signbit(formula(z, one)))
    i, j, k = np.eye(4)[1], np.eye(4)[2], np.eye(4)[3]
    np.testing.assert_array_equal(Q.multiply(i, j), k)
    np.testing.assert_array_equal(Q.multiply(j, i), -k)


@pytest.mark.parametrize("n", [5, K._STREAM_MIN + 3])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_every_non_finite_input_component_is_counted(n, bad):
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(n, 4)), rng.normal(size=(n, 4))
    for c in range(8):
        aa, bb = a.copy(), b.copy()
        target = aa if c < 4 else bb
        target[n // 2, c % 4] = bad
        target[n - 1, c % 4] = bad
        if c % 4 == 0:
            (bb if c < 4 else aa)[n - 1] = 0.0  # infinity times zero: NaN
        out = aligned(n)
        assert K.multiply(aa.reshape(-1), bb.reshape(-1), out) == 2, (c, bad)
        with pytest.raises(ValueError, match=r"contains NaN or infinity at index " + str(n // 2)):
            Q.multiply(aa, bb)


def test_overflow_of_any_component_is_counted_and_raised():
    a = np.array([[1e200, 0, 0, 0], [1.0, 0, 0, 0]])
    assert K.multiply(a.reshape(-1), a.reshape(-1), np.empty(8)) == 1  # w = 1e400: counted
    # only z = a_x b_y overflows (w stays 0): the kernel's check covers every component, not w alone
    x, y = np.array([0.0, 1e200, 0, 0]), np.array([0.0, 0, 1e200, 0])
    assert K.multiply(x, y, np.empty(4)) == 1
    with pytest.raises(PosekitError, match="the product overflows float64"):
        Q.multiply(a, a)
    with pytest.raises(PosekitError, match="the product overflows float64"):
        Q.multiply(x, y)


def test_only_flat_contiguous_arrays_reach_the_vector_kernel():
    a = np.ones(16)
    with pytest.raises(numba.core.errors.TypingError):
        K.multiply(a[::2], a[::2], np.empty(8))
    # the wrapper makes strided input contiguous first
    q = Q.random((6, 4), rng=2)
    np.testing.assert_array_equal(Q.multiply(q[::2], q[1::2]), formula(q[::2], q[1::2]))
