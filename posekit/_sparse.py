"""Sparse block Cholesky for symmetric positive definite systems with the sparsity of a graph (numba).

The systems are ``H x = b`` with ``H`` made of ``bs x bs`` blocks (``bs`` is 1 or 3): one diagonal block per node
of a graph and one off-diagonal block (and its transpose) per edge, as in the normal equations of rotation
averaging on a view graph. One graph is analysed once (:func:`analyse`) and then factorised many times with new
values (:func:`factor`), each factor solving (:meth:`NumericCholesky.solve`) and giving the diagonal blocks of
``H⁻¹`` (:meth:`NumericCholesky.diag_inverse`). Everything the caller sees is in the original node order; the
fill-reducing permutation stays inside.

Method
------
* Ordering: approximate minimum degree on the quotient graph (elements, supervariables by hashing, mass
  elimination, aggressive element absorption, approximate external degrees ``|Le \\ Lme|``, rows denser than
  ``max(16, 10 sqrt n)`` ordered last), after Amestoy, Davis & Duff, "An approximate minimum degree ordering
  algorithm", SIAM J. Matrix Anal. Appl. 17(4), 1996 (the structure of SuiteSparse's ``amd_2``). The pattern of
  each new element is the exact column structure of its pivots in ``L`` (each pivot is ordered first among the
  variables eliminated with it, SuiteSparse puts it last), so the number of entries of ``L`` is summed exactly
  as the ordering goes, and the ordering stops as soon as that sum exceeds the caller's budget.
* Symbolic factorisation: elimination tree (Liu's algorithm with path compression), its postorder, and the row
  structures of ``L`` as the tree paths from each entry of ``H`` (George & Liu, "Computer Solution of Large Sparse
  Positive Definite Systems", 1981; Liu, "The role of elimination trees in sparse factorization", SIAM J. Matrix
  Anal. Appl. 11(1), 1990). ``L`` is kept by block columns, rows ascending, the diagonal block first, and each edge
  of the graph is mapped once to its slot in that storage.
* Numeric factorisation: left-looking block Cholesky ``H[p][:, p] = L Lᵀ`` (``L`` block lower triangular with
  lower triangular diagonal blocks). A pivot that is not ``> 64 eps`` times the matching diagonal entry of ``H`` is
  reported as "not positive definite", so no NaN is ever produced; a pivot that small needs a condition number
  of ``H`` above ``1 / (64 eps) ≈ 7e13``. The trailing columns where minimum degree leaves its dense separators
  (at least 32; where the loop's flops for the columns before them plus LAPACK's for a dense block of them, at
  ``_LAPACK_SPEEDUP`` times the speed, are least) are gathered into one dense matrix, updated by the sparse columns
  (:func:`_tail_gather`), factored by LAPACK through numpy on one BLAS thread and written back on ``L``'s pattern
  (:func:`_tail_scatter`): the same factor, the off-pattern entries exact zeros. The triangular solves walk the
  full trailing columns with direct indices, three right-hand sides with their values in registers.
* Selected inversion: the blocks of ``Z = H⁻¹`` on the pattern of ``L`` by the Takahashi recurrences
  ``Z[i, j] = -Σ_k Z[i, k] L̂[k, j]`` and ``Z[j, j] = D_j⁻¹ - Σ_k L̂[k, j]ᵀ Z[k, j]`` (``k`` over the structure of
  column ``j``, ``L̂ = L diag(L_jj)⁻¹``, ``D_j = L_jj L_jjᵀ``), which only read ``Z`` on that pattern (Takahashi,
  Fagan & Chin, 1973; Erisman & Tinney, "On computing certain elements of the inverse of a sparse matrix", Comm.
  ACM 18(3), 1975). Each column pushes its contributions to its descendants, the mirror image of the left-looking
  factorisation, at the same cost.

Shapes: ``n`` nodes, ``E`` edges ``src[e] - dst[e]`` (int arrays ``(E,)``), ``diag (n, bs, bs)``, ``off (E, bs,
bs)`` with ``H[src, dst] += off`` and ``H[dst, src] += offᵀ``, right-hand sides ``(n, bs)`` or ``(n, bs, k)``.
Internal to posekit (no public API).
"""

from __future__ import annotations

import math
from typing import Any

import numba as nb
import numpy as np

from ._batch import jit as _jit
from .errors import PosekitError

_small = nb.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")  # helpers called by the kernels
# the numeric kernels: "contract" allows fused multiply-adds, "reassoc" reordered sums; no NaN/Inf assumptions
_vjit = nb.njit(cache=True, nogil=True, fastmath={"reassoc", "contract"}, error_model="numpy")

_DENSE_TAIL_MIN = 32  # a trailing dense block of at least this many columns is factored by LAPACK (numpy)
_LAPACK_SPEEDUP = 8.0  # LAPACK's dense Cholesky against the left-looking loop, per flop (counted conservatively)
_TAIL_MAX_ROWS = 5792  # ... in a dense block of at most this many rows (256 MB)
_RTOL = 64.0 * np.finfo(np.float64).eps  # a pivot at or below this fraction of H's diagonal entry: not PD
_EMPTY = -1


# ------------------------------------------------------------------------------------------------ graph and ordering
@_small
def _filled(size, value):
    """``np.full(size, value, np.int64)`` (loops compile faster than numba's array-expression overloads)."""
    a = np.empty(size, np.int64)
    for i in range(size):
        a[i] = value
    return a


@_jit
def _adjacency(n, src, dst):
    """Symmetric adjacency ``(ptr (n+1,), adj (2 E',))`` of the graph, parallel edges merged (``E'`` distinct)."""
    m = src.size
    cnt = _filled(n + 1, 0)
    for e in range(m):
        cnt[src[e] + 1] += 1
        cnt[dst[e] + 1] += 1
    for i in range(n):
        cnt[i + 1] += cnt[i]
    raw = np.empty(2 * m, np.int64)
    fill = np.empty(n, np.int64)
    for i in range(n):
        fill[i] = cnt[i]
    for e in range(m):
        a = src[e]
        b = dst[e]
        raw[fill[a]] = b
        fill[a] += 1
        raw[fill[b]] = a
        fill[b] += 1
    mark = _filled(n, -1)
    ptr = np.empty(n + 1, np.int64)
    adj = np.empty(2 * m, np.int64)
    k = 0
    for i in range(n):
        ptr[i] = k
        for p in range(cnt[i], cnt[i + 1]):
            j = raw[p]
            if mark[j] != i:
                mark[j] = i
                adj[k] = j
                k += 1
    ptr[n] = k
    out = np.empty(k, np.int64)
    for p in range(k):
        out[p] = adj[p]
    return ptr, out


@_small
def _flip(i):
    return -i - 2


@_small
def _unlink(i, last, nxt, head, degree):
    """Take variable ``i`` out of its degree list (doubly linked: ``last``, ``nxt``; ``head[d]`` the first of
    degree ``d``)."""
    ilast = last[i]
    inext = nxt[i]
    if inext != _EMPTY:
        last[inext] = ilast
    if ilast != _EMPTY:
        nxt[ilast] = inext
    else:
        head[degree[i]] = inext


@_small
def _clear_flag(wflg, wbig, w):
    if wflg < 2 or wflg >= wbig:
        for x in range(w.size):
            if w[x] != 0:
                w[x] = 1
        wflg = 2
    return wflg


@_jit
def _amd(n, ptr, adj, max_lnz):
    """Approximate minimum degree order of the graph ``(ptr, adj)``.

    Returns ``(perm (n,), lnz)``: ``perm[k]`` is the node eliminated ``k``-th and ``lnz`` the number of entries of
    ``L`` below the diagonal the ordering implies (exact, or a lower bound when dense rows were set aside); or
    ``(empty, lnz)`` as soon as ``lnz`` exceeds ``max_lnz``. Follows ``amd_2`` (Amestoy, Davis & Duff) with
    aggressive absorption; ``iw`` holds the quotient graph (each variable's list: its elements, then variables).
    """
    nz = ptr[n]
    iwlen = nz + nz // 5 + 2 * n + 1
    iw = np.empty(iwlen, np.int64)
    for p in range(nz):
        iw[p] = adj[p]
    pe = np.empty(n, np.int64)
    ln = np.empty(n, np.int64)
    for i in range(n):
        pe[i] = ptr[i]
        ln[i] = ptr[i + 1] - ptr[i]
    pfree = nz
    nv = _filled(n, 1)
    nxt = _filled(n, _EMPTY)
    last = _filled(n, _EMPTY)
    head = _filled(n, _EMPTY)
    elen = _filled(n, 0)
    degree = np.empty(n, np.int64)
    for i in range(n):
        degree[i] = ln[i]
    w = _filled(n, 1)
    wbig = np.int64(2**62)
    wflg = _clear_flag(0, wbig, w)
    elorder = np.empty(n, np.int64)
    nord = 0
    lnz = 0
    nel = 0
    mindeg = 0
    lemax = 0
    dense = max(16.0, 10.0 * math.sqrt(n))
    for i in range(n):
        deg = degree[i]
        if deg == 0:  # isolated node: an element of its own
            elen[i] = _flip(1)
            nel += 1
            pe[i] = _EMPTY
            w[i] = 0
            elorder[nord] = i
            nord += 1
        elif deg > dense:  # dense row: set aside, ordered last
            nv[i] = 0
            elen[i] = _EMPTY
            nel += 1
            pe[i] = _EMPTY
        else:
            inext = head[deg]
            if inext != _EMPTY:
                last[inext] = i
            nxt[i] = inext
            head[deg] = i

    while nel < n:
        # ---- pivot of minimum (approximate) degree
        deg = mindeg
        me = _EMPTY
        while deg < n:
            me = head[deg]
            if me != _EMPTY:
                break
            deg += 1
        mindeg = deg
        inext = nxt[me]
        if inext != _EMPTY:
            last[inext] = _EMPTY
        head[deg] = inext
        elenme = elen[me]
        nvpiv = nv[me]
        nel += nvpiv
        elorder[nord] = me
        nord += 1

        # ---- the new element Lme
        nv[me] = -nvpiv
        degme = 0
        if elenme == 0:  # in place
            pme1 = pe[me]
            pme2 = pme1 - 1
            for p in range(pme1, pme1 + ln[me]):
                i = iw[p]
                nvi = nv[i]
                if nvi > 0:
                    degme += nvi
                    nv[i] = -nvi
                    pme2 += 1
                    iw[pme2] = i
                    _unlink(i, last, nxt, head, degree)
        else:  # at the end of iw, from the elements of me and its variables
            p = pe[me]
            pme1 = pfree
            slenme = ln[me] - elenme
            for knt1 in range(1, elenme + 2):
                if knt1 > elenme:
                    e = me
                    pj = p
                    lne = slenme
                else:
                    e = iw[p]
                    p += 1
                    pj = pe[e]
                    lne = ln[e]
                for knt2 in range(1, lne + 1):
                    i = iw[pj]
                    pj += 1
                    nvi = nv[i]
                    if nvi > 0:
                        if pfree >= iwlen:  # garbage collection of iw
                            pe[me] = p
                            ln[me] -= knt1
                            if ln[me] == 0:
                                pe[me] = _EMPTY
                            pe[e] = pj
                            ln[e] = lne - knt2
                            if ln[e] == 0:
                                pe[e] = _EMPTY
                            for j in range(n):
                                pn = pe[j]
                                if pn >= 0:
                                    pe[j] = iw[pn]
                                    iw[pn] = _flip(j)
                            psrc = 0
                            pdst = 0
                            while psrc < pme1:
                                j = _flip(iw[psrc])
                                psrc += 1
                                if j >= 0:
                                    iw[pdst] = pe[j]
                                    pe[j] = pdst
                                    pdst += 1
                                    for _ in range(ln[j] - 1):
                                        iw[pdst] = iw[psrc]
                                        pdst += 1
                                        psrc += 1
                            p1 = pdst
                            for psrc in range(pme1, pfree):
                                iw[pdst] = iw[psrc]
                                pdst += 1
                            pme1 = p1
                            pfree = pdst
                            pj = pe[e]
                            p = pe[me]
                        degme += nvi
                        nv[i] = -nvi
                        iw[pfree] = i
                        pfree += 1
                        _unlink(i, last, nxt, head, degree)
                if e != me:  # e is absorbed into me
                    pe[e] = _flip(me)
                    w[e] = 0
            pme2 = pfree - 1
        degree[me] = degme
        pe[me] = pme1
        ln[me] = pme2 - pme1 + 1
        elen[me] = _flip(nvpiv + degme)
        wflg = _clear_flag(wflg, wbig, w)

        # ---- |Le \ Lme| for every element e next to Lme, in w[e] - wflg
        for pme in range(pme1, pme2 + 1):
            i = iw[pme]
            eln = elen[i]
            if eln > 0:
                nvi = -nv[i]
                wnvi = wflg - nvi
                for p in range(pe[i], pe[i] + eln):
                    e = iw[p]
                    we = w[e]
                    if we >= wflg:
                        we -= nvi
                    elif we != 0:
                        we = degree[e] + wnvi
                    w[e] = we

        # ---- degree update, element absorption, mass elimination, hashing
        for pme in range(pme1, pme2 + 1):
            i = iw[pme]
            p1 = pe[i]
            p2 = p1 + elen[i] - 1
            pn = p1
            hsh = 0
            deg = 0
            for p in range(p1, p2 + 1):
                e = iw[p]
                we = w[e]
                if we != 0:
                    dext = we - wflg
                    if dext > 0:
                        deg += dext
                        iw[pn] = e
                        pn += 1
                        hsh += e
                    else:  # aggressive absorption: Le is inside Lme
                        pe[e] = _flip(me)
                        w[e] = 0
            elen[i] = pn - p1 + 1
            p3 = pn
            p4 = p1 + ln[i]
            for p in range(p2 + 1, p4):
                j = iw[p]
                nvj = nv[j]
                if nvj > 0:
                    deg += nvj
                    iw[pn] = j
                    pn += 1
                    hsh += j
            if elen[i] == 1 and p3 == pn:  # mass elimination: i is adjacent to me only
                pe[i] = _flip(me)
                nvi = -nv[i]
                degme -= nvi
                nvpiv += nvi
                nel += nvi
                nv[i] = 0
                elen[i] = _EMPTY
            else:
                degree[i] = min(degree[i], deg)
                iw[pn] = iw[p3]
                iw[p3] = iw[p1]
                iw[p1] = me
                ln[i] = pn - p1 + 1
                hsh = hsh % n
                j = head[hsh]
                if j <= _EMPTY:
                    nxt[i] = _flip(j)
                    head[hsh] = _flip(i)
                else:
                    nxt[i] = last[j]
                    last[j] = i
                last[i] = hsh
        degree[me] = degme
        lemax = max(lemax, degme)
        wflg += lemax
        wflg = _clear_flag(wflg, wbig, w)

        # ---- supervariable detection: identical lists (after me) in one hash bucket
        for pme in range(pme1, pme2 + 1):
            i = iw[pme]
            if nv[i] < 0:
                hsh = last[i]
                j = head[hsh]
                if j == _EMPTY:
                    i = _EMPTY
                elif j < _EMPTY:
                    i = _flip(j)
                    head[hsh] = _EMPTY
                else:
                    i = last[j]
                    last[j] = _EMPTY
                while i != _EMPTY and nxt[i] != _EMPTY:
                    lni = ln[i]
                    eln = elen[i]
                    for p in range(pe[i] + 1, pe[i] + lni):
                        w[iw[p]] = wflg
                    jlast = i
                    j = nxt[i]
                    while j != _EMPTY:
                        ok = ln[j] == lni and elen[j] == eln
                        p = pe[j] + 1
                        while ok and p < pe[j] + lni:
                            if w[iw[p]] != wflg:
                                ok = False
                            p += 1
                        if ok:  # j joins supervariable i
                            pe[j] = _flip(i)
                            nv[i] += nv[j]
                            nv[j] = 0
                            elen[j] = _EMPTY
                            j = nxt[j]
                            nxt[jlast] = j
                        else:
                            jlast = j
                            j = nxt[j]
                    wflg += 1
                    i = nxt[i]

        # ---- degree lists restored, nonprincipal variables dropped from Lme
        p = pme1
        nleft = n - nel
        for pme in range(pme1, pme2 + 1):
            i = iw[pme]
            nvi = -nv[i]
            if nvi > 0:
                nv[i] = nvi
                deg = min(degree[i] + degme - nvi, nleft - nvi)
                inext = head[deg]
                if inext != _EMPTY:
                    last[inext] = i
                nxt[i] = inext
                last[i] = _EMPTY
                head[deg] = i
                mindeg = min(mindeg, deg)
                degree[i] = deg
                iw[p] = i
                p += 1
        nv[me] = nvpiv
        ln[me] = p - pme1
        if ln[me] == 0:
            pe[me] = _EMPTY
            w[me] = 0
        if elenme != 0:
            pfree = p

        # ---- the pivots' columns of L: nvpiv columns, degme rows below them plus the lower triangle among them
        lnz += nvpiv * degme + (nvpiv - 1) * nvpiv // 2
        if lnz > max_lnz:
            return np.empty(0, np.int64), lnz

    # ---- the order: each element (pivot) first, then its variables (supervariable members, mass-eliminated ones:
    # after the pivot each is adjacent to exactly its element, so lnz is exact; SuiteSparse puts them before)
    start = np.empty(n, np.int64)
    perm = np.empty(n, np.int64)
    k = 0
    for t in range(nord):
        e = elorder[t]
        perm[k] = e
        start[e] = k + 1
        k += nv[e]
    dense_k = k
    for i in range(n):
        if nv[i] == 0:
            if pe[i] == _EMPTY:  # dense row
                perm[dense_k] = i
                dense_k += 1
                continue
            e = _flip(pe[i])
            while nv[e] == 0:
                e = _flip(pe[e])
            j = i
            while nv[j] == 0:  # path compression
                jn = _flip(pe[j])
                pe[j] = _flip(e)
                j = jn
            perm[start[e]] = i
            start[e] += 1
    return perm, lnz


# ------------------------------------------------------------------------------------------------ symbolic
@_jit
def _symbolic(n, ptr, adj, perm0, max_nnz):
    """Elimination tree, postorder and pattern of ``L`` for the order ``perm0``.

    Returns ``(perm, colptr, rowidx, rowptr, rowcol, rowpos, flops)``: the postordered elimination order; ``L``'s
    block columns (``rowidx[colptr[j]:colptr[j+1]]`` ascending, the diagonal ``j`` first); the strict rows of ``L``
    (``rowcol[rowptr[i]:rowptr[i+1]]`` the columns ``k < i`` with ``L[i, k] != 0`` and ``rowpos`` the slots of those
    entries); and the scalar flop count ``Σ_j c_j²`` (``c_j`` entries in column ``j``). ``colptr`` alone, of size 1,
    when the number of entries exceeds ``max_nnz``.
    """
    pinv = np.empty(n, np.int64)
    for k in range(n):
        pinv[perm0[k]] = k
    # elimination tree (Liu, path compression through ancestors)
    parent = _filled(n, -1)
    anc = _filled(n, -1)
    for k in range(n):
        node = perm0[k]
        for p in range(ptr[node], ptr[node + 1]):
            i = pinv[adj[p]]
            while i != -1 and i < k:
                inext = anc[i]
                anc[i] = k
                if inext == -1:
                    parent[i] = k
                i = inext
    # postorder (children in increasing order, depth first)
    chead = _filled(n, -1)
    cnext = _filled(n, -1)
    for j in range(n - 1, -1, -1):
        if parent[j] != -1:
            cnext[j] = chead[parent[j]]
            chead[parent[j]] = j
    post = np.empty(n, np.int64)
    stack = np.empty(n, np.int64)
    k = 0
    for root in range(n):
        if parent[root] != -1:
            continue
        top = 0
        stack[0] = root
        while top >= 0:
            v = stack[top]
            c = chead[v]
            if c == -1:
                top -= 1
                post[k] = v
                k += 1
            else:
                chead[v] = cnext[c]
                top += 1
                stack[top] = c
    ipost = np.empty(n, np.int64)
    for t in range(n):
        ipost[post[t]] = t
    perm = np.empty(n, np.int64)
    par = np.empty(n, np.int64)
    for t in range(n):
        perm[t] = perm0[post[t]]
        q = parent[post[t]]
        par[t] = ipost[q] if q != -1 else -1
    for k in range(n):
        pinv[perm[k]] = k
    # counts: row i of L is the union of the tree paths from each k < i adjacent to i, up to i
    mark = _filled(n, -1)
    colcnt = _filled(n, 1)
    rowptr = _filled(n + 1, 0)
    for i in range(n):
        mark[i] = i
        node = perm[i]
        cnt = 0
        for p in range(ptr[node], ptr[node + 1]):
            k = pinv[adj[p]]
            if k < i:
                while mark[k] != i:
                    mark[k] = i
                    colcnt[k] += 1
                    cnt += 1
                    k = par[k]
        rowptr[i + 1] = rowptr[i] + cnt
    nnz = n + rowptr[n]
    if nnz > max_nnz:
        e = np.empty(0, np.int64)
        return perm, _filled(1, 0), e, e, e, e, 0.0
    colptr = np.empty(n + 1, np.int64)
    colptr[0] = 0
    flops = 0.0
    for j in range(n):
        colptr[j + 1] = colptr[j] + colcnt[j]
        flops += float(colcnt[j]) * float(colcnt[j])
    rowidx = np.empty(nnz, np.int64)
    nextp = np.empty(n, np.int64)
    for j in range(n):
        rowidx[colptr[j]] = j
        nextp[j] = colptr[j] + 1
    rowcol = np.empty(rowptr[n], np.int64)
    rowpos = np.empty(rowptr[n], np.int64)
    for i in range(n):
        mark[i] = -1
    for i in range(n):
        mark[i] = i
        node = perm[i]
        rp = rowptr[i]
        for p in range(ptr[node], ptr[node + 1]):
            k = pinv[adj[p]]
            if k < i:
                while mark[k] != i:
                    mark[k] = i
                    q = nextp[k]
                    nextp[k] = q + 1
                    rowidx[q] = i
                    rowcol[rp] = k
                    rowpos[rp] = q
                    rp += 1
                    k = par[k]
    return perm, colptr, rowidx, rowptr, rowcol, rowpos, flops


@_jit
def _edge_slots(perm, colptr, rowidx, src, dst):
    """Slot of each edge's lower entry in ``L``'s storage, and whether that entry holds ``offᵀ`` (``(E,)`` each)."""
    n = perm.size
    pinv = np.empty(n, np.int64)
    for k in range(n):
        pinv[perm[k]] = k
    m = src.size
    slot = np.empty(m, np.int64)
    trans = np.empty(m, np.bool_)
    for e in range(m):
        a = pinv[src[e]]
        b = pinv[dst[e]]
        if a > b:
            row, col = a, b
            trans[e] = False
        else:
            row, col = b, a
            trans[e] = True
        lo = colptr[col] + 1
        hi = colptr[col + 1]
        while lo < hi:
            mid = (lo + hi) // 2
            if rowidx[mid] < row:
                lo = mid + 1
            else:
                hi = mid
        slot[e] = lo
    return slot, trans


# ------------------------------------------------------------------------------------------------ numeric
@_small
def _chol_inv_block(a, ref, bs, rtol, linv):
    """Cholesky ``a = l lᵀ`` of one ``bs x bs`` block in place (lower triangle read and written, upper zeroed) and
    ``linv = l⁻¹``; False when a pivot is not ``> rtol * ref[r]`` (``ref`` the diagonal of ``H``)."""
    for c in range(bs):
        s = a[c, c]
        for m in range(c):
            s -= a[c, m] * a[c, m]
        if not (s > rtol * ref[c, c]):
            return False
        d = math.sqrt(s)
        a[c, c] = d
        for r in range(c + 1, bs):
            t = a[r, c]
            for m in range(c):
                t -= a[r, m] * a[c, m]
            a[r, c] = t / d
        for r in range(c):
            a[r, c] = 0.0
    for c in range(bs):
        linv[c, c] = 1.0 / a[c, c]
        for r in range(c):
            linv[r, c] = 0.0
        for r in range(c + 1, bs):
            t = 0.0
            for m in range(c, r):
                t -= a[r, m] * linv[m, c]
            linv[r, c] = t / a[r, r]
    return True


@_vjit
def _factor(colptr, rowidx, rowptr, rowcol, rowpos, perm, diag, off, slot, trans, rtol, lx, linv, j0):
    """Left-looking block Cholesky of the columns ``0..j0-1`` into ``lx (nnz, bs, bs)`` and ``linv (n, bs, bs)``
    (the diagonal blocks' inverses); returns 0, or ``j + 1`` for the first column ``j`` whose pivot block is not
    positive definite. The columns ``j0..n-1`` keep the entries of ``H`` (:func:`_tail_gather` takes them on)."""
    n = colptr.size - 1
    bs = diag.shape[1]
    for t in range(lx.shape[0]):
        for r in range(bs):
            for c in range(bs):
                lx[t, r, c] = 0.0
    for j in range(n):
        dj = perm[j]
        t = colptr[j]
        for r in range(bs):
            for c in range(bs):
                lx[t, r, c] = diag[dj, r, c]
    for e in range(slot.size):
        s = slot[e]
        if trans[e]:
            for r in range(bs):
                for c in range(bs):
                    lx[s, r, c] += off[e, c, r]
        else:
            for r in range(bs):
                for c in range(bs):
                    lx[s, r, c] += off[e, r, c]
    posmap = np.empty(n, np.int64)
    tmp = np.empty((bs, bs))
    for j in range(j0):
        c0 = colptr[j]
        c1 = colptr[j + 1]
        for t in range(c0, c1):
            posmap[rowidx[t]] = t
        for rp in range(rowptr[j], rowptr[j + 1]):  # columns k < j with L[j, k] != 0: col j -= L[:, k] L[j, k]ᵀ
            k = rowcol[rp]
            p = rowpos[rp]
            q1 = colptr[k + 1]
            if bs == 3:
                a00, a01, a02 = lx[p, 0, 0], lx[p, 0, 1], lx[p, 0, 2]
                a10, a11, a12 = lx[p, 1, 0], lx[p, 1, 1], lx[p, 1, 2]
                a20, a21, a22 = lx[p, 2, 0], lx[p, 2, 1], lx[p, 2, 2]
                for q in range(p, q1):
                    t = posmap[rowidx[q]]
                    for r in range(3):
                        b0 = lx[q, r, 0]
                        b1 = lx[q, r, 1]
                        b2 = lx[q, r, 2]
                        lx[t, r, 0] -= b0 * a00 + b1 * a01 + b2 * a02
                        lx[t, r, 1] -= b0 * a10 + b1 * a11 + b2 * a12
                        lx[t, r, 2] -= b0 * a20 + b1 * a21 + b2 * a22
            else:
                a = lx[p, 0, 0]
                for q in range(p, q1):
                    lx[posmap[rowidx[q]], 0, 0] -= lx[q, 0, 0] * a
        if not _chol_inv_block(lx[c0], diag[perm[j]], bs, rtol, linv[j]):
            return j + 1
        li = linv[j]
        for t in range(c0 + 1, c1):  # L[i, j] = W[i] L_jj⁻ᵀ
            for r in range(bs):
                for c in range(bs):
                    s = 0.0
                    for m in range(c + 1):
                        s += lx[t, r, m] * li[c, m]
                    tmp[r, c] = s
            for r in range(bs):
                for c in range(bs):
                    lx[t, r, c] = tmp[r, c]
    return 0


@_vjit
def _tail_gather(colptr, rowidx, lx, j0):
    """The trailing columns ``j0..n-1`` as one dense matrix ``D ((n - j0) bs, (n - j0) bs)`` (lower triangle
    filled, the rest 0): their entries of ``H`` (as :func:`_factor` leaves them) minus the updates
    ``L[:, k] L[:, k]ᵀ`` of every sparse column ``k < j0``. Its Cholesky factor is the trailing block of ``L``."""
    n = colptr.size - 1
    bs = lx.shape[1]
    m = n - j0
    D = np.zeros((m * bs, m * bs))
    for c in range(m):
        for t in range(colptr[j0 + c], colptr[j0 + c + 1]):
            r = rowidx[t] - j0
            for a in range(bs):
                for b in range(bs):
                    D[r * bs + a, c * bs + b] = lx[t, a, b]
    for k in range(j0):
        c1 = colptr[k + 1]
        lo = colptr[k] + 1
        hi = c1
        while lo < hi:  # first entry of column k in the tail (rows sorted)
            mid = (lo + hi) // 2
            if rowidx[mid] < j0:
                lo = mid + 1
            else:
                hi = mid
        if bs == 1:
            for p in range(lo, c1):  # D[rp, rq] -= L[rp, k] L[rq, k] for rq <= rp
                rp = rowidx[p] - j0
                v = lx[p, 0, 0]
                for q in range(lo, p + 1):
                    D[rp, rowidx[q] - j0] -= v * lx[q, 0, 0]
        else:
            for p in range(lo, c1):  # D[rp, rq] -= L[rp, k] L[rq, k]ᵀ (3 x 3 blocks) for rq <= rp
                rp = (rowidx[p] - j0) * 3
                a00, a01, a02 = lx[p, 0, 0], lx[p, 0, 1], lx[p, 0, 2]
                a10, a11, a12 = lx[p, 1, 0], lx[p, 1, 1], lx[p, 1, 2]
                a20, a21, a22 = lx[p, 2, 0], lx[p, 2, 1], lx[p, 2, 2]
                for q in range(lo, p + 1):
                    rq = (rowidx[q] - j0) * 3
                    for b in range(3):
                        b0 = lx[q, b, 0]
                        b1 = lx[q, b, 1]
                        b2 = lx[q, b, 2]
                        D[rp, rq + b] -= a00 * b0 + a01 * b1 + a02 * b2
                        D[rp + 1, rq + b] -= a10 * b0 + a11 * b1 + a12 * b2
                        D[rp + 2, rq + b] -= a20 * b0 + a21 * b1 + a22 * b2
    return D


@_vjit
def _tail_scatter(colptr, rowidx, perm, diag, rtol, Lt, lx, linv, j0):
    """Writes the dense factor ``Lt`` of :func:`_tail_gather`'s ``D`` back into ``lx`` / ``linv`` on ``L``'s
    pattern (the entries off the pattern are exact zeros); returns 0, or ``j + 1`` for the first column ``j`` with
    a pivot ``Lt[c, c]²`` not above ``rtol`` times its diagonal entry of ``H``."""
    n = colptr.size - 1
    bs = lx.shape[1]
    m = n - j0
    for c in range(m * bs):
        if not (Lt[c, c] * Lt[c, c] > rtol * diag[perm[j0 + c // bs], c % bs, c % bs]):
            return j0 + c // bs + 1
    for c in range(m):
        j = j0 + c
        for t in range(colptr[j], colptr[j + 1]):
            r = rowidx[t] - j0
            for a in range(bs):
                for b in range(bs):
                    lx[t, a, b] = Lt[r * bs + a, c * bs + b]
        t = colptr[j]  # the diagonal block: lower triangular; its inverse
        for a in range(bs):
            for b in range(a + 1, bs):
                lx[t, a, b] = 0.0
        for b in range(bs):
            linv[j, b, b] = 1.0 / lx[t, b, b]
            for a in range(b):
                linv[j, a, b] = 0.0
            for a in range(b + 1, bs):
                acc = 0.0
                for z in range(b, a):
                    acc -= lx[t, a, z] * linv[j, z, b]
                linv[j, a, b] = acc / lx[t, a, a]
    return 0


@_vjit
def _solve(colptr, rowidx, perm, lx, linv, b):
    """``x`` with ``H x = b`` for ``b (n, bs, m)`` (original order), by ``L y = P b`` and ``Lᵀ P x = y``."""
    n = colptr.size - 1
    bs = b.shape[1]
    nr = b.shape[2]
    y = np.empty((n, bs, nr))
    for j in range(n):
        pj = perm[j]
        for r in range(bs):
            for c in range(nr):
                y[j, r, c] = b[pj, r, c]
    v = np.empty((bs, nr))
    for j in range(n):
        li = linv[j]
        for r in range(bs):
            for c in range(nr):
                s = 0.0
                for m in range(r + 1):
                    s += li[r, m] * y[j, m, c]
                v[r, c] = s
        for r in range(bs):
            for c in range(nr):
                y[j, r, c] = v[r, c]
        for t in range(colptr[j] + 1, colptr[j + 1]):
            i = rowidx[t]
            for r in range(bs):
                for c in range(nr):
                    s = 0.0
                    for m in range(bs):
                        s += lx[t, r, m] * v[m, c]
                    y[i, r, c] -= s
    for j in range(n - 1, -1, -1):
        for r in range(bs):
            for c in range(nr):
                v[r, c] = y[j, r, c]
        for t in range(colptr[j] + 1, colptr[j + 1]):
            i = rowidx[t]
            for r in range(bs):
                for c in range(nr):
                    s = 0.0
                    for m in range(bs):
                        s += lx[t, m, r] * y[i, m, c]
                    v[r, c] -= s
        li = linv[j]
        for r in range(bs):
            for c in range(nr):
                s = 0.0
                for m in range(r, bs):
                    s += li[m, r] * v[m, c]
                y[j, r, c] = s
    x = np.empty((n, bs, nr))
    for j in range(n):
        pj = perm[j]
        for r in range(bs):
            for c in range(nr):
                x[pj, r, c] = y[j, r, c]
    return x


@_vjit
def _solve_scalar(colptr, rowidx, perm, lx, linv, b, j0):
    """:func:`_solve` for block size 1 (``b (n, 1, m)``) with the column loop innermost; the full trailing columns
    ``j0..n-1`` (rows ``j..n-1`` stored in order) with direct indices. Three right-hand sides (a rotation
    vector's axes) take a path with the values in registers."""
    n = colptr.size - 1
    nr = b.shape[2]
    if nr == 3:
        return _solve_scalar3(colptr, rowidx, perm, lx, linv, b, j0)
    y = np.empty((n, nr))
    for j in range(n):
        for c in range(nr):
            y[j, c] = b[perm[j], 0, c]
    for j in range(j0):
        li = linv[j, 0, 0]
        for c in range(nr):
            y[j, c] *= li
        for t in range(colptr[j] + 1, colptr[j + 1]):
            i = rowidx[t]
            a = lx[t, 0, 0]
            for c in range(nr):
                y[i, c] -= a * y[j, c]
    for j in range(j0, n):
        li = linv[j, 0, 0]
        for c in range(nr):
            y[j, c] *= li
        t0 = colptr[j] - j
        for i in range(j + 1, n):
            a = lx[t0 + i, 0, 0]
            for c in range(nr):
                y[i, c] -= a * y[j, c]
    for j in range(n - 1, j0 - 1, -1):
        t0 = colptr[j] - j
        for i in range(j + 1, n):
            a = lx[t0 + i, 0, 0]
            for c in range(nr):
                y[j, c] -= a * y[i, c]
        li = linv[j, 0, 0]
        for c in range(nr):
            y[j, c] *= li
    for j in range(min(j0, n) - 1, -1, -1):
        for t in range(colptr[j] + 1, colptr[j + 1]):
            i = rowidx[t]
            a = lx[t, 0, 0]
            for c in range(nr):
                y[j, c] -= a * y[i, c]
        li = linv[j, 0, 0]
        for c in range(nr):
            y[j, c] *= li
    x = np.empty((n, 1, nr))
    for j in range(n):
        for c in range(nr):
            x[perm[j], 0, c] = y[j, c]
    return x


@_vjit
def _solve_scalar3(colptr, rowidx, perm, lx, linv, b, j0):
    """:func:`_solve_scalar` for three right-hand sides: the pivot's values are held in locals (the compiler cannot
    tell that ``y[i]`` and ``y[j]`` never alias), the back substitution's sums too."""
    n = colptr.size - 1
    y = np.empty((n, 3))
    for j in range(n):
        pj = perm[j]
        y[j, 0], y[j, 1], y[j, 2] = b[pj, 0, 0], b[pj, 0, 1], b[pj, 0, 2]
    for j in range(j0):
        li = linv[j, 0, 0]
        v0, v1, v2 = y[j, 0] * li, y[j, 1] * li, y[j, 2] * li
        y[j, 0], y[j, 1], y[j, 2] = v0, v1, v2
        for t in range(colptr[j] + 1, colptr[j + 1]):
            i = rowidx[t]
            a = lx[t, 0, 0]
            y[i, 0] -= a * v0
            y[i, 1] -= a * v1
            y[i, 2] -= a * v2
    for j in range(j0, n):
        li = linv[j, 0, 0]
        v0, v1, v2 = y[j, 0] * li, y[j, 1] * li, y[j, 2] * li
        y[j, 0], y[j, 1], y[j, 2] = v0, v1, v2
        t0 = colptr[j] - j
        for i in range(j + 1, n):
            a = lx[t0 + i, 0, 0]
            y[i, 0] -= a * v0
            y[i, 1] -= a * v1
            y[i, 2] -= a * v2
    for j in range(n - 1, j0 - 1, -1):
        t0 = colptr[j] - j
        s0, s1, s2 = y[j, 0], y[j, 1], y[j, 2]
        for i in range(j + 1, n):
            a = lx[t0 + i, 0, 0]
            s0 -= a * y[i, 0]
            s1 -= a * y[i, 1]
            s2 -= a * y[i, 2]
        li = linv[j, 0, 0]
        y[j, 0], y[j, 1], y[j, 2] = s0 * li, s1 * li, s2 * li
    for j in range(min(j0, n) - 1, -1, -1):
        s0, s1, s2 = y[j, 0], y[j, 1], y[j, 2]
        for t in range(colptr[j] + 1, colptr[j + 1]):
            i = rowidx[t]
            a = lx[t, 0, 0]
            s0 -= a * y[i, 0]
            s1 -= a * y[i, 1]
            s2 -= a * y[i, 2]
        li = linv[j, 0, 0]
        y[j, 0], y[j, 1], y[j, 2] = s0 * li, s1 * li, s2 * li
    x = np.empty((n, 1, 3))
    for j in range(n):
        pj = perm[j]
        x[pj, 0, 0], x[pj, 0, 1], x[pj, 0, 2] = y[j, 0], y[j, 1], y[j, 2]
    return x


@_vjit
def _selinv(colptr, rowidx, rowptr, rowcol, rowpos, perm, lx, linv):
    """Diagonal blocks ``(n, bs, bs)`` of ``H⁻¹`` in the original order (Takahashi recurrences on ``L``'s pattern)."""
    n = colptr.size - 1
    bs = lx.shape[1]
    nnz = lx.shape[0]
    lh = np.empty((nnz, bs, bs))  # L̂ = L diag(L_jj)⁻¹ below the diagonal
    for k in range(n):
        li = linv[k]
        for t in range(colptr[k] + 1, colptr[k + 1]):
            for r in range(bs):
                for c in range(bs):
                    s = 0.0
                    for m in range(c, bs):
                        s += lx[t, r, m] * li[m, c]
                    lh[t, r, c] = s
    z = np.empty((nnz, bs, bs))
    for t in range(nnz):
        for r in range(bs):
            for c in range(bs):
                z[t, r, c] = 0.0
    out = np.empty((n, bs, bs))
    posmap = np.empty(n, np.int64)
    zjj = np.empty((bs, bs))
    for j in range(n - 1, -1, -1):
        c0 = colptr[j]
        c1 = colptr[j + 1]
        li = linv[j]
        for r in range(bs):  # D_j⁻¹ = L_jj⁻ᵀ L_jj⁻¹
            for c in range(bs):
                s = 0.0
                for m in range(max(r, c), bs):
                    s += li[m, r] * li[m, c]
                zjj[r, c] = s
        for t in range(c0 + 1, c1):  # - Σ L̂[i, j]ᵀ Z[i, j]
            for r in range(bs):
                for c in range(bs):
                    s = 0.0
                    for m in range(bs):
                        s += lh[t, m, r] * z[t, m, c]
                    zjj[r, c] -= s
        for r in range(bs):
            for c in range(bs):
                v = 0.5 * (zjj[r, c] + zjj[c, r])
                z[c0, r, c] = v
                out[perm[j], r, c] = v
        for t in range(c0, c1):
            posmap[rowidx[t]] = t
        for rp in range(rowptr[j], rowptr[j + 1]):  # push column j into each column k below with L[j, k] != 0
            k = rowcol[rp]
            p = rowpos[rp]
            q1 = colptr[k + 1]
            if bs == 3:
                a00, a01, a02 = lh[p, 0, 0], lh[p, 0, 1], lh[p, 0, 2]
                a10, a11, a12 = lh[p, 1, 0], lh[p, 1, 1], lh[p, 1, 2]
                a20, a21, a22 = lh[p, 2, 0], lh[p, 2, 1], lh[p, 2, 2]
                s00 = s01 = s02 = s10 = s11 = s12 = s20 = s21 = s22 = 0.0  # Σ_i Z[i, j]ᵀ L̂[i, k], i > j
                for q in range(p, q1):
                    t = posmap[rowidx[q]]
                    for r in range(3):  # Z[i, k] -= Z[i, j] L̂[j, k]
                        b0 = z[t, r, 0]
                        b1 = z[t, r, 1]
                        b2 = z[t, r, 2]
                        z[q, r, 0] -= b0 * a00 + b1 * a10 + b2 * a20
                        z[q, r, 1] -= b0 * a01 + b1 * a11 + b2 * a21
                        z[q, r, 2] -= b0 * a02 + b1 * a12 + b2 * a22
                    if q != p:
                        c00, c01, c02 = lh[q, 0, 0], lh[q, 0, 1], lh[q, 0, 2]
                        c10, c11, c12 = lh[q, 1, 0], lh[q, 1, 1], lh[q, 1, 2]
                        c20, c21, c22 = lh[q, 2, 0], lh[q, 2, 1], lh[q, 2, 2]
                        b0, b1, b2 = z[t, 0, 0], z[t, 1, 0], z[t, 2, 0]
                        s00 += b0 * c00 + b1 * c10 + b2 * c20
                        s01 += b0 * c01 + b1 * c11 + b2 * c21
                        s02 += b0 * c02 + b1 * c12 + b2 * c22
                        b0, b1, b2 = z[t, 0, 1], z[t, 1, 1], z[t, 2, 1]
                        s10 += b0 * c00 + b1 * c10 + b2 * c20
                        s11 += b0 * c01 + b1 * c11 + b2 * c21
                        s12 += b0 * c02 + b1 * c12 + b2 * c22
                        b0, b1, b2 = z[t, 0, 2], z[t, 1, 2], z[t, 2, 2]
                        s20 += b0 * c00 + b1 * c10 + b2 * c20
                        s21 += b0 * c01 + b1 * c11 + b2 * c21
                        s22 += b0 * c02 + b1 * c12 + b2 * c22
                z[p, 0, 0] -= s00  # Z[j, k] -= Σ_i Z[i, j]ᵀ L̂[i, k]
                z[p, 0, 1] -= s01
                z[p, 0, 2] -= s02
                z[p, 1, 0] -= s10
                z[p, 1, 1] -= s11
                z[p, 1, 2] -= s12
                z[p, 2, 0] -= s20
                z[p, 2, 1] -= s21
                z[p, 2, 2] -= s22
            else:
                a = lh[p, 0, 0]
                zp = 0.0
                for q in range(p, q1):
                    zt = z[posmap[rowidx[q]], 0, 0]
                    z[q, 0, 0] -= zt * a
                    if q != p:
                        zp += zt * lh[q, 0, 0]
                z[p, 0, 0] -= zp
    return out


# ------------------------------------------------------------------------------------------------ public classes
def _as_index(name: str, a: np.ndarray, n: int) -> np.ndarray:
    arr = np.asarray(a)
    if arr.ndim != 1 or not (arr.dtype.kind in "iu" or arr.size == 0):
        raise PosekitError(f"{name}: expected a 1-D integer array, got shape {arr.shape} of {arr.dtype}")
    arr = arr.astype(np.int64)
    if arr.size and (arr.min() < 0 or arr.max() >= n):
        raise PosekitError(f"{name}: node indices must lie in [0, {n}), got [{arr.min()}, {arr.max()}]")
    return arr


def _check_graph(n: int, src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = _as_index("src", src, n)
    d = _as_index("dst", dst, n)
    if s.shape != d.shape:
        raise PosekitError(f"src and dst: expected the same length, got {s.size} and {d.size}")
    loops = np.flatnonzero(s == d)
    if loops.size:
        raise PosekitError(f"src, dst: edge {int(loops[0])} is a self-loop at node {int(s[loops[0]])}")
    return s, d


class SymbolicCholesky:
    """Fill-reducing ordering + symbolic factorisation of the node graph (n nodes, edges src[e]-dst[e]).

    Attributes: ``n``; ``perm (n,)`` the elimination order (``perm[k]`` = node eliminated ``k``-th);
    ``nnz_blocks`` the number of block entries of ``L`` (diagonal included); ``flops`` the scalar flops of one
    numeric factorisation for block size 1, ``Σ_j c_j²`` over the columns' entry counts ``c_j`` (about 27 times
    that for 3 x 3 blocks). Built by :func:`analyse`.
    """

    def __init__(
        self,
        n: int,
        perm: np.ndarray,
        colptr: np.ndarray,
        rowidx: np.ndarray,
        rowptr: np.ndarray,
        rowcol: np.ndarray,
        rowpos: np.ndarray,
        flops: float,
        src: np.ndarray,
        dst: np.ndarray,
        slot: np.ndarray,
        trans: np.ndarray,
    ) -> None:
        self.n = n
        self.perm = perm
        self.nnz_blocks = int(colptr[-1])
        self.flops = float(flops)
        self._colptr = colptr
        self._rowidx = rowidx
        self._rowptr = rowptr
        self._rowcol = rowcol
        self._rowpos = rowpos
        self._src = src
        self._dst = dst
        self._slot = slot
        self._trans = trans
        # the trailing columns whose patterns are full (rows j..n-1): the last supernode, factored densely
        counts = np.diff(colptr)
        full = counts == n - np.arange(n)
        tail = int(np.argmin(full[::-1])) if not full.all() else n
        self._dense_start = n - tail if tail >= _DENSE_TAIL_MIN else n
        # the trailing columns factored as one dense block by LAPACK: where the loop's flops for the columns
        # before it plus the dense block's, at _LAPACK_SPEEDUP times the speed, are least (from the counts alone)
        m = n - np.arange(n + 1, dtype=np.float64)
        before = np.concatenate(([0.0], np.cumsum(counts.astype(np.float64) ** 2)))
        j0 = int(np.argmin(before + m**3 / (3.0 * _LAPACK_SPEEDUP)))
        self._tail_start = j0 if n - j0 >= _DENSE_TAIL_MIN else n

    def __repr__(self) -> str:
        return f"SymbolicCholesky(n={self.n}, nnz_blocks={self.nnz_blocks}, flops={self.flops:.3g})"


def analyse(n: int, src: np.ndarray, dst: np.ndarray, max_nnz_blocks: int | None = None) -> SymbolicCholesky | None:
    """Ordering (approximate minimum degree) and symbolic factorisation of the graph of ``n`` nodes and edges
    ``src[e] - dst[e]`` (int arrays ``(E,)``); None as soon as the number of block entries of ``L`` (diagonal
    included) is known to exceed ``max_nnz_blocks``: at once when ``n`` plus the number of distinct edges does,
    otherwise during the ordering, which stops there. Parallel edges (the same pair twice, either direction) merge;
    self-loops raise :class:`~posekit.errors.PosekitError`.
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
        raise PosekitError(f"n: expected a non-negative integer, got {n!r}")
    n = int(n)
    s, d = _check_graph(n, src, dst)
    if max_nnz_blocks is None:
        budget = np.iinfo(np.int64).max // 4
    elif isinstance(max_nnz_blocks, bool) or not isinstance(max_nnz_blocks, int | np.integer):
        raise PosekitError(f"max_nnz_blocks: expected an integer or None, got {max_nnz_blocks!r}")
    else:
        budget = int(max_nnz_blocks)
    ptr, adj = _adjacency(n, s, d)
    if n + adj.size // 2 > budget:
        return None
    perm0, _ = _amd(n, ptr, adj, budget - n)
    if perm0.size != n:
        return None
    perm, colptr, rowidx, rowptr, rowcol, rowpos, flops = _symbolic(n, ptr, adj, perm0, budget)
    if colptr.size != n + 1:
        return None
    slot, trans = _edge_slots(perm, colptr, rowidx, s, d)
    return SymbolicCholesky(n, perm, colptr, rowidx, rowptr, rowcol, rowpos, flops, s, d, slot, trans)


class NumericCholesky:
    """The factor ``H[perm][:, perm] = L Lᵀ`` of one ``H`` on the pattern of a :class:`SymbolicCholesky`, with block
    size ``bs`` (1 or 3). Built by :func:`factor`."""

    def __init__(self, sym: SymbolicCholesky, bs: int, lx: np.ndarray, linv: np.ndarray) -> None:
        self.sym = sym
        self.bs = bs
        self._lx = lx
        self._linv = linv

    def solve(self, b: np.ndarray) -> np.ndarray:
        """``x`` with ``H x = b``: ``b`` is ``(n, bs)`` or ``(n, bs, k)`` (``k`` right-hand sides), ``x`` the same
        shape, original node order."""
        arr = np.asarray(b, dtype=np.float64)
        n, bs = self.sym.n, self.bs
        if arr.ndim not in (2, 3) or arr.shape[:2] != (n, bs):
            raise PosekitError(f"b: expected shape ({n}, {bs}) or ({n}, {bs}, k), got {arr.shape}")
        if not np.isfinite(arr).all():
            raise PosekitError("b: contains NaN or infinity")
        b3 = np.ascontiguousarray(arr if arr.ndim == 3 else arr[:, :, None])
        sym = self.sym
        if bs == 1:
            x = _solve_scalar(sym._colptr, sym._rowidx, sym.perm, self._lx, self._linv, b3, sym._dense_start)
        else:
            x = _solve(sym._colptr, sym._rowidx, sym.perm, self._lx, self._linv, b3)
        return x.reshape(arr.shape)

    def diag_inverse(self) -> np.ndarray:
        """The diagonal blocks ``(n, bs, bs)`` of ``H⁻¹`` in the original node order (selected inversion by the
        Takahashi recurrences on ``L``'s pattern, about the cost of one factorisation)."""
        sym = self.sym
        return _selinv(sym._colptr, sym._rowidx, sym._rowptr, sym._rowcol, sym._rowpos, sym.perm, self._lx, self._linv)


_BLAS: Any = None


def _one_blas_thread() -> Any:
    """A context in which numpy's BLAS runs on one thread: the dense blocks here are small (a few hundred to a few
    thousand rows), and a multi-threaded BLAS on a busy machine (numba's threads, other processes) loses far more
    to contention than it gains (measured on a loaded 2-core machine: Madrid's whole solve 0.3 s on one thread,
    0.7-4.9 s on two)."""
    global _BLAS
    if _BLAS is None:
        from threadpoolctl import ThreadpoolController

        _BLAS = ThreadpoolController()
    return _BLAS.limit(limits=1, user_api="blas")


def factor(
    sym: SymbolicCholesky, diag: np.ndarray, off: np.ndarray, src: np.ndarray, dst: np.ndarray
) -> NumericCholesky | None:
    """Factorise ``H`` with ``H[i, i] = diag[i]`` (``(n, bs, bs)``, symmetric; its lower triangle is read) and, for
    each edge ``e``, ``H[src[e], dst[e]] += off[e]`` and ``H[dst[e], src[e]] += off[e]ᵀ`` (``off (E, bs, bs)``);
    ``bs`` is 1 or 3 (from ``diag``'s shape). ``src``/``dst`` must be the arrays given to :func:`analyse` (same
    order). None when ``H`` is not numerically positive definite (a pivot not above ``64 eps`` times its diagonal
    entry of ``H``), never NaNs.
    """
    n = sym.n
    d = np.asarray(diag, dtype=np.float64)
    if d.ndim != 3 or d.shape[0] != n or d.shape[1] != d.shape[2] or d.shape[1] not in (1, 3):
        raise PosekitError(f"diag: expected shape ({n}, bs, bs) with bs 1 or 3, got {d.shape}")
    bs = d.shape[1]
    m = sym._src.size
    o = np.asarray(off, dtype=np.float64)
    if o.shape != (m, bs, bs):
        raise PosekitError(f"off: expected shape ({m}, {bs}, {bs}), got {o.shape}")
    s = np.asarray(src)
    t = np.asarray(dst)
    if s.shape != (m,) or t.shape != (m,) or not (np.array_equal(s, sym._src) and np.array_equal(t, sym._dst)):
        raise PosekitError("src, dst: not the edges given to analyse (same arrays, same order)")
    if not (np.isfinite(d).all() and np.isfinite(o).all()):
        raise PosekitError("diag, off: contain NaN or infinity")
    d = np.ascontiguousarray(d)
    o = np.ascontiguousarray(o)
    lx = np.empty((sym.nnz_blocks, bs, bs))
    linv = np.empty((n, bs, bs))
    j0 = max(sym._tail_start, n - _TAIL_MAX_ROWS // bs)
    bad = _factor(
        sym._colptr,
        sym._rowidx,
        sym._rowptr,
        sym._rowcol,
        sym._rowpos,
        sym.perm,
        d,
        o,
        sym._slot,
        sym._trans,
        _RTOL,
        lx,
        linv,
        j0,
    )
    if bad:
        return None
    if j0 < n:
        D = _tail_gather(sym._colptr, sym._rowidx, lx, j0)
        try:
            with _one_blas_thread():
                Lt = np.linalg.cholesky(D)
        except np.linalg.LinAlgError:
            return None
        if _tail_scatter(sym._colptr, sym._rowidx, sym.perm, d, _RTOL, Lt, lx, linv, j0):
            return None
    return NumericCholesky(sym, bs, lx, linv)
