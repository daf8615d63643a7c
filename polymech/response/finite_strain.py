r"""The seed's finite-strain protocol: deform, relax at fixed topology, modulus = 2δE/(A ε²).

Deformations (CONVENTIONS.md §3), applied to vertices and box, from a relaxed stress-free state
of area A:

=========  =====================================  ============================  ==============
protocol   F                                      relaxed during the step        modulus
=========  =====================================  ============================  ==============
shear      diag(1 + ε/2, 1/(1 + ε/2))             vertices                       G
bulk       √(1+ε) I                               vertices                       K
uniaxial   diag(1 + ε, 1 + e_yy)                  vertices and the box height    Y; ν = −e_yy/ε
xy         I + (ε/2)(e_x e_yᵀ + e_y e_xᵀ)         vertices                       G_xy
=========  =====================================  ============================  ==============

``scheme="one-sided"`` uses +ε only (the seed's; error O(ε)); ``"central"`` averages ±ε, which
cancels the odd terms (error O(ε²)). The affine ("constrained") moduli are the same protocols
without relaxing the vertices. δE is computed per element without cancellation, so small ε
does not drown in the rounding of E. The result is a :class:`~polymech.response.types.ModuliResult`
like the Schur path's, with the non-affine fields (x_relaxed − x_affine)/ε per protocol; its C
is assembled from the measured moduli (C12 = K − G, C66 = G_xy, C11 = Y + ν C12,
C22 = 2(K + G) − C11).
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import ParameterError, PolymechError
from ..relaxation import RelaxOptions, relax
from ..status import Status
from ..tolerances import STRAIN_EPS
from .types import Moduli, ModuliResult

PROTOCOLS = ("shear", "bulk", "uniaxial", "xy")


def protocol_F(name, eps, eyy=0.0):
    """Deformation gradient (2, 2) of a protocol at strain ``eps``."""
    if name == "shear":
        return np.diag([1 + eps / 2, 1 / (1 + eps / 2)])
    if name == "bulk":
        return np.sqrt(1 + eps) * np.eye(2)
    if name == "uniaxial":
        return np.diag([1 + eps, 1 + eyy])
    if name == "xy":
        return np.array([[1.0, eps / 2], [eps / 2, 1.0]])
    raise ParameterError(f"unknown protocol {name!r} (choose from {', '.join(PROTOCOLS)})")


def _deform(mesh, F):
    return mesh.with_geometry(mesh.vertices @ F.T, mesh.box @ F.T)


def moduli_from_protocols(G, K, Y, nu, G_xy) -> Moduli:
    """A :class:`Moduli` holding the measured values, with C assembled from them."""
    c12 = K - G
    c11 = Y + nu * c12
    c22 = 2 * (K + G) - c11
    C = np.array([[c11, c12, 0.0], [c12, c22, 0.0], [0.0, 0.0, G_xy]])
    return Moduli(C, float(G), float(K), float(Y), float(nu), float(G_xy))


def finite_strain_moduli(model, mesh, *, eps=STRAIN_EPS, scheme="one-sided", relax_tol=1e-11,
                         solver="auto", max_iter=100) -> ModuliResult:
    """Affine and relaxed moduli of the reference state ``mesh`` by finite strain.

    Parameters
    ----------
    model : Model
    mesh : PolygonMesh
        A relaxed, stress-free, periodic reference state.
    eps : float
        Strain amplitude ε.
    scheme : {"one-sided", "central"}
    relax_tol : float
        Force (and, for uniaxial, stress) tolerance of each relaxation.
    """
    if not mesh.periodic:
        raise PolymechError("the finite-strain protocol needs a periodic mesh (a box to deform)")
    if scheme not in ("one-sided", "central"):
        raise PolymechError(f"scheme must be 'one-sided' or 'central', got {scheme!r}")
    eps = float(eps)
    t0 = time.perf_counter()
    A0 = mesh.area()
    Y0 = mesh.corner_positions()
    asm = model.assembler
    E0 = asm.energy(Y0)
    signs = (1.0,) if scheme == "one-sided" else (1.0, -1.0)
    rel, aff, fields = {}, {}, {}
    per_sign = {sg: {} for sg in signs}  # one-sided relaxed values of each sign
    statuses = []
    n_iter = 0
    for name in PROTOCOLS:
        dE_r, dE_a, nus, nus_a, disp = [], [], [], [], []
        for sgn in signs:
            e = sgn * eps
            box_modes = (False, True, False) if name == "uniaxial" else False
            if name == "uniaxial":
                eyy_a = _affine_height(asm, mesh, Y0, e)
                nus_a.append(-eyy_a / e)
                Fa = protocol_F(name, e, eyy_a)
            else:
                Fa = protocol_F(name, e)
            start = _deform(mesh, protocol_F(name, e))
            dE_a.append(asm.energy_change(Y0, _deform(mesh, Fa).corner_positions() - Y0))
            # the seed relaxes to an energy minimum: saddle escapes on (a strained symmetric
            # state can be a saddle), topology frozen in linear response
            opts = RelaxOptions(box=box_modes, force_tol=relax_tol, stress_tol=relax_tol,
                                solver=solver, escape_saddles=True, max_iter=max_iter,
                                t1=False)
            rr = relax(model, start, opts)
            n_iter += rr.n_iter
            statuses.append((name, sgn, rr.status, rr.message))
            dE_r.append(asm.energy_change(Y0, rr.mesh.corner_positions() - Y0))
            per_sign[sgn][name] = float(2.0 * dE_r[-1] / (A0 * eps * eps))
            Ff = np.linalg.solve(mesh.box, rr.mesh.box).T  # box' = box Fᵀ
            if name == "uniaxial":
                nus.append(-(Ff[1, 1] - 1.0) / e)
                per_sign[sgn]["nu"] = nus[-1]
            u = rr.mesh.vertices - mesh.vertices @ Ff.T
            disp.append(sgn * (u - u.mean(axis=0)) / eps)
        denom = A0 * eps * eps * len(signs) / 2.0
        rel[name] = float(sum(dE_r) / denom)
        aff[name] = float(sum(dE_a) / denom)
        if name == "uniaxial":
            rel["nu"] = float(np.mean(nus))
            aff["nu"] = float(np.mean(nus_a))
        fields[name] = np.mean(disp, axis=0)
    # the Voigt fields (per unit e_xx, e_yy) are combinations of the shear and bulk ones
    fields["xx"] = fields["bulk"] + fields["shear"]
    fields["yy"] = fields["bulk"] - fields["shear"]
    relaxed = moduli_from_protocols(rel["shear"], rel["bulk"], rel["uniaxial"], rel["nu"],
                                    rel["xy"])
    affine = moduli_from_protocols(aff["shear"], aff["bulk"], aff["uniaxial"], aff["nu"],
                                   aff["xy"])
    ev = model.evaluate(mesh, order=1, mixed=True)
    f = np.linalg.norm(ev.gradient, axis=1)
    bad = [s for s in statuses if s[2] != Status.OK]
    status, message = Status.OK, ""
    if bad:
        name, sgn, st, msg = bad[0]
        status = st
        message = f"relaxation of the {name} step (eps = {sgn * eps:g}) ended {st}: {msg}"
    return ModuliResult(
        affine=affine, relaxed=relaxed, fields=fields, mesh=mesh, energy=float(E0),
        area=float(A0), max_force=float(f.max()), stress=ev.dE_de / A0, n_zero_modes=None,
        n_negative_modes=None, null_fraction=np.full(3, np.nan), residual=np.full(3, np.nan),
        status=status, message=message, solver=solver, method=f"finite-strain/{scheme}",
        timings={"finite_strain": time.perf_counter() - t0},
        meta={**model.meta, "eps": eps, "newton_iter": n_iter,
              "one_sided": {("+" if sg > 0 else "-"): {
                  "G": v["shear"], "K": v["bulk"], "Y": v["uniaxial"], "nu": v["nu"],
                  "G_xy": v["xy"]} for sg, v in per_sign.items()}},
    )


def _affine_height(asm, mesh, Y0, e, iters=6):
    """Box-height strain e_yy minimizing the affine energy at uniaxial strain e (vertices
    carried by F = diag(1+e, 1+e_yy)), by Newton on ∂E/∂e_yy = σ_yy A / (1 + e_yy)."""
    eyy = 0.0
    for _ in range(iters):
        m = _deform(mesh, protocol_F("uniaxial", e, eyy))
        ev = asm.evaluate(m.corner_positions(), order=2, mixed=True)
        g = ev.dE_de[1] / (1 + eyy)
        h = ev.d2E_de2[1, 1] / (1 + eyy) ** 2
        if h <= 0:
            break
        step = g / h
        eyy -= step
        if abs(step) < 1e-15 * max(1.0, abs(eyy)):
            break
    return float(eyy)
