"""Benchmark of posekit.interp (issue 3): two-key slerp and the key-frame curves.

* slerp / nlerp on 1,000,000 random pairs with a per-pair ``t``, against kornia's ``Quaternion.slerp`` (torch CPU,
  one thread, float64) and against a plain memory pass over the same data (a numba loop reading ``q0, q1, t`` and
  writing ``q0 + t (q1 - q0)``);
* ``Slerp``, ``Squad`` and ``RotationSpline`` built on 100,000 keys (random-walk rotations at jittered times) and
  evaluated at 1,000,000 query times (sorted, as a resampling produces them; unsorted ones too, for reference).

Every figure is the median of several runs, all in one process on one core. Prints a markdown table; ``main()``
returns it. Run: ``python scripts/bench_interp.py``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import median_time  # noqa: E402

import posekit._interp_kernels as IK  # noqa: E402
import posekit.quat as Q  # noqa: E402
from posekit.interp import RotationSpline, Slerp, Squad, nlerp, slerp  # noqa: E402

N_PAIRS = 1_000_000
N_KEYS = 100_000
N_QUERIES = 1_000_000


def _median_time(fn: Callable[[], object], repeat: int) -> float:
    return median_time(fn, repeat=repeat, warmup=0)


def _keys(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    times = np.cumsum(1.0 + 0.3 * rng.uniform(-1, 1, n)) / 30.0
    steps = Q.from_rotvec(rng.normal(scale=0.05, size=(n, 3)))
    # cumulative product of small steps, done in log-depth with numpy (no Python loop over keys)
    q = steps.copy()
    shift = 1
    while shift < n:
        q[shift:] = Q.multiply(q[:-shift], q[shift:])
        shift *= 2
    return times, Q.normalize(q)


def main(repeat: int = 5) -> str:
    import torch
    from kornia.geometry.quaternion import Quaternion

    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    rows: list[tuple[str, str, str, str]] = []

    # ---------------------------------------------------------------- two keys
    q0, q1, t = Q.random(N_PAIRS, rng), Q.random(N_PAIRS, rng), rng.random(N_PAIRS)
    out = np.empty_like(q0)
    slerp(q0[:8], q1[:8], t[:8])
    nlerp(q0[:8], q1[:8], t[:8])
    IK.lerp_pass(q0[:8], q1[:8], t[:8], out[:8])
    k0, k1, kt = Quaternion(torch.from_numpy(q0)), Quaternion(torch.from_numpy(q1)), torch.from_numpy(t)
    k0.slerp(k1, kt)
    t_slerp = _median_time(lambda: slerp(q0, q1, t), repeat)
    t_nlerp = _median_time(lambda: nlerp(q0, q1, t), repeat)
    t_pass = _median_time(lambda: IK.lerp_pass(q0, q1, t, out), repeat)
    t_kornia = _median_time(lambda: k0.slerp(k1, kt), max(3, repeat // 2))
    err = float(np.abs(slerp(q0, q1, t) - k0.slerp(k1, kt).data.numpy()).max())
    rows.append(("memory pass (read q0, q1, t; write 4 floats)", f"{t_pass * 1e3:.1f} ms", "1.0x of pass", "-"))
    rows.append(
        ("kornia Quaternion.slerp (1 thread, float64)", f"{t_kornia * 1e3:.1f} ms", f"{t_kornia / t_pass:.1f}x of pass",
         "reference"),
    )
    rows.append(
        ("posekit slerp, 1M pairs", f"{t_slerp * 1e3:.1f} ms",
         f"{t_kornia / t_slerp:.1f}x faster than kornia; {t_slerp / t_pass:.1f}x of pass",
         f"≥10x kornia: {'yes' if t_kornia / t_slerp >= 10 else 'NO'}; ≤15x pass: "
         f"{'yes' if t_slerp / t_pass <= 15 else 'NO'}; max |diff| vs kornia {err:.1e}"),
    )
    rows.append(("posekit nlerp, 1M pairs", f"{t_nlerp * 1e3:.1f} ms", f"{t_kornia / t_nlerp:.1f}x faster than kornia",
                 "-"))

    # ---------------------------------------------------------------- curves
    times, keys = _keys(rng, N_KEYS)
    sorted_q = np.linspace(times[0], times[-1], N_QUERIES)
    shuffled_q = rng.permutation(sorted_q)
    for cls in (Slerp, Squad, RotationSpline):
        small = cls(times[:16], keys[:16])
        for d in (0, 1, 2):
            small(times[:16], derivative=d)
        t_build = _median_time(lambda cls=cls: cls(times, keys), max(3, repeat // 2))
        curve = cls(times, keys)
        t_eval = _median_time(lambda curve=curve: curve(sorted_q), repeat)
        t_eval1 = _median_time(lambda curve=curve: curve(sorted_q, derivative=1), max(3, repeat // 2))
        t_rand = _median_time(lambda curve=curve: curve(shuffled_q), max(3, repeat // 2))
        rate = N_QUERIES / t_eval
        rows.append(
            (f"{cls.__name__}: build from 100k keys", f"{t_build * 1e3:.1f} ms", "-",
             f"< 1 s: {'yes' if t_build < 1 else 'NO'}"),
        )
        rows.append(
            (f"{cls.__name__}: 1M sorted queries", f"{t_eval * 1e3:.1f} ms", f"{rate / 1e6:.1f} M samples/s",
             f"≥ 5 M/s: {'yes' if rate >= 5e6 else 'NO'}"),
        )
        rows.append(
            (f"{cls.__name__}: 1M sorted queries, derivative=1", f"{t_eval1 * 1e3:.1f} ms",
             f"{N_QUERIES / t_eval1 / 1e6:.1f} M samples/s", "-"),
        )
        rows.append(
            (f"{cls.__name__}: 1M unsorted queries", f"{t_rand * 1e3:.1f} ms",
             f"{N_QUERIES / t_rand / 1e6:.1f} M samples/s", "bucket grid + short binary search"),
        )

    lines = ["| case | median time | rate / ratio | target |", "| --- | --- | --- | --- |"]
    lines += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows]
    table = "\n".join(lines)
    print(table)
    return table


if __name__ == "__main__":
    main()
