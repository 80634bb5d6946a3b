"""Record evo's figures for the alignment and RPE options of issue 28 into ``tests/data/evo_reference_options.json``.

Like ``scripts/evo_reference.py``, evo is not a dependency: the evo side runs in a throwaway venv with evo 1.38.1
(``python3 -m venv /tmp/evo_venv && /tmp/evo_venv/bin/pip install evo==1.38.1``), through ``evo_ape`` /
``evo_rpe`` with ``--save_results`` (``scripts/_evo_driver.py``'s ``_cli``), on the real pairs of ``tests/data/``
(the TUM pair, EuRoC ground truth vs the TUM estimate, the KITTI pair). Run it with the project's Python::

    python scripts/evo_reference_options.py [--venv /tmp/evo_venv]

It re-runs itself with the venv's Python (``--driver``, which imports neither posekit nor anything but evo's own
stack). Each case stores the evo command, its posekit equivalent (options of ``posekit.evaluate``) and evo's
statistics: rmse, mean, median, std, min, max, sse and the number of pairs, for ``trans`` (m, ``-r trans_part``)
and ``rot_deg`` (``-r angle_deg``). ``tests/test_issue28_metrics.py`` compares posekit with them to 1e-6 relative.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
DATA = HERE.parent / "tests" / "data"
HOW = "make it with: python3 -m venv /tmp/evo_venv && /tmp/evo_venv/bin/pip install evo==1.38.1"

# (name, tool, evo flags, posekit options); "T0+a" / "T0+b" are seconds after the pair's first reference stamp
CASES: list[tuple[str, str, list[str], dict]] = [
    ("ape_origin", "evo_ape", ["--align_origin"], {"align": "origin"}),
    ("ape_se3_n100", "evo_ape", ["-a", "--n_to_align", "100"], {"align": "se3", "align_frames": 100}),
    ("ape_sim3_n200", "evo_ape", ["-as", "--n_to_align", "200"], {"align": "sim3", "align_frames": 200}),
    ("ape_scale", "evo_ape", ["-s"], {"align": "scale"}),
    ("ape_scale_n150", "evo_ape", ["-s", "--n_to_align", "150"], {"align": "scale", "align_frames": 150}),
    ("ape_se3_time_range", "evo_ape", ["-a", "--t_start", "T0+5", "--t_end", "T0+20"],
     {"align": "se3", "t_start": "T0+5", "t_end": "T0+20"}),
    ("rpe_all_pairs_f1", "evo_rpe", ["--delta", "1", "--delta_unit", "f", "--all_pairs"],
     {"delta": 1, "delta_unit": "frames", "all_pairs": True}),
    ("rpe_all_pairs_f10_se3", "evo_rpe", ["-a", "--delta", "10", "--delta_unit", "f", "--all_pairs"],
     {"align": "se3", "delta": 10, "delta_unit": "frames", "all_pairs": True}),
    ("rpe_all_pairs_m", "evo_rpe", ["-a", "--delta", "0.1", "--delta_unit", "m", "--all_pairs"],
     {"align": "se3", "delta": 0.1, "delta_unit": "meters", "all_pairs": True}),
    ("rpe_all_pairs_m_tol", "evo_rpe", ["-a", "--delta", "0.2", "--delta_unit", "m", "--all_pairs",
                                        "--delta_tol", "0.02"],
     {"align": "se3", "delta": 0.2, "delta_unit": "meters", "all_pairs": True, "delta_tol": 0.02}),
    ("rpe_all_pairs_deg", "evo_rpe", ["-a", "--delta", "5", "--delta_unit", "d", "--all_pairs"],
     {"align": "se3", "delta": 5, "delta_unit": "degrees", "all_pairs": True}),
    ("rpe_pairs_from_reference_m", "evo_rpe", ["-a", "--delta", "0.1", "--delta_unit", "m",
                                               "--pairs_from_reference"],
     {"align": "se3", "delta": 0.1, "delta_unit": "meters", "pairs_from": "reference"}),
    ("rpe_pairs_from_reference_all_m", "evo_rpe", ["-as", "--delta", "0.1", "--delta_unit", "m", "--all_pairs",
                                                   "--pairs_from_reference"],
     {"align": "sim3", "delta": 0.1, "delta_unit": "meters", "all_pairs": True, "pairs_from": "reference"}),
    ("rpe_pairs_from_reference_deg", "evo_rpe", ["--delta", "2", "--delta_unit", "d", "--pairs_from_reference"],
     {"delta": 2, "delta_unit": "degrees", "pairs_from": "reference"}),
    ("rpe_scale_m", "evo_rpe", ["-s", "--delta", "0.1", "--delta_unit", "m"],
     {"align": "scale", "delta": 0.1, "delta_unit": "meters"}),
    ("rpe_origin_m", "evo_rpe", ["--align_origin", "--delta", "0.1", "--delta_unit", "m"],
     {"align": "origin", "delta": 0.1, "delta_unit": "meters"}),
    ("rpe_sim3_n100_m", "evo_rpe", ["-as", "--n_to_align", "100", "--delta", "0.1", "--delta_unit", "m"],
     {"align": "sim3", "align_frames": 100, "delta": 0.1, "delta_unit": "meters"}),
    ("rpe_time_range", "evo_rpe", ["--t_start", "T0+5", "--t_end", "T0+20", "--delta", "1", "--delta_unit", "f"],
     {"t_start": "T0+5", "t_end": "T0+20", "delta": 1, "delta_unit": "frames"}),
]

GT, EST = "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt"
EUROC = "freiburg1_xyz-groundtruth.euroc.csv"
KITTI_GT, KITTI_EST, KITTI_TIMES = ("freiburg1_xyz-groundtruth.kitti.txt", "freiburg1_xyz-rgbdslam.kitti.txt",
                                    "freiburg1_xyz-kitti-times.txt")


def _first_ref_stamp(data: Path, pair: str) -> float:
    if pair == "kitti":
        return 0.0
    path = data / (EUROC if pair == "euroc_vs_tum" else GT)
    for line in path.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            tok = line.replace(",", " ").split()[0]
            return int(tok) * 1e-9 if pair == "euroc_vs_tum" else float(tok)
    raise SystemExit(f"{path}: empty")


def driver(data: Path) -> dict:
    """Runs in the evo venv: every case on every pair through evo's command line."""
    sys.path.insert(0, str(HERE))
    from _evo_driver import _cli  # noqa: PLC0415 - the driver's helper, evo venv only

    d = str(data)
    pairs = {
        "tum": ({"ref": GT, "est": EST}, ["tum", f"{d}/{GT}", f"{d}/{EST}"]),
        "euroc_vs_tum": ({"ref": EUROC, "est": EST}, ["euroc", f"{d}/{EUROC}", f"{d}/{EST}"]),
        "kitti": ({"ref": KITTI_GT, "est": KITTI_EST, "times": KITTI_TIMES},
                  ["kitti", f"{d}/{KITTI_GT}", f"{d}/{KITTI_EST}"]),
    }
    out: dict = {}
    for key, (meta, args) in pairs.items():
        t0 = _first_ref_stamp(data, key)
        entry: dict = {**meta, "t0": t0, "cases": {}}
        for name, tool, flags, opts in CASES:
            if key == "kitti" and any(f.startswith("--t_") for f in flags):
                continue  # evo's kitti mode has no stamps
            f2 = [repr(t0 + float(f[3:])) if f.startswith("T0+") else f for f in flags]
            o2 = {k: (t0 + float(v[3:]) if isinstance(v, str) and v.startswith("T0+") else v) for k, v in opts.items()}
            entry["cases"][name] = {
                "posekit": o2,
                **{rel_name: _cli(tool, args, ["-r", rel, *f2]) for rel_name, rel in
                   (("trans", "trans_part"), ("rot_deg", "angle_deg"))},
            }
        out[key] = entry
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--venv", type=Path, default=Path("/tmp/evo_venv"), help="the throwaway venv with evo 1.38.1")
    ap.add_argument("--driver", type=Path, default=None, help=argparse.SUPPRESS)
    ap.add_argument("-o", "--output", type=Path, default=DATA / "evo_reference_options.json")
    args = ap.parse_args()
    if args.driver is not None:
        print(json.dumps(driver(args.driver)))
        return
    py = args.venv / "bin" / "python"
    if not py.exists():
        raise SystemExit(f"no evo venv at {args.venv}; {HOW}")
    done = subprocess.run([str(py), __file__, "--driver", str(DATA)], capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"the evo side failed:\n{done.stderr[-4000:]}")
    pairs = json.loads(done.stdout.strip().splitlines()[-1])
    versions = subprocess.run([str(py), "-c", "from importlib.metadata import version as v; print(v('evo'))"],
                              capture_output=True, text=True, check=True).stdout.split()
    doc = {"made_by": "scripts/evo_reference_options.py (evo's CLI run in a throwaway venv)", "evo": versions[0],
           "units": {"trans": "m", "rot_deg": "degrees"},
           "settings": "evo defaults unless a case says: max_diff 0.01 s, delta_tol 0.1 (relative)",
           "pairs": pairs}
    args.output.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    for key, entry in pairs.items():
        for name, case in entry["cases"].items():
            print(f"{key:14s} {name:32s} trans rmse {case['trans']['rmse']:.6f} m  rot rmse "
                  f"{case['rot_deg']['rmse']:.4f} deg  ({case['trans']['pairs']} pairs)")
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
