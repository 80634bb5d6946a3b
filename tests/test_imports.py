"""`import posekit` stays light: heavy modules load only where they are used."""

from __future__ import annotations

import subprocess
import sys

HEAVY = ["torch", "kornia", "cv2", "pycolmap", "matplotlib", "rosbags", "dask", "distributed"]


def loaded_after(code: str) -> set[str]:
    out = subprocess.run(
        [sys.executable, "-c", code + "\nimport sys\nprint(' '.join(sorted(sys.modules)))"],
        check=True, capture_output=True, text=True,
    ).stdout.split()
    return {m.split(".")[0] for m in out}


def test_core_imports_no_heavy_dependency():
    mods = loaded_after(
        "import posekit\nfrom posekit import quat, Pose, Trajectory\nposekit.quat.multiply([1, 0, 0, 0], [1, 0, 0, 0])"
    )
    assert not mods & set(HEAVY), mods & set(HEAVY)


def test_cli_help_imports_neither_numba_nor_heavy_modules():
    mods = loaded_after("from posekit.cli import cli\ncli.main(['--help'], standalone_mode=False)")
    assert not mods & (set(HEAVY) | {"numba", "numpy"}), mods & (set(HEAVY) | {"numba", "numpy"})
