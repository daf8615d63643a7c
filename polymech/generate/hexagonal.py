"""Regular hexagonal tiling of unit-area cells (flat sides horizontal)."""

from __future__ import annotations

import numpy as np

from ..mesh import PolygonMesh
from .phi import phi_lattice

#: side of the regular hexagon of unit area
HEX_SIDE = float(np.sqrt(2.0 / (3.0 * np.sqrt(3.0))))


def hexagonal(nx, ny, area=1.0) -> PolygonMesh:
    """nx × ny regular hexagons of the given area in a periodic rectangular box.

    Parameters
    ----------
    nx : int
        Columns (even, ≥ 2); the box width is nx · 1.5 s.
    ny : int
        Rows (≥ 1); the box height is ny · √3 s (s the side).
    area : float
        Cell area (default 1).
    """
    s = HEX_SIDE * np.sqrt(float(area))
    return phi_lattice(nx, ny, 2.0 * np.pi / 3.0, np.sqrt(3.0) * s, 1.5 * s)
