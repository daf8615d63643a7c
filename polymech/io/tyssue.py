"""Import tyssue datasets (HDF5 written by ``tyssue.io.hdf5.save_datasets``).

tyssue keeps an epithelium as three pandas tables — ``vert`` (x, y), ``edge`` (half-edges:
srce, trgt, face; optionally dx, dy) and ``face`` — stored with ``pandas.HDFStore.put`` (the
"fixed" format: per table ``axis0`` column names and ``block<i>_items`` / ``block<i>_values``
column blocks). This reader parses that layout with h5py alone (no pandas or PyTables needed);
files in pandas' "table" format are read through pandas when it is installed.

Each face becomes a polygon by chaining its half-edges (trgt of one = srce of the next), which
tyssue orients counter-clockwise. A periodic sheet is read as periodic when a box is given
(``box=``, e.g. from tyssue's ``settings['boundaries']``); corner images then come from the
edges' (dx, dy) when present, else from the fractional minimum image.
"""

from __future__ import annotations

import os

import numpy as np

from ..box import to_fractional
from ..errors import MeshError
from ..mesh import PolygonMesh, corner_images
from ..mesh.validate import check_box


def _fixed_frame(g) -> dict:
    cols = {}
    nblocks = int(g.attrs.get("nblocks", 0))
    for i in range(nblocks):
        items = [x.decode() if isinstance(x, bytes) else str(x) for x in g[f"block{i}_items"][()]]
        vals = np.asarray(g[f"block{i}_values"][()])
        if vals.ndim == 1:
            vals = vals[:, None]
        # pandas stores blocks as (n_rows, n_items)
        if vals.shape[1] != len(items) and vals.shape[0] == len(items):
            vals = vals.T
        for k, name in enumerate(items):
            cols[name] = vals[:, k]
    if "axis1" in g:
        cols["__index__"] = np.asarray(g["axis1"][()])
    return cols


def _read_tables(path, names=("vert", "edge", "face")) -> dict:
    import h5py

    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise MeshError(f"{path}: not a readable HDF5 file ({exc})") from None
    out = {}
    with f:
        for name in names:
            key = name if name in f else f"{name}_df" if f"{name}_df" in f else None
            if key is None:
                raise MeshError(f"{path}: no '{name}' table (not a tyssue dataset)")
            g = f[key]
            if not isinstance(g, h5py.Group):
                raise MeshError(f"{path}: '{key}' is not a pandas table (not a tyssue dataset)")
            if "table" in g:  # pandas "table" format
                out[name] = None
                continue
            try:
                out[name] = _fixed_frame(g)
            except (KeyError, ValueError, TypeError) as exc:
                raise MeshError(f"{path}: the '{key}' table is malformed ({exc})") from None
    if any(v is None for v in out.values()):
        try:
            import pandas as pd
        except ImportError:
            raise MeshError(f"{path}: tables in pandas 'table' format need pandas and "
                            "PyTables installed") from None
        with pd.HDFStore(path, "r") as store:
            for name in names:
                key = name if f"/{name}" in store.keys() else f"{name}_df"
                df = store[key]
                out[name] = {c: df[c].to_numpy() for c in df.columns}
                out[name]["__index__"] = df.index.to_numpy()
    return out


def read_tyssue(path, box=None) -> PolygonMesh:
    """A :class:`PolygonMesh` from a tyssue HDF5 dataset (see the module docstring)."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise MeshError(f"{path}: no such file")
    t = _read_tables(path)
    vert, edge = t["vert"], t["edge"]
    for col in ("x", "y"):
        if col not in vert:
            raise MeshError(f"{path}: vert table has no '{col}' column")
    for col in ("srce", "trgt", "face"):
        if col not in edge:
            raise MeshError(f"{path}: edge table has no '{col}' column")
    vidx = np.asarray(vert.get("__index__", np.arange(len(vert["x"]))))
    xy = np.column_stack([vert["x"], vert["y"]]).astype(float)
    # map tyssue vertex labels to 0..V-1
    order = np.argsort(vidx)
    srce = order[np.searchsorted(vidx[order], np.asarray(edge["srce"]))]
    trgt = order[np.searchsorted(vidx[order], np.asarray(edge["trgt"]))]
    face = np.asarray(edge["face"]).astype(np.int64)
    ne = len(srce)
    # next half-edge in the same face: the one whose srce is this trgt
    key_s = face * (len(xy) + 1) + srce
    key_t = face * (len(xy) + 1) + trgt
    so = np.argsort(key_s)
    pos = np.searchsorted(key_s[so], key_t)
    if (pos >= ne).any() or (key_s[so][np.minimum(pos, ne - 1)] != key_t).any():
        raise MeshError(f"{path}: the half-edges of a face do not form a closed loop")
    nxt = so[pos]
    faces, first = np.unique(face, return_index=True)
    sides = np.bincount(np.searchsorted(faces, face), minlength=len(faces))
    cur = first.copy()
    back = first.copy()
    corners = np.empty((len(faces), sides.max()), dtype=np.int64)
    for k in range(sides.max()):  # vectorized over faces, a step per side
        corners[:, k] = cur
        cur = nxt[cur]
        back = np.where(sides == k + 1, cur, back)  # where each face's walk should close
    if (back != first).any():
        raise MeshError(f"{path}: a face's half-edges form more than one loop")
    mask = np.arange(sides.max())[None, :] < sides[:, None]
    edge_of_corner = corners[mask]
    indices = srce[edge_of_corner]
    offsets = np.concatenate([[0], np.cumsum(sides)])
    images = None
    if box is not None:
        try:
            box = check_box(np.asarray(box, dtype=float).reshape(2, 2),
                            scale=float(np.ptp(xy, axis=0).max()))
        except MeshError as exc:
            raise MeshError(f"{path}: {exc}") from None
        s = to_fractional(xy, box)
        if "dx" in edge and "dy" in edge:
            d = np.column_stack([edge["dx"], edge["dy"]]).astype(float)
            ds = to_fractional(d, box)
            # image of trgt relative to srce along each half-edge
            inc = np.rint(s[srce] + ds - s[trgt]).astype(np.int64)[edge_of_corner]
        else:
            dd = s[trgt] - s[srce]
            inc = -np.rint(dd).astype(np.int64)[edge_of_corner]
        images, closure = corner_images(inc, offsets)
        if (closure != 0).any():
            c = int(np.flatnonzero((closure != 0).any(axis=1))[0])
            raise MeshError(f"{path}: face {int(faces[c])} wraps around the periodic box")
    mesh = PolygonMesh(xy, offsets, indices, images, box)
    try:
        mesh.validate()
    except MeshError as exc:
        raise MeshError(f"{path}: {exc}") from None
    return mesh
