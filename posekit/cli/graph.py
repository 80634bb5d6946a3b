"""The ``graph`` command: rotation averaging, absolute camera rotations from a view graph.

A thin layer: :func:`posekit.io.viewgraph.read_viewgraph` reads the graph, :func:`posekit.graph.rotation_graph`
solves it, :func:`posekit.io.viewgraph.write_rotations` writes the rotations; this module parses and prints.
"""

from __future__ import annotations

import inspect
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import click

from posekit.errors import PosekitError

from ._common import check_not_input, json_option, print_json, quiet_option

# a progress bar is shown on graphs of more edges than this (smaller ones finish before it would help)
PROGRESS_MIN_EDGES = 5000


@contextmanager
def _solver_progress(n_edges: int, quiet: bool) -> Iterator[Callable[[str, int], None] | None]:
    """The solver's ``progress(stage, iteration)`` callback drawing a tqdm bar on stderr (the settings of
    :func:`posekit.cli._common.progress`: a callback, not an iterable, so it drives the bar itself), or None
    when ``quiet`` or the graph is small."""
    if quiet or n_edges <= PROGRESS_MIN_EDGES:
        yield None
        return
    from tqdm import tqdm

    bar = tqdm(total=None, desc="rotation averaging", unit="it", file=sys.stderr, leave=False, dynamic_ncols=True)

    last: list[str] = []

    def callback(stage: str, iteration: int) -> None:
        if last != [stage]:  # a new stage shows at once; iterations at tqdm's rate
            last[:] = [stage]
            bar.set_description_str(f"rotation averaging ({stage})", refresh=True)
        bar.update(1)

    try:
        yield callback
    finally:
        bar.close()


def _accepts(func: Callable[..., Any], name: str) -> bool:
    try:
        return name in inspect.signature(func).parameters
    except (TypeError, ValueError):
        return False


def _quantiles_deg(residuals_rad: Any) -> dict[str, float | None]:
    import numpy as np

    r = np.rad2deg(np.asarray(residuals_rad, dtype=np.float64))
    r = r[np.isfinite(r)]
    if not r.size:
        return {"median": None, "p90": None, "max": None}
    return {"median": float(np.median(r)), "p90": float(np.percentile(r, 90)), "max": float(r.max())}


def _reference(result: Any, solved: Any) -> int | None:
    """The node whose camera frame is the world of ``cam_from_ref``: the result's ``ref_node`` when it has one
    (None there: no reference node), else node 0 (the older solver's convention), else the first solved node."""
    import numpy as np

    if hasattr(result, "ref_node"):
        ref = result.ref_node
        return None if ref is None else int(ref)
    if solved.size and solved[0]:
        return 0
    hits = np.flatnonzero(solved)
    return int(hits[0]) if hits.size else None


def _finite(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if f == f and abs(f) != float("inf") else None


def _summary(d: dict[str, Any]) -> str:
    def deg(v: float | None) -> str:
        return "-" if v is None else f"{v:.3f}"

    share = f" ({100.0 * d['inliers'] / d['edges']:.1f} %)" if d["edges"] else ""
    comps = d["components"]
    shown = ", ".join(str(c) for c in comps[:8]) + (", ..." if len(comps) > 8 else "")
    r = d["residual_deg"]
    return "\n".join([
        f"graph: {d['nodes']} nodes ({d['solved_nodes']} solved), {d['edges']} edges, {d['inliers']} inliers{share}",
        f"components: {len(comps)} ({shown})",
        f"inlier residuals [deg]: median {deg(r['median'])}, 90 % {deg(r['p90'])}, max {deg(r['max'])}",
        f"iterations: {d['iterations']} ({'converged' if d['converged'] else 'NOT converged'}), "
        f"{d['seconds']:.2f} s",
        f"wrote {d['output']} (cam_from_world, world = "
        + (f"the camera frame of image {d['reference']!r})" if d["reference"] is not None else "the solver's frame)"),
    ])


@click.command("graph")
@click.argument("input_path", metavar="INPUT", type=str)
@click.option("-o", "--output", "output", required=True, type=str,
              help="Rotations to write: .json (default for any other suffix) or .csv.")
@click.option("--format", "fmt", type=click.Choice(["1dsfm", "colmap-db"], case_sensitive=False), default=None,
              help="Input format (default: an SQLite file or .db is a COLMAP database, other text a 1DSfM EGs.txt).")
@click.option("--cc", "cc_path", type=str, default=None,
              help="1DSfM component file: use only the images it lists (default: cc.txt beside INPUT, if any).")
@click.option("--no-cc", is_flag=True, help="Ignore a cc.txt beside a 1DSfM INPUT: use every edge.")
@click.option("--min-inliers", type=click.IntRange(min=0), default=0, show_default=True,
              help="COLMAP database: leave out image pairs with fewer inlier matches.")
@json_option
@quiet_option
def graph(input_path: str, output: str, fmt: str | None, cc_path: str | None, no_cc: bool, min_inliers: int,
          as_json: bool, quiet: bool) -> None:
    """Rotation averaging: absolute camera rotations from a view graph of relative rotations.

    INPUT is a COLMAP database.db after matching (each verified pair with a relative pose is an edge,
    weighted by its inlier matches) or a 1DSfM EGs.txt (lines i j R11..R33 t1 t2 t3 with R = R_i R_j^T;
    the translation is ignored). The solver is posekit.graph.rotation_graph; the rotations written are
    cam_from_world with world = the reference camera's frame.

    \b
    Example:
      posekit graph EGs.txt -o rotations.json
      posekit graph EGs.txt --no-cc -o rotations.csv --json
      posekit graph project/database.db -o rotations.json --min-inliers 30

    \b
    Output (.json): {"convention": {"quaternion": "wxyz", "direction": "cam_from_world", "world": ...,
      "reference": {"name", "id"}}, "source": INPUT,
      "images": [{"name", "id", "q_wxyz": [w, x, y, z] (w >= 0) or null, "solved"}, ...]}
    Output (.csv): name,id,qw,qx,qy,qz, one row per image; an unsolved image's quaternion fields are empty.

    \b
    --json prints one object: {"input", "output", "format", "nodes", "solved_nodes", "edges", "inliers",
      "residual_deg": {"median", "p90", "max"} (inlier edges), "components": [sizes, largest first],
      "iterations", "converged", "seconds" (reading, solving and writing), "solve_seconds" (the solver's
      own figure; null when it gives none), "reference": name, "supported_nodes" (solved nodes joined to the
      reference by inlier edges; null when the solver does not say), "skipped": {reason: count}}.
    """
    from posekit.io.viewgraph import detect_viewgraph_format, read_viewgraph, write_rotations

    t0 = time.perf_counter()
    if cc_path is not None and no_cc:
        raise click.UsageError("--cc and --no-cc exclude each other.")
    if output == "-":
        raise PosekitError("-o -: write the rotations to a file (.json or .csv)")
    beside = Path(input_path).parent / "cc.txt"  # read by default with a 1DSfM input: never overwritten either
    check_not_input(output, [input_path] + ([cc_path] if cc_path else [str(beside)] if beside.is_file() else []))
    out_dir = Path(output).parent
    if not out_dir.is_dir():  # before a long solve, not after
        raise PosekitError(f"{output}: output folder {out_dir} does not exist")
    kind = fmt.lower() if fmt else detect_viewgraph_format(input_path)
    if kind == "colmap-db" and cc_path is not None:
        raise PosekitError(f"--cc: applies to 1DSfM input; {input_path} is read as a COLMAP database")
    if kind == "1dsfm" and min_inliers:
        raise PosekitError(f"--min-inliers: applies to COLMAP databases; {input_path} is read as a 1DSfM file")
    data = read_viewgraph(input_path, kind, cc_path=cc_path, auto_cc=not no_cc, min_inliers=min_inliers)

    import numpy as np

    from posekit.graph import rotation_graph

    n = data.n_nodes
    kwargs: dict[str, Any] = {}
    # the solver takes progress= once its rewrite lands; until then there is no bar
    with _solver_progress(data.n_edges, quiet or as_json or not _accepts(rotation_graph, "progress")) as callback:
        if callback is not None:
            kwargs["progress"] = callback
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            result = rotation_graph(data.edges, data.relative_quats, data.weights, n_nodes=n, **kwargs)
    for w in caught:  # posekit's own warnings (a disconnected graph, say) as one line each, the CLI's way
        if w.category.__module__.split(".")[0] == "posekit":
            click.echo(f"posekit graph: warning: {w.message}", err=True)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    cam_from_ref = np.asarray(result.cam_from_ref, dtype=np.float64)
    solved = getattr(result, "solved", None)
    solved = np.ones(n, dtype=bool) if solved is None else np.asarray(solved, dtype=bool)
    sizes = getattr(result, "component_sizes", None)
    components = [int(c) for c in sizes] if sizes else [n]
    supported = getattr(result, "supported", None)
    inliers = np.asarray(result.inlier_mask, dtype=bool)
    residuals = np.asarray(result.residuals_rad, dtype=np.float64)
    ref = _reference(result, solved)
    write_rotations(output, data.names, data.node_ids, cam_from_ref, solved, reference=ref, source=data.source)
    d: dict[str, Any] = {
        "input": input_path,
        "output": output,
        "format": data.format,
        "nodes": n,
        "solved_nodes": int(solved.sum()),
        "supported_nodes": None if supported is None else int(np.asarray(supported, dtype=bool).sum()),
        "edges": data.n_edges,
        "inliers": int(inliers.sum()),
        "residual_deg": _quantiles_deg(residuals[inliers]),
        "components": components,
        "iterations": int(result.iterations),
        "converged": bool(result.converged),
        "seconds": time.perf_counter() - t0,
        "solve_seconds": _finite(getattr(result, "seconds", None)),
        "reference": None if ref is None else data.names[ref],
        "skipped": dict(data.skipped),
    }
    if as_json:
        print_json(d)
    else:
        click.echo(_summary(d))
