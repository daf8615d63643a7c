r"""Line tension :math:`E = \sum_e \Lambda_e L_e` over unique edges.

Gradient :math:`\pm\Lambda\mathbf t`; Hessian :math:`\pm\Lambda(I-\mathbf t\mathbf t^{\mathsf T})/L`
on the (a, a), (b, b) and (a, b), (b, a) blocks. Elements are edges: blocks (n, 2, 2).
"""

from __future__ import annotations

import numpy as np

from .. import geometry as geo
from .base import EnergyTerm, per_element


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
        """Λ broadcast to (E,) and checked."""
        return LineTension(per_element(self.Lambda, n_edges, "Lambda"))

    def parameters(self):
        """{'Lambda': (E,)}."""
        return {"Lambda": self.Lambda}

    def remap(self, old_topology, new_topology, cell_map=None, vertex_map=None):
        """Per-edge tensions on a new topology. An edge that is still there — the same pair
        of vertices (through ``vertex_map`` where vertices were renumbered: a T2's merged
        vertices, dissolved two-fold ones, split higher-order ones; the same ids after T1
        swaps) between the same pair of cells (through ``cell_map`` after T2) — keeps its
        tension. A new edge between two cells that lost edges takes the mean of those (the two
        halves of a dissolved vertex's chain become one edge, an edge whose end a split moved
        keeps its value); a new boundary edge of a cell that lost none (a boundary T1's) the
        mean of the old boundary edges at its ends (and the new interior edge of a swapped
        boundary edge, where no interior edge went, that of the interior ones); otherwise,
        where the vertex ids are not
        comparable (a renumbering without ``vertex_map``), the first old edge of its pair of
        cells; an edge between cells that never met (made by T1 or a split) the mean tension
        of the edges that disappeared (of all edges if none did)."""
        lam = np.asarray(self.Lambda, dtype=float)
        if np.all(lam == lam[0]):
            return LineTension(float(lam[0]))
        oc = old_topology.edges.cells
        if cell_map is not None:
            cm = np.append(np.asarray(cell_map), -1)  # index -1 (no cell) stays -1
            oc = cm[oc]
        oc = np.sort(oc, axis=1)
        nc = np.sort(new_topology.edges.cells, axis=1)
        base = int(max(oc.max(initial=0), nc.max(initial=0))) + 2
        okey = (oc[:, 0] + 1) * base + (oc[:, 1] + 1)
        nkey = (nc[:, 0] + 1) * base + (nc[:, 1] + 1)
        n_new = len(nkey)
        out = np.full(n_new, np.nan)
        ov = old_topology.edges.verts
        if vertex_map is not None:
            vm = np.append(np.asarray(vertex_map, dtype=np.int64), -1)
            ov = vm[ov]
        elif old_topology.n_vertices != new_topology.n_vertices:
            ov = None  # vertex ids renumbered by a T2: match by cells only
        if ov is not None:  # the same edge: its two vertices and its two cells
            vb = int(new_topology.n_vertices) + 1
            ovs, nvs = np.sort(ov, axis=1), np.sort(new_topology.edges.verts, axis=1)
            ovk = np.where(ovs[:, 0] >= 0, ovs[:, 0] * vb + ovs[:, 1], -1)
            nvk = nvs[:, 0] * vb + nvs[:, 1]
            order = np.argsort(ovk, kind="stable")
            at = np.clip(np.searchsorted(ovk[order], nvk), 0, len(order) - 1)
            src = order[at]
            same = (ovk[src] == nvk) & (okey[src] == nkey)
            out[same] = lam[src[same]]
            kept = np.zeros(len(okey), dtype=bool)
            kept[src[same]] = True
            lost = ~kept  # edges no new edge continues (boundary edges too: a patch's)
            # a new edge between cells that lost edges (or a cell and the outside): their
            # mean (a dissolved chain point, a boundary edge whose end a T1 moved)
            ukey, inv = np.unique(okey[lost], return_inverse=True)
            mean = np.bincount(inv, lam[lost]) / np.bincount(inv)
            todo = np.flatnonzero(~same)
            if len(ukey) and len(todo):
                pos = np.clip(np.searchsorted(ukey, nkey[todo]), 0, len(ukey) - 1)
                hit = ukey[pos] == nkey[todo]
                out[todo[hit]] = mean[pos[hit]]
            # a new edge between a cell and the outside where that cell lost no boundary edge
            # (a boundary T1's or a boundary split's new edge): the mean of the old boundary
            # edges at its ends, not of the interior edges that went
            todo = np.flatnonzero(np.isnan(out) & (nc.min(axis=1) < 0))
            if len(todo):
                ob = np.flatnonzero(oc.min(axis=1) < 0)
                nv = new_topology.edges.verts
                for k in todo.tolist():  # (the few new boundary edges of a batch)
                    near = ob[np.isin(ov[ob], nv[k]).any(axis=1)]
                    if len(near):
                        out[k] = float(lam[near].mean())
            gone = lost & (oc.min(axis=1) >= 0) & ~np.isin(okey, nkey)
            if not gone.any():  # no interior edge went (a boundary edge swapped inside): a new
                # interior edge takes the mean of the old interior edges at its ends
                oi = np.flatnonzero(oc.min(axis=1) >= 0)
                nv = new_topology.edges.verts
                for k in np.flatnonzero(np.isnan(out) & (nc.min(axis=1) >= 0)).tolist():
                    near = oi[np.isin(ov[oi], nv[k]).any(axis=1)]
                    if len(near):
                        out[k] = float(lam[near].mean())
        else:
            uniq, first = np.unique(okey, return_index=True)  # first edge of each cell pair
            pos = np.clip(np.searchsorted(uniq, nkey), 0, len(uniq) - 1)
            found = uniq[pos] == nkey
            out[found] = lam[first[pos[found]]]
            gone = ~np.isin(okey, nkey) & (oc.min(axis=1) >= 0)
        fill = float(lam[gone].mean()) if gone.any() else float(lam.mean())
        return LineTension(np.where(np.isnan(out), fill, out))

    def local(self, block, out, order=2):
        """Energy ΛL, gradient ±Λt and Hessian (Λ/L) w wᵀ of the edges of ``block``."""
        lam = self.Lambda[block.ids]
        L, tt = block.L[:, 0], block.t[:, 0]  # side 0 runs end 0 → end 1
        out.energy += lam * L
        if order >= 1:
            g = lam[:, None] * tt
            out.gradient[:, 0] -= g
            out.gradient[:, 1] += g
            if order >= 2:  # (Λ/L) w wᵀ, w = (−ν, ν): one side factor
                nu = block.nu[:, 0]
                out.add_rank1(lam * block.inv_L[:, 0], np.stack([-nu, nu], axis=1))

    def change(self, Y, dY, ids):
        """Λ δL with δL computed without cancellation, (n,)."""
        lam = self.Lambda[ids]
        return lam * geo.length_change(Y[:, 1] - Y[:, 0], dY[:, 1] - dY[:, 0])
