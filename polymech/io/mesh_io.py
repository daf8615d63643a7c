"""Read and write polygon meshes.

Reading (CONVENTIONS.md §4): ``.vtu``/``.vtk``/``.vtp`` through VTK (pyvista), which keeps cell
order and field data; every other meshio format through meshio; ``.h5`` is polymech's own
results file (:mod:`polymech.io.results`) or a tyssue dataset (:mod:`polymech.io.tyssue`);
``.npy``/``.png``/``.tif`` are label images (:mod:`polymech.io.labels`, pixel units). Cells may be polygons of mixed sizes, triangles
and quads; z must be 0 or constant. The mesh is periodic when the file carries field data
``box`` (2×2, rows the lattice vectors) or a box is passed; corner images come from field data
``images`` when present (polymech writes it), else each edge is unwrapped by the fractional
minimum image. Cell data ``K``, ``A0``, ``Gamma``, ``P0`` become per-cell parameters. Every
read mesh is validated; problems raise :class:`~polymech.errors.MeshError` naming them.

Writing: ``.vtu``/``.vtk`` through VTK (keeps the box, images and cell data as field/cell data;
meshio 5.3's VTK writers would drop field data); other formats through meshio (the box is then
lost and a warning is logged).
"""

from __future__ import annotations

import logging
import os

import numpy as np

from ..errors import MeshError
from ..mesh import PARAMETER_NAMES, PolygonMesh, corner_images

log = logging.getLogger(__name__)

VTK_EXT = (".vtu", ".vtk", ".vtp")
LABEL_EXT = (".npy", ".png", ".tif", ".tiff")


def _is_tyssue(path):
    import h5py

    try:
        with h5py.File(path, "r") as f:
            return "schema" not in f.attrs and all(
                k in f or f"{k}_df" in f for k in ("vert", "edge", "face"))
    except OSError:
        return False
VTK_POLYGON, VTK_TRIANGLE, VTK_QUAD = 7, 5, 9


def write_mesh(mesh: PolygonMesh, path, cell_data=None):
    """Write ``mesh`` (plus optional extra cell data) to ``path``; the format follows the suffix."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    cd = dict(mesh.cell_data)
    cd.update(cell_data or {})
    pts = np.column_stack([mesh.vertices, np.zeros(mesh.n_vertices)])
    if ext in (".vtu", ".vtk"):
        import pyvista as pv

        sides = np.diff(mesh.offsets)
        cells = np.insert(mesh.indices, mesh.offsets[:-1], sides)
        grid = pv.UnstructuredGrid(cells, np.full(mesh.n_cells, VTK_POLYGON, dtype=np.uint8),
                                   pts)
        for k, v in cd.items():
            grid.cell_data[k] = np.asarray(v)
        if mesh.periodic:
            grid.field_data["box"] = np.asarray(mesh.box, dtype=float)
            grid.field_data["images"] = np.asarray(mesh.images, dtype=np.int64)
        grid.save(path, binary=True)
        return path
    import meshio

    if mesh.periodic:
        log.warning("%s: the %s format cannot carry the periodic box; it is dropped", path, ext)
    # one block per run of consecutive cells with the same side count: the cell order survives
    sides = np.diff(mesh.offsets)
    cuts = np.concatenate([[0], np.flatnonzero(np.diff(sides)) + 1, [mesh.n_cells]])
    blocks, runs = [], []
    for lo, hi in zip(cuts[:-1], cuts[1:]):
        k = int(sides[lo])
        conn = mesh.indices[mesh.offsets[lo]:mesh.offsets[hi]].reshape(hi - lo, k)
        blocks.append(("triangle" if k == 3 else "quad" if k == 4 else "polygon", conn))
        runs.append((lo, hi))
    cdata = {k: [np.asarray(v)[lo:hi] for lo, hi in runs] for k, v in cd.items()}
    try:
        meshio.Mesh(pts, blocks, cell_data=cdata).write(path)
    except Exception as exc:  # meshio: format cannot hold polygons, unknown suffix, ...
        raise MeshError(f"{path}: cannot write this format ({type(exc).__name__}: {exc})") \
            from None
    return path


def read_mesh(path, box=None, validate=True) -> PolygonMesh:
    """Read a polygon mesh; see the module docstring for what is accepted."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise MeshError(f"{path}: no such file")
    if os.path.isdir(path):
        raise MeshError(f"{path}: is a directory, not a mesh file")
    if os.path.getsize(path) == 0:
        raise MeshError(f"{path}: the file is empty")
    ext = os.path.splitext(path)[1].lower()
    if ext in (".h5", ".hdf5"):
        from .results import read_results
        from .tyssue import read_tyssue

        if _is_tyssue(path):
            mesh = read_tyssue(path, box=box)
        else:
            mesh = read_results(path).mesh
            if box is not None:
                mesh = mesh.with_geometry(mesh.vertices, np.asarray(box, dtype=float))
    elif ext in LABEL_EXT:
        from .labels import labels_to_mesh, read_label_image

        if box is not None:
            raise MeshError(f"{path}: a label image is an open patch; it takes no box")
        mesh, info = labels_to_mesh(read_label_image(path))
    else:
        if ext in VTK_EXT:
            pts, cells, cd, fd = _read_vtk(path)
        else:
            pts, cells, cd, fd = _read_meshio(path)
        mesh = _build(path, pts, cells, cd, fd, box)
    if validate:
        try:
            mesh.validate()
        except MeshError as exc:
            raise MeshError(f"{path}: {exc}") from None
    return mesh


def _sniff_vtk(path, ext):
    with open(path, "rb") as fh:
        head = fh.read(256).lstrip()
        fh.seek(max(0, os.path.getsize(path) - 64))
        tail = fh.read().rstrip()
    if ext == ".vtk":
        if not head.startswith(b"# vtk DataFile"):
            raise MeshError(f"{path}: not a readable VTK file (no '# vtk DataFile' header)")
    elif not (head.startswith(b"<?xml") or head.startswith(b"<VTKFile")):
        raise MeshError(f"{path}: not a readable VTK XML file (no XML header)")
    elif not tail.endswith(b"</VTKFile>"):
        raise MeshError(f"{path}: not a readable VTK XML file (truncated: no closing "
                        "</VTKFile>)")


class _QuietVTK:
    """Keep VTK's own error printing off stderr; what it reported is kept in ``messages``
    (pyvista turns VTK errors into warnings) so that it can become a MeshError."""

    def __enter__(self):
        import warnings

        from vtkmodules.vtkCommonCore import vtkLogger, vtkObject

        self._warn = warnings.catch_warnings(record=True)
        self.messages = self._warn.__enter__()
        warnings.simplefilter("always")
        self._prev = vtkObject.GetGlobalWarningDisplay()
        vtkObject.GlobalWarningDisplayOff()
        self._verb = vtkLogger.GetCurrentVerbosityCutoff()
        vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_OFF)
        logging.getLogger("pyvista").disabled = True
        logging.getLogger().disabled = True
        return self

    def __exit__(self, *exc):
        from vtkmodules.vtkCommonCore import vtkLogger, vtkObject

        vtkObject.SetGlobalWarningDisplay(self._prev)
        vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_WARNING)
        logging.getLogger("pyvista").disabled = False
        logging.getLogger().disabled = False
        self._warn.__exit__(*exc)
        return False


def _read_vtk(path):
    import pyvista as pv

    ext = os.path.splitext(path)[1].lower()
    _sniff_vtk(path, ext)
    quiet = _QuietVTK()
    try:
        with quiet:
            grid = pv.read(path)
    except Exception as exc:  # VTK raises a zoo of types
        raise MeshError(f"{path}: not a readable VTK file ({type(exc).__name__}: "
                        f"{str(exc).strip().splitlines()[0] if str(exc).strip() else 'unknown'})"
                        ) from None
    errors = [str(w.message).strip() for w in quiet.messages if "rror" in str(w.message)]
    if errors:
        first = errors[0].splitlines()[-1].strip().strip('"')
        raise MeshError(f"{path}: not a readable VTK file (VTK: {first[:160]})")
    if ext == ".vtu":
        _check_declared_arrays(path, grid)
    if grid is None or not hasattr(grid, "points"):
        raise MeshError(f"{path}: not a readable VTK mesh")
    if hasattr(grid, "celltypes"):
        types = np.asarray(grid.celltypes)
        conn = np.asarray(grid.cell_connectivity)
        off = np.asarray(grid.cell_offsets if hasattr(type(grid), 'cell_offsets')
                         else grid.offset)
    else:  # PolyData
        faces = np.asarray(grid.faces) if grid.n_faces_strict else np.zeros(0, dtype=int)
        types, conn, off = _polydata_cells(faces)
    pts = np.asarray(grid.points, dtype=float)
    ok = np.isin(types, (VTK_POLYGON, VTK_TRIANGLE, VTK_QUAD))
    if len(types) == 0:
        raise MeshError(f"{path}: the file has no cells")
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        raise MeshError(f"{path}: cell {i} has VTK type {int(types[i])}, not a polygon, "
                        "triangle or quad")
    cells = (off, conn)
    cd = {k: np.asarray(grid.cell_data[k]) for k in grid.cell_data.keys()}
    fd = {k: np.asarray(grid.field_data[k]) for k in grid.field_data.keys()}
    return pts, cells, cd, fd


def _check_declared_arrays(path, grid):
    """Cell data arrays named in the XML header but not delivered by VTK were malformed (VTK
    drops an array of the wrong length silently)."""
    import re

    with open(path, "rb") as fh:
        head = fh.read(1 << 20).decode("latin-1")
    m = re.search(r"<CellData[^>]*>(.*?)</CellData>", head, re.S)
    if not m:
        return
    for tag, body in re.findall(r"(<DataArray[^>]*>)(.*?)</DataArray>", m.group(1), re.S):
        name = re.search(r'Name="([^"]+)"', tag)
        name = name.group(1) if name else "?"
        ncomp = re.search(r'NumberOfComponents="(\d+)"', tag)
        ncomp = int(ncomp.group(1)) if ncomp else 1
        ntup = re.search(r'NumberOfTuples="(\d+)"', tag)
        if ntup:
            n = int(ntup.group(1))
        elif 'format="ascii"' in tag:
            n = len(body.split()) // max(ncomp, 1)
        else:
            n = grid.n_cells
        if name not in grid.cell_data.keys() or n != grid.n_cells:
            raise MeshError(f"{path}: cell data '{name}' has {n} values for {grid.n_cells} "
                            "cells (one per cell expected)")


def _polydata_cells(faces):
    sizes, conn, i = [], [], 0
    while i < len(faces):
        k = int(faces[i])
        sizes.append(k)
        conn.append(faces[i + 1:i + 1 + k])
        i += k + 1
    off = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    conn = np.concatenate(conn) if conn else np.zeros(0, dtype=np.int64)
    return np.full(len(sizes), VTK_POLYGON), conn, off


def _read_meshio(path):
    import meshio

    try:
        m = meshio.read(path)
    except Exception as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise MeshError(f"{path}: not a readable mesh file ({msg})") from None
    conn, sizes, keep = [], [], []
    for bi, blk in enumerate(m.cells):
        if blk.type in ("triangle", "quad") or blk.type.startswith("polygon"):
            data = np.asarray(blk.data)
            if data.ndim != 2:
                raise MeshError(f"{path}: malformed {blk.type} cell block")
            conn.append(data.ravel())
            sizes.append(np.full(len(data), data.shape[1]))
            keep.append(bi)
        elif blk.type in ("vertex", "line"):
            continue
        else:
            raise MeshError(f"{path}: cells of type '{blk.type}' are not polygons")
    if not conn:
        raise MeshError(f"{path}: the file has no polygon cells")
    sizes = np.concatenate(sizes)
    off = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    cd = {}
    for name, arrs in m.cell_data.items():
        try:
            cd[name] = np.concatenate([np.asarray(arrs[bi]) for bi in keep])
        except (IndexError, ValueError):
            raise MeshError(f"{path}: cell data '{name}' does not match the cells") from None
    fd = {k: np.asarray(v) for k, v in m.field_data.items()}
    return np.asarray(m.points, dtype=float), (off, np.concatenate(conn).astype(np.int64)), cd, fd


def _build(path, pts, cells, cd, fd, box):
    off, conn = cells
    if pts.ndim != 2 or pts.shape[0] == 0:
        raise MeshError(f"{path}: the file has no points")
    if not np.isfinite(pts).all():
        i = int(np.flatnonzero(~np.isfinite(pts).all(axis=1))[0])
        raise MeshError(f"{path}: vertex {i} has a NaN or inf coordinate")
    if pts.shape[1] == 3:
        z = pts[:, 2]
        if np.ptp(z) > 1e-12 * max(1.0, float(np.abs(pts[:, :2]).max())):
            i = int(np.argmax(np.abs(z - z[0])))
            raise MeshError(f"{path}: points are not planar (vertex {i} has z = {z[i]:.6g}, "
                            f"vertex 0 has z = {z[0]:.6g}); polymech meshes are 2D")
    elif pts.shape[1] != 2:
        raise MeshError(f"{path}: points must have 2 or 3 coordinates")
    xy = np.ascontiguousarray(pts[:, :2])
    if len(conn) and (conn.min() < 0 or conn.max() >= len(xy)):
        raise MeshError(f"{path}: a cell refers to a vertex that does not exist")
    if box is None and "box" in fd:
        box = fd["box"]
    images = None
    if box is not None:
        box = np.asarray(box, dtype=float)
        if box.size != 4:
            raise MeshError(f"{path}: field data 'box' must have 4 entries (2x2), has {box.size}")
        box = box.reshape(2, 2)
        if not np.isfinite(box).all() or np.linalg.det(box) <= 0:
            raise MeshError(f"{path}: box has determinant {np.linalg.det(box):.6g} <= 0 or is not "
                            "finite")
        img = fd.get("images")
        if img is not None and np.asarray(img).size == 2 * len(conn):
            images = np.asarray(img, dtype=np.int64).reshape(-1, 2)
        else:
            images = _min_image(path, xy, off, conn, box)
    data = {}
    n_cells = len(off) - 1
    for name in PARAMETER_NAMES:
        if name in cd:
            v = np.asarray(cd[name], dtype=float).reshape(len(cd[name]), -1)
            if v.shape[1] != 1 or len(v) != n_cells:
                raise MeshError(f"{path}: cell data '{name}' has shape {np.shape(cd[name])}, "
                                f"expected ({n_cells},)")
            data[name] = v[:, 0]
    return PolygonMesh(xy, off, conn, images, box, data)


def _min_image(path, xy, off, conn, box):
    """Per-corner images unwrapping each cell side by the fractional minimum image."""
    s = np.linalg.solve(box.T, xy.T).T
    if (np.diff(off) < 1).any():
        raise MeshError(f"{path}: a cell has no corners")
    nxt = np.arange(1, len(conn) + 1)
    nxt[off[1:] - 1] = off[:-1]
    images, closure = corner_images(-np.rint(s[conn[nxt]] - s[conn]), off)
    bad = (closure != 0).any(axis=1)
    if bad.any():
        c = int(np.flatnonzero(bad)[0])
        raise MeshError(f"{path}: cell {c} wraps around the periodic box (a side longer than "
                        "half the box); store corner images or use a larger box")
    return images
