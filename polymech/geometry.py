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
``h.reshape(n, 2k, 2k)`` is each element's Hessian as a matrix (batched BLAS applies).
"""

from __future__ import annotations

import numpy as np

#: rotation by −90°: R @ (x, y) = (y, −x)
ROT = np.array([[0.0, 1.0], [-1.0, 0.0]])


def centred(Y):
    """Corners minus their mean, (n, k, 2)."""
    return Y - Y.mean(axis=-2, keepdims=True)


def _cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def csr_area(corners, offsets, nxt=None):
    """Signed areas of the CSR polygons ``corners`` (nnz, 2) / ``offsets`` (C+1,) → (C,),
    each cell centred first (no loss of digits far from the origin)."""
    sides = np.diff(offsets)
    if nxt is None:
        nxt = np.arange(1, offsets[-1] + 1)
        nxt[offsets[1:] - 1] = offsets[:-1]
    mean = np.add.reduceat(corners, offsets[:-1], axis=0) / sides[:, None]
    Y = corners - np.repeat(mean, sides, axis=0)
    return 0.5 * np.add.reduceat(_cross(Y, Y[nxt]), offsets[:-1])


def polygon_centroid(Y):
    """Area centroids of polygons ``Y`` (n, k, 2) → (n, 2)."""
    m = Y.mean(axis=-2, keepdims=True)
    Yc = Y - m
    Yn = np.roll(Yc, -1, axis=-2)
    w = _cross(Yc, Yn)
    A = 0.5 * w.sum(axis=-1)
    c = ((Yc + Yn) * w[..., None]).sum(axis=-2) / (6.0 * A[..., None])
    return c + m[..., 0, :]


def polygon_area(Y):
    """Signed areas of polygons ``Y`` (n, k, 2) → (n,)."""
    Y = centred(Y)
    return 0.5 * _cross(Y, np.roll(Y, -1, axis=-2)).sum(axis=-1)


def polygon_area_gradient(Y):
    """∂A/∂r_i, (n, k, 2)."""
    d = np.roll(Y, -1, axis=-2) - np.roll(Y, 1, axis=-2)
    return 0.5 * np.stack([d[..., 1], -d[..., 0]], axis=-1)


def edge_vectors(Y):
    """e_i = r_{i+1} − r_i, (n, k, 2)."""
    return np.roll(Y, -1, axis=-2) - Y


def polygon_perimeter(Y):
    """Perimeters, (n,)."""
    return np.linalg.norm(edge_vectors(Y), axis=-1).sum(axis=-1)


def polygon_perimeter_gradient(t):
    """∂P/∂r_i = t_{i−1} − t_i from unit tangents ``t`` (n, k, 2)."""
    return np.roll(t, 1, axis=-2) - t


def add_area_hessian(h, coef):
    """h += coef · ∂²A (the constant ±½R blocks); ``h`` (n, k, 2, k, 2), ``coef`` (n,)."""
    k = h.shape[1]
    i = np.arange(k)
    j = (i + 1) % k
    blk = 0.5 * coef[None, :, None, None] * ROT  # (1, n, 2, 2), broadcast over the k sides
    # h[:, i, :, j, :] has shape (k, n, 2, 2): advanced indices split by a slice come first
    h[:, i, :, j, :] += blk
    h[:, j, :, i, :] -= blk


def add_perimeter_hessian(h, coef, t, L):
    """h += coef · ∂²P; ``t`` (n, k, 2) unit tangents, ``L`` (n, k) lengths, ``coef`` (n,);
    ``h`` (n, k, 2, k, 2)."""
    k = h.shape[1]
    i = np.arange(k)
    j = (i + 1) % k
    M = (np.eye(2) - t[..., :, None] * t[..., None, :]) / L[..., None, None]
    M *= coef[:, None, None, None]
    M = np.moveaxis(M, 1, 0)  # (k, n, 2, 2): the layout of h[:, i, :, j, :]
    h[:, i, :, i, :] += M
    h[:, j, :, j, :] += M
    h[:, i, :, j, :] -= M
    h[:, j, :, i, :] -= M


def area_change(Y, dY):
    """A(Y + dY) − A(Y) without cancellation, (n,)."""
    Yc = centred(Y)
    Yn, dYn = np.roll(Yc, -1, axis=-2), np.roll(dY, -1, axis=-2)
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
