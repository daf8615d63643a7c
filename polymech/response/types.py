"""Result types of the linear-response side: a 3×3 stiffness with its derived moduli, and the
moduli of one state with every diagnostic needed to trust them (CONVENTIONS.md §3, §5)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..status import Status


@dataclass
class Moduli:
    """A 3×3 Voigt stiffness and the moduli derived from it.

    Attributes
    ----------
    C : ndarray (3, 3)
    G, K, Y, nu, G_xy : float
        Pure-shear, bulk, Young's modulus, Poisson ratio, simple-shear modulus
        (Y and nu are NaN when C22 = 0, and the owning result is flagged).
    """

    C: np.ndarray
    G: float
    K: float
    Y: float
    nu: float
    G_xy: float

    @classmethod
    def from_C(cls, C) -> "Moduli":
        """The moduli of a Voigt stiffness ``C`` (3, 3) (symmetrized), CONVENTIONS.md §3."""
        C = 0.5 * (np.asarray(C, dtype=float) + np.asarray(C, dtype=float).T)
        c11, c22, c12, c66 = C[0, 0], C[1, 1], C[0, 1], C[2, 2]
        K = 0.25 * (c11 + c22 + 2 * c12)
        G = 0.25 * (c11 + c22 - 2 * c12)
        if c22 != 0:
            Y = c11 - c12 * c12 / c22
            nu = c12 / c22
        else:
            Y = nu = float("nan")
        return cls(C, float(G), float(K), float(Y), float(nu), float(c66))

    def to_dict(self) -> dict:
        """{'C', 'G', 'K', 'Y', 'nu', 'G_xy'} with None for non-finite values (JSON)."""
        return {"C": [[json_number(x) for x in row] for row in self.C], "G": json_number(self.G), "K": json_number(self.K), "Y": json_number(self.Y),
                "nu": json_number(self.nu), "G_xy": json_number(self.G_xy)}


def json_number(x):
    """A float for JSON: None where it is not finite (JSON has no NaN)."""
    x = float(x)
    return x if np.isfinite(x) else None


@dataclass
class ModuliResult:
    """Moduli of one state with every diagnostic needed to trust them.

    Attributes
    ----------
    affine, relaxed : Moduli
    fields : dict mode → ndarray (V, 2)
        Non-affine displacement per unit strain, modes ``xx``, ``yy``, ``xy``.
    mesh : PolygonMesh
        The state the moduli belong to (relaxed when relaxation ran).
    energy, area, max_force : float
    stress : ndarray (3,) or None
    n_zero_modes : int or None
        Eigenvalues of H with |λ| ≤ τ, the two pinned translations included.
    n_negative_modes : int or None
    lowest_eigenvalues : ndarray
        Lowest eigenvalues of the (pinned) H, when requested (``spectrum=True``).
    smallest_nonzero_eigenvalue : float
        Its smallest eigenvalue above τ (nan when not computed).
    null_fraction : ndarray (3,)
        ‖Π_null Ξ_k‖ / ‖Ξ‖ (Frobenius norm of all three columns).
    residual : ndarray (3,)
        Relative residual of the solve.
    status, message : str
    solver : str
    method : str
    relax : RelaxResult or None
    timings : dict
    """

    affine: Moduli
    relaxed: Moduli
    fields: dict
    mesh: object
    energy: float
    area: float
    max_force: float
    stress: np.ndarray | None
    n_zero_modes: int | None
    n_negative_modes: int | None
    null_fraction: np.ndarray
    residual: np.ndarray
    status: Status = Status.OK
    message: str = ""
    solver: str = ""
    method: str = "schur"
    n_t1: int = 0
    relax: object = None
    timings: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)
    solve_iterations: list = field(default_factory=list)
    tau: float = 0.0
    check: dict | None = None
    model: object = None
    lowest_eigenvalues: np.ndarray = field(default_factory=lambda: np.zeros(0))
    smallest_nonzero_eigenvalue: float = float("nan")
    n_factorizations: int = 0
    n_rhs: int = 0
    n_t2: int = 0
    t2_cells: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    @property
    def ok(self) -> bool:
        """True when the status is ok."""
        return self.status == Status.OK

    def to_dict(self) -> dict:
        """The JSON object of CONVENTIONS.md §5."""
        out = {
            "affine": self.affine.to_dict(),
            "relaxed": self.relaxed.to_dict(),
            "energy": float(self.energy),
            "area": float(self.area),
            "max_force": float(self.max_force),
            "stress": None if self.stress is None else [float(x) for x in self.stress],
            "n_cells": int(self.mesh.n_cells),
            "n_vertices": int(self.mesh.n_vertices),
            "n_zero_modes": self.n_zero_modes,
            "n_negative_modes": self.n_negative_modes,
            "n_t1": int(self.n_t1),
            "n_t2": int(self.n_t2),
            "smallest_nonzero_eigenvalue": json_number(self.smallest_nonzero_eigenvalue),
            "lowest_eigenvalues": [float(x) for x in self.lowest_eigenvalues],
            "null_fraction": [json_number(x) for x in self.null_fraction],
            "residual": [json_number(x) for x in self.residual],
            "solver": self.solver,
            "method": self.method,
            "status": str(self.status),
            "message": self.message,
            "timings": {k: float(v) for k, v in self.timings.items()},
        }
        if self.relax is not None:
            out["relax"] = {
                "status": str(self.relax.status), "n_iter": self.relax.n_iter,
                "escapes": len(self.relax.escapes), "n_fire": self.relax.n_fire,
                "n_t1": self.relax.n_t1, "n_t2": self.relax.n_t2,
                "t2_cells": [int(c) for c in self.relax.t2_cells],
                "min_edge": json_number(self.relax.min_edge),
                "counters": {k: int(v) for k, v in self.relax.counters.items()},
                "message": self.relax.message,
            }
        if self.check is not None:
            out["check"] = self.check
        out.update({k: v for k, v in self.meta.items() if k in ("p0", "r", "eps")})
        return out
