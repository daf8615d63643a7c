r"""The fast route: one factorization for all frequencies, by an extended block Krylov reduction.

In the friction-scaled frame (:mod:`polymech.response.rheology_frame`) the non-affine part of
C*(ω) is the transfer function f(s) = Ξ̃ᵀ(H̃ + sI)⁻¹Ξ̃ at s = iω. Split Ξ̃ = Ξ̃_R + B into its
range part and its component B on the zero modes (the modes that "couple to the strain"):

.. math::

    f(s) = \tilde\Xi_R^{\mathsf T}(\tilde H + s)^{-1}\tilde\Xi_R + B^{\mathsf T}B / s .

The second term — a loss diverging as 1/ω, a fluid — is exact. The first is reduced by a
Galerkin projection onto the extended block Krylov space

    span{Ξ̃_R, H̃Ξ̃_R, H̃²Ξ̃_R, …} ∪ span{H̃⁺Ξ̃_R, (H̃ + σ)⁻¹H̃⁺Ξ̃_R, …}

built from the one factorization the static (Schur) moduli already made — of the pinned H̃
shifted by σ = ∓τ (the zero-mode threshold), so one solve per block and a pole next to 0; H̃ by
sparse products — with an orthonormal basis V (block Gram–Schmidt, twice, deflating
directions that vanish). With T = VᵀH̃V = QΘQᵀ and β = QᵀVᵀΞ̃_R the reduced model is
f_m(s) = Σ_r β_r β_rᵀ/(θ_r + s): the storage and loss are sums with non-negative weights
θ/(θ² + ω²) and ω/(θ² + ω²), so the loss is ≥ 0 by construction; H̃⁺Ξ̃_R ∈ V makes the
model exact at ω = 0 (the Schur moduli) and Ξ̃_R ∈ V exact to first order at ω → ∞ (the
affine ones).

**Error estimate.** For the complex symmetric A = H̃ + iω and the Galerkin solution X_m the
exact error of the transfer function is f − f_m = R_mᵀA⁻¹R_m (R_m the residual), so

    ‖ΔC(ω)‖_F ≤ ‖R_m(ω)‖_F² / (A_box · |θ_min + iω|),

with θ_min the smallest Ritz value (which converges to the smallest non-zero eigenvalue
first). The residual lies in the span of the next polynomial block only, R_m = −Q_+E y(ω), so
it costs a 3 × k product per frequency (on a periodic mesh the pinned solves leave an O(τ)
residual on the pinned vertex's rows: those two directions join Q_+). The reduction grows
until the estimate relative to ‖C*(ω)‖_F is below the user's tolerance at every requested
frequency. Zero modes treated as exact (|λ| ≤ τ) add at most ‖B‖²τ/ω² to it.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from ..tolerances import RHEOLOGY_DEFLATION

log = logging.getLogger(__name__)


@dataclass
class ReducedModel:
    """The reduced transfer function f_m(s) = Σ_r β_r β_rᵀ/(θ_r + s) + BᵀB/s.

    Attributes
    ----------
    theta : ndarray (k,)
        Ritz values (eigenvalues of VᵀH̃V).
    beta : ndarray (k, 3)
        Ritz weights QᵀVᵀΞ̃_R.
    null_gram : ndarray (3, 3)
        BᵀB (the zero-mode coupling; 0 for a solid).
    tau : float
        Zero-mode threshold of the scaled frame (bounds the error of treating those modes as
        exactly zero).
    EQ : ndarray (b, k)
        Residual map: ‖R_m(s)‖_F = ‖EQ · diag(1/(θ + s)) β‖_F.
    C_aff : ndarray (3, 3)
    area : float
    """

    theta: np.ndarray
    beta: np.ndarray
    null_gram: np.ndarray
    tau: float
    EQ: np.ndarray
    C_aff: np.ndarray
    area: float

    @property
    def size(self) -> int:
        """Dimension k of the reduced space."""
        return len(self.theta)

    def transfer(self, s) -> np.ndarray:
        """f_m(s) (m, 3, 3) for complex s (m,) (s = iω on the imaginary axis)."""
        s = np.atleast_1d(np.asarray(s, dtype=complex))
        w = 1.0 / (self.theta[None, :] + s[:, None])
        out = np.einsum("mr,ri,rj->mij", w, self.beta, self.beta)
        return out + self.null_gram[None] / s[:, None, None]

    def stiffness(self, omega) -> np.ndarray:
        """C*(ω) (m, 3, 3): the real part and the imaginary part are sums of terms with
        non-negative weights (the loss of every modulus that is a quadratic form of C is
        ≥ 0 to the last bit)."""
        om = np.atleast_1d(np.asarray(omega, dtype=float))
        den = self.theta[None, :] ** 2 + om[:, None] ** 2
        wr = self.theta[None, :] / den
        wi = om[:, None] / den
        re = np.einsum("mr,ri,rj->mij", wr, self.beta, self.beta)
        im = np.einsum("mr,ri,rj->mij", wi, self.beta, self.beta)
        im = im + self.null_gram[None] / om[:, None, None]
        return (self.C_aff[None] - re / self.area) + 1j * (im / self.area)

    def quadratic_loss(self, omega, d) -> np.ndarray:
        """dᵀ Im C*(ω) d (m,) for a real Voigt direction d (3,), as a sum of non-negative
        terms."""
        om = np.atleast_1d(np.asarray(omega, dtype=float))
        bd = (self.beta @ d) ** 2
        den = self.theta[None, :] ** 2 + om[:, None] ** 2
        out = (om[:, None] / den) @ bd + float(d @ self.null_gram @ d) / om
        return out / self.area

    def error_estimate(self, omega) -> np.ndarray:
        """Estimated ‖C_m*(ω) − C*(ω)‖_F / ‖C*(ω)‖_F, (m,)."""
        om = np.atleast_1d(np.asarray(omega, dtype=float))
        C = self.stiffness(om)
        nC = np.maximum(np.linalg.norm(C, axis=(1, 2)), 1e-300)
        if self.EQ.shape[0] and self.size:
            w = 1.0 / (self.theta[None, :] + 1j * om[:, None])
            Y = w[:, :, None] * self.beta[None]                      # (m, k, 3)
            R = np.einsum("bk,mkj->mbj", self.EQ, Y)
            r2 = np.sum(np.abs(R) ** 2, axis=(1, 2))
            lam = max(float(self.theta.min()), 0.0)
            est = r2 / (self.area * np.abs(lam + 1j * om))
        else:
            est = np.zeros(len(om))
        nb = float(np.trace(self.null_gram))
        est = est + nb * self.tau / (self.area * om ** 2)
        return est / nC


@dataclass
class ReductionReport:
    """How the reduction went.

    Attributes
    ----------
    size : int
        Basis vectors kept.
    n_blocks : int
    converged : bool
    estimate : float
        Largest estimated relative error over the requested frequencies.
    history : list of (size, estimate)
    n_solves : int
        Pinned solves spent.
    seconds : float
    """

    size: int
    n_blocks: int
    converged: bool
    estimate: float
    history: list = field(default_factory=list)
    n_solves: int = 0
    seconds: float = 0.0


class _Basis:
    """An orthonormal basis V (n, k) grown by blocks, with H̃V alongside (capacity doubles)."""

    def __init__(self, n, hmul, rhs, cap=64):
        self.V = np.empty((n, cap))
        self.HV = np.empty((n, cap))
        self.k = 0
        self.hmul = hmul
        self.T = np.zeros((cap, cap))
        self.rhs = rhs
        self.VtX = np.zeros((cap, rhs.shape[1]))

    def _grow(self, need):
        cap = self.V.shape[1]
        if need <= cap:
            return
        new = max(need, 2 * cap)
        for name in ("V", "HV"):
            a = getattr(self, name)
            b = np.empty((a.shape[0], new))
            b[:, :self.k] = a[:, :self.k]
            setattr(self, name, b)
        T = np.zeros((new, new))
        T[:self.k, :self.k] = self.T[:self.k, :self.k]
        self.T = T
        P = np.zeros((new, self.rhs.shape[1]))
        P[:self.k] = self.VtX[:self.k]
        self.VtX = P

    def orthogonalize(self, W):
        """W minus its components in span(V), twice (classical Gram–Schmidt), then an
        orthonormal basis of what is left (directions below the deflation level dropped)."""
        W = np.array(W, dtype=float, copy=True, order="C")
        if W.ndim == 1:
            W = W[:, None]
        norm0 = max(float(np.linalg.norm(W, axis=0).max(initial=0.0)), 1e-300)
        V = self.V[:, :self.k]
        for _ in range(2):
            if self.k:
                W -= V @ (V.T @ W)
        if W.shape[1] == 0:
            return W
        U, s, _ = np.linalg.svd(W, full_matrices=False)
        keep = s > RHEOLOGY_DEFLATION * norm0
        # C order: BLAS products of a thin Fortran-ordered block with a strided view of V
        # can be orders of magnitude slower
        return np.ascontiguousarray(U[:, keep])

    def add(self, Q):
        """Append orthonormal Q (n, b) (already orthogonal to V); returns its H̃ image."""
        b = Q.shape[1]
        if b == 0:
            return Q
        self._grow(self.k + b)
        k0, k1 = self.k, self.k + b
        self.V[:, k0:k1] = Q
        HQ = self.hmul(Q)
        self.HV[:, k0:k1] = HQ
        col = self.V[:, :k1].T @ HQ                   # (k1, b)
        self.T[:k1, k0:k1] = col
        self.T[k0:k1, :k1] = col.T
        self.T[k0:k1, k0:k1] = 0.5 * (col[k0:k1] + col[k0:k1].T)
        self.VtX[k0:k1] = Q.T @ self.rhs
        self.k = k1
        return HQ


def reduce(frame, Xr, Xs, omega, tol, *, C_aff, area, null_gram, max_size, growth=1.15):
    """Build the reduced model of f(s) = Ξ̃_Rᵀ(H̃ + s)⁻¹Ξ̃_R.

    Parameters
    ----------
    frame : Frame
    Xr : ndarray (n, 3)
        Ξ̃_R, the range part of Ξ̃.
    Xs : ndarray (n, 3)
        H̃⁺Ξ̃_R (the static non-affine response).
    omega : ndarray (m,)
        Frequencies at which the estimate must reach ``tol``.
    tol : float
        Target relative error ‖ΔC‖_F / ‖C*‖_F.
    max_size : int
        Largest basis.
    growth : float
        Beyond 60 vectors the estimate is evaluated when the basis has grown by this factor
        since the last evaluation (an overshoot of at most that much).

    Returns
    -------
    ReducedModel, ReductionReport
    """
    t0 = time.perf_counter()
    n = frame.n
    basis = _Basis(n, frame.hmul, rhs=Xr, cap=int(min(max_size, 192)))
    s0 = frame.n_solves
    history = []
    poly = basis.orthogonalize(Xr)
    HP = basis.add(poly)
    inv = basis.orthogonalize(Xs)
    basis.add(inv)
    n_blocks = 2
    model = None
    est = np.inf
    converged = False
    k_check = 0
    leak = None
    if frame.T.shape[1] and len(frame.pinned):
        leak = np.zeros((n, len(frame.pinned)))
        leak[frame.pinned, np.arange(len(frame.pinned))] = 1.0
    while True:
        # candidate for the next polynomial block: the Galerkin residual lies in its span
        Qp = basis.orthogonalize(HP)
        done = Qp.shape[1] == 0
        full = basis.k + Qp.shape[1] > max_size
        if done or full or basis.k < 60 or basis.k >= growth * k_check:
            Ql = Qp
            if leak is not None:  # the pinned rows' O(τ) residual of the shifted solves
                Ql = basis.orthogonalize(np.column_stack([HP, leak]))
            model = _model(basis, Ql, frame.tau, C_aff, area, null_gram)
            est = float(np.max(model.error_estimate(omega))) if len(omega) else 0.0
            history.append((basis.k, est))
            k_check = basis.k
            log.debug("reduction: %d vectors, estimated error %.3g", basis.k, est)
            if est <= tol or done:
                converged = True
                break
            if full:
                break
        HP = basis.add(Qp)
        n_blocks += 1
        if inv.shape[1] and basis.k < max_size:
            inv = basis.orthogonalize(frame.shift_invert(inv))
            inv = inv[:, :max_size - basis.k]
            basis.add(inv)
            n_blocks += 1
    rep = ReductionReport(basis.k, n_blocks, converged, est, history,
                          frame.n_solves - s0, time.perf_counter() - t0)
    return model, rep


def _model(basis, Qp, tau, C_aff, area, null_gram) -> ReducedModel:
    k = basis.k
    T = basis.T[:k, :k]
    theta, Qe = np.linalg.eigh(0.5 * (T + T.T))
    beta = Qe.T @ basis.VtX[:k]
    E = (basis.HV[:, :k].T @ Qp).T if Qp.shape[1] else np.zeros((0, k))
    return ReducedModel(theta, beta, np.asarray(null_gram, dtype=float), tau, E @ Qe,
                        np.asarray(C_aff, dtype=float), float(area))
