"""A model: one mesh topology and the energy terms a scene declares — nothing else is assembled.

The vertex-model energy (CONVENTIONS.md §1)

    E = Σ_c [ K_c/2 (A_c − A0_c)² + Γ_c/2 (P_c − P0_c)² ] + Σ_e Λ_e L_e

is the sum of :class:`~polymech.energy.AreaElasticity`,
:class:`~polymech.energy.PerimeterElasticity` and :class:`~polymech.energy.LineTension`; a
model holds only the terms it is given. :meth:`Model.vertex_model` builds the usual one, with
the paper's dimensionless special case K = 1, A0 = 1, Γ = r, P0 = p0.
"""

from __future__ import annotations

import numpy as np

from .assembly import Assembler
from .energy import AreaElasticity, LineTension, PerimeterElasticity
from .errors import ParameterError


class Model:
    """Energy terms bound to a mesh topology.

    Parameters
    ----------
    mesh : PolygonMesh
        Supplies the topology (any mesh with the same connectivity can be evaluated).
    terms : sequence of EnergyTerm
        Scalars or per-element arrays; broadcast and checked here.
    meta : dict, optional
        Descriptive attributes (e.g. ``{"p0": 3.5, "r": 0.1}``) stored with results.
    """

    def __init__(self, mesh, terms, meta=None):
        topo = mesh.topology
        # user terms may name mesh cell data as parameters (polymech.energy.user)
        terms = [t.for_mesh(mesh) if hasattr(t, "for_mesh") else t for t in terms]
        n_edges = topo.edges.n if any(t.support == "edges" for t in terms) else 0
        self.topology = topo
        self.terms = tuple(t.bind(topo.n_cells, n_edges) for t in terms)
        if not self.terms:
            raise ParameterError("a model needs at least one energy term")
        self.meta = dict(meta or {})
        self.assembler = Assembler(topo, self.terms)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def vertex_model(cls, mesh, p0=None, r=None, *, K=None, A0=None, Gamma=None, P0=None,
                     tension=None):
        """The vertex model on ``mesh``.

        Dimensionless form: give ``p0`` and ``r`` (K = 1, A0 = 1, Γ = r, P0 = p0). Otherwise
        each of K, A0, Γ, P0 comes from the argument, else from the mesh's cell data of that
        name, else K = 1, A0 = 1 (Γ and P0 are then required). ``tension`` adds a uniform or
        per-edge line tension Λ.
        """
        cd = mesh.cell_data
        meta = {}
        if p0 is not None or r is not None:
            if p0 is None or r is None:
                raise ParameterError("give both p0 and r (or neither, with per-cell parameters)")
            p0, r = float(p0), float(r)
            if not np.isfinite(p0) or not np.isfinite(r):
                raise ParameterError(f"p0 and r must be finite (got p0={p0}, r={r})")
            if r < 0:
                raise ParameterError(f"rigidity ratio r must be >= 0 (got {r})")
            K = 1.0 if K is None else K
            A0 = 1.0 if A0 is None else A0
            Gamma, P0 = r, p0
            meta = {"p0": p0, "r": r}
        else:
            K = cd.get("K", 1.0) if K is None else K
            A0 = cd.get("A0", 1.0) if A0 is None else A0
            Gamma = cd.get("Gamma") if Gamma is None else Gamma
            P0 = cd.get("P0") if P0 is None else P0
            if Gamma is None or P0 is None:
                raise ParameterError("no perimeter parameters: give --p0 and --r, or per-cell "
                                     "Gamma and P0 (as arguments or mesh cell data)")
        terms = [AreaElasticity(K, A0), PerimeterElasticity(Gamma, P0)]
        if tension is not None and np.any(np.asarray(tension) != 0):
            terms.append(LineTension(tension))
            meta["tension"] = tension if np.ndim(tension) == 0 else "per-edge"
        return cls(mesh, terms, meta)

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, mesh, order=2, mixed=True):
        """:class:`~polymech.assembly.Evaluation` at the state of ``mesh``."""
        self._check(mesh)
        return self.assembler.evaluate(mesh.corner_positions(), order=order, mixed=mixed)

    def energy(self, mesh) -> float:
        """Total energy at the state of ``mesh``."""
        self._check(mesh)
        return self.assembler.energy(mesh.corner_positions())

    def _check(self, mesh):
        if mesh.topology is not self.topology and (
            mesh.n_cells != self.topology.n_cells
            or not np.array_equal(mesh.indices, self.topology.indices)
        ):
            raise ParameterError("mesh topology differs from the model's")

    def rebind(self, mesh, cell_map=None, vertex_map=None) -> "Model":
        """The same terms on a mesh whose topology changed: after T1 swaps per-cell parameters
        carry over (cells keep their ids) and per-edge ones are remapped by the pair of
        vertices and the pair of cells of an edge (:meth:`polymech.energy.LineTension.remap`);
        after T2 removals ``cell_map`` (new id of every old cell, −1 for a removed one) drops
        the removed cells' parameters; where vertices were renumbered (T2, dissolved two-fold
        vertices, split higher-order ones) ``vertex_map`` (new id of every old vertex, −1 for
        a removed one) keeps the edges' identities."""
        terms = [t.remap(self.topology, mesh.topology, cell_map, vertex_map)
                 for t in self.terms]
        return Model(mesh, terms, self.meta)

    def cell_parameters(self) -> dict:
        """Per-cell parameter arrays (K, A0, Gamma, P0) of the terms present."""
        out = {}
        for t in self.terms:
            if t.support == "cells":
                out.update(t.parameters())
        return out

    def term(self, name):
        """The term called ``name`` ("area", "perimeter", "tension", ...), or None."""
        for t in self.terms:
            if t.name == name:
                return t
        return None
