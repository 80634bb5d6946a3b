"""View graphs for rotation averaging: 1DSfM's ``EGs.txt`` and COLMAP's ``database.db`` in, rotations out.

Every reader returns one :class:`ViewGraphData`: edges ``(i, j)`` between nodes ``0 .. N-1`` carrying
``cam_j_from_cam_i = R_j R_iᵀ`` (``R_i`` = ``cam_i_from_world``) as ``[w, x, y, z]`` quaternions, which is what
:func:`posekit.graph.rotation_graph` takes. The files' own conventions are converted here and nowhere else:

=================  ===========================================  ===========================================
file               what it stores for the pair (i, j)           posekit's ``cam_j_from_cam_i``
=================  ===========================================  ===========================================
1DSfM ``EGs.txt``  ``R = R_i R_jᵀ``, row-major 3x3              ``Rᵀ``
COLMAP database    ``cam2_from_cam1`` of (image_id1, image_id2)  itself, with (i, j) = (image1, image2)
=================  ===========================================  ===========================================

:func:`write_rotations` writes the solved absolute rotations (``cam_from_world``, ``[w, x, y, z]``, canonical
sign ``w ≥ 0``) as JSON (default) or CSV; see its docstring for both layouts.

Readers and the writer raise :class:`~posekit.errors.PosekitError` naming the file (and line) on bad input.
"""

from __future__ import annotations

import csv
import io
import json
import os
import sqlite3
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import quat as Q
from ..errors import PosekitError
from ._common import atomic_write_bytes, check_rotation_matrices, data_line_arrays, parse_numeric_texts, read_text

__all__ = [
    "ViewGraphData",
    "VIEWGRAPH_FORMATS",
    "read_1dsfm",
    "read_colmap_database",
    "read_viewgraph",
    "detect_viewgraph_format",
    "write_rotations",
]

VIEWGRAPH_FORMATS = ("1dsfm", "colmap-db")
_SQLITE_MAGIC = b"SQLite format 3\x00"
_DB_SUFFIXES = (".db", ".sqlite", ".sqlite3")
_EGS_FIELDS = "i j R11 R12 R13 R21 R22 R23 R31 R32 R33 t1 t2 t3"
_ROT_TOL = 1e-3  # max |RᵀR − I| of a stored rotation; within it the matrix is projected onto SO(3)
_MAX_ID = 2**53  # node ids are read through float64: above this they would not be exact


@dataclass(frozen=True)
class ViewGraphData:
    """A view graph read from a file.

    Attributes:
        edges: ``(E, 2)`` int64 node indices ``0 .. N-1``; edge ``e = (i, j)``.
        relative_quats: ``(E, 4)`` unit quaternions ``[w, x, y, z]`` of ``cam_j_from_cam_i = R_j R_iᵀ``.
        weights: ``(E,)`` float64 support of each edge (COLMAP: number of inlier matches), or None when the file
            carries none (1DSfM).
        names: ``N`` image names (COLMAP), or the 1DSfM indices as strings.
        node_ids: ``(N,)`` int64, the file's own id of each node (COLMAP ``image_id``, 1DSfM index).
        source: the path read.
        format: ``"1dsfm"`` or ``"colmap-db"``.
        skipped: what the reader left out, reason -> count (e.g. ``{"no_pose": 3}``; empty when nothing).
        cc_path: the component file that restricted the nodes (1DSfM), or None.
    """

    edges: np.ndarray
    relative_quats: np.ndarray
    weights: np.ndarray | None
    names: list[str]
    node_ids: np.ndarray
    source: str
    format: str = "1dsfm"
    skipped: dict[str, int] = field(default_factory=dict)
    cc_path: str | None = None

    @property
    def n_nodes(self) -> int:
        """``N``, the number of nodes."""
        return len(self.names)

    @property
    def n_edges(self) -> int:
        """``E``, the number of edges."""
        return int(self.edges.shape[0])


# ---------------------------------------------------------------------------------------------- 1DSfM
def read_1dsfm(
    egs_path: str | os.PathLike[str], cc_path: str | os.PathLike[str] | None = None, *, auto_cc: bool = True
) -> ViewGraphData:
    """Read a 1DSfM epipolar graph ``EGs.txt``.

    Each line is ``i j R11 R12 R13 R21 R22 R23 R31 R32 R33 t1 t2 t3``: the relative pose of images ``i`` and
    ``j`` with ``R = R_i R_jᵀ`` row-major (1DSfM's convention), so the edge ``(i, j)`` gets
    ``cam_j_from_cam_i = Rᵀ``. The translation is ignored. Blank lines and lines starting with ``#`` are skipped.

    Args:
        egs_path: the ``EGs.txt`` file.
        cc_path: a component file (1DSfM's ``cc.txt``: one image index per line) restricting the graph to the
            images it lists; edges with an end outside it are dropped (counted in ``skipped["outside_cc"]``).
            Default: the ``cc.txt`` beside ``egs_path`` when there is one and ``auto_cc`` is true.
        auto_cc: look for ``cc.txt`` beside ``egs_path`` when ``cc_path`` is None (``False``: use every edge).

    Nodes are numbered ``0 .. N-1`` in the component file's order when one is used (its indices are the nodes,
    also those without an edge), else in increasing index order (the indices that appear on an edge).
    ``weights`` is None: the file carries no match counts.

    Raises:
        PosekitError: naming the file and line: a line without exactly 14 fields, a field that is not a number,
            an index that is not a non-negative integer, a self-loop, a pair given twice (either order; both
            lines named), a rotation not within 1e-3 of orthonormal (``max |RᵀR − I|``) or with ``det ≤ 0``
            (within it the matrix is projected onto SO(3) by SVD: the files hold 6-digit rounded matrices); a
            component file with a bad or repeated index; no edges (left).
    """
    path = Path(egs_path)
    text = read_text(path)
    numbers, texts = data_line_arrays(text)
    if not texts:
        raise PosekitError(f"{path}: no edges (expected lines '{_EGS_FIELDS}')")
    arr = parse_numeric_texts(numbers, texts, path, 14, _EGS_FIELDS)
    ids = _integer_ids(arr[:, :2], numbers, texts, path)
    loops = np.flatnonzero(ids[:, 0] == ids[:, 1])
    if loops.size:
        k = int(loops[0])
        raise PosekitError(f"{path}:{int(numbers[k])}: self-loop: the edge joins image {int(ids[k, 0])} to itself")
    _check_unique_pairs(ids, numbers, path)
    R = arr[:, 2:11].reshape(-1, 3, 3)
    check_rotation_matrices(R, path, numbers, tol=_ROT_TOL)
    R = _project_so3(R)
    # cam_j_from_cam_i = (R_i R_jᵀ)ᵀ
    rel = Q.from_matrix(np.ascontiguousarray(np.swapaxes(R, 1, 2)))

    cc = _cc_file(path, cc_path, auto_cc)
    skipped: dict[str, int] = {}
    if cc is not None:
        node_ids = _read_cc(cc)
        order = np.argsort(node_ids, kind="stable")
        sorted_ids = node_ids[order]
        pos = np.searchsorted(sorted_ids, ids).clip(max=len(sorted_ids) - 1)
        inside = (sorted_ids[pos] == ids).all(axis=1)
        if not inside.all():
            skipped["outside_cc"] = int((~inside).sum())
        if not inside.any():
            raise PosekitError(
                f"{path}: no edge has both ends among the {len(node_ids)} images of {cc} (read {len(ids)} edges)"
            )
        edges = order[pos[inside]].astype(np.int64)
        rel = rel[inside]
    else:
        node_ids, inverse = np.unique(ids, return_inverse=True)
        edges = inverse.reshape(-1, 2).astype(np.int64)
    return ViewGraphData(
        edges=edges,
        relative_quats=np.ascontiguousarray(rel, dtype=np.float64),
        weights=None,
        names=[str(int(i)) for i in node_ids.tolist()],
        node_ids=node_ids.astype(np.int64),
        source=str(path),
        format="1dsfm",
        skipped=skipped,
        cc_path=None if cc is None else str(cc),
    )


def _integer_ids(values: np.ndarray, numbers: np.ndarray, texts: list[str], path: Path) -> np.ndarray:
    """The first two columns as int64, each a non-negative integer written as one (``7``, not ``7.0``)."""
    ok = (values >= 0) & (values < _MAX_ID) & (values == np.floor(values))
    rows = np.flatnonzero(~ok.all(axis=1))
    if not rows.size:  # the values are whole; the text must be too (a decimal point or exponent is refused)
        bad_text = [k for k, t in enumerate(texts) if not all(tok.isdigit() for tok in t.split(None, 2)[:2])]
        rows = np.array(bad_text[:1], dtype=np.int64)
    if rows.size:
        k = int(rows[0])
        tokens = texts[k].split()
        col = next((c for c in range(2) if not (ok[k, c] and tokens[c].isdigit())), 0)
        raise PosekitError(
            f"{path}:{int(numbers[k])}: image index {tokens[col]!r} (field {col + 1}, {'ij'[col]}) is not a "
            "non-negative integer"
        )
    return values.astype(np.int64)


def _check_unique_pairs(ids: np.ndarray, numbers: np.ndarray, path: Path) -> None:
    """A pair given twice, in either order, is an error naming both lines."""
    a, b = ids.min(axis=1), ids.max(axis=1)
    order = np.lexsort((np.arange(len(ids)), b, a))  # stable: within a pair, file order
    same = (a[order][1:] == a[order][:-1]) & (b[order][1:] == b[order][:-1])
    hits = np.flatnonzero(same)
    if not hits.size:
        return
    later = order[hits + 1]
    k = int(np.argmin(later))  # the repeat that comes first in the file
    second, first = int(later[k]), int(order[hits[k]])
    swapped = " (the other way round)" if ids[second, 0] != ids[first, 0] else ""
    raise PosekitError(
        f"{path}:{int(numbers[second])}: pair ({int(ids[second, 0])}, {int(ids[second, 1])}) is given twice: "
        f"also on line {int(numbers[first])}{swapped}"
    )


def _project_so3(R: np.ndarray) -> np.ndarray:
    """The nearest rotations (Frobenius norm) of ``(N, 3, 3)`` matrices: ``U diag(1, 1, det(U Vᵀ)) Vᵀ``."""
    U, _, Vt = np.linalg.svd(R)
    d = np.sign(np.linalg.det(U @ Vt))
    U = U.copy()
    U[:, :, 2] *= d[:, None]
    return U @ Vt  # type: ignore[no-any-return]


def _cc_file(egs: Path, cc_path: str | os.PathLike[str] | None, auto_cc: bool) -> Path | None:
    if cc_path is not None:
        return Path(cc_path)
    beside = egs.parent / "cc.txt"
    return beside if auto_cc and beside.is_file() else None


def _read_cc(path: Path) -> np.ndarray:
    """The image indices of a 1DSfM ``cc.txt``, in file order (one non-negative integer a line)."""
    text = read_text(path)
    numbers, texts = data_line_arrays(text)
    if not texts:
        raise PosekitError(f"{path}: no image indices (expected one non-negative integer per line)")
    out = np.empty(len(texts), dtype=np.int64)
    for k, t in enumerate(texts):
        tok = t.strip()
        if not tok.isdigit() or int(tok) >= _MAX_ID:
            raise PosekitError(
                f"{path}:{int(numbers[k])}: {tok!r} is not an image index (expected one non-negative integer per line)"
            )
        out[k] = int(tok)
    order = np.argsort(out, kind="stable")
    rep = np.flatnonzero(out[order][1:] == out[order][:-1])
    if rep.size:
        later = order[rep + 1]
        k = int(np.argmin(later))
        raise PosekitError(
            f"{path}:{int(numbers[later[k]])}: image index {int(out[later[k]])} is listed twice: also on line "
            f"{int(numbers[order[rep[k]]])}"
        )
    return out


# ---------------------------------------------------------------------------------------------- COLMAP
# configurations whose two-view geometry is no relative pose of two views, whatever the database holds
_NO_GEOMETRY = ("UNDEFINED", "DEGENERATE", "WATERMARK", "MULTIPLE")


def read_colmap_database(db_path: str | os.PathLike[str], min_inliers: int = 0) -> ViewGraphData:
    """Read the verified image pairs of a COLMAP ``database.db`` (after feature matching) through pycolmap.

    Every image of the ``images`` table is a node (``names`` its name, ``node_ids`` its ``image_id``, in
    increasing id order), also one without a usable pair. Each two-view geometry of the pair
    ``(image_id1, image_id2)`` (COLMAP stores ``image_id1 < image_id2``) that has a relative pose becomes the
    edge ``(i, j) = (image1, image2)`` with ``cam_j_from_cam_i = cam2_from_cam1`` and weight = its number of
    inlier matches. Left out, and counted in ``skipped``:

    - ``config_undefined`` / ``config_degenerate`` / ``config_watermark`` / ``config_multiple``: the pair's
      configuration is no two-view geometry of a scene;
    - ``no_pose``: no ``cam2_from_cam1`` stored (COLMAP computes one only for calibrated pairs unless asked; a
      planar, panoramic or uncalibrated pair usually has none);
    - ``placeholder_pose``: the identity rotation with zero translation, which older COLMAP versions wrote for
      pairs without a pose (an estimated pose of two distinct views never has both);
    - ``few_inliers``: fewer than ``min_inliers`` inlier matches;
    - ``unknown_image``: an image id missing from the ``images`` table.

    A pose stored for a planar / panoramic / uncalibrated configuration (COLMAP's homography or
    fundamental-matrix decomposition) is used.

    Raises:
        PosekitError: naming the path: no such file, not an SQLite file, an SQLite file without COLMAP's
            ``images`` and ``two_view_geometries`` tables, no images, no usable pair (with the counts skipped),
            a bad ``min_inliers``.
    """
    path = Path(db_path)
    if isinstance(min_inliers, bool) or not isinstance(min_inliers, (int, np.integer)) or min_inliers < 0:
        raise PosekitError(f"min_inliers: expected a non-negative integer, got {min_inliers!r}")
    _check_colmap_file(path)
    import pycolmap

    try:
        db = pycolmap.Database.open(str(path))
    except Exception as exc:  # pycolmap raises RuntimeError with its own text
        raise PosekitError(f"{path}: cannot be opened as a COLMAP database ({exc})") from None
    try:
        images = db.read_all_images()
        pair_ids, geometries = db.read_two_view_geometries()
    finally:
        db.close()
    if not images:
        raise PosekitError(f"{path}: the COLMAP database has no images")
    images = sorted(images, key=lambda im: int(im.image_id))
    node_ids = np.array([int(im.image_id) for im in images], dtype=np.int64)
    index = {int(i): k for k, i in enumerate(node_ids.tolist())}
    no_geometry = {int(getattr(pycolmap.TwoViewGeometryConfiguration, n)): n.lower() for n in _NO_GEOMETRY}

    edges: list[tuple[int, int]] = []
    quats: list[np.ndarray] = []
    weights: list[int] = []
    skipped: dict[str, int] = {}

    def skip(reason: str) -> None:
        skipped[reason] = skipped.get(reason, 0) + 1

    for pair_id, g in zip(pair_ids, geometries, strict=True):
        id1, id2 = (int(v) for v in pycolmap.pair_id_to_image_pair(pair_id))
        config = int(g.config)
        pose = g.cam2_from_cam1
        n_inliers = int(np.asarray(g.inlier_matches).shape[0])
        if config in no_geometry:
            skip(f"config_{no_geometry[config]}")
            continue
        if pose is None:
            skip("no_pose")
            continue
        q = Q.from_xyzw(np.asarray(pose.rotation.quat, dtype=np.float64))
        t = np.asarray(pose.translation, dtype=np.float64)
        if np.array_equal(q, [1.0, 0.0, 0.0, 0.0]) and not t.any():
            skip("placeholder_pose")
            continue
        if n_inliers < min_inliers:
            skip("few_inliers")
            continue
        if id1 not in index or id2 not in index:
            skip("unknown_image")
            continue
        n = float(np.linalg.norm(q))
        if not (np.isfinite(q).all() and abs(n - 1.0) <= 1e-3):
            raise PosekitError(f"{path}: image pair ({id1}, {id2}) has a bad rotation {q.tolist()} (norm {n:.6g})")
        edges.append((index[id1], index[id2]))
        quats.append(q / n)
        weights.append(n_inliers)
    if not edges:
        what = ", ".join(f"{k} {v}" for k, v in sorted(skipped.items())) or "none stored"
        raise PosekitError(
            f"{path}: no image pair with a relative pose ({len(pair_ids)} two-view geometries; skipped: {what})"
        )
    return ViewGraphData(
        edges=np.array(edges, dtype=np.int64).reshape(-1, 2),
        relative_quats=np.array(quats, dtype=np.float64).reshape(-1, 4),
        weights=np.array(weights, dtype=np.float64),
        names=[str(im.name) for im in images],
        node_ids=node_ids,
        source=str(path),
        format="colmap-db",
        skipped=skipped,
    )


def _check_colmap_file(path: Path) -> None:
    """A COLMAP database is an SQLite file with (at least) the ``images`` and ``two_view_geometries`` tables.

    Checked read-only before pycolmap opens it: ``pycolmap.Database.open`` creates a missing file and adds
    COLMAP's tables to any SQLite file it is given.
    """
    if not path.exists():
        raise PosekitError(f"{path}: no such file")
    if path.is_dir():
        raise PosekitError(f"{path}: is a folder, expected a COLMAP database file")
    try:
        with path.open("rb") as fh:
            head = fh.read(len(_SQLITE_MAGIC))
    except OSError as exc:
        raise PosekitError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if head != _SQLITE_MAGIC:
        raise PosekitError(f"{path}: not a COLMAP database (not an SQLite file)")
    try:
        con = sqlite3.connect(path.resolve().as_uri() + "?mode=ro", uri=True)
        try:
            tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        finally:
            con.close()
    except sqlite3.Error as exc:
        raise PosekitError(f"{path}: not a COLMAP database ({exc})") from None
    missing = sorted({"images", "two_view_geometries"} - tables)
    if missing:
        raise PosekitError(
            f"{path}: not a COLMAP database (an SQLite file without the table(s) {', '.join(missing)})"
        )


# ---------------------------------------------------------------------------------------------- dispatch
def detect_viewgraph_format(path: str | os.PathLike[str]) -> str:
    """``"colmap-db"`` for an SQLite file or a ``.db`` / ``.sqlite`` / ``.sqlite3`` name, ``"1dsfm"`` for
    other text; a missing file, a folder or other binary content is a PosekitError naming the path."""
    p = Path(path)
    if not p.exists():
        raise PosekitError(f"{p}: no such file")
    if p.is_dir():
        raise PosekitError(f"{p}: is a folder, expected a view graph file (1DSfM EGs.txt or COLMAP database.db)")
    try:
        with p.open("rb") as fh:
            head = fh.read(4096)
    except OSError as exc:
        raise PosekitError(f"{p}: cannot be read ({exc.strerror or exc})") from None
    if head.startswith(_SQLITE_MAGIC) or p.suffix.lower() in _DB_SUFFIXES:
        return "colmap-db"
    if b"\x00" in head:
        raise PosekitError(
            f"{p}: unknown view graph format (binary, and not an SQLite database); expected a 1DSfM EGs.txt or a "
            "COLMAP database.db"
        )
    return "1dsfm"


def read_viewgraph(
    path: str | os.PathLike[str],
    format: str | None = None,  # noqa: A002
    *,
    cc_path: str | os.PathLike[str] | None = None,
    auto_cc: bool = True,
    min_inliers: int = 0,
) -> ViewGraphData:
    """Read a view graph in ``format`` (``"1dsfm"`` or ``"colmap-db"``; default :func:`detect_viewgraph_format`).

    ``cc_path`` / ``auto_cc`` go to :func:`read_1dsfm`, ``min_inliers`` to :func:`read_colmap_database`; an
    option the format does not take is an error.
    """
    fmt = detect_viewgraph_format(path) if format is None else format
    if fmt not in VIEWGRAPH_FORMATS:
        raise PosekitError(f"format: expected one of {', '.join(VIEWGRAPH_FORMATS)}, got {format!r}")
    if fmt == "1dsfm":
        if min_inliers:
            raise PosekitError(f"{path}: min_inliers applies to COLMAP databases; a 1DSfM file has no counts")
        return read_1dsfm(path, cc_path, auto_cc=auto_cc)
    if cc_path is not None:
        raise PosekitError(f"{path}: a component file (cc.txt) applies to 1DSfM input, not a COLMAP database")
    return read_colmap_database(path, min_inliers=min_inliers)


# ---------------------------------------------------------------------------------------------- output
def write_rotations(
    path: str | os.PathLike[str],
    names: Sequence[str],
    node_ids: Any,
    cam_from_world_wxyz: Any,
    solved: Any,
    *,
    format: str | None = None,  # noqa: A002
    reference: int | None = None,
    source: str | None = None,
) -> Path:
    """Write absolute camera rotations, atomically, as JSON (default) or CSV (``.csv``, or ``format="csv"``).

    Args:
        path: the file to write (any suffix but ``.csv`` gives JSON).
        names: ``N`` image names. node_ids: ``(N,)`` integer ids (COLMAP ``image_id``, 1DSfM index).
        cam_from_world_wxyz: ``(N, 4)`` quaternions ``[w, x, y, z]`` of ``cam_from_world``; written normalised
            with the canonical sign (``w ≥ 0``). Rows of unsolved nodes are not read (NaN is fine there).
        solved: ``(N,)`` bool, which nodes have a rotation.
        format: ``"json"`` or ``"csv"`` (default: from the suffix).
        reference: index of the node whose camera frame is the world (JSON only: ``convention.world``).
        source: the input the rotations came from (JSON only: ``source``).

    JSON::

        {"convention": {"quaternion": "wxyz", "direction": "cam_from_world",
                        "world": "the camera frame of image 'a.jpg' (id 1)",   # with reference=
                        "reference": {"name": "a.jpg", "id": 1}},              # with reference=
         "source": "database.db",                                              # with source=
         "images": [{"name": "a.jpg", "id": 1, "q_wxyz": [w, x, y, z], "solved": true},
                    {"name": "b.jpg", "id": 2, "q_wxyz": null, "solved": false}, ...]}

    CSV: the header ``name,id,qw,qx,qy,qz`` and one row per node, in the given order; an unsolved node's row
    keeps its name and id and leaves the four quaternion fields empty (``b.jpg,2,,,,``). Names are quoted as
    the ``csv`` module does when they hold commas or quotes.

    Numbers are written with Python's shortest round-trip repr (they read back to the same float64).
    A new file gets the permissions the umask gives (``0o666 & ~umask``), a replaced one keeps its own; the
    file is written to a temporary file in the same folder and renamed, so a failure leaves an existing file
    untouched.

    Raises:
        PosekitError: mismatched lengths, a bad quaternion of a solved node, an unknown format, an output folder
            that does not exist.
    """
    target = Path(path)
    fmt = format if format is not None else ("csv" if target.suffix.lower() == ".csv" else "json")
    if fmt not in ("json", "csv"):
        raise PosekitError(f"format: expected 'json' or 'csv', got {format!r}")
    names = [str(n) for n in names]
    n = len(names)
    ids = np.asarray(node_ids)
    if ids.shape != (n,) or (n and ids.dtype.kind not in "iu"):
        raise PosekitError(f"node_ids: expected {n} integers, one per name, got shape {ids.shape} ({ids.dtype})")
    ok = np.asarray(solved)
    if ok.shape != (n,) or (n and ok.dtype != np.bool_):
        raise PosekitError(f"solved: expected {n} booleans, one per name, got shape {ok.shape} ({ok.dtype})")
    q = np.asarray(cam_from_world_wxyz, dtype=np.float64)
    if q.shape != (n, 4):
        raise PosekitError(f"cam_from_world_wxyz: expected shape ({n}, 4), got {q.shape}")
    out = np.full((n, 4), np.nan)
    if ok.any():
        qs = q[ok]
        norm = np.linalg.norm(qs, axis=1)
        bad = np.flatnonzero(~(np.isfinite(qs).all(axis=1) & (norm > 1e-12)))
        if bad.size:
            k = int(np.flatnonzero(ok)[bad[0]])
            raise PosekitError(f"cam_from_world_wxyz: solved node {k} ({names[k]!r}) has quaternion {q[k].tolist()}")
        out[ok] = Q.canonical(qs / norm[:, None])
    if reference is not None and not (isinstance(reference, (int, np.integer)) and 0 <= reference < n):
        raise PosekitError(f"reference: expected a node index in 0..{n - 1}, got {reference!r}")

    id_list = [int(v) for v in ids.tolist()]
    solved_list = [bool(v) for v in ok.tolist()]
    rows = out.tolist()
    if fmt == "json":
        convention: dict[str, Any] = {"quaternion": "wxyz", "direction": "cam_from_world"}
        if reference is not None:
            r = int(reference)
            convention["world"] = f"the camera frame of image {names[r]!r} (id {id_list[r]})"
            convention["reference"] = {"name": names[r], "id": id_list[r]}
        head = [f'{{"convention": {json.dumps(convention, ensure_ascii=False)}']
        if source is not None:
            head.append(f'"source": {json.dumps(str(source), ensure_ascii=False)}')
        images = [  # one image a line
            json.dumps({"name": nm, "id": i, "q_wxyz": row if s else None, "solved": s}, ensure_ascii=False,
                       allow_nan=False)
            for nm, i, row, s in zip(names, id_list, rows, solved_list, strict=True)
        ]
        body = "[\n  " + ",\n  ".join(images) + "\n ]" if images else "[]"
        text = ",\n ".join([*head, f'"images": {body}']) + "}\n"
    else:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["name", "id", "qw", "qx", "qy", "qz"])
        for nm, i, row, s in zip(names, id_list, rows, solved_list, strict=True):
            w.writerow([nm, i, *([repr(v) for v in row] if s else ["", "", "", ""])])
        text = buf.getvalue()
    return atomic_write_bytes(target, text.encode("utf-8"))


