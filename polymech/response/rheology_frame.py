r"""The non-affine dynamics of a state in friction-scaled coordinates, and its pseudo-inverse.

Under a box strain e(t) the non-affine displacement of overdamped vertices obeys
ζ u̇ = −H u − Ξ e (CONVENTIONS.md §7). With Z = diag(ζ) per DOF and D = Z^{-1/2},

.. math::

    \Xi^{\mathsf T}(H + i\omega Z)^{-1}\Xi = \tilde\Xi^{\mathsf T}(\tilde H + i\omega I)^{-1}
    \tilde\Xi,\qquad \tilde H = D H D,\quad \tilde\Xi = D\Xi ,

so in the scaled frame the friction is the identity and everything is Euclidean: the response
is a sum over the eigenpairs (λ, v) of H̃ of (vᵀΞ̃)²/(λ + iω).

**Translations are not pinned.** In the static Schur complement, pinning one vertex only picks a
representative of H⁺Ξ; in the dynamics it would hold that vertex against the affine flow and
change C*(ω) by O(1/V) (5e-4 relative, 25 % in the loss, on a 16-cell mesh). Here a periodic
mesh keeps all its DOFs; the two translations T̂ (orthonormal in the scaled frame) are exact
null vectors of H̃ orthogonal to Ξ̃ and are projected out. On an open patch the boundary is
clamped (it follows the affine strain) and only the interior moves.

The pinned factorization that the relaxation's stability check and the Schur moduli make (H
with vertex 0 removed, shifted by ∓τ) still serves: for b in the range of H̃ a pinned solve
satisfies H̃x = b on every row (the net force of b vanishes, so the pinned vertex's residual
does too) and x − Π_null x = H̃⁺b. Further zero modes (the compatible regime) are handled with
the spectral null filter of :mod:`polymech.linalg.modes`: the filter gives the projector onto
N0 = null(H̃) ∩ {u_0 = 0}, and the projector onto the translation-free null space
N' = null(H̃) ∩ T̂^⊥ follows from it with a 2 × 2 correction (see :meth:`Frame.null_project`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .. import linalg
from ..assembly import fixed_dofs
from ..tolerances import SOLVE_RTOL

log = logging.getLogger(__name__)


def friction_per_dof(friction, n_vertices) -> np.ndarray:
    """ζ per DOF, (2V,), from a scalar or a per-vertex (V,) array (already validated)."""
    z = np.asarray(friction, dtype=float)
    if z.ndim == 0:
        return np.full(2 * n_vertices, float(z))
    return np.repeat(z, 2)


def translations(zeta_dof) -> np.ndarray:
    """The two rigid translations in the scaled frame, Z^{1/2}·(1, 0) and Z^{1/2}·(0, 1),
    orthonormal, (2V, 2)."""
    n = len(zeta_dof)
    T = np.zeros((n, 2))
    s = np.sqrt(zeta_dof)
    T[0::2, 0] = s[0::2]
    T[1::2, 1] = s[1::2]
    return T / np.linalg.norm(T, axis=0)


@dataclass
class Frame:
    """The scaled, translation-free linear dynamics of one state, and the operators the fast
    (reduced) route needs.

    Attributes
    ----------
    H : csr_matrix (n, n)
        H̃ = D H D (periodic: all DOFs; open: the boundary rows and columns zeroed, its
        diagonal kept so that vectors vanishing there stay so).
    Hc : csr_matrix (n, n)
        H̃ with the pinned DOFs removed (zeroed, a positive diagonal), the matrix the
        factorization belongs to.
    Xi : ndarray (n, 3)
        Ξ̃ = D Ξ, zero on the clamped DOFs.
    d : ndarray (n,)
        D = ζ^{-1/2} per DOF.
    T : ndarray (n, t)
        Orthonormal translations (t = 2 periodic, 0 open).
    pinned : ndarray
        DOFs removed from the factorized system (vertex 0, or the clamped boundary).
    clamped : ndarray
        DOFs that do not move at all (the open boundary; none when periodic).
    factor : Factorization
        Of Hc_unscaled + shift·I; ``fscale`` maps its solves to the scaled frame.
    fscale : float
        (Hc + shift)⁻¹ in the scaled frame = fscale × factor.solve (ζ for a scalar friction
        that reuses the unscaled factorization, 1 otherwise).
    tau : float
        Zero-mode threshold in the scaled frame.
    shift : float
        The factorization's shift in the scaled frame (−τ rigid, +τ floppy).
    n_zero : int or None
        Zero modes of Hc (translations excluded).
    n_negative : int or None
    rtol : float
        Relative residual of the refined solves.
    """

    H: sp.csr_matrix
    Hc: sp.csr_matrix
    Xi: np.ndarray
    d: np.ndarray
    T: np.ndarray
    pinned: np.ndarray
    clamped: np.ndarray
    factor: object
    fscale: float
    tau: float
    shift: float
    n_zero: int | None
    n_negative: int | None
    rtol: float = SOLVE_RTOL
    k_filter: int = 4
    n_solves: int = 0
    _Q: np.ndarray | None = field(default=None, repr=False)
    _IG: np.ndarray | None = field(default=None, repr=False)

    @property
    def n(self) -> int:
        """Number of DOFs (2V)."""
        return self.H.shape[0]

    @property
    def floppy(self) -> bool:
        """True when H has zero modes besides the translations (or they were not counted)."""
        return self.n_zero is None or self.n_zero > 0

    # ------------------------------------------------------------------ elementary operators
    def hmul(self, X) -> np.ndarray:
        """H̃ X for X (n, k)."""
        return self.H @ X

    def _fsolve(self, B):
        self.n_solves += 1
        return self.fscale * self.factor.solve(B)

    def null0(self, X) -> np.ndarray:
        """(τ (Hc + τ)⁻¹)^k X ≈ the component of X (n, k) on N0 = null(Hc) (0 when rigid)."""
        if not self.floppy:
            return np.zeros_like(X)
        for _ in range(self.k_filter):
            X = self.tau * self._fsolve(X)
        return X

    def _corrections(self):
        if self._Q is None:
            t = self.T.shape[1]
            if t and self.floppy:
                Q = self.null0(self.T.copy())
                G = self.T.T @ Q
                self._Q, self._IG = Q, np.linalg.inv(np.eye(t) - G)
            else:
                self._Q, self._IG = np.zeros((self.n, t)), np.eye(t)
        return self._Q, self._IG

    def translation_free(self, X) -> np.ndarray:
        """(I − T̂T̂ᵀ) X."""
        if self.T.shape[1] == 0:
            return X
        return X - self.T @ (self.T.T @ X)

    def null_project(self, X) -> np.ndarray:
        r"""Π_{N'} X: the projection onto null(H̃) ∩ T̂^⊥ (0 when rigid).

        With P̂ = I − T̂T̂ᵀ, N0 = null(H̃) ∩ {u_0 = 0} and its (filter) projector Π0,
        N' = P̂N0 and :math:`\Pi_{N'} = \hat P[\Pi_0 y + Q(I - G)^{-1}\hat T^{\mathsf T}\Pi_0 y]`,
        y = P̂X, Q = Π0 T̂, G = T̂ᵀQ (the Gram correction of the non-orthonormal P̂N0)."""
        if not self.floppy:
            return np.zeros_like(X)
        Q, IG = self._corrections()
        y = self.translation_free(X)
        p = self.null0(y)
        if self.T.shape[1]:
            p = p + Q @ (IG @ (self.T.T @ p))
        return self.translation_free(p)

    def range_project(self, X) -> np.ndarray:
        """X minus its components on null(H̃) (translations and further zero modes)."""
        X = self.translation_free(X)
        if self.floppy:
            X = X - self.null_project(X)
        return X

    def _pin(self, B):
        B = np.array(B, dtype=float, copy=True)
        if len(self.pinned):
            B[self.pinned] = 0.0
        return B

    def pinned_solve(self, B) -> tuple[np.ndarray, float]:
        """Hc x = B (refined) for B (n, k) consistent with Hc; returns (x, relative residual).
        Pinned rows of B are ignored and x vanishes there."""
        B = self._pin(B)
        if self.floppy:
            B = B - self.null0(B)
        x = self._fsolve(B)
        nb = max(float(np.linalg.norm(B)), 1e-300)
        r = B - self.Hc @ x
        prev = float(np.linalg.norm(r))
        for _ in range(30):
            if prev <= self.rtol * nb:
                break
            x_new = x + self._fsolve(r)
            r_new = B - self.Hc @ x_new
            nr = float(np.linalg.norm(r_new))
            if nr >= 0.5 * prev:
                if nr < prev:
                    x, prev = x_new, nr
                break
            x, r, prev = x_new, r_new, nr
        if len(self.pinned):
            x[self.pinned] = 0.0
        return x, prev / nb

    def hplus(self, B) -> np.ndarray:
        """H̃⁺ B for B (n, k) in the range of H̃ (translation-free, no null component),
        refined to ``rtol``."""
        x, _ = self.pinned_solve(B)
        return self.range_project(x)

    def shift_invert(self, B) -> np.ndarray:
        """(H̃ + shift)⁻¹ B on the range of H̃, from one pinned solve (no refinement): a
        rational Krylov direction with its pole at −shift (|shift| = τ, next to 0).

        H̃ times the result lies in span(B, result) up to O(τ) on the pinned rows, so the
        reduction's residual stays in the span of its next polynomial block."""
        x = self._fsolve(self._pin(B))
        if len(self.pinned):
            x[self.pinned] = 0.0
        return self.range_project(x)


def build_frame(ev, mesh, friction, factorizer, *, zero_tol, reuse=None) -> Frame:
    """The :class:`Frame` of the state ``mesh`` with evaluation ``ev`` (order 2, mixed).

    Parameters
    ----------
    ev : Evaluation
    mesh : PolygonMesh
    friction : float or ndarray (V,)
    factorizer : Factorizer
        Used for a new factorization (its symbolic analysis is reused when it has one).
    zero_tol : float
    reuse : PinnedSolve, optional
        The pinned factorization and mode count of the unscaled H (a relaxation's final check);
        used as it is when the friction is a scalar.
    """
    n = 2 * mesh.n_vertices
    zdof = friction_per_dof(friction, mesh.n_vertices)
    d = 1.0 / np.sqrt(zdof)
    pinned = fixed_dofs(mesh)
    clamped = np.zeros(0, dtype=np.int64) if mesh.periodic else pinned
    scalar = np.ndim(friction) == 0
    zeta = float(friction) if scalar else 1.0
    H = ev.hessian
    h_scale = linalg.eigenvalue_scale(H, ev.d2E_de2, mesh.n_vertices,
                                      float(np.mean(mesh.edge_lengths())))
    if scalar:
        Ht = H * (1.0 / zeta)
    else:
        Ht = linalg.scaled(H, d)
    Ht = sp.csr_matrix(Ht)
    if len(clamped):
        Ht = linalg.constrain(Ht, clamped, h_scale / zeta)
    Xi = np.array(ev.xi, dtype=float) * d[:, None]
    if len(clamped):
        Xi[clamped] = 0.0
    T = translations(zdof) if mesh.periodic else np.zeros((n, 0))
    if scalar and reuse is not None:
        mc = reuse.modes
        scale = reuse.scale
        factor, fscale = mc.factor, zeta
        Hc = linalg.constrain(Ht, pinned, scale / zeta)
        tau, shift = mc.tau / zeta, mc.shift / zeta
        n_zero, n_neg = mc.n_zero, mc.n_negative
    else:
        if scalar:
            scale = h_scale
            Hc0 = linalg.constrain(H, pinned, scale)
            mc = linalg.count_modes(Hc0, zero_tol, factorizer, scale=scale)
            Hc = linalg.constrain(Ht, pinned, scale / zeta)
            factor, fscale = mc.factor, zeta
            tau, shift = mc.tau / zeta, mc.shift / zeta
        else:
            scale = h_scale * float(np.mean(d * d))
            Hc = linalg.constrain(Ht, pinned, scale)
            mc = linalg.count_modes(Hc, zero_tol, factorizer, scale=scale)
            factor, fscale = mc.factor, 1.0
            tau, shift = mc.tau, mc.shift
        n_zero, n_neg = mc.n_zero, mc.n_negative
    return Frame(H=Ht, Hc=Hc, Xi=Xi, d=d, T=T, pinned=pinned, clamped=clamped, factor=factor,
                 fscale=fscale, tau=tau, shift=shift, n_zero=n_zero, n_negative=n_neg)
