r"""Perimeter elasticity :math:`E = \sum_c \tfrac{\Gamma_c}{2}(P_c - P_{0,c})^2`.

Gradient :math:`\Gamma(P-P_0)\nabla P`; Hessian
:math:`\Gamma\,\nabla P\,\nabla P^{\mathsf T} + \Gamma(P-P_0)\nabla^2 P`, with
:math:`\nabla^2 P` the sum over sides of :math:`(I-\mathbf t\mathbf t^{\mathsf T})/L = \nu\nu^{\mathsf T}/L`
(side factors of the accumulator).
Not differentiable where a side has zero length; such states are flagged upstream.
"""

from __future__ import annotations

from .. import geometry as geo
from .base import EnergyTerm, per_element


class PerimeterElasticity(EnergyTerm):
    """Per-cell perimeter elasticity.

    Parameters
    ----------
    Gamma : float or array (C,)
        Perimeter stiffness, ≥ 0.
    P0 : float or array (C,)
        Preferred perimeter (may be negative: then it acts as a pure contractility).
    """

    support = "cells"
    name = "perimeter"

    def __init__(self, Gamma=1.0, P0=0.0):
        self.Gamma = Gamma
        self.P0 = P0

    def bind(self, n_cells, n_edges):
        """Γ and P0 broadcast to (C,) and checked (Γ ≥ 0)."""
        return PerimeterElasticity(per_element(self.Gamma, n_cells, "Gamma", nonnegative=True),
                                   per_element(self.P0, n_cells, "P0"))

    def parameters(self):
        """{'Gamma': (C,), 'P0': (C,)}."""
        return {"Gamma": self.Gamma, "P0": self.P0}

    def local(self, block, out, order=2):
        """Energy, gradient Γ(P−P0)∇P and Hessian Γ∇P∇Pᵀ + Γ(P−P0)Σ νν ᵀ/L of ``block``."""
        G, P0 = self.Gamma[block.ids], self.P0[block.ids]
        dP = block.P - P0
        out.energy += 0.5 * G * dP * dP
        if order >= 1:
            gP = block.gP
            out.gradient += (G * dP)[:, None, None] * gP
            if order >= 2:
                out.add_rank1(G, gP)
                out.add_sides((G * dP)[:, None] * block.inv_L, block.nu)

    def change(self, Y, dY, ids):
        """½Γ δP (δP + 2(P − P0)) with δP computed without cancellation, (n,)."""
        G, P0 = self.Gamma[ids], self.P0[ids]
        P = geo.polygon_perimeter(Y)
        d = geo.perimeter_change(Y, dY)
        return 0.5 * G * d * (d + 2.0 * (P - P0))
