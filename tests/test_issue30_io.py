"""Issue 30, text formats at the speed of the disk: the compiled parser and printer of posekit.io._text_kernels.

The oracles are today's Python paths, kept: the writers' ``%`` formatting (written out again here, as the
writers printed before the kernels, so the bytes must stay the same), Python's ``float`` for every number read,
and the Python reader (``KERNEL_MIN_BYTES`` set beyond the file) for every result and every error message.
"""

# ruff: noqa: UP031  (printf formatting is the oracle here: the writers' bytes are those of ``%``)

from __future__ import annotations

import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.io import _common as C
from posekit.io import _text_kernels as TK
from posekit.io import read_trajectory, write_trajectory
from posekit.io.euroc import format_euroc, parse_euroc, read_euroc
from posekit.io.kitti import format_kitti, parse_kitti, read_kitti, write_kitti
from posekit.io.tum import format_tum, parse_tum, read_tum
from posekit.pose import Pose
from posekit.trajectory import Trajectory

DATA = Path(__file__).parent / "data"
HUGE = 1 << 62


@pytest.fixture
def kernels(monkeypatch):
    """Every text, however short, through the compiled kernels."""
    monkeypatch.setattr(C, "KERNEL_MIN_BYTES", 0)
    monkeypatch.setattr(C, "KERNEL_MIN_ROWS", 0)


def _python_path(monkeypatch):
    monkeypatch.setattr(C, "KERNEL_MIN_BYTES", HUGE)
    monkeypatch.setattr(C, "KERNEL_MIN_ROWS", HUGE)


def _outcome(fn):
    """``("ok", value)`` or ``("error", type name, message)`` of ``fn()`` (warnings recorded too)."""
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        try:
            value = fn()
        except Exception as exc:  # noqa: BLE001 - the exception itself is what is compared
            return ("error", type(exc).__name__, str(exc)), [str(w.message) for w in got]
    return ("ok", value), [str(w.message) for w in got]


def _same_trajectory(a: Trajectory, b: Trajectory) -> None:
    assert np.array_equal(a.timestamps.view(np.int64), b.timestamps.view(np.int64))
    assert np.array_equal(a.quats, b.quats) and np.array_equal(a.positions, b.positions)
    assert a.has_times == b.has_times
    assert sorted(a.extras) == sorted(b.extras)
    for k in a.extras:
        assert a.extras[k].dtype == b.extras[k].dtype and np.array_equal(a.extras[k], b.extras[k]), k


def _both(monkeypatch, fn):
    """fn() through the kernels and through the Python path: the same trajectory, or the same error."""
    monkeypatch.setattr(C, "KERNEL_MIN_BYTES", 0)
    monkeypatch.setattr(C, "KERNEL_MIN_ROWS", 0)
    fast, fast_warn = _outcome(fn)
    _python_path(monkeypatch)
    slow, slow_warn = _outcome(fn)
    assert fast[0] == slow[0], (fast, slow)
    if fast[0] == "ok":
        _same_trajectory(fast[1], slow[1])
    else:
        assert fast == slow
    assert fast_warn == slow_warn
    return fast


# ============================================================================================ the printer
def _kernel_text(values: np.ndarray, fmt: str) -> str:
    return b"".join(C.format_table_chunks(values[:, None], [fmt])).decode("ascii")


_TIES = np.concatenate([np.arange(-4096, 4096) / 1024.0, np.arange(-9000, 9000) / 8192.0,
                        np.arange(1, 2000) / 2.0**13 + 1.4e9 % 1])


def _values(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    scale = 10.0 ** rng.integers(-20, 20, 3000)
    special = [0.0, -0.0, 0.5, 1.5, 2.5, 5e-10, 1e-12, 0.0009765625, 999999999999.5, 99999999999.95,
               123456789012.5, 1e-5, 1e-4, 9.9999999999995e-5, 0.99999999999995, 9.2e18, 1e12, 2.0**62, 0.1,
               1.4e9 + 0.005 * 12345, 1e-17, 5.551115123125783e-17, 1e20, 1e300, 5e-324, np.nan, np.inf, -np.inf]
    v = np.concatenate([rng.normal(size=3000) * scale, rng.uniform(-1, 1, 3000), special, _TIES,
                        1.4e9 + rng.uniform(0, 1e5, 2000), np.round(rng.normal(size=2000) * 1e4) / 1e4])
    return np.concatenate([v, -v])


@pytest.mark.parametrize("fmt", ["%.9f", "%.12f", "%.12g", "%d"])
def test_printer_gives_the_bytes_of_percent_formatting(fmt):
    v = _values(30)
    if fmt == "%d":
        v = v[np.isfinite(v)]
    expected = "".join(fmt % x + "\n" for x in v.tolist())
    assert _kernel_text(v, fmt) == expected


def test_printer_covers_the_common_values_itself_and_leaves_the_rest_to_percent():
    # the kernel's own share: the rows it leaves out are exactly the non-finite / huge / tiny ones
    v = np.array([1.25, -0.0, 1e-17, np.nan, 3e12, 1e20, 0.1])
    out = np.empty(len(v) * 2 * TK.CELL_BYTES + 1, dtype=np.uint8)
    ends = np.empty(len(v), dtype=np.int64)
    nbad = TK.format_table(v[:, None], np.array([TK.G12]), 32, np.zeros(0, np.int64), TK.LEAD_NONE, out, ends)
    left = np.flatnonzero(np.diff(ends, prepend=0) == 0).tolist()
    assert nbad == 4 and left == [2, 3, 4, 5]
    nbad = TK.format_table(v[:, None], np.array([TK.F9]), 32, np.zeros(0, np.int64), TK.LEAD_NONE, out, ends)
    assert nbad == 2 and np.flatnonzero(np.diff(ends, prepend=0) == 0).tolist() == [3, 5]


def test_printer_leading_nanoseconds_and_chunks(monkeypatch):
    monkeypatch.setattr(C, "ROWS_PER_CHUNK", 7)  # several pieces, one with a row for Python
    rng = np.random.default_rng(31)
    ns = np.concatenate([rng.integers(-(2**62), 2**62, 20), [0, -1, 1, -(10**9), 999_999_999, 2**63 - 1]])
    data = rng.normal(size=(len(ns), 2))
    data[9, 1] = np.nan
    as_int = b"".join(C.format_table_chunks(data, ["%.9f", "%.12f"], ",", ns=ns, ns_as="int")).decode()
    assert as_int == "".join(f"{n},{'%.9f' % a},{'%.12f' % b}\n" for n, (a, b) in zip(ns.tolist(), data.tolist()))
    secs = b"".join(C.format_table_chunks(data, ["%.9f", "%.12f"], " ", ns=ns, ns_as="seconds")).decode()
    sign = ["-" if n < 0 else "" for n in ns.tolist()]
    texts = [f"{s}{abs(n) // 10**9}.{abs(n) % 10**9:09d}" for s, n in zip(sign, ns.tolist())]
    assert secs == "".join(f"{t} {'%.9f' % a} {'%.12f' % b}\n" for t, (a, b) in zip(texts, data.tolist()))


# ---------------------------------------------------------------- the writers: byte-identical to their % text
def _old_ns_text(n: int) -> str:
    return f"{n // 10**9}.{n % 10**9:09d}" if n >= 0 else f"-{-n // 10**9}.{-n % 10**9:09d}"


def _old_tum(traj: Trajectory, ns: np.ndarray | None) -> str:
    """TUM as the writer printed it before issue 30 (``%`` per row)."""
    q = Q.to_xyzw(Q.canonical(traj.quats))
    lines = ["# timestamp tx ty tz qx qy qz qw\n"]
    for i in range(len(traj)):
        t = _old_ns_text(int(ns[i])) if ns is not None else "%.9f" % traj.timestamps[i]
        p, r = traj.positions[i].tolist(), q[i].tolist()
        lines.append(" ".join([t] + ["%.9f" % x for x in p] + ["%.12f" % x for x in r]) + "\n")
    return "".join(lines)


def _old_euroc(traj: Trajectory, ns: np.ndarray, counts: np.ndarray | None) -> str:
    q = Q.canonical(traj.quats)
    header = "#timestamp [ns], p_x [m], p_y [m], p_z [m], q_w [], q_x [], q_y [], q_z []"
    header += ", inputs_averaged []" if counts is not None else ""
    rows = [header + "\n"]
    for i in range(len(traj)):
        cells = [str(int(ns[i]))] + ["%.9f" % x for x in traj.positions[i].tolist()]
        cells += ["%.12f" % x for x in q[i].tolist()] + (["%d" % counts[i]] if counts is not None else [])
        rows.append(",".join(cells) + "\n")
    return "".join(rows)


def _old_kitti(traj: Trajectory) -> str:
    m = traj.world_from_cam.to_matrix3x4().reshape(len(traj), 12)
    return "".join(" ".join("%.12g" % x for x in row) + "\n" for row in m.tolist())


def _random_traj(seed: int, n: int, t0: float, ns: bool = False) -> tuple[Trajectory, np.ndarray | None]:
    rng = np.random.default_rng(seed)
    q = Q.random(n, rng)
    q[: n // 10] = Q.from_axis_angle(np.array([0.0, 0.0, 1.0]), rng.uniform(-3, 3, n // 10))  # exact zeros
    p = rng.normal(scale=10.0 ** rng.integers(-6, 4, (n, 1)), size=(n, 3))
    p[:5] = [[0.5, -0.0, 1 / 1024], [2.5e-10, 1e-17, -3 / 8192], [1e7, -1e-3, 0.0], [1e12, 3.0, -2.0], [4, 5, 6]]
    if ns:
        stamp_ns = 1_700_000_000 * 10**9 + np.cumsum(rng.integers(1, 10**8, n))
        return Trajectory(C.stamp_seconds(stamp_ns), Pose(q, p), extras={C.STAMP_NS: stamp_ns}), stamp_ns
    t = t0 + np.cumsum(rng.uniform(1e-3, 0.1, n))
    return Trajectory(t, Pose(q, p)), None


@pytest.mark.parametrize(("seed", "t0", "ns"), [(1, 0.0, False), (2, 1.4e9, False), (3, 0.0, True), (4, -50.0, False)])
def test_tum_writer_is_byte_identical_to_the_percent_text(kernels, seed, t0, ns):
    traj, stamp_ns = _random_traj(seed, 3000, t0, ns)
    assert format_tum(traj) == _old_tum(traj, stamp_ns)


@pytest.mark.parametrize(("seed", "ns"), [(5, False), (6, True)])
def test_euroc_writer_is_byte_identical_to_the_percent_text(kernels, seed, ns):
    traj, stamp_ns = _random_traj(seed, 3000, 1.4e9, ns)
    counts = np.random.default_rng(seed).integers(1, 9, len(traj))
    traj = Trajectory(traj.timestamps, traj.world_from_cam, extras={**traj.extras, "inputs_averaged": counts})
    if stamp_ns is None:
        t = traj.timestamps
        stamp_ns = np.floor(t).astype(np.int64) * 10**9 + np.round((t - np.floor(t)) * 1e9).astype(np.int64)
    assert format_euroc(traj) == _old_euroc(traj, stamp_ns, counts)


def test_kitti_writer_and_times_sidecar_are_byte_identical(kernels, tmp_path):
    traj, _ = _random_traj(7, 3000, 0.0)
    assert format_kitti(traj) == _old_kitti(traj)
    write_kitti(tmp_path / "00.txt", traj)
    assert (tmp_path / "00.times.txt").read_text() == "".join("%.9f\n" % t for t in traj.timestamps.tolist())


def test_writers_give_the_same_bytes_through_both_paths_on_the_fixtures(monkeypatch, tmp_path):
    for name in ["freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt",
                 "tf_example-odom.base_link-perturbed.tum", "freiburg1_xyz-groundtruth.euroc.csv"]:
        traj = read_trajectory(DATA / name)
        for ext in [".tum", ".csv", ".kitti"]:
            monkeypatch.setattr(C, "KERNEL_MIN_ROWS", 0)
            write_trajectory(tmp_path / f"fast{ext}", traj)
            monkeypatch.setattr(C, "KERNEL_MIN_ROWS", HUGE)
            write_trajectory(tmp_path / f"slow{ext}", traj)
            assert (tmp_path / f"fast{ext}").read_bytes() == (tmp_path / f"slow{ext}").read_bytes(), (name, ext)


def test_a_long_file_takes_the_compiled_path_with_the_default_limits(tmp_path):
    traj, _ = _random_traj(8, C.KERNEL_MIN_ROWS + 5, 1.4e9)
    path = tmp_path / "long.tum"
    write_trajectory(path, traj)
    assert path.read_text() == _old_tum(traj, None)
    assert path.stat().st_size > C.KERNEL_MIN_BYTES
    assert C.parse_table(C.read_bytes(path), 8, None, "stamp") is not None  # plain: the kernel reads it
    back = read_trajectory(path)
    assert np.array_equal(back.timestamps, np.loadtxt(path)[:, 0])


# ============================================================================================ the parser
def _tokens(seed: int) -> list[str]:
    rng = np.random.default_rng(seed)
    v = _values(seed)
    v = v[np.isfinite(v)]
    toks = [repr(x) for x in v.tolist()] + ["%.9f" % x for x in v.tolist()] + ["%.12g" % x for x in v.tolist()]
    toks += ["%.17e" % x for x in v.tolist()] + ["%.20f" % x for x in v[-3000:].tolist()]
    toks += ["%.9f" % (1.7e9 + x) for x in rng.uniform(0, 1e6, 2000)] + ["%.15f" % x for x in rng.uniform(0, 1, 2000)]
    toks += ["1.", ".5", "-0", "+3", "007", "0.000", "1e5", "1E-5", "12345678901234567890", "-.5e+3",
             "0.1234567890123456789012", "00000000000000000000000012.5", "0.000000000000000000000000000001234",
             "9007199254740993", "1305031098.885999918", "2.2250738585072014e-308", "4.9e-324",
             "1.7976931348623157e308"]
    return toks


def test_parser_reads_every_number_as_float_does():
    toks = _tokens(32)
    table = C.parse_table(C.text_bytes("\n".join(toks)), 1, force=True)
    assert table is not None
    lineno, vals, _ = table
    expected = np.array([float(t) for t in toks])
    assert np.array_equal(lineno, np.arange(1, len(toks) + 1))
    assert np.array_equal(vals[:, 0].view(np.int64), expected.view(np.int64))


def test_parser_rows_line_numbers_and_exact_stamps():
    text = ("# header\n\n  \t\n1305031098.885999918 1 2 3 0 0 0 1\r\n"
            "   # indented comment\n1305031099.5\t-1.5e-3   2 3 0 0 0 1   \n1305031100 1 2 3 0 0 0 1")
    lineno, vals, ns = C.parse_table(C.text_bytes(text), 8, None, "stamp", force=True)
    assert lineno.tolist() == [4, 6, 7]
    assert vals[:, 0].tolist() == [1305031098.885999918, 1305031099.5, 1305031100.0]
    assert vals[1, 1] == -1.5e-3
    assert ns.tolist() == [1305031098885999918, 1305031099500000000, 1305031100000000000]
    # a stamp of ten decimals has no exact nanoseconds: none are kept (as the Python path)
    assert C.parse_table(C.text_bytes("1305031098.8859999181 1 2 3 0 0 0 1\n"), 8, None, "stamp",
                         force=True)[2] is None
    # small stamps: float64 keeps them; no nanoseconds
    assert C.parse_table(C.text_bytes("12.5 1 2 3 0 0 0 1\n"), 8, None, "stamp", force=True)[2] is None


@pytest.mark.parametrize("text", [
    "1 2\n3\n", "1 2 3\n", "1 x\n", "1 2 # c\n", "1 2\r3 4\n", "1\v2\n", "1 nan\n", "1 inf\n", "1 1e999\n",
    "1 2\n\x00\n", "# caf\u00e9\n1 2\n", "1 2,\n", "1 --2\n", "1 2e\n", "1 .\n", "", "# only\n",
])
def test_parser_gives_up_on_anything_not_plain(text):
    assert C.parse_table(C.text_bytes(text), 2, force=True) is None


def test_parser_separator_mode():
    lineno, vals, ns = C.parse_table(C.text_bytes("#a,b,c\n17, 1.5 ,2\n-18,3,\t4\n"), -1, ",", "int", force=True)
    assert lineno.tolist() == [2, 3] and vals[:, 1:].tolist() == [[1.5, 2.0], [3.0, 4.0]]
    assert ns.tolist() == [17, -18]
    for bad in ["1.0,2,3\n", "1,2\n", "99999999999999999999,1,2\n", "9223372036854775808,1,2\n", "1 2,3,4\n"]:
        assert C.parse_table(C.text_bytes(bad), 3, ",", "int", force=True) is None, bad


# ============================================================================================ the readers
_FIXTURES = ["freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt", "tf_example-odom.base_link-perturbed.tum",
             "freiburg1_xyz-groundtruth.euroc.csv", "freiburg1_xyz-groundtruth.kitti.txt",
             "freiburg1_xyz-rgbdslam.kitti.txt"]


@pytest.mark.parametrize("name", _FIXTURES)
def test_readers_give_the_same_trajectory_on_the_fixtures(monkeypatch, name):
    fmt = {"csv": "euroc"}.get(name.rsplit(".", 1)[1], "kitti" if ".kitti." in name else "tum")
    result = _both(monkeypatch, lambda: read_trajectory(DATA / name, format=fmt))
    assert result[0] == "ok"
    # plain files: the compiled parser reads them itself (no fall back to the Python path)
    n, sep, first = {"tum": (8, None, "stamp"), "kitti": (12, None, "float"), "euroc": (-1, ",", "int")}[fmt]
    table = C.parse_table(C.read_bytes(DATA / name), n, sep, first, force=True)
    assert table is not None and len(table[0]) == len(result[1])


def test_kitti_with_times_files_float32_and_fps(monkeypatch, tmp_path):
    shutil.copy(DATA / "freiburg1_xyz-groundtruth.kitti.txt", tmp_path / "gt.txt")
    shutil.copy(DATA / "freiburg1_xyz-kitti-times.txt", tmp_path / "times.txt")
    res = _both(monkeypatch, lambda: read_kitti(tmp_path / "gt.txt"))
    assert res[0] == "ok" and res[1].has_times
    assert np.array_equal(res[1].timestamps, np.loadtxt(tmp_path / "times.txt"))
    assert _both(monkeypatch, lambda: read_kitti(tmp_path / "gt.txt", fps=30.0))[0] == "ok"
    (tmp_path / "times.txt").write_text("0\n1\n")
    res = _both(monkeypatch, lambda: read_kitti(tmp_path / "gt.txt"))
    assert res[0] == "error" and "poses but" in res[2]


def _mutants(text: str) -> list[str]:
    """Variants of a TUM / KITTI / EuRoC text that today's reader accepts or refuses with a line-numbered error."""
    lines = text.splitlines()
    head = [i for i, ln in enumerate(lines) if ln and not ln.startswith("#")][:6]
    a, b, c = head[0], head[2], head[4]
    out = []

    def edit(k, new):
        mod = list(lines)
        mod[k] = new
        out.append("\n".join(mod) + "\n")

    edit(b, lines[b] + " 7")                              # a field too many
    edit(b, lines[b].rsplit(None, 1)[0] if " " in lines[b] else lines[b].rsplit(",", 1)[0])  # one too few
    edit(b, lines[b].replace("1", "x", 1))                # not a number
    edit(c, lines[c].replace("0", "nan", 1))              # NaN
    edit(c, lines[c].replace(".", "e999.", 1) if "e" not in lines[c] else lines[c] + "x")
    edit(c, lines[a])                                     # a repeated stamp (a warning, first kept)
    edit(a, lines[c])                                     # a decreasing stamp
    edit(b, "\t" + lines[b] + "  ")                       # blanks around: fine
    edit(b, "# " + lines[b])                              # a comment
    edit(b, "")                                           # a blank line
    edit(b, lines[b] + "\r")                              # a CRLF line end
    out.append(text.replace("\n", "\r\n"))
    out.append(text.replace("\n", "\r", 1))               # a lone CR
    out.append("# caf\u00e9 \u2028 x\n" + text)            # non-ASCII in a comment (and a Unicode line break)
    out.append(text + "\n\n   \n")
    out.append(text.rstrip("\n"))                          # no final newline
    return out


def _quat_off(text: str, fmt: str) -> str:
    """The first data line with its quaternion scaled by 1.01 (norm off 1: an error naming the line)."""
    lines = text.splitlines()
    k = next(i for i, ln in enumerate(lines) if ln and not ln.startswith("#"))
    sep = "," if fmt == "euroc" else " "
    cells = lines[k].split(sep)
    idx = range(4, 8) if fmt == "tum" else range(4, 8)
    for j in idx:
        cells[j] = repr(float(cells[j]) * 1.01)
    lines[k] = sep.join(cells)
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(("name", "fmt"), [("freiburg1_xyz-groundtruth.txt", "tum"),
                                           ("tf_example-odom.base_link-perturbed.tum", "tum"),
                                           ("freiburg1_xyz-groundtruth.euroc.csv", "euroc"),
                                           ("freiburg1_xyz-groundtruth.kitti.txt", "kitti")])
def test_every_check_and_message_stays_on_mutated_files(monkeypatch, tmp_path, name, fmt):
    text = (DATA / name).read_text()
    if fmt == "euroc":
        text = text.replace(",", ", ", 3)  # blanks after commas in the first lines
    variants = _mutants(text) + ([_quat_off(text, fmt)] if fmt != "kitti" else [])
    kinds = set()
    for k, variant in enumerate(variants):
        path = tmp_path / f"m{k}.txt"
        path.write_bytes(variant.encode("utf-8"))
        read = {"tum": read_tum, "euroc": read_euroc, "kitti": read_kitti}[fmt]
        parse = {"tum": parse_tum, "euroc": parse_euroc, "kitti": parse_kitti}[fmt]
        res = _both(monkeypatch, lambda p=path, r=read: r(p))
        kinds.add(res[0])
        if res[0] == "error":
            assert str(path) in res[2]
        res2 = _both(monkeypatch, lambda v=variant, p=path, f=parse: f(v.replace("\r\n", "\n").replace("\r", "\n"),
                                                                          str(p)))
        assert res2[0] == res[0]
    assert kinds == {"ok", "error"}


def test_repeated_and_decreasing_stamps_name_the_line_through_the_kernel(kernels, tmp_path):
    path = tmp_path / "t.tum"
    path.write_text("# c\n1.0 0 0 0 0 0 0 1\n2.0 0 0 0 0 0 0 1\n\n1.5 0 0 0 0 0 0 1\n")
    with pytest.raises(PosekitError, match=r"t\.tum:5"):
        read_tum(path)
    path.write_text("1.0 0 0 0 0 0 0 1\n1.0 1 0 0 0 0 0 1\n")
    with pytest.warns(UserWarning, match="t.tum"):
        traj = read_tum(path)
    assert len(traj) == 1 and traj.positions[0, 0] == 0.0


def test_exact_nanosecond_stamps_survive_the_kernel_round_trip(kernels, tmp_path):
    ns = 1_700_000_000 * 10**9 + np.array([1, 1_000_003, 500_000_001, 10**9 + 7], dtype=np.int64)
    traj = Trajectory(C.stamp_seconds(ns), Pose(Q.identity((4,)), np.zeros((4, 3))), extras={C.STAMP_NS: ns})
    for ext in [".tum", ".csv"]:
        write_trajectory(tmp_path / f"a{ext}", traj)
        back = read_trajectory(tmp_path / f"a{ext}")
        assert np.array_equal(back.extras[C.STAMP_NS], ns)
    assert (tmp_path / "a.tum").read_text().splitlines()[1].startswith("1700000000.000000001 ")
