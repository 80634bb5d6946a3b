"""Benchmark posekit.average against pycolmap.average_quaternions and kornia's average_quaternions.

Run: ``python scripts/bench_average.py [--n N] [--groups G] [--size S] [--repeat R]``. Prints a markdown table of
median wall times and ratios, all measured in the same run:

* every method of ``average_rotations`` on N = 1,000,000 quaternions (one group; 30 % of them outliers 90° away
  for a second row set) and on G = 10,000 groups of S = 100 (one call, ``axis=1``);
* the floor: a plain memory pass over the same input (``np.sum``);
* references: ``pycolmap.average_quaternions`` (COLMAP's Markley eigenvector method; its list of ``Rotation3d``
  is built outside the timing) and ``kornia.geometry.quaternion.average_quaternions`` (the top eigenvector of
  ``Σ wᵢ qᵢqᵢᵀ``; torch CPU, one thread, float64). Neither is batched, so for the groups they run a Python loop
  over 1,000 groups, scaled to G;
* ``rotation_graph`` on 200 nodes / 1,000 edges with 2° noise and 10 % outlier edges (with its accuracy).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _bench import machine, median_time, table  # noqa: E402

from posekit import quat as Q  # noqa: E402
from posekit.average import METHODS, average_rotations  # noqa: E402
from posekit.graph import rotation_graph  # noqa: E402
from posekit.synth import random_view_graph  # noqa: E402

DEG = np.pi / 180


def _ms(t: float) -> str:
    return f"{t * 1e3:.2f}"


def _x(a: float, b: float) -> str:
    return f"{a / b:.2f}x"


def _data(rng: np.random.Generator, n: int, outliers: float) -> np.ndarray:
    c = Q.random((), rng)
    q = Q.multiply(c, Q.from_rotvec(rng.normal(scale=0.1, size=(n, 3))))
    k = int(outliers * n)
    if k:
        q[:k] = Q.multiply(c, Q.from_axis_angle(rng.normal(size=(k, 3)), np.full(k, np.pi / 2)))
    return q * rng.choice([-1.0, 1.0], size=(n, 1))


def main(argv: list[str] | None = None) -> str:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--groups", type=int, default=10_000)
    ap.add_argument("--size", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=15)
    args = ap.parse_args(argv)
    n, G, S, rep = args.n, args.groups, args.size, args.repeat

    import kornia.geometry.quaternion as KQ
    import pycolmap
    import torch

    torch.set_num_threads(1)
    rng = np.random.default_rng(0)

    def k_avg(x: np.ndarray) -> Any:
        return KQ.average_quaternions(KQ.Quaternion(torch.from_numpy(x)))

    def colmap_list(x: np.ndarray) -> list:
        return [pycolmap.Rotation3d(r) for r in Q.to_xyzw(x)]

    rows: list[list[Any]] = []
    headers = ["case", "method", "ms", "vs memory pass", "vs markley", "vs pycolmap", "vs kornia"]
    for label, frac in ((f"1 group of {n}", 0.0), (f"1 group of {n}, 30% outliers at 90°", 0.3)):
        q = _data(rng, n, frac)
        floor = median_time(lambda q=q: np.sum(q), rep)
        rots = colmap_list(q)
        ones = [1.0] * n
        t_col = median_time(lambda r=rots, o=ones: pycolmap.average_quaternions(r, o), max(1, rep // 2))
        t_kor = median_time(lambda q=q: k_avg(q), rep)
        times = {m: median_time(lambda q=q, m=m: average_rotations(q, method=m), rep) for m in METHODS}
        rows.append([label, "memory pass (np.sum)", _ms(floor), "1.00x", "", "", ""])
        rows.append([label, "pycolmap.average_quaternions", _ms(t_col), _x(t_col, floor), "", "1.00x", ""])
        rows.append([label, "kornia average_quaternions", _ms(t_kor), _x(t_kor, floor), "", "", "1.00x"])
        for m in METHODS:
            t = times[m]
            rows.append([label, m, _ms(t), _x(t, floor), _x(t, times["markley"]), _x(t, t_col), _x(t, t_kor)])

    # many small groups: one batched call; references loop over a subset, scaled
    qg = _data(rng, G * S, 0.0).reshape(G, S, 4)
    label = f"{G} groups of {S}"
    floor = median_time(lambda: np.sum(qg), rep)
    sub = min(G, 1000)
    lists = [colmap_list(qg[g]) for g in range(sub)]
    ones = [1.0] * S
    t_col = median_time(lambda: [pycolmap.average_quaternions(r, ones) for r in lists], 1) * G / sub
    t_kor = median_time(lambda: [k_avg(qg[g]) for g in range(sub)], 1) * G / sub
    times = {m: median_time(lambda m=m: average_rotations(qg, method=m, axis=1), rep) for m in METHODS}
    rows.append([label, "memory pass (np.sum)", _ms(floor), "1.00x", "", "", ""])
    rows.append(
        [label, f"pycolmap.average_quaternions (loop, {sub} scaled)", _ms(t_col), _x(t_col, floor), "", "1.00x", ""]
    )
    rows.append(
        [label, f"kornia average_quaternions (loop, {sub} scaled)", _ms(t_kor), _x(t_kor, floor), "", "", "1.00x"]
    )
    for m in METHODS:
        t = times[m]
        rows.append([label, m, _ms(t), _x(t, floor), _x(t, times["markley"]), _x(t, t_col), _x(t, t_kor)])

    # view graph
    g = random_view_graph(200, 1000, noise_deg=2.0, outlier_fraction=0.1, rng=rng)
    e, rel = g.edges, g.relative_quats
    t_graph = median_time(lambda: rotation_graph(e, rel), rep)
    res = rotation_graph(e, rel)
    err = g.errors(res.cam_from_ref) / DEG
    err_c = g.errors(res.chordal_init) / DEG
    graph = table(
        ["case", "ms", "IRLS iterations", "converged", "median error (deg)", "chordal-only median error (deg)"],
        [
            [
                "rotation_graph 200 nodes / 1000 edges, 2° noise, 10% outlier edges",
                _ms(t_graph),
                res.iterations,
                res.converged,
                f"{np.median(err):.3f}",
                f"{np.median(err_c):.3f}",
            ]
        ],
    )
    text = f"Machine: {machine()}; torch {torch.__version__} (1 thread), pycolmap {pycolmap.__version__}\n\n"
    text += table(headers, rows) + "\n\n" + graph
    print(text)
    return text


if __name__ == "__main__":
    main()
