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
import hashlib
import json
import math
import os
import platform
import random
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
                                  "tests/test_io_mutation.py", "tests/test_io_mutation_text.py",
                                  "tests/test_io_mutation_ros.py"]),
    "smooth": (["posekit/smooth/*.py"], ["tests/test_smooth.py", "tests/test_smooth_adversarial.py",
                                         "tests/test_fuzz_smooth.py", "tests/test_smooth_long.py",
                                         "tests/test_smooth_mutation.py", "tests/test_smooth_mutation_a.py",
                                         "tests/test_smooth_mutation_b.py", "tests/test_smooth_mutation_c.py",
                                         "tests/test_smooth_mutation_d.py", "tests/test_smooth_mutation_e1.py",
                                         "tests/test_smooth_mutation_e2.py", "tests/test_smooth_mutation_e3.py",
                                         "tests/test_smooth_ends.py", "tests/test_smooth_stable.py"]),
    "trajectory": (["posekit/trajectory.py"], ["tests/test_trajectory.py", "tests/test_trajectory_interp.py",
                                                "tests/test_evaluate.py", "tests/test_io.py",
                                                "tests/test_adversarial.py"]),
    "pose": (["posekit/pose.py"], ["tests/test_pose.py", "tests/test_crosscheck_quat.py", "tests/test_io_colmap.py",
                                   "tests/test_trajectory_interp.py", "tests/test_adversarial.py"]),
    "sync": (["posekit/sync.py"], ["tests/test_sync.py", "tests/test_evaluate.py", "tests/test_trajectory_interp.py",
                                   "tests/test_io.py", "tests/test_average.py", "tests/test_adversarial.py"]),
}

# module -> extra pytest arguments for every run: tests too slow to run once per mutant (the 700,000-frame case
# takes 10-50 s; the shorter tests of the same file reach the same functions)
PYTEST_EXTRA: dict[str, list[str]] = {
    "smooth": ["--deselect", "tests/test_smooth_long.py::test_the_700k_frame_collapse_is_gone"],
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


def _setup_cfg(files: list[str], tests: list[str], extra: list[str]) -> str:
    lines = ["[mutmut]", "source_paths = posekit/", "only_mutate ="]
    lines += [f"    {f}" for f in files]
    lines += ["also_copy =", "    synthetic_data/", "    scripts/"]
    lines += ["pytest_add_cli_args_test_selection ="] + [f"    {t}" for t in tests]
    lines += ["pytest_add_cli_args =", "    -p", "    no:cacheprovider", "    -q"] + [f"    {a}" for a in extra]
    return "\n".join(lines) + "\n"


def prepare(module: str, work: Path, update: bool = False) -> None:
    """A fresh copy of the package, tests and data in ``work`` with the module's mutmut configuration.

    ``update``: keep the earlier run's ``mutants/`` and refresh only the copied files, so that mutmut reruns just
    the mutants of functions whose source changed and the verdicts that changed tests may change (mutmut 3's
    incremental run). A changed pytest configuration, or a test selection that lost or reordered files, makes mutmut
    rerun everything; one that only gained files keeps the verdicts (:func:`_keep_verdicts_for_added_test_files`)."""
    if work.exists() and not update:
        shutil.rmtree(work)
    work.mkdir(parents=True, exist_ok=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".hypothesis")
    for name in ("posekit", "tests", "synthetic_data", "scripts"):
        if update and (work / name).exists():
            shutil.rmtree(work / name)
        shutil.copytree(ROOT / name, work / name, ignore=ignore, symlinks=True)
    shutil.copy2(ROOT / "pyproject.toml", work / "pyproject.toml")
    files, tests = CORE[module]
    if update:
        # mutmut copies the package into mutants/ once and leaves existing files there; the modules it does not
        # mutate are refreshed here, so that the mutants run against today's rest of posekit
        mutated = {p for f in files for p in work.glob(f)}
        for src in (work / "posekit").rglob("*.py"):
            dst = work / "mutants" / src.relative_to(work)
            if src not in mutated and dst.exists():
                shutil.copy2(src, dst)
    (work / "setup.cfg").write_text(_setup_cfg(files, tests, PYTEST_EXTRA.get(module, [])), encoding="utf-8")
    if update:
        _keep_verdicts_for_added_test_files(work / "mutants" / "mutmut-stats.json", tests)


def _selection_hash(tests: list[str]) -> str:
    """mutmut's fingerprint of a test selection (``Config.config_fingerprint()["test_selection"]``)."""
    return hashlib.sha256(repr(tuple(tests)).encode()).hexdigest()[:12]


def _keep_verdicts_for_added_test_files(stats_path: Path, tests: list[str]) -> None:
    """When the selection only gained test files, tell mutmut the selection is unchanged.

    mutmut resets every verdict when the test selection changes. A file added to it can only kill more mutants,
    and mutmut already handles that case: the file's tests are new tests, their coverage is collected and the
    survivors of the functions they reach are rerun. So if the earlier selection is the new one less some added
    files, its fingerprint is replaced by the new one's."""
    if not stats_path.exists():
        return
    stats = json.loads(stats_path.read_text(encoding="utf-8"))
    fingerprint = stats.get("config_fingerprint", {})
    earlier = [t for t in tests if t in stats.get("test_file_hashes", {})]
    if fingerprint.get("test_selection") == _selection_hash(tests) or earlier == tests:
        return
    if fingerprint.get("test_selection") != _selection_hash(earlier):
        return  # not only added files: let mutmut rerun everything
    print(f"mutation: test files added since the last run ({', '.join(sorted(set(tests) - set(earlier)))}); "
          "keeping the earlier verdicts, rerunning the survivors they reach", file=sys.stderr, flush=True)
    fingerprint["test_selection"] = _selection_hash(tests)
    stats_path.write_text(json.dumps(stats), encoding="utf-8")


def _codes(work: Path) -> dict[str, int | None]:
    """Every mutant of the run in ``work`` and its exit code (``None``: not run yet)."""
    codes: dict[str, int | None] = {}
    for meta in sorted((work / "mutants").rglob("*.meta")):
        codes.update(json.loads(meta.read_text(encoding="utf-8")).get("exit_code_by_key", {}))
    return codes


def _generate(work: Path, python: str, env: dict, log: Path) -> None:
    """Have mutmut make (or, over an earlier run, remake) the mutants and its coverage stats without running any: a
    run filtered for a name that matches no mutant does that and then stops (it reports that nothing matched). The
    mutants of functions whose source changed lose their verdicts then."""
    with open(log, "a", encoding="utf-8") as fh:
        subprocess.run([python, "-m", "mutmut", "run", "posekit.no_such_function__mutmut_0"], cwd=work, env=env,
                       stdout=fh, stderr=subprocess.STDOUT, text=True)
    if not _codes(work):
        raise SystemExit(f"mutmut made no mutants in {work}:\n" + log.read_text(encoding="utf-8")[-3000:])


def _draw_sample(work: Path, size: int, seed: int) -> dict:
    """A seeded random sample of ``size`` of the module's mutants, written to ``sample.json`` and returned
    (``{"seed", "of", "names", "earlier"}``). The sample drawn before with the same size and seed is kept (less the
    mutants that are gone), so a rerun over changed source reruns only what changed in it. A new size or seed draws
    from the mutants that no earlier sample holds, and the earlier samples' mutants move to ``"earlier"``: tests may
    have been written against their survivors, so their verdicts are counted as they stand (a stratum known in
    full) and the new sample estimates the rest. Mutants of functions added since are not in it."""
    codes = _codes(work)
    path = work / "sample.json"
    earlier: list[str] = []
    if path.exists():
        old = json.loads(path.read_text(encoding="utf-8"))
        old.setdefault("earlier", [])
        if old["seed"] == seed and len(old["names"]) == size:
            old["names"] = [name for name in old["names"] if name in codes]
            old["earlier"] = [name for name in old["earlier"] if name in codes]
            path.write_text(json.dumps(old), encoding="utf-8")
            return dict(old)
        earlier = sorted(name for name in {*old["earlier"], *old["names"]} if name in codes)
    rest = sorted(set(codes) - set(earlier))
    chosen = sorted(random.Random(seed).sample(rest, min(size, len(rest))))
    drawn = {"seed": seed, "of": len(codes), "names": chosen, "earlier": earlier}
    path.write_text(json.dumps(drawn), encoding="utf-8")
    return drawn


def run_module(module: str, max_children: int, python: str, rerun: bool = True, update: bool = False,
               sample: int = 0, seed: int = 0) -> dict:
    """Run mutmut on one module (``rerun=False``: only collect the results of the last run; ``update``: rerun
    incrementally over the last run, see ``prepare``; ``sample``: run only a seeded random sample of that many
    mutants, keeping the verdicts the last run already has for them) and collect them."""
    work = ROOT / "build" / "mutation" / module
    if (update or not rerun) and not (work / "mutants").is_dir():
        raise SystemExit(f"mutation: no earlier run of {module} in {work}")
    if rerun:
        prepare(module, work, update=update or (sample > 0 and (work / "mutants").is_dir()))
    # CI=1: hypothesis runs derandomised (tests/conftest.py), so a mutant is killed or not the same way every run;
    # NUMBA_BOUNDSCHECK=1: a mutant that makes a compiled kernel index past an array (a slice cut short, say) raises
    # IndexError instead of reading whatever lies next to it in memory
    env = dict(os.environ, PYTHONPATH=str(work), CI="1", NUMBA_BOUNDSCHECK="1", NUMBA_NUM_THREADS="1",
               OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1", MPLBACKEND="Agg")
    log = work / "mutmut-run.log"
    returncode = 0
    if rerun:
        wall_file = work / "wall_s.txt"
        wall_before = float(wall_file.read_text(encoding="utf-8")) if (update or sample) and wall_file.exists() else 0.0
        t0 = time.perf_counter()
        if not sample:
            (work / "sample.json").unlink(missing_ok=True)
        names: list[str] = []
        if sample:
            log.write_text("", encoding="utf-8")
            _generate(work, python, env, log)
            codes_now = _codes(work)
            drawn = _draw_sample(work, sample, seed)
            names = [name for name in (*drawn["earlier"], *drawn["names"]) if codes_now.get(name) is None]
        if names or not sample:
            with open(log, "a" if sample else "w", encoding="utf-8") as fh:
                returncode = subprocess.run([python, "-m", "mutmut", "run", "--max-children", str(max_children),
                                             *names], cwd=work, env=env, stdout=fh, stderr=subprocess.STDOUT,
                                            text=True).returncode
        wall_file.write_text(f"{wall_before + time.perf_counter() - t0:.1f}\n", encoding="utf-8")
    wall = float((work / "wall_s.txt").read_text(encoding="utf-8"))
    codes = _codes(work)
    drawn = None
    if (work / "sample.json").exists():
        drawn = json.loads((work / "sample.json").read_text(encoding="utf-8"))
        drawn.setdefault("earlier", [])
        codes = {name: codes.get(name) for name in (*drawn["earlier"], *drawn["names"])}
    if returncode != 0 and not codes:
        raise SystemExit(f"mutmut failed for {module} (exit {returncode}):\n"
                         + log.read_text(encoding="utf-8")[-3000:])
    names = [name for name, code in codes.items() if _status(code) in (SURVIVED, NO_TESTS)]
    shown = subprocess.run([python, "-c", DIFFS], cwd=work, env=env, input=json.dumps(names), capture_output=True,
                           text=True)
    diffs = json.loads(shown.stdout) if shown.returncode == 0 else {}
    survivors = {n: (_status(codes[n]), diffs.get(n, "(no diff)")) for n in names}
    counts = _count([codes[n] for n in codes])
    earlier_counts = None
    if drawn is not None:
        counts = _count([codes[n] for n in drawn["names"]])
        earlier_counts = _count([codes[n] for n in drawn["earlier"]]) if drawn["earlier"] else None
        if "first" not in drawn and not any(c is None for c in codes.values()):
            # the sample's first complete run: the unbiased estimate (later tests may be written against its
            # survivors)
            drawn["first"] = counts
            (work / "sample.json").write_text(json.dumps(drawn), encoding="utf-8")
    return {"module": module, "counts": counts, "survivors": survivors, "wall_s": wall,
            "sample": None if drawn is None else (len(drawn["names"]), drawn["of"], drawn["seed"]),
            "first": None if drawn is None else drawn.get("first"), "earlier": earlier_counts}


def _count(codes: list[int | None]) -> dict[str, int]:
    """The verdicts of mutmut exit codes, counted: killed, timeout, survived, no tests and other."""
    statuses = [_status(c) for c in codes]
    counts = {k: statuses.count(k) for k in (KILLED, TIMEOUT, SURVIVED, NO_TESTS)}
    counts["other"] = len(statuses) - sum(counts.values())
    return counts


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
    full = [r for r in results if not r.get("sample")]
    sampled = [r for r in results if r.get("sample")]
    for r in full + sampled:
        c = r["counts"]
        if not r.get("sample"):
            for k in total:
                total[k] += c[k]
            explained_all += sum(name in notes for name in r["survivors"])
        explained = sum(name in notes for name in r["survivors"])
        label = f"{r['module']} (sample)" if r.get("sample") else r["module"]
        lines.append(f"| {label} | {sum(c.values())} | {c[KILLED]} | {c[TIMEOUT]} | {c[SURVIVED]} | "
                     f"{c[NO_TESTS]} | {c['other']} | {100 * score(c):.1f} % | {explained} of {len(r['survivors'])} | "
                     f"{r['wall_s'] / 60:.0f} min |")
    if len(full) > 1:
        n_surv = sum(len(r["survivors"]) for r in full)
        lines.append(f"| all{' run in full' if sampled else ''} | {sum(total.values())} | {total[KILLED]} | "
                     f"{total[TIMEOUT]} | {total[SURVIVED]} | {total[NO_TESTS]} | {total['other']} | "
                     f"{100 * score(total):.1f} % | {explained_all} of {n_surv} | |")
    for r in sampled:
        size, of, seed = r["sample"]
        c = r["counts"]
        first = r.get("first")
        earlier = r.get("earlier")
        # tests written against a sample's survivors make a rerun of the same sample overstate the module's score:
        # its first complete run is the estimate
        est = first if first else c
        done = est[KILLED] + est[TIMEOUT] + est[SURVIVED] + est[NO_TESTS]
        p = score(est)
        rest = of - (sum(earlier.values()) if earlier else 0)  # the mutants the sample was drawn from
        half = 1.96 * math.sqrt(p * (1 - p) / done * (1 - done / rest)) if done else float("nan")
        line = (f"{r['module']} (sample): a seeded random sample of {size} of its {of} mutants (`--sample {size} "
                f"--seed {seed}`)")
        if earlier:
            line += (f", drawn from the {rest} that no earlier sample holds. Tests were written against the earlier "
                     f"samples' survivors, so their {sum(earlier.values())} mutants are a stratum of their own, "
                     f"counted as they stand now: {earlier[KILLED] + earlier[TIMEOUT]} killed, "
                     f"{earlier[SURVIVED] + earlier[NO_TESTS]} survived ({100 * score(earlier):.1f} %)")
        if first and first != c:
            line += (f". The table shows its latest run; its first complete run, before tests were written against "
                     f"its survivors, scored {100 * p:.1f} %")
        else:
            line += f"; it scored {100 * p:.1f} %"
        # the module's score: the earlier stratum as counted, the rest at the sample's rate
        known = (earlier[KILLED] + earlier[TIMEOUT]) if earlier else 0
        scored_of = of - (earlier["other"] if earlier else 0)
        module_killed = known + p * rest
        line += (f", so the whole module's score is estimated at {100 * module_killed / scored_of:.1f} % "
                 f"(±{100 * half * rest / scored_of:.1f} points, 95 %; a rerun of the same sample overstates it, "
                 "a new `--seed` gives a fresh estimate)")
        if full:
            # the module's share of all mutants, at the estimated rate
            killed = total[KILLED] + total[TIMEOUT] + module_killed
            line += (f"; with it counted so, all modules: "
                     f"{100 * killed / (sum(total.values()) - total['other'] + scored_of):.1f} %")
        lines += ["", line + "."]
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
    ap.add_argument("--sample", type=int, default=0,
                    help="run only a seeded random sample of this many mutants per module (0: all of them)")
    ap.add_argument("--seed", type=int, default=0, help="the sample's seed")
    ap.add_argument("--update", action="store_true",
                    help="rerun over the last run: only the mutants that changed source or tests may change")
    args = ap.parse_args(argv)
    modules = args.modules or list(CORE)
    unknown = [m for m in modules if m not in CORE]
    if unknown:
        ap.error(f"unknown module(s) {', '.join(unknown)}; expected some of {', '.join(CORE)}")
    notes = json.loads(NOTES.read_text(encoding="utf-8")) if NOTES.exists() else {}
    results = []
    for m in modules:
        print(f"mutation: {m} ...", file=sys.stderr, flush=True)
        results.append(run_module(m, args.max_children, sys.executable, rerun=not args.no_run,
                                  update=args.update, sample=args.sample, seed=args.seed))
        c = results[-1]["counts"]
        print(f"mutation: {m}: {c} score {100 * score(c):.1f} %", file=sys.stderr, flush=True)
    shown = [*args.modules] if args.modules else []
    Path(args.report).write_text(report(results, notes, shown), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
