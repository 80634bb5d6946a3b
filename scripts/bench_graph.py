"""Benchmark posekit's ``rotation_graph`` against COLMAP's rotation averager (``pycolmap.run_rotation_averaging``).

Run: ``python scripts/bench_graph.py [--only NAME[,NAME]] [--solvers posekit,colmap] [--quick] [--markdown]
[--json FILE]``. Both solvers run in the same process on the same graphs, alternating, with their defaults
(posekit: ``rotation_graph(edges, rel_wxyz)``; COLMAP: ``RotationEstimatorOptions()`` with a fixed
``random_seed``, uniform edge weights). Times are medians of ``--repeat`` runs on the small shapes and one run on
the large ones; COLMAP's time is that of ``run_rotation_averaging`` alone (building its reconstruction and pose
graph is not timed), posekit's that of the whole call. COLMAP runs multi-threaded (OpenMP) by default; on a loaded
machine its threads contend badly (on a shared 2-core box: 12-15 s with the default threads against 3-4 s with
``OMP_NUM_THREADS=1`` on the same graph), so ``--omp-threads 1`` is offered for a steadier one-core comparison.

Shapes (synthetic ones from ``scripts/_graph_gen.py``, which shares no code with posekit; noise is a random-axis
rotation with angle ``~ N(0, 2°)``):

* ``madrid``: the real 1DSfM Madrid Metropolis epipolar graph (``tests/data/1dsfm_madrid/``, largest component:
  394 nodes). No ground truth: reported are the median angle between posekit's and COLMAP's solutions (after the
  best global rotation) and, per solver, the share of edges whose residual ``|log(R_j R_iᵀ Q_eᵀ)|`` is ≤ 5°;
* ``r2000``, ``r2000_o30``, ``r2000_o50``: random 2,000 nodes / 20,000 edges with 0 / 30 / 50 % uniformly random
  outlier edges; ``r2000_flip20``: upright cameras, 20 % of the edges flipped 180° about the vertical;
* ``path10k``: 10,000 cameras on a smooth path, edges to the next 5 plus 1,000 loop closures, 10 % outliers;
* ``r5433``: random 5,433 / 680,000 with 10 % outliers;
* ``r20000``: random 20,000 / 1,000,000 with 10 % outliers, posekit only, in a child process that also reports
  the solver's added peak memory (peak RSS during the call minus the RSS after imports and loading the graph).

Errors are per-node angles after the best global rotation (``gauge_errors_deg``: chordal alignment, redone on the
better half of the nodes), reported as the median over nodes; nodes a solver did not place count as unsolved and are
left out of its median.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import _graph_gen as GG  # noqa: E402
from _bench import machine, table  # noqa: E402

MADRID_DIR = ROOT / "tests" / "data" / "1dsfm_madrid"
FIT_DEG = 5.0  # an edge "fits" a solution when its residual is at most this
BAD_DEG = 5.0  # a node is "off" when its error exceeds this


# ------------------------------------------------------------------------------------------------ data
@dataclass
class Case:
    name: str
    label: str
    n: int
    edges: np.ndarray  # (E, 2) int64
    rel_mats: np.ndarray  # (E, 3, 3) cam_j_from_cam_i
    rel_wxyz: np.ndarray  # (E, 4)
    truth: np.ndarray | None  # (N, 3, 3) cam_from_world, or None (real data)
    big: bool  # one timed run instead of a median
    colmap: bool  # whether COLMAP runs on it


def read_1dsfm(folder: Path = MADRID_DIR) -> tuple[int, np.ndarray, np.ndarray]:
    """A 1DSfM ``EGs.txt`` + ``cc.txt`` pair as ``(N, edges (E, 2), rel_mats (E, 3, 3) cam_j_from_cam_i)``.

    ``EGs.txt`` lines are ``i j R11 .. R33 t1 t2 t3`` with ``R = R_i R_jᵀ`` (1DSfM's convention), so
    ``cam_j_from_cam_i = Rᵀ``. Only edges with both ends in ``cc.txt`` are kept, and nodes are renumbered
    ``0 .. N − 1`` in ``cc.txt`` order; a repeated pair keeps its first line.
    """
    cc = np.loadtxt(folder / "cc.txt", dtype=np.int64, ndmin=1)
    raw = np.loadtxt(folder / "EGs.txt", dtype=np.float64, ndmin=2)
    ij = raw[:, :2].astype(np.int64)
    index = {int(v): k for k, v in enumerate(cc)}
    keep = np.array([int(a) in index and int(b) in index for a, b in ij], dtype=bool)
    ij, R = ij[keep], raw[keep, 2:11].reshape(-1, 3, 3)
    edges = np.array([[index[int(a)], index[int(b)]] for a, b in ij], dtype=np.int64).reshape(-1, 2)
    key = np.minimum(edges[:, 0], edges[:, 1]) * cc.size + np.maximum(edges[:, 0], edges[:, 1])
    _, first = np.unique(key, return_index=True)
    first = np.sort(first)
    return int(cc.size), edges[first], np.ascontiguousarray(np.swapaxes(R[first], 1, 2))


def _synthetic(name: str, label: str, g: GG.ViewGraph, big: bool = False, colmap: bool = True) -> Case:
    return Case(name, label, g.n_nodes, g.edges, g.rel_mats, g.rel_wxyz, g.truth_mats, big, colmap)


def _madrid() -> Case:
    n, e, R = read_1dsfm()
    return Case(
        "madrid", "1DSfM Madrid Metropolis (real, largest component)", n, e, R, GG.to_wxyz(R), None, False, True
    )


SHAPES: dict[str, Callable[[], Case]] = {
    "madrid": _madrid,
    "r2000": lambda: _synthetic("r2000", "random 2000 / 20000, 2°", GG.random_graph(2000, 20000, 2.0, rng=1)),
    "r2000_o30": lambda: _synthetic(
        "r2000_o30", "random 2000 / 20000, 2°, 30% outliers", GG.random_graph(2000, 20000, 2.0, 0.3, rng=2)
    ),
    "r2000_o50": lambda: _synthetic(
        "r2000_o50", "random 2000 / 20000, 2°, 50% outliers", GG.random_graph(2000, 20000, 2.0, 0.5, rng=3)
    ),
    "r2000_flip20": lambda: _synthetic(
        "r2000_flip20",
        "random 2000 / 20000 upright, 2°, 20% vertical flips",
        GG.random_graph(2000, 20000, 2.0, flip_frac=0.2, rng=4),
    ),
    "path10k": lambda: _synthetic(
        "path10k",
        "path 10000 cams, next 5 + 1000 loops, 2°, 10% outliers",
        GG.path_graph(10000, 5, 1000, 2.0, 0.1, rng=5),
        big=True,
    ),
    "r5433": lambda: _synthetic(
        "r5433", "random 5433 / 680000, 2°, 10% outliers", GG.random_graph(5433, 680000, 2.0, 0.1, rng=6), big=True
    ),
    "r20000": lambda: _synthetic(
        "r20000",
        "random 20000 / 1000000, 2°, 10% outliers",
        GG.random_graph(20000, 1000000, 2.0, 0.1, rng=7),
        big=True,
        colmap=False,
    ),
}
CHILD_SHAPES = {"r20000"}  # posekit runs in a child process (peak memory)


# ------------------------------------------------------------------------------------------------ solvers
def _posekit_mats(res: Any, n: int) -> np.ndarray:
    """``cam_from_ref`` of a ``rotation_graph`` result as ``(N, 3, 3)``, NaN rows where ``.solved`` is False."""
    q = np.asarray(res.cam_from_ref, dtype=np.float64)
    solved = np.asarray(getattr(res, "solved", np.ones(n, dtype=bool)), dtype=bool)
    solved = solved & np.isfinite(q).all(axis=1)
    out = np.full((n, 3, 3), np.nan)
    out[solved] = GG.to_mats(q[solved])
    return out


def run_posekit(case: Case) -> tuple[np.ndarray, float, dict[str, Any]]:
    from posekit.graph import rotation_graph

    t0 = time.perf_counter()
    res = rotation_graph(case.edges, case.rel_wxyz)
    dt = time.perf_counter() - t0
    extra: dict[str, Any] = {}
    mask = getattr(res, "inlier_mask", None)
    if mask is not None:
        extra["inlier_edges"] = float(np.mean(mask))
    for k in ("iterations", "converged"):
        if hasattr(res, k):
            v = getattr(res, k)
            extra[k] = v.item() if isinstance(v, np.generic) else v
    return _posekit_mats(res, case.n), dt, extra


def run_colmap(case: Case) -> tuple[np.ndarray, float, dict[str, Any]]:
    from _colmap_ra import colmap_rotation_averaging

    mats, dt = colmap_rotation_averaging(case.n, case.edges, case.rel_mats)
    return mats, dt, {}


def _kib(field: str) -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    return -1


def _child_main(inp: str, outp: str) -> None:
    """In a child process: load a graph, solve it with posekit, report times and memory as one JSON line."""
    from posekit.graph import rotation_graph

    d = np.load(inp)
    edges, rel = d["edges"], d["rel_wxyz"]
    n = int(d["n"])
    base = _kib("VmRSS")
    reset = False
    try:  # reset the peak-RSS mark (Linux >= 4.0) so that VmHWM is the solver's own peak
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        reset = True
    except OSError:
        pass
    t0 = time.perf_counter()
    res = rotation_graph(edges, rel)
    dt = time.perf_counter() - t0
    hwm = _kib("VmHWM")
    q = np.asarray(res.cam_from_ref, dtype=np.float64)
    solved = np.asarray(getattr(res, "solved", np.ones(n, dtype=bool)), dtype=bool)
    mask = getattr(res, "inlier_mask", None)
    np.savez(outp, cam_from_ref=q, solved=solved)
    info = {"seconds": dt, "base_kib": base, "hwm_kib": hwm, "hwm_reset": reset}
    if mask is not None:
        info["inlier_edges"] = float(np.mean(mask))
    print(json.dumps(info), flush=True)


def run_posekit_child(case: Case) -> tuple[np.ndarray, float, dict[str, Any]]:
    """posekit in a child process; its added peak memory from the child's peak RSS less its RSS before the call."""
    with tempfile.TemporaryDirectory() as tmp:
        inp, outp = os.path.join(tmp, "in.npz"), os.path.join(tmp, "out.npz")
        np.savez(inp, edges=case.edges, rel_wxyz=case.rel_wxyz, n=case.n)
        before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
        proc = subprocess.run(
            [sys.executable, str(Path(__file__).resolve()), "--child", inp, outp],
            check=True,
            capture_output=True,
            text=True,
        )
        maxrss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss  # KiB on Linux, largest child so far
        info = json.loads(proc.stdout.strip().splitlines()[-1])
        d = np.load(outp)
        q, solved = d["cam_from_ref"], d["solved"]
    mats = np.full((case.n, 3, 3), np.nan)
    ok = solved & np.isfinite(q).all(axis=1)
    mats[ok] = GG.to_mats(q[ok])
    hwm_added = info["hwm_kib"] - info["base_kib"]
    maxrss_added = maxrss - info["base_kib"] if maxrss > before else None
    extra = {
        "peak_added_mib": (hwm_added if info["hwm_reset"] else maxrss_added or hwm_added) / 1024,
        "peak_method": "VmHWM reset before the call" if info["hwm_reset"] else "ru_maxrss(RUSAGE_CHILDREN)",
        "child_maxrss_mib": maxrss / 1024,
        "child_base_rss_mib": info["base_kib"] / 1024,
    }
    if "inlier_edges" in info:
        extra["inlier_edges"] = info["inlier_edges"]
    return mats, float(info["seconds"]), extra


def _warm_up(solvers: list[str]) -> None:
    """Untimed small runs of each solver (imports, numba's compilation or cache loading, COLMAP's first-call setup):
    a random graph and a short path with loop closures, so that every kernel a timed shape uses (the conjugate
    gradients, the sparse factor and its dense tail) has run once."""
    for name, g in (("warm", GG.random_graph(30, 120, 1.0, rng=0)), ("warm_path", GG.path_graph(600, 5, 60, rng=0))):
        case = _synthetic(name, name, g)
        if "posekit" in solvers:
            run_posekit(case)
        if "colmap" in solvers:
            run_colmap(case)


# ------------------------------------------------------------------------------------------------ metrics
def _node_stats(mats: np.ndarray, truth: np.ndarray) -> dict[str, Any]:
    err = GG.gauge_errors_deg(mats, truth)
    ok = np.isfinite(err)
    if not ok.any():
        return {"median_err_deg": float("nan"), "p90_err_deg": float("nan"), "off_nodes": 0, "unsolved": int(err.size)}
    return {
        "median_err_deg": float(np.median(err[ok])),
        "p90_err_deg": float(np.percentile(err[ok], 90)),
        "off_nodes": int(np.sum(err[ok] > BAD_DEG)),
        "unsolved": int(np.sum(~ok)),
    }


def _edge_fit(mats: np.ndarray, case: Case) -> float:
    r = GG.edge_residuals_deg(mats, case.edges, case.rel_mats)
    return float(np.mean(np.nan_to_num(r, nan=np.inf) <= FIT_DEG))


def bench_case(case: Case, solvers: list[str], repeat: int, log: Callable[[str], None]) -> dict[str, Any]:
    use = [s for s in solvers if s != "colmap" or case.colmap]
    runners: dict[str, Callable[[Case], tuple[np.ndarray, float, dict[str, Any]]]] = {
        "posekit": run_posekit_child if case.name in CHILD_SHAPES else run_posekit,
        "colmap": run_colmap,
    }
    reps = 1 if case.big else repeat
    times: dict[str, list[float]] = {s: [] for s in use}
    last: dict[str, tuple[np.ndarray, dict[str, Any]]] = {}
    for _ in range(reps):  # alternate, so that a change in machine load hits both
        for s in use:
            mats, dt, extra = runners[s](case)
            times[s].append(dt)
            last[s] = (mats, extra)
            log(f"  {case.name} {s}: {dt:.3f} s")
    out: dict[str, Any] = {"label": case.label, "nodes": case.n, "edges": int(case.edges.shape[0]), "repeats": reps}
    for s in use:
        mats, extra = last[s]
        r: dict[str, Any] = {"seconds": float(np.median(times[s])), "all_seconds": times[s], **extra}
        if case.truth is not None:
            r.update(_node_stats(mats, case.truth))
        else:
            r["unsolved"] = int(np.sum(~np.isfinite(mats).all(axis=(1, 2))))
        r["edges_fit_5deg"] = _edge_fit(mats, case)
        out[s] = r
    if "posekit" in out and "colmap" in out:
        out["time_ratio_posekit_over_colmap"] = out["posekit"]["seconds"] / out["colmap"]["seconds"]
        if case.truth is None:
            agree = GG.gauge_errors_deg(last["posekit"][0], last["colmap"][0])
            out["posekit_vs_colmap_median_deg"] = float(np.nanmedian(agree))
    return out


# ------------------------------------------------------------------------------------------------ report
def _f(x: Any, fmt: str) -> str:
    return "—" if x is None or (isinstance(x, float) and not np.isfinite(x)) else format(x, fmt)


def markdown(results: dict[str, dict[str, Any]]) -> str:
    headers = [
        "graph",
        "nodes / edges",
        "posekit s",
        "COLMAP s",
        "posekit / COLMAP",
        "posekit median err °",
        "COLMAP median err °",
        "notes",
    ]
    rows = []
    for r in results.values():
        p, c = r.get("posekit", {}), r.get("colmap", {})
        notes = []
        if "posekit_vs_colmap_median_deg" in r:
            notes.append(f"posekit vs COLMAP median {r['posekit_vs_colmap_median_deg']:.2f}°")
        for nm, d in (("posekit", p), ("COLMAP", c)):
            if not d:
                continue
            bits = [f"{100 * d['edges_fit_5deg']:.0f}% edges ≤ 5°"]
            if d.get("off_nodes"):
                bits.append(f"{d['off_nodes']} nodes > {BAD_DEG:g}°")
            if d.get("unsolved"):
                bits.append(f"{d['unsolved']} unsolved")
            if "peak_added_mib" in d:
                bits.append(f"peak +{d['peak_added_mib']:.0f} MiB")
            notes.append(f"{nm}: " + ", ".join(bits))
        ratio = r.get("time_ratio_posekit_over_colmap")
        rows.append(
            [
                r["label"],
                f"{r['nodes']} / {r['edges']}",
                _f(p.get("seconds"), ".3f"),
                _f(c.get("seconds"), ".3f"),
                "—" if ratio is None else f"{ratio:.2f}x",
                _f(p.get("median_err_deg"), ".3f"),
                _f(c.get("median_err_deg"), ".3f"),
                "; ".join(notes),
            ]
        )
    return table(headers, rows)


def plain(results: dict[str, dict[str, Any]]) -> str:
    """One line per shape and solver."""
    lines = []
    for name, r in results.items():
        lines.append(f"{name}: {r['label']} ({r['nodes']} nodes, {r['edges']} edges, {r['repeats']} run(s))")
        for s in ("posekit", "colmap"):
            if s not in r:
                continue
            d = r[s]
            bits = [f"{d['seconds']:.3f} s"]
            if "median_err_deg" in d:
                bits.append(f"median err {d['median_err_deg']:.3f}°, p90 {d['p90_err_deg']:.3f}°")
                bits.append(f"{d['off_nodes']} nodes > {BAD_DEG:g}°")
            bits.append(f"{d['unsolved']} unsolved")
            bits.append(f"{100 * d['edges_fit_5deg']:.1f}% edges ≤ {FIT_DEG:g}°")
            if "peak_added_mib" in d:
                bits.append(f"peak +{d['peak_added_mib']:.0f} MiB ({d['peak_method']})")
            lines.append(f"  {s:8s} " + ", ".join(bits))
        if "time_ratio_posekit_over_colmap" in r:
            lines.append(f"  posekit / COLMAP time: {r['time_ratio_posekit_over_colmap']:.2f}x")
        if "posekit_vs_colmap_median_deg" in r:
            lines.append(f"  posekit vs COLMAP: median {r['posekit_vs_colmap_median_deg']:.3f}° apart")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> str:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", default="", help=f"comma-separated shapes among: {', '.join(SHAPES)}")
    ap.add_argument("--solvers", default="posekit,colmap", help="comma-separated: posekit, colmap")
    ap.add_argument("--repeat", type=int, default=5, help="runs per small shape (median); large shapes run once")
    ap.add_argument("--quick", action="store_true", help="one run per shape")
    ap.add_argument("--markdown", action="store_true", help="print the markdown table for BENCHMARKS.md")
    ap.add_argument("--json", default=None, metavar="FILE", help="write the figures as JSON ('-' for stdout)")
    ap.add_argument(
        "--omp-threads",
        type=int,
        default=None,
        help="set OMP_NUM_THREADS before pycolmap loads (COLMAP's OpenMP threads; default: the environment's)",
    )
    ap.add_argument("--child", nargs=2, metavar=("IN", "OUT"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        _child_main(*args.child)
        return ""
    names = [s for s in args.only.split(",") if s] or list(SHAPES)
    bad = [s for s in names if s not in SHAPES]
    if bad:
        ap.error(f"unknown shape(s) {bad}; known: {', '.join(SHAPES)}")
    solvers = [s for s in args.solvers.split(",") if s]
    if any(s not in ("posekit", "colmap") for s in solvers):
        ap.error(f"--solvers: expected posekit and/or colmap, got {args.solvers!r}")
    repeat = 1 if args.quick else max(1, args.repeat)

    if args.omp_threads is not None:
        if "pycolmap" in sys.modules:
            print("warning: pycolmap is already loaded, --omp-threads has no effect", file=sys.stderr)
        os.environ["OMP_NUM_THREADS"] = str(max(1, args.omp_threads))

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    import pycolmap

    _warm_up(solvers)
    results: dict[str, dict[str, Any]] = {}
    for name in names:
        t0 = time.perf_counter()
        case = SHAPES[name]()
        made = time.perf_counter() - t0
        log(f"{name}: {case.label} ({case.n} nodes, {case.edges.shape[0]} edges; made in {made:.1f} s)")
        results[name] = bench_case(case, solvers, repeat, log)
    omp = os.environ.get("OMP_NUM_THREADS", "unset")
    head = f"Machine: {machine()}; pycolmap {pycolmap.__version__}; OMP_NUM_THREADS {omp}\n\n"
    text = head + markdown(results)
    if args.json:
        meta = {
            "machine": machine(),
            "pycolmap": pycolmap.__version__,
            "omp_num_threads": omp,
            "argv": sys.argv[1:] if argv is None else argv,
        }
        blob = json.dumps({**meta, "results": results}, indent=1)
        if args.json == "-":
            print(blob)
        else:
            Path(args.json).write_text(blob + "\n")
    if args.markdown:
        print(text)
    elif args.json != "-":
        print(head + plain(results))
    return text


if __name__ == "__main__":
    main()
