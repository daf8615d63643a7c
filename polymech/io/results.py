"""The HDF5 results file (schema ``polymech-results``, version 1; CONVENTIONS.md §4).

Layout::

    /                 attrs: schema, schema_version, polymech_version, created, command
    /mesh             vertices (V,2), offsets (C+1,), indices (nnz,), images (nnz,2), box (2,2)
                      — the final (relaxed) state; box absent for open meshes
    /parameters       K, A0, Gamma, P0 (C,) [, Lambda (E,)]; attrs p0, r when uniform
    /state            attrs: energy, area, max_force, stress (3,), n_zero_modes,
                      n_negative_modes, n_t1, status, message
    /moduli/affine    C (3,3); attrs G, K, Y, nu, G_xy
    /moduli/relaxed   C (3,3); attrs G, K, Y, nu, G_xy
    /fields/nonaffine xx, yy, xy (V,2): u_k per unit strain
    /diagnostics      attrs: solver, method, null_fraction (3,), residual (3,), tau;
                      /diagnostics/timings attrs: stage → seconds

Attributes that are unknown (None) are omitted, never written as a sentinel.
"""

from __future__ import annotations

import datetime as _dt
import os
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from ..errors import PolymechError
from ..mesh import PolygonMesh

SCHEMA = "polymech-results"
SCHEMA_VERSION = 1


def _attrs(obj, **kv):
    for k, v in kv.items():
        if v is None:
            continue
        if isinstance(v, float) and not np.isfinite(v):
            continue
        obj.attrs[k] = v


def write_mesh_group(g, mesh: PolygonMesh):
    """Write ``mesh`` (vertices, offsets, indices, images, box) into the h5py group ``g``."""
    g.create_dataset("vertices", data=mesh.vertices)
    g.create_dataset("offsets", data=mesh.offsets)
    g.create_dataset("indices", data=mesh.indices)
    g.create_dataset("images", data=mesh.images)
    if mesh.periodic:
        g.create_dataset("box", data=mesh.box)


@contextmanager
def atomic_path(path):
    """Yield a temporary path next to ``path``; on success it replaces ``path`` in one rename,
    on any failure (or Ctrl-C) it is removed — so a killed run leaves the old file or none."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".polymech-", suffix=os.path.splitext(path)[1],
                               dir=folder)
    os.close(fd)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def write_results(path, result, model=None, command=""):
    """Write a :class:`~polymech.response.ModuliResult` to HDF5, atomically.

    The parameters written are those of ``model``, default ``result.model`` — the model of the
    state the result holds (after T1 / T2 transitions a new one: per-edge tensions belong to
    the final edges)."""
    import h5py

    from .._version import __version__

    model = result.model if model is None else model
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            _attrs(f, schema=SCHEMA, schema_version=SCHEMA_VERSION,
                   polymech_version=__version__,
                   created=_dt.datetime.now(_dt.timezone.utc).isoformat(), command=command)
            write_result_group(f, result, model)
    return os.fspath(path)


def write_result_group(f, result, model=None):
    """Lay out one result under the h5py group ``f`` (also used per sweep point)."""
    write_mesh_group(f.create_group("mesh"), result.mesh)
    p = f.create_group("parameters")
    if model is not None:
        for k, v in model.cell_parameters().items():
            p.create_dataset(k, data=np.asarray(v, dtype=float))
        lt = model.term("tension")
        if lt is not None:
            p.create_dataset("Lambda", data=np.asarray(lt.Lambda, dtype=float))
        _attrs(p, p0=model.meta.get("p0"), r=model.meta.get("r"))
    s = f.create_group("state")
    _attrs(s, energy=float(result.energy), area=float(result.area),
           max_force=float(result.max_force),
           stress=None if result.stress is None else np.asarray(result.stress, dtype=float),
           n_zero_modes=result.n_zero_modes, n_negative_modes=result.n_negative_modes,
           n_t1=int(result.n_t1), n_t2=int(result.n_t2), status=str(result.status),
           message=result.message)
    if len(result.t2_cells):
        s.create_dataset("t2_cells", data=np.asarray(result.t2_cells, dtype=np.int64))
    for name in ("affine", "relaxed"):
        mod = getattr(result, name)
        g = f.create_group(f"moduli/{name}")
        g.create_dataset("C", data=mod.C)
        _attrs(g, G=mod.G, K=mod.K, Y=mod.Y, nu=mod.nu, G_xy=mod.G_xy)
    fg = f.create_group("fields/nonaffine")
    for k, v in result.fields.items():
        fg.create_dataset(k, data=v)
    d = f.create_group("diagnostics")
    _attrs(d, solver=result.solver, method=result.method, n_factorizations=result.n_factorizations,
           null_fraction=np.asarray(result.null_fraction, dtype=float),
           residual=np.asarray(result.residual, dtype=float), tau=float(result.tau))
    t = d.create_group("timings")
    _attrs(t, **{k: float(v) for k, v in result.timings.items()})


@dataclass
class StoredResult:
    """What :func:`read_results` returns: the final mesh and plain dicts of the rest."""

    mesh: PolygonMesh
    attrs: dict
    parameters: dict
    state: dict
    moduli: dict
    fields: dict
    diagnostics: dict


def read_mesh_group(g) -> PolygonMesh:
    """The :class:`PolygonMesh` stored in the h5py group ``g``."""
    box = g["box"][()] if "box" in g else None
    return PolygonMesh(g["vertices"][()], g["offsets"][()], g["indices"][()], g["images"][()],
                       box)


def read_results(path) -> StoredResult:
    """Read a results file (or, for a sweep, use :func:`read_result_group` on a point)."""
    import h5py

    path = os.fspath(path)
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise PolymechError(f"{path}: not a readable HDF5 file ({exc})") from None
    with f:
        if f.attrs.get("schema") != SCHEMA:
            raise PolymechError(f"{path}: not a polymech results file (schema attribute "
                                f"{f.attrs.get('schema')!r})")
        if "mesh" not in f:
            raise PolymechError(f"{path}: results file has no /mesh group")
        return read_result_group(f)


def read_result_group(f) -> StoredResult:
    """The stored result laid out under the h5py group ``f`` (a file or a sweep point)."""
    def attrs(name):
        return {k: _py(v) for k, v in f[name].attrs.items()} if name in f else {}

    mesh = read_mesh_group(f["mesh"])
    params = {k: f["parameters"][k][()] for k in f["parameters"]} if "parameters" in f else {}
    if "parameters" in f:
        params.update(attrs("parameters"))
        cd = {k: params[k] for k in ("K", "A0", "Gamma", "P0") if k in params}
        mesh = mesh.with_cell_data(**cd)
    moduli = {}
    for name in ("affine", "relaxed"):
        key = f"moduli/{name}"
        if key in f:
            moduli[name] = {"C": f[key]["C"][()], **attrs(key)}
    fields = {k: f["fields/nonaffine"][k][()] for k in f["fields/nonaffine"]} \
        if "fields/nonaffine" in f else {}
    diag = attrs("diagnostics")
    if "diagnostics/timings" in f:
        diag["timings"] = attrs("diagnostics/timings")
    return StoredResult(mesh, {k: _py(v) for k, v in f.attrs.items()}, params, attrs("state"),
                        moduli, fields, diag)


def _py(v):
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.ndarray):
        return v
    if isinstance(v, np.generic):
        return v.item()
    return v
