r"""Perimeter elasticity :math:`E = \sum_c \tfrac{\Gamma_c}{2}(P_c - P_{0,c})^2`.

Gradient :math:`\Gamma(P-P_0)\nabla P`; Hessian
:math:`\Gamma\,\nabla P\,\nabla P^{\mathsf T} + \Gamma(P-P_0)\nabla^2 P`, with
:math:`\nabla^2 P` the sum over sides of :math:`(I-\mathbf t\mathbf t^{\mathsf T})/L` blocks.
Not differentiable where a side has zero length; such states are flagged upstream.
"""

from __future__ import annotations

import numpy as np

from .. import geometry as geo
from .base import EnergyTerm, Local, per_element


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
        return PerimeterElasticity(per_element(self.Gamma, n_cells, "Gamma", nonnegative=True),
                                   per_element(self.P0, n_cells, "P0"))

    def parameters(self):
        return {"Gamma": self.Gamma, "P0": self.P0}

    def local(self, Y, ids, order=2):
        G, P0 = self.Gamma[ids], self.P0[ids]
        e = geo.edge_vectors(Y)
        L = np.linalg.norm(e, axis=-1)
        P = L.sum(axis=-1)
        dP = P - P0
        out = Local(0.5 * G * dP * dP)
        if order >= 1:
            t = e / L[..., None]
            gP = geo.polygon_perimeter_gradient(t)
            out.gradient = (G * dP)[:, None, None] * gP
            if order >= 2:
                h = G[:, None, None, None, None] * (
                    gP[:, :, :, None, None] * gP[:, None, None, :, :])
                geo.add_perimeter_hessian(h, G * dP, t, L)
                out.hessian = h
        return out

    def change(self, Y, dY, ids):
        G, P0 = self.Gamma[ids], self.P0[ids]
        P = geo.polygon_perimeter(Y)
        d = geo.perimeter_change(Y, dY)
        return 0.5 * G * d * (d + 2.0 * (P - P0))
