"""The whole job for one state: relax (vertices, box, topology), then the moduli.

:func:`compute_moduli` is what the CLI's ``moduli`` verb, the examples and the sweeps call.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from .. import linalg
from ..errors import ParameterError
from ..relaxation import RelaxOptions, relax as _relax
from ..status import Status
from ..tolerances import AUTO_CHECK_VERTICES, SINGULAR_TOL, STRAIN_EPS, ZERO_TOL
from .check import apply_check, cross_check
from .finite_strain import finite_strain_moduli
from .schur import schur_moduli
from .types import Moduli, ModuliResult

METHODS = ("schur", "finite-strain")


def _undefined(model, rres, seconds) -> ModuliResult:
    """A result without moduli (a collapsed state has none): NaN moduli, status kept."""
    nan = Moduli.from_C(np.full((3, 3), np.nan))
    mesh = rres.mesh
    return ModuliResult(
        affine=nan, relaxed=nan, fields={}, mesh=mesh, energy=rres.energy,
        area=float(abs(mesh.area())), max_force=rres.max_force, stress=rres.stress,
        n_zero_modes=None, n_negative_modes=rres.n_negative_modes,
        null_fraction=np.full(3, np.nan), residual=np.full(3, np.nan), status=rres.status,
        message=rres.message, solver=rres.solver, method="schur", relax=rres,
        timings={"relax": rres.timings.get("total", 0.0), "total": seconds},
        meta=dict(model.meta), model=model, n_t1=rres.n_t1,
    )


def relax_options_for(relax_options, box=None, solver=None) -> RelaxOptions:
    """The relaxation options :func:`compute_moduli` uses: the caller's ``relax_options``
    (default :class:`RelaxOptions`), with ``box`` replaced when given, and the direct backend
    of ``solver`` when the options leave theirs on ``auto`` (an iterative moduli solver leaves
    the relaxation on the default direct backend: Newton needs a factorization)."""
    opts = relax_options or RelaxOptions()
    changes = {}
    if box is not None:
        changes["box"] = box
    if solver is not None and opts.solver == "auto" and solver not in linalg.ITERATIVE:
        changes["solver"] = solver
    return dataclasses.replace(opts, **changes) if changes else opts


def compute_moduli(model, mesh, *, relax=True, box=None, solver="auto", zero_tol=ZERO_TOL,
                   singular_tol=SINGULAR_TOL, relax_options: RelaxOptions | None = None,
                   method="schur", eps=STRAIN_EPS, scheme="one-sided", check="auto",
                   spectrum=False) -> ModuliResult:
    """Relax ``mesh`` (vertices, and the box unless ``box=False``), then the moduli.

    Parameters
    ----------
    model : Model
    mesh : PolygonMesh
        Start state.
    relax : bool
        Relax first (else ``mesh`` is the reference state as it is).
    box : bool, optional
        Relax the box; default: ``relax_options.box`` (True).
    solver : str
        Linear solver of the moduli stage (direct backend or ``minres`` / ``cg``); a direct
        one is also used by the relaxation unless ``relax_options.solver`` names another.
    method : {"schur", "finite-strain"}
        The sparse Schur complement (:func:`~polymech.response.schur.schur_moduli`) or the
        seed's protocol (:func:`~polymech.response.finite_strain.finite_strain_moduli`) with
        strain ``eps`` and ``scheme`` ("one-sided" or "central").
    check : bool or "auto"
        ``True`` recomputes the result by the other route (±ε finite strain at ε = 1e-4 for a
        Schur result) and stores the disagreement and both one-sided values in
        ``result.check``; a response that differs between +ε and −ε is flagged ``singular``.
        ``"auto"`` does so for floppy states (zero modes beyond the translations) of up to
        ``AUTO_CHECK_VERTICES`` vertices; ``False`` never.

    Returns
    -------
    ModuliResult
        Its status is the first problem found: a relaxation that collapsed (then the moduli
        are NaN — a collapsed tissue has none), did not converge or stayed on a saddle, else
        the linear-response status.
    """
    if method not in METHODS:
        raise ParameterError(f"unknown method {method!r} (choose from {', '.join(METHODS)})")
    linalg.check_solver_name(solver)
    t0 = time.perf_counter()
    rres = None
    state = mesh
    if relax:
        rres = _relax(model, mesh, relax_options_for(relax_options, box, solver))
        state = rres.mesh
        model = rres.model  # the final topology's (T1 swaps renumber edges)
        if rres.status in (Status.COLLAPSED, Status.INTERRUPTED):
            return _undefined(model, rres, time.perf_counter() - t0)
    if method == "schur":
        res = schur_moduli(model, state, solver=solver, zero_tol=zero_tol,
                           singular_tol=singular_tol, spectrum=spectrum,
                           relax_force_tol=None if rres is None else rres.force_tol,
                           reuse=None if rres is None else rres.linear)
    else:
        res = finite_strain_moduli(model, state, eps=eps, scheme=scheme, solver=solver)
    res.model = model
    attach_relaxation(res, rres)
    if (check == "auto" and res.method == "schur" and res.status == Status.OK
            and res.mesh.periodic):
        # a floppy state (zero modes beyond the translations) may respond one-sidedly — a kink
        # rather than a curvature, e.g. near p* or at 120° junctions with unequal edges: test
        # it at ±ε finite strain (8 fixed-topology relaxations) up to a size where that stays
        # cheap; larger floppy meshes say so in the message
        n0 = res.n_zero_modes or 0
        check = n0 > 2 and res.mesh.n_vertices <= AUTO_CHECK_VERTICES
        if n0 > 2 and not check and not res.message:
            res.message = (f"floppy state ({n0} zero modes): one-sided (non-analytic) response "
                           "not tested at this size; use check=True / --check")
    if check is True and res.status in (Status.OK, Status.SINGULAR):
        apply_check(res, cross_check(model, res))
    res.timings["total"] = time.perf_counter() - t0
    return res


def attach_relaxation(res, rres):
    """Record the relaxation ``rres`` (a RelaxResult, or None) in the moduli result ``res``:
    its T1/T2 counts, its time, and its status and message when it was flagged (or its note
    when the moduli are ok)."""
    res.relax = rres
    if rres is None:
        return
    res.n_t1, res.n_t2, res.t2_cells = rres.n_t1, rres.n_t2, rres.t2_cells
    res.timings = {"relax": rres.timings.get("total", 0.0), **res.timings}
    if rres.status != Status.OK:
        res.status, res.message = rres.status, rres.message
    elif rres.message and res.status == Status.OK:
        res.message = rres.message
