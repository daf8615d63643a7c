"""Numerical stability at the extremes: the right answer or a flagged state, never a silent
wrong number (CONVENTIONS' moduli against the seed's mean field)."""

import numpy as np
import pytest

import polymech as pm
from polymech import meanfield as mf

PS = mf.P_STAR
P0S = [-1.0, 0.0, 1e-6, 0.5, 2.0, PS - 1e-3, PS - 1e-6, PS - 1e-9, PS, PS + 1e-9, PS + 1e-6,
       PS + 1e-3, 4.6, 6.0]
RS = [1e-6, 1e-3, 0.1, 1.0, 1e3, 1e6]
FLAGS = {"collapsed", "singular", "unstable", "not_converged"}


@pytest.fixture(scope="module")
def extremes():
    mesh = pm.generate.hexagonal(4, 4)
    return {(p0, r): pm.compute_moduli(pm.Model.vertex_model(mesh, p0, r), mesh)
            for p0 in P0S for r in RS}


def tolerance(p0, r, ref, C_aff):
    """What 'equal to the mean field' means at (p0, r).

    * 1e-8 relative, plus 1e-10 of the stiffest affine modulus: the stiffness ratio r sets the
      conditioning (at r = 1e6, K ≈ 3.5e6 and the soft moduli are resolved to ~1e-4 absolute);
    * within 1e-6 of p* the moduli are only resolved to the size of the bulk-modulus jump
      r p*²/4 (the regular-hexagon state there responds one-sidedly below that level).
    """
    tol = 1e-8 * abs(ref) + 1e-10 * np.abs(C_aff).max()
    if abs(p0 - PS) <= 1e-6:
        tol += r * PS**2 / 4
    return tol


@pytest.mark.parametrize("p0", P0S)
@pytest.mark.parametrize("r", RS)
def test_right_answer_or_flag(extremes, p0, r):
    res = extremes[(p0, r)]
    m = mf.mean_field(p0, r)
    if res.status != "ok":
        assert res.status in FLAGS, res.status
        assert res.message
        return
    assert m.regime != "collapsed", "a collapsed mean field must be flagged"
    for k in ("G", "K", "Y", "nu", "G_xy"):
        v = getattr(res.relaxed, k)
        assert np.isfinite(v), (k, v)  # no silent NaN
    for k in ("G", "K", "Y", "nu"):
        got, ref = getattr(res.relaxed, k), float(getattr(m, k))
        assert abs(got - ref) <= tolerance(p0, r, ref, res.affine.C), (k, got, ref)


def test_collapsed_and_tiny_cells_are_flagged(extremes):
    for (p0, r), res in extremes.items():
        m = mf.mean_field(p0, r)
        if m.regime == "collapsed" or (np.isfinite(m.a) and m.a < 1e-6):
            assert res.status == "collapsed", (p0, r, res.status)
            assert res.relax.n_iter < 50  # bounded time
            assert len(res.relax.collapsed_cells) > 0


def test_flags_only_where_the_physics_is_singular(extremes):
    """Away from p* (|p0 − p*| > 1e-3), the collapse region and r = 1e6, every point is
    answered; the flags sit at the critical point, at collapse and at the extreme r.

    One known exception: p0 = 6 at r = 1e3, whose untangled zero-energy states need boxes of
    aspect ratio 3 – 6; the 4 × 4 lattice meets cells that would fold (self-intersect) on the
    way, which Newton refuses, and the run is flagged (``not_converged``, or ``singular`` for a
    tangled state) rather than reported as the tangled zero-energy state an unchecked
    minimizer lands in."""
    for (p0, r), res in extremes.items():
        m = mf.mean_field(p0, r)
        collapsed = m.regime == "collapsed" or (np.isfinite(m.a) and m.a < 1e-6)
        if (p0, r) == (6.0, 1e3) and res.status in ("not_converged", "singular"):
            continue
        if abs(p0 - PS) > 1.5e-3 and not collapsed and r <= 1e3:
            assert res.status == "ok", (p0, r, res.status, res.message)


def test_no_answer_is_a_tangled_state(extremes):
    from polymech.mesh.validate import self_intersections

    for (p0, r), res in extremes.items():
        if res.status == "ok":
            assert not self_intersections(res.mesh, res.mesh.corner_positions()), (p0, r)


def test_shear_vanishes_linearly_and_bulk_jumps_at_p_star():
    mesh = pm.generate.hexagonal(4, 4)
    r = 1.0
    d = np.array([1e-1, 3e-2, 1e-2, 3e-3])
    G = []
    for di in d:
        res = pm.compute_moduli(pm.Model.vertex_model(mesh, PS - di, r), mesh)
        assert res.status == "ok"
        G.append(res.relaxed.G)
    slope = np.polyfit(np.log(d), np.log(G), 1)[0]
    assert abs(slope - 1) < 0.05  # G ∝ p* − p0
    below = pm.compute_moduli(pm.Model.vertex_model(mesh, PS - 1e-3, r), mesh)
    above = pm.compute_moduli(pm.Model.vertex_model(mesh, PS + 0.05, r), mesh)
    assert below.relaxed.K == pytest.approx(1 + r * PS**2 / 4, rel=1e-3)
    assert above.relaxed.K == pytest.approx(1.0, abs=1e-8)


def _phi_one_cell(p0, phi, branch):
    s = mf.compatible_shape(p0, phi, branch)
    h, w, l1, l2 = (float(s[k]) for k in ("h", "w", "l1", "l2"))
    a, b = l1 / 2, l1 / 2 - l2 * np.cos(phi)
    cell = np.array([[b, 0], [a, h / 2], [-a, h / 2], [-b, 0], [-a, -h / 2], [a, -h / 2]])
    return pm.PolygonMesh.from_polygons([cell], box=[[w, h / 2], [0, h]]).validate()


@pytest.mark.parametrize("cells", [1, 4, 16])
def test_one_sided_response_at_120_degrees_is_flagged(cells):
    """φ = 2π/3, p0 = 4, r = 0.5: zero energy, f'(2π/3) = 0 — relaxed = affine by Schur
    (G ≈ 0.268, K = 3), full relaxation for one strain sign only."""
    p0, r, phi = 4.0, 0.5, 2 * np.pi / 3
    if cells == 1:
        mesh = _phi_one_cell(p0, phi, 1)
    else:
        s = mf.compatible_shape(p0, phi, 1)
        n = int(np.sqrt(cells))
        mesh = pm.generate.phi_lattice(n, n, phi, float(s["h"]), float(s["w"]))
    assert mesh.n_cells == cells
    model = pm.Model.vertex_model(mesh, p0, r)
    assert model.energy(mesh) < 1e-25
    res = pm.compute_moduli(model, mesh, relax=False, check=True)
    assert res.status == "singular", res.message
    assert res.relaxed.G == pytest.approx(0.26795, rel=1e-4)
    assert res.relaxed.K == pytest.approx(3.0, rel=1e-9)
    one = res.check["one_sided"]
    Gs = sorted([one["+"]["G"], one["-"]["G"]])
    Ks = sorted([one["+"]["K"], one["-"]["K"]])
    assert Gs[0] < 1e-8 and Gs[1] == pytest.approx(0.268, rel=1e-2)
    assert Ks[0] == pytest.approx(1.0, abs=1e-6) or Ks[0] == pytest.approx(3.0, rel=1e-3)
    if cells == 1:
        assert Ks[0] == pytest.approx(1.0, abs=1e-6) and Ks[1] == pytest.approx(3.0, rel=1e-3)
        assert "non-analytic" in res.message


def test_phi_2_2_branch_is_not_flagged():
    p0, r = 4.0, 0.5
    s = mf.compatible_shape(p0, 2.2, -1)
    mesh = pm.generate.phi_lattice(2, 2, 2.2, float(s["h"]), float(s["w"]))
    res = pm.compute_moduli(pm.Model.vertex_model(mesh, p0, r), mesh, relax=False, check=True)
    assert res.status == "ok", res.message
    assert abs(res.relaxed.G) < 1e-10 and abs(res.relaxed.K - 1) < 1e-10
    assert res.check["non_analytic"] == []


def test_floppy_network_matches_dense_pseudo_inverse():
    mesh = pm.generate.hexagonal(4, 4)
    model = pm.Model.vertex_model(mesh, 4.2, 0.3)
    res = pm.compute_moduli(model, mesh)
    assert res.status == "ok"
    ndof = 2 * mesh.n_vertices
    assert res.n_zero_modes > ndof / 2  # more than half of the DOF are floppy
    ev = model.evaluate(res.mesh)
    w, V = np.linalg.eigh(ev.hessian.toarray())
    keep = np.abs(w) > 1e-8 * np.abs(w).max()
    Hp = (V[:, keep] / w[keep]) @ V[:, keep].T
    C = (ev.d2E_de2 - ev.xi.T @ Hp @ ev.xi) / res.mesh.area()
    np.testing.assert_allclose(res.relaxed.C, C, atol=1e-10 * np.abs(C).max())


def test_conditioning_translation_scale_and_stiffness_range():
    base = pm.generate.voronoi(40, seed=7)
    ref = pm.compute_moduli(pm.Model.vertex_model(base, 3.4, 0.5), base)
    assert ref.status == "ok"
    # far from the origin
    far = ref.mesh.with_geometry(ref.mesh.vertices + 1e6)
    res = pm.compute_moduli(pm.Model.vertex_model(far, 3.4, 0.5), far, relax=False)
    np.testing.assert_allclose(res.relaxed.C, ref.relaxed.C, atol=1e-8 * np.abs(ref.relaxed.C).max())
    # tiny and huge cells: dimensionless moduli are scale invariant (A0 = s², P0 = p0 s,
    # Γ = r K s² ... with K = 1/s⁴ the energy unit K A0² is 1)
    for s in (1e-4, 1e4):
        m = ref.mesh.with_geometry(ref.mesh.vertices * s, ref.mesh.box * s)
        K = 1.0 / s**4
        model = pm.Model(m, [pm.AreaElasticity(K, s * s), pm.PerimeterElasticity(0.5 * K * s * s,
                                                                                3.4 * s)])
        res = pm.compute_moduli(model, m, relax=False, force_tol=np.inf) if False else \
            pm.schur_moduli(model, m, force_tol=np.inf)
        # moduli carry units of K A0: compare in those units
        np.testing.assert_allclose(res.relaxed.C / (K * s * s), ref.relaxed.C, rtol=1e-8,
                                   atol=1e-10 * np.abs(ref.relaxed.C).max())
    # per-cell stiffnesses spanning 1e-6 … 1e6 in one mesh
    rng = np.random.default_rng(0)
    Ks = 10.0 ** rng.uniform(-6, 6, base.n_cells)
    model = pm.Model(base, [pm.AreaElasticity(Ks, 1.0), pm.PerimeterElasticity(0.5 * Ks, 3.4)])
    res = pm.compute_moduli(model, base, spectrum=True)
    assert res.status in ("ok",) or res.status in FLAGS
    if res.status == "ok":
        assert np.isfinite(res.relaxed.C).all()
        assert res.residual.max() < 1e-8
        assert res.smallest_nonzero_eigenvalue > 0


def test_flags_carry_their_diagnostics(extremes):
    """Every flagged point says why with the numbers behind the flag."""
    from polymech.tolerances import SINGULAR_TOL

    for (p0, r), res in extremes.items():
        if res.status == "ok":
            continue
        assert res.status in FLAGS and res.message, (p0, r)
        if res.status == "collapsed":
            assert len(res.relax.collapsed_cells) > 0
            assert not np.isfinite(res.relaxed.G) and res.to_dict()["relaxed"]["G"] is None
        elif res.status == "singular" and "Xi_" in res.message:
            nf = float(np.nanmax(res.null_fraction))
            assert nf > SINGULAR_TOL and f"{nf:.3g}" in res.message, (p0, r, nf)
        elif res.status == "singular" and "tangled" in res.message:
            from polymech.mesh.validate import self_intersections

            assert self_intersections(res.mesh, res.mesh.corner_positions())
        elif res.status == "singular":
            chk = res.check
            assert chk is not None and chk["non_analytic"], (p0, r, res.message)
            plus, minus = chk["one_sided"]["+"], chk["one_sided"]["-"]
            k = chk["non_analytic"][0]
            assert abs(plus[k] - minus[k]) > 1e-2 * min(abs(plus[k]), abs(minus[k]), 1.0)
        elif res.status == "not_converged":
            if "Schur solve" in res.message:
                assert res.residual.max() > 1e-9  # the direct path asks for 1e-10
            else:
                assert res.relax is not None and res.relax.status == "not_converged"


@pytest.mark.parametrize("dp", [-1e-9, 1e-9])
@pytest.mark.parametrize("r", [1e-3, 0.1, 1.0, 1e3])
def test_within_1e9_of_p_star_the_null_space_flag_is_raised(extremes, dp, r):
    """The soft modes of the regular lattice a hair away from p* fall below the zero-mode
    threshold and couple to the strain: ‖Π_null Ξ‖/‖Ξ‖ of order one, flagged ``singular``."""
    res = extremes[(PS + dp, r)]
    assert res.status == "singular" and "Xi_" in res.message, res.message
    assert float(np.nanmax(res.null_fraction)) > 1e-2


@pytest.mark.parametrize("r", [0.1, 1.0, 1e3])
def test_at_p_star_the_automatic_check_finds_the_kink(extremes, r):
    """At p0 = p* exactly the lattice is floppy and responds one-sidedly in bulk: the ±ε check
    runs on its own (no --check) and reports K(+ε) = 1 + r p*²/4 against K(−ε) = 1."""
    res = extremes[(PS, r)]
    assert res.check is not None, "the automatic ±eps check did not run"
    assert res.status == "singular" and "K" in res.check["non_analytic"]
    plus, minus = res.check["one_sided"]["+"]["K"], res.check["one_sided"]["-"]["K"]
    assert abs(max(plus, minus) - (1 + r * PS**2 / 4)) < 1e-2 * (1 + r * PS**2 / 4)
    assert abs(min(plus, minus) - 1.0) < 1e-2
