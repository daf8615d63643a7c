"""Preconditioned Krylov solves (MINRES / CG with smoothed-aggregation AMG): no factorization,
light on memory, for rigid states; floppy states are detected and reported."""

from __future__ import annotations

import time
import warnings

import numpy as np
import scipy.sparse as sp

from ..tolerances import ITERATIVE_RTOL, ZERO_TOL
from .pinv import SolveReport
from .sparse import add_diagonal, diag_scale


def iterative_solve(H, B, method="minres", rtol=ITERATIVE_RTOL, maxiter=5000, zero_tol=ZERO_TOL):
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
    are flagged by :func:`polymech.response.schur.schur_moduli`.
    """
    import pyamg
    import scipy.sparse.linalg as spla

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
    # zero modes seen (a null-space residual): a Krylov solve cannot tell them from soft modes
    # below τ, which it amplifies instead of filtering
    return X, SolveReport(f"iterative/{used}+amg", nullf, res, its, used, bool(ok),
                          setup_seconds=setup, note=note, floppy=floppy or bool(note),
                          lowest_eigenvalue=lam_min)
