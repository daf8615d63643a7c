r"""Line tension :math:`E = \sum_e \Lambda_e L_e` over unique edges.

Gradient :math:`\pm\Lambda\mathbf t`; Hessian :math:`\pm\Lambda(I-\mathbf t\mathbf t^{\mathsf T})/L`
on the (a, a), (b, b) and (a, b), (b, a) blocks. Elements are edges: blocks (n, 2, 2).
"""

from __future__ import annotations

import numpy as np

from .. import geometry as geo
from .base import EnergyTerm, Local, per_element


class LineTension(EnergyTerm):
    """Per-edge line tension.

    Parameters
    ----------
    Lambda : float or array (E,)
        Tension of each unique edge (see :attr:`polymech.mesh.Topology.edges`); may be negative.
    """

    support = "edges"
    name = "tension"

    def __init__(self, Lambda=0.0):
        self.Lambda = Lambda

    def bind(self, n_cells, n_edges):
        return LineTension(per_element(self.Lambda, n_edges, "Lambda"))

    def parameters(self):
        return {"Lambda": self.Lambda}

    def remap(self, old_topology, new_topology):
        """Per-edge tensions on a new topology, matched by the (sorted) pair of cells an edge
        separates; edges that did not exist before (created by T1) get the mean tension of the
        edges that disappeared (of all edges if none did)."""
        lam = np.asarray(self.Lambda, dtype=float)
        if np.all(lam == lam[0]):
            return LineTension(float(lam[0]))
        oc = np.sort(old_topology.edges.cells, axis=1)
        nc = np.sort(new_topology.edges.cells, axis=1)
        table = {}
        for k, (c0, c1) in enumerate(map(tuple, oc)):
            table.setdefault((c0, c1), lam[k])
        new_keys = set(map(tuple, nc))
        gone = [lam[k] for k, key in enumerate(map(tuple, oc)) if key not in new_keys]
        fill = float(np.mean(gone)) if gone else float(lam.mean())
        return LineTension(np.array([table.get(tuple(key), fill) for key in nc]))

    def local(self, Y, ids, order=2):
        lam = self.Lambda[ids]
        e = Y[:, 1] - Y[:, 0]
        L = np.linalg.norm(e, axis=-1)
        out = Local(lam * L)
        if order >= 1:
            t = e / L[:, None]
            g = np.empty_like(Y)
            g[:, 0] = -lam[:, None] * t
            g[:, 1] = lam[:, None] * t
            out.gradient = g
            if order >= 2:
                M = lam[:, None, None] * (np.eye(2) - t[:, :, None] * t[:, None, :]) / L[:, None, None]
                h = np.empty((len(Y), 2, 2, 2, 2))  # (n, i, a, j, b)
                h[:, 0, :, 0, :] = M
                h[:, 1, :, 1, :] = M
                h[:, 0, :, 1, :] = -M
                h[:, 1, :, 0, :] = -M
                out.hessian = h
        return out

    def change(self, Y, dY, ids):
        lam = self.Lambda[ids]
        return lam * geo.length_change(Y[:, 1] - Y[:, 0], dY[:, 1] - dY[:, 0])
