"""PolygonMesh: vertices, CSR polygon cells, per-corner periodic images and a box.

A mesh (CONVENTIONS.md §2) is

* ``vertices`` (V, 2) float64,
* cells as a CSR pair ``offsets`` (C+1,) and ``indices`` (nnz,), counter-clockwise,
* ``images`` (nnz, 2) integers: corner k of its cell sits at
  ``vertices[indices[k]] + images[k] @ box``,
* ``box`` (2, 2), rows the lattice vectors, or ``None`` for an open patch.

The mesh is immutable; construction is cheap and checks nothing (call :meth:`validate`).
Derived connectivity lives in a :class:`~polymech.mesh.topology.Topology` computed once and
shared by every mesh made with :meth:`PolygonMesh.with_geometry` (a relaxed state has its
start's topology).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from .. import geometry as geo
from . import build
from .topology import Topology
from .validate import PARAMETER_NAMES, validate



def _readonly(a):
    a = np.ascontiguousarray(a)
    if a.flags.writeable:
        a = a.copy() if a.base is not None else a
        a.flags.writeable = False
    return a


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
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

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
        set_(self, "cell_data", {k: _readonly(np.asarray(v))
                                 for k, v in dict(self.cell_data).items()})
        if self._topology is None:
            set_(self, "_topology", Topology(self.offsets, self.indices, self.images,
                                             len(self.vertices)))
        set_(self, "_cache", {})  # derived geometry of this immutable state

    # ------------------------------------------------------------------ basic properties
    @property
    def topology(self) -> Topology:
        """The cached connectivity (shared with every mesh of the same topology)."""
        return self._topology

    @property
    def n_vertices(self) -> int:
        """V."""
        return len(self.vertices)

    @property
    def n_cells(self) -> int:
        """C."""
        return len(self.offsets) - 1

    @property
    def periodic(self) -> bool:
        """True when the mesh has a box (periodic); False for an open patch."""
        return self.box is not None

    def cell(self, c) -> np.ndarray:
        """Vertex ids of cell ``c``, counter-clockwise."""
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
        """A copy with cell data entries added or replaced (arrays of length C)."""
        cd = dict(self.cell_data)
        cd.update(data)
        return dataclasses.replace(self, cell_data=cd)

    def scaled(self, s) -> "PolygonMesh":
        """The mesh scaled by ``s`` about the origin (vertices and box)."""
        return self.with_geometry(self.vertices * s, None if self.box is None else self.box * s)

    # ------------------------------------------------------------------ geometry
    def corner_positions(self) -> np.ndarray:
        """Unwrapped corner positions, (nnz, 2) (read-only; computed once per mesh)."""
        y = self._cache.get("corners")
        if y is None:
            y = geo.gather(self.vertices, self.indices)
            if self.periodic:
                y += self.topology.image_shift(self.box)
            y.flags.writeable = False
            self._cache["corners"] = y
        return y

    def per_cell(self, kernel, corners=None) -> np.ndarray:
        """Apply a polygon kernel ``(n, k, 2) → (n,)`` bucket by bucket; returns (C,)."""
        out = np.empty(self.n_cells)
        y = self.corner_positions() if corners is None else corners
        for b in self.topology.buckets:
            out[b.cells] = kernel(y[b.pos])
        return out

    def cell_areas(self, corners=None) -> np.ndarray:
        """Signed cell areas (positive for counter-clockwise), (C,); of the mesh, or of the
        same cells with the unwrapped corner positions ``corners`` (nnz, 2)."""
        if corners is None:
            a = self._cache.get("areas")
            if a is None:
                a = geo.csr_area(self.corner_positions(), self.offsets, self.topology.next_corner)
                a.flags.writeable = False
                self._cache["areas"] = a
            return a
        return geo.csr_area(corners, self.offsets, self.topology.next_corner)

    def cell_perimeters(self) -> np.ndarray:
        """Cell perimeters, (C,)."""
        y = self.corner_positions()
        d = geo.gather(y, self.topology.next_corner) - y
        return np.add.reduceat(geo.lengths(d), self.offsets[:-1])

    def cell_centroids(self) -> np.ndarray:
        """Area centroids of the (unwrapped) cells, (C, 2)."""
        return self.per_cell_vec(geo.polygon_centroid)

    def per_cell_vec(self, kernel) -> np.ndarray:
        """Like :meth:`per_cell` for kernels returning (n, 2)."""
        out = np.empty((self.n_cells, 2))
        y = self.corner_positions()
        for b in self.topology.buckets:
            out[b.cells] = kernel(y[b.pos])
        return out

    def edge_vectors(self) -> np.ndarray:
        """Every unique edge as the vector from its first vertex to its second (unwrapped),
        (E, 2) (read-only; computed once per mesh)."""
        d = self._cache.get("edge_vectors")
        if d is None:
            y = self.corner_positions()
            p = self.topology.edges.pos
            d = geo.gather(y, p[:, 1]) - geo.gather(y, p[:, 0])
            d.flags.writeable = False
            self._cache["edge_vectors"] = d
        return d

    def edge_lengths(self) -> np.ndarray:
        """Length of every unique edge, (E,) (read-only; computed once per mesh)."""
        L = self._cache.get("edge_lengths")
        if L is None:
            d = self.edge_vectors()
            L = geo.lengths(d)
            L.flags.writeable = False
            self._cache["edge_lengths"] = L
        return L

    def area(self) -> float:
        """Reference area: |det box| for a periodic mesh, total cell area for a patch."""
        if self.periodic:
            return abs(float(np.linalg.det(self.box)))
        return float(self.cell_areas().sum())

    # ------------------------------------------------------------------ construction / checks
    @classmethod
    def from_polygons(cls, polygons, box=None, tol=1e-8, cell_data=None) -> "PolygonMesh":
        """Build a mesh from a soup of polygons, merging coincident corners.

        Parameters
        ----------
        polygons : sequence of arrays (k_c, 2), or one array (C, k, 2)
            Corner coordinates of each cell, any orientation (made counter-clockwise). For a
            periodic mesh each polygon is given unwrapped (its edges are its true edges).
        box : array (2, 2), optional
            Rows the lattice vectors; corners are then merged modulo the box and vertices are
            wrapped into it.
        tol : float
            Merge distance, relative to the median side length.
        cell_data : mapping name → (C,), optional
        """
        corners, offsets = build.soup_arrays(polygons)
        return cls.from_corners(corners, offsets, box, tol, cell_data)

    @classmethod
    def from_corners(cls, corners, offsets, box=None, tol=1e-8, cell_data=None) -> "PolygonMesh":
        """Build a mesh from all corners in one array (nnz, 2) and the CSR ``offsets``
        (C+1,) (see :func:`polymech.mesh.build.merge_corners`)."""
        v, off, idx, img, box = build.merge_corners(corners, offsets, box, tol)
        return cls(v, off, idx, img, box, cell_data or {})

    def validate(self, area_rtol=1e-9) -> "PolygonMesh":
        """Check that this is a valid tiling (:func:`polymech.mesh.validate.validate`);
        raise :class:`~polymech.errors.MeshError` naming the first problem. Returns self."""
        validate(self, area_rtol=area_rtol)
        return self
