"""Shared pieces of the file readers and writers: atomic writes, line-numbered parse errors, quaternion checks."""

from __future__ import annotations

import contextlib
import itertools
import os
import tempfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._checks import first_non_increasing
from ..errors import PosekitError
from ..sync import STAMP_NS as _STAMP_NS
from ..sync import apply_stamp_policy

if TYPE_CHECKING:
    from ..trajectory import Trajectory

# A stored quaternion whose norm is off 1 by more than this is an error; within it, it is normalised.
QUAT_NORM_TOL = 1e-3


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename.

    A failure leaves no partial file and leaves an existing file at ``path`` untouched.
    """
    return atomic_write_bytes(path, text.encode("utf-8"))


def _umask() -> int:
    """The process's umask (Linux: from /proc, without changing it; else set-and-restore)."""
    with contextlib.suppress(OSError, ValueError):
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes | Iterable[bytes]) -> Path:
    """Binary twin of :func:`atomic_write_text`; ``data`` may also be an iterable of byte chunks, written one after
    the other (a long file need not be in memory at once).

    The new file gets the mode a plain ``open()`` would give (``0o666 & ~umask``); a replaced file keeps its mode;
    a symlink is followed (the link stays, its target is replaced). The temporary file is ``.NAME.*.tmp`` beside
    the target (:mod:`posekit.batch` clears one that a killed run left)."""
    target = Path(path)
    if target.is_symlink():
        target = target.resolve()
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise PosekitError(f"{target}: output folder {folder} does not exist")
    if target.is_dir():
        raise PosekitError(f"{target}: is a folder, expected a file path")
    try:
        mode = os.stat(target).st_mode & 0o7777
    except FileNotFoundError:
        mode = 0o666 & ~_umask()
    except OSError as exc:
        raise PosekitError(f"{target}: cannot write ({exc.strerror or exc})") from None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise PosekitError(f"{target}: cannot write in {folder} ({exc.strerror or exc})") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            if isinstance(data, (bytes, bytearray, memoryview)):
                fh.write(data)
            else:
                for chunk in data:
                    fh.write(chunk)
            os.fchmod(fh.fileno(), mode)
        os.replace(tmp, target)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise PosekitError(f"{target}: cannot write ({exc.strerror or exc})") from None
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return target


def read_text(path: str | os.PathLike[str]) -> str:
    """Read a text file, turning a missing or unreadable file into a PosekitError naming it."""
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise PosekitError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise PosekitError(f"{p}: is a folder, expected a file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise PosekitError(f"{p}: cannot be read as text ({exc})") from None


def at_lines(path: object, line_numbers: np.ndarray) -> Callable[[int], str]:
    """Where entry ``i`` of a table read from ``path`` came from: ``"path:LINE"``."""
    return lambda i: f"{path}:{int(line_numbers[i])}"


def check_unit_quats(q_wxyz: np.ndarray, where: Callable[[int], str]) -> np.ndarray:
    """Normalise ``(N, 4)`` quaternions read from a file; a norm off 1 by more than QUAT_NORM_TOL is an error
    that starts with ``where(i)`` (the file and line, or the entry) of the first bad one."""
    n = np.linalg.norm(q_wxyz, axis=-1)
    bad = np.flatnonzero(~(np.abs(n - 1.0) <= QUAT_NORM_TOL))
    if bad.size:
        i = int(bad[0])
        raise PosekitError(
            f"{where(i)}: quaternion has norm {n[i]:.6g}, expected a unit quaternion (tolerance {QUAT_NORM_TOL:g})"
        )
    return q_wxyz / n[:, None]


def stamped_trajectory(
    timestamps: np.ndarray,
    quats: np.ndarray,
    positions: np.ndarray,
    path: object,
    where: Callable[[int], str],
    duplicates: Any = "first",
    sort: bool = False,
    **per_frame: Any,
) -> Trajectory:
    """The Trajectory of rows read from ``path`` in file order, through the duplicate policy
    (:func:`posekit.sync.apply_stamp_policy`; ``where(i)`` names row ``i``, ``per_frame`` are its
    ``covariance`` / ``names`` / ``extras``)."""
    traj, _ = apply_stamp_policy(timestamps, quats, positions, duplicates=duplicates, sort=sort, source=str(path),
                                 where=where, **per_frame)
    return traj  # type: ignore[no-any-return]


def check_increasing(timestamps: np.ndarray, path: object, line_numbers: np.ndarray) -> None:
    """Duplicate or decreasing timestamps are an error naming the line."""
    hit = first_non_increasing(timestamps)
    if hit is not None:
        i, kind = hit
        raise PosekitError(
            f"{path}:{int(line_numbers[i])}: {kind} timestamp {timestamps[i].item()!r} "
            f"(previous {timestamps[i - 1].item()!r} on line {int(line_numbers[i - 1])}); timestamps must increase"
        )


def parse_numeric_texts(
    numbers: np.ndarray, texts: list[str], path: object, n_fields: int, what: str, sep: str | None = None
) -> np.ndarray:
    """:func:`parse_numeric_rows` of the lines of :func:`data_line_arrays` (the ``(number, text)`` pairs are only
    built when a line is bad and the slow pass has to find it)."""
    arr = None
    if texts:
        try:
            arr = np.loadtxt(texts, delimiter=sep, comments=None, ndmin=2, dtype=np.float64)
        except ValueError:
            arr = None
        if arr is not None and arr.shape != (len(texts), n_fields):
            arr = None
    if arr is None:
        return parse_numeric_rows(list(zip(numbers.tolist(), texts, strict=True)), path, n_fields, what, sep)
    finite = np.isfinite(arr).all(axis=1)
    if not finite.all():
        i = int(np.flatnonzero(~finite)[0])
        raise PosekitError(f"{path}:{int(numbers[i])}: NaN or infinity in ({what})")
    return arr


def parse_numeric_rows(
    lines: list[tuple[int, str]], path: object, n_fields: int, what: str, sep: str | None = None
) -> np.ndarray:
    """Parse ``(line_number, text)`` rows of exactly ``n_fields`` numbers each into a float64 array.

    A fast path hands the rows to ``numpy.loadtxt``; when that fails, a line-by-line pass finds the first bad
    line. Errors name the file, the line and what was expected.
    """
    arr = None
    if lines:
        try:
            arr = np.loadtxt([t for _, t in lines], delimiter=sep, comments=None, ndmin=2, dtype=np.float64)
        except ValueError:
            arr = None
        if arr is not None and arr.shape != (len(lines), n_fields):
            arr = None
    if arr is None:
        arr = _parse_rows_slow(lines, path, n_fields, what, sep)
    finite = np.isfinite(arr).all(axis=1)
    if not finite.all():
        i = int(np.flatnonzero(~finite)[0])
        raise PosekitError(f"{path}:{lines[i][0]}: NaN or infinity in ({what})")
    return arr


def _parse_rows_slow(
    lines: list[tuple[int, str]], path: object, n_fields: int, what: str, sep: str | None
) -> np.ndarray:
    rows = []
    for lineno, text in lines:
        parts = text.split(sep) if sep else text.split()
        if len(parts) != n_fields:
            raise PosekitError(f"{path}:{lineno}: expected {n_fields} values ({what}), got {len(parts)}")
        try:
            rows.append([float(p) for p in parts])
        except ValueError:
            bad = next(p for p in parts if not _is_float(p))
            raise PosekitError(f"{path}:{lineno}: {bad.strip()!r} is not a number (expected {what})") from None
    return np.array(rows, dtype=np.float64).reshape(-1, n_fields)


def data_lines(text: str, comment: str = "#") -> list[tuple[int, str]]:
    """``(line_number, text)`` of the non-blank lines not starting with ``comment`` (1-based numbers)."""
    return [(i, ln) for i, ln in enumerate(text.splitlines(), 1) if ln.strip() and not ln.lstrip().startswith(comment)]


def data_line_arrays(text: str, comment: str = "#") -> tuple[np.ndarray, list[str]]:
    """:func:`data_lines` as ``(line numbers (K,) int64, texts)``: the same lines, without a tuple and an int object
    per line (a long file's lines are then about half the memory)."""
    all_lines = text.splitlines()
    maybe = [i for i, ln in enumerate(all_lines) if not ln or ln[0] == comment or ln[0].isspace()]
    odd = {i for i in maybe if not all_lines[i].strip() or all_lines[i].lstrip().startswith(comment)}
    if not odd:  # every line is data: the common case
        return np.arange(1, len(all_lines) + 1, dtype=np.int64), all_lines
    drop = sorted(odd)
    number = np.delete(np.arange(1, len(all_lines) + 1, dtype=np.int64), drop)
    # the runs of data lines between the dropped ones, joined (list slices: no Python loop over every line)
    starts, stops = [0, *(i + 1 for i in drop)], [*drop, len(all_lines)]
    texts = list(itertools.chain.from_iterable(all_lines[a:b] for a, b in zip(starts, stops, strict=True)))
    return number, texts


ROWS_PER_CHUNK = 65536  # long files are formatted and written this many rows at a time


def format_rows(data: np.ndarray, fmts: list[str], sep: str = " ") -> str:
    """Rows of ``data`` ``(N, K)`` as text lines with one printf format per column (fast: one ``%`` call)."""
    return "".join(format_row_chunks(data, fmts, sep))


def format_row_chunks(data: np.ndarray, fmts: list[str], sep: str = " ") -> Iterator[str]:
    """:func:`format_rows` of ``ROWS_PER_CHUNK`` rows at a time: the text of a long file in pieces, so that writing
    it needs memory for one piece (one ``%`` call formats each)."""
    data = np.asarray(data, dtype=np.float64)
    row = sep.join(fmts) + "\n"
    for a in range(0, data.shape[0], ROWS_PER_CHUNK):
        part = data[a : a + ROWS_PER_CHUNK]
        yield (row * part.shape[0]) % tuple(part.ravel().tolist())


def check_rotation_matrices(R: np.ndarray, path: object, line_numbers: np.ndarray, tol: float = 1e-3) -> None:
    """Rotation matrices ``(N, 3, 3)`` read from a file: ``max |RᵀR − I| <= tol`` and ``det > 0``, else an error."""
    err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).reshape(len(R), -1).max(axis=1)
    det = np.linalg.det(R)
    bad = np.flatnonzero(~((err <= tol) & (det > 0)))
    if bad.size:
        i = int(bad[0])
        raise PosekitError(
            f"{path}:{int(line_numbers[i])}: rotation part is not a rotation matrix "
            f"(max |RᵀR − I| = {err[i]:.3g}, tolerance {tol:g}; det = {det[i]:.6g})"
        )


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def check_time_resolution(
    timestamps: np.ndarray,
    fmt: str,
    names: list[str] | None = None,
    written: Callable[[np.ndarray], np.ndarray] | None = None,
) -> None:
    """Refuse timestamps that a text file (which keeps them to 1 ns) cannot keep apart.

    Consecutive timestamps less than 1 ns apart, or (only pairs under 2 ns apart can) written as the same text,
    would give a file with repeated timestamps that does not read back. ``written(i)`` gives the values the
    ``fmt`` file holds for frames ``i`` (default: ``"%.9f"`` of the seconds, the TUM / KITTI-times text). The
    error names both frames (with their names when given), their times and their distance.
    """
    t = np.asarray(timestamps, dtype=np.float64)
    if t.shape[0] < 2:
        return
    gap = np.diff(t)
    idx = np.flatnonzero(gap < 2e-9) + 1
    if not idx.size:
        return
    if written is None:
        written = lambda i: np.array([f"{v:.9f}" for v in t[i].tolist()])  # noqa: E731
    bad = idx[(gap[idx - 1] < 1e-9) | (written(idx) == written(idx - 1))]
    if bad.size:
        i = int(bad[0])

        def frame(k: int) -> str:
            return f"{k}" + (f" ({names[k]!r})" if names is not None else "")

        raise PosekitError(
            f"trajectory: frames {frame(i - 1)} and {frame(i)} are {(t[i] - t[i - 1]) * 1e9:.3g} ns apart "
            f"(t = {float(t[i - 1])!r} and {float(t[i])!r} s); a {fmt} file keeps timestamps to 1 ns and could not "
            f"tell them apart when read back ({bad.size} such pair(s)). Drop or merge one of them, or write posekit "
            "JSON (lossless)"
        )



# ---------------------------------------------------------------------------------------------- exact stamps
# A float64 second count near 1.7e9 s resolves only about 0.24 µs; readers of files whose stamps are exact
# nanoseconds (bags, and TUM text with nine decimals) keep them in extras[STAMP_NS] (int64), and writers that can
# print nanoseconds use them, so bag -> TUM -> bag keeps every stamp to the nanosecond.
STAMP_NS = _STAMP_NS
_NS_SECONDS_MAX = (2**63 - 1) // 10**9  # 9223372036 s: the last whole second int64 nanoseconds hold
EXACT_BELOW = _EXACT_BELOW = 2.0**22  # seconds: below this a float64 second count is exact to well under 1 ns


def stamp_seconds(ns: np.ndarray) -> np.ndarray:
    """``sec + nanosec · 1e-9`` (as evo computes it) from integer nanoseconds ``(N,)``."""
    sec, nsec = np.divmod(np.asarray(ns, dtype=np.int64), 10**9)
    return sec.astype(np.float64) + nsec.astype(np.float64) * 1e-9


def exact_stamps_ns(timestamps: np.ndarray, extras: Any) -> np.ndarray | None:
    """The frames' integer nanoseconds from ``extras[STAMP_NS]`` when it is there and agrees with ``timestamps``
    (seconds) to 1 µs; else None (the extras are stale, or absent)."""
    ex = extras.get(STAMP_NS) if extras else None
    t = np.asarray(timestamps, dtype=np.float64)
    if ex is None or not np.issubdtype(ex.dtype, np.integer) or ex.shape != t.shape:
        return None
    ns = ex.astype(np.int64)
    return ns if bool(np.all(np.abs(stamp_seconds(ns) - t) <= 1e-6)) else None


def ns_from_decimal_text(tokens: list[str]) -> np.ndarray | None:
    """Exact integer nanoseconds of decimal second counts such as ``"1305031098.885999918"`` (at most nine
    decimals, no exponent); None when one of them is not of that form or the values are small enough for float64
    seconds to be exact (then nothing needs keeping)."""
    out = np.empty(len(tokens), dtype=np.int64)
    big = False
    for i, tok in enumerate(tokens):
        whole, dot, frac = tok.strip().partition(".")
        neg = whole.startswith("-")
        digits = whole[1:] if neg or whole.startswith("+") else whole
        if not digits.isdigit() or (dot and not (frac.isdigit() and len(frac) <= 9)) or len(digits) > 10:
            return None
        if int(digits) >= _NS_SECONDS_MAX:  # int64 nanoseconds end in the year 2262: keep float seconds
            return None
        value = int(digits) * 10**9 + (int(frac.ljust(9, "0")) if frac else 0)
        out[i] = -value if neg else value
        big = big or int(digits) >= _EXACT_BELOW
    return out if big else None


def format_stamps(timestamps: np.ndarray, extras: Any) -> list[str] | None:
    """``"%.9f"`` texts of the frames' stamps printed from their exact nanoseconds (:func:`exact_stamps_ns`), or
    None when there are none (print the float seconds)."""
    ns = exact_stamps_ns(timestamps, extras)
    if ns is None:
        return None
    return ns_texts(ns)


def ns_texts(ns: np.ndarray) -> list[str]:
    """``"%.9f"`` texts of integer nanoseconds ``(N,)``, exactly."""
    sec, nsec = np.divmod(ns, 10**9)
    return [f"{s}.{n:09d}" if s >= 0 else f"-{-(s * 10**9 + n) // 10**9}.{-(s * 10**9 + n) % 10**9:09d}"
            for s, n in zip(sec.tolist(), nsec.tolist(), strict=True)]


# ---------------------------------------------------------------------------------------------- compiled text
# Long text tables are parsed and printed by the numba kernels of posekit.io._text_kernels; a text shorter than
# these is handled by the Python path above (the same results, and no kernel to compile or load for a small file).
# The kernels take only plain text (ASCII, "\n" or "\r\n" line ends, decimal numbers, "#" comments): on anything
# else the readers run the Python path, whose checks and messages are the reference.
KERNEL_MIN_BYTES = 1 << 20
KERNEL_MIN_ROWS = 10_000

_FORMAT_CODES = {"%.9f": 0, "%.12f": 1, "%.12g": 2, "%d": 3}


def read_bytes(path: str | os.PathLike[str]) -> np.ndarray:
    """The bytes of a file as a uint8 array followed by one 0 byte (the end mark :func:`parse_table` wants),
    read straight into the array (no copy, no zero fill); a missing or unreadable file is a PosekitError naming
    it (as :func:`read_text`)."""
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            buf = np.empty(size + 1, dtype=np.uint8)
            view = buf.data
            got = 0
            while got < size:
                n = fh.readinto(view[got:size])
                if not n:
                    break
                got += n
            rest = fh.read()  # a file that grew while it was read
            view.release()
    except FileNotFoundError:
        raise PosekitError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise PosekitError(f"{p}: is a folder, expected a file") from None
    except OSError as exc:
        raise PosekitError(f"{p}: cannot be read as text ({exc})") from None
    if rest or got < size:
        return np.frombuffer(buf[:got].tobytes() + rest + b"\0", dtype=np.uint8)
    buf[size] = 0
    return buf


def text_bytes(text: str) -> np.ndarray:
    """``text`` as :func:`read_bytes` gives a file (UTF-8, then one 0 byte)."""
    return np.frombuffer(text.encode("utf-8", errors="surrogateescape") + b"\0", dtype=np.uint8)


def parse_table(
    data: np.ndarray, n_fields: int, sep: str | None = None, first: str = "float", force: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None] | None:
    """Parse the data lines of ``data`` (:func:`read_bytes`) with the compiled kernel: ``(line_numbers (K,)
    int64, values (K, n_fields) float64, ns)``, or None when the text is short (under :data:`KERNEL_MIN_BYTES`,
    unless ``force``) or not plain (then the caller runs its Python path, which gives the same result or names
    the bad line).

    ``sep``: one separator character (None: spaces and tabs); ``n_fields``: numbers per line (-1: as many as the
    first data line has). ``first``: ``"float"``; ``"int"`` (the first column is an integer, e.g. EuRoC
    nanoseconds: ``ns`` is it as int64, and the values hold it as a float); ``"stamp"`` (``ns`` is
    :func:`ns_from_decimal_text` of the first column: exact nanoseconds of stamps at Unix-time scale, else None).
    """
    if len(data) - 1 < KERNEL_MIN_BYTES and not force:
        return None
    from . import _text_kernels as TK

    sep_byte = 0 if sep is None else ord(sep)
    if n_fields < 0:
        found = _first_line_fields(data, sep)
        if found is None:
            return None
        n_fields = found
    kind = {"float": TK.FIRST_FLOAT, "int": TK.FIRST_INT, "stamp": TK.FIRST_STAMP}[first]
    buf = data
    if buf.dtype != np.uint8 or buf.ndim != 1 or buf.shape[0] == 0 or buf[-1] != 0:
        raise ValueError("parse_table: data must end with a 0 byte (read_bytes / text_bytes)")
    # room for every line that could hold n_fields numbers (untouched rows cost no memory)
    rows = (len(data) - 1) // (2 * n_fields) + 2
    vals = np.empty((rows, n_fields), dtype=np.float64)
    linenos = np.empty(rows, dtype=np.int64)
    ns = np.empty(rows if kind != TK.FIRST_FLOAT else 0, dtype=np.int64)
    slow = np.empty((1024, 4), dtype=np.int64)
    status, n, nslow, ns_ok, big = TK.parse_table(buf, sep_byte, kind, vals, linenos, ns, slow)
    if status == 2:  # more tokens for Python than room: once more with room for all
        slow = np.empty((rows * n_fields, 4), dtype=np.int64)
        status, n, nslow, ns_ok, big = TK.parse_table(buf, sep_byte, kind, vals, linenos, ns, slow)
    if status != 0:
        return None
    vals, linenos = vals[:n], linenos[:n]
    if nslow:
        for r, c, a, b in slow[:nslow].tolist():
            vals[r, c] = float(buf[a:b].tobytes())
        if not np.isfinite(vals[slow[:nslow, 0], slow[:nslow, 1]]).all():
            return None  # the Python path names the line
    ns_out: np.ndarray | None = None
    if kind == TK.FIRST_INT:
        ns_out = ns[:n]
    elif kind == TK.FIRST_STAMP and ns_ok and big:
        ns_out = ns[:n]
    return linenos, vals, ns_out


def _first_line_fields(data: np.ndarray, sep: str | None) -> int | None:
    """Fields of the first data line of ``data`` (from its first 64 KiB), or None when there is none there."""
    head = data[:65536].tobytes().decode("ascii", errors="replace").split("\n")
    for ln in head[:-1] if len(data) > 65536 else head:
        s = ln.strip(" \t\r\0")
        if s and not s.startswith("#"):
            return len(s.split(sep)) if sep is not None else len(s.split())
    return None


def format_table_chunks(
    data: np.ndarray, fmts: list[str], sep: str = " ", ns: np.ndarray | None = None, ns_as: str = "int"
) -> Iterator[bytes]:
    """The bytes of :func:`format_row_chunks` (``"%.9f"``, ``"%.12f"``, ``"%.12g"``, ``"%d"`` columns) of
    ``data`` ``(N, K)``, :data:`ROWS_PER_CHUNK` rows a piece, each row led by ``ns[i]`` (integer nanoseconds)
    when given: ``ns_as="int"`` its decimal digits (EuRoC), ``"seconds"`` the seconds to nine decimals
    (:func:`ns_texts`, TUM). Printed by the compiled kernel, which rounds exactly as Python's ``%`` (the same
    bytes); the rare rows it does not cover (non-finite, huge or tiny values) are printed by ``%``."""
    from . import _text_kernels as TK

    data = np.ascontiguousarray(data, dtype=np.float64)
    n, k = data.shape
    codes = np.array([_FORMAT_CODES[f] for f in fmts], dtype=np.int64)
    lead = TK.LEAD_NONE if ns is None else (TK.LEAD_INT if ns_as == "int" else TK.LEAD_NS_SECONDS)
    ns_arr = np.zeros(0, dtype=np.int64) if ns is None else np.ascontiguousarray(ns, dtype=np.int64)
    step = ROWS_PER_CHUNK
    out = np.empty(min(n, step) * (k + 1) * TK.CELL_BYTES + 1, dtype=np.uint8)
    row_end = np.empty(min(n, step), dtype=np.int64)
    row_fmt = sep.join(fmts) + "\n"
    for a in range(0, n, step):
        part = data[a : a + step]
        m = part.shape[0]
        nbad = TK.format_table(part, codes, ord(sep), ns_arr[a : a + m] if ns is not None else ns_arr, lead, out,
                               row_end[:m])
        if not nbad:
            yield out[: row_end[m - 1]].tobytes()
            continue
        pieces, prev = [], 0
        ends = row_end[:m]
        bad = np.flatnonzero(np.diff(ends, prepend=0) == 0)
        for i in bad.tolist():
            pieces.append(out[prev : ends[i]].tobytes())
            prev = int(ends[i])
            text = row_fmt % tuple(part[i].tolist())
            if ns is not None:
                v = int(ns_arr[a + i])
                text = (str(v) if ns_as == "int" else ns_texts(np.array([v], dtype=np.int64))[0]) + sep + text
            pieces.append(text.encode("ascii"))
        pieces.append(out[prev : ends[m - 1]].tobytes())
        yield b"".join(pieces)
