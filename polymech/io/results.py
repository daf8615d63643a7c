"""The HDF5 results file (schema ``polymech-results``, version 1; CONVENTIONS.md §4).

Layout::

    /                 attrs: schema, schema_version, polymech_version, created, command
    /mesh             vertices (V,2), offsets (C+1,), indices (nnz,), images (nnz,2), box (2,2)
                      — the final (relaxed) state and topology; box absent for open meshes
    /mesh/cell_data   the state's own cell data arrays, when it has any
    /input_mesh       the mesh the run started from (same layout), when known: the
                      displacement from input to relaxed state is exported from it
    /parameters       K, A0, Gamma, P0 (C,) [, Lambda (E,) per edge of the final edges];
                      attrs p0, r when uniform; terms (JSON: class and parameter names of
                      every energy term, in order), meta (JSON: the model's meta dict)
    /state            attrs: energy, area, max_force, stress (3,), n_zero_modes,
                      n_negative_modes, n_t1, n_t2, status, message,
                      smallest_nonzero_eigenvalue; t2_cells, lowest_eigenvalues
    /moduli/affine    C (3,3); attrs G, K, Y, nu, G_xy
    /moduli/relaxed   C (3,3); attrs G, K, Y, nu, G_xy
    /fields/nonaffine xx, yy, xy (V,2): u_k per unit strain; shear, bulk, uniaxial (protocols)
    /diagnostics      attrs: solver, method, n_factorizations, null_fraction (3,),
                      residual (3,), tau, meta, check, solve_iterations (JSON);
                      /diagnostics/timings attrs: stage → seconds
    /relax            the relaxation's diagnostics (attrs; events and history as JSON;
                      t2_cells, cell_ids, vertex_ids, collapsed_cells), when relaxed

Attributes that are unknown (None) are omitted, never written as a sentinel; non-finite
floats are omitted too and read back as NaN.

:func:`read_results` gives back the whole :class:`~polymech.response.ModuliResult` (as a
:class:`StoredResult`): every number equal to the bit, the relaxed mesh with its final
topology, and its :class:`~polymech.model.Model` rebuilt from the stored terms. Every write
is atomic (:func:`atomic_path`): a killed run leaves the old file or none.
"""

from __future__ import annotations

import datetime as _dt
import json
import logging
import os
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from ..errors import ParameterError, PolymechError
from ..mesh import PolygonMesh
from ..response.types import Moduli, ModuliResult
from ..status import Status

log = logging.getLogger(__name__)

SCHEMA = "polymech-results"
SCHEMA_VERSION = 1
#: root schema of a sweep file (``polymech run``; polymech.scene.sweep): ``/points/<k>/``
#: groups, each laid out by :func:`write_result_group`
SWEEP_SCHEMA = "polymech-sweep"
SCHEMAS = (SCHEMA, SWEEP_SCHEMA)


# ---------------------------------------------------------------------- small helpers
def _attrs(obj, **kv):
    for k, v in kv.items():
        if v is None:
            continue
        if isinstance(v, float) and not np.isfinite(v):
            continue
        obj.attrs[k] = v


def _jsonable(o):
    """``json.dumps`` default: numpy scalars and arrays, tuples, enums, anything else as str."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (set, frozenset)):
        return sorted(o)
    return str(o)


def _dumps(obj) -> str:
    # floats go out as repr(), which reads back to the same bits; NaN / inf as JSON extensions
    return json.dumps(obj, default=_jsonable)


def _loads(s):
    return json.loads(s) if s is not None else None


def _py(v):
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.ndarray):
        return v
    if isinstance(v, np.generic):
        return v.item()
    return v


def _group(f, name):
    """A new group whose attributes keep their insertion order."""
    return f.create_group(name, track_order=True)


# ---------------------------------------------------------------------- atomic writes
@contextmanager
def atomic_path(path):
    """Yield a temporary path next to ``path``; on success it is flushed to disk and replaces
    ``path`` in one rename, on any failure (or Ctrl-C) it is removed — so a killed run leaves
    the old file or none (a process killed by SIGKILL may leave its hidden
    ``.polymech-*`` temporary behind, never a half-written ``path``)."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".polymech-", suffix=os.path.splitext(path)[1],
                               dir=folder)
    os.close(fd)
    try:
        yield tmp
        _fsync(tmp)
        os.chmod(tmp, _mode_for(path))  # mkstemp's file is private (0600)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def _mode_for(path) -> int:
    """Permissions of the file replaced, or those a new file gets under the umask."""
    try:
        return os.stat(path).st_mode & 0o7777
    except OSError:
        mask = os.umask(0)
        os.umask(mask)
        return 0o666 & ~mask


def _fsync(path):
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - the writer removed it
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


# ---------------------------------------------------------------------- writing
def write_mesh_group(g, mesh: PolygonMesh, cell_data=True, known=None):
    """The arrays of ``mesh`` under the h5py group ``g`` (and its numeric cell data, less the
    entries equal to those of ``known``: the per-cell parameters, stored in /parameters and
    given back as cell data on reading)."""
    known = known or {}
    g.create_dataset("vertices", data=mesh.vertices)
    g.create_dataset("offsets", data=mesh.offsets)
    g.create_dataset("indices", data=mesh.indices)
    g.create_dataset("images", data=mesh.images)
    if mesh.periodic:
        g.create_dataset("box", data=mesh.box)
    if not cell_data:
        return
    own = {k: np.asarray(v) for k, v in mesh.cell_data.items()
           if np.asarray(v).dtype.kind in "biuf"
           and not (k in known and np.array_equal(np.asarray(v), np.asarray(known[k])))}
    if own:
        cd = g.create_group("cell_data", track_order=True)
        for k, v in own.items():
            cd.create_dataset(k, data=v)


def write_results(path, result, model=None, command="", input_mesh=None):
    """Write a :class:`~polymech.response.ModuliResult` to HDF5, atomically.

    Parameters
    ----------
    path : str or Path
    result : ModuliResult
    model : Model, optional
        Default ``result.model`` — the model of the state the result holds (after T1 / T2
        transitions a new one: per-edge tensions belong to the final edges). A model of
        another topology (e.g. the one the run started from) is not written: the file always
        describes the state it holds (``result.model`` is written instead, with a warning;
        without one this is a :class:`~polymech.errors.ParameterError`).
    command : str
        The command line, stored as an attribute.
    input_mesh : PolygonMesh, optional
        The mesh the run started from (``/input_mesh``).
    """
    import h5py

    from .._version import __version__

    model = state_model(result, model)
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w", track_order=True) as f:
            _attrs(f, schema=SCHEMA, schema_version=SCHEMA_VERSION,
                   polymech_version=__version__,
                   created=_dt.datetime.now(_dt.timezone.utc).isoformat(), command=command)
            write_result_group(f, result, model, input_mesh=input_mesh)
    return os.fspath(path)


def _belongs(model, mesh) -> bool:
    topo = model.topology
    if topo is mesh.topology:
        return True
    if topo.n_cells != mesh.n_cells or not np.array_equal(topo.indices, mesh.indices):
        return False
    lt = model.term("tension")
    return lt is None or np.size(lt.Lambda) == mesh.topology.edges.n


def state_model(result, model=None):
    """The model a results file records for ``result``: ``model`` when it belongs to the
    result's state (same topology), else ``result.model`` (see :func:`write_results`)."""
    own = getattr(result, "model", None)
    if model is None or model is own:
        return own
    if _belongs(model, result.mesh):
        return model
    if own is not None and _belongs(own, result.mesh):
        log.warning("the model given is not the model of the result's state (its topology "
                    "differs: T1/T2 transitions renumbered edges or cells); writing "
                    "result.model, the model of the relaxed state, instead (pass the result "
                    "alone: write_results(path, result))")
        return own
    raise ParameterError("the model does not belong to the result's state (its topology "
                         "differs) and the result has no model of its own to write")


def _write_terms(p, model):
    """The model's parameters: built-in ones flat (K, A0, Gamma, P0, Lambda), every other
    term's under /parameters/terms/<i>; attr ``terms`` says which is which."""
    spec = []
    flat = {}
    for i, t in enumerate(model.terms):
        params = {k: np.asarray(v) for k, v in t.parameters().items()}
        entry = {"class": type(t).__name__, "module": type(t).__module__, "name": t.name,
                 "support": t.support, "parameters": list(params)}
        if type(t).__name__ in _BUILTIN and type(t).__module__.startswith("polymech.energy") \
                and not (set(params) & set(flat)):
            flat.update(params)
            entry["group"] = ""
        else:
            entry["group"] = f"terms/{i}"
            g = p.require_group(entry["group"])
            for k, v in params.items():
                if v.dtype.kind in "biuf":
                    g.create_dataset(k, data=v)
        spec.append(entry)
    for k, v in flat.items():
        p.create_dataset(k, data=np.asarray(v, dtype=float))
    _attrs(p, p0=model.meta.get("p0"), r=model.meta.get("r"), terms=_dumps(spec),
           meta=_dumps(model.meta))


def write_result_group(f, result, model=None, input_mesh=None):
    """Lay out one result under the h5py group ``f`` (also used per sweep point).

    ``model`` defaults to ``result.model`` (see :func:`state_model`)."""
    model = state_model(result, model)
    write_mesh_group(_group(f, "mesh"), result.mesh,
                     known=None if model is None else model.cell_parameters())
    if input_mesh is not None:
        write_mesh_group(_group(f, "input_mesh"), input_mesh, cell_data=False)
    p = _group(f, "parameters")
    if model is not None:
        _write_terms(p, model)
    s = _group(f, "state")
    _attrs(s, energy=float(result.energy), area=float(result.area),
           max_force=float(result.max_force),
           stress=None if result.stress is None else np.asarray(result.stress, dtype=float),
           n_zero_modes=result.n_zero_modes, n_negative_modes=result.n_negative_modes,
           n_t1=int(result.n_t1), n_t2=int(result.n_t2), status=str(result.status),
           message=result.message,
           smallest_nonzero_eigenvalue=float(result.smallest_nonzero_eigenvalue))
    if len(result.t2_cells):
        s.create_dataset("t2_cells", data=np.asarray(result.t2_cells, dtype=np.int64))
    if len(result.lowest_eigenvalues):
        s.create_dataset("lowest_eigenvalues",
                         data=np.asarray(result.lowest_eigenvalues, dtype=float))
    for name in ("affine", "relaxed"):
        mod = getattr(result, name)
        g = f.create_group(f"moduli/{name}", track_order=True)
        g.create_dataset("C", data=np.asarray(mod.C, dtype=float))
        _attrs(g, G=mod.G, K=mod.K, Y=mod.Y, nu=mod.nu, G_xy=mod.G_xy)
    fg = f.create_group("fields/nonaffine", track_order=True)
    for k, v in result.fields.items():
        fg.create_dataset(k, data=v)
    d = _group(f, "diagnostics")
    _attrs(d, solver=result.solver, method=result.method, n_factorizations=result.n_factorizations,
           null_fraction=np.asarray(result.null_fraction, dtype=float),
           residual=np.asarray(result.residual, dtype=float), tau=float(result.tau),
           meta=_dumps(result.meta), solve_iterations=_dumps(result.solve_iterations),
           check=None if result.check is None else _dumps(result.check))
    t = _group(d, "timings")
    _attrs(t, **{k: float(v) for k, v in result.timings.items()})
    if result.relax is not None:
        _write_relax(_group(f, "relax"), result.relax)


#: RelaxResult scalars stored as attributes of /relax
_RELAX_SCALARS = ("energy", "max_force", "status", "message", "n_iter", "n_fire",
                  "n_negative_modes", "n_negative_start", "n_t1", "n_t2", "min_edge",
                  "force_tol", "stress_tol", "solver")
#: RelaxResult lists stored as JSON attributes
_RELAX_JSON = ("escapes", "t1_events", "t2_events", "twofold_events", "split_events",
               "kept_vertices", "history")
_RELAX_ARRAYS = ("t2_cells", "cell_ids", "vertex_ids", "collapsed_cells")


def _write_relax(g, rres):
    vals = {}
    for k in _RELAX_SCALARS:
        v = getattr(rres, k)
        if k == "status":
            v = str(v)
        elif isinstance(v, (np.floating, float)):
            v = float(v)
        elif isinstance(v, (np.integer, int)) and not isinstance(v, bool):
            v = int(v)
        vals[k] = v
    _attrs(g, **vals)
    if rres.stress is not None:
        g.attrs["stress"] = np.asarray(rres.stress, dtype=float)
    for k in _RELAX_JSON:
        g.attrs[k] = _dumps(getattr(rres, k))
    for k in _RELAX_ARRAYS:
        v = getattr(rres, k)
        if v is not None:
            g.create_dataset(k, data=np.asarray(v, dtype=np.int64))
    _attrs(_group(g, "timings"), **{k: float(v) for k, v in rres.timings.items()})
    _attrs(_group(g, "counters"), **{k: int(v) for k, v in rres.counters.items()})


# ---------------------------------------------------------------------- reading
_BUILTIN = ("AreaElasticity", "PerimeterElasticity", "LineTension")


@dataclass
class StoredResult(ModuliResult):
    """A :class:`~polymech.response.ModuliResult` read back from a results file.

    Besides every field of the result it carries the file's view: ``attrs`` (the root or
    sweep-point attributes), ``input_mesh`` (or None), ``terms`` (the stored term list) and
    plain dicts ``parameters``, ``state``, ``moduli``, ``diagnostics`` of what the groups
    hold. ``model`` is the model rebuilt from the stored terms (None when a term is not a
    built-in one: user-defined functions are not stored).
    """

    attrs: dict = field(default_factory=dict)
    input_mesh: object = None
    parameters: dict = field(default_factory=dict)
    state: dict = field(default_factory=dict)
    moduli: dict = field(default_factory=dict)
    diagnostics: dict = field(default_factory=dict)
    terms: list = field(default_factory=list)


def read_mesh_group(g, cell_data=None) -> PolygonMesh:
    """The mesh stored under the h5py group ``g`` (with its cell data, updated by
    ``cell_data``)."""
    box = g["box"][()] if "box" in g else None
    cd = {k: g["cell_data"][k][()] for k in g["cell_data"]} if "cell_data" in g else {}
    cd.update(cell_data or {})
    return PolygonMesh(g["vertices"][()], g["offsets"][()], g["indices"][()], g["images"][()],
                       box, cell_data=cd)


def is_results_file(path) -> bool:
    """True when ``path`` is an HDF5 file with the polymech results (or sweep) schema."""
    import h5py

    try:
        with h5py.File(os.fspath(path), "r") as f:
            return _py(f.attrs.get("schema")) in SCHEMAS
    except (OSError, ValueError):
        return False


def read_results(path):
    """Read a results file: the full result (:class:`StoredResult`, a
    :class:`~polymech.response.ModuliResult`).

    For a sweep file (``/points/<k>/`` groups) use :func:`read_points`, or
    :func:`read_result_group` on one point. Raises :class:`~polymech.errors.PolymechError`
    naming the problem for anything that is not a complete results file.
    """
    import h5py

    path = os.fspath(path)
    if not os.path.exists(path):
        raise PolymechError(f"{path}: no such file")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise PolymechError(f"{path}: not a readable HDF5 file ({_short(exc)})") from None
    with f:
        schema = _py(f.attrs.get("schema"))
        if schema == SWEEP_SCHEMA or (schema == SCHEMA and "mesh" not in f and "points" in f):
            n = len(f["points"]) if "points" in f else 0
            raise PolymechError(f"{path}: a sweep file ({n} points); read its points with "
                                "polymech.io.results.read_points")
        if schema != SCHEMA:
            raise PolymechError(f"{path}: not a polymech results file (schema attribute "
                                f"{schema!r})")
        if "mesh" not in f:
            raise PolymechError(f"{path}: results file has no /mesh group")
        return _guarded(path, read_result_group, f)


def read_points(path) -> dict:
    """The results of a sweep file, ``{k: StoredResult}`` in point order (an ordinary results
    file gives ``{0: result}``)."""
    import h5py

    path = os.fspath(path)
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise PolymechError(f"{path}: not a readable HDF5 file ({_short(exc)})") from None
    with f:
        if _py(f.attrs.get("schema")) not in SCHEMAS:
            raise PolymechError(f"{path}: not a polymech results file")
        if "points" not in f:
            return {0: _guarded(path, read_result_group, f)}
        pts = f["points"]
        keys = sorted(pts, key=lambda k: (not k.isdigit(), int(k) if k.isdigit() else k))
        return {k: _guarded(path, read_result_group, pts[k]) for k in keys
                if "mesh" in pts[k]}


def _short(exc) -> str:
    return str(exc).splitlines()[0][:160] if str(exc) else type(exc).__name__


def _guarded(path, fn, *args):
    try:
        return fn(*args)
    except PolymechError:
        raise
    except (KeyError, OSError, ValueError, TypeError, RuntimeError) as exc:
        raise PolymechError(f"{path}: results file is incomplete or damaged "
                            f"({type(exc).__name__}: {_short(exc)})") from None


def _rebuild_model(mesh, params, spec, meta, pg):
    """The model of the stored terms, or None (with a log line) when one is not built in."""
    from .. import energy
    from ..model import Model

    terms = []
    for entry in spec:
        cls = getattr(energy, entry["class"], None)
        if entry["class"] not in _BUILTIN or cls is None or entry.get("group"):
            log.warning("results: energy term %s (%s) is not a built-in term; the model is "
                        "not rebuilt (its parameters are in /parameters/%s)", entry["name"],
                        entry["class"], entry.get("group", ""))
            return None
        terms.append(cls(**{k: params[k] for k in entry["parameters"]}))
    return Model(mesh, terms, meta) if terms else None


def read_result_group(f):
    """The result stored under the h5py group ``f`` (a file or a sweep point), as a
    :class:`StoredResult`."""
    from ..relaxation.result import RelaxResult

    def attrs(name):
        return {k: _py(v) for k, v in f[name].attrs.items()} if name in f else {}

    pg = f["parameters"] if "parameters" in f else None
    params, spec, meta = {}, [], {}
    if pg is not None:
        params = {k: pg[k][()] for k in pg if not hasattr(pg[k], "keys")}
        pattrs = attrs("parameters")
        spec = _loads(pattrs.pop("terms", None)) or []
        meta = _loads(pattrs.pop("meta", None)) or {}
        params.update(pattrs)
    cd = {k: params[k] for k in ("K", "A0", "Gamma", "P0") if k in params}
    mesh = read_mesh_group(f["mesh"], cd)
    input_mesh = read_mesh_group(f["input_mesh"]) if "input_mesh" in f else None
    model = _rebuild_model(mesh, params, spec, meta, pg) if spec else None

    moduli, mods = {}, {}
    for name in ("affine", "relaxed"):
        key = f"moduli/{name}"
        if key in f:
            a = attrs(key)
            C = f[key]["C"][()]
            moduli[name] = {"C": C, **a}
            nan = float("nan")
            mods[name] = Moduli(C, *(float(a.get(k, nan)) for k in ("G", "K", "Y", "nu",
                                                                      "G_xy")))
        else:
            mods[name] = Moduli.from_C(np.full((3, 3), np.nan))
    fields = {k: f["fields/nonaffine"][k][()] for k in f["fields/nonaffine"]} \
        if "fields/nonaffine" in f else {}
    state = attrs("state")
    for k in ("t2_cells", "lowest_eigenvalues"):
        if "state" in f and k in f["state"]:
            state[k] = f["state"][k][()]
    diag = attrs("diagnostics")
    timings = attrs("diagnostics/timings")
    diag["timings"] = timings
    nan = float("nan")
    stress = state.get("stress")
    status = Status(state.get("status", "ok"))
    res = StoredResult(
        affine=mods["affine"], relaxed=mods["relaxed"], fields=fields, mesh=mesh,
        energy=float(state.get("energy", nan)), area=float(state.get("area", nan)),
        max_force=float(state.get("max_force", nan)),
        stress=None if stress is None else np.asarray(stress, dtype=float),
        n_zero_modes=state.get("n_zero_modes"), n_negative_modes=state.get("n_negative_modes"),
        null_fraction=np.asarray(diag.get("null_fraction", np.full(3, nan)), dtype=float),
        residual=np.asarray(diag.get("residual", np.full(3, nan)), dtype=float),
        status=status, message=state.get("message", ""), solver=diag.get("solver", ""),
        method=diag.get("method", "schur"), n_t1=int(state.get("n_t1", 0)),
        relax=None, timings=dict(timings), meta=_loads(diag.get("meta")) or {},
        solve_iterations=_loads(diag.get("solve_iterations")) or [],
        tau=float(diag.get("tau", 0.0)), check=_loads(diag.get("check")), model=model,
        lowest_eigenvalues=np.asarray(state.get("lowest_eigenvalues", np.zeros(0)),
                                      dtype=float),
        smallest_nonzero_eigenvalue=float(state.get("smallest_nonzero_eigenvalue", nan)),
        n_factorizations=int(diag.get("n_factorizations", 0)), n_t2=int(state.get("n_t2", 0)),
        t2_cells=np.asarray(state.get("t2_cells", np.zeros(0, dtype=np.int64)),
                            dtype=np.int64),
        attrs={k: _py(v) for k, v in f.attrs.items()}, input_mesh=input_mesh,
        parameters=params, state=state, moduli=moduli, diagnostics=diag, terms=spec)
    if "relax" in f:
        g = f["relax"]
        a = {k: _py(v) for k, v in g.attrs.items()}
        kw = {k: a[k] for k in _RELAX_SCALARS if k in a}
        kw["status"] = Status(kw.get("status", "ok"))
        for k in ("min_edge", "force_tol", "stress_tol"):
            kw.setdefault(k, nan)
        kw.setdefault("energy", nan)
        kw.setdefault("max_force", nan)
        for k in _RELAX_JSON:
            kw[k] = _loads(a.get(k)) or []
        kw["history"] = [tuple(h) for h in kw["history"]]
        # JSON has no tuples: the records' pairs and lists come back as the relaxation made them
        for k in ("t1_events", "t2_events", "twofold_events", "split_events"):
            kw[k] = [{f: tuple(x) if isinstance(x, list) else x for f, x in r.items()}
                     for r in kw[k]]
        kw["kept_vertices"] = [tuple(r) for r in kw["kept_vertices"]]
        for k in _RELAX_ARRAYS:
            if k in g:
                kw[k] = g[k][()]
        kw["timings"] = {k: _py(v) for k, v in g["timings"].attrs.items()} \
            if "timings" in g else {}
        kw["counters"] = {k: _py(v) for k, v in g["counters"].attrs.items()} \
            if "counters" in g else {}
        st = a.get("stress")
        res.relax = RelaxResult(mesh=mesh, model=model,
                                stress=None if st is None else np.asarray(st, dtype=float),
                                **kw)
    return res
