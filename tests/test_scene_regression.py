"""Regression bar on the committed synthetic scenes: render (reduced), estimate, compare with ground truth.

Bounds come from ``synthetic_data/golden/regression.json``: the figures measured when it was written, each with an
honest margin (``bound = max(1.5 × measured, measured + slack)``). Regenerate it (after a deliberate change) with::

    PYTHONPATH=. python tests/test_scene_regression.py --write-golden

The measured figures are attached to each test with ``record_property`` (``--junitxml``) and printed (``-s``).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

DATA = Path(__file__).resolve().parents[1] / "synthetic_data"
GOLDEN = DATA / "golden" / "regression.json"
COMMAND = "PYTHONPATH=. python tests/test_scene_regression.py --write-golden"

# how each committed scene is rendered for the tests (small enough for CI)
SCENES: dict[str, dict[str, Any]] = {
    "charuco_default": {"spec": "charuco_default.json", "size": None, "frames": 16, "method": "charuco"},
    "charuco_hard": {"spec": "charuco_hard.json", "size": None, "frames": 16, "method": "charuco"},
    "textured_room": {"spec": "textured_room.json", "size": [320, 240], "frames": 16, "method": "features"},
}

# metric -> (kind, absolute slack): "max" metrics must stay below their bound, "min" above
METRICS = {
    "median_rotation_deg": ("max", 0.005),
    "p90_rotation_deg": ("max", 0.01),
    "median_position_mm": ("max", 0.1),
    "plain_median_rotation_deg": ("max", 0.01),
    "median_rms_px": ("max", 0.05),
    "max_colmap_rotation_deg": ("max", 0.001),
    "n_estimated": ("min", 1),
    "graph_median_deg": ("max", 0.1),
    "graph_max_deg": ("max", 0.2),
}


def measure(name: str, workdir: Path) -> dict[str, Any]:
    """Render scene ``name`` as configured in SCENES into ``workdir`` and measure the estimate against truth."""
    import cv2

    from posekit import quat as Q
    from posekit.estimate import from_scene, read_image
    from posekit.estimate._geometry import normalised_errors, rotation_errors
    from posekit.estimate.charuco import plain_opencv_pose
    from posekit.synth import read_scene, render_scene
    from posekit.synth.targets import make_board

    cfg = SCENES[name]
    size = tuple(cfg["size"]) if cfg["size"] else None
    folder = render_scene(DATA / cfg["spec"], workdir / name, size=size, frames=cfg["frames"])
    scene = read_scene(folder)
    gt = scene.groundtruth
    result = from_scene(folder, method=cfg["method"])
    out: dict[str, Any] = {"n_frames": len(scene.frames), "n_estimated": result.n_estimated,
                           "n_disagreements": len(result.disagreements)}
    if cfg["method"] == "charuco":
        err = rotation_errors(result.trajectory, gt)
        idx = [scene.names.index(n) for n in result.trajectory.names]
        pos = np.linalg.norm(result.trajectory.positions - gt.positions[idx], axis=1) * 1000
        board = make_board(scene.target)
        plain = []
        for i in range(len(scene.frames)):
            o = plain_opencv_pose(read_image(scene, i), board, scene.camera.K, scene.camera.dist)
            if o is not None:
                R, _ = cv2.Rodrigues(o[0])
                plain.append(float(np.degrees(Q.angle_between(Q.from_matrix(R.T), gt.quats[i]))))
        nees = normalised_errors(result.trajectory, gt)
        out.update(
            median_rotation_deg=float(np.median(err)),
            p90_rotation_deg=float(np.percentile(err, 90)),
            median_position_mm=float(np.median(pos)),
            plain_median_rotation_deg=float(np.median(plain)),
            plain_n=len(plain),
            nees_mean=float(nees.mean()),
            median_rms_px=float(np.median(result.trajectory.extras["rms_reprojection_px"])),
            max_colmap_rotation_deg=float(max(f.colmap_rotation_deg for f in result.frames if f.ok)),
            median_colmap_cov_ratio=float(np.median([f.colmap_cov_ratio for f in result.frames if f.ok])),
            failures=dict(result.failures),
        )
    else:
        err = rotation_errors(result.trajectory, gt, align=True)
        chain = rotation_errors(result.chained, gt, align=True)
        out.update(
            graph_median_deg=float(np.median(err)),
            graph_max_deg=float(np.max(err)),
            chained_median_deg=float(np.median(chain)),
            chained_max_deg=float(np.max(chain)),
            n_chained=len(result.chained),
            n_pairs_used=int(sum(p["used"] for p in result.pairs)),
            failures=dict(result.failures),
        )
    return out


def bounds_for(measured: dict[str, Any]) -> dict[str, float]:
    b: dict[str, float] = {}
    for key, (kind, slack) in METRICS.items():
        if key not in measured:
            continue
        m = measured[key]
        b[key] = round(max(1.5 * m, m + slack), 4) if kind == "max" else max(0, m - slack)
    return b


def write_golden(workdir: Path) -> dict[str, Any]:
    import cv2
    import pycolmap

    import posekit

    doc: dict[str, Any] = {
        "generated_by": COMMAND,
        "versions": {"posekit": posekit.__version__, "opencv": cv2.__version__, "pycolmap": pycolmap.__version__},
        "margin": "bound = max(1.5 x measured, measured + slack) for errors; n_estimated >= measured - 1",
        "scenes": {},
    }
    for name, cfg in SCENES.items():
        from posekit.synth import load_spec

        m = measure(name, workdir)
        doc["scenes"][name] = {**cfg, "seed": load_spec(DATA / cfg["spec"]).seed, "measured": m,
                               "bounds": bounds_for(m)}
    GOLDEN.parent.mkdir(exist_ok=True)
    GOLDEN.write_text(json.dumps(doc, indent=2, sort_keys=False) + "\n")
    return doc


# ---------------------------------------------------------------------------------------------- tests
@pytest.fixture(scope="module")
def golden() -> dict[str, Any]:
    return json.loads(GOLDEN.read_text())


@pytest.fixture(scope="module")
def measured(tmp_path_factory):
    cache: dict[str, dict[str, Any]] = {}
    root = tmp_path_factory.mktemp("regression")

    def get(name: str) -> dict[str, Any]:
        if name not in cache:
            cache[name] = measure(name, root)
        return cache[name]

    return get


def _report(record_property, name: str, m: dict[str, Any]) -> str:
    figures = {k: (round(v, 5) if isinstance(v, float) else v) for k, v in m.items() if k != "failures"}
    for k, v in figures.items():
        record_property(f"{name}.{k}", v)
    text = f"{name}: " + ", ".join(f"{k}={v}" for k, v in figures.items())
    print(text)
    return text


def test_golden_file_matches_the_scene_table(golden):
    assert golden["generated_by"] == COMMAND
    assert set(golden["scenes"]) == set(SCENES)
    for name, cfg in SCENES.items():
        g = golden["scenes"][name]
        assert {k: g[k] for k in cfg} == cfg, f"{name}: SCENES and the golden file disagree; rerun {COMMAND}"


@pytest.mark.parametrize("name", list(SCENES))
def test_scene_within_golden_bounds(name, golden, measured, record_property):
    m = measured(name)
    text = _report(record_property, name, m)
    bounds = golden["scenes"][name]["bounds"]
    assert bounds, name
    for key, bound in bounds.items():
        kind = METRICS[key][0]
        if kind == "max":
            assert m[key] <= bound, f"{key} = {m[key]:.5g} > bound {bound} ({text})"
        else:
            assert m[key] >= bound, f"{key} = {m[key]} < bound {bound} ({text})"


@pytest.mark.parametrize("name", ["charuco_default", "charuco_hard"])
def test_charuco_at_least_as_good_as_plain_opencv(name, measured):
    m = measured(name)
    assert m["median_rotation_deg"] <= m["plain_median_rotation_deg"], (
        f"{name}: ours {m['median_rotation_deg']:.4f} deg vs plain CharucoDetector+SQPnP+LM "
        f"{m['plain_median_rotation_deg']:.4f} deg"
    )
    assert m["n_estimated"] >= m["plain_n"]


def test_charuco_default_targets(measured):
    m = measured("charuco_default")
    assert m["n_estimated"] == m["n_frames"] == 16
    assert m["median_rotation_deg"] < 0.05, m
    assert 0.5 < m["nees_mean"] < 2.0, f"normalised error {m['nees_mean']:.2f}: covariance inconsistent"
    assert m["n_disagreements"] == 0 and m["max_colmap_rotation_deg"] < 0.01
    assert abs(m["median_colmap_cov_ratio"] - 1) < 0.05, "our rotation covariance and pycolmap's differ"


def test_charuco_hard_reports_lost_board(measured):
    m = measured("charuco_hard")
    assert m["failures"], "the hard scene takes the board out of the image"
    reasons = list(m["failures"].values())
    assert all(r.startswith(("board not found", "too few corners")) for r in reasons), reasons
    assert any(r.startswith("board not found") for r in reasons), "some frames do not show the board at all"
    assert m["n_estimated"] + len(m["failures"]) == m["n_frames"]
    assert m["median_rotation_deg"] < 0.1
    assert 0.5 < m["nees_mean"] < 3.0, m["nees_mean"]


def test_textured_room_targets(measured):
    m = measured("textured_room")
    assert m["n_estimated"] == m["n_frames"]
    assert m["graph_median_deg"] < 0.5, m
    assert m["graph_median_deg"] < m["chained_median_deg"], (
        f"rotation graph {m['graph_median_deg']:.3f} deg should beat chaining {m['chained_median_deg']:.3f} deg"
    )


if __name__ == "__main__":  # pragma: no cover - regenerates the golden file
    import tempfile

    if "--write-golden" not in sys.argv:
        print(f"usage: {COMMAND}")
        sys.exit(2)
    with tempfile.TemporaryDirectory() as tmp:
        doc = write_golden(Path(tmp))
    print(json.dumps({k: v["measured"] for k, v in doc["scenes"].items()}, indent=2))
