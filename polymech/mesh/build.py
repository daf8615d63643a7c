"""Meshes from polygon soups, vectorized: orientation, corner merging, periodic images.

:func:`merge_corners` takes every corner of every cell in one flat array (the form generators
and readers produce), :func:`soup_arrays` turns a sequence of per-cell arrays into that form;
:meth:`PolygonMesh.from_corners` and :meth:`PolygonMesh.from_polygons` build the mesh. Corners closer than
``tol`` × the median side length are merged into one vertex (modulo the box when periodic),
cells are made counter-clockwise, and periodic vertices are wrapped into the box with per-corner
images that keep every cell whole. No Python loop over cells.
"""

from __future__ import annotations

import numpy as np

from .. import geometry as geo
from ..box import to_fractional
from ..errors import MeshError


def wrap01(s):
    """Fractional coordinates wrapped into [0, 1) (np.mod can return exactly 1.0)."""
    s = np.mod(s, 1.0)
    s[s >= 1.0] = 0.0
    return s


def next_positions(offsets) -> np.ndarray:
    """CSR position of the next corner of the same cell, (nnz,)."""
    nxt = np.arange(1, offsets[-1] + 1)
    nxt[offsets[1:] - 1] = offsets[:-1]
    return nxt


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


def soup_arrays(polygons):
    """(corners (nnz, 2), offsets (C+1,)) of a sequence of per-cell arrays (k_c, 2) or of one
    array (C, k, 2)."""
    if isinstance(polygons, np.ndarray) and polygons.ndim == 3:
        C, k = polygons.shape[:2]
        if polygons.shape[2] != 2:
            raise MeshError(f"polygons must have shape (C, k, 2), got {polygons.shape}")
        return polygons.reshape(-1, 2), np.arange(C + 1) * k
    polys = [np.asarray(p, dtype=float).reshape(-1, 2) for p in polygons]
    if not polys:
        raise MeshError("no polygons given")
    sides = np.fromiter((len(p) for p in polys), dtype=np.int64, count=len(polys))
    return np.concatenate(polys), np.concatenate([[0], np.cumsum(sides)])


def merge_corners(corners, offsets, box=None, tol=1e-8):
    """The mesh arrays of a polygon soup given as all corners in one array.

    Corners closer than ``tol`` × the median side length are merged into one vertex (modulo
    the box when periodic), cells are made counter-clockwise, periodic vertices are wrapped
    into the box with per-corner images that keep every cell whole.

    Parameters
    ----------
    corners : array (nnz, 2)
        Corner coordinates, cell after cell (cell c is ``corners[offsets[c]:offsets[c+1]]``).
    offsets : int array (C+1,)
    box : array (2, 2), optional
        Rows the lattice vectors.
    tol : float
        Merge distance, relative to the median side length.

    Returns
    -------
    vertices (V, 2), offsets (C+1,), indices (nnz,), images (nnz, 2) or None, box
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    Y = np.asarray(corners, dtype=float).reshape(-1, 2)
    offsets = np.asarray(offsets, dtype=np.int64)
    if len(offsets) < 2:
        raise MeshError("no polygons given")
    sides = np.diff(offsets)
    if (sides < 3).any():
        c = int(np.flatnonzero(sides < 3)[0])
        raise MeshError(f"cell {c} has {sides[c]} corners (fewer than 3)")
    if not np.isfinite(Y).all():
        raise MeshError("corner coordinates contain NaN or inf")
    nxt = next_positions(offsets)
    # counter-clockwise: reverse the corner order of cells with negative area
    flip = geo.csr_area(Y, offsets, nxt) < 0
    if flip.any():
        cell = np.repeat(np.arange(len(sides)), sides)
        local = np.arange(len(Y)) - offsets[cell]
        rev = offsets[cell] + sides[cell] - 1 - local
        Y = Y[np.where(flip[cell], rev, np.arange(len(Y)))]
    d = Y[nxt] - Y
    scale = float(np.median(np.hypot(d[:, 0], d[:, 1]))) if len(Y) > 1 else 1.0
    scale = scale if scale > 0 else 1.0
    if box is not None:
        box = np.asarray(box, dtype=float).reshape(2, 2)
        s = to_fractional(Y, box)
        sw = wrap01(s - np.floor(s))
        # merge in fractional space with periodic wrap; tolerance converted per axis
        ftol = tol * scale / np.min(np.linalg.norm(box, axis=1))
        pairs = cKDTree(sw, boxsize=1.0).query_pairs(ftol, output_type="ndarray")
    else:
        pairs = cKDTree(Y).query_pairs(tol * scale, output_type="ndarray")
    n = len(Y)
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = connected_components(g, directed=False)
    # representative = first corner of each component (in corner order)
    _, first, inverse = np.unique(label, return_index=True, return_inverse=True)
    indices = inverse.reshape(-1)
    if box is not None:
        rep_s = sw[first]
        # corner image: unwrapped corner minus its (wrapped) vertex, in lattice units
        images = np.rint(s - rep_s[indices]).astype(np.int64)
        vertices = rep_s @ box
    else:
        vertices = Y[first]
        images = None
    return vertices, offsets, indices, images, box
