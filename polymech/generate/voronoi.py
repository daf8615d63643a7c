"""Disordered periodic tissue: the periodic Voronoi tessellation of uniformly random seeds."""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from ..mesh import PolygonMesh

#: periodic copies of the seeds within this many mean spacings of the box are added so that
#: every Voronoi cell of an original seed is complete (Poisson cells have a circumradius of
#: a few spacings at most; the construction checks and widens the margin if needed)
MARGIN = 3.0


def voronoi(cells, seed=0, area=1.0) -> PolygonMesh:
    """Periodic Voronoi tiling of ``cells`` uniform random seeds, mean cell area ``area``.

    The box is square with side sqrt(cells · area). The tessellation is the dual of the
    Delaunay triangulation of the seeds and their periodic copies within a margin of the box
    (≈ 1 + 4·MARGIN/√N copies per seed instead of 9): every Voronoi corner is the circumcentre
    of a triangle, the cell of a seed is the circumcentres of its triangles ordered by angle,
    all vectorized. Corners shared across copies are merged modulo the box. Reproducible from
    ``seed``.

    Cells are numbered along a Z-order (Morton) curve through their seeds, and vertices in the
    order the cells first visit them, so that cells and vertices close in space are close in
    memory: the Hessian's scatter then writes its data nearly in order (10⁵ cells: 41 ms
    against 94 ms with the seeds in random order).
    """
    from scipy.spatial import Delaunay

    try:
        n = int(cells)
    except (TypeError, ValueError):
        raise ParameterError(f"cells must be an integer (got {cells!r})") from None
    if n != cells or n < 3:
        raise ParameterError(f"cells must be an integer >= 3 (got {cells!r})")
    try:
        rng = np.random.default_rng(seed)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"seed must be a non-negative integer (got {seed!r}: {exc})") \
            from None
    L = float(np.sqrt(n * float(area)))
    pts = rng.uniform(0.0, L, size=(n, 2))
    pts = pts[np.argsort(z_order(pts / L), kind="stable")]
    spacing = L / np.sqrt(n)
    margin = MARGIN
    while True:
        m = min(margin * spacing, 3.0 * L)
        ext = _periodic_copies(pts, L, m)
        tri = Delaunay(ext)
        corners, offsets, ok = _cells(tri, ext, n, pts)
        if ok:
            break
        if m >= 3.0 * L:  # pragma: no cover - three rings of copies bound every cell
            raise ParameterError("Voronoi construction failed (unbounded cell); try another "
                                 "seed")
        margin *= 2.0
    box = np.array([[L, 0.0], [0.0, L]])
    return PolygonMesh.from_corners(corners, offsets, box=box, tol=1e-7)


def _spread_bits(x):
    """Interleave zeros between the low 32 bits of ``x`` (uint64 array)."""
    x = x & np.uint64(0xFFFFFFFF)
    for shift, mask in ((16, 0x0000FFFF0000FFFF), (8, 0x00FF00FF00FF00FF),
                        (4, 0x0F0F0F0F0F0F0F0F), (2, 0x3333333333333333),
                        (1, 0x5555555555555555)):
        x = (x | (x << np.uint64(shift))) & np.uint64(mask)
    return x


def z_order(s, bits=16) -> np.ndarray:
    """Morton keys (n,) of points ``s`` (n, 2) in the unit square: the bits of the cell of
    a 2^bits × 2^bits grid that holds each point, x and y interleaved (bits ≤ 32)."""
    if not 1 <= bits <= 32:
        raise ParameterError(f"z_order takes 1 to 32 bits per axis, got {bits}")
    g = np.clip(np.floor(np.asarray(s, dtype=float) * 2**bits), 0, 2**bits - 1)
    g = g.astype(np.uint64)
    return _spread_bits(g[:, 0]) | (_spread_bits(g[:, 1]) << np.uint64(1))


def _periodic_copies(pts, L, m):
    """The seeds and their copies within ``m`` of the box (the neighbours' strips; more than
    one ring of copies where ``m`` exceeds the box, as for a handful of cells)."""
    out = [pts]
    r = max(1, int(np.ceil(m / L)))
    for i in range(-r, r + 1):
        for j in range(-r, r + 1):
            if i == j == 0:
                continue
            q = pts + np.array([i, j]) * L
            keep = ((q[:, 0] > -m) & (q[:, 0] < L + m) & (q[:, 1] > -m) & (q[:, 1] < L + m))
            out.append(q[keep])
    return np.concatenate(out)


def _cells(tri, ext, n, pts):
    """Corners (nnz, 2) and offsets (n+1,) of the Voronoi cells of the first ``n`` points;
    ``ok`` is False when a cell reaches the hull of the copies (margin too small)."""
    S = tri.simplices  # (T, 3)
    P = ext[S]  # (T, 3, 2)
    a, b, c = P[:, 0], P[:, 1], P[:, 2]
    d = 2.0 * (a[:, 0] * (b[:, 1] - c[:, 1]) + b[:, 0] * (c[:, 1] - a[:, 1])
               + c[:, 0] * (a[:, 1] - b[:, 1]))
    na, nb, nc = (a * a).sum(1), (b * b).sum(1), (c * c).sum(1)
    cc = np.stack([(na * (b[:, 1] - c[:, 1]) + nb * (c[:, 1] - a[:, 1]) + nc * (a[:, 1] - b[:, 1])),
                   (na * (c[:, 0] - b[:, 0]) + nb * (a[:, 0] - c[:, 0]) + nc * (b[:, 0] - a[:, 0]))],
                  axis=1) / d[:, None]
    # the cells of the seeds must not reach the hull of the copies (there a Voronoi cell is
    # unbounded or cut short): no triangle at a seed may touch a hull point
    inc_p, inc_t = S.ravel(), np.repeat(np.arange(len(S)), 3)
    sel = inc_p < n
    inc_p, inc_t = inc_p[sel], inc_t[sel]
    on_hull = np.zeros(len(ext), dtype=bool)
    on_hull[tri.convex_hull.ravel()] = True
    if on_hull[S[np.unique(inc_t)]].any():
        return None, None, False
    ang = np.arctan2(cc[inc_t, 1] - pts[inc_p, 1], cc[inc_t, 0] - pts[inc_p, 0])
    order = np.lexsort((ang, inc_p))
    inc_p, inc_t = inc_p[order], inc_t[order]
    counts = np.bincount(inc_p, minlength=n)
    offsets = np.concatenate([[0], np.cumsum(counts)])
    corners = cc[inc_t]
    # cocircular seeds give two triangles with one circumcentre: drop repeated corners
    nxt = np.arange(1, len(corners) + 1)
    nxt[offsets[1:] - 1] = offsets[:-1]
    gap = np.hypot(*(corners[nxt] - corners).T)
    keep = gap > 1e-12 * np.sqrt(len(pts))
    if not keep.all():
        cell = np.repeat(np.arange(n), counts)
        corners = corners[keep]
        offsets = np.concatenate([[0], np.cumsum(np.bincount(cell[keep], minlength=n))])
    return corners, offsets, True
