"""PolygonMesh: vertices, CSR polygon cells, per-corner periodic images and a box.

A mesh (CONVENTIONS.md §2) is

* ``vertices`` (V, 2) float64,
* cells as a CSR pair ``offsets`` (C+1,) and ``indices`` (nnz,), counter-clockwise,
* ``images`` (nnz, 2) integers: corner k of its cell sits at
  ``vertices[indices[k]] + images[k] @ box``,
* ``box`` (2, 2), rows the lattice vectors, or ``None`` for an open patch.

The mesh is immutable; construction is cheap and does not check anything (call
:meth:`PolygonMesh.validate`). Derived topology (side-count buckets, unique edges, vertex→cells)
lives in a :class:`Topology` that is computed once and shared by every mesh made from this one
with :meth:`PolygonMesh.with_geometry` (the relaxed state has the same topology).
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from functools import cached_property
from typing import Mapping

import numpy as np

from .errors import MeshError

log = logging.getLogger(__name__)

PARAMETER_NAMES = ("K", "A0", "Gamma", "P0")


def _readonly(a):
    a = np.ascontiguousarray(a)
    if a.flags.writeable:
        a = a.copy() if a.base is not None else a
        a.flags.writeable = False
    return a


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
        return len(self.verts)


class Topology:
    """Connectivity derived from (offsets, indices, images): computed lazily, cached, shared."""

    def __init__(self, offsets, indices, images, n_vertices):
        self.offsets = offsets
        self.indices = indices
        self.images = images
        self.n_vertices = int(n_vertices)

    @property
    def n_cells(self) -> int:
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
        nnz = len(self.indices)
        nxt = np.arange(1, nnz + 1)
        last = self.offsets[1:] - 1
        nxt[last] = self.offsets[:-1]
        return nxt

    @cached_property
    def buckets(self) -> tuple[Bucket, ...]:
        """Cells grouped by side count (ascending k)."""
        out = []
        sides = self.sides
        for k in np.unique(sides):
            cells = np.flatnonzero(sides == k)
            pos = self.offsets[cells][:, None] + np.arange(k)[None, :]
            out.append(Bucket(int(k), cells, pos, self.indices[pos]))
        return tuple(out)

    @cached_property
    def edges(self) -> Edges:
        """Unique edges; each cell side (corner → next corner) maps to one of them."""
        a = self.indices
        nx = self.next_corner
        b = a[nx]
        d = self.images[nx] - self.images  # image of b relative to a, seen from this cell
        # canonical orientation: smaller vertex first; equal vertices: lexicographically
        # positive image difference
        flip = (a > b) | ((a == b) & ((d[:, 0] < 0) | ((d[:, 0] == 0) & (d[:, 1] < 0))))
        lo = np.where(flip, b, a)
        hi = np.where(flip, a, b)
        dd = np.where(flip[:, None], -d, d)
        key = np.stack([lo, hi, dd[:, 0], dd[:, 1]], axis=1)
        _, first, inverse, count = np.unique(
            key, axis=0, return_index=True, return_inverse=True, return_counts=True
        )
        inverse = inverse.reshape(-1)
        n_e = len(first)
        cells = -np.ones((n_e, 2), dtype=np.int64)
        cell = self.cell_of_corner
        # side 0: the orientation of the first owner; side 1: any other owner
        cells[:, 0] = cell[first]
        other = np.ones(len(a), dtype=bool)
        other[first] = False
        cells[inverse[other], 1] = cell[other]
        pos = np.stack([first, nx[first]], axis=1)
        return Edges(pos=pos, verts=np.stack([a[first], b[first]], axis=1), cells=cells,
                     count=count, side=inverse)

    @cached_property
    def vertex_cells(self) -> tuple[np.ndarray, np.ndarray]:
        """CSR (offsets (V+1,), cells) of the cells around each vertex."""
        order = np.argsort(self.indices, kind="stable")
        counts = np.bincount(self.indices, minlength=self.n_vertices)
        off = np.concatenate([[0], np.cumsum(counts)])
        return off, self.cell_of_corner[order]

    @cached_property
    def boundary_vertices(self) -> np.ndarray:
        """Vertices on an edge with one cell only (open boundary), sorted ids."""
        e = self.edges
        bnd = e.cells[:, 1] < 0
        return np.unique(e.verts[bnd].ravel())


@dataclass(frozen=True, eq=False)
class PolygonMesh:
    """A polygon tiling, periodic (with ``box``) or open (``box=None``).

    Parameters
    ----------
    vertices : array (V, 2)
    offsets : int array (C+1,)
    indices : int array (nnz,)
    images : int array (nnz, 2), optional
        Lattice image of every corner; zeros when omitted.
    box : array (2, 2), optional
        Rows are the lattice vectors; ``None`` for an open patch.
    cell_data : mapping name → array (C,)
        Per-cell data carried along, e.g. the parameters ``K``, ``A0``, ``Gamma``, ``P0``.
    """

    vertices: np.ndarray
    offsets: np.ndarray
    indices: np.ndarray
    images: np.ndarray | None = None
    box: np.ndarray | None = None
    cell_data: Mapping[str, np.ndarray] = field(default_factory=dict)
    _topology: Topology | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "vertices", _readonly(np.asarray(self.vertices, dtype=np.float64)))
        set_(self, "offsets", _readonly(np.asarray(self.offsets, dtype=np.int64)))
        set_(self, "indices", _readonly(np.asarray(self.indices, dtype=np.int64)))
        if self.images is None:
            set_(self, "images", _readonly(np.zeros((len(self.indices), 2), dtype=np.int64)))
        else:
            set_(self, "images", _readonly(np.asarray(self.images, dtype=np.int64)))
        if self.box is not None:
            set_(self, "box", _readonly(np.asarray(self.box, dtype=np.float64)))
        set_(self, "cell_data", {k: _readonly(np.asarray(v)) for k, v in dict(self.cell_data).items()})
        if self._topology is None:
            set_(self, "_topology", Topology(self.offsets, self.indices, self.images,
                                             len(self.vertices)))

    # ------------------------------------------------------------------ basic properties
    @property
    def topology(self) -> Topology:
        return self._topology

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)

    @property
    def n_cells(self) -> int:
        return len(self.offsets) - 1

    @property
    def periodic(self) -> bool:
        return self.box is not None

    def cell(self, c) -> np.ndarray:
        """Vertex ids of cell ``c``."""
        return self.indices[self.offsets[c]:self.offsets[c + 1]]

    def with_geometry(self, vertices, box=None, cell_data=None) -> "PolygonMesh":
        """Same topology, new vertex positions (and box); shares the cached topology."""
        if self.periodic and box is None:
            box = self.box
        return dataclasses.replace(
            self, vertices=vertices, box=box,
            cell_data=self.cell_data if cell_data is None else cell_data,
        )

    def with_cell_data(self, **data) -> "PolygonMesh":
        cd = dict(self.cell_data)
        cd.update(data)
        return dataclasses.replace(self, cell_data=cd)

    # ------------------------------------------------------------------ geometry
    def corner_positions(self) -> np.ndarray:
        """Unwrapped corner positions, (nnz, 2)."""
        y = self.vertices[self.indices]
        if self.periodic:
            y = y + self.images @ self.box
        return y

    def _per_cell(self, kernel) -> np.ndarray:
        """Apply a polygon kernel (n, k, 2) → (n,) bucket by bucket; returns (C,)."""
        out = np.empty(self.n_cells)
        y = self.corner_positions()
        for b in self.topology.buckets:
            out[b.cells] = kernel(y[b.pos])
        return out

    def cell_areas(self) -> np.ndarray:
        """Signed cell areas (positive for counter-clockwise), (C,)."""
        from .geometry import polygon_area
        return self._per_cell(polygon_area)

    def cell_perimeters(self) -> np.ndarray:
        """Cell perimeters, (C,)."""
        from .geometry import polygon_perimeter
        return self._per_cell(polygon_perimeter)

    def edge_lengths(self) -> np.ndarray:
        """Length of every unique edge, (E,)."""
        y = self.corner_positions()
        p = self.topology.edges.pos
        return np.linalg.norm(y[p[:, 1]] - y[p[:, 0]], axis=1)

    def area(self) -> float:
        """Reference area: |det box| for a periodic mesh, total cell area for a patch."""
        if self.periodic:
            return abs(float(np.linalg.det(self.box)))
        return float(self.cell_areas().sum())

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_polygons(cls, polygons, box=None, tol=1e-8, cell_data=None) -> "PolygonMesh":
        """Build a mesh from a soup of polygons, merging coincident corners.

        Parameters
        ----------
        polygons : sequence of arrays (k_c, 2)
            Corner coordinates of each cell, any orientation (made counter-clockwise). For a
            periodic mesh each polygon is given unwrapped (its edges are its true edges).
        box : array (2, 2), optional
            Rows the lattice vectors; corners are then merged modulo the box and vertices are
            wrapped into it.
        tol : float
            Merge distance, relative to the mean corner spacing.
        """
        from scipy.sparse.csgraph import connected_components
        from scipy.sparse import coo_matrix
        from scipy.spatial import cKDTree

        polys = [np.asarray(p, dtype=float).reshape(-1, 2) for p in polygons]
        if not polys:
            raise MeshError("no polygons given")
        sides = np.array([len(p) for p in polys])
        if (sides < 3).any():
            c = int(np.flatnonzero(sides < 3)[0])
            raise MeshError(f"cell {c} has {sides[c]} corners (fewer than 3)")
        fixed = []
        for p in polys:
            c = p - p.mean(axis=0)
            a = 0.5 * np.sum(c[:, 0] * np.roll(c[:, 1], -1) - np.roll(c[:, 0], -1) * c[:, 1])
            fixed.append(p[::-1] if a < 0 else p)
        Y = np.concatenate(fixed)
        offsets = np.concatenate([[0], np.cumsum(sides)])
        if not np.isfinite(Y).all():
            raise MeshError("corner coordinates contain NaN or inf")
        scale = np.median(np.linalg.norm(np.roll(Y, -1, 0) - Y, axis=1)) if len(Y) > 1 else 1.0
        scale = scale if scale > 0 else 1.0
        if box is not None:
            box = np.asarray(box, dtype=float)
            s = np.linalg.solve(box.T, Y.T).T
            sw = s - np.floor(s)
            # merge in fractional space with periodic wrap; tolerance converted per axis
            ftol = tol * scale / np.min(np.linalg.norm(box, axis=1))
            sw = _wrap01(sw)
            tree = cKDTree(sw, boxsize=1.0)
            pairs = tree.query_pairs(ftol, output_type="ndarray")
        else:
            tree = cKDTree(Y)
            pairs = tree.query_pairs(tol * scale, output_type="ndarray")
        n = len(Y)
        g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        _, label = connected_components(g, directed=False)
        # representative = first corner of each component (in corner order)
        uniq, first, inverse = np.unique(label, return_index=True, return_inverse=True)
        indices = inverse.reshape(-1)
        if box is not None:
            rep_s = sw[first]
            # corner image: unwrapped corner minus its (wrapped) vertex, in lattice units
            images = np.rint(s - rep_s[indices]).astype(np.int64)
            vertices = rep_s @ box
        else:
            vertices = Y[first]
            images = None
        return cls(vertices, offsets, indices, images, box, cell_data or {})

    # ------------------------------------------------------------------ validation
    def validate(self, area_rtol=1e-9) -> "PolygonMesh":
        """Check that this is a valid tiling; raise :class:`MeshError` naming the first problem.

        Checks: array shapes and dtypes, finite coordinates, at least 3 corners per cell,
        vertex ids in range, no unused vertices, no repeated corner, positive (counter-clockwise)
        areas, no self-intersecting cell, every edge shared by at most two cells with opposite
        orientation (exactly two when periodic), a box with positive determinant, cells tiling
        the box (total area = box area), cell data of length C, and parameters (K, A0, Gamma,
        P0) finite with K, Gamma >= 0.

        Returns
        -------
        self, so that ``mesh = PolygonMesh(...).validate()`` reads naturally.
        """
        v, off, idx = self.vertices, self.offsets, self.indices
        if v.ndim != 2 or v.shape[1] != 2:
            raise MeshError(f"vertices must have shape (V, 2), got {v.shape}")
        if len(v) == 0 or len(off) < 2:
            raise MeshError("the mesh is empty (no vertices or no cells)")
        bad = ~np.isfinite(v).all(axis=1)
        if bad.any():
            raise MeshError(f"vertex {int(np.flatnonzero(bad)[0])} has a NaN or inf coordinate")
        if off[0] != 0 or off[-1] != len(idx) or (np.diff(off) < 0).any():
            raise MeshError("cell offsets are not a valid CSR offsets array")
        sides = np.diff(off)
        if (sides < 3).any():
            c = int(np.flatnonzero(sides < 3)[0])
            raise MeshError(f"cell {c} has {sides[c]} corners (fewer than 3)")
        if (idx < 0).any() or (idx >= len(v)).any():
            k = int(np.flatnonzero((idx < 0) | (idx >= len(v)))[0])
            c = int(np.searchsorted(off, k, side="right") - 1)
            raise MeshError(f"cell {c} refers to vertex {int(idx[k])}, which does not exist "
                            f"(V = {len(v)})")
        if self.images.shape != (len(idx), 2):
            raise MeshError(f"images must have shape (nnz, 2) = ({len(idx)}, 2), "
                            f"got {self.images.shape}")
        used = np.bincount(idx, minlength=len(v))
        if (used == 0).any():
            raise MeshError(f"vertex {int(np.flatnonzero(used == 0)[0])} belongs to no cell "
                            "(dangling vertex)")
        if self.periodic:
            if self.box.shape != (2, 2) or not np.isfinite(self.box).all():
                raise MeshError("box must be a finite 2x2 array (rows = lattice vectors)")
            det = float(np.linalg.det(self.box))
            if det <= 0:
                raise MeshError(f"box has determinant {det:.6g} <= 0 (rows must be a "
                                "right-handed pair of lattice vectors)")
        elif (self.images != 0).any():
            raise MeshError("corner images are given but the mesh has no box")
        for name, arr in self.cell_data.items():
            if len(arr) != self.n_cells:
                raise MeshError(f"cell data '{name}' has length {len(arr)}, expected "
                                f"{self.n_cells} (one value per cell)")
            if name in PARAMETER_NAMES:
                a = np.asarray(arr, dtype=float)
                bad = ~np.isfinite(a)
                if bad.any():
                    c = int(np.flatnonzero(bad)[0])
                    raise MeshError(f"cell data '{name}' is not finite (cell {c}: {a[c]})")
                if name in ("K", "Gamma") and (a < 0).any():
                    c = int(np.flatnonzero(a < 0)[0])
                    raise MeshError(f"cell data '{name}' must be >= 0 (cell {c}: {a[c]:.6g})")
        topo = self.topology
        # repeated corner: same (vertex, image) twice in one cell
        cell = topo.cell_of_corner
        key = np.stack([cell, idx, self.images[:, 0], self.images[:, 1]], 1)
        _, cnt = np.unique(key, axis=0, return_counts=True)
        if (cnt > 1).any():
            k = _first_duplicate_row(key)
            raise MeshError(f"cell {int(key[k, 0])} repeats corner vertex {int(key[k, 1])}")
        # vertices coinciding in space (duplicates)
        self._check_duplicate_vertices()
        y = self.corner_positions()
        areas = self.cell_areas()
        bad = ~(areas > 0)
        if bad.any():
            c = int(np.flatnonzero(bad)[0])
            kind = "zero" if areas[c] == 0 else ("negative (clockwise)" if areas[c] < 0
                                                 else "undefined")
            raise MeshError(f"cell {c} has {kind} area {areas[c]:.6g}")
        self._check_self_intersection(y)
        e = topo.edges
        over = e.count > 2
        if over.any():
            i = int(np.flatnonzero(over)[0])
            raise MeshError(f"edge {tuple(int(x) for x in e.verts[i])} is shared by "
                            f"{int(e.count[i])} cells (more than two)")
        # orientation: the two owners must traverse the edge in opposite directions
        a = idx
        nx = topo.next_corner
        d = self.images[nx] - self.images
        directed = np.stack([a, a[nx], d[:, 0], d[:, 1]], 1)
        _, cnt = np.unique(directed, axis=0, return_counts=True)
        if (cnt > 1).any():
            k = _first_duplicate_row(directed)
            raise MeshError(f"edge ({int(directed[k, 0])}, {int(directed[k, 1])}) is run in "
                            "the same direction by two cells (inconsistent orientation)")
        if self.periodic:
            single = e.count < 2
            if single.any():
                i = int(np.flatnonzero(single)[0])
                raise MeshError(f"edge {tuple(int(x) for x in e.verts[i])} of cell "
                                f"{int(e.cells[i, 0])} has no neighbour: the cells do not "
                                "tile the periodic box")
            tot, box_a = float(areas.sum()), self.area()
            if abs(tot - box_a) > area_rtol * box_a * max(1.0, np.sqrt(self.n_cells)):
                raise MeshError(f"cells cover area {tot:.12g} but the box has area "
                                f"{box_a:.12g}: the cells do not tile the periodic box")
        return self

    def _check_duplicate_vertices(self):
        from scipy.spatial import cKDTree
        v = self.vertices
        if len(v) < 2:
            return
        lengths = self.edge_lengths()
        scale = float(np.median(lengths)) if len(lengths) else 1.0
        if self.periodic:
            s = _wrap01(np.linalg.solve(self.box.T, v.T).T)
            ftol = 1e-10 * scale / np.min(np.linalg.norm(self.box, axis=1))
            pairs = cKDTree(s, boxsize=1.0).query_pairs(ftol, output_type="ndarray")
        else:
            pairs = cKDTree(v).query_pairs(1e-10 * scale, output_type="ndarray")
        if len(pairs):
            i, j = sorted(int(x) for x in pairs[0])
            raise MeshError(f"vertices {i} and {j} coincide (duplicate vertex)")

    def _check_self_intersection(self, y):
        """Non-adjacent sides of a cell must not cross (vectorized per bucket)."""
        for b in self.topology.buckets:
            k = b.k
            if k < 4:
                continue
            Y = y[b.pos]
            Y = Y - Y.mean(axis=1, keepdims=True)
            P, Q = Y, np.roll(Y, -1, axis=1)
            i, j = np.triu_indices(k, 2)
            keep = ~((i == 0) & (j == k - 1))
            i, j = i[keep], j[keep]
            p1, p2, q1, q2 = P[:, i], Q[:, i], P[:, j], Q[:, j]

            def orient(a, b_, c):
                return np.sign((b_[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1])
                               - (b_[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0]))

            cross = ((orient(p1, p2, q1) * orient(p1, p2, q2) < 0)
                     & (orient(q1, q2, p1) * orient(q1, q2, p2) < 0))
            if cross.any():
                c, s = np.argwhere(cross)[0]
                raise MeshError(f"cell {int(b.cells[c])} is self-intersecting (sides "
                                f"{int(i[s])} and {int(j[s])} cross)")


def corner_images(steps, offsets):
    """Per-corner images from the image step along each cell side.

    Parameters
    ----------
    steps : int array (nnz, 2)
        Image of the next corner relative to this one, along the side starting at each corner.
    offsets : int array (C+1,)

    Returns
    -------
    images : int array (nnz, 2)
        The first corner of each cell at image 0, the others the sum of the steps before them.
    closure : int array (C, 2)
        Sum of the steps around each cell: non-zero where a cell wraps around the box.
    """
    steps = np.asarray(steps, dtype=np.int64)
    sides = np.diff(offsets)
    excl = np.cumsum(steps, axis=0) - steps
    images = excl - np.repeat(excl[offsets[:-1]], sides, axis=0)
    closure = np.add.reduceat(steps, offsets[:-1], axis=0)
    return images, closure


def _wrap01(s):
    """Fractional coordinates wrapped into [0, 1) (np.mod can return exactly 1.0)."""
    s = np.mod(s, 1.0)
    s[s >= 1.0] = 0.0
    return s


def _first_duplicate_row(key):
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    dup = np.flatnonzero(cnt[inv] > 1)
    return int(dup[0])
