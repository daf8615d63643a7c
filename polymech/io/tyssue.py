"""Import tyssue datasets (HDF5 written by ``tyssue.io.hdf5.save_datasets``, ``.hf5``/``.h5``).

tyssue keeps an epithelium as pandas tables — ``vert`` (x, y[, z]), ``edge`` (half-edges:
srce, trgt, face; dx, dy, …), ``face`` and, for 3D monolayers, ``cell`` (older files:
``jv``/``je``) — stored with ``pandas.HDFStore.put`` in the "fixed" format (per table ``axis0``
column names, ``axis1`` the index, ``block<i>_items`` / ``block<i>_values`` column blocks).
This reader parses that layout with h5py alone (no pandas or PyTables needed); object columns
(pickled in the file) are skipped, never unpickled; files in pandas' "table" format are read
through pandas when it is installed.

Each face becomes a polygon by chaining its half-edges (trgt of one = srce of the next), which
tyssue orients counter-clockwise.

**3D** datasets are refused, never flattened: a ``vert`` table whose z is not constant, or a
``cell`` table (a 3D monolayer).

**Periodic sheets.** tyssue keeps the box in ``specs['settings']['boundaries']`` (``{'x': [lo,
hi], 'y': [lo, hi]}``), which ``save_datasets`` does not write to the file; what the file does
keep is its trace: ``tyssue.geometry.base_geometry.update_periodic_dcoords`` stores each
half-edge's (dx, dy) unwrapped by the period (and flags ``at_x_boundary`` /
``at_y_boundary``), so the edges that cross the boundary have ``x[trgt] − x[srce] − dx`` equal
to ± the period. The reader takes the box ``diag(period_x, period_y)`` from there (both axes
must be periodic), or from ``box=`` (``--box``), which takes precedence. A dataset flagged
periodic whose period cannot be read needs ``--box``, and the error says so.
"""

from __future__ import annotations

import os

import numpy as np

from ..box import to_fractional
from ..errors import MeshError
from ..mesh import PolygonMesh, corner_images
from ..mesh.validate import check_box

#: tyssue table names, and the older ones (tyssue < 0.3)
TABLES = {"vert": ("vert", "jv"), "edge": ("edge", "je"), "face": ("face",)}
#: relative tolerance (of the sheet's extent) of "z is constant" and of equal periodic shifts
PLANAR_RTOL = 1e-9
PERIOD_RTOL = 1e-6


def _fixed_frame(g) -> dict:
    cols = {}
    nblocks = int(g.attrs.get("nblocks", 0))
    n = len(g["axis1"]) if "axis1" in g else None
    for i in range(nblocks):
        items = [x.decode() if isinstance(x, bytes) else str(x) for x in g[f"block{i}_items"][()]]
        ds = g[f"block{i}_values"]
        if ds.dtype.kind not in "biuf":  # object columns: pickled by pandas; never unpickled
            continue
        vals = np.asarray(ds[()])
        if vals.ndim == 1:
            vals = vals[:, None]
        # pandas stores blocks as (n_rows, n_items)
        if vals.shape[1] != len(items) and vals.shape[0] == len(items):
            vals = vals.T
        if vals.shape[1] != len(items) or (n is not None and vals.shape[0] != n):
            raise MeshError(f"block {i} has shape {vals.shape} for {len(items)} column(s)")
        for k, name in enumerate(items):
            cols[name] = vals[:, k]
    if "axis1" in g:
        cols["__index__"] = np.asarray(g["axis1"][()])
    return cols


def is_tyssue(path) -> bool:
    """Does the HDF5 file hold tyssue tables (vert/edge/face, or the older jv/je)?"""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            return "schema" not in f.attrs and all(
                any(k in f or f"{k}_df" in f for k in names) for names in TABLES.values())
    except OSError:
        return False


def _read_tables(path, names=("vert", "edge", "face")) -> dict:
    import h5py

    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise MeshError(f"{path}: not a readable HDF5 file ({exc})") from None
    out, keys = {}, {}
    with f:
        out["__tables__"] = sorted(f.keys())
        for name in names:
            cands = [k for alias in TABLES.get(name, (name,)) for k in (alias, f"{alias}_df")]
            key = next((k for k in cands if k in f), None)
            if key is None:
                raise MeshError(f"{path}: no '{name}' table (not a tyssue dataset)")
            keys[name] = key
            g = f[key]
            if not isinstance(g, h5py.Group):
                raise MeshError(f"{path}: '{key}' is not a pandas table (not a tyssue dataset)")
            if "table" in g:  # pandas "table" format
                out[name] = None
                continue
            try:
                out[name] = _fixed_frame(g)
            except (KeyError, ValueError, TypeError) as exc:  # MeshError is a ValueError
                raise MeshError(f"{path}: the '{key}' table is malformed ({exc})") from None
    if any(v is None for k, v in out.items() if k != "__tables__"):
        try:
            import pandas as pd
        except ImportError:
            raise MeshError(f"{path}: tables in pandas 'table' format need pandas and "
                            "PyTables installed") from None
        with pd.HDFStore(path, "r") as store:
            for name in names:
                df = store[keys[name]]
                out[name] = {c: df[c].to_numpy() for c in df.columns}
                out[name]["__index__"] = df.index.to_numpy()
    return out


def read_tyssue(path, box=None) -> PolygonMesh:
    """A :class:`PolygonMesh` from a tyssue HDF5 dataset (see the module docstring).

    Parameters
    ----------
    path : str or Path
    box : array (2, 2), optional
        Periodic box (rows the lattice vectors); default: read from the dataset when it is a
        periodic sheet, else an open patch.
    """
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
    xy = np.column_stack([vert["x"], vert["y"]]).astype(float)
    if len(xy) == 0 or len(edge["srce"]) == 0:
        raise MeshError(f"{path}: the dataset is empty (no vertices or no edges)")
    if not np.isfinite(xy).all():
        raise MeshError(f"{path}: a vertex has a NaN or inf coordinate")
    extent = float(np.ptp(xy, axis=0).max()) or 1.0
    _refuse_3d(path, t, vert, extent)
    vidx = np.asarray(vert.get("__index__", np.arange(len(xy))))
    order = np.argsort(vidx)
    srce = _vertex_rows(path, vidx, order, edge["srce"], "srce")
    trgt = _vertex_rows(path, vidx, order, edge["trgt"], "trgt")
    face = np.asarray(edge["face"]).astype(np.int64)
    ne = len(srce)
    # next half-edge in the same face: the one whose srce is this trgt
    key_s = face * (len(xy) + 1) + srce
    key_t = face * (len(xy) + 1) + trgt
    so = np.argsort(key_s)
    pos = np.searchsorted(key_s[so], key_t)
    if (pos >= ne).any() or (key_s[so][np.minimum(pos, ne - 1)] != key_t).any():
        k = int(np.flatnonzero((pos >= ne) | (key_s[so][np.minimum(pos, ne - 1)] != key_t))[0])
        raise MeshError(f"{path}: the half-edges of face {int(face[k])} do not form a closed "
                        "loop")
    if len(np.unique(key_s)) != ne:
        raise MeshError(f"{path}: a face has two half-edges leaving the same vertex (a pinched "
                        "face)")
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
        c = int(np.flatnonzero(back != first)[0])
        raise MeshError(f"{path}: the half-edges of face {int(faces[c])} form more than one "
                        "loop")
    mask = np.arange(sides.max())[None, :] < sides[:, None]
    edge_of_corner = corners[mask]
    indices = srce[edge_of_corner]
    offsets = np.concatenate([[0], np.cumsum(sides)])
    d = None
    if "dx" in edge and "dy" in edge:
        d = np.column_stack([edge["dx"], edge["dy"]]).astype(float)
    source = "the given box"
    if box is None:
        box, source = _stored_box(path, edge, xy, srce, trgt, d, extent)
    images = None
    if box is not None:
        try:
            box = check_box(np.asarray(box, dtype=float).reshape(2, 2), scale=extent)
        except MeshError as exc:
            raise MeshError(f"{path}: {exc}") from None
        s = to_fractional(xy, box)
        if d is not None and _consistent(d, xy, srce, trgt, box):
            ds = to_fractional(d, box)
            # image of trgt relative to srce along each half-edge
            inc = np.rint(s[srce] + ds - s[trgt]).astype(np.int64)[edge_of_corner]
        else:
            dd = s[trgt] - s[srce]
            inc = -np.rint(dd).astype(np.int64)[edge_of_corner]
        images, closure = corner_images(inc, offsets)
        if (closure != 0).any():
            c = int(np.flatnonzero((closure != 0).any(axis=1))[0])
            raise MeshError(f"{path}: face {int(faces[c])} wraps around the periodic box "
                            f"({source})")
    mesh = PolygonMesh(xy, offsets, indices, images, box)
    try:
        mesh.validate()
    except MeshError as exc:
        raise MeshError(f"{path}: {exc}") from None
    return mesh


def _vertex_rows(path, vidx, order, ids, what):
    ids = np.asarray(ids)
    pos = np.clip(np.searchsorted(vidx[order], ids), 0, len(vidx) - 1)
    bad = vidx[order][pos] != ids
    if bad.any():
        raise MeshError(f"{path}: half-edge {what} {int(ids[np.flatnonzero(bad)[0]])} is not a "
                        "vertex of the vert table")
    return order[pos]


def _refuse_3d(path, t, vert, extent):
    """3D datasets are refused with the reason (never flattened)."""
    z = vert.get("z")
    if z is not None:
        z = np.asarray(z, dtype=float)
        if np.ptp(z) > PLANAR_RTOL * max(extent, float(np.abs(z).max(initial=0))):
            off = int(np.sum(np.abs(z - np.median(z)) > PLANAR_RTOL * extent))
            raise MeshError(f"{path}: a 3D tyssue dataset (z ranges over [{z.min():.4g}, "
                            f"{z.max():.4g}], {off} of {len(z)} vertices off the median plane); "
                            "polymech meshes are 2D: flat sheets or planar periodic ones")
    if "cell" in t["__tables__"]:
        raise MeshError(f"{path}: a 3D tyssue monolayer (it has a 'cell' table); polymech "
                        "meshes are 2D")


def _consistent(d, xy, srce, trgt, box) -> bool:
    """Are the stored (dx, dy) the true edge vectors, up to lattice vectors of ``box``?"""
    raw = xy[trgt] - xy[srce]
    f = to_fractional(raw - d, box)
    return bool(np.all(np.abs(f - np.rint(f)) < 1e-6))


def _stored_box(path, edge, xy, srce, trgt, d, extent):
    """The periodic box a tyssue sheet's edges record (module docstring), or None for an open
    sheet; (box, where it came from)."""
    flagged = [u for u in ("x", "y") if f"at_{u}_boundary" in edge
               and np.any(np.asarray(edge[f"at_{u}_boundary"]) != 0)]
    if d is None:
        if flagged:
            raise MeshError(f"{path}: a periodic tyssue sheet (edges at the {'/'.join(flagged)} "
                            "boundary) without (dx, dy): its box cannot be read; give it with "
                            "--box A1X A1Y A2X A2Y")
        return None, ""
    shift = (xy[trgt] - xy[srce]) - d
    periods = []
    for k, u in enumerate("xy"):
        s = np.abs(shift[:, k])
        big = s > 0.5 * extent  # a period is at least as large as the sheet
        if not big.any():
            periods.append(None)
            continue
        p = float(np.median(s[big]))
        if not np.allclose(s[big], p, rtol=PERIOD_RTOL, atol=0) or (
                (s[~big] > PERIOD_RTOL * extent).any() and not flagged):
            raise MeshError(f"{path}: the edges' (dx, dy) disagree with the vertex positions "
                            f"along {u} in no periodic pattern; give the box with --box")
        periods.append(p)
    if periods == [None, None]:
        if flagged:
            raise MeshError(f"{path}: a periodic tyssue sheet (edges flagged at the "
                            f"{'/'.join(flagged)} boundary) whose box cannot be read from its "
                            "edges; give it with --box A1X A1Y A2X A2Y")
        return None, ""
    if None in periods:
        u = "xy"[periods.index(None)]
        raise MeshError(f"{path}: a tyssue sheet periodic along {'yx'[periods.index(None)]} only "
                        f"(no edge crosses a {u} boundary); polymech needs a 2D periodic box: "
                        "give it with --box A1X A1Y A2X A2Y")
    return np.diag(periods), "read from the edges' periodic (dx, dy)"
