"""Running the posekit command line from the tests: as a subprocess (``python -m posekit``) and in-process."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from posekit.cli import main

REPO = Path(__file__).resolve().parents[1]


def run_posekit(*args: str, cwd: Path, stdin: str | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    """``python -m posekit ARGS`` in ``cwd`` with this checkout first on the path; text stdout and stderr."""
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run(
        [sys.executable, "-m", "posekit", *args], cwd=cwd, env=env, input=stdin, capture_output=True, text=True,
        timeout=timeout,
    )


def run_main(argv: list[str], capsys) -> tuple[int, str, str]:
    """In-process ``posekit`` (same exit path as the console script): exit code, stdout, stderr."""
    with pytest.raises(SystemExit) as exc:
        main(argv)
        raise SystemExit(0)
    out, err = capsys.readouterr()
    return int(exc.value.code or 0), out, err
