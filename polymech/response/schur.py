r"""Affine and relaxed (non-affine) elastic moduli by the sparse Schur complement.

With E(u, e) the energy of the state whose corners are :math:`(I+e)\mathbf X + \mathbf u`, at a
force-balanced reference (∂E/∂u = 0) of area A:

.. math::

    C_{\mathrm{aff}} = \frac1A\frac{\partial^2E}{\partial e^2},\qquad
    C = C_{\mathrm{aff}} - \frac1A\,\Xi^{\mathsf T} H^{+}\,\Xi,\qquad
    \mathbf u_k = -H^{+}\Xi_k ,

with H = ∂²E/∂u² and Ξ = ∂²E/∂u∂e (Voigt columns xx, yy, xy; γ_xy = 2e_xy). ``u_k`` is the
non-affine displacement field per unit strain of mode k. The derived moduli (any C):

* bulk K = (C11 + C22 + 2 C12)/4, pure-shear G = (C11 + C22 − 2 C12)/4, simple-shear
  G_xy = C66,
* Young Y = C11 − C12²/C22 and Poisson ν = C12/C22 (stretch x, relax the box height).

Translations are pinned exactly (vertex 0 removed from the system; the fields are then shifted
to zero mean). On an open patch the boundary vertices follow the affine strain (clamped) and
only the interior relaxes. Further zero modes — thousands in the compatible regime — are
counted from the inertia of H ∓ τI (:func:`polymech.linalg.count_modes`: one factorization for
a rigid state) and handled by :func:`polymech.linalg.pinv_solve`, which reports
‖Π_null Ξ‖/‖Ξ‖. A state with a negative mode is flagged ``unstable``; one where Ξ has a real
component in null(H) (the response is a kink, not a curvature) is flagged ``singular``.
"""

from __future__ import annotations

import time

import numpy as np

from .. import linalg
from ..assembly import fixed_dofs
from ..box import MODE_NAMES
from ..status import Status
from ..tolerances import (ITERATIVE_RTOL, MODULI_FORCE_TOL, SINGULAR_TOL, SOLVE_RTOL,
                          ZERO_TOL)
from .types import Moduli, ModuliResult


def affine_moduli(model, mesh) -> Moduli:
    """C_aff = (1/A) ∂²E/∂e² at the state ``mesh`` (vertices carried by the strain)."""
    ev = model.evaluate(mesh, order=2, mixed=True)
    return Moduli.from_C(ev.d2E_de2 / mesh.area())


def protocol_fields(voigt_fields, C) -> dict:
    """Non-affine fields per unit ε of the seed's protocols (the finite-strain result's keys)
    from the Voigt ones: shear e = (½, −½, 0), bulk (½, ½, 0), uniaxial (1, −ν, 0), xy (0, 0, 1).
    """
    uxx, uyy, uxy = voigt_fields["xx"], voigt_fields["yy"], voigt_fields["xy"]
    nu = C[0, 1] / C[1, 1] if C[1, 1] != 0 else 0.0
    return {"shear": 0.5 * (uxx - uyy), "bulk": 0.5 * (uxx + uyy),
            "uniaxial": uxx - nu * uyy, "xy": uxy.copy()}


#: the strain direction (Voigt) each derived modulus needs alone: e_dirᵀ C e_dir
DIRECTIONS = {"G": ("shear", (0.5, -0.5, 0.0)), "K": ("bulk", (0.5, 0.5, 0.0)),
              "G_xy": ("xy", (0.0, 0.0, 1.0))}


def strain_directions(components=None):
    """(names, E (k, 3)) of the strain directions the moduli ``components`` need: the three
    Voigt modes when C, Y or nu is asked for (or by default), else one direction per modulus
    among G (pure shear), K (bulk), G_xy (simple shear)."""
    if components is None or set(components) & {"C", "Y", "nu"}:
        return list(MODE_NAMES), np.eye(3)
    names, E = [], []
    for c in ("G", "K", "G_xy"):
        if c in components:
            names.append(DIRECTIONS[c][0])
            E.append(DIRECTIONS[c][1])
    return names, np.array(E)


def _directional_moduli(names, Cd) -> Moduli:
    """Moduli from the stiffness Cd (k, k) in the directions ``names`` (NaN where unknown)."""
    nan = float("nan")
    vals = {"G": nan, "K": nan, "G_xy": nan}
    for i, n in enumerate(names):
        key = {"shear": "G", "bulk": "K", "xy": "G_xy"}[n]
        vals[key] = float(Cd[i, i])
    return Moduli(np.full((3, 3), nan), vals["G"], vals["K"], nan, nan, vals["G_xy"])


def schur_moduli(model, mesh, *, solver="auto", zero_tol=ZERO_TOL, singular_tol=SINGULAR_TOL,
                 force_tol=MODULI_FORCE_TOL, rtol=SOLVE_RTOL, count_zero=True,
                 iterative_rtol=ITERATIVE_RTOL, spectrum=False, relax_force_tol=None,
                 reuse=None, components=None) -> ModuliResult:
    """Affine and relaxed moduli at the given state (no relaxation).

    Parameters
    ----------
    model : Model
    mesh : PolygonMesh
        A force-balanced state (else the result is flagged ``not_converged``).
    solver : str
        A direct backend (:func:`polymech.linalg.available_backends`; ``auto`` = fastest),
        or an iterative one, ``minres`` or ``cg`` (AMG-preconditioned; zero modes are then
        not counted, the solve stops at ``iterative_rtol``).
    zero_tol : float
        Eigenvalues with |λ| ≤ zero_tol × the eigenvalue scale count as zero modes.
    singular_tol : float
        Flag ``singular`` when ‖Π_null Ξ‖/‖Ξ‖ exceeds this.
    force_tol : float
        Largest vertex force accepted as force balance.
    spectrum : bool
        Also compute the lowest eigenvalues of H and its smallest non-zero one
        (:func:`polymech.linalg.lowest_eigenvalues`; direct solvers only).
    relax_force_tol : float, optional
        The relaxation's own (possibly raised) force tolerance; force balance then accepts
        100 × it.
    reuse : Stability, optional
        The final check of a relaxation (``RelaxResult.linear``): when it belongs to this very
        mesh and the same fixed DOFs, its evaluation, mode count and factorization are used
        as they are (no assembly, no factorization), and its solves H⁺Ξ when it made them.
    components : sequence of str, optional
        Only these moduli (of C, G, K, Y, nu, G_xy): G, K or G_xy alone need one right-hand
        side each (pure shear, bulk, simple shear directions) instead of three; the others are
        NaN in the result. Default: everything.

    Returns
    -------
    ModuliResult
        ``n_rhs`` counts the right-hand sides solved here.
    """
    t0 = time.perf_counter()
    timings = {}
    backend = linalg.resolve_backend(solver, 2 * mesh.n_vertices)
    fixed = fixed_dofs(mesh)
    names, E = strain_directions(components)
    full = len(names) == 3 and np.array_equal(E, np.eye(3))
    reused = (reuse is not None and reuse.mesh is mesh and backend not in linalg.ITERATIVE
              and backend == reuse.factorizer.backend and count_zero
              and np.array_equal(reuse.solve.fixed, fixed)
              and np.isclose(reuse.solve.modes.tau, zero_tol * reuse.solve.scale, rtol=1e-12))
    if reused:
        ev, ps, fz = reuse.evaluation, reuse.solve, reuse.factorizer
        timings["reused"] = 1.0
    else:
        ev, ps = model.evaluate(mesh, order=2, mixed=True), None
    timings["assembly"] = time.perf_counter() - t0
    A = mesh.area()
    C_aff = ev.d2E_de2 / A
    Xi = ev.xi.copy()
    Xi[fixed] = 0.0
    B = Xi @ E.T  # (n, k): the forcing of each strain direction
    t1 = time.perf_counter()
    lowest, lam_nz = np.zeros(0), float("nan")
    n_fact, n_rhs = 0, 0
    if backend in linalg.ITERATIVE:
        free = np.setdiff1d(np.arange(2 * mesh.n_vertices), fixed)
        H = ev.hessian[free][:, free].tocsr()
        Xf, rep = linalg.iterative_solve(H, B[free], backend, rtol=iterative_rtol,
                                         zero_tol=zero_tol)
        X = np.zeros_like(B)
        X[free] = Xf
        n_rhs = B.shape[1]
        timings["preconditioner"] = rep.setup_seconds
        timings["solve"] = time.perf_counter() - t1 - rep.setup_seconds
        n_neg = n_zero = None
        tau = zero_tol * linalg.diag_scale(H)
    else:
        h_scale = (ps.scale if ps is not None else
                   linalg.eigenvalue_scale(ev.hessian, ev.d2E_de2, mesh.n_vertices,
                                           float(np.mean(mesh.edge_lengths()))))
        # Ξ at rounding level (it vanishes identically, e.g. by symmetry) is no forcing
        xi_zero = 1e-12 * np.sqrt(h_scale * max(float(np.abs(ev.d2E_de2).max()), 1e-300)
                                  / max(mesh.n_vertices, 1))
        if ps is None:
            fz = linalg.Factorizer(backend)
            ps = linalg.pinned_solve(ev.hessian, B, fixed, fz, zero_tol=zero_tol,
                                     scale=h_scale, rtol=rtol, zero_rhs=xi_zero,
                                     count_zero=count_zero)
            n_fact, n_rhs = ps.modes.n_factorizations, B.shape[1]
            X, rep = ps.X, ps.report
        elif ps.X is not None:  # the relaxation solved all three Voigt modes already
            X, rep = ps.X @ E.T, ps.report
        else:
            Hc = linalg.constrain(ev.hessian, fixed, ps.scale)
            X, rep = linalg.pinv_solve(Hc, B, ps.modes.factor, ps.modes.tau,
                                       singular=ps.modes.singular, rtol=rtol, zero_rhs=xi_zero)
            X[fixed] = 0.0
            n_rhs = B.shape[1]
        timings["factorization_and_solve"] = time.perf_counter() - t1
        mc = ps.modes
        n_neg, n_zero = mc.n_negative, mc.n_zero
        if spectrum:
            t3 = time.perf_counter()
            Hc = linalg.constrain(ev.hessian, fixed, ps.scale)
            lowest, lam_nz = linalg.lowest_eigenvalues(Hc, mc.factor, mc.tau, n_zero,
                                                       shift=mc.shift)
            timings["spectrum"] = time.perf_counter() - t3
        fz.close()
        tau = mc.tau
    Cd = E @ C_aff @ E.T - (B.T @ X) / A
    Cd = 0.5 * (Cd + Cd.T)
    U = (-X).reshape(-1, 2, X.shape[1])
    if mesh.periodic:
        U -= U.mean(axis=0, keepdims=True)
    fields = {name: U[:, :, k].copy() for k, name in enumerate(names)}
    if full:
        relaxed = Moduli.from_C(Cd)
        fields.update(protocol_fields(fields, Cd))
    else:
        relaxed = _directional_moduli(names, Cd)
    f = np.linalg.norm(ev.gradient, axis=1)
    maxf = float(f.max()) if len(f) else 0.0
    stress = ev.dE_de / A if mesh.periodic else None
    n_zero_total = None
    if n_zero is not None:
        n_zero_total = n_zero + (2 if mesh.periodic else 0)
    if relax_force_tol is not None:
        force_tol = max(force_tol, 100 * relax_force_tol)
    status, message = _status(maxf, force_tol, n_neg, rep, singular_tol, tau, n_zero_total,
                              relaxed.C if full else np.eye(3), iterative_rtol, names)
    timings["moduli_total"] = time.perf_counter() - t0
    return ModuliResult(
        affine=Moduli.from_C(C_aff), relaxed=relaxed, fields=fields, mesh=mesh,
        energy=float(ev.energy), area=float(A), max_force=maxf, stress=stress,
        n_zero_modes=n_zero_total, n_negative_modes=n_neg, null_fraction=rep.null_fraction,
        residual=rep.residual, status=status, message=message,
        solver=f"{backend}/{rep.method}" if backend not in linalg.ITERATIVE else rep.backend,
        method="schur", timings=timings, meta=dict(model.meta),
        solve_iterations=rep.iterations, tau=tau, lowest_eigenvalues=lowest,
        smallest_nonzero_eigenvalue=lam_nz, n_factorizations=n_fact, n_rhs=n_rhs,
    )


def _status(maxf, force_tol, n_neg, rep, singular_tol, tau, n_zero_total, C, iterative_rtol,
            names=MODE_NAMES):
    """The first problem of a Schur result, as (Status, message)."""
    if maxf > force_tol:
        return Status.NOT_CONVERGED, (f"the state is not force balanced (max vertex force "
                                      f"{maxf:.3g} > {force_tol:g})")
    if n_neg:
        return Status.UNSTABLE, (f"H has {n_neg} negative mode(s): the state is a saddle, not "
                                 "a minimum; moduli are not elastic constants")
    nullf = np.nan_to_num(np.asarray(rep.null_fraction, dtype=float), nan=0.0)
    if len(nullf) and nullf.max() > singular_tol:
        k = int(np.argmax(nullf))
        return Status.SINGULAR, (
            f"the strain forcing Xi_{names[k] if k < len(names) else MODE_NAMES[k]} has a component {nullf[k]:.3g} (relative "
            f"to |Xi|) on modes with |eigenvalue| <= tau = {tau:.2g} ({n_zero_total} such "
            "modes): zero (or nearly zero) modes couple to the strain at first order, so there "
            "is no linear response at this resolution — a one-sided response (kink), or a "
            "near-critical state whose soft modes fall below the zero threshold (e.g. p0 within "
            "~tau/r of p*; try a smaller zero_tol)")
    if rep.floppy:
        return Status.SINGULAR, (
            f"iterative solver ({rep.backend}) on a floppy state: H has zero modes (a "
            "null-space residual), and a Krylov solve cannot tell them from soft modes below "
            "tau, which it amplifies instead of filtering — the moduli are not trustworthy; use "
            "a direct solver (it counts and filters the zero modes)")
    if not rep.converged or rep.residual.max() > max(1e-6, 10 * iterative_rtol):
        return Status.NOT_CONVERGED, (f"the Schur solve did not converge (relative residual "
                                      f"{rep.residual.max():.3g})")
    if not np.isfinite(C).all():
        return Status.SINGULAR, "the stiffness contains non-finite entries"
    if C[1, 1] == 0:
        return Status.SINGULAR, "C22 = 0: Young's modulus and Poisson ratio undefined"
    return Status.OK, rep.note
