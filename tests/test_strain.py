"""The seed's finite-strain protocol against the Schur complement, and the solver choices."""

import numpy as np
import pytest

import polymech as pm
from polymech import linalg as solvers
from polymech.response import finite_strain_moduli


@pytest.fixture(scope="module")
def disordered_state():
    """A disordered ground state: a 6×6 lattice with random per-cell A0, Γ, P0 (incompatible)."""
    mesh = pm.generate.hexagonal(6, 6)
    rng = np.random.default_rng(1)
    C = mesh.n_cells
    model = pm.Model(mesh, [pm.AreaElasticity(1.0, rng.uniform(0.6, 1.4, C)),
                            pm.PerimeterElasticity(rng.uniform(0.3, 1.0, C),
                                                   rng.uniform(2.8, 3.4, C))])
    res = pm.compute_moduli(model, mesh)
    assert res.status == "ok"
    # really disordered: the cells differ
    assert np.ptp(res.mesh.cell_areas()) > 0.2
    return model, res


def _order(eps, err):
    return np.polyfit(np.log(eps), np.log(err), 1)[0]


@pytest.mark.parametrize("scheme, order, eps", [
    ("one-sided", 1.0, np.array([1e-3, 3e-4, 1e-4, 3e-5])),
    ("central", 2.0, np.array([1e-2, 5e-3, 2.5e-3, 1.25e-3])),
])
def test_finite_strain_converges_to_schur_at_its_order(disordered_state, scheme, order, eps):
    model, ref = disordered_state
    errs = {k: [] for k in ("G", "K", "Y", "nu", "G_xy")}
    for e in eps:
        fs = finite_strain_moduli(model, ref.mesh, eps=e, scheme=scheme)
        assert fs.status == "ok", fs.message
        for k in errs:
            errs[k].append(abs(getattr(fs.relaxed, k) - getattr(ref.relaxed, k)))
    for k, err in errs.items():
        assert abs(_order(eps, np.array(err)) - order) < 0.15, (k, err)


def test_affine_finite_strain_matches_affine_schur(disordered_state):
    model, ref = disordered_state
    fs = finite_strain_moduli(model, ref.mesh, eps=1e-4, scheme="central")
    for k in ("G", "K", "Y", "nu", "G_xy"):
        assert abs(getattr(fs.affine, k) - getattr(ref.affine, k)) < 1e-6 * abs(ref.affine.K)


def test_nonaffine_fields_agree_line_by_line(disordered_state):
    model, ref = disordered_state
    fs = finite_strain_moduli(model, ref.mesh, eps=1e-4, scheme="central")
    for k in ("shear", "bulk", "uniaxial", "xy", "xx", "yy"):
        a, b = fs.fields[k], ref.fields[k]
        assert np.abs(a - b).max() < 1e-5 * np.abs(b).max() + 1e-12, k


def test_seed_protocol_errors_on_the_hexagonal_mesh():
    """One-sided ε = 1e-3 is off by −5.0e-4 (G) and −1.2e-4 (K) relative, ±ε by 7e-7 — the
    numbers the seed's own tool (Surface Evolver) gives for p0 = 3, r = 0.1."""
    mesh = pm.generate.hexagonal(2, 2)
    model = pm.Model.vertex_model(mesh, 3.0, 0.1)
    ref = pm.compute_moduli(model, mesh)
    one = finite_strain_moduli(model, ref.mesh, eps=1e-3)
    cen = finite_strain_moduli(model, ref.mesh, eps=1e-3, scheme="central")
    rel = lambda a, b: (a - b) / b  # noqa: E731
    assert rel(one.relaxed.G, ref.relaxed.G) == pytest.approx(-5.0e-4, rel=0.02)
    assert rel(one.relaxed.K, ref.relaxed.K) == pytest.approx(-1.24e-4, rel=0.02)
    assert abs(rel(cen.relaxed.G, ref.relaxed.G)) < 1e-6
    assert abs(rel(cen.relaxed.K, ref.relaxed.K)) < 1e-6


def test_compatible_regime_strain_stiffening():
    """Schur gives G = 0; finite strain tends to 0 as ε → 0 and is > 0 at finite ε."""
    mesh = pm.generate.hexagonal(4, 4)
    model = pm.Model.vertex_model(mesh, 3.9, 0.1)
    ref = pm.compute_moduli(model, mesh)
    assert ref.status == "ok" and abs(ref.relaxed.G_xy) < 1e-10
    vals = []
    for e in (2e-2, 1e-2, 5e-3):
        fs = finite_strain_moduli(model, ref.mesh, eps=e, scheme="central")
        vals.append(fs.relaxed.G_xy)
    assert vals[0] > vals[1] > vals[2] > 0  # stiffening: grows with ε ...
    assert abs(_order(np.array([2e-2, 1e-2, 5e-3]), np.array(vals)) - 2) < 0.3  # ... as ε²
    assert vals[2] < 1e-4


@pytest.mark.parametrize("solver, tol", [
    *[(b, 1e-9) for b in solvers.available_backends()],
    ("minres", 1e-7), ("cg", 1e-7),
])
def test_every_solver_agrees_with_the_default(disordered_state, solver, tol):
    model, ref = disordered_state
    res = pm.schur_moduli(model, ref.mesh, solver=solver, iterative_rtol=1e-10)
    assert res.status == "ok", res.message
    assert solver in res.solver
    np.testing.assert_allclose(res.relaxed.C, ref.relaxed.C, rtol=tol, atol=tol * ref.relaxed.K)


def test_iterative_solvers_flag_floppy_states():
    """In the compatible regime H is singular: CG is not run (MINRES is), and the result is
    flagged, since a Krylov solve cannot filter the zero modes (on a disordered floppy state it
    can be off by 1e-4 although its residual is 1e-10)."""
    mesh = pm.generate.hexagonal(6, 6)
    model = pm.Model.vertex_model(mesh, 4.2, 0.3)
    ref = pm.compute_moduli(model, mesh)
    assert ref.status == "ok" and ref.n_zero_modes > 2
    for solver in ("cg", "minres"):
        res = pm.schur_moduli(model, ref.mesh, solver=solver, iterative_rtol=1e-10)
        assert "minres" in res.solver
        assert res.status == "singular" and "floppy" in res.message
    res = pm.schur_moduli(model, ref.mesh, solver="cg", iterative_rtol=1e-10)
    assert "floppy" in res.message


def test_compute_moduli_finite_strain_method_and_check():
    mesh = pm.generate.hexagonal(4, 4)
    model = pm.Model.vertex_model(mesh, 3.0, 0.1)
    fs = pm.compute_moduli(model, mesh, method="finite-strain", eps=1e-3, scheme="central")
    assert fs.method == "finite-strain/central" and fs.status == "ok"
    res = pm.compute_moduli(model, mesh, check=True)
    assert res.check["max_rel_diff"] < 1e-7
    d = res.to_dict()
    assert d["check"]["relaxed"]["G"]["rel_diff"] < 1e-7
