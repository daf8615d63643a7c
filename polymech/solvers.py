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

BACKENDS = ("pardiso", "superlu", "cholmod", "dense")
ITERATIVE = ("minres", "cg")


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


_CHOLMOD = None


def _have_cholmod() -> bool:
    global _CHOLMOD
    if _CHOLMOD is None:  # a failed import scans sys.path: do it once
        try:
            import sksparse.cholmod  # noqa: F401  (availability probe)

            _CHOLMOD = True
        except Exception:
            _CHOLMOD = False
    return _CHOLMOD


def available_backends() -> tuple[str, ...]:
    """Direct backends usable on this machine, fastest first."""
    global _PARDISO
    if _PARDISO is None:
        _PARDISO = _have_pardiso()
    return ((("pardiso",) if _PARDISO else ()) + ("superlu",)
            + (("cholmod",) if _have_cholmod() else ()) + ("dense",))


def resolve_backend(name: str) -> str:
    """Map ``'auto'`` to the fastest available direct backend; check explicit names."""
    if name in (None, "auto", "direct"):
        return available_backends()[0]
    if name in ITERATIVE:
        return name
    if name not in BACKENDS:
        raise ParameterError(f"unknown solver '{name}' (choose from auto, "
                             f"{', '.join(BACKENDS + ITERATIVE)})")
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


def diagonal_positions(A) -> np.ndarray | None:
    """Positions of the diagonal entries in a CSR matrix's data, or None if one is missing."""
    n = A.shape[0]
    rows = np.repeat(np.arange(n), np.diff(A.indptr))
    pos = np.flatnonzero(A.indices == rows)
    return pos if len(pos) == n else None


def add_diagonal(A, c, pos=None):
    """A + c·I keeping A's sparsity pattern exactly (no pruning of explicit zeros), so that a
    :class:`Factorizer` can reuse its symbolic analysis."""
    pos = diagonal_positions(A) if pos is None else pos
    if pos is None:
        return (A + c * sp.identity(A.shape[0], format="csr")).tocsr()
    B = sp.csr_matrix((A.data.copy(), A.indices, A.indptr), shape=A.shape)
    B.data[pos] += c
    return B


def _upper(A):
    """Upper triangle of a CSR matrix, explicit zeros kept (sp.triu may prune them)."""
    A = sp.csr_matrix(A)
    A.sort_indices()
    n = A.shape[0]
    rows = np.repeat(np.arange(n), np.diff(A.indptr))
    keep = A.indices >= rows
    indptr = np.zeros(n + 1, dtype=A.indptr.dtype)
    np.cumsum(np.bincount(rows[keep], minlength=n), out=indptr[1:])
    U = sp.csr_matrix((A.data[keep], A.indices[keep], indptr), shape=A.shape)
    U.has_sorted_indices = True
    return U


class _PardisoHandle:
    """One PARDISO instance: symbolic analysis kept for a fixed sparsity pattern."""

    def __init__(self):
        import pypardiso

        available_backends()  # pins the MKL runtime path (see _have_pardiso)
        s = pypardiso.PyPardisoSolver(mtype=-2)
        s.set_iparm(1, 1)    # use the values below, defaults elsewhere
        s.set_iparm(2, 2)    # nested dissection (METIS)
        s.set_iparm(8, 0)    # no internal refinement: polymech refines itself
        s.set_iparm(10, 13)  # pivot perturbation 1e-13: shifted matrices here are regular
        s.set_iparm(11, 1)   # symmetric scaling
        s.set_iparm(13, 1)   # symmetric weighted matching (robust for indefinite systems)
        s.set_iparm(21, 1)   # Bunch–Kaufman 1x1 and 2x2 pivoting
        self.s = s
        self.pattern = None

    def factor(self, U):
        n = U.shape[0]
        same = (self.pattern is not None and self.pattern[0].shape == U.indptr.shape
                and self.pattern[1].shape == U.indices.shape
                and np.array_equal(self.pattern[0], U.indptr)
                and np.array_equal(self.pattern[1], U.indices))
        zero = np.zeros((n, 1))
        if not same:
            if self.pattern is not None:
                self.release()
            self.s.set_phase(11)
            self.s._call_pardiso(U, zero)
            self.pattern = (U.indptr.copy(), U.indices.copy())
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

    def __init__(self, A, handle=None):
        t0 = time.perf_counter()
        self.n = A.shape[0]
        U = _upper(A)
        self._own = handle is None
        self._h = handle or _PardisoHandle()
        self.reused_analysis = self._h.factor(U)
        s = self._h.s
        self.inertia = (int(s.get_iparm(22)), int(s.get_iparm(23)))
        self.perturbed = int(s.get_iparm(14))
        self._gen = getattr(self._h, "gen", 0) + 1
        self._h.gen = self._gen
        self.seconds = time.perf_counter() - t0

    def solve(self, b):
        if self._h.gen != self._gen:
            raise RuntimeError("this PARDISO factorization was superseded by a newer one")
        b = np.asarray(b, dtype=float)
        x = self._h.solve(np.asfortranarray(b.reshape(self.n, -1)))
        return x.reshape(b.shape)

    def free(self):
        if self._own:
            self._h.release()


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
    if isinstance(backend, Factorizer):
        return backend.factorize(A)
    return Factorizer(backend).factorize(A)


class Factorizer:
    """Factorizes a sequence of matrices with one sparsity pattern, reusing the symbolic
    analysis (PARDISO: ordering and symbolic factorization are done once).

    A factorization from :meth:`factorize` stays valid until the next call of
    :meth:`factorize` on the same factorizer (PARDISO keeps one numeric factorization per
    handle); use separate factorizers for factorizations that must coexist.
    """

    def __init__(self, backend="auto"):
        self.backend = resolve_backend(backend)
        self._handle = None

    def factorize(self, A) -> Factorization:
        try:
            if self.backend == "pardiso":
                if self._handle is None:
                    self._handle = _PardisoHandle()
                return _Pardiso(A, self._handle)
            if self.backend in ITERATIVE:
                raise ParameterError(f"'{self.backend}' is an iterative solver, not a "
                                     "factorization")
            return {"superlu": _SuperLU, "cholmod": _Cholmod, "dense": _Dense}[self.backend](A)
        except RuntimeError as exc:  # SuperLU: "Factor is exactly singular"
            raise np.linalg.LinAlgError(f"{self.backend} factorization failed: {exc}") from exc

    def close(self):
        """Release the solver memory now (factorizations made by this factorizer die)."""
        if self._handle is not None:
            self._handle.release()
            self._handle = None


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


def count_modes(H, zero_tol=1e-8, backend="auto", need_zero=True, scale=None) -> ModeCount:
    """Count negative and (near-)zero eigenvalues of symmetric ``H`` via two factorizations.

    ``backend`` may be a backend name or a :class:`Factorizer`; the returned
    ``factor_plus`` (of H + τI) is the factorizer's latest factorization. τ = zero_tol ×
    ``scale`` (default: mean |diag H|; pass a physical scale where H itself may vanish).
    """
    t0 = time.perf_counter()
    n = H.shape[0]
    tau = zero_tol * (diag_scale(H) if scale is None else max(float(scale), 1e-300))
    H = sp.csr_matrix(H)
    dpos = diagonal_positions(H)
    fz = backend if isinstance(backend, Factorizer) else Factorizer(backend)
    n_below = None
    if need_zero:
        Fm = fz.factorize(add_diagonal(H, -tau, dpos))
        n_below = None if Fm.inertia is None else Fm.inertia[1]
    Fp = fz.factorize(add_diagonal(H, tau, dpos))
    n_neg = None if Fp.inertia is None else Fp.inertia[1]
    n_zero = None
    if need_zero and n_below is not None and n_neg is not None:
        n_zero = n_below - n_neg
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
        ‖Π_null b_j‖ / ‖B‖_F per right-hand side (the part the pseudo-inverse ignores).
    residual : ndarray (k,)
        ‖Π_range b_j − H x_j‖ / ‖B‖_F after the solve.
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


def lowest_eigenvalues(H, F: Factorization, tau, n_zero, k=3, k_filter=4, maxiter=300):
    """The lowest eigenvalues of symmetric H and its smallest non-zero one.

    Shift-invert Lanczos (ARPACK) with the factorization F of H + τI — no dense solve. With few
    zero modes the n_zero + k eigenvalues nearest −τ are computed directly; with many (the
    compatible regime) the largest eigenvalue θ of the null-filtered inverse
    (I − Π) F⁻¹ (I − Π) gives the smallest non-zero one, λ = 1/θ − τ.

    Returns
    -------
    lowest : ndarray
        Eigenvalues found, ascending (the zero cluster included when computed directly).
    smallest_nonzero : float or nan
    """
    n = H.shape[0]
    nz = int(n_zero or 0)
    try:
        if nz + k <= 60 and nz + k < n - 1:
            w = spla.eigsh(H, k=nz + k, sigma=-tau, which="LM", OPinv=F.operator(),
                           return_eigenvectors=False, tol=1e-10, maxiter=maxiter)
            w = np.sort(w)
            nonzero = w[np.abs(w) > tau]
            return w, float(nonzero.min()) if len(nonzero) else float("nan")

        def op(x):
            x = x - null_filter(x, F, tau, k_filter)
            y = F.solve(x)
            return y - null_filter(y, F, tau, k_filter)

        T = spla.LinearOperator((n, n), matvec=op, dtype=float)
        theta = spla.eigsh(T, k=1, which="LA", return_eigenvectors=False, tol=1e-6,
                           maxiter=maxiter)
        lam = 1.0 / float(theta[0]) - tau
        return np.array([lam]), lam
    except (spla.ArpackNoConvergence, spla.ArpackError, ValueError) as exc:
        log.warning("lowest eigenvalues not converged: %s", exc)
        return np.zeros(0), float("nan")


def pinv_solve(H, B, F: Factorization, tau, singular=True, rtol=1e-13, maxiter=30, k_filter=4,
               zero_rhs=0.0):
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


# ---------------------------------------------------------------------- iterative path
def iterative_solve(H, B, method="minres", rtol=1e-10, maxiter=5000, zero_tol=1e-8):
    """Preconditioned Krylov solves of H x = b (columns of ``B``) without a factorization.

    The preconditioner is smoothed-aggregation AMG (pyamg) of H + τI (τ = zero_tol × mean
    |diag|), which is symmetric positive definite, so MINRES (or CG) applies to the singular
    H as well. ``method="minres"`` converges to the least-squares solution of a singular,
    slightly inconsistent system; its residual is Π_null b. ``method="cg"`` is used only when
    H is non-singular (smallest eigenvalue above τ, estimated by LOBPCG with the same
    preconditioner); otherwise MINRES is run instead and the report says so — CG never runs on
    an inconsistent singular system. A (nearly) singular H — lowest eigenvalue below 1e-4 of
    the scale, a floppy state — is reported (``report.floppy``): a Krylov solve cannot tell
    zero modes from soft ones below τ and amplifies instead of filtering them, so such results
    are flagged by :func:`polymech.moduli.schur_moduli`.
    """
    import pyamg

    B = np.asarray(B, dtype=float)
    H = sp.csr_matrix(H)
    n, k = B.shape
    tau = zero_tol * diag_scale(H)
    t0 = time.perf_counter()
    ml = pyamg.smoothed_aggregation_solver(add_diagonal(H, tau), symmetry="symmetric",
                                           max_coarse=500)
    M = ml.aspreconditioner(cycle="V")
    setup = time.perf_counter() - t0
    used = method
    note = ""
    lam_min = None
    # the lowest eigenvalue decides whether H is (nearly) singular, for both methods
    rng = np.random.default_rng(0)
    X0 = rng.standard_normal((n, 1))
    scale = diag_scale(H)
    try:
        import warnings

        with warnings.catch_warnings():  # LOBPCG warns when it stops short: fine here
            warnings.simplefilter("ignore")
            w, _ = spla.lobpcg(H, X0, M=M, largest=False, tol=1e-6 * np.sqrt(scale),
                               maxiter=300)
        lam_min = float(w[0])
    except Exception:  # pragma: no cover - LOBPCG failure: be safe
        lam_min = 0.0
    # the estimate is good to ~1e-10 of the scale; anything below 1e-4 of it is treated as
    # (possibly) singular: CG is not risked there
    if lam_min <= 1e-4 * scale:
        used = "minres"
        note = (f"{'cg refused; ' if method == 'cg' else ''}H is singular or nearly so "
                f"(lowest eigenvalue ~{lam_min:.2g}, scale {scale:.2g})")
    X = np.zeros((n, k))
    its, res, nullf = [], np.zeros(k), np.zeros(k)
    nb = float(np.linalg.norm(B))
    ok = True
    floppy = False
    for j in range(k):
        b = B[:, j]
        if nb == 0 or not b.any():
            its.append(0)
            continue
        count = [0]

        def cb(_):
            count[0] += 1

        if used == "cg":
            x, info = spla.cg(H, b, rtol=rtol, maxiter=maxiter, M=M, callback=cb)
        else:
            x, info = spla.minres(H, b, rtol=rtol, maxiter=maxiter, M=M, callback=cb)
        r = b - H @ x
        X[:, j] = x
        its.append(count[0])
        nr = np.linalg.norm(r)
        hr = np.linalg.norm(H @ r)
        if used == "minres" and nr > 0 and hr <= 1e-6 * diag_scale(H) * nr:
            # a converged least-squares residual is a null vector: Π_null b
            nullf[j] = nr / nb
            res[j] = hr / (nb * diag_scale(H))
            if nr > 1e-12 * nb:
                floppy = True
        else:
            # not (yet) a null vector: the null part is unknown, the residual is a residual
            nullf[j] = np.nan if used == "minres" else 0.0
            res[j] = nr / nb
        ok &= info == 0
    rep = SolveReport(f"iterative/{used}+amg", nullf, res, its, used, bool(ok))
    rep.setup_seconds = setup
    rep.note = note
    # zero modes seen (a null-space residual): a Krylov solve cannot tell them from soft modes
    # below τ, which it amplifies instead of filtering
    rep.floppy = floppy or bool(note)
    rep.lowest_eigenvalue = lam_min
    return X, rep
