r"""Linear response of a Hessian with fixed degrees of freedom, on the full sparsity pattern.

Fixed DOFs (a pinned vertex against translations, a clamped boundary) are removed from the
problem by zeroing their rows and columns and putting ``diag`` on their diagonal — instead of
slicing the matrix — so that every matrix of a topology (the Newton systems of the relaxation,
its final stability check, the Schur moduli) has one sparsity pattern and a factorization's
symbolic analysis is reused across all of them. The fixed DOFs then contribute the eigenvalue
``diag`` (> 0: never counted as a zero or negative mode) and get x = 0.

:func:`pinned_solve` is the common core of the relaxation's final check and the Schur moduli:
count the zero and negative modes of the constrained H (one factorization when it is rigid)
and apply its pseudo-inverse to Ξ.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..tolerances import SOLVE_RTOL, ZERO_TOL
from .modes import ModeCount, count_modes
from .pinv import SolveReport, pinv_solve
from .sparse import SymmetricUpper, diag_scale


def constrain(H, fixed, diag, rows=None):
    """H with the rows and columns of ``fixed`` DOFs zeroed and ``diag`` on their diagonal,
    same pattern (CSR, (n, n)). ``fixed``: int array of DOF ids, or a boolean mask (n,).

    Memory: one copy of the data and one boolean per entry (no row index per entry: at
    10⁶ cells that was 0.8 GB on top of the factorization). ``rows`` is accepted for
    backward compatibility and ignored. A :class:`~polymech.linalg.sparse.SymmetricUpper`
    is constrained as its upper triangle (and stays one)."""
    if isinstance(H, SymmetricUpper):
        return SymmetricUpper(constrain(H.U, fixed, diag))
    n = H.shape[0]
    mask = np.zeros(n, dtype=bool)
    mask[fixed] = True
    f = np.flatnonzero(mask)
    data = H.data.copy()
    data[mask[H.indices]] = 0.0  # the fixed columns
    lo, hi = H.indptr[f].astype(np.int64), H.indptr[f + 1].astype(np.int64)
    cnt = hi - lo
    pos = np.repeat(lo - np.concatenate([[0], np.cumsum(cnt)[:-1]]), cnt) + np.arange(cnt.sum())
    data[pos] = 0.0  # the fixed rows
    r = np.repeat(f, cnt)
    data[pos[H.indices[pos] == r]] = diag
    A = sp.csr_matrix((data, H.indices, H.indptr), shape=H.shape)
    A.has_sorted_indices = H.has_sorted_indices
    return A


def eigenvalue_scale(H, d2E_de2, n_vertices, mean_edge) -> float:
    """The scale zero-mode tolerances are relative to: H's mean |diagonal|, or the affine
    stiffness per vertex where H vanishes (a state whose every mode is floppy)."""
    L2 = float(mean_edge) ** 2  # d2E/de2 is an energy, H an energy per length²
    aff = 0.0 if d2E_de2 is None else float(np.abs(d2E_de2).max())
    return max(diag_scale(H) if H.nnz else 0.0, aff / (max(n_vertices, 1) * L2))


@dataclass
class PinnedSolve:
    """Mode count and pseudo-inverse solves of a constrained Hessian.

    Attributes
    ----------
    modes : ModeCount
        Counts on the free DOFs (the fixed ones excluded).
    X : ndarray (n, k)
        H⁺ B on the free DOFs, 0 on the fixed ones.
    report : SolveReport
    scale : float
        The eigenvalue scale τ is relative to.
    fixed : ndarray
        The fixed DOFs.
    """

    modes: ModeCount
    X: np.ndarray
    report: SolveReport
    scale: float
    fixed: np.ndarray


def pinned_solve(H, B, fixed, factorizer, zero_tol=ZERO_TOL, scale=None, rtol=SOLVE_RTOL,
                 zero_rhs=0.0, count_zero=True) -> PinnedSolve:
    """Count the modes of H on the free DOFs and solve H x = b (pseudo-inverse) there.

    Parameters
    ----------
    H : sparse (n, n)
    B : ndarray (n, k)
        Right-hand sides; their fixed rows are ignored.
    fixed : int array
    factorizer : Factorizer
        Its analysis is reused when it already factorized this pattern.
    scale : float, optional
        Eigenvalue scale (default mean |diag H|).
    """
    scale = diag_scale(H) if scale is None else scale
    Hc = constrain(H, fixed, scale)
    Bc = np.array(B, dtype=float, copy=True)
    Bc[fixed] = 0.0
    mc = count_modes(Hc, zero_tol, factorizer, need_zero=count_zero, scale=scale)
    X, rep = pinv_solve(Hc, Bc, mc.factor, mc.tau, singular=mc.singular, rtol=rtol,
                        zero_rhs=zero_rhs)
    X[fixed] = 0.0
    return PinnedSolve(mc, X, rep, scale, np.asarray(fixed))
