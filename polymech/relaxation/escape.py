"""Leaving saddles and creeping regions along negative-curvature directions: the lowest
eigenvector of the pinned vertex Hessian (shift-invert Lanczos with the relaxation's
factorizer), or a box mode of negative Schur complement with its non-affine vertex response;
then a line search over both signs and 19 step sizes."""

from __future__ import annotations

import numpy as np

from .. import linalg
from ..mesh.validate import self_intersections
from .state import Step


def lowest_vertex_mode(state, ev, fz, zero_tol):
    """(λ, Step) of the lowest eigenpair of the pinned vertex Hessian (scaled units), or
    None."""
    H = ev.hessian
    h = linalg.diag_scale(H)
    Hs = state.constrained(H, h) * (1.0 / h)
    lm = linalg.lowest_mode(Hs, fz, max(10 * zero_tol, 1e-8))
    if lm is None:
        return None
    lam, v = lm
    return lam, Step(v.reshape(-1, 2), np.zeros(3))


def box_mode(state, stab):
    """(λ, Step) of the lowest eigenpair of the box Schur complement, vertices following
    the non-affine response u = −H⁺Ξ δe."""
    md = state.modes
    w, V = np.linalg.eigh(stab.S[np.ix_(md, md)])
    de = np.zeros(3)
    de[md] = V[:, 0]
    du = -(stab.solve.X @ de).reshape(-1, 2)
    return float(w[0]), Step(du, de)


def line_search(state, step: Step, L):
    """The best step α·step over both signs and α = 1 % of L × 2^j (j = −12 … 6), measured
    by the cancellation-free energy change; (ΔE, Step) or None if none lowers the energy."""
    amax = step.size(L) or 1.0
    asm = state.assembler
    Y = state.corners()
    best = (0.0, None)
    for sign in (1.0, -1.0):
        for j in range(-12, 7):
            alpha = sign * 0.01 * L / amax * 2.0 ** j
            s = step * alpha
            Yn = Y + state.dcorners(s)
            if (state.mesh.cell_areas(Yn) <= 0).any() or self_intersections(state.mesh, Yn):
                continue
            dE = asm.energy_change(Y, state.dcorners(s))
            if dE < best[0]:
                best = (dE, s)
    return None if best[1] is None else best
