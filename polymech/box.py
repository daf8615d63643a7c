"""Periodic boxes, affine deformations and the three Voigt strain modes.

Conventions (CONVENTIONS.md §2–3): ``box`` is a 2×2 array whose *rows* are the lattice vectors
a1, a2; fractional coordinates ``s`` satisfy ``x = s @ box``. An affine deformation F maps
x → F x and box rows a_i → a_i Fᵀ. Small strain e is symmetric, F = I + e, Voigt vector
(e_xx, e_yy, γ_xy = 2 e_xy).
"""

from __future__ import annotations

import numpy as np

#: ∂F/∂e_m for the Voigt modes (e_xx, e_yy, γ_xy); shape (3, 2, 2).
STRAIN_MODES = np.array(
    [
        [[1.0, 0.0], [0.0, 0.0]],
        [[0.0, 0.0], [0.0, 1.0]],
        [[0.0, 0.5], [0.5, 0.0]],
    ]
)
STRAIN_MODES.flags.writeable = False

#: names of the Voigt modes, in order.
MODE_NAMES = ("xx", "yy", "xy")


def deformation_gradient(voigt):
    """F = I + e for a Voigt strain (e_xx, e_yy, γ_xy); returns (2, 2)."""
    e = np.asarray(voigt, dtype=float)
    return np.eye(2) + np.einsum("m,mij->ij", e, STRAIN_MODES)


def to_fractional(x, box):
    """Fractional coordinates s with x = s @ box; ``x`` (..., 2)."""
    return np.linalg.solve(np.asarray(box).T, np.asarray(x).reshape(-1, 2).T).T.reshape(np.shape(x))


def strain_displacements(X):
    """∂x/∂e_m = G_m X for points X (..., 2); returns (..., 2, 3): columns (x, 0), (0, y),
    (y/2, x/2)."""
    out = np.zeros(X.shape + (3,))
    x, y = X[..., 0], X[..., 1]
    out[..., 0, 0] = x
    out[..., 1, 1] = y
    out[..., 0, 2] = 0.5 * y
    out[..., 1, 2] = 0.5 * x
    return out
