"""posekit.io's edges that the mutation run found untested (MUTATION.md, issue 17): exact error messages, the
shared helpers of ``posekit.io._common``, the lazy attributes of ``posekit.io``, the COLMAP text slow path, the
EuRoC / KITTI / TUM formatting edges, the registry's errors, ``describe``, and the bags' direct record walks.

Every expected value is written out by hand (a known answer, an exact text), or comes from a second method
(rosbags' own reader and deserializer for the bags)."""

from __future__ import annotations

import importlib
import os
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from contract_helpers import error_message as _message

from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.io import _common as C
from posekit.pose import Pose
from posekit.trajectory import Trajectory

# ============================================================================================ posekit.io lazy names

def _spy_mkdtemp(monkeypatch) -> dict:
    """Record the keyword arguments of every ``tempfile.mkdtemp`` call (which still makes the folder)."""
    import tempfile

    seen: dict = {}
    real = tempfile.mkdtemp

    def spy(*args, **kwargs):
        seen.update(kwargs)
        return real(*args, **kwargs)

    monkeypatch.setattr(tempfile, "mkdtemp", spy)
    return seen


def test_lazy_attributes_resolve_to_the_modules_functions_and_are_cached():
    import posekit.io as io

    for name, module in (("read_tum", "posekit.io.tum"), ("write_euroc", "posekit.io.euroc"),
                         ("read_json", "posekit.io.posekit_json"), ("write_colmap", "posekit.io.colmap"),
                         ("QUAT_NORM_TOL", "posekit.io._common")):
        io.__dict__.pop(name, None)
        value = io.__getattr__(name)
        assert value is getattr(importlib.import_module(module), name)
        assert io.__dict__[name] is value  # cached: the next look-up does not come back here
    assert io.__getattr__("QUAT_NORM_TOL") == 1e-3
    with pytest.raises(AttributeError) as err:
        io.__getattr__("read_nothing")
    assert str(err.value) == "module 'posekit.io' has no attribute 'read_nothing'"


# ============================================================================================ _common
def test_check_increasing_names_the_line_and_the_previous_one():
    assert C.check_increasing(np.array([1.0, 2.0, 3.5]), "f.txt", np.array([2, 4, 7])) is None
    assert C.check_increasing(np.array([1.0]), "f.txt", np.array([2])) is None
    msg = _message(lambda: C.check_increasing(np.array([1.0, 2.0, 2.0, 1.0]), "f.txt", np.array([2, 4, 7, 9])))
    assert msg == "f.txt:7: duplicate timestamp 2.0 (previous 2.0 on line 4); timestamps must increase"
    msg = _message(lambda: C.check_increasing(np.array([0.5, 3.0, 2.25]), "g.txt", np.array([1, 5, 6])))
    assert msg == "g.txt:6: decreasing timestamp 2.25 (previous 3.0 on line 5); timestamps must increase"


def test_parse_numeric_rows_fast_and_slow_paths():
    lines = [(3, "1 2 3"), (5, "4.5 -6 7e1")]
    np.testing.assert_array_equal(C.parse_numeric_rows(lines, "f", 3, "a b c"), [[1, 2, 3], [4.5, -6, 70]])
    # comma separated: the slow path splits on sep, the fast path is given it as the delimiter
    np.testing.assert_array_equal(C.parse_numeric_rows([(1, "1,2"), (2, "3, 4")], "f", 2, "a,b", sep=","),
                                  [[1, 2], [3, 4]])
    # loadtxt would read one row of two numbers as shape (1, 2): wrong field count, found by the slow pass
    assert _message(lambda: C.parse_numeric_rows([(4, "1 2")], "f", 3, "a b c")) == \
        "f:4: expected 3 values (a b c), got 2"
    assert _message(lambda: C.parse_numeric_rows([(1, "1 2 3"), (8, "1 x 3")], "f", 3, "a b c")) == \
        "f:8: 'x' is not a number (expected a b c)"
    assert _message(lambda: C.parse_numeric_rows([(1, "1,2"), (2, "3, y ")], "f", 2, "a,b", sep=",")) == \
        "f:2: 'y' is not a number (expected a,b)"
    assert _message(lambda: C.parse_numeric_rows([(1, "1 2"), (6, "nan 2")], "f", 2, "a b")) == \
        "f:6: NaN or infinity in (a b)"
    # a '#' inside a row is not a comment here (data_lines dropped the comment lines)
    assert _message(lambda: C.parse_numeric_rows([(2, "1 2 #3")], "f", 3, "a b c")) == \
        "f:2: '#3' is not a number (expected a b c)"
    assert _message(lambda: C.parse_numeric_rows([(2, "1 2 3 #4")], "f", 3, "a b c")) == \
        "f:2: expected 3 values (a b c), got 4"


def test_parse_rows_slow_returns_the_rows_as_floats():
    out = C._parse_rows_slow([(1, "1 2"), (2, "3 4"), (3, "5 6")], "f", 2, "a b", None)
    assert out.dtype == np.float64 and out.shape == (3, 2)
    np.testing.assert_array_equal(out, [[1, 2], [3, 4], [5, 6]])
    out = C._parse_rows_slow([(1, "1;2;3")], "f", 3, "a;b;c", ";")
    np.testing.assert_array_equal(out, [[1, 2, 3]])
    assert C._parse_rows_slow([], "f", 4, "a b c d", None).shape == (0, 4)


def test_data_lines_and_format_rows():
    text = "# head\n\n 1 2\n  # indented comment\n3 4\n"
    assert C.data_lines(text) == [(3, " 1 2"), (5, "3 4")]
    assert C.data_lines("% x\n1\n", comment="%") == [(2, "1")]
    assert C.format_rows(np.zeros((0, 2)), ["%g", "%g"]) == ""
    assert C.format_rows(np.zeros((2, 0)), []) == "\n\n"
    assert C.format_rows([[1, 2.5], [3, 4]], ["%d", "%.2f"], sep=",") == "1,2.50\n3,4.00\n"
    assert C.format_rows(np.array([[7, 8]], dtype=np.int64), ["%.1f", "%.1f"]) == "7.0 8.0\n"


def test_read_text_errors(tmp_path):
    assert _message(lambda: C.read_text(tmp_path)) == f"{tmp_path}: is a folder, expected a file"
    bad = tmp_path / "bad.txt"
    bad.write_bytes(b"\xff\xfe\x00")
    assert _message(lambda: C.read_text(bad)).startswith(f"{bad}: cannot be read as text (")
    ok = tmp_path / "ok.txt"
    ok.write_bytes("é 1\n".encode())
    assert C.read_text(ok) == "é 1\n"


def test_atomic_write_in_the_current_folder_and_its_errors(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert C.atomic_write_text("here.txt", "ü\n") == Path("here.txt")
    assert (tmp_path / "here.txt").read_bytes() == "ü\n".encode()
    assert sorted(os.listdir(tmp_path)) == ["here.txt"]  # no temporary left behind
    assert _message(lambda: C.atomic_write_bytes(tmp_path, b"x")) == f"{tmp_path}: is a folder, expected a file path"
    assert _message(lambda: C.atomic_write_bytes(tmp_path / "no" / "f", b"x")) == \
        f"{tmp_path / 'no' / 'f'}: output folder {tmp_path / 'no'} does not exist"
    import tempfile

    seen = {}

    def spy(*args, **kwargs):
        seen.update(kwargs)
        return real(*args, **kwargs)

    real = tempfile.mkstemp
    monkeypatch.setattr(tempfile, "mkstemp", spy)
    C.atomic_write_bytes(tmp_path / "a.bin", b"1")
    assert seen == {"prefix": ".a.bin.", "suffix": ".tmp", "dir": tmp_path}

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    assert _message(lambda: C.atomic_write_bytes(tmp_path / "b.bin", b"1")) == \
        f"{tmp_path / 'b.bin'}: cannot write in {tmp_path} (Permission denied)"

    def refuse_plain(*args, **kwargs):
        raise OSError("no reason")

    monkeypatch.setattr(tempfile, "mkstemp", refuse_plain)
    assert _message(lambda: C.atomic_write_bytes(tmp_path / "b.bin", b"1")) == \
        f"{tmp_path / 'b.bin'}: cannot write in {tmp_path} (no reason)"


def test_check_unit_quats_tolerance_is_inclusive_and_normalises():
    q = np.array([[1.0005, 0, 0, 0], [0, 0, 0, 0.9996]])
    out = C.check_unit_quats(q, lambda i: f"row {i}")
    np.testing.assert_allclose(out, [[1, 0, 0, 0], [0, 0, 0, 1]], rtol=0, atol=1e-15)
    edge = np.array([[1.0 + 2.0**-10, 0, 0, 0]])  # |n - 1| = 2^-10 < 1e-3: exact in binary, within
    np.testing.assert_allclose(C.check_unit_quats(edge, str), [[1, 0, 0, 0]], rtol=0, atol=1e-15)
    assert _message(lambda: C.check_unit_quats(np.array([[1.0, 0, 0, 0], [0, 0.5, 0, 0]]), lambda i: f"f:{i + 3}")) \
        == "f:4: quaternion has norm 0.5, expected a unit quaternion (tolerance 0.001)"


def test_check_rotation_matrices_bounds():
    eye = np.eye(3)[None]
    C.check_rotation_matrices(eye, "f", np.array([1]))
    flip = np.diag([1.0, 1.0, -1.0])[None]  # orthonormal, det -1
    assert _message(lambda: C.check_rotation_matrices(np.concatenate([eye, flip]), "f", np.array([2, 5]))) == \
        "f:5: rotation part is not a rotation matrix (max |RᵀR − I| = 0, tolerance 0.001; det = -1)"
    # RᵀR - I has one entry 2*eps + eps^2 off: within tol = that value, not within a smaller tol
    eps = 2.0**-12
    r = np.diag([1.0 + eps, 1.0, 1.0])[None]
    err = (1.0 + eps) ** 2 - 1.0
    C.check_rotation_matrices(r, "f", np.array([1]), tol=err)
    with pytest.raises(PosekitError, match=r"^f:1: rotation part is not a rotation matrix"):
        C.check_rotation_matrices(r, "f", np.array([1]), tol=err / 2)
    # a non-symmetric error: R = I + E with E off the diagonal; RᵀR - I = E + Eᵀ + EᵀE
    R = np.array([[[1.0, 0.25, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]])
    msg = _message(lambda: C.check_rotation_matrices(R, "f", np.array([9])))
    assert msg == "f:9: rotation part is not a rotation matrix (max |RᵀR − I| = 0.25, tolerance 0.001; det = 1)"
    # det exactly 0 (a projection) is refused even with a huge tolerance
    P = np.diag([1.0, 1.0, 0.0])[None]
    with pytest.raises(PosekitError, match=r"det = 0\)$"):
        C.check_rotation_matrices(P, "f", np.array([1]), tol=10.0)


def test_check_time_resolution_messages_and_bounds():
    C.check_time_resolution(np.array([5.0]), "TUM")
    C.check_time_resolution(np.array([1.0, 2.0]), "TUM")
    C.check_time_resolution(np.array([1.0, 1.0 + 3e-9]), "TUM")
    # plain floats (numpy 2's repr of a numpy scalar, np.float64(1.0), must not leak into the message)
    f = "%s"
    msg = _message(lambda: C.check_time_resolution(np.array([0.0, 1.0, 1.0]), "TUM", ["a", "b", "c"]))
    assert re.fullmatch(r"trajectory: frames 1 \('b'\) and 2 \('c'\) are 0 ns apart \(t = " + f % "1\\.0" + " and "
                        + f % "1\\.0" + r" s\); a TUM file keeps timestamps to 1 ns and could not tell them apart when "
                        r"read back \(1 such pair\(s\)\)\. Drop or merge one of them, or write posekit JSON "
                        r"\(lossless\)",
                        msg), msg
    msg = _message(lambda: C.check_time_resolution(np.array([0.0, 4.0, 4.0 + 5e-10]), "TUM"))
    assert re.search(r"are 0\.5 ns apart \(t = " + f % "4\\.0" + " and " + f % "4\\.0000000005" + " s\\)", msg), msg
    msg = _message(lambda: C.check_time_resolution(np.array([1.0, 1.0, 2.0, 2.0]), "X"))
    assert msg.startswith("trajectory: frames 0 and 1 are 0 ns apart (t = ") and " s); a X file keeps" in msg
    assert "(2 such pair(s))" in msg
    # 1.5 ns apart: printed "%.9f" differently (…000 vs …002) - kept
    C.check_time_resolution(np.array([0.0, 1.5e-9]), "TUM")
    # 1.2 ns apart but printed the same with the given writer: refused
    with pytest.raises(PosekitError, match=r"^trajectory: frames 0 and 1 are 1\.2 ns apart"):
        C.check_time_resolution(np.array([0.0, 1.2e-9]), "X", written=lambda i: np.zeros(len(i)))
    # 1.2 ns apart and printed differently: kept (the gap alone, over 1 ns, does not refuse)
    C.check_time_resolution(np.array([0.0, 1.2e-9]), "X", written=lambda i: np.asarray(i))
    # just under 1 ns apart: refused even when the writer prints them apart
    with pytest.raises(PosekitError, match=r"are 0\.9 ns apart"):
        C.check_time_resolution(np.array([0.0, 0.9e-9]), "X", written=lambda i: np.asarray(i))
    # three frames, the third 1 ns after the second, printed like the first: compared with its neighbour only
    C.check_time_resolution(np.array([0.0, 5.0, 5.0 + 1.5e-9]), "X",
                            written=lambda i: np.where(np.asarray(i) == 1, 7, np.where(np.asarray(i) == 0, 9, 9)))
    # exactly 2 ns apart: not even looked at, whatever the writer says
    C.check_time_resolution(np.array([0.0, 2e-9]), "X", written=lambda i: np.zeros(len(i)))
    # exactly 1 ns apart (as float64 gives it) and printed the same: refused by the text, the gap is not < 1 ns
    t = np.array([0.0, 1e-9])
    with pytest.raises(PosekitError, match=r"are 1 ns apart"):
        C.check_time_resolution(t, "X", written=lambda i: np.zeros(len(i)))
    C.check_time_resolution(t, "X", written=lambda i: np.asarray(i))
    # integers are read as float seconds
    C.check_time_resolution(np.array([1, 2], dtype=np.int64), "X")
    # ints 0 ns apart
    with pytest.raises(PosekitError, match=r"are 0 ns apart \(t = (np\.float64\()?3\.0"):
        C.check_time_resolution(np.array([3, 3], dtype=np.int64), "X")


def test_stamp_seconds_and_exact_stamps():
    ns = np.array([1_714_741_164_123_456_789, 5, -1], dtype=np.int64)
    t = C.stamp_seconds(ns)
    assert t.dtype == np.float64
    assert t[0] == 1_714_741_164.0 + 123_456_789 * 1e-9
    assert t[1] == 5e-9 and t[2] == -1.0 + 999_999_999 * 1e-9
    assert C.stamp_seconds([3_000_000_001])[0] == 3.0 + 1e-9  # a list is taken too
    assert C.exact_stamps_ns(t[:2], None) is None
    assert C.exact_stamps_ns(t[:2], {}) is None
    assert C.exact_stamps_ns(t[:2], {"stamp_ns": ns[:2].astype(np.float64)}) is None  # not integers
    assert C.exact_stamps_ns(t[:2], {"stamp_ns": ns[:1]}) is None  # wrong shape
    got = C.exact_stamps_ns([float(t[0]), float(t[1])], {"stamp_ns": ns[:2]})
    np.testing.assert_array_equal(got, ns[:2])
    # within 1 µs inclusive: 1e-6 s off exactly (as the float64 arithmetic gives it) still agrees
    t2 = np.array([0.5])
    ns2 = np.array([500_001_000], dtype=np.int64)
    off = abs(C.stamp_seconds(ns2)[0] - 0.5)
    assert (C.exact_stamps_ns(t2, {"stamp_ns": ns2}) is not None) == (off <= 1e-6)
    ns3 = np.array([500_000_000 + 2_000], dtype=np.int64)
    assert C.exact_stamps_ns(t2, {"stamp_ns": ns3}) is None
    ns4 = np.array([1_000_000], dtype=np.int64)  # 1 ms vs 1e-3 s given as float: exactly 1e-3, agrees
    np.testing.assert_array_equal(C.exact_stamps_ns(np.array([1e-3]), {"stamp_ns": ns4}), ns4)


def test_exact_stamps_at_one_microsecond():
    # t chosen so that |stamp_seconds(ns) - t| is exactly 1e-6 in float64: agrees (the bound is inclusive)
    ns = np.array([1000], dtype=np.int64)
    t = np.array([2.117582368135751e-22])
    assert abs(C.stamp_seconds(ns)[0] - t[0]) == 1e-6
    np.testing.assert_array_equal(C.exact_stamps_ns(t, {"stamp_ns": ns}), ns)
    assert C.exact_stamps_ns(np.array([0.0]), {"stamp_ns": np.array([1001], dtype=np.int64)}) is None
    # int32 stamps are integers too, returned as int64
    got = C.exact_stamps_ns(t, {"stamp_ns": np.array([1000], dtype=np.int32)})
    assert got.dtype == np.int64 and got.tolist() == [1000]


def test_ns_from_decimal_text():
    big = "1305031098.885999918"
    np.testing.assert_array_equal(C.ns_from_decimal_text([big]), [1305031098885999918])
    np.testing.assert_array_equal(C.ns_from_decimal_text([" 1305031098.5 ", "1305031099"]),
                                  [1305031098500000000, 1305031099000000000])
    np.testing.assert_array_equal(C.ns_from_decimal_text(["+4194304.25", "-4194304.000000001"]),
                                  [4194304250000000, -4194304000000001])
    np.testing.assert_array_equal(C.ns_from_decimal_text(["4194304"]), [4194304 * 10**9])  # 2^22: big enough
    assert C.ns_from_decimal_text(["4194303.5"]) is None  # below 2^22 s: float64 seconds are exact enough
    assert C.ns_from_decimal_text(["4194303.5", "-4194303"]) is None
    np.testing.assert_array_equal(C.ns_from_decimal_text(["1.5", "4194304.000000002"]),
                                  [1_500_000_000, 4194304000000002])
    for tok in ("1305031098.8859999181", "1e9", "1305031098.88e1", "x", "", "1305031098.", "12345678901.0",
                "--1305031098", "1305031098.-5", "1.2.3", "+-1305031098"):
        assert C.ns_from_decimal_text(["1305031098", tok]) is None, tok
    np.testing.assert_array_equal(C.ns_from_decimal_text(["1234567890.123456789"]), [1234567890123456789])
    np.testing.assert_array_equal(C.ns_from_decimal_text(["9223372035"]), [9223372035 * 10**9])
    np.testing.assert_array_equal(C.ns_from_decimal_text(["-1305031098.25"]), [-1305031098250000000])
    np.testing.assert_array_equal(C.ns_from_decimal_text(["1305031098.000000001"]), [1305031098000000001])


def test_format_stamps_prints_exact_nanoseconds_also_before_1970():
    ns = np.array([1305031098885999918, 5, 0, -1, -1_500_000_000, -2_000_000_000, -999_999_999], dtype=np.int64)
    t = C.stamp_seconds(ns)
    assert C.format_stamps(t, {"stamp_ns": ns}) == [
        "1305031098.885999918", "0.000000005", "0.000000000", "-0.000000001", "-1.500000000", "-2.000000000",
        "-0.999999999"]
    assert C.format_stamps(t, {}) is None
    assert C.format_stamps(t, {"stamp_ns": ns[:3]}) is None


def test_stamped_trajectory_defaults_keep_the_first_and_refuse_decreasing():
    q = np.tile([1.0, 0, 0, 0], (3, 1))
    p = np.arange(9.0).reshape(3, 3)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tr = C.stamped_trajectory(np.array([0.0, 1.0, 1.0]), q, p, "f", lambda i: f"f:{i}")
    np.testing.assert_array_equal(tr.positions, p[:2])
    with pytest.raises(PosekitError):
        C.stamped_trajectory(np.array([0.0, 2.0, 1.0]), q, p, "f", lambda i: f"f:{i}")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__]))


# ============================================================================================ EuRoC
from posekit.io.euroc import format_euroc, parse_euroc, read_euroc  # noqa: E402

_EU = "timestamp [ns], p_x, p_y, p_z, q_w, q_x, q_y, q_z"


def _eu_rows(*stamps, extra=""):
    return "".join(f"{s},1,2,3,1,0,0,0{extra}\n" for s in stamps)


def test_euroc_error_messages():
    assert _message(lambda: parse_euroc("# only a comment\n")) == \
        f"<string>: no poses found (expected lines of '{_EU}')"
    assert _message(lambda: parse_euroc("#h\n\n5,1,2,3,1,0,0\n", "f.csv")) == \
        f"f.csv:3: expected at least 8 values ({_EU}), got 7"
    assert _message(lambda: parse_euroc("#h\n5,1,2,3,1,0,x,0\n", "f.csv")) == \
        f"f.csv:2: 'x' is not a number (expected {_EU})"
    assert _message(lambda: parse_euroc("#h\n5,1,2,3,1,0,0,0,7\n6,1,2,3,1,0,0,0,y\n", "f.csv")) == \
        f"f.csv:3: 'y' is not a number (expected {_EU} and 1 more columns like the first line)"
    assert _message(lambda: parse_euroc("5,1,2,3,1,0,0,0,7,8\n6,1,2,3,1,0,0,0,7\n", "f.csv")) == \
        f"f.csv:2: expected 9 values ({_EU} and 2 more columns like the first line), got 8"


@pytest.mark.parametrize("stamps, line", [
    (["1000", "9223372036854775808"], 3),  # 2^63: one past int64
    (["-1000", "-9223372036854775809"], 3),  # -2^63 - 1
    (["-9223372036854775808", "9223372036854775808"], 3),  # -2^63 fits; 2^63 does not
    (["9223372036854775808", "5"], 2),
])
def test_euroc_timestamp_beyond_int64_names_its_line(stamps, line):
    bad = stamps[line - 2]
    msg = _message(lambda: parse_euroc("#h\n" + _eu_rows(*stamps), "f.csv"))
    assert msg == (f"f.csv:{line}: timestamp {bad!r} ({len(bad)} characters) does not fit a 64-bit integer of "
                   "nanoseconds")


def test_euroc_extra_columns_take_the_header_names():
    head = "\n#timestamp [ns], p_x [m], p_y [m], p_z [m], q_w [], q_x [], q_y [], q_z [], v_x [m s^-1], b [rad]\n"
    tr = parse_euroc(head + _eu_rows(5, 6, extra=",7.5,8"), "f.csv")
    assert sorted(tr.extras) == ["b", "v_x"]
    np.testing.assert_array_equal(tr.extras["v_x"], [7.5, 7.5])
    np.testing.assert_array_equal(tr.extras["b"], [8.0, 8.0])
    # no header, or a header of another length: col<k>
    tr = parse_euroc(_eu_rows(5, 6, extra=",7.5"), "f.csv")
    assert sorted(tr.extras) == ["col8"]
    tr = parse_euroc("#a, b\n" + _eu_rows(5, extra=",7.5,1"), "f.csv")
    assert sorted(tr.extras) == ["col8", "col9"]
    # an empty header name: col<k> for that column
    tr = parse_euroc("#t,x,y,z,w,a,b,c, ,e\n" + _eu_rows(5, extra=",7.5,1"), "f.csv")
    assert sorted(tr.extras) == ["col8", "e"]
    # a data line before any header: no names
    assert _header_names_of("5,1\n#t,x\n") is None
    assert _header_names_of("\n\n") is None
    assert parse_euroc(_eu_rows(5), "f.csv").extras == {}


def _header_names_of(text):
    from posekit.io.euroc import _header_names

    return _header_names(text)


def test_euroc_keeps_exact_nanoseconds_from_unix_time_on():
    edge = 2**22 * 10**9  # 4194304 s: from here float64 seconds no longer keep every nanosecond
    tr = parse_euroc(_eu_rows(edge, edge + 1), "f.csv")
    np.testing.assert_array_equal(tr.extras["stamp_ns"], [edge, edge + 1])
    assert tr.extras["stamp_ns"].dtype == np.int64
    assert "stamp_ns" not in parse_euroc(_eu_rows(edge - 2, edge - 1), "f.csv").extras
    assert "stamp_ns" not in parse_euroc(_eu_rows(1000, 2000), "f.csv").extras
    tr = parse_euroc(_eu_rows(-edge, 5), "f.csv")  # by magnitude
    np.testing.assert_array_equal(tr.extras["stamp_ns"], [-edge, 5])
    big = 1305031098885999918
    text = format_euroc(parse_euroc(_eu_rows(big, big + 501), "f.csv"))
    assert [ln.split(",")[0] for ln in text.splitlines()[1:]] == [str(big), str(big + 501)]


def test_euroc_duplicates_and_sort_options(tmp_path):
    text = "#h\n" + _eu_rows(3000, 1000, 2000)
    with pytest.raises(PosekitError, match=r"^f\.csv:3: "):
        parse_euroc(text, "f.csv")
    tr = parse_euroc(text, "f.csv", sort=True)
    np.testing.assert_array_equal(tr.timestamps, [1000 * 1e-9, 2000 * 1e-9, 3000 * 1e-9])
    f = tmp_path / "d.csv"
    f.write_text(text)
    with pytest.raises(PosekitError, match=r"d\.csv:3: "):
        read_euroc(f)
    np.testing.assert_array_equal(read_euroc(f, sort=True).timestamps, [1000 * 1e-9, 2000 * 1e-9, 3000 * 1e-9])
    f.write_text("#h\n" + _eu_rows(1000, 1000))
    with pytest.raises(PosekitError, match=r"d\.csv"):
        read_euroc(f, duplicates="error")
    with pytest.raises(PosekitError, match=r"^g\.csv"):
        parse_euroc("#h\n" + _eu_rows(1000, 1000), "g.csv", duplicates="error")


def test_format_euroc_limits_and_resolution():
    q = np.tile([1.0, 0, 0, 0], (2, 1))
    p = np.zeros((2, 3))
    msg = _message(lambda: format_euroc(Trajectory.from_arrays([0.0, 9.2e9], q, p)))
    assert msg == "trajectory: timestamps too large for int64 nanoseconds (|t| >= 9.2e9 s)"
    assert format_euroc(Trajectory.from_arrays([0.0, 9.1e9], q, p)).splitlines()[2].startswith("9100000000000000000,")
    # frames 0.4 ns apart, named: refused, naming them and the format
    msg = _message(lambda: format_euroc(Trajectory.from_arrays([1.0, 1.0 + 4e-10], q, p, names=["a", "b"])))
    assert msg.startswith("trajectory: frames 0 ('a') and 1 ('b') are 0.4 ns apart")
    assert "; a EuRoC file keeps timestamps to 1 ns" in msg
    # kept stamps that print the same nanosecond: refused, by what the file would hold (the stamps, not the seconds)
    tr = Trajectory.from_arrays([0.0, 1.5e-9], q, p, extras={"stamp_ns": np.array([0, 0], dtype=np.int64)})
    with pytest.raises(PosekitError, match=r"are 1\.5 ns apart"):
        format_euroc(tr)
    text = format_euroc(Trajectory.from_arrays([0.0, 1.5e-9], q, p))
    assert [ln.split(",")[0] for ln in text.splitlines()[1:]] == ["0", "2"]


# ============================================================================================ KITTI and TUM
from posekit.io.kitti import format_kitti, parse_kitti, read_kitti, write_kitti  # noqa: E402
from posekit.io.tum import format_tum, parse_tum, read_tum  # noqa: E402
from posekit.sync import DuplicateTimestampsWarning  # noqa: E402

_KF = "r11 r12 r13 tx r21 r22 r23 ty r31 r32 r33 tz (row-major 3x4 world_from_cam)"
_ROW = "1 0 0 {x} 0 1 0 0 0 0 1 0\n"


def test_kitti_messages_and_index_times():
    assert _message(lambda: parse_kitti("\n")) == f"<string>: no poses found (expected lines of 12 numbers: {_KF})"
    assert _message(lambda: parse_kitti("1 0 0 0 0 1 0 0 0 0 1\n", "k.txt")) == \
        f"k.txt:1: expected 12 values ({_KF}), got 11"
    tr = parse_kitti(_ROW.format(x=1) + _ROW.format(x=2), "k.txt")
    assert tr.has_times is False
    np.testing.assert_array_equal(tr.timestamps, [0.0, 1.0])
    np.testing.assert_array_equal(tr.positions[:, 0], [1.0, 2.0])
    assert _message(lambda: parse_kitti(_ROW.format(x=1) * 2, "k.txt", timestamps=[0.0, 1.0, 2.0])) == \
        "k.txt: 2 poses but 3 timestamps"


def test_kitti_given_times_and_their_policy():
    text = "#c\n" + _ROW.format(x=1) + _ROW.format(x=2)
    assert _message(lambda: parse_kitti(text, "k.txt", timestamps=[1.0, 0.0])) == (
        "k.txt:3: decreasing timestamp 0.0 (previous 1.0 at k.txt:2); timestamps must not decrease (sort them "
        "with --sort, or sort=True)")
    with pytest.warns(DuplicateTimestampsWarning, match=r"^k\.txt: sorted 2 out-of-order line\(s\)"):
        tr = parse_kitti(text, "k.txt", timestamps=[1.0, 0.0], sort=True)
    np.testing.assert_array_equal(tr.positions[:, 0], [2.0, 1.0])
    with pytest.warns(DuplicateTimestampsWarning, match=r"^k\.txt: 1 line\(s\) repeat an earlier timestamp"):
        parse_kitti(text, "k.txt", timestamps=[0.0, 0.0])
    tr = parse_kitti(text, "k.txt", timestamps=[3, 4])
    assert tr.timestamps.dtype == np.float64 and tr.has_times


def test_read_kitti_times_files(tmp_path):
    p = tmp_path / "poses.txt"
    p.write_text(_ROW.format(x=1) + _ROW.format(x=2))
    (tmp_path / "poses.times.txt").write_text("5\n6\n")
    other = tmp_path / "mine.txt"
    other.write_text("7\n8\n")
    np.testing.assert_array_equal(read_kitti(p).timestamps, [5.0, 6.0])
    np.testing.assert_array_equal(read_kitti(p, times=other).timestamps, [7.0, 8.0])  # the given file wins
    assert _message(lambda: read_kitti(p, times=tmp_path / "none.txt")) == \
        f"{tmp_path / 'none.txt'}: no such times file"
    other.write_text("8\n7\n")
    with pytest.raises(PosekitError, match=r"mine\.txt:2: decreasing timestamp"):
        read_kitti(p, times=other)
    with pytest.warns(DuplicateTimestampsWarning):
        tr = read_kitti(p, times=other, sort=True)
    np.testing.assert_array_equal(tr.timestamps, [7.0, 8.0])
    np.testing.assert_array_equal(tr.positions[:, 0], [2.0, 1.0])


def test_format_kitti_uses_lower_case_exponents():
    tr = Trajectory.from_arrays([0.0], [[1.0, 0, 0, 0]], [[1e-20, 2.5, -3e15]])
    assert format_kitti(tr) == "1 0 0 1e-20 0 1 0 2.5 0 0 1 -3e+15\n"


def test_write_kitti_sidecar_rules_and_resolution(tmp_path):
    q = np.tile([1.0, 0, 0, 0], (2, 1))
    idx = Trajectory.from_arrays([0.0, 1.0], q, np.zeros((2, 3)))
    write_kitti(tmp_path / "a.txt", idx)
    assert not (tmp_path / "a.times.txt").exists()
    (tmp_path / "times.txt").write_text("0\n1\n")  # a times.txt beside it: the sidecar is written too
    write_kitti(tmp_path / "b.txt", idx)
    assert (tmp_path / "b.times.txt").read_text() == "0.000000000\n1.000000000\n"
    close = Trajectory.from_arrays([1.0, 1.0 + 4e-10], q, np.zeros((2, 3)), names=["x", "y"])
    msg = _message(lambda: write_kitti(tmp_path / "c.txt", close))
    assert msg.startswith("trajectory: frames 0 ('x') and 1 ('y') are 0.4 ns apart")
    assert "; a KITTI times file keeps timestamps" in msg


def test_tum_messages_defaults_and_format_name(tmp_path):
    f8 = "timestamp tx ty tz qx qy qz qw"
    assert _message(lambda: parse_tum("# c\n")) == f"<string>: no poses found (expected lines of '{f8}')"
    assert _message(lambda: parse_tum("1 2 3\n", "t.txt")) == f"t.txt:1: expected 8 values ({f8}), got 3"
    text = "2 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n"
    with pytest.raises(PosekitError, match=r"^t\.txt:2: decreasing timestamp"):
        parse_tum(text, "t.txt")
    f = tmp_path / "t.txt"
    f.write_text(text)
    with pytest.raises(PosekitError, match=r"t\.txt:2: decreasing timestamp"):
        read_tum(f)
    with pytest.warns(DuplicateTimestampsWarning):
        np.testing.assert_array_equal(read_tum(f, sort=True).timestamps, [1.0, 2.0])
    close = Trajectory.from_arrays([1.0, 1.0 + 4e-10], np.tile([1.0, 0, 0, 0], (2, 1)), np.zeros((2, 3)))
    assert "; a TUM file keeps timestamps" in _message(lambda: format_tum(close))


def test_kitti_times_file_errors_name_it(tmp_path):
    p = tmp_path / "poses.txt"
    p.write_text(_ROW.format(x=1) + _ROW.format(x=2))
    t = tmp_path / "poses.times.txt"
    t.write_text("5\nsix\n")
    assert _message(lambda: read_kitti(p)) == f"{t}:2: 'six' is not a number (expected time in seconds)"


# ============================================================================================ COLMAP
import pycolmap  # noqa: E402, F401  (before posekit.io.colmap, as the other COLMAP tests import it)

from posekit.io import colmap as CM  # noqa: E402

_WHAT = "IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME"
_PTS = "1 1 0 0 0 0 0 0 1 5 6 -1"  # a POINTS2D line that looks like an image line to a scan that lost its place


def _images_txt(tmp_path, *lines):
    f = tmp_path / "images.txt"
    f.write_text("\n".join(lines) + "\n")
    return f


@pytest.mark.parametrize("head", [[], ["# header"], ["# one", "  # two, indented"]])
def test_colmap_scan_finds_the_bad_image_line_whatever_the_points_lines_look_like(tmp_path, head):
    good = "{} 1 0 0 0 0 0 0 1 im{}.png"
    lines = [*head, good.format(1, 1), _PTS, "2 2 0 0 0 0 0 0 1 im2.png", _PTS, good.format(3, 3), _PTS,
             good.format(4, 4), _PTS]
    f = _images_txt(tmp_path, *lines)
    assert _message(lambda: CM._scan_images_txt(f)) == (
        f"{f}:{len(head) + 3}: quaternion QW QX QY QZ has norm 2, expected a unit quaternion (tolerance 0.001)")


@pytest.mark.parametrize("quat_t, norm", [("0.5 1 0 0 0 0 0", "1.11803"), ("0.6 0 0 0 0.8 0 0", "0.6")])
def test_colmap_scan_checks_the_four_quaternion_values(tmp_path, quat_t, norm):
    f = _images_txt(tmp_path, "# h", f"1 {quat_t} 1 a.png", "")
    assert _message(lambda: CM._scan_images_txt(f)) == (
        f"{f}:2: quaternion QW QX QY QZ has norm {norm}, expected a unit quaternion (tolerance 0.001)")


def test_colmap_scan_slow_path_messages_and_valid_irregular_files(tmp_path):
    # irregular (comments between images, blank POINTS2D lines): read line by line, and valid
    ok = ["# h", "1 0.6 0.8 0 0 3 4 5 1 a.png", "", "# between", "2 0 0.6 0.8 0 -1 -2 -3 2 b b.png", "1 2 -1",
          "3 1 0 0 0 7 8 9 1 c.png", "", "4 0 0 0 1 1 1 1 1 d.png", ""]
    assert CM._scan_images_txt(_images_txt(tmp_path, *ok)) is None
    assert CM._scan_images_txt(_images_txt(tmp_path, "# only", "# comments")) is None
    cases = [
        (["# h", "1 1 0 0", ""], f"2: expected 10 values ({_WHAT}), got 4"),
        (["# h", "", "1.5 1 0 0 0 0 0 0 1 a.png", ""], f"3: IMAGE_ID and CAMERA_ID must be integers ({_WHAT})"),
        (["1 1 0 0 0 0 0 0 x a.png", ""], f"1: IMAGE_ID and CAMERA_ID must be integers ({_WHAT})"),
        (["# h", "1 x 0 0 0 0 0 0 1 a.png", ""], f"2: 'x' is not a number (expected {_WHAT})"),
        (["# h", "", "1 1 0 0 0 0 y 0 1 a.png", ""], f"3: 'y' is not a number (expected {_WHAT})"),
        (["# h", "# g", "1 1 0 0 0 0 nan 0 1 a.png", ""], f"3: NaN or infinity in ({_WHAT})"),
        (["1 1 0 0 0 0 0 0 1 a.png", "", "2 1 0 0 0 inf 0 0 1 b.png", ""], f"3: NaN or infinity in ({_WHAT})"),
    ]
    for lines, msg in cases:
        f = _images_txt(tmp_path, *lines)
        assert _message(lambda f=f: CM._scan_images_txt(f)) == f"{f}:{msg}"


def test_colmap_model_folder_and_timestamps_from_names():
    assert CM.model_folder("m/images.txt") == (Path("m"), False)
    assert CM.model_folder("m/points3D.BIN") == (Path("m"), True)
    assert CM.model_folder("m/images") == (Path("m/images"), None)
    assert CM.model_folder("m/other.txt") == (Path("m/other.txt"), None)
    t = CM.timestamps_from_names(["a.png", "b.png"])
    assert t.dtype == np.float64 and t.tolist() == [0.0, 1.0]
    t = CM.timestamps_from_names(["x/3.png", "x/7.png"])
    assert t.dtype == np.float64 and t.tolist() == [3.0, 7.0]
    # 16 digits: nanoseconds; 15: a frame number
    assert CM.timestamps_from_names(["1234567890123456.png"]).tolist() == [1234567.0 + 890123456 * 1e-9]
    assert CM.timestamps_from_names(["123456789012345.png"]).tolist() == [123456789012345.0]
    assert CM.timestamps_from_names(["1305031098885999918.png"]).tolist() == [1305031098.0 + 885999918 * 1e-9]
    assert CM.timestamps_from_names(["a1.png", "b1.png"]).tolist() == [0.0, 1.0]  # not increasing: the index
    assert CM.timestamps_from_names(["f2.5.png", "f1.png"]).tolist() == [0.0, 1.0]


def test_colmap_sidecar_times_take_names_with_spaces(tmp_path):
    f = tmp_path / CM.TIMES_FILE
    f.write_text("# c\n1.5 my image.png\n2.5 b.png\n")
    t, lines = CM._sidecar_times(f, ["b.png", "my image.png"])
    assert t.tolist() == [2.5, 1.5] and lines.tolist() == [3, 2]


def _traj(t, names=None):
    n = len(t)
    return Trajectory.from_arrays(t, np.tile([1.0, 0, 0, 0], (n, 1)), np.arange(3.0 * n).reshape(n, 3), names=names)


def test_write_colmap_model_contents_and_errors(tmp_path, monkeypatch):
    m = tmp_path / "m"
    CM.write_colmap(m, _traj([0.0, 1.0], names=["b.png", "a.png"]))
    cams = [ln for ln in (m / "cameras.txt").read_text().splitlines() if not ln.startswith("#")]
    assert cams == ["1 SIMPLE_PINHOLE 640 480 500 320 240"]
    ims = [ln.split() for ln in (m / "images.txt").read_text().splitlines() if ln and not ln.startswith("#")]
    assert [(r[0], r[-1]) for r in ims] == [("1", "b.png"), ("2", "a.png")]
    side = (m / CM.TIMES_FILE).read_text()
    assert side == ("# posekit: image timestamps in seconds (COLMAP has none); TIMESTAMP IMAGE_NAME\n"
                    "0.0 b.png\n1.0 a.png\n")
    back = CM.read_colmap(m)
    assert back.names == ["b.png", "a.png"] and back.timestamps.tolist() == [0.0, 1.0]
    np.testing.assert_allclose(back.positions, [[0, 1, 2], [3, 4, 5]], atol=1e-12)
    # names out of name order every other frame: still a sidecar
    CM.write_colmap(m, _traj([0.0, 1.0, 2.0], names=["b.png", "a.png", "c.png"]))
    back = CM.read_colmap(m)
    assert back.names == ["b.png", "a.png", "c.png"] and back.timestamps.tolist() == [0.0, 1.0, 2.0]
    # binary over text: the text files go; text over binary: the binary files go
    CM.write_colmap(m, _traj([0.0, 1.0]), binary=True)
    assert (m / "images.bin").is_file()
    assert not list(m.glob("*.txt"))
    CM.write_colmap(m / "images.txt", _traj([0.0, 1.0]))
    assert not list(m.glob("*.bin")) and (m / "images.txt").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m"]  # no temporary folder left
    assert _message(lambda: CM.write_colmap(m, _traj([0.0, 1.0], names=["a", "a"]))) == \
        "trajectory.names: COLMAP needs unique image names"
    assert _message(lambda: CM.write_colmap(m, _traj([0.0, 5.0], names=["a\nb", "c"]))) == \
        "trajectory.names: a COLMAP image name cannot start or end with whitespace or hold a line break (frame 0: " \
        "'a\\nb')"
    # also where no sidecar is needed (times 0 and 1 in name order): the name would have split its images.txt line
    assert _message(lambda: CM.write_colmap(m, _traj([0.0, 1.0], names=["a\nb", "c"]))).startswith(
        "trajectory.names: a COLMAP image name cannot start or end with whitespace or hold a line break")
    assert _message(lambda: CM.write_colmap(m, _traj([0.0, 1.0], names=["a", "c\r"]))).endswith("(frame 1: 'c\\r')")
    msg = _message(lambda: CM.write_colmap(m, _traj([1.0, 1.0 + 4e-10])))
    assert msg.startswith("trajectory: frames 0 and 1 are 0.4 ns apart")
    assert "; a COLMAP (image names from the timestamps) file keeps" in msg
    CM.write_colmap(m, _traj([-1.0, 2.0]))
    assert CM.read_colmap(m).names == ["000000.png", "000001.png"]
    assert _message(lambda: CM.write_colmap(tmp_path / "no" / "m", _traj([0.0]))) == \
        f"{tmp_path / 'no' / 'm'}: parent folder {tmp_path / 'no'} does not exist"
    (tmp_path / "f").write_text("x")
    assert _message(lambda: CM.write_colmap(tmp_path / "f", _traj([0.0]))) == \
        f"{tmp_path / 'f'}: exists and is not a folder (a COLMAP model is a folder)"
    seen = _spy_mkdtemp(monkeypatch)
    CM.write_colmap(m, _traj([0.0]))
    assert seen == {"prefix": ".m.", "dir": tmp_path}


def test_read_colmap_errors_and_the_binary_model_beside_a_text_file(tmp_path):
    m = tmp_path / "m"
    CM.write_colmap(m, _traj([0.0, 1.0]), binary=True)
    (m / "images.txt").write_text("garbage\n")  # the binary model is read; the text file is not scanned
    np.testing.assert_allclose(CM.read_colmap(m).positions, [[0, 1, 2], [3, 4, 5]], atol=1e-12)
    e = tmp_path / "e"
    e.mkdir()
    (e / "cameras.txt").write_text("1 SIMPLE_PINHOLE 640 480 500 320 240\n")
    (e / "images.txt").write_text("")
    (e / "points3D.txt").write_text("")
    assert _message(lambda: CM.read_colmap(e)) == f"{e}: the COLMAP model has no posed images"
    (e / "cameras.txt").write_text("1 NOPE 640 480\n")
    msg = _message(lambda: CM.read_colmap(e))
    assert msg.startswith(f"{e}: not a readable COLMAP model (") and msg.endswith(")")
    inner = msg[len(f"{e}: not a readable COLMAP model ("):-1]
    assert inner not in ("None", "ValueError", "RuntimeError", "") and "\n" not in inner


def test_read_colmap_sidecar_duplicates_name_the_sidecar(tmp_path):
    m = tmp_path / "m"
    CM.write_colmap(m, _traj([0.0, 1.0], names=["b.png", "a.png"]))
    (m / CM.TIMES_FILE).write_text("5.0 b.png\n5.0 a.png\n")
    with pytest.warns(DuplicateTimestampsWarning, match="^" + re.escape(f"{m / CM.TIMES_FILE}: 1 line(s)")):
        tr = CM.read_colmap(m)
    assert tr.names == ["a.png"]  # the first in name order of the images that share the time


# ============================================================================================ ROS bags: direct walks
from posekit.io import ros  # noqa: E402


def _stamps(rng, n, t0=1_714_741_164):
    """Increasing stamps over many seconds, nanosecond parts in no order (so seconds and nanoseconds both count)."""
    return (t0 * 10**9 + np.cumsum(rng.integers(10**7, 3 * 10**8, n))).astype(np.int64)


def _bulk_plan(rng):
    """(topic, frame_id) per message: long runs of one layout, runs of two topics of one layout, and breaks."""
    plan = [("/a", "map")] * 150 + [("/a", "map"), ("/b", "odo")] * 60 + [("/c", "camera_link")]
    plan += [("/a", "map")] * 20 + [("/a", "mapx")] + [("/a", "map")] * 130 + [("/b", "odo")] * 9
    n = len(plan)
    ns = _stamps(rng, n)
    xyz = rng.normal(scale=3.0, size=(n, 3))
    q = Q.to_xyzw(Q.random(n, rng))
    return plan, ns, xyz, q


def _expected(plan, ns, xyz, q, topic):
    k = [i for i, (t, _) in enumerate(plan) if t == topic]
    return ns[k], xyz[k], q[k]


def _write_ros1_plan(path, plan, ns, xyz, q, compression=None, threshold=None):
    from rosbags.rosbag1 import Writer as W1
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    w = W1(path)
    if compression:
        w.set_compression(getattr(W1.CompressionFormat, compression))
    if threshold:
        w.chunk_threshold = threshold
    with w:
        conns = {t: w.add_connection(t, ros.POSE_STAMPED, typestore=store) for t in ("/a", "/b", "/c")}
        for i, (t, frame) in enumerate(plan):
            raw = ros.encode_pose_stamped_ros1(ns[i:i + 1], xyz[i:i + 1], q[i:i + 1], frame)[0]
            w.write(conns[t], int(ns[i]), raw)
    return path


@pytest.mark.parametrize("compression, threshold", [(None, None), ("LZ4", None), (None, 3000), ("BZ2", 5000)])
def test_ros1_direct_walk_reads_long_runs_in_bulk_exactly(tmp_path, compression, threshold):
    rng = np.random.default_rng(21)
    plan, ns, xyz, q = _bulk_plan(rng)
    path = _write_ros1_plan(tmp_path / "r.bag", plan, ns, xyz, q, compression, threshold)
    for topic in ("/a", "/b", "/c"):
        got = ros._bag1_pose_stamped(path, topic)
        assert got is not None, topic
        for x, y in zip(got, _expected(plan, ns, xyz, q, topic), strict=True):
            np.testing.assert_array_equal(x, y)
    tr = ros.read_bag(path, "/a")
    e_ns, e_xyz, e_q = _expected(plan, ns, xyz, q, "/a")
    np.testing.assert_array_equal(tr.extras["stamp_ns"], e_ns)
    np.testing.assert_array_equal(tr.positions, e_xyz)


def _write_mcap_plan(path, plan, ns, xyz, q, pad):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.LATEST)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {t: w.add_connection(t, ros.POSE_STAMPED, typestore=store) for t in ("/a", "/b", "/c")}
        for i, (t, frame) in enumerate(plan):
            raw = ros.encode_pose_stamped_cdr(ns[i:i + 1], xyz[i:i + 1], q[i:i + 1], frame * pad)[0]
            w.write(conns[t], int(ns[i]), raw)
    (f,) = path.glob("*.mcap")
    return f


@pytest.mark.parametrize("pad", [1, 700])  # 700: ~2 kB messages, over 1 MiB: more than one chunk
def test_mcap_direct_walk_reads_long_runs_in_bulk_exactly(tmp_path, pad):
    rng = np.random.default_rng(22)
    plan, ns, xyz, q = _bulk_plan(rng)
    if pad > 1:
        plan = plan + [("/a", "map")] * 300
        ns = np.r_[ns, ns[-1] + np.cumsum(rng.integers(10**7, 3 * 10**8, 300))]
        xyz = np.r_[xyz, rng.normal(size=(300, 3))]
        q = np.r_[q, Q.to_xyzw(Q.random(300, rng))]
    f = _write_mcap_plan(tmp_path / "m", plan, ns, xyz, q, pad)
    for topic in ("/a", "/b", "/c"):
        got = ros._mcap_pose_stamped([f], topic)
        assert got is not None, topic
        for x, y in zip(got, _expected(plan, ns, xyz, q, topic), strict=True):
            np.testing.assert_array_equal(x, y)
    tr = ros.read_bag(tmp_path / "m", "/b")
    np.testing.assert_array_equal(tr.extras["stamp_ns"], _expected(plan, ns, xyz, q, "/b")[0])
    with ros._open(tmp_path / "m") as bag:
        assert bag.mcap_files == [f]
    with ros._open(f) as bag:
        assert bag.mcap_files == [f]


# ============================================================================================ ROS bags: TF chains
from test_io_ros import _store, _transform, make_msg, write_bag_rosbags  # noqa: E402

_T0 = 1_714_741_164 * 10**9


def _zq(deg):
    h = np.deg2rad(deg) / 2
    return [0.0, 0.0, float(np.sin(h)), float(np.cos(h))]


def _tf_msgs(T, rows):
    """One TFMessage per (seconds, parent, child, xyz, q_xyzw) row."""
    return [T[ros.TF_MSGTYPE](transforms=[_transform(T, _T0 + int(round(s * 10**9)), p, c, xyz, q, False)])
            for s, p, c, xyz, q in rows]


def _chain_bag(tmp_path, extra=(), static=(), name="c"):
    T = _store(False).types
    rows = [(0, "map", "odom", [0, 0, 0], _zq(0)), (20, "map", "odom", [10, 10, 0], _zq(180)),
            (10, "map", "odom", [10, 0, 0], _zq(90)), (10, "map", "odom", [99, 99, 99], _zq(33)),  # repeated: ignored
            *[(s, "/odom", "/base", [1, 0, 0], _zq(0)) for s in (0, 5, 10, 15, 20, 25)], *extra]
    topics = {"/tf": (ros.TF_MSGTYPE, _tf_msgs(T, rows))}
    if static:
        topics["/tf_static"] = (ros.TF_MSGTYPE, _tf_msgs(T, static))
    return write_bag_rosbags(tmp_path / name, topics)


def test_tf_chain_known_answers_with_repeated_and_unordered_stamps(tmp_path):
    path = _chain_bag(tmp_path, static=[(3, "base", "cam", [0, 0, 2], _zq(0))])
    for name in ("/tf:map.base", "tf:/map./base"):
        tr = ros.read_bag(path, name)
        # sampled at base's stamps inside map->odom's range [0, 20] s, the ends included
        np.testing.assert_array_equal(tr.extras["stamp_ns"], _T0 + np.array([0, 5, 10, 15, 20]) * 10**9)
        # by hand: odom(t) + Rz(θ(t)) (1, 0, 0), θ slerped 0 -> 90 -> 180 degrees, odom's translation linear
        th = np.deg2rad([0, 45, 90, 135, 180])
        odom = np.array([[0, 0, 0], [5, 0, 0], [10, 0, 0], [10, 5, 0], [10, 10, 0]], dtype=float)
        np.testing.assert_allclose(tr.positions, odom + np.column_stack([np.cos(th), np.sin(th), 0 * th]),
                                   atol=1e-12)
        np.testing.assert_allclose(Q.angle_between(tr.quats, Q.from_rotvec(np.outer(th, [0, 0, 1]))), 0, atol=1e-7)
    cam = ros.read_bag(path, "/tf:map.cam")
    np.testing.assert_allclose(cam.positions[:, 2], 2.0, atol=1e-12)
    with pytest.warns(DuplicateTimestampsWarning):  # sampled at map->odom's stamps (the link nearest map): sorted
        up = ros.read_bag(path, "/tf:base.map", sort=True)  # inverted: base_from_map
    np.testing.assert_array_equal(up.extras["stamp_ns"], _T0 + np.array([0, 10, 20]) * 10**9)
    np.testing.assert_allclose(Pose(up.quats, up.positions).inverse().translation, tr.positions[[0, 2, 4]],
                               atol=1e-12)
    # a dynamic link with one transform: only the child's stamps equal to it
    one = _chain_bag(tmp_path, extra=[(10, "world", "map", [0, 0, 5], _zq(-90))], name="one")
    tr = ros.read_bag(one, "/tf:world.base")
    np.testing.assert_array_equal(tr.extras["stamp_ns"], [_T0 + 10 * 10**9])
    np.testing.assert_allclose(tr.positions, [[1, -10, 5]], atol=1e-12)  # Rz(-90) ((10, 0, 0) + Rz(90) (1, 0, 0))
    np.testing.assert_allclose(Q.angle_between(tr.quats, [1.0, 0, 0, 0]), 0, atol=1e-7)


def test_tf_chain_of_three_dynamic_links_keeps_the_common_range(tmp_path):
    # world -> map dynamic over [5, 15] s only: map -> odom's range [0, 20] must not widen it again
    path = _chain_bag(tmp_path, extra=[(5, "world", "map", [0, 0, 0], _zq(0)), (15, "world", "map", [0, 0, 0], _zq(0))])
    tr = ros.read_bag(path, "/tf:world.base")
    np.testing.assert_array_equal(tr.extras["stamp_ns"], _T0 + np.array([5, 10, 15]) * 10**9)


def test_tf_static_chain_is_one_pose_at_the_latest_stamp(tmp_path):
    path = _chain_bag(tmp_path, static=[(3, "base", "cam", [0, 0, 2], _zq(0)), (7, "cam", "lens", [1, 0, 0], _zq(0))])
    tr = ros.read_bag(path, "/tf:base.lens")
    np.testing.assert_array_equal(tr.extras["stamp_ns"], [_T0 + 7 * 10**9])
    np.testing.assert_allclose(tr.positions, [[1, 0, 2]], atol=1e-12)


def test_tf_chain_errors_name_the_transform(tmp_path):
    path = _chain_bag(tmp_path, extra=[(5, "odom", "base", [1, 0, 0], _zq(0))])  # base's stamp 5 s twice
    msg = _message(lambda: ros.read_bag(path, "/tf:map.base", duplicates="error", sort=True))
    assert msg.startswith(f"{path}:/tf[odom->base transform 6]: duplicate timestamp ")
    assert f"(also at {path}:/tf[odom->base transform 1])" in msg
    assert _message(lambda: ros.read_bag(path, "/tf:map.map")) == \
        f"{path}:/tf:map.map: a TF chain needs two different frames"
    bad = _chain_bag(tmp_path, extra=[(30, "odom", "base", [np.nan, 0, 0], _zq(0))], name="nan")
    assert _message(lambda: ros.read_bag(bad, "/tf:map.base")) == \
        f"{bad}:/tf[odom->base transform 6]: NaN or infinite translation"
    bad = _chain_bag(tmp_path, static=[(1, "base", "cam", [0, 0, 1], [0, 0, 0, 0])], name="zero")
    assert _message(lambda: ros.list_pose_topics(bad)) == (
        f"{bad}:/tf_static[base->cam transform 0]: quaternion has norm 0, expected a unit quaternion "
        "(tolerance 0.001)")
    path2 = _chain_bag(tmp_path, extra=[(1, "x", "y", [0, 0, 0], _zq(0))], name="two")
    assert _message(lambda: ros.read_bag(path2, "/tf:map.y")) == (
        f"{path2}:/tf:map.y: TF chain never connects: frames 'map' and 'y' are in separate TF trees (frames "
        "connected to 'map': base, map, odom)")
    assert _message(lambda: ros.read_bag(path2, "/tf:.y")) == \
        "topic: a TF chain is named TOPIC:PARENT.CHILD (e.g. /tf:map.base_link), got '/tf:.y'"
    assert _message(lambda: ros.read_bag(path2, "/tf:map.")) == \
        "topic: a TF chain is named TOPIC:PARENT.CHILD (e.g. /tf:map.base_link), got '/tf:map.'"
    # frames named with dots and colons: the chain splits at the first '.' after the first ':'
    dotted = _chain_bag(tmp_path, extra=[(5, "base", "cam.optical:1", [0, 0, 3], _zq(0))], name="dots")
    tr = ros.read_bag(dotted, "/tf:base.cam.optical:1")
    np.testing.assert_allclose(tr.positions, [[0, 0, 3]], atol=1e-12)


def test_tf_descendant_pairs_through_a_diamond_and_a_cycle(tmp_path):
    T = _store(False).types
    rows = [(1, "a", "b", [0, 0, 0], _zq(0)), (1, "a", "c", [0, 0, 0], _zq(0)), (1, "c", "d", [0, 0, 0], _zq(0)),
            (1, "b", "e", [0, 0, 0], _zq(0)), (1, "b", "d", [0, 0, 0], _zq(0)),
            (1, "p", "q", [0, 0, 0], _zq(0)), (1, "q", "r", [0, 0, 0], _zq(0)), (1, "r", "q", [0, 0, 0], _zq(0))]
    path = write_bag_rosbags(tmp_path / "g", {"/tf": (ros.TF_MSGTYPE, _tf_msgs(T, rows))})
    names = sorted(t.name for t in ros.list_pose_topics(path))
    assert names == sorted(f"/tf:{a}.{b}" for a, b in [
        ("a", "b"), ("a", "c"), ("a", "d"), ("a", "e"), ("b", "d"), ("b", "e"), ("c", "d"),
        ("p", "q"), ("p", "r"), ("q", "r"), ("r", "q")])


def test_read_bag_default_topic_is_the_one_tf_chain(tmp_path):
    T = _store(False).types
    rows = [(s, "odom", "base", [s, 0, 0], _zq(0)) for s in (1, 2, 3)]
    path = write_bag_rosbags(tmp_path / "d", {"/tf": (ros.TF_MSGTYPE, _tf_msgs(T, rows))})
    tr = ros.read_bag(path)
    np.testing.assert_array_equal(tr.positions[:, 0], [1, 2, 3])
    np.testing.assert_array_equal(tr.extras["stamp_ns"], _T0 + np.array([1, 2, 3]) * 10**9)
    rows = [(s, "odom", "base", [s, 0, 0], _zq(0)) for s in (3, 1, 2)]
    path = write_bag_rosbags(tmp_path / "e", {"/tf": (ros.TF_MSGTYPE, _tf_msgs(T, rows))})
    with pytest.raises(PosekitError, match=r"decreasing timestamp"):
        ros.read_bag(path)
    with pytest.warns(DuplicateTimestampsWarning):
        np.testing.assert_array_equal(ros.read_bag(path, sort=True).positions[:, 0], [1, 2, 3])
    with pytest.warns(DuplicateTimestampsWarning):
        np.testing.assert_array_equal(ros.read_bag(path, "/tf:odom.base", sort=True).positions[:, 0], [1, 2, 3])


# ==================================================================================== ROS bags: reading and writing
def _pose_bag(tmp_path, name, msgtype, rows, kind="sqlite3", covs=None, frame="map"):
    T = _store(kind == "ros1").types
    msgs = [make_msg(T, msgtype, int(ns), xyz, q, ros1=kind == "ros1", frame=frame,
                     cov=None if covs is None else covs[i], seq=i) for i, (ns, xyz, q) in enumerate(rows)]
    path = tmp_path / (name + (".bag" if kind == "ros1" else ""))
    return write_bag_rosbags(path, {"/p": (msgtype, msgs)}, kind)


def test_read_bag_topic_errors(tmp_path):
    T = _store(False).types
    msgs = [T["std_msgs/msg/String"](data="x")]
    path = write_bag_rosbags(tmp_path / "s", {"/s": ("std_msgs/msg/String", msgs)})
    for bad in ("", "/", 5):
        assert _message(lambda bad=bad: ros.read_bag(path, bad)) == \
            f"topic: expected a topic name such as '/pose', got {bad!r}"
    assert _message(lambda: ros.read_bag(path, "s")) == (
        f"{path}:/s: topic of type std_msgs/msg/String, which posekit does not read (it reads "
        "geometry_msgs/msg/PoseStamped, geometry_msgs/msg/PoseWithCovarianceStamped, "
        "geometry_msgs/msg/TransformStamped, nav_msgs/msg/Odometry, and TF chains /s:PARENT.CHILD for "
        "tf2_msgs/msg/TFMessage); the bag's pose topics: none")
    assert _message(lambda: ros.read_bag(path, "/nope")) == \
        f"{path}: no pose topic '/nope'; the bag's pose topics: none"
    assert _message(lambda: ros.read_bag(path)) == f"{path}: no pose topic with messages; the bag's pose topics: none"
    rows = [(_T0 + k * 10**9, [k, 0, 0], [0, 0, 0, 1]) for k in range(3)]
    chain = _chain_bag(tmp_path)
    assert _message(lambda: ros.read_bag(chain, "tf")) == (
        f"{chain}:/tf: a tf2_msgs/msg/TFMessage topic holds many transforms; name a chain /tf:PARENT.CHILD; the "
        "bag's pose topics: /tf:map.base (tf2_msgs/msg/TFMessage, 5 msgs), /tf:map.odom (tf2_msgs/msg/TFMessage, "
        "4 msgs), /tf:odom.base (tf2_msgs/msg/TFMessage, 6 msgs)")
    p2 = _pose_bag(tmp_path, "pp", ros.POSE_STAMPED, rows)
    assert _message(lambda: ros.read_bag(p2, "/q")) == \
        f"{p2}: no pose topic '/q'; the bag's pose topics: /p (geometry_msgs/msg/PoseStamped, 3 msgs)"
    np.testing.assert_array_equal(ros.read_bag(p2, "//p").positions[:, 0], [0, 1, 2])


@pytest.mark.parametrize("kind", ["mcap", "ros1", "sqlite3"])
@pytest.mark.parametrize("msgtype", [ros.POSE_STAMPED, ros.POSE_COV_STAMPED, ros.TRANSFORM_STAMPED])
def test_read_bag_exact_values_order_policy_and_position_errors(tmp_path, kind, msgtype):
    rng = np.random.default_rng(5)
    ns = _stamps(rng, 6)
    xyz = rng.normal(size=(6, 3))
    q = Q.to_xyzw(Q.random(6, rng))
    covs = None
    if msgtype == ros.POSE_COV_STAMPED:
        a = rng.normal(size=(6, 6, 6))
        covs = (a @ a.transpose(0, 2, 1)).reshape(6, 36)
    path = _pose_bag(tmp_path, "v", msgtype, list(zip(ns, xyz, q, strict=True)), kind, covs, frame="camera")
    tr = ros.read_bag(path, "/p")
    np.testing.assert_array_equal(tr.extras["stamp_ns"], ns)
    np.testing.assert_array_equal(tr.positions, xyz)
    np.testing.assert_allclose(Q.angle_between(tr.quats, Q.from_xyzw(q)), 0, atol=1e-7)
    if covs is not None:
        np.testing.assert_array_equal(tr.covariance, ros.ros_to_posekit_covariance(covs))
    # decreasing stamps: an error naming the message, or sorted on request
    order = [0, 2, 1, 3, 4, 5]
    path = _pose_bag(tmp_path, "d", msgtype, list(zip(ns[order], xyz[order], q[order], strict=True)), kind, covs)
    assert _message(lambda: ros.read_bag(path, "/p")).startswith(f"{path}:/p[2]: decreasing timestamp ")
    with pytest.warns(DuplicateTimestampsWarning, match="^" + re.escape(f"{path}:/p: sorted")):
        tr = ros.read_bag(path, "/p", sort=True)
    np.testing.assert_array_equal(tr.extras["stamp_ns"], ns)
    # repeated stamps: the first or the last row's exact stamp and pose
    rep = [0, 1, 1, 2]
    ns2 = ns[rep].copy()
    path = _pose_bag(tmp_path, "r", msgtype, list(zip(ns2, xyz[:4], q[:4], strict=True)), kind)
    with pytest.warns(DuplicateTimestampsWarning, match="^" + re.escape(f"{path}:/p: 1 ")):
        first = ros.read_bag(path, "/p")
    np.testing.assert_array_equal(first.positions, xyz[[0, 1, 3]])
    with pytest.warns(DuplicateTimestampsWarning):
        last = ros.read_bag(path, "/p", duplicates="last")
    np.testing.assert_array_equal(last.positions, xyz[[0, 2, 3]])
    np.testing.assert_array_equal(last.extras["stamp_ns"], ns[[0, 1, 2]])
    bad = xyz.copy()
    bad[3, 1] = np.nan
    bad[4, 0] = np.inf
    path = _pose_bag(tmp_path, "n", msgtype, list(zip(ns, bad, q, strict=True)), kind, covs)
    assert _message(lambda: ros.read_bag(path, "/p")) == \
        f"{path}:/p[3]: NaN or infinite position [{float(xyz[3, 0])!r}, nan, {float(xyz[3, 2])!r}]"


def test_read_bag_message_that_cannot_be_decoded(tmp_path):
    from rosbags.rosbag2 import Writer

    store = _store(False)
    T = store.types
    good = store.serialize_cdr(make_msg(T, ros.POSE_COV_STAMPED, _T0, [1, 2, 3], [0, 0, 0, 1]), ros.POSE_COV_STAMPED)
    path = tmp_path / "bad"
    with Writer(path, version=9) as w:
        c = w.add_connection("/p", ros.POSE_COV_STAMPED, typestore=store)
        w.write(c, 1, good)
        w.write(c, 2, good[:40])
    msg = _message(lambda: ros.read_bag(path, "/p"))
    assert msg.startswith(f"{path}:/p[1]: message 1 cannot be decoded as geometry_msgs/msg/PoseWithCovarianceStamped (")


def test_write_bag_errors_limits_and_cleanup(tmp_path, monkeypatch):
    q = np.tile([1.0, 0, 0, 0], (2, 1))
    tr = Trajectory.from_arrays([1.0, 2.0], q, np.zeros((2, 3)))
    for bad in ("", "/", "a b", 3):
        assert _message(lambda bad=bad: ros.write_bag(tmp_path / "x.mcap", tr, topic=bad)) == \
            f"topic: expected a ROS topic name such as '/camera/pose', got {bad!r}"
    assert _message(lambda: ros.write_bag(tmp_path / "x.mcap", tr, frame_id=1)) == \
        "frame_id: expected a string, got int"
    assert _message(lambda: ros.write_bag(tmp_path / "x.unknown", tr)) == (
        f"{tmp_path / 'x.unknown'}: cannot tell the bag kind from the suffix '.unknown' (use .mcap, .bag, or a path "
        "without suffix for a ROS 2 bag folder)")
    full = tmp_path / "full"
    full.mkdir()
    (full / "f").write_text("x")
    assert _message(lambda: ros.write_bag(full, tr)) == \
        f"{full}: folder exists and is not empty; a ROS 2 bag is written to a new or empty folder"
    (tmp_path / "plain").write_text("x")
    assert _message(lambda: ros.write_bag(tmp_path / "plain", tr)) == \
        f"{tmp_path / 'plain'}: exists and is not a folder; a ROS 2 bag folder is written to a new or empty folder"
    assert _message(lambda: ros.write_bag(tmp_path / "no" / "x.bag", tr)) == \
        f"{tmp_path / 'no' / 'x.bag'}: output folder {tmp_path / 'no'} does not exist"
    # stamps: [0, 2^32) s for ROS 1, [0, 2^31) s for ROS 2; 0 itself is a stamp
    zero = Trajectory.from_arrays([0.0], q[:1], np.zeros((1, 3)))
    for name in ("z.bag", "z.mcap"):
        assert ros.read_bag(ros.write_bag(tmp_path / name, zero)).extras["stamp_ns"].tolist() == [0]
    late = Trajectory.from_arrays([2.0**31 + 5], q[:1], np.zeros((1, 3)))
    assert ros.read_bag(ros.write_bag(tmp_path / "late.bag", late)).extras["stamp_ns"].tolist() == \
        [(2**31 + 5) * 10**9]
    # plain floats, not numpy 2's np.float64(...)
    v = "%s"
    assert re.fullmatch(r"trajectory: timestamps must lie in \[0, 2147483648\) s to be ROS stamps, got "
                        + v % "2147483653\\.0" + " \\.\\. " + v % "2147483653\\.0",
                        _message(lambda: ros.write_bag(tmp_path / "late.mcap", late)))
    edge = Trajectory.from_arrays([2.0**32], q[:1], np.zeros((1, 3)))
    assert re.fullmatch(r"trajectory: timestamps must lie in \[0, 4294967296\) s to be ROS stamps, got "
                        + v % "4294967296\\.0" + " \\.\\. " + v % "4294967296\\.0",
                        _message(lambda: ros.write_bag(tmp_path / "e.bag", edge)))
    neg = Trajectory.from_arrays([-1e-9, 1.0], q, np.zeros((2, 3)))
    assert _message(lambda: ros.write_bag(tmp_path / "n.bag", neg)).startswith(
        "trajectory: timestamps must lie in [0, 4294967296) s")
    # defaults: frame "world"; a relative path lands in the current folder; nothing else is left behind
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "w"
    out.mkdir()
    monkeypatch.chdir(out)
    assert ros.write_bag("rel.mcap", tr) == Path("rel.mcap")
    with ros._open(out / "rel.mcap") as bag:
        (conn,) = bag.connections
        raw = next(iter(bag.messages([conn])))[2]
        assert bag.deserialize(raw, ros.POSE_STAMPED).header.frame_id == "world"
        assert conn.topic == "/posekit/pose"
    ros.write_bag("folder", tr)
    assert sorted(p.name for p in out.iterdir()) == ["folder", "rel.mcap"]
    assert ros.read_bag(out / "folder").extras["stamp_ns"].tolist() == [10**9, 2 * 10**9]
    seen = _spy_mkdtemp(monkeypatch)
    ros.write_bag(out / "s.bag", tr)
    assert seen == {"prefix": ".s.bag.", "suffix": ".tmp", "dir": out}


# ============================================================================================ registry
from posekit.io import registry as R  # noqa: E402


def test_registry_option_and_stream_errors(tmp_path):
    tum, colmap = R.FORMATS["tum"], R.FORMATS["colmap"]
    f = tmp_path / "t.txt"
    f.write_text("1 0 0 0 0 0 0 1\n")
    assert _message(lambda: tum.read(f, topic="/x")) == \
        "format 'tum' takes no option 'topic' when reading (options: duplicates, sort)"
    tr = tum.read(f)
    msg = _message(lambda: tum.write(tmp_path / "u.txt", tr, binary=True, b=1))
    assert msg == "format 'tum' takes no option 'b', 'binary' when writing (options: none)"
    msg = _message(lambda: tum.parse("1 0 0 0 0 0 0 1\n", times="x"))
    assert msg == "format 'tum' takes no option 'times' when reading from a stream (options: duplicates, sort)"
    assert _message(lambda: tum.parse("")).startswith("<stdin>: no poses found")
    assert _message(lambda: colmap.parse("x", "in")) == \
        "in: format 'colmap' is not a text format and cannot be read from a stream"
    assert _message(lambda: colmap.format(tr)) == \
        "format 'colmap' is not a text format and cannot be written to a stream"
    assert _message(lambda: R.format_trajectory(tr, "rosbag")) == \
        "format 'rosbag' is a folder and cannot be written to a stream"
    assert R.format_trajectory(tr) == R.FORMATS["tum"].format(tr)
    with pytest.warns(DuplicateTimestampsWarning):
        back = tum.parse("2 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n", sort=True)
    assert back.timestamps.tolist() == [1.0, 2.0]
    with pytest.warns(DuplicateTimestampsWarning):
        assert R.parse_trajectory("2 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n", sort=True).timestamps.tolist() == [1.0, 2.0]
    assert _message(lambda: R.parse_trajectory("", path="p")) == (
        "p: no data lines; cannot tell the format (pass a format: tum, kitti, euroc, colmap, json, rosbag, "
        "nerfstudio, camera-path, gltf)")
    assert _message(lambda: R.sniff_text("1 2 3\n")) == (
        "<string>:1: cannot tell the format: 3 values on the first data line (8 = tum, 12 = kitti); pass a format: "
        "tum, kitti, euroc, colmap, json, rosbag, nerfstudio, camera-path, gltf")
    assert R.sniff_text("  \n {\"format\": 1}\n") == "json"
    assert R.parse_trajectory("1 0 0 0 0 0 0 1\n", "tum", path="p").timestamps.tolist() == [1.0]
    ro = R.Format(name="rox", description="d", reader=lambda p, **o: tr)
    assert _message(lambda: ro.write(tmp_path / "r", tr)) == \
        f"{tmp_path / 'r'}: format 'rox' cannot be written (read-only)"
    assert _message(lambda: R.check_format("nope")) == \
        "format: unknown format 'nope'; known: tum, kitti, euroc, colmap, json, rosbag, nerfstudio, camera-path, gltf"
    assert R.format_names() == ("tum", "kitti", "euroc", "colmap", "json", "rosbag", "nerfstudio", "camera-path",
                                "gltf")


def test_register_format_errors():
    assert _message(lambda: R.register_format("x")) == "register_format: expected a posekit.io.Format, got str"
    for name in ("Bad", "a b", "-ab"):
        assert _message(lambda name=name: R.register_format(R.Format(name=name, description="", reader="m:f"))) == \
            f"register_format: a format name is a lowercase identifier (hyphens allowed), got {name!r}"
    for s in ("x", ".X"):
        assert _message(lambda s=s: R.register_format(R.Format(name="zz", description="", reader="m:f",
                                                               suffixes=(s,)))) == \
            f"register_format: suffix {s!r} of 'zz' must be lowercase and start with '.'"
    assert "zz" not in R.FORMATS


def test_detect_format_by_suffix_folder_and_content(tmp_path):
    assert R.detect_format(tmp_path / "new.txt", for_writing=True) == "tum"
    assert R.detect_format(tmp_path / "NEW.TXT", for_writing=True) == "tum"
    assert R.detect_format(tmp_path / "model", for_writing=True) == "colmap"
    assert _message(lambda: R.detect_format(tmp_path / "a.xyz", for_writing=True)) == (
        f"{tmp_path / 'a.xyz'}: cannot tell the format from the extension '.xyz'; pass one of tum, kitti, euroc, "
        "colmap, json, rosbag, nerfstudio, camera-path, gltf")
    assert R.detect_format(tmp_path / "missing.txt") == "tum"
    assert _message(lambda: R.detect_format(tmp_path / "missing.xyz")) == f"{tmp_path / 'missing.xyz'}: no such file"
    k = tmp_path / "k.TXT"
    k.write_text("1 0 0 0 0 1 0 0 0 0 1 0\n")
    assert R.detect_format(k) == "kitti"
    odd = tmp_path / "odd.txt"
    odd.write_text("1 2 3\n")
    assert R.detect_format(odd) == "tum"  # a .txt the content does not tell: TUM
    e = tmp_path / "e.dat"
    e.write_text("#timestamp [ns], p_x [m]\n5,1,2,3,1,0,0,0\n")
    assert R.detect_format(e) == "euroc"
    u = tmp_path / "u.dat"
    u.write_text("1 2 3\n")
    assert _message(lambda: R.detect_format(u)).startswith(f"{u}:1: cannot tell the format: 3 values")
    assert R.detect_format(tmp_path) == "colmap"
    b = tmp_path / "b.dat"
    b.write_bytes(b"# \xff\xfe\n1 0 0 0 0 0 0 1\n")  # undecodable bytes are replaced, not an error
    assert R.detect_format(b) == "tum"


def test_a_stamp_past_the_int64_nanoseconds_is_read_as_float_seconds(tmp_path):
    """9999999999.5 s (year 2286) has no int64 nanosecond count: the reader keeps float seconds instead of
    failing (it raised a bare OverflowError)."""
    f = tmp_path / "late.tum"
    f.write_text("9999999999.5 0 0 0 0 0 0 1\n9999999999.75 0 0 0 0 0 0 1\n")
    tr = read_tum(f)
    assert tr.timestamps.tolist() == [9999999999.5, 9999999999.75]
    assert "stamp_ns" not in tr.extras
    assert C.ns_from_decimal_text(["9223372035.999999999"]) is not None  # the last whole second that fits
    assert C.ns_from_decimal_text(["9223372036.0"]) is None
