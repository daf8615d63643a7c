r"""Pseudo-inverse solves of a singular symmetric H with a filtered null space.

:func:`pinv_solve` applies the pseudo-inverse of H — eigenvalues |λ| ≲ τ counted as zero — to
right-hand sides that carry numerical noise in the null space: the spectral filter
(τ (H+τI)⁻¹)^k (≈ 1 on the zero modes, ≤ (τ/λ)^k on the range) measures and removes
:math:`\Pi_{\mathrm{null}} b` and, after the solve, the null part of x; the solve itself is
refinement with the factorization of H + τI, contracting every range component by τ/(λ+τ) per
step. A Krylov method is never run on an inconsistent singular system.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..tolerances import SOLVE_RTOL
from .backends import Factorization
from .modes import null_filter


@dataclass
class SolveReport:
    """Diagnostics of :func:`pinv_solve`.

    Attributes
    ----------
    backend : str
    null_fraction : ndarray (k,)
        ‖Π_null b_j‖ / ‖B‖_F per right-hand side (the part the pseudo-inverse ignores).
    residual : ndarray (k,)
        ‖Π_range b_j − H x_j‖ / ‖B‖_F after the solve.
    iterations : list of int
        Refinement (or Krylov) iterations per right-hand side.
    method : str
    converged : bool
    setup_seconds : float
        Preconditioner set-up (Krylov path).
    note : str
        What the solver wants the user to know (e.g. CG refused on a singular H).
    floppy : bool
        Krylov path: zero modes were seen (a null-space residual, or a lowest eigenvalue ≈ 0).
    lowest_eigenvalue : float or None
        Krylov path: the LOBPCG estimate that decided whether H is singular.
    """

    backend: str
    null_fraction: np.ndarray
    residual: np.ndarray
    iterations: list = field(default_factory=list)
    method: str = ""
    converged: bool = True
    setup_seconds: float = 0.0
    note: str = ""
    floppy: bool = False
    lowest_eigenvalue: float | None = None


def pinv_solve(H, B, F: Factorization, tau, singular=True, rtol=SOLVE_RTOL, maxiter=30,
               k_filter=4, zero_rhs=0.0):
    """x = H⁺ b for each column of ``B`` (n, k), with eigenvalues |λ| ≲ τ treated as zero.

    Parameters
    ----------
    H : sparse (n, n)
        Symmetric.
    B : ndarray (n, k)
    F : Factorization
        Of H + τI (or, when ``singular`` is False, of any regular shift of H).
    tau : float
        The shift of F; eigenvalues well below it are zero modes.
    singular : bool
        H has zero modes: measure and drop Π_null b, solve, then drop Π_null x.
    zero_rhs : float
        A right-hand side with ‖B‖_F at or below this is zero (rounding noise): x = 0.

    Notes
    -----
    With b_N = filter(b) (:func:`null_filter`) the solve is iterated refinement
    x ← x + F⁻¹(b − b_N − Hx), which contracts every range component by τ/(λ+τ) per step and
    stops when the residual stagnates; finally x ← x − filter(x). The reported null fraction
    is ‖b_N‖/‖B‖_F.
    """
    B = np.asarray(B, dtype=float)
    if B.ndim == 1:
        B = B[:, None]
    n, k = B.shape
    X = np.zeros((n, k))
    nullf = np.zeros(k)
    res = np.zeros(k)
    its = []
    ok = True
    # fractions are relative to the whole right-hand side (Frobenius norm): a column that is
    # zero by symmetry (pure noise) must not look like a large null-space fraction
    nb = float(np.linalg.norm(B))
    for j in range(k):
        b = B[:, j]
        if nb <= zero_rhs or not b.any():
            its.append(0)
            continue
        if singular:
            bN = null_filter(b, F, tau, k_filter)
            nullf[j] = np.linalg.norm(bN) / nb
            bR = b - bN
        else:
            bR = b
        x, it = refine(H, bR, F, rtol, maxiter, stall=0.5)
        if singular:
            x = x - null_filter(x, F, tau, k_filter)
        X[:, j] = x
        res[j] = np.linalg.norm(bR - H @ x) / nb
        its.append(it)
        ok &= bool(res[j] <= max(1e3 * rtol, 1e-9))
    method = "filtered-refinement" if singular else "refinement"
    return X, SolveReport(F.backend, nullf, res, its, method, ok)


def refine(H, b, F, rtol, maxiter, stall=0.999):
    """Fixed-point refinement x ← x + F⁻¹(b − Hx); stops when the residual shrinks by less
    than the factor ``stall`` in a step (or reaches ``rtol``)."""
    x = F.solve(b)
    r = b - H @ x
    nb = np.linalg.norm(b)
    prev = np.linalg.norm(r)
    it = 1
    while it < maxiter and prev > rtol * nb:
        dx = F.solve(r)
        x_new = x + dx
        r_new = b - H @ x_new
        nr = np.linalg.norm(r_new)
        if nr > stall * prev:
            if nr < prev:
                x, r, prev = x_new, r_new, nr
                it += 1
            break
        x, r, prev = x_new, r_new, nr
        it += 1
    return x, it
