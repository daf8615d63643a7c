r"""The seed's Fig. 3a family: hexagons with horizontal sides l1 and diagonal sides l2 at angle φ.

With height h and width w (the column spacing, so a cell has area h·w):

.. math::  l_1 = w + \tfrac12 h\cot\varphi,\qquad l_2 = \tfrac12 h\csc\varphi .

Corners of the cell centred at the origin, counter-clockwise from the right:
(b, 0), (a, h/2), (−a, h/2), (−b, 0), (−a, −h/2), (a, −h/2) with a = l1/2 and
b = l1/2 − l2 cos φ. Columns are spaced w apart, odd columns shifted up by h/2; the periodic box
is nx·w × ny·h (nx even).
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from ..mesh import PolygonMesh


def phi_lattice(nx, ny, phi, h, w) -> PolygonMesh:
    """Periodic lattice of nx × ny identical φ-family hexagons.

    Parameters
    ----------
    nx : int
        Number of columns (even, ≥ 2).
    ny : int
        Number of rows (≥ 1).
    phi : float
        Angle between horizontal and diagonal sides, in (0, π).
    h, w : float
        Cell height and width (area h·w).
    """
    nx, ny = _check_counts(nx, ny)
    phi, h, w = float(phi), float(h), float(w)
    if not (0.0 < phi < np.pi):
        raise ParameterError(f"phi must lie in (0, pi), got {phi}")
    if not (h > 0 and w > 0 and np.isfinite(h) and np.isfinite(w)):
        raise ParameterError(f"h and w must be positive and finite (got h={h}, w={w})")
    l1 = w + 0.5 * h / np.tan(phi)
    l2 = 0.5 * h / np.sin(phi)
    if l1 <= 0:
        raise ParameterError(f"phi={phi:.6g}, h={h:.6g}, w={w:.6g} give a horizontal side "
                             f"l1={l1:.6g} <= 0")
    a = 0.5 * l1
    b = a - l2 * np.cos(phi)
    cell = np.array([[b, 0.0], [a, h / 2], [-a, h / 2], [-b, 0.0], [-a, -h / 2], [a, -h / 2]])
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    cx = (i * w).ravel()
    cy = (j * h + (i % 2) * h / 2).ravel()
    centres = np.stack([cx, cy], axis=1) + np.array([w / 2, h / 4])
    polys = centres[:, None, :] + cell[None, :, :]
    box = np.array([[nx * w, 0.0], [0.0, ny * h]])
    return PolygonMesh.from_polygons(polys, box=box)


def _check_counts(nx, ny):
    try:
        nx_i, ny_i = int(nx), int(ny)
    except (TypeError, ValueError):
        raise ParameterError(f"nx and ny must be integers (got {nx!r}, {ny!r})") from None
    if nx_i != nx or ny_i != ny:
        raise ParameterError(f"nx and ny must be integers (got {nx!r}, {ny!r})")
    if nx_i < 2 or nx_i % 2:
        raise ParameterError(f"nx must be even and >= 2 for a periodic hexagonal lattice "
                             f"(got {nx_i})")
    if ny_i < 1:
        raise ParameterError(f"ny must be >= 1 (got {ny_i})")
    return nx_i, ny_i
