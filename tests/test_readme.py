"""The README's examples run as written: every Python block, and every line of the command-line tour."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text(encoding="utf-8")
PY_BLOCKS = re.findall(r"```python\n(.*?)```", README, re.S)
TOUR = re.search(r"## Command line tour.*?```bash\n(.*?)```", README, re.S)


def test_readme_documents_the_two_commands():
    assert "make demo" in README and "make test" in README
    assert PY_BLOCKS, "the README has no Python example"
    assert TOUR, "the README has no command-line tour"


@pytest.fixture
def in_tmp(tmp_path, monkeypatch):
    (tmp_path / "synthetic_data").symlink_to(ROOT / "synthetic_data")
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.mark.parametrize("index", range(len(PY_BLOCKS)))
def test_readme_python_block_runs(index, in_tmp):
    exec(compile(PY_BLOCKS[index], f"README.md block {index}", "exec"), {"__name__": "__readme__"})


def test_readme_cli_tour_runs(in_tmp):
    lines = [ln for ln in TOUR.group(1).splitlines() if ln.strip()]
    assert len(lines) >= 8
    for line in lines:
        argv = shlex.split(line, comments=True)
        assert argv[0] == "posekit", line
        done = subprocess.run([sys.executable, "-m", "posekit", *argv[1:]], capture_output=True, text=True,
                              cwd=in_tmp, timeout=300)
        assert done.returncode == 0, f"{line}\n{done.stderr[-2000:]}"
    assert (in_tmp / "paths.png").stat().st_size > 10_000
    assert (in_tmp / "demo_out" / "smoothed.json").exists()
