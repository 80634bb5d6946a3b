"""The running medians behind the smoother's robust scales (``posekit.smooth._kernels.running_median``): the
median-of-25 selection network on every 0-1 input, and the running median against numpy's median of each window."""

from __future__ import annotations

import inspect
import textwrap

import numpy as np
import pytest

from posekit.smooth import _kernels as K


def _reference(x: np.ndarray, half: int, stride: int) -> np.ndarray:
    """numpy's median of each window of ``2 half + 1`` values (shifted inside at the ends), taken at the middle of
    each run of ``stride`` frames and held over the run."""
    n = len(x)
    w = min(2 * half + 1, n)
    out = np.empty(n)
    for i0 in range(0, n, stride):
        i = min(i0 + stride // 2, n - 1)
        a = min(max(i - half, 0), n - w)
        out[i0 : i0 + stride] = np.median(x[a : a + w])
    return out


def _zero_one_errors(lines: list[str]) -> int:
    """On how many of the 2^25 inputs of 0s and 1s the median-of-25 source ``lines`` (the kernel's, without its
    decorator) is wrong: run bit-parallel with numpy, min as AND and max as OR, 64 inputs to a word (input
    ``v = 64 k + j`` is bit ``j`` of word ``k``; its value ``i`` is bit ``i`` of ``v``)."""
    namespace: dict = {"min": np.bitwise_and, "max": np.bitwise_or}
    exec("\n".join(lines), namespace)
    k = np.arange(2**19, dtype=np.uint64)
    j = np.arange(64, dtype=np.uint64)
    low = [np.full(k.shape, np.bitwise_or.reduce(((j >> np.uint64(i)) & np.uint64(1)) << j)) for i in range(6)]
    high = [np.where((k >> np.uint64(i)) & np.uint64(1), ~np.uint64(0), np.uint64(0)) for i in range(19)]
    ones_k = sum(((k >> np.uint64(i)) & np.uint64(1)) for i in range(19))
    want = np.zeros(k.shape, dtype=np.uint64)
    for jj in range(64):  # the median of 25 bits is 1 when 13 or more are
        want |= np.where(ones_k + bin(jj).count("1") >= 13, np.uint64(1) << np.uint64(jj), np.uint64(0))
    got = namespace["_median25"](*low, *high)
    return int(np.unpackbits((got ^ want).view(np.uint8)).sum())


def _kernel_source() -> list[str]:
    return textwrap.dedent(inspect.getsource(K._median25.py_func)).split("\n")[1:]  # without the decorator


def test_the_median_of_25_network_selects_the_median_of_every_0_1_input() -> None:
    # by the 0-1 principle, a comparator network that selects the median of every 0-1 input selects it of every
    # input: the kernel's own source, over all 2^25 of them
    assert _zero_one_errors(_kernel_source()) == 0


def test_a_broken_network_is_caught_by_the_0_1_check() -> None:
    # the check above can fail: the same source with any one of several compare-exchanges dropped is wrong
    lines = _kernel_source()
    body = [i for i, ln in enumerate(lines) if "= min(" in ln or "= max(" in ln]
    assert len(body) == 113
    for drop in (body[0], body[40], body[-1]):
        assert _zero_one_errors(lines[:drop] + lines[drop + 1 :]) > 0


@pytest.mark.parametrize("half,stride", [(12, 5), (12, 1), (12, 7), (3, 1), (5, 2)])
@pytest.mark.parametrize("n", [1, 2, 7, 24, 25, 26, 101, 3000])
def test_running_median_is_the_median_of_each_window(half: int, stride: int, n: int) -> None:
    rng = np.random.default_rng(n * 100 + half * 10 + stride)
    for x in (rng.normal(size=n), np.round(rng.exponential(size=n), 1), rng.integers(0, 3, n).astype(float),
              np.full(n, 2.5), np.where(rng.random(n) < 0.1, np.inf, rng.random(n))):
        out = np.empty(n)
        K.running_median(np.ascontiguousarray(x), half, stride, out)
        np.testing.assert_array_equal(out, _reference(x, half, stride))
