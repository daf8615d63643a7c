r"""Eigenvalue counts from inertia, the spectral null filter, and the lowest eigenvalues.

:func:`count_modes` counts negative and zero eigenvalues of a symmetric H from the inertia of
H ∓ τI (Sylvester's law) — no eigensolver, so it stays cheap with thousands of floppy modes.
It factorizes H − τI first: when that is positive definite (a rigid state: no zero and no
negative mode) one numeric factorization is all it costs, and that factorization serves the
solves; otherwise H + τI is factorized too and the zero count is the difference.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..tolerances import ZERO_TOL
from .backends import Factorization, Factorizer
from .sparse import SymmetricUpper, diag_scale

log = logging.getLogger(__name__)

#: below this size a backend without inertia falls back to a dense eigendecomposition
DENSE_COUNT_LIMIT = 4000


@dataclass
class ModeCount:
    """Eigenvalue counts of a symmetric matrix from the inertia of H ∓ τI.

    Attributes
    ----------
    n_negative : int or None
        Eigenvalues below −τ (None when the backend cannot tell).
    n_zero : int or None
        Eigenvalues in [−τ, τ) (None when not counted).
    tau : float
        The absolute threshold used (``zero_tol`` × the scale).
    factor : Factorization
        A factorization of H + shift·I that serves the solves (regular by construction).
    shift : float
        −τ (H − τI was positive definite: no zero or negative mode) or +τ.
    n_factorizations : int
        Numeric factorizations spent (1 for a rigid state, 2 otherwise).
    seconds : float
    """

    n_negative: int | None
    n_zero: int | None
    tau: float
    factor: Factorization
    shift: float
    n_factorizations: int = 1
    seconds: float = 0.0

    @property
    def singular(self) -> bool:
        """True unless H is known to have no zero mode."""
        return self.n_zero is None or self.n_zero > 0


def count_modes(H, zero_tol=ZERO_TOL, backend="auto", need_zero=True, scale=None) -> ModeCount:
    """Count negative and (near-)zero eigenvalues of symmetric sparse ``H`` (n, n).

    Parameters
    ----------
    H : sparse (n, n)
    zero_tol : float
        τ = zero_tol × ``scale``.
    backend : str or Factorizer
        The returned factorization is that factorizer's latest.
    need_zero : bool
        Count zero modes (else only H + τI is factorized: the negative count).
    scale : float, optional
        Eigenvalue scale (default mean |diag H|; pass a physical scale where H may vanish).
    """
    t0 = time.perf_counter()
    n = H.shape[0]
    tau = zero_tol * (diag_scale(H) if scale is None else max(float(scale), 1e-300))
    if not isinstance(H, SymmetricUpper):
        H = sp.csr_matrix(H)
    fz = backend if isinstance(backend, Factorizer) else Factorizer(backend)
    nf = 0
    if need_zero:
        Fm = fz.factorize(H, shift=-tau)
        nf += 1
        n_below = None if Fm.inertia is None else Fm.inertia[1]
        if n_below == 0:  # H − τI positive definite: rigid, one factorization suffices
            return ModeCount(0, 0, tau, Fm, -tau, nf, time.perf_counter() - t0)
    Fp = fz.factorize(H, shift=tau)
    nf += 1
    n_neg = None if Fp.inertia is None else Fp.inertia[1]
    n_zero = None
    if need_zero and n_below is not None and n_neg is not None:
        n_zero = n_below - n_neg
    if (n_neg is None or (need_zero and n_zero is None)) and n <= DENSE_COUNT_LIMIT:
        w = np.linalg.eigvalsh(H.toarray())
        n_neg = int((w < -tau).sum())
        n_zero = int(((w >= -tau) & (w < tau)).sum())
    return ModeCount(n_neg, n_zero, tau, Fp, tau, nf, time.perf_counter() - t0)


def start_vector(n) -> np.ndarray:
    """ARPACK's start vector, fixed (a random one by default would make every run — the
    saddle escapes of a relaxation among them — differ from the last)."""
    return np.random.default_rng(12345).standard_normal(n)


def null_filter(v, F, tau, k=4):
    """(τ (H + τI)⁻¹)^k v: ≈ the component of v on eigenvalues |λ| ≪ τ of H.

    The filter multiplies the eigencomponent at λ by (τ/(λ+τ))^k — close to 1 on the
    near-null cluster and below (τ/λ)^k on the range — so it is a spectral projector onto the
    zero modes that needs nothing but the factorization F of H + τI already made.
    """
    for _ in range(k):
        v = tau * F.solve(v)
    return v


def lowest_eigenvalues(H, F: Factorization, tau, n_zero, k=3, k_filter=4, maxiter=300,
                       shift=None):
    """The lowest eigenvalues of symmetric H and its smallest non-zero one.

    Shift-invert Lanczos (ARPACK) with the factorization F of H + shift·I (default +τ) — no
    dense solve. With few zero modes the n_zero + k eigenvalues nearest −shift are computed
    directly; with many (the compatible regime) the largest eigenvalue θ of the null-filtered
    inverse (I − Π) F⁻¹ (I − Π) gives the smallest non-zero one, λ = 1/θ − τ.

    Returns
    -------
    lowest : ndarray
        Eigenvalues found, ascending (the zero cluster included when computed directly).
    smallest_nonzero : float or nan
    """
    import scipy.sparse.linalg as spla

    n = H.shape[0]
    nz = int(n_zero or 0)
    shift = tau if shift is None else shift
    try:
        if nz + k <= 60 and nz + k < n - 1:
            w = spla.eigsh(H, k=nz + k, sigma=-shift, which="LM", OPinv=F.operator(),
                           return_eigenvectors=False, tol=1e-10, maxiter=maxiter,
                           v0=start_vector(n))
            w = np.sort(w)
            nonzero = w[np.abs(w) > tau]
            return w, float(nonzero.min()) if len(nonzero) else float("nan")

        def op(x):
            x = x - null_filter(x, F, tau, k_filter)
            y = F.solve(x)
            return y - null_filter(y, F, tau, k_filter)

        T = spla.LinearOperator((n, n), matvec=op, dtype=float)
        theta = spla.eigsh(T, k=1, which="LA", return_eigenvectors=False, tol=1e-6,
                           maxiter=maxiter, v0=start_vector(n))
        lam = 1.0 / float(theta[0]) - tau
        return np.array([lam]), lam
    except (spla.ArpackNoConvergence, spla.ArpackError, ValueError) as exc:
        log.warning("lowest eigenvalues not converged: %s", exc)
        return np.zeros(0), float("nan")


def lowest_mode(H, fz: Factorizer, shift0, maxiter=2000):
    """The lowest eigenpair (λ, v) of symmetric sparse H by shift-invert Lanczos, shifting
    until H + shift·I is positive definite (inertia) first; None if ARPACK fails."""
    import scipy.sparse.linalg as spla

    shift = shift0
    F = None
    for _ in range(40):
        F = fz.factorize(H, shift=shift)
        if F.inertia is None or F.inertia[1] == 0:
            break
        shift *= 4.0
    try:
        w, V = spla.eigsh(H, k=1, sigma=-shift, which="LM", OPinv=F.operator(), tol=1e-8,
                          maxiter=maxiter, v0=start_vector(H.shape[0]))
        return float(w[0]), V[:, 0]
    except spla.ArpackNoConvergence as exc:  # pragma: no cover - rare
        if len(exc.eigenvalues) == 0:
            return None
        return float(exc.eigenvalues[0]), exc.eigenvectors[:, 0]
