"""What the phases of one relaxation share: options, the factorizer (its analysis survives
across phases while the topology does), tolerances, counters, timings, history, progress."""

from __future__ import annotations

import time

import numpy as np

from ..geometry import lengths
from .scales import rounding_floor
from .topology import TopologyLog


class Context:
    """Shared state of one :func:`~polymech.relaxation.relax` call."""

    def __init__(self, opts, factorizer, mesh, model):
        self.opts = opts
        self.fz = factorizer
        self.t_start = time.perf_counter()
        self.timings = {k: 0.0 for k in ("fire", "assembly", "factorization", "solve",
                                         "line_search", "topology", "eigen", "chord")}
        self.counters = {"energy_gradient": 0, "hessian": 0}
        self.history = []
        self.tlog = TopologyLog()
        self.escapes = []
        self.n_newton = 0
        self.n_fire = 0
        self.n_curvature_steps = 0
        self.n_neg_start = None
        self.fold_counts = {}  # edge id → Newton trials refused because it would turn over
        self.forced_t1 = []  # edges to swap at the next topology change whatever their length
        self.at_convergence = False  # the pending topology change is the deferred batch
        self.unswappable = set()  # turning edges that could not be swapped (this topology)
        self.a_ref = float(np.mean(np.abs(mesh.cell_areas())))
        self.L_ref = float(np.mean(mesh.edge_lengths()))
        self.set_tolerances(model, mesh)

    def set_tolerances(self, model, mesh):
        """The requested tolerances, raised to the rounding floor of ``model`` at ``mesh``."""
        f_floor, s_floor, self.force_scale = rounding_floor(model, mesh)
        self.ftol = max(self.opts.force_tol, f_floor)
        self.stol = max(self.opts.stress_tol, s_floor)

    def evaluate(self, state, order=2, mixed=None, areas=False):
        """Energy and derivatives at ``state``, timed and counted; ``mixed`` (default: at
        order 2, or when periodic) adds the strain derivatives (box gradient, stress, Ξ),
        ``areas`` the cell areas."""
        t0 = time.perf_counter()
        if mixed is None:
            mixed = order >= 2 or state.mesh.periodic
        ev = state.assembler.evaluate(state.corners(), order=order, mixed=mixed, areas=areas)
        self.timings["assembly"] += time.perf_counter() - t0
        self.counters["hessian" if order >= 2 else "energy_gradient"] += 1
        return ev

    @property
    def n_fallbacks(self) -> int:
        """Returns from Newton to FIRE so far (the ``fallbacks_<reason>`` counters)."""
        return sum(v for k, v in self.counters.items() if k.startswith("fallbacks_"))

    def metrics(self, state, ev):
        """(max vertex force, max |σ| over the relaxed box modes, stress (3,) or None)."""
        f = lengths(ev.gradient)
        maxf = float(f.max()) if len(f) else 0.0
        stress = ev.dE_de / state.mesh.area() if (state.mesh.periodic
                                                  and ev.dE_de is not None) else None
        smax = (float(np.abs(stress[state.modes]).max())
                if state.relax_box and stress is not None else 0.0)
        return maxf, smax, stress

    def record(self, phase, state, energy, maxf, smax, final=False):
        """Append to the history and call the progress callback."""
        self.history.append((phase, float(energy), float(maxf), float(smax)))
        if self.opts.progress is not None:
            self.opts.progress({"phase": phase, "iteration": self.n_newton + self.n_fire,
                                "energy": float(energy), "max_force": float(maxf),
                                "max_stress": float(smax), "n_t1": self.tlog.n_t1,
                                "n_t2": self.tlog.n_t2, "n_cells": state.mesh.n_cells,
                                "elapsed": time.perf_counter() - self.t_start,
                                "final": final})

    def collapsed(self, state, areas=None):
        """Cells below the collapse area (× the start's mean area); ``areas`` (C,): the cell
        areas of ``state`` where an evaluation has them (else the mesh's)."""
        a = state.mesh.cell_areas() if areas is None else areas
        return np.flatnonzero(a < self.opts.collapse_area * self.a_ref)
