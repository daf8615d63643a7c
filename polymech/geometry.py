r"""Polygon area, perimeter and edge length with exact local derivatives.

All kernels act on dense blocks of corners ``Y`` of shape (n, k, 2) — n polygons with k corners
each, counter-clockwise — and are pure functions. Coordinates are centred per polygon first, so
that the results do not lose digits on meshes far from the origin.

Area (shoelace), with :math:`R = \begin{pmatrix}0&1\\-1&0\end{pmatrix}`:

.. math::

    A = \tfrac12 \sum_i \mathbf r_i \times \mathbf r_{i+1},\qquad
    \frac{\partial A}{\partial \mathbf r_i} = \tfrac12 R(\mathbf r_{i+1}-\mathbf r_{i-1}),\qquad
    \frac{\partial^2 A}{\partial \mathbf r_i\partial \mathbf r_{i\pm1}} = \pm\tfrac12 R .

Perimeter, with :math:`\mathbf e_i=\mathbf r_{i+1}-\mathbf r_i`, :math:`L_i=|\mathbf e_i|`,
:math:`\mathbf t_i=\mathbf e_i/L_i`:

.. math::

    P=\sum_i L_i,\qquad \frac{\partial P}{\partial \mathbf r_i}=\mathbf t_{i-1}-\mathbf t_i,\qquad
    \frac{\partial^2 L_i}{\partial \mathbf e_i^2}=\frac{I-\mathbf t_i\mathbf t_i^{\mathsf T}}{L_i}.

Local Hessians are laid out as (n, k, 2, k, 2): ``h[c, i, a, j, b]`` = ∂²/∂r_i^a ∂r_j^b, so
``h.reshape(n, 2k, 2k)`` is each element's Hessian as a matrix (batched BLAS applies). The
second derivative of A is a constant matrix (:func:`area_hessian`), that of P a sum of side
factors (ν ν ᵀ)/L (:func:`normals`); the accumulator :class:`polymech.energy.base.Local` turns
them and the rank-one parts into dense blocks with one batched matrix product. A
:class:`Block` holds the corners of one side-count bucket and computes the shared geometry
(edges, lengths, tangents, normals, areas, gradients) once for every term.
"""

from __future__ import annotations

import numpy as np

#: rotation by −90°: R @ (x, y) = (y, −x)
ROT = np.array([[0.0, 1.0], [-1.0, 0.0]])


def centred(Y):
    """Corners minus their mean, (n, k, 2).

    On the rows viewed as (n, 2k): the x and y sums by einsum over strided columns, the
    mean tiled to (n, 2k), one same-shape subtraction. Broadcasting an (n, 1, 2) mean over
    (n, k, 2) runs numpy's inner loop over the last axis of length 2 (2000 hexagons: 113 µs
    for the subtraction alone against 9 µs same-shape); the same values to the bit (the sums
    run corner by corner, as before)."""
    k = Y.shape[-2]
    if k == 0 or Y.ndim != 3:
        return Y - Y.mean(axis=-2, keepdims=True)
    n = Y.shape[0]
    Yf = np.ascontiguousarray(Y).reshape(n, 2 * k)
    s = np.empty((n, 2))
    np.einsum("nk->n", Yf[:, 0::2], out=s[:, 0])
    np.einsum("nk->n", Yf[:, 1::2], out=s[:, 1])
    s *= 1.0 / k
    return (Yf - np.tile(s, (1, k))).reshape(n, k, 2)


def _cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def lengths(v):
    """|v| of 2-vectors ``v`` (..., 2) → (...): √(x² + y²), computed in place.

    Not ``np.hypot``: its guard against overflow (|v| beyond ~1e154) costs 8 × as much here
    (1.4 ms against 0.18 ms for 6·10⁴ vectors), and the two agree to rounding (≤ 1 ulp)."""
    x, y = v[..., 0], v[..., 1]
    s = x * x
    s += y * y
    return np.sqrt(s, out=s)


def gather(a, idx):
    """``a[idx]`` for an array of rows ``a`` (N, ...) and integer ``idx`` of any shape:
    ``np.take`` along axis 0, the same values 7–8 × faster than fancy indexing for (N, 2)
    coordinates (6·10⁵ corners: 2.1 against 17.7 ms, numpy 2.4)."""
    return np.take(a, idx, axis=0)


def rowsum(a):
    """Sum over the last, short axis of ``a`` (..., k): ``a.sum(axis=-1)`` reduces a short
    axis pairwise per row, 3.5 × slower than einsum's loop (k = 6, 3000 rows)."""
    return np.einsum("...k->...", a)


def _cross_sum(a, b):
    """Σ_i a_i × b_i over the corners of each polygon, (n, k, 2) → (n,)."""
    return (np.einsum("...k,...k->...", a[..., 0], b[..., 1])
            - np.einsum("...k,...k->...", a[..., 1], b[..., 0]))


def csr_area(corners, offsets, nxt=None):
    """Signed areas of the CSR polygons ``corners`` (nnz, 2) / ``offsets`` (C+1,) → (C,),
    each cell centred first (no loss of digits far from the origin)."""
    sides = np.diff(offsets)
    if nxt is None:
        nxt = np.arange(1, offsets[-1] + 1)
        nxt[offsets[1:] - 1] = offsets[:-1]
    mean = np.add.reduceat(corners, offsets[:-1], axis=0) / sides[:, None]
    Y = corners - np.repeat(mean, sides, axis=0)
    return 0.5 * np.add.reduceat(_cross(Y, gather(Y, nxt)), offsets[:-1])


def polygon_centroid(Y):
    """Area centroids of polygons ``Y`` (n, k, 2) → (n, 2)."""
    m = Y.mean(axis=-2, keepdims=True)
    Yc = Y - m
    Yn = nxt(Yc)
    w = _cross(Yc, Yn)
    A = 0.5 * rowsum(w)
    c = ((Yc + Yn) * w[..., None]).sum(axis=-2) / (6.0 * A[..., None])
    return c + m[..., 0, :]


def nxt(Y):
    """Corner i+1 of every polygon (cyclic), (n, k, 2)."""
    return np.concatenate((Y[:, 1:], Y[:, :1]), axis=1)


def prv(Y):
    """Corner i−1 of every polygon (cyclic), (n, k, 2)."""
    return np.concatenate((Y[:, -1:], Y[:, :-1]), axis=1)


def polygon_area(Y):
    """Signed areas of polygons ``Y`` (n, k, 2) → (n,)."""
    Y = centred(Y)
    return 0.5 * _cross_sum(Y, nxt(Y))


def polygon_area_gradient(Y):
    """∂A/∂r_i = ½ R (r_{i+1} − r_{i−1}), (n, k, 2)."""
    d = nxt(Y) - prv(Y)
    g = np.empty_like(d)
    np.multiply(d[..., 1], 0.5, out=g[..., 0])
    np.multiply(d[..., 0], -0.5, out=g[..., 1])
    return g


def _per_component(op, v, s):
    """``op(v, s[..., None])`` for 2-vectors ``v`` (..., 2) and scalars ``s`` (...), one
    component at a time: broadcasting ``s`` over the last axis runs numpy's inner loop over
    that axis of length 2 (2000 hexagons: 80 against 42 µs for a division)."""
    out = np.empty_like(v)
    op(v[..., 0], s, out=out[..., 0])
    op(v[..., 1], s, out=out[..., 1])
    return out


def edge_vectors(Y):
    """e_i = r_{i+1} − r_i, (n, k, 2)."""
    return nxt(Y) - Y


def polygon_perimeter(Y):
    """Perimeters, (n,)."""
    return rowsum(lengths(edge_vectors(Y)))


def polygon_perimeter_gradient(t):
    """∂P/∂r_i = t_{i−1} − t_i from unit tangents ``t`` (n, k, 2)."""
    return prv(t) - t


class Block:
    """The corners of n polygons with k sides (or of n edges, k = 2) and the geometry every
    term may need, each computed once on first use.

    Attributes
    ----------
    Y : ndarray (n, k, 2)
        Unwrapped corners, counter-clockwise.
    ids : ndarray (n,)
        Cell (or edge) ids of the rows.
    Yc : centred corners; e, L, t : side vectors (n, k, 2), lengths (n, k), unit tangents;
    nu : side normals (n, k, 2); A, gA : areas (n,) and ∂A/∂r (n, k, 2); P, gP : perimeters
    (n,) and ∂P/∂r (n, k, 2).
    """

    def __init__(self, Y, ids):
        self.Y, self.ids = Y, ids
        self.n, self.k = Y.shape[0], Y.shape[1]

    def __getattr__(self, name):  # lazily computed geometry (only called when missing)
        if name == "Yc":
            v = centred(self.Y)
        elif name == "e":
            v = nxt(self.Y) - self.Y
        elif name == "L":
            e = self.e
            v = lengths(e)
        elif name == "t":  # a zero-length side has no tangent: 0 (its subgradient's centre)
            v = _per_component(np.divide, self.e, np.where(self.L > 0, self.L, 1.0))
        elif name == "inv_L":
            L = self.L
            v = np.where(L > 0, 1.0 / np.where(L > 0, L, 1.0), 0.0)
        elif name == "A":  # shoelace about the mean corner (digits kept far from the origin)
            Yc = self.Yc
            v = 0.5 * _cross_sum(Yc, nxt(Yc))
        elif name == "gA":
            v = polygon_area_gradient(self.Y)
        elif name == "P":
            v = rowsum(self.L)
        elif name == "gP":
            v = polygon_perimeter_gradient(self.t)
        elif name == "nu":
            v = normals(self.t)
        else:
            raise AttributeError(name)
        self.__dict__[name] = v
        return v


def normals(t):
    """Side normals ν = R t (unit, perpendicular to the tangents ``t`` (n, k, 2)):
    I − t tᵀ = ν νᵀ, so a length's Hessian is the side factor (ν νᵀ)/L."""
    return np.stack([t[..., 1], -t[..., 0]], axis=-1)


_AREA_TEMPLATES = {}


def area_hessian(k) -> np.ndarray:
    """∂²A of a k-gon, (2k, 2k), constant: blocks (i, i+1) = ½R, (i+1, i) = −½R (cyclic)."""
    J = _AREA_TEMPLATES.get(k)
    if J is None:
        J = np.zeros((k, 2, k, 2))
        for i in range(k):
            j = (i + 1) % k
            J[i, :, j, :] += 0.5 * ROT
            J[j, :, i, :] -= 0.5 * ROT
        J = J.reshape(2 * k, 2 * k)
        J.flags.writeable = False
        _AREA_TEMPLATES[k] = J
    return J


def area_change(Y, dY):
    """A(Y + dY) − A(Y) without cancellation, (n,)."""
    Yc = centred(Y)
    Yn, dYn = nxt(Yc), nxt(dY)
    return 0.5 * (_cross(Yc, dYn) + _cross(dY, Yn) + _cross(dY, dYn)).sum(axis=-1)


def length_change(e, de):
    """|e + de| − |e| without cancellation; ``e``, ``de`` (..., 2) → (...)."""
    L = np.linalg.norm(e, axis=-1)
    L1 = np.linalg.norm(e + de, axis=-1)
    num = 2.0 * np.sum(e * de, axis=-1) + np.sum(de * de, axis=-1)
    den = L + L1
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)
    return out


def perimeter_change(Y, dY):
    """P(Y + dY) − P(Y) without cancellation, (n,)."""
    return length_change(edge_vectors(Y), edge_vectors(dY)).sum(axis=-1)
