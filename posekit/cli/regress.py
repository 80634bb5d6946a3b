"""The ``regress`` command: run a pose estimator on a suite of synthetic scenes and check it
(:mod:`posekit.regress` does the work; this module parses, calls it and prints).

Exit status: 0 when every check passes, 1 when one fails (each failure named on stderr), 2 for bad input.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from posekit.errors import PosekitError

from ._common import json_option, print_json, progress_hook, quiet_option

_OUTPUT_FORMATS = ("tum", "euroc", "kitti", "json", "colmap")  # posekit.regress.OUTPUT_FORMATS, without numpy


def _table(rows: list[tuple[str, str, str, str, str]]) -> str:
    head = ("scene", "metric", "value", "threshold", "verdict")
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(4)]
    lines = []
    for r in [head, *rows]:
        lines.append("  ".join(c.ljust(w) for c, w in zip(r[:4], widths)) + "  " + r[4])
    return "\n".join(lines)


def _check_writable(path: str | None, option: str) -> None:
    if path is None:
        return
    p = Path(path)
    if p.is_dir():
        raise PosekitError(f"{option} {path}: is a folder, expected a file path")
    if not (p.parent if str(p.parent) else Path(".")).is_dir():
        raise PosekitError(f"{option} {path}: output folder {p.parent} does not exist")


@click.command("regress")
@click.argument("suite_path", metavar="SUITE", type=str)
@click.option("--estimator", "estimator_cmd", metavar="CMD", default=None,
              help="Shell command run per scene; {scene} and {output} are replaced by the scene folder and the "
                   "file to write. posekit:charuco and posekit:features are built in.")
@click.option("--python", "python_target", metavar="MODULE:FUNCTION", default=None,
              help="In-process estimator: a function taking the scene folder and returning a Trajectory "
                   "(MODULE importable from here, or FILE.py).")
@click.option("--output-format", type=click.Choice(_OUTPUT_FORMATS, case_sensitive=False), default="tum",
              show_default=True, help="Format (and extension) of {output}.")
@click.option("--cache", "cache_dir", metavar="DIR", default=None,
              help="Rendered-scene cache (default $XDG_CACHE_HOME/posekit/scenes or ~/.cache/posekit/scenes).")
@click.option("--junit", "junit_path", metavar="FILE", default=None, help="Also write JUnit XML for CI.")
@click.option("--baseline", "baseline_path", metavar="FILE", default=None,
              help="Compare with a stored run: fail where a checked metric got worse by more than --tolerance.")
@click.option("--update-baseline", is_flag=True, help="Write this run to the --baseline FILE instead of comparing.")
@click.option("--tolerance", type=click.FloatRange(min=0), default=0.1, show_default=True,
              help="Relative tolerance of the baseline comparison.")
@click.option("--work-dir", metavar="DIR", default=None,
              help="Keep the estimators' outputs here (default: a temporary folder, removed).")
@json_option
@quiet_option
def regress(suite_path: str, estimator_cmd: str | None, python_target: str | None, output_format: str,
            cache_dir: str | None, junit_path: str | None, baseline_path: str | None, update_baseline: bool,
            tolerance: float, work_dir: str | None, as_json: bool, quiet: bool) -> None:
    """Run a pose estimator on every scene of SUITE and check its APE / RPE against the suite's thresholds.

    \b
    Example:
      posekit regress suite.json --estimator "python my_vo.py {scene} {output}" --junit report.xml
      posekit regress suite.json --python my_vo:estimate --baseline base.json --update-baseline
      posekit regress suite.json --python my_vo:estimate --baseline base.json --tolerance 0.05
      posekit regress synthetic_data/golden/suite.json          # each scene's own estimator

    SUITE is a JSON file: {"scenes": [{"spec": "charuco_default", "frames": 30, "size": [400, 300],
    "align": "none", "max": {"ape_rot_deg_rmse": 0.05}, "min_estimated": 0.95, "timeout_s": 120}]}
    (metrics {ape,rpe}_{rot_deg,trans_m}_{rmse,mean,median,max}; see the README). Scenes are rendered once
    into the cache. Prints a table (scene, metric, value, threshold, verdict); --json prints the run as one
    JSON object instead. Exit status 0 when every check passes, 1 when one fails (each failure named on
    stderr: scene, metric, value, limit), 2 for bad input. An estimator that fails, hangs past the scene's
    timeout_s, writes nothing or writes a malformed file fails its scene, reported with its stderr's last
    lines; the other scenes still run.
    """
    from posekit.regress import estimator_from_string, load_suite, python_estimator, run_suite

    if estimator_cmd is not None and python_target is not None:
        raise PosekitError("give either --estimator or --python, not both")
    if update_baseline and baseline_path is None:
        raise PosekitError("--update-baseline needs --baseline FILE (the file to write)")
    if baseline_path is not None and not update_baseline and not Path(baseline_path).is_file():
        raise PosekitError(f"--baseline {baseline_path}: no such baseline file (write one with --update-baseline)")
    _check_writable(junit_path, "--junit")
    if update_baseline:
        _check_writable(baseline_path, "--baseline")
    suite = load_suite(suite_path)
    estimator: Any = None
    if python_target is not None:
        estimator = python_estimator(python_target)
    elif estimator_cmd is not None:
        estimator = estimator_from_string(estimator_cmd, output_format)  # posekit:NAME or a shell command
    result = run_suite(suite, estimator, cache=cache_dir, baseline=None if update_baseline else baseline_path,
                       tolerance=tolerance, work_dir=work_dir, progress=progress_hook("regress", quiet))
    if junit_path is not None:
        result.write_junit(junit_path)
    baseline_note = None
    if update_baseline:
        assert baseline_path is not None
        if result.errors:
            baseline_note = f"baseline {baseline_path} not written: {len(result.errors)} scene(s) failed to run"
        else:
            result.write_baseline(baseline_path)
            baseline_note = f"wrote baseline {baseline_path} ({len(result.scenes)} scenes)"
    if as_json:
        d = result.to_dict()
        d["baseline_written"] = bool(baseline_note and baseline_note.startswith("wrote"))
        print_json(d)
    else:
        click.echo(_table(result.rows()))
    for s in result.scenes:
        for line in s.failures():
            click.echo(f"posekit regress: FAIL {line}", err=True)
        if s.error is not None:
            for t in s.tail:
                click.echo(f"    | {t}", err=True)
    n_checks = len(result.checks)
    n_failed = sum(not c.passed for c in result.checks)
    if baseline_note:
        click.echo(f"posekit regress: {baseline_note}", err=True)
    failed = not result.passed or (update_baseline and bool(result.errors))
    if failed:
        click.echo(f"posekit regress: {n_failed} of {n_checks} checks failed, {len(result.errors)} of "
                   f"{len(result.scenes)} scenes could not be estimated", err=True)
        raise SystemExit(1)
    if not quiet and not as_json:
        click.echo(f"posekit regress: all {n_checks} checks passed on {len(result.scenes)} scenes", err=True)
