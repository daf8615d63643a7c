r"""T1 transitions: swap a short edge so the four cells around it change neighbours.

Edge a → b is run counter-clockwise by cell P (on its left) and b → a by cell Q; R is the
third cell at a, S the third cell at b (both vertices trivalent). After the swap P and Q no
longer touch, R and S share a new edge a' b', perpendicular to the old one, centred on its
midpoint, of length ``new_length``::

          S                         S
       y  b  u                  y a'—b' u
     P    |    Q      →       P    ·    Q
       x  a  w                  x a'—b' w        (a' keeps id a, b' keeps id b)
          R                         R

The new edge runs along the line from Q's centre to P's (perpendicular to the old edge in a
regular tiling; in a disordered one that is the direction the four cells agree on, and a new
edge put across it turns over at once).

In corner lists: P (x a b y) → (x a' y); Q (u b a w) → (u b' w); R (w a x) → (w b' a' x);
S (y b u) → (y a' b' u). Periodic images are carried through P's frame: a vertex's image in
another cell is its image in P shifted by that cell's frame offset (read off a vertex the two
cells share), so the CSR layout, the orientation and the unwrapped geometry stay valid.
Cells keep their ids (per-cell parameters are untouched); edges are renumbered.

On an open patch the same swap happens at the free boundary, with the outside in the place of
one cell: an edge between two cells whose one end is a boundary vertex of just those two (S is
the outside: P and Q part, R reaches the boundary, b' becomes a boundary vertex of Q and R), and
its inverse, a boundary edge of P whose two ends each have one other cell (Q is the outside: P
leaves the boundary, R and S meet along a new edge whose end b' is on the boundary). The absent
cell is −1 in :func:`swap_cells` and in the records.

T2 transitions remove a collapsing triangle T (corners a, b, c, each vertex trivalent): its
three vertices merge into one at T's centroid, each of the three neighbours loses one corner,
and T disappears. Cell ids after T are shifted down and vertices b, c are removed, so a T2
returns the map from old to new cell ids (−1 for the removed cell) for per-cell data.
"""

from __future__ import annotations

import logging

import numpy as np

from ..errors import MeshError
from .polygon import PolygonMesh
from .topology import Edges, side_key

log = logging.getLogger(__name__)


def _cells_at(topo, v):
    off, cells = topo.vertex_cells
    return cells[off[v]:off[v + 1]]


def swap_cells(topo, edge):
    """The four cells (P, Q, R, S) around edge id ``edge`` of a swappable edge (see the module
    docstring): P, Q on its sides, R the third cell at its first vertex, S at its second; −1
    for the outside at a boundary swap (Q or S)."""
    return _swap_frame(topo, edge)[2:]


def _swap_frame(topo, edge):
    """(a, b, P, Q, R, S) of a swappable edge, oriented so that P runs a → b and an absent
    (outside) cell is Q or S."""
    e = topo.edges
    a, b = (int(x) for x in e.verts[edge])
    P, Q = (int(x) for x in e.cells[edge])
    Ra = set(_cells_at(topo, a).tolist()) - {P, Q}
    if Q >= 0 and not Ra:  # the boundary end is a: run the edge the other way
        a, b, P, Q = b, a, Q, P
        Ra = set(_cells_at(topo, a).tolist()) - {P, Q}
    Sb = set(_cells_at(topo, b).tolist()) - {P, Q}
    R = int(next(iter(Ra)))
    S = int(next(iter(Sb))) if Sb else -1
    return a, b, P, Q, R, S


def t1_candidates(mesh: PolygonMesh, threshold, among=None) -> np.ndarray:
    """Edges shorter than ``threshold`` whose swap is possible, shortest first (edge ids);
    only the edge ids ``among`` when given.

    Possible: both ends trivalent, four distinct cells around the edge, and the two cells that
    lose a side have at least four. On an open patch also the boundary swaps (module
    docstring): the outside counts as the fourth cell at a boundary vertex of two cells.
    """
    L = mesh.edge_lengths()
    if among is None:
        short = np.flatnonzero(L < threshold)
    else:
        among = np.unique(np.asarray(among, dtype=np.int64))
        short = among[L[among] < threshold]
    if len(short) == 0:
        return short
    topo = mesh.topology
    e = topo.edges
    off, corner = topo.vertex_corners
    deg = np.diff(off)
    sides = topo.sides
    short = short[np.argsort(L[short])]
    a, b = e.verts[short, 0], e.verts[short, 1]
    P, Q = e.cells[short, 0], e.cells[short, 1]
    at_boundary = (a != b) & ((Q < 0) | (deg[a] == 2) | (deg[b] == 2))
    # interior: both ends trivalent with three distinct cells, P and Q among them (so the
    # third cells R and S are unique), R ≠ S, and P and Q keep at least three sides
    ok = (a != b) & ~at_boundary & (deg[a] == 3) & (deg[b] == 3)
    ok &= (sides[P] >= 4) & (sides[np.maximum(Q, 0)] >= 4)
    cell = topo.cell_of_corner
    three = np.arange(3)
    rest = []
    for v in (a, b):
        c = cell[corner[np.where(ok, off[v], 0)[:, None] + three]]  # (K, 3)
        ok &= (c[:, 0] != c[:, 1]) & (c[:, 0] != c[:, 2]) & (c[:, 1] != c[:, 2])
        pq = (c == P[:, None]) | (c == Q[:, None])
        ok &= pq.sum(axis=1) == 2
        rest.append(c[np.arange(len(c)), np.argmax(~pq, axis=1)])
    ok &= rest[0] != rest[1]
    if at_boundary.any():
        on_bnd = np.zeros(len(deg), dtype=bool)
        on_bnd[topo.boundary_vertices] = True
        for q in np.flatnonzero(at_boundary):
            ok[q] = _boundary_swappable(topo, deg, sides, on_bnd, a[q], b[q], P[q], Q[q])
    return short[ok].astype(int)


def _boundary_swappable(topo, deg, sides, on_bnd, a, b, P, Q) -> bool:
    """Is edge (a, b) between cells P, Q (Q = −1: a boundary edge of P) a boundary swap?"""
    ca, cb = set(_cells_at(topo, a).tolist()), set(_cells_at(topo, b).tolist())
    if Q < 0:  # P leaves the boundary: each end has one other cell, and they differ
        if deg[a] != 2 or deg[b] != 2 or sides[P] < 4:
            return False
        R, S = ca - {P}, cb - {P}
        return len(ca) == 2 and len(cb) == 2 and len(R) == 1 and len(S) == 1 and R != S
    if sides[P] < 4 or sides[Q] < 4:
        return False
    if deg[a] == 2:  # the boundary end is b below
        a, b, ca, cb = b, a, cb, ca
    # a interior and trivalent, b a boundary vertex of exactly P and Q
    return (deg[a] == 3 and deg[b] == 2 and on_bnd[b] and not on_bnd[a]
            and cb == {int(P), int(Q)} and len(ca - {int(P), int(Q)}) == 1)


def t1(mesh: PolygonMesh, edges, new_length) -> tuple[PolygonMesh, list]:
    """Apply T1 swaps to the given edge ids (those sharing a cell or vertex with an earlier one
    in the list are skipped and left for the next call); ``new_length`` is a scalar or one
    length per edge. Returns the new mesh and a record per swap:
    dict(edge=(a, b), cells=(P, Q, R, S), old_length, new_length).

    A batch of interior swaps (:func:`interior_frames`) is done with array operations over
    the swaps (:func:`_t1_batch`); a batch with a boundary swap or an irregular
    neighbourhood one swap at a time on corner lists (:func:`_t1_loop`). Both give the same
    mesh to the bit (tested)."""
    if not len(edges):
        return mesh, []
    edges = np.asarray(edges, dtype=np.int64).reshape(-1)
    lengths = np.broadcast_to(np.asarray(new_length, dtype=float), (len(edges),))
    frames = interior_frames(mesh.topology, edges)
    if frames is None:
        return _t1_loop(mesh, edges, lengths)
    return _t1_batch(mesh, frames, lengths)


def interior_frames(topo, edges):
    """The swap frames of interior edges at once: a dict of (K,) int arrays ``a, b, P, Q, R,
    S`` (as :func:`swap_cells`) and the CSR positions ``pPa, pPb`` (a, b in P), ``pQa, pQb``,
    ``pRa``, ``pSb``; None unless every edge is an interior swap with a regular
    neighbourhood: two distinct ends, each a corner of exactly three distinct cells (P, Q and
    one more), R ≠ S, and Q running the edge b → a."""
    e = topo.edges
    edges = np.asarray(edges, dtype=np.int64)
    a, b = e.verts[edges, 0], e.verts[edges, 1]
    P, Q = e.cells[edges, 0], e.cells[edges, 1]
    off, corner = topo.vertex_corners
    deg = np.diff(off)
    if not ((Q >= 0).all() and (a != b).all() and (deg[a] == 3).all() and (deg[b] == 3).all()):
        return None
    cell = topo.cell_of_corner
    three = np.arange(3)
    ca = corner[off[a][:, None] + three]  # (K, 3) CSR positions of a's corners
    cb = corner[off[b][:, None] + three]
    cella, cellb = cell[ca], cell[cb]
    rows = np.arange(len(edges))

    def pick(pos, cells, c):  # the position whose cell is c (exactly one)
        hit = cells == c[:, None]
        return pos[rows, np.argmax(hit, axis=1)], hit.sum(axis=1) == 1

    def other(pos, cells):  # the one corner in neither P nor Q
        hit = (cells != P[:, None]) & (cells != Q[:, None])
        return pos[rows, np.argmax(hit, axis=1)], hit.sum(axis=1) == 1

    pPa, okPa = pick(ca, cella, P)
    pQa, okQa = pick(ca, cella, Q)
    pRa, okR = other(ca, cella)
    pQb, okQb = pick(cb, cellb, Q)
    pSb, okS = other(cb, cellb)
    _, okPb = pick(cb, cellb, P)
    R, S = cell[pRa], cell[pSb]
    # Q runs b → a (else the corner lists disagree on the orientation: the swap-by-swap path
    # raises on it)
    ccw = topo.next_corner[pQb] == pQa
    if not (okPa & okQa & okR & okQb & okS & okPb & (R != S) & ccw).all():
        return None
    return {"a": a, "b": b, "P": P, "Q": Q, "R": R, "S": S, "pPa": e.pos[edges, 0],
            "pPb": e.pos[edges, 1], "pQa": pQa, "pQb": pQb, "pRa": pRa, "pSb": pSb}


def _disjoint(frames) -> np.ndarray:
    """Indices of the swaps taken, in order: each skips when it shares a cell or an end
    vertex with a swap taken before it (greedy, as :func:`_t1_loop`)."""
    quads = np.stack([frames[k] for k in "PQRS"], axis=1).tolist()
    ends = np.stack([frames["a"], frames["b"]], axis=1).tolist()
    cells, verts, take = set(), set(), []
    for q, (p, (a, b)) in enumerate(zip(quads, ends)):
        if cells.isdisjoint(p) and a not in verts and b not in verts:
            cells.update(p)
            verts.add(a)
            verts.add(b)
            take.append(q)
    return np.asarray(take, dtype=np.int64)


def _t1_batch(mesh, fr, lengths):
    """The swaps of interior frames ``fr`` (:func:`interior_frames`) with array operations:
    the same vertex positions and corner lists as :func:`_swap`, one swap after another.
    Per swap P loses corner b, Q loses a, R gets b before a, S gets a before b; a and b move
    to the new edge. Corners are renumbered by one cumulative sum over the CSR positions."""
    take = _disjoint(fr)
    fr = {k: v[take] for k, v in fr.items()}
    lengths = np.asarray(lengths, dtype=float)[take]
    a, b, P, Q = fr["a"], fr["b"], fr["P"], fr["Q"]
    box = mesh.box if mesh.periodic else np.zeros((2, 2))
    img = mesh.images
    na_P, nb_P = img[fr["pPa"]], img[fr["pPb"]]
    sQ = img[fr["pQa"]] - na_P
    sR = img[fr["pRa"]] - na_P
    sS = img[fr["pSb"]] - nb_P

    def shift(n):  # n @ box per row, as _image_shift of one swap
        return n[:, :1] * box[0] + n[:, 1:] * box[1]

    verts = mesh.vertices.copy()
    Ya = verts[a] + shift(na_P)
    Yb = verts[b] + shift(nb_P)
    d = Yb - Ya
    L = np.hypot(d[:, 0], d[:, 1])
    t = np.where((L > 0)[:, None], d / np.where(L > 0, L, 1.0)[:, None], [0.0, 1.0])
    perp = np.stack([-t[:, 1], t[:, 0]], axis=1)  # points into P (left of a → b)
    mid = 0.5 * (Ya + Yb)
    centroids = (np.add.reduceat(mesh.corner_positions(), mesh.offsets[:-1], axis=0)
                 / np.diff(mesh.offsets)[:, None])
    n = centroids[P] - (centroids[Q] - shift(sQ))  # from Q's centre to P's (as _swap)
    nn = np.hypot(n[:, 0], n[:, 1])
    along = (nn > 0) & (n[:, 0] * perp[:, 0] + n[:, 1] * perp[:, 1] > 0.1 * nn)
    n = np.where(along[:, None], n / np.where(nn > 0, nn, 1.0)[:, None], perp)
    half = (0.5 * lengths)[:, None] * n
    verts[a] = (mid + half) - shift(na_P)
    verts[b] = (mid - half) - shift(nb_P)
    # corner lists: two deletions and two insertions per swap, so nnz stays
    nnz = len(mesh.indices)
    ins = np.zeros(nnz, dtype=np.int64)
    ins[fr["pRa"]] = 1
    ins[fr["pSb"]] = 1
    dele = np.zeros(nnz, dtype=np.int64)
    dele[fr["pPb"]] = 1
    dele[fr["pQa"]] = 1
    ins -= dele
    new_of_old = np.cumsum(ins)  # + (the deletions before, not at, each position)
    new_of_old += dele
    new_of_old += np.arange(nnz)
    keep = np.flatnonzero(dele == 0)
    # every new corner's old position (the inserted ones written below): one 1-D scatter,
    # then gathers by np.take (fancy row indexing of the (nnz, 2) images costs 6 × as much)
    src = np.zeros(nnz, dtype=np.int64)
    src[np.take(new_of_old, keep)] = keep
    indices = np.take(mesh.indices, src)
    images = np.take(img, src, axis=0)
    at_R = new_of_old[fr["pRa"]] - 1  # (b before a in R, a before b in S)
    at_S = new_of_old[fr["pSb"]] - 1
    indices[at_R], images[at_R] = b, nb_P + sR
    indices[at_S], images[at_S] = a, na_P + sS
    images[new_of_old[fr["pQb"]]] = nb_P + sQ
    delta = np.zeros(mesh.n_cells, dtype=np.int64)
    delta[P] -= 1
    delta[Q] -= 1
    delta[fr["R"]] += 1
    delta[fr["S"]] += 1
    offsets = mesh.offsets + np.concatenate([[0], np.cumsum(delta)])
    new = PolygonMesh(verts, offsets, indices, images if mesh.periodic else None,
                      mesh.box, mesh.cell_data)
    _carry_topology(mesh.topology, new.topology, fr, new_of_old, at_R, at_S)
    quads = np.stack([P, Q, fr["R"], fr["S"]], axis=1).tolist()
    records = [{"edge": (int(x), int(y)), "cells": tuple(q), "old_length": float(l),
                "new_length": float(nl)}
               for x, y, q, l, nl in zip(a.tolist(), b.tolist(), quads, L.tolist(),
                                         lengths.tolist())]
    return new, records


def _carry_topology(old, new, fr, new_of_old, at_R, at_S):
    """Give ``new`` (the topology after a batch of interior swaps ``fr``) its edge table and
    vertex → corner map from those of ``old``, without a sort over all sides; the same arrays
    as built from scratch (tested). ``new_of_old``: new CSR position of every kept corner;
    ``at_R``, ``at_S``: the positions of the inserted corners (b in R, a in S).

    Per swap three edges go (a–b, b–y, a–w) and three come (a–y between P and S, b–w between
    Q and R, the new a–b between R and S); every other edge keeps its two sides, whose
    positions move by ``new_of_old`` (increasing, so the first owner stays first). Edge ids
    follow the sorted keys: the kept keys and the new ones are merged. Nothing is filled (the
    tables are built on first use as before) when ``old`` has not built them, or where the
    keys do not pack (:func:`~polymech.mesh.topology.side_key`)."""
    d = old.__dict__
    if not (d.get("_packed_keys") and "edges" in d and "vertex_corners" in d):
        return
    e, keys_old = d["edges"], d["edge_keys"]
    N = new_of_old
    prev = old.prev_corner
    nxt, cell, ind, img = new.next_corner, new.cell_of_corner, new.indices, new.images
    # the two sides (new positions) of each new edge: a–y, b–w, a–b
    one = np.concatenate([N[fr["pPa"]], N[fr["pQb"]], at_S])
    two = np.concatenate([N[prev[fr["pSb"]]], N[prev[fr["pRa"]]], at_R])

    def key(p):
        q = nxt[p]
        return side_key(ind[p], ind[q], img[q, 0] - img[p, 0], img[q, 1] - img[p, 1],
                        new.n_vertices)[0]

    k1, k2 = key(one), key(two)
    if k1 is None or k2 is None or not np.array_equal(k1, k2):  # pragma: no cover
        return
    gone = np.concatenate([e.side[fr["pPa"]], e.side[fr["pPb"]], e.side[fr["pQa"]]])
    kept = np.ones(len(keys_old), dtype=bool)
    kept[gone] = False
    kept_keys = keys_old[kept]
    srt = np.argsort(k1, kind="stable")
    ks = k1[srt]
    at = np.searchsorted(kept_keys, ks)
    clash = (at < len(kept_keys)) & (kept_keys[np.minimum(at, len(kept_keys) - 1)] == ks)
    if (kept.sum() + len(ks) != len(keys_old) or clash.any()
            or (len(ks) > 1 and (ks[1:] == ks[:-1]).any())):  # pragma: no cover
        return
    fid = np.empty(len(ks), dtype=np.int64)
    fid[srt] = at + np.arange(len(ks))  # edge id of each new edge
    kid = np.arange(len(kept_keys)) + np.searchsorted(ks, kept_keys)  # of each kept edge
    E = len(keys_old)
    first = np.empty(E, dtype=np.int64)
    cells = np.empty((E, 2), dtype=np.int64)
    count = np.empty(E, dtype=np.int64)
    keys = np.empty(E, dtype=np.int64)
    first[kid] = np.take(N, e.pos[:, 0][kept])
    for j in (0, 1):  # (per column: fancy row indexing of (E, 2) costs ~4 × as much)
        cells[kid, j] = e.cells[:, j][kept]
    count[kid] = e.count[kept]
    keys[kid] = kept_keys
    lo, hi = np.minimum(one, two), np.maximum(one, two)
    first[fid] = lo
    cells[fid, 0], cells[fid, 1] = cell[lo], cell[hi]
    count[fid] = 2
    keys[fid] = k1
    new_id = np.full(E, -1, dtype=np.int64)
    new_id[kept] = kid
    stay = np.ones(len(N), dtype=bool)
    stay[fr["pPb"]] = False
    stay[fr["pQa"]] = False
    side = np.empty(len(N), dtype=np.int64)
    stay = np.flatnonzero(stay)
    side[np.take(N, stay)] = np.take(new_id, np.take(e.side, stay))
    side[one] = fid
    side[two] = fid
    if (side < 0).any():  # pragma: no cover - (a side left without its edge)
        return
    second = np.take(nxt, first)
    new.__dict__["edges"] = Edges(pos=np.stack([first, second], axis=1),
                                  verts=np.stack([np.take(ind, first), np.take(ind, second)],
                                                 axis=1),
                                  cells=cells, count=count, side=side)
    new.__dict__["edge_keys"] = keys
    new.__dict__["_packed_keys"] = True
    # vertex → corners: the same degrees; a's corner in Q becomes its new one in S, b's in P
    # its new one in R; every list stays ascending but those of a and b (re-sorted)
    off, order = d["vertex_corners"]
    order = N[order]
    three = np.arange(3)
    for v, lost, got in ((fr["a"], fr["pQa"], at_S), (fr["b"], fr["pPb"], at_R)):
        rows = off[v][:, None] + three
        hit = d["vertex_corners"][1][rows] == lost[:, None]
        order[rows[hit]] = got
        order[rows] = np.sort(order[rows], axis=1)
    new.__dict__["vertex_corners"] = (off, order)
    three_old = d.get("trivalent_edges")
    if three_old is not None:  # the three edges at each vertex, ascending ids
        K = len(fr["a"])
        f_ay, f_bw, f_ab = fid[:K], fid[K:2 * K], fid[2 * K:]
        y, w = ind[nxt[N[fr["pPa"]]]], ind[nxt[N[fr["pQb"]]]]
        three = new_id[three_old]
        for v, got in ((fr["a"], (f_ay, f_ab)), (fr["b"], (f_bw, f_ab)), (y, (f_ay,)),
                       (w, (f_bw,))):
            row = three[v]
            lost = row < 0
            if not (lost.sum(axis=1) == len(got)).all():  # pragma: no cover
                return
            row[lost] = np.stack(got, axis=1).ravel()
            three[v] = np.sort(row, axis=1)
        new.__dict__["trivalent_edges"] = three


def _t1_loop(mesh, edges, lengths):
    """The swaps one at a time on corner lists (:class:`_LazyCells`), any neighbourhood."""
    topo = mesh.topology
    cells = _LazyCells(mesh)
    verts = mesh.vertices.copy()
    box = mesh.box if mesh.periodic else np.zeros((2, 2))
    touched_cells, touched_verts = set(), set()
    records = []
    # corner means of the cells as they are: a swap only reads those of cells no earlier swap
    # of the batch touched (their corners have not moved)
    centroids = (np.add.reduceat(mesh.corner_positions(), mesh.offsets[:-1], axis=0)
                 / np.diff(mesh.offsets)[:, None])
    for i, new_len in zip(edges, lengths):
        a, b, P, Q, R, S = _swap_frame(topo, i)
        group = {P, Q, R, S} - {-1}
        if group & touched_cells or {a, b} & touched_verts:
            continue
        rec = _swap(cells, verts, box, a, b, P, Q, R, S, float(new_len), centroids)
        if rec is None:
            continue
        touched_cells |= group
        touched_verts |= {a, b}
        records.append(rec)
    if not records:
        return mesh, []
    offsets, indices, images = cells.rebuild()
    new = PolygonMesh(verts, offsets, indices, images if mesh.periodic else None,
                      mesh.box, mesh.cell_data)
    return new, records


def twofold_candidates(mesh: PolygonMesh, threshold, limit=None) -> np.ndarray:
    """Two-fold vertices at an edge shorter than ``threshold``, which no T1 can take, that
    can be dissolved (:func:`dissolve_twofold`) together, in the order of their shortest edge
    (vertex ids).

    A two-fold vertex has two edges: inside the tissue a point on the boundary of two cells (a
    segmentation's chain point, ``--edge-points``), on an open patch's boundary a corner of
    one cell. It is no junction: the vertex model's tensions slide it along its cells'
    boundary, onto a neighbour (an edge that vanishes, where the perimeter is not
    differentiable). Dissolvable: its corners are in distinct cells, each keeping at least
    three corners; no neighbour of it is dissolved in the same batch; and each of its cells,
    without the corners of this batch, stays a counter-clockwise simple polygon — on an open
    patch no side crosses the one that replaces the corner and no vertex lies in the triangle
    that changes hands. The edges are taken shortest first and each vertex is decided on what
    came before it, so the candidates below a threshold are among those below any larger one.
    ``limit``: stop after that many (``pending`` asks whether there is one)."""
    L = mesh.edge_lengths()
    short = np.flatnonzero(L < threshold)
    if len(short) == 0:
        return short
    topo = mesh.topology
    e = topo.edges
    ends = e.verts[short]
    ndeg = topo.edge_degree
    hit = (ndeg[ends] == 2).any(axis=1)
    if not hit.any():
        return np.zeros(0, dtype=int)
    short = short[hit][np.argsort(L[short[hit]], kind="stable")]
    off, corner = topo.vertex_corners
    cell = topo.cell_of_corner
    taken = np.zeros(mesh.n_vertices, dtype=bool)  # dissolved, or next to a dissolved one
    drop = np.zeros(mesh.n_vertices, dtype=bool)
    Y = mesh.corner_positions()
    out = []
    for k in short:  # the few short edges at a two-fold vertex
        for v in e.verts[k].tolist():
            if ndeg[v] != 2 or taken[v]:
                continue
            pos = corner[off[v]:off[v + 1]]
            cs = cell[pos]
            if len(np.unique(cs)) != len(cs):  # (a cell on both sides: tiny periodic boxes)
                continue
            nb = _corner_neighbours(mesh, pos[0])
            drop[v] = True  # its cells without this batch's corners: three corners or more,
            if not _stays_valid(mesh, Y, cs, drop, v, nb):  # simple, counter-clockwise
                drop[v] = False
                continue
            out.append(v)
            taken[v] = True
            taken[list(nb)] = True
            break
        if limit is not None and len(out) >= limit:
            break
    return np.array(out, dtype=int)


def _corner_step(mesh, p, d) -> int:
    """The CSR position ``d`` corners after corner ``p`` in its cell (cyclic)."""
    c = int(mesh.topology.cell_of_corner[p])
    lo, hi = int(mesh.offsets[c]), int(mesh.offsets[c + 1])
    return lo + (int(p) - lo + d) % (hi - lo)


def _corner_neighbours(mesh, p) -> tuple[int, int]:
    """The vertices before and after CSR corner ``p`` in its cell."""
    return (int(mesh.indices[_corner_step(mesh, p, -1)]),
            int(mesh.indices[_corner_step(mesh, p, 1)]))


def _stays_valid(mesh, Y, cells, drop, v, nb) -> bool:
    """Do ``cells``, without their corners at the vertices ``drop``, stay counter-clockwise
    simple polygons, and (a corner of one cell on an open boundary) does the side replacing
    vertex ``v`` between its neighbours ``nb`` cross no side of the other cells at them?"""
    for c in cells.tolist():
        lo, hi = int(mesh.offsets[c]), int(mesh.offsets[c + 1])
        poly = Y[lo:hi][~drop[mesh.indices[lo:hi]]]
        if not _simple_ccw(poly):
            return False
    if not mesh.periodic:  # the triangle u-v-w changes hands: nothing else may be in it
        u, w = nb
        X = mesh.vertices
        a, b, c = X[u], X[w], X[v]
        e = mesh.topology.edges.verts
        far = ~np.isin(e, (u, v, w)).any(axis=1)
        if _crossing(a, b, X[e[far, 0]], X[e[far, 1]]).any():  # no side across u-w
            return False
        s = np.sign(_orient(a, c, b))
        o1, o2, o3 = _orient(a, c, X) * s, _orient(c, b, X) * s, _orient(b, a, X) * s
        inside = (o1 > 0) & (o2 > 0) & (o3 > 0)
        inside[[u, v, w]] = False
        if inside.any():  # no vertex inside it (a cell reaching into a reflex corner)
            return False
    return True


def _orient(p, q, r):
    """Twice the signed area of triangles (p, q, r), broadcast over the rows."""
    return (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (
        r[..., 0] - p[..., 0])


def _crossing(a, b, c, d) -> np.ndarray:
    """Do the segments a–b and c–d (rows of c, d (n, 2)) cross properly?"""
    return ((_orient(a, b, c) * _orient(a, b, d) < 0)
            & (_orient(c, d, a) * _orient(c, d, b) < 0))


def _simple_ccw(poly) -> bool:
    """Is the polygon ``poly`` (k, 2) counter-clockwise (positive area) with no two
    non-adjacent sides crossing?"""
    k = len(poly)
    if k < 3:
        return False
    x = poly - poly[0]
    xn = np.roll(x, -1, axis=0)
    if not 0.5 * float(np.sum(x[:, 0] * xn[:, 1] - x[:, 1] * xn[:, 0])) > 0:
        return False
    if k < 4:
        return True
    i, j = np.triu_indices(k, 2)
    keep = ~((i == 0) & (j == k - 1))
    i, j = i[keep], j[keep]
    return not _crossing(x[i], xn[i], x[j], xn[j]).any()


def dissolve_twofold(mesh: PolygonMesh, vertices) -> tuple[PolygonMesh, list]:
    """Remove two-fold vertices (:func:`twofold_candidates`): each of their cells loses that
    corner, their two edges become one (between the same cells), the other corners keep their
    positions and periodic images. Cells keep their ids; vertices after a removed one shift
    down (the new id of old vertex v is ``np.cumsum(kept)[v] − 1``).

    Returns
    -------
    mesh : PolygonMesh
    records : list of dict
        Per vertex: vertex (old id), cells (its one or two cells, −1 for the outside),
        position, length (its shorter edge).
    """
    vertices = np.asarray(vertices, dtype=np.int64)
    if not len(vertices):
        return mesh, []
    topo = mesh.topology
    V = mesh.n_vertices
    ndeg = topo.edge_degree
    if (ndeg[vertices] != 2).any():
        v = int(vertices[ndeg[vertices] != 2][0])
        raise MeshError(f"vertex {v} has {int(ndeg[v])} edges: only a two-fold vertex can be "
                        "dissolved")
    drop = np.zeros(V, dtype=bool)
    drop[vertices] = True
    keep_corner = ~drop[mesh.indices]
    cell = topo.cell_of_corner
    sides = np.bincount(cell[keep_corner], minlength=mesh.n_cells)
    if (sides < 3).any():
        c = int(np.flatnonzero(sides < 3)[0])
        raise MeshError(f"dissolving two-fold vertices would leave cell {c} with "
                        f"{int(sides[c])} corners")
    L = mesh.edge_lengths()
    e = topo.edges
    off, corner = topo.vertex_corners
    records = []
    for v in vertices.tolist():
        pos = corner[off[v]:off[v + 1]]
        cs = [int(c) for c in cell[pos]]
        at = np.unique(np.concatenate([e.side[pos],
                                       e.side[[_corner_step(mesh, p, -1) for p in pos]]]))
        records.append({"vertex": v, "cells": tuple(cs + [-1] * (2 - len(cs))),
                        "position": tuple(float(x) for x in mesh.vertices[v]),
                        "length": float(L[at].min())})
    offsets = np.concatenate([[0], np.cumsum(sides)])
    vmap = np.cumsum(~drop) - 1
    new = PolygonMesh(mesh.vertices[~drop], offsets, vmap[mesh.indices[keep_corner]],
                      mesh.images[keep_corner] if mesh.periodic else None, mesh.box,
                      dict(mesh.cell_data))
    return new, records


def t2_candidates(mesh: PolygonMesh, area_threshold, edge_threshold=0.0,
                  edge_area=None) -> np.ndarray:
    """Triangles to remove by T2, smallest first (cell ids): area below ``area_threshold``, or
    an edge shorter than ``edge_threshold`` with the area below ``edge_area``; each vertex
    trivalent and each of the three neighbours distinct with at least four sides."""
    topo = mesh.topology
    tri = np.flatnonzero(topo.sides == 3)
    if len(tri) == 0:
        return tri
    areas = mesh.cell_areas()[tri]
    small = areas < area_threshold
    if edge_threshold > 0:
        y = mesh.corner_positions()
        pos = mesh.offsets[tri][:, None] + np.arange(3)
        Y = y[pos]
        L = np.linalg.norm(np.roll(Y, -1, axis=1) - Y, axis=2).min(axis=1)
        small |= (L < edge_threshold) & (areas < (np.inf if edge_area is None else edge_area))
    cand = tri[small][np.argsort(areas[small])]
    if len(cand) == 0:
        return cand
    deg = topo.vertex_degree
    e = topo.edges
    ok = []
    for c in cand:
        lo = mesh.offsets[c]
        vs = mesh.indices[lo:lo + 3]
        if (deg[vs] != 3).any() or len(set(vs.tolist())) != 3:
            continue
        sides = e.side[lo:lo + 3]
        nb = e.cells[sides]
        other = np.where(nb[:, 0] == c, nb[:, 1], nb[:, 0])
        if (other < 0).any() or len(set(other.tolist())) != 3 or (topo.sides[other] < 4).any():
            continue
        ok.append(int(c))
    return np.asarray(ok, dtype=int)


def t2(mesh: PolygonMesh, cells_to_remove) -> tuple[PolygonMesh, list, np.ndarray]:
    """Remove triangles by T2 (those sharing a vertex or a neighbour with an earlier one in the
    list are skipped and left for the next call).

    Returns
    -------
    mesh : PolygonMesh
        Cells and vertices renumbered; cell data carried over (the removed cells dropped).
    records : list of dict
        Per removal: cell (old id), vertices (a, b, c), area, position of the merged vertex.
    cell_map : int array (C_old,)
        New id of every old cell, −1 for the removed ones.
    """
    if not len(cells_to_remove):
        return mesh, [], np.arange(mesh.n_cells)
    topo = mesh.topology
    e = topo.edges
    cells = _LazyCells(mesh)
    verts = mesh.vertices.copy()
    box = mesh.box if mesh.periodic else np.zeros((2, 2))
    y = mesh.corner_positions()
    touched, removed_cells, removed_verts, records = set(), [], [], []
    for T in cells_to_remove:
        T = int(T)
        lo = mesh.offsets[T]
        vs = [int(v) for v in mesh.indices[lo:lo + 3]]
        sides = e.side[lo:lo + 3]
        nb = e.cells[sides]
        other = [int(o) for o in np.where(nb[:, 0] == T, nb[:, 1], nb[:, 0])]
        group = set(other) | {T} | set(vs)
        if group & touched:
            continue
        cT = cells[T]
        img_T = {v: np.array(im) for v, im in cT}
        Y = y[lo:lo + 3]
        m = Y.mean(axis=0)  # the centroid of a triangle
        a = vs[0]
        verts[a] = m - img_T[a] @ box
        # neighbour across side k (corner k → k+1) runs v[k+1] → v[k]: both become a
        for k, N in enumerate(other):
            cN = cells[N]
            u, w = vs[k], vs[(k + 1) % 3]
            shift = np.array(cN[_find(cN, u)][1]) - img_T[u]
            iu, iw = _find(cN, u), _find(cN, w)
            new_img = tuple(int(x) for x in img_T[a] + shift)
            keep = [(v, im) for j, (v, im) in enumerate(cN) if j not in (iu, iw)]
            at = min(iu, iw) if abs(iu - iw) == 1 else max(iu, iw)  # position of the pair
            keep.insert(min(at, len(keep)), (a, new_img))
            cells.edited[N] = keep
        touched |= group
        removed_cells.append(T)
        removed_verts += vs[1:]
        records.append({"cell": T, "vertices": tuple(vs), "area": float(mesh.cell_areas()[T]),
                        "position": (float(m[0]), float(m[1]))})
    if not records:
        return mesh, [], np.arange(mesh.n_cells)
    offsets, indices, images = cells.rebuild(drop=removed_cells)
    keep_c = np.ones(mesh.n_cells, dtype=bool)
    keep_c[removed_cells] = False
    cell_map = np.where(keep_c, np.cumsum(keep_c) - 1, -1)
    keep_v = np.ones(mesh.n_vertices, dtype=bool)
    keep_v[removed_verts] = False
    vmap = np.cumsum(keep_v) - 1
    cd = {k: np.asarray(v)[keep_c] for k, v in mesh.cell_data.items()}
    new = PolygonMesh(verts[keep_v], offsets, vmap[indices], images if mesh.periodic else None,
                      mesh.box, cd)
    return new, records, cell_map


class _LazyCells:
    """Corner lists [(vertex, image), ...] of the cells a swap edits; CSR rebuilt with NumPy
    (no Python loop over the untouched cells)."""

    def __init__(self, mesh):
        self.mesh = mesh
        self.edited = {}

    def __getitem__(self, c):
        if c not in self.edited:
            m = self.mesh
            lo, hi = m.offsets[c], m.offsets[c + 1]
            self.edited[c] = list(zip(m.indices[lo:hi].tolist(),
                                      map(tuple, m.images[lo:hi].tolist())))
        return self.edited[c]

    def rebuild(self, drop=()):
        """CSR arrays of the edited mesh, without the cells in ``drop``."""
        m = self.mesh
        sides = np.diff(m.offsets).copy()
        for c, lst in self.edited.items():
            sides[c] = len(lst)
        alive = np.ones(m.n_cells, dtype=bool)
        alive[list(drop)] = False
        sides[~alive] = 0
        offsets = np.concatenate([[0], np.cumsum(sides)])
        keep = alive.copy()
        keep[list(self.edited)] = False
        cell = m.topology.cell_of_corner
        src = np.flatnonzero(keep[cell])
        dst = offsets[cell[src]] + (src - m.offsets[cell[src]])
        # every new corner's old position (0 for the edited cells', written below): one 1-D
        # scatter, then gathers of whole rows by np.take (fancy row indexing of the (nnz, 2)
        # images cost ~6 × as much)
        where = np.zeros(offsets[-1], dtype=np.int64)
        where[dst] = src
        indices = np.take(m.indices, where)
        images = np.take(m.images, where, axis=0)
        for c, lst in self.edited.items():
            if not alive[c]:
                continue
            lo = offsets[c]
            indices[lo:lo + len(lst)] = [v for v, _ in lst]
            images[lo:lo + len(lst)] = [im for _, im in lst]
        return offsets[np.concatenate([[True], alive])], indices, images


def _find(cell, v):
    for k, (u, _) in enumerate(cell):
        if u == v:
            return k
    raise MeshError(f"vertex {v} is not a corner of the cell being edited (inconsistent "
                    "topology around a T1/T2)")


def _image_shift(n, box):
    """n @ box for one image n (2,) as two products and one sum (not a BLAS call, which may
    fuse them): the swaps one at a time and the array batch round alike."""
    return n[0] * box[0] + n[1] * box[1]


def _swap(cells, verts, box, a, b, P, Q, R, S, new_length, centroids):
    cP, cR = cells[P], cells[R]
    cQ = cells[Q] if Q >= 0 else None  # None: the outside (a boundary swap)
    cS = cells[S] if S >= 0 else None
    ia, ib = _find(cP, a), _find(cP, b)
    if (ia + 1) % len(cP) != ib:  # P must run a → b
        return None
    na_P, nb_P = np.array(cP[ia][1]), np.array(cP[ib][1])
    Ya = verts[a] + _image_shift(na_P, box)
    Yb = verts[b] + _image_shift(nb_P, box)
    d = Yb - Ya
    L = float(np.hypot(*d))
    t = d / L if L > 0 else np.array([0.0, 1.0])
    perp = np.array([-t[1], t[0]])  # points into P (left of a → b)
    mid = 0.5 * (Ya + Yb)
    n = perp
    if cQ is not None:
        # frame offsets of the other cells relative to P, read off shared vertices
        sQ = np.array(cQ[_find(cQ, a)][1]) - na_P
        # the new edge separates R and S and joins P's side to Q's: it runs along the line
        # from Q's centre to P's (perpendicular to the old edge in a regular tiling)
        cPc = centroids[P]  # corner means in each cell's own frame
        cQc = centroids[Q] - _image_shift(sQ, box)
        n = cPc - cQc
        nn = float(np.hypot(*n))
        n = n / nn if nn > 0 and n[0] * perp[0] + n[1] * perp[1] > 0.1 * nn else perp
    Ya_new = mid + 0.5 * new_length * n  # a' on P's side
    Yb_new = mid - 0.5 * new_length * n  # b' on Q's side
    sR = np.array(cR[_find(cR, a)][1]) - na_P
    verts[a] = Ya_new - _image_shift(na_P, box)
    verts[b] = Yb_new - _image_shift(nb_P, box)

    def img(n):
        return tuple(int(x) for x in n)

    # P: (x a b y) → (x a' y)
    cP.pop(ib)
    cP[_find(cP, a)] = (a, img(na_P))
    # Q: (u b a w) → (u b' w)
    if cQ is not None:
        iqb, iqa = _find(cQ, b), _find(cQ, a)
        if (iqb + 1) % len(cQ) != iqa:
            raise MeshError(f"inconsistent orientation around the T1 edge ({a}, {b})")
        cQ.pop(iqa)
        cQ[_find(cQ, b)] = (b, img(nb_P + sQ))
    # R: (w a x) → (w b' a' x)
    ira = _find(cR, a)
    cR[ira] = (a, img(na_P + sR))
    cR.insert(ira, (b, img(nb_P + sR)))
    # S: (y b u) → (y a' b' u)
    if cS is not None:
        sS = np.array(cS[_find(cS, b)][1]) - nb_P
        isb = _find(cS, b)
        cS[isb] = (b, img(nb_P + sS))
        cS.insert(isb, (a, img(na_P + sS)))
    return {"edge": (a, b), "cells": (P, Q, R, S), "old_length": L,
            "new_length": float(new_length)}
