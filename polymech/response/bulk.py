r"""The bulk estimate of an open patch: the moduli of its interior cells.

A patch's moduli (:func:`~polymech.response.compute_moduli` on an open mesh: free boundary for
the ground state, clamped boundary for the response) carry a boundary layer — the clamped rim
is stiffer than the bulk, and the error falls like perimeter / area, i.e. 1/n for a patch n
cells across. Per cell the clamped-patch stiffness splits exactly: with U = −H⁺Ξ the
non-affine response (zero on the clamped boundary),

.. math::

    A\,C = \frac{\partial^2E}{\partial e^2} + \Xi^{\mathsf T}U
         = \sum_c \Big(\frac{\partial^2E_c}{\partial e^2} + \Xi_c^{\mathsf T}U\Big),

and each term is the change of that cell's virial stress (its ∂E_c/∂e) along the linear
response. :func:`interior_moduli` sums it over the cells at least ``rows`` cell-steps from the
boundary and divides by their area: the stress response of the bulk of the patch, driven by the
patch's own response field. ``rows=0`` returns the patch's moduli exactly. Edges on the rim of
the interior region count half (line tension); other edge terms count whole there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..box import MODE_NAMES
from ..errors import ParameterError
from .types import Moduli


@dataclass
class InteriorModuli:
    """Moduli of the interior cells of a patch.

    Attributes
    ----------
    moduli : Moduli
    rows : int
        Cells fewer than this many cell-steps from the boundary are left out.
    cells : int array
        Ids of the cells used.
    area : float
        Their total area.
    """

    moduli: Moduli
    rows: int
    cells: np.ndarray
    area: float

    def to_dict(self) -> dict:
        """The moduli's JSON object plus ``rows``, ``n_cells`` and ``area``."""
        d = self.moduli.to_dict()
        d.update(rows=int(self.rows), n_cells=int(len(self.cells)), area=float(self.area))
        return d


def cell_rows(mesh) -> np.ndarray:
    """Cell-steps from the boundary of an open patch, (C,): 0 for a cell with a boundary vertex,
    1 for its neighbours, …"""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import shortest_path

    topo = mesh.topology
    C = mesh.n_cells
    e = topo.edges
    on = np.zeros(mesh.n_vertices, dtype=bool)
    on[topo.boundary_vertices] = True
    edge0 = np.zeros(C, dtype=bool)
    edge0[topo.cell_of_corner[on[mesh.indices]]] = True
    inner = e.cells[:, 1] >= 0
    a, b = e.cells[inner, 0], e.cells[inner, 1]
    n = C + 1  # node C: the outside, next to every row-0 cell
    src = np.concatenate([a, b, np.flatnonzero(edge0)])
    dst = np.concatenate([b, a, np.full(int(edge0.sum()), C)])
    g = coo_matrix((np.ones(len(src)), (src, dst)), shape=(n, n))
    d = shortest_path(g, directed=False, unweighted=True, indices=C)
    return np.where(np.isfinite(d[:C]), d[:C] - 1, np.inf)


def interior_moduli(result, rows=2) -> InteriorModuli:
    """Bulk estimate of an open patch's moduli from its interior cells (module docstring).

    Parameters
    ----------
    result : ModuliResult
        Of :func:`~polymech.response.compute_moduli` with the Schur method on an open patch
        (its ``mesh``, ``model`` and non-affine ``fields``).
    rows : int
        Leave out the cells fewer than ``rows`` cell-steps from the boundary (0: all cells —
        the patch's own moduli).

    Returns
    -------
    InteriorModuli
    """
    from ..energy import LineTension
    from ..mesh import PolygonMesh
    from ..model import Model

    mesh, model = result.mesh, result.model
    if mesh is None or model is None:
        raise ParameterError("the interior estimate needs a result with its mesh and model")
    if mesh.periodic:
        raise ParameterError("the interior (bulk) estimate is for open patches; a periodic "
                             "mesh has no boundary layer")
    rows = int(rows)
    if rows < 0:
        raise ParameterError(f"rows must be >= 0, got {rows}")
    if any(k not in result.fields for k in MODE_NAMES):
        raise ParameterError("the interior estimate needs the non-affine fields (Schur method)")
    inside = cell_rows(mesh) >= rows
    if not inside.any():
        deepest = int(np.max(cell_rows(mesh)))
        raise ParameterError(f"no cell is {rows} rows from the boundary (the deepest is "
                             f"{deepest}): the patch is too small for this estimate")
    cells = np.flatnonzero(inside)
    sides = np.diff(mesh.offsets)[cells]
    pos = np.repeat(mesh.offsets[cells], sides) + (
        np.arange(int(sides.sum())) - np.repeat(np.cumsum(sides) - sides, sides))
    sub = PolygonMesh(mesh.vertices, np.concatenate([[0], np.cumsum(sides)]),
                      mesh.indices[pos])
    cell_map = np.where(inside, np.cumsum(inside) - 1, -1)
    rim = _rim_edges(mesh, sub)
    terms = []
    for t in model.terms:
        t2 = t.remap(model.topology, sub.topology, cell_map)
        if isinstance(t2, LineTension):
            lam = np.broadcast_to(np.asarray(t2.Lambda, dtype=float), (sub.topology.edges.n,))
            t2 = LineTension(np.where(rim, 0.5, 1.0) * lam)
        terms.append(t2)
    sm = Model(sub, terms, model.meta)
    ev = sm.evaluate(sub, order=2, mixed=True)
    U = np.stack([result.fields[k] for k in MODE_NAMES], axis=-1).reshape(-1, 3)
    A = float(sub.cell_areas().sum())
    CA = ev.d2E_de2 + ev.xi.T @ U
    return InteriorModuli(Moduli.from_C(CA / A), rows, cells, A)


def _rim_edges(mesh, sub) -> np.ndarray:
    """Edges of ``sub`` (a subset of ``mesh``'s cells) that have a cell of ``mesh`` outside
    ``sub`` on their other side, (E_sub,) bool."""
    def keys(topo):
        v = np.sort(topo.edges.verts, axis=1)
        return v[:, 0] * (mesh.n_vertices + 1) + v[:, 1]

    full_key, sub_key = keys(mesh.topology), keys(sub.topology)
    order = np.argsort(full_key)
    pos = order[np.searchsorted(full_key[order], sub_key)]
    return (sub.topology.edges.count == 1) & (mesh.topology.edges.count[pos] == 2)
