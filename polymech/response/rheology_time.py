r"""The time-domain cross-check: oscillatory box strain on overdamped vertices, step by step.

The way rheology simulations measure G*(ω): impose e(t) = e0 s(t) sin(ωt) d on the box
(Voigt direction d, e.g. pure shear (½, −½, 0)), integrate the overdamped, fully non-linear
dynamics at fixed topology

.. math::

    Z\,\dot{\mathbf u} = -\,\partial E/\partial\mathbf u\,\big((I + e(t))\mathbf X + \mathbf u\big)

implicitly, and read storage and loss from the in-phase and out-of-phase parts of the stress
σ(t) = (1/A) ∂E/∂e (the derivative with respect to the strain that carries the reference
corners X, ``Assembler.evaluate(reference=X)``): σ(t) − σ0 = e0 [C′d sin ωt + C″d cos ωt].

* Schemes: backward Euler (order 1) and BDF2 (order 2; its first step is Euler); both
  L-stable. Each step's non-linear equations are solved by chord Newton iterations with one
  factorization of a/Δt Z + H0 for the whole run (H0 the reference Hessian).
* For the linear(ised) dynamics the discrete steady state is an exact discrete sinusoid, and
  it measures C*(s_h) with the scheme's symbol s_h = (1 − z⁻¹)/Δt (Euler) or
  (3 − 4z⁻¹ + z⁻²)/(2Δt) (BDF2), z = e^{iωΔt}, instead of s = iω: the discretisation error is
  O(ωΔt) resp. O((ωΔt)²) (:attr:`TimeDomainResult.symbol` gives s_h, so that the protocol
  itself can be checked against C*(s_h) to the non-linear error O(e0²)).
* Transients: the amplitude is switched on by a smooth (C^∞) ramp s(t) over ``ramp`` periods —
  it excites modes much slower than ω only super-algebraically little — then ``settle``
  periods pass before ``measure`` periods are fitted to sin, cos and a quadratic drift.
* The reference state is taken as it is: its residual forces and stress are subtracted.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .. import linalg
from ..assembly import fixed_dofs
from ..box import deformation_gradient
from ..errors import ParameterError
from ..tolerances import (TIME_DOMAIN_AMPLITUDE, TIME_DOMAIN_MEASURE, TIME_DOMAIN_RAMP,
                          TIME_DOMAIN_RTOL, TIME_DOMAIN_SETTLE, TIME_DOMAIN_STEPS)

log = logging.getLogger(__name__)

SCHEMES = ("euler", "bdf2")


@dataclass
class TimeDomainResult:
    """The outcome of :func:`oscillatory_strain`.

    Attributes
    ----------
    omega : float
    direction : ndarray (3,)
        Voigt direction d of the strain.
    column : complex ndarray (3,)
        C*d measured: the complex stress amplitude per unit strain amplitude.
    modulus : complex
        dᵀC*d (G* for the pure-shear direction, K* for bulk, G_xy* for xy).
    symbol : complex
        The scheme's discrete frequency s_h (→ iω as Δt → 0).
    scheme : str
    dt : float
    steps_per_period : int
    n_steps : int
    newton_iterations : int
        Chord iterations over the whole run.
    amplitude : float
    fit_residual : float
        RMS misfit of the stress fit relative to its amplitude.
    seconds : float
    seconds_per_step : float
    """

    omega: float
    direction: np.ndarray
    column: np.ndarray
    modulus: complex
    symbol: complex
    scheme: str
    dt: float
    steps_per_period: int
    n_steps: int
    newton_iterations: int
    amplitude: float
    fit_residual: float
    seconds: float
    seconds_per_step: float


def smooth_ramp(x) -> np.ndarray:
    """A C^∞ step: 0 for x ≤ 0, 1 for x ≥ 1, f(x)/(f(x) + f(1 − x)) with f = exp(−1/x)."""
    x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
    with np.errstate(divide="ignore", over="ignore"):
        f = np.where(x > 0, np.exp(-1.0 / np.where(x > 0, x, 1.0)), 0.0)
        g = np.where(x < 1, np.exp(-1.0 / np.where(x < 1, 1.0 - x, 1.0)), 0.0)
    return f / (f + g)


def scheme_symbol(scheme, omega, dt) -> complex:
    """The discrete frequency s_h of a scheme (it measures C*(s_h), not C*(iω))."""
    z = np.exp(1j * omega * dt)
    if scheme == "euler":
        return complex((1 - 1 / z) / dt)
    return complex((3 - 4 / z + 1 / z**2) / (2 * dt))


def _direction(direction) -> np.ndarray:
    from .rheology import DIRECTIONS

    if isinstance(direction, str):
        if direction not in DIRECTIONS:
            raise ParameterError(f"unknown strain direction {direction!r} (choose from "
                                 f"{', '.join(DIRECTIONS)}, or give a Voigt 3-vector)")
        return DIRECTIONS[direction].copy()
    d = np.asarray(direction, dtype=float)
    if d.shape != (3,) or not np.isfinite(d).all() or not d.any():
        raise ParameterError(f"a strain direction is a finite non-zero Voigt 3-vector, got "
                             f"{direction!r}")
    return d


def oscillatory_strain(model, mesh, omega, *, direction="shear",
                       amplitude=TIME_DOMAIN_AMPLITUDE, friction=1.0, scheme="bdf2",
                       steps_per_period=TIME_DOMAIN_STEPS, ramp=TIME_DOMAIN_RAMP,
                       settle=TIME_DOMAIN_SETTLE, measure=TIME_DOMAIN_MEASURE,
                       rtol=TIME_DOMAIN_RTOL, max_iter=20, solver="auto") -> TimeDomainResult:
    """Measure C*(ω)·d by integrating the overdamped dynamics under an oscillatory strain.

    Parameters
    ----------
    model : Model
    mesh : PolygonMesh
        The reference state (force balanced; its topology is kept).
    omega : float
        > 0.
    direction : str or ndarray (3,)
        ``shear`` (½, −½, 0), ``bulk`` (½, ½, 0), ``xy`` (0, 0, 1), ``xx``, ``yy`` or a Voigt
        vector.
    amplitude : float
        Strain amplitude e0 (the non-linear error is O(e0²) relative).
    friction : float or ndarray (V,)
    scheme : {"bdf2", "euler"}
    steps_per_period : int
    ramp, settle, measure : int
        Periods of the smooth amplitude ramp, of settling, of measurement.
    rtol : float
        Chord iterations stop when the step is below rtol × e0 × the mean edge length (or
        stagnates at rounding).

    Returns
    -------
    TimeDomainResult
    """
    from .rheology import check_friction, check_omega
    from .rheology_frame import friction_per_dof

    t0 = time.perf_counter()
    om = check_omega(omega)
    if om.size != 1:
        raise ParameterError("the time-domain protocol takes one frequency at a time")
    om = float(om[0])
    if scheme not in SCHEMES:
        raise ParameterError(f"unknown scheme {scheme!r} (choose from {', '.join(SCHEMES)})")
    d = _direction(direction)
    amplitude = float(amplitude)
    if not (np.isfinite(amplitude) and 0 < amplitude < 0.1):
        raise ParameterError(f"amplitude must be in (0, 0.1), got {amplitude!r}")
    for name, v, low in (("steps_per_period", steps_per_period, 4), ("ramp", ramp, 0),
                         ("settle", settle, 0), ("measure", measure, 1)):
        if int(v) != v or v < low:
            raise ParameterError(f"{name} must be an integer >= {low}, got {v!r}")
    N = int(steps_per_period)
    friction = check_friction(friction, mesh.n_vertices)
    zdof = friction_per_dof(friction, mesh.n_vertices)
    asm = model.assembler
    model.evaluate(mesh, order=1, mixed=False)  # topology check
    X = np.array(mesh.corner_positions())
    verts = mesh.indices
    ev0 = asm.evaluate(X, order=2, mixed=True, reference=X)
    g0 = ev0.gradient.reshape(-1)
    s0 = np.array(ev0.dE_de)
    A = float(mesh.area())
    clamped = np.zeros(0, dtype=np.int64) if mesh.periodic else fixed_dofs(mesh)
    dt = 2 * np.pi / (om * N)
    H0 = ev0.hessian
    scale = linalg.diag_scale(H0)
    lengths = float(np.mean(mesh.edge_lengths()))
    step_tol = rtol * amplitude * lengths
    backend = linalg.resolve_backend(solver)
    if backend in linalg.ITERATIVE:
        raise ParameterError(f"the time-domain protocol needs a direct solver (got '{solver}')")
    coef = {"euler": 1.0, "bdf2": 1.5}
    facts = {}

    def factor(a):
        # one factorizer per matrix: both the Euler start and the BDF2 steps stay factorized
        if a not in facts:
            J = sp.csr_matrix(H0 + sp.diags(a / dt * zdof))
            if len(clamped):
                J = linalg.constrain(J, clamped, scale + a / dt)
            fz = linalg.Factorizer(backend)
            facts[a] = (fz, fz.factorize(J))
        return facts[a][1]

    n_total = (int(ramp) + int(settle) + int(measure)) * N
    n_meas = int(measure) * N
    times = np.arange(1, n_total + 1) * dt
    env = smooth_ramp(times / (ramp * 2 * np.pi / om)) if ramp else np.ones(n_total)
    strain = amplitude * env * np.sin(om * times)
    u_prev2 = np.zeros(2 * mesh.n_vertices)
    u_prev = np.zeros(2 * mesh.n_vertices)
    u = np.zeros(2 * mesh.n_vertices)
    stress = np.zeros((n_meas, 3))
    n_it = 0
    kappa = None
    xi0 = np.array(ev0.xi)
    for step in range(n_total):
        first = step == 0
        a = coef["euler"] if (scheme == "euler" or first) else coef["bdf2"]
        pred = u if a == 1.0 else (4 * u - u_prev) / 3
        F = factor(a)
        Fm = deformation_gradient(strain[step] * d)
        x = 3 * u - 3 * u_prev + u_prev2  # quadratic extrapolation (zero history at the start)
        Y0 = X @ Fm.T
        last = np.inf
        for _ in range(max_iter):
            Y = Y0 + x.reshape(-1, 2)[verts]
            ev = asm.evaluate(Y, order=1, mixed=True, reference=X)
            n_it += 1
            R = (a / dt) * zdof * (x - pred) + (ev.gradient.reshape(-1) - g0)
            if len(clamped):
                R[clamped] = 0.0
            dx = F.solve(R)
            nd = float(np.linalg.norm(dx, np.inf))
            if nd >= 0.5 * last:  # stagnation at rounding: keep x
                dx[:] = 0.0
                break
            if np.isfinite(last):
                kappa = max(kappa, nd / last) if kappa is not None else nd / last
            x = x - dx
            # the chord iteration contracts by κ per step: after this update the error is
            # about κ·nd — done when that is below the tolerance
            if nd <= step_tol or (kappa is not None and kappa * nd <= step_tol):
                break
            last = nd
        u_prev2, u_prev, u = u_prev, u, x
        k = step - (n_total - n_meas)
        if k >= 0:
            # the stress at the updated x, to first order in the last (tiny) update
            stress[k] = (ev.dE_de - xi0.T @ dx - s0) / A
    for fz, _ in facts.values():
        fz.close()
    tm = times[n_total - n_meas:]
    tau = (tm - tm.mean()) / (tm[-1] - tm[0] + dt)
    basis = np.column_stack([np.sin(om * tm), np.cos(om * tm), np.ones_like(tm), tau, tau**2])
    coefs, *_ = np.linalg.lstsq(basis, stress, rcond=None)
    fit = basis @ coefs
    amp = max(float(np.abs(coefs[:2]).max()), 1e-300)
    misfit = float(np.sqrt(np.mean((stress - fit) ** 2))) / amp
    column = (coefs[0] + 1j * coefs[1]) / amplitude
    seconds = time.perf_counter() - t0
    return TimeDomainResult(
        omega=om, direction=d, column=column, modulus=complex(d @ column),
        symbol=scheme_symbol(scheme, om, dt), scheme=scheme, dt=dt, steps_per_period=N,
        n_steps=n_total, newton_iterations=n_it, amplitude=amplitude, fit_residual=misfit,
        seconds=seconds, seconds_per_step=seconds / n_total)
