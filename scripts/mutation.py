"""Mutation testing of posekit's core modules with mutmut 3 (``make mutation``); writes MUTATION.md.

    python scripts/mutation.py                       # every core module (hours on 2 cores)
    python scripts/mutation.py sync evaluate         # some of them
    python scripts/mutation.py sync --max-children 2 --report MUTATION.md

For each module it copies the package and the tests into ``build/mutation/<module>/``, writes a ``setup.cfg``
``[mutmut]`` section there (the module to mutate, the test files that cover it) and runs ``mutmut run`` in that
copy, so the checkout is never touched. mutmut rewrites every undecorated function into a trampoline and one
copy per mutant; for each mutant it runs only the tests that called the function (its stats run). Decorated
functions are not mutated: that leaves out the numba kernels (``@_jit`` in ``_kernels.py``,
``_interp_kernels.py``, ``_average_kernels.py``, ``smooth/_kernels.py``), whose pure-Python callers are mutated.

The report gives, per module, the mutants killed (a test failed), survived, timed out and not run, the score
``killed / (killed + survived)`` (timeouts count as killed, as mutmut counts them), and every survivor's diff with
the explanation from ``scripts/mutation_notes.json`` (``{"mutant name": "why it is equivalent / what is untested"}``;
a survivor without a note is listed as "not explained").
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
NOTES = Path(__file__).resolve().parent / "mutation_notes.json"

# module -> (files to mutate, test files that cover them). The test files are those that exercise the module
# directly; mutmut then picks, per mutant, the tests among them that reach the mutated function.
CORE: dict[str, tuple[list[str], list[str]]] = {
    "quat": (["posekit/quat.py"], ["tests/test_quat.py", "tests/test_quat_contract.py", "tests/test_crosscheck_quat.py",
                                   "tests/test_quaternion.py", "tests/test_multiply_kernel.py",
                                   "tests/test_adversarial.py", "tests/test_fuzz.py"]),
    "interp": (["posekit/interp.py"], ["tests/test_interp.py", "tests/test_interp_contract.py",
                                       "tests/test_trajectory_interp.py", "tests/test_adversarial.py",
                                       "tests/test_fuzz.py"]),
    "average": (["posekit/average.py"], ["tests/test_average.py", "tests/test_average_contract.py",
                                         "tests/test_rotation_graph.py",
                                         "tests/test_adversarial.py", "tests/test_fuzz.py"]),
    "evaluate": (["posekit/evaluate.py"], ["tests/test_evaluate.py", "tests/test_adversarial.py"]),
    "io": (["posekit/io/*.py"], ["tests/test_io.py", "tests/test_io_contract.py", "tests/test_io_colmap.py",
                                  "tests/test_io_registry.py", "tests/test_io_ros.py", "tests/test_realdata.py",
                                  "tests/test_cli_ros.py", "tests/test_adversarial.py",
                                  "tests/test_io_mutation.py"]),
    "smooth": (["posekit/smooth/*.py"], ["tests/test_smooth.py", "tests/test_smooth_adversarial.py",
                                         "tests/test_fuzz_smooth.py"]),
    "trajectory": (["posekit/trajectory.py"], ["tests/test_trajectory.py", "tests/test_trajectory_interp.py",
                                                "tests/test_evaluate.py", "tests/test_io.py",
                                                "tests/test_adversarial.py"]),
    "pose": (["posekit/pose.py"], ["tests/test_pose.py", "tests/test_crosscheck_quat.py", "tests/test_io_colmap.py",
                                   "tests/test_trajectory_interp.py", "tests/test_adversarial.py"]),
    "sync": (["posekit/sync.py"], ["tests/test_sync.py", "tests/test_evaluate.py", "tests/test_trajectory_interp.py",
                                   "tests/test_io.py", "tests/test_average.py", "tests/test_adversarial.py"]),
}

KILLED, SURVIVED, TIMEOUT, NO_TESTS = "killed", "survived", "timeout", "no tests"


def _status(code: int | None) -> str:
    """mutmut's own classification of a mutant's exit code (``mutmut.stats.status_by_exit_code``), with
    "caught by type check" as killed."""
    from mutmut.stats import status_by_exit_code

    s = status_by_exit_code[code]
    return KILLED if s == "caught by type check" else s


# the diffs of many mutants in one process (``mutmut show NAME`` starts one per mutant)
DIFFS = """
import json, sys
from mutmut.mutation.diff_apply import get_diff_for_mutant
out = {}
for name in json.load(sys.stdin):
    try:
        out[name] = get_diff_for_mutant(name).strip()
    except Exception as exc:
        out[name] = f"(no diff: {exc})"
print(json.dumps(out))
"""


def _setup_cfg(files: list[str], tests: list[str]) -> str:
    lines = ["[mutmut]", "source_paths = posekit/", "only_mutate ="]
    lines += [f"    {f}" for f in files]
    lines += ["also_copy =", "    synthetic_data/", "    scripts/"]
    lines += ["pytest_add_cli_args_test_selection ="] + [f"    {t}" for t in tests]
    lines += ["pytest_add_cli_args =", "    -p", "    no:cacheprovider", "    -q"]
    return "\n".join(lines) + "\n"


def prepare(module: str, work: Path) -> None:
    """A fresh copy of the package, tests and data in ``work`` with the module's mutmut configuration."""
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".hypothesis")
    for name in ("posekit", "tests", "synthetic_data", "scripts"):
        shutil.copytree(ROOT / name, work / name, ignore=ignore, symlinks=True)
    shutil.copy2(ROOT / "pyproject.toml", work / "pyproject.toml")
    files, tests = CORE[module]
    (work / "setup.cfg").write_text(_setup_cfg(files, tests), encoding="utf-8")


def run_module(module: str, max_children: int, python: str, rerun: bool = True) -> dict:
    """Run mutmut on one module (``rerun=False``: only collect the results of the last run) and collect them."""
    work = ROOT / "build" / "mutation" / module
    if not rerun and not (work / "mutants").is_dir():
        raise SystemExit(f"mutation: no earlier run of {module} in {work}")
    if rerun:
        prepare(module, work)
    # CI=1: hypothesis runs derandomised (tests/conftest.py), so a mutant is killed or not the same way every run;
    # NUMBA_BOUNDSCHECK=1: a mutant that makes a compiled kernel index past an array (a slice cut short, say) raises
    # IndexError instead of reading whatever lies next to it in memory
    env = dict(os.environ, PYTHONPATH=str(work), CI="1", NUMBA_BOUNDSCHECK="1", NUMBA_NUM_THREADS="1",
               OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1", MPLBACKEND="Agg")
    log = work / "mutmut-run.log"
    returncode = 0
    if rerun:
        t0 = time.perf_counter()
        with open(log, "w", encoding="utf-8") as fh:
            returncode = subprocess.run([python, "-m", "mutmut", "run", "--max-children", str(max_children)],
                                        cwd=work, env=env, stdout=fh, stderr=subprocess.STDOUT, text=True).returncode
        (work / "wall_s.txt").write_text(f"{time.perf_counter() - t0:.1f}\n", encoding="utf-8")
    wall = float((work / "wall_s.txt").read_text(encoding="utf-8"))
    codes: dict[str, int | None] = {}
    for meta in sorted((work / "mutants").rglob("*.meta")):
        codes.update(json.loads(meta.read_text(encoding="utf-8")).get("exit_code_by_key", {}))
    if returncode != 0 and not codes:
        raise SystemExit(f"mutmut failed for {module} (exit {returncode}):\n"
                         + log.read_text(encoding="utf-8")[-3000:])
    names = [name for name, code in codes.items() if _status(code) in (SURVIVED, NO_TESTS)]
    shown = subprocess.run([python, "-c", DIFFS], cwd=work, env=env, input=json.dumps(names), capture_output=True,
                           text=True)
    diffs = json.loads(shown.stdout) if shown.returncode == 0 else {}
    survivors = {n: (_status(codes[n]), diffs.get(n, "(no diff)")) for n in names}
    statuses = [_status(c) for c in codes.values()]
    counts = {k: statuses.count(k) for k in (KILLED, TIMEOUT, SURVIVED, NO_TESTS)}
    counts["other"] = len(statuses) - sum(counts.values())
    return {"module": module, "counts": counts, "survivors": survivors, "wall_s": wall}


def score(counts: dict[str, int]) -> float:
    """(killed + timeout) / (killed + timeout + survived + no tests): a mutant no selected test reaches counts as
    a survivor."""
    done = counts[KILLED] + counts[TIMEOUT] + counts[SURVIVED] + counts[NO_TESTS]
    return (counts[KILLED] + counts[TIMEOUT]) / done if done else float("nan")


def report(results: list[dict], notes: dict[str, str], argv: list[str]) -> str:
    cpu = platform.processor() or platform.machine()
    lines = [
        "# Mutation testing",
        "",
        f"mutmut 3 over posekit's core modules (`python scripts/mutation.py {' '.join(argv)}`, "
        f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}).",
        "Score = (killed + timed out) / (killed + timed out + survived + no tests); \"no tests\": no selected test",
        "reaches the mutated function (listed with the survivors); \"other\": not checked, skipped, suspicious or",
        "segfault, left out of the score. The numba kernels (decorated `@_jit`) are not mutated by mutmut; their",
        "pure-Python callers are. Mutants run with hypothesis derandomised (`CI=1`), the kernels bounds-checked",
        "(`NUMBA_BOUNDSCHECK=1`: a mutant that makes a kernel read past an array fails instead of reading the",
        "memory next to it) and numpy's RuntimeWarnings as errors (pyproject's pytest settings).",
        "",
        "A note in `scripts/mutation_notes.json` explains each survivor: an equivalent mutant (no input can tell it",
        "from the code), an unreachable branch, or what is not tested; \"explained\" counts the survivors with a note.",
        "",
        "| module | mutants | killed | timeout | survived | no tests | other | score | explained | wall |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    total = {KILLED: 0, TIMEOUT: 0, SURVIVED: 0, NO_TESTS: 0, "other": 0}
    explained_all = 0
    for r in results:
        c = r["counts"]
        for k in total:
            total[k] += c[k]
        explained = sum(name in notes for name in r["survivors"])
        explained_all += explained
        lines.append(f"| {r['module']} | {sum(c.values())} | {c[KILLED]} | {c[TIMEOUT]} | {c[SURVIVED]} | "
                     f"{c[NO_TESTS]} | {c['other']} | {100 * score(c):.1f} % | {explained} of {len(r['survivors'])} | "
                     f"{r['wall_s'] / 60:.0f} min |")
    if len(results) > 1:
        n_surv = sum(len(r["survivors"]) for r in results)
        lines.append(f"| all | {sum(total.values())} | {total[KILLED]} | {total[TIMEOUT]} | {total[SURVIVED]} | "
                     f"{total[NO_TESTS]} | {total['other']} | {100 * score(total):.1f} % | {explained_all} of {n_surv} "
                     "| |")
    missing = [m for m in CORE if m not in {r["module"] for r in results}]
    if missing:
        cmd = f"python scripts/mutation.py {' '.join(missing)}"
        lines += ["", f"Not in this report: {', '.join(missing)} (`{cmd}` adds them; `--no-run` rewrites the report "
                  "from the runs kept in `build/mutation/`)."]
    for r in results:
        if not r["survivors"]:
            continue
        lines += ["", f"## Survivors in {r['module']}", ""]
        for name, (status, diff) in sorted(r["survivors"].items()):
            lines += [f"### `{name}` ({status})", "", notes.get(name, "**Not explained.**"), "", "```diff", diff,
                      "```", ""]
    return "\n".join(lines).rstrip() + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("modules", nargs="*", help=f"core modules, of {', '.join(CORE)} (default: all)")
    ap.add_argument("--max-children", type=int, default=max(1, (os.cpu_count() or 2) - 1))
    ap.add_argument("--report", default=str(ROOT / "MUTATION.md"))
    ap.add_argument("--no-run", action="store_true", help="report the last run (after adding notes)")
    args = ap.parse_args(argv)
    modules = args.modules or list(CORE)
    unknown = [m for m in modules if m not in CORE]
    if unknown:
        ap.error(f"unknown module(s) {', '.join(unknown)}; expected some of {', '.join(CORE)}")
    notes = json.loads(NOTES.read_text(encoding="utf-8")) if NOTES.exists() else {}
    results = []
    for m in modules:
        print(f"mutation: {m} ...", file=sys.stderr, flush=True)
        results.append(run_module(m, args.max_children, sys.executable, rerun=not args.no_run))
        c = results[-1]["counts"]
        print(f"mutation: {m}: {c} score {100 * score(c):.1f} %", file=sys.stderr, flush=True)
    shown = [*args.modules] if args.modules else []
    Path(args.report).write_text(report(results, notes, shown), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
