r"""Is a force-balanced state a minimum? The final check of a relaxation.

By Haynsworth's inertia additivity the box-augmented Hessian
[[H, Ξ_b], [Ξ_bᵀ, D_bb]] has the negative eigenvalues of the (pinned) vertex Hessian H plus
those of its Schur complement S = D_bb − Ξ_bᵀ H⁺ Ξ_b, which is A times the relaxed stiffness
restricted to the relaxed box modes. So the check is the Schur-moduli computation itself: count
the modes of the pinned H (one factorization when the state is rigid), solve H⁺Ξ for all three
strain modes, look at the eigenvalues of S. The result is kept (:class:`Stability`) and the
Schur moduli of the same state reuse it — no second factorization.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .. import linalg


@dataclass
class Stability:
    """The final check of a state.

    Attributes
    ----------
    mesh : PolygonMesh
        The state checked (reuse is valid for this very object only).
    evaluation : Evaluation
        Energy and derivatives at the state (order 2, mixed).
    solve : PinnedSolve
        Mode count of the pinned vertex Hessian and X = H⁺Ξ (all three strain modes).
    S : ndarray (3, 3) or None
        D − Ξᵀ H⁺ Ξ (= area × relaxed stiffness); None for open meshes.
    n_negative : int or None
        Negative modes of H plus negative eigenvalues of S restricted to the relaxed box modes.
    lowest_box : float
        Lowest eigenvalue of that restricted S (nan without box modes).
    seconds : float
    factorizer : Factorizer
        Holds the factorization (valid until its next use).
    """

    mesh: object
    evaluation: object
    solve: object
    S: np.ndarray | None
    n_negative: int | None
    lowest_box: float
    seconds: float
    factorizer: object


def check(state, ev, fz, zero_tol) -> Stability:
    """Stability of ``state`` (its mesh) from the evaluation ``ev`` (order 2, mixed)."""
    t0 = time.perf_counter()
    mesh = state.mesh
    H = linalg.SymmetricUpper(ev.hessian_upper)  # no full copy of the matrix is made
    scale = linalg.eigenvalue_scale(H, ev.d2E_de2, mesh.n_vertices,
                                    float(np.mean(mesh.edge_lengths())))
    xi_zero = 1e-12 * np.sqrt(scale * max(float(np.abs(ev.d2E_de2).max()), 1e-300)
                              / max(mesh.n_vertices, 1))
    # the solves H⁺Ξ are needed for the box Schur complement only; without box modes the
    # check is the mode count (the moduli stage then solves what it is asked for)
    B = ev.xi if state.relax_box else np.zeros((H.shape[0], 0))
    ps = linalg.pinned_solve(H, B, state.fixed, fz, zero_tol=zero_tol, scale=scale,
                             zero_rhs=xi_zero)
    if not state.relax_box:
        ps.X = None
    n_neg = ps.modes.n_negative
    S, lowest = None, float("nan")
    if mesh.periodic and ps.X is not None:
        S = ev.d2E_de2 - ev.xi.T @ ps.X
        S = 0.5 * (S + S.T)
        if state.relax_box and n_neg is not None:
            md = state.modes
            w = np.linalg.eigvalsh(S[np.ix_(md, md)])
            lowest = float(w[0])
            # eigenvalues below −τ_box count (τ_box relative to the affine stiffness)
            tau_b = zero_tol * max(float(np.abs(ev.d2E_de2[np.ix_(md, md)]).max()), 1e-300)
            n_neg = n_neg + int((w < -tau_b).sum())
    return Stability(mesh, ev, ps, S, n_neg, lowest, time.perf_counter() - t0, fz)
