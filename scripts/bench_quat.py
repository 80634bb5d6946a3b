"""Benchmark the quaternion core on 1,000,000 random quaternions against its memory floor, kornia and pycolmap.

Run: ``python scripts/bench_quat.py [--n N] [--repeat R]``. Prints a markdown table of medians; the floor of an
op is a plain numpy pass that reads the same inputs and writes an output of the same size. kornia runs on torch
CPU with one thread; pycolmap is a one-by-one Python loop over a 10,000-element subset, scaled to N.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import machine, median_time, table  # noqa: E402

from posekit import quat as Q  # noqa: E402


def main(argv: list[str] | None = None) -> str:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args(argv)
    n, rep = args.n, args.repeat

    import kornia.geometry.conversions as KC
    import kornia.geometry.quaternion as KQ
    import pycolmap
    import torch

    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    a, b = Q.random(n, rng), Q.random(n, rng)
    v = rng.normal(size=(n, 3))
    R = Q.to_matrix(a)
    out4, out3, out1, out9 = np.empty((n, 4)), np.empty((n, 3)), np.empty(n), np.empty((n, 3, 3))

    ta, tb, tv, tR = (torch.from_numpy(x.copy()) for x in (a, b, v, R))
    ka, kb = KQ.Quaternion(ta), KQ.Quaternion(tb)

    def k_rotate():  # kornia has no direct quaternion-rotate-vector: q * [0, v] * q^-1 via its Quaternion class
        vq = KQ.Quaternion(torch.cat([torch.zeros(n, 1, dtype=tv.dtype), tv], 1))
        return (ka * vq * ka.conj()).vec

    def k_angle_between():
        d = (ka.conj() * kb).data
        return 2 * torch.atan2(d[:, 1:].norm(dim=1), d[:, 0].abs())

    ops = {
        # name: (posekit, floor, kornia)
        "multiply": (
            lambda: Q.multiply(a, b),
            lambda: np.add(a, b, out=out4),
            lambda: ka * kb,
        ),
        "to_matrix": (
            lambda: Q.to_matrix(a),
            lambda: np.multiply(np.broadcast_to(a[:, :3, None], (n, 3, 3)), 1.0, out=out9),
            lambda: KC.quaternion_to_rotation_matrix(ta),
        ),
        "from_matrix": (
            lambda: Q.from_matrix(R),
            lambda: _floor_9_to_4(R, out4),
            lambda: KC.rotation_matrix_to_quaternion(tR, eps=0.0),
        ),
        "rotate": (
            lambda: Q.rotate(a, v),
            lambda: np.add(a[:, :3], v, out=out3),
            k_rotate,
        ),
        "angle_between": (
            lambda: Q.angle_between(a, b),
            lambda: _floor_8_to_1(a, b, out1),
            k_angle_between,
        ),
    }

    def colmap_loop(op: str) -> float:
        m = 10_000
        ra = [pycolmap.Rotation3d(x) for x in Q.to_xyzw(a[:m])]
        rb = [pycolmap.Rotation3d(x) for x in Q.to_xyzw(b[:m])]
        if op == "multiply":
            f = lambda: [x * y for x, y in zip(ra, rb)]
        elif op == "to_matrix":
            f = lambda: [x.matrix() for x in ra]
        elif op == "from_matrix":
            f = lambda: [pycolmap.Rotation3d(r) for r in R[:m]]
        elif op == "rotate":
            f = lambda: [x * p for x, p in zip(ra, v[:m])]
        else:
            f = lambda: [x.angle_to(y) for x, y in zip(ra, rb)]
        return median_time(f, repeat=3) * n / m

    rows = []
    for name, (mine, floor, kor) in ops.items():
        t_mine = median_time(mine, rep)
        t_floor = median_time(floor, rep)
        t_k = median_time(kor, max(3, rep // 2))
        t_c = colmap_loop(name)
        rows.append(
            [
                name,
                f"{t_mine * 1e3:.1f}",
                f"{t_floor * 1e3:.1f}",
                f"{t_mine / t_floor:.2f}",
                f"{t_k * 1e3:.1f}",
                f"{t_k / t_mine:.1f}",
                f"{t_c * 1e3:.0f}",
                f"{t_c / t_mine:.0f}",
            ]
        )
    text = (
        f"### quaternion core, {n:,} random quaternions (float64)\n\n"
        f"{machine()}; torch {torch.__version__} ({torch.get_num_threads()} thread), "
        f"pycolmap {pycolmap.__version__}\n\n"
        + table(
            [
                "op",
                "posekit ms",
                "floor ms",
                "posekit / floor",
                "kornia ms",
                "kornia / posekit",
                "pycolmap loop ms",
                "pycolmap / posekit",
            ],
            rows,
        )
        + "\n\nfloor: a plain numpy pass reading the op's inputs and writing its output size; medians of "
        f"{rep} runs; pycolmap timed on 10,000 and scaled.\n"
    )
    print(text)
    return text


def _floor_9_to_4(R: np.ndarray, out4: np.ndarray) -> np.ndarray:
    """Read 9 doubles, write 4, per element."""
    flat = R.reshape(-1, 9)
    np.add(flat[:, 0:4], flat[:, 4:8], out=out4)
    out4[:, 0] += flat[:, 8]
    return out4


def _floor_8_to_1(a: np.ndarray, b: np.ndarray, out1: np.ndarray) -> np.ndarray:
    """Read 8 doubles, write 1, per element."""
    np.einsum("ij,ij->i", a, b, out=out1)
    return out1


if __name__ == "__main__":
    main()
