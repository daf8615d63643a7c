r"""The exact route: one sparse complex solve (H + iωZ) X = Ξ per frequency.

PARDISO through pypardiso is real only, so the complex symmetric system is solved in its
real equivalent form of order 2n,

.. math::

    \begin{pmatrix} H & -W \\ -W & -H \end{pmatrix}
    \begin{pmatrix} x \\ y \end{pmatrix} = \begin{pmatrix} b_r \\ -b_i \end{pmatrix},
    \qquad W = \omega Z,\quad X = x + i y,

symmetric indefinite (eigenvalues ±√(λ² + ω²ζ²) for a uniform ζ), which is what PARDISO's
mtype −2 (Bunch–Kaufman pivoting, weighted matching) is made for. Its pattern is the same at
every frequency, so one symbolic analysis serves all of them (:class:`polymech.linalg.Factorizer`).
SciPy's complex SuperLU on the order-n matrix is the alternative (``solver="superlu"``: no
MKL needed, no analysis reuse; slower here, see ``benchmarks/bench_rheology.py``), and
``"dense"`` a LAPACK complex solve for small systems. Every solve is refined until its
relative residual stops shrinking; where PARDISO's static pivoting (perturbed pivots instead of
delayed ones) leaves a residual above 1e-12 — seen on floppy states near ωζ ~ the scale of H —
that frequency is redone with SuperLU (the solver name then says how many).

Nothing is pinned: for ω > 0 the full matrix H + iωZ is regular (the translations and any
further zero mode get eigenvalue iωζ), and pinning a vertex would hold it against the affine
flow (:mod:`polymech.response.rheology_frame`). On an open patch the clamped boundary rows
are replaced by a positive diagonal.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .. import linalg
from ..errors import ParameterError

#: the exact route's solver names
EXACT_SOLVERS = ("pardiso", "superlu", "dense")
#: a PARDISO solve whose refined relative residual stays above this is redone by SuperLU
FALLBACK_RTOL = 1e-12


@dataclass
class ExactReport:
    """Diagnostics of :func:`exact_response`.

    Attributes
    ----------
    residual : ndarray (n_omega,)
        ‖Ξ − (H + iωZ)X‖_F / ‖Ξ‖_F after refinement.
    refinements : ndarray (n_omega,)
        Refinement steps per frequency.
    solver : str
    n_factorizations : int
    seconds : float
    """

    residual: np.ndarray
    refinements: np.ndarray
    solver: str
    n_factorizations: int
    seconds: float


def exact_solver(name) -> str:
    """The backend of the exact route for a ``solver`` name (``auto``: PARDISO where present,
    else SuperLU)."""
    if name in (None, "auto", "direct"):
        return "pardiso" if "pardiso" in linalg.available_backends() else "superlu"
    if name not in EXACT_SOLVERS:
        raise ParameterError(f"the exact route solves with {', '.join(EXACT_SOLVERS)} "
                             f"(got solver '{name}')")
    if name == "pardiso" and "pardiso" not in linalg.available_backends():
        raise ParameterError("solver 'pardiso' is not available on this machine")
    return name


class _RealForm:
    """One of the two real forms of order 2n with a fixed pattern, data = data_H + ω data_Z.

    ``swap=False``: [[H, −W], [−W, −H]] (x, y) = (b_r, −b_i), for ωζ below the scale of H;
    ``swap=True``: [[W, −H], [−H, −W]] (y, x) = (−b_r, −b_i), whose diagonal ±W dominates at
    high frequency (the first form's diagonal blocks H are then negligible, and singular in a
    floppy state, which defeats PARDISO's pivoting; the second has no small diagonal).
    """

    def __init__(self, H, zdof, swap):
        H = sp.coo_matrix(H)
        n = H.shape[0]
        i = np.arange(n)
        m = len(H.data)
        if not swap:
            rows = np.concatenate([H.row, H.row + n, i, i + n])
            cols = np.concatenate([H.col, H.col + n, i + n, i])
            dH = np.concatenate([H.data, -H.data, np.zeros(2 * n)])
            dZ = np.concatenate([np.zeros(2 * m), -zdof, -zdof])
        else:
            rows = np.concatenate([H.row, H.row + n, i, i + n])
            cols = np.concatenate([H.col + n, H.col, i, i + n])
            dH = np.concatenate([-H.data, -H.data, np.zeros(2 * n)])
            dZ = np.concatenate([np.zeros(2 * m), zdof, -zdof])
        idx = sp.csr_matrix((np.arange(1, len(rows) + 1, dtype=float), (rows, cols)),
                            shape=(2 * n, 2 * n))
        perm = idx.data.astype(np.int64) - 1
        self.indices, self.indptr = idx.indices, idx.indptr
        self.dH, self.dZ = dH[perm], dZ[perm]
        self.n = n
        self.swap = swap
        self.factorizer = linalg.Factorizer("pardiso", matching=True)  # a saddle-point form

    def matrix(self, omega):
        """The form at frequency ω (CSR, (2n, 2n))."""
        K = sp.csr_matrix((self.dH + omega * self.dZ, self.indices, self.indptr),
                          shape=(2 * self.n, 2 * self.n))
        K.has_sorted_indices = True
        return K

    def solver(self, omega):
        """A function R ↦ (H + iωZ)⁻¹R (complex (n, k)) from one factorization of the form."""
        F = self.factorizer.factorize(self.matrix(omega))
        n = self.n
        if not self.swap:
            def solve(R):
                S = F.solve(np.vstack([R.real, -R.imag]))
                return S[:n] + 1j * S[n:]
        else:
            def solve(R):
                S = F.solve(np.vstack([-R.real, -R.imag]))
                return S[n:] + 1j * S[:n]
        return solve


def exact_response(H, Xi, zdof, omega, solver="auto", rtol=1e-14, max_refine=5):
    """X(ω) = (H + iωZ)⁻¹ Ξ and the products ΞᵀX(ω) for every ω.

    Parameters
    ----------
    H : sparse (n, n)
        Symmetric (clamped DOFs already replaced by a positive diagonal).
    Xi : ndarray (n, 3)
        Zero on clamped DOFs.
    zdof : ndarray (n,)
        Friction per DOF (> 0).
    omega : ndarray (m,)
        Positive frequencies.
    solver : {"auto", "pardiso", "superlu", "dense"}

    Returns
    -------
    P : complex ndarray (m, 3, 3)
        Ξᵀ (H + iωZ)⁻¹ Ξ.
    L : ndarray (m, 3, 3)
        ω Re(XᴴZX), X = (H + iωZ)⁻¹Ξ: symmetric positive semi-definite, equal to −Im P (its
        symmetric part) — the dissipation, as a sum of squares (dᵀLd ≥ 0 to the last bit).
    report : ExactReport
    """
    t0 = time.perf_counter()
    backend = exact_solver(solver)
    H = sp.csr_matrix(H)
    Xi = np.asarray(Xi, dtype=float)
    nb = max(float(np.linalg.norm(Xi)), 1e-300)
    P = np.zeros((len(omega), 3, 3), dtype=complex)
    L = np.zeros((len(omega), 3, 3))
    res = np.zeros(len(omega))
    refs = np.zeros(len(omega), dtype=np.int64)
    nf = 0
    forms = {}
    h_scale = linalg.diag_scale(H)
    Z = sp.diags(zdof)
    Hd = H.toarray() if backend == "dense" else None
    n_fallback = 0
    for j, w in enumerate(omega):
        A = H + 1j * w * Z
        if backend == "pardiso":
            swap = bool(w * float(np.mean(zdof)) > h_scale)
            if swap not in forms:
                forms[swap] = _RealForm(H, zdof, swap)
            solve = forms[swap].solver(w)
        elif backend == "superlu":
            solve = _superlu(A)
        else:
            solve = _dense(Hd + 1j * w * np.diag(zdof))
        nf += 1
        X, prev, k = _refined(A, Xi, solve, rtol, max_refine)
        if backend == "pardiso" and prev > FALLBACK_RTOL * nb:
            # PARDISO's static pivoting can stall on the real form of a floppy H near
            # ωζ ~ the scale of H: SciPy's complex LU with partial pivoting then
            n_fallback += 1
            nf += 1
            X2, prev2, k2 = _refined(A, Xi, _superlu(A), rtol, max_refine)
            if prev2 < prev:
                X, prev, k = X2, prev2, k2
        res[j] = prev / nb
        refs[j] = k
        P[j] = Xi.T @ X
        L[j] = w * np.real(X.conj().T @ (zdof[:, None] * X))
    for form in forms.values():
        form.factorizer.close()
    name = backend if not n_fallback else f"{backend}+superlu({n_fallback})"
    return P, L, ExactReport(res, refs, name, nf, time.perf_counter() - t0)


def _superlu(A):
    # A = H + iωZ is complex symmetric with a positive definite imaginary part, for which
    # elimination without pivoting is stable: symmetric mode, diagonal pivots, the fill of a
    # symmetric ordering
    import scipy.sparse.linalg as spla  # on use: it costs 0.13 s of every CLI start-up

    lu = spla.splu(sp.csc_matrix(A), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                   options=dict(SymmetricMode=True))
    return lambda R: lu.solve(np.asarray(R, dtype=complex))


def _dense(Ad):
    return lambda R: np.linalg.solve(Ad, R)


def _refined(A, B, solve, rtol, max_refine):
    """X = A⁻¹B refined while the residual shrinks; returns (X, ‖B − AX‖_F, steps)."""
    nb = max(float(np.linalg.norm(B)), 1e-300)
    X = solve(B.astype(complex))
    R = B - A @ X
    prev = float(np.linalg.norm(R))
    k = 0
    while k < max_refine and prev > rtol * nb:
        Xn = X + solve(R)
        Rn = B - A @ Xn
        nr = float(np.linalg.norm(Rn))
        if nr >= prev:
            break
        X, R, prev = Xn, Rn, nr
        k += 1
    return X, prev, k
