"""Connectivity derived from the CSR cells: side-count buckets, unique edges, vertex → cells.

A :class:`Topology` is computed lazily from ``(offsets, indices, images)``, cached, and shared
by every mesh with the same connectivity (a relaxed state shares its start's topology).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class Bucket:
    """All cells with ``k`` sides: dense blocks for vectorized kernels.

    Attributes
    ----------
    k : int
        Number of sides.
    cells : ndarray (C_k,)
        Cell ids.
    pos : ndarray (C_k, k)
        CSR positions (into ``indices`` / ``images``) of the corners, in order.
    verts : ndarray (C_k, k)
        Vertex ids of the corners.
    """

    k: int
    cells: np.ndarray
    pos: np.ndarray
    verts: np.ndarray


@dataclass(frozen=True)
class Edges:
    """Unique edges of the tiling.

    Attributes
    ----------
    pos : ndarray (E, 2)
        CSR positions of the two ends as seen from the first cell that owns the edge, so the
        edge vector is ``corner[pos[:, 1]] - corner[pos[:, 0]]``.
    verts : ndarray (E, 2)
        Vertex ids of the two ends.
    cells : ndarray (E, 2)
        The cell on each side (−1 where there is none: an open boundary). ``cells[:, 0]`` runs
        the edge counter-clockwise.
    count : ndarray (E,)
        How many cell sides map onto the edge (2 in a valid interior edge).
    side : ndarray (nnz,)
        Edge id of the cell side that starts at each CSR position.
    """

    pos: np.ndarray
    verts: np.ndarray
    cells: np.ndarray
    count: np.ndarray
    side: np.ndarray

    @property
    def n(self) -> int:
        """E, the number of unique edges."""
        return len(self.verts)


def _canonical(a, b, dx, dy, directed):
    """(lo, hi, dx, dy, flip) of sides a → b with image step (dx, dy): the smaller vertex
    first (equal vertices: positive image step) unless ``directed``."""
    if directed:
        flip = np.zeros(len(a), dtype=bool)
    else:
        flip = (a > b) | ((a == b) & ((dx < 0) | ((dx == 0) & (dy < 0))))
    sign = 1 - 2 * flip.astype(np.int64)
    return np.where(flip, b, a), np.where(flip, a, b), sign * dx, sign * dy, flip


def side_key(a, b, dx, dy, n_vertices, directed=False):
    """Packed int64 keys of sides a → b with image step (dx, dy) (int arrays (n,)):
    ``((lo V + hi) 16 + dx + 8) 16 + dy + 8`` in the canonical orientation (smaller vertex
    first; equal vertices: positive image step) unless ``directed``; and the flip flags.
    The key is None where an image step reaches 8 or V ≥ 2²⁴ (no packed key)."""
    lo, hi, dx, dy, flip = _canonical(a, b, dx, dy, directed)
    if len(a) and (max(np.abs(dx).max(), np.abs(dy).max()) >= 8 or n_vertices >= 2**24):
        return None, flip
    V = max(int(n_vertices), 1)
    return ((lo * V + hi) * 16 + (dx + 8)) * 16 + (dy + 8), flip


class Topology:
    """Connectivity of a polygon mesh; every property is computed once and cached.

    Parameters
    ----------
    offsets : int array (C+1,)
    indices : int array (nnz,)
    images : int array (nnz, 2)
    n_vertices : int
    """

    def __init__(self, offsets, indices, images, n_vertices):
        self.offsets = offsets
        self.indices = indices
        self.images = images
        self.n_vertices = int(n_vertices)

    @property
    def n_cells(self) -> int:
        """C."""
        return len(self.offsets) - 1

    @cached_property
    def sides(self) -> np.ndarray:
        """Number of corners of each cell, (C,)."""
        return np.diff(self.offsets)

    @cached_property
    def cell_of_corner(self) -> np.ndarray:
        """Cell id of every CSR position, (nnz,)."""
        return np.repeat(np.arange(self.n_cells), self.sides)

    @cached_property
    def next_corner(self) -> np.ndarray:
        """CSR position of the next corner (counter-clockwise) in the same cell, (nnz,)."""
        nxt = np.arange(1, len(self.indices) + 1)
        nxt[self.offsets[1:] - 1] = self.offsets[:-1]
        return nxt

    @cached_property
    def images_float(self) -> np.ndarray:
        """The corner images as floats, (nnz, 2) (for ``images @ box``)."""
        return self.images.astype(np.float64)

    def image_shift(self, box) -> np.ndarray:
        """``images @ box``, (nnz, 2) (read-only): the offset of every corner from its vertex;
        kept for the last box asked (a relaxation moves the vertices far more often than the
        box)."""
        key = box.tobytes()
        hit = self.__dict__.get("_image_shift")
        if hit is None or hit[0] != key:
            shift = self.images_float @ box
            shift.flags.writeable = False
            hit = (key, shift)
            self.__dict__["_image_shift"] = hit
        return hit[1]

    @cached_property
    def trivalent_edges(self) -> np.ndarray | None:
        """(V, 3) ids of the three edges at each vertex, or None where some vertex has another
        number of edges (an open boundary, a fourfold vertex): per-vertex reductions over
        edges as three columns (``np.minimum.reduceat`` over a CSR costs 4 × as much)."""
        v = self.edges.verts.ravel()
        if len(v) != 3 * self.n_vertices or (
                np.bincount(v, minlength=self.n_vertices) != 3).any():
            return None
        return (np.argsort(v, kind="stable") // 2).reshape(-1, 3)

    @cached_property
    def prev_corner(self) -> np.ndarray:
        """CSR position of the previous corner in the same cell, (nnz,)."""
        prev = np.empty(len(self.indices), dtype=np.int64)
        prev[self.next_corner] = np.arange(len(self.indices))
        return prev

    @cached_property
    def buckets(self) -> tuple[Bucket, ...]:
        """Cells grouped by side count (ascending k)."""
        out = []
        sides = self.sides
        order = np.argsort(sides, kind="stable")
        ks, starts = np.unique(sides[order], return_index=True)
        ends = np.append(starts[1:], len(order))
        for k, lo, hi in zip(ks, starts, ends):
            cells = order[lo:hi]
            pos = self.offsets[cells][:, None] + np.arange(k)[None, :]
            out.append(Bucket(int(k), cells, pos, self.indices[pos]))
        return tuple(out)

    def side_keys(self, directed=False):
        """An int64 key per cell side (corner → next corner) that is equal for the two sides of
        one edge (``directed=False``) or for two sides run in the same direction
        (``directed=True``); with the flip flag of each side. Falls back to row keys for
        unusually large image steps."""
        a = self.indices
        nx = self.next_corner
        b = np.take(a, nx)
        # image of b relative to a, seen from this cell; per component (1-D gathers by
        # np.take: fancy row indexing of the (nnz, 2) images cost 3 × as much)
        ix = np.ascontiguousarray(self.images[:, 0])
        iy = np.ascontiguousarray(self.images[:, 1])
        dx = np.take(ix, nx) - ix
        dy = np.take(iy, nx) - iy
        key, flip = side_key(a, b, dx, dy, self.n_vertices, directed)
        packed = key is not None
        if not packed:  # pragma: no cover - exotic meshes with long image steps
            lo, hi, cx, cy, _ = _canonical(a, b, dx, dy, directed)
            _, key = np.unique(np.stack([lo, hi, cx, cy], 1), axis=0, return_inverse=True)
            key = key.reshape(-1)
        if not directed:
            self.__dict__["_packed_keys"] = packed
        return key, flip

    @cached_property
    def edges(self) -> Edges:
        """Unique edges; each cell side (corner → next corner) maps to one of them, in the
        order of their keys (:func:`side_key`)."""
        key, _ = self.side_keys()
        order = np.argsort(key, kind="stable")
        ks = key[order]
        start = np.flatnonzero(np.concatenate([[True], ks[1:] != ks[:-1]]))
        count = np.diff(np.append(start, len(ks)))
        first = order[start]  # the first owner (lowest CSR position) of each edge
        inverse = np.empty(len(key), dtype=np.int64)
        inverse[order] = np.repeat(np.arange(len(start)), count)
        n_e = len(first)
        cells = -np.ones((n_e, 2), dtype=np.int64)
        cell = self.cell_of_corner
        cells[:, 0] = cell[first]
        other = np.ones(len(key), dtype=bool)
        other[first] = False
        cells[inverse[other], 1] = cell[other]
        nx = self.next_corner
        pos = np.stack([first, nx[first]], axis=1)
        a = self.indices
        if self.__dict__.get("_packed_keys"):
            self.__dict__["edge_keys"] = ks[start]  # sorted, for an update after T1s
        return Edges(pos=pos, verts=np.stack([a[first], a[nx[first]]], axis=1), cells=cells,
                     count=count, side=inverse)

    @cached_property
    def vertex_corners(self) -> tuple[np.ndarray, np.ndarray]:
        """CSR (offsets (V+1,), positions) of the corners of each vertex: the CSR positions
        (into ``indices``) where each vertex appears, ascending."""
        order = np.argsort(self.indices, kind="stable")
        counts = np.bincount(self.indices, minlength=self.n_vertices)
        off = np.concatenate([[0], np.cumsum(counts)])
        return off, order

    @cached_property
    def vertex_cells(self) -> tuple[np.ndarray, np.ndarray]:
        """CSR (offsets (V+1,), cells) of the cells around each vertex."""
        off, order = self.vertex_corners
        return off, self.cell_of_corner[order]

    @cached_property
    def edge_degree(self) -> np.ndarray:
        """Number of edges at each vertex, (V,): its corners, plus one on an open boundary (a
        two-fold vertex has two)."""
        return np.bincount(self.edges.verts.ravel(), minlength=self.n_vertices)

    @cached_property
    def vertex_degree(self) -> np.ndarray:
        """Number of cell corners at each vertex (its valence in a tiling), (V,)."""
        return np.bincount(self.indices, minlength=self.n_vertices)

    @cached_property
    def boundary_vertices(self) -> np.ndarray:
        """Vertices on an edge with one cell only (open boundary), sorted ids."""
        e = self.edges
        bnd = e.cells[:, 1] < 0
        return np.unique(e.verts[bnd].ravel())
