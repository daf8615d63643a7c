"""Central finite differences confirm every analytic derivative, on disordered meshes with random
per-cell parameters, non-zero line tension and a tilted box."""

import numpy as np
import pytest

import polymech as pm
from polymech.box import deformation_gradient
from conftest import random_model

H_FD = 1e-5


def _state(mesh, u=None, e=None):
    F = deformation_gradient(np.zeros(3) if e is None else e)
    v = mesh.vertices @ F.T + (0 if u is None else u.reshape(-1, 2))
    return mesh.with_geometry(v, mesh.box @ F.T)


def _rel(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


def _fd_hessian(mesh, model):
    """Central differences of the analytic gradient, (2V, 2V)."""
    n = 2 * mesh.n_vertices
    Hfd = np.empty((n, n))
    for i in range(n):
        d = np.zeros(n)
        d[i] = H_FD
        gp = model.evaluate(_state(mesh, u=d), order=1, mixed=False).gradient.ravel()
        gm = model.evaluate(_state(mesh, u=-d), order=1, mixed=False).gradient.ravel()
        Hfd[:, i] = (gp - gm) / (2 * H_FD)
    return Hfd


@pytest.fixture(params=[0, 1])
def setup(request, disordered):
    model = random_model(disordered, seed=request.param)
    return disordered, model, model.evaluate(disordered)


def test_gradient(setup):
    mesh, model, ev = setup
    n = 2 * mesh.n_vertices
    g = np.empty(n)
    for i in range(n):
        d = np.zeros(n)
        d[i] = H_FD
        g[i] = (model.energy(_state(mesh, u=d)) - model.energy(_state(mesh, u=-d))) / (2 * H_FD)
    assert _rel(g, ev.gradient.ravel()) < 1e-6


def test_hessian_and_symmetry(setup):
    mesh, model, ev = setup
    H = ev.hessian.toarray()
    np.testing.assert_array_equal(H, H.T)
    Hfd = _fd_hessian(mesh, model)
    assert _rel(Hfd, H) < 1e-6


@pytest.mark.parametrize("shape", [(2, 1), (2, 2)])
def test_hessian_where_a_cell_visits_a_vertex_twice(shape):
    """hexagonal(2, 1): each cell's corners repeat vertices across the periodic box, so
    off-diagonal entries of a local block land on diagonal DOF pairs (scattered twice from
    the packed upper triangle); the Hessian, its diagonal (FIRE's masses) and Ξ must still
    be the finite-difference ones, and H exactly symmetric."""
    mesh = pm.generate.hexagonal(*shape)
    rng = np.random.default_rng(1)
    mesh = mesh.with_geometry(mesh.vertices + 0.05 * rng.standard_normal(mesh.vertices.shape))
    model = pm.Model.vertex_model(mesh, 3.7, 0.5)
    ev = model.evaluate(mesh)
    H = ev.hessian.toarray()
    np.testing.assert_array_equal(H, H.T)
    Hfd = _fd_hessian(mesh, model)
    assert _rel(Hfd, H) < 1e-6
    diag, d2E = model.assembler.diagonal(mesh.corner_positions())
    np.testing.assert_allclose(diag, np.diag(H), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(d2E, ev.d2E_de2, rtol=1e-12, atol=1e-13)


def test_mixed_derivative_xi(setup):
    mesh, model, ev = setup
    Xi = np.empty_like(ev.xi)
    for k in range(3):
        e = np.zeros(3)
        e[k] = H_FD
        gp = model.evaluate(_state(mesh, e=e), order=1, mixed=False).gradient.ravel()
        gm = model.evaluate(_state(mesh, e=-e), order=1, mixed=False).gradient.ravel()
        Xi[:, k] = (gp - gm) / (2 * H_FD)
    assert _rel(Xi, ev.xi) < 1e-6


def test_strain_derivatives(setup):
    mesh, model, ev = setup
    h = 1e-4
    E = lambda e: model.energy(_state(mesh, e=np.asarray(e, dtype=float)))  # noqa: E731
    I3 = np.eye(3)
    dE = np.array([(E(h * I3[k]) - E(-h * I3[k])) / (2 * h) for k in range(3)])
    assert _rel(dE, ev.dE_de) < 1e-6
    d2 = np.empty((3, 3))
    for a in range(3):
        for b in range(3):
            ea, eb = h * I3[a], h * I3[b]
            d2[a, b] = (E(ea + eb) - E(ea - eb) - E(eb - ea) + E(-ea - eb)) / (4 * h * h)
    assert _rel(d2, ev.d2E_de2) < 1e-6


def test_open_patch_derivatives():
    """The same kernels on an open mesh (no box, boundary edges with one cell)."""
    hexm = pm.generate.hexagonal(4, 4)
    cells = [hexm.corner_positions()[hexm.offsets[c]:hexm.offsets[c + 1]] for c in range(6)]
    patch = pm.PolygonMesh.from_polygons(cells).validate()
    rng = np.random.default_rng(5)
    patch = patch.with_geometry(patch.vertices + 0.05 * rng.standard_normal(patch.vertices.shape))
    model = random_model(patch, seed=4)
    ev = model.evaluate(patch)
    n = 2 * patch.n_vertices
    Hfd = np.empty((n, n))
    for i in range(n):
        d = np.zeros(n)
        d[i] = H_FD
        gp = model.evaluate(patch.with_geometry(patch.vertices + d.reshape(-1, 2)), order=1,
                            mixed=False).gradient.ravel()
        gm = model.evaluate(patch.with_geometry(patch.vertices - d.reshape(-1, 2)), order=1,
                            mixed=False).gradient.ravel()
        Hfd[:, i] = (gp - gm) / (2 * H_FD)
    assert _rel(Hfd, ev.hessian.toarray()) < 1e-6


def test_energy_invariant_under_translation_and_rotation(disordered):
    model = random_model(disordered, seed=2)
    E0 = model.energy(disordered)
    t = np.array([123.4, -56.7])
    moved = disordered.with_geometry(disordered.vertices + t)
    np.testing.assert_allclose(model.energy(moved), E0, rtol=1e-12)
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s], [s, c]])
    rot = disordered.with_geometry(disordered.vertices @ R.T, disordered.box @ R.T)
    np.testing.assert_allclose(model.energy(rot), E0, rtol=1e-12)
    # gradient rotates, Hessian is conjugated
    g0 = model.evaluate(disordered).gradient
    g1 = model.evaluate(rot).gradient
    np.testing.assert_allclose(g1, g0 @ R.T, atol=1e-11 * np.abs(g0).max())
    ev = model.evaluate(disordered)
    # total force vanishes (translation invariance) and Xi is orthogonal to translations
    np.testing.assert_allclose(ev.gradient.sum(axis=0), 0, atol=1e-11)
    np.testing.assert_allclose(ev.xi.reshape(-1, 2, 3).sum(axis=0), 0, atol=1e-10)


def test_energy_change_is_accurate(disordered):
    model = random_model(disordered, seed=3)
    Y = disordered.corner_positions()
    rng = np.random.default_rng(0)
    asm = model.assembler
    for scale in (1e-2, 1e-5):
        dY = scale * rng.standard_normal(Y.shape)
        np.testing.assert_allclose(asm.energy_change(Y, dY), asm.energy(Y + dY) - asm.energy(Y),
                                   rtol=1e-6)
    # far below the rounding of E itself, the change is still exact to first order
    dY = 1e-12 * rng.standard_normal(Y.shape)
    g = model.evaluate(disordered, order=1, mixed=False)
    # first-order prediction from the per-corner displacement of each vertex copy is not a
    # vertex field here, so compare with a vertex displacement instead
    du = 1e-12 * rng.standard_normal(disordered.vertices.shape)
    dY = du[disordered.indices]
    pred = float((g.gradient * du).sum())
    np.testing.assert_allclose(asm.energy_change(Y, dY), pred, rtol=1e-6)


def test_large_coordinates_do_not_lose_digits(disordered):
    model = random_model(disordered, seed=1)
    far = disordered.with_geometry(disordered.vertices + 1e6)
    a = model.evaluate(disordered)
    b = model.evaluate(far)
    assert _rel(b.hessian.toarray(), a.hessian.toarray()) < 1e-8
    assert _rel(b.xi, a.xi) < 1e-8
    assert _rel(b.d2E_de2, a.d2E_de2) < 1e-8


@pytest.mark.parametrize("m", [2, 3, 6, 9])
def test_local_products_from_the_factors_equal_the_dense_blocks(m):
    """Local.matvec (h V per element: Ξ's and ∂²E/∂e²'s columns) and Local.diagonal (FIRE's
    masses) are computed from the terms' factors, never from the packed blocks: rank-one
    factors of both signs, side factors, the band template ∂²A, a general template and dense
    blocks, against the unpacked blocks of Local.full()."""
    from polymech.energy.base import Local
    from polymech.geometry import area_hessian

    rng = np.random.default_rng(m)
    n, M = 11, 2 * m
    loc = Local(n, m, 2)
    loc.add_rank1(rng.normal(size=n), rng.normal(size=(n, m, 2)))
    loc.add_rank1(np.abs(rng.normal(size=n)), rng.normal(size=(n, m, 2)))
    loc.add_sides(rng.normal(size=(n, m)), rng.normal(size=(n, m, 2)))
    if m >= 3:
        loc.add_template(rng.normal(size=n), area_hessian(m))
    J = rng.normal(size=(M, M))
    loc.add_template(rng.normal(size=n), J + J.T)
    h = rng.normal(size=(n, M, M))
    loc.add_dense((h + h.transpose(0, 2, 1)).reshape(n, m, 2, m, 2))
    V = rng.normal(size=(M, 3, n))
    F = loc.full()  # (2m, 2m, n)
    ref = np.einsum("IJn,Jkn->Ikn", F, V)
    np.testing.assert_allclose(loc.matvec(V), ref, rtol=0, atol=1e-13 * np.abs(ref).max())
    np.testing.assert_allclose(loc.diagonal(), np.einsum("IIn->In", F), rtol=0,
                               atol=1e-13 * np.abs(F).max())
