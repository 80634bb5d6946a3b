"""Outputs take the mode the umask gives, and a replaced file keeps its own (issue 27: a file written through a
temporary file used to keep mkstemp's 0600, so overwriting a shared file made it private)."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from posekit.io._common import atomic_write_bytes, atomic_write_text

DATA = Path(__file__).resolve().parent / "data"


def _mode(p: Path) -> int:
    return stat.S_IMODE(os.stat(p).st_mode)


@pytest.mark.parametrize("mask", [0o002, 0o022, 0o077])
def test_new_files_get_the_umask_mode(tmp_path, mask):
    old = os.umask(mask)
    try:
        atomic_write_text(tmp_path / "a.txt", "x\n")
    finally:
        os.umask(old)
    assert _mode(tmp_path / "a.txt") == 0o666 & ~mask


def test_a_replaced_file_keeps_its_mode_and_a_symlink_stays_a_link(tmp_path):
    target = tmp_path / "shared.tum"
    target.write_text("old\n")
    os.chmod(target, 0o664)
    atomic_write_bytes(target, b"new\n")
    assert target.read_text() == "new\n" and _mode(target) == 0o664
    link = tmp_path / "link.tum"
    link.symlink_to(target)
    atomic_write_bytes(link, [b"via ", b"link\n"])
    assert link.is_symlink() and target.read_text() == "via link\n" and _mode(target) == 0o664
    assert not list(tmp_path.glob(".*.tmp"))


def test_the_cli_under_umask_002_writes_group_writable_files(tmp_path):
    out = tmp_path / "b.csv"
    done = subprocess.run(
        ["sh", "-c", f'umask 002 && "{sys.executable}" -m posekit convert "{DATA / "freiburg1_xyz-rgbdslam.txt"}" '
                     f'"{out}" --quiet'],
        capture_output=True, text=True, timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert _mode(out) == 0o664
    os.chmod(out, 0o640)  # a second run replaces the file and keeps the mode the user gave it
    done = subprocess.run(
        [sys.executable, "-m", "posekit", "convert", str(DATA / "freiburg1_xyz-rgbdslam.txt"), str(out), "--quiet"],
        capture_output=True, text=True, timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert _mode(out) == 0o640
