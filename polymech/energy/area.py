r"""Area elasticity :math:`E = \sum_c \tfrac{K_c}{2}(A_c - A_{0,c})^2`.

Gradient :math:`K(A-A_0)\nabla A`; Hessian
:math:`K\,\nabla A\,\nabla A^{\mathsf T} + K(A-A_0)\nabla^2 A` (a rank-one factor and the
constant template ∂²A, see :mod:`polymech.geometry`).
"""

from __future__ import annotations


from .. import geometry as geo
from .base import EnergyTerm, per_element


class AreaElasticity(EnergyTerm):
    """Per-cell area elasticity.

    Parameters
    ----------
    K : float or array (C,)
        Area stiffness, ≥ 0.
    A0 : float or array (C,)
        Preferred area.
    """

    support = "cells"
    name = "area"

    def __init__(self, K=1.0, A0=1.0):
        self.K = K
        self.A0 = A0

    def bind(self, n_cells, n_edges):
        """K and A0 broadcast to (C,) and checked (K ≥ 0)."""
        return AreaElasticity(per_element(self.K, n_cells, "K", nonnegative=True),
                              per_element(self.A0, n_cells, "A0"))

    def parameters(self):
        """{'K': (C,), 'A0': (C,)}."""
        return {"K": self.K, "A0": self.A0}

    def local(self, block, out, order=2):
        """Energy, gradient K(A−A0)∇A and Hessian K∇A∇Aᵀ + K(A−A0)∂²A of ``block``."""
        K, A0 = self.K[block.ids], self.A0[block.ids]
        dA = block.A - A0
        out.energy += 0.5 * K * dA * dA
        if order >= 1:
            gA = block.gA
            out.gradient += (K * dA)[:, None, None] * gA
            if order >= 2:
                out.add_rank1(K, gA)
                out.add_template(K * dA, geo.area_hessian(block.k))

    def change(self, Y, dY, ids):
        """½K δA (δA + 2(A − A0)) with δA computed without cancellation, (n,)."""
        K, A0 = self.K[ids], self.A0[ids]
        A = geo.polygon_area(Y)
        d = geo.area_change(Y, dY)
        return 0.5 * K * d * (d + 2.0 * (A - A0))
