"""CSR utilities that keep a sparsity pattern exactly (so a factorization's analysis can be
reused): diagonal positions, shifts, symmetric scaling, the upper triangle."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def row_of_entry(A) -> np.ndarray:
    """Row index of every stored entry of a CSR matrix, (nnz,) (int32 where it fits)."""
    dtype = np.int32 if A.shape[0] < 2**31 - 1 else np.int64
    return np.repeat(np.arange(A.shape[0], dtype=dtype), np.diff(A.indptr))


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


class UpperMap:
    """Where the upper triangle (diagonal included) of a CSR pattern sits in its data: built
    once per pattern, it extracts ``triu(A + shift·I)`` for any A of that pattern with one
    masked copy of the data (no row index array, no full shifted copy per call).

    Parameters
    ----------
    A : CSR matrix (n, n)
        The pattern (its indices are sorted in place if they are not).
    """

    def __init__(self, A):
        if not A.has_sorted_indices:
            A.sort_indices()
        n = A.shape[0]
        rows = row_of_entry(A)
        self.keep = A.indices >= rows  # (nnz,) bool
        self.shape = A.shape
        self._src = (A.indptr, A.indices)
        indptr = np.zeros(n + 1, dtype=A.indptr.dtype)
        np.cumsum(np.bincount(rows[self.keep], minlength=n), out=indptr[1:])
        self.indptr = indptr
        self.indices = A.indices[self.keep]
        del rows
        first = indptr[:-1]  # in a sorted upper row the diagonal comes first
        has = (np.diff(indptr) > 0)
        ok = np.zeros(n, dtype=bool)
        ok[has] = self.indices[first[has]] == np.flatnonzero(has)
        self.diag = first if ok.all() else None
        for a in (self.indptr, self.indices):
            a.flags.writeable = False

    def matches(self, A) -> bool:
        """True when ``A`` has this very pattern (the same index arrays)."""
        return (A.shape == self.shape and A.indptr is self._src[0]
                and A.indices is self._src[1])

    def __call__(self, A, shift=0.0):
        """The upper triangle of ``A + shift·I`` (CSR, sorted, explicit zeros kept)."""
        if shift and self.diag is None:  # a diagonal entry is missing: a new pattern
            return upper(add_diagonal(A, shift))
        data = A.data[self.keep]
        if shift:
            data[self.diag] += shift
        U = sp.csr_matrix((data, self.indices, self.indptr), shape=self.shape)
        U.has_sorted_indices = True
        return U


def upper(A):
    """Upper triangle of a CSR matrix, explicit zeros kept (``sp.triu`` may prune them)."""
    A = sp.csr_matrix(A)
    return UpperMap(A)(A)


def diag_scale(H) -> float:
    """Mean |diagonal| of H: the scale tolerances on eigenvalues are relative to."""
    d = np.abs(H.diagonal())
    s = float(d.mean()) if len(d) else 1.0
    return s if s > 0 else 1.0


def upper_diagonal_positions(U) -> np.ndarray | None:
    """Positions of the diagonal entries in the data of a sorted upper-triangular CSR
    matrix (the first entry of each row), or None if one is missing."""
    first = U.indptr[:-1]
    n = U.shape[0]
    if n == 0:
        return first
    has = np.diff(U.indptr) > 0
    if not has.all() or not np.array_equal(U.indices[first], np.arange(n)):
        return None
    return first


def sym_matvec(U, x):
    """A x for the symmetric A whose upper triangle (diagonal included) is the CSR ``U``:
    U x + Uᵀ x − diag(U) x, for x (n,) or (n, k)."""
    d = U.diagonal()
    y = U @ x + U.T @ x
    return y - (d[:, None] * x if np.ndim(x) == 2 else d * x)


def full_from_upper(U):
    """The full symmetric CSR matrix of its upper triangle ``U`` (explicit zeros kept)."""
    L = sp.triu(U, k=1).T.tocsr()
    A = (sp.csr_matrix(U) + L).tocsr()
    A.sort_indices()
    return A


class SymmetricUpper:
    """A symmetric sparse matrix kept as its upper triangle (diagonal included): the form the
    assembly produces and the factorizations take, at half the memory of the full CSR
    matrix. Supports what the solvers use — ``shape``, ``nnz``, :meth:`diagonal`, products
    ``A @ x`` (:func:`sym_matvec`), :meth:`toarray` — and :func:`~polymech.linalg.constrain`
    and :meth:`~polymech.linalg.Factorizer.factorize` take it as it is.

    Parameters
    ----------
    U : CSR matrix (n, n)
        Sorted upper triangle.
    """

    def __init__(self, U):
        self.U = U
        self.shape = U.shape

    @property
    def nnz(self) -> int:
        """Stored entries of the upper triangle."""
        return self.U.nnz

    def diagonal(self) -> np.ndarray:
        """The diagonal, (n,)."""
        return self.U.diagonal()

    def __matmul__(self, x):
        return sym_matvec(self.U, x)

    def tocsr(self):
        """The full symmetric CSR matrix."""
        return full_from_upper(self.U)

    def toarray(self) -> np.ndarray:
        """The full matrix, dense (n, n)."""
        return self.tocsr().toarray()
