"""Regression suites: run any pose estimator on synthetic scenes and compare it with thresholds and baselines.

A **suite file** (JSON; every field is checked and errors name the file and the dotted field)::

    {"description": "...",                                    # optional
     "estimator": "posekit:charuco",                          # optional: default estimator of every scene
     "scenes": [{"spec": "charuco_default",                   # a name from synthetic_data/ or a spec file path
                 "name": "default",                           # optional; default the spec's file stem; unique
                 "frames": 30, "size": [400, 300],            # optional reduced render (SceneSpec.reduced)
                 "align": "none",                             # none | se3 | sim3 | so3 (default none)
                 "max": {"ape_rot_deg_rmse": 0.05, "ape_trans_m_rmse": 0.002, "rpe_rot_deg_max": 0.2},
                 "min": {"diag.n_points": 20},                # optional lower bounds
                 "min_estimated": 0.95,                       # fraction of frames the estimate covers (default 1)
                 "timeout_s": 120,                            # default 600
                 "max_dt": 0.01,                              # association tolerance, s (default 0.01)
                 "estimator": ...}]}                          # optional, this scene's estimator

* **Metric names**: ``{ape,rpe}_{rot_deg,trans_m}_{rmse,mean,median,max}`` (posekit's APE / RPE, evo's
  definitions: :mod:`posekit.evaluate`; RPE over consecutive frames), and a percentile ``..._pNN``
  (``NN`` = 1..99, numpy's linear rule); ``nees_mean`` (mean normalised estimation error squared
  ``eᵀΣ⁻¹e / 6`` over the frames, for estimates that carry a covariance, with ``align`` ``none``); and
  ``diag.NAME`` for a figure the estimator reports itself (:class:`Estimate` ``diagnostics``).
  ``estimated`` (the fraction of the scene's frames matched by an estimate) is checked by ``min_estimated``.
* **align**: ``none``, ``se3`` and ``sim3`` are :func:`posekit.evaluate.align` (Umeyama on the camera centres);
  ``so3`` rotates the estimate by the rotation that best maps its orientations onto the truth's
  (:func:`posekit.estimate.best_rotation_alignment`, chordal L2), for estimators that give orientations only.
* **estimator** (a scene's, the suite's, or the command line's, which wins): ``"posekit:charuco"`` or
  ``"posekit:features"`` (built in), another string is a shell command (``{scene}`` and ``{output}`` are
  replaced by the shell-quoted scene folder and output file), ``{"command": "...", "output_format": "tum"}``,
  or ``{"python": "module:function"}`` / ``{"python": "file.py:function"}`` (relative to the suite's folder):
  a function taking the scene folder (a :class:`~pathlib.Path`) and returning a
  :class:`~posekit.trajectory.Trajectory` or an :class:`Estimate`.

Scenes are rendered once into a :class:`SceneCache` (default ``$XDG_CACHE_HOME/posekit/scenes`` or
``~/.cache/posekit/scenes``), keyed by the validated spec's content, the frames and size, posekit's version and
the renderer's source. An estimator that fails, exceeds its timeout, writes nothing or writes a malformed file
makes a failed scene (with the last lines of its stderr); the other scenes still run. Bad suite files, baselines
and estimator names raise :class:`~posekit.errors.PosekitError` before anything runs.

This module returns result objects (:class:`SuiteResult`) and prints nothing; ``posekit regress`` prints them.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import importlib.util
import io
import json
import math
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import traceback
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import quat as Q
from .errors import PosekitError
from .pose import Pose
from .synth._fields import FieldReader, load_json_object
from .synth.spec import SceneSpec, load_spec
from .trajectory import Trajectory, TrajectoryView, as_trajectory

__all__ = [
    "ALIGNS",
    "BASELINE_FORMAT",
    "BUILTIN_ESTIMATORS",
    "Baseline",
    "CachedScene",
    "Check",
    "CommandEstimator",
    "Estimate",
    "Estimator",
    "EstimatorFailed",
    "OUTPUT_FORMATS",
    "PythonEstimator",
    "SceneCache",
    "SceneConfig",
    "SceneResult",
    "Suite",
    "SuiteResult",
    "align_for_evaluation",
    "builtin_estimator",
    "check_metric_name",
    "compare_to_baseline",
    "default_cache_dir",
    "estimator_from_string",
    "junit_xml",
    "load_baseline",
    "load_suite",
    "measure",
    "python_estimator",
    "resolve_spec",
    "run_suite",
    "spec_names",
    "suite_from_dict",
]

ALIGNS = ("none", "se3", "sim3", "so3")
STATS = ("rmse", "mean", "median", "max")
BASE_METRICS = tuple(f"{k}_{p}_{s}" for k in ("ape", "rpe") for p in ("rot_deg", "trans_m") for s in STATS)
_METRIC_RE = re.compile(r"^(ape|rpe)_(rot_deg|trans_m)_(rmse|mean|median|max|p([1-9][0-9]?))$")
_DIAG_RE = re.compile(r"^diag\.[A-Za-z_][A-Za-z0-9_]*$")
BASELINE_FORMAT = "posekit-regress-baseline"
# --output-format -> the extension of {output} ("" = a folder: a COLMAP model)
OUTPUT_FORMATS = {"tum": ".tum", "euroc": ".csv", "kitti": ".kitti", "json": ".json", "colmap": ""}
DEFAULT_TIMEOUT_S = 600.0
TAIL_LINES = 12

_SCENE_FIELDS = ("spec", "name", "frames", "size", "align", "max", "min", "min_estimated", "timeout_s", "max_dt",
                 "estimator")
_SUITE_FIELDS = ("description", "estimator", "scenes")


# ---------------------------------------------------------------------------------------------- metric names
def check_metric_name(name: Any, where: str = "metric") -> str:
    """Validate a metric name (module docstring); raise naming ``where`` and the accepted forms."""
    if isinstance(name, str) and (_METRIC_RE.match(name) or _DIAG_RE.match(name) or name == "nees_mean"):
        return name
    hint = ""
    if isinstance(name, str) and name == "estimated":
        hint = " (the estimated fraction is checked by min_estimated)"
    raise PosekitError(
        f"{where}: unknown metric {name!r}{hint}; expected {{ape,rpe}}_{{rot_deg,trans_m}}_"
        f"{{rmse,mean,median,max,pNN}}, nees_mean or diag.NAME"
    )


def _is_error_metric(name: str) -> bool:
    return bool(_METRIC_RE.match(name))


# ---------------------------------------------------------------------------------------------- scene specs
def _spec_dirs() -> list[Path]:
    """Where spec names are looked up: ``synthetic_data/`` beside the package (a checkout or an editable
    install), then ``posekit/synthetic_data/`` (a wheel that ships the specs)."""
    here = Path(__file__).resolve().parent
    return [d for d in (here.parent / "synthetic_data", here / "synthetic_data") if d.is_dir()]


def spec_names() -> list[str]:
    """The spec names a suite may use (``synthetic_data/*.json``)."""
    names: set[str] = set()
    for d in _spec_dirs():
        names.update(p.stem for p in d.glob("*.json"))
    return sorted(names)


def resolve_spec(value: str, base_dir: Path | None = None, where: str = "spec") -> Path:
    """The spec file that a suite's ``spec`` names: a path (it ends in ``.json`` or holds a ``/``; relative to
    ``base_dir``) or a name from ``synthetic_data/``. An unknown name or a missing file raises naming ``where``."""
    if not isinstance(value, str) or not value:
        raise PosekitError(f"{where}: expected a spec name or a spec file path, got {value!r}")
    if value.endswith(".json") or "/" in value or os.sep in value:
        p = Path(value).expanduser()
        if not p.is_absolute() and base_dir is not None:
            p = base_dir / p
        if p.is_file():
            return p
        if "/" not in value and os.sep not in value:  # "charuco_default.json": also a name
            for d in _spec_dirs():
                if (d / value).is_file():
                    return d / value
        raise PosekitError(f"{where}: no such spec file {p}")
    for d in _spec_dirs():
        if (d / f"{value}.json").is_file():
            return d / f"{value}.json"
    raise PosekitError(f"{where}: unknown spec {value!r}; known: {', '.join(spec_names()) or '(none found)'}, "
                       f"or give a path to a spec file")


# ---------------------------------------------------------------------------------------------- scene cache
def default_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/posekit/scenes`` when ``XDG_CACHE_HOME`` is an absolute path, else
    ``~/.cache/posekit/scenes``."""
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(xdg) if xdg and os.path.isabs(xdg) else Path.home() / ".cache"
    return base / "posekit" / "scenes"


_RENDERER_DIGEST: str | None = None


def _renderer_digest() -> str:
    """sha256 of the renderer's source (``posekit/synth/*.py``): a changed renderer never reuses old scenes."""
    global _RENDERER_DIGEST
    if _RENDERER_DIGEST is None:
        h = hashlib.sha256()
        for p in sorted((Path(__file__).resolve().parent / "synth").glob("*.py")):
            h.update(p.name.encode())
            h.update(p.read_bytes())
        _RENDERER_DIGEST = h.hexdigest()
    return _RENDERER_DIGEST


def _key_inputs(spec: SceneSpec) -> dict[str, Any]:
    from . import __version__

    d = spec.to_dict()
    motion = d["motion"]
    if motion.get("type") == "tum":  # the poses file's content, not its path
        path = Path(motion.pop("_path"))
        motion["file_sha256"] = hashlib.sha256(path.read_bytes()).hexdigest()
    return {"spec": d, "frames": spec.frames, "size": [spec.camera.width, spec.camera.height],
            "posekit": __version__, "renderer": _renderer_digest()}


@dataclass(frozen=True)
class CachedScene:
    """A scene folder from the cache: ``path``, whether this call ``rendered`` it, and the ``seconds`` it took
    (render, or check of the existing folder)."""

    path: Path
    rendered: bool
    seconds: float


class SceneCache:
    """Rendered scenes on disk, one folder per (spec content, frames, size, posekit version, renderer source).

    Rendering is atomic: a scene is rendered into a temporary folder ``.tmp-*`` beside its final place and renamed
    when complete, so a run that is killed, or two runs at once, never leave a partial scene that is reused
    (temporary folders older than a day are removed). A cached scene is read back (``read_scene``) before its
    first use in a process; a damaged one raises, naming the folder to delete.

    Args:
        root: the cache folder (created when needed); ``None``: :func:`default_cache_dir`.
    """

    def __init__(self, root: str | os.PathLike[str] | None = None):
        self.root = Path(root).expanduser() if root is not None else default_cache_dir()
        self._checked: dict[Path, Path] = {}

    def key(self, spec: SceneSpec) -> str:
        """The hex sha256 of what the render depends on (see the class docstring)."""
        text = json.dumps(_key_inputs(spec), sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()

    def folder(self, spec: SceneSpec) -> Path:
        """The cache folder of ``spec`` (rendered or not)."""
        safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", spec.name)[:60] or "scene"
        return self.root / f"{safe}-{spec.frames}f-{spec.camera.width}x{spec.camera.height}-{self.key(spec)[:16]}"

    def get(self, spec: SceneSpec, *, progress: Any = None) -> CachedScene:
        """The scene folder of ``spec`` (already reduced to its frames and size), rendered when not cached."""
        from .synth.scene import read_scene, render_scene

        t0 = time.perf_counter()
        final = self.folder(spec)
        if final in self._checked:
            return CachedScene(final, False, time.perf_counter() - t0)
        if final.is_dir():
            try:
                read_scene(final)
            except PosekitError as exc:
                raise PosekitError(f"{final}: damaged cached scene ({exc}); delete this folder") from None
            self._checked[final] = final
            return CachedScene(final, False, time.perf_counter() - t0)
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix=f".tmp-{final.name}-", dir=self.root))
        except OSError as exc:
            raise PosekitError(f"cache: cannot create a scene folder in {self.root} ({exc.strerror or exc})") from None
        self._remove_stale(keep=tmp)
        try:
            render_scene(spec, tmp, progress=progress)
            info = {"key": self.key(spec), **_key_inputs(spec)}
            (tmp / "cache.json").write_text(json.dumps(info, indent=1, sort_keys=True, default=str) + "\n")
            try:
                os.rename(tmp, final)
            except OSError:
                if not final.is_dir():  # not a lost race: a real failure
                    raise
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
        self._checked[final] = final
        return CachedScene(final, True, time.perf_counter() - t0)

    def scene(self, spec: str | os.PathLike[str] | SceneSpec, frames: int | None = None,
              size: tuple[int, int] | None = None, *, progress: Any = None) -> Path:
        """The cached scene folder of ``spec`` (a :class:`SceneSpec`, a spec file path or a name from
        ``synthetic_data/``) with ``frames`` frames at ``size = (width, height)`` (``None``: the spec's)."""
        if isinstance(spec, SceneSpec):
            s = spec
        else:
            s = load_spec(resolve_spec(os.fspath(spec), Path.cwd()))
        if frames is not None or size is not None:
            s = s.reduced(size=size, frames=frames)
        return self.get(s, progress=progress).path

    def _remove_stale(self, keep: Path, max_age_s: float = 86400.0) -> None:
        now = time.time()
        for p in self.root.glob(".tmp-*"):
            with contextlib.suppress(OSError):
                if p != keep and now - p.stat().st_mtime > max_age_s:
                    shutil.rmtree(p, ignore_errors=True)


# ---------------------------------------------------------------------------------------------- estimators
@dataclass(frozen=True)
class Estimate:
    """What an in-process estimator may return instead of a bare Trajectory.

    Attributes:
        trajectory: ``world_from_cam`` :class:`~posekit.trajectory.Trajectory` of the frames estimated.
        diagnostics: figures the estimator reports about itself (name -> number), checked as ``diag.NAME``.
        failures: frames without a pose (image name -> reason), reported as they are.
        raw: anything else (the built-ins keep their :class:`~posekit.estimate.EstimateResult`); not reported.
    """

    trajectory: Trajectory
    diagnostics: Mapping[str, float] = field(default_factory=dict)
    failures: Mapping[str, str] = field(default_factory=dict)
    raw: Any = field(default=None, repr=False, compare=False)


class EstimatorFailed(Exception):
    """An estimator failed on one scene: ``reason`` (one line) and ``tail`` (the last lines of its stderr, or of
    the traceback of its own code). A failed scene, not an error of posekit's."""

    def __init__(self, reason: str, tail: Sequence[str] = ()):
        super().__init__(reason)
        self.reason = reason
        self.tail = list(tail)


def _tail(text: str | bytes | None, n: int = TAIL_LINES) -> list[str]:
    if text is None:
        return []
    if isinstance(text, bytes):
        text = text.decode("utf-8", errors="replace")
    lines = [ln.rstrip() for ln in text.splitlines() if ln.strip()]
    return lines[-n:]


class Estimator:
    """Base of the estimators: ``label`` (for reports) and :meth:`run`."""

    label: str = "estimator"

    def run(self, scene_dir: Path, work_dir: Path, timeout_s: float) -> Estimate:
        """Estimate the scene in ``scene_dir`` (an empty ``work_dir`` is its own); raise :class:`EstimatorFailed`."""
        raise NotImplementedError


class CommandEstimator(Estimator):
    """A shell command run once per scene: ``{scene}`` and ``{output}`` in ``command`` are replaced by the
    shell-quoted scene folder and the file to write (``estimate`` + the extension of ``output_format``: see
    :data:`OUTPUT_FORMATS`). The command runs in its own process group, killed (TERM, then KILL after 2 s) when it
    exceeds the timeout; its stdout and stderr are captured."""

    def __init__(self, command: str, output_format: str = "tum", where: str = "--estimator"):
        if not isinstance(command, str) or not command.strip():
            raise PosekitError(f"{where}: expected a shell command, got {command!r}")
        missing = [p for p in ("{scene}", "{output}") if p not in command]
        if missing:
            raise PosekitError(f"{where}: the command must contain {' and '.join(missing)} "
                               f"(replaced by the scene folder and the file to write), got {command!r}")
        fmt = str(output_format).lower()
        if fmt not in OUTPUT_FORMATS:
            raise PosekitError(f"{where}: output_format: expected one of {', '.join(OUTPUT_FORMATS)}, "
                               f"got {output_format!r}")
        self.command = command
        self.output_format = fmt
        self.label = command

    def output_path(self, work_dir: Path) -> Path:
        return work_dir / f"estimate{OUTPUT_FORMATS[self.output_format]}"

    def run(self, scene_dir: Path, work_dir: Path, timeout_s: float) -> Estimate:
        from .io import read_trajectory

        output = self.output_path(work_dir)
        if output.is_dir():
            shutil.rmtree(output)
        elif output.exists():
            output.unlink()
        cmd = self.command.replace("{scene}", shlex.quote(str(scene_dir))).replace("{output}", shlex.quote(str(output)))
        try:
            proc = subprocess.Popen(cmd, shell=True, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, start_new_session=True)
        except OSError as exc:
            raise EstimatorFailed(f"could not start: {exc}") from None
        try:
            out, err = proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            out, err = _kill_group(proc)
            raise EstimatorFailed(f"timed out after {timeout_s:g} s (killed)", _tail(err) or _tail(out)) from None
        tail = _tail(err) or _tail(out)
        if proc.returncode < 0:
            try:
                sig = signal.Signals(-proc.returncode).name
            except ValueError:
                sig = str(-proc.returncode)
            raise EstimatorFailed(f"killed by signal {sig}", tail)
        if proc.returncode != 0:
            reason = f"exited with status {proc.returncode}"
            if 128 < proc.returncode < 128 + 65:  # how a shell reports a child killed by a signal
                with contextlib.suppress(ValueError):
                    reason += f" (killed by signal {signal.Signals(proc.returncode - 128).name})"
            raise EstimatorFailed(reason, tail)
        if not output.exists():
            raise EstimatorFailed(f"exited with status 0 but wrote nothing to {output}", tail)
        try:
            traj = read_trajectory(output, format=self.output_format)
        except PosekitError as exc:
            raise EstimatorFailed(f"wrote a malformed {self.output_format} file: {exc}", tail) from None
        return Estimate(traj)


def _kill_group(proc: subprocess.Popen) -> tuple[bytes, bytes]:
    out: bytes = b""
    err: bytes = b""
    for sig, wait in ((signal.SIGTERM, 2.0), (signal.SIGKILL, 5.0)):
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(proc.pid, sig)
        try:
            o, e = proc.communicate(timeout=wait)
            return out + (o or b""), err + (e or b"")
        except subprocess.TimeoutExpired:
            continue
    return out, err


class _Timeout(BaseException):
    """Raised by the alarm inside an in-process estimator (a BaseException, so that ``except Exception`` in the
    estimator does not swallow it)."""


class PythonEstimator(Estimator):
    """An in-process function ``function(scene_dir: Path) -> Trajectory | Estimate``.

    Its stdout and stderr (Python's) are captured. The timeout interrupts it with ``SIGALRM`` when run from the
    main thread (code inside a C extension is interrupted when it returns to Python); from another thread it
    is waited for up to the timeout and then left running.
    """

    def __init__(self, function: Callable[[Path], Any], label: str | None = None):
        if not callable(function):
            raise PosekitError(f"estimator: expected a callable, got {type(function).__name__}")
        self.function = function
        self.label = label or f"{getattr(function, '__module__', '?')}:{getattr(function, '__qualname__', '?')}"

    def run(self, scene_dir: Path, work_dir: Path, timeout_s: float) -> Estimate:
        buf_out, buf_err = io.StringIO(), io.StringIO()
        try:
            with contextlib.redirect_stdout(buf_out), contextlib.redirect_stderr(buf_err):
                value = _call_with_timeout(self.function, scene_dir, timeout_s)
        except _Timeout:
            raise EstimatorFailed(f"timed out after {timeout_s:g} s (interrupted)",
                                  _tail(buf_err.getvalue()) or _tail(buf_out.getvalue())) from None
        except Exception as exc:  # noqa: BLE001 - whatever the user's function raises is a failed scene
            frames = exc.__traceback__
            while frames is not None and frames.tb_frame.f_code.co_filename == __file__:  # posekit's own frames
                frames = frames.tb_next
            lines = _tail(buf_err.getvalue(), 4) + _tail("".join(traceback.format_exception(type(exc), exc, frames)))
            raise EstimatorFailed(f"raised {type(exc).__name__}: {exc}", lines[-TAIL_LINES:]) from None
        tail = _tail(buf_err.getvalue())
        if isinstance(value, Estimate):
            if not isinstance(value.trajectory, (Trajectory, TrajectoryView)):
                raise EstimatorFailed(f"returned an Estimate whose trajectory is a "
                                      f"{type(value.trajectory).__name__}, expected a posekit.Trajectory", tail)
            return Estimate(as_trajectory(value.trajectory), dict(value.diagnostics), dict(value.failures), value.raw)
        if isinstance(value, (Trajectory, TrajectoryView)):
            return Estimate(as_trajectory(value))
        raise EstimatorFailed(f"returned {type(value).__name__}, expected a posekit.Trajectory or a "
                              f"posekit.regress.Estimate", tail)


def _call_with_timeout(fn: Callable[[Path], Any], arg: Path, timeout_s: float) -> Any:
    if threading.current_thread() is threading.main_thread() and hasattr(signal, "setitimer"):
        def on_alarm(signum: int, frame: Any) -> None:
            raise _Timeout()

        previous = signal.signal(signal.SIGALRM, on_alarm)
        signal.setitimer(signal.ITIMER_REAL, timeout_s)
        try:
            return fn(arg)
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)
    box: dict[str, Any] = {}

    def target() -> None:
        try:
            box["value"] = fn(arg)
        except BaseException as exc:  # noqa: BLE001 - handed back to the caller's thread
            box["error"] = exc

    worker = threading.Thread(target=target, daemon=True, name="posekit-regress-estimator")
    worker.start()
    worker.join(timeout_s)
    if worker.is_alive():
        raise _Timeout()
    if "error" in box:
        raise box["error"]
    return box.get("value")


def python_estimator(target: str, base_dir: Path | None = None, where: str = "--python") -> PythonEstimator:
    """Load ``module:function`` (an importable module, with the current folder on the path) or
    ``path/file.py:function`` (relative to ``base_dir``) as a :class:`PythonEstimator`; errors name ``where``."""
    if not isinstance(target, str) or target.count(":") < 1:
        raise PosekitError(f"{where}: expected MODULE:FUNCTION or FILE.py:FUNCTION, got {target!r}")
    mod_name, _, func_name = target.rpartition(":")
    if not mod_name or not func_name.isidentifier():
        raise PosekitError(f"{where}: expected MODULE:FUNCTION or FILE.py:FUNCTION, got {target!r}")
    try:
        if mod_name.endswith(".py") or "/" in mod_name or os.sep in mod_name:
            path = Path(mod_name).expanduser()
            if not path.is_absolute() and base_dir is not None:
                path = base_dir / path
            if not path.is_file():
                raise PosekitError(f"{where}: no such Python file {path}")
            unique = "_posekit_estimator_" + hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:12]
            spec = importlib.util.spec_from_file_location(unique, path)
            if spec is None or spec.loader is None:
                raise PosekitError(f"{where}: cannot load {path} as a Python module")
            module = importlib.util.module_from_spec(spec)
            sys.modules[unique] = module
            spec.loader.exec_module(module)
        else:
            added = os.getcwd() not in sys.path
            if added:
                sys.path.insert(0, os.getcwd())
            try:
                module = importlib.import_module(mod_name)
            finally:
                if added:
                    sys.path.remove(os.getcwd())
    except PosekitError:
        raise
    except Exception as exc:  # noqa: BLE001 - importing the user's module can raise anything
        raise PosekitError(f"{where}: importing {mod_name!r} failed: {type(exc).__name__}: {exc}") from None
    fn = getattr(module, func_name, None)
    if fn is None:
        raise PosekitError(f"{where}: module {mod_name!r} has no attribute {func_name!r}")
    if not callable(fn):
        raise PosekitError(f"{where}: {target!r} is a {type(fn).__name__}, expected a function")
    return PythonEstimator(fn, label=target)


def _median(values: Iterable[float | None]) -> float | None:
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    return float(np.median(v)) if v else None


def _estimate_builtin(scene_dir: Path, method: str) -> Estimate:
    from .estimate import from_scene

    res = from_scene(scene_dir, method=method)
    if res.trajectory is None:
        raise PosekitError(f"posekit:{method}: no frame of {scene_dir} could be estimated ({len(res.frames)} tried)")
    reasons = list(res.failures.values())
    diag: dict[str, float] = {
        "n_frames": len(res.frames),
        "n_estimated": res.n_estimated,
        "n_failed": len(res.failures),
        "n_unaccounted": len(res.frames) - res.n_estimated - len(res.failures),
        "n_disagreements": len(res.disagreements),
    }
    ok = [f for f in res.frames if f.ok]
    if method == "charuco":
        board = sum(r.startswith("board not found") for r in reasons)
        few = sum(r.startswith("too few corners") for r in reasons)
        diag.update(n_failed_board_not_found=board, n_failed_too_few_corners=few,
                    n_failed_other=len(reasons) - board - few)
        figures = {
            "median_rms_px": _median(f.rms_px for f in ok),
            "median_n_points": _median(f.n_points for f in ok),
            "median_colmap_cov_ratio": _median(f.colmap_cov_ratio for f in ok),
        }
        col = [f.colmap_rotation_deg for f in ok if f.colmap_rotation_deg is not None]
        figures["max_colmap_rotation_deg"] = float(max(col)) if col else None
        diag.update({k: v for k, v in figures.items() if v is not None})
    else:
        diag["n_pairs_used"] = int(sum(bool(p.get("used")) for p in res.pairs))
        diag["n_chained"] = 0 if res.chained is None else len(res.chained)
    return Estimate(res.trajectory, diag, dict(res.failures), raw=res)


def _charuco(scene_dir: Path) -> Estimate:
    """posekit's ChArUco estimator (:func:`posekit.estimate.from_scene`, ``method="charuco"``)."""
    return _estimate_builtin(scene_dir, "charuco")


def _features(scene_dir: Path) -> Estimate:
    """posekit's feature-based estimator (``method="features"``; orientations only: use ``align: so3``)."""
    return _estimate_builtin(scene_dir, "features")


BUILTIN_ESTIMATORS: dict[str, Callable[[Path], Estimate]] = {"charuco": _charuco, "features": _features}


def builtin_estimator(name: str, where: str = "--estimator") -> PythonEstimator:
    """``posekit:charuco`` or ``posekit:features`` (the ``posekit:`` prefix optional) as an estimator.

    Diagnostics (``diag.NAME``): ``n_frames``, ``n_estimated``, ``n_failed``, ``n_unaccounted`` (frames neither
    estimated nor reported failed), ``n_disagreements`` (pycolmap cross-check); ChArUco adds
    ``n_failed_board_not_found``, ``n_failed_too_few_corners``, ``n_failed_other``, ``median_rms_px``,
    ``median_n_points``, ``max_colmap_rotation_deg`` and ``median_colmap_cov_ratio``; features add
    ``n_pairs_used`` and ``n_chained``.
    """
    short = name.split(":", 1)[1] if name.startswith("posekit:") else name
    fn = BUILTIN_ESTIMATORS.get(short)
    if fn is None:
        known = ", ".join(f"posekit:{k}" for k in BUILTIN_ESTIMATORS)
        raise PosekitError(f"{where}: unknown built-in estimator {name!r}; built-ins: {known}")
    return PythonEstimator(fn, label=f"posekit:{short}")


def estimator_from_string(value: str, output_format: str = "tum", where: str = "--estimator") -> Estimator:
    """``posekit:NAME`` is a built-in (:func:`builtin_estimator`); anything else a :class:`CommandEstimator`."""
    if isinstance(value, str) and value.startswith("posekit:"):
        return builtin_estimator(value, where)
    return CommandEstimator(value, output_format, where)


def _estimator_field(r: FieldReader, key: str, base_dir: Path) -> Estimator | None:
    if not r.has(key):
        return None
    value = r.raw(key)
    where = f"{r.source}: {r.name(key)}"
    if isinstance(value, str):
        return estimator_from_string(value, "tum", where)
    if isinstance(value, dict):
        e = r.sub(key)
        unknown = sorted(set(value) - {"command", "output_format", "python"})
        if unknown:
            raise e.fail(unknown[0], "unknown field (known: command, output_format, python)")
        if e.has("python") == e.has("command"):
            raise r.fail(key, "expected exactly one of \"command\" and \"python\"", value)
        if e.has("python"):
            if e.has("output_format"):
                raise e.fail("output_format", "goes with \"command\", not with \"python\"", value["output_format"])
            return python_estimator(e.string("python"), base_dir, f"{where}.python")
        return CommandEstimator(e.string("command"), e.string("output_format", "tum"), f"{where}.command")
    raise r.fail(key, "expected \"posekit:charuco\", \"posekit:features\", a shell command, "
                      "{\"command\": ...} or {\"python\": \"module:function\"}", value)


# ---------------------------------------------------------------------------------------------- suites
@dataclass(frozen=True)
class SceneConfig:
    """One scene of a suite, validated (see the module docstring for the fields).

    ``spec`` is the spec already reduced to ``frames`` and ``size``; ``spec_path`` its file.
    """

    name: str
    spec_path: Path
    spec: SceneSpec
    frames: int
    size: tuple[int, int]
    align: str
    max: dict[str, float]
    min: dict[str, float]
    min_estimated: float
    timeout_s: float
    max_dt: float
    estimator: Estimator | None = None
    index: int = 0

    @property
    def metrics(self) -> list[str]:
        """The metric names this scene checks, in order (``max`` first, then ``min``)."""
        return list(dict.fromkeys([*self.max, *self.min]))

    def to_dict(self) -> dict[str, Any]:
        """The scene's configuration as JSON-able data (spec as its name and file)."""
        return {"name": self.name, "spec": self.spec.name, "spec_file": str(self.spec_path), "frames": self.frames,
                "size": list(self.size), "align": self.align, "max": dict(self.max), "min": dict(self.min),
                "min_estimated": self.min_estimated, "timeout_s": self.timeout_s, "max_dt": self.max_dt,
                "estimator": None if self.estimator is None else self.estimator.label}


@dataclass(frozen=True)
class Suite:
    """A validated suite: ``scenes`` (:class:`SceneConfig`), ``source`` (the file, or None), ``description``,
    and the suite-level default ``estimator`` (or None)."""

    scenes: tuple[SceneConfig, ...]
    source: Path | None = None
    description: str = ""
    estimator: Estimator | None = None

    @property
    def name(self) -> str:
        """The suite file's stem (``"suite"`` for one built from a dict)."""
        return self.source.stem if self.source is not None else "suite"

    def scene(self, name: str) -> SceneConfig:
        for s in self.scenes:
            if s.name == name:
                return s
        raise KeyError(name)


def load_suite(path: str | os.PathLike[str]) -> Suite:
    """Read and validate a suite file (errors name the file and the dotted field)."""
    p = Path(path)
    return suite_from_dict(load_json_object(p, "suite file"), source=p, base_dir=p.parent)


def _thresholds(r: FieldReader, key: str, align: str) -> dict[str, float]:
    t = r.sub(key, {})
    out: dict[str, float] = {}
    for name in t.obj:
        check_metric_name(name, f"{t.source}: {t.name(name)}")
        if name == "nees_mean" and align != "none":
            raise t.fail(name, f"nees_mean needs align \"none\" (the covariance is in the estimate's world frame), "
                               f"this scene aligns with {align!r}")
        out[name] = t.number(name, nonneg=_is_error_metric(name))
    return out


def suite_from_dict(data: Any, source: str | os.PathLike[str] | None = None,
                    base_dir: str | os.PathLike[str] | None = None) -> Suite:
    """Validate a suite given as a dict (``source`` names it in errors; relative spec and Python file paths
    resolve against ``base_dir``, default the current folder)."""
    src: object = source if source is not None else "<suite>"
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    r = FieldReader(data, src)
    unknown = sorted(set(r.obj) - set(_SUITE_FIELDS))
    if unknown:
        raise r.fail(unknown[0], f"unknown field (known: {', '.join(_SUITE_FIELDS)})")
    description = r.string("description", "")
    default_estimator = _estimator_field(r, "estimator", base)
    raw = r.raw("scenes")
    if not isinstance(raw, list) or not raw:
        raise r.fail("scenes", "expected a non-empty list of scene objects", raw)
    scenes: list[SceneConfig] = []
    seen: dict[str, int] = {}
    for i, item in enumerate(raw):
        s = FieldReader(item, src, f"scenes[{i}]")
        unknown = sorted(set(s.obj) - set(_SCENE_FIELDS))
        if unknown:
            raise s.fail(unknown[0], f"unknown field (known: {', '.join(_SCENE_FIELDS)})")
        spec_value = s.string("spec")
        spec_path = resolve_spec(spec_value, base, f"{src}: {s.name('spec')}")
        spec = load_spec(spec_path)
        frames = s.integer("frames", spec.frames, lo=2, hi=100000)
        size_raw = s.raw("size", None)
        if size_raw is None:
            size = (spec.camera.width, spec.camera.height)
        else:
            if not isinstance(size_raw, list) or len(size_raw) != 2 or not all(
                    isinstance(v, int) and not isinstance(v, bool) for v in size_raw):
                raise s.fail("size", "expected [width, height] in whole pixels", size_raw)
            if min(size_raw) < 16 or max(size_raw) > 20000:
                raise s.fail("size", "expected width and height between 16 and 20000 pixels", size_raw)
            size = (int(size_raw[0]), int(size_raw[1]))
        try:
            reduced = spec.reduced(size=size, frames=frames)
        except PosekitError as exc:
            raise PosekitError(f"{src}: scenes[{i}]: {exc}") from None
        name = s.string("name", Path(spec_value).stem)
        if not name or any(c in name for c in "/\\\n"):
            raise s.fail("name", "expected a non-empty name without slashes or newlines", name)
        if name in seen:
            raise s.fail("name", f"repeats the name of scenes[{seen[name]}]; give each scene its own \"name\"", name)
        seen[name] = i
        align = s.string("align", "none", choices=ALIGNS)
        mx = _thresholds(s, "max", align)
        mn = _thresholds(s, "min", align)
        for k in set(mx) & set(mn):
            if mn[k] > mx[k]:
                raise s.fail("min", f"{k}: lower bound {mn[k]:g} is above the upper bound {mx[k]:g}", mn[k])
        min_estimated = s.number("min_estimated", 1.0, lo=0.0, hi=1.0)
        timeout_s = s.number("timeout_s", DEFAULT_TIMEOUT_S, positive=True)
        max_dt = s.number("max_dt", 0.01, nonneg=True)
        est = _estimator_field(s, "estimator", base)
        scenes.append(SceneConfig(name, spec_path, reduced, frames, size, align, mx, mn, min_estimated, timeout_s,
                                  max_dt, est, i))
    return Suite(tuple(scenes), Path(source) if source is not None else None, description, default_estimator)


# ---------------------------------------------------------------------------------------------- evaluation
def align_for_evaluation(est: Trajectory, ref: Trajectory, align: str, max_dt: float = 0.01) -> tuple[Trajectory, str]:
    """``(estimate, method)`` to hand :func:`posekit.evaluate.evaluate`: unchanged with ``align`` itself for
    ``none``/``se3``/``sim3``; for ``so3`` the estimate rotated, ``R_i ↦ A R_i`` and ``p_i ↦ A p_i``, by the
    chordal-L2 best rotation ``A`` of its associated orientations onto the reference's, and ``"none"``."""
    if align not in ALIGNS:
        raise PosekitError(f"align: expected one of {', '.join(ALIGNS)}, got {align!r}")
    if align != "so3":
        return est, align
    from .estimate import best_rotation_alignment
    from .evaluate import associate

    a = associate(est, ref, max_dt=max_dt)
    A = best_rotation_alignment(est.quats[a.est_index], ref.quats[a.ref_index])
    R = Q.to_matrix(A)
    return est.replace(world_from_cam=Pose(Q.multiply(A, est.quats), est.positions @ R.T)), "none"


def measure(estimate: Estimate | Trajectory, groundtruth: Trajectory, align: str = "none", max_dt: float = 0.01,
            percentiles: Iterable[int] = ()) -> dict[str, float]:
    """Every figure a suite can check, for one estimate against the scene's ground truth.

    Returns ``{metric: value}``: the 16 :data:`BASE_METRICS` (degrees, metres), ``..._pNN`` for each of
    ``percentiles``, ``estimated`` (fraction of ground-truth frames matched), ``nees_mean`` when the estimate has
    a covariance and ``align`` is ``none``, and ``diag.NAME`` for each of the estimate's diagnostics.
    """
    from .estimate import normalised_errors
    from .evaluate import ErrorStats, evaluate

    est = estimate if isinstance(estimate, Estimate) else Estimate(as_trajectory(estimate, "estimate"))
    traj, method = align_for_evaluation(est.trajectory, groundtruth, align, max_dt)
    res = evaluate(traj, groundtruth, align=method, max_dt=max_dt)
    values: dict[str, float] = {}
    pcts = sorted(set(int(p) for p in percentiles))
    for kind, r in (("ape", res.ape), ("rpe", res.rpe)):
        for part in ("rot_deg", "trans_m"):
            arr = np.asarray(getattr(r, part), dtype=np.float64)
            st = ErrorStats.of(arr)
            for s in STATS:
                values[f"{kind}_{part}_{s}"] = st[s]
            for p in pcts:
                values[f"{kind}_{part}_p{p}"] = float(np.percentile(arr, p))
    values["estimated"] = len(np.unique(res.ape.association.ref_index)) / len(groundtruth)
    if traj.covariance is not None and align == "none":
        with contextlib.suppress(PosekitError, np.linalg.LinAlgError):
            nees = normalised_errors(traj, groundtruth)
            if nees.size:
                values["nees_mean"] = float(np.mean(nees))
    for k, v in est.diagnostics.items():
        with contextlib.suppress(TypeError, ValueError):
            values[f"diag.{k}"] = float(v)
    return values


@dataclass(frozen=True)
class Check:
    """One comparison: ``value`` of ``metric`` on ``scene`` against ``limit``.

    ``kind``: ``"max"`` (``value <= limit``), ``"min"`` (``value >= limit``), ``"estimated"`` (``min_estimated``),
    or ``"baseline"`` (``limit`` is the baseline value times ``1 ± tolerance``; ``upper`` says which side).
    ``value`` is None when the figure is missing (``note`` says why), which fails.
    """

    scene: str
    metric: str
    kind: str
    value: float | None
    limit: float
    upper: bool
    passed: bool
    baseline: float | None = None
    note: str = ""

    @property
    def op(self) -> str:
        return "<=" if self.upper else ">="

    def _baseline_note(self) -> str:
        b = self.baseline if self.baseline is not None else float("nan")
        tol = abs(self.limit / b - 1) if b else 0.0
        return f"baseline {b:.6g} {'+' if self.upper else '-'}{100 * tol:.3g}%"

    @property
    def threshold(self) -> str:
        """The limit as the table shows it: ``<= 0.05``, or ``<= 0.011 (baseline 0.01 +10%)``."""
        text = f"{self.op} {self.limit:.6g}"
        if self.kind == "baseline":
            text += f" ({self._baseline_note()})"
        return text

    def message(self) -> str:
        """``scene: metric = value > limit (kind)``: the failure line ``posekit regress`` prints."""
        if self.value is None:
            return f"{self.scene}: {self.metric}: {self.note or 'no value'} (limit {self.op} {self.limit:.6g})"
        rel = ("<=" if self.value <= self.limit else ">") if self.upper else (">=" if self.value >= self.limit else "<")
        what = {"max": "max", "min": "min", "estimated": "min_estimated"}.get(self.kind) or self._baseline_note()
        return f"{self.scene}: {self.metric} = {self.value:.6g} {rel} {self.limit:.6g} ({what})"

    def to_dict(self) -> dict[str, Any]:
        return {"metric": self.metric, "kind": self.kind, "value": self.value, "op": self.op, "limit": self.limit,
                "baseline": self.baseline, "passed": self.passed, "note": self.note or None}


def _check(scene: str, metric: str, kind: str, values: Mapping[str, float], limit: float, upper: bool,
           baseline: float | None = None) -> Check:
    v = values.get(metric)
    if v is None:
        if metric.startswith("diag."):
            note = "not reported by the estimator"
        elif metric == "nees_mean":
            note = "not available (the estimate has no covariance, or its frames do not match the truth's)"
        else:
            note = "not computed"
        return Check(scene, metric, kind, None, limit, upper, False, baseline, note)
    ok = bool(v <= limit) if upper else bool(v >= limit)  # NaN fails both
    return Check(scene, metric, kind, float(v), float(limit), upper, ok, baseline)


def _threshold_checks(cfg: SceneConfig, values: Mapping[str, float]) -> list[Check]:
    checks = [_check(cfg.name, m, "max", values, lim, True) for m, lim in cfg.max.items()]
    checks += [_check(cfg.name, m, "min", values, lim, False) for m, lim in cfg.min.items()]
    checks.append(_check(cfg.name, "estimated", "estimated", values, cfg.min_estimated, False))
    return checks


# ---------------------------------------------------------------------------------------------- results
@dataclass
class SceneResult:
    """One scene of a run.

    Attributes:
        config: the :class:`SceneConfig`; ``estimator``: its estimator's label.
        status: ``"pass"``, ``"fail"`` (a check failed) or ``"error"`` (the estimator or the evaluation failed).
        error: the one-line reason of an ``"error"``; ``tail``: the estimator's last stderr lines.
        values: :func:`measure`'s figures (empty after an error); ``checks``: thresholds, then baseline checks.
        scene_dir: the cached scene folder; ``rendered``: whether this run rendered it.
        timings: seconds: ``scene`` (render or cache check), ``estimate``, ``evaluate``.
        estimate: what the estimator returned (None after an error).
    """

    config: SceneConfig
    estimator: str
    status: str = "pass"
    error: str | None = None
    tail: list[str] = field(default_factory=list)
    values: dict[str, float] = field(default_factory=dict)
    checks: list[Check] = field(default_factory=list)
    scene_dir: Path | None = None
    rendered: bool = False
    timings: dict[str, float] = field(default_factory=dict)
    estimate: Estimate | None = field(default=None, repr=False)

    @property
    def name(self) -> str:
        return self.config.name

    @property
    def passed(self) -> bool:
        return self.error is None and all(c.passed for c in self.checks)

    def _update_status(self) -> None:
        self.status = "error" if self.error is not None else ("pass" if self.passed else "fail")

    def failures(self) -> list[str]:
        """One line per failure: the estimator's error, or each failed check's :meth:`Check.message`."""
        if self.error is not None:
            return [f"{self.name}: estimator {self.estimator!r} failed: {self.error}"]
        return [c.message() for c in self.checks if not c.passed]

    def to_dict(self) -> dict[str, Any]:
        failures = {} if self.estimate is None else dict(self.estimate.failures)
        return {**self.config.to_dict(), "estimator": self.estimator, "status": self.status, "error": self.error,
                "stderr_tail": list(self.tail), "values": dict(self.values),
                "checks": [c.to_dict() for c in self.checks], "frame_failures": failures,
                "scene_dir": None if self.scene_dir is None else str(self.scene_dir), "rendered": self.rendered,
                "timings": {k: round(v, 6) for k, v in self.timings.items()}}


@dataclass
class SuiteResult:
    """A whole run: the :class:`Suite`, one :class:`SceneResult` per scene (in suite order), and the baseline
    compared against (``baseline_source``, ``tolerance``), if any."""

    suite: Suite
    scenes: list[SceneResult]
    tolerance: float = 0.1
    baseline_source: str | None = None

    @property
    def passed(self) -> bool:
        return all(s.passed for s in self.scenes)

    @property
    def checks(self) -> list[Check]:
        return [c for s in self.scenes for c in s.checks]

    @property
    def errors(self) -> list[SceneResult]:
        """The scenes whose estimator (or evaluation) failed."""
        return [s for s in self.scenes if s.error is not None]

    def scene(self, name: str) -> SceneResult:
        for s in self.scenes:
            if s.name == name:
                return s
        raise KeyError(name)

    def failures(self) -> list[str]:
        """Every failure as one line naming the scene (and the metric, its value and the limit)."""
        return [line for s in self.scenes for line in s.failures()]

    def rows(self) -> list[tuple[str, str, str, str, str]]:
        """The table ``posekit regress`` prints: ``(scene, metric, value, threshold, verdict)`` per check, and
        one ``estimator`` row for a scene whose estimator failed."""
        out = []
        for s in self.scenes:
            if s.error is not None:
                out.append((s.name, "estimator", "-", "runs", f"ERROR: {s.error}"))
                continue
            for c in s.checks:
                value = "-" if c.value is None else f"{c.value:.6g}"
                verdict = "pass" if c.passed else ("FAIL" if c.value is not None else f"FAIL: {c.note}")
                out.append((s.name, c.metric if c.kind != "baseline" else f"{c.metric} (baseline)", value,
                            c.threshold, verdict))
        return out

    def to_dict(self) -> dict[str, Any]:
        """The run as JSON-able data (what ``posekit regress --json`` prints)."""
        checks = self.checks
        return {"suite": None if self.suite.source is None else str(self.suite.source), "passed": self.passed,
                "n_scenes": len(self.scenes), "n_errors": len(self.errors), "n_checks": len(checks),
                "n_failed_checks": sum(not c.passed for c in checks), "failures": self.failures(),
                "baseline": self.baseline_source, "tolerance": self.tolerance if self.baseline_source else None,
                "scenes": [s.to_dict() for s in self.scenes]}

    def to_baseline(self) -> dict[str, Any]:
        """This run's figures as a baseline document (:func:`load_baseline` reads it back).

        Raises:
            PosekitError: when a scene's estimator failed (a baseline without that scene would hide it).
        """
        from . import __version__

        if self.errors:
            raise PosekitError("baseline: not written: " + "; ".join(s.failures()[0] for s in self.errors))
        return {
            "format": BASELINE_FORMAT, "version": 1, "posekit": __version__,
            "suite": None if self.suite.source is None else str(self.suite.source),
            "scenes": {s.name: {"spec": s.config.spec.name, "frames": s.config.frames, "size": list(s.config.size),
                                "align": s.config.align, "estimator": s.estimator, "values": dict(s.values),
                                "frame_failures": {} if s.estimate is None else dict(s.estimate.failures)}
                       for s in self.scenes},
        }

    def write_baseline(self, path: str | os.PathLike[str]) -> Path:
        """Write :meth:`to_baseline` as JSON atomically to ``path``."""
        from .io._common import atomic_write_text

        return atomic_write_text(path, json.dumps(self.to_baseline(), indent=2) + "\n")

    def write_junit(self, path: str | os.PathLike[str]) -> Path:
        """Write :func:`junit_xml` atomically to ``path``."""
        from .io._common import atomic_write_text

        return atomic_write_text(path, junit_xml(self))


def junit_xml(result: SuiteResult) -> str:
    """JUnit XML of a run (what CI systems read): one ``<testsuite>`` named after the suite, and per scene a
    testcase ``estimator`` (an ``<error>`` with the stderr tail when it failed) and one testcase per check
    (classname ``SUITE.SCENE``, name ``METRIC (max|min|baseline)`` or ``estimated``; a ``<failure>`` whose message
    names the value and the limit).
    The figures are ``<properties>`` of the scene's ``estimator`` testcase."""
    suite_name = result.suite.name
    checks = result.checks
    n_fail = sum(not c.passed for c in checks)
    n_err = len(result.errors)
    total = sum(sum(s.timings.values()) for s in result.scenes)
    root = ET.Element("testsuites", name="posekit regress", tests=str(len(checks) + len(result.scenes)),
                      failures=str(n_fail), errors=str(n_err), time=f"{total:.3f}")
    ts = ET.SubElement(root, "testsuite", name=suite_name, tests=root.get("tests", "0"), failures=str(n_fail),
                       errors=str(n_err), skipped="0", time=f"{total:.3f}",
                       timestamp=time.strftime("%Y-%m-%dT%H:%M:%S"))
    props = ET.SubElement(ts, "properties")
    if result.suite.source is not None:
        ET.SubElement(props, "property", name="suite", value=str(result.suite.source))
    if result.baseline_source:
        ET.SubElement(props, "property", name="baseline", value=result.baseline_source)
        ET.SubElement(props, "property", name="tolerance", value=f"{result.tolerance:g}")
    for s in result.scenes:
        cls = f"{suite_name}.{s.name}"
        t_est = s.timings.get("estimate", 0.0)
        case = ET.SubElement(ts, "testcase", classname=cls, name="estimator", time=f"{t_est:.3f}")
        cp = ET.SubElement(case, "properties")
        ET.SubElement(cp, "property", name="estimator", value=s.estimator)
        for k, v in s.values.items():
            ET.SubElement(cp, "property", name=k, value=f"{v:.9g}")
        if s.error is not None:
            err = ET.SubElement(case, "error", message=s.error, type="EstimatorFailed")
            err.text = "\n".join(s.tail)
            se = ET.SubElement(case, "system-err")
            se.text = "\n".join(s.tail)
        for c in s.checks:
            name = c.metric if c.kind == "estimated" else f"{c.metric} ({c.kind})"  # unique within the scene
            tc = ET.SubElement(ts, "testcase", classname=cls, name=name, time="0")
            if not c.passed:
                f = ET.SubElement(tc, "failure", message=c.message(), type=c.kind)
                f.text = c.message()
    ET.indent(root)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


# ---------------------------------------------------------------------------------------------- baselines
@dataclass(frozen=True)
class Baseline:
    """A stored run (:meth:`SuiteResult.to_baseline`): ``scenes`` maps a scene name to its stored entry
    (``values``, ``spec``, ``frames``, ``size``, ``align``); ``source`` names it in messages."""

    scenes: dict[str, dict[str, Any]]
    source: str = "<baseline>"

    @classmethod
    def from_dict(cls, data: Any, source: object = "<baseline>") -> Baseline:
        """Validate a baseline document (errors name ``source`` and the dotted field). Unknown top-level fields
        (notes such as ``generated_by``) are ignored."""
        r = FieldReader(data, source)
        fmt = r.string("format")
        if fmt != BASELINE_FORMAT:
            raise r.fail("format", f"expected {BASELINE_FORMAT!r} (a file written by --update-baseline)", fmt)
        sc = r.sub("scenes")
        scenes: dict[str, dict[str, Any]] = {}
        for name in sc.obj:
            e = sc.sub(name)
            vals = e.sub("values")
            values = {k: vals.number(k) for k in vals.obj}
            size = e.raw("size", None)
            if size is not None:
                size = [int(v) for v in e.numbers("size", 2)]
            scenes[name] = {"values": values, "spec": e.string("spec", None), "frames": e.integer("frames", None),
                            "size": size, "align": e.string("align", None)}
        return cls(scenes, str(source))

    def check_suite(self, suite: Suite) -> None:
        """Raise when a scene of ``suite`` that the baseline holds was measured on another configuration
        (spec, frames, size or alignment): its figures would not be comparable."""
        for cfg in suite.scenes:
            b = self.scenes.get(cfg.name)
            if b is None:
                continue
            ours = {"spec": cfg.spec.name, "frames": cfg.frames, "size": list(cfg.size), "align": cfg.align}
            for k, v in ours.items():
                if b.get(k) is not None and b[k] != v:
                    raise PosekitError(f"{self.source}: scenes.{cfg.name}.{k}: the baseline was measured with "
                                       f"{k} = {b[k]!r}, the suite has {v!r}; rerun with --update-baseline")


def load_baseline(path: str | os.PathLike[str]) -> Baseline:
    """Read and validate a baseline file."""
    p = Path(path)
    return Baseline.from_dict(load_json_object(p, "baseline file"), p)


def _direction(cfg: SceneConfig, metric: str) -> bool | None:
    """True when lower is better, False when higher is, None when the scene bounds it on both sides."""
    if metric == "estimated":
        return False
    in_max, in_min = metric in cfg.max, metric in cfg.min
    if in_max and in_min:
        return None
    if in_min:
        return False
    return True


def compare_to_baseline(result: SuiteResult, baseline: Baseline | Mapping[str, Any], tolerance: float = 0.1,
                        metrics: Sequence[str] | None = None, scenes: Sequence[str] | None = None) -> list[Check]:
    """Checks of ``result``'s figures against ``baseline``'s: a metric fails when it got worse by more than
    ``tolerance`` (relative): ``value > b (1 + tolerance)`` where lower is better, ``value < b (1 − tolerance)``
    where higher is better.

    A zero baseline value allows no increase at all.

    Args:
        metrics: the metrics compared (default: those the scene's ``max`` or ``min`` names, and ``estimated``).
            Lower is better unless the scene bounds the metric from below (``min``) or it is ``estimated``;
            metrics bounded on both sides are not compared.
        scenes: the scenes compared (default: every scene of ``result``). A scene or metric the baseline lacks
            is not compared; a scene whose estimator failed gets no checks (it has failed already).
    """
    base = baseline if isinstance(baseline, Baseline) else Baseline.from_dict(baseline)
    tol = float(tolerance)
    if not math.isfinite(tol) or tol < 0:
        raise PosekitError(f"tolerance: expected a relative tolerance >= 0, got {tolerance!r}")
    out: list[Check] = []
    for s in result.scenes:
        if (scenes is not None and s.name not in scenes) or s.error is not None or s.name not in base.scenes:
            continue
        stored = base.scenes[s.name]["values"]
        names = list(metrics) if metrics is not None else [*s.config.metrics, "estimated"]
        for m in dict.fromkeys(names):
            lower_better = _direction(s.config, m)
            if lower_better is None or m not in stored:
                continue
            b = float(stored[m])
            limit = b * (1 + tol) if lower_better else b * (1 - tol)
            out.append(_check(s.name, m, "baseline", s.values, limit, lower_better, baseline=b))
    return out


# ---------------------------------------------------------------------------------------------- running
def run_suite(
    suite: Suite | str | os.PathLike[str],
    estimator: Estimator | str | Callable[[Path], Any] | None = None,
    *,
    cache: SceneCache | str | os.PathLike[str] | None = None,
    baseline: Baseline | str | os.PathLike[str] | None = None,
    tolerance: float = 0.1,
    work_dir: str | os.PathLike[str] | None = None,
    progress: Any = None,
) -> SuiteResult:
    """Run ``estimator`` on every scene of ``suite`` and check the results.

    Args:
        suite: a :class:`Suite` or a suite file.
        estimator: an :class:`Estimator`, a string (``posekit:NAME`` or a shell command) or a function
            ``scene_dir -> Trajectory | Estimate``; ``None``: each scene's own, else the suite's.
        cache: a :class:`SceneCache` or its folder (default :func:`default_cache_dir`).
        baseline: a :class:`Baseline` or a baseline file to compare against (:func:`compare_to_baseline`, the
            default metrics) with relative ``tolerance``.
        work_dir: where the estimators write (a subfolder per scene, kept); default a temporary folder, removed.
        progress: ``None``/``False``, ``True`` or a callable ``(iterable, total) -> iterable`` wrapping the loop
            over the scenes (:func:`posekit.synth.resolve_progress`).

    Returns:
        :class:`SuiteResult`. A failing estimator is a failed scene; bad input (suite, baseline, estimator, a
        scene without an estimator) raises :class:`PosekitError` before any scene runs.
    """
    from .synth.scene import read_scene, resolve_progress

    s = suite if isinstance(suite, Suite) else load_suite(suite)
    if estimator is None:
        fallback = s.estimator
    elif isinstance(estimator, Estimator):
        fallback = estimator
    elif isinstance(estimator, str):
        fallback = estimator_from_string(estimator)
    elif callable(estimator):
        fallback = PythonEstimator(estimator)
    else:
        raise PosekitError(f"estimator: expected an Estimator, a string or a function, got {type(estimator).__name__}")
    chosen: list[Estimator] = []
    for cfg in s.scenes:
        e = fallback if estimator is not None else (cfg.estimator or fallback)
        if e is None:
            raise PosekitError(f"{s.source or '<suite>'}: scenes[{cfg.index}] ({cfg.name}): no estimator; give one "
                               f"(--estimator or --python) or an \"estimator\" field in the suite")
        chosen.append(e)
    tol = float(tolerance)
    if not math.isfinite(tol) or tol < 0:
        raise PosekitError(f"tolerance: expected a relative tolerance >= 0, got {tolerance!r}")
    base: Baseline | None
    if baseline is None or isinstance(baseline, Baseline):
        base = baseline
    else:
        base = load_baseline(baseline)
    if base is not None:
        base.check_suite(s)
    scene_cache = cache if isinstance(cache, SceneCache) else SceneCache(cache)
    wrap = resolve_progress(progress)
    results: list[SceneResult] = []
    with contextlib.ExitStack() as stack:
        if work_dir is None:
            root = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="posekit-regress-")))
        else:
            root = Path(work_dir)
            try:
                root.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise PosekitError(f"work_dir: cannot create {root} ({exc.strerror or exc})") from None
        order: Any = range(len(s.scenes))
        if wrap is not None:
            order = wrap(order, len(s.scenes))
        for i in order:
            results.append(_run_scene(s.scenes[i], chosen[i], scene_cache, root, read_scene))
    out = SuiteResult(s, results, tol, None if base is None else base.source)
    if base is not None:
        for r in results:
            r.checks.extend(compare_to_baseline(out, base, tol, scenes=[r.name]))
            r._update_status()
    return out


def _run_scene(cfg: SceneConfig, estimator: Estimator, cache: SceneCache, root: Path,
               read_scene: Callable[[Path], Any]) -> SceneResult:
    res = SceneResult(cfg, estimator.label)
    t0 = time.perf_counter()
    cached = cache.get(cfg.spec)
    res.scene_dir, res.rendered = cached.path, cached.rendered
    gt = read_scene(cached.path).groundtruth
    res.timings["scene"] = time.perf_counter() - t0
    work = root / re.sub(r"[^A-Za-z0-9_.-]+", "_", cfg.name)
    work.mkdir(parents=True, exist_ok=True)
    t1 = time.perf_counter()
    try:
        estimate = estimator.run(cached.path, work, cfg.timeout_s)
    except EstimatorFailed as exc:
        res.timings["estimate"] = time.perf_counter() - t1
        res.error, res.tail = exc.reason, exc.tail
        res._update_status()
        return res
    res.timings["estimate"] = time.perf_counter() - t1
    res.estimate = estimate
    t2 = time.perf_counter()
    pcts = [int(mt.group(4)) for mt in map(_METRIC_RE.match, cfg.metrics) if mt is not None and mt.group(4)]
    try:
        res.values = measure(estimate, gt, cfg.align, cfg.max_dt, pcts)
    except PosekitError as exc:
        res.error = f"its estimate cannot be evaluated: {exc}"
    res.timings["evaluate"] = time.perf_counter() - t2
    if res.error is None:
        res.checks = _threshold_checks(cfg, res.values)
    res._update_status()
    return res
