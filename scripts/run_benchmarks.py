"""Run every ``scripts/bench_*.py`` and write ``BENCHMARKS.md`` (what ``make bench`` runs).

Each bench script exposes ``main()``, which returns its markdown (or prints it; stdout is captured either way).
The report starts with the machine and the library versions, then each script's tables (medians and ratios
against the reference the script times in the same run), then how long each script took. A script that fails
is reported with its error and the others still run; the exit status is 1 when any failed.

Usage: ``python scripts/run_benchmarks.py [-o BENCHMARKS.md] [-k PATTERN]``.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import importlib.util
import io
import os
import platform
import sys
import time
import traceback
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("posekit", "numpy", "numba", "opencv-contrib-python-headless", "pycolmap", "matplotlib", "torch",
            "kornia", "click", "tqdm", "rosbags", "numpy-quaternion", "pyquaternion")


def machine_info() -> str:
    """Markdown lines: date, OS, CPU, cores, Python and package versions."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = ""
    with contextlib.suppress(OSError, AttributeError):
        load = " / load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())
    versions = []
    for pkg in PACKAGES:
        try:
            versions.append(f"{pkg} {metadata.version(pkg)}")
        except metadata.PackageNotFoundError:
            versions.append(f"{pkg} (not installed)")
    return "\n".join([
        f"- date: {_dt.datetime.now(_dt.UTC).strftime('%Y-%m-%d %H:%M UTC')}",
        f"- machine: {platform.system()} {platform.release()}, {cpu}, {os.cpu_count()} logical cores{load}",
        f"- python: {platform.python_version()} ({platform.python_implementation()})",
        f"- versions: {', '.join(versions)}",
    ])


def run_script(path: Path) -> tuple[str, float, bool]:
    """Import ``path`` as a module and call its ``main()``; returns (markdown, seconds, ok)."""
    spec = importlib.util.spec_from_file_location(f"_bench_{path.stem}", path)
    assert spec is not None and spec.loader is not None
    buf = io.StringIO()
    t0 = time.perf_counter()
    saved_argv = sys.argv
    sys.argv = [str(path)]  # scripts whose main() parses sys.argv see no options: their defaults
    try:
        module = importlib.util.module_from_spec(spec)
        with contextlib.redirect_stdout(buf):
            spec.loader.exec_module(module)
            if not hasattr(module, "main"):
                raise AttributeError(f"{path.name} has no main()")
            result = module.main()
        text = result if isinstance(result, str) and result.strip() else buf.getvalue()
        ok = True
    except (Exception, SystemExit):  # noqa: BLE001 - one failing benchmark must not hide the others
        text = buf.getvalue() + "\n```\n" + traceback.format_exc() + "```\n"
        ok = False
    finally:
        sys.argv = saved_argv
    return text.strip() + "\n", time.perf_counter() - t0, ok


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Run scripts/bench_*.py and write BENCHMARKS.md")
    ap.add_argument("-o", "--output", default=str(ROOT / "BENCHMARKS.md"))
    ap.add_argument("-k", "--only", default="", help="run only the scripts whose name contains this")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    scripts = sorted(p for p in (ROOT / "scripts").glob("bench_*.py") if args.only in p.name)
    parts = ["# Benchmarks", "", "Written by `make bench` (`scripts/run_benchmarks.py`). Times are medians of several",
             "runs; ratios compare against the reference each script times in the same run.", "", "## Machine", "",
             machine_info(), ""]
    summary = ["## Scripts", "", "| script | seconds | status |", "| --- | ---: | --- |"]
    failed = 0
    for path in scripts:
        print(f"running {path.name} ...", file=sys.stderr, flush=True)
        text, secs, ok = run_script(path)
        failed += not ok
        parts += [f"## {path.stem}", "", text]
        summary.append(f"| {path.name} | {secs:.1f} | {'ok' if ok else 'FAILED'} |")
    parts += summary + [""]
    report = "\n".join(parts)
    tmp = Path(args.output).with_suffix(".md.tmp")
    tmp.write_text(report, encoding="utf-8")
    os.replace(tmp, args.output)
    print(f"wrote {args.output} ({len(scripts)} scripts, {failed} failed)", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
