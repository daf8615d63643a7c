r"""Sparse assembly of gradient, Hessian, mixed derivative Ξ, affine stiffness and stress.

Degrees of freedom are vertex displacements u (V, 2), flattened as ``2 v + a``. Corner k of a
cell sits at :math:`\mathbf y_k = F\,\mathbf X_k + \mathbf u_{v(k)}` with :math:`F = I + e`
and :math:`\mathbf X_k` the current unwrapped corner, so with the local derivatives
:math:`g_k = \partial E/\partial\mathbf y_k`, :math:`h_{kl} = \partial^2E/\partial\mathbf y_k
\partial\mathbf y_l` and :math:`G_m = \partial F/\partial e_m` (:data:`polymech.box.STRAIN_MODES`):

.. math::

    \partial E/\partial u_v = \sum_{k\to v} g_k,\qquad
    H_{vw} = \sum_{k\to v,\,l\to w} h_{kl},\qquad
    \Xi_{v,m} = \sum_{k\to v}\sum_l h_{kl}\,G_m\mathbf X_l,

    \partial E/\partial e_m = \sum_k g_k\cdot G_m\mathbf X_k,\qquad
    \partial^2E/\partial e_m\partial e_n = \sum_{kl} (G_m\mathbf X_k)^{\mathsf T}h_{kl}\,G_n\mathbf X_l.

(F is linear in e, so there is no ∂²y/∂e² term.) Every element is translation invariant, so
:math:`\mathbf X` is centred per element before use.

The sparsity pattern is computed once per topology: every local entry knows its slot in the CSR
data array, and each evaluation refills ``data`` with one ``bincount`` per block. Blocks are
processed in chunks so memory stays bounded on large meshes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .box import strain_displacements
from .errors import ParameterError
from .geometry import centred

CHUNK = 20000  # elements per chunk


@dataclass
class ElementSet:
    """One dense block family: cells of one side count, or all edges."""

    support: str
    ids: np.ndarray  # (n,) cell or edge ids
    pos: np.ndarray  # (n, m) CSR corner positions
    verts: np.ndarray  # (n, m) vertex ids
    terms: tuple
    slots: np.ndarray | None = None  # (n, m, m) CSR data slot of each vertex-pair block

    @property
    def m(self) -> int:
        return self.pos.shape[1]


@dataclass
class Evaluation:
    """Energy and derivatives at one state.

    Attributes
    ----------
    energy : float
    gradient : ndarray (V, 2)
    hessian : scipy.sparse.csr_matrix (2V, 2V) or None
    xi : ndarray (2V, 3) or None
        Ξ = ∂²E/∂u∂e, one column per Voigt mode.
    dE_de : ndarray (3,) or None
        ∂E/∂e (= area × stress σ in Voigt form).
    d2E_de2 : ndarray (3, 3) or None
        ∂²E/∂e² with vertices carried affinely (= area × C_aff).
    """

    energy: float
    gradient: np.ndarray
    hessian: sp.csr_matrix | None = None
    xi: np.ndarray | None = None
    dE_de: np.ndarray | None = None
    d2E_de2: np.ndarray | None = None


class Assembler:
    """Assemble a sum of energy terms over a fixed topology.

    Parameters
    ----------
    topology : polymech.mesh.Topology
    terms : sequence of bound :class:`polymech.energy.EnergyTerm`
    """

    def __init__(self, topology, terms):
        self.topology = topology
        self.terms = tuple(terms)
        self.n_dof = 2 * topology.n_vertices
        sets = []
        cell_terms = tuple(t for t in self.terms if t.support == "cells")
        edge_terms = tuple(t for t in self.terms if t.support == "edges")
        if cell_terms:
            for b in topology.buckets:
                sets.append(ElementSet("cells", b.cells, b.pos, b.verts, cell_terms))
        if edge_terms:
            e = topology.edges
            sets.append(ElementSet("edges", np.arange(e.n), e.pos, e.verts, edge_terms))
        self.sets = sets
        self._pattern = None

    # ------------------------------------------------------------------ pattern
    @staticmethod
    def _dofs(verts):
        return (2 * verts[..., None] + np.arange(2)).astype(np.int64)  # (n, m, 2)

    def _build_pattern(self):
        """CSR pattern from the unique coupled vertex pairs (a, b); every pair owns the 2×2
        block of entries (2a+α, 2b+β). Row 2a+α holds, for each neighbour b of a in
        ascending order, columns 2b and 2b+1, so the data slot of a local entry is
        ``base[a, b] + α · 2 deg(a) + β`` with ``base = 4 cumdeg(a) + 2 rank(b | a)``."""
        if not self.sets:
            raise ParameterError("a model needs at least one energy term")
        V = self.topology.n_vertices
        keys = []
        for s in self.sets:
            vi = s.verts[:, :, None]
            vj = s.verts[:, None, :]
            keys.append((vi * V + vj).ravel())
        srt = np.sort(np.concatenate(keys))
        uniq = srt[np.concatenate([[True], srt[1:] != srt[:-1]])]  # (np.unique hashes: slow)
        a = uniq // V
        b = uniq % V
        deg = np.bincount(a, minlength=V)
        cum = np.concatenate([[0], np.cumsum(deg)])
        rank = np.arange(len(uniq)) - cum[a]
        base_pair = 4 * cum[a] + 2 * rank
        nnz = 4 * len(uniq)
        dtype = np.int32 if nnz < 2**31 - 1 else np.int64
        for s, k in zip(self.sets, keys):
            pos = np.searchsorted(uniq, k)
            s.slots = base_pair[pos].astype(dtype).reshape(len(s.ids), s.m, s.m)
        self._deg2 = (2 * deg).astype(dtype)
        # CSR arrays
        rows_deg = np.repeat(2 * deg, 2)  # entries per dof row
        indptr = np.zeros(2 * V + 1, dtype=dtype)
        np.cumsum(rows_deg, out=indptr[1:])
        # columns: for each pair block, row 2a gets (2b, 2b+1) at base, row 2a+1 at base + 2deg
        cols = np.empty(nnz, dtype=dtype)
        c0 = (2 * b).astype(dtype)
        for alpha in (0, 1):
            off = base_pair + alpha * 2 * deg[a]
            cols[off] = c0
            cols[off + 1] = c0 + 1
        self._pattern = (indptr, cols, nnz)

    def _slots(self, s, lo, hi):
        """Data slots of the local Hessian entries of elements lo:hi, flattened in the
        (n, m, 2, m, 2) order of the local blocks."""
        base = s.slots[lo:hi][:, :, None, :, None]
        d2 = self._deg2[s.verts[lo:hi]][:, :, None, None, None]
        alpha = np.arange(2, dtype=base.dtype)[:, None, None]
        beta = np.arange(2, dtype=base.dtype)
        return (base + alpha * d2 + beta).ravel()  # (n, m, 2, m, 2) like the local blocks

    @property
    def nnz(self) -> int:
        if self._pattern is None:
            self._build_pattern()
        return self._pattern[2]

    # ------------------------------------------------------------------ evaluation
    @staticmethod
    def _local(s, Y, ids, order):
        out = None
        for t in s.terms:
            loc = t.local(Y, ids, order)
            if out is None:
                out = loc
            else:
                out.energy = out.energy + loc.energy
                if order >= 1:
                    out.gradient = out.gradient + loc.gradient
                if order >= 2:
                    out.hessian = out.hessian + loc.hessian
        return out

    def energy(self, corners) -> float:
        """Total energy for unwrapped corner positions ``corners`` (nnz, 2)."""
        e = 0.0
        for s in self.sets:
            for lo in range(0, len(s.ids), CHUNK):
                hi = min(lo + CHUNK, len(s.ids))
                Y = corners[s.pos[lo:hi]]
                e += float(self._local(s, Y, s.ids[lo:hi], 0).energy.sum())
        return e

    def energy_change(self, corners, dcorners) -> float:
        """E(corners + dcorners) − E(corners), accurate to rounding of the *change*."""
        d = 0.0
        for s in self.sets:
            for lo in range(0, len(s.ids), CHUNK):
                hi = min(lo + CHUNK, len(s.ids))
                Y = corners[s.pos[lo:hi]]
                dY = dcorners[s.pos[lo:hi]]
                dY = dY - dY.mean(axis=1, keepdims=True)
                for t in s.terms:
                    d += float(t.change(Y, dY, s.ids[lo:hi]).sum())
        return d

    def element_energies(self, corners):
        """Per-element energies: dict support → (n_cells,) or (n_edges,) arrays."""
        out = {}
        for s in self.sets:
            n = self.topology.n_cells if s.support == "cells" else self.topology.edges.n
            arr = out.setdefault(s.support, np.zeros(n))
            for lo in range(0, len(s.ids), CHUNK):
                hi = min(lo + CHUNK, len(s.ids))
                arr[s.ids[lo:hi]] += self._local(s, corners[s.pos[lo:hi]], s.ids[lo:hi], 0).energy
        return out

    def diagonal(self, corners, mixed=True):
        """The Hessian's diagonal (n_dof,) and ∂²E/∂e² (3, 3) (None unless ``mixed``) without
        assembling the sparse matrix: the masses of the FIRE phase."""
        diag = np.zeros(self.n_dof)
        d2E = np.zeros((3, 3)) if mixed else None
        for s in self.sets:
            m = s.m
            for lo in range(0, len(s.ids), CHUNK):
                hi = min(lo + CHUNK, len(s.ids))
                Y = corners[s.pos[lo:hi]]
                nb = hi - lo
                h = self._local(s, Y, s.ids[lo:hi], 2).hessian.reshape(nb, 2 * m, 2 * m)
                dofs = self._dofs(s.verts[lo:hi]).reshape(nb, 2 * m)
                diag += np.bincount(dofs.ravel(), np.diagonal(h, axis1=1, axis2=2).ravel(),
                                    minlength=self.n_dof)
                if mixed:
                    dX = strain_displacements(centred(Y)).reshape(nb, 2 * m, 3)
                    d2E += np.einsum("nia,nij,njb->ab", dX, h, dX)
        return diag, d2E

    def evaluate(self, corners, order=2, mixed=True, reference=None) -> Evaluation:
        """Energy, gradient and (order 2) the Hessian, Ξ, ∂E/∂e and ∂²E/∂e².

        Parameters
        ----------
        corners : ndarray (nnz, 2)
            Unwrapped corner positions (:meth:`PolygonMesh.corner_positions`).
        order : {1, 2}
        mixed : bool
            Also compute Ξ and the strain derivatives (needs order 2 for Ξ and ∂²E/∂e²).
        reference : ndarray (nnz, 2), optional
            Corners X that the strain acts on (y = (I + e) X + u); default the current ones.
        """
        if order >= 2 and self._pattern is None:
            self._build_pattern()
        n = self.n_dof
        energy = 0.0
        grad = np.zeros(n)
        data = np.zeros(self._pattern[2]) if order >= 2 else None
        xi = np.zeros((n, 3)) if (mixed and order >= 2) else None
        dE = np.zeros(3) if mixed else None
        d2E = np.zeros((3, 3)) if (mixed and order >= 2) else None
        for s in self.sets:
            m = s.m
            for lo in range(0, len(s.ids), CHUNK):
                hi = min(lo + CHUNK, len(s.ids))
                Y = corners[s.pos[lo:hi]]
                loc = self._local(s, Y, s.ids[lo:hi], order)
                energy += float(loc.energy.sum())
                dofs = self._dofs(s.verts[lo:hi]).ravel()
                grad += np.bincount(dofs, loc.gradient.ravel(), minlength=n)
                if order >= 2:
                    data += np.bincount(self._slots(s, lo, hi), loc.hessian.ravel(),
                                        minlength=len(data))
                if mixed:
                    X = Y if reference is None else reference[s.pos[lo:hi]]
                    nb = hi - lo
                    dX = strain_displacements(centred(X)).reshape(nb, 2 * m, 3)
                    dE += loc.gradient.reshape(-1) @ dX.reshape(-1, 3)
                    if order >= 2:
                        xl = np.matmul(loc.hessian.reshape(nb, 2 * m, 2 * m), dX)
                        d2E += dX.reshape(-1, 3).T @ xl.reshape(-1, 3)
                        for k in range(3):
                            xi[:, k] += np.bincount(dofs, xl[..., k].ravel(), minlength=n)
        hess = None
        if order >= 2:
            indptr, cols, nnz = self._pattern
            hess = sp.csr_matrix((data, cols, indptr), shape=(n, n))
            hess.has_sorted_indices = True
        if d2E is not None:
            d2E = 0.5 * (d2E + d2E.T)
        return Evaluation(energy, grad.reshape(-1, 2), hess, xi, dE, d2E)


def fixed_dofs(mesh) -> np.ndarray:
    """DOFs held fixed in linear response: vertex 0 (periodic: pins the translations) or the
    boundary vertices (open patch: the boundary is clamped to the affine strain)."""
    if mesh.periodic:
        return np.array([0, 1])
    b = mesh.topology.boundary_vertices
    return (2 * b[:, None] + np.arange(2)).ravel()


def free_dofs(mesh) -> np.ndarray:
    """The complement of :func:`fixed_dofs`: the DOFs that relax in linear response."""
    return np.setdiff1d(np.arange(2 * mesh.n_vertices), fixed_dofs(mesh))
