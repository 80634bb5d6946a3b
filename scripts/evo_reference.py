"""Record evo's APE / RPE figures on the real test files into ``tests/data/evo_reference.json``.

evo is not a dependency of posekit: this script runs evo 1.38.1 in a throwaway venv through a subprocess
(``scripts/_evo_driver.py``, which imports neither posekit nor evo's dependencies itself). Make the venv once::

    python3 -m venv /tmp/evo_venv && /tmp/evo_venv/bin/pip install evo==1.38.1

(evo brings its own dependencies into that venv, which is not the project's). Then::

    python scripts/evo_reference.py [--venv /tmp/evo_venv] [--make-data]

``--make-data`` first (re)writes the derived reference files in ``tests/data/`` (EuRoC and KITTI variants of the
TUM pair, a ROS 1 bag and a ROS 2 MCAP bag of it, a perturbed TUM of the TF example's chain; see the driver's
docstring for how each is made, and tests/data/README.md), with the driver's own code, not posekit's writers.
Then the driver runs ``evo_ape`` / ``evo_rpe`` on every pair and the figures go to the JSON, with the commands:
for each pair ``ape.none`` / ``ape.se3`` (no alignment / ``-a``) and ``rpe`` (delta 1 frame), each with ``trans``
(m, ``-r trans_part``) and ``rot_deg`` (``-r angle_deg``): rmse, mean, median, std, min, max, sse, pairs.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
DRIVER = Path(__file__).resolve().parent / "_evo_driver.py"
DEFAULT_VENV = Path("/tmp/evo_venv")
HOW = "make it with: python3 -m venv /tmp/evo_venv && /tmp/evo_venv/bin/pip install evo==1.38.1"


def evo_python(venv: Path) -> Path:
    """The venv's Python, after checking that evo 1.38.1 is importable there; SystemExit with how to make it."""
    py = venv / "bin" / "python"
    if not py.exists():
        raise SystemExit(f"no evo venv at {venv}; {HOW}")
    out = subprocess.run([str(py), "-c", "from importlib.metadata import version; print(version('evo'))"],
                         capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"{venv} has no evo; {HOW}")
    if out.stdout.strip() != "1.38.1":
        print(f"warning: {venv} has evo {out.stdout.strip()}, the reference figures are for 1.38.1", file=sys.stderr)
    return py


def run_driver(py: Path, *args: str) -> dict:
    out = subprocess.run([str(py), str(DRIVER), *args], capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"the evo driver failed ({' '.join(args)}):\n{out.stderr[-4000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--venv", type=Path, default=DEFAULT_VENV, help="the throwaway venv with evo 1.38.1")
    ap.add_argument("--make-data", action="store_true", help="(re)write the derived reference files first")
    ap.add_argument("-o", "--output", type=Path, default=DATA / "evo_reference.json")
    args = ap.parse_args()
    py = evo_python(args.venv)
    made = run_driver(py, "make-data", str(DATA)) if args.make_data else None
    pairs = run_driver(py, "reference", str(DATA))
    versions = subprocess.run(
        [str(py), "-c", "from importlib.metadata import version as v; print(v('evo'), v('rosbags'), v('numpy'))"],
        capture_output=True, text=True, check=True).stdout.split()
    doc = {
        "made_by": "scripts/evo_reference.py (scripts/_evo_driver.py run in a throwaway venv)",
        "evo": versions[0], "rosbags": versions[1], "numpy": versions[2],
        "units": {"trans": "m", "rot_deg": "degrees"},
        "settings": "evo defaults: association max_diff 0.01 s, RPE delta 1 frame, consecutive pairs",
        "pairs": pairs,
    }
    if made is not None:
        doc["files"] = made
    elif args.output.exists():
        doc["files"] = json.loads(args.output.read_text()).get("files", {})
    args.output.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    for key, entry in pairs.items():
        print(f"{key:28s} APE se3 trans rmse {entry['ape']['se3']['trans']['rmse']:.6f} m "
              f"rot rmse {entry['ape']['se3']['rot_deg']['rmse']:.4f} deg; "
              f"RPE trans rmse {entry['rpe']['trans']['rmse']:.6f} m rot rmse {entry['rpe']['rot_deg']['rmse']:.4f} "
              f"deg ({entry['ape']['se3']['trans']['pairs']} pairs)")
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
