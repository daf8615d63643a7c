"""The hexagonal lattice and its box under the simple shear x += T·y."""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from .hexagonal import hexagonal


def tilted(nx, ny, tilt, area=1.0):
    """Hexagonal lattice (see :func:`hexagonal`) mapped by F = [[1, T], [0, 1]], box included."""
    T = float(tilt)
    if not np.isfinite(T):
        raise ParameterError(f"tilt must be finite (got {tilt})")
    m = hexagonal(nx, ny, area)
    F = np.array([[1.0, T], [0.0, 1.0]])
    return m.with_geometry(m.vertices @ F.T, m.box @ F.T)
