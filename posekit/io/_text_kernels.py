"""Compiled parsing and formatting of the text trajectory formats (TUM, EuRoC, KITTI, times files).

Internal to :mod:`posekit.io`. Two kernels:

* :func:`parse_table` reads numbers off a byte buffer, line by line, exactly as :func:`float` would (correctly
  rounded: Clinger's fast path for up to 2^53 with a power of ten up to 1e22, else a candidate double checked
  against its neighbours' midpoints in 128-bit integer arithmetic; a token beyond both is handed back to Python).
  It accepts only a strict, plain layout (ASCII, ``\\n`` or ``\\r\\n`` line ends, space / tab / one separator byte,
  ``#`` comments, decimal numbers); on anything else it gives up (status != 0) and the caller runs the slow
  line-by-line reader, whose checks and error messages are the reference. So the fast path never has an error
  message of its own.
* :func:`format_table` prints rows with the printf formats the writers use (``%.9f``, ``%.12f``, ``%.12g``,
  ``%d``, integer nanoseconds, nanoseconds as ``S.NNNNNNNNN`` seconds), correctly rounded with ties to even on the
  exact binary value, as Python's ``%`` does (Dekker's exact product ``x · 10^n = p + e`` in two doubles; 128-bit
  integers where 10^n is beyond 1e22), so the bytes are those of ``%``. A row
  with a value it does not cover (non-finite, beyond 2^63, ``%.12g`` of |x| below 1e-16 or from 1e12) is left
  out and flagged; the caller prints that row with ``%``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .._batch import jit

# The helpers are compiled with the kernel that calls them (not cached on their own: the two cached kernels hold
# their copies), and those that take arrays are inlined by numba itself: measured, the printer ran 3-5x slower with
# helpers called per value.
_inner = nb.njit(cache=False, nogil=True, fastmath=False, error_model="numpy")
# helpers that take arrays are inlined by numba itself (a call would count references on every array, per value)
_inline = nb.njit(cache=False, nogil=True, fastmath=False, error_model="numpy", inline="always")

# format codes of format_table's columns
F9 = 0  # "%.9f"
F12 = 1  # "%.12f"
G12 = 2  # "%.12g"
D = 3  # "%d" (of a float: truncated toward zero)
# the leading column of format_table (from the int64 ``ns`` argument)
LEAD_NONE = 0
LEAD_INT = 1  # "%d" of the nanoseconds (EuRoC)
LEAD_NS_SECONDS = 2  # "S.NNNNNNNNN" seconds of the nanoseconds (TUM, exact stamps)

# first-column kinds of parse_table
FIRST_FLOAT = 0
FIRST_INT = 1  # a plain integer (EuRoC nanoseconds): int64, also stored (as float) in the values
FIRST_STAMP = 2  # a float; its nanoseconds too when it reads as "[+-]D{1,10}[.D{1,9}]"

CELL_BYTES = 34  # widest cell format_table writes ("-" + 19 digits + "." + 12 decimals), plus a separator

_M32 = np.uint64(0xFFFFFFFF)
_U0 = np.uint64(0)
_U1 = np.uint64(1)
_U32 = np.uint64(32)
_TWO63 = np.uint64(1) << np.uint64(63)
_NS_SECONDS_MAX = (2**63 - 1) // 10**9
_EXACT_BELOW_S = 2**22


# ------------------------------------------------------------------------------------------ 128-bit helpers
@_inner
def _mul64(a, b):
    """Full product of two uint64: (hi, lo)."""
    a_lo, a_hi = a & _M32, a >> _U32
    b_lo, b_hi = b & _M32, b >> _U32
    p0 = a_lo * b_lo
    p1 = a_lo * b_hi
    p2 = a_hi * b_lo
    p3 = a_hi * b_hi
    mid = (p0 >> _U32) + (p1 & _M32) + (p2 & _M32)
    lo = (mid << _U32) | (p0 & _M32)
    hi = p3 + (p1 >> _U32) + (p2 >> _U32) + (mid >> _U32)
    return hi, lo


@_inner
def _shl(hi, lo, s):
    """(hi, lo) << s for 0 <= s < 128 (bits beyond 128 are lost)."""
    if s == 0:
        return hi, lo
    if s >= 64:
        return lo << np.uint64(s - 64), _U0
    us = np.uint64(s)
    return (hi << us) | (lo >> np.uint64(64 - s)), lo << us


@_inner
def _shr(hi, lo, s):
    """(hi, lo) >> s for 0 <= s < 128."""
    if s == 0:
        return hi, lo
    if s >= 64:
        return _U0, hi >> np.uint64(s - 64)
    us = np.uint64(s)
    return hi >> us, (lo >> us) | (hi << np.uint64(64 - s))


@_inner
def _bitlen64(x):
    """Bits of a uint64 (0 for 0): a binary search."""
    n = 0
    for s in (32, 16, 8, 4, 2, 1):
        if x >= (_U1 << np.uint64(s)):
            x >>= np.uint64(s)
            n += s
    return n + (1 if x != _U0 else 0)


@_inner
def _bitlen(hi, lo):
    return 64 + _bitlen64(hi) if hi != _U0 else _bitlen64(lo)


@_inner
def _cmp(ahi, alo, bhi, blo):
    if ahi != bhi:
        return 1 if ahi > bhi else -1
    if alo != blo:
        return 1 if alo > blo else -1
    return 0


@_inner
def _sub(ahi, alo, bhi, blo):
    """(a - b) mod 2^128."""
    lo = alo - blo
    borrow = _U1 if alo < blo else _U0
    return ahi - bhi - borrow, lo


@_inner
def _mant_exp(a):
    """A positive finite double as M * 2^E with M a 53-bit integer (subnormals: M smaller)."""
    fm, fe = math.frexp(a)
    return np.uint64(fm * 9007199254740992.0), fe - 53


@_inline
def _round_scaled(a, n):
    """round-half-even(a * 10^n) for a finite a >= 0 and 0 <= n <= 27, exactly; -1 when it is 2^63 or more."""
    if a == 0.0:
        return 0
    m, e = _mant_exp(a)
    p5 = np.uint64(1)
    for _ in range(n):
        p5 *= np.uint64(5)
    hi, lo = _mul64(m, p5)
    s = -(e + n)  # a * 10^n = m * 5^n * 2^-s
    if s <= 0:
        if _bitlen(hi, lo) - s > 63:
            return -1
        hi, lo = _shl(hi, lo, -s)
        return np.int64(lo)
    if s >= 128:
        return 0  # m * 5^n < 2^117: the value is below 1/2
    qhi, qlo = _shr(hi, lo, s)
    bhi, blo = _shl(qhi, qlo, s)
    rhi, rlo = _sub(hi, lo, bhi, blo)  # remainder
    hhi, hlo = _shl(_U0, _U1, s - 1)  # one half
    c = _cmp(rhi, rlo, hhi, hlo)
    if c > 0 or (c == 0 and (qlo & _U1) == _U1):
        qlo += _U1
        if qlo == _U0:
            qhi += _U1
    if qhi != _U0 or qlo >= _TWO63:
        return -1
    return np.int64(qlo)


@_inner
def _tables():
    """(10^k float64 for k <= 22, their Veltkamp halves hi / lo, 5^k uint64 for k <= 27, 10^k int64 for k <= 18),
    built once per kernel call. The printer hands the entries it needs to its helpers as scalars: helpers that
    took these arrays (or module-global ones) per value measured 3-5x slower."""
    p10 = np.empty(23, dtype=np.float64)
    hi = np.empty(23, dtype=np.float64)
    lo = np.empty(23, dtype=np.float64)
    v = 1.0
    for k in range(23):
        p10[k] = v  # exact: 10^k fits 53 bits for k <= 22
        c = 134217729.0 * v
        hi[k] = c - (c - v)
        lo[k] = v - hi[k]
        v *= 10.0
    pow5 = np.empty(28, dtype=np.uint64)
    u = np.uint64(1)
    for k in range(28):
        pow5[k] = u
        u *= np.uint64(5)
    pow10i = np.empty(19, dtype=np.int64)
    w = np.int64(1)
    for k in range(19):
        pow10i[k] = w
        w *= 10
    return p10, hi, lo, pow5, pow10i


@_inline
def _pow10(n):
    """10.0^n for 0 <= n <= 22, exactly (binary powering: every factor and product is an exact power of ten)."""
    pw = 1.0
    b = 10.0
    k = n
    while k > 0:
        if k & 1:
            pw *= b
        b *= b
        k >>= 1
    return pw


@_inline
def _round_dd(a, scale, bh, bl):
    """round-half-even(a * scale) for ``scale`` = 10^n (n <= 22; ``bh + bl`` its Veltkamp halves), 0 <= a and
    a * scale < 2^52, exactly: Dekker's product gives a * scale = p + e exactly (two doubles), and the fraction of
    p, with e, decides (IEEE arithmetic, no fused multiply-add: numba leaves fastmath off). Scalars only: no array
    in the hot path."""
    if a < 1e-200:
        return np.int64(0)
    p = a * scale
    c = 134217729.0 * a
    ah = c - (c - a)
    al = a - ah
    e = ((ah * bh - p) + ah * bl + al * bh) + al * bl
    r0 = math.floor(p)
    r = np.int64(r0)
    d = p - r0  # exact, in [0, 1)
    # the sign of (d - 1/2) + e is that of the exact value's distance from r0 + 1/2: d - 1/2 is exact for d >= 1/4
    # (Sterbenz), and below 1/4 both it and the sum are clearly negative (|e| <= ulp(p) / 2 <= 2^-12 here).
    # No branches on the digits (random data would mispredict them).
    t = (d - 0.5) + e
    up = (t > 0.0) | ((t == 0.0) & ((r & 1) == 1))
    return r + np.int64(up)


# ------------------------------------------------------------------------------------------ formatting
@_inline
def _put_digits(out, end, u, width):
    """The ``width`` last decimal digits of u (uint64), zero padded, ending before out[end]: two at a time, by
    unsigned division by constants (multiplications; signed floor division is not)."""
    k = end
    while width >= 2:
        r = u % np.uint64(100)
        u //= np.uint64(100)
        out[k - 1] = np.uint8(48) + np.uint8(r % np.uint64(10))
        out[k - 2] = np.uint8(48) + np.uint8(r // np.uint64(10))
        k -= 2
        width -= 2
    if width == 1:
        out[k - 1] = np.uint8(48) + np.uint8(u % np.uint64(10))


@_inline
def _put_uint(out, pos, v):
    """Decimal digits of v >= 0 (int64) at out[pos:]; returns the new position."""
    u = np.uint64(v)
    n = 1
    t = u
    while t >= np.uint64(10):
        t //= np.uint64(10)
        n += 1
    _put_digits(out, pos + n, u, n)
    return pos + n


@_inline
def _put_padded(out, pos, v, width):
    """v >= 0 (int64) as exactly ``width`` digits (zero padded; v < 10^width)."""
    u = np.uint64(v)
    if width > 8:  # two independent halves: shorter chains of dependent divisions
        _put_digits(out, pos + width, u % np.uint64(10000), 4)
        _put_digits(out, pos + width - 4, u // np.uint64(10000), width - 4)
    else:
        _put_digits(out, pos + width, u, width)
    return pos + width


@_inline
def _put_fixed(out, pos, x, prec, scale, bh, bl):
    """'%.{prec}f' % x at out[pos:]; -1 when not covered (non-finite, |x| >= 2^63)."""
    if not (abs(x) < 9.2e18):
        return -1
    out[pos] = 45  # a minus sign, kept when x is negative (-0.0 too): no branch on the sign
    pos += np.int64(math.copysign(1.0, x) < 0.0)
    x = abs(x)
    w = math.floor(x)
    fr = _round_dd(x - w, scale, bh, bl)
    wi = np.int64(w)
    if fr == np.int64(scale):
        wi += 1
        fr = 0
    pos = _put_uint(out, pos, wi)
    out[pos] = 46
    return _put_padded(out, pos + 1, fr, prec)


@_inline
def _put_g12(out, pos, x, digits):
    """'%.12g' % x at out[pos:] (``digits``: 12 bytes of scratch); -1 when not covered (non-finite, |x| < 1e-16
    but not 0, |x| >= 1e12)."""
    if not (abs(x) < 1e300):
        return -1
    neg = x < 0.0 or (x == 0.0 and math.copysign(1.0, x) < 0.0)
    a = abs(x)
    if neg:
        out[pos] = 45
        pos += 1
    if a == 0.0:
        out[pos] = 48
        return pos + 1
    e10 = int(math.floor(math.log10(a)))
    q = np.int64(0)
    found = False
    for _ in range(4):
        n = 11 - e10
        if n < 0 or n > 27:
            return -1
        if n <= 22:
            scale = _pow10(n)
            c = 134217729.0 * scale
            bh = c - (c - scale)
            q = _round_dd(a, scale, bh, scale - bh)
        else:
            q = _round_scaled(a, n)
        if q >= 1_000_000_000_000:
            e10 += 1
        elif q < 100_000_000_000:
            e10 -= 1
        else:
            found = True
            break
    if not found:
        return -1
    _put_padded(digits, 0, q, 12)
    last = 11
    while last > 0 and digits[last] == 48:
        last -= 1  # digits[0..last] are the significant ones (trailing zeros dropped)
    if -4 <= e10 < 12:
        if e10 >= 0:
            for k in range(e10 + 1):
                out[pos] = digits[k]
                pos += 1
            if last > e10:
                out[pos] = 46
                pos += 1
                for k in range(e10 + 1, last + 1):
                    out[pos] = digits[k]
                    pos += 1
        else:
            out[pos] = 48
            out[pos + 1] = 46
            pos += 2
            for _ in range(-e10 - 1):
                out[pos] = 48
                pos += 1
            for k in range(last + 1):
                out[pos] = digits[k]
                pos += 1
        return pos
    out[pos] = digits[0]
    pos += 1
    if last > 0:
        out[pos] = 46
        pos += 1
        for k in range(1, last + 1):
            out[pos] = digits[k]
            pos += 1
    out[pos] = 101
    out[pos + 1] = 45 if e10 < 0 else 43
    pos += 2
    ae = -e10 if e10 < 0 else e10
    if ae < 10:
        out[pos] = 48
        pos += 1
    return _put_uint(out, pos, ae)


@_inline
def _put_int(out, pos, v):
    """'%d' of an int64."""
    if v < 0:
        if v == -9223372036854775807 - 1:
            return -1
        out[pos] = 45
        pos += 1
        v = -v
    return _put_uint(out, pos, v)


@_inline
def _put_ns_seconds(out, pos, v):
    """Integer nanoseconds v as seconds with nine decimals, exactly (``"-1.500000000"`` for -1.5 s)."""
    if v < 0:
        if v == -9223372036854775807 - 1:
            return -1
        out[pos] = 45
        pos += 1
        v = -v
    pos = _put_uint(out, pos, v // 1_000_000_000)
    out[pos] = 46
    return _put_padded(out, pos + 1, v % 1_000_000_000, 9)


@jit
def format_table(data, codes, sep, ns, lead, out, row_end):
    """Print the rows of ``data`` ``(N, K)`` (float64) into ``out`` (uint8, at least ``N * (K + 1) * CELL_BYTES``
    bytes): per row the leading ``ns[i]`` (``lead``: LEAD_*), then the K cells with ``codes`` (F9 / F12 / G12 / D),
    joined by the byte ``sep``, then ``\\n``. ``row_end[i]`` is where row i ends; a row with a value no code
    covers is left out (``row_end[i] == row_end[i - 1]``) and counted. Returns the number of rows left out."""
    pos = 0
    nbad = 0
    n, k = data.shape
    digits = np.empty(12, dtype=np.uint8)
    p10, p10hi, p10lo, _, _ = _tables()
    s9, h9, l9 = p10[9], p10hi[9], p10lo[9]
    s12, h12, l12 = p10[12], p10hi[12], p10lo[12]
    for i in range(n):
        start = pos
        ok = True
        if lead == LEAD_INT:
            pos = _put_int(out, pos, ns[i])
        elif lead == LEAD_NS_SECONDS:
            pos = _put_ns_seconds(out, pos, ns[i])
        if pos < 0:
            ok = False
        for j in range(k):
            if not ok:
                break
            if j > 0 or lead != LEAD_NONE:
                out[pos] = sep
                pos += 1
            c = codes[j]
            x = data[i, j]
            if c == F9:
                pos = _put_fixed(out, pos, x, 9, s9, h9, l9)
            elif c == F12:
                pos = _put_fixed(out, pos, x, 12, s12, h12, l12)
            elif c == G12:
                pos = _put_g12(out, pos, x, digits)
            else:
                pos = _put_int(out, pos, np.int64(x)) if abs(x) < 9.2e18 else -1
            if pos < 0:
                ok = False
        if ok:
            out[pos] = 10
            pos += 1
        else:
            pos = start
            nbad += 1
        row_end[i] = pos
    return nbad


# ------------------------------------------------------------------------------------------ parsing
@_inline
def _exact_quotient(m, k, y0, pow5):
    """The double nearest m / 10^k (m > 0 uint64, 0 < k <= 27), ties to even, from a candidate y0 within a few
    ulps; -1.0 when the 128-bit arithmetic does not reach (then Python parses the token)."""
    if not (y0 > 2.3e-308 and y0 < 1e300):
        return -1.0
    mm, e = _mant_exp(y0)
    p5 = pow5[k]
    mbits = _bitlen64(m)
    for _ in range(8):
        # compare v = m / 10^k with the midpoint above y = mm * 2^e: (2mm + 1) * 2^(e - 1)
        moved = False
        for up_i in range(2):
            up = up_i == 0
            if up:
                a, b = np.uint64(2) * mm + _U1, e - 1
            elif mm == np.uint64(4503599627370496):  # 2^52: the double below has half the spacing
                a, b = np.uint64(4) * mm - _U1, e - 2
            else:
                a, b = np.uint64(2) * mm - _U1, e - 1
            # v vs a * 2^b  <=>  m vs a * 5^k * 2^(b + k)
            rhi, rlo = _mul64(a, p5)
            t = b + k
            if t >= 0:
                if _bitlen(rhi, rlo) + t > 64:
                    c = -1  # the midpoint is beyond any uint64 m
                else:
                    rhi, rlo = _shl(rhi, rlo, t)
                    c = _cmp(_U0, m, rhi, rlo)
            else:
                if mbits - t > 127:
                    return -1.0
                mhi, mlo = _shl(_U0, m, -t)
                c = _cmp(mhi, mlo, rhi, rlo)
            if up and (c > 0 or (c == 0 and (mm & _U1) == _U1)):
                mm += _U1
                if mm == np.uint64(9007199254740992):
                    mm, e = np.uint64(4503599627370496), e + 1
                moved = True
                break
            if not up and (c < 0 or (c == 0 and (mm & _U1) == _U1)):
                if mm == np.uint64(4503599627370496):
                    mm, e = np.uint64(9007199254740991), e - 1
                else:
                    mm -= _U1
                moved = True
                break
        if not moved:
            return math.ldexp(float(mm), e)
    return -1.0


@_inner
def _is_blank(c):
    return c == 32 or c == 9


@_inline
def _digits(buf, j):
    """(value mod 2^64, end) of the decimal digits from buf[j] on."""
    m = _U0
    while True:
        d = np.uint64(buf[j]) - np.uint64(48)
        if d > np.uint64(9):
            return m, j
        m = m * np.uint64(10) + d
        j += 1


@_inline
def _digits_more(buf, j, m):
    """:func:`_digits` continuing the value ``m``."""
    while True:
        d = np.uint64(buf[j]) - np.uint64(48)
        if d > np.uint64(9):
            return m, j
        m = m * np.uint64(10) + d
        j += 1


@jit
def parse_table(buf, sep, first_kind, vals, linenos, ns, slow):
    """Numbers of the data lines of ``buf`` (uint8, its last byte a 0 that marks the end): blank lines and lines
    whose first non-blank byte is ``#`` are skipped; fields are split on spaces / tabs (``sep == 0``) or on the
    byte ``sep`` (blanks around a field allowed); every data line has ``vals.shape[1]`` fields. ``first_kind``:
    FIRST_*. Fills ``vals`` (rows, F), ``linenos`` (1-based line numbers), ``ns`` (the first column's integer
    nanoseconds: FIRST_INT the integer; FIRST_STAMP valid when ``ns_ok``, and ``big`` when a stamp's whole seconds
    reach 2^22) and ``slow`` (rows ``(row, column, start, stop)`` of tokens Python must parse as
    ``float(buf[start:stop])``; their values are left 0).

    Returns ``(status, n_rows, n_slow, ns_ok, big)``: status 0 when every line is plain, 1 when one is not (the
    caller reads the text the slow way), 2 when ``vals`` or ``slow`` is too small."""
    end = buf.shape[0] - 1
    f = vals.shape[1]
    p10, _, _, pow5, pow10i = _tables()
    max_rows = vals.shape[0]
    nslow = 0
    ns_ok = first_kind == FIRST_STAMP
    big = False
    row = 0
    line = 1
    i = 0
    while i < end:
        # start of a line
        j = i
        while _is_blank(buf[j]):
            j += 1
        c = buf[j]
        if j >= end:
            break
        if c == 35:  # comment: skip to the end of the line (plain ASCII without odd control bytes)
            while j < end and buf[j] != 10:
                b = buf[j]
                if b >= 127 or (b < 32 and b != 9 and not (b == 13 and buf[j + 1] == 10)):
                    return 1, row, nslow, ns_ok, big
                j += 1
            i = j + 1
            line += 1
            continue
        if c == 10 or (c == 13 and buf[j + 1] == 10):
            i = j + (1 if c == 10 else 2)
            line += 1
            continue
        if row >= max_rows:
            return 2, row, nslow, ns_ok, big
        # a data line of f fields
        for col in range(f):
            if col > 0:
                if sep == 0:
                    if not _is_blank(buf[j]):
                        return 1, row, nslow, ns_ok, big
                    while _is_blank(buf[j]):
                        j += 1
                else:
                    if buf[j] != sep:
                        return 1, row, nslow, ns_ok, big
                    j += 1
                    while _is_blank(buf[j]):
                        j += 1
            start = j
            neg = buf[j] == 45
            if neg or buf[j] == 43:
                j += 1
            s0 = j
            m, j = _digits(buf, j)
            nint = j - s0
            nfrac = 0
            dot = buf[j] == 46
            if dot:
                m, j2 = _digits_more(buf, j + 1, m)
                nfrac = j2 - j - 1
                j = j2
            if nint + nfrac == 0:
                return 1, row, nslow, ns_ok, big
            q = -nfrac
            has_exp = buf[j] == 101 or buf[j] == 69
            if has_exp:
                j += 1
                eneg = buf[j] == 45
                if eneg or buf[j] == 43:
                    j += 1
                e0 = j
                ev, j = _digits(buf, j)
                if j == e0:
                    return 1, row, nslow, ns_ok, big
                if j - e0 > 6:
                    ev = np.uint64(999999)
                q += -np.int64(ev) if eneg else np.int64(ev)
            stop = j
            # the token ends at a blank, the separator or the end of the line
            if sep != 0:
                while _is_blank(buf[j]):
                    j += 1
            b = buf[j]
            if not (b == 10 or j == end or (b == 13 and buf[j + 1] == 10)
                    or (sep == 0 and _is_blank(b)) or (sep != 0 and b == sep and col < f - 1)):
                return 1, row, nslow, ns_ok, big
            over = False
            if nint + nfrac > 19:  # count the significant digits (leading zeros do not count)
                nsig = 0
                for t in range(s0, stop):
                    if buf[t] == 46:
                        continue
                    if not (48 <= buf[t] <= 57):
                        break
                    if nsig > 0 or buf[t] != 48:
                        nsig += 1
                over = nsig > 19
            if col == 0 and first_kind == FIRST_INT:
                # a plain integer of at most 19 digits within int64 (anything else: the slow reader decides)
                if dot or has_exp or nint > 19 or m >= _TWO63:
                    return 1, row, nslow, ns_ok, big
                v = np.int64(m)
                ns[row] = -v if neg else v
            if col == 0 and first_kind == FIRST_STAMP and ns_ok:
                # "[+-]D{1,10}[.D{1,9}]" (as posekit.io._common.ns_from_decimal_text): exact nanoseconds
                if has_exp or nint == 0 or nint > 10 or (dot and (nfrac == 0 or nfrac > 9)):
                    ns_ok = False
                else:
                    p = pow10i[nfrac]
                    w = np.int64(m) // p
                    if w >= _NS_SECONDS_MAX:
                        ns_ok = False
                    else:
                        v = w * 1_000_000_000 + (np.int64(m) - w * p) * pow10i[9 - nfrac]
                        ns[row] = -v if neg else v
                        if w >= _EXACT_BELOW_S:
                            big = True
            # the value
            x = 0.0
            need_python = over
            if col == 0 and first_kind == FIRST_INT:
                x = float(m)  # the integer is in ns; the float is not used
                need_python = False
            elif not over and m != _U0:
                if m < np.uint64(9007199254740992) and -22 <= q <= 22:
                    x = float(m) * p10[q] if q >= 0 else float(m) / p10[-q]
                elif -27 <= q < 0:
                    y0 = float(m) / p10[-q] if q >= -22 else float(m) / 1e22 / p10[-q - 22]
                    x = _exact_quotient(m, -q, y0, pow5)
                    need_python = x < 0.0
                else:
                    need_python = True
            if need_python:
                if nslow == slow.shape[0]:
                    return 2, row, nslow, ns_ok, big
                slow[nslow, 0] = row
                slow[nslow, 1] = col
                slow[nslow, 2] = start
                slow[nslow, 3] = stop
                nslow += 1
                x = 0.0
            vals[row, col] = -x if neg else x
        # the end of the line
        while _is_blank(buf[j]):
            j += 1
        if buf[j] == 13 and buf[j + 1] == 10:
            j += 1
        if not (buf[j] == 10 or j == end):
            return 1, row, nslow, ns_ok, big
        linenos[row] = line
        row += 1
        line += 1
        i = j + 1
    if row == 0:
        return 1, row, nslow, ns_ok, big
    return 0, row, nslow, ns_ok, big
