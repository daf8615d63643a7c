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

Translations are pinned exactly (one vertex removed from the system; the fields are then shifted
to zero mean). On an open patch the boundary vertices follow the affine strain (clamped) and
only the interior relaxes. Further zero modes — thousands in the compatible regime — are
counted from the inertia of H ± τI and handled by :func:`polymech.solvers.pinv_solve`, which
reports ‖Π_null Ξ‖/‖Ξ‖. A state with a negative mode is flagged ``unstable``; one where Ξ has a
real component in null(H) (the response is a kink, not a curvature) is flagged ``singular``.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from . import solvers
from .box import MODE_NAMES
from .relax import RelaxOptions, RelaxResult, relax as _relax

log = logging.getLogger(__name__)

#: floppy states up to this many vertices are tested for a one-sided response automatically
AUTO_CHECK_VERTICES = 20000


@dataclass
class Moduli:
    """A 3×3 Voigt stiffness and the moduli derived from it.

    Attributes
    ----------
    C : ndarray (3, 3)
    G, K, Y, nu, G_xy : float
        Pure-shear, bulk, Young's modulus, Poisson ratio, simple-shear modulus
        (Y and nu are NaN when C22 = 0, and the owning result is flagged).
    """

    C: np.ndarray
    G: float
    K: float
    Y: float
    nu: float
    G_xy: float

    @classmethod
    def from_C(cls, C) -> "Moduli":
        C = 0.5 * (np.asarray(C, dtype=float) + np.asarray(C, dtype=float).T)
        c11, c22, c12, c66 = C[0, 0], C[1, 1], C[0, 1], C[2, 2]
        K = 0.25 * (c11 + c22 + 2 * c12)
        G = 0.25 * (c11 + c22 - 2 * c12)
        if c22 != 0:
            Y = c11 - c12 * c12 / c22
            nu = c12 / c22
        else:
            Y = nu = float("nan")
        return cls(C, float(G), float(K), float(Y), float(nu), float(c66))

    def to_dict(self) -> dict:
        return {"C": [[_num(x) for x in row] for row in self.C], "G": _num(self.G), "K": _num(self.K), "Y": _num(self.Y),
                "nu": _num(self.nu), "G_xy": _num(self.G_xy)}


def _num(x):
    x = float(x)
    return x if np.isfinite(x) else None


@dataclass
class ModuliResult:
    """Moduli of one state with every diagnostic needed to trust them.

    Attributes
    ----------
    affine, relaxed : Moduli
    fields : dict mode → ndarray (V, 2)
        Non-affine displacement per unit strain, modes ``xx``, ``yy``, ``xy``.
    mesh : PolygonMesh
        The state the moduli belong to (relaxed when relaxation ran).
    energy, area, max_force : float
    stress : ndarray (3,) or None
    n_zero_modes : int or None
        Eigenvalues of H with |λ| ≤ τ, the two pinned translations included.
    n_negative_modes : int or None
    lowest_eigenvalues : ndarray
        Lowest eigenvalues of the (pinned) H, when requested (``spectrum=True``).
    smallest_nonzero_eigenvalue : float
        Its smallest eigenvalue above τ (nan when not computed).
    null_fraction : ndarray (3,)
        ‖Π_null Ξ_k‖ / ‖Ξ‖ (Frobenius norm of all three columns).
    residual : ndarray (3,)
        Relative residual of the solve.
    status, message : str
    solver : str
    method : str
    relax : RelaxResult or None
    timings : dict
    """

    affine: Moduli
    relaxed: Moduli
    fields: dict
    mesh: object
    energy: float
    area: float
    max_force: float
    stress: np.ndarray | None
    n_zero_modes: int | None
    n_negative_modes: int | None
    null_fraction: np.ndarray
    residual: np.ndarray
    status: str = "ok"
    message: str = ""
    solver: str = ""
    method: str = "schur"
    n_t1: int = 0
    relax: RelaxResult | None = None
    timings: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)
    solve_iterations: list = field(default_factory=list)
    tau: float = 0.0
    check: dict | None = None
    model: object = None
    lowest_eigenvalues: np.ndarray = field(default_factory=lambda: np.zeros(0))
    smallest_nonzero_eigenvalue: float = float("nan")

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def to_dict(self) -> dict:
        """The JSON object of CONVENTIONS.md §5."""
        out = {
            "affine": self.affine.to_dict(),
            "relaxed": self.relaxed.to_dict(),
            "energy": float(self.energy),
            "area": float(self.area),
            "max_force": float(self.max_force),
            "stress": None if self.stress is None else [float(x) for x in self.stress],
            "n_cells": int(self.mesh.n_cells),
            "n_vertices": int(self.mesh.n_vertices),
            "n_zero_modes": self.n_zero_modes,
            "n_negative_modes": self.n_negative_modes,
            "n_t1": int(self.n_t1),
            "smallest_nonzero_eigenvalue": _num(self.smallest_nonzero_eigenvalue),
            "lowest_eigenvalues": [float(x) for x in self.lowest_eigenvalues],
            "null_fraction": [_num(x) for x in self.null_fraction],
            "residual": [_num(x) for x in self.residual],
            "solver": self.solver,
            "method": self.method,
            "status": self.status,
            "message": self.message,
            "timings": {k: float(v) for k, v in self.timings.items()},
        }
        if self.relax is not None:
            out["relax"] = {
                "status": self.relax.status, "n_iter": self.relax.n_iter,
                "escapes": len(self.relax.escapes), "used_fallback": self.relax.used_fallback,
                "n_t1": self.relax.n_t1, "min_edge": _num(self.relax.min_edge),
                "message": self.relax.message,
            }
        if self.check is not None:
            out["check"] = self.check
        out.update({k: v for k, v in self.meta.items() if k in ("p0", "r", "eps")})
        return out


def protocol_fields(voigt_fields, C) -> dict:
    """Non-affine fields per unit ε of the seed's protocols (the finite-strain result's keys)
    from the Voigt ones: shear e = (½, −½, 0), bulk (½, ½, 0), uniaxial (1, −ν, 0), xy (0, 0, 1).
    """
    uxx, uyy, uxy = voigt_fields["xx"], voigt_fields["yy"], voigt_fields["xy"]
    nu = C[0, 1] / C[1, 1] if C[1, 1] != 0 else 0.0
    return {"shear": 0.5 * (uxx - uyy), "bulk": 0.5 * (uxx + uyy),
            "uniaxial": uxx - nu * uyy, "xy": uxy.copy()}


def affine_moduli(model, mesh) -> Moduli:
    """C_aff = (1/A) ∂²E/∂e² at the state ``mesh`` (vertices carried by the strain)."""
    ev = model.evaluate(mesh, order=2, mixed=True)
    return Moduli.from_C(ev.d2E_de2 / mesh.area())


def free_dofs(mesh) -> np.ndarray:
    """DOFs that relax in linear response: all but vertex 0 (periodic; pins translations) or
    the interior vertices (open patch; the boundary is clamped to the affine strain)."""
    nv = mesh.n_vertices
    if mesh.periodic:
        return np.arange(2, 2 * nv)
    interior = np.setdiff1d(np.arange(nv), mesh.topology.boundary_vertices)
    return (2 * interior[:, None] + np.arange(2)).ravel()


def schur_moduli(model, mesh, *, solver="auto", zero_tol=1e-8, singular_tol=1e-6,
                 force_tol=1e-8, rtol=1e-13, count_zero=True,
                 iterative_rtol=1e-10, spectrum=False, relax_force_tol=None) -> ModuliResult:
    """Affine and relaxed moduli at the given state (no relaxation).

    Parameters
    ----------
    model : Model
    mesh : PolygonMesh
        A force-balanced state (else the result is flagged ``not_converged``).
    solver : str
        A direct backend (:func:`polymech.solvers.available_backends`; ``auto`` = fastest),
        or an iterative one, ``minres`` or ``cg`` (AMG-preconditioned; zero modes are then
        not counted, the solve stops at ``iterative_rtol``).
    zero_tol : float
        Eigenvalues with |λ| ≤ zero_tol × mean|diag H| count as zero modes.
    singular_tol : float
        Flag ``singular`` when ‖Π_null Ξ‖/‖Ξ‖ exceeds this.
    force_tol : float
        Largest vertex force accepted as force balance.
    spectrum : bool
        Also compute the lowest eigenvalues of H and its smallest non-zero one
        (:func:`polymech.solvers.lowest_eigenvalues`; direct solvers only).
    """
    t0 = time.perf_counter()
    timings = {}
    backend = solvers.resolve_backend(solver)
    ev = model.evaluate(mesh, order=2, mixed=True)
    timings["assembly"] = time.perf_counter() - t0
    A = mesh.area()
    C_aff = ev.d2E_de2 / A
    free = free_dofs(mesh)
    H = ev.hessian[free][:, free].tocsr()
    Xi = ev.xi[free]
    t1 = time.perf_counter()
    lowest, lam_nz = np.zeros(0), float("nan")
    if backend in solvers.ITERATIVE:
        X, rep = solvers.iterative_solve(H, Xi, backend, rtol=iterative_rtol,
                                         zero_tol=zero_tol)
        timings["preconditioner"] = rep.setup_seconds
        timings["solve"] = time.perf_counter() - t1 - rep.setup_seconds
        n_neg = n_zero = None
        tau = zero_tol * solvers.diag_scale(H)
    else:
        fz = solvers.Factorizer(backend)
        # the eigenvalue scale: H's diagonal, or the affine stiffness per vertex where H
        # vanishes (a state whose every mode is floppy)
        L2 = float(np.mean(mesh.edge_lengths())) ** 2  # d2E/de2 is an energy, H energy/length²
        h_scale = max(solvers.diag_scale(H) if H.nnz else 0.0,
                      float(np.abs(ev.d2E_de2).max()) / (max(mesh.n_vertices, 1) * L2))
        mc = solvers.count_modes(H, zero_tol, fz, need_zero=count_zero, scale=h_scale)
        timings["factorization"] = time.perf_counter() - t1
        n_neg, n_zero = mc.n_negative, mc.n_zero
        singular = (n_zero is None) or (n_zero > 0)
        t2 = time.perf_counter()
        # Ξ at rounding level (it vanishes identically, e.g. by symmetry) is no forcing
        xi_zero = 1e-12 * np.sqrt(h_scale * max(float(np.abs(ev.d2E_de2).max()), 1e-300)
                                  / max(mesh.n_vertices, 1))
        X, rep = solvers.pinv_solve(H, Xi, mc.factor_plus, mc.tau, singular=singular,
                                    rtol=rtol, zero_rhs=xi_zero)
        timings["solve"] = time.perf_counter() - t2
        if spectrum:
            t3 = time.perf_counter()
            lowest, lam_nz = solvers.lowest_eigenvalues(H, mc.factor_plus, mc.tau, n_zero)
            timings["spectrum"] = time.perf_counter() - t3
        fz.close()
        tau = mc.tau
    C = C_aff - (Xi.T @ X) / A
    U = np.zeros((mesh.n_vertices * 2, 3))
    U[free] = -X
    U = U.reshape(-1, 2, 3)
    if mesh.periodic:
        U -= U.mean(axis=0, keepdims=True)
    fields = {name: U[:, :, k].copy() for k, name in enumerate(MODE_NAMES)}
    fields.update(protocol_fields(fields, C))
    f = np.linalg.norm(ev.gradient, axis=1)
    maxf = float(f.max()) if len(f) else 0.0
    stress = ev.dE_de / A if mesh.periodic else None
    n_zero_total = None
    if n_zero is not None:
        n_zero_total = n_zero + (2 if mesh.periodic else 0)
    status, message = "ok", ""
    if relax_force_tol is not None:
        force_tol = max(force_tol, 100 * relax_force_tol)
    if maxf > force_tol:
        status = "not_converged"
        message = f"the state is not force balanced (max vertex force {maxf:.3g} > {force_tol:g})"
    elif n_neg:
        status = "unstable"
        message = (f"H has {n_neg} negative mode(s): the state is a saddle, not a minimum; "
                   "moduli are not elastic constants")
    elif np.nanmax(np.append(rep.null_fraction, 0.0)) > singular_tol:
        k = int(np.nanargmax(rep.null_fraction))
        status = "singular"
        message = (f"the strain forcing Xi_{MODE_NAMES[k]} has a component "
                   f"{rep.null_fraction[k]:.3g} (relative to |Xi|) on modes with |eigenvalue| "
                   f"<= tau = {tau:.2g} ({n_zero_total} such modes): zero (or nearly zero) modes "
                   "couple to the strain at first order, so there is no linear response at this "
                   "resolution — a one-sided response (kink), or a near-critical state whose "
                   "soft modes fall below the zero threshold (e.g. p0 within ~tau/r of p*; "
                   "try a smaller zero_tol)")
    elif getattr(rep, "floppy", False):
        status = "singular"
        message = (f"iterative solver ({rep.backend}) on a floppy state: H has zero modes "
                   "(a null-space residual), and a Krylov solve cannot tell them from soft modes "
                   "below tau, which it amplifies instead of filtering — the moduli are not "
                   "trustworthy; use a direct solver (it counts and filters the zero modes)")
    elif not rep.converged or rep.residual.max() > max(1e-6, 10 * iterative_rtol):
        status = "not_converged"
        message = f"the Schur solve did not converge (relative residual {rep.residual.max():.3g})"
    else:
        k22 = C[1, 1]
        if not np.isfinite(C).all():
            status, message = "singular", "the stiffness contains non-finite entries"
        elif k22 == 0:
            status, message = "singular", "C22 = 0: Young's modulus and Poisson ratio undefined"
    note = getattr(rep, "note", "")
    if note and status == "ok":
        message = note
    timings["moduli_total"] = time.perf_counter() - t0
    return ModuliResult(
        affine=Moduli.from_C(C_aff), relaxed=Moduli.from_C(C), fields=fields, mesh=mesh,
        energy=float(ev.energy), area=float(A), max_force=maxf, stress=stress,
        n_zero_modes=n_zero_total, n_negative_modes=n_neg, null_fraction=rep.null_fraction,
        residual=rep.residual, status=status, message=message,
        solver=f"{backend}/{rep.method}" if backend not in solvers.ITERATIVE else rep.backend,
        method="schur", timings=timings, meta=dict(model.meta),
        solve_iterations=rep.iterations, tau=tau, lowest_eigenvalues=lowest,
        smallest_nonzero_eigenvalue=lam_nz,
    )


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
        meta=dict(model.meta),
    )


def compute_moduli(model, mesh, *, relax=True, box=True, solver="auto", zero_tol=1e-8,
                   singular_tol=1e-6, relax_options: RelaxOptions | None = None,
                   method="schur", eps=1e-3, scheme="one-sided", check="auto",
                   spectrum=False) -> ModuliResult:
    """Relax ``mesh`` (vertices, and box unless ``box=False``), then the moduli.

    ``method="schur"`` (default): the sparse Schur complement (:func:`schur_moduli`).
    ``method="finite-strain"``: the seed's protocol (:func:`polymech.strain.
    finite_strain_moduli`) with strain ``eps`` and ``scheme`` ("one-sided" or "central").
    ``check=True`` recomputes the result by the other route (±ε finite strain at ε = 1e-4
    for a Schur result) and stores the disagreement and both one-sided values in
    ``result.check``; a response that differs between +ε and −ε is flagged ``singular``.
    ``check="auto"`` (default) does so for floppy states (zero modes beyond the translations)
    of up to ``AUTO_CHECK_VERTICES`` vertices; ``False`` never.

    The result's status is the first problem found: a relaxation that collapsed (then the
    moduli are NaN — a collapsed tissue has none), did not converge or stayed on a saddle, else
    the linear-response status of :func:`schur_moduli`.
    """
    t0 = time.perf_counter()
    rres = None
    state = mesh
    if relax:
        opts = relax_options or RelaxOptions()
        opts = RelaxOptions(**{**opts.__dict__, "box": box, "solver": solver})
        rres = _relax(model, mesh, opts)
        state = rres.mesh
        model = rres.model  # the final topology's (T1 swaps renumber edges)
        if rres.status == "collapsed":
            return _undefined(model, rres, time.perf_counter() - t0)
    if method == "schur":
        res = schur_moduli(model, state, solver=solver, zero_tol=zero_tol,
                           singular_tol=singular_tol, spectrum=spectrum,
                           relax_force_tol=None if rres is None else rres.force_tol)
    elif method == "finite-strain":
        from .strain import finite_strain_moduli

        res = finite_strain_moduli(model, state, eps=eps, scheme=scheme, solver=solver)
    else:
        from .errors import PolymechError

        raise PolymechError(f"unknown method {method!r} (schur or finite-strain)")
    res.relax = rres
    res.model = model
    if rres is not None:
        res.n_t1 = rres.n_t1
        res.timings = {"relax": rres.timings.get("total", 0.0), **res.timings}
        if rres.status != "ok":
            res.status, res.message = rres.status, rres.message
        elif rres.message and res.status == "ok":
            res.message = rres.message
    if (check == "auto" and res.method == "schur" and res.status == "ok"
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
    check = check is True
    if check and res.status in ("ok", "singular"):
        _apply_check(res, cross_check(model, res))
    res.timings["total"] = time.perf_counter() - t0
    return res


def cross_check(model, res, eps=1e-4, analytic_tol=1e-2) -> dict:
    """Recompute ``res`` by the other method and report the relative disagreement per modulus.

    A Schur result is checked against ±ε finite strain (central difference, error O(ε²));
    a finite-strain result against the Schur complement. The two one-sided values (+ε and −ε)
    are reported too: where they differ by more than ``analytic_tol`` of the stiffness scale
    (an analytic response gives O(ε)), the energy has a kink, not a curvature, and
    ``non_analytic`` lists the moduli concerned.
    """
    from .strain import finite_strain_moduli

    fs = finite_strain_moduli(model, res.mesh, eps=eps, scheme="central")
    other = schur_moduli(model, res.mesh) if res.method != "schur" else fs
    out = {"method": other.method, "status": other.status, "eps": eps,
           "one_sided": fs.meta["one_sided"]}
    for name in ("affine", "relaxed"):
        a, b = getattr(res, name), getattr(other, name)
        d = {}
        for k in ("G", "K", "Y", "nu", "G_xy"):
            x, y = getattr(a, k), getattr(b, k)
            # relative, with a floor of 1e-3 of K for moduli that vanish (G, Y compatible)
            floor = 1e-3 * max(abs(a.K), abs(b.K)) if k != "nu" else 1e-3
            scale = max(abs(x), abs(y), floor, 1e-300)
            d[k] = {"value": _num(y), "rel_diff": _num(abs(x - y) / scale)}
        out[name] = d
    out["max_rel_diff"] = max(v["rel_diff"] or 0.0 for n in ("affine", "relaxed")
                              for v in out[n].values())
    plus, minus = fs.meta["one_sided"]["+"], fs.meta["one_sided"]["-"]
    scale = max(abs(fs.affine.K), abs(fs.relaxed.K), 1e-300)
    out["non_analytic"] = [k for k in plus if abs(plus[k] - minus[k]) > analytic_tol * (
        scale if k != "nu" else 1.0)]
    return out


def _apply_check(res, chk):
    res.check = chk
    if chk["non_analytic"] and res.status == "ok":
        p, m = chk["one_sided"]["+"], chk["one_sided"]["-"]
        vals = ", ".join(f"{k}: {p[k]:.4g} (+eps) vs {m[k]:.4g} (-eps)"
                         for k in chk["non_analytic"])
        res.status = "singular"
        res.message = (f"non-analytic response: the one-sided finite-strain moduli differ ("
                       f"{vals}; eps = {chk['eps']:g}): zero modes relax the strain for one sign "
                       "only, the energy has a kink, not a curvature")
