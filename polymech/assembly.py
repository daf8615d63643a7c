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

The Hessian is assembled as its upper triangle (row ≤ column, diagonal included), the form
the factorizations take: its sparsity pattern is computed once per topology, every entry of
the upper triangle of an element's block (the packed layout of
:class:`~polymech.energy.base.Local`) knows its slot in that pattern (cached with the DOF map
per block), and each evaluation refills the data with one ``bincount`` per group of blocks.
The full symmetric matrix (:attr:`Evaluation.hessian`) is built from it on first access —
every entry reads its own slot or, below the diagonal, its transpose's — so it is exactly
symmetric by construction, and the relaxation never builds it (Newton, the stability check
and the moduli work on the triangle: :class:`~polymech.linalg.sparse.SymmetricUpper`). The
local derivatives come from the terms through a :class:`~polymech.energy.base.Local`
accumulator over a :class:`~polymech.geometry.Block` (geometry shared by the terms). Blocks
are processed in chunks so memory stays bounded on large meshes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .box import strain_displacements
from .energy.base import Local, packed_layout
from .errors import ParameterError
from .geometry import Block, centred, gather

#: elements per chunk: small enough that the Hessian entries of one chunk (packed, element-last)
#: land in a part of the CSR data that stays in cache (10⁵ Voronoi cells, Morton-ordered:
#: Hessian 306 → 235 ms with 20000 → 2000; the gradient is scattered per group, so smaller
#: chunks cost no full-length bincount each)
CHUNK = 2000
#: local Hessian entries scattered by one bincount (a group of chunks): one pass over the
#: CSR data per group instead of one per side-count bucket
GROUP_ENTRIES = 2 * 10**7
#: cache the CSR slots of the local Hessian entries when the mesh has at most this many
#: (else they are recomputed per evaluation: memory against time on very large meshes)
SLOT_CACHE_LIMIT = 4 * 10**7


_PAIR_INDEX: dict = {}


def _corner_pair_index(m) -> np.ndarray:
    """(m, m) position of each corner pair (i, j), i ≤ j, in ``np.triu_indices(m)`` order
    (−1 below the diagonal); cached."""
    t = _PAIR_INDEX.get(m)
    if t is None:
        t = np.full((m, m), -1, dtype=np.int64)
        ti, tj = np.triu_indices(m)
        t[ti, tj] = np.arange(len(ti))
        _PAIR_INDEX[m] = t
    return t


@dataclass
class ElementSet:
    """One dense block family: cells of one side count, or all edges.

    Attributes
    ----------
    support : {"cells", "edges"}
    ids : ndarray (n,)
        Cell or edge ids.
    pos : ndarray (n, m)
        CSR corner positions.
    verts : ndarray (n, m)
        Vertex ids.
    terms : tuple
        The terms of this support.
    pairs : ndarray (n, m(m+1)/2) or None
        CSR data slot of each local vertex-pair block of corners i ≤ j, in the order of
        ``np.triu_indices(m)`` (set with the pattern).
    """

    support: str
    ids: np.ndarray
    pos: np.ndarray
    verts: np.ndarray
    terms: tuple
    pairs: np.ndarray | None = None

    @property
    def m(self) -> int:
        """Corners per element."""
        return self.pos.shape[1]

    def chunks(self):
        """(lo, hi) row ranges of at most CHUNK elements."""
        n = len(self.ids)
        return [(lo, min(lo + CHUNK, n)) for lo in range(0, n, CHUNK)] or []


@dataclass
class Evaluation:
    """Energy and derivatives at one state.

    Attributes
    ----------
    energy : float
    gradient : ndarray (V, 2)
    hessian_upper : scipy.sparse.csr_matrix (2V, 2V) or None
        The upper triangle (diagonal included) of the Hessian, sorted, as assembled: what
        the factorizations take (:meth:`polymech.linalg.Factorizer.factorize` with
        ``upper=True``).
    hessian : scipy.sparse.csr_matrix (2V, 2V) or None
        The full symmetric Hessian, built from ``hessian_upper`` on first access.
    xi : ndarray (2V, 3) or None
        Ξ = ∂²E/∂u∂e, one column per Voigt mode.
    dE_de : ndarray (3,) or None
        ∂E/∂e (= area × stress σ in Voigt form).
    d2E_de2 : ndarray (3, 3) or None
        ∂²E/∂e² with vertices carried affinely (= area × C_aff).
    cell_areas : ndarray (C,) or None
        Signed cell areas, when asked for (``areas=True``) and the model has a cell term:
        the shoelace areas its terms computed anyway.
    """

    energy: float
    gradient: np.ndarray
    hessian_upper: sp.csr_matrix | None = None
    xi: np.ndarray | None = None
    dE_de: np.ndarray | None = None
    d2E_de2: np.ndarray | None = None
    _full_pattern: object = field(default=None, repr=False, compare=False)
    _hessian: sp.csr_matrix | None = field(default=None, repr=False, compare=False)
    cell_areas: np.ndarray | None = None

    @property
    def hessian(self):
        """The full symmetric Hessian (CSR, sorted, exactly symmetric), or None."""
        if self._hessian is None and self.hessian_upper is not None:
            indptr, cols, src = self._full_pattern()
            n = self.hessian_upper.shape[0]
            H = sp.csr_matrix((self.hessian_upper.data[src], cols, indptr), shape=(n, n))
            H.has_sorted_indices = True
            self._hessian = H
        return self._hessian


class Assembler:
    """Assemble a sum of energy terms over a fixed topology.

    Parameters
    ----------
    topology : polymech.mesh.Topology
    terms : sequence of bound :class:`polymech.energy.EnergyTerm`

    Attributes
    ----------
    counts : dict
        Evaluations by order (``energy``, ``gradient``, ``hessian``): what a scene asked of
        the model (read by the tests of "nothing else is assembled").
    term_calls : dict
        Block evaluations per term name.
    """

    def __init__(self, topology, terms):
        self.topology = topology
        self.terms = tuple(terms)
        if not self.terms:
            raise ParameterError("a model needs at least one energy term")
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
        self._cache = {}
        self.counts = {"energy": 0, "gradient": 0, "hessian": 0}
        self.term_calls = {t.name: 0 for t in self.terms}

    # ------------------------------------------------------------------ pattern
    def _build_pattern(self):
        """The upper-triangle CSR pattern (row ≤ column) from the unique coupled vertex
        pairs a ≤ b; every pair owns the entries (2a+α, 2b+β) that lie in the upper
        triangle. Row 2a holds, for each neighbour b ≥ a of a in ascending order (a first),
        columns 2b and 2b+1; row 2a+1 the same without column 2a. So the upper slot of the
        entry (2a+α, 2b+β) is ``ubase[a, b] + α (2 degᵤ(a) − 1) + β`` with
        ``ubase = ustart(a) + 2 rank(b | a)``, degᵤ(a) the number of neighbours b ≥ a."""
        V = self.topology.n_vertices
        keys = []
        for s in self.sets:  # corner pairs i ≤ j only: the packed entries need no others
            ti, tj = np.triu_indices(s.m)
            vi, vj = s.verts[:, ti], s.verts[:, tj]
            keys.append((np.minimum(vi, vj) * V + np.maximum(vi, vj)).ravel())
        srt = np.sort(np.concatenate(keys))
        uniq = srt[np.concatenate([[True], srt[1:] != srt[:-1]])]  # (np.unique hashes: slow)
        del srt
        a = uniq // V
        b = uniq % V
        degu = np.bincount(a, minlength=V)
        row_len = np.empty(2 * V, dtype=np.int64)
        row_len[0::2] = 2 * degu
        row_len[1::2] = np.maximum(2 * degu - 1, 0)  # (a vertex in no element: empty rows)
        nnz = int(row_len.sum())
        dtype = np.int32 if 4 * len(uniq) < 2**31 - 1 else np.int64
        indptr = np.zeros(2 * V + 1, dtype=dtype)
        np.cumsum(row_len, out=indptr[1:])
        cum = np.concatenate([[0], np.cumsum(degu)])
        rank = np.arange(len(uniq)) - cum[a]
        ubase = indptr[2 * a].astype(np.int64) + 2 * rank
        for s, k in zip(self.sets, keys):
            pos = np.searchsorted(uniq, k)
            s.pairs = ubase[pos].astype(dtype).reshape(len(s.ids), -1)
        self._udeg = (2 * degu - 1).astype(dtype)
        cols = np.empty(nnz, dtype=dtype)
        c0 = (2 * b).astype(dtype)
        cols[ubase] = c0  # row 2a: (2b, 2b + 1)
        cols[ubase + 1] = c0 + 1
        off = ubase + 2 * degu[a] - 1  # row 2a + 1: (2b, 2b + 1), only 2a + 1 when b = a
        other = b > a
        cols[off[other]] = c0[other]
        cols[off + 1] = c0 + 1
        self._pattern = (indptr, cols, nnz)
        self._upairs = (uniq, ubase)  # for the full pattern, built on demand
        self._full = None

    def _full_pattern(self):
        """The full CSR pattern (indptr, cols) and, for each of its entries, the upper slot
        holding its value (its own, or its transpose's below the diagonal); built on first
        use (the relaxation's Newton phase needs the upper triangle only), at the level of
        vertex pairs: row 2a+α of the full matrix holds columns 2b, 2b+1 of every neighbour
        b of a in ascending order, so its entry (2a+α, 2b+β) sits at
        ``4 cumdeg(a) + 2 rank(b | a) + α · 2 deg(a) + β``."""
        if self._full is None:
            V = self.topology.n_vertices
            uniq_u, ubase = self._upairs
            a_u, b_u = uniq_u // V, uniq_u % V
            off = a_u != b_u
            a = np.concatenate([a_u, b_u[off]])  # every ordered pair (a, b)
            b = np.concatenate([b_u, a_u[off]])
            ub = np.concatenate([ubase, ubase[off]])  # upper base of (min, max)
            order = np.argsort(a * V + b, kind="stable")
            a, b, ub = a[order], b[order], ub[order]
            del order, a_u, b_u, off
            deg = np.bincount(a, minlength=V)
            cum = np.concatenate([[0], np.cumsum(deg)])
            base = 4 * cum[a] + 2 * (np.arange(len(a)) - cum[a])
            nnz = 4 * len(a)
            dtype = self._pattern[1].dtype
            indptr = np.zeros(2 * V + 1, dtype=dtype)
            np.cumsum(np.repeat(2 * deg, 2), out=indptr[1:])
            cols = np.empty(nnz, dtype=dtype)
            src = np.empty(nnz, dtype=dtype)
            udeg = self._udeg.astype(np.int64)
            lo = np.minimum(a, b)
            for alpha in (0, 1):
                for beta in (0, 1):
                    slot = base + alpha * 2 * deg[a] + beta
                    cols[slot] = 2 * b + beta
                    # the upper entry holding (2a+α, 2b+β): itself when a < b, its
                    # transpose (2b+β, 2a+α) when a > b; on a diagonal block the lower
                    # corner (α, β) = (1, 0) reads (0, 1)
                    up_a = np.where(a <= b, alpha, beta)
                    up_b = np.where(a <= b, beta, alpha)
                    if alpha > beta:
                        same = a == b
                        up_a = np.where(same, beta, up_a)
                        up_b = np.where(same, alpha, up_b)
                    src[slot] = ub + up_a * udeg[lo] + up_b
            self._full = (indptr, cols, src)
        return self._full

    def _chunk_slots(self, s, lo, hi):
        """Upper-triangle data slots of the packed local Hessian entries of rows lo:hi of
        ``s``, in the element-last (P, n) order of :meth:`Local.assemble` (int64): the entry
        (I, J), I ≤ J, of an element couples DOFs d_I and d_J and goes to the upper slot of
        (min, max)."""
        lay = packed_layout(s.m)
        i, j, a, b = lay.i, lay.j, lay.a[:, None], lay.b[:, None]
        verts = s.verts[lo:hi].T  # (m, n)
        base = s.pairs[lo:hi].T[_corner_pair_index(s.m)[i, j]].astype(np.int64)  # (P, n)
        vi, vj = verts[i], verts[j]
        swap = (vi > vj) | ((vi == vj) & (a > b))
        row_vertex = np.minimum(vi, vj)
        alpha = np.where(swap, b, a)
        beta = np.where(swap, a, b)
        return (base + alpha * self._udeg[row_vertex] + beta).ravel()

    def _chunk_doubles(self, s, lo, hi):
        """Flat positions (in :meth:`_chunk_slots` order) of off-diagonal local entries
        that land on a diagonal DOF pair: a cell visiting one vertex twice (tiny periodic
        boxes); the upper triangle receives each of them once, so they are scattered once more."""
        lay = packed_layout(s.m)
        verts = s.verts[lo:hi].T
        same = ((verts[lay.i] == verts[lay.j])
                & ((lay.a == lay.b) & (lay.i != lay.j))[:, None])
        return np.flatnonzero(same.ravel())

    def _groups(self):
        """Chunks grouped so that each group's local Hessian entries (at most GROUP_ENTRIES)
        are scattered by one bincount: list of (entries, [(set index, lo, hi, offset), ...])."""
        g = self._cache.get("groups")
        if g is None:
            g, cur, size = [], [], 0
            for si, s in enumerate(self.sets):
                for lo, hi in s.chunks():
                    n = (hi - lo) * packed_layout(s.m).P
                    if cur and size + n > GROUP_ENTRIES:
                        g.append((size, cur))
                        cur, size = [], 0
                    cur.append((si, lo, hi, size))
                    size += n
            if cur:
                g.append((size, cur))
            self._cache["groups"] = g
        return g

    def _group_slots(self, gi, group):
        key = ("gslots", gi)
        out = self._cache.get(key)
        if out is None:
            size, members = group
            slots = np.empty(size, dtype=np.int64)
            dbl = []
            for si, lo, hi, off in members:
                s = self.sets[si]
                slots[off:off + (hi - lo) * packed_layout(s.m).P] = self._chunk_slots(s, lo, hi)
                dbl.append(off + self._chunk_doubles(s, lo, hi))
            dbl = np.concatenate(dbl) if dbl else np.zeros(0, dtype=np.int64)
            out = (slots, dbl)
            total = sum(gr[0] for gr in self._groups())
            if total <= SLOT_CACHE_LIMIT:
                self._cache[key] = out
        return out

    def _buffer(self, size, name="hessian"):
        """A scratch array of ``size`` float64 kept between evaluations (a fresh one each
        time would be page-faulted in again: ~20 % of a Hessian evaluation)."""
        key = ("buffer", name)
        b = self._cache.get(key)
        if b is None or b.size < size:
            b = np.empty(size)
            self._cache[key] = b
        return b[:size]

    def _group_dof_ranges(self, group):
        """(lo, hi) of each member chunk within the group's DOF entries (2m per element)."""
        out, at = [], 0
        for si, lo, hi, off in group[1]:
            n = (hi - lo) * 2 * self.sets[si].m
            out.append((at, at + n))
            at += n
        return out

    def _group_dofs(self, gi, group):
        """DOF ids (Σ 2m·n,) of the corners of every element of group ``gi``, chunk after
        chunk (cached): the gradient of a group is scattered by one ``bincount``."""
        key = ("gdofs", gi)
        d = self._cache.get(key)
        if d is None:
            d = np.concatenate([(2 * self.sets[si].verts[lo:hi, :, None]
                                 + np.arange(2)).astype(np.int64).ravel()
                                for si, lo, hi, off in group[1]])
            self._cache[key] = d
        return d

    @property
    def nnz(self) -> int:
        """Stored entries of the Hessian's upper triangle (pattern built on first use)."""
        if self._pattern is None:
            self._build_pattern()
        return self._pattern[2]

    # ------------------------------------------------------------------ evaluation
    def _local(self, s, Y, ids, order) -> Local:
        out = Local(len(ids), s.m, order)
        block = Block(Y, ids)
        for t in s.terms:
            t.local(block, out, order)
            self.term_calls[t.name] = self.term_calls.get(t.name, 0) + 1
        out.geometry = block
        return out

    def energy(self, corners) -> float:
        """Total energy for unwrapped corner positions ``corners`` (nnz, 2)."""
        self.counts["energy"] += 1
        e = 0.0
        for s in self.sets:
            for lo, hi in s.chunks():
                Y = gather(corners, s.pos[lo:hi])
                e += float(self._local(s, Y, s.ids[lo:hi], 0).energy.sum())
        return e

    def energy_change(self, corners, dcorners) -> float:
        """E(corners + dcorners) − E(corners), accurate to rounding of the *change*."""
        self.counts["energy"] += 1
        d = 0.0
        for s in self.sets:
            for lo, hi in s.chunks():
                Y = gather(corners, s.pos[lo:hi])
                dY = gather(dcorners, s.pos[lo:hi])
                dY = centred(dY)  # (a term sees the step without its mean translation)
                for t in s.terms:
                    d += float(t.change(Y, dY, s.ids[lo:hi]).sum())
                    self.term_calls[t.name] = self.term_calls.get(t.name, 0) + 1
        return d

    def element_energies(self, corners, cells=None):
        """Per-element energies: dict support → (n_cells,) or (n_edges,) arrays (zeros outside
        ``cells`` and their edges when a subset of cell ids is given)."""
        topo = self.topology
        sel = None
        if cells is not None:
            sel = np.zeros(topo.n_cells, dtype=bool)
            sel[np.asarray(cells, dtype=np.int64)] = True
        out = {}
        for s in self.sets:
            n = topo.n_cells if s.support == "cells" else topo.edges.n
            arr = out.setdefault(s.support, np.zeros(n))
            rows = np.arange(len(s.ids))
            if sel is not None:
                if s.support == "cells":
                    rows = np.flatnonzero(sel[s.ids])
                else:
                    ec = topo.edges.cells[s.ids]
                    rows = np.flatnonzero(sel[ec[:, 0]] | ((ec[:, 1] >= 0) & sel[ec[:, 1]]))
            for lo in range(0, len(rows), CHUNK):
                r = rows[lo:lo + CHUNK]
                arr[s.ids[r]] += self._local(s, gather(corners, s.pos[r]), s.ids[r], 0).energy
        return out

    def cell_energies(self, corners, cells=None) -> np.ndarray:
        """Energy per cell, (C,): its cell terms plus half of each of its edges' terms (all of
        a boundary edge's, which has one cell), so that the cells' energies sum to the total:
        the energy change of a T1 is that of its four cells."""
        topo = self.topology
        el = self.element_energies(corners, cells)
        out = el.get("cells", np.zeros(topo.n_cells)).copy()
        if "edges" in el:
            ec = topo.edges.cells
            inner = ec[:, 1] >= 0
            share = np.where(inner, 0.5, 1.0) * el["edges"]
            np.add.at(out, ec[:, 0], share)
            np.add.at(out, ec[inner, 1], share[inner])
        return out

    def diagonal(self, corners, mixed=True):
        """The Hessian's diagonal (n_dof,) and ∂²E/∂e² (3, 3) (None unless ``mixed``) without
        assembling the sparse matrix: the masses of the FIRE phase, its affine box steps."""
        diag = np.zeros(self.n_dof)
        d2E = np.zeros((3, 3)) if mixed else None
        for gi, group in enumerate(self._groups()):
            gdofs = self._group_dofs(gi, group)
            vals = self._buffer(len(gdofs), "gradient")
            for (si, lo, hi, off), (glo, ghi) in zip(group[1], self._group_dof_ranges(group)):
                s = self.sets[si]
                m = s.m
                Y = gather(corners, s.pos[lo:hi])
                nb = hi - lo
                loc = self._local(s, Y, s.ids[lo:hi], 2)
                vals[glo:ghi] = loc.diagonal().T.ravel()  # from the factors: no packed blocks
                dbl = self._chunk_doubles(s, lo, hi)
                if len(dbl):  # a vertex visited twice: its (I, J) entries are diagonal too
                    lay = packed_layout(m)
                    h = loc.assemble()  # packed (P, nb)
                    q, e = np.divmod(dbl, nb)
                    dof = 2 * s.verts[lo:hi][e, lay.iu[q] // 2] + lay.iu[q] % 2
                    diag += np.bincount(dof, 2.0 * h.ravel()[dbl], minlength=self.n_dof)
                if mixed:
                    V = _strain_columns(Y)
                    d2E += np.einsum("Ikn,Iln->kl", V, loc.matvec(V))
            diag += np.bincount(gdofs, vals, minlength=self.n_dof)
        return diag, d2E

    def evaluate(self, corners, order=2, mixed=True, reference=None, areas=False) -> Evaluation:
        """Energy, gradient and (order 2) the Hessian, Ξ, ∂E/∂e and ∂²E/∂e².

        Parameters
        ----------
        corners : ndarray (nnz, 2)
            Unwrapped corner positions (:meth:`PolygonMesh.corner_positions`).
        order : {1, 2}
        mixed : bool
            Also compute ∂E/∂e and (order 2) Ξ and ∂²E/∂e².
        reference : ndarray (nnz, 2), optional
            Corners X that the strain acts on (y = (I + e) X + u); default the current ones.
        areas : bool
            Also return the cell areas (:attr:`Evaluation.cell_areas`; None for a model of
            edge terms only): the FIRE phase's inversion check at no extra pass.
        """
        self.counts["hessian" if order >= 2 else "gradient"] += 1
        if order >= 2 and self._pattern is None:
            self._build_pattern()
        n = self.n_dof
        energy = 0.0
        grad = np.zeros(n)
        data = None  # the first group's bincount is the data array
        xi = np.zeros((n, 3)) if (mixed and order >= 2) else None
        dE = np.zeros(3) if mixed else None
        d2E = np.zeros((3, 3)) if (mixed and order >= 2) else None
        cell_areas = None
        if areas and any(s.support == "cells" for s in self.sets):
            cell_areas = np.empty(self.topology.n_cells)
        for gi, group in enumerate(self._groups()):
            size, members = group
            buf = self._buffer(size) if order >= 2 else None
            gdofs = self._group_dofs(gi, group)
            gvals = self._buffer(len(gdofs), "gradient")
            xvals = self._buffer(3 * len(gdofs), "xi").reshape(3, -1) if xi is not None \
                else None
            for (si, lo, hi, off), (glo, ghi) in zip(members, self._group_dof_ranges(group)):
                s = self.sets[si]
                m = s.m
                Y = gather(corners, s.pos[lo:hi])
                loc = self._local(s, Y, s.ids[lo:hi], order)
                energy += float(loc.energy.sum())
                gvals[glo:ghi] = loc.gradient.ravel()
                if cell_areas is not None and s.support == "cells":
                    cell_areas[s.ids[lo:hi]] = loc.geometry.A
                if order >= 2:  # packed (P, nb), in place in the group buffer
                    loc.assemble(out=buf[off:off + (hi - lo) * packed_layout(m).P])
                if mixed:
                    X = Y if reference is None else gather(reference, s.pos[lo:hi])
                    nb = hi - lo
                    dX = strain_displacements(centred(X)).reshape(nb, 2 * m, 3)
                    dE += loc.gradient.reshape(-1) @ dX.reshape(-1, 3)
                    if order >= 2:
                        # h G X from the packed blocks the Hessian just made (Local.matvec, from
                        # the factors, costs 1.2 x as much in all here: 4.4 against 3.7 ms at
                        # 10^4 cells, benchmarks/bench_assembly.py; it serves diagonal())
                        xl = np.matmul(np.ascontiguousarray(np.moveaxis(loc.full(), -1, 0)), dX)
                        d2E += dX.reshape(-1, 3).T @ xl.reshape(-1, 3)
                        xvals[:, glo:ghi] = xl.reshape(-1, 3).T
            # one scatter per group, not one full-length bincount per chunk
            grad += np.bincount(gdofs, gvals, minlength=n)
            if xvals is not None:
                for k in range(3):
                    xi[:, k] += np.bincount(gdofs, xvals[k], minlength=n)
            if order >= 2:
                slots, dbl = self._group_slots(gi, group)
                part = np.bincount(slots, buf, minlength=self._pattern[2])
                if len(dbl):
                    np.add.at(part, slots[dbl], buf[dbl])
                if data is None:
                    data = part
                else:
                    data += part
        upper = None
        if order >= 2:
            indptr, cols, nnz = self._pattern
            if data is None:
                data = np.zeros(nnz)
            upper = sp.csr_matrix((data, cols, indptr), shape=(n, n))
            upper.has_sorted_indices = True
        if d2E is not None:
            d2E = 0.5 * (d2E + d2E.T)
        return Evaluation(energy, grad.reshape(-1, 2), upper, xi, dE, d2E,
                          self._full_pattern if order >= 2 else None, cell_areas=cell_areas)


def _strain_columns(X) -> np.ndarray:
    """∂y/∂e_m = G_m X̃ of the corners X (n, m, 2) of a block, X̃ centred per element, as
    element-last columns (2m, 3, n) (the layout of :meth:`Local.matvec`)."""
    n, m = X.shape[0], X.shape[1]
    G = strain_displacements(centred(X))  # (n, m, 2, 3)
    return np.ascontiguousarray(G.reshape(n, 2 * m, 3).transpose(1, 2, 0))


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
