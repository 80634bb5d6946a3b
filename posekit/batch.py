"""Many sequences at once: one command (or your function) over a folder of trajectories, on local processes or
a ``dask.distributed`` cluster.

The unit of work is one sequence: one trajectory file, bag or COLMAP model (``estimate``: one scene folder).
Each task reads its input and writes its output itself, atomically, where it runs; only small results (the
figures of :class:`SequenceResult`, an error message) travel back. So a run's outputs do not depend on where it
ran: the same bytes with ``jobs=1``, ``jobs=N`` or a Dask cluster.

Three steps, each usable on its own:

:func:`expand_inputs`
    Files, glob patterns (expanded here, so they can be quoted on the command line) and folders (their
    trajectory files; ``recursive=True`` descends into sub-folders) become ``(path, relative name)`` pairs.
    A folder's *trajectory files* are the files with a suffix of the format registry
    (:mod:`posekit.io.registry`: ``.tum``, ``.kitti``, ``.csv``, ``.bag``, ``.mcap``, and ``.json`` files that
    hold a posekit trajectory), ``.txt`` files whose first data line reads as TUM, KITTI or EuRoC (so KITTI's
    ``times.txt`` and other notes are left out), ROS 2 bag folders and COLMAP model folders. Hidden files
    (starting with ``.``) are skipped; a glob's matches are taken as a folder's entries are. The relative name
    of a file is its path below the folder given, below the fixed (non-pattern) part of a glob, or its file
    name when it was named itself.

:func:`plan`
    One :class:`Task` per sequence: the input, the output (``output`` folder / relative name, with the
    extension of ``to``'s format, else the input's), and for ``eval`` the reference paired by relative path or
    stem (:func:`pair_references`). An output that would overwrite an input, or two inputs that would write
    one output, are errors before anything runs.

:func:`run`
    Runs the tasks: in this process (``jobs=1``), on ``jobs`` local processes (a ``ProcessPoolExecutor``), or on
    ``client``, a ``dask.distributed.Client``. The default ``jobs`` uses every core only when that saves time: a
    batch whose estimated work is small against the workers' start-up runs in this process
    (:func:`choose_workers`; :attr:`BatchResult.execution` says which and why). Workers are forked from this
    process where that is safe (Linux, no other thread running), so they start with its modules and loaded kernels
    in milliseconds; else they come from a forkserver that has imported posekit, or are spawned. Workers get
    one thread each for numba, BLAS (``OMP`` / ``OPENBLAS`` / ``MKL``) and OpenCV, so that N workers use N cores.
    A sequence that fails is reported (:attr:`SequenceResult.error`) and the others go on; a Dask worker that
    dies takes its tasks with it and the scheduler runs them again elsewhere (outputs are written through a
    temporary file and a rename, so none is ever half written). ``resume=True`` skips a sequence whose output
    exists and is newer than its inputs. The :class:`BatchResult` writes the summary
    (:meth:`BatchResult.write_summary`: CSV or JSON, one row per sequence and rows of means and medians).

Commands: ``"smooth"``, ``"interpolate"``, ``"convert"``, ``"eval"`` (trajectory files) and ``"estimate"`` (scene
folders), with the options of :data:`OPTIONS`; or any function ``fn(input, output, **options) -> dict | None``
(``ref=`` added when references are paired) returning the sequence's figures (numbers, strings, booleans;
nested dicts are flattened with ``_``). With ``jobs > 1`` the function must be importable by name (defined at
module level), and a script calling :func:`run` must do so under ``if __name__ == "__main__":`` (processes may be
spawned).

This module imports no numpy, dask or format module at import time; each loads where it is used.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time
import traceback
import uuid
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import PosekitError

__all__ = [
    "COMMANDS",
    "OPTIONS",
    "THREAD_ENV",
    "Task",
    "SequenceResult",
    "BatchResult",
    "expand_inputs",
    "is_batch",
    "output_path",
    "pair_references",
    "plan",
    "run",
    "connect",
    "default_jobs",
    "choose_workers",
    "estimate_work",
]

COMMANDS = ("smooth", "interpolate", "convert", "eval", "estimate")
_READ = ("format", "duplicates", "sort", "topic", "kitti_times", "fps_in")
# the options each built-in command takes (keys of run(options=...)); see the command functions below
# (camera: a posekit.io.colmap.ColmapCamera for COLMAP outputs)
# (bag outputs: bag_mode "add" | "replace-topic" | "overwrite" | "new" (default: an existing bag is refused),
# overwrite=True for "overwrite", frame_id, child_frame_id; smooth's covariance="ignore" drops the input's)
_BAG = ("bag_mode", "overwrite", "frame_id", "child_frame_id")
OPTIONS: dict[str, tuple[str, ...]] = {
    "smooth": _READ + ("method", "strength", "loss", "fps", "camera", "covariance", "out_topic") + _BAG,
    "interpolate": _READ + ("fps", "times", "method", "extrapolate", "camera", "out_topic") + _BAG,
    "convert": _READ + ("out_topic", "camera") + _BAG,
    "eval": _READ + ("ref_format", "est_topic", "ref_topic", "align", "max_dt", "offset", "delta", "delta_unit"),
    "estimate": ("method", "camera", "out_topic") + _BAG,
}
# environment variables that limit the thread pools of numba, OpenMP / OpenBLAS / MKL in a worker
THREAD_ENV = ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
_GLOB_CHARS = frozenset("*?[")
_COLMAP_FILES = ("images.txt", "images.bin", "cameras.txt", "cameras.bin")
_SINGLE_THREAD = False  # set in worker processes / Dask tasks: OpenCV is limited to one thread where it loads


# ---------------------------------------------------------------------------------------------- records
@dataclass(frozen=True)
class Task:
    """One sequence to run.

    Attributes:
        name: its relative name (POSIX separators), unique in a run: the summary's ``sequence`` column and the
            path below the output folder.
        input: the input path (a trajectory file or folder; ``estimate``: a scene folder).
        output: the output path, or None (``eval``, or a function run without an output folder).
        ref: ``eval``: the paired reference, or None.
        error: set when the task cannot run (``eval``: no reference matched); it is reported as failed.
    """

    name: str
    input: str
    output: str | None = None
    ref: str | None = None
    error: str | None = None


@dataclass(frozen=True)
class SequenceResult:
    """What one sequence gave.

    Attributes:
        name, input, output, ref: as the :class:`Task`.
        status: ``"ok"``, ``"failed"`` or ``"skipped"`` (``resume``: its output was up to date).
        figures: the sequence's figures, flat (``name -> number | str | bool | None``), in the command's order
            (see :data:`FIGURES`); empty unless ``ok``.
        error: the message of a failed sequence (a :class:`PosekitError`'s own; other exceptions prefixed with
            their type), else None.
        traceback: the traceback of an unexpected (non-PosekitError) exception, else None.
        repairs: one ``{"source", "policy", "dropped", "first_repeat", "sorted"}`` per input whose stamps the
            duplicate policy repaired (:class:`posekit.sync.StampReport`), with ``"message"``, its warning line.
        warnings: the messages of the other warnings the sequence raised where it ran in a worker process or on
            Dask (in this process they are warned again, as Python warnings).
        seconds: wall time of the sequence where it ran (not part of the summary, which must not depend on
            where or how fast it ran).
    """

    name: str
    input: str
    output: str | None
    ref: str | None
    status: str
    figures: dict[str, Any] = field(default_factory=dict)
    error: str | None = None
    traceback: str | None = None
    repairs: tuple[dict[str, Any], ...] = ()
    seconds: float = 0.0
    warnings: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return self.status == "ok"


# the figures of each built-in command, in summary-column order
FIGURES: dict[str, tuple[str, ...]] = {
    "smooth": ("frames", "strength_s", "strength_position_s", "outliers", "noise_rotation_deg", "noise_position",
               "roughness_before_rotation_rad_s2", "roughness_after_rotation_rad_s2",
               "roughness_before_position_s2", "roughness_after_position_s2",
               "covariance_scale_rotation", "covariance_scale_position", "iterations", "converged",
               "duplicates_dropped"),
    "interpolate": ("frames_in", "frames_out", "duplicates_dropped"),
    "convert": ("frames", "duplicates_dropped"),
    "eval": ("pairs", "rpe_pairs", "scale")
    + tuple(f"{m}_{k}_{s}" for m in ("ape", "rpe") for k in ("rot_deg", "trans_m")
            for s in ("rmse", "mean", "median", "max"))
    + ("duplicates_dropped",),
    "estimate": ("n_frames", "n_estimated", "n_failed", "rms_reprojection_px_median", "rms_reprojection_px_max"),
}


@dataclass(frozen=True)
class BatchResult:
    """What :func:`run` returns: one :class:`SequenceResult` per task, in the order of the tasks.

    Attributes:
        command: the command's name, or the function's qualified name.
        sequences: the per-sequence results (input order, whatever order they finished in).
        where: ``"this process"``, ``"N local processes"`` or ``"dask ADDRESS"``.
        seconds: wall time of the run.
        execution: how the run was executed and why (what ``--json`` prints as ``"execution"``; not part of
            :meth:`summary`, which does not depend on where the run went)::

                {"mode": "in-process" | "processes" | "dask", "workers": N, "reason": "...",
                 "start_method": "fork" | "forkserver" | "spawn" | None, "estimated_work_s": float | None,
                 "worker_startup_s": float | None}

            ``reason`` says why this mode (``jobs`` given, one sequence, a batch too small to gain from worker
            processes, ...); ``estimated_work_s`` is the estimate of the run's work in one process that the
            default ``jobs`` decided on (None when not estimated); ``worker_startup_s`` is the measured worker
            start-up: seconds from starting the pool until the slowest worker began its first sequence (None
            in this process and on Dask).
    """

    command: str
    sequences: tuple[SequenceResult, ...]
    where: str = "this process"
    seconds: float = 0.0
    execution: Mapping[str, Any] = field(default_factory=dict)

    @property
    def failed(self) -> list[SequenceResult]:
        return [s for s in self.sequences if s.status == "failed"]

    @property
    def skipped(self) -> list[SequenceResult]:
        return [s for s in self.sequences if s.status == "skipped"]

    @property
    def succeeded(self) -> list[SequenceResult]:
        return [s for s in self.sequences if s.status == "ok"]

    def columns(self) -> list[str]:
        """The summary's columns: ``sequence``, ``status``, ``input``, (``ref``), ``output``, the figures (the
        command's order, then any others in order of appearance), ``error``."""
        cols = ["sequence", "status", "input"]
        if any(s.ref is not None for s in self.sequences):
            cols.append("ref")
        cols.append("output")
        figs = [k for k in FIGURES.get(self.command, ()) if any(k in s.figures for s in self.sequences)]
        for s in self.sequences:
            figs += [k for k in s.figures if k not in figs]
        return cols + figs + ["error"]

    def summary(self) -> dict[str, Any]:
        """The summary as one JSON-ready object (what ``--json`` prints and ``write_summary(".json")`` writes)::

            {"command", "sequences": N, "ok", "failed", "skipped", "duplicates_dropped", "columns": [...],
             "rows": [{column: value}, ...], "mean": {figure: value}, "median": {figure: value}}

        ``mean`` and ``median`` are over the successful sequences' finite numbers of each numeric figure
        (None where there is none; booleans and strings are not averaged). Non-finite numbers are None.
        """
        cols = self.columns()
        figs = cols[cols.index("output") + 1 : -1]
        rows = []
        for s in self.sequences:
            row: dict[str, Any] = {"sequence": s.name, "status": s.status, "input": s.input}
            if "ref" in cols:
                row["ref"] = s.ref
            row["output"] = s.output
            row.update({k: _finite(s.figures.get(k)) for k in figs})
            row["error"] = s.error
            rows.append(row)
        mean: dict[str, float | None] = {}
        median: dict[str, float | None] = {}
        for k in figs:
            vals = [float(s.figures[k]) for s in self.succeeded
                    if _is_number(s.figures.get(k)) and math.isfinite(s.figures[k])]
            numeric = all(_is_number(s.figures.get(k)) or s.figures.get(k) is None for s in self.succeeded)
            if vals and numeric:
                mean[k] = math.fsum(vals) / len(vals)
                median[k] = _median(vals)
            else:
                mean[k] = median[k] = None
        return {
            "command": self.command,
            "sequences": len(self.sequences),
            "ok": len(self.succeeded),
            "failed": len(self.failed),
            "skipped": len(self.skipped),
            "duplicates_dropped": sum(int(r.get("dropped", 0)) for s in self.sequences for r in s.repairs),
            "columns": cols,
            "rows": rows,
            "mean": mean,
            "median": median,
        }

    def summary_csv(self) -> str:
        """The summary as CSV: a header, one row per sequence, then a ``mean`` and a ``median`` row (like
        ``evo_res``). Floats are written with Python's shortest round-trip repr; None is empty; booleans are
        ``true`` / ``false``."""
        import csv
        import io

        s = self.summary()
        cols = s["columns"]
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(cols)
        for row in s["rows"]:
            w.writerow([_csv_cell(row.get(c)) for c in cols])
        for label in ("mean", "median"):
            agg = s[label]
            w.writerow([label if c == "sequence" else _csv_cell(agg.get(c)) for c in cols])
        return buf.getvalue()

    def write_summary(self, path: str | os.PathLike[str]) -> Path:
        """Write the summary atomically to ``path``: CSV for ``.csv``, JSON (:meth:`summary`) for ``.json``."""
        import json

        from .io._common import atomic_write_text

        p = Path(path)
        suffix = p.suffix.lower()
        if suffix == ".csv":
            text = self.summary_csv()
        elif suffix == ".json":
            text = json.dumps(self.summary(), indent=1, allow_nan=False) + "\n"
        else:
            raise PosekitError(f"summary: {p}: expected a .csv or .json file, got the extension {p.suffix!r}")
        return atomic_write_text(p, text)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _finite(v: Any) -> Any:
    return None if isinstance(v, float) and not math.isfinite(v) else v


def _median(vals: list[float]) -> float:
    v = sorted(vals)
    n = len(v)
    return v[n // 2] if n % 2 else (v[n // 2 - 1] + v[n // 2]) / 2


def _csv_cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    return str(v)


# ---------------------------------------------------------------------------------------------- inputs
def _has_glob(s: str) -> bool:
    return any(c in _GLOB_CHARS for c in s)


def _is_pattern(s: str) -> bool:
    """A glob pattern: has ``* ? [`` and does not name an existing path as it is."""
    return _has_glob(s) and not Path(s).exists()


def _is_trajectory_folder(p: Path) -> bool:
    """A folder that is one trajectory: a folder format's (a ROS 2 bag) or a COLMAP model."""
    from .io.registry import FORMATS

    for f in FORMATS.values():
        if f.folder and f.sniff is not None and f.sniff(p):
            return True
    return any((p / name).is_file() for name in _COLMAP_FILES)


def _is_scene(p: Path) -> bool:
    return (p / "scene.json").is_file()


def _is_trajectory_file(p: Path) -> bool:
    """A file a folder scan takes as a trajectory (module docstring)."""
    from .io.registry import FORMATS, _head, sniff_text

    ext = p.suffix.lower()
    if ext == ".json":
        head = _head(p, 4096)
        return head.lstrip().startswith("{") and '"posekit-trajectory"' in head
    if any(ext in f.suffixes for f in FORMATS.values()):
        return True
    if ext == ".txt":
        try:
            return sniff_text(_head(p), p) in ("tum", "kitti", "euroc")
        except PosekitError:
            return False
    return False


def _inside(p: Path, folders: Sequence[Path]) -> bool:
    rp = p.resolve()
    return any(rp == f or f in rp.parents for f in folders)


def _scan(folder: Path, recursive: bool, scenes: bool, exclude: Sequence[Path]) -> list[Path]:
    """The sequences in ``folder`` (sorted by relative path), not descending into sequence folders."""
    found: list[Path] = []
    try:
        entries = sorted(folder.iterdir(), key=lambda e: e.name)
    except OSError as exc:
        raise PosekitError(f"{folder}: cannot list the folder ({exc.strerror or exc})") from None
    for e in entries:
        if e.name.startswith(".") or _inside(e, exclude):
            continue
        if e.is_dir():
            if scenes and _is_scene(e):
                found.append(e)
            elif not scenes and _is_trajectory_folder(e):
                found.append(e)
            elif recursive:
                found += _scan(e, recursive, scenes, exclude)
        elif not scenes and e.is_file() and _is_trajectory_file(e):
            found.append(e)
    return found


def _glob_base(pattern: str) -> Path:
    """The fixed leading folders of a glob pattern."""
    parts = Path(pattern).parts
    fixed = []
    for part in parts[:-1]:
        if _has_glob(part):
            break
        fixed.append(part)
    return Path(*fixed) if fixed else Path(".")


def expand_inputs(
    inputs: Iterable[str | os.PathLike[str]],
    recursive: bool = False,
    *,
    scenes: bool = False,
    exclude: Iterable[str | os.PathLike[str]] = (),
) -> list[tuple[str, str]]:
    """``(path, relative name)`` of each sequence that ``inputs`` name, in the order given (each folder's and
    glob's matches sorted).

    Args:
        inputs: files, glob patterns (``*``, ``?``, ``[...]``, ``**`` with ``recursive``) and folders. A folder
            stands for its trajectory files (module docstring); a ROS 2 bag or COLMAP model folder is one
            sequence. With ``scenes=True`` (``estimate``) the sequences are scene folders (holding
            ``scene.json``): a scene given itself, or the scenes inside a folder given.
        recursive: descend into the sub-folders of the folders given (and let ``**`` match any depth).
        exclude: folders whose contents are never taken (the output folder, ``eval``'s reference folder).

    Raises:
        PosekitError: an input that does not exist, a pattern or folder that matches nothing (naming it), or
            two inputs with one relative name (naming both; pass their common folder instead).
    """
    import glob

    ex = [Path(x).resolve() for x in exclude]
    out: list[tuple[str, str]] = []
    for item in inputs:
        s = os.fspath(item)
        p = Path(s)
        if _is_pattern(s):
            base = _glob_base(s)
            hits = sorted(glob.glob(s, recursive=recursive))
            matched = []
            for h in hits:
                hp = Path(h)
                if hp.name.startswith(".") or _inside(hp, ex):
                    continue
                if hp.is_dir():
                    if _is_scene(hp) if scenes else _is_trajectory_folder(hp):
                        matched.append((hp, hp.relative_to(base)))
                    else:
                        matched += [(x, x.relative_to(base)) for x in _scan(hp, recursive, scenes, ex)]
                elif not scenes and hp.is_file() and _is_trajectory_file(hp):
                    matched.append((hp, hp.relative_to(base)))
            if not matched:
                raise PosekitError(f"{s}: the pattern matches no {'scene folder' if scenes else 'trajectory'}")
            out += [(str(a), b.as_posix()) for a, b in matched]
        elif p.is_dir() and not (_is_scene(p) if scenes else _is_trajectory_folder(p)):
            found = _scan(p, recursive, scenes, ex)
            if not found:
                what = "scene folder (with scene.json)" if scenes else "trajectory file"
                hint = "" if recursive else " (sub-folders are searched with --recursive)"
                raise PosekitError(f"{s}: the folder holds no {what}{hint}")
            out += [(str(f), f.relative_to(p).as_posix()) for f in found]
        elif p.exists():
            if scenes and not _is_scene(p):
                raise PosekitError(f"{s}: not a scene folder (no scene.json in it)")
            out.append((s, p.name if p.name else s))
        else:
            raise PosekitError(f"{s}: no such file or folder")
    seen: dict[str, str] = {}
    unique: list[tuple[str, str]] = []
    for path, rel in out:
        if rel in seen:
            if os.path.realpath(seen[rel]) == os.path.realpath(path):
                continue  # the same file named twice (a file and a pattern matching it): one sequence
            raise PosekitError(
                f"{seen[rel]} and {path}: two inputs with the relative name {rel!r}; give their common folder "
                "(with --recursive) or a glob from it, so the output folder can mirror them"
            )
        seen[rel] = path
        unique.append((path, rel))
    return unique


def is_batch(inputs: Sequence[str], recursive: bool = False, scenes: bool = False) -> bool:
    """True when ``inputs`` ask for batch mode: more than one input, a glob pattern, a folder that is not
    itself one sequence, or ``recursive``. Otherwise the command's single-input form applies (``-o`` a file)."""
    if recursive or len(inputs) != 1:
        return True
    s = inputs[0]
    if s == "-":
        return False
    if _is_pattern(s):
        return True
    p = Path(s)
    return p.is_dir() and not (_is_scene(p) if scenes else _is_trajectory_folder(p))


def _suffix_for(fmt: str, input_suffix: str) -> str:
    from .io.registry import get_format

    f = get_format(fmt)
    if input_suffix.lower() in f.suffixes or (input_suffix.lower() == ".txt" and f.name in ("tum", "kitti")):
        return input_suffix
    return f.suffixes[0] if f.suffixes else ""


def output_path(
    rel: str, out_dir: str | os.PathLike[str], to: str | None = None, *, is_folder: bool = False,
    default_suffix: str | None = None,
) -> str:
    """The output of the sequence named ``rel`` in ``out_dir``: the same relative path, with the extension of
    format ``to`` (its first suffix; none for a COLMAP model folder), else the input's (``default_suffix``
    for inputs without one, such as scene folders). ``.txt`` stays ``.txt`` for TUM and KITTI. An input
    folder (``is_folder``) keeps its name and gets the suffix appended."""
    r = Path(rel)
    suffix = "" if is_folder else r.suffix
    stem = r.name if is_folder else r.name[: len(r.name) - len(suffix)] if suffix else r.name
    if to is not None:
        new = _suffix_for(to, suffix)
    elif default_suffix is not None and not suffix:
        new = default_suffix
    else:
        new = suffix
    return str(Path(out_dir) / r.parent / (stem + new))


def _strip(rel: str) -> str:
    p = Path(rel)
    return (p.parent / p.stem).as_posix() if p.suffix else rel


def pair_references(
    estimates: Sequence[tuple[str, str]], ref: str | os.PathLike[str], recursive: bool = True
) -> list[tuple[str | None, str | None]]:
    """The reference of each ``(path, relative name)`` estimate: ``(ref_path, None)`` or ``(None, message)``.

    ``ref`` a file: every estimate is paired with it. ``ref`` a folder (its trajectories, searched with
    ``recursive``): the reference with the same relative path; else the one with the same relative path up to
    the extension; else the one with the same stem (file name without extension) anywhere below ``ref``. A
    name matched by none, or whose stem matches several references, gets a message saying so (nothing is
    guessed)."""
    r = Path(ref)
    if not r.exists():
        raise PosekitError(f"--ref: {ref}: no such file or folder")
    if not r.is_dir() or _is_trajectory_folder(r):
        return [(str(r), None) for _ in estimates]
    refs = expand_inputs([r], recursive=recursive)
    by_rel = {rel: p for p, rel in refs}
    by_noext: dict[str, list[str]] = {}
    by_stem: dict[str, list[str]] = {}
    for p, rel in refs:
        by_noext.setdefault(_strip(rel), []).append(p)
        by_stem.setdefault(Path(_strip(rel)).name, []).append(p)
    out: list[tuple[str | None, str | None]] = []
    for _, rel in estimates:
        if rel in by_rel:
            out.append((by_rel[rel], None))
            continue
        same = by_noext.get(_strip(rel), [])
        if len(same) == 1:
            out.append((same[0], None))
            continue
        stem = Path(_strip(rel)).name
        cands = same or by_stem.get(stem, [])
        if len(cands) == 1:
            out.append((cands[0], None))
        elif cands:
            out.append((None, f"{rel}: {len(cands)} references in {ref} match its name: {', '.join(cands)}; "
                              "rename them or pass the reference folder that mirrors the estimates"))
        else:
            out.append((None, f"{rel}: no reference in {ref} with this relative path or the stem {stem!r}"))
    return out


def plan(
    command: str | Callable[..., Any],
    inputs: Iterable[str | os.PathLike[str]],
    output: str | os.PathLike[str] | None = None,
    *,
    to: str | None = None,
    recursive: bool = False,
    ref: str | os.PathLike[str] | None = None,
    exclude: Iterable[str | os.PathLike[str]] = (),
) -> list[Task]:
    """The tasks of a run: :func:`expand_inputs`, then each sequence's output in the folder ``output``
    (:func:`output_path`; ``estimate`` writes ``.json`` unless ``to``) and, with ``ref``, its reference
    (:func:`pair_references`; an unmatched one makes a task that fails with the message).

    Raises:
        PosekitError: bad inputs (see :func:`expand_inputs`), an output folder that is a file, an output that is
            one of the inputs, two inputs writing one output.
    """
    name = command if isinstance(command, str) else None
    if name is not None and name not in COMMANDS:
        raise PosekitError(f"command: unknown command {command!r}; expected one of {', '.join(COMMANDS)} "
                           "or a function")
    if to is not None:
        from .io.registry import check_format

        to = check_format(to)
    scenes = name == "estimate"
    if name in ("smooth", "interpolate", "convert", "estimate") and output is None:
        raise PosekitError(f"output: {name} writes one output per sequence; name an output folder")
    ex = list(exclude)
    if output is not None:
        if Path(output).is_file():
            raise PosekitError(f"output: {output} is a file; with several inputs it names an output folder")
        ex.append(output)
    if ref is not None and Path(ref).is_dir():
        ex.append(ref)
    found = expand_inputs(inputs, recursive, scenes=scenes, exclude=ex)
    pairs: list[tuple[str | None, str | None]] = (
        pair_references(found, ref, recursive=True) if ref is not None else [(None, None)] * len(found)
    )
    tasks = []
    outputs: dict[str, str] = {}
    real_inputs = {os.path.realpath(p): p for p, _ in found}
    for (path, rel), (ref_path, err) in zip(found, pairs, strict=True):
        out = None
        if output is not None:
            fmt = to
            out = output_path(rel, output, fmt, is_folder=Path(path).is_dir(),
                              default_suffix=".json" if scenes else None)
            key = os.path.realpath(out)
            if key in real_inputs:
                raise PosekitError(f"{out}: the output of {path} is the input {real_inputs[key]}; "
                                   "refusing to overwrite it (choose another output folder)")
            if key in outputs:
                raise PosekitError(f"{outputs[key]} and {path}: both would write {out}")
            outputs[key] = path
        tasks.append(Task(name=rel, input=path, output=out, ref=ref_path, error=err))
    return tasks


# ---------------------------------------------------------------------------------------------- the commands
def _read(path: str, options: Mapping[str, Any], fmt_key: str = "format", topic_key: str | None = None,
          needs_times: str | None = None) -> Any:
    """Read a trajectory with the run's reading options (``--topic`` applies to the bags among the inputs).
    ``needs_times``: what needs times (the command), for refusing a KITTI file without them."""
    from .io.registry import detect_format, get_format, read_trajectory

    f = get_format(detect_format(path, options.get(fmt_key)))
    opts: dict[str, Any] = {"duplicates": options.get("duplicates") or "first", "sort": bool(options.get("sort"))}
    topic = (options.get(topic_key) if topic_key else None) or options.get("topic")
    if topic is not None and "topic" in f.read_options:
        opts["topic"] = topic
    if options.get("kitti_times") is not None and "times" in f.read_options:
        opts["times"] = options["kitti_times"]
    if options.get("fps_in") is not None and "fps" in f.read_options:
        opts["fps"] = options["fps_in"]
    traj = read_trajectory(path, format=f.name, **opts)
    if needs_times is not None and not traj.has_times:
        flag = "--kitti-times" if needs_times == "interpolate" else "--times"
        raise PosekitError(f"{path}: KITTI poses without times (their frame numbers are not seconds); "
                           f"{needs_times} needs times: give kitti_times= ({flag} FILE, KITTI's times.txt) or "
                           "fps_in= (--fps-in RATE: frame i at i / RATE seconds)")
    return traj


def _write(task: Task, trajectory: Any, to: str | None, fmt_in: str | None, topic: str | None = None,
           camera: Any = None, bag: Mapping[str, Any] | None = None, source: Any = None) -> None:
    """Write a sequence's output; a COLMAP output takes ``camera`` (the run's), else the input's cameras (a COLMAP
    model's, a scene's), else fails naming ``--camera`` (:func:`posekit.io.colmap.output_camera`)."""
    from .io.registry import detect_format, get_format, write_trajectory

    assert task.output is not None
    out = Path(task.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    fmt = to or fmt_in or detect_format(out, None, for_writing=True)
    opts: dict[str, Any] = {}
    if topic is not None and "topic" in get_format(fmt).write_options:
        opts["topic"] = topic
    if "camera" in get_format(fmt).write_options:
        from .io.colmap import ColmapCamera, output_camera

        sources: list[Any] = []
        if camera is None and Path(task.input).is_dir() and (Path(task.input) / "scene.json").is_file():
            from .synth.scene import read_scene

            c = read_scene(task.input).camera
            sources.append(ColmapCamera.from_opencv(c.K, c.dist, c.width, c.height))
        elif camera is None and detect_format(task.input, None) == "colmap":
            sources.append(task.input)
        trajectory, opts["camera"] = output_camera(trajectory, camera, sources, where=out)
    if "bag_mode" in get_format(fmt).write_options:
        opts.update(_bag_write(trajectory, bag or {}, source))
    write_trajectory(out, trajectory, format=fmt, **opts)


def _bag_write(trajectory: Any, options: Mapping[str, Any], source: Any) -> dict[str, Any]:
    """The bag writer's options for a sequence (:func:`posekit.io.ros.write_bag`): the run's ``bag_mode`` (default
    ``"new"``: an existing bag is refused; ``overwrite=True``: ``"overwrite"``), ``frame_id``, ``child_frame_id``,
    else the message type and frames of the input's bag topic (``source``, the trajectory read)."""
    from .io.ros import CHILD_MSGTYPES, bag_source, output_msgtype

    src = bag_source(source) if source is not None else None
    msgtype = output_msgtype(trajectory, source=src)
    out: dict[str, Any] = {"bag_mode": options.get("bag_mode") or ("overwrite" if options.get("overwrite") else "new"),
                           "msgtype": msgtype}
    frame = options.get("frame_id") or (src.frame_id if src is not None else None)
    if frame is not None:
        out["frame_id"] = frame
    child = options.get("child_frame_id") or (src.child_frame_id if src is not None else None)
    if child is not None and (msgtype in CHILD_MSGTYPES or options.get("child_frame_id")):
        out["child_frame_id"] = child
    return out


def _input_format(path: str, options: Mapping[str, Any]) -> str:
    from .io.registry import detect_format

    return detect_format(path, options.get("format"))


def _smooth(task: Task, options: Mapping[str, Any], to: str | None) -> dict[str, Any]:
    from .io.registry import get_format
    from .smooth import smooth

    traj = _read(task.input, options, needs_times="smooth")
    if options.get("covariance") == "ignore":
        traj = traj.replace(covariance=None)
    kwargs = {k: options[k] for k in ("method", "strength", "loss", "fps") if options.get(k) is not None}
    fmt_in = _input_format(task.input, options)
    # the posterior covariance only where the output keeps it (288 bytes per pose, and its time)
    res = smooth(traj, covariance=get_format(to or fmt_in).has_covariance, **kwargs)
    _write(task, res.trajectory, to, fmt_in, options.get("out_topic") or options.get("topic"), options.get("camera"),
           options, traj)
    d = res.to_dict()
    d.pop("method", None)  # the run's option, not a figure
    d.pop("strength_per_frame_s", None)  # a column per frame, not a figure of the sequence
    d.pop("strength_range_s", None)
    d["outliers"] = len(res.outliers)
    if d.get("covariance_scale") is None:
        d["covariance_scale"] = {"rotation": None, "position": None}
    return _flatten(d)


def _query_times(path: str, options: Mapping[str, Any]) -> Any:
    """Query times from a file of one time (seconds) per line, or the timestamps of a trajectory (as
    ``posekit interpolate --times``)."""
    import numpy as np

    from .io._common import check_increasing, data_lines, parse_numeric_rows, read_text

    if Path(path).is_dir():
        return _read(path, {k: v for k, v in options.items() if k != "format"}).timestamps
    text = read_text(path)
    lines = data_lines(text)
    if not lines:
        raise PosekitError(f"{path}: no times found (expected one time in seconds per line)")
    if text.lstrip().startswith("{") or len(lines[0][1].replace(",", " ").split()) > 1:
        return _read(path, {k: v for k, v in options.items() if k != "format"}).timestamps
    t = parse_numeric_rows(lines, path, 1, "one time in seconds")[:, 0]
    check_increasing(t, path, np.array([n for n, _ in lines]))
    return t


def _interpolate(task: Task, options: Mapping[str, Any], to: str | None) -> dict[str, Any]:
    traj = _read(task.input, options, needs_times="interpolate")
    method = options.get("method") or "squad"
    if options.get("fps") is not None:
        res = traj.resample(options["fps"], method=method)
    else:
        kwargs = {"extrapolate": True} if options.get("extrapolate") else {}
        res = traj.interpolate(_query_times(options["times"], options), method=method, **kwargs)
    _write(task, res, to, _input_format(task.input, options), options.get("out_topic") or options.get("topic"),
           options.get("camera"), options, traj)
    return {"frames_in": len(traj), "frames_out": len(res)}


def _convert(task: Task, options: Mapping[str, Any], to: str | None) -> dict[str, Any]:
    from .io.registry import get_format

    fmt_in = _input_format(task.input, options)
    holds_times = get_format(to or fmt_in).has_times  # KITTI to KITTI needs no times
    traj = _read(task.input, options, needs_times=f"a {to or fmt_in} output holds times" if holds_times else None)
    _write(task, traj, to, fmt_in, options.get("out_topic") or options.get("topic"), options.get("camera"),
           options, traj)
    return {"frames": len(traj)}


def _eval(task: Task, options: Mapping[str, Any], to: str | None) -> dict[str, Any]:
    from .evaluate import evaluate

    if task.ref is None:
        raise PosekitError(f"{task.name}: no reference (pass --ref)")
    est = _read(task.input, options, "format", "est_topic")
    ref = _read(task.ref, options, "ref_format", "ref_topic")
    if not (est.has_times and ref.has_times):  # KITTI without times: frame by frame, both or neither
        if est.has_times or ref.has_times:
            _read(task.ref if est.has_times else task.input, options, needs_times="matching it with a timed "
                  "trajectory")
        if len(est) != len(ref) or options.get("offset"):
            raise PosekitError(f"{task.input} and {task.ref}: KITTI poses without times are matched frame by frame "
                               f"and need the same number of poses and no offset= (--offset); they have {len(est)} "
                               f"and {len(ref)}")
    delta = options.get("delta", 1)
    unit = options.get("delta_unit") or "frames"
    if unit == "frames":
        if delta != int(delta):
            raise PosekitError(f"delta: expected a whole number of frames, got {delta}")
        delta = int(delta)
    res = evaluate(est, ref, align=options.get("align") or "none", max_dt=options.get("max_dt", 0.01),
                   delta=delta, delta_unit=unit, offset=options.get("offset", 0.0))
    d = res.to_dict()
    for k in ("align", "max_dt", "delta", "delta_unit"):
        d.pop(k, None)
    return _flatten(d)


def _estimate(task: Task, options: Mapping[str, Any], to: str | None) -> dict[str, Any]:
    from .estimate import from_scene

    if _SINGLE_THREAD:
        import cv2

        cv2.setNumThreads(1)
    res = from_scene(task.input, method=options.get("method") or "charuco", progress=False)
    if res.trajectory is None:
        raise PosekitError(f"{task.input}: no frame could be estimated ({len(res.frames)} tried)")
    _write(task, res.trajectory, to, None, options.get("out_topic"), camera=options.get("camera"), bag=options)
    d = res.to_dict(frames=False)
    return _flatten({k: d[k] for k in ("n_frames", "n_estimated", "n_failed", "rms_reprojection_px")})


_IMPL: dict[str, Callable[[Task, Mapping[str, Any], str | None], dict[str, Any]]] = {
    "smooth": _smooth, "interpolate": _interpolate, "convert": _convert, "eval": _eval, "estimate": _estimate,
}


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, key + "_"))
        else:
            out[key] = v
    return out


def _figures(d: Any, where: str) -> dict[str, Any]:
    """A function's returned figures, flat and plain (numpy scalars made Python numbers)."""
    if d is None:
        return {}
    if not isinstance(d, Mapping):
        raise PosekitError(f"{where}: the function returned a {type(d).__name__}; expected a dict of figures or None")
    out = {}
    for k, v in _flatten(d).items():
        if hasattr(v, "item") and getattr(v, "shape", None) == ():
            v = v.item()
        if not (v is None or isinstance(v, (int, float, str, bool))):
            raise PosekitError(f"{where}: figure {k!r} is a {type(v).__name__}; figures are numbers, strings, "
                               "booleans or None")
        out[k] = v
    return out


def _check_options(command: str | Callable[..., Any], options: Mapping[str, Any]) -> None:
    if not isinstance(command, str):
        return
    allowed = OPTIONS[command]
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise PosekitError(f"options: {command} takes no option {', '.join(map(repr, unknown))} "
                           f"(options: {', '.join(allowed)})")
    from enum import StrEnum

    from .choices import AlignMethod, DeltaUnit, Duplicates, EstimateMethod, InterpMethod, SmoothMethod, choose

    enums: dict[str, type[StrEnum]] = {"duplicates": Duplicates, "align": AlignMethod, "delta_unit": DeltaUnit}
    method = {"smooth": SmoothMethod, "interpolate": InterpMethod, "estimate": EstimateMethod}.get(command)
    if method is not None:
        enums["method"] = method
    for key, enum in enums.items():
        if options.get(key) is not None:
            choose(enum, options[key], key)
    for key in ("fps", "strength", "max_dt"):
        v = options.get(key)
        if v is not None and not isinstance(v, (tuple, list)) and not (math.isfinite(float(v)) and float(v) > 0):
            raise PosekitError(f"{key}: expected a positive number, got {v}")
    if command == "interpolate" and (options.get("fps") is None) == (options.get("times") is None):
        raise PosekitError("interpolate: give exactly one of fps= (--fps F) or times= (--times FILE)")


# ---------------------------------------------------------------------------------------------- one sequence
def _mtime(p: Path, newest: bool) -> float | None:
    """A file's modification time; a folder's newest (or oldest) file's. None when missing or empty."""
    if p.is_file():
        return p.stat().st_mtime
    if p.is_dir():
        times = [f.stat().st_mtime for f in p.rglob("*") if f.is_file()]
        return (max(times) if newest else min(times)) if times else None
    return None


def _up_to_date(task: Task, options: Mapping[str, Any]) -> bool:
    if task.output is None:
        return False
    out = _mtime(Path(task.output), newest=False)
    if out is None:
        return False
    sources = [task.input] + [x for x in (task.ref, options.get("times"), options.get("kitti_times")) if x]
    for s in sources:
        t = _mtime(Path(s), newest=True)
        if t is None or not out > t:
            return False
    return True


_FORKED = False  # this process is a worker forked from the command's process (set by _init_worker)


def _limit_threads() -> None:
    """One thread for numba, BLAS and OpenCV in this (worker) process. A forked worker leaves OpenCV alone: its
    parent's thread pool did not come along, and reconfiguring it waits for threads that are not there."""
    global _SINGLE_THREAD
    _SINGLE_THREAD = True
    for k in THREAD_ENV:
        os.environ[k] = "1"
    if "numba" in sys.modules:
        with contextlib.suppress(Exception):
            from numba.core import config
            from numba.np.ufunc import parallel

            if not parallel._is_initialized:
                # a worker forked from a process that loaded numba before THREAD_ENV was set: numba reads its
                # settings again now (its next compilation would, and refuse a thread count that changed)
                config.reload_config()
            else:  # its thread pool is already sized: keep the environment consistent with it
                os.environ["NUMBA_NUM_THREADS"] = str(getattr(config, "NUMBA_NUM_THREADS"))  # noqa: B009
            sys.modules["numba"].set_num_threads(1)
    if "numpy" in sys.modules:  # BLAS already loaded (a forked worker has its parent's thread count): one thread
        with contextlib.suppress(Exception):
            from threadpoolctl import threadpool_limits

            threadpool_limits(1)
    if "cv2" in sys.modules and not _FORKED:
        sys.modules["cv2"].setNumThreads(1)


def _run_one(
    command: str | Callable[..., Any], task: Task, options: Mapping[str, Any], to: str | None, resume: bool,
    single_thread: bool = False,
) -> SequenceResult:
    """Run one task where it is (a worker process, a Dask worker or this process); never raises for the
    sequence's own errors."""
    from .sync import DuplicateTimestampsWarning

    if single_thread:
        _limit_threads()
    t0 = time.perf_counter()
    base: dict[str, Any] = dict(name=task.name, input=task.input, output=task.output, ref=task.ref)
    if task.error is not None:
        return SequenceResult(status="failed", error=task.error, **base)
    if resume and _up_to_date(task, options):
        return SequenceResult(status="skipped", seconds=time.perf_counter() - t0, **base)
    repairs: list[dict[str, Any]] = []
    other: list[str] = []  # a worker's warnings travel back with its result (the parent prints them)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", DuplicateTimestampsWarning)
            if isinstance(command, str):
                figures = _IMPL[command](task, options, to)
            else:
                kwargs = dict(options)
                if task.ref is not None:
                    kwargs["ref"] = task.ref
                figures = _figures(command(task.input, task.output, **kwargs), task.name)
        for w in caught:
            if isinstance(w.message, DuplicateTimestampsWarning):
                r = w.message.report
                repairs.append(dict(source=r.source, message=str(w.message), **r.to_dict()))
            elif _SINGLE_THREAD:
                other.append(str(w.message))
            else:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        if isinstance(command, str) and "duplicates_dropped" in FIGURES[command]:
            figures["duplicates_dropped"] = sum(int(r["dropped"]) for r in repairs)
    except PosekitError as exc:
        return SequenceResult(status="failed", error=str(exc), seconds=time.perf_counter() - t0, **base)
    except Exception as exc:  # noqa: BLE001 - one sequence's failure must not stop the others
        return SequenceResult(status="failed", error=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc(),
                              seconds=time.perf_counter() - t0, **base)
    return SequenceResult(status="ok", figures=figures, repairs=tuple(repairs), seconds=time.perf_counter() - t0,
                          warnings=tuple(other), **base)


def _init_worker(builtin: bool = False, forked: bool = False) -> None:
    global _FORKED
    _FORKED = forked
    _limit_threads()
    if builtin:  # a built-in command's worker runs posekit's kernels only: numba starts without its SciPy probe
        from . import _numba_cache

        _numba_cache.skip_blas_probe()


@contextlib.contextmanager
def _thread_env() -> Iterator[None]:
    """Set :data:`THREAD_ENV` to 1 while worker processes start (they inherit it before numpy or numba load)."""
    saved = {k: os.environ.get(k) for k in THREAD_ENV}
    for k in THREAD_ENV:
        os.environ[k] = "1"
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _remove_temporaries(tasks: Sequence[Task]) -> None:
    """Remove the temporary files (``.NAME.*.tmp``, :func:`posekit.io._common.atomic_write_bytes`) that a
    killed worker left beside this run's outputs. The outputs themselves are never half written."""
    folders: dict[Path, set[str]] = {}
    for t in tasks:
        if t.output is not None:
            p = Path(t.output)
            folders.setdefault(p.parent, set()).add(p.name)
    for folder, names in folders.items():
        if not folder.is_dir():
            continue
        for e in folder.iterdir():
            n = e.name
            if n.startswith(".") and n.endswith(".tmp") and any(n.startswith(f".{x}.") for x in names):
                with contextlib.suppress(OSError):
                    e.unlink()


# ---------------------------------------------------------------------------------------------- run
def default_jobs() -> int:
    """The cores this process may use (``os.process_cpu_count`` / the affinity mask / ``os.cpu_count``)."""
    fn = getattr(os, "process_cpu_count", None)
    if fn is not None:
        return max(1, int(fn() or 1))
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


ProgressFn = Callable[[SequenceResult, int, int], None]


def run(
    command_or_function: str | Callable[..., Any],
    inputs: Iterable[str | os.PathLike[str] | Task],
    jobs: int | None = None,
    client: Any = None,
    *,
    output: str | os.PathLike[str] | None = None,
    to: str | None = None,
    recursive: bool = False,
    ref: str | os.PathLike[str] | None = None,
    resume: bool = False,
    options: Mapping[str, Any] | None = None,
    progress: ProgressFn | None = None,
) -> BatchResult:
    """Run a command (or a function) over many sequences; prints nothing.

    Args:
        command_or_function: ``"smooth"``, ``"interpolate"``, ``"convert"``, ``"eval"`` or ``"estimate"``, or a
            function ``fn(input, output, **options) -> dict | None`` (``ref=`` added with ``ref``) returning
            the sequence's figures.
        inputs: files, glob patterns and folders (:func:`expand_inputs`), or :class:`Task` s already planned.
        jobs: local worker processes; 1 runs in this process. Default: every core (:func:`default_jobs`) when the
            batch's estimated work makes that faster than one process, else this process (:func:`choose_workers`).
            Each worker has one thread for numba, BLAS and OpenCV.
        client: a ``dask.distributed.Client`` to run on instead (its workers read and write the files; give a
            storage they share with the paths given). Not with ``jobs``.
        output: the output folder, mirroring the inputs' relative paths (:func:`plan`).
        to: output format (registry name); default: the input's format and extension.
        recursive: search sub-folders of the folders given.
        ref: ``eval``: the reference file, or a folder of references paired by relative path or stem.
        resume: skip a sequence whose output exists and is newer than its inputs (status ``"skipped"``).
        options: the command's options (:data:`OPTIONS`: e.g. ``{"method": "spline", "strength": 0.5}`` for
            ``smooth``; reading options ``format``, ``duplicates``, ``sort``, ``topic``, ``kitti_times``, ``fps_in``;
            ``camera``: a :class:`posekit.io.colmap.ColmapCamera` for COLMAP outputs), or the
            function's keyword arguments.
        progress: called in this process as each sequence finishes, ``progress(result, done, total)``.

    Returns:
        :class:`BatchResult`, one :class:`SequenceResult` per sequence in the order of the inputs.

    Raises:
        PosekitError: bad arguments or inputs, before anything runs. A sequence's own failure is not raised: it
            is the ``error`` of its result.
    """
    opts = dict(options or {})
    cmd_name = command_or_function if isinstance(command_or_function, str) else _qualname(command_or_function)
    if isinstance(command_or_function, str):
        if command_or_function not in COMMANDS:
            raise PosekitError(f"command: unknown command {command_or_function!r}; expected one of "
                               f"{', '.join(COMMANDS)} or a function")
    elif not callable(command_or_function):
        raise PosekitError(f"command_or_function: expected a command name or a function, got "
                           f"{type(command_or_function).__name__}")
    _check_options(command_or_function, opts)
    if client is not None and jobs is not None:
        raise PosekitError("jobs: give jobs (local processes) or client (a Dask cluster), not both")
    if jobs is not None and not (isinstance(jobs, int) and not isinstance(jobs, bool) and jobs >= 1):
        raise PosekitError(f"jobs: expected a whole number of processes ≥ 1, got {jobs!r}")
    items = list(inputs)
    if items and all(isinstance(i, Task) for i in items):
        tasks: list[Task] = items  # type: ignore[assignment]
    elif any(isinstance(i, Task) for i in items):
        raise PosekitError("inputs: give paths or Tasks, not a mix")
    else:
        tasks = plan(command_or_function, items, output, to=to, recursive=recursive, ref=ref)  # type: ignore[arg-type]
    if not tasks:
        raise PosekitError("inputs: no sequence to run")
    if to is not None:
        from .io.registry import check_format

        to = check_format(to)
    t0 = time.perf_counter()
    total = len(tasks)
    results: list[SequenceResult | None] = [None] * total
    done = 0

    def finish(i: int, r: SequenceResult) -> None:
        nonlocal done
        results[i] = r
        done += 1
        if progress is not None:
            progress(r, done, total)

    execution: dict[str, Any] = {"mode": "in-process", "workers": 1, "reason": "", "start_method": None,
                                 "estimated_work_s": None, "worker_startup_s": None}
    if client is not None:
        where = _run_dask(client, command_or_function, tasks, opts, to, resume, finish)
        execution.update(mode="dask", workers=_dask_workers(client), reason="a Dask client was given (--scheduler)")
    else:
        n, reason, estimate = choose_workers(command_or_function, tasks, jobs)
        execution.update(reason=reason, estimated_work_s=None if estimate is None else round(estimate, 3))
        if n == 1:
            where = "this process"
            for i, t in enumerate(tasks):
                finish(i, _run_one(command_or_function, t, opts, to, resume))
        else:
            where = f"{n} local processes"
            method, startup = _run_processes(n, command_or_function, tasks, opts, to, resume, finish)
            execution.update(mode="processes", workers=n, start_method=method,
                             worker_startup_s=None if startup is None else round(startup, 4))
    _remove_temporaries(tasks)
    return BatchResult(cmd_name, tuple(r for r in results if r is not None), where, time.perf_counter() - t0,
                       execution)


def _qualname(fn: Callable[..., Any]) -> str:
    return f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', repr(fn))}"


# Work in one process per MB of input (all of a sequence's input files), by command: what the default ``jobs``
# weighs against the start-up of worker processes. Measured on 5,000- to 50,000-pose TUM files (2-core EPYC VM):
# smooth 0.15-0.3 s/MB, interpolate / eval / convert ~0.03-0.05 s/MB; the lower figures are taken, so that a batch
# whose work is overestimated is rare. ``estimate`` works on images: a scene is taken as a second at least.
_WORK_S_PER_MB = {"smooth": 0.15, "interpolate": 0.03, "convert": 0.03, "eval": 0.03, "estimate": 0.0}
_WORK_S_PER_SEQUENCE = {"smooth": 0.002, "interpolate": 0.001, "convert": 0.001, "eval": 0.001, "estimate": 1.0}
# Start-up of one worker process, by start method (seconds, measured by scripts/bench_batch.py on the same VM): a
# forked worker is a copy of this process, modules and compiled kernels included (it loads the kernels it has not
# run from the disk cache); a spawned one starts Python and imports numpy, numba and posekit itself.
_STARTUP_S = {"fork": 0.3, "forkserver": 1.5, "spawn": 1.5}


def _input_bytes(task: Task) -> int:
    """The size of a sequence's input files (a folder's files summed), its reference's included."""
    total = 0
    for path in (task.input, task.ref):
        if path is None:
            continue
        p = Path(path)
        try:
            if p.is_dir():
                total += sum(f.stat().st_size for f in p.rglob("*") if f.is_file())
            else:
                total += p.stat().st_size
        except OSError:
            pass
    return total


def estimate_work(command: str, tasks: Sequence[Task]) -> float:
    """Seconds that the built-in ``command`` is expected to take on ``tasks`` in one process (from the sizes of
    the inputs; an estimate for choosing the default ``jobs``, not a promise)."""
    mb = sum(_input_bytes(t) for t in tasks if t.error is None) / 1e6
    return _WORK_S_PER_MB[command] * mb + _WORK_S_PER_SEQUENCE[command] * len(tasks)


def choose_workers(command: str | Callable[..., Any], tasks: Sequence[Task], jobs: int | None) -> tuple[int, str,
                                                                                                      float | None]:
    """How many processes :func:`run` uses for ``tasks``: ``(workers, reason, estimated work in seconds or None)``;
    1 means this process.

    ``jobs`` given: ``min(jobs, len(tasks))``. The default (``jobs=None``) never makes a run slower than one process:
    every core (:func:`default_jobs`) only when the estimated work (:func:`estimate_work`) saved by splitting it,
    ``work (1 - 1/N)``, is at least twice the start-up of the N workers; otherwise (a small batch, one sequence, one
    core) the run stays in this process. A function's work is not estimated: the default runs it on every core.
    """
    total = len(tasks)
    if jobs is not None:
        n = min(jobs, total)
        if n == 1:
            return 1, ("jobs=1" if jobs == 1 else "one sequence"), None
        return n, f"jobs={jobs}" + (f" (one process per sequence: {total})" if n < jobs else ""), None
    cores = default_jobs()
    n = min(cores, total)
    if total == 1:
        return 1, "one sequence", None
    if cores == 1:
        return 1, "one core", None
    if not isinstance(command, str):
        return n, f"a function (its work is not estimated): every core ({cores})", None
    work = estimate_work(command, tasks)
    startup = _STARTUP_S[_start_method()]
    saved = work * (1.0 - 1.0 / n)
    if saved < 2.0 * startup:
        return 1, (f"a small batch: about {work:.2g} s of work, of which {n} worker processes would save less than "
                   f"twice their start-up (about {startup:.2g} s)"), work
    return n, f"about {work:.2g} s of work: every core ({cores})" + (f", one process per sequence ({n})"
                                                                     if n < cores else ""), work


def _start_method() -> str:
    """``fork`` where it is safe (Linux, and this process runs its main thread only): a worker is then a copy of
    this process, its imported modules and loaded kernels included, ready in milliseconds; else ``forkserver``
    (other POSIX systems, or a process with threads), else ``spawn``."""
    import multiprocessing
    import threading

    methods = multiprocessing.get_all_start_methods()
    par = sys.modules.get("numba.np.ufunc.parallel")
    numba_threads = bool(getattr(par, "_is_initialized", False))  # numba's thread pool does not survive a fork
    # OpenCV starts a thread pool when it loads; a forked copy of a process that has one can wait on its locks
    opencv = "cv2" in sys.modules
    if (sys.platform.startswith("linux") and "fork" in methods and threading.active_count() == 1
            and threading.current_thread() is threading.main_thread() and not numba_threads and not opencv):
        return "fork"
    return "forkserver" if "forkserver" in methods else "spawn"


# the modules a command's workers import: loaded once here before a fork (or by the forkserver before it forks)
_PRELOAD = {"smooth": ("posekit.smooth", "posekit.io.registry"), "interpolate": ("posekit.trajectory",
            "posekit.io.registry"), "convert": ("posekit.io.registry",), "eval": ("posekit.evaluate",
            "posekit.io.registry"), "estimate": ()}


def _preload(command: str | Callable[..., Any]) -> list[str]:
    """Import the modules the workers of ``command`` need (and start numba's compiler target, with the kernels
    every command runs) in this process, so that forked workers start with them. Returns the module names."""
    import importlib

    names = ["posekit.batch", "threadpoolctl", *(_PRELOAD.get(command, ()) if isinstance(command, str) else ())]
    for name in names:
        importlib.import_module(name)
    if isinstance(command, str) and command != "estimate":
        from .quat import normalize

        normalize([1.0, 0.0, 0.0, 0.0])  # numba's target and the normalising kernel, loaded once for all workers
    return names


def _run_in_worker(command: str | Callable[..., Any], task: Task, options: Mapping[str, Any], to: str | None,
                   resume: bool) -> tuple[int, float, SequenceResult]:
    """:func:`_run_one` in a worker process: (the worker's pid, the wall-clock time it began, the result)."""
    began = time.time()
    return os.getpid(), began, _run_one(command, task, options, to, resume, True)


def _run_processes(
    n: int, command: str | Callable[..., Any], tasks: Sequence[Task], opts: dict[str, Any], to: str | None,
    resume: bool, finish: Callable[[int, SequenceResult], None],
) -> tuple[str, float | None]:
    """Run ``tasks`` on ``n`` worker processes; returns (the start method, the measured worker start-up: seconds
    from starting the pool until the last worker began its first sequence)."""
    import multiprocessing
    import pickle
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    if not isinstance(command, str):
        try:
            pickle.dumps(command)
        except Exception as exc:  # noqa: BLE001 - any pickling failure means the same thing here
            raise PosekitError(f"command_or_function: {_qualname(command)} cannot be sent to worker processes "
                               f"({exc}); define it at module level, or use jobs=1") from None
    method = _start_method()
    ctx = multiprocessing.get_context(method)
    first_start: dict[int, float] = {}
    # workers inherit THREAD_ENV (spawned ones before they load numpy or numba; the forkserver when it starts)
    with _thread_env():
        if method == "fork":
            _preload(command)
        elif method == "forkserver":
            ctx.set_forkserver_preload(["posekit.batch", *(_PRELOAD.get(command, ()) if isinstance(command, str)
                                                           else ())])
        t_pool = time.time()
        pool = ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_init_worker,
                                   initargs=(isinstance(command, str), method == "fork"))
        try:
            pending = {pool.submit(_run_in_worker, command, t, opts, to, resume): i for i, t in enumerate(tasks)}
            while pending:
                finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    i = pending.pop(fut)
                    err = fut.exception()
                    if err is None:
                        pid, began, result = fut.result()
                        first_start[pid] = min(first_start.get(pid, began), began)
                        finish(i, result)
                    else:  # the worker process died (BrokenProcessPool) or the result could not travel back
                        t = tasks[i]
                        finish(i, SequenceResult(t.name, t.input, t.output, t.ref, "failed",
                                                 error=f"{type(err).__name__}: {err}"))
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True)
    startup = max(first_start.values()) - t_pool if first_start else None
    return method, startup


def _dask_workers(client: Any) -> int | None:
    """The number of workers of a Dask client's cluster (None when the scheduler does not say)."""
    try:
        return len(client.scheduler_info().get("workers", {}))
    except Exception:  # noqa: BLE001 - informative only
        return None


def _run_dask(
    client: Any, command: str | Callable[..., Any], tasks: Sequence[Task], opts: dict[str, Any], to: str | None,
    resume: bool, finish: Callable[[int, SequenceResult], None],
) -> str:
    from distributed import as_completed

    token = uuid.uuid4().hex[:12]
    label = command if isinstance(command, str) else getattr(command, "__name__", "function")
    futures = {}
    for i, t in enumerate(tasks):
        fut = client.submit(_run_one, command, t, opts, to, resume, True, key=f"posekit-{label}-{token}-{i}",
                            pure=False)
        futures[fut.key] = (i, fut)
    try:
        for fut in as_completed([f for _, f in futures.values()]):
            i, _ = futures[fut.key]
            t = tasks[i]
            if fut.status == "finished":
                finish(i, fut.result())
            else:  # KilledWorker (the task took down workers too often), a cancelled task ...
                err = fut.exception()
                finish(i, SequenceResult(t.name, t.input, t.output, t.ref, "failed",
                                         error=f"{type(err).__name__}: {err}"))
    finally:
        client.cancel([f for _, f in futures.values()])
    address = getattr(getattr(client, "scheduler", None), "address", None) or "cluster"
    return f"dask {address}"


# ---------------------------------------------------------------------------------------------- dask
DASK_HINT = "install the dask extra: pip install 'posekit[dask]'"


@contextlib.contextmanager
def connect(scheduler: str, *, name: str = "scheduler", timeout: float = 10.0,
            command: str | Callable[..., Any] | None = None) -> Iterator[Any]:
    """A ``dask.distributed.Client`` for ``scheduler``, closed on exit.

    Args:
        scheduler: the address of a running scheduler (``tcp://host:8786``, ``tls://...``, ...), or ``local:N``
            to start a ``LocalCluster`` of N single-threaded worker processes on 127.0.0.1 for the duration.
            Where forking is safe (Linux, this process runs its main thread only) the local workers are forked
            from this process, with posekit and the modules of ``command`` already imported (and numba's compiler
            target started): they start in a fraction of the time that spawned ones take.
        name: the argument's name in error messages (the CLI's ``--scheduler``).
        timeout: seconds to wait for a running scheduler.
        command: the command (or function) the cluster will run, whose modules a local cluster's workers get.

    Raises:
        PosekitError: dask.distributed is not installed (with the install hint), a malformed address, or no
            scheduler answering at it.
    """
    spec = str(scheduler).strip()
    local_n: int | None = None
    if spec.startswith("local:"):
        tail = spec[len("local:"):]
        if not (tail.isdigit() and int(tail) >= 1):
            raise PosekitError(f"{name}: expected local:N with N a whole number ≥ 1, got {scheduler!r}")
        local_n = int(tail)
    elif "://" not in spec or not spec.split("://", 1)[1]:
        raise PosekitError(f"{name}: expected a scheduler address such as tcp://host:8786, or local:N, got "
                           f"{scheduler!r}")
    try:
        import distributed
    except ImportError:
        raise PosekitError(f"{name}: needs dask.distributed, which is not installed; {DASK_HINT}") from None
    import logging

    if local_n is not None:
        import dask

        env = {k: "1" for k in THREAD_ENV}
        # distributed sets MALLOC_TRIM_THRESHOLD_ in its workers, which also fixes glibc's mmap threshold: every
        # array above 64 KiB is then mapped and unmapped afresh (measured: about twice the system time on
        # smoothing); a batch run's workers keep glibc's adaptive default
        spawn_env = {k: v for k, v in dask.config.get("distributed.nanny.pre-spawn-environ", {}).items()
                     if k != "MALLOC_TRIM_THRESHOLD_"}
        config: dict[str, Any] = {"distributed.nanny.pre-spawn-environ": spawn_env}
        if _start_method() == "fork":  # checked before the cluster starts its event-loop thread
            with _thread_env():
                _preload(command if command is not None else "")
            config["distributed.worker.multiprocessing-method"] = "fork"
        with dask.config.set(config), \
                distributed.LocalCluster(n_workers=local_n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                         dashboard_address=None, env=env, silence_logs=logging.ERROR) as cluster, \
                distributed.Client(cluster) as client:
            yield client
        return
    try:
        client = distributed.Client(spec, timeout=timeout)
    except (OSError, TimeoutError) as exc:
        raise PosekitError(f"{name}: no Dask scheduler answers at {spec} ({exc})") from None
    with client:
        yield client
