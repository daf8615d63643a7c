"""ParaView-ready VTK export of a result (CONVENTIONS.md §4, "VTK export").

:func:`export_vtk` writes a results file (or a :class:`~polymech.response.ModuliResult`) as

* ``.vtu`` — VTK XML unstructured grid (binary, zlib), one state;
* ``.vtkhdf`` — VTKHDF 1.0 (one state; ParaView 5.11 opens it with its "VTKHDF reader",
  ParaView ≥ 5.12 and VTK ≥ 9.2 by suffix); a series (a sweep file, or ``series="modes"``)
  becomes a *temporal* VTKHDF 2.x file written by VTK's own ``vtkHDFWriter``
  (readable by VTK ≥ 9.3 / ParaView ≥ 5.12);
* ``.pvd`` — a ParaView collection: ``OUT.pvd`` plus one ``.vtu`` per step in the folder
  ``OUT/`` (a sweep file: one step per point; one result: one step per non-affine mode, each
  with the extra point vector ``u`` = that mode's field, so "Warp By Vector" on ``u`` and the
  time slider walk through the modes). :func:`export_series` writes any list of results
  (e.g. the states of a user's own strain ramp) the same way.

What a state carries:

* point data — the non-affine fields per unit strain ``u_xx``, ``u_yy``, ``u_xy``,
  ``u_shear``, ``u_bulk``, ``u_uniaxial`` as 3-component vectors (z = 0, as Glyph and Warp
  By Vector need), ``displacement`` from the input mesh to the relaxed state when the input
  mesh is known (``/input_mesh``; the box deformation plus the minimum-image vertex motion),
  and ``vertex_id``;
* cell data — ``area``, ``perimeter``, ``shape_index``, ``pressure``, ``tension``,
  ``stress`` (9 components, the virial cell stress of :mod:`polymech.io.cell_fields`),
  ``energy``, ``n_sides``, ``K``, ``A0``, ``Gamma``, ``P0``, ``cell_id`` (and ``tile``);
* field data — ``box``, ``p0``, ``r``, ``status`` (and ``message``), ``status_code``,
  ``C_affine``, ``C_relaxed``, ``G``, ``K``, ``Y``, ``nu``, ``G_xy`` (relaxed) and
  ``*_affine``, ``energy``, ``max_force``, ``tissue_stress``, ``n_t1``, ``n_t2``,
  ``n_zero_modes``, ``n_negative_modes``. Texts (``status``, ``message``, a series' ``mode`` /
  ``point``) are 8-bit character arrays of their UTF-8 bytes (:func:`decode_text`), not VTK
  string arrays, which meshio cannot read; ``status_code`` indexes :data:`STATUS_CODES` (0 = ok).

Periodic meshes are written **unwrapped**: every cell is drawn whole from its own corners
(``vertices[indices] + images @ box``), shifted by a lattice vector so that its centroid lies
in the box; a vertex gets one point per distinct image its cells need. ``tile=(NX, NY)``
repeats the periodic cell for viewing.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field
from xml.sax.saxutils import quoteattr

import numpy as np

from ..box import to_fractional
from ..errors import PolymechError
from ..status import Status
from .cell_fields import cell_fields, voigt_to_tensor9
from .results import atomic_path

log = logging.getLogger(__name__)

#: suffixes :func:`export_vtk` writes
EXPORT_EXT = (".vtu", ".vtkhdf", ".pvd")
#: non-affine field keys of a result → point data names
MODE_KEYS = ("xx", "yy", "xy", "shear", "bulk", "uniaxial")
#: cell fields exported, in order (parameters follow)
CELL_NAMES = ("area", "perimeter", "shape_index", "pressure", "tension", "stress", "energy",
              "n_sides")
PARAMETER_NAMES = ("K", "A0", "Gamma", "P0")
VTK_POLYGON = 7
#: field data ``status_code`` is the index of the status in this list
STATUS_CODES = [str(s) for s in Status]


@dataclass
class GridArrays:
    """One state as plain arrays, ready for any VTK writer.

    Attributes
    ----------
    points : ndarray (P, 3)
    offsets : int ndarray (N+1,)
        CSR offsets of the N written cells (N = C × tiles).
    connectivity : int ndarray (nnz × tiles,)
    point_data, cell_data : dict name → ndarray (P, ...) / (N, ...)
    field_data : dict name → ndarray or str
    point_vertex : int ndarray (P,)
        The mesh vertex of every point.
    """

    points: np.ndarray
    offsets: np.ndarray
    connectivity: np.ndarray
    point_data: dict = field(default_factory=dict)
    cell_data: dict = field(default_factory=dict)
    field_data: dict = field(default_factory=dict)
    point_vertex: np.ndarray | None = None

    def names(self) -> dict:
        """Available array names by kind."""
        return {"point": list(self.point_data), "cell": list(self.cell_data),
                "field": list(self.field_data)}


# ---------------------------------------------------------------------- sources
def load_results(src, point=None):
    """``[(label, result)]`` from a results path, a sweep file (one per point), a result, or
    a list of results. Raises :class:`~polymech.errors.PolymechError` for a path that is not
    a results file (a mesh file, a truncated file, ...)."""
    if isinstance(src, (str, os.PathLike)):
        return _load_path(os.fspath(src), point)
    if isinstance(src, (list, tuple)):
        return [(str(i), r) for i, r in enumerate(src)]
    return [("0", src)]


def _load_path(path, point):
    from .results import SCHEMA, SCHEMAS, read_points, read_results

    if not os.path.exists(path):
        raise PolymechError(f"{path}: no such file")
    if os.path.isdir(path):
        raise PolymechError(f"{path}: is a directory, not a results file")
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".h5", ".hdf5"):
        raise PolymechError(f"{path}: a {ext or 'suffix-less'} file is not a results file; "
                            "export takes the HDF5 results of `polymech moduli MESH -o "
                            "RESULTS.h5`")
    import h5py

    try:
        with h5py.File(path, "r") as f:
            schema = f.attrs.get("schema")
            schema = schema.decode() if isinstance(schema, bytes) else schema
            sweep = "points" in f and "mesh" not in f
    except OSError:
        raise PolymechError(f"{path}: not a readable HDF5 file (truncated or not HDF5)") \
            from None
    if schema not in SCHEMAS:
        raise PolymechError(f"{path}: not a polymech results file (a mesh or other HDF5 "
                            "file); export takes the results of `polymech moduli -o`")
    sweep = sweep or schema != SCHEMA
    if not sweep:
        return [("0", read_results(path))]
    pts = read_points(path)
    if point is not None:
        key = str(point)
        if key not in pts:
            raise PolymechError(f"{path}: no sweep point {key!r} (points: "
                                f"{', '.join(pts) or 'none'})")
        return [(key, pts[key])]
    if not pts:
        raise PolymechError(f"{path}: the sweep file has no completed points")
    return list(pts.items())


# ---------------------------------------------------------------------- geometry
def unwrapped_cells(mesh, tile=None):
    """Points and cells of the unwrapped (and tiled) mesh.

    Returns
    -------
    points : ndarray (P, 2)
    offsets : int ndarray (C·T + 1,)
    connectivity : int ndarray (nnz·T,)
    point_vertex : int ndarray (P,)
    point_image : int ndarray (P, 2)
        Lattice image of every point: it sits at ``vertices[point_vertex] + point_image @
        box`` (zeros for an open patch).
    cell_id : int ndarray (C·T,)
    tile_id : int ndarray (C·T,)
    """
    nx, ny = _tile(tile, mesh)
    C = mesh.n_cells
    counts = np.diff(mesh.offsets)
    cell_of = np.repeat(np.arange(C), counts)
    if mesh.periodic:
        shift = np.floor(to_fractional(mesh.cell_centroids(), mesh.box)).astype(np.int64)
        img = mesh.images - shift[cell_of]
    else:
        img = np.zeros_like(mesh.images)
    R = int(np.abs(img).max(initial=0)) + 1
    W = 2 * R + 1
    key = (mesh.indices * W + (img[:, 0] + R)) * W + (img[:, 1] + R)
    uniq, first, conn = np.unique(key, return_index=True, return_inverse=True)
    pv = mesh.indices[first]
    pimg = img[first]
    P = len(pv)
    T = nx * ny
    if T > 1:
        ij = np.array([(i, j) for j in range(ny) for i in range(nx)], dtype=np.int64)
        pimg = (pimg[None, :, :] + ij[:, None, :]).reshape(-1, 2)
        conn = (conn[None, :] + P * np.arange(T)[:, None]).ravel()
        pv = np.tile(pv, T)
    pts = mesh.vertices[pv].copy()
    if mesh.periodic:
        pts += pimg.astype(float) @ mesh.box
    nnz = len(mesh.indices)
    offsets = np.concatenate([[0], (mesh.offsets[1:][None, :] + nnz * np.arange(T)[:, None])
                              .ravel()])
    cell_id = np.tile(np.arange(C), T)
    tile_id = np.repeat(np.arange(T), C)
    return (pts, offsets.astype(np.int64), conn.astype(np.int64), pv, pimg, cell_id,
            tile_id)


def _tile(tile, mesh):
    if tile is None:
        return 1, 1
    try:
        nx, ny = (int(t) for t in tile)
    except (TypeError, ValueError):
        raise PolymechError(f"tile must be two integers NX NY, got {tile!r}") from None
    if nx < 1 or ny < 1:
        raise PolymechError(f"tile counts must be >= 1, got {nx} {ny}")
    if (nx, ny) != (1, 1) and not mesh.periodic:
        raise PolymechError("--tile needs a periodic mesh (this one is an open patch)")
    return nx, ny


def input_displacement(result):
    """Displacement (V, 2) of every vertex from its input vertex to the relaxed state, or None
    when the input mesh is unknown. After T2 removals or dissolved two-fold vertices the
    relaxation's ``vertex_ids`` say which input vertex each one is (a T2's kept vertex moves
    to the triangle's centroid); without them (older files) only equal vertex counts give a
    field. The image of vertex v at lattice image n moves by this plus n (box_rel − box_in).

    Periodic: each relaxed vertex is matched to the image of its input vertex that the box
    change F (box_rel = box_in Fᵀ) carries nearest to it (the minimum image of x_rel − F x_in
    in the relaxed box); the displacement includes any rigid translation of the tissue."""
    m0 = getattr(result, "input_mesh", None)
    m1 = result.mesh
    if m0 is None:
        return None
    relax = getattr(result, "relax", None)
    ids = getattr(relax, "vertex_ids", None)
    if ids is not None and len(ids) == m1.n_vertices and (
            len(ids) == 0 or (0 <= int(np.min(ids)) and int(np.max(ids)) < m0.n_vertices)):
        x0 = m0.vertices[np.asarray(ids, dtype=np.int64)]  # the input vertex of each one
    elif m0.n_vertices == m1.n_vertices:
        x0 = m0.vertices
    else:
        log.info("input mesh has %d vertices, the state %d and no vertex ids: no displacement "
                 "exported", m0.n_vertices, m1.n_vertices)
        return None
    if m0.periodic != m1.periodic:
        return None
    if not m1.periodic:
        return m1.vertices - x0
    Ft = np.linalg.solve(m0.box, m1.box)  # box_rel = box_in Fᵀ
    # the stored relaxed vertex is the image n of the affinely carried input vertex nearest
    # to it: it came from x_in + n box_in
    n = np.round(to_fractional(m1.vertices - x0 @ Ft, m1.box))
    return m1.vertices - x0 - n @ m0.box


def uniform_p0_r(result):
    """(p0, r) of a result: its model's meta, else the dimensionless p0 = P0/√A0 and
    r = Γ/(K A0) when every cell has the same parameters; (None, None) otherwise."""
    meta = dict(getattr(result, "meta", {}) or {})
    model = getattr(result, "model", None)
    if model is not None:
        meta = {**model.meta, **meta}
    if meta.get("p0") is not None and meta.get("r") is not None:
        return float(meta["p0"]), float(meta["r"])
    params = _parameters(result)
    try:
        vals = {k: np.asarray(params[k], dtype=float) for k in PARAMETER_NAMES}
    except KeyError:
        return None, None
    if not all(len(v) and np.all(v == v[0]) for v in vals.values()):
        return None, None
    K, A0, G, P0 = (float(vals[k][0]) for k in PARAMETER_NAMES)
    if K <= 0 or A0 <= 0:
        return None, None
    return P0 / np.sqrt(A0), G / (K * A0)


def _parameters(result):
    model = getattr(result, "model", None)
    if model is not None:
        return model.cell_parameters()
    return {k: v for k, v in (getattr(result, "parameters", {}) or {}).items()
            if k in PARAMETER_NAMES}


# ---------------------------------------------------------------------- arrays of a state
def _vec3(a):
    a = np.asarray(a, dtype=float)
    return np.column_stack([a, np.zeros(len(a))])


def grid_arrays(result, tile=None, fields=None) -> GridArrays:
    """The arrays of one result (see the module docstring), tiled ``tile = (NX, NY)``.

    ``fields`` restricts the point and cell data to these names (``cell_id``,
    ``vertex_id`` and the field data are always written); an unknown name raises
    :class:`~polymech.errors.PolymechError` listing the available ones.
    """
    mesh = result.mesh
    pts, offsets, conn, pvert, pimg, cell_id, tile_id = unwrapped_cells(mesh, tile)
    C = mesh.n_cells
    pdata = {}
    for k in MODE_KEYS:
        if k in result.fields:
            pdata[f"u_{k}"] = _vec3(result.fields[k])[pvert]
    for k, v in result.fields.items():  # any other mode a result carries
        if k not in MODE_KEYS:
            pdata[f"u_{k}"] = _vec3(v)[pvert]
    disp = input_displacement(result)
    if disp is not None:
        d = disp[pvert]
        if mesh.periodic:  # an image point moves with its image of the box
            d = d + pimg.astype(float) @ (mesh.box - result.input_mesh.box)
        pdata["displacement"] = _vec3(d)
    model = getattr(result, "model", None)
    if model is not None:
        cf = cell_fields(model, mesh)
    else:
        log.warning("no model for this result (a user-defined term?): exporting geometric "
                     "cell fields and stored parameters only")
        A, P = mesh.cell_areas(), mesh.cell_perimeters()
        cf = {"area": np.array(A), "perimeter": P, "shape_index": P / np.sqrt(A),
              "n_sides": np.diff(mesh.offsets).astype(np.int64), **_parameters(result)}
    cdata = {}
    for k in CELL_NAMES:
        if k in cf:
            v = voigt_to_tensor9(cf[k]) if k == "stress" else cf[k]
            cdata[k] = np.asarray(v)[cell_id]
    for k in PARAMETER_NAMES:
        if k in cf and np.shape(cf[k]) == (C,):
            cdata[k] = np.asarray(cf[k], dtype=float)[cell_id]
    if fields is not None:
        wanted = list(fields)
        known = set(pdata) | set(cdata)
        bad = [f for f in wanted if f not in known]
        if bad:
            raise PolymechError(f"unknown field {bad[0]!r} (point fields: "
                                f"{', '.join(pdata) or 'none'}; cell fields: "
                                f"{', '.join(cdata)})")
        pdata = {k: v for k, v in pdata.items() if k in wanted}
        cdata = {k: v for k, v in cdata.items() if k in wanted}
    pdata["vertex_id"] = pvert.astype(np.int64)
    cdata["cell_id"] = cell_id.astype(np.int64)
    if tile is not None and tuple(int(t) for t in tile) != (1, 1):
        cdata["tile"] = tile_id.astype(np.int64)
    return GridArrays(np.column_stack([pts, np.zeros(len(pts))]), offsets, conn, pdata,
                      cdata, _field_data(result, tile), pvert)


def text_array(s) -> np.ndarray:
    """A string as an 8-bit character array (UTF-8 bytes): VTK string arrays would make the
    .vtu unreadable to meshio. :func:`decode_text` reverses it."""
    return np.frombuffer(str(s).encode("utf-8"), dtype=np.uint8).copy()


def decode_text(a) -> str:
    """The string of a :func:`text_array` (any integer array of byte values)."""
    return bytes(np.asarray(a, dtype=np.uint8).ravel()).decode("utf-8", "replace")


def _field_data(result, tile):
    mesh = result.mesh
    fd = {}
    if mesh.periodic:
        fd["box"] = np.asarray(mesh.box, dtype=float)
    if tile is not None:
        fd["tile"] = np.asarray(tuple(int(t) for t in tile), dtype=np.int64)
    p0, r = uniform_p0_r(result)
    if p0 is not None:
        fd["p0"] = np.array([p0])
        fd["r"] = np.array([r])
    fd["status"] = text_array(str(result.status))
    fd["status_code"] = np.array([STATUS_CODES.index(str(result.status))], dtype=np.int64) \
        if str(result.status) in STATUS_CODES else np.array([-1], dtype=np.int64)
    if result.message:
        fd["message"] = text_array(str(result.message))
    fd["C_affine"] = np.asarray(result.affine.C, dtype=float)
    fd["C_relaxed"] = np.asarray(result.relaxed.C, dtype=float)
    for name, suffix in (("relaxed", ""), ("affine", "_affine")):
        m = getattr(result, name)
        for k in ("G", "K", "Y", "nu", "G_xy"):
            fd[k + suffix] = np.array([float(getattr(m, k))])
    fd["energy"] = np.array([float(result.energy)])
    fd["max_force"] = np.array([float(result.max_force)])
    if result.stress is not None:
        fd["tissue_stress"] = np.asarray(result.stress, dtype=float)
    for k in ("n_t1", "n_t2", "n_zero_modes", "n_negative_modes"):
        v = getattr(result, k, None)
        if v is not None:
            fd[k] = np.array([int(v)], dtype=np.int64)
    return fd


# ---------------------------------------------------------------------- writers
def to_vtk(arrays: GridArrays):
    """A ``vtkUnstructuredGrid`` of polygons from :class:`GridArrays`."""
    from .vtk_io import unstructured_grid

    return unstructured_grid(arrays.points, arrays.offsets, arrays.connectivity,
                             arrays.cell_data, arrays.point_data, arrays.field_data)


def write_vtu(arrays: GridArrays, path):
    """One state as VTK XML (.vtu), atomically."""
    from .vtk_io import write_vtk_grid

    grid = to_vtk(arrays)
    with atomic_path(path) as tmp:
        write_vtk_grid(grid, tmp)
    return os.fspath(path)


def _h5_array(g, name, v):
    import h5py

    if isinstance(v, str) or (isinstance(v, np.ndarray) and v.dtype.kind in "US"):
        # variable-length ASCII, as VTK's own writer stores strings (ParaView 5.11 cannot
        # convert UTF-8 ones)
        vals = [str(x).encode("ascii", "backslashreplace") for x in np.atleast_1d(v)]
        g.create_dataset(name, data=np.array(vals, dtype=object),
                         dtype=h5py.string_dtype("ascii"))
        return
    a = np.ascontiguousarray(v)
    if a.ndim == 0:
        a = a.reshape(1)
    g.create_dataset(name, data=a)


def write_vtkhdf(arrays: GridArrays, path):
    """One state as VTKHDF 1.0 (an ``UnstructuredGrid``; h5py), atomically."""
    import h5py

    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            g = f.create_group("VTKHDF")
            g.attrs["Version"] = np.array([1, 0], dtype=np.int64)
            g.attrs.create("Type", np.bytes_("UnstructuredGrid"))
            nc = len(arrays.offsets) - 1
            g.create_dataset("NumberOfPoints", data=np.array([len(arrays.points)], np.int64))
            g.create_dataset("NumberOfCells", data=np.array([nc], np.int64))
            g.create_dataset("NumberOfConnectivityIds",
                             data=np.array([len(arrays.connectivity)], np.int64))
            g.create_dataset("Points", data=np.asarray(arrays.points, dtype=float))
            g.create_dataset("Offsets", data=np.asarray(arrays.offsets, dtype=np.int64))
            g.create_dataset("Connectivity", data=np.asarray(arrays.connectivity, np.int64))
            g.create_dataset("Types", data=np.full(nc, VTK_POLYGON, dtype=np.uint8))
            for group, data in (("PointData", arrays.point_data),
                                ("CellData", arrays.cell_data),
                                ("FieldData", arrays.field_data)):
                sub = g.create_group(group)
                for k, v in data.items():
                    _h5_array(sub, k, v)
    return os.fspath(path)


def write_pvd(steps, path):
    """A ParaView collection: ``path`` (.pvd) and one .vtu per step in the folder named like
    it (without the suffix). ``steps`` is a list of (time, :class:`GridArrays`)."""
    path = os.fspath(path)
    stem = os.path.splitext(os.path.basename(path))[0]
    folder = os.path.splitext(path)[0]
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise PolymechError(f"{folder}: exists and is not a folder (the .pvd's steps go "
                            "there)")
    os.makedirs(folder, exist_ok=True)
    names = []
    for k, (_, arr) in enumerate(steps):
        name = f"{stem}_{k}.vtu"
        write_vtu(arr, os.path.join(folder, name))
        names.append(name)
    for old in os.listdir(folder):  # steps of an earlier, longer series
        if old.startswith(f"{stem}_") and old.endswith(".vtu") and old not in names:
            os.remove(os.path.join(folder, old))
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
             "  <Collection>"]
    for (t, _), name in zip(steps, names):
        ref = quoteattr(f"{stem}/{name}")
        lines.append(f'    <DataSet timestep="{float(t)!r}" group="" part="0" file={ref}/>')
    lines += ["  </Collection>", "</VTKFile>", ""]
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write("\n".join(lines))
    return path


def write_vtkhdf_series(steps, path):
    """A temporal VTKHDF file (format 2.x, VTK's ``vtkHDFWriter``): one time step per
    (time, :class:`GridArrays`) of ``steps``; meshes may differ between steps."""
    from vtkmodules.util.vtkAlgorithm import VTKPythonAlgorithmBase
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline as SDDP
    from vtkmodules.vtkIOHDF import vtkHDFWriter

    from .vtk_io import QuietVTK

    times = [float(t) for t, _ in steps]
    grids = [to_vtk(a) for _, a in steps]

    class _Series(VTKPythonAlgorithmBase):
        def __init__(self):
            super().__init__(nInputPorts=0, nOutputPorts=1, outputType="vtkUnstructuredGrid")

        def RequestInformation(self, request, inInfo, outInfo):
            info = outInfo.GetInformationObject(0)
            info.Set(SDDP.TIME_STEPS(), times, len(times))
            info.Set(SDDP.TIME_RANGE(), [times[0], times[-1]], 2)
            return 1

        def RequestData(self, request, inInfo, outInfo):
            info = outInfo.GetInformationObject(0)
            t = info.Get(SDDP.UPDATE_TIME_STEP()) if info.Has(SDDP.UPDATE_TIME_STEP()) \
                else times[0]
            k = int(np.argmin(np.abs(np.asarray(times) - t)))
            self.GetOutputData(outInfo, 0).ShallowCopy(grids[k])
            return 1

    src = _Series()
    with atomic_path(path) as tmp:
        quiet = QuietVTK()
        with quiet:
            w = vtkHDFWriter()
            w.SetInputConnection(src.GetOutputPort())
            w.SetWriteAllTimeSteps(True)
            w.SetFileName(tmp)
            ok = w.Write()
        if not ok or quiet.errors():
            msg = quiet.errors()[0].splitlines()[-1] if quiet.errors() else "write failed"
            raise OSError(f"VTK could not write {path}: {msg}")
    return os.fspath(path)


# ---------------------------------------------------------------------- the entry points
def check_export_output(path):
    """Refuse an export path before any work (suffix, folder, permissions)."""
    from .paths import check_output

    if path is None:
        raise PolymechError("no output file (-o OUT.vtu | OUT.vtkhdf | OUT.pvd)")
    return check_output(path, EXPORT_EXT, "the VTK export (-o)")


def _mode_steps(result, tile, fields):
    base = grid_arrays(result, tile, fields)
    steps = []
    for i, k in enumerate(m for m in MODE_KEYS if m in result.fields):
        arr = GridArrays(base.points, base.offsets, base.connectivity, dict(base.point_data),
                         base.cell_data, dict(base.field_data), base.point_vertex)
        arr.point_data["u"] = _vec3(result.fields[k])[base.point_vertex]
        arr.field_data["mode"] = text_array(k)
        steps.append((float(i), arr))
    if not steps:
        raise PolymechError("the result has no non-affine fields (a collapsed state?): "
                            "nothing to step through; export it to .vtu")
    return steps


def export_vtk(result_or_path, out, tile=None, fields=None, series=None, point=None):
    """Export a result to ``out`` (.vtu, .vtkhdf or .pvd); see the module docstring.

    Parameters
    ----------
    result_or_path : ModuliResult, list of results, or path of a results / sweep file
    out : str or Path
    tile : (int, int), optional
        Repeat the periodic cell NX × NY times.
    fields : sequence of str, optional
        Only these point / cell arrays (default all).
    series : {None, "modes", "points"}
        What a series holds: ``"points"`` one step per result (the default for a sweep
        file or a list), ``"modes"`` one step per non-affine mode of one result (the
        default for a single result written to .pvd). A .vtu holds one state.
    point : str or int, optional
        One sweep point (its key under ``/points``).

    Returns
    -------
    list of str
        The files written (the .pvd first, then its steps).
    """
    out = os.fspath(out)
    check_export_output(out)
    items = load_results(result_or_path, point)
    try:
        return _export(items, out, tile, fields, series)
    except OSError as exc:
        raise PolymechError(f"{out}: cannot write ({exc.strerror or exc})") from None


def _export(items, out, tile, fields, series):
    ext = os.path.splitext(out)[1].lower()
    if series is None:
        series = "points" if len(items) > 1 else ("modes" if ext == ".pvd" else None)
    if series not in (None, "modes", "points"):
        raise PolymechError(f"unknown series {series!r} (choose modes or points)")
    if series == "modes" and len(items) > 1:
        raise PolymechError("series='modes' needs one result (pick a sweep point)")
    if ext == ".vtu" and (series is not None or len(items) > 1):
        raise PolymechError(f"{out}: a .vtu holds one state; this is a series of "
                            f"{len(items)} results: write .pvd or .vtkhdf, or pick a point")
    if series is None:
        arr = grid_arrays(items[0][1], tile, fields)
        write = write_vtu if ext == ".vtu" else write_vtkhdf
        return [write(arr, out)]
    if series == "modes":
        steps = _mode_steps(items[0][1], tile, fields)
    else:
        steps = []
        for i, (label, res) in enumerate(items):
            arr = grid_arrays(res, tile, fields)
            arr.field_data["point"] = text_array(label)
            for k, v in (getattr(res, "attrs", {}) or {}).items():
                if isinstance(v, (int, float, np.integer, np.floating)) and \
                        not isinstance(v, bool):
                    arr.field_data[f"point_{k}"] = np.array([v])
            steps.append((float(i), arr))
    if ext == ".pvd":
        written = write_pvd(steps, out)
        folder = os.path.splitext(out)[0]
        stem = os.path.basename(folder)
        return [written] + [os.path.join(folder, f"{stem}_{k}.vtu") for k in range(len(steps))]
    return [write_vtkhdf_series(steps, out)]


def export_series(results, out, times=None, tile=None, fields=None):
    """A list of results as one series (.pvd or temporal .vtkhdf), step k at ``times[k]``
    (default k): e.g. the states of a strain ramp the caller computed."""
    out = os.fspath(out)
    check_export_output(out)
    ext = os.path.splitext(out)[1].lower()
    if ext == ".vtu":
        raise PolymechError(f"{out}: a series needs .pvd or .vtkhdf")
    results = list(results)
    if not results:
        raise PolymechError("export_series: no results")
    times = list(range(len(results))) if times is None else [float(t) for t in times]
    if len(times) != len(results):
        raise PolymechError(f"export_series: {len(times)} times for {len(results)} results")
    steps = [(t, grid_arrays(r, tile, fields)) for t, r in zip(times, results)]
    try:
        if ext == ".pvd":
            return [write_pvd(steps, out)]
        return [write_vtkhdf_series(steps, out)]
    except OSError as exc:
        raise PolymechError(f"{out}: cannot write ({exc.strerror or exc})") from None
