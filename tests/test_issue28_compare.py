"""Issue 28, results and comparison: ``posekit eval --save-results`` (.json / .npz), ``posekit compare`` (markdown,
CSV, LaTeX; grouping by label; box / violin plots to PNG, PDF, SVG), and the README's "Results for a paper"."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import re
import shlex
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run_main

from posekit.cli import main
from posekit.errors import PosekitError
from posekit.results import compare_table, load_results

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data"
GT, EST = DATA / "freiburg1_xyz-groundtruth.txt", DATA / "freiburg1_xyz-rgbdslam.txt"
DRIVE_GT, ODOM_A, ODOM_B = (DATA / "drive-gt.kitti.txt", DATA / "drive-odom_a.kitti.txt",
                            DATA / "drive-odom_b.kitti.txt")


def _posekit(argv: list[str]) -> tuple[int, str]:
    """posekit in-process (its exit code, stdout): faster than a subprocess per command."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()) as err:
        try:
            main(argv)
            code = 0
        except SystemExit as exc:
            code = int(exc.code or 0)
    assert code == 0, f"{argv}\n{err.getvalue()[-2000:]}"
    return code, out.getvalue()


def _eval(capsys, *args: object) -> dict:
    code, out, err = run_main(["eval", *map(str, args), "--json"], capsys)
    assert code == 0, err
    return json.loads(out)


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """Two estimates of the drive (KITTI, segments) and the TUM pair twice as trials of one label."""
    tmp = tmp_path_factory.mktemp("res")
    files = {}
    for name, est in (("a", ODOM_A), ("b", ODOM_B)):
        _posekit(["eval", str(est), str(DRIVE_GT), "--kitti", "--segments", "100,200", "--save-results",
                  str(tmp / f"{name}.json")])
        files[name] = tmp / f"{name}.json"
    for name, align, suffix in (("t1", "se3", "json"), ("t2", "sim3", "npz")):
        _posekit(["eval", str(EST), str(GT), "--align", align, "--label", "RGBD-SLAM", "--save-results",
                  str(tmp / f"{name}.{suffix}")])
        files[name] = tmp / f"{name}.{suffix}"
    return files


# ---------------------------------------------------------------------------------------------- saved results
def test_saved_results_keep_what_a_table_needs(saved, capsys):
    doc = json.loads(saved["a"].read_text())
    assert doc["posekit_results"] == 1 and doc["label"] is None
    assert doc["estimate"].endswith("drive-odom_a.kitti.txt") and doc["reference"].endswith("drive-gt.kitti.txt")
    assert doc["options"]["kitti"] is True and doc["options"]["segments"] == "100,200"
    assert set(doc["alignment"]) == {"method", "rotation", "translation", "scale", "frames"}
    full = {"rmse", "mean", "median", "std", "min", "max", "sse"}
    assert set(doc["metrics"]["ape"]["trans_m"]) == full and set(doc["metrics"]["rpe"]["rot_deg"]) == full
    ape = doc["errors"]["ape"]
    assert len(ape["trans_m"]) == len(ape["timestamps"]) == len(ape["distance_m"]) == 600
    gt = np.loadtxt(DRIVE_GT).reshape(-1, 3, 4)[:, :, 3]
    dist = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(gt, axis=0), axis=1))])
    assert ape["distance_m"] == pytest.approx(dist, abs=1e-6)
    # the saved per-pair errors reproduce the saved statistics and eval --json
    e = np.array(ape["trans_m"])
    assert np.sqrt(np.mean(e**2)) == pytest.approx(doc["metrics"]["ape"]["trans_m"]["rmse"], rel=1e-12)
    assert np.sum(e**2) == pytest.approx(doc["metrics"]["ape"]["trans_m"]["sse"], rel=1e-12)
    js = _eval(capsys, ODOM_A, DRIVE_GT, "--kitti", "--segments", "100,200")
    assert js["kitti"] == doc["metrics"]["kitti"]
    k = doc["errors"]["kitti"]
    assert np.mean(k["trans_pct"]) == pytest.approx(js["kitti"]["trans_pct"], rel=1e-12)
    assert len(k["first_frame"]) == js["kitti"]["segments"]
    assert set(doc["errors"]["segments"]) == {"100", "200"}
    assert len(doc["errors"]["rpe"]["pairs"]) == js["rpe_pairs"]


def test_npz_and_json_load_the_same(saved, tmp_path, capsys):
    for suffix in ("json", "npz"):
        code, _, err = run_main(["eval", str(EST), str(GT), "--align", "sim3", "--segments", "--label", "X",
                                 "--save-results", str(tmp_path / f"r.{suffix}")], capsys)
        assert code == 0, err
    a, b = load_results(tmp_path / "r.json"), load_results(tmp_path / "r.npz")
    assert a.label == b.label == "X" and a.doc["metrics"] == b.doc["metrics"]
    for metric in ("ape", "rpe"):
        for key, arr in a.errors[metric].items():
            assert np.array_equal(np.asarray(arr), b.errors[metric][key]), (metric, key)
    assert set(a.errors["segments"]) == set(b.errors["segments"])
    for L, cols in a.errors["segments"].items():
        assert np.array_equal(np.asarray(cols["yaw_deg"]), b.errors["segments"][L]["yaw_deg"])


def test_save_results_refusals(tmp_path, capsys):
    code, _, err = run_main(["eval", str(EST), str(GT), "--save-results", str(tmp_path / "r.txt")], capsys)
    assert code == 2 and "a results file must end in .json or .npz, got '.txt'" in err
    code, _, err = run_main(["eval", str(EST), str(GT), "--label", "x"], capsys)
    assert code == 2 and "--label: names the run in --save-results FILE" in err
    code, _, err = run_main(["eval", str(EST), "--ref", str(GT), "--kitti"], capsys)
    assert code == 2 and "--kitti: evaluates one pair (not in a batch yet)" in err
    (tmp_path / "keep.json").write_text("{}")
    code, _, err = run_main(["eval", str(EST), str(tmp_path / "nope.txt"), "--save-results",
                             str(tmp_path / "keep.json")], capsys)
    assert code == 2 and (tmp_path / "keep.json").read_text() == "{}"  # a failed run leaves the file as it was


def test_load_results_refusals(tmp_path):
    with pytest.raises(PosekitError, match="no such results file"):
        load_results(tmp_path / "missing.json")
    (tmp_path / "x.json").write_text('{"pairs": 3}')
    with pytest.raises(PosekitError, match="not a posekit results file \\(no 'posekit_results' key\\)"):
        load_results(tmp_path / "x.json")
    (tmp_path / "v.json").write_text('{"posekit_results": 9, "metrics": {}, "errors": {}}')
    with pytest.raises(PosekitError, match="results format version 9, this posekit reads 1"):
        load_results(tmp_path / "v.json")
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(PosekitError, match="bad.npz: not a posekit results file"):
        load_results(tmp_path / "bad.npz")


# ---------------------------------------------------------------------------------------------- compare
def test_compare_markdown_names_both(saved, capsys):
    code, out, err = run_main(["compare", str(saved["a"]), str(saved["b"]), "--format", "markdown"], capsys)
    assert code == 0, err
    lines = out.strip().splitlines()
    assert len(lines) == 4 and lines[0].startswith("| label | runs | APE trans rmse [m] |")
    assert lines[2].startswith("| a | 1 |") and lines[3].startswith("| b | 1 |")
    assert "KITTI trans [%]" in lines[0] and "seg 100 m trans rmse [%]" in lines[0]
    ka = json.loads(saved["a"].read_text())["metrics"]["kitti"]["trans_pct"]
    cells = [c.strip() for c in lines[2].strip("|").split("|")]
    head = [c.strip() for c in lines[0].strip("|").split("|")]
    assert float(cells[head.index("KITTI trans [%]")]) == pytest.approx(ka, rel=1e-3)


def test_compare_groups_trials_by_label(saved, capsys):
    runs = [load_results(saved[k]) for k in ("a", "t1", "t2")]
    md = compare_table(runs, "markdown")
    row = next(ln for ln in md.splitlines() if ln.startswith("| RGBD-SLAM |"))
    vals = [json.loads(saved["t1"].read_text())["metrics"]["ape"]["trans_m"]["rmse"],
            load_results(saved["t2"]).metrics["ape"]["trans_m"]["rmse"]]
    m, s = np.mean(vals), np.std(vals)
    cell = [c.strip() for c in row.strip("|").split("|")][2]
    want = f"{m:.4g} ± {s:.4g}, {np.median(vals):.4g} ({min(vals):.4g}, {max(vals):.4g})"
    assert cell == want and row.split("|")[2].strip() == "2"
    # CSV: mean, std, median, min, max per metric
    rows = list(csv.DictReader(io.StringIO(compare_table(runs, "csv"))))
    r = next(r for r in rows if r["label"] == "RGBD-SLAM")
    assert float(r["APE trans rmse [m] mean"]) == pytest.approx(m, rel=1e-12)
    assert float(r["APE trans rmse [m] std"]) == pytest.approx(s, rel=1e-12)
    assert float(r["APE trans rmse [m] max"]) == max(vals)
    a = next(r for r in rows if r["label"] == "a")
    assert a["runs"] == "1" and float(a["KITTI trans [%] std"]) == 0.0
    assert r["KITTI trans [%] mean"] == ""  # the TUM runs have no KITTI figures
    # --stat median takes the runs' medians
    med = compare_table(runs, "csv", stat="median")
    assert "APE trans median [m] mean" in med


def test_compare_latex(saved, capsys):
    code, out, err = run_main(["compare", str(saved["t1"]), str(saved["t2"]), str(saved["a"]), "--format",
                               "latex", "--digits", "3"], capsys)
    assert code == 0, err
    assert out.startswith("\\begin{tabular}{lr") and out.rstrip().endswith("\\end{tabular}")
    assert "$\\pm$" in out and "KITTI trans [\\%]" in out and "RGBD-SLAM & 2 &" in out
    body = [ln for ln in out.splitlines() if ln.endswith("\\\\")]
    assert len({ln.count("&") for ln in body}) == 1  # every row has every column


@pytest.mark.parametrize("suffix,magic", [(".pdf", b"%PDF-"), (".svg", b"<?xml"), (".png", b"\x89PNG")])
def test_compare_plot_by_extension(saved, tmp_path, capsys, suffix, magic):
    out = tmp_path / f"box{suffix}"
    code, _, err = run_main(["compare", str(saved["a"]), str(saved["b"]), str(saved["t1"]), "--plot", str(out)],
                            capsys)
    assert code == 0, err
    data = out.read_bytes()
    assert data.startswith(magic) and len(data) > 5000
    if suffix == ".svg":  # per segment length panels for the KITTI and segments results
        text = data.decode()
        assert "KITTI translation [%]" in text and "segment length [m]" in text and "violin" in text


def test_compare_refusals(saved, tmp_path, capsys):
    code, _, err = run_main(["compare", str(saved["a"]), "--plot", str(tmp_path / "x.jpg")], capsys)
    assert code == 2 and "a figure must end in .png or .pdf or .svg, got '.jpg'" in err
    code, _, err = run_main(["compare", str(tmp_path / "none.json")], capsys)
    assert code == 2 and "no such results file" in err
    code, _, err = run_main(["compare", str(saved["a"]), "-o", str(saved["a"])], capsys)
    assert code == 2
    with pytest.raises(PosekitError, match="format: expected one of markdown, csv, latex, got 'html'"):
        compare_table([load_results(saved["a"])], "html")


def test_compare_writes_the_table_to_a_file(saved, tmp_path, capsys):
    code, out, err = run_main(["compare", str(saved["a"]), str(saved["b"]), "--format", "csv", "-o",
                               str(tmp_path / "t.csv")], capsys)
    assert code == 0 and out == ""
    assert (tmp_path / "t.csv").read_text().splitlines()[0].startswith("label,runs,")


# ---------------------------------------------------------------------------------------------- README
def _section() -> str:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    m = re.search(r"## Results for a paper\n(.*?)\n## ", readme, re.S)
    assert m, "the README has no 'Results for a paper' section"
    return m.group(1)


def test_readme_results_for_a_paper_runs(tmp_path, monkeypatch):
    section = _section()
    lines = [ln for b in re.findall(r"```bash\n(.*?)```", section, re.S) for ln in b.splitlines() if ln.strip()]
    text = " ".join(lines)
    assert "--kitti" in text and "--align posyaw" in text and "posekit compare" in text and "box.pdf" in text
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "data").symlink_to(DATA)
    monkeypatch.chdir(tmp_path)
    outs = []
    for line in lines:
        argv = shlex.split(line, comments=True)
        assert argv[0] == "posekit", line
        outs.append(_posekit(argv[1:])[1])
    assert (tmp_path / "box.pdf").read_bytes().startswith(b"%PDF-")
    table = next(o for line, o in zip(lines, outs, strict=True) if "compare" in line and "markdown" in line)
    assert "| odometry A |" in table and "| odometry B |" in table
    # the figures the prose states are today's
    prose = " ".join(section.split())
    m = re.search(r"odometry A's KITTI error is ([\d.]+) % and ([\d.]+) deg/100 m, odometry B's ([\d.]+) % and "
                  r"([\d.]+) deg/100 m", prose)
    assert m, "the section no longer states the KITTI figures"
    kitti_line = next(o for line, o in zip(lines, outs, strict=True) if "--kitti --json" in line)
    k = json.loads(kitti_line)["kitti"]
    assert f"{k['trans_pct']:.2f}" == m.group(1) and f"{k['rot_deg_per_100m']:.3f}" == m.group(2)
    b = load_results(tmp_path / "odom_b.npz").metrics["kitti"]
    assert f"{b['trans_pct']:.2f}" == m.group(3) and f"{b['rot_deg_per_100m']:.3f}" == m.group(4)
