"""Tilted and φ-family meshes: box relaxation restores the hexagonal moduli in the incompatible
regime; in the compatible regime the affine shear modulus of a φ ground state is the seed's
r (l1 + 2 l2 (cos²φ − sin²φ))²."""

import numpy as np
import pytest

import polymech as pm
from polymech import meanfield as mf


def _rel(a, b):
    return abs(a - b) / max(abs(b), 1e-300)


@pytest.mark.parametrize("tilt", [0.2, -0.45])
@pytest.mark.parametrize("p0, r", [(3.0, 0.1), (1.0, 1.0), (3.6, 0.01)])
def test_tilted_relaxes_to_hexagonal_moduli(tilt, p0, r):
    mesh = pm.generate.tilted(6, 4, tilt)
    res = pm.compute_moduli(pm.Model.vertex_model(mesh, p0, r), mesh)
    assert res.status == "ok", res.message
    m = mf.mean_field(p0, r)
    for key in ("G", "K", "Y", "nu"):
        assert _rel(getattr(res.relaxed, key), float(getattr(m, key))) < 1e-8, key
    assert _rel(res.affine.G, float(m.G_aff)) < 1e-8
    np.testing.assert_allclose(res.mesh.cell_areas(), float(m.a), rtol=1e-9)


@pytest.mark.parametrize("phi, h, w", [(2.3, 0.8, 1.3), (1.9, 1.2, 0.9)])
def test_phi_mesh_incompatible_relaxes_to_hexagons(phi, h, w):
    """At the φ mesh's own (hexagonal) topology the incompatible regime has one minimum, the
    regular hexagon. With T1s on, φ = 2.3 makes ~40 swaps on its 16 cells, and which local
    minimum that reaches depends on rounding (the hexagon with the shoelace summed one way, a
    state 27 % higher with it summed another): it must then only be a minimum no lower than the
    hexagon, which is the ground state for p0 < p*."""
    p0, r = 3.2, 0.5
    mesh = pm.generate.phi_lattice(4, 4, phi, h, w)
    model = pm.Model.vertex_model(mesh, p0, r)
    res = pm.compute_moduli(model, mesh, relax_options=pm.RelaxOptions(t1=False))
    assert res.status == "ok", res.message
    m = mf.mean_field(p0, r)
    for key in ("G", "K", "Y", "nu"):
        assert _rel(getattr(res.relaxed, key), float(getattr(m, key))) < 1e-8, key
    e_hex = res.energy
    free = pm.compute_moduli(model, mesh)  # T1 on: some local minimum
    assert free.status == "ok", free.message
    assert free.max_force <= 1e-10 and free.n_negative_modes == 0
    assert free.energy >= e_hex * (1 - 1e-12)


# the (p0, φ, branch) for which a φ-family ground state exists (l1 > 0, p0² ≥ 8 f(φ))
PHI_CASES = [(p0, phi, br) for p0 in (4.0, 4.6) for phi in (2.2, 2.35, 1.95) for br in (1, -1)
             if np.isfinite(mf.compatible_shape(p0, phi, br)["h"])]


def test_phi_cases_cover_both_branches():
    assert len(PHI_CASES) >= 8 and {br for _, _, br in PHI_CASES} == {1, -1}


@pytest.mark.parametrize("p0, phi, branch", PHI_CASES)
@pytest.mark.parametrize("r", [0.1, 1.0])
def test_phi_ground_state_affine_shear(p0, phi, branch, r):
    s = mf.compatible_shape(p0, phi, branch)
    mesh = pm.generate.phi_lattice(4, 2, phi, float(s["h"]), float(s["w"]))
    model = pm.Model.vertex_model(mesh, p0, r)
    assert model.energy(mesh) < 1e-25  # already a compatible ground state
    # fixed topology: the seed's formula is for this cell shape (a short l1 would be T1'd)
    res = pm.compute_moduli(model, mesh, relax_options=pm.RelaxOptions(t1=False))
    if float(s["l1"]) < 1e-3 * float(s["l2"]):
        # a side of length ~1e-4 of the others: compression slides the floppy modes to
        # l1 = 0 (the edge cannot turn over at a fixed topology), so the ±ε check finds a
        # one-sided bulk response; the moduli of the state itself are still the seed's
        assert res.status in ("ok", "singular"), res.message
        if res.status == "singular":
            assert "non-analytic" in res.message and "K" in res.check["non_analytic"]
    else:
        assert res.status == "ok", res.message
    G_aff = float(mf.compatible_affine_shear(p0, r, phi, branch))
    l1, l2 = float(s["l1"]), float(s["l2"])
    np.testing.assert_allclose(G_aff, r * (l1 + 2 * l2 * (np.cos(phi) ** 2 - np.sin(phi) ** 2)) ** 2)
    assert _rel(res.affine.G, G_aff) < 1e-8, (res.affine.G, G_aff)
    assert abs(res.affine.K - (1 + r * p0**2 / 4)) < 1e-8
    # relaxed: the family absorbs the strain
    assert abs(res.relaxed.G) < 1e-8 and abs(res.relaxed.Y) < 1e-8
    assert abs(res.relaxed.K - 1) < 1e-8 and abs(res.relaxed.nu - 1) < 1e-8
    assert res.n_zero_modes > 2
