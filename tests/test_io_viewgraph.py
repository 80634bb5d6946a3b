"""View graph readers (1DSfM EGs.txt, COLMAP database.db) and the rotations writer: edge directions checked
against known rotations (the transpose must not fit), component files, every malformed-input branch, skipped
COLMAP pairs and their counts, the writers' layouts, round trips, atomicity and file modes, the real Madrid graph."""

from __future__ import annotations

import csv
import json
import os
import re
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.io.viewgraph import (
    ViewGraphData,
    detect_viewgraph_format,
    read_1dsfm,
    read_colmap_database,
    read_viewgraph,
    write_rotations,
)

DATA = Path(__file__).parent / "data"
MADRID = DATA / "1dsfm_madrid"


def egs_line(i: int, j: int, R_i: np.ndarray, R_j: np.ndarray, fmt: str = "%.17g", t=(0.1, -0.2, 0.97)) -> str:
    """A 1DSfM line for images i, j of cam_from_world rotations R_i, R_j: R = R_i R_jᵀ (1DSfM's convention)."""
    R = R_i @ R_j.T
    return " ".join([str(i), str(j), *(fmt % v for v in R.ravel()), *(fmt % v for v in t)])


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.rad2deg(Q.angle_between(a, b))


def rel_truth(R: dict[int, np.ndarray], i: int, j: int) -> np.ndarray:
    """cam_j_from_cam_i = R_j R_iᵀ as a quaternion."""
    return Q.from_matrix(R[j] @ R[i].T)


def truth_rotations(ids, seed: int) -> dict[int, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {i: Q.to_matrix(Q.random(rng=rng)) for i in ids}


# ---------------------------------------------------------------------------------------------- 1DSfM
def test_1dsfm_direction_three_cameras(tmp_path):
    R = truth_rotations([12, 5, 9], seed=1)
    edges_file = [(5, 9), (12, 9), (5, 12)]
    p = tmp_path / "EGs.txt"
    p.write_text("\n".join(egs_line(i, j, R[i], R[j]) for i, j in edges_file) + "\n")
    d = read_1dsfm(p)
    assert isinstance(d, ViewGraphData)
    assert d.node_ids.tolist() == [5, 9, 12] and d.names == ["5", "9", "12"]  # sorted without a cc.txt
    assert d.node_ids.dtype == np.int64 and d.edges.dtype == np.int64
    assert d.weights is None and d.skipped == {} and d.cc_path is None and d.format == "1dsfm"
    assert d.source == str(p) and d.n_nodes == 3 and d.n_edges == 3
    assert d.edges.tolist() == [[0, 1], [2, 1], [0, 2]]  # file order, renumbered
    for k, (i, j) in enumerate(edges_file):
        assert angle_deg(d.relative_quats[k], rel_truth(R, i, j)) < 1e-9  # cam_j_from_cam_i = Rᵀ
        assert angle_deg(d.relative_quats[k], rel_truth(R, j, i)) > 1.0  # the stored R itself does not fit
    np.testing.assert_allclose(np.linalg.norm(d.relative_quats, axis=1), 1.0, atol=1e-15)


def test_1dsfm_rounded_matrices_are_projected(tmp_path):
    # real files hold 6-digit matrices: a little off orthonormal, projected onto SO(3)
    R = truth_rotations(range(4), seed=2)
    pairs = [(0, 1), (1, 2), (2, 3), (3, 0), (0, 2)]
    p = tmp_path / "EGs.txt"
    p.write_text("\n".join(egs_line(i, j, R[i], R[j], fmt="%.6f") for i, j in pairs))  # no final newline
    M = np.array([[float(v) for v in ln.split()[2:11]] for ln in p.read_text().splitlines()]).reshape(-1, 3, 3)
    off = np.abs(np.einsum("nji,njk->nik", M, M) - np.eye(3)).max()
    assert 1e-9 < off < 1e-5  # the test does exercise the projection
    d = read_1dsfm(p)
    for k, (i, j) in enumerate(pairs):
        assert angle_deg(d.relative_quats[k], rel_truth(R, i, j)) < 1e-4
    Rm = Q.to_matrix(d.relative_quats)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", Rm, Rm), np.broadcast_to(np.eye(3), Rm.shape), atol=1e-12)


def test_1dsfm_comments_and_blank_lines_are_skipped(tmp_path):
    R = truth_rotations(range(3), seed=3)
    p = tmp_path / "EGs.txt"
    p.write_text(f"# made by hand\n\n{egs_line(0, 1, R[0], R[1])}\n\n{egs_line(1, 2, R[1], R[2])}\n")
    assert read_1dsfm(p).n_edges == 2


def _five_node_graph(folder: Path) -> tuple[Path, dict[int, np.ndarray], list[tuple[int, int]]]:
    R = truth_rotations(range(5), seed=4)
    pairs = [(0, 1), (1, 2), (2, 3), (3, 4), (4, 0), (1, 3), (0, 3)]
    p = folder / "EGs.txt"
    p.write_text("".join(egs_line(i, j, R[i], R[j]) + "\n" for i, j in pairs))
    return p, R, pairs


def test_1dsfm_cc_beside_is_used_by_default_in_its_order(tmp_path):
    p, R, pairs = _five_node_graph(tmp_path)
    (tmp_path / "cc.txt").write_text("3\n0\n1\n")
    d = read_1dsfm(p)
    assert d.cc_path == str(tmp_path / "cc.txt")
    assert d.node_ids.tolist() == [3, 0, 1] and d.names == ["3", "0", "1"]  # cc order, not sorted
    kept = [(i, j) for i, j in pairs if i in (0, 1, 3) and j in (0, 1, 3)]
    assert kept == [(0, 1), (1, 3), (0, 3)]
    assert d.skipped == {"outside_cc": len(pairs) - len(kept)}
    pos = {3: 0, 0: 1, 1: 2}
    assert d.edges.tolist() == [[pos[i], pos[j]] for i, j in kept]
    for k, (i, j) in enumerate(kept):
        assert angle_deg(d.relative_quats[k], rel_truth(R, i, j)) < 1e-9
    # turned off: every edge, nodes sorted
    d_all = read_1dsfm(p, auto_cc=False)
    assert d_all.node_ids.tolist() == [0, 1, 2, 3, 4] and d_all.n_edges == len(pairs) and d_all.cc_path is None
    assert d_all.skipped == {}


def test_1dsfm_explicit_cc_elsewhere_and_nodes_without_edges(tmp_path):
    p, R, pairs = _five_node_graph(tmp_path)
    other = tmp_path / "sub"
    other.mkdir()
    (other / "component.txt").write_text("2\n3\n4\n17\n")  # 17 has no edge: a node nonetheless
    d = read_1dsfm(p, other / "component.txt", auto_cc=False)  # an explicit file is used whatever auto_cc says
    assert d.node_ids.tolist() == [2, 3, 4, 17] and d.n_nodes == 4
    assert d.edges.tolist() == [[0, 1], [1, 2]]
    assert d.skipped == {"outside_cc": 5}


def _write(tmp_path: Path, text: str, name: str = "EGs.txt") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


_R = truth_rotations(range(3), seed=5)
_GOOD1 = egs_line(0, 1, _R[0], _R[1])
_GOOD2 = egs_line(1, 2, _R[1], _R[2])


def _field(line: str, k: int, value: str) -> str:
    """``line`` with its field ``k`` (0-based) replaced by ``value``."""
    parts = line.split()
    parts[k] = value
    return " ".join(parts)


def _with_rotation(i: int, j: int, M: np.ndarray) -> str:
    return " ".join([str(i), str(j), *(repr(float(v)) for v in M.ravel()), "0", "0", "1"])


@pytest.mark.parametrize(
    "bad, match",
    [
        (" ".join(_GOOD2.split()[:-1]), r":2: expected 14 values \(i j R11 .* t3\), got 13"),
        (_GOOD2 + " 7", r":2: expected 14 values .*got 15"),
        (_field(_GOOD2, 5, "abc"), r":2: 'abc' is not a number"),
        ("1.5" + _GOOD2[1:], r":2: image index '1.5' \(field 1, i\) is not a non-negative integer"),
        ("1 2.0" + _GOOD2[3:], r":2: image index '2.0' \(field 2, j\) is not a non-negative integer"),
        ("-1" + _GOOD2[1:], r":2: image index '-1' \(field 1, i\) is not a non-negative integer"),
        (_field(_GOOD2, 4, "nan"), r":2: NaN or infinity"),
        (_field(_GOOD2, 13, "inf"), r":2: NaN or infinity"),
        ("1 1" + _GOOD2[3:], r":2: self-loop: the edge joins image 1 to itself"),
        (_GOOD1, r":2: pair \(0, 1\) is given twice: also on line 1$"),
        (egs_line(1, 0, _R[1], _R[0]), r":2: pair \(1, 0\) is given twice: also on line 1 \(the other way round\)"),
        (_with_rotation(1, 2, 1.01 * np.eye(3)),
         r":2: rotation part is not a rotation matrix \(max \|RᵀR − I\| = 0.0201"),
        (_with_rotation(1, 2, np.diag([1.0, 1.0, -1.0])), r":2: rotation part is not a rotation matrix .*det = -1"),
    ],
)
def test_1dsfm_malformed_lines_name_file_and_line(tmp_path, bad, match):
    p = _write(tmp_path, f"{_GOOD1}\n{bad}\n")
    with pytest.raises(PosekitError, match=re.escape(str(p)) + match):
        read_1dsfm(p)


def test_1dsfm_duplicate_names_first_repeat_and_its_partner(tmp_path):
    lines = [_GOOD1, _GOOD2, egs_line(0, 2, _R[0], _R[2]), egs_line(2, 1, _R[2], _R[1]), _GOOD1]
    p = _write(tmp_path, "\n".join(lines))
    with pytest.raises(PosekitError, match=r"EGs.txt:4: pair \(2, 1\) is given twice: also on line 2"):
        read_1dsfm(p)


def test_1dsfm_empty_missing_and_folder(tmp_path):
    with pytest.raises(PosekitError, match=r"EGs.txt: no edges"):
        read_1dsfm(_write(tmp_path, "# nothing\n\n"))
    with pytest.raises(PosekitError, match=r"nope.txt: no such file"):
        read_1dsfm(tmp_path / "nope.txt")
    with pytest.raises(PosekitError, match=r"is a folder"):
        read_1dsfm(tmp_path)


@pytest.mark.parametrize(
    "cc, match",
    [
        ("0\nx\n", r"cc.txt:2: 'x' is not an image index"),
        ("0\n1.0\n", r"cc.txt:2: '1.0' is not an image index"),
        ("0 1\n", r"cc.txt:1: '0 1' is not an image index"),
        ("0\n1\n\n0\n", r"cc.txt:4: image index 0 is listed twice: also on line 1"),
        ("\n# none\n", r"cc.txt: no image indices"),
        ("7\n8\n", r"EGs.txt: no edge has both ends among the 2 images of .*cc.txt \(read 2 edges\)"),
    ],
)
def test_1dsfm_bad_component_file(tmp_path, cc, match):
    p = _write(tmp_path, f"{_GOOD1}\n{_GOOD2}\n")
    _write(tmp_path, cc, "cc.txt")
    with pytest.raises(PosekitError, match=match):
        read_1dsfm(p)
    read_1dsfm(p, auto_cc=False)  # fine without it


def test_1dsfm_missing_explicit_cc(tmp_path):
    p = _write(tmp_path, f"{_GOOD1}\n")
    with pytest.raises(PosekitError, match=r"other.txt: no such file"):
        read_1dsfm(p, tmp_path / "other.txt")


# ---------------------------------------------------------------------------------------------- Madrid
def test_real_madrid_graph():
    egs, cc = MADRID / "EGs.txt", MADRID / "cc.txt"
    d = read_1dsfm(egs)
    cc_ids = [int(s) for s in cc.read_text().split()]
    in_cc = set(cc_ids)
    lines = [ln.split() for ln in egs.read_text().splitlines() if ln.strip()]
    expected_edges = sum(int(a[0]) in in_cc and int(a[1]) in in_cc for a in lines)
    assert len(cc_ids) == 394 and d.n_nodes == 394 and d.node_ids.tolist() == cc_ids
    assert d.n_edges == expected_edges == 23784 and d.skipped == {}
    assert d.cc_path == str(cc) and d.weights is None
    assert np.all(np.bincount(d.edges.ravel(), minlength=394) > 0)  # every node of the component has an edge
    # the first line: 663 672, R row-major; the edge carries Rᵀ
    first = np.array([float(v) for v in lines[0][2:11]]).reshape(3, 3)
    i, j = d.edges[0]
    assert (d.node_ids[i], d.node_ids[j]) == (663, 672)
    assert angle_deg(d.relative_quats[0], Q.from_matrix(first.T)) < 1e-3
    assert angle_deg(d.relative_quats[0], Q.from_matrix(first)) > 1.0


# ---------------------------------------------------------------------------------------------- COLMAP
def _rigid(pycolmap, R: np.ndarray, t=(0.6, 0.0, 0.8)):
    return pycolmap.Rigid3d(pycolmap.Rotation3d(Q.to_xyzw(Q.from_matrix(R))), np.asarray(t, dtype=np.float64))


def _geometry(pycolmap, config: str, n_inliers: int, pose=None):
    g = pycolmap.TwoViewGeometry()
    g.config = getattr(pycolmap.TwoViewGeometryConfiguration, config)
    if pose is not None:
        g.cam2_from_cam1 = pose
    g.inlier_matches = np.column_stack([np.arange(n_inliers), np.arange(n_inliers)]).astype(np.uint32)
    return g


def make_colmap_db(path: Path, R: dict[int, np.ndarray]) -> dict[str, int]:
    """A database.db with 5 images (ids 1..5, R[id] their cam_from_world rotations) and two-view geometries:
    returns the expected edges' inlier counts by "id1-id2" (id1 < id2, COLMAP's order)."""
    import pycolmap  # a dependency: a missing one fails the test
    db = pycolmap.Database.open(str(path))
    try:
        cam = pycolmap.Camera.create_from_model_name(1, "SIMPLE_PINHOLE", 500.0, 640, 480)
        cid = db.write_camera(cam)
        for k in range(1, 6):
            assert db.write_image(pycolmap.Image(name=f"img_{k:02d}.jpg", camera_id=cid)) == k

        def rel(i, j):  # cam_j_from_cam_i
            return R[j] @ R[i].T

        # calibrated pairs with poses
        db.write_two_view_geometry(1, 2, _geometry(pycolmap, "CALIBRATED", 40, _rigid(pycolmap, rel(1, 2))))
        # written as (3, 2): COLMAP stores it as (2, 3) with the inverse pose
        db.write_two_view_geometry(3, 2, _geometry(pycolmap, "CALIBRATED", 25, _rigid(pycolmap, rel(3, 2))))
        db.write_two_view_geometry(1, 3, _geometry(pycolmap, "CALIBRATED", 12, _rigid(pycolmap, rel(1, 3))))
        # a pose from an uncalibrated pair (fundamental-matrix decomposition) is used
        db.write_two_view_geometry(3, 4, _geometry(pycolmap, "UNCALIBRATED", 31, _rigid(pycolmap, rel(3, 4))))
        # skipped: planar without a pose, the identity placeholder, a degenerate pair with a pose
        db.write_two_view_geometry(1, 4, _geometry(pycolmap, "PLANAR", 50))
        db.write_two_view_geometry(2, 4, _geometry(pycolmap, "UNCALIBRATED", 60, pycolmap.Rigid3d()))
        db.write_two_view_geometry(4, 5, _geometry(pycolmap, "DEGENERATE", 70, _rigid(pycolmap, rel(4, 5))))
    finally:
        db.close()
    return {"1-2": 40, "2-3": 25, "1-3": 12, "3-4": 31}


def test_colmap_database_directions_weights_and_skips(tmp_path):
    R = truth_rotations(range(1, 6), seed=6)
    db_path = tmp_path / "database.db"
    expected = make_colmap_db(db_path, R)
    d = read_colmap_database(db_path)
    assert d.format == "colmap-db" and d.source == str(db_path)
    assert d.names == [f"img_{k:02d}.jpg" for k in range(1, 6)]  # every image is a node, img_05 without an edge
    assert d.node_ids.tolist() == [1, 2, 3, 4, 5] and d.node_ids.dtype == np.int64
    got = {f"{d.node_ids[i]}-{d.node_ids[j]}": k for k, (i, j) in enumerate(d.edges.tolist())}
    assert set(got) == set(expected)
    for key, k in got.items():
        i, j = (int(v) for v in key.split("-"))
        assert d.weights is not None and d.weights[k] == expected[key]
        assert angle_deg(d.relative_quats[k], rel_truth(R, i, j)) < 1e-6  # cam2_from_cam1 = cam_j_from_cam_i
        assert angle_deg(d.relative_quats[k], rel_truth(R, j, i)) > 1.0
    assert d.skipped == {"no_pose": 1, "placeholder_pose": 1, "config_degenerate": 1}
    # min_inliers drops the weak pair and counts it
    d25 = read_colmap_database(db_path, min_inliers=25)
    assert d25.n_edges == 3 and d25.skipped["few_inliers"] == 1
    assert sorted(d25.weights.tolist()) == [25.0, 31.0, 40.0]


def test_colmap_database_errors(tmp_path):
    import pycolmap  # a dependency: a missing one fails the test
    missing = tmp_path / "missing.db"
    with pytest.raises(PosekitError, match=r"missing.db: no such file"):
        read_colmap_database(missing)
    assert not missing.exists()  # not created by the attempt
    text = _write(tmp_path, "not a database\n", "text.db")
    with pytest.raises(PosekitError, match=r"text.db: not a COLMAP database \(not an SQLite file\)"):
        read_colmap_database(text)
    other = tmp_path / "other.sqlite"
    con = sqlite3.connect(other)
    con.execute("CREATE TABLE things (x INTEGER)")
    con.commit()
    con.close()
    before = other.read_bytes()
    with pytest.raises(PosekitError, match=r"other.sqlite: not a COLMAP database \(an SQLite file without the "
                                           r"table\(s\) images, two_view_geometries\)"):
        read_colmap_database(other)
    assert other.read_bytes() == before  # left untouched: no COLMAP tables added
    empty = tmp_path / "empty.db"
    pycolmap.Database.open(str(empty)).close()
    with pytest.raises(PosekitError, match=r"empty.db: the COLMAP database has no images"):
        read_colmap_database(empty)
    unmatched = tmp_path / "unmatched.db"
    db = pycolmap.Database.open(str(unmatched))
    cid = db.write_camera(pycolmap.Camera.create_from_model_name(1, "SIMPLE_PINHOLE", 500.0, 640, 480))
    for k in range(2):
        db.write_image(pycolmap.Image(name=f"{k}.jpg", camera_id=cid))
    db.write_two_view_geometry(1, 2, _geometry(pycolmap, "PLANAR", 9))
    db.close()
    with pytest.raises(PosekitError, match=r"unmatched.db: no image pair with a relative pose \(1 two-view "
                                           r"geometries; skipped: no_pose 1\)"):
        read_colmap_database(unmatched)
    with pytest.raises(PosekitError, match=r"min_inliers: expected a non-negative integer, got -1"):
        read_colmap_database(unmatched, min_inliers=-1)


def test_detect_and_dispatch(tmp_path):
    R = truth_rotations(range(1, 6), seed=7)
    db_path = tmp_path / "project.sqlite3"
    make_colmap_db(db_path, R)
    renamed = tmp_path / "matches.bin"  # content decides, whatever the name
    renamed.write_bytes(db_path.read_bytes())
    egs = _write(tmp_path, f"{_GOOD1}\n{_GOOD2}\n", "graph.txt")
    assert detect_viewgraph_format(db_path) == "colmap-db"
    assert detect_viewgraph_format(renamed) == "colmap-db"
    assert detect_viewgraph_format(egs) == "1dsfm"
    assert read_viewgraph(renamed).format == "colmap-db"
    assert read_viewgraph(egs).n_edges == 2
    binary = tmp_path / "blob.bin"
    binary.write_bytes(b"\x00\x01\x02garbage")
    with pytest.raises(PosekitError, match=r"blob.bin: unknown view graph format"):
        detect_viewgraph_format(binary)
    with pytest.raises(PosekitError, match=r"nothere.txt: no such file"):
        read_viewgraph(tmp_path / "nothere.txt")
    with pytest.raises(PosekitError, match=r"format: expected one of 1dsfm, colmap-db, got 'bundler'"):
        read_viewgraph(egs, "bundler")
    with pytest.raises(PosekitError, match=r"min_inliers applies to COLMAP databases"):
        read_viewgraph(egs, min_inliers=3)
    with pytest.raises(PosekitError, match=r"cc.txt\) applies to 1DSfM input"):
        read_viewgraph(db_path, cc_path=egs)
    with pytest.raises(PosekitError, match=r"graph.txt: not a COLMAP database \(not an SQLite file\)"):
        read_viewgraph(egs, "colmap-db")


# ---------------------------------------------------------------------------------------------- writer
def _rotations(seed: int, n: int = 5):
    rng = np.random.default_rng(seed)
    q = Q.random(n, rng=rng)
    q[1] = -Q.canonical(q[1])  # a w < 0 input: written with w >= 0
    solved = np.ones(n, dtype=bool)
    solved[3] = False
    q[3] = np.nan  # not read
    names = ["a.jpg", "b, with comma.jpg", 'c "quoted".jpg', "d.jpg", "é.jpg"][:n]
    ids = np.array([10, 11, 12, 13, 14][:n], dtype=np.int64)
    return names, ids, q, solved


def test_write_rotations_json_layout_and_round_trip(tmp_path):
    names, ids, q, solved = _rotations(8)
    out = write_rotations(tmp_path / "rot.json", names, ids, q, solved, reference=0, source="in/EGs.txt")
    assert out == tmp_path / "rot.json"
    doc = json.loads(out.read_text(encoding="utf-8"))
    assert doc["convention"] == {"quaternion": "wxyz", "direction": "cam_from_world",
                                 "world": "the camera frame of image 'a.jpg' (id 10)",
                                 "reference": {"name": "a.jpg", "id": 10}}
    assert doc["source"] == "in/EGs.txt"
    assert [im["name"] for im in doc["images"]] == names and [im["id"] for im in doc["images"]] == ids.tolist()
    assert [im["solved"] for im in doc["images"]] == solved.tolist()
    assert doc["images"][3]["q_wxyz"] is None
    for k in np.flatnonzero(solved):
        got = np.array(doc["images"][k]["q_wxyz"])
        assert got[0] >= 0
        np.testing.assert_array_equal(got, Q.canonical(q[k] / np.linalg.norm(q[k])))  # exact: repr round trip
    assert doc["images"][1]["q_wxyz"][0] == pytest.approx(-q[1][0])
    # without reference / source, and the default for an unknown suffix is JSON
    doc2 = json.loads(write_rotations(tmp_path / "rot.out", names, ids, q, solved).read_text(encoding="utf-8"))
    assert doc2["convention"] == {"quaternion": "wxyz", "direction": "cam_from_world"} and "source" not in doc2


def test_write_rotations_csv_layout_and_round_trip(tmp_path):
    names, ids, q, solved = _rotations(9)
    out = write_rotations(tmp_path / "rot.CSV", names, ids, q, solved)
    text = out.read_text(encoding="utf-8")
    assert text.splitlines()[0] == "name,id,qw,qx,qy,qz"
    assert text.splitlines()[4] == "d.jpg,13,,,,"  # unsolved: name and id, empty quaternion fields
    assert '"b, with comma.jpg"' in text and '"c ""quoted"".jpg"' in text
    rows = list(csv.reader(text.splitlines()))[1:]
    assert [r[0] for r in rows] == names and [int(r[1]) for r in rows] == ids.tolist()
    for k, r in enumerate(rows):
        if solved[k]:
            np.testing.assert_array_equal([float(v) for v in r[2:]], Q.canonical(q[k] / np.linalg.norm(q[k])))
        else:
            assert r[2:] == ["", "", "", ""]
    # the format can be forced
    forced = write_rotations(tmp_path / "rot.txt", names, ids, q, solved, format="csv")
    assert forced.read_text(encoding="utf-8") == text


def test_write_rotations_modes(tmp_path):
    names, ids, q, solved = _rotations(10)
    old = os.umask(0o027)
    try:
        new = write_rotations(tmp_path / "new.json", names, ids, q, solved)
        assert os.stat(new).st_mode & 0o777 == 0o640  # what open() would give under this umask
        existing = tmp_path / "existing.csv"
        existing.write_text("old\n")
        os.chmod(existing, 0o604)
        write_rotations(existing, names, ids, q, solved)
        assert os.stat(existing).st_mode & 0o777 == 0o604 and existing.read_text().startswith("name,id")
    finally:
        os.umask(old)
    os.umask(0o002)
    try:
        assert os.stat(write_rotations(tmp_path / "g.json", names, ids, q, solved)).st_mode & 0o777 == 0o664
    finally:
        os.umask(old)


def test_write_rotations_through_a_symlink_keeps_the_link(tmp_path):
    names, ids, q, solved = _rotations(11)
    real = tmp_path / "real.json"
    real.write_text("{}")
    link = tmp_path / "link.json"
    link.symlink_to(real)
    write_rotations(link, names, ids, q, solved)
    assert link.is_symlink() and json.loads(real.read_text(encoding="utf-8"))["images"]


def test_write_rotations_failures_leave_the_old_file(tmp_path, monkeypatch):
    names, ids, q, solved = _rotations(12)
    target = tmp_path / "rot.json"
    target.write_text("precious\n")
    bad_q = q.copy()
    bad_q[0] = np.nan
    cases = [
        ((names[:-1], ids, q, solved), r"node_ids: expected 4 integers, one per name, got shape \(5,\)"),
        ((names, ids.astype(float), q, solved), r"node_ids: expected 5 integers"),
        ((names, ids, q, solved.astype(int)), r"solved: expected 5 booleans"),
        ((names, ids, q[:, :3], solved), r"cam_from_world_wxyz: expected shape \(5, 4\), got \(5, 3\)"),
        ((names, ids, bad_q, solved), r"solved node 0 \('a.jpg'\) has quaternion \[nan"),
    ]
    for args, match in cases:
        with pytest.raises(PosekitError, match=match):
            write_rotations(target, *args)
    with pytest.raises(PosekitError, match=r"reference: expected a node index in 0..4, got 5"):
        write_rotations(target, names, ids, q, solved, reference=5)
    with pytest.raises(PosekitError, match=r"format: expected 'json' or 'csv', got 'xml'"):
        write_rotations(target, names, ids, q, solved, format="xml")
    with pytest.raises(PosekitError, match=r"output folder .*nofolder does not exist"):
        write_rotations(tmp_path / "nofolder" / "r.json", names, ids, q, solved)

    def broken_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(PosekitError, match=r"rot.json: cannot write \(No space left on device\)"):
        write_rotations(target, names, ids, q, solved)
    monkeypatch.undo()
    assert target.read_text() == "precious\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rot.json"]  # no temporary file left


def test_write_rotations_no_nodes(tmp_path):
    out = write_rotations(tmp_path / "none.json", [], np.zeros(0, dtype=np.int64), np.zeros((0, 4)),
                          np.zeros(0, dtype=bool))
    assert json.loads(out.read_text())["images"] == []
