"""Benchmark ``posekit.Quaternion``'s operators against the ``posekit.quat`` functions they call, and its product
against numpy-quaternion and pyquaternion.

Run: ``python scripts/bench_quaternion.py [--n N] [--repeat R]``. Prints markdown tables of medians.

* Operators on N = 1,000,000 random quaternions (float64) against the matching ``posekit.quat`` function (or numpy
  expression, for ``+``, ``-``, scaling and ``==``) on the same arrays; target: at most 1.3x.
* The Hamilton product side by side with numpy-quaternion (``quaternion`` package, target: posekit faster on N) and
  pyquaternion (target: one product at most 2x pyquaternion's; its N row is a Python loop over 10,000, scaled).

The two sides of each ratio are timed alternately, run by run, and the ratio is the median of the per-run ratios,
so that a change of machine load during the run does not fall on one side only.
"""

from __future__ import annotations

import argparse
import sys
import time
import timeit
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import machine, median_time, table  # noqa: E402

import posekit  # noqa: E402
from posekit import Quaternion  # noqa: E402
from posekit import quat as Q  # noqa: E402


def paired(fa: Callable[[], Any], fb: Callable[[], Any], repeat: int) -> tuple[float, float, float]:
    """Median seconds of ``fa`` and ``fb`` timed alternately (which one goes first alternates too, as the second
    call can reuse memory the first just freed), and the median of the per-run ratios a / b."""
    fa(), fb()
    ta, tb = [], []
    for r in range(repeat):
        for f, times in ((fa, ta), (fb, tb)) if r % 2 == 0 else ((fb, tb), (fa, ta)):
            t0 = time.perf_counter()
            f()
            times.append(time.perf_counter() - t0)
    ratio = sorted(x / y for x, y in zip(ta, tb, strict=True))[len(ta) // 2]
    return float(np.median(ta)), float(np.median(tb)), ratio


def per_call(fn: Callable[[], Any], number: int = 2000, repeat: int = 7) -> float:
    """Median seconds per call of a fast ``fn``, over ``repeat`` batches of ``number`` calls."""
    fn()
    return float(np.median(timeit.repeat(fn, number=number, repeat=repeat))) / number


def main(argv: list[str] | None = None) -> str:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=15)
    args = ap.parse_args(argv)
    n, rep = args.n, args.repeat

    import pyquaternion
    import quaternion as npq  # numpy-quaternion

    rng = np.random.default_rng(0)
    p, q = Quaternion(Q.random(n, rng)), Quaternion(Q.random(n, rng))
    a, b = np.asarray(p), np.asarray(q)  # the functions read the very same memory (where it lies changes timings)
    v = rng.normal(size=(n, 3))

    ops: list[tuple[str, str, Callable[[], Any], Callable[[], Any]]] = [
        ("p * q", "quat.multiply(a, b)", lambda: p * q, lambda: Q.multiply(a, b)),
        ("p + q", "a + b", lambda: p + q, lambda: a + b),
        ("p - q", "a - b", lambda: p - q, lambda: a - b),
        ("-p", "-a", lambda: -p, lambda: -a),
        ("2.0 * p", "2.0 * a", lambda: 2.0 * p, lambda: 2.0 * a),
        ("p / 2.0", "a / 2.0", lambda: p / 2.0, lambda: a / 2.0),
        ("p == q", "np.all(a == b, axis=-1)", lambda: p == q, lambda: np.all(a == b, axis=-1)),
        ("p.conj()", "quat.conjugate(a)", lambda: p.conj(), lambda: Q.conjugate(a)),
        ("abs(p)", "quat.norm(a)", lambda: abs(p), lambda: Q.norm(a)),
        ("p.normalized()", "quat.normalize(a)", lambda: p.normalized(), lambda: Q.normalize(a)),
        ("p.inverse()", "quat.inverse(a)", lambda: p.inverse(), lambda: Q.inverse(a)),
        ("p.dot(q)", "quat.dot(a, b)", lambda: p.dot(q), lambda: Q.dot(a, b)),
        ("p ** 0.5", "quat.power(a, 0.5)", lambda: p**0.5, lambda: Q.power(a, 0.5)),
        ("p.exp()", "quat.exp(a)", lambda: p.exp(), lambda: Q.exp(a)),
        ("p.log()", "quat.log(a)", lambda: p.log(), lambda: Q.log(a)),
        ("p.rotate(v)", "quat.rotate(a, v)", lambda: p.rotate(v), lambda: Q.rotate(a, v)),
        ("p.angle()", "quat.angle(a)", lambda: p.angle(), lambda: Q.angle(a)),
        ("p.angle_to(q)", "quat.angle_between(a, b)", lambda: p.angle_to(q), lambda: Q.angle_between(a, b)),
        ("p.to_matrix()", "quat.to_matrix(a)", lambda: p.to_matrix(), lambda: Q.to_matrix(a)),
        ("p.slerp(q, 0.3)", "posekit.slerp(a, b, 0.3)", lambda: p.slerp(q, 0.3), lambda: posekit.slerp(a, b, 0.3)),
    ]
    rows = []
    worst = 0.0
    for op, fname, mine, ref in ops:
        t_mine, t_ref, ratio = paired(mine, ref, rep)
        worst = max(worst, ratio)
        rows.append([f"`{op}`", f"`{fname}`", f"{t_mine * 1e3:.2f}", f"{t_ref * 1e3:.2f}", f"{ratio:.2f}",
                     "yes" if ratio <= 1.3 else "NO"])
    ops_table = table(["operator", "function", "Quaternion ms", "function ms", "ratio", "<= 1.3x"], rows)

    # ------------------------------------------------------------ the product beside the other libraries
    na, nb = npq.as_quat_array(a), npq.as_quat_array(b)
    t_q, t_npq, r_npq = paired(lambda: p * q, lambda: na * nb, rep)
    t_fn = median_time(lambda: Q.multiply(a, b), rep)
    m = 10_000
    pa = [pyquaternion.Quaternion(*x) for x in a[:m]]
    pb = [pyquaternion.Quaternion(*x) for x in b[:m]]
    t_pyq = median_time(lambda: [x * y for x, y in zip(pa, pb, strict=True)], repeat=3) * n / m

    s1, s2 = Quaternion(a[0]), Quaternion(b[0])
    f1, f2 = a[0].copy(), b[0].copy()
    n1, n2 = na[0], nb[0]
    y1, y2 = pa[0], pb[0]
    u_q = per_call(lambda: s1 * s2)
    u_fn = per_call(lambda: Q.multiply(f1, f2))
    u_npq = per_call(lambda: n1 * n2)
    u_pyq = per_call(lambda: y1 * y2)
    prod_table = table(
        ["Hamilton product", "Quaternion `p * q`", "`quat.multiply`", "numpy-quaternion", "pyquaternion",
         "Quaternion / numpy-quaternion", "Quaternion / pyquaternion"],
        [
            [f"{n:,} pairs, ms", f"{t_q * 1e3:.2f}", f"{t_fn * 1e3:.2f}", f"{t_npq * 1e3:.2f}",
             f"{t_pyq * 1e3:.0f} (loop over {m:,}, scaled)", f"{r_npq:.2f}", f"{t_q / t_pyq:.4f}"],
            ["one pair, µs", f"{u_q * 1e6:.2f}", f"{u_fn * 1e6:.2f}", f"{u_npq * 1e6:.2f}", f"{u_pyq * 1e6:.2f}",
             f"{u_q / u_npq:.1f}", f"{u_q / u_pyq:.2f}"],
        ],
    )
    text = (
        f"### posekit.Quaternion operators vs posekit.quat, {n:,} random quaternions (float64)\n\n"
        f"{machine()}; numpy-quaternion {metadata.version('numpy-quaternion')}, "
        f"pyquaternion {metadata.version('pyquaternion')}\n\n"
        + ops_table
        + f"\n\nratio: median over {rep} alternating runs of Quaternion time / function time; worst {worst:.2f}x. "
        "Both sides read the same memory (the functions get `np.asarray` of the "
        "Quaternions) and run the same posekit.quat code.\n\n"
        "### the Hamilton product beside numpy-quaternion and pyquaternion\n\n"
        + prod_table
        + "\n\ntargets: on the batch, Quaternion / numpy-quaternion < 1 (median of alternating runs); one pair, "
        "Quaternion / pyquaternion <= 2. pyquaternion has no batch type: its batch row is a Python loop.\n"
    )
    print(text)
    return text


if __name__ == "__main__":
    main()
