"""The small protocol every energy term follows.

A term acts on one *support*: ``"cells"`` (polygons, evaluated per side-count bucket on dense
blocks ``Y`` (n, k, 2)) or ``"edges"`` (unique edges, blocks (n, 2, 2)). For a block it adds
the per-element energy, gradient (n, m, 2) and Hessian (n, m, 2, m, 2) with respect to the m
corner positions to a :class:`Local` accumulator — the Hessian preferably as rank-one factors
and bands, which the accumulator turns into dense blocks once for all terms. Everything global — vertex gradient, sparse Hessian, the mixed derivative
Ξ = ∂²E/∂u∂e, the affine stiffness and the stress — is assembled from these local blocks by
:mod:`polymech.assembly`, so a term is a pure per-element kernel and nothing else.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import as_strided

from ..errors import ParameterError


class Local:
    """The energy, gradient and Hessian of one block of n elements with m corners, summed
    over a model's terms.

    Terms add to it (:meth:`EnergyTerm.local`): the energy (n,) and gradient (n, m, 2)
    directly, and the Hessian as

    * rank-one factors c ∇q ∇qᵀ (:meth:`add_rank1`; q a scalar of the element),
    * side factors Σ_i c_i w_i w_iᵀ with w_i = ν_i on corner i+1, −ν_i on corner i
      (:meth:`add_sides`; e.g. a length's second derivative (ν ν ᵀ)/L, ν ⟂ the side),
    * constant templates c J (:meth:`add_template`; e.g. the area's ∂²A),
    * dense blocks (:meth:`add_dense`) for anything else.

    :attr:`hessian` assembles them once: all factors in one batched matrix product
    W diag(c) Wᵀ, then the templates and dense parts.

    Parameters
    ----------
    n, m : int
    order : {0, 1, 2}
    """

    def __init__(self, n, m, order):
        self.n, self.m, self.order = n, m, order
        self.energy = np.zeros(n)
        self.gradient = np.zeros((n, m, 2)) if order >= 1 else None
        self._cols, self._coefs, self._templates, self._dense = [], [], [], None
        self._hessian = None

    def add_rank1(self, coef, vec):
        """Hessian += coef · vec vecᵀ; ``coef`` (n,), ``vec`` (n, m, 2)."""
        self._cols.append(vec.reshape(self.n, 2 * self.m, 1))
        self._coefs.append(np.asarray(coef, dtype=float).reshape(self.n, 1))

    def add_sides(self, coef, normal):
        """Hessian += Σ_i coef_i w_i w_iᵀ, w_i = normal_i at corner i+1 and −normal_i at
        corner i (cyclic); ``coef`` (n, m), ``normal`` (n, m, 2)."""
        n, m = self.n, self.m
        W = np.zeros((n, m, 2, m))  # W[:, c, a, i]: side i's vector at corner c
        s = W.strides
        st = (s[0], s[1] + s[3], s[2])
        as_strided(W, shape=(n, m, 2), strides=st)[...] = -normal  # corner i
        as_strided(W[:, 1:], shape=(n, m - 1, 2), strides=st)[...] = normal[:, :-1]  # i+1
        W[:, 0, :, m - 1] = normal[:, m - 1]  # the last side ends at corner 0
        self._cols.append(W.reshape(n, 2 * m, m))
        self._coefs.append(np.asarray(coef, dtype=float).reshape(n, m))

    def add_template(self, coef, J):
        """Hessian += coef · J; ``coef`` (n,), ``J`` (2m, 2m) the same for every element."""
        self._templates.append((coef, J))

    def add_dense(self, h):
        """Hessian += h, (n, m, 2, m, 2)."""
        self._dense = h if self._dense is None else self._dense + h

    @property
    def hessian(self) -> np.ndarray:
        """The summed local Hessians, (n, m, 2, m, 2)."""
        if self._hessian is None:
            n, m = self.n, self.m
            if self._cols:
                c = np.concatenate(self._coefs, axis=1)[:, None, :]  # (n, 1, r)
                a = np.concatenate(self._cols, axis=2) * np.sqrt(np.abs(c))  # (n, 2m, r)
                # (a·sign c) aᵀ: every product is ±(a_ir a_jr), so h is exactly symmetric
                h = np.matmul(a * np.sign(c), np.swapaxes(a, 1, 2))
            else:
                h = np.zeros((n, 2 * m, 2 * m))
            for coef, J in self._templates:
                h += coef[:, None, None] * J
            h = h.reshape(n, m, 2, m, 2)
            if self._dense is not None:
                h += self._dense
            self._hessian = h
        return self._hessian


class EnergyTerm:
    """Base class: subclasses set ``support`` and implement :meth:`local` and :meth:`change`."""

    support: str = "cells"
    name: str = "term"

    def local(self, block, out: Local, order=2):  # pragma: no cover - interface
        """Add the energy and derivatives up to ``order`` of the elements of ``block``
        (:class:`polymech.geometry.Block`: corners ``block.Y`` (n, m, 2), ids ``block.ids``)
        to ``out``."""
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
