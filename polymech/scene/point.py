"""One point of a scene: build the mesh and the model it declares, relax, compute what it asks
for — and nothing else. Pure and picklable in and out, so that any executor can run it.

What a scene leaves out is not done, and the result says so (``skipped``):

* no ``relaxed`` moduli → no factorization in the moduli stage (the affine stiffness needs only
  local Hessians: no sparse matrix is assembled for it);
* relaxed G, K or G_xy alone → one right-hand side each (pure shear e = (½, −½, 0), bulk
  (½, ½, 0), simple shear (0, 0, 1)) instead of the three Voigt modes;
* no moduli and no relaxation → energy, gradient and stress only: no Hessian at all;
* an energy term absent from the scene is not in the model, so never evaluated (the
  assembler's per-term counters show it).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

log = logging.getLogger(__name__)


@dataclass
class PointResult:
    """What one point returns to the writer.

    Attributes
    ----------
    index : int
    values : dict
        The sweep axes' values at this point.
    result : ModuliResult
        Moduli (NaN where not computed), fields (only those asked for), state diagnostics.
    skipped : list of str
        Work the scene did not ask for, not done.
    counts : dict
        The assembler's evaluation counters (energy, gradient, hessian) and per-term calls.
    seconds : float
    """

    index: int
    values: dict
    result: object
    skipped: list = field(default_factory=list)
    counts: dict = field(default_factory=dict)
    seconds: float = 0.0


def build_mesh(scene, values):
    """The mesh of ``scene`` at sweep point ``values`` (a seed axis overrides the seed)."""
    from .. import generate
    from ..io import read_mesh
    from ..meanfield import compatible_shape

    m = scene.mesh
    if "file" in m:
        import os

        from ..io.labels import IMAGE_EXT, read_image_mesh

        path = scene.path(m["file"])
        if os.path.splitext(path)[1].lower() in IMAGE_EXT:
            # pixels → the dimensionless model (A0 = the mean cell area)
            return read_image_mesh(path)[0]
        box = None if "box" not in m else np.asarray(m["box"], dtype=float).reshape(2, 2)
        mesh = read_mesh(path, box=box)
        if m.get("unit_area"):
            mesh = mesh.scaled(1.0 / np.sqrt(np.mean(mesh.cell_areas())))
        return mesh
    g = m["generate"]
    if g == "voronoi":
        return generate.voronoi(m["cells"], int(values.get("seed", m["seed"])))
    if g == "hexagonal":
        return generate.hexagonal(m["nx"], m["ny"])
    if g == "tilted":
        return generate.tilted(m["nx"], m["ny"], m["tilt"])
    if "p0" in m:
        s = compatible_shape(m["p0"], m["phi"], m["branch"])
        h, w = float(s["h"]), float(s["w"])
        if not np.isfinite(h):
            from ..errors import SceneError

            raise SceneError(f"[mesh] no compatible phi-family shape for p0 = {m['p0']}, "
                             f"phi = {m['phi']}")
    else:
        h, w = m["h"], m["w"]
    return generate.phi_lattice(m["nx"], m["ny"], m["phi"], h, w)


def build_model(scene, mesh, values):
    """The model of the terms ``scene`` declares (and only those), at sweep point ``values``."""
    from ..energy import AreaElasticity, LineTension, PerimeterElasticity
    from ..errors import SceneError
    from ..model import Model

    e = scene.energy
    C = mesh.n_cells

    def par(name, default):
        v = e.get(name, default)
        if v == "cell_data":
            if name not in mesh.cell_data:
                raise SceneError(f"[energy] {name} = \"cell_data\" but the mesh has no cell "
                                 f"data '{name}'")
            v = np.asarray(mesh.cell_data[name], dtype=float)
        scale = values.get(f"{name}_scale")
        return v if scale is None else np.asarray(v, dtype=float) * scale * np.ones(C)

    meta = {}
    terms = []
    if "p0" in e:
        p0, r = float(values.get("p0", e["p0"])), float(values.get("r", e["r"]))
        meta = {"p0": p0, "r": r}
        terms += [AreaElasticity(par("K", 1.0), par("A0", 1.0)),
                  PerimeterElasticity(par("Gamma", r), par("P0", p0))]
    else:
        if "K" in e or "A0" in e:
            terms.append(AreaElasticity(par("K", 1.0), par("A0", 1.0)))
        if "Gamma" in e:
            terms.append(PerimeterElasticity(par("Gamma", None), par("P0", None)))
    tension = float(values.get("tension", e["tension"]))
    if tension != 0.0:
        terms.append(LineTension(tension))
        meta["tension"] = tension
    for t in e["term"]:
        from ..energy.user_files import load_term

        terms.append(load_term(t["file"], t["function"], t["kind"], t["params"], mesh,
                               base=scene.base))
    return Model(mesh, terms, meta)


def run_point(scene, index, values, start=None) -> PointResult:
    """Compute sweep point ``index`` (axes ``values``) of ``scene``: deterministic, picklable
    in and out, with the BLAS/MKL threads limited to the scene's ``[run] threads`` (results
    are then equal to the bit whichever executor runs the point). ``start``: a mesh to start
    from instead of the scene's (warm starts)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(scene.run["threads"]):
        return _run_point(scene, index, values, start)


def _run_point(scene, index, values, start=None):
    from ..relaxation import RelaxOptions, relax
    from ..response import compute_moduli
    from ..response.pipeline import attach_relaxation
    from ..response.schur import schur_moduli
    from ..response.types import Moduli, ModuliResult
    from ..status import Status

    t0 = time.perf_counter()
    mesh = build_mesh(scene, values) if start is None else start
    model = build_model(scene, mesh, values)
    c, r = scene.compute, scene.relax
    skipped = []
    rres = None
    state = mesh
    if r["enabled"]:
        ropt = RelaxOptions(box=r["box"], t1=r["t1"], t2=r["t2"],
                            split_vertices=r.get("split_vertices", True), force_tol=r["force_tol"],
                            max_iter=r["max_iter"], first_order=r["first_order"],
                            t1_threshold=r["t1_threshold"],
                            solver=c["solver"] if c["solver"] not in ("minres", "cg")
                            else "auto")
        if c["method"] == "finite-strain" or c["check"] is True:
            res = compute_moduli(model, mesh, relax_options=ropt, solver=c["solver"],
                                 method=c["method"], eps=c["eps"], scheme=c["scheme"],
                                 check=c["check"], spectrum=c["spectrum"])
            return _finish(scene, index, values, res, skipped, res.model, t0)
        rres = relax(model, mesh, ropt)
        state, model = rres.mesh, rres.model
    else:
        skipped.append("relaxation ([relax] enabled = false)")
    nan = Moduli.from_C(np.full((3, 3), np.nan))
    if c["method"] == "finite-strain" and not r["enabled"]:
        res = compute_moduli(model, state, relax=False, method="finite-strain", eps=c["eps"],
                             scheme=c["scheme"], solver=c["solver"])
        return _finish(scene, index, values, res, skipped, model, t0)
    if "relaxed" in c["moduli"] and not (rres is not None and rres.status == Status.COLLAPSED):
        comps = None if set(c["components"]) >= {"C", "Y", "nu"} else c["components"]
        res = schur_moduli(model, state, solver=c["solver"], spectrum=c["spectrum"],
                           relax_force_tol=None if rres is None else rres.force_tol,
                           reuse=None if rres is None else rres.linear, components=comps)
        if comps is not None:
            skipped.append(f"relaxed moduli other than {', '.join(comps)} (one right-hand side "
                           "per direction)")
        if "affine" not in c["moduli"]:
            res.affine = nan
            skipped.append("affine moduli")
        if not c["fields"]:
            res.fields = {}
            skipped.append("non-affine fields")
    else:
        ev = model.evaluate(state, order=1, mixed=True) if not c["moduli"] else None
        if c["moduli"]:  # affine only: local Hessians, no sparse matrix, no factorization
            diag, d2E = model.assembler.diagonal(state.corner_positions(), mixed=True)
            ev = model.evaluate(state, order=1, mixed=True)
            affine = Moduli.from_C(d2E / state.area())
            skipped.append("relaxed moduli (no factorization)")
        else:
            affine = nan
            skipped.append("moduli (no Hessian)")
        f = np.linalg.norm(ev.gradient, axis=1)
        res = ModuliResult(
            affine=affine, relaxed=nan, fields={}, mesh=state, energy=float(ev.energy),
            area=float(state.area()), max_force=float(f.max()) if len(f) else 0.0,
            stress=ev.dE_de / state.area() if state.periodic else None, n_zero_modes=None,
            n_negative_modes=None if rres is None else rres.n_negative_modes,
            null_fraction=np.full(3, np.nan), residual=np.full(3, np.nan),
            status=Status.OK, method="none", meta=dict(model.meta))
        if rres is not None and rres.status == Status.COLLAPSED:
            res.affine = nan
    if rres is not None:
        attach_relaxation(res, rres)
    return _finish(scene, index, values, res, skipped, model, t0)


def _finish(scene, index, values, res, skipped, model, t0):
    res.model = model
    if res.relax is not None:
        res.relax.linear = None  # a live factorization does not travel between processes
        res.relax.history = []
    counts = dict(model.assembler.counts)
    counts["terms"] = {t.name: int(model.assembler.term_calls.get(t.name, 0))
                       for t in model.terms}
    res.timings["total"] = time.perf_counter() - t0
    return PointResult(index, dict(values), res, skipped, counts, res.timings["total"])
