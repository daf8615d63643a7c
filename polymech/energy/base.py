"""The small protocol every energy term follows.

A term acts on one *support*: ``"cells"`` (polygons, evaluated per side-count bucket on dense
blocks ``Y`` (n, k, 2)) or ``"edges"`` (unique edges, blocks (n, 2, 2)). For a block it returns
the per-element energy, gradient (n, m, 2) and Hessian (n, m, 2, m, 2) with respect to the m
corner positions. Everything global — vertex gradient, sparse Hessian, the mixed derivative
Ξ = ∂²E/∂u∂e, the affine stiffness and the stress — is assembled from these local blocks by
:mod:`polymech.assembly`, so a term is a pure per-element kernel and nothing else.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError


@dataclass
class Local:
    """Local derivatives of one term on one block of n elements with m corners.

    Attributes
    ----------
    energy : ndarray (n,)
    gradient : ndarray (n, m, 2) or None
    hessian : ndarray (n, m, 2, m, 2) or None
    """

    energy: np.ndarray
    gradient: np.ndarray | None = None
    hessian: np.ndarray | None = None


class EnergyTerm:
    """Base class: subclasses set ``support`` and implement :meth:`local` and :meth:`change`."""

    support: str = "cells"
    name: str = "term"

    def local(self, Y, ids, order=2) -> Local:  # pragma: no cover - interface
        """Energy and derivatives on a block ``Y`` of elements ``ids`` up to ``order``."""
        raise NotImplementedError

    def change(self, Y, dY, ids) -> np.ndarray:  # pragma: no cover - interface
        """E(Y + dY) − E(Y) per element, computed without cancellation."""
        raise NotImplementedError

    def bind(self, n_cells: int, n_edges: int) -> "EnergyTerm":
        """Return the term with its parameters broadcast to per-element arrays and checked."""
        return self

    def parameters(self) -> dict:
        """Per-element parameter arrays, by name."""
        return {}

    def remap(self, old_topology, new_topology, cell_map=None) -> "EnergyTerm":
        """The term on a new topology: after T1 swaps renumbered the edges, or T2 removals
        (``cell_map``: new id of every old cell, −1 for removed ones) renumbered the cells.
        Cell terms keep the parameters of the surviving cells; see
        :meth:`polymech.energy.LineTension.remap` for edge terms."""
        if self.support != "cells" or cell_map is None:
            return self
        keep = np.asarray(cell_map) >= 0
        return type(self)(**{k: np.asarray(v)[keep] for k, v in self.parameters().items()})


def per_element(value, n, name, nonnegative=False):
    """Broadcast a scalar or (n,) array parameter and check it; returns (n,) float64."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise ParameterError(f"parameter {name} has shape {a.shape}, expected a scalar or ({n},)")
    if not np.isfinite(a).all():
        i = int(np.flatnonzero(~np.isfinite(a))[0])
        raise ParameterError(f"parameter {name} is not finite (element {i}: {a[i]})")
    if nonnegative and (a < 0).any():
        i = int(np.flatnonzero(a < 0)[0])
        raise ParameterError(f"parameter {name} must be >= 0 (element {i}: {a[i]:.6g})")
    a.flags.writeable = False
    return a
