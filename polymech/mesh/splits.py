r"""Splitting higher-order vertices: a vertex where four or more cells meet becomes two, joined
by a new short edge.

A tiling made by polymech's generators, its image reader (which splits four-fold pixel
junctions) and its T1s has three-fold vertices only; a mesh from elsewhere — another tool's
segmentation, a rosette, a square lattice — may have vertices of four or more edges. No T1 takes
an edge at such a vertex, and moving vertices never changes a vertex's degree, so a relaxation
that keeps them finds a minimum of the tissue *with those junctions frozen*. The vertex model's
own answer is the split: a vertex v with cells :math:`c_0, \dots, c_{d-1}` around it
(counter-clockwise) becomes :math:`v_1 = v + \tfrac{\ell}{2}\mathbf n` and
:math:`v_2 = v - \tfrac{\ell}{2}\mathbf n` joined by an edge of length ℓ shared by two
non-adjacent cells :math:`c_i, c_j`, which gain a side; the cells strictly between them
(counter-clockwise from i to j) and the edges between those go to :math:`v_1`, the others to
:math:`v_2`. A d-fold vertex has d(d − 3)/2 such splits (two for a four-fold one: which pair
of opposite cells becomes neighbours), into a (j − i + 1)-fold and a (d − j + i + 1)-fold
vertex; a five-fold one needs two splits. :math:`\mathbf n` is the unit sum of the directions
of :math:`v_1`'s edges less those of :math:`v_2`'s (it points between the cells that separate).

Which split, if any, the energy decides (:func:`polymech.relaxation.topology.resolve_vertices`):
in a foam (equal positive tensions) a four-fold vertex always splits; in the vertex model it
can be stable (Spencer, Jabeen & Lubensky, Eur. Phys. J. E 40, 2 (2017)).

Every corner of the vertex must be in a distinct cell. On an open patch's boundary a vertex
where three or more cells meet the outside splits too: the outside is one more member of its
ring (no corner), so a split either makes the new edge between two cells (one of the two new
vertices stays on the boundary) or between a cell and the outside (a new boundary edge).
"""

from __future__ import annotations

import numpy as np

from ..errors import MeshError
from .build import wrap01
from .polygon import PolygonMesh
from .validate import side_crossings


def higher_order_vertices(mesh: PolygonMesh) -> np.ndarray:
    """Vertices of four or more edges whose corners are in distinct cells (the ones
    :func:`split_vertices` takes): interior ones (as many corners as edges) and, on an open
    patch, boundary ones (three cells or more meeting the outside: one corner fewer), ascending
    ids."""
    topo = mesh.topology
    deg = topo.edge_degree
    corners = topo.vertex_degree
    bnd = np.zeros(mesh.n_vertices, dtype=bool)
    if not mesh.periodic:
        bnd[topo.boundary_vertices] = True
    cand = np.flatnonzero((deg >= 4) & ((corners == deg) | (bnd & (corners == deg - 1))))
    if not len(cand):
        return cand
    off, cells = topo.vertex_cells
    keep = [v for v in cand.tolist()
            if len(np.unique(cells[off[v]:off[v + 1]])) == off[v + 1] - off[v]]
    return np.array(keep, dtype=np.int64)


def vertex_ring(mesh: PolygonMesh, v) -> tuple[np.ndarray, np.ndarray]:
    """The corners of vertex ``v`` in counter-clockwise order around it.

    Returns
    -------
    pos : ndarray (c,)
        CSR positions of its corners; ring cell k is the cell of ``pos[k]``.
    dirs : ndarray (d, 2)
        Unit direction of edge k, the edge between ring members k and k + 1 (cyclic): from v
        to the corner before v in cell k. Inside the tissue d = c; at a boundary vertex of an
        open patch d = c + 1, the last member being the outside (between the boundary edge
        that ends cell c − 1 and the one that starts cell 0: ``dirs[c]``).
    """
    topo = mesh.topology
    off, corner = topo.vertex_corners
    pos = corner[off[v]:off[v + 1]]
    Y = mesh.corner_positions()
    nxt = topo.next_corner
    prv = np.empty_like(pos)
    for q, p in enumerate(pos.tolist()):  # the corner before p in its cell
        c = int(topo.cell_of_corner[p])
        lo, hi = int(mesh.offsets[c]), int(mesh.offsets[c + 1])
        prv[q] = lo + (p - lo - 1) % (hi - lo)
    start = Y[nxt[pos]] - Y[pos]  # a cell's sector at v runs from its next corner ...
    end = Y[prv] - Y[pos]  # ... counter-clockwise to its previous one
    order = np.argsort(np.arctan2(start[:, 1], start[:, 0]), kind="stable")
    pos, start, end, prv = pos[order], start[order], end[order], prv[order]
    if len(pos) < topo.edge_degree[v]:  # a boundary vertex: the outside after the gap
        # the gap: a cell whose previous corner is not the next cell's next corner
        gap = np.flatnonzero(np.linalg.norm(Y[prv] - Y[nxt[np.roll(pos, -1)]], axis=1)
                             > 1e-9 * (np.abs(Y[pos]).max() + 1.0))
        r = int(gap[0]) + 1 if len(gap) else 0
        pos, start, end = np.roll(pos, -r), np.roll(start, -r, axis=0), np.roll(end, -r, axis=0)
        end = np.concatenate([end, start[:1]])
    norm = np.linalg.norm(end, axis=1)
    return pos, end / np.where(norm > 0, norm, 1.0)[:, None]  # (a zero edge: a zero row)


def split_options(d) -> list[tuple[int, int]]:
    """The splits (i, j), 0 ≤ i < j < d, j − i ∉ {1, d − 1}, of a d-fold vertex: ring cells i
    and j become neighbours."""
    return [(i, j) for i in range(d) for j in range(i + 2, d) if j - i != d - 1]


def split_vertices(mesh: PolygonMesh, splits, length, directions=None, check=True,
                   rings=None, records=True) -> tuple[PolygonMesh, list]:
    """Split vertices (see the module docstring).

    Parameters
    ----------
    mesh : PolygonMesh
    splits : sequence of (v, i, j)
        Distinct vertex ids (from :func:`higher_order_vertices`; two may share a cell, each
        replaces its own corner of it) and the ring cells (:func:`vertex_ring` order) that
        share the new edge.
    length : float or sequence of float
        New edge length(s).
    directions : array (n, 2), optional
        Unit vector from v2 to v1 of each split (default: the sum of v1's edge directions
        less v2's, normalized).
    check : bool
        Test the changed cells (``valid`` in the records; else every split is taken valid).
    rings : dict, optional
        :func:`vertex_ring` of the vertices, where already computed.
    records : bool
        Return the records (else an empty list: the energy probes of a decision).

    Returns
    -------
    mesh : PolygonMesh
        Cells keep their ids and vertices theirs; the second vertex of the k-th split is
        vertex ``V + k``. Ring cells i and j have one corner more.
    records : list of dict
        Per split: vertex, new_vertex, cells (the ring, counter-clockwise), pair (cells i, j),
        length, valid (every changed cell a counter-clockwise simple polygon).
    """
    splits = np.asarray(list(splits), dtype=np.int64).reshape(-1, 3)
    ns = len(splits)
    lengths = np.broadcast_to(np.asarray(length, dtype=float), (ns,))
    V = mesh.n_vertices
    topo = mesh.topology
    cell = topo.cell_of_corner
    box = mesh.box
    # the rings, flattened: corner position, split, place in the ring, edge direction
    got = [rings[v] if rings is not None and v in rings else vertex_ring(mesh, v)
           for v in splits[:, 0].tolist()]
    d = np.array([len(g[1]) for g in got], dtype=np.int64)  # ring members (+ the outside)
    kc = np.array([len(g[0]) for g in got], dtype=np.int64)  # corners
    vs, i, j = splits[:, 0], splits[:, 1], splits[:, 2]
    bad_split = ~((0 <= i) & (i < j) & (j < d) & (j - i >= 2) & (j - i <= d - 2))
    if bad_split.any():
        k = int(np.flatnonzero(bad_split)[0])
        raise MeshError(f"vertex {int(vs[k])}: ({int(i[k])}, {int(j[k])}) is no split of a "
                        f"vertex of {int(d[k])} cells (two ring cells that are not neighbours)")
    pos = np.concatenate([g[0] for g in got]) if ns else np.zeros(0, dtype=np.int64)
    dirs = np.concatenate([g[1] for g in got]) if ns else np.zeros((0, 2))
    own_e = np.repeat(np.arange(ns), d)
    q_e = np.arange(len(dirs)) - np.repeat(np.cumsum(d) - d, d)
    side1 = (q_e >= i[own_e]) & (q_e < j[own_e])  # edges of v1: i, ..., j − 1
    if directions is not None:
        n = np.asarray(directions, dtype=float).reshape(ns, 2)
    else:
        n = np.zeros((ns, 2))
        np.add.at(n, own_e, np.where(side1[:, None], dirs, -dirs))
        nn = np.linalg.norm(n, axis=1)
        first = np.cumsum(d) - d
        perp = np.column_stack([-dirs[first + i, 1], dirs[first + i, 0]])
        n = np.where((nn > 0)[:, None], n / np.where(nn > 0, nn, 1.0)[:, None], perp)
    flat = np.zeros(ns, dtype=bool)  # an edge of zero length at v
    np.logical_or.at(flat, own_e, ~(np.abs(dirs).sum(axis=1) > 0))
    own = np.repeat(np.arange(ns), kc)  # per corner (the outside has none)
    q = np.arange(len(pos)) - np.repeat(np.cumsum(kc) - kc, kc)
    half = 0.5 * lengths[:, None] * n
    x1, x2 = mesh.vertices[vs] + half, mesh.vertices[vs] - half
    if box is None:
        p1, p2 = x1, x2
        s1 = s2 = np.zeros((ns, 2), dtype=np.int64)
    else:  # x = wrapped + shift @ box
        inv = np.linalg.inv(box)
        f1, f2 = x1 @ inv, x2 @ inv
        w1, w2 = wrap01(f1.copy()), wrap01(f2.copy())
        s1, s2 = np.rint(f1 - w1).astype(np.int64), np.rint(f2 - w2).astype(np.int64)
        p1, p2 = w1 @ box, w2 @ box
    verts = mesh.vertices.copy()
    verts[vs] = p1
    new_verts = p2
    # each ring corner becomes v1 (strictly between i and j), v2 (the others), or both:
    # v1 then v2 at cell i, v2 then v1 at cell j
    at_i, at_j = q == i[own], q == j[own]
    in1 = (q > i[own]) & (q < j[own])
    count = np.ones(len(mesh.indices), dtype=np.int64)
    count[pos] = np.where(at_i | at_j, 2, 1)
    sides = np.diff(mesh.offsets) + np.bincount(cell[pos], weights=count[pos] - 1,
                                                minlength=mesh.n_cells).astype(np.int64)
    offsets = np.concatenate([[0], np.cumsum(sides)])
    src = np.repeat(np.arange(len(mesh.indices)), count)  # old position of every new corner
    indices = mesh.indices[src].copy()
    images = mesh.images[src].copy()
    start = np.concatenate([[0], np.cumsum(count)[:-1]])[pos]
    img = mesh.images[pos]
    va, ia = vs[own], img + s1[own]  # v1 keeps the vertex id
    vb, ib = V + own, img + s2[own]  # v2 is vertex V + k
    one_v = np.where(in1, va, vb)
    one_i = np.where(in1[:, None], ia, ib)
    lead = np.where(at_i, va, np.where(at_j, vb, one_v))
    lead_i = np.where(at_i[:, None], ia, np.where(at_j[:, None], ib, one_i))
    indices[start], images[start] = lead, lead_i
    two = at_i | at_j
    indices[start[two] + 1] = np.where(at_i[two], vb[two], va[two])
    images[start[two] + 1] = np.where(at_i[two][:, None], ib[two], ia[two])
    want = records
    records = []
    first = np.cumsum(kc) - kc
    for k in range(ns if want else 0):
        ring = pos[first[k]:first[k] + kc[k]]
        records.append({"vertex": int(vs[k]), "new_vertex": int(V + k),
                        "cells": tuple(int(c) for c in cell[ring]),
                        "pair": tuple(int(cell[ring[x]]) if x < kc[k] else -1
                                      for x in (i[k], j[k])),
                        "length": float(lengths[k]), "flat": bool(flat[k])})
    new = PolygonMesh(np.concatenate([verts, new_verts]), offsets, indices,
                      images if box is not None else None, box, dict(mesh.cell_data))
    bad = np.zeros(new.n_cells, dtype=bool)
    if check:
        bad = ~(new.cell_areas() > 0)  # every cell at once: inverted, or sides crossing
        for b, cross, _, _ in side_crossings(new, new.corner_positions()):
            bad[b.cells[cross.any(axis=1)]] = True
    for rec in records:
        rec["valid"] = not rec.pop("flat") and not bad[list(rec["cells"])].any()
    return new, records
