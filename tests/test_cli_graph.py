"""``posekit graph``: a view graph made from known rotations in, rotations out that match the truth up to the
gauge (JSON and CSV), the --json figures, COLMAP database input, the progress callback and the older solver's
result (through a stand-in solver), and exit status 2 with one line on bad input."""

from __future__ import annotations

import csv
import json
import sys
import types
import warnings
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run_main
from click.testing import CliRunner

from posekit import quat as Q
from posekit.cli import _COMMANDS, cli

N_NODES = 40


def make_graph(folder: Path, seed: int = 0, n: int = N_NODES, extra: int = 260, noise_deg: float = 0.3,
               n_outliers: int = 8, name: str = "EGs.txt") -> tuple[Path, dict[int, np.ndarray], int]:
    """An EGs.txt over images with ids ``3 k + 1`` (not 0..N-1), truth ``cam_from_world`` rotations R[id]: a ring
    plus ``extra`` random chords, each relative rotation with N(0, noise) rotation-vector noise, ``n_outliers``
    of them replaced by random rotations. Returns the file, the truth and the number of edges."""
    rng = np.random.default_rng(seed)
    ids = [3 * k + 1 for k in range(n)]
    R = {i: Q.to_matrix(Q.random(rng=rng)) for i in ids}
    pairs = {(k, (k + 1) % n) for k in range(n)}
    while len(pairs) < n + extra:
        a, b = (int(v) for v in rng.choice(n, 2, replace=False))
        if (a, b) not in pairs and (b, a) not in pairs:
            pairs.add((a, b))
    pairs_list = sorted(pairs)
    outliers = set(rng.choice(len(pairs_list), n_outliers, replace=False).tolist())
    lines = []
    for e, (a, b) in enumerate(pairs_list):
        i, j = ids[a], ids[b]
        rel = R[j] @ R[i].T  # cam_j_from_cam_i
        rel = Q.to_matrix(Q.random(rng=rng)) if e in outliers else \
            Q.to_matrix(Q.from_rotvec(rng.normal(scale=np.deg2rad(noise_deg), size=3))) @ rel
        stored = rel.T  # 1DSfM: R_i R_jᵀ
        lines.append(" ".join([str(i), str(j), *(f"{v:.9g}" for v in stored.ravel()), "0.6 0 0.8"]))
    p = folder / name
    p.write_text("\n".join(lines) + "\n")
    return p, R, len(pairs_list)


def errors_deg(names: list[str], q_wxyz: np.ndarray, R: dict[int, np.ndarray], ref_name: str) -> np.ndarray:
    """Angle between each written cam_from_world (world = the reference camera) and the truth R_i R_refᵀ."""
    R_ref = R[int(ref_name)]
    truth = Q.from_matrix(np.stack([R[int(nm)] @ R_ref.T for nm in names]))
    return np.rad2deg(Q.angle_between(q_wxyz, truth))


# ---------------------------------------------------------------------------------------------- help
def test_graph_is_registered_and_has_help_with_an_example():
    assert _COMMANDS["graph"] == ("posekit.cli.graph", "graph",
                                  "Rotation averaging: absolute camera rotations from a view graph.")
    result = CliRunner().invoke(cli, ["graph", "--help"])
    assert result.exit_code == 0, result.output
    assert "Example" in result.output and "posekit graph EGs.txt -o rotations.json" in result.output
    assert "cam_from_world" in result.output and "--no-cc" in result.output


# ---------------------------------------------------------------------------------------------- end to end
def test_graph_json_output_matches_truth_up_to_the_gauge(tmp_path, capsys):
    egs, R, n_edges = make_graph(tmp_path)
    out = tmp_path / "rot.json"
    code, stdout, stderr = run_main(["graph", str(egs), "-o", str(out), "--json"], capsys)
    assert code == 0, stderr
    doc = json.loads(out.read_text(encoding="utf-8"))
    conv = doc["convention"]
    assert conv["quaternion"] == "wxyz" and conv["direction"] == "cam_from_world"
    ref = conv["reference"]["name"]
    assert conv["world"] == f"the camera frame of image {ref!r} (id {int(ref)})"
    images = doc["images"]
    assert [im["name"] for im in images] == [str(3 * k + 1) for k in range(N_NODES)]
    assert [im["id"] for im in images] == [3 * k + 1 for k in range(N_NODES)]
    assert all(im["solved"] for im in images)
    q = np.array([im["q_wxyz"] for im in images])
    assert (q[:, 0] >= 0).all()
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    err = errors_deg([im["name"] for im in images], q, R, ref)
    assert np.median(err) < 0.3 and err.max() < 1.5  # 0.3° edge noise, 8 outliers of 300 edges
    assert err[[im["name"] for im in images].index(ref)] < 1e-6  # the reference camera is the world
    # the transposed reading would not fit
    flipped = Q.from_matrix(np.stack([R[int(im["name"])].T @ R[int(ref)] for im in images]))
    assert np.median(np.rad2deg(Q.angle_between(q, flipped))) > 10

    d = json.loads(stdout)
    assert stdout.count("\n") == 1  # exactly one JSON object on one line
    assert {"input", "output", "nodes", "solved_nodes", "edges", "inliers", "residual_deg", "components",
            "iterations", "converged", "seconds"} <= set(d)
    assert d["input"] == str(egs) and d["output"] == str(out) and d["format"] == "1dsfm"
    assert d["nodes"] == N_NODES and d["solved_nodes"] == N_NODES and d["edges"] == n_edges
    assert d["components"] == [N_NODES] and d["reference"] == ref and d["skipped"] == {}
    assert n_edges - 40 <= d["inliers"] <= n_edges - 8  # the 8 outliers are out, most of the rest in
    r = d["residual_deg"]
    assert 0 < r["median"] <= r["p90"] <= r["max"] < 3.0 and r["median"] < 0.6
    assert isinstance(d["iterations"], int) and isinstance(d["converged"], bool) and d["seconds"] > 0
    assert "rotation averaging" not in stderr  # small graph (and --json): no progress bar


def test_graph_csv_output_and_human_summary(tmp_path, capsys):
    egs, R, n_edges = make_graph(tmp_path, seed=1)
    (tmp_path / "cc.txt").write_text("".join(f"{3 * k + 1}\n" for k in range(N_NODES) if k != 5))
    out = tmp_path / "rot.csv"
    code, stdout, stderr = run_main(["graph", str(egs), "-o", str(out), "--no-cc", "-q"], capsys)
    assert code == 0, stderr
    rows = list(csv.reader(out.read_text(encoding="utf-8").splitlines()))
    assert rows[0] == ["name", "id", "qw", "qx", "qy", "qz"] and len(rows) == N_NODES + 1  # --no-cc: all nodes
    names = [r[0] for r in rows[1:]]
    q = np.array([[float(v) for v in r[2:]] for r in rows[1:]])
    ref = names[int(np.argmin(Q.angle(q)))]  # the reference camera is the identity
    assert np.median(errors_deg(names, q, R, ref)) < 0.3
    assert stdout.startswith(f"graph: {N_NODES} nodes ({N_NODES} solved), {n_edges} edges, ")
    assert "inlier residuals [deg]: median " in stdout and "wrote " + str(out) in stdout
    assert stderr == ""
    # with the cc.txt beside it (the default), node 16 and its edges are left out
    code, stdout, stderr = run_main(["graph", str(egs), "-o", str(out), "--json"], capsys)
    d = json.loads(stdout)
    assert code == 0 and d["nodes"] == N_NODES - 1 and d["skipped"]["outside_cc"] > 0
    assert "16" not in [r[0] for r in csv.reader(out.read_text(encoding="utf-8").splitlines())]


def test_graph_colmap_database(tmp_path, capsys):
    import pycolmap  # a dependency: a missing one fails the test
    rng = np.random.default_rng(2)
    R = {k: Q.to_matrix(Q.random(rng=rng)) for k in range(1, 5)}
    db_path = tmp_path / "database.db"
    db = pycolmap.Database.open(str(db_path))
    cid = db.write_camera(pycolmap.Camera.create_from_model_name(1, "SIMPLE_PINHOLE", 500.0, 640, 480))
    for k in range(1, 5):
        db.write_image(pycolmap.Image(name=f"frame_{k}.png", camera_id=cid))
    for (i, j), n_in in {(1, 2): 50, (2, 3): 40, (3, 4): 30, (1, 4): 20, (1, 3): 60}.items():
        g = pycolmap.TwoViewGeometry()
        g.config = pycolmap.TwoViewGeometryConfiguration.CALIBRATED
        g.cam2_from_cam1 = pycolmap.Rigid3d(pycolmap.Rotation3d(Q.to_xyzw(Q.from_matrix(R[j] @ R[i].T))),
                                            np.array([0.0, 0.6, 0.8]))
        g.inlier_matches = np.column_stack([np.arange(n_in)] * 2).astype(np.uint32)
        db.write_two_view_geometry(i, j, g)
    g = pycolmap.TwoViewGeometry()
    g.config = pycolmap.TwoViewGeometryConfiguration.PANORAMIC  # no pose: skipped
    g.inlier_matches = np.zeros((5, 2), dtype=np.uint32)
    db.write_two_view_geometry(2, 4, g)
    db.close()
    out = tmp_path / "rot.json"
    code, stdout, stderr = run_main(["graph", str(db_path), "-o", str(out), "--json"], capsys)
    assert code == 0, stderr
    d = json.loads(stdout)
    assert d["format"] == "colmap-db" and d["nodes"] == 4 and d["edges"] == 5 and d["skipped"] == {"no_pose": 1}
    doc = json.loads(out.read_text(encoding="utf-8"))
    names = [im["name"] for im in doc["images"]]
    assert names == [f"frame_{k}.png" for k in range(1, 5)] and [im["id"] for im in doc["images"]] == [1, 2, 3, 4]
    ref_id = doc["convention"]["reference"]["id"]
    q = np.array([im["q_wxyz"] for im in doc["images"]])
    truth = Q.from_matrix(np.stack([R[k] @ R[ref_id].T for k in range(1, 5)]))
    assert np.rad2deg(Q.angle_between(q, truth)).max() < 1e-4  # exact relative rotations: exact answer
    # --min-inliers leaves out the 20-match pair
    code, stdout, _ = run_main(["graph", str(db_path), "-o", str(out), "--json", "--min-inliers", "25"], capsys)
    assert code == 0 and json.loads(stdout)["edges"] == 4
    assert json.loads(stdout)["skipped"] == {"no_pose": 1, "few_inliers": 1}


# ---------------------------------------------------------------------------------------------- stand-in solver
class StandInWarning(UserWarning):
    """posekit.graph's GraphWarning, as the stand-in raises it."""


StandInWarning.__module__ = "posekit.graph"


def _stand_in(monkeypatch, with_progress: bool, calls: dict) -> None:
    """Replace posekit.graph by a module whose rotation_graph records its call; with_progress: the new result
    (progress=, solved, component_sizes, ref_node), else the older one (none of those)."""

    def finish(edges, relative_quats, weights, n_nodes):
        calls.update(n_nodes=n_nodes, n_edges=len(edges), weights=weights)
        q = np.tile([1.0, 0.0, 0.0, 0.0], (n_nodes, 1))
        res = dict(cam_from_ref=q, residuals_rad=np.full(len(edges), 0.01), inlier_mask=np.ones(len(edges), bool),
                   iterations=7, converged=True)
        if with_progress:
            warnings.warn(StandInWarning("view graph is not connected: components of 101, 1 nodes"), stacklevel=2)
            solved = np.ones(n_nodes, dtype=bool)
            solved[-1] = False
            q[-1] = np.nan
            res.update(solved=solved, component_sizes=(n_nodes - 1, 1), ref_node=1)
        return types.SimpleNamespace(**res)

    if with_progress:
        def rotation_graph(edges, relative_quats, weights=None, n_nodes=None, *, progress=None):
            calls["progress"] = progress
            if progress is not None:
                for it in range(3):
                    progress("robust", it)
            return finish(edges, relative_quats, weights, n_nodes)
    else:
        def rotation_graph(edges, relative_quats, weights=None, n_nodes=None):  # type: ignore[misc]
            return finish(edges, relative_quats, weights, n_nodes)

    module = types.ModuleType("posekit.graph")
    module.rotation_graph = rotation_graph  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "posekit.graph", module)


def test_graph_progress_bar_and_unsolved_nodes(tmp_path, capsys, monkeypatch):
    calls: dict = {}
    _stand_in(monkeypatch, True, calls)
    egs, _, n_edges = make_graph(tmp_path, n=102, extra=5000, n_outliers=0)  # > 5,000 edges: a bar
    assert n_edges > 5000
    out = tmp_path / "rot.json"
    code, stdout, stderr = run_main(["graph", str(egs), "-o", str(out)], capsys)
    assert code == 0, stderr
    assert callable(calls["progress"]) and "rotation averaging (robust)" in stderr
    assert calls["n_nodes"] == 102 and calls["n_edges"] == n_edges and calls["weights"] is None
    doc = json.loads(out.read_text(encoding="utf-8"))
    assert doc["images"][-1] == {"name": str(3 * 101 + 1), "id": 304, "q_wxyz": None, "solved": False}
    assert doc["convention"]["reference"] == {"name": "4", "id": 4}  # ref_node 1
    assert "components: 2 (101, 1)" in stdout and "(101 solved)" in stdout
    warned = [ln for ln in stderr.splitlines() if "warning" in ln]  # posekit's warning: one line, the CLI's way
    assert warned == ["posekit graph: warning: view graph is not connected: components of 101, 1 nodes"]
    for flag in ("-q", "--json"):
        calls.clear()
        code, stdout, stderr = run_main(["graph", str(egs), "-o", str(out), flag], capsys)
        assert code == 0 and calls["progress"] is None and "rotation averaging" not in stderr
    d = json.loads(stdout)
    assert d["solved_nodes"] == 101 and d["components"] == [101, 1] and d["reference"] == "4"
    assert d["residual_deg"]["median"] == pytest.approx(np.rad2deg(0.01))


def test_graph_older_solver_without_progress_or_new_fields(tmp_path, capsys, monkeypatch):
    calls: dict = {}
    _stand_in(monkeypatch, False, calls)
    egs, _, n_edges = make_graph(tmp_path, n=102, extra=5000, n_outliers=0)
    out = tmp_path / "rot.csv"
    code, stdout, stderr = run_main(["graph", str(egs), "-o", str(out), "--json"], capsys)
    assert code == 0, stderr
    d = json.loads(stdout)
    assert d["solved_nodes"] == 102 and d["components"] == [102] and d["reference"] == "1"
    assert d["supported_nodes"] is None and d["iterations"] == 7
    code, stdout, stderr = run_main(["graph", str(egs), "-o", str(out)], capsys)  # a big graph: no bar to drive
    assert code == 0 and stderr == ""


# ---------------------------------------------------------------------------------------------- errors
def _one_error_line(code: int, stderr: str) -> str:
    assert code == 2
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("posekit graph: error: ")
    return lines[0]


def test_graph_bad_input_exits_2_with_one_line(tmp_path, capsys):
    out = tmp_path / "rot.json"
    code, _, err = run_main(["graph", str(tmp_path / "missing.txt"), "-o", str(out)], capsys)
    assert "missing.txt: no such file" in _one_error_line(code, err)
    egs, _, _ = make_graph(tmp_path, seed=3)
    lines = egs.read_text().splitlines()
    lines[6] = lines[6].rsplit(" ", 1)[0]  # 13 fields on line 7
    bad = tmp_path / "bad.txt"
    bad.write_text("\n".join(lines) + "\n")
    out.write_text("keep me\n")
    code, _, err = run_main(["graph", str(bad), "-o", str(out), "--json"], capsys)
    assert f"{bad}:7: expected 14 values" in _one_error_line(code, err)
    assert out.read_text() == "keep me\n"  # a failed run leaves the old output
    blob = tmp_path / "blob.bin"
    blob.write_bytes(b"\x00\xff\x00")
    code, _, err = run_main(["graph", str(blob), "-o", str(out)], capsys)
    assert "unknown view graph format" in _one_error_line(code, err)
    code, _, err = run_main(["graph", str(egs), "-o", str(tmp_path / "none" / "r.json")], capsys)
    assert "output folder" in _one_error_line(code, err)
    code, _, err = run_main(["graph", str(egs), "-o", str(out), "--format", "colmap-db"], capsys)
    assert "not a COLMAP database" in _one_error_line(code, err)
    code, _, err = run_main(["graph", str(egs), "-o", str(out), "--min-inliers", "5"], capsys)
    assert "--min-inliers: applies to COLMAP databases" in _one_error_line(code, err)
    code, _, err = run_main(["graph", str(egs), "-o", str(out), "--cc", str(tmp_path / "nocc.txt")], capsys)
    assert "nocc.txt: no such file" in _one_error_line(code, err)
    assert out.read_text() == "keep me\n"


def test_graph_refuses_output_equal_to_input(tmp_path, capsys, monkeypatch):
    egs, _, _ = make_graph(tmp_path, seed=4)
    before = egs.read_bytes()
    monkeypatch.chdir(tmp_path)
    for target in (str(egs), "EGs.txt", "./EGs.txt"):
        code, _, err = run_main(["graph", "EGs.txt", "-o", target], capsys)
        assert "output is the same file as the input" in _one_error_line(code, err)
    cc = tmp_path / "cc.txt"
    cc.write_text("1\n4\n")
    code, _, err = run_main(["graph", "EGs.txt", "--cc", "cc.txt", "-o", "cc.txt"], capsys)
    assert "same file as the input" in _one_error_line(code, err)
    code, _, err = run_main(["graph", "EGs.txt", "-o", "cc.txt"], capsys)  # the cc.txt read by default
    assert "same file as the input" in _one_error_line(code, err)
    assert egs.read_bytes() == before and cc.read_text() == "1\n4\n"


def test_graph_usage_errors(tmp_path, capsys):
    egs, _, _ = make_graph(tmp_path, seed=5)
    code, _, err = run_main(["graph", str(egs), "-o", "x.json", "--cc", "a.txt", "--no-cc"], capsys)
    assert code == 2 and "--cc and --no-cc exclude each other" in err
    code, _, err = run_main(["graph", str(egs), "-o", "x.json", "--format", "bundler"], capsys)
    assert code == 2 and "bundler" in err
    code, _, err = run_main(["graph", str(egs)], capsys)
    assert code == 2 and "-o" in err
