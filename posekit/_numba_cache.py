"""Where posekit's compiled kernels are cached on disk, and when a cached kernel is fresh. Internal to posekit.

numba compiles a kernel on its first call and, with ``cache=True``, keeps the machine code on disk, so that the
next process loads it in milliseconds instead of compiling it again (seconds). posekit's kernels go:

- into the package's own ``__pycache__`` folders, beside the sources (numba's place), when the package folder is
  writable (a development checkout, a user's virtual environment);
- else (a read-only install: a system ``site-packages``, a container image, a folder without write permission
  bits) into a user cache folder: ``$POSEKIT_CACHE_DIR``, else ``$XDG_CACHE_HOME/posekit``, else
  ``~/.cache/posekit``, in a sub-folder per posekit version, Python, numba and kernel sources
  (:func:`cache_tag`), so that a reinstall of the same sources reuses the compiled kernels and another version
  never reads them;
- into ``$NUMBA_CACHE_DIR`` when that is set (numba's own setting; the benchmarks point it at a scratch folder).

Freshness: numba keys a cached kernel by its own source file's contents. A kernel that calls kernels of another
posekit module (``posekit.smooth._kernels`` calls ``posekit._kernels``) inlines them, so it is also stale when that
module changes: here a file's stamp hashes the file and every posekit kernel module it imports, transitively
(:func:`source_stamp`). A cached kernel is used only when that stamp, numba's version, Python's and the CPU match.

:func:`install` registers the locations with numba; :mod:`posekit._batch` calls it before any posekit kernel is
defined.
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
import sys
from pathlib import Path
from typing import Any

__all__ = ["PACKAGE_DIR", "user_cache_root", "cache_tag", "source_stamp", "writable", "cache_dir_for", "install",
           "skip_blas_probe"]

PACKAGE_DIR = Path(__file__).resolve().parent
_IMPORT = re.compile(r"^[ \t]*from[ \t]+(\.+)([\w.]*)[ \t]+import[ \t]+(\([^)]*\)|[^\n]*)", re.MULTILINE)
# a kernel module: numba or posekit's jit decorator imported at module level
_KERNEL_MARK = re.compile(r"^(import numba|from numba|from \.+_batch import [^\n]*\bjit\b)", re.MULTILINE)


def user_cache_root() -> Path:
    """The user cache folder of posekit: ``$POSEKIT_CACHE_DIR``, else ``$XDG_CACHE_HOME/posekit``, else
    ``~/.cache/posekit``."""
    explicit = os.environ.get("POSEKIT_CACHE_DIR")
    if explicit:
        return Path(explicit)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "posekit"


def writable(folder: str | os.PathLike[str]) -> bool:
    """True when posekit writes its cache into ``folder``: the process may write there and the folder has a
    write permission bit (a folder made read-only with ``chmod a-w`` is read-only here even for root)."""
    try:
        mode = os.stat(folder).st_mode
    except OSError:
        return False
    return bool(mode & 0o222) and os.access(folder, os.W_OK)


def _in_package(py_file: str | os.PathLike[str]) -> bool:
    try:
        return Path(py_file).resolve().is_relative_to(PACKAGE_DIR)
    except OSError:
        return False


def _module_file(package_dir: Path, dotted: str) -> Path | None:
    p = package_dir.joinpath(*dotted.split(".")) if dotted else package_dir
    if p.with_suffix(".py").is_file():
        return p.with_suffix(".py")
    if (p / "__init__.py").is_file():
        return p / "__init__.py"
    return None


@functools.cache
def _kernel_imports(path: Path) -> tuple[Path, ...]:
    """The posekit kernel modules (files that use numba) that the module at ``path`` imports relatively."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError:
        return ()
    found = []
    for dots, module, names in _IMPORT.findall(text):
        base = path.parent
        for _ in range(len(dots) - 1):
            base = base.parent
        candidates = [_module_file(base, module)]
        if not module:  # ``from . import a, b``: the names are modules
            candidates = [_module_file(base, n.split()[0]) for n in names.strip("()").split(",") if n.split()]
        for c in candidates:
            if c is not None and c != path and c.resolve().is_relative_to(PACKAGE_DIR):
                try:
                    if _KERNEL_MARK.search(c.read_text(encoding="utf-8")):
                        found.append(c.resolve())
                except OSError:
                    pass
    return tuple(sorted(set(found)))


def _closure(path: Path) -> list[Path]:
    seen: dict[Path, None] = {path: None}
    todo = [path]
    while todo:
        for dep in _kernel_imports(todo.pop()):
            if dep not in seen:
                seen[dep] = None
                todo.append(dep)
    return sorted(seen)


@functools.cache
def _stamp(path: Path, mtime_ns: int, size: int) -> str:
    h = hashlib.sha256()
    for p in _closure(path):
        h.update(str(p.relative_to(PACKAGE_DIR)).encode())
        h.update(b"\0")
        h.update(p.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def source_stamp(py_file: str | os.PathLike[str]) -> str:
    """The freshness stamp of the kernels defined in ``py_file``: the SHA-256 of that file and of every posekit
    kernel module it imports (transitively), so that a change to an inlined callee in another file makes its
    callers' cached code stale too."""
    p = Path(py_file).resolve()
    st = p.stat()
    return _stamp(p, st.st_mtime_ns, st.st_size)


@functools.lru_cache(maxsize=1)
def cache_tag() -> str:
    """The sub-folder of the user cache folder for this install: posekit's version, Python's, numba's, and a hash
    of all of posekit's kernel sources, e.g. ``0.1.0-py311-numba0.68.1-3f2a9c1b0d4e``."""
    import numba

    from . import __version__

    h = hashlib.sha256()
    for p in sorted(PACKAGE_DIR.rglob("*.py")):
        try:
            text = p.read_bytes()
        except OSError:
            continue
        if _KERNEL_MARK.search(text.decode("utf-8", "replace")):
            h.update(str(p.relative_to(PACKAGE_DIR)).encode() + b"\0" + text + b"\0")
    return f"{__version__}-py{sys.version_info[0]}{sys.version_info[1]}-numba{numba.__version__}-{h.hexdigest()[:12]}"


def cache_dir_for(py_file: str | os.PathLike[str]) -> Path:
    """Where the kernels of ``py_file`` (a posekit module) are cached: its package folder's ``__pycache__`` when
    writable, else the user cache folder's ``cache_tag()/posekit/<sub-package>`` (``$NUMBA_CACHE_DIR`` aside)."""
    p = Path(py_file).resolve()
    in_tree = p.parent / "__pycache__"
    if writable(p.parent) and (not in_tree.exists() or writable(in_tree)):
        return in_tree
    rel = p.parent.relative_to(PACKAGE_DIR.parent)
    return user_cache_root() / cache_tag() / rel


_installed = False
_skip_blas_probe = False


def skip_blas_probe() -> None:
    """In a posekit command's process: start numba without its probe for SciPy's BLAS.

    When numba starts its compiler it imports ``scipy.linalg`` (0.25 s where SciPy is installed) only to learn
    whether BLAS is there, which changes nothing that posekit's kernels use (numba's own ``np.dot`` and
    ``np.linalg`` still import it when they are compiled, so they still work). Called by the command-line
    interface, whose processes run posekit's kernels only; library users' processes are left as they are."""
    global _skip_blas_probe
    _skip_blas_probe = True
    if _installed:
        _numba_without_blas_probe()


def _numba_without_blas_probe() -> None:
    if "numba.np.arraymath" in sys.modules or "scipy.linalg" in sys.modules:
        return  # numba's target already started, or scipy.linalg loaded anyway: nothing to save
    key = "scipy.linalg.cython_blas"
    sys.modules[key] = None  # type: ignore[assignment]  # makes the probe's import fail at once
    try:
        import numba.np.arraymath  # noqa: F401  (numba's module that probes, imported now without scipy)
    finally:
        if sys.modules.get(key, 0) is None:
            del sys.modules[key]


def install() -> None:
    """Register posekit's cache locations with numba (idempotent): the first of numba's locators for posekit's
    files, ahead of numba's own (which stay in place for every other file)."""
    global _installed
    if _installed:
        return
    if _skip_blas_probe:
        _numba_without_blas_probe()
    from numba.core import caching, config

    ensured: set[str] = set()

    class _Mixin:
        _py_file: str

        def get_source_stamp(self) -> Any:
            return source_stamp(self._py_file)

        def ensure_cache_path(self) -> None:  # once per folder and process (numba checks once per function)
            path = self.get_cache_path()  # type: ignore[attr-defined]
            if path not in ensured:
                caching._CacheLocator.ensure_cache_path(self)  # type: ignore[arg-type]
                ensured.add(path)

    class PosekitNumbaDirLocator(_Mixin, caching.UserProvidedCacheLocator):  # type: ignore[misc]
        """``$NUMBA_CACHE_DIR`` set: numba's folder there, posekit's stamp."""

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> Any:
            if not _in_package(py_file):
                return None
            return super().from_function(py_func, py_file)

    class PosekitLocator(_Mixin, caching._CacheLocator):  # type: ignore[misc]
        """The package's ``__pycache__`` when writable, else the user cache folder (:func:`cache_dir_for`)."""

        def __init__(self, py_func: Any, py_file: str) -> None:
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = str(cache_dir_for(py_file))

        def get_cache_path(self) -> str:
            return self._cache_path

        def get_disambiguator(self) -> str:
            return str(self._lineno)

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> Any:
            if getattr(config, "CACHE_DIR", "") or not _in_package(py_file) or not os.path.exists(py_file):
                return None
            self = cls(py_func, py_file)
            try:
                self.ensure_cache_path()
            except OSError:
                return None
            return self

    caching.CacheImpl._locator_classes[:0] = [PosekitNumbaDirLocator, PosekitLocator]
    _installed = True
