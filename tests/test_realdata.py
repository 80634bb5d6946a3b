"""posekit on files that real systems wrote (tests/data/README.md says where each comes from)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run_main

from posekit.errors import PosekitError
from posekit.evaluate import evaluate
from posekit.io import read_trajectory
from posekit.smooth import smooth

DATA = Path(__file__).resolve().parent / "data"
GT = DATA / "freiburg1_xyz-groundtruth.txt"
EST = DATA / "freiburg1_xyz-rgbdslam.txt"
# evo 1.38.1 on the pair, SE(3)-aligned, delta 1 frame (tests/data/README.md)
EVO = {"pairs": 785, "ape_trans": 0.013470, "ape_rot": 2.0577, "rpe_trans": 0.005764, "rpe_rot": 0.3536}


def _close(a: float, b: float, digits: int) -> bool:
    """``a`` printed to ``digits`` significant digits is ``b`` (evo's figures are rounded so)."""
    return float(f"{a:.{digits}g}") == pytest.approx(b, rel=1e-12)


def test_tum_benchmark_pair_matches_evo():
    res = evaluate(read_trajectory(EST), read_trajectory(GT), align="se3").to_dict()
    assert res["pairs"] == EVO["pairs"]
    assert _close(res["ape"]["trans_m"]["rmse"], EVO["ape_trans"], 5)
    assert _close(res["ape"]["rot_deg"]["rmse"], EVO["ape_rot"], 5)
    assert _close(res["rpe"]["trans_m"]["rmse"], EVO["rpe_trans"], 4)
    assert _close(res["rpe"]["rot_deg"]["rmse"], EVO["rpe_rot"], 4)


def test_default_smoothing_of_real_slam_output_keeps_ape_and_cuts_rpe():
    est, gt = read_trajectory(EST), read_trajectory(GT)
    raw = evaluate(est, gt, align="se3").to_dict()
    smoothed = evaluate(smooth(est), gt, align="se3").to_dict()
    assert smoothed["ape"]["trans_m"]["rmse"] <= 1.01 * raw["ape"]["trans_m"]["rmse"]
    assert smoothed["rpe"]["trans_m"]["rmse"] <= 0.7 * raw["rpe"]["trans_m"]["rmse"]


def test_repeated_stamp_in_a_real_file_is_kept_first_and_reported(tmp_path, capsys):
    lines = GT.read_text().splitlines(keepends=True)
    data = [i for i, ln in enumerate(lines) if ln.strip() and not ln.startswith("#")]
    k = data[100]
    stamp = lines[k].split()[0]
    dup = stamp + " " + " ".join(lines[k + 1].split()[1:]) + "\n"  # the next pose under the same stamp
    edited = lines[: k + 1] + [dup] + lines[k + 1 :]
    path = tmp_path / "groundtruth.txt"
    path.write_text("".join(edited))
    with pytest.raises(PosekitError, match=rf"groundtruth\.txt:{k + 2}: duplicate timestamp"):
        read_trajectory(path, duplicates="error")
    code, out, err = run_main(["eval", str(EST), str(path), "--align", "se3", "--json"], capsys)
    assert code == 0, err
    assert err.count("\n") == 1
    assert f"groundtruth.txt: 1 line(s) repeat an earlier timestamp (first at {path}:{k + 2})" in err
    d = json.loads(out)
    assert d["duplicates_dropped"] == 1 and d["pairs"] == EVO["pairs"]
    assert np.isclose(d["ape"]["trans_m"]["rmse"], EVO["ape_trans"], rtol=5e-3)


def test_info_on_a_real_file(capsys):
    code, out, err = run_main(["info", str(GT), "--json"], capsys)
    assert code == 0, err
    d = json.loads(out)
    assert d["format"] == "tum" and d["frames"] == 3000 and d["repeated_stamps"] == 0 and not d["has_covariance"]
    t = read_trajectory(GT).timestamps
    assert d["duration_s"] == pytest.approx(t[-1] - t[0]) and d["rate_hz"] == pytest.approx(2999 / (t[-1] - t[0]))
