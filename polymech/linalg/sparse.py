"""CSR utilities that keep a sparsity pattern exactly (so a factorization's analysis can be
reused): diagonal positions, shifts, symmetric scaling, the upper triangle."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def row_of_entry(A) -> np.ndarray:
    """Row index of every stored entry of a CSR matrix, (nnz,)."""
    return np.repeat(np.arange(A.shape[0]), np.diff(A.indptr))


def diagonal_positions(A) -> np.ndarray | None:
    """Positions of the diagonal entries in a CSR matrix's data, or None if one is missing."""
    pos = np.flatnonzero(A.indices == row_of_entry(A))
    return pos if len(pos) == A.shape[0] else None


def add_diagonal(A, c, pos=None):
    """A + c·I keeping A's sparsity pattern exactly (no pruning of explicit zeros)."""
    pos = diagonal_positions(A) if pos is None else pos
    if pos is None:
        return (A + c * sp.identity(A.shape[0], format="csr")).tocsr()
    B = sp.csr_matrix((A.data.copy(), A.indices, A.indptr), shape=A.shape)
    B.data[pos] += c
    return B


def scaled(A, s, rows=None):
    """S A S for S = diag(s) (s (n,)), keeping the pattern of CSR ``A`` exactly."""
    rows = row_of_entry(A) if rows is None else rows
    B = sp.csr_matrix((A.data * s[rows] * s[A.indices], A.indices, A.indptr), shape=A.shape)
    B.has_sorted_indices = True
    return B


def upper(A):
    """Upper triangle of a CSR matrix, explicit zeros kept (``sp.triu`` may prune them)."""
    A = sp.csr_matrix(A)
    A.sort_indices()
    n = A.shape[0]
    rows = row_of_entry(A)
    keep = A.indices >= rows
    indptr = np.zeros(n + 1, dtype=A.indptr.dtype)
    np.cumsum(np.bincount(rows[keep], minlength=n), out=indptr[1:])
    U = sp.csr_matrix((A.data[keep], A.indices[keep], indptr), shape=A.shape)
    U.has_sorted_indices = True
    return U


def diag_scale(H) -> float:
    """Mean |diagonal| of H: the scale tolerances on eigenvalues are relative to."""
    d = np.abs(H.diagonal())
    s = float(d.mean()) if len(d) else 1.0
    return s if s > 0 else 1.0
