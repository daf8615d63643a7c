"""Tests written against the mutants a mutation audit found alive: each fails if the check it
names is removed or loosened."""

import numpy as np
import pytest

import polymech as pm
from polymech.errors import MeshError


def test_self_intersecting_cell_with_positive_area_is_refused():
    # sides 0 and 2 cross, and the shoelace area is +1.5: only the crossing check can tell
    v = [(0, 0), (3, 0), (3, 2), (1, -1), (0, 2)]
    m = pm.PolygonMesh(v, [0, 5], [0, 1, 2, 3, 4])
    assert m.cell_areas()[0] == pytest.approx(1.5)
    with pytest.raises(MeshError, match="self-intersecting"):
        m.validate()


def test_edge_run_the_same_way_by_two_cells_is_refused():
    # a square and a triangle above its bottom edge, both counter-clockwise, sharing edge 0 → 1
    # in the same direction: two owners (count check passes), positive areas, simple cells
    v = [(0, 0), (1, 0), (1, 1), (0, 1), (0.5, 0.5)]
    m = pm.PolygonMesh(v, [0, 4, 7], [0, 1, 2, 3, 0, 1, 4])
    assert (m.cell_areas() > 0).all() and m.topology.edges.count.max() == 2
    with pytest.raises(MeshError, match="same direction"):
        m.validate()


def test_an_unrelaxed_state_is_not_force_balanced():
    mesh = pm.generate.voronoi(30, seed=2)
    res = pm.schur_moduli(pm.Model.vertex_model(mesh, 3.5, 1.0), mesh)
    assert res.status == "not_converged" and "not force balanced" in res.message
    assert res.max_force > 1e-3


def test_a_relaxation_cut_short_says_not_converged():
    mesh = pm.generate.voronoi(40, seed=2)
    r = pm.relax(pm.Model.vertex_model(mesh, 3.5, 1.0), mesh, max_iter=2, fire_max_iter=5)
    assert r.status == "not_converged" and r.max_force > r.force_tol
    assert "no convergence" in r.message


def test_relaxation_reaches_the_requested_force_tolerance():
    mesh = pm.generate.voronoi(60, seed=5)
    model = pm.Model.vertex_model(mesh, 3.5, 1.0)
    r = pm.relax(model, mesh)
    assert r.status == "ok"
    assert r.max_force <= 1e-10 and np.abs(r.stress).max() <= 1e-10
    ev = r.model.evaluate(r.mesh, order=1)
    assert np.abs(ev.gradient).max() <= 1e-10  # recomputed, not the reported number


def test_compute_moduli_respects_the_callers_relax_options():
    mesh = pm.generate.hexagonal(4, 4)
    model = pm.Model.vertex_model(mesh, 3.0, 0.5)
    res = pm.compute_moduli(model, mesh, relax_options=pm.RelaxOptions(box=False))
    np.testing.assert_array_equal(res.mesh.box, mesh.box)  # the box was held
    res = pm.compute_moduli(model, mesh, box=True, relax_options=pm.RelaxOptions(box=False))
    assert not np.allclose(res.mesh.box, mesh.box)  # an explicit keyword wins
    res = pm.compute_moduli(model, mesh, solver="superlu")
    assert res.relax.solver == "superlu" and res.solver.startswith("superlu")
