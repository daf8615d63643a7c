"""The force scale and the rounding floor of a model at a state: what the relaxation's
tolerances and its topology decisions are measured against."""

from __future__ import annotations

import numpy as np


def _builtin_cell_scales(model, mesh, L) -> np.ndarray:
    """K(|A| + |A0|)L + Γ(P + |P0|) of each cell's built-in terms, (C,) (L the mean edge)."""
    par = model.cell_parameters()
    s = np.zeros(mesh.n_cells)
    if "K" in par:
        s += np.asarray(par["K"]) * (np.abs(mesh.cell_areas()) + np.abs(par["A0"])) * L
    if "Gamma" in par:
        s += np.asarray(par["Gamma"]) * (mesh.cell_perimeters() + np.abs(par["P0"]))
    return s


def rounding_floor(model, mesh):
    """Forces and stresses below which rounding dominates: a vertex force is a sum of terms as
    large as K(|A|+|A0|)L and Γ(P+|P0|), so it cannot be resolved below ~eps times that (at
    r = 1e6 an absolute 1e-10 is below rounding). Returns (force floor, stress floor, the
    force scale)."""
    eps = np.finfo(float).eps
    L = float(np.mean(mesh.edge_lengths()))
    s = _builtin_cell_scales(model, mesh, L)
    t = model.term("tension")
    lam = float(np.abs(t.Lambda).max()) if t is not None else 0.0
    # terms with other parameters (user-defined ones) estimate their own per-element scale
    own = [np.asarray(t.force_scale(mesh)) for t in model.terms if hasattr(t, "force_scale")]
    own_max = sum(float(o.max(initial=0.0)) for o in own)
    own_mean = sum(float(o.mean()) for o in own if len(o))
    fscale = float(s.max() if len(s) else 0.0) + lam + own_max
    nnz = len(mesh.indices)
    f_floor = 64 * eps * fscale
    s_floor = 64 * eps * fscale * L * np.sqrt(nnz) / max(mesh.area(), 1e-300)
    return f_floor, s_floor, float(np.mean(s)) + lam + own_mean


def cell_force_scales(model, mesh) -> np.ndarray:
    """The force scale of each cell, (C,): K(|A| + |A0|)L̄ + Γ(P + |P0|) of its built-in
    terms, a user cell term's own per-cell scale, and the largest scale among its edges of the
    edge terms (|Λ|, a user edge term's own) — what a local decision (a vertex split) measures
    its slopes against, rather than the tissue's mean."""
    s = _builtin_cell_scales(model, mesh, float(np.mean(mesh.edge_lengths())))
    ec = mesh.topology.edges.cells
    edge = np.zeros(len(ec))
    t = model.term("tension")
    if t is not None:
        edge += np.abs(np.broadcast_to(np.asarray(t.Lambda, dtype=float), (len(ec),)))
    for term in model.terms:
        if hasattr(term, "force_scale"):
            own = np.asarray(term.force_scale(mesh), dtype=float)
            if term.support == "cells":
                s += own
            else:
                edge += own
    if edge.any():
        best = np.zeros(mesh.n_cells)
        np.maximum.at(best, ec[:, 0], edge)
        inner = ec[:, 1] >= 0
        np.maximum.at(best, ec[inner, 1], edge[inner])
        s += best
    return s
