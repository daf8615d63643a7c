"""Read and write polygon meshes.

Reading (CONVENTIONS.md §4): ``.vtu``/``.vtk``/``.vtp`` through VTK itself (``vtkmodules``), which keeps cell
order and field data; every other meshio format through meshio; ``.h5`` is polymech's own
results file (:mod:`polymech.io.results`) or a tyssue dataset (:mod:`polymech.io.tyssue`);
``.npy``/``.png``/``.tif`` are label images (:mod:`polymech.io.labels`, pixel units). Cells may be polygons of mixed sizes, triangles
and quads; z must be 0 or constant. The mesh is periodic when the file carries field data
``box`` (2×2, rows the lattice vectors) or a box is passed; corner images come from field data
``images`` when present (polymech writes it), else each edge is unwrapped by the fractional
minimum image. Cell data ``K``, ``A0``, ``Gamma``, ``P0`` become per-cell parameters. Every
read mesh is validated; problems raise :class:`~polymech.errors.MeshError` naming them.

Writing (:func:`write_mesh`, :data:`MESH_OUT_EXT`): ``.vtu``/``.vtk`` through VTK (keeps the
box, images and cell data as field/cell data; meshio 5.3's VTK writers would drop field data);
``.ply`` and ``.obj`` by polymech itself, the box, corner images and cell data in ``polymech``
comment lines that :func:`read_mesh` reads back (other programs skip comments). Every written
file reads back to the same mesh; every other suffix is refused before any work
(:func:`check_mesh_output`). ``.hf5`` is a tyssue dataset.
"""

from __future__ import annotations

import logging
import os

import numpy as np

from ..box import to_fractional
from ..errors import MeshError
from ..mesh import PARAMETER_NAMES, PolygonMesh, corner_images
from ..mesh.validate import check_box
from .paths import check_output

log = logging.getLogger(__name__)

VTK_EXT = (".vtu", ".vtk", ".vtp")
LABEL_EXT = (".npy", ".png", ".tif", ".tiff")


#: mesh formats polymech writes (and reads back to the same mesh, box and corner images
#: included); every other ``-o`` suffix is refused before any work
MESH_OUT_EXT = (".vtu", ".vtk", ".ply", ".obj")
#: the comment lines that carry what PLY and OBJ cannot: ``polymech box``, ``polymech images``,
#: ``polymech cell_data NAME``
_TAG = "polymech"


def check_mesh_output(path):
    """Refuse a mesh output path before any work: an unsupported suffix, a missing folder."""
    return check_output(path, MESH_OUT_EXT, "a mesh file (-o)")


def write_mesh(mesh: PolygonMesh, path, cell_data=None):
    """Write ``mesh`` (plus optional extra cell data) to ``path``; the format follows the suffix
    (:data:`MESH_OUT_EXT`).

    ``.vtu``/``.vtk`` go through VTK, with field data ``box`` and ``images`` and the cell data
    as cell arrays. ``.ply`` (ASCII) and ``.obj`` are written by polymech: the polygons in cell
    order, and comment lines ``polymech box a1x a1y a2x a2y``, ``polymech images ...`` (per
    corner) and ``polymech cell_data NAME ...`` (17 significant digits), which
    :func:`read_mesh` reads back — other tools skip them. Returns the path."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in MESH_OUT_EXT:
        raise MeshError(f"{path}: cannot write '{ext}' meshes (write {', '.join(MESH_OUT_EXT)})")
    cd = dict(mesh.cell_data)
    cd.update(cell_data or {})
    for k, v in cd.items():
        if np.shape(v) != (mesh.n_cells,):
            raise MeshError(f"cell data '{k}' has shape {np.shape(v)}, expected "
                            f"({mesh.n_cells},)")
    pts = np.column_stack([mesh.vertices, np.zeros(mesh.n_vertices)])
    if ext in (".vtu", ".vtk"):
        from .vtk_io import unstructured_grid, write_vtk_grid

        fd = {}
        if mesh.periodic:
            fd = {"box": np.asarray(mesh.box, dtype=float),
                  "images": np.asarray(mesh.images, dtype=np.int64)}
        write_vtk_grid(unstructured_grid(pts, mesh.offsets, mesh.indices, cd, None, fd), path)
        return path
    lead = "comment" if ext == ".ply" else "#"
    extra = [f"{lead} {_TAG} mesh {mesh.n_vertices} {mesh.n_cells}"]
    if mesh.periodic:
        extra.append(f"{lead} {_TAG} box " + _fmt(np.asarray(mesh.box).ravel()))
        extra.append(f"{lead} {_TAG} images " + " ".join(map(str, mesh.images.ravel())))
    for k, v in cd.items():
        if not k.isidentifier():
            continue
        extra.append(f"{lead} {_TAG} cell_data {k} " + _fmt(np.asarray(v, dtype=float)))
    sides = np.diff(mesh.offsets)
    faces = _face_lines(mesh.indices + (1 if ext == ".obj" else 0), sides,
                        prefix="f " if ext == ".obj" else None)
    verts = _rows(pts, "v " if ext == ".obj" else "")
    if ext == ".ply":
        head = ["ply", "format ascii 1.0", *extra, f"element vertex {mesh.n_vertices}",
                "property double x", "property double y", "property double z",
                f"element face {mesh.n_cells}",
                f"property list {'uchar' if sides.max() < 256 else 'int'} int vertex_indices",
                "end_header"]
    else:
        head = ["# written by polymech", *extra]
    from .results import atomic_path

    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="ascii") as f:
            f.write("\n".join(head) + "\n" + verts + "\n" + faces + "\n")
    return path


def _fmt(a) -> str:
    """Floats with 17 significant digits (exact round trip), space separated."""
    return " ".join(np.char.mod("%.17g", np.asarray(a, dtype=float).ravel()))


def _rows(pts, prefix) -> str:
    """One line per point, ``prefix x y z`` (17 significant digits)."""
    body = np.char.mod("%.17g", pts)
    lines = np.char.add(np.char.add(np.char.add(body[:, 0], " "), np.char.add(body[:, 1], " ")),
                        body[:, 2])
    return "\n".join(np.char.add(prefix, lines).tolist())


def _face_lines(idx, sides, prefix=None) -> str:
    """One line per cell: PLY ``k i0 … ik-1`` or OBJ ``f i0 … ik-1`` (no loop over cells)."""
    tok = np.char.mod("%d", idx).astype(object)
    starts = np.concatenate([[0], np.cumsum(sides)[:-1]])
    sep = np.full(len(idx), " ", dtype=object)
    sep[starts] = (np.char.mod("%d ", sides) if prefix is None
                   else np.full(len(sides), prefix)).astype(object)
    sep[starts[1:]] = "\n" + sep[starts[1:]]
    return "".join((sep + tok).tolist())


def _read_extras(path, ext) -> tuple[dict, dict]:
    """The ``polymech`` comment lines of a PLY (header) or OBJ file polymech wrote: (field data
    {box, images}, cell data {name: array})."""
    import re

    try:
        with open(path, "rb") as f:
            raw = f.read()
    except OSError:
        return {}, {}
    if ext == ".ply":
        end = raw.find(b"end_header")
        raw = raw[:end if end >= 0 else 0]
    text = raw.decode("latin-1")
    lead = "comment" if ext == ".ply" else "#"
    fd, cd = {}, {}
    for kind, rest in re.findall(rf"^{lead} {_TAG} (box|images|cell_data) ?(.*?)\r?$", text, re.M):
        try:
            if kind == "box":
                fd["box"] = np.array(rest.split(), dtype=float)
            elif kind == "images":
                fd["images"] = np.array(rest.split(), dtype=np.int64)
            else:
                name, _, vals = rest.partition(" ")
                cd[name] = np.array(vals.split(), dtype=float)
        except ValueError:
            raise MeshError(f"{path}: a '{_TAG} {kind}' comment line is malformed") from None
    return fd, cd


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
    if ext in (".h5", ".hdf5", ".hf5"):
        from .results import read_results
        from .tyssue import is_tyssue, read_tyssue

        if ext == ".hf5" or is_tyssue(path):
            mesh = read_tyssue(path, box=box)
        else:
            mesh = read_results(path).mesh
            if box is not None:
                mesh = mesh.with_geometry(mesh.vertices, np.asarray(box, dtype=float))
    elif ext in LABEL_EXT:
        from .labels import image_to_mesh, read_label_image

        if box is not None:
            raise MeshError(f"{path}: a label image is an open patch; it takes no box")
        mesh, info = image_to_mesh(read_label_image(path), name=path)  # pixel units
    else:
        if ext in VTK_EXT:
            from .vtk_io import read_vtk

            pts, cells, cd, fd = read_vtk(path)
        else:
            pts, cells, cd, fd = _read_meshio(path)
            if ext in (".ply", ".obj"):  # what polymech wrote in comments (write_mesh)
                efd, ecd = _read_extras(path, ext)
                fd.update(efd)
                cd.update({k: v for k, v in ecd.items() if len(v) == len(cells[0]) - 1})
        mesh = _build(path, pts, cells, cd, fd, box)
    if validate:
        try:
            mesh.validate()
        except MeshError as exc:
            raise MeshError(f"{path}: {exc}") from None
    return mesh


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
        try:
            box = check_box(box.reshape(2, 2), scale=float(np.ptp(xy, axis=0).max()))
        except MeshError as exc:
            raise MeshError(f"{path}: {exc}") from None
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
    s = to_fractional(xy, box)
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
