"""The batch mode of ``smooth``, ``interpolate``, ``convert``, ``eval`` and ``estimate``: the shared options
(``--recursive``, ``--jobs``, ``--scheduler``, ``--resume``, ``--summary``) and the one function that hands a
run to :func:`posekit.batch.run` and prints what came back (a progress bar over sequences, one line per
failed sequence, the summary). Light at import: posekit.batch loads nothing heavy until it runs.
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import click

from posekit import _numba_cache
from posekit.errors import PosekitError

from ._common import _meta, check_not_input, check_times_options, cli_message, print_json, read_camera

__all__ = ["batch_options", "wants_batch", "run_batch", "BATCH_HELP"]

BATCH_HELP = (
    "Several inputs (files, quoted globs, folders of trajectory files, sub-folders with --recursive) run as a "
    "batch: -o names an output folder that mirrors the inputs' relative paths (extension from --to, else the "
    "input's); --jobs N local processes (default: every core) or --scheduler ADDRESS|local:N on Dask; one "
    "progress bar; a failed sequence is reported and the others go on (exit 1 if any failed); --summary "
    "FILE.csv|.json writes one row per sequence plus mean and median rows, and --json prints it."
)
# the commands' processes (and the workers forked from them) start numba without its SciPy probe (0.25 s)
_numba_cache.skip_blas_probe()

# the reading options stored in the click context (posekit.cli._common.read_options) -> posekit.batch options
_READ_KEYS = ("duplicates", "sort", "topic", "kitti_times", "fps_in", "est_topic", "ref_topic", "out_topic",
              "bag_mode", "overwrite", "frame_id", "child_frame_id")


def batch_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """``--recursive``, ``--jobs``, ``--scheduler``, ``--resume`` and ``--summary``."""
    opts = [
        click.option("-r", "--recursive", is_flag=True, help="Batch: search the sub-folders of the folders given."),
        click.option("-j", "--jobs", type=click.IntRange(min=1), default=None,
                     help="Batch: local worker processes, one thread each (default: every core)."),
        click.option("--scheduler", type=str, default=None,
                     help="Batch: run on Dask: a scheduler address (tcp://host:8786), or local:N for a local "
                          "cluster of N workers (needs posekit[dask])."),
        click.option("--resume", is_flag=True,
                     help="Batch: skip a sequence whose output exists and is newer than its input."),
        click.option("--summary", "summary_path", type=str, default=None,
                     help="Batch: write one row per sequence with its figures, and mean / median rows, to "
                          "FILE.csv or FILE.json."),
    ]
    for opt in reversed(opts):
        f = opt(f)
    return f


def wants_batch(inputs: Sequence[str], recursive: bool, scenes: bool = False) -> bool:
    """Batch form of the inputs (:func:`posekit.batch.is_batch`); ``estimate``'s single scene folder stays single
    unless it holds scenes."""
    from posekit import batch

    if scenes and len(inputs) == 1 and not recursive and Path(inputs[0]).is_dir():
        p = Path(inputs[0])
        return not (p / "scene.json").is_file() and any((d / "scene.json").is_file() for d in p.iterdir()
                                                        if d.is_dir())
    return batch.is_batch(inputs, recursive, scenes=scenes)


def uses_batch_options(jobs: int | None, scheduler: str | None, resume: bool, summary_path: str | None) -> bool:
    return jobs is not None or scheduler is not None or resume or summary_path is not None


def run_batch(
    command: str,
    inputs: Sequence[str],
    output: str | None,
    *,
    options: dict[str, Any],
    to: str | None = None,
    recursive: bool = False,
    jobs: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    summary_path: str | None = None,
    as_json: bool = False,
    quiet: bool = False,
    ref: str | None = None,
    single_output: bool = False,
) -> None:
    """Plan, run and report a batch (exit 1 when a sequence failed). ``single_output``: one input, ``output`` is
    its output file (the single-input form run with a batch option such as ``--summary``)."""
    from posekit import batch

    if jobs is not None and scheduler is not None:
        raise PosekitError("--jobs and --scheduler: give one (local processes, or a Dask cluster)")
    if output == "-":
        raise PosekitError("-o -: a batch writes files; name an output folder")
    if summary_path is not None:
        if Path(summary_path).suffix.lower() not in (".csv", ".json"):
            raise PosekitError(f"--summary: {summary_path}: expected a .csv or .json file")
        check_not_input(summary_path, [*inputs, *([ref] if ref else [])])
    meta = _meta()
    opts = {k: v for k, v in options.items() if v is not None}  # an option left unset is not passed on
    for key in _READ_KEYS:
        if meta.get(key) is not None and key in batch.OPTIONS[command]:
            opts[key] = meta[key]
    check_times_options(meta)
    if meta.get("camera_file") is not None and "camera" in batch.OPTIONS[command]:
        opts["camera"] = read_camera(meta["camera_file"])  # read once here; the workers get the camera
    if single_output:
        name = Path(inputs[0]).name or inputs[0]
        if output is not None:
            from posekit.io.registry import detect_format

            check_not_input(output, [inputs[0], *([ref] if ref else [])])
            to = detect_format(output, to, for_writing=True)  # the single form: OUT's format, as without options
        tasks = [batch.Task(name=name, input=inputs[0], output=output, ref=ref)]
    else:
        exclude = [summary_path] if summary_path else []
        tasks = batch.plan(command, inputs, output, to=to, recursive=recursive, ref=ref, exclude=exclude)
    stack = contextlib.ExitStack()
    client = (stack.enter_context(batch.connect(scheduler, name="--scheduler", command=command))
              if scheduler is not None else None)
    bar = None if quiet else _bar(command, len(tasks))

    def say(line: str) -> None:
        if bar is not None:
            bar.write(line, file=sys.stderr)
        else:
            click.echo(line, err=True)

    def progress(r: batch.SequenceResult, done: int, total: int) -> None:
        for rep in r.repairs:
            say(f"posekit: warning: {rep['message']}")
        for text in getattr(r, "warnings", ()):  # a worker's warnings, one line each
            say(f"posekit: warning: {cli_message(' '.join(text.split()))}")
        if r.status == "failed":
            err = cli_message(r.error or "")
            named = r.input in err or r.name in err
            say(f"posekit {command}: failed: {err if named else f'{r.name}: {err}'}")
        if bar is not None:
            bar.update(1)

    t0 = time.perf_counter()
    with stack:
        try:
            result = batch.run(command, tasks, jobs=jobs, client=client, to=to, resume=resume, options=opts,
                               progress=progress)
        finally:
            if bar is not None:
                bar.close()
    if summary_path is not None:
        result.write_summary(summary_path)
    if as_json:  # the summary, and how the run was executed (in this process or not, and why)
        print_json(dict(result.summary(), execution=dict(result.execution)))
    if not quiet:
        n, ok, failed, skipped = len(result.sequences), len(result.succeeded), len(result.failed), len(result.skipped)
        where = f"; outputs in {output}" if output is not None and not single_output else ""
        summ = f"; summary in {summary_path}" if summary_path is not None else ""
        click.echo(f"posekit {command}: {n} sequence(s): {ok} ok, {failed} failed, {skipped} skipped, in "
                   f"{time.perf_counter() - t0:.1f} s on {result.where}{where}{summ}", err=True)
    if result.failed:
        sys.exit(1)


def _bar(command: str, total: int) -> Any:
    from tqdm import tqdm

    class _Bar(tqdm):  # type: ignore[type-arg,misc]
        monitor_interval = 0  # no monitor thread: worker processes can then be forked from this one

    return _Bar(total=total, desc=command, unit="seq", file=sys.stderr, leave=False, dynamic_ncols=True)
