r"""Per-cell (and per-edge) quantities derived from a state and its model: what the VTK export
and the renders colour cells by.

The **cell stress tensor** is the virial stress of each cell's share of the energy,

.. math::

    \sigma_c = \frac{1}{A_c}\,\frac{\partial E_c}{\partial e}, \qquad
    E_c = \sum_{\text{cell terms}} E_{t,c} + \sum_{e \in \partial c} w_{e,c}\,E_{t,e},

with the strain e acting affinely on the cell's own (unwrapped) corners, and every edge
term's energy split between the cells on either side (w = ½; w = 1 for a boundary edge of an
open patch, which has one cell). Because E = Σ_c E_c and the derivative is linear,

.. math::  \sum_c A_c\,\sigma_c = \partial E/\partial e = A\,\sigma_{\text{tissue}}

exactly (to rounding of the sum), with σ_tissue the stress every result reports. For the
vertex model it is

.. math::

    \sigma_c = -\Pi_c\,I + \frac{T_c}{A_c}\sum_{\text{sides}}\frac{\mathbf l\otimes\mathbf l}{L}
               + \frac{1}{2A_c}\sum_{\text{edges}}\Lambda_e\frac{\mathbf l\otimes\mathbf l}{L},

pressure :math:`\Pi_c = -\partial E/\partial A_c = -K_c(A_c - A_{0,c})`, tension
:math:`T_c = \partial E/\partial P_c = \Gamma_c(P_c - P_{0,c})`. It is computed from the
terms' own local gradients, so user-defined terms contribute to it as well (pressure and
tension are those of the built-in area and perimeter terms only).

Stresses are Voigt vectors (σxx, σyy, σxy) here; :func:`voigt_to_tensor9` gives the nine
components ParaView expects.
"""

from __future__ import annotations

import numpy as np

from ..box import strain_displacements
from ..errors import ParameterError
from ..geometry import centred

#: names of the cell fields :func:`cell_fields` returns, in export order
CELL_FIELD_NAMES = ("area", "perimeter", "shape_index", "pressure", "tension", "stress",
                    "energy", "n_sides")


def _element_strain_derivatives(model, mesh):
    """∂E_element/∂e (Voigt, (n, 3)) and energies (n,) of every element, per support:
    dict support → (dE_de (n_el, 3), energy (n_el,))."""
    asm = model.assembler
    topo = asm.topology
    corners = mesh.corner_positions()
    out = {}
    for s in asm.sets:
        n = topo.n_cells if s.support == "cells" else topo.edges.n
        dE, en = out.setdefault(s.support, (np.zeros((n, 3)), np.zeros(n)))
        for lo, hi in s.chunks():
            Y = corners[s.pos[lo:hi]]
            ids = s.ids[lo:hi]
            loc = asm._local(s, Y, ids, 1)
            dX = strain_displacements(centred(Y))  # (nb, m, 2, 3)
            dE[ids] += np.einsum("nma,nmak->nk", loc.gradient, dX)
            en[ids] += loc.energy
    return out


def _edge_weights(topo):
    """Share of each edge's energy that goes to the cell on either side, (E, 2)."""
    cells = topo.edges.cells
    w = np.where(cells >= 0, 0.5, 0.0)
    one = (cells[:, 1] < 0) & (cells[:, 0] >= 0)
    w[one, 0] = 1.0
    return w


def cell_stress(model, mesh):
    """Virial stress of every cell's share of the energy (see the module docstring).

    Parameters
    ----------
    model : Model
        The model of ``mesh``'s topology.
    mesh : PolygonMesh

    Returns
    -------
    stress : ndarray (C, 3)
        Voigt (σxx, σyy, σxy) per cell; Σ_c A_c σ_c = A σ_tissue.
    energy : ndarray (C,)
        Each cell's share of the energy (Σ_c = E).
    """
    _check(model, mesh)
    topo = model.topology
    C = topo.n_cells
    W = np.zeros((C, 3))
    E = np.zeros(C)
    per = _element_strain_derivatives(model, mesh)
    if "cells" in per:
        W += per["cells"][0]
        E += per["cells"][1]
    if "edges" in per:
        dE, en = per["edges"]
        cells = topo.edges.cells
        w = _edge_weights(topo)
        for side in (0, 1):
            ok = cells[:, side] >= 0
            c = cells[ok, side]
            for k in range(3):
                W[:, k] += np.bincount(c, w[ok, side] * dE[ok, k], minlength=C)
            E += np.bincount(c, w[ok, side] * en[ok], minlength=C)
    return W / mesh.cell_areas()[:, None], E


def cell_fields(model, mesh) -> dict:
    """Per-cell derived fields of the state ``mesh``.

    Returns
    -------
    dict name → ndarray
        ``area`` (C,), ``perimeter`` (C,), ``shape_index`` p/√a (C,), ``pressure``
        −∂E/∂A (C,), ``tension`` ∂E/∂P (C,), ``stress`` (C, 3) Voigt (σxx, σyy, σxy),
        ``energy`` (C,) (the cell's share), ``n_sides`` (C,) int, and the per-cell
        parameters of the model's cell terms (``K``, ``A0``, ``Gamma``, ``P0``, ...).
    """
    _check(model, mesh)
    A = mesh.cell_areas()
    P = mesh.cell_perimeters()
    C = mesh.n_cells
    params = {k: np.asarray(v, dtype=float) for k, v in model.cell_parameters().items()
              if np.shape(v) == (C,)}
    area = model.term("area")
    perim = model.term("perimeter")
    pressure = np.zeros(C) if area is None else -np.asarray(area.K) * (A - np.asarray(area.A0))
    tension = np.zeros(C) if perim is None else np.asarray(perim.Gamma) * (
        P - np.asarray(perim.P0))
    stress, energy = cell_stress(model, mesh)
    with np.errstate(invalid="ignore", divide="ignore"):
        shape_index = P / np.sqrt(A)
    return {"area": np.array(A), "perimeter": P, "shape_index": shape_index,
            "pressure": pressure, "tension": tension, "stress": stress, "energy": energy,
            "n_sides": np.diff(mesh.offsets).astype(np.int64), **params}


def edge_tensions(model, mesh) -> np.ndarray:
    """Tension of every unique edge, ∂E/∂L_e, (E,): the perimeter tensions T_c of the cells
    on either side plus the edge's line tension Λ_e (the seed's 2 r (p − p0) on a uniform
    lattice)."""
    _check(model, mesh)
    topo = mesh.topology
    cells = topo.edges.cells
    T = np.zeros(topo.edges.n)
    perim = model.term("perimeter")
    if perim is not None:
        Tc = np.asarray(perim.Gamma) * (mesh.cell_perimeters() - np.asarray(perim.P0))
        for side in (0, 1):
            ok = cells[:, side] >= 0
            T[ok] += Tc[cells[ok, side]]
    lt = model.term("tension")
    if lt is not None:
        T += np.asarray(lt.Lambda)
    return T


def voigt_to_tensor9(s) -> np.ndarray:
    """Voigt stresses (n, 3) → full 3×3 tensors flattened row-major, (n, 9) (zz = 0)."""
    s = np.asarray(s, dtype=float).reshape(-1, 3)
    out = np.zeros((len(s), 9))
    out[:, 0] = s[:, 0]
    out[:, 4] = s[:, 1]
    out[:, 1] = out[:, 3] = s[:, 2]
    return out


def _check(model, mesh):
    if model is None:
        raise ParameterError("no model for this state: cell fields need the energy terms")
    topo = model.topology
    if topo is not mesh.topology and (topo.n_cells != mesh.n_cells
                                      or not np.array_equal(topo.indices, mesh.indices)):
        raise ParameterError("mesh topology differs from the model's (pass result.model, "
                             "the model of the final topology)")
