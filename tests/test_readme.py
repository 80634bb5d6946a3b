"""The README's examples run as written: every Python block, and every line of the command-line tour.

A Python block's ``print(...)  # -> VALUE`` states what that print shows: the test captures each print's output
and compares it with VALUE. Numbers are compared with a tolerance (relative 1e-6, absolute 1e-9), a number
written ``~X`` within one unit of its last written digit (``~0.6`` is 0.5 to 0.7), a number written ``<X``
(no space) below X (for values at the rounding level, such as a round trip's error); everything between the
numbers must match as text, ignoring spaces and commas (so ``# -> [0, 1, 0]`` matches numpy's ``[0. 1. 0.]``).
A note may follow the value after a second ``#`` (``# -> ~0.6  # degrees``); it is not compared.
A ``# ->`` comment anywhere but at the end of a print statement is an error: every such value is checked, and
every print of every README block states its value (:func:`test_every_readme_print_states_its_value`).
"""

from __future__ import annotations

import ast
import builtins
import io
import json
import math
import re
import shlex
import subprocess
import sys
import tokenize
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text(encoding="utf-8")
PY_BLOCKS = re.findall(r"```python\n(.*?)```", README, re.S)
TOUR = re.search(r"## Command line tour.*?```bash\n(.*?)```", README, re.S)


def test_readme_documents_the_two_commands():
    assert "make demo" in README and "make test" in README
    assert PY_BLOCKS, "the README has no Python example"
    assert TOUR, "the README has no command-line tour"


@pytest.fixture
def in_tmp(tmp_path, monkeypatch):
    (tmp_path / "synthetic_data").symlink_to(ROOT / "synthetic_data")
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "data").symlink_to(ROOT / "tests" / "data")  # the real files the README reads
    monkeypatch.chdir(tmp_path)
    return tmp_path


ARROW = "# ->"
NUMBER = re.compile(r"([~<]?)([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?\b(?:nan|inf)\b)")


def printed_checks(source: str) -> list[tuple[int, int, str]]:
    """``(first line, last line, VALUE)`` of every ``print(...)  # -> VALUE`` statement of ``source``."""
    comments = {
        tok.start[0]: tok.string
        for tok in tokenize.generate_tokens(io.StringIO(source).readline)
        if tok.type == tokenize.COMMENT
    }
    checks = []
    for node in ast.walk(ast.parse(source)):
        call = node.value if isinstance(node, ast.Expr) else None
        if isinstance(call, ast.Call) and isinstance(call.func, ast.Name) and call.func.id == "print":
            end = node.end_lineno or node.lineno
            comment = comments.get(end, "")
            if comment.startswith(ARROW):
                checks.append((node.lineno, end, comment[len(ARROW):].split("#", 1)[0].strip()))
    stray = sorted({line for line, c in comments.items() if c.startswith(ARROW)} - {c[1] for c in checks})
    if stray:
        raise AssertionError(f"'{ARROW}' comment on line(s) {stray} does not end a print statement")
    return sorted(checks)


def _split(text: str) -> tuple[str, list[tuple[str, str]]]:
    """(the text between the numbers, without spaces and commas; [(approx mark, number), ...])."""
    numbers: list[tuple[str, str]] = []

    def take(m: re.Match[str]) -> str:
        numbers.append((m.group(1), m.group(2)))
        return "#"

    skeleton = NUMBER.sub(take, text)
    return re.sub(r"[\s,]", "", skeleton), numbers


def _unit_of_last_digit(token: str) -> float:
    m = re.fullmatch(r"[-+]?\d*(?:\.(\d*))?(?:[eE]([-+]?\d+))?", token)
    if m is None:  # nan, inf
        return 0.0
    return 10.0 ** (int(m.group(2) or 0) - len(m.group(1) or ""))


def matches(printed: str, expected: str) -> bool:
    """Whether ``printed`` shows ``expected`` (the rules in the module docstring)."""
    skel_p, nums_p = _split(printed)
    skel_e, nums_e = _split(expected)
    if skel_p != skel_e or len(nums_p) != len(nums_e):
        return False
    for (_, got), (approx, want) in zip(nums_p, nums_e, strict=True):
        g, w = float(got), float(want)
        if math.isnan(w) or math.isnan(g):
            if not (math.isnan(w) and math.isnan(g)):
                return False
            continue
        if approx == "<":
            if not g < w:
                return False
            continue
        tol = _unit_of_last_digit(want) if approx else 1e-9 + 1e-6 * abs(w)
        if not (g == w or abs(g - w) <= tol):
            return False
    return True


def run_checked(source: str, name: str) -> list[str]:
    """Execute a README block, capturing each print, and return the failed ``# -> VALUE`` checks (empty: all hold)."""
    checks = printed_checks(source)
    outputs: list[tuple[int, str]] = []

    def recording_print(*args: Any, sep: str | None = " ", end: str | None = "\n", file: Any = None,
                        flush: bool = False) -> None:
        if file is None or file is sys.stdout:
            frame = sys._getframe(1)
            if frame.f_code.co_filename == name:
                outputs.append((frame.f_lineno, (" " if sep is None else sep).join(str(a) for a in args)))
        builtins.print(*args, sep=sep, end=end, file=file, flush=flush)

    exec(compile(source, name, "exec"), {"__name__": "__readme__", "print": recording_print})
    failures = []
    for first, last, value in checks:
        shown = [text for line, text in outputs if first <= line <= last]
        if not shown:
            failures.append(f"{name}, line {first}: the print never ran (expected {value!r})")
        failures += [f"{name}, line {first}: printed {text!r}, expected {value!r}" for text in shown
                     if not matches(text, value)]
    return failures


@pytest.mark.parametrize("index", range(len(PY_BLOCKS)))
def test_readme_python_block_runs(index, in_tmp):
    failures = run_checked(PY_BLOCKS[index], f"README.md block {index}")
    assert not failures, "\n".join(failures)


def test_every_readme_print_states_its_value():
    """Every print in every README Python block carries a ``# -> VALUE`` (so every printed value is checked)."""
    assert sum(len(printed_checks(b)) for b in PY_BLOCKS) >= 13
    for block in PY_BLOCKS:
        n_prints = len(re.findall(r"^\s*print\(", block, re.M))
        assert len(printed_checks(block)) == n_prints, block


@pytest.mark.parametrize(
    ("printed", "expected", "ok"),
    [
        ("7.0", "7.0", True),
        ("7.000001", "7.0", True),
        ("7.0001", "7.0", False),
        ("[2.22044605e-16 1.00000000e+00 0.00000000e+00]", "[0, 1, 0]", True),
        ("[1.e-06 1.e+00 0.e+00]", "[0, 1, 0]", False),
        ("0.14285714 + 0.57142857i - 0.57142857k", "0.14285714 + 0.57142857i - 0.57142857k", True),
        ("0.14285714 + 0.57142857i + 0.57142857k", "0.14285714 + 0.57142857i - 0.57142857k", False),
        ("-k -i -j", "-k -i -j", True),
        ("-k -i -j", "k i j", False),
        ("1 - 2i", "1 + 2i", False),
        ("True False", "True False", True),
        ("True True", "True False", False),
        ("127.27922061357853 2.414025301273362e-07", "127.27922 ~0.000", True),
        ("127.27922061357853 2.414025301273362e-03", "127.27922 ~0.000", False),
        ("0.58", "~0.6", True),
        ("0.75", "~0.6", False),
        ("[1. 2.]", "[1, 2, 3]", False),
        ("6.006052602031798e-16", "<1e-15", True),
        ("2.1e-15", "<1e-15", False),
        ("True 1.27e-16", "True <1e-15", True),
        ("nan", "nan", True),
        ("nan", "0", False),
    ],
)
def test_printed_value_matching(printed, expected, ok):
    assert matches(printed, expected) is ok


def test_checker_reports_wrong_values_and_stray_arrows():
    good = "x = 3\nprint(x + 4)  # -> 7  # a note: 8\nprint(\n    x,\n    x)  # -> 3 3\n"
    assert run_checked(good, "good block") == []
    bad = "print(2 + 2)  # -> 5\nfor n in range(2):\n    print(n)  # -> 0\n"
    failures = run_checked(bad, "bad block")
    assert failures == ["bad block, line 1: printed '4', expected '5'", "bad block, line 3: printed '1', expected '0'"]
    dead = run_checked("if False:\n    print(1)  # -> 1\n", "dead")
    assert dead == ["dead, line 2: the print never ran (expected '1')"]
    with pytest.raises(AssertionError, match="line"):
        run_checked("x = 1  # -> 1\n", "stray")


def test_readme_cli_tour_runs(in_tmp):
    lines = [ln for ln in TOUR.group(1).splitlines() if ln.strip()]
    assert len(lines) >= 8
    for line in lines:
        argv = shlex.split(line, comments=True)
        assert argv[0] == "posekit", line
        done = subprocess.run([sys.executable, "-m", "posekit", *argv[1:]], capture_output=True, text=True,
                              cwd=in_tmp, timeout=300)
        assert done.returncode == 0, f"{line}\n{done.stderr[-2000:]}"
    assert (in_tmp / "paths.png").stat().st_size > 10_000
    assert (in_tmp / "demo_out" / "smoothed.json").exists()
    images = json.loads((in_tmp / "madrid.json").read_text())["images"]
    assert len(images) == 394 and all(im["solved"] for im in images)


def test_readme_real_data_commands_run(tmp_path):
    section = re.search(r"## Real data\n(.*?)\n## ", README, re.S)
    assert section, "the README has no Real data section"
    blocks = re.findall(r"```bash\n(.*?)```", section.group(1), re.S)
    lines = [ln for b in blocks for ln in b.splitlines() if ln.strip()]
    assert any("tf_example.bag" in ln for ln in lines) and any("freiburg1_xyz" in ln for ln in lines)
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "data").symlink_to(ROOT / "tests" / "data")
    for line in lines:
        argv = shlex.split(line, comments=True)
        assert argv[0] == "posekit", line
        done = subprocess.run([sys.executable, "-m", "posekit", *argv[1:]], capture_output=True, text=True,
                              cwd=tmp_path, timeout=300)
        assert done.returncode == 0, f"{line}\n{done.stderr[-2000:]}"
    assert (tmp_path / "odom_smooth.mcap").stat().st_size > 1000


def _within_rounding(value: float, written: str) -> bool:
    """``value`` rounds to ``written`` (half a unit of its last digit, and a hair for the float)."""
    decimals = len(written.split(".")[1]) if "." in written else 0
    return abs(value - float(written)) <= 0.5 * 10.0**-decimals + 1e-12


def test_readme_real_data_smoothing_figures_are_todays(tmp_path):
    """The fr1_xyz smoothing figures of the Real data prose come from today's code: the README's own smooth and
    eval commands are run and their JSON compared with the four millimetre figures within rounding."""
    section = re.search(r"## Real data\n(.*?)\n## ", README, re.S)
    assert section, "the README has no Real data section"
    prose = " ".join(section.group(1).split())
    m = re.search(r"cuts the frame-to-frame RPE from ([\d.]+) mm to ([\d.]+) mm while APE goes from ([\d.]+) mm to "
                  r"([\d.]+) mm", prose)
    assert m, "the Real data section no longer states the smoothing figures"
    rpe_raw, rpe_smooth, ape_raw, ape_smooth = m.groups()
    lines = [ln for b in re.findall(r"```bash\n(.*?)```", section.group(1), re.S) for ln in b.splitlines()]
    smooth = next(ln for ln in lines if ln.startswith("posekit smooth tests/data/freiburg1_xyz-rgbdslam.txt"))
    ev = next(ln for ln in lines if ln.startswith("posekit eval slam_smooth.tum") and "--json" in ln)
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "data").symlink_to(ROOT / "tests" / "data")

    def run(line: str) -> str:
        argv = shlex.split(line, comments=True)
        done = subprocess.run([sys.executable, "-m", "posekit", *argv[1:]], capture_output=True, text=True,
                              cwd=tmp_path, timeout=300)
        assert done.returncode == 0, f"{line}\n{done.stderr[-2000:]}"
        return done.stdout

    import json

    run(smooth)
    after = json.loads(run(ev))
    before = json.loads(run(ev.replace("slam_smooth.tum", "tests/data/freiburg1_xyz-rgbdslam.txt")))
    got = {"RPE raw": (before["rpe"]["trans_m"]["rmse"] * 1e3, rpe_raw),
           "RPE smoothed": (after["rpe"]["trans_m"]["rmse"] * 1e3, rpe_smooth),
           "APE raw": (before["ape"]["trans_m"]["rmse"] * 1e3, ape_raw),
           "APE smoothed": (after["ape"]["trans_m"]["rmse"] * 1e3, ape_smooth)}
    wrong = {k: v for k, v in got.items() if not _within_rounding(*v)}
    assert not wrong, f"README figures (measured mm, written) that today's code does not give: {wrong}"
