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

Only interior vertices are split here: every corner in a distinct cell, as many edges as
corners. Vertices on an open patch's boundary are left as they are.
"""

from __future__ import annotations

import numpy as np

from ..errors import MeshError
from .build import wrap01
from .polygon import PolygonMesh
from .validate import side_crossings


def higher_order_vertices(mesh: PolygonMesh) -> np.ndarray:
    """Interior vertices of four or more edges whose corners are in distinct cells (the ones
    :func:`split_vertices` takes), ascending ids."""
    topo = mesh.topology
    deg = topo.edge_degree
    corners = topo.vertex_degree
    cand = np.flatnonzero((deg >= 4) & (corners == deg))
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
    pos : ndarray (d,)
        CSR positions of its corners; ring cell k is the cell of ``pos[k]``.
    dirs : ndarray (d, 2)
        Unit direction of edge k, the edge between ring cells k and k + 1 (cyclic): from v to
        the corner before v in cell k.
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
    pos, end = pos[order], end[order]
    norm = np.linalg.norm(end, axis=1)
    return pos, end / np.where(norm > 0, norm, 1.0)[:, None]  # (a zero edge: a zero row)


def split_options(d) -> list[tuple[int, int]]:
    """The splits (i, j), 0 ≤ i < j < d, j − i ∉ {1, d − 1}, of a d-fold vertex: ring cells i
    and j become neighbours."""
    return [(i, j) for i in range(d) for j in range(i + 2, d) if j - i != d - 1]


def split_vertices(mesh: PolygonMesh, splits, length, directions=None, check=True,
                   rings=None) -> tuple[PolygonMesh, list]:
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

    Returns
    -------
    mesh : PolygonMesh
        Cells keep their ids and vertices theirs; the second vertex of the k-th split is
        vertex ``V + k``. Ring cells i and j have one corner more.
    records : list of dict
        Per split: vertex, new_vertex, cells (the ring, counter-clockwise), pair (cells i, j),
        length, valid (every changed cell a counter-clockwise simple polygon).
    """
    splits = list(splits)
    lengths = np.broadcast_to(np.asarray(length, dtype=float), (len(splits),))
    V = mesh.n_vertices
    topo = mesh.topology
    cell = topo.cell_of_corner
    verts = mesh.vertices.copy()
    new_verts = np.zeros((len(splits), 2))
    # per corner position: replacement [(vertex, image), ...] (two entries at cells i and j)
    repl = {}
    records = []
    box = mesh.box
    inv = np.linalg.inv(box) if box is not None else None

    def place(x):
        """(wrapped position, integer shift) with x = position + shift @ box."""
        if box is None:
            return x, np.zeros(2, dtype=np.int64)
        f = x @ inv
        w = wrap01(f.copy())
        s = np.rint(f - w).astype(np.int64)
        return w @ box, s

    for k, (v, i, j) in enumerate(splits):
        pos, dirs = rings[v] if rings is not None and v in rings else vertex_ring(mesh, v)
        d = len(pos)
        if not (0 <= i < j < d and 2 <= j - i <= d - 2):
            raise MeshError(f"vertex {v}: ({i}, {j}) is no split of a vertex of {d} cells "
                            "(two ring cells that are not neighbours)")
        flat = not (np.abs(dirs).sum(axis=1) > 0).all()  # an edge of zero length at v
        side1 = np.zeros(d, dtype=bool)  # edges of v1: i, ..., j − 1
        side1[i:j] = True
        if directions is not None:
            n = np.asarray(directions[k], dtype=float)
        else:
            n = dirs[side1].sum(axis=0) - dirs[~side1].sum(axis=0)
            nn = float(np.linalg.norm(n))
            n = n / nn if nn > 0 else np.array([-dirs[i, 1], dirs[i, 0]])
        half = 0.5 * lengths[k] * n
        p1, s1 = place(mesh.vertices[v] + half)
        p2, s2 = place(mesh.vertices[v] - half)
        verts[v] = p1
        new_verts[k] = p2
        v2 = V + k
        for q, p in enumerate(pos.tolist()):
            img = mesh.images[p]
            a, b = (v, img + s1), (v2, img + s2)
            if q == i:
                repl[p] = [a, b]  # cell i: ... → v1 → v2 → ... (edge i at v1, edge i−1 at v2)
            elif q == j:
                repl[p] = [b, a]  # cell j: ... → v2 → v1 → ...
            elif i < q < j:
                repl[p] = [a]
            else:
                repl[p] = [b]
        records.append({"vertex": int(v), "new_vertex": int(v2),
                        "cells": tuple(int(c) for c in cell[pos]),
                        "pair": (int(cell[pos[i]]), int(cell[pos[j]])),
                        "length": float(lengths[k]), "flat": flat})
    # rebuild the CSR arrays (a Python loop over the changed corners only)
    sides = np.diff(mesh.offsets).copy()
    for p, r in repl.items():
        sides[cell[p]] += len(r) - 1
    offsets = np.concatenate([[0], np.cumsum(sides)])
    count = np.ones(len(mesh.indices), dtype=np.int64)
    for p, r in repl.items():
        count[p] = len(r)
    at = np.repeat(np.arange(len(mesh.indices)), count)  # old position of every new corner
    indices = mesh.indices[at].copy()
    images = mesh.images[at].copy()
    first = np.concatenate([[0], np.cumsum(count)[:-1]])
    for p, r in repl.items():
        for t, (vv, img) in enumerate(r):
            indices[first[p] + t] = vv
            images[first[p] + t] = img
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
