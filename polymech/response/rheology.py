r"""Frequency-dependent (viscoelastic) moduli G′(ω), G″(ω) from the Hessian (CONVENTIONS.md §7).

Overdamped vertices with friction ζ against the affine flow of the box, under a box strain
e(t) = e0 exp(iωt), obey ζ u̇ = −H u − Ξ e, so the complex stiffness is

.. math::

    C^*(\omega) = C_{\mathrm{aff}} - \frac1A\,\Xi^{\mathsf T}(H + i\omega Z)^{-1}\Xi ,

Z = diag(ζ) per DOF (a scalar ζ or one per vertex). ω → 0 gives the relaxed (Schur) stiffness,
ω → ∞ the affine one; storage and loss moduli are the real and imaginary parts of G*, K*, Y*,
ν*, G_xy* computed from C* by the §3 formulas (the loss of G, K, Y, G_xy is ≥ 0). Zero modes of
H that couple to the strain (Ξ has a component on them) make the loss diverge as 1/ω — a fluid:
they are counted (the rank of that component, ≤ 3) and their term D/ω is kept exactly
(``fluidity`` D, C* ≈ … + iD/ω).

Two routes:

``method="fast"`` (default)
    One factorization for every frequency (the one the static moduli make, or the
    relaxation's, reused): an extended block Krylov reduction of the transfer function
    (:mod:`polymech.response.rheology_reduced`) with an error estimate, grown until it is below
    ``tol`` at every requested frequency. The result keeps the reduced model: a discrete
    relaxation spectrum (rates and strengths, a generalized Maxwell model), cheap to evaluate
    at any other ω (:meth:`RheologyResult.at`).
``method="exact"``
    A sparse complex solve per frequency (:mod:`polymech.response.rheology_exact`).

Translations are not pinned in the dynamics (pinning one vertex holds it against the flow;
see :mod:`polymech.response.rheology_frame`); on an open patch the boundary is clamped.
:mod:`polymech.response.rheology_time` is the time-domain cross-check.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from .. import linalg
from ..assembly import fixed_dofs
from ..box import MODE_NAMES
from ..errors import ParameterError
from ..status import Status
from ..tolerances import (MODULI_FORCE_TOL, RHEOLOGY_EXACT_RTOL, RHEOLOGY_MAX_BASIS,
                          RHEOLOGY_TOL, SINGULAR_TOL, ZERO_TOL)
from .rheology_exact import exact_response, exact_solver
from .rheology_frame import build_frame, friction_per_dof
from .rheology_reduced import reduce
from .schur import protocol_fields
from .types import Moduli, ModuliResult, json_number

log = logging.getLogger(__name__)

METHODS = ("fast", "exact")
#: the moduli derived from C* (CONVENTIONS.md §3), in output order
NAMES = ("G", "K", "Y", "nu", "G_xy")
#: Voigt directions d with modulus = dᵀ C d (pure shear, bulk, simple shear)
DIRECTIONS = {"shear": np.array([0.5, -0.5, 0.0]), "bulk": np.array([0.5, 0.5, 0.0]),
              "xy": np.array([0.0, 0.0, 1.0]), "xx": np.array([1.0, 0.0, 0.0]),
              "yy": np.array([0.0, 1.0, 0.0])}
#: the direction of each modulus that is a quadratic form of C
MODULUS_DIRECTION = {"G": "shear", "K": "bulk", "G_xy": "xy"}


# ---------------------------------------------------------------------------- input checks
def check_omega(omega) -> np.ndarray:
    """Frequencies as a 1-D float array; :class:`ParameterError` unless all are finite > 0."""
    try:
        om = np.atleast_1d(np.asarray(omega, dtype=float))
    except (TypeError, ValueError):
        raise ParameterError(f"omega must be numbers, got {omega!r}") from None
    if om.ndim != 1 or om.size == 0:
        raise ParameterError(f"omega must be a number or a 1-D list of numbers (shape "
                             f"{om.shape})")
    bad = ~np.isfinite(om)
    if bad.any():
        raise ParameterError(f"omega must be finite, got {om[bad][0]!r}")
    if (om <= 0).any():
        raise ParameterError(f"omega must be > 0 (ω = 0 is the static limit: use "
                             f"schur_moduli), got {om[om <= 0][0]!r}")
    return om


def check_friction(friction, n_vertices):
    """ζ as a float or a (V,) array; :class:`ParameterError` unless finite and > 0."""
    try:
        z = np.asarray(friction, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"friction must be a number or one per vertex, got "
                             f"{friction!r}") from None
    if z.ndim == 0:
        v = float(z)
        if not np.isfinite(v) or v <= 0:
            raise ParameterError(f"friction must be finite and > 0, got {v!r}")
        return v
    if z.shape != (n_vertices,):
        raise ParameterError(f"friction must be a scalar or one value per vertex "
                             f"({n_vertices},), got shape {z.shape}")
    if not np.isfinite(z).all() or (z <= 0).any():
        k = int(np.flatnonzero(~np.isfinite(z) | (z <= 0))[0])
        raise ParameterError(f"friction must be finite and > 0 at every vertex (vertex {k}: "
                             f"{z[k]!r})")
    return z.copy()


def check_tol(tol) -> float:
    """The fast route's tolerance: a float in (0, 1)."""
    try:
        t = float(tol)
    except (TypeError, ValueError):
        raise ParameterError(f"tol must be a number, got {tol!r}") from None
    if not (np.isfinite(t) and 0 < t < 1):
        raise ParameterError(f"tol must be in (0, 1), got {tol!r}")
    return t


# ---------------------------------------------------------------------------- derived moduli
def complex_moduli(C) -> dict:
    """G*, K*, Y*, ν*, G_xy* (each (m,) complex) from C* (m, 3, 3) by the §3 formulas (the
    correspondence principle: Y* = C11 − C12²/C22 is the uniaxial test with a free lateral
    side, its loss e^H C″ e ≥ 0)."""
    C = np.asarray(C)
    C = 0.5 * (C + np.swapaxes(C, -1, -2))
    c11, c22, c12, c66 = C[..., 0, 0], C[..., 1, 1], C[..., 0, 1], C[..., 2, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        Y = np.where(c22 != 0, c11 - c12 * c12 / np.where(c22 != 0, c22, 1), np.nan)
        nu = np.where(c22 != 0, c12 / np.where(c22 != 0, c22, 1), np.nan)
    return {"G": 0.25 * (c11 + c22 - 2 * c12), "K": 0.25 * (c11 + c22 + 2 * c12), "Y": Y,
            "nu": nu, "G_xy": c66}


def crossover_frequencies(omega, storage, loss, refine=None) -> list:
    """Frequencies where storage = loss (sign changes of G′ − G″ on the sorted grid).

    Parameters
    ----------
    omega, storage, loss : ndarray (m,)
    refine : callable, optional
        ω ↦ storage − loss at any ω (e.g. a reduced model); the root is then found by
        bisection in log ω, else interpolated linearly in log ω.
    """
    om = np.asarray(omega, dtype=float)
    order = np.argsort(om)
    om = om[order]
    g = (np.asarray(storage) - np.asarray(loss))[order]
    out = [float(w) for w in om[g == 0]]  # a grid point on the crossing
    for i in np.flatnonzero((np.sign(g[:-1]) * np.sign(g[1:])) < 0):
        a, b = np.log(om[i]), np.log(om[i + 1])
        if refine is None:
            t = g[i] / (g[i] - g[i + 1])
            out.append(float(np.exp(a + t * (b - a))))
            continue
        fa = g[i]
        for _ in range(60):
            m = 0.5 * (a + b)
            fm = float(refine(np.exp(m)))
            if np.sign(fm) == np.sign(fa):
                a, fa = m, fm
            else:
                b = m
        out.append(float(np.exp(0.5 * (a + b))))
    return sorted(out)


# ---------------------------------------------------------------------------- result
@dataclass
class RheologyResult:
    """The viscoelastic response of one state at a set of frequencies.

    Attributes
    ----------
    omega : ndarray (m,)
    C : complex ndarray (m, 3, 3)
        C*(ω), Voigt (CONVENTIONS.md §3).
    storage, loss : dict name → ndarray (m,)
        Real and imaginary parts of G*, K*, Y*, ν*, G_xy*.
    affine, relaxed : Moduli
        The ω → ∞ and ω → 0 limits (relaxed: the range part when zero modes couple).
    static : ModuliResult
        The static moduli of the same state with their diagnostics and non-affine fields
        (what a results file holds besides /rheology).
    method : {"fast", "exact"}
    solver : str
    friction : float or ndarray (V,)
    status : Status
    message : str
    n_zero_modes : int or None
        Zero modes of H, the two translations of a periodic mesh included.
    n_negative_modes : int or None
    n_coupled_modes : int
        Independent zero-mode directions the strain couples to (rank of Π_null Ξ̃, ≤ 3): > 0
        means a fluid, loss ∝ 1/ω at low ω.
    null_fraction : ndarray (3,)
        ‖Π_null Ξ̃_k‖ / ‖Ξ̃‖_F per strain mode.
    fluidity : ndarray (3, 3)
        D with C*(ω) → … + iD/ω at low ω (0 for a solid).
    error_estimate : ndarray (m,)
        Fast route: the estimated ‖ΔC*‖_F/‖C*‖_F; exact route: the relative residual of the
        solve.
    tol : float or None
        The fast route's target.
    reduced : ReducedModel or None
        The fast route's reduced model.
    n_basis : int
    n_factorizations : int
    timings : dict
    mesh, model : the state
    energy, area, max_force : float
    stress : ndarray (3,) or None
    """

    omega: np.ndarray
    C: np.ndarray
    storage: dict
    loss: dict
    affine: Moduli
    relaxed: Moduli
    static: ModuliResult
    method: str
    solver: str
    friction: object
    status: Status
    message: str
    n_zero_modes: int | None
    n_negative_modes: int | None
    n_coupled_modes: int
    null_fraction: np.ndarray
    fluidity: np.ndarray
    error_estimate: np.ndarray
    tol: float | None
    reduced: object = None
    n_basis: int = 0
    n_factorizations: int = 0
    timings: dict = field(default_factory=dict)
    mesh: object = None
    model: object = None
    energy: float = float("nan")
    area: float = float("nan")
    max_force: float = float("nan")
    stress: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """True when the status is ``ok``."""
        return self.status == Status.OK

    @property
    def slowest_rate(self) -> float:
        """The smallest non-zero relaxation rate (fast route: the smallest Ritz value above
        the zero-mode threshold, which the reduction resolves first): the longest relaxation
        time is ζ/rate. NaN without a reduced model or when every mode is a zero mode."""
        if self.reduced is None:
            return float("nan")
        th = self.reduced.theta[self.reduced.theta > self.reduced.tau]
        return float(th.min()) if len(th) else float("nan")

    def at(self, omega) -> np.ndarray:
        """C*(ω) (m, 3, 3) at other frequencies from the reduced model (fast route only)."""
        if self.reduced is None:
            raise ParameterError("only a fast-route result carries a reduced model; rerun "
                                 "rheology(..., omega=...) for new frequencies")
        return self.reduced.stiffness(check_omega(omega))

    def crossover(self, name="G") -> list:
        """Frequencies where the storage and loss of modulus ``name`` cross (G′ = G″)."""
        if name not in NAMES:
            raise ParameterError(f"unknown modulus {name!r} (choose from {', '.join(NAMES)})")
        red = self.reduced
        usable = red is not None and bool(np.isfinite(self.storage[name]).all())

        def refine(w):
            z = complex_moduli(red.stiffness([w]))[name][0]
            return z.real - z.imag
        return crossover_frequencies(self.omega, self.storage[name], self.loss[name],
                                     refine if usable else None)

    def relaxation_spectrum(self, name="G"):
        """The reduced model as a discrete relaxation spectrum (a generalized Maxwell model)
        of modulus ``name`` (G, K or G_xy).

        Returns
        -------
        rates : ndarray (k,)
            θ_r (relaxation times ζ/θ_r in the units of ω).
        strengths : ndarray (k,)
            g_r ≥ 0 with M*(ω) = M_aff − Σ_r g_r / (θ_r + iω) (plus the fluid term D/(iω)
            when zero modes couple).
        """
        if self.reduced is None:
            raise ParameterError("the relaxation spectrum comes with the fast route")
        if name not in MODULUS_DIRECTION:
            raise ParameterError("a relaxation spectrum is defined for "
                                 f"{', '.join(MODULUS_DIRECTION)}")
        d = DIRECTIONS[MODULUS_DIRECTION[name]]
        g = (self.reduced.beta @ d) ** 2 / self.reduced.area
        return self.reduced.theta.copy(), g

    def to_dict(self) -> dict:
        """The JSON object of ``polymech rheology --json`` (CONVENTIONS.md §7)."""
        C = np.asarray(self.C)
        out = {
            "omega": [float(w) for w in self.omega],
            "storage": {k: [json_number(x) for x in v] for k, v in self.storage.items()},
            "loss": {k: [json_number(x) for x in v] for k, v in self.loss.items()},
            "C": {"real": [[[json_number(x) for x in row] for row in c] for c in C.real],
                  "imag": [[[json_number(x) for x in row] for row in c] for c in C.imag]},
            "affine": self.affine.to_dict(),
            "relaxed": self.relaxed.to_dict(),
            "crossover": {k: self.crossover(k) for k in ("G", "K", "G_xy")},
            "status": str(self.status),
            "message": self.message,
            "method": self.method,
            "solver": self.solver,
            "friction": (float(self.friction) if np.ndim(self.friction) == 0
                         else "per-vertex"),
            "tol": self.tol,
            "error_estimate": [json_number(x) for x in self.error_estimate],
            "max_error_estimate": json_number(np.max(self.error_estimate))
            if len(self.error_estimate) else None,
            "n_basis": int(self.n_basis),
            "n_factorizations": int(self.n_factorizations),
            "n_zero_modes": self.n_zero_modes,
            "n_negative_modes": self.n_negative_modes,
            "n_coupled_modes": int(self.n_coupled_modes),
            "null_fraction": [json_number(x) for x in self.null_fraction],
            "fluidity": [[json_number(x) for x in row] for row in self.fluidity],
            "energy": json_number(self.energy),
            "area": json_number(self.area),
            "max_force": json_number(self.max_force),
            "stress": None if self.stress is None else [json_number(x) for x in self.stress],
            "n_cells": int(self.mesh.n_cells),
            "n_vertices": int(self.mesh.n_vertices),
            "timings": {k: float(v) for k, v in self.timings.items()},
        }
        out.update({k: v for k, v in self.meta.items() if k in ("p0", "r")})
        return out


# ---------------------------------------------------------------------------- the entry point
def _unpack_state(model, mesh):
    """(model, mesh, reuse, relax_result) from a mesh or a RelaxResult / ModuliResult."""
    rres = None
    if mesh is None and _is_result(model):  # rheology(result, None, omega)
        model, mesh = None, model
    if _is_result(mesh):
        res = mesh
        rres = res if hasattr(res, "linear") else getattr(res, "relax", None)
        model = res.model if getattr(res, "model", None) is not None else model
        mesh = res.mesh
    if model is None:
        raise ParameterError("rheology needs a model (the energy of the state)")
    reuse = getattr(rres, "linear", None)
    return model, mesh, reuse, rres


def _is_result(obj) -> bool:
    """A RelaxResult or ModuliResult (a state with its model), not a mesh."""
    return hasattr(obj, "mesh") and hasattr(obj, "status") and not hasattr(obj, "offsets")


def _alive(fz) -> bool:
    """A factorizer whose latest factorization can still be used (not closed)."""
    return fz.backend != "pardiso" or getattr(fz, "_handle", None) is not None


def _reusable(reuse, mesh, backend, zero_tol, friction) -> bool:
    if reuse is None or reuse.mesh is not mesh or np.ndim(friction) != 0:
        return False
    ps = reuse.solve
    return (backend == reuse.factorizer.backend and _alive(reuse.factorizer)
            and ps.modes.n_zero is not None and np.array_equal(ps.fixed, fixed_dofs(mesh))
            and np.isclose(ps.modes.tau, zero_tol * ps.scale, rtol=1e-12))


def rheology(model, mesh, omega, friction=1.0, *, method="fast", tol=RHEOLOGY_TOL,
             relax=False, relax_options=None, reuse=None, solver="auto", zero_tol=ZERO_TOL,
             singular_tol=SINGULAR_TOL, force_tol=MODULI_FORCE_TOL,
             max_basis=RHEOLOGY_MAX_BASIS) -> RheologyResult:
    """Complex moduli C*(ω) of a state with overdamped vertices (CONVENTIONS.md §7).

    Parameters
    ----------
    model : Model or None
        The energy (None when ``mesh`` is a result that carries its model; a result may
        also be given here, with ``mesh=None``).
    mesh : PolygonMesh, RelaxResult or ModuliResult
        The reference state: force balanced (else the result is flagged ``not_converged``).
        A :class:`~polymech.relaxation.RelaxResult` brings its model and its final
        factorization (reused by the fast route when the friction is a scalar).
    omega : float or array_like (m,)
        Frequencies > 0, in units of K A0 / ζ.
    friction : float or ndarray (V,)
        ζ per vertex (> 0), of ``mesh``'s vertices (with ``relax``, of the input mesh's: each
        relaxed vertex takes its input vertex's ζ, ``RelaxResult.vertex_ids``, through T2s,
        dissolved two-fold vertices and split higher-order ones).
    method : {"fast", "exact"}
    tol : float
        Fast route: target relative error ‖ΔC*‖_F/‖C*‖_F (estimated) at every ω.
    relax : bool
        Relax ``mesh`` first (vertices, box, T1; ``relax_options``).
    reuse : Stability, optional
        A relaxation's final check of this very mesh (``RelaxResult.linear``).
    solver : str
        Direct backend (``auto``: PARDISO where present).
    zero_tol, singular_tol, force_tol : float
        As for :func:`~polymech.response.schur.schur_moduli`; a zero-mode component of Ξ̃
        above ``singular_tol`` (relative) counts as coupled.
    max_basis : int
        Fast route: largest reduced basis.

    Returns
    -------
    RheologyResult

    Raises
    ------
    ParameterError
        ω ≤ 0 or not finite, friction ≤ 0 or not finite or of the wrong shape, an unknown
        method, a tolerance outside (0, 1).
    """
    t0 = time.perf_counter()
    om = check_omega(omega)
    if method not in METHODS:
        raise ParameterError(f"unknown method {method!r} (choose from {', '.join(METHODS)})")
    tol = check_tol(tol)
    if int(max_basis) < 6:
        raise ParameterError(f"max_basis must be >= 6, got {max_basis}")
    linalg.check_solver_name(solver)
    if solver in linalg.ITERATIVE:
        raise ParameterError(f"rheology needs a direct solver (got '{solver}')")
    model, mesh, found_reuse, rres = _unpack_state(model, mesh)
    reuse = reuse if reuse is not None else found_reuse
    timings = {}
    if relax:
        from .pipeline import relax_options_for
        from ..relaxation import relax as _relax

        friction = check_friction(friction, mesh.n_vertices)  # one per vertex of the input
        rres = _relax(model, mesh, relax_options_for(relax_options, None, solver))
        timings["relax"] = rres.timings.get("total", 0.0)
        mesh, model, reuse = rres.mesh, rres.model, rres.linear
        if np.ndim(friction):  # follows its vertex through T2s, dissolves and splits
            friction = friction[rres.vertex_ids]
    friction = check_friction(friction, mesh.n_vertices)
    backend = linalg.resolve_backend(solver)
    exact_backend = exact_solver(solver) if method == "exact" else None
    if rres is not None and rres.status in (Status.COLLAPSED, Status.INTERRUPTED):
        return _undefined(model, mesh, om, friction, method, rres, timings, t0)

    # ---- the static problem: evaluation, mode count, pinned factorization (or reuse)
    t1 = time.perf_counter()
    if solver in ("auto", None) and reuse is not None:
        backend = reuse.factorizer.backend  # what the relaxation chose (dense when small)
    use = _reusable(reuse, mesh, backend, zero_tol, friction)
    ev = reuse.evaluation if use else model.evaluate(mesh, order=2, mixed=True)
    timings["assembly"] = time.perf_counter() - t1
    t1 = time.perf_counter()
    own = not use
    fz = reuse.factorizer if use else linalg.Factorizer(backend)
    n_fact0 = fz.n_factorizations
    frame = build_frame(ev, mesh, friction, fz, zero_tol=zero_tol,
                        reuse=reuse.solve if use else None)
    if use:
        timings["reused"] = 1.0
    A = float(mesh.area())
    C_aff = ev.d2E_de2 / A
    Xt = frame.Xi
    # Ξ at rounding level (it vanishes identically, e.g. by symmetry) is no forcing — the
    # Schur path's threshold, in the scaled frame
    h_scale = linalg.eigenvalue_scale(ev.hessian, ev.d2E_de2, mesh.n_vertices,
                                      float(np.mean(mesh.edge_lengths())))
    xi_zero = 1e-12 * np.sqrt(h_scale * max(float(np.abs(ev.d2E_de2).max()), 1e-300)
                              / max(mesh.n_vertices, 1)) * float(frame.d.max())
    if float(np.linalg.norm(Xt)) <= xi_zero:
        Xt = np.zeros_like(Xt)
    B = frame.null_project(Xt)
    Xr = frame.range_project(Xt)
    nx = max(float(np.linalg.norm(Xt)), 1e-300)
    null_fraction = np.linalg.norm(B, axis=0) / nx
    sv = np.linalg.svd(B, compute_uv=False) if B.size else np.zeros(0)
    n_coupled = int((sv > singular_tol * nx).sum())
    gram = B.T @ B
    Xs, static_residual = frame.pinned_solve(Xr)
    Xs = frame.range_project(Xs)
    C_rel = C_aff - (Xr.T @ Xs) / A
    C_rel = 0.5 * (C_rel + C_rel.T)
    timings["static"] = time.perf_counter() - t1

    # ---- the frequency response
    t1 = time.perf_counter()
    reduced, n_basis, rep = None, 0, None
    if method == "fast":
        reduced, rep = reduce(frame, Xr, Xs, om, tol, C_aff=C_aff, area=A, null_gram=gram,
                              max_size=int(min(max_basis, frame.n)))
        C = reduced.stiffness(om)
        est = reduced.error_estimate(om)
        n_basis = reduced.size
        solver_name = f"{fz.backend}/extended-krylov"
        timings["reduction"] = time.perf_counter() - t1
        n_fact = fz.n_factorizations - n_fact0
    else:
        H, Xi = ev.hessian, np.array(ev.xi, dtype=float)
        if len(frame.clamped):
            H = linalg.constrain(H, frame.clamped, linalg.diag_scale(H))
            Xi[frame.clamped] = 0.0
        P, L, erep = exact_response(H, Xi, friction_per_dof(friction, mesh.n_vertices), om,
                                    solver=exact_backend, rtol=RHEOLOGY_EXACT_RTOL)
        Pr = 0.5 * (P.real + np.swapaxes(P.real, 1, 2))
        C = (C_aff[None] - Pr / A) + 1j * (L / A)
        est = erep.residual
        solver_name = f"{erep.solver}/complex-solve"
        timings["exact"] = erep.seconds
        n_fact = fz.n_factorizations - n_fact0 + erep.n_factorizations
    if own:
        fz.close()

    # ---- diagnostics and status
    static = _static_result(model, mesh, ev, frame, C_aff, C_rel, Xs, A, null_fraction,
                            rres, backend)
    static.residual = np.full(3, static_residual)
    static.timings = dict(timings)
    cm = complex_moduli(C)
    storage = {k: np.real(cm[k]).astype(float) for k in NAMES}
    loss = {k: np.imag(cm[k]).astype(float) for k in NAMES}
    for k, dname in MODULUS_DIRECTION.items():  # quadratic forms: sums of squares, ≥ 0
        d = DIRECTIONS[dname]
        if reduced is not None:
            loss[k] = reduced.quadratic_loss(om, d)
        else:
            loss[k] = np.einsum("i,mij,j->m", d, L, d) / A
    relax_tol = None if rres is None else rres.force_tol
    status, message = _status(static.max_force, force_tol, relax_tol, frame, n_coupled,
                              null_fraction, gram / A, rep, est, C, method, rres)
    static.status, static.message = status, message
    timings["total"] = time.perf_counter() - t0
    n_zero = None if frame.n_zero is None else frame.n_zero + (2 if mesh.periodic else 0)
    return RheologyResult(
        omega=om, C=C, storage=storage, loss=loss, affine=Moduli.from_C(C_aff),
        relaxed=Moduli.from_C(C_rel), static=static, method=method, solver=solver_name,
        friction=friction, status=status, message=message, n_zero_modes=n_zero,
        n_negative_modes=frame.n_negative, n_coupled_modes=n_coupled,
        null_fraction=null_fraction, fluidity=gram / A, error_estimate=np.asarray(est),
        tol=tol if method == "fast" else None, reduced=reduced, n_basis=n_basis,
        n_factorizations=n_fact, timings=timings, mesh=mesh, model=model,
        energy=static.energy, area=A, max_force=static.max_force, stress=static.stress,
        meta=dict(model.meta))


def _static_result(model, mesh, ev, frame, C_aff, C_rel, Xs, A, null_fraction, rres,
                   backend) -> ModuliResult:
    """The static moduli of the state as a :class:`ModuliResult` (fields, counts, stress)."""
    U = -(frame.d[:, None] * Xs).reshape(-1, 2, 3)
    if mesh.periodic:
        U = U - U.mean(axis=0, keepdims=True)
    fields = {name: U[:, :, k].copy() for k, name in enumerate(MODE_NAMES)}
    fields.update(protocol_fields(fields, C_rel))
    f = np.linalg.norm(ev.gradient, axis=1)
    n_zero = None if frame.n_zero is None else frame.n_zero + (2 if mesh.periodic else 0)
    res = ModuliResult(
        affine=Moduli.from_C(C_aff), relaxed=Moduli.from_C(C_rel), fields=fields, mesh=mesh,
        energy=float(ev.energy), area=A, max_force=float(f.max()) if len(f) else 0.0,
        stress=ev.dE_de / A if mesh.periodic else None, n_zero_modes=n_zero,
        n_negative_modes=frame.n_negative, null_fraction=null_fraction,
        residual=np.zeros(3), solver=backend, method="schur", meta=dict(model.meta),
        tau=frame.tau, model=model, relax=rres)
    if rres is not None:
        res.n_t1, res.n_t2, res.t2_cells = rres.n_t1, rres.n_t2, rres.t2_cells
    return res


def _status(maxf, force_tol, relax_tol, frame, n_coupled, null_fraction, fluidity, rep, est,
            C, method, rres):
    """The first problem of a rheology result, as (Status, message)."""
    if rres is not None and rres.status != Status.OK:
        return rres.status, rres.message
    if relax_tol is not None:
        force_tol = max(force_tol, 100 * relax_tol)
    if maxf > force_tol:
        return Status.NOT_CONVERGED, (
            f"the state is not force balanced (max vertex force {maxf:.3g} > {force_tol:g}): "
            "C*(ω) is the linear response about an equilibrium; relax it first (relax=True, "
            "or pass a pm.relax result)")
    if frame.n_negative:
        return Status.UNSTABLE, (f"H has {frame.n_negative} negative mode(s): the state is a "
                                 "saddle, whose perturbations grow; C*(ω) is no viscoelastic "
                                 "modulus")
    if not np.isfinite(C).all():
        return Status.SINGULAR, "C*(ω) has non-finite entries"
    if method == "fast" and not rep.converged:
        return Status.NOT_CONVERGED, (
            f"the fast route stopped at {rep.size} basis vectors with an estimated relative "
            f"error {rep.estimate:.2g} > tol; raise max_basis or use method='exact'")
    if method == "exact" and np.max(est) > 1e-8:
        return Status.NOT_CONVERGED, (f"an exact solve reached only a relative residual "
                                      f"{np.max(est):.2g}")
    if n_coupled:
        k = int(np.argmax(null_fraction))
        return Status.OK, (
            f"{n_coupled} zero-mode direction(s) couple to the strain (largest null fraction "
            f"{null_fraction[k]:.2g}, mode {MODE_NAMES[k]}): a fluid, the loss diverges as "
            f"1/ω at low frequency (G″ → {_quadratic(fluidity, 'shear'):.3g}/ω)")
    nz = frame.n_zero or 0
    if nz:
        return Status.OK, (f"floppy state ({nz} zero modes besides the translations), none "
                           "coupled to the strain")
    return Status.OK, ""


def _quadratic(M, direction) -> float:
    d = DIRECTIONS[direction]
    return float(d @ M @ d)


def _undefined(model, mesh, om, friction, method, rres, timings, t0) -> RheologyResult:
    """A result without response (a collapsed relaxation): NaN arrays, status kept."""
    nan3 = np.full((3, 3), np.nan)
    m = len(om)
    C = np.full((m, 3, 3), np.nan + 0j)
    static = ModuliResult(
        affine=Moduli.from_C(nan3), relaxed=Moduli.from_C(nan3), fields={}, mesh=mesh,
        energy=rres.energy, area=float(abs(mesh.area())), max_force=rres.max_force,
        stress=rres.stress, n_zero_modes=None, n_negative_modes=rres.n_negative_modes,
        null_fraction=np.full(3, np.nan), residual=np.full(3, np.nan), status=rres.status,
        message=rres.message, relax=rres, model=model, meta=dict(model.meta))
    timings["total"] = time.perf_counter() - t0
    return RheologyResult(
        omega=om, C=C, storage={k: np.full(m, np.nan) for k in NAMES},
        loss={k: np.full(m, np.nan) for k in NAMES}, affine=static.affine,
        relaxed=static.relaxed, static=static, method=method, solver="", friction=friction,
        status=rres.status, message=rres.message, n_zero_modes=None,
        n_negative_modes=rres.n_negative_modes, n_coupled_modes=0,
        null_fraction=np.full(3, np.nan), fluidity=nan3, error_estimate=np.full(m, np.nan),
        tol=None, timings=timings, mesh=mesh, model=model, energy=rres.energy,
        area=static.area, max_force=rres.max_force, stress=rres.stress,
        meta=dict(model.meta))
