"""The sparse block Cholesky of :mod:`posekit._sparse`: solves and the diagonal of the inverse against dense numpy
(``np.linalg.solve`` / ``inv``) for block sizes 1 and 3 on random graphs, paths, trees, stars, cliques and chains
with chords; the symbolic counts against an independent elimination in Python; the fill against an exact minimum
degree ordering and zero fill where none is needed; non positive definite input; the fill budget; validation.
"""

from __future__ import annotations

import heapq

import numpy as np
import pytest

from posekit import _sparse as sp
from posekit.errors import PosekitError


# ------------------------------------------------------------------------------------------------ graphs and values
def _random_graph(n: int, m: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    a = rng.integers(0, n, m)
    b = rng.integers(0, n, m)
    keep = a != b
    return a[keep], b[keep]


def _relabel(src: np.ndarray, dst: np.ndarray, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The same graph with the nodes renamed at random (so the input order is no help to the ordering)."""
    p = rng.permutation(n)
    return p[src], p[dst]


def _path(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    return _relabel(np.arange(n - 1), np.arange(1, n), n, rng)


def _tree(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    child = np.arange(1, n)
    parent = np.array([rng.integers(0, i) for i in child])
    return _relabel(child, parent, n, rng)


def _star(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    return _relabel(np.zeros(n - 1, np.int64), np.arange(1, n), n, rng)


def _chain(n: int, k: int, chords: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Each node linked to its next ``k``, plus ``chords`` random long-range edges (loop closures)."""
    s = np.concatenate([np.arange(n - d) for d in range(1, k + 1)])
    t = np.concatenate([np.arange(d, n) for d in range(1, k + 1)])
    a, b = _random_graph(n, chords, rng)
    return np.concatenate([s, a]), np.concatenate([t, b])


def _cliques(sizes: list[int], rng: np.random.Generator) -> tuple[int, np.ndarray, np.ndarray]:
    """Dense clusters (cliques) of the given sizes, each linked to the next by two random edges."""
    src, dst, base = [], [], 0
    for c, size in enumerate(sizes):
        iu = np.triu_indices(size, 1)
        src.append(iu[0] + base)
        dst.append(iu[1] + base)
        if c:
            src.append(rng.integers(base - sizes[c - 1], base, 2))
            dst.append(rng.integers(base, base + size, 2))
        base += size
    return base, np.concatenate(src), np.concatenate(dst)


def _graph(kind: str, rng: np.random.Generator) -> tuple[int, np.ndarray, np.ndarray]:
    if kind == "random":
        return (n := 70), *_random_graph(n, 160, rng)
    if kind == "path":
        return (n := 60), *_path(n, rng)
    if kind == "tree":
        return (n := 60), *_tree(n, rng)
    if kind == "star":
        return (n := 40), *_star(n, rng)
    if kind == "chain_chords":
        return 80, *_relabel(*_chain(80, 3, 8, rng), 80, rng)
    if kind == "cliques":
        return _cliques([12, 5, 20, 9], rng)
    if kind == "split":  # two components and isolated nodes
        a, b = _random_graph(30, 60, rng)
        c, d = _path(30, rng)
        return 70, np.concatenate([a, 35 + c]), np.concatenate([b, 35 + d])
    raise AssertionError(kind)


def _values(
    n: int, src: np.ndarray, dst: np.ndarray, bs: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Random ``diag (n, bs, bs)`` and ``off (E, bs, bs)`` whose ``H`` is positive definite (block diagonally
    dominant) with diagonal blocks that are not multiples of the identity."""
    off = rng.standard_normal((src.size, bs, bs))
    weight = np.abs(off).sum(axis=(1, 2))
    row = np.bincount(src, weight, n) + np.bincount(dst, weight, n)
    a = rng.standard_normal((n, bs, bs))
    diag = a @ a.transpose(0, 2, 1) + (row + 0.5)[:, None, None] * np.eye(bs)
    return diag, off


def _dense(n: int, diag: np.ndarray, off: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    bs = diag.shape[1]
    h = np.zeros((n * bs, n * bs))
    for i in range(n):
        h[i * bs : (i + 1) * bs, i * bs : (i + 1) * bs] = diag[i]
    for e in range(src.size):
        a, b = src[e] * bs, dst[e] * bs
        h[a : a + bs, b : b + bs] += off[e]
        h[b : b + bs, a : a + bs] += off[e].T
    return h


def _diag_blocks(m: np.ndarray, bs: int) -> np.ndarray:
    n = m.shape[0] // bs
    return np.stack([m[i * bs : (i + 1) * bs, i * bs : (i + 1) * bs] for i in range(n)])


def _check_dense(n: int, src: np.ndarray, dst: np.ndarray, bs: int, rng: np.random.Generator) -> sp.SymbolicCholesky:
    sym = sp.analyse(n, src, dst)
    assert sym is not None
    diag, off = _values(n, src, dst, bs, rng)
    num = sp.factor(sym, diag, off, src, dst)
    assert num is not None
    h = _dense(n, diag, off, src, dst)
    b = rng.standard_normal((n, bs))
    np.testing.assert_allclose(num.solve(b), np.linalg.solve(h, b.reshape(-1)).reshape(n, bs), rtol=1e-9, atol=1e-12)
    b3 = rng.standard_normal((n, bs, 4))
    want = np.linalg.solve(h, b3.reshape(n * bs, 4)).reshape(n, bs, 4)
    np.testing.assert_allclose(num.solve(b3), want, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(num.diag_inverse(), _diag_blocks(np.linalg.inv(h), bs), rtol=1e-9, atol=1e-13)
    return sym


# ------------------------------------------------------------------------------------------------ references
def _adjacency_sets(n: int, src: np.ndarray, dst: np.ndarray) -> list[set[int]]:
    adj: list[set[int]] = [set() for _ in range(n)]
    for a, b in zip(src.tolist(), dst.tolist()):
        adj[a].add(b)
        adj[b].add(a)
    return adj


def _elimination_counts(n: int, src: np.ndarray, dst: np.ndarray, perm: np.ndarray) -> tuple[int, float]:
    """Entries of ``L`` (diagonal included) and ``Σ_j c_j²`` when eliminating the graph in the order ``perm``,
    by plain elimination on sets (each eliminated node's neighbours become a clique)."""
    adj = _adjacency_sets(n, src, dst)
    nnz, flops = 0, 0.0
    for v in perm.tolist():
        nb = adj[v]
        nnz += len(nb) + 1
        flops += float(len(nb) + 1) ** 2
        for u in nb:
            adj[u].discard(v)
            adj[u].update(w for w in nb if w != u)
        adj[v] = set()
    return nnz, flops


def _exact_minimum_degree(n: int, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Exact minimum degree order (true degrees in the elimination graph, ties by a heap), a slow reference."""
    adj = _adjacency_sets(n, src, dst)
    alive = [True] * n
    heap = [(len(adj[i]), i) for i in range(n)]
    heapq.heapify(heap)
    order = []
    while heap:
        d, v = heapq.heappop(heap)
        if not alive[v] or d != len(adj[v]):
            continue
        alive[v] = False
        order.append(v)
        nb = list(adj[v])
        for u in nb:
            adj[u].discard(v)
            adj[u].update(w for w in nb if w != u)
            heapq.heappush(heap, (len(adj[u]), u))
    return np.array(order)


def _distinct_edges(src: np.ndarray, dst: np.ndarray) -> int:
    return int(np.unique(np.sort(np.stack([src, dst], 1), axis=1), axis=0).shape[0])


# ------------------------------------------------------------------------------------------------ tests
_SEEDS = {"random": 100, "path": 110, "tree": 120, "star": 130, "chain_chords": 140, "cliques": 150, "split": 160}


@pytest.mark.parametrize("bs", [1, 3])
@pytest.mark.parametrize("kind", list(_SEEDS))
def test_solve_and_diag_inverse_match_dense(kind, bs):
    rng = np.random.default_rng(_SEEDS[kind] + bs)
    n, src, dst = _graph(kind, rng)
    sym = _check_dense(n, src, dst, bs, rng)
    assert np.array_equal(np.sort(sym.perm), np.arange(n))


def test_factors_of_one_analysis_are_independent():
    rng = np.random.default_rng(11)
    n, (src, dst) = 50, _random_graph(50, 120, np.random.default_rng(12))
    sym = sp.analyse(n, src, dst)
    assert sym is not None
    first = _values(n, src, dst, 3, rng)
    second = _values(n, src, dst, 3, rng)
    num1 = sp.factor(sym, *first, src, dst)
    num2 = sp.factor(sym, *second, src, dst)
    assert num1 is not None and num2 is not None
    b = rng.standard_normal((n, 3))
    for num, (diag, off) in ((num1, first), (num2, second)):
        h = _dense(n, diag, off, src, dst)
        np.testing.assert_allclose(num.solve(b).reshape(-1), np.linalg.solve(h, b.reshape(-1)), rtol=1e-9)


@pytest.mark.parametrize("kind", ["tree", "path", "star"])
def test_no_fill_on_trees(kind):
    """A tree (a path, a star), renamed at random, is ordered without fill: ``nnz_blocks = n + E`` and the flops
    are those of that pattern."""
    rng = np.random.default_rng(21)
    if kind == "tree":
        n, (src, dst) = 2000, _tree(2000, rng)
    elif kind == "path":
        n, (src, dst) = 3000, _path(3000, rng)
    else:  # the centre is a dense row, set aside by the ordering
        n, (src, dst) = 600, _star(600, rng)
    sym = sp.analyse(n, src, dst)
    assert sym is not None
    assert sym.nnz_blocks == n + src.size
    assert sym.flops == _elimination_counts(n, src, dst, sym.perm)[1]


@pytest.mark.parametrize("kind", ["random", "chain_chords", "cliques"])
def test_symbolic_counts_match_an_elimination_and_fill_is_near_exact_minimum_degree(kind):
    rng = np.random.default_rng(31)
    if kind == "random":
        n, (src, dst) = 400, _random_graph(400, 900, rng)
    elif kind == "chain_chords":
        n, (src, dst) = 1200, _relabel(*_chain(1200, 3, 40, rng), 1200, rng)
    else:
        n, src, dst = _cliques([30, 8, 40, 15, 25, 3], rng)
        src, dst = _relabel(src, dst, n, rng)
    sym = sp.analyse(n, src, dst)
    assert sym is not None
    nnz, flops = _elimination_counts(n, src, dst, sym.perm)
    assert (sym.nnz_blocks, sym.flops) == (nnz, flops)
    best, _ = _elimination_counts(n, src, dst, _exact_minimum_degree(n, src, dst))
    natural, _ = _elimination_counts(n, src, dst, np.arange(n))
    assert sym.nnz_blocks <= 1.1 * best
    assert sym.nnz_blocks < 0.6 * natural


def test_chain_with_chords_has_bounded_fill():
    """A chain of 10,000 nodes linked to their next 5 (renamed at random) with 20 loop closures: each closure adds
    a cycle through the band, so the fill is a few entries per column, not the envelope of a banded order."""
    rng = np.random.default_rng(41)
    n = 10_000
    src, dst = _relabel(*_chain(n, 5, 20, rng), n, rng)
    sym = sp.analyse(n, src, dst)
    assert sym is not None
    assert sym.nnz_blocks <= 2.0 * (n + src.size)
    assert np.diff(sym._colptr).max() <= 40  # the largest column (a separator): 22 here
    assert sym.flops < 150.0 * n


def test_parallel_edges_merge():
    rng = np.random.default_rng(51)
    n, (src, dst) = 40, _random_graph(40, 70, rng)
    twice_src = np.concatenate([src, dst, src[:10]])  # each edge again reversed, and some a third time
    twice_dst = np.concatenate([dst, src, dst[:10]])
    sym = _check_dense(n, twice_src, twice_dst, 3, rng)
    single = sp.analyse(n, src, dst)
    assert single is not None
    assert sym.nnz_blocks == single.nnz_blocks
    assert _distinct_edges(src, dst) < src.size  # the random graph itself had parallel edges too
    _check_dense(n, twice_src, twice_dst, 1, rng)


@pytest.mark.parametrize("bs", [1, 3])
def test_not_positive_definite_is_none(bs):
    rng = np.random.default_rng(61 + bs)
    n, (src, dst) = 60, _chain(60, 2, 10, rng)
    sym = sp.analyse(n, src, dst)
    assert sym is not None
    diag, off = _values(n, src, dst, bs, rng)
    assert sp.factor(sym, diag, off, src, dst) is not None
    assert np.linalg.eigvalsh(_dense(n, diag, 10.0 * off, src, dst))[0] < 0.0  # no longer dominant: indefinite
    assert sp.factor(sym, diag, 10.0 * off, src, dst) is None
    bad = diag.copy()
    bad[17] = -np.eye(bs)  # one pivot block indefinite
    assert sp.factor(sym, bad, off, src, dst) is None
    # the graph Laplacian (distinct edges, unit weights) is singular: None; with a small ridge it factorises
    pairs = np.unique(np.sort(np.stack([src, dst], 1), axis=1), axis=0)
    a, b = pairs[:, 0], pairs[:, 1]
    sym2 = sp.analyse(n, a, b)
    assert sym2 is not None
    degree = np.bincount(a, minlength=n) + np.bincount(b, minlength=n)
    lap_diag = degree[:, None, None] * np.eye(bs)
    lap_off = np.broadcast_to(-np.eye(bs), (a.size, bs, bs))
    assert sp.factor(sym2, lap_diag, lap_off, a, b) is None
    assert sp.factor(sym2, lap_diag + 1e-6 * np.eye(bs), lap_off, a, b) is not None


def test_fill_budget_is_exact_and_aborts_early():
    rng = np.random.default_rng(71)
    n, (src, dst) = 300, _random_graph(300, 900, rng)
    full = sp.analyse(n, src, dst)
    assert full is not None
    at = sp.analyse(n, src, dst, max_nnz_blocks=full.nnz_blocks)
    assert at is not None and at.nnz_blocks == full.nnz_blocks and np.array_equal(at.perm, full.perm)
    assert sp.analyse(n, src, dst, max_nnz_blocks=full.nnz_blocks - 1) is None
    assert sp.analyse(n, src, dst, max_nnz_blocks=n + _distinct_edges(src, dst) - 1) is None  # before ordering
    # the ordering itself stops as soon as its count of L's entries passes the budget: on a 60 x 60 grid, whose
    # fill grows steadily over the elimination, it stops with about half of the full count for half the budget
    k = 60
    grid = np.arange(k * k).reshape(k, k)
    a = np.concatenate([grid[:, :-1].ravel(), grid[:-1, :].ravel()])
    b = np.concatenate([grid[:, 1:].ravel(), grid[1:, :].ravel()])
    ptr, adj = sp._adjacency(k * k, *_relabel(a, b, k * k, rng))
    perm, lnz_full = sp._amd(k * k, ptr, adj, 10**12)
    assert perm.size == k * k
    assert sp._amd(k * k, ptr, adj, lnz_full)[0].size == k * k  # the count is exact: the boundary is sharp
    assert sp._amd(k * k, ptr, adj, lnz_full - 1)[0].size == 0
    perm, lnz = sp._amd(k * k, ptr, adj, lnz_full // 2)
    assert perm.size == 0 and lnz_full // 2 < lnz < 0.6 * lnz_full
    big_n, (a, b) = 3000, _random_graph(3000, 60_000, rng)
    assert sp.analyse(big_n, a, b, max_nnz_blocks=300_000) is None


def test_bad_arguments():
    src, dst = np.array([0, 1, 2]), np.array([1, 2, 3])
    cases = [
        (lambda: sp.analyse(-1, src, dst), "n: expected a non-negative integer"),
        (lambda: sp.analyse(4.0, src, dst), "n: expected a non-negative integer"),
        (lambda: sp.analyse(4, src.astype(float), dst), "src: expected a 1-D integer array"),
        (lambda: sp.analyse(4, src, dst[:, None]), "dst: expected a 1-D integer array"),
        (lambda: sp.analyse(3, src, dst), r"dst: node indices must lie in \[0, 3\)"),
        (lambda: sp.analyse(4, src, dst[:2]), "src and dst: expected the same length"),
        (lambda: sp.analyse(4, np.array([0, 2]), np.array([1, 2])), "edge 1 is a self-loop at node 2"),
        (lambda: sp.analyse(4, src, dst, max_nnz_blocks=1.5), "max_nnz_blocks: expected an integer or None"),
    ]
    for call, match in cases:
        with pytest.raises(PosekitError, match=match):
            call()
    sym = sp.analyse(4, src, dst)
    assert sym is not None
    diag, off = np.tile(4.0 * np.eye(3), (4, 1, 1)), np.tile(-np.eye(3), (3, 1, 1))
    nan_off = off.copy()
    nan_off[1, 0, 0] = np.nan
    cases = [
        (lambda: sp.factor(sym, diag[:3], off, src, dst), r"diag: expected shape \(4, bs, bs\)"),
        (lambda: sp.factor(sym, diag[:, :2, :2], off[:, :2, :2], src, dst), "with bs 1 or 3"),
        (lambda: sp.factor(sym, diag, off[:, :1, :1], src, dst), r"off: expected shape \(3, 3, 3\)"),
        (lambda: sp.factor(sym, diag, off, dst, src), "not the edges given to analyse"),
        (lambda: sp.factor(sym, diag, off, src[:2], dst[:2]), "not the edges given to analyse"),
        (lambda: sp.factor(sym, diag, nan_off, src, dst), "contain NaN or infinity"),
    ]
    for call, match in cases:
        with pytest.raises(PosekitError, match=match):
            call()
    num = sp.factor(sym, diag, off, src, dst)
    assert num is not None
    for b, match in ((np.ones((4, 1)), r"b: expected shape \(4, 3\)"), (np.full((4, 3), np.nan), "b: contains NaN")):
        with pytest.raises(PosekitError, match=match):
            num.solve(b)


def test_scalar_solve_kernel_matches_the_block_kernel_with_several_right_hand_sides():
    """Block size 1 has its own triangular solves (column loop innermost); they give the generic kernel's
    numbers and the dense answer."""
    rng = np.random.default_rng(77)
    n = 300
    chain = [(i, i + k) for k in (1, 2, 3) for i in range(n - k)]
    chords = [tuple(p) for p in rng.integers(0, n, size=(40, 2)) if p[0] != p[1]]
    e = np.array(chain + chords)
    w = rng.uniform(0.5, 2.0, len(e))
    diag = (np.bincount(e[:, 0], w, n) + np.bincount(e[:, 1], w, n) + 0.1)[:, None, None]
    off = -w[:, None, None]
    sym = sp.analyse(n, e[:, 0], e[:, 1])
    fac = sp.factor(sym, diag, off, e[:, 0], e[:, 1])
    b = rng.normal(size=(n, 1, 3))
    x = fac.solve(b)
    generic = sp._solve(sym._colptr, sym._rowidx, sym.perm, fac._lx, fac._linv, b)
    np.testing.assert_allclose(x, generic, rtol=1e-13, atol=1e-13)
    H = np.diag(diag[:, 0, 0])
    np.add.at(H, (e[:, 0], e[:, 1]), -w)
    np.add.at(H, (e[:, 1], e[:, 0]), -w)
    np.testing.assert_allclose(x[:, 0, :], np.linalg.solve(H, b[:, 0, :]), rtol=1e-10, atol=1e-12)


def test_dense_trailing_block_gives_the_left_looking_factor(monkeypatch):
    """Block size 1: the trailing columns (the dense separators) are factored by LAPACK; its factor, solves and
    selected inverse equal the left-looking loop's and the dense answers, and a matrix that is not positive
    definite in the tail is still refused."""
    rng = np.random.default_rng(78)
    n = 200
    e = rng.integers(0, n, size=(1500, 2))
    e = e[e[:, 0] != e[:, 1]]
    w = rng.uniform(0.5, 2.0, len(e))
    diag = (np.bincount(e[:, 0], w, n) + np.bincount(e[:, 1], w, n) + 0.05)[:, None, None]
    off = -w[:, None, None]
    sym = sp.analyse(n, e[:, 0], e[:, 1])
    assert n - sym._dense_start >= 32  # this graph has a dense tail
    assert sym._tail_start <= sym._dense_start  # ... factored by LAPACK, from the sparser columns before it on
    fac = sp.factor(sym, diag, off, e[:, 0], e[:, 1])
    monkeypatch.setattr(sp, "_DENSE_TAIL_MIN", 10**9)
    sym_plain = sp.analyse(n, e[:, 0], e[:, 1])
    assert sym_plain._dense_start == n and sym_plain._tail_start == n
    plain = sp.factor(sym_plain, diag, off, e[:, 0], e[:, 1])
    np.testing.assert_allclose(fac._lx, plain._lx, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(fac._linv, plain._linv, rtol=1e-10, atol=1e-12)
    H = np.diag(diag[:, 0, 0])
    np.add.at(H, (e[:, 0], e[:, 1]), -w)
    np.add.at(H, (e[:, 1], e[:, 0]), -w)
    b = rng.normal(size=(n, 1, 2))
    np.testing.assert_allclose(fac.solve(b)[:, 0, :], np.linalg.solve(H, b[:, 0, :]), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(fac.diag_inverse()[:, 0, 0], np.diag(np.linalg.inv(H)), rtol=1e-9)
    # a Laplacian without its diagonal shift is singular: the last pivot (in the dense tail) fails
    singular = (np.bincount(e[:, 0], w, n) + np.bincount(e[:, 1], w, n))[:, None, None]
    assert sp.factor(sym, singular, off, e[:, 0], e[:, 1]) is None


def test_lapack_tail_with_3x3_blocks_and_three_right_hand_sides(monkeypatch):
    """Block size 3 (rotation blocks off the diagonal): the factor with a LAPACK tail equals the left-looking
    loop's; the three-right-hand-side solve of block size 1 equals the general one and dense numpy."""
    rng = np.random.default_rng(79)
    n = 120
    e = rng.integers(0, n, size=(900, 2))
    e = e[e[:, 0] != e[:, 1]]
    m = len(e)
    w = rng.uniform(0.5, 2.0, m)
    A = rng.normal(size=(m, 3, 3))
    U = np.linalg.qr(A)[0]  # orthogonal blocks
    diag3 = (np.bincount(e[:, 0], w, n) + np.bincount(e[:, 1], w, n) + 0.1)[:, None, None] * np.eye(3)
    off3 = -w[:, None, None] * U
    sym = sp.analyse(n, e[:, 0], e[:, 1])
    assert sym._tail_start < n and sym._dense_start < n
    fac = sp.factor(sym, diag3, off3, e[:, 0], e[:, 1])
    diag1 = diag3[:, :1, :1]
    off1 = -w[:, None, None]
    fac1 = sp.factor(sym, diag1, off1, e[:, 0], e[:, 1])
    monkeypatch.setattr(sp, "_DENSE_TAIL_MIN", 10**9)
    plain = sp.factor(sp.analyse(n, e[:, 0], e[:, 1]), diag3, off3, e[:, 0], e[:, 1])
    np.testing.assert_allclose(fac._lx, plain._lx, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(fac._linv, plain._linv, rtol=1e-10, atol=1e-12)
    H = np.zeros((3 * n, 3 * n))
    for i in range(n):
        H[3 * i:3 * i + 3, 3 * i:3 * i + 3] = diag3[i]
    for k, (i, j) in enumerate(e):
        H[3 * i:3 * i + 3, 3 * j:3 * j + 3] += off3[k]
        H[3 * j:3 * j + 3, 3 * i:3 * i + 3] += off3[k].T
    b = rng.normal(size=(n, 3, 2))
    x = fac.solve(b)
    np.testing.assert_allclose(x.reshape(3 * n, 2), np.linalg.solve(H, b.reshape(3 * n, 2)), rtol=1e-9, atol=1e-12)
    # block size 1, three right-hand sides (the registers path) against four (the general loop) and numpy
    b4 = rng.normal(size=(n, 1, 4))
    x3 = fac1.solve(b4[:, :, :3])
    x4 = fac1.solve(b4)
    np.testing.assert_allclose(x3, x4[:, :, :3], rtol=1e-12, atol=1e-14)
    L = np.diag(diag1[:, 0, 0])
    np.add.at(L, (e[:, 0], e[:, 1]), -w)
    np.add.at(L, (e[:, 1], e[:, 0]), -w)
    np.testing.assert_allclose(x3[:, 0, :], np.linalg.solve(L, b4[:, 0, :3]), rtol=1e-9, atol=1e-12)
