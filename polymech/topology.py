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

In corner lists: P (x a b y) → (x a' y); Q (u b a w) → (u b' w); R (w a x) → (w b' a' x);
S (y b u) → (y a' b' u). Periodic images are carried through P's frame: a vertex's image in
another cell is its image in P shifted by that cell's frame offset (read off a vertex the two
cells share), so the CSR layout, the orientation and the unwrapped geometry stay valid.
Cells keep their ids (per-cell parameters are untouched); edges are renumbered.
"""

from __future__ import annotations

import logging

import numpy as np

from .mesh import PolygonMesh

log = logging.getLogger(__name__)


def _cells_at(topo, v):
    off, cells = topo.vertex_cells
    return cells[off[v]:off[v + 1]]


def swap_cells(topo, edge):
    """The four cells (P, Q, R, S) around edge id ``edge`` of a swappable edge (see the module
    docstring): P, Q on its sides, R the third cell at its first vertex, S at its second."""
    e = topo.edges
    a, b = (int(x) for x in e.verts[edge])
    P, Q = (int(x) for x in e.cells[edge])
    R = int(next(iter(set(_cells_at(topo, a).tolist()) - {P, Q})))
    S = int(next(iter(set(_cells_at(topo, b).tolist()) - {P, Q})))
    return P, Q, R, S


def t1_candidates(mesh: PolygonMesh, threshold) -> np.ndarray:
    """Edges shorter than ``threshold`` whose swap is possible, shortest first (edge ids).

    Possible: both ends trivalent, four distinct cells around the edge, and the two cells that
    lose a side have at least four.
    """
    L = mesh.edge_lengths()
    short = np.flatnonzero(L < threshold)
    if len(short) == 0:
        return short
    topo = mesh.topology
    e = topo.edges
    off, _ = topo.vertex_cells
    deg = np.diff(off)
    sides = topo.sides
    ok = []
    for i in short[np.argsort(L[short])]:
        a, b = e.verts[i]
        P, Q = e.cells[i]
        if a == b or Q < 0 or deg[a] != 3 or deg[b] != 3:
            continue
        if sides[P] < 4 or sides[Q] < 4:
            continue
        ca, cb = set(_cells_at(topo, a).tolist()), set(_cells_at(topo, b).tolist())
        R = ca - {P, Q}
        S = cb - {P, Q}
        if len(R) != 1 or len(S) != 1 or R == S or len(ca) != 3 or len(cb) != 3:
            continue
        ok.append(i)
    return np.asarray(ok, dtype=int)


def t1(mesh: PolygonMesh, edges, new_length) -> tuple[PolygonMesh, list]:
    """Apply T1 swaps to the given edge ids (those sharing a cell or vertex with an earlier one
    in the list are skipped and left for the next call); ``new_length`` is a scalar or one
    length per edge. Returns the new mesh and a record per swap:
    dict(edge=(a, b), cells=(P, Q, R, S), old_length, new_length)."""
    if not len(edges):
        return mesh, []
    topo = mesh.topology
    e = topo.edges
    cells = _LazyCells(mesh)
    verts = mesh.vertices.copy()
    box = mesh.box if mesh.periodic else np.zeros((2, 2))
    touched_cells, touched_verts = set(), set()
    records = []
    lengths = np.broadcast_to(np.asarray(new_length, dtype=float), (len(edges),))
    for i, new_len in zip(edges, lengths):
        a, b = (int(x) for x in e.verts[i])
        P, Q, R, S = swap_cells(topo, i)
        group = {P, Q, R, S}
        if group & touched_cells or {a, b} & touched_verts:
            continue
        rec = _swap(cells, verts, box, a, b, P, Q, R, S, float(new_len))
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
            self.edited[c] = [(int(v), tuple(int(x) for x in im))
                              for v, im in zip(m.indices[lo:hi], m.images[lo:hi])]
        return self.edited[c]

    def rebuild(self):
        m = self.mesh
        sides = np.diff(m.offsets).copy()
        for c, lst in self.edited.items():
            sides[c] = len(lst)
        offsets = np.concatenate([[0], np.cumsum(sides)])
        indices = np.empty(offsets[-1], dtype=np.int64)
        images = np.empty((offsets[-1], 2), dtype=np.int64)
        keep = np.ones(m.n_cells, dtype=bool)
        keep[list(self.edited)] = False
        cell = m.topology.cell_of_corner
        src = np.flatnonzero(keep[cell])
        dst = offsets[cell[src]] + (src - m.offsets[cell[src]])
        indices[dst] = m.indices[src]
        images[dst] = m.images[src]
        for c, lst in self.edited.items():
            lo = offsets[c]
            indices[lo:lo + len(lst)] = [v for v, _ in lst]
            images[lo:lo + len(lst)] = [im for _, im in lst]
        return offsets, indices, images


def _find(cell, v):
    for k, (u, _) in enumerate(cell):
        if u == v:
            return k
    raise KeyError(v)


def _swap(cells, verts, box, a, b, P, Q, R, S, new_length):
    cP, cQ, cR, cS = cells[P], cells[Q], cells[R], cells[S]
    ia, ib = _find(cP, a), _find(cP, b)
    if (ia + 1) % len(cP) != ib:  # P must run a → b
        return None
    na_P, nb_P = np.array(cP[ia][1]), np.array(cP[ib][1])
    Ya = verts[a] + na_P @ box
    Yb = verts[b] + nb_P @ box
    d = Yb - Ya
    L = float(np.hypot(*d))
    t = d / L if L > 0 else np.array([0.0, 1.0])
    perp = np.array([-t[1], t[0]])  # points into P (left of a → b)
    mid = 0.5 * (Ya + Yb)
    Ya_new = mid + 0.5 * new_length * perp  # a' on P's side
    Yb_new = mid - 0.5 * new_length * perp  # b' on Q's side
    # frame offsets of the other cells relative to P, read off shared vertices
    sQ = np.array(cQ[_find(cQ, a)][1]) - na_P
    sR = np.array(cR[_find(cR, a)][1]) - na_P
    sS = np.array(cS[_find(cS, b)][1]) - nb_P
    verts[a] = Ya_new - na_P @ box
    verts[b] = Yb_new - nb_P @ box

    def img(n):
        return tuple(int(x) for x in n)

    # P: (x a b y) → (x a' y)
    cP.pop(ib)
    cP[_find(cP, a)] = (a, img(na_P))
    # Q: (u b a w) → (u b' w)
    iqb, iqa = _find(cQ, b), _find(cQ, a)
    if (iqb + 1) % len(cQ) != iqa:
        raise RuntimeError("inconsistent orientation around a T1 edge")
    cQ.pop(iqa)
    cQ[_find(cQ, b)] = (b, img(nb_P + sQ))
    # R: (w a x) → (w b' a' x)
    ira = _find(cR, a)
    cR[ira] = (a, img(na_P + sR))
    cR.insert(ira, (b, img(nb_P + sR)))
    # S: (y b u) → (y a' b' u)
    isb = _find(cS, b)
    cS[isb] = (b, img(nb_P + sS))
    cS.insert(isb, (a, img(na_P + sS)))
    return {"edge": (a, b), "cells": (P, Q, R, S), "old_length": L,
            "new_length": float(new_length)}
