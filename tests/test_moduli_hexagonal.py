"""Hexagonal meshes of several sizes: relaxed and affine moduli equal the seed's mean field."""

import numpy as np
import pytest

import polymech as pm
from polymech import meanfield as mf

P0S = [0.0, 0.5, 1.0, 2.0, 3.0, 3.5, 3.7, 3.9, 4.2, 4.6]
RS = [0.01, 0.1, 1.0, 10.0]
SIZES = [(2, 2), (4, 4), (8, 6)]
TOL = 1e-8


def _close(x, ref, tol=TOL):
    return abs(x - ref) <= tol * max(abs(ref), 1.0) if ref == 0 else abs(x - ref) <= tol * abs(ref)


@pytest.fixture(scope="module")
def grid():
    out = {}
    for nx, ny in SIZES:
        mesh = pm.generate.hexagonal(nx, ny)
        for p0 in P0S:
            for r in RS:
                model = pm.Model.vertex_model(mesh, p0, r)
                out[(nx, ny, p0, r)] = pm.compute_moduli(model, mesh)
    return out


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("p0", P0S)
@pytest.mark.parametrize("r", RS)
def test_relaxed_moduli_equal_mean_field(grid, size, p0, r):
    res = grid[(*size, p0, r)]
    m = mf.mean_field(p0, r)
    if m.regime == "collapsed":
        assert res.status == "collapsed", res.message
        assert np.isnan(res.relaxed.G)
        return
    assert res.status == "ok", res.message
    assert res.max_force <= 1e-10
    assert np.abs(res.stress).max() <= 1e-10
    assert res.n_negative_modes == 0
    for key in ("G", "K", "Y", "nu"):
        got, ref = getattr(res.relaxed, key), float(getattr(m, key))
        assert _close(got, ref), (key, got, ref)
    # isotropy: simple shear equals pure shear
    assert _close(res.relaxed.G_xy, float(m.G)), (res.relaxed.G_xy, float(m.G))


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("p0", P0S)
@pytest.mark.parametrize("r", RS)
def test_affine_moduli(grid, size, p0, r):
    res = grid[(*size, p0, r)]
    m = mf.mean_field(p0, r)
    if m.regime == "collapsed":
        return
    if m.regime == "incompatible":
        assert _close(res.affine.G, 1.5 * float(m.G))
        assert _close(res.affine.K, float(m.K))
        assert _close(res.affine.G, float(m.G_aff))
    else:
        # compatible: K_aff = 1 + r p0^2 / 4 whatever ground state was reached
        assert _close(res.affine.K, 1 + r * p0**2 / 4), (res.affine.K, 1 + r * p0**2 / 4)
        lo, hi = mf.affine_shear_range(p0, r)
        assert res.affine.G >= -1e-12


@pytest.mark.parametrize("p0", [3.9, 4.2, 4.6])
def test_compatible_regime_leaves_the_hexagonal_saddle(grid, p0):
    """For p0 > p* the regular lattice is a saddle: relaxation leaves it and says so."""
    for size in SIZES:
        res = grid[(*size, p0, 0.1)]
        assert res.relax.n_negative_start > 0  # the start was unstable ...
        assert res.relax.n_negative_modes == 0  # ... the end is not
        assert "saddle" in res.message
        assert res.energy < 1e-15  # a zero-energy (compatible) ground state (from ~0.1)
        np.testing.assert_allclose(res.mesh.cell_areas(), 1.0, atol=1e-9)
        np.testing.assert_allclose(res.mesh.cell_perimeters(), p0, atol=1e-9)
        # thousands of floppy modes in big meshes; here about one per cell
        assert res.n_zero_modes >= res.mesh.n_cells


def test_nonaffine_field_of_incompatible_shear_is_a_sublattice_shift(grid):
    """Under shear, vertices at the same height alternate left/right (seed Fig. 2)."""
    res = grid[(8, 6, 3.0, 0.1)]
    u = res.fields["xx"] - res.fields["yy"]  # pure shear (e_xx = -e_yy)
    mag = np.linalg.norm(u, axis=1)
    np.testing.assert_allclose(mag, mag.mean(), rtol=1e-8)  # one amplitude for all vertices
    np.testing.assert_allclose(u.sum(axis=0), 0, atol=1e-10)  # translations removed
    assert mag.mean() > 1e-3
