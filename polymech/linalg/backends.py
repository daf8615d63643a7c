r"""Sparse symmetric factorizations behind one interface.

Backends:

``pardiso``
    Intel MKL PARDISO through *pypardiso* (tested with 0.4.6 – 0.4.7; polymech drives its
    phases directly to keep the symbolic analysis of a fixed pattern), symmetric indefinite
    (mtype −2, Bunch–Kaufman pivoting). The default where MKL exists (x86-64). Reports the
    inertia.
``superlu``
    SciPy's SuperLU in symmetric mode (diagonal pivoting, minimum degree on AᵀA + A). The
    fallback everywhere. The inertia is read off U's diagonal when the row and column
    permutations agree (Sylvester's law of inertia).
``cholmod``
    CHOLMOD (scikit-sparse) simplicial LDLᵀ, when installed.
``dense``
    LAPACK eigendecomposition; exact inertia; for small systems and tests.

A :class:`Factorizer` factorizes a sequence of matrices of one sparsity pattern and reuses the
symbolic analysis (PARDISO: ordering and symbolic factorization are done once).
"""

from __future__ import annotations

import logging
import os
import time

import numpy as np
import scipy.sparse as sp

from ..errors import ParameterError, SolverError
from .sparse import (SymmetricUpper, UpperMap, add_diagonal, full_from_upper,
                     upper_diagonal_positions)

log = logging.getLogger(__name__)

#: direct backends, in order of preference
BACKENDS = ("pardiso", "superlu", "cholmod", "dense")
#: Krylov backends (no factorization; see :mod:`polymech.linalg.krylov`)
ITERATIVE = ("minres", "cg")
#: every name ``solver=`` accepts
SOLVER_NAMES = ("auto",) + BACKENDS + ITERATIVE
#: ``auto`` takes the dense eigendecomposition below this many unknowns: faster than a sparse
#: factorization there, exact inertia, and no sparse-solver library to load (a small run
#: starts in well under a second)
AUTO_DENSE_MAX = 300

_AVAILABLE = None


def _locate_mkl_rt():
    """Path of MKL's runtime library from the installed ``mkl`` wheel (fast: no directory
    walk), so that pypardiso does not search the whole environment at import."""
    if os.environ.get("PYPARDISO_MKL_RT"):
        return os.environ["PYPARDISO_MKL_RT"]
    try:
        from importlib import metadata

        files = metadata.files("mkl") or []
    except Exception:  # PackageNotFoundError, or a broken installation
        return None
    for f in sorted((f for f in files if "mkl_rt" in f.name), key=lambda f: len(str(f))):
        path = os.path.normpath(str(f.locate()))
        if os.path.exists(path):
            return path
    return None


def _have_pardiso() -> bool:
    path = _locate_mkl_rt()
    if path:
        os.environ.setdefault("PYPARDISO_MKL_RT", path)
    try:
        import pypardiso  # noqa: F401  (constructs a solver: loads mkl_rt)

        return True
    except Exception:  # ImportError, or the MKL runtime missing
        return False


def _have_cholmod() -> bool:
    try:
        import sksparse.cholmod  # noqa: F401  (availability probe)

        return True
    except Exception:
        return False


def available_backends() -> tuple[str, ...]:
    """Direct backends usable on this machine, fastest first (probed once per process).

    ``POLYMECH_NO_PARDISO=1`` in the environment hides PARDISO (to run the SuperLU fallback
    path on a machine that has MKL, e.g. in CI)."""
    global _AVAILABLE
    if _AVAILABLE is None:
        pardiso = os.environ.get("POLYMECH_NO_PARDISO", "") in ("", "0") and _have_pardiso()
        _AVAILABLE = ((("pardiso",) if pardiso else ()) + ("superlu",)
                      + (("cholmod",) if _have_cholmod() else ()) + ("dense",))
    return _AVAILABLE


def check_solver_name(name) -> str:
    """Raise :class:`ParameterError` for a name no backend has (nothing is probed)."""
    if name in (None, "direct"):
        return "auto"
    if name not in SOLVER_NAMES:
        raise ParameterError(f"unknown solver '{name}' (choose from {', '.join(SOLVER_NAMES)})")
    return name


def resolve_backend(name: str, n=None) -> str:
    """Map ``'auto'`` to the fastest available direct backend for a system of ``n`` unknowns
    (dense below :data:`AUTO_DENSE_MAX`); check explicit names."""
    name = check_solver_name(name)
    if name == "auto":
        if n is not None and n < AUTO_DENSE_MAX:
            return "dense"
        return available_backends()[0]
    if name in ITERATIVE:
        return name
    if name not in available_backends():
        raise ParameterError(f"solver '{name}' is not available on this machine "
                             f"(available: {', '.join(available_backends())})")
    return name


class Factorization:
    """A factorization of a symmetric matrix A.

    Attributes
    ----------
    backend : str
    n : int
    inertia : (n_positive, n_negative) or None when the backend cannot tell
    seconds : float
        Time spent factorizing.
    """

    backend = "?"
    inertia = None
    seconds = 0.0

    def solve(self, b):
        """A⁻¹ b for ``b`` (n,) or (n, k)."""
        raise NotImplementedError

    def operator(self):
        """A⁻¹ as a SciPy linear operator (for ARPACK's shift-invert mode)."""
        import scipy.sparse.linalg as spla

        return spla.LinearOperator((self.n, self.n), matvec=self.solve, matmat=self.solve,
                                   dtype=float)

    def free(self):
        """Release solver memory early (the object is unusable afterwards)."""


class _PardisoHandle:
    """One PARDISO instance: symbolic analysis kept for a fixed sparsity pattern."""

    def __init__(self, matching=False):
        import pypardiso

        available_backends()  # pins the MKL runtime path
        s = pypardiso.PyPardisoSolver(mtype=-2)
        s.set_iparm(1, 1)    # use the values below, defaults elsewhere
        s.set_iparm(2, 3)    # nested dissection (parallel METIS)
        s.set_iparm(8, 0)    # no internal refinement: polymech refines itself
        s.set_iparm(10, 13)  # pivot perturbation 1e-13: shifted matrices here are regular
        s.set_iparm(11, 1)   # symmetric scaling
        # weighted matching only where asked (``matching``: saddle-point systems such as the
        # real form of the complex rheology solve, whose −H block gets the inertia wrong
        # without it); PARDISO's default for symmetric matrices is off, and for the Hessians
        # here (a positive diagonal) it was half the analysis (10⁵-cell Voronoi: 3.2 -> 1.5 s
        # with the parallel METIS), the numeric factorization and the inertia unchanged
        s.set_iparm(13, 1 if matching else 0)
        s.set_iparm(21, 1)   # Bunch–Kaufman 1x1 and 2x2 pivoting
        self.s = s
        self.pattern = None
        self.umap = None
        self.udiag = None
        self.U = None
        self.gen = 0
        self.n_analyses = 0

    def factor(self, A, shift=0.0, upper=False):
        """Factorize A + shift·I (full symmetric CSR, or its sorted upper triangle with
        ``upper``); True when the analysis was reused."""
        n = A.shape[0]
        A = sp.csr_matrix(A)
        self.U = None  # the superseded factorization's matrix goes before the new one is made
        if upper:
            U = A
            if shift:
                if self.udiag is None or self.udiag[0] is not A.indices:
                    self.udiag = (A.indices, upper_diagonal_positions(A))
                pos = self.udiag[1]
                if pos is None:
                    full = full_from_upper(A)  # a diagonal entry is missing: new pattern
                    U = UpperMap(full)(full, shift)
                else:
                    data = A.data.copy()
                    data[pos] += shift
                    U = sp.csr_matrix((data, A.indices, A.indptr), shape=A.shape)
                    U.has_sorted_indices = True
        else:
            if self.umap is None or not self.umap.matches(A):
                self.umap = UpperMap(A)
            U = self.umap(A, shift)
        P = self.pattern
        same = P is not None and (
            (P[0] is U.indptr and P[1] is U.indices)
            or (P[0].shape == U.indptr.shape and P[1].shape == U.indices.shape
                and np.array_equal(P[0], U.indptr) and np.array_equal(P[1], U.indices)))
        zero = np.zeros((n, 1))
        if not same:
            if self.pattern is not None:
                self.release()
            self.s.set_phase(11)
            self.s._call_pardiso(U, zero)
            self.pattern = (U.indptr, U.indices)  # read-only arrays of the map
            self.n_analyses += 1
        self.s.set_phase(22)
        self.s._call_pardiso(U, zero)
        self.U = U
        return same

    def solve(self, b):
        self.s.set_phase(33)
        return self.s._call_pardiso(self.U, b)

    def release(self):
        if self.pattern is not None:
            try:
                self.s.free_memory(everything=True)
            except Exception:  # pragma: no cover
                pass
        self.pattern = None

    def __del__(self):  # the handle dies with the last factorization that uses it
        self.release()


class _Pardiso(Factorization):
    backend = "pardiso"

    def __init__(self, A, handle, shift=0.0, upper=False):
        t0 = time.perf_counter()
        self.n = A.shape[0]
        self._h = handle
        self.reused_analysis = handle.factor(A, shift, upper)
        s = handle.s
        self.inertia = (int(s.get_iparm(22)), int(s.get_iparm(23)))
        self.perturbed = int(s.get_iparm(14))
        handle.gen += 1
        self._gen = handle.gen
        self.seconds = time.perf_counter() - t0

    def solve(self, b):
        if self._h.gen != self._gen:
            raise SolverError("this PARDISO factorization was superseded by a newer one on the "
                              "same Factorizer (use one Factorizer per live factorization)")
        b = np.asarray(b, dtype=float)
        x = self._h.solve(np.asfortranarray(b.reshape(self.n, -1)))
        return x.reshape(b.shape)


class _SuperLU(Factorization):
    backend = "superlu"

    def __init__(self, A):
        import scipy.sparse.linalg as spla

        t0 = time.perf_counter()
        self.n = A.shape[0]
        lu = spla.splu(sp.csc_matrix(A), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options=dict(SymmetricMode=True))
        self._lu = lu
        if np.array_equal(lu.perm_r, lu.perm_c):
            d = lu.U.diagonal()
            self.inertia = (int((d > 0).sum()), int((d < 0).sum()))
        self.seconds = time.perf_counter() - t0

    def solve(self, b):
        return self._lu.solve(np.asarray(b, dtype=float))


class _Cholmod(Factorization):
    """CHOLMOD (scikit-sparse) LDLᵀ; inertia from the signs of D (simplicial LDLᵀ)."""

    backend = "cholmod"

    def __init__(self, A):
        from sksparse.cholmod import cholesky

        t0 = time.perf_counter()
        self.n = A.shape[0]
        self._f = cholesky(sp.csc_matrix(A), mode="simplicial")
        d = self._f.D()
        self.inertia = (int((d > 0).sum()), int((d < 0).sum()))
        self.seconds = time.perf_counter() - t0

    def solve(self, b):
        return self._f(np.asarray(b, dtype=float))


class _Dense(Factorization):
    backend = "dense"

    def __init__(self, A):
        t0 = time.perf_counter()
        M = A.toarray() if sp.issparse(A) else np.asarray(A, dtype=float)
        self.n = M.shape[0]
        w, V = np.linalg.eigh(0.5 * (M + M.T))
        self.eigenvalues = w
        self._w, self._V = w, V
        self.inertia = (int((w > 0).sum()), int((w < 0).sum()))
        self.seconds = time.perf_counter() - t0

    def solve(self, b):
        y = self._V.T @ np.asarray(b, dtype=float)
        y = (y.T / self._w).T
        return self._V @ y


class Factorizer:
    """Factorizes a sequence of matrices with one sparsity pattern, reusing the symbolic
    analysis (PARDISO: ordering and symbolic factorization are done once per pattern).

    A factorization from :meth:`factorize` stays valid until the next call of
    :meth:`factorize` on the same factorizer (PARDISO keeps one numeric factorization per
    handle); use separate factorizers for factorizations that must coexist.

    ``matching=True`` turns on PARDISO's symmetric weighted matching (for saddle-point
    systems, whose zero or negative diagonal blocks need it for a right inertia; off, the
    default, for Hessians with a positive diagonal: half the analysis time).

    Attributes
    ----------
    n_factorizations, n_analyses : int
        Counters (numeric factorizations; symbolic analyses, PARDISO only).
    seconds : float
        Time spent in factorizations.
    """

    def __init__(self, backend="auto", n=None, matching=False):
        self.backend = resolve_backend(backend, n)
        self.matching = bool(matching)
        if self.backend in ITERATIVE:
            raise ParameterError(f"'{self.backend}' is an iterative solver, not a factorization")
        self._handle = None
        self._closed_analyses = 0
        self.n_factorizations = 0
        self.seconds = 0.0

    @property
    def n_analyses(self) -> int:
        """Symbolic analyses (PARDISO reuses one per pattern; other backends analyse every
        matrix)."""
        if self.backend != "pardiso":
            return self.n_factorizations
        return self._closed_analyses + (self._handle.n_analyses if self._handle else 0)

    def factorize(self, A, shift=0.0, upper=False) -> Factorization:
        """Factorize symmetric ``A + shift·I`` (``A`` sparse or dense, (n, n); with
        ``upper``, ``A`` is the sorted upper triangle of the matrix, CSR); raises
        ``numpy.linalg.LinAlgError`` when the backend finds it singular. PARDISO takes the
        shift on the upper triangle it extracts or is given (no shifted full copy)."""
        if isinstance(A, SymmetricUpper):
            A, upper = A.U, True
        try:
            if self.backend == "pardiso":
                if self._handle is None:
                    self._handle = _PardisoHandle(self.matching)
                F = _Pardiso(A if sp.issparse(A) else sp.csr_matrix(A), self._handle, shift,
                             upper)
            else:
                if upper:
                    A = full_from_upper(A)
                if shift:
                    A = (add_diagonal(sp.csr_matrix(A), shift) if sp.issparse(A)
                         else np.asarray(A, dtype=float) + shift * np.eye(A.shape[0]))
                F = {"superlu": _SuperLU, "cholmod": _Cholmod, "dense": _Dense}[self.backend](A)
        except RuntimeError as exc:  # SuperLU: "Factor is exactly singular"
            raise np.linalg.LinAlgError(f"{self.backend} factorization failed: {exc}") from exc
        self.n_factorizations += 1
        self.seconds += F.seconds
        return F

    def close(self):
        """Release the solver memory now (factorizations made by this factorizer die)."""
        if self._handle is not None:
            self._closed_analyses += self._handle.n_analyses
            self._handle.release()
            self._handle = None
