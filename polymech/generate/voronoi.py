"""Disordered periodic tissue: the periodic Voronoi tessellation of uniformly random seeds."""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from ..mesh import PolygonMesh


def voronoi(cells, seed=0, area=1.0) -> PolygonMesh:
    """Periodic Voronoi tiling of ``cells`` uniform random seeds, mean cell area ``area``.

    The box is square with side sqrt(cells · area); the tessellation is computed by
    :class:`scipy.spatial.Voronoi` on the seeds and their eight periodic copies, and corners
    shared across copies are merged modulo the box. Reproducible from ``seed``.
    """
    from scipy.spatial import Voronoi

    try:
        n = int(cells)
    except (TypeError, ValueError):
        raise ParameterError(f"cells must be an integer (got {cells!r})") from None
    if n != cells or n < 3:
        raise ParameterError(f"cells must be an integer >= 3 (got {cells!r})")
    L = float(np.sqrt(n * float(area)))
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0.0, L, size=(n, 2))
    shifts = np.array([(i, j) for i in (0, -1, 1) for j in (0, -1, 1)], dtype=float) * L
    allpts = (pts[None, :, :] + shifts[:, None, :]).reshape(-1, 2)
    vor = Voronoi(allpts)
    polys = []
    for c in range(n):
        reg = vor.regions[vor.point_region[c]]
        if -1 in reg or len(reg) < 3:  # cannot happen with 8 copies around; guard anyway
            raise ParameterError("Voronoi construction failed (unbounded cell); try another seed")
        polys.append(vor.vertices[reg])
    box = np.array([[L, 0.0], [0.0, L]])
    return PolygonMesh.from_polygons(polys, box=box, tol=1e-7)
