r"""Sparse symmetric factorizations behind one interface, inertia, and pseudo-inverse solves.

Backends (:func:`factorize`):

``pardiso``
    Intel MKL PARDISO through *pypardiso*, symmetric indefinite (mtype −2, Bunch–Kaufman
    pivoting). The default where MKL exists (x86-64). Reports the inertia.
``superlu``
    SciPy's SuperLU in symmetric mode (diagonal pivoting, minimum degree on AᵀA + A). The
    fallback everywhere. The inertia is read off U's diagonal when the row and column
    permutations agree (Sylvester's law of inertia).
``dense``
    LAPACK eigendecomposition; exact inertia; for small systems and tests.

:func:`count_modes` counts negative and zero eigenvalues from the inertia of H ± τI — no
eigensolver — which stays cheap with thousands of floppy modes. :func:`pinv_solve` applies the
pseudo-inverse of H, eigenvalues |λ| ≲ τ counted as zero, to right-hand sides that carry
numerical noise in the null space: the spectral filter (τ (H+τI)⁻¹)^k (≈ 1 on the zero modes,
≤ (τ/λ)^k on the range) measures and removes :math:`\Pi_{\mathrm{null}} b` and, after the
solve, the null part of x; the solve itself is refinement with the factorization of H + τI,
contracting every range component by τ/(λ+τ) per step. A Krylov method is never run on an
inconsistent singular system: the zero modes never get a right-hand side.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .errors import ParameterError

log = logging.getLogger(__name__)

BACKENDS = ("pardiso", "superlu", "dense")
DENSE_AUTO_LIMIT = 0  # 'auto' never picks dense; tests ask for it explicitly


def _have_pardiso() -> bool:
    try:
        import os

        import pypardiso

        s = pypardiso.PyPardisoSolver()
        # pypardiso searches the whole environment for mkl_rt on every construction (seconds
        # on a large environment); pin the library it found so later constructions are instant
        os.environ.setdefault("PYPARDISO_MKL_RT", s.libmkl._name)
        return True
    except Exception:  # ImportError, or MKL runtime missing
        return False


_PARDISO = None


def available_backends() -> tuple[str, ...]:
    """Backends usable on this machine, fastest first."""
    global _PARDISO
    if _PARDISO is None:
        _PARDISO = _have_pardiso()
    return (("pardiso",) if _PARDISO else ()) + ("superlu", "dense")


def resolve_backend(name: str) -> str:
    """Map ``'auto'`` to the fastest available backend; check explicit names."""
    if name in (None, "auto", "direct"):
        return available_backends()[0]
    if name not in BACKENDS:
        raise ParameterError(f"unknown solver '{name}' (choose from auto, {', '.join(BACKENDS)})")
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

    def solve(self, b):
        """A⁻¹ b for ``b`` (n,) or (n, k)."""
        raise NotImplementedError

    def operator(self) -> spla.LinearOperator:
        return spla.LinearOperator((self.n, self.n), matvec=self.solve, matmat=self.solve,
                                   dtype=float)

    def free(self):
        pass


class _Pardiso(Factorization):
    backend = "pardiso"

    def __init__(self, A):
        import pypardiso

        available_backends()  # pins the MKL runtime path (see _have_pardiso)
        t0 = time.perf_counter()
        self.n = A.shape[0]
        U = sp.triu(A, format="csr")
        U.sort_indices()
        s = pypardiso.PyPardisoSolver(mtype=-2)
        s.set_iparm(1, 1)    # use the values below, defaults elsewhere
        s.set_iparm(2, 2)    # nested dissection (METIS)
        s.set_iparm(8, 0)    # no internal refinement: polymech refines with Krylov steps
        s.set_iparm(10, 13)  # pivot perturbation 1e-13: shifted matrices here are regular
        s.set_iparm(11, 1)   # symmetric scaling
        s.set_iparm(13, 1)   # symmetric weighted matching (robust for indefinite systems)
        s.set_iparm(21, 1)   # Bunch–Kaufman 1x1 and 2x2 pivoting
        s.set_iparm(24, 0)
        s.set_iparm(25, 0)
        s.set_iparm(35, 0)   # one-based indices (pypardiso converts)
        s.factorize(U)
        self._U, self._s = U, s
        self.inertia = (int(s.get_iparm(22)), int(s.get_iparm(23)))
        self.perturbed = int(s.get_iparm(14))
        self.seconds = time.perf_counter() - t0

    def solve(self, b):
        b = np.asarray(b, dtype=float)
        x = self._s.solve(self._U, b)
        return x.reshape(b.shape)

    def free(self):
        try:
            self._s.free_memory(everything=True)
        except Exception:  # pragma: no cover
            pass


class _SuperLU(Factorization):
    backend = "superlu"

    def __init__(self, A):
        t0 = time.perf_counter()
        self.n = A.shape[0]
        lu = spla.splu(sp.csc_matrix(A), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options=dict(SymmetricMode=True))
        self._lu = lu
        if np.array_equal(lu.perm_r, lu.perm_c):
            d = lu.U.diagonal()
            self.inertia = (int((d > 0).sum()), int((d < 0).sum()))
        else:
            self.inertia = None
        self.seconds = time.perf_counter() - t0

    def solve(self, b):
        b = np.asarray(b, dtype=float)
        return self._lu.solve(b)


class _Dense(Factorization):
    backend = "dense"

    def __init__(self, A):
        t0 = time.perf_counter()
        M = A.toarray() if sp.issparse(A) else np.asarray(A, dtype=float)
        self.n = M.shape[0]
        w, V = sla.eigh(0.5 * (M + M.T))
        self.eigenvalues = w
        self._w, self._V = w, V
        self.inertia = (int((w > 0).sum()), int((w < 0).sum()))
        self.seconds = time.perf_counter() - t0

    def solve(self, b):
        b = np.asarray(b, dtype=float)
        y = self._V.T @ b
        y = (y.T / self._w).T
        return self._V @ y


def factorize(A, backend="auto") -> Factorization:
    """Factorize a symmetric sparse matrix ``A`` (n, n) with the named backend."""
    name = resolve_backend(backend)
    cls = {"pardiso": _Pardiso, "superlu": _SuperLU, "dense": _Dense}[name]
    try:
        return cls(A)
    except RuntimeError as exc:  # SuperLU: "Factor is exactly singular"
        raise np.linalg.LinAlgError(f"{name} factorization failed: {exc}") from exc


def diag_scale(H) -> float:
    """Mean |diagonal| of H: the scale tolerances on eigenvalues are relative to."""
    d = np.abs(H.diagonal())
    s = float(d.mean()) if len(d) else 1.0
    return s if s > 0 else 1.0


@dataclass
class ModeCount:
    """Eigenvalue counts of a symmetric matrix from the inertia of H ± τI.

    Attributes
    ----------
    n_negative : int or None
        Eigenvalues below −τ.
    n_zero : int or None
        Eigenvalues in [−τ, τ).
    tau : float
        The absolute threshold used (``zero_tol`` × mean |diag H|).
    factor_plus : Factorization
        The factorization of H + τI (reused as the regularized solver).
    """

    n_negative: int | None
    n_zero: int | None
    tau: float
    factor_plus: Factorization
    seconds: float = 0.0


def count_modes(H, zero_tol=1e-9, backend="auto", need_zero=True) -> ModeCount:
    """Count negative and (near-)zero eigenvalues of symmetric ``H`` via two factorizations."""
    t0 = time.perf_counter()
    n = H.shape[0]
    tau = zero_tol * diag_scale(H)
    eye = sp.identity(n, format="csr")
    Fp = factorize(H + tau * eye, backend)
    n_neg = None if Fp.inertia is None else Fp.inertia[1]
    n_zero = None
    if need_zero:
        Fm = factorize(H - tau * eye, backend)
        if Fm.inertia is not None and n_neg is not None:
            n_zero = Fm.inertia[1] - n_neg
        Fm.free()
    if (n_neg is None or (need_zero and n_zero is None)) and n <= 4000:
        w = np.linalg.eigvalsh(H.toarray())
        n_neg = int((w < -tau).sum())
        n_zero = int(((w >= -tau) & (w < tau)).sum())
    return ModeCount(n_neg, n_zero, tau, Fp, time.perf_counter() - t0)


@dataclass
class SolveReport:
    """Diagnostics of :func:`pinv_solve`.

    Attributes
    ----------
    backend : str
    null_fraction : ndarray (k,)
        ‖Π_null b‖ / ‖b‖ per right-hand side (the part of b the pseudo-inverse ignores).
    residual : ndarray (k,)
        ‖Π_range b − H x‖ / ‖b‖ after the solve.
    iterations : list of int
        Krylov iterations per right-hand side (both passes).
    method : str
    """

    backend: str
    null_fraction: np.ndarray
    residual: np.ndarray
    iterations: list = field(default_factory=list)
    method: str = ""
    converged: bool = True


def null_filter(v, F, tau, k=4):
    """(τ (H + τI)⁻¹)^k v: ≈ the component of v on eigenvalues |λ| ≪ τ of H.

    The filter multiplies the eigencomponent at λ by (τ/(λ+τ))^k — close to 1 on the
    near-null cluster and below (τ/λ)^k on the range — so it is a spectral projector onto the
    zero modes that needs nothing but the factorization already made.
    """
    for _ in range(k):
        v = tau * F.solve(v)
    return v


def pinv_solve(H, B, F: Factorization, tau, singular=True, rtol=1e-13, maxiter=30, k_filter=4):
    """x = H⁺ b for each column of ``B`` (n, k), with eigenvalues |λ| ≲ τ treated as zero.

    Parameters
    ----------
    H : sparse (n, n)
        Symmetric.
    B : ndarray (n, k)
    F : Factorization
        Of H + τI.
    tau : float
        The shift of F; eigenvalues well below it are zero modes.
    singular : bool
        H has zero modes: measure and drop Π_null b, solve, then drop Π_null x.

    Notes
    -----
    With b_N = filter(b) (:func:`null_filter`) the solve is iterated refinement
    x ← x + F⁻¹(b − b_N − Hx), which contracts every range component by τ/(λ+τ) per step and
    stops when the residual stagnates; finally x ← x − filter(x). The reported null fraction
    is ‖b_N‖/‖b‖.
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
    for j in range(k):
        b = B[:, j]
        nb = np.linalg.norm(b)
        if nb == 0:
            its.append(0)
            continue
        if singular:
            bN = null_filter(b, F, tau, k_filter)
            nullf[j] = np.linalg.norm(bN) / nb
            bR = b - bN
        else:
            bR = b
        x, it = _refine(H, bR, F, rtol, maxiter, stall=0.5)
        if singular:
            x = x - null_filter(x, F, tau, k_filter)
        X[:, j] = x
        res[j] = np.linalg.norm(bR - H @ x) / nb
        its.append(it)
        ok &= bool(res[j] <= max(1e3 * rtol, 1e-9))
    method = "filtered-refinement" if singular else "refinement"
    return X, SolveReport(F.backend, nullf, res, its, method, ok)


def _refine(H, b, F, rtol, maxiter, stall=0.999):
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
