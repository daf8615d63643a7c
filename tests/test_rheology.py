"""Viscoelastic moduli C*(ω) (CONVENTIONS.md §7, issue 14): both routes against a dense
evaluation of the formula, the static and affine limits, the loss sign, zero modes (solid,
compatible liquid, coupled near-critical modes), the time-domain protocol and its order, files
and the command line."""

import json

import numpy as np
import pytest

import polymech as pm
from polymech import meanfield as mf
from polymech.assembly import fixed_dofs
from polymech.cli import main
from polymech.errors import ParameterError
from polymech.io.rheology_file import read_rheology, write_rheology
from polymech.response.rheology import complex_moduli, crossover_frequencies
from polymech.response.rheology_time import oscillatory_strain, scheme_symbol

OMEGA = np.logspace(-4, 4, 30)
SHEAR = np.array([0.5, -0.5, 0.0])


def relaxed_voronoi(n, seed, p0=3.5, r=1.0):
    m = pm.generate.voronoi(n, seed)
    res = pm.relax(pm.Model.vertex_model(m, p0, r), m)
    assert res.status == "ok", res.message
    return res


@pytest.fixture(scope="module")
def solids():
    """Relaxed disordered solids of 16, 36 and 64 cells (p0 = 3.5, r = 1)."""
    return {n: relaxed_voronoi(n, s) for n, s in ((16, 1), (36, 2), (64, 1))}


def phi_liquid():
    """A zero-energy state of the compatible regime (p0 = 4, r = 0.5): the 4 × 4 φ-lattice on
    the φ = 2.2 branch (seed Fig. 3a shapes), floppy, no relaxation needed."""
    s = mf.compatible_shape(4.0, 2.2, -1)
    mesh = pm.generate.phi_lattice(4, 4, 2.2, float(s["h"]), float(s["w"]))
    return pm.Model.vertex_model(mesh, 4.0, 0.5), mesh


def dense_formula(model, mesh, omega, friction=1.0, pinned=None):
    """C_aff − (1/A) Ξᵀ(H + iωZ)⁻¹Ξ with dense LAPACK solves, every DOF free (periodic) or
    the given DOFs removed."""
    ev = model.evaluate(mesh)
    H, Xi = ev.hessian.toarray(), ev.xi.copy()
    A = mesh.area()
    n = H.shape[0]
    z = np.full(n, float(friction)) if np.ndim(friction) == 0 else np.repeat(friction, 2)
    keep = np.setdiff1d(np.arange(n), [] if pinned is None else pinned)
    H, Xi, z = H[np.ix_(keep, keep)], Xi[keep], z[keep]
    return np.array([ev.d2E_de2 / A - Xi.T @ np.linalg.solve(H + 1j * w * np.diag(z), Xi) / A
                     for w in omega])


def rel_err(C, ref):
    return np.linalg.norm(C - ref, axis=(1, 2)) / np.linalg.norm(ref, axis=(1, 2))


# ------------------------------------------------------------------ the formula, both routes
@pytest.mark.parametrize("n", [16, 36, 64])
def test_both_routes_equal_the_dense_formula(solids, n):
    r = solids[n]
    ref = dense_formula(r.model, r.mesh, OMEGA)
    exact = pm.rheology(r.model, r.mesh, OMEGA, method="exact")
    fast = pm.rheology(r, None, OMEGA, tol=1e-9)
    assert exact.status == "ok" and fast.status == "ok", (exact.message, fast.message)
    assert rel_err(exact.C, ref).max() < 1e-12
    err = rel_err(fast.C, ref)
    assert err.max() < 1e-8
    # the estimate is an upper bound of the true error (up to rounding)
    assert np.all(err <= fast.error_estimate + 1e-13)
    assert fast.error_estimate.max() <= 1e-9
    assert fast.n_basis < 2 * r.mesh.n_vertices  # a reduction, not the whole space
    assert fast.n_zero_modes == 2 and fast.n_coupled_modes == 0


def test_limits_are_the_schur_and_affine_moduli(solids):
    r = solids[36]
    s = pm.schur_moduli(r.model, r.mesh)
    scale = np.abs(s.affine.C).max()
    for method in ("fast", "exact"):
        res = pm.rheology(r.model, r.mesh, [1e-14, 1e14], method=method)
        assert np.abs(res.C[0] - s.relaxed.C).max() <= 1e-10 * scale, method
        assert np.abs(res.C[1] - s.affine.C).max() <= 1e-10 * scale, method
        np.testing.assert_allclose(res.relaxed.C, s.relaxed.C, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(res.affine.C, s.affine.C, rtol=0, atol=1e-14 * scale)
    # the reduced model is exact at s = 0 and to first order at s → ∞
    red = res = pm.rheology(r.model, r.mesh, OMEGA).reduced
    f0 = red.transfer([1e-300])[0].real
    np.testing.assert_allclose(red.C_aff - f0 / red.area, s.relaxed.C, atol=1e-12 * scale)
    del res


def test_loss_is_non_negative_and_storage_increases(solids):
    for n, r in solids.items():
        for method in ("fast", "exact"):
            res = pm.rheology(r.model, r.mesh, OMEGA, method=method)
            for k in ("G", "K", "G_xy", "Y"):
                assert (res.loss[k] >= 0).all(), (n, method, k, res.loss[k].min())
            # a Prony series with positive strengths: G′ grows with ω, from relaxed to affine
            assert (np.diff(res.storage["G"]) >= -1e-12).all()
            assert res.relaxed.G <= res.storage["G"].min() + 1e-12
            assert res.storage["G"].max() <= res.affine.G + 1e-12


def test_translations_are_free_not_pinned(solids):
    """Pinning a vertex (as the static Schur path may) holds it against the flow: C*(ω) then
    differs from the formula by far more than rounding."""
    r = solids[16]
    ref = dense_formula(r.model, r.mesh, OMEGA)
    pin = dense_formula(r.model, r.mesh, OMEGA, pinned=fixed_dofs(r.mesh))
    res = pm.rheology(r.model, r.mesh, OMEGA)
    assert rel_err(res.C, ref).max() < 1e-9
    assert rel_err(pin, ref).max() > 1e-4
    Gp = complex_moduli(pin)["G"].imag
    assert np.abs(Gp / res.loss["G"] - 1).max() > 0.05  # the loss is off by more than 5 %


def test_friction_scalar_and_per_vertex(solids):
    r = solids[16]
    # a uniform ζ rescales frequency: C*(ω; ζ) = C*(ωζ; 1)
    a = pm.rheology(r.model, r.mesh, OMEGA, friction=2.5)
    b = pm.rheology(r.model, r.mesh, 2.5 * OMEGA)
    assert rel_err(a.C, b.C).max() < 1e-8
    zeta = np.random.default_rng(1).uniform(0.2, 5.0, r.mesh.n_vertices)
    ref = dense_formula(r.model, r.mesh, OMEGA, friction=zeta)
    for method in ("fast", "exact"):
        res = pm.rheology(r.model, r.mesh, OMEGA, friction=zeta, method=method, tol=1e-9)
        assert res.status == "ok"
        assert rel_err(res.C, ref).max() < 1e-8, method


def test_fast_route_reuses_the_relaxation_factorization(solids):
    r = relaxed_voronoi(16, 5)
    res = pm.rheology(r, None, OMEGA)
    assert res.timings.get("reused") == 1.0 and res.n_factorizations == 0
    # the same numbers without reuse
    fresh = pm.rheology(r.model, r.mesh, OMEGA)
    assert fresh.n_factorizations >= 1 and "reused" not in fresh.timings
    assert rel_err(res.C, fresh.C).max() < 1e-8


def test_open_patch_with_clamped_boundary():
    hexm = pm.generate.hexagonal(6, 6)
    cen = hexm.cell_centroids()
    cells = [hexm.corner_positions()[hexm.offsets[c]:hexm.offsets[c + 1]]
             for c in range(hexm.n_cells) if cen[c][0] < 3.5 and cen[c][1] < 3.5]
    patch = pm.PolygonMesh.from_polygons(cells).validate()
    rng = np.random.default_rng(5)
    patch = patch.with_geometry(patch.vertices + 0.05 * rng.standard_normal(patch.vertices.shape))
    r = pm.relax(pm.Model.vertex_model(patch, 3.5, 1.0), patch)
    assert r.status == "ok"
    ref = dense_formula(r.model, r.mesh, OMEGA, pinned=fixed_dofs(r.mesh))
    for method in ("fast", "exact"):
        res = pm.rheology(r.model, r.mesh, OMEGA, method=method, tol=1e-9)
        assert res.status == "ok" and res.n_zero_modes == 0
        assert rel_err(res.C, ref).max() < 1e-8, method
    s = pm.schur_moduli(r.model, r.mesh)
    np.testing.assert_allclose(res.relaxed.C, s.relaxed.C, atol=1e-12)


# ------------------------------------------------------------------ zero modes
def _check_viscous_liquid(model, mesh, res):
    ex = pm.rheology(model, mesh, OMEGA, method="exact")
    assert res.status == "ok" and ex.status == "ok"
    assert res.n_zero_modes > 10 and res.n_coupled_modes == 0
    assert "none coupled" in res.message
    assert rel_err(res.C, ex.C).max() < 1e-7
    assert rel_err(ex.C, dense_formula(model, mesh, OMEGA)).max() < 1e-10
    assert abs(res.relaxed.G) < 1e-10 * res.affine.G
    low = OMEGA < 1e-3
    slope_loss = np.polyfit(np.log(OMEGA[low]), np.log(res.loss["G"][low]), 1)[0]
    assert slope_loss == pytest.approx(1.0, abs=0.01)
    dG = res.storage["G"][low] - res.relaxed.G
    slope_sto = np.polyfit(np.log(OMEGA[low]), np.log(dG), 1)[0]
    assert slope_sto == pytest.approx(2.0, abs=0.02)
    (wc,) = res.crossover("G")
    z = complex_moduli(res.at([wc]))["G"][0]
    assert z.real == pytest.approx(z.imag, rel=1e-8)


def test_compatible_liquid_is_viscous_and_says_none_couple():
    """E = 0 minima (the compatible regime) have many zero modes, but Ξ is orthogonal to them
    (H = JᵀJ, Ξ = JᵀJ_e for residuals J of the cell areas and perimeters): the relaxed G
    vanishes and the liquid is viscous, G″ ∝ ω, G′ ∝ ω², with one crossover to the solid-like
    high-frequency plateau."""
    model, mesh = phi_liquid()
    assert model.energy(mesh) < 1e-25
    _check_viscous_liquid(model, mesh, pm.rheology(model, mesh, OMEGA))


@pytest.mark.slow
def test_disordered_compatible_liquid():
    r = relaxed_voronoi(30, 1, p0=4.0)
    _check_viscous_liquid(r.model, r.mesh, pm.rheology(r, None, OMEGA))


@pytest.fixture(scope="module")
def near_critical():
    """The hexagonal lattice relaxed at p0 = p* − 1e-9: its soft modes fall below the zero
    threshold and couple to the strain (the Schur path flags it singular)."""
    mesh = pm.generate.hexagonal(4, 4)
    return pm.relax(pm.Model.vertex_model(mesh, mf.P_STAR - 1e-9, 0.1), mesh)


def test_coupled_zero_modes_give_a_one_over_omega_loss(near_critical):
    r = near_critical
    s = pm.schur_moduli(r.model, r.mesh)
    assert s.status == "singular"
    res = pm.rheology(r, None, OMEGA)
    ex = pm.rheology(r.model, r.mesh, OMEGA, method="exact")
    assert res.status == "ok", res.message
    assert 1 <= res.n_coupled_modes <= 3
    assert f"{res.n_coupled_modes} zero-mode direction" in res.message and "1/ω" in res.message
    assert res.null_fraction.max() > 1e-3
    low = OMEGA < 1e-2
    for k in ("G", "K"):
        slope = np.polyfit(np.log(OMEGA[low]), np.log(ex.loss[k][low]), 1)[0]
        assert slope == pytest.approx(-1.0, abs=1e-3), k
    # the fluid term D/ω is the low-frequency loss
    D = res.fluidity
    DG = SHEAR @ D @ SHEAR
    assert DG > 0
    assert OMEGA[0] * ex.loss["G"][0] == pytest.approx(DG, rel=1e-3)
    assert rel_err(res.C, ex.C).max() < 1e-7


def test_coupled_count_is_the_rank_of_the_null_component(near_critical):
    res = pm.rheology(near_critical, None, [1.0])
    ev = near_critical.model.evaluate(near_critical.mesh)
    H = ev.hessian.toarray()
    w, V = np.linalg.eigh(H)
    null = np.abs(w) <= res.static.tau * 1.0001
    B = V[:, null].T @ ev.xi
    sv = np.linalg.svd(B, compute_uv=False)
    assert int((sv > 1e-6 * np.linalg.norm(ev.xi)).sum()) == res.n_coupled_modes


# ------------------------------------------------------------------ bad input, flags
@pytest.mark.parametrize("omega", [0.0, -1.0, np.nan, np.inf, [], [1.0, 0.0], [[1.0]], "x"])
def test_bad_frequencies_raise(solids, omega):
    r = solids[16]
    with pytest.raises(ParameterError, match="omega"):
        pm.rheology(r.model, r.mesh, omega)


@pytest.mark.parametrize("friction", [0.0, -1.0, np.nan, np.inf, np.ones(3), "a"])
def test_bad_friction_raises(solids, friction):
    r = solids[16]
    with pytest.raises(ParameterError, match="friction"):
        pm.rheology(r.model, r.mesh, OMEGA, friction=friction)


def test_bad_options_raise(solids):
    r = solids[16]
    z = np.ones(r.mesh.n_vertices)
    z[3] = -1
    with pytest.raises(ParameterError, match="vertex 3"):
        pm.rheology(r.model, r.mesh, OMEGA, friction=z)
    for kw, word in (({"method": "guess"}, "method"), ({"tol": 0}, "tol"),
                     ({"tol": 2.0}, "tol"), ({"solver": "cg"}, "direct"),
                     ({"max_basis": 2}, "max_basis")):
        with pytest.raises(ParameterError, match=word):
            pm.rheology(r.model, r.mesh, OMEGA, **kw)
    with pytest.raises(ParameterError, match="model"):
        pm.rheology(None, r.mesh, OMEGA)


def test_unrelaxed_state_is_flagged_not_nan():
    mesh = pm.generate.voronoi(16, 1)
    model = pm.Model.vertex_model(mesh, 3.5, 1.0)
    res = pm.rheology(model, mesh, OMEGA)
    assert res.status == "not_converged" and "force balanced" in res.message
    assert np.isfinite(res.C).all()
    ok = pm.rheology(model, mesh, OMEGA, relax=True)
    assert ok.status == "ok" and ok.mesh is not mesh


def test_collapsed_relaxation_is_flagged(tmp_path):
    mesh = pm.generate.hexagonal(2, 2)
    res = pm.rheology(pm.Model.vertex_model(mesh, -1.0, 1.0), mesh, [1.0, 2.0], relax=True)
    assert res.status == "collapsed" and "collapsed" in res.message
    d = res.to_dict()  # no response: JSON nulls under a flagged status, never a bare NaN
    assert d["status"] == "collapsed" and d["storage"]["G"] == [None, None]
    write_rheology(tmp_path / "c.h5", res)
    assert read_rheology(tmp_path / "c.h5").attrs["status"] == "collapsed"


def test_fast_route_out_of_basis_is_flagged(solids):
    r = solids[64]
    res = pm.rheology(r.model, r.mesh, OMEGA, max_basis=12, tol=1e-12)
    assert res.status == "not_converged" and "max_basis" in res.message
    assert res.error_estimate.max() > 1e-12 and np.isfinite(res.C).all()


# ------------------------------------------------------------------ spectrum and crossover
def test_relaxation_spectrum_reproduces_the_modulus(solids):
    r = solids[36]
    res = pm.rheology(r.model, r.mesh, OMEGA)
    rates, g = res.relaxation_spectrum("G")
    assert (g >= 0).all() and (rates > 0).all()
    Gs = res.affine.G - np.sum(g[None, :] / (rates[None, :] + 1j * OMEGA[:, None]), axis=1)
    np.testing.assert_allclose(Gs.real, res.storage["G"], rtol=1e-10)
    np.testing.assert_allclose(Gs.imag, res.loss["G"], rtol=1e-10)
    assert res.reduced.theta.min() > 0  # a solid: the slowest rate is positive


def test_crossover_interpolation():
    om = np.logspace(-2, 2.2, 10)
    sto = om ** 2 / (1 + om ** 2)
    loss = om / (1 + om ** 2)  # a Maxwell model crosses at ω = 1
    (w,) = crossover_frequencies(om, sto, loss, refine=lambda x: (x * x - x) / (1 + x * x))
    assert w == pytest.approx(1.0, rel=1e-12)
    (w,) = crossover_frequencies(om, sto, loss)
    assert w == pytest.approx(1.0, rel=0.1)  # interpolated in log ω
    assert crossover_frequencies(om, sto + 1, loss) == []
    om = np.logspace(-2, 2, 9)  # a grid point on the crossing
    assert crossover_frequencies(om, om ** 2 / (1 + om ** 2), om / (1 + om ** 2)) == [1.0]


# ------------------------------------------------------------------ time domain
@pytest.fixture(scope="module")
def time_domain(solids):
    r = solids[16]
    out = {}
    for scheme in ("euler", "bdf2"):
        for N in (16, 32, 64):
            out[scheme, N] = oscillatory_strain(r.model, r.mesh, 1.0, scheme=scheme,
                                                steps_per_period=N, ramp=2, settle=2,
                                                measure=1)
    return out


def test_time_domain_converges_at_the_expected_order(solids, time_domain):
    r = solids[16]
    res = pm.rheology(r.model, r.mesh, [1.0])
    G = complex(res.storage["G"][0], res.loss["G"][0])
    for scheme, order in (("euler", 1), ("bdf2", 2)):
        N = np.array([16, 32, 64])
        err = np.array([abs(time_domain[scheme, n].modulus - G) / abs(G) for n in N])
        slope = -np.polyfit(np.log(N), np.log(err), 1)[0]
        assert slope == pytest.approx(order, abs=0.1), (scheme, err)
        assert err[-1] < (0.02 if order == 1 else 1e-3)
    # Richardson extrapolation of BDF2 removes the leading term (what is left is O(Δt³))
    g32, g64 = time_domain["bdf2", 32].modulus, time_domain["bdf2", 64].modulus
    assert abs((4 * g64 - g32) / 3 - G) < 0.15 * abs(g64 - G)


def test_time_domain_measures_the_scheme_symbol_exactly(solids, time_domain):
    """The discrete steady state measures C*(s_h) with the scheme's symbol s_h: the protocol
    itself is right to its transient and non-linear floors (here, with a ramp of 2 periods,
    2 periods of settling and 1 of measurement, ~1e-5), far below the Δt error (≥ 1e-4)."""
    r = solids[16]
    red = pm.rheology(r.model, r.mesh, [1.0], tol=1e-12).reduced
    for (scheme, N), td in time_domain.items():
        s = scheme_symbol(scheme, 1.0, td.dt)
        assert s == td.symbol
        C = red.C_aff - red.transfer([s])[0] / red.area
        col = C @ SHEAR
        floor = np.abs(td.column - col).max() / np.abs(col).max()
        assert floor < 5e-5, (scheme, N)
        assert floor < 0.1 * abs(td.modulus - SHEAR @ red.stiffness([1.0])[0] @ SHEAR) \
            / abs(SHEAR @ col)
        assert td.newton_iterations <= 2.2 * td.n_steps


def test_time_domain_bad_input(solids):
    r = solids[16]
    for kw, word in (({"scheme": "rk4"}, "scheme"), ({"amplitude": 0.5}, "amplitude"),
                     ({"steps_per_period": 2}, "steps_per_period"),
                     ({"direction": "twist"}, "direction"), ({"direction": [0, 0, 0]},
                                                              "direction")):
        with pytest.raises(ParameterError, match=word):
            oscillatory_strain(r.model, r.mesh, 1.0, **kw)
    with pytest.raises(ParameterError, match="omega"):
        oscillatory_strain(r.model, r.mesh, 0.0)


# ------------------------------------------------------------------ files and command line
def test_results_file_round_trip(tmp_path, solids):
    r = solids[16]
    res = pm.rheology(r, None, OMEGA)
    path = tmp_path / "rheo.h5"
    write_rheology(path, res, command="test")
    back = read_rheology(path)
    np.testing.assert_array_equal(back.omega, res.omega)
    np.testing.assert_array_equal(back.C, res.C)
    np.testing.assert_array_equal(back.C.real, res.C.real)
    for k in ("G", "K", "Y", "nu", "G_xy"):
        np.testing.assert_array_equal(back.storage[k], res.storage[k])
        np.testing.assert_array_equal(back.loss[k], res.loss[k])
    assert back.attrs["method"] == "fast" and back.attrs["status"] == "ok"
    assert back.attrs["n_coupled_modes"] == 0 and back.friction == 1.0
    np.testing.assert_array_equal(back.spectrum["G"], res.relaxation_spectrum("G")[1])
    # the static part is a results file: its state is a mesh input
    np.testing.assert_allclose(back.static.relaxed.C, res.relaxed.C)
    m = pm.read_mesh(path)
    np.testing.assert_array_equal(m.vertices, r.mesh.vertices)


def test_cli_json_file_plot(tmp_path, capsys):
    mesh = tmp_path / "v.vtu"
    assert main(["generate", "voronoi", "--cells", "16", "--seed", "1", "-o", str(mesh)]) == 0
    capsys.readouterr()
    out, png = tmp_path / "r.h5", tmp_path / "r.png"
    rc = main(["rheology", str(mesh), "--p0", "3.5", "--r", "1", "--n", "13", "-q", "--json",
               "-o", str(out), "--plot", str(png), "--friction", "2"])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    for k in ("omega", "storage", "loss", "status", "message", "timings", "method"):
        assert k in d
    assert len(d["omega"]) == 13 and d["omega"][0] == pytest.approx(1e-4)
    assert set(d["storage"]) == {"G", "K", "Y", "nu", "G_xy"}
    assert d["status"] == "ok" and d["method"] == "fast" and d["friction"] == 2.0
    assert all(x >= 0 for x in d["loss"]["G"])
    assert out.exists() and png.stat().st_size > 1000
    back = read_rheology(out)
    np.testing.assert_allclose(back.storage["G"], d["storage"]["G"], rtol=1e-15)
    # the results file is a mesh input: exact route at two frequencies, no relaxation
    rc = main(["rheology", str(out), "--p0", "3.5", "--r", "1", "--omega", "0.5", "5",
               "--method", "exact", "--no-relax", "--friction", "2", "--json"])
    assert rc == 0
    e = json.loads(capsys.readouterr().out)
    G = np.interp(np.log([0.5, 5]), np.log(d["omega"]), d["storage"]["G"])
    assert e["storage"]["G"] == pytest.approx(list(G), rel=0.05)  # interpolated on a coarse grid


@pytest.mark.parametrize("args, word", [
    (["--omega", "0"], "--omega must be > 0"),
    (["--omega", "-1"], "--omega must be > 0"),
    (["--omega", "nan"], "finite"),
    (["--friction", "0"], "--friction must be > 0"),
    (["--friction", "inf"], "finite"),
    (["--omega", "1", "--n", "3"], "not both"),
    (["--omega-min", "10", "--omega-max", "1"], "must exceed"),
    (["--n", "0"], "--n must be >= 1"),
    (["--tol", "1"], "--tol must be <"),
    (["--method", "slow"], "invalid choice"),
    (["--plot", "x.jpg"], "must end in .png"),
    (["-o", "x.vtu"], "must end in .h5"),
])
def test_cli_bad_input_exit_2(tmp_path, capsys, args, word):
    mesh = tmp_path / "v.vtu"
    main(["generate", "voronoi", "--cells", "9", "--seed", "1", "-o", str(mesh)])
    capsys.readouterr()
    with pytest.raises(SystemExit) as e:
        rc = main(["rheology", str(mesh), "--p0", "3.5", "--r", "1"] + args)
        raise SystemExit(rc)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and word in err, err


def test_cli_unrelaxed_state_exits_3(tmp_path, capsys):
    mesh = tmp_path / "v.vtu"
    main(["generate", "voronoi", "--cells", "16", "--seed", "1", "-o", str(mesh)])
    capsys.readouterr()
    rc = main(["rheology", str(mesh), "--p0", "3.5", "--r", "1", "--no-relax", "--n", "3"])
    assert rc == 3
    cap = capsys.readouterr()
    assert "not_converged" in cap.err and "crossover" in cap.out


def test_per_vertex_friction_follows_its_vertices_through_the_relaxation():
    """rheology(relax=True) with ζ per input vertex: the relaxation changes the vertices (here
    a square lattice's four-fold vertices are split, 36 -> 72), and each relaxed vertex takes
    its input vertex's ζ (before: a shape error)."""
    from _lattices import square_lattice

    mesh = square_lattice(6, jitter=0.02, seed=5)
    rng = np.random.default_rng(5)
    model = pm.Model.vertex_model(mesh, 3.6, 1.0)
    zeta = rng.uniform(0.5, 2.0, mesh.n_vertices)
    res = pm.rheology(model, mesh, OMEGA, friction=zeta, relax=True, method="exact")
    rr = pm.relax(model, mesh)
    assert rr.mesh.n_vertices == 2 * mesh.n_vertices
    ref = pm.rheology(rr.model, rr.mesh, OMEGA, friction=zeta[rr.vertex_ids], method="exact")
    assert res.status == pm.Status.OK
    np.testing.assert_allclose(res.C, ref.C, rtol=1e-9, atol=1e-12)


def test_cli_keep_vertices(tmp_path, capsys):
    """`rheology` relaxes first: a square lattice's four-fold vertices are split (its state has
    twice the vertices) unless --keep-vertices."""
    from _lattices import square_lattice

    mesh = square_lattice(4, jitter=0.02, seed=2)
    pm.io.write_mesh(mesh, tmp_path / "sq.vtu")
    args = ["rheology", str(tmp_path / "sq.vtu"), "--p0", "3.6", "--r", "1", "--omega", "1",
            "-q", "--json"]
    for extra, nv in (([], 32), (["--keep-vertices"], 16)):
        assert main(args + extra + ["-o", str(tmp_path / "r.h5")]) == 0
        capsys.readouterr()
        assert read_rheology(tmp_path / "r.h5").static.mesh.n_vertices == nv
