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

    The Hessian is built packed and element-last (:meth:`assemble`): the upper triangle of
    each element's 2m × 2m block, row by row, as an array (P, n) with P = m(2m + 1), so that
    every operation is one long vector operation over the n elements (element-first blocks
    of 2 × 2 entries would leave numpy with inner loops of length 2) and only half of the
    symmetric entries are computed and scattered. Side factors and templates that only
    couple a corner with itself and its two neighbours (the area's ∂²A) are kept as a
    *band*: diagonal blocks D (m, 2, 2, n) and the blocks U (m, 2, 2, n) of each corner i
    with corner i+1 (the block (i+1, i) is Uᵀ), at O(m) cost per element. The rank-one
    factors are written as Σ_r (s_r a_r) a_rᵀ with a_r = √|c_r| ∇q_r and s_r = sign c_r.

    Parameters
    ----------
    n, m : int
    order : {0, 1, 2}
    """

    def __init__(self, n, m, order):
        self.n, self.m, self.order = n, m, order
        self.energy = np.zeros(n)
        self.gradient = np.zeros((n, m, 2)) if order >= 1 else None
        self._vecs, self._coefs, self._templates, self._dense = [], [], [], None
        self._D = self._U = None
        self._packed = None

    def add_rank1(self, coef, vec):
        """Hessian += coef · vec vecᵀ; ``coef`` (n,), ``vec`` (n, m, 2)."""
        self._vecs.append(vec.reshape(self.n, 2 * self.m).T)
        self._coefs.append(np.broadcast_to(np.asarray(coef, dtype=float), (self.n,)))

    def _band(self):
        if self._D is None:
            self._D = np.zeros((self.m, 2, 2, self.n))
            self._U = np.zeros((self.m, 2, 2, self.n))
        return self._D, self._U

    def add_sides(self, coef, normal):
        """Hessian += Σ_i coef_i w_i w_iᵀ, w_i = normal_i at corner i+1 and −normal_i at
        corner i (cyclic); ``coef`` (n, m), ``normal`` (n, m, 2)."""
        n, m = self.n, self.m
        coef = np.broadcast_to(np.asarray(coef, dtype=float), (n, m))
        if m < 3:  # corners i and i+1 are not distinct neighbours: one rank-one factor a side
            for i in range(m):
                w = np.zeros((n, m, 2))
                w[:, i] = -normal[:, i]
                w[:, (i + 1) % m] += normal[:, i]
                self.add_rank1(coef[:, i], w)
            return
        nu = np.ascontiguousarray(np.moveaxis(normal, 0, -1))  # (m, 2, n)
        c = np.ascontiguousarray(coef.T)  # (m, n)
        # c (ν νᵀ): the outer product first, so that the block is exactly symmetric
        nn = np.empty((m, 2, 2, n))
        np.multiply(nu[:, :, None], nu[:, None, :], out=nn)
        nn *= c[:, None, None]
        D, U = self._band()
        D += nn  # side i at its first corner i ...
        D[1:] += nn[:-1]  # ... and at its second corner i+1
        D[0] += nn[m - 1]
        U -= nn  # block (i, i+1): −c ν νᵀ

    def add_template(self, coef, J):
        """Hessian += coef · J; ``coef`` (n,), ``J`` (2m, 2m) the same for every element."""
        coef = np.broadcast_to(np.asarray(coef, dtype=float), (self.n,))
        band = _template_band(J, self.m)
        if band is None:
            self._templates.append((coef, np.asarray(J, dtype=float)))
            return
        Dj, Uj = band
        D, U = self._band()
        if Dj is not None:
            D += Dj[..., None] * coef
        U += Uj[..., None] * coef

    def add_dense(self, h):
        """Hessian += h, (n, m, 2, m, 2)."""
        self._dense = h if self._dense is None else self._dense + h

    def assemble(self, out=None) -> np.ndarray:
        """The summed local Hessians, packed: the upper triangle (diagonal included) of each
        element's 2m × 2m Hessian row by row, element-last, (P, n) with P = m(2m + 1):
        ``[off(I) + J − I, c]`` = ∂²E_c/∂x_I ∂x_J for I ≤ J, x = (r_0x, r_0y, r_1x, …)
        (:func:`packed_layout`). Written into ``out`` (a flat float64 array of P·n
        entries) when given. Half the entries of the full blocks: the assembly scatters
        each pair once, into the upper triangle of the sparse matrix
        (:mod:`polymech.assembly`)."""
        n, m = self.n, self.m
        lay = packed_layout(m)
        M, P = 2 * m, lay.P
        if self._packed is not None:
            if out is None:
                return self._packed
            h = out.reshape(P, n)
            h[...] = self._packed
            return h
        h = np.empty((P, n)) if out is None else out.reshape(P, n)
        off = lay.off
        if self._vecs:
            # (2m, n) C-ordered: the vectors arrive as transposed views, and rows strided by
            # 2m made the products below twice as slow (0.87 against 0.41 ms, 2000 hexagons)
            a, sa = [], []
            for v, c in zip(self._vecs, self._coefs):
                nonneg = bool((c >= 0).all())  # (the elasticities': s a = a, no pass)
                x = np.multiply(v, np.sqrt(c if nonneg else np.abs(c)), order="C")
                a.append(x)
                sa.append(x if nonneg else x * np.sign(c))
            tmp = np.empty((M, n)) if len(a) > 1 else None
            for i in range(M):  # row i of the upper triangle: columns i … 2m − 1
                seg = h[off[i]:off[i] + M - i]
                np.multiply(a[0][i:], sa[0][i], out=seg)
                for r in range(1, len(a)):
                    t = tmp[:M - i]
                    np.multiply(a[r][i:], sa[r][i], out=t)
                    seg += t
        else:
            h[...] = 0.0
        for coef, J in self._templates:
            h += J[lay.iu, lay.ju][:, None] * coef
        if self._D is not None:
            _add_band(h, self._D, self._U, off, m)
        if self._dense is not None:
            h += self._dense.reshape(n, M, M)[:, lay.iu, lay.ju].T
        self._packed = h
        return h

    def matvec(self, V) -> np.ndarray:
        """Each element's summed local Hessian times its columns ``V``, element-last:
        ``V`` (2m, k, n) → (2m, k, n), out[:, :, c] = h_c V[:, :, c].

        From the factors as the terms gave them, not from the dense blocks: a rank-one factor
        as s a (aᵀ V), the band as its diagonal blocks D and neighbour blocks U, Uᵀ, templates
        and dense blocks as products; O(m k) per element and factor against O(m² k) for
        ``full() @ V`` (and no (n, 2m, 2m) copy): the strain columns of Ξ and ∂²E/∂e²."""
        n, m = self.n, self.m
        M = 2 * m
        V = np.asarray(V, dtype=float)
        k = V.shape[1]
        out = np.zeros((M, k, n))
        for v, c in zip(self._vecs, self._coefs):
            v = np.ascontiguousarray(v)  # (transposed views: strided products cost 2.5 ×)
            w = np.einsum("jn,jkn->kn", v, V)
            w *= c
            out += v[:, None, :] * w[None]
        if self._D is not None:
            Vb = V.reshape(m, 2, k, n)
            ob = out.reshape(m, 2, k, n)
            ob += np.einsum("iabn,ibkn->iakn", self._D, Vb)
            # block (i, i+1) = U[i] and its transpose (i+1, i), cyclic
            ob += np.einsum("iabn,ibkn->iakn", self._U, np.roll(Vb, -1, axis=0))
            ob += np.roll(np.einsum("iban,ibkn->iakn", self._U, Vb), 1, axis=0)
        for coef, J in self._templates:
            out += np.einsum("IJ,Jkn->Ikn", J, V) * coef
        if self._dense is not None:
            out += np.einsum("nIJ,Jkn->Ikn", self._dense.reshape(n, M, M), V)
        return out

    def diagonal(self) -> np.ndarray:
        """The diagonal of each element's summed local Hessian, element-last (2m, n), from the
        factors (no packed blocks)."""
        n, m = self.n, self.m
        M = 2 * m
        d = np.zeros((M, n))
        for v, c in zip(self._vecs, self._coefs):
            d += v * v * c
        if self._D is not None:
            db = d.reshape(m, 2, n)
            db[:, 0] += self._D[:, 0, 0]
            db[:, 1] += self._D[:, 1, 1]
        for coef, J in self._templates:
            d += np.diag(J)[:, None] * coef
        if self._dense is not None:
            d += np.einsum("nII->In", self._dense.reshape(n, M, M))
        return d

    def full(self) -> np.ndarray:
        """The summed local Hessians unpacked, element-last (2m, 2m, n)."""
        m = self.m
        lay = packed_layout(m)
        return self.assemble()[lay.full].reshape(2 * m, 2 * m, self.n)

    @property
    def hessian(self) -> np.ndarray:
        """The summed local Hessians element-first, (n, m, 2, m, 2) (unpacked)."""
        m = self.m
        return np.moveaxis(self.full().reshape(m, 2, m, 2, self.n), -1, 0)


def _add_band(h, D, U, off, m):
    """h (P, n) += the band: per row I = 2i + a of corner i, the diagonal block's entries
    (2i + b ≥ I) at packed I's offset + b − a, block (i, i+1) at + 2 + b − a, and on corner 0's
    rows the wrap-around block (0, m − 1) = U[m − 1]ᵀ at + 2(m − 1) + b − a. Slice adds of
    rows (a gathered copy and a fancy ``+=`` of the whole band cost 2.5 × as much)."""
    for i in range(m):
        o0, o1 = off[2 * i], off[2 * i + 1]
        h[o0:o0 + 2] += D[i, 0]
        h[o1] += D[i, 1, 1]
        if i + 1 < m:
            h[o0 + 2:o0 + 4] += U[i, 0]
            h[o1 + 1:o1 + 3] += U[i, 1]
    k = 2 * (m - 1)
    h[off[0] + k:off[0] + k + 2] += U[m - 1, :, 0]
    h[off[1] + k - 1:off[1] + k + 1] += U[m - 1, :, 1]


class PackedLayout:
    """Index maps of the packed upper triangle of a 2m × 2m local Hessian (m corners).

    Attributes
    ----------
    P : int
        Packed entries, m(2m + 1).
    iu, ju : ndarray (P,)
        Row and column of each packed entry (row-major upper triangle).
    off : ndarray (2m,)
        Packed index of the diagonal entry of each row (rows are contiguous).
    full : ndarray (4m²,)
        Packed index of every entry of the full matrix (row-major), symmetric.
    """

    def __init__(self, m):
        M = 2 * m
        self.P = M * (M + 1) // 2
        self.iu, self.ju = np.triu_indices(M)
        #: corner and coordinate of each packed entry's row (i, a) and column (j, b)
        self.i, self.a = self.iu // 2, self.iu % 2
        self.j, self.b = self.ju // 2, self.ju % 2
        self.off = np.array([i * M - i * (i - 1) // 2 for i in range(M)])
        pk = np.empty((M, M), dtype=np.int64)
        pk[self.iu, self.ju] = np.arange(self.P)
        pk[self.ju, self.iu] = np.arange(self.P)
        self.full = pk.ravel()


_LAYOUTS: dict = {}


def packed_layout(m) -> PackedLayout:
    """The cached :class:`PackedLayout` of m corners."""
    lay = _LAYOUTS.get(m)
    if lay is None:
        lay = _LAYOUTS[m] = PackedLayout(m)
    return lay


_BANDS: dict = {}


def _template_band(J, m):
    """(D (m, 2, 2) or None when zero, U (m, 2, 2)) of a constant template J (2m, 2m) that
    only couples each corner with itself and its neighbours (and is symmetric), else None
    (cached per template array)."""
    hit = _BANDS.get(id(J))
    if hit is not None and hit[0] is J:
        return hit[1]
    band = None
    Jf = np.asarray(J, dtype=float)
    if m >= 3 and Jf.shape == (2 * m, 2 * m) and np.array_equal(Jf, Jf.T):
        Jb = Jf.reshape(m, 2, m, 2)
        i = np.arange(m)
        D = Jb[i, :, i, :]
        U = Jb[i, :, (i + 1) % m, :]
        rest = Jb.copy()
        rest[i, :, i, :] = 0.0
        rest[i, :, (i + 1) % m, :] = 0.0
        rest[(i + 1) % m, :, i, :] = 0.0
        if not rest.any():
            band = (D.copy() if D.any() else None, U.copy())
    if len(_BANDS) > 256:
        _BANDS.clear()
    _BANDS[id(J)] = (J, band)
    return band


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

    def remap(self, old_topology, new_topology, cell_map=None,
              vertex_map=None) -> "EnergyTerm":
        """The term on a new topology: after T1 swaps renumbered the edges, or T2 removals
        (``cell_map``: new id of every old cell, −1 for removed ones) renumbered the cells, or
        dissolved two-fold vertices (``vertex_map``: new id of every old vertex, −1 for the
        removed ones) renumbered the vertices.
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
