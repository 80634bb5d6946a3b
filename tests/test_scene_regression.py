"""Regression bar on the committed synthetic scenes, run through posekit's own suite machinery
(:mod:`posekit.regress`: the harness that ``posekit regress`` gives users).

* ``synthetic_data/golden/suite.json``: the scenes (reduced renders), posekit's built-in estimators, the bounds;
* ``synthetic_data/golden/plain_opencv.json``: the ChArUco scenes with OpenCV's plain pipeline
  (``synthetic_data/golden/estimators.py``), the reference posekit's ChArUco estimator must beat;
* ``synthetic_data/golden/regression.json``: the figures measured when the bounds were written (a baseline file of
  ``suite.json``; the plain pipeline's under ``"plain_opencv"``).

Each bound is ``max(1.5 × measured, measured + slack)`` (rounded to 4 decimals in the unit of the slack), tightened
by the fixed TARGETS; a lower bound on the estimated frames is ``measured − 1``. The first test checks that the
suite files hold exactly these bounds. Regenerate them (after a deliberate change) with::

    PYTHONPATH=. python tests/test_scene_regression.py --write-golden

and run them from the command line with ``posekit regress synthetic_data/golden/suite.json``. The measured
figures are attached to each test with ``record_property`` (``--junitxml``) and printed (``-s``).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import pytest

from posekit.regress import (
    PythonEstimator,
    compare_to_baseline,
    load_suite,
    run_suite,
    suite_from_dict,
)

DATA = Path(__file__).resolve().parents[1] / "synthetic_data"
GOLDEN = DATA / "golden"
SUITE = GOLDEN / "suite.json"
PLAIN = GOLDEN / "plain_opencv.json"
MEASURED = GOLDEN / "regression.json"
COMMAND = "PYTHONPATH=. python tests/test_scene_regression.py --write-golden"
MARGIN = ("bound = max(1.5 x measured, measured + slack) for errors, tightened by the fixed targets; "
          "estimated frames >= measured - 1")

# how each committed scene is rendered and estimated for the tests (small enough for CI)
SCENES: dict[str, dict[str, Any]] = {
    "charuco_default": {"spec": "charuco_default", "frames": 16, "estimator": "posekit:charuco", "align": "none"},
    "charuco_hard": {"spec": "charuco_hard", "frames": 16, "estimator": "posekit:charuco", "align": "none"},
    "textured_room": {"spec": "textured_room", "frames": 16, "size": [320, 240], "estimator": "posekit:features",
                      "align": "so3"},
}
PLAIN_SCENES = {k: {kk: vv for kk, vv in v.items() if kk != "estimator"} for k, v in SCENES.items()
                if v["estimator"] == "posekit:charuco"}
PLAIN_ESTIMATOR = {"python": "estimators.py:plain_opencv"}

# estimator -> metric -> (absolute slack, unit factor in which the bound is rounded); all upper bounds
MARGINS: dict[str, dict[str, tuple[float, float]]] = {
    "posekit:charuco": {
        "ape_rot_deg_median": (0.005, 1.0),
        "ape_rot_deg_p90": (0.01, 1.0),
        "ape_trans_m_median": (0.1, 1000.0),  # 0.1 mm, rounded in mm
        "diag.median_rms_px": (0.05, 1.0),
        "diag.max_colmap_rotation_deg": (0.001, 1.0),
    },
    "posekit:features": {"ape_rot_deg_median": (0.1, 1.0), "ape_rot_deg_max": (0.2, 1.0)},
    "plain": {"ape_rot_deg_median": (0.01, 1.0)},
}

# fixed targets (what the estimators are for), merged with the measured bounds: the tighter of the two wins
TARGETS: dict[str, dict[str, Any]] = {
    "charuco_default": {
        "max": {"ape_rot_deg_median": 0.05, "nees_mean": 2.0, "diag.n_disagreements": 0,
                "diag.max_colmap_rotation_deg": 0.01, "diag.median_colmap_cov_ratio": 1.05},
        "min": {"nees_mean": 0.5, "diag.median_colmap_cov_ratio": 0.95},
        "min_estimated": 1.0,  # every frame
    },
    "charuco_hard": {  # the board leaves the image: frames fail, for the two reasons that can explain it
        "max": {"ape_rot_deg_median": 0.1, "nees_mean": 3.0, "diag.n_failed_other": 0, "diag.n_unaccounted": 0},
        "min": {"nees_mean": 0.5, "diag.n_failed": 1, "diag.n_failed_board_not_found": 1},
    },
    "textured_room": {"max": {"ape_rot_deg_median": 0.5}, "min_estimated": 1.0},
}


def _bound(measured: float, slack: float, unit: float) -> float:
    m = measured * unit
    return round(max(1.5 * m, m + slack), 4) / unit


def suite_doc(table: dict[str, dict[str, Any]], measured: dict[str, Any] | None, margins: dict[str, Any],
              targets: dict[str, dict[str, Any]], estimator: Any = None) -> dict[str, Any]:
    """The suite document of ``table`` with bounds from ``measured`` (a baseline's ``scenes``) and ``targets``;
    without ``measured``, a suite to measure with (its margin metrics bounded by 1e6, so that they are computed)."""
    scenes = []
    for name, cfg in table.items():
        entry: dict[str, Any] = {"name": name, **cfg}
        if measured is None:
            entry["max"] = {metric: 1e6 for metric in margins[cfg.get("estimator", "plain")]}
        else:
            values = measured[name]["values"]
            mx: dict[str, float] = {}
            for metric, (slack, unit) in margins[cfg.get("estimator", "plain")].items():
                mx[metric] = _bound(values[metric], slack, unit)
            mn: dict[str, float] = {}
            t = targets.get(name, {})
            for metric, v in t.get("max", {}).items():
                mx[metric] = min(mx.get(metric, v), v)
            for metric, v in t.get("min", {}).items():
                mn[metric] = max(mn.get(metric, v), v)
            n = round(values["estimated"] * cfg["frames"])
            entry["max"] = mx
            if mn:
                entry["min"] = mn
            entry["min_estimated"] = max(max(0, n - 1) / cfg["frames"], t.get("min_estimated", 0.0))
        scenes.append(entry)
    doc: dict[str, Any] = {"description": f"posekit's golden regression suite; written by {COMMAND}: {MARGIN}"}
    if estimator is not None:
        doc["estimator"] = estimator
    doc["scenes"] = scenes
    return doc


def write_golden(cache: Any) -> dict[str, Any]:
    """Measure both suites (no bounds), then write regression.json, suite.json and plain_opencv.json."""
    import cv2
    import pycolmap

    import posekit

    def measure(path: Path, table: dict[str, Any], estimator: Any) -> dict[str, Any]:
        bare = suite_from_dict(suite_doc(table, None, MARGINS, {}, estimator), source=path, base_dir=path.parent)
        return run_suite(bare, cache=cache).to_baseline()

    ours = measure(SUITE, SCENES, None)
    plain = measure(PLAIN, PLAIN_SCENES, PLAIN_ESTIMATOR)
    doc = {"generated_by": COMMAND,
           "versions": {"posekit": posekit.__version__, "opencv": cv2.__version__, "pycolmap": pycolmap.__version__},
           "margin": MARGIN, **ours, "plain_opencv": plain}
    GOLDEN.mkdir(exist_ok=True)
    MEASURED.write_text(json.dumps(doc, indent=2) + "\n")
    SUITE.write_text(json.dumps(suite_doc(SCENES, ours["scenes"], MARGINS, TARGETS), indent=2) + "\n")
    PLAIN.write_text(json.dumps(suite_doc(PLAIN_SCENES, plain["scenes"], MARGINS, {}, PLAIN_ESTIMATOR), indent=2)
                     + "\n")
    return doc


# ---------------------------------------------------------------------------------------------- tests
@pytest.fixture(scope="module")
def measured() -> dict[str, Any]:
    return json.loads(MEASURED.read_text())


@pytest.fixture(scope="module")
def golden_run(posekit_scene_cache):
    return run_suite(load_suite(SUITE), cache=posekit_scene_cache)


@pytest.fixture(scope="module")
def plain_run(posekit_scene_cache):
    return run_suite(load_suite(PLAIN), cache=posekit_scene_cache)


def _report(record_property, result) -> str:
    figures = {k: round(v, 6) for k, v in result.values.items()}
    for k, v in figures.items():
        record_property(f"{result.name}.{k}", v)
    text = f"{result.name}: " + ", ".join(f"{k}={v}" for k, v in figures.items())
    print(text)
    return text


def test_suite_files_hold_the_bounds_of_the_measured_figures(measured):
    assert measured["generated_by"] == COMMAND
    assert set(measured["scenes"]) == set(SCENES) and set(measured["plain_opencv"]["scenes"]) == set(PLAIN_SCENES)
    want = suite_doc(SCENES, measured["scenes"], MARGINS, TARGETS)
    assert json.loads(SUITE.read_text()) == want, f"suite.json differs from the tables and regression.json; {COMMAND}"
    want_plain = suite_doc(PLAIN_SCENES, measured["plain_opencv"]["scenes"], MARGINS, {}, PLAIN_ESTIMATOR)
    assert json.loads(PLAIN.read_text()) == want_plain, f"plain_opencv.json differs; rerun {COMMAND}"
    for name, cfg in SCENES.items():  # the measured figures are of the scenes as configured
        stored = measured["scenes"][name]
        assert (stored["spec"], stored["frames"], stored["align"]) == (cfg["spec"], cfg["frames"], cfg["align"])
    # every bound is at least as tight as its fixed target
    suite = load_suite(SUITE)
    for name, t in TARGETS.items():
        cfg = suite.scene(name)
        assert all(cfg.max[k] <= v for k, v in t.get("max", {}).items()), name
        assert all(cfg.min[k] >= v for k, v in t.get("min", {}).items()), name
        assert cfg.min_estimated >= t.get("min_estimated", 0.0)


@pytest.mark.parametrize("name", list(SCENES))
def test_scene_passes_its_golden_suite(name, golden_run, record_property):
    result = golden_run.scene(name)
    text = _report(record_property, result)
    assert result.error is None, result.failures() + result.tail
    assert len(result.checks) >= 3, "a scene without checks proves nothing"
    assert result.status == "pass", "\n".join(result.failures()) + f"\n({text})"


def test_plain_opencv_within_its_golden_bounds(plain_run, record_property):
    for result in plain_run.scenes:
        _report(record_property, result)
    assert plain_run.passed, "\n".join(plain_run.failures())


@pytest.mark.parametrize("name", list(PLAIN_SCENES))
def test_charuco_at_least_as_good_as_plain_opencv(name, golden_run, plain_run):
    # plain OpenCV's run is the baseline; tolerance 0: ours may be no worse, on the median and the frame count
    checks = compare_to_baseline(golden_run, plain_run.to_baseline(), tolerance=0,
                                 metrics=["ape_rot_deg_median", "estimated"], scenes=[name])
    assert [c.metric for c in checks] == ["ape_rot_deg_median", "estimated"]
    assert all(c.passed for c in checks), [c.message() for c in checks if not c.passed]


def test_rotation_graph_beats_chaining_relative_rotations(golden_run, posekit_scene_cache):
    # the same scene, estimated by chaining consecutive relative rotations (kept by the features estimator), is the
    # baseline the rotation graph must beat
    chained = golden_run.scene("textured_room").estimate.raw.chained
    one = {k: v for k, v in SCENES["textured_room"].items() if k != "estimator"}
    suite = suite_from_dict({"scenes": [{"name": "textured_room", **one, "min_estimated": 0.0}]})
    chain_run = run_suite(suite, PythonEstimator(lambda scene: chained, label="features, chained"),
                          cache=posekit_scene_cache)
    assert chain_run.scene("textured_room").error is None
    checks = compare_to_baseline(golden_run, chain_run.to_baseline(), tolerance=0, metrics=["ape_rot_deg_median"],
                                 scenes=["textured_room"])
    assert len(checks) == 1 and checks[0].passed, checks[0].message()


if __name__ == "__main__":  # pragma: no cover - regenerates the golden files
    import tempfile

    from posekit.regress import SceneCache

    if "--write-golden" not in sys.argv:
        print(f"usage: {COMMAND}")
        sys.exit(2)
    with tempfile.TemporaryDirectory() as tmp:
        doc = write_golden(SceneCache(tmp))
    print(json.dumps({k: v["values"] for k, v in doc["scenes"].items()}, indent=2))
