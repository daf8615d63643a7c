import numpy as np
import pytest
import scipy.sparse as sp

import polymech as pm
from polymech import linalg as solvers
from polymech.assembly import free_dofs
from polymech.response import schur_moduli

BACKENDS = solvers.available_backends()


def _hessian(p0, r, nx=4, ny=4):
    mesh = pm.generate.hexagonal(nx, ny)
    model = pm.Model.vertex_model(mesh, p0, r)
    res = pm.relax(model, mesh)
    ev = model.evaluate(res.mesh)
    fr = free_dofs(res.mesh)
    return model, res.mesh, ev.hessian[fr][:, fr].tocsr(), ev.xi[fr]


@pytest.mark.parametrize("backend", BACKENDS)
def test_inertia_counts_match_dense_eigenvalues(backend):
    rng = np.random.default_rng(0)
    n = 120
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    lam = np.concatenate([[-2.0, -1e-3], np.zeros(17), rng.uniform(0.1, 3.0, n - 19)])
    A = sp.csr_matrix((Q * lam) @ Q.T)
    mc = solvers.count_modes(A, zero_tol=1e-8, backend=backend)
    assert mc.n_negative == 2
    assert mc.n_zero == 17


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("p0", [3.0, 4.2])
def test_backends_agree_with_dense_pseudo_inverse(backend, p0):
    model, mesh, H, Xi = _hessian(p0, 0.3)
    Hd = H.toarray()
    w, V = np.linalg.eigh(Hd)
    keep = np.abs(w) > 1e-8 * np.abs(w).max()
    Hplus = (V[:, keep] / w[keep]) @ V[:, keep].T
    ref = Hplus @ Xi
    mc = solvers.count_modes(H, 1e-8, backend)
    assert mc.n_zero == int((~keep).sum())
    X, rep = solvers.pinv_solve(H, Xi, mc.factor, mc.tau, singular=mc.n_zero > 0)
    np.testing.assert_allclose(Xi.T @ X, Xi.T @ ref, rtol=1e-9, atol=1e-12)
    # the solution has no null-space component (minimal norm, like the pseudo-inverse)
    null = V[:, ~keep]
    if null.size:
        assert np.abs(null.T @ X).max() < 1e-6 * np.abs(X).max()
    np.testing.assert_allclose(X, ref, atol=1e-7 * np.abs(ref).max())


def test_noise_in_the_null_space_is_measured_and_dropped():
    model, mesh, H, Xi = _hessian(4.2, 0.3)
    Hd = H.toarray()
    w, V = np.linalg.eigh(Hd)
    null = V[:, np.abs(w) < 1e-8]
    assert null.shape[1] > 10
    noise = 1e-4 * np.linalg.norm(Xi) * null[:, :1] @ np.ones((1, 3)) / np.sqrt(3)
    mc = solvers.count_modes(H, 1e-8, "auto")
    X0, _ = solvers.pinv_solve(H, Xi, mc.factor, mc.tau)
    X1, rep = solvers.pinv_solve(H, Xi + noise, mc.factor, mc.tau)
    np.testing.assert_allclose(rep.null_fraction, 1e-4 / np.sqrt(3), rtol=1e-3)
    # 1e-4 of noise leaves less than 1e-6 in the solution
    np.testing.assert_allclose(X1, X0, atol=1e-6 * np.abs(X0).max())


def test_schur_moduli_agree_across_backends():
    mesh = pm.generate.voronoi(30, seed=11)
    model = pm.Model.vertex_model(mesh, 3.0, 0.5)
    state = mesh  # not a minimum: compare the algebra only
    out = [schur_moduli(model, state, solver=b, force_tol=np.inf) for b in BACKENDS]
    for o in out[1:]:
        np.testing.assert_allclose(o.relaxed.C, out[0].relaxed.C, rtol=1e-9, atol=1e-12)
        assert o.n_negative_modes == out[0].n_negative_modes


def test_unknown_backend_is_a_clear_error():
    with pytest.raises(pm.ParameterError, match="unknown solver"):
        solvers.resolve_backend("magic")


@pytest.mark.parametrize("backend", [b for b in BACKENDS if b != "dense"])
def test_shifted_factorization_equals_the_shifted_matrix(backend):
    """factorize(H, shift=c) is the factorization of H + c·I (PARDISO shifts the upper
    triangle it extracts; the others add the diagonal), its inertia counts those of the
    shifted matrix, and PARDISO reuses one analysis for every shift of one pattern."""
    mesh = pm.generate.voronoi(60, seed=3)
    model = pm.Model.vertex_model(mesh, 3.7, 1.0)
    H = model.evaluate(mesh, order=2, mixed=False).hessian
    n = H.shape[0]
    rng = np.random.default_rng(0)
    b = rng.standard_normal(n)
    fz = solvers.Factorizer(backend)
    w = np.linalg.eigvalsh(H.toarray())
    mid = -0.5 * (w[n // 3] + w[n // 3 + 1])  # a third of the modes negative, none zero
    for c in (0.5, 1e-3, mid):
        F = fz.factorize(H, shift=c)
        A = (H + c * sp.identity(n)).toarray()
        x = F.solve(b)
        assert np.abs(A @ x - b).max() < 1e-8 * np.abs(A).max() * np.abs(x).max()
        if F.inertia is not None:
            assert F.inertia[1] == int((w + c < 0).sum())
    if backend == "pardiso":
        assert fz.n_analyses == 1 and fz.n_factorizations == 3


def test_upper_triangle_is_the_assembled_form_and_equals_the_full_matrix():
    """The assembly's upper triangle (Evaluation.hessian_upper) is exactly the upper part
    of the full Hessian built from it; SymmetricUpper products, constraint and
    factorization equal those of the full matrix."""
    mesh = pm.generate.voronoi(80, seed=5)
    model = pm.Model.vertex_model(mesh, 3.6, 0.7)
    ev = model.evaluate(mesh)
    H, U = ev.hessian, ev.hessian_upper
    np.testing.assert_array_equal(sp.triu(H).toarray(), U.toarray())
    np.testing.assert_array_equal(H.toarray(), H.toarray().T)
    S = solvers.SymmetricUpper(U)
    x = np.random.default_rng(1).standard_normal((H.shape[0], 2))
    np.testing.assert_allclose(S @ x, H @ x, rtol=1e-13, atol=1e-12)
    np.testing.assert_array_equal(S.toarray(), H.toarray())
    Sc = solvers.constrain(S, [0, 1], 2.5)
    Hc = solvers.constrain(H, [0, 1], 2.5)
    np.testing.assert_array_equal(Sc.toarray(), Hc.toarray())
    for backend in [b for b in BACKENDS if b != "dense"]:
        F = solvers.Factorizer(backend).factorize(Sc, shift=0.1)
        y = F.solve(x[:, 0])
        A = Hc.toarray() + 0.1 * np.eye(H.shape[0])
        assert np.abs(A @ y - x[:, 0]).max() < 1e-9 * np.abs(A).max() * np.abs(y).max()


@pytest.mark.skipif("pardiso" not in solvers.available_backends(), reason="no MKL PARDISO")
def test_weighted_matching_is_on_for_saddle_point_systems_only():
    """The Hessians are factorized without PARDISO's weighted matching (half the analysis);
    a saddle-point matrix [[A, B], [Bᵀ, 0]] needs it: with it the inertia is exact and no pivot
    is perturbed (without it, here, 173 of 380 were). The rheology's real form asks for it."""
    from polymech.response.rheology_exact import _RealForm

    n, m = 200, 180
    A = sp.random(n, n, density=0.02, random_state=1)
    A = A @ A.T + sp.eye(n)
    B = sp.random(n, m, density=0.03, random_state=2) + sp.eye(n, m)
    K = sp.bmat([[A, B], [B.T, None]]).tocsr()
    w = np.linalg.eigvalsh(K.toarray())
    F = solvers.Factorizer("pardiso", matching=True).factorize(K)
    assert F.inertia == (int((w > 0).sum()), int((w < 0).sum())) == (n, m)
    assert F.perturbed == 0
    x = F.solve(np.ones(n + m))
    assert np.abs(K @ x - 1.0).max() < 1e-10
    assert not solvers.Factorizer("pardiso").matching
    H = sp.identity(4, format="csr")
    for swap in (False, True):
        assert _RealForm(H, np.ones(4), swap).factorizer.matching
