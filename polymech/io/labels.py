"""Label images (segmentations) → polygon meshes.

A 2D integer label image (Cellpose, EpySeg, Tissue Analyzer, ...; ``.npy``, ``.png``, ``.tif``)
becomes a tissue patch:

* junctions are the pixel corners where three or more labels meet (the image border counts as
  background); junctions closer than ``merge_tol`` pixels are merged (a four-fold junction is
  often drawn as two three-fold ones a pixel apart);
* each cell is the polygon of its junctions, ordered counter-clockwise by angle about the
  cell's centroid (epithelial cells are star-shaped about it; a cell that is not is caught by
  the validator as self-intersecting), so every pair of neighbouring cells is joined by one
  straight edge between two junctions;
* the background label is the open boundary: a cell's side along it is the straight segment
  between its two junctions there.

Everything is vectorized over pixels and junctions; cells with fewer than three junctions
(islands inside one other cell, slivers) cannot be polygons and are reported, not kept silently.
Coordinates are in pixels, x along columns and y *up* (y = H − row), so that counter-clockwise
means counter-clockwise on screen.
"""

from __future__ import annotations

import logging
import os

import numpy as np

from ..errors import MeshError
from ..mesh import PolygonMesh

log = logging.getLogger(__name__)


def read_label_image(path) -> np.ndarray:
    """Load a 2D integer label image from .npy, .png or .tif (via imageio / tifffile)."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if not os.path.exists(path):
        raise MeshError(f"{path}: no such file")
    try:
        if ext == ".npy":
            img = np.load(path, allow_pickle=False)
        elif ext in (".tif", ".tiff"):
            import tifffile

            img = tifffile.imread(path)
        else:
            import imageio.v3 as iio

            img = iio.imread(path)
    except Exception as exc:
        raise MeshError(f"{path}: not a readable label image ({exc})") from None
    return np.asarray(img)


def labels_to_mesh(labels, background=0, merge_tol=1.5, min_junctions=3,
                   pixel_size=1.0) -> tuple[PolygonMesh, dict]:
    """Polygon mesh of a label image.

    Parameters
    ----------
    labels : int array (H, W)
    background : int
        Label of the outside (also assumed beyond the image border).
    merge_tol : float
        Junctions closer than this (pixels) are merged.
    pixel_size : float
        Length of a pixel (the mesh is scaled by it).

    Returns
    -------
    mesh : PolygonMesh
        Open patch; cell data ``label`` holds each cell's label.
    info : dict
        ``dropped``: labels that could not become polygons; ``n_junctions``.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    L = np.asarray(labels)
    if L.ndim == 3 and L.shape[-1] in (3, 4):
        raise MeshError("label image has colour channels: expected one integer label per pixel")
    if L.ndim != 2:
        raise MeshError(f"label image must be 2D, got shape {L.shape}")
    if not np.issubdtype(L.dtype, np.integer):
        if np.issubdtype(L.dtype, np.floating) and np.all(np.mod(L, 1) == 0):
            L = L.astype(np.int64)
        else:
            raise MeshError(f"label image must hold integer labels, got dtype {L.dtype}")
    H, W = L.shape
    P = np.full((H + 2, W + 2), background, dtype=np.int64)
    P[1:-1, 1:-1] = L
    # the four pixels around every lattice corner (i, j), i in 0..H, j in 0..W
    q = np.stack([P[:-1, :-1], P[:-1, 1:], P[1:, :-1], P[1:, 1:]], axis=-1)  # (H+1, W+1, 4)
    qs = np.sort(q, axis=-1)
    distinct = 1 + (np.diff(qs, axis=-1) != 0).sum(axis=-1)
    ji, jj = np.nonzero(distinct >= 3)
    if len(ji) == 0:
        raise MeshError("the label image has no junction where three labels meet")
    jl = qs[ji, jj]  # (J, 4) labels around each junction (sorted, with repeats)
    xy = np.column_stack([jj.astype(float), (H - ji).astype(float)])
    # merge nearby junctions
    pairs = cKDTree(xy).query_pairs(merge_tol, output_type="ndarray")
    n = len(xy)
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    ncomp, comp = connected_components(g, directed=False)
    cnt = np.bincount(comp, minlength=ncomp)
    pos = np.column_stack([np.bincount(comp, xy[:, 0], ncomp),
                           np.bincount(comp, xy[:, 1], ncomp)]) / cnt[:, None]
    # (junction, label) incidences, unique
    inc_j = np.repeat(comp, 4)
    inc_l = jl.ravel()
    key = np.unique(np.stack([inc_l, inc_j], axis=1), axis=0)
    key = key[key[:, 0] != background]
    lab, jun = key[:, 0], key[:, 1]
    # centroid of every label from its pixels (y up)
    rows, cols = np.nonzero(L != background)
    lv = L[rows, cols]
    ulab, inv = np.unique(lv, return_inverse=True)
    cx = np.bincount(inv, cols + 0.5) / np.bincount(inv)
    cy = np.bincount(inv, H - rows - 0.5) / np.bincount(inv)
    li = np.searchsorted(ulab, lab)
    ang = np.arctan2(pos[jun, 1] - cy[li], pos[jun, 0] - cx[li])
    order = np.lexsort((ang, lab))
    lab, jun = lab[order], jun[order]
    cut = np.flatnonzero(np.diff(lab)) + 1
    starts = np.concatenate([[0], cut])
    sizes = np.diff(np.concatenate([starts, [len(lab)]]))
    keep = sizes >= min_junctions
    dropped = sorted(set(ulab.tolist()) - set(lab[starts[keep]].tolist()))
    if dropped:
        log.warning("%d label(s) have fewer than %d junctions and are not polygons: %s",
                    len(dropped), min_junctions, dropped[:20])
    if not keep.any():
        raise MeshError("no label has three or more junctions: nothing to mesh")
    sel = np.repeat(keep, sizes)
    jun_k = jun[sel]
    sizes_k = sizes[keep]
    used, new_id = np.unique(jun_k, return_inverse=True)
    offsets = np.concatenate([[0], np.cumsum(sizes_k)])
    mesh = PolygonMesh(pos[used] * float(pixel_size), offsets, new_id.reshape(-1),
                       cell_data={"label": lab[starts[keep]].astype(float)})
    return mesh, {"dropped": dropped, "n_junctions": int(len(used))}
