"""Issue 30: where posekit's compiled kernels are cached (posekit._numba_cache), checked in fresh processes on a
copy of the package: a writable package folder keeps the cache beside its sources; a read-only one sends it to the
user cache folder ($XDG_CACHE_HOME/posekit/<tag>/...); $NUMBA_CACHE_DIR wins over both; a second process loads
the kernel from the cache instead of compiling it. Freshness: a change to a kernel module makes the kernels of
the modules that import it stale, and no others. No timings here (scripts/bench_firstrun.py measures them)."""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

import posekit
from posekit import _numba_cache

PACKAGE = Path(posekit.__file__).resolve().parent

# one small kernel, called in a fresh process: where its cache went, and whether it was loaded or compiled
PROBE = """
import json, sys
import posekit.quat as Q
from posekit import _kernels as K
Q.inverse([[1.0, 2.0, 3.0, 4.0]])  # runs the normalize kernel (Q.normalize of one quaternion runs numpy)
st = K.normalize.stats
print(json.dumps({"path": st.cache_path, "hits": sum(st.cache_hits.values()),
                  "misses": sum(st.cache_misses.values()), "file": Q.__file__}))
"""


def _copy_package(dest: Path) -> Path:
    site = dest / "site"
    shutil.copytree(PACKAGE, site / "posekit", ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    return site


def _probe(site: Path, tmp: Path, **env_extra: str) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "POSEKIT_CACHE_DIR", "PYTHONPATH")}
    env.update({"PYTHONPATH": str(site), "XDG_CACHE_HOME": str(tmp / "xdg"), "HOME": str(tmp / "home"),
                "PYTHONDONTWRITEBYTECODE": "1", **env_extra})
    done = subprocess.run([sys.executable, "-c", PROBE], env=env, cwd=tmp, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert Path(out["file"]).resolve().is_relative_to(site.resolve())  # the copy ran, not the checkout
    return out


def _nbi(folder: Path) -> list[Path]:
    return sorted(folder.rglob("*.nbi")) if folder.exists() else []


def _set_writable(root: Path, on: bool) -> None:
    for p in [root, *root.rglob("*")]:
        mode = p.stat().st_mode
        p.chmod(mode | stat.S_IWUSR if on else mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))


def test_a_writable_package_keeps_its_cache_beside_the_sources_and_a_second_process_loads_it(tmp_path: Path) -> None:
    site = _copy_package(tmp_path)
    first = _probe(site, tmp_path)
    assert first["misses"] == 1 and first["hits"] == 0
    assert Path(first["path"]).resolve() == (site / "posekit" / "__pycache__").resolve()
    assert any(p.name.startswith("_kernels.normalize-") for p in _nbi(site / "posekit" / "__pycache__"))
    assert _nbi(tmp_path / "xdg") == [] and _nbi(tmp_path / "home") == []
    second = _probe(site, tmp_path)
    assert second["hits"] == 1 and second["misses"] == 0  # loaded from the cache, not compiled


def test_a_read_only_package_sends_its_cache_to_the_user_cache_folder(tmp_path: Path) -> None:
    site = _copy_package(tmp_path)
    _set_writable(site, False)
    try:
        first = _probe(site, tmp_path)
        second = _probe(site, tmp_path)
        assert _nbi(site) == []  # nothing written into the package
    finally:
        _set_writable(site, True)
    tags = [p.name for p in (tmp_path / "xdg" / "posekit").iterdir()]
    assert len(tags) == 1 and tags[0].startswith(f"{posekit.__version__}-py{sys.version_info[0]}{sys.version_info[1]}-")
    where = tmp_path / "xdg" / "posekit" / tags[0] / "posekit"
    assert Path(first["path"]).resolve() == where.resolve()
    assert any(p.name.startswith("_kernels.normalize-") for p in _nbi(where))
    assert first["misses"] == 1 and second["hits"] == 1 and second["misses"] == 0
    # no XDG_CACHE_HOME: ~/.cache/posekit; POSEKIT_CACHE_DIR wins over both
    _set_writable(site, False)
    try:
        env_home = _probe(site, tmp_path, XDG_CACHE_HOME="")
        env_own = _probe(site, tmp_path, POSEKIT_CACHE_DIR=str(tmp_path / "own"))
    finally:
        _set_writable(site, True)
    assert Path(env_home["path"]).resolve().is_relative_to((tmp_path / "home" / ".cache" / "posekit").resolve())
    assert Path(env_own["path"]).resolve().is_relative_to((tmp_path / "own").resolve())


def test_numba_cache_dir_wins_and_is_reused(tmp_path: Path) -> None:
    site = _copy_package(tmp_path)
    scratch = tmp_path / "scratch"
    first = _probe(site, tmp_path, NUMBA_CACHE_DIR=str(scratch))
    second = _probe(site, tmp_path, NUMBA_CACHE_DIR=str(scratch))
    assert Path(first["path"]).resolve().is_relative_to(scratch.resolve())
    assert _nbi(site) == [] and _nbi(scratch)
    assert first["misses"] == 1 and second["hits"] == 1 and second["misses"] == 0


def test_a_changed_kernel_module_makes_its_importers_stale_and_no_others(tmp_path: Path) -> None:
    site = _copy_package(tmp_path)
    pkg = site / "posekit"
    mod = _numba_cache.source_stamp.__module__
    assert mod == "posekit._numba_cache"
    # the stamps of the copy, computed here from the copy's files (the closure is by file, not by import)
    before = {f: _stamp_of(pkg, f) for f in ("_kernels.py", "_interp_kernels.py", "smooth/_kernels.py")}
    with open(pkg / "_kernels.py", "a") as fh:
        fh.write("\n# changed\n")
    after = {f: _stamp_of(pkg, f) for f in before}
    assert after["_kernels.py"] != before["_kernels.py"]
    assert after["_interp_kernels.py"] != before["_interp_kernels.py"]  # it imports atan_poly from _kernels
    assert after["smooth/_kernels.py"] == before["smooth/_kernels.py"]  # it does not
    # in a process: the changed source makes the cached normalize stale there (compiled again, not loaded)
    first = _probe(site, tmp_path)
    with open(pkg / "_kernels.py", "a") as fh:
        fh.write("# changed again\n")
    again = _probe(site, tmp_path)
    assert first["misses"] == 1 and again["misses"] == 1 and again["hits"] == 0


def _stamp_of(pkg: Path, rel: str) -> str:
    """source_stamp of a file of a copied package, with the copy as the package folder."""
    code = (f"import sys; sys.path.insert(0, {str(pkg.parent)!r}); from posekit import _numba_cache as c; "
            f"print(c.source_stamp(c.PACKAGE_DIR / {rel!r}))")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout.strip()


def test_writable_follows_the_permission_bits(tmp_path: Path) -> None:
    d = tmp_path / "d"
    d.mkdir()
    assert _numba_cache.writable(d)
    d.chmod(0o555)
    try:
        assert not _numba_cache.writable(d)  # even for root
    finally:
        d.chmod(0o755)
    assert not _numba_cache.writable(tmp_path / "missing")


def test_the_user_cache_root(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv("POSEKIT_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
    assert _numba_cache.user_cache_root() == tmp_path / "x" / "posekit"
    monkeypatch.setenv("XDG_CACHE_HOME", "")
    monkeypatch.setenv("HOME", str(tmp_path / "h"))
    assert _numba_cache.user_cache_root() == tmp_path / "h" / ".cache" / "posekit"
    monkeypatch.setenv("POSEKIT_CACHE_DIR", str(tmp_path / "p"))
    assert _numba_cache.user_cache_root() == tmp_path / "p"


def test_a_command_process_starts_numba_without_the_scipy_probe() -> None:
    """The CLI's processes skip numba's import of scipy.linalg (0.25 s where it is installed): a kernel compiles
    and runs there, and scipy.linalg is not loaded."""
    code = ("import sys, numpy as np; import posekit.cli._batch; import posekit.quat as Q; "
            "q = Q.inverse([1.0, 0.0, 0.0, 0.0]); print('scipy.linalg' not in sys.modules, float(q[0]))")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    skipped, w = done.stdout.split()
    assert skipped == "True" and float(w) == 1.0
