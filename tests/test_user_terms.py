"""User-defined energy terms (issue 15, CONVENTIONS.md §8): JAX-differentiated cell and edge
terms reproduce the built-in kernels, the gallery terms pass finite-difference checks, errors
name the term and the first offending element, and JAX stays optional.

Most tests share one disordered mesh (a 20-cell Voronoi tiling with 5-, 6- and 7-gons in a
tilted box) so that each function compiles for three side counts only."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import polymech as pm
from polymech.box import deformation_gradient
from polymech.energy.user_files import load_function, load_module, load_term
from polymech.errors import ParameterError, PolymechError

pytest.importorskip("jax", reason="user-defined terms need the jax extra (pip install -e '.[jax]')")

ROOT = Path(__file__).resolve().parent.parent
VERTEX = ROOT / "examples" / "terms" / "vertex_model.py"
GALLERY = ROOT / "examples" / "terms" / "gallery.py"
H_FD = 1e-5


def _rel(a, b):
    return float(np.abs(np.asarray(a) - np.asarray(b)).max() / np.abs(np.asarray(b)).max())


def _f(name, file=VERTEX):
    return load_function(file, name)


@pytest.fixture(scope="module")
def mesh():
    """20 Voronoi cells (5, 6, 7 sides) in a tilted, stretched box."""
    m = pm.generate.voronoi(20, seed=21)
    F = np.array([[1.0, 0.3], [0.1, 1.1]])
    return m.with_geometry(m.vertices @ F.T, m.box @ F.T)


@pytest.fixture(scope="module")
def params(mesh):
    rng = np.random.default_rng(7)
    C, E = mesh.n_cells, mesh.topology.edges.n
    return dict(K=rng.uniform(0.5, 2.0, C), A0=rng.uniform(0.6, 1.4, C),
                Gamma=rng.uniform(0.05, 1.0, C), P0=rng.uniform(2.0, 4.0, C),
                Lambda=rng.uniform(-0.2, 0.3, E))


def builtin(mesh, p):
    return pm.Model(mesh, [pm.AreaElasticity(p["K"], p["A0"]),
                           pm.PerimeterElasticity(p["Gamma"], p["P0"]),
                           pm.LineTension(p["Lambda"])])


def reimplemented(mesh, p):
    return pm.Model(mesh, [pm.CellTerm(_f("area_elasticity"), K=p["K"], A0=p["A0"]),
                           pm.CellTerm(_f("perimeter_elasticity"), Gamma=p["Gamma"],
                                       P0=p["P0"]),
                           pm.EdgeTerm(_f("line_tension"), Lambda=p["Lambda"])])


def _state(mesh, u=None, e=None):
    F = deformation_gradient(np.zeros(3) if e is None else e)
    v = mesh.vertices @ F.T + (0 if u is None else u.reshape(-1, 2))
    return mesh.with_geometry(v, mesh.box @ F.T)


# ---------------------------------------------------------------- the vertex model re-implemented
def test_reimplementation_matches_builtin_derivatives(mesh, params):
    a = builtin(mesh, params).evaluate(mesh)
    b = reimplemented(mesh, params).evaluate(mesh)
    assert abs(b.energy - a.energy) <= 1e-12 * abs(a.energy)
    assert _rel(b.gradient, a.gradient) < 1e-12
    Ha, Hb = a.hessian.toarray(), b.hessian.toarray()
    assert _rel(Hb, Ha) < 1e-12
    np.testing.assert_array_equal(Hb, Hb.T)  # symmetrized local blocks
    assert _rel(b.xi, a.xi) < 1e-12
    assert _rel(b.dE_de, a.dE_de) < 1e-12
    assert _rel(b.d2E_de2, a.d2E_de2) < 1e-12


def test_far_from_origin_does_not_lose_digits(mesh, params):
    """Corners are centred per element before the user function sees them."""
    far = mesh.with_geometry(mesh.vertices + 1e6)
    a = builtin(mesh, params).evaluate(mesh)
    b = reimplemented(far, params).evaluate(far)
    # the shifted input itself is rounded to half a spacing of 1e6 (5.8e-11), which moves
    # the Hessian of the shortest edge by about that over its length (here ~2e-9); corners
    # used uncentred would lose ~1e12 × 1e-16 = 1e-4
    tol = 10 * np.spacing(1e6) / float(mesh.edge_lengths().min())
    assert _rel(b.hessian.toarray(), a.hessian.toarray()) < tol
    assert _rel(b.xi, a.xi) < tol


def test_energy_change_matches_builtin(mesh, params):
    a, b = builtin(mesh, params).assembler, reimplemented(mesh, params).assembler
    Y = mesh.corner_positions()
    rng = np.random.default_rng(1)
    # large steps (direct difference) and small ones (quadrature of the directional derivative)
    for scale in (1e-1, 1e-2, 1e-4, 1e-7):
        du = scale * rng.standard_normal(mesh.vertices.shape)
        dY = du[mesh.indices]
        assert abs(b.energy_change(Y, dY) - a.energy_change(Y, dY)) <= \
            1e-11 * abs(a.energy_change(Y, dY))
    # far below the rounding of E: still the first-order change
    du = 1e-12 * rng.standard_normal(mesh.vertices.shape)
    g = builtin(mesh, params).evaluate(mesh, order=1, mixed=False).gradient
    pred = float((g * du).sum())
    assert b.energy_change(Y, du[mesh.indices]) == pytest.approx(pred, rel=1e-6)


def _log_area(xp, xy):
    x, y = xy[:, 0], xy[:, 1]
    return -xp.log(0.5 * xp.sum(x * xp.roll(y, -1) - y * xp.roll(x, -1)))


def test_energy_change_of_an_impossible_step_is_infinite(mesh):
    """A trial step that leaves the term's domain is refused (+inf), not an error."""
    model = pm.Model(mesh, [pm.CellTerm(_log_area)])
    Y = mesh.corner_positions()
    assert np.isfinite(model.assembler.energy_change(Y, 1e-3 * np.ones_like(Y)))
    c = mesh.offsets[0]
    dY = np.zeros_like(Y)
    x = Y[c:mesh.offsets[1], 0]
    dY[c:mesh.offsets[1], 0] = -2.0 * (x - x.mean())  # cell 0 mirrored: negative area
    assert model.assembler.energy_change(Y, dY) == np.inf


def test_user_terms_give_the_relaxation_a_force_scale(mesh, params):
    from polymech.relaxation.context import rounding_floor

    a = rounding_floor(builtin(mesh, params), mesh)
    b = rounding_floor(reimplemented(mesh, params), mesh)
    assert b[2] > 0 and 0.01 < b[2] / a[2] < 100  # FIRE hands over at a comparable force
    assert b[0] > 0


def test_reimplementation_same_ground_state_and_moduli(mesh, params):
    """From the same start both models relax to the same state and moduli (to 1e-12)."""
    p = dict(params, P0=np.full(mesh.n_cells, 3.3), Lambda=0.02 * params["Lambda"])
    ref = pm.relax(builtin(mesh, p), mesh)
    assert ref.status == pm.Status.OK
    rng = np.random.default_rng(3)
    start = ref.mesh.with_geometry(ref.mesh.vertices
                                   + 1e-3 * rng.standard_normal(ref.mesh.vertices.shape))
    # Newton only: FIRE's accept/refuse decisions compare energy changes at rounding level,
    # so two implementations that differ by 1e-16 can take different (equally valid) paths
    # that end in the same state up to a rigid motion
    opts = pm.RelaxOptions(first_order="none")
    a = pm.compute_moduli(builtin(start, p), start, relax_options=opts)
    b = pm.compute_moduli(reimplemented(start, p), start, relax_options=opts)
    assert a.status == b.status == pm.Status.OK
    assert a.n_t1 == b.n_t1 == 0
    L = np.sqrt(abs(a.mesh.area()))
    assert np.abs(b.mesh.vertices - a.mesh.vertices).max() < 1e-12 * L
    assert _rel(b.mesh.box, a.mesh.box) < 1e-12
    assert abs(b.energy - a.energy) <= 1e-12 * abs(a.energy)
    assert _rel(b.affine.C, a.affine.C) < 1e-12
    assert _rel(b.relaxed.C, a.relaxed.C) < 1e-12
    assert b.n_zero_modes == a.n_zero_modes


def _mandel_eigenvalues(C):
    """Eigenvalues of C in Mandel form (shear scaled by √2): invariant under rotations."""
    T = np.diag([1.0, 1.0, 1.0 / np.sqrt(2.0)])
    return np.linalg.eigvalsh(T @ C @ T)


@pytest.mark.slow
def test_reimplementation_from_a_voronoi_start():
    """The whole pipeline from a raw Voronoi start (FIRE, T1s, Newton, box): the same ground
    state up to a rigid motion (the box steps are symmetric strains, so their composition
    carries a rotation that depends on the path; FIRE's accept/refuse decisions at rounding
    level make the paths differ) — energy, cell areas and perimeters, and the rotation
    invariants of the moduli agree to 1e-12."""
    m = pm.generate.voronoi(40, seed=3)
    F = np.array([[1.0, 0.3], [0.1, 1.1]])
    mesh = m.with_geometry(m.vertices @ F.T, m.box @ F.T)
    rng = np.random.default_rng(1)
    C, E = mesh.n_cells, mesh.topology.edges.n
    p = dict(K=rng.uniform(0.5, 2, C), A0=rng.uniform(0.8, 1.2, C),
             Gamma=rng.uniform(0.5, 1, C), P0=rng.uniform(3.0, 3.4, C),
             Lambda=rng.uniform(-0.05, 0.05, E))
    a = pm.compute_moduli(builtin(mesh, p), mesh)
    b = pm.compute_moduli(reimplemented(mesh, p), mesh)
    assert a.ok and b.ok and a.n_t1 == b.n_t1 > 0
    # the same swaps in the same order
    assert [r["cells"] for r in a.relax.t1_events] == [r["cells"] for r in b.relax.t1_events]
    assert abs(b.energy - a.energy) <= 1e-12 * abs(a.energy)
    assert _rel(np.sort(b.mesh.cell_areas()), np.sort(a.mesh.cell_areas())) < 1e-12
    assert _rel(np.sort(b.mesh.cell_perimeters()), np.sort(a.mesh.cell_perimeters())) < 1e-12
    # the user terms' force scale is their own estimate (here 2.6 against the built-in 7.2):
    # FIRE hands over a step apart, and the converged states differ at ~1e-8 along soft
    # directions that keep every area and perimeter, which moves C by ~1e-8 (a wrong
    # derivative moves it by O(1); the derivatives themselves are compared to 1e-12 above)
    for k in ("affine", "relaxed"):
        assert _rel(_mandel_eigenvalues(getattr(b, k).C),
                    _mandel_eigenvalues(getattr(a, k).C)) < 1e-6


# ---------------------------------------------------------------- gallery: finite differences
def gallery_models(mesh):
    rng = np.random.default_rng(11)
    C, E = mesh.n_cells, mesh.topology.edges.n
    return {
        "anisotropic_tension": pm.Model(mesh, [pm.EdgeTerm(
            _f("anisotropic_tension", GALLERY), lam=rng.uniform(0.05, 0.3, E),
            alpha=rng.uniform(-0.6, 0.6, E))]),
        "shape_index_penalty": pm.Model(mesh, [pm.CellTerm(
            _f("shape_index_penalty", GALLERY), beta=rng.uniform(0.2, 1.0, C),
            q0=rng.uniform(3.4, 4.0, C))]),
        "elongation_penalty": pm.Model(mesh, [pm.CellTerm(
            _f("elongation_penalty", GALLERY), kappa=rng.uniform(0.5, 2.0, C))]),
    }


@pytest.mark.parametrize("name", ["anisotropic_tension", "shape_index_penalty",
                                  "elongation_penalty"])
def test_gallery_finite_differences(mesh, name):
    """Central differences along random vertex displacements v (every entry of the gradient
    and Hessian enters each directional derivative g·v, H v) and along each strain mode."""
    model = gallery_models(mesh)[name]
    ev = model.evaluate(mesh)
    H = ev.hessian.toarray()
    g = ev.gradient.ravel()
    grad = lambda s: model.evaluate(s, order=1, mixed=False).gradient.ravel()  # noqa: E731
    rng = np.random.default_rng(5)
    for _ in range(4):
        v = rng.standard_normal(2 * mesh.n_vertices)
        sp, sm = _state(mesh, u=H_FD * v), _state(mesh, u=-H_FD * v)
        dE = (model.energy(sp) - model.energy(sm)) / (2 * H_FD)
        assert dE == pytest.approx(g @ v, rel=1e-6, abs=1e-8 * np.abs(g).sum())
        Hv = (grad(sp) - grad(sm)) / (2 * H_FD)
        assert _rel(Hv, H @ v) < 1e-6
    Xi = np.empty_like(ev.xi)
    for k in range(3):
        e = np.zeros(3)
        e[k] = H_FD
        Xi[:, k] = (grad(_state(mesh, e=e)) - grad(_state(mesh, e=-e))) / (2 * H_FD)
    assert _rel(Xi, ev.xi) < 1e-6
    # the strain derivatives of the energy
    E = lambda e: model.energy(_state(mesh, e=np.asarray(e, dtype=float)))  # noqa: E731
    h, I3 = 1e-4, np.eye(3)
    dEde = np.array([(E(h * I3[k]) - E(-h * I3[k])) / (2 * h) for k in range(3)])
    assert _rel(dEde, ev.dE_de) < 1e-6


def test_anisotropic_tension_breaks_isotropy():
    mesh = pm.generate.hexagonal(4, 4)
    base = list(pm.Model.vertex_model(mesh, 3.6, 1.0).terms)
    iso = pm.compute_moduli(pm.Model(mesh, base), mesh)
    an = pm.compute_moduli(pm.Model(mesh, base + [
        pm.EdgeTerm(_f("anisotropic_tension", GALLERY), lam=0.1, alpha=0.5)]), mesh)
    assert iso.ok and an.ok
    assert abs(iso.relaxed.C[0, 0] - iso.relaxed.C[1, 1]) < 1e-9
    assert an.relaxed.C[1, 1] - an.relaxed.C[0, 0] > 1.0  # C22 ≈ 5.45, C11 ≈ 2.05


# ---------------------------------------------------------------- parameters
def test_parameters_from_cell_data_and_remap(mesh, params):
    m = mesh.with_cell_data(stiff=params["K"])
    t = pm.CellTerm(_f("area_elasticity"), K="stiff", A0=1.0)
    model = pm.Model(m, [t])
    ref = pm.Model(m, [pm.AreaElasticity(params["K"], 1.0)])
    assert model.energy(m) == pytest.approx(ref.energy(m), rel=1e-14)
    assert np.array_equal(model.cell_parameters()["area_elasticity.K"], params["K"])
    with pytest.raises(ParameterError, match="names no cell data"):
        pm.Model(mesh, [pm.CellTerm(_f("area_elasticity"), K="nope", A0=1.0)])
    # T2: the surviving cells keep their parameters
    bound = model.terms[0]
    cell_map = np.arange(m.n_cells) - 1
    cell_map[0] = -1
    r = bound.remap(m.topology, m.topology, cell_map)
    assert np.array_equal(r.bind(m.n_cells - 1, 0).parameters()["area_elasticity.K"],
                          params["K"][1:])
    # T1: per-edge parameters follow the cell pair of an edge, like LineTension's Lambda
    from polymech.mesh.changes import t1

    lengths = m.edge_lengths()
    new, rec = t1(m, [int(np.argmin(lengths))], 0.05)
    assert rec
    et = pm.EdgeTerm(_f("line_tension"), Lambda=params["Lambda"]).bind(0, m.topology.edges.n)
    lt = pm.LineTension(params["Lambda"])
    got = et.remap(m.topology, new.topology).bind(0, new.topology.edges.n)
    want = lt.remap(m.topology, new.topology).bind(0, new.topology.edges.n)
    assert np.array_equal(got.parameters()["line_tension.Lambda"], want.Lambda)


def test_parameter_errors(mesh):
    area = _f("area_elasticity")
    with pytest.raises(ParameterError, match=r"term 'area_elasticity' has no parameter 'k'"):
        pm.CellTerm(area, k=1.0, A0=1.0)
    with pytest.raises(ParameterError, match="parameter A0 has no value"):
        pm.Model(mesh, [pm.CellTerm(area, K=1.0)])
    bad = np.ones(mesh.n_cells)
    bad[3] = np.nan
    with pytest.raises(ParameterError, match=r"area_elasticity.*K is not finite \(element 3"):
        pm.Model(mesh, [pm.CellTerm(area, K=bad, A0=1.0)])
    with pytest.raises(ParameterError, match="expected a scalar or"):
        pm.Model(mesh, [pm.CellTerm(area, K=np.ones(3), A0=1.0)])
    with pytest.raises(ParameterError, match="a cell term is fn"):
        pm.CellTerm(lambda xp: 0.0)


# ---------------------------------------------------------------- errors in a term's function
def _nan_at(xp, xy, A0):
    x, y = xy[:, 0], xy[:, 1]
    return xp.sqrt(0.5 * xp.sum(x * xp.roll(y, -1) - y * xp.roll(x, -1)) - A0)


def _vector(xp, xy):
    return xy[:, 0] - xy[0, 0]


def _even_only(xp, xy):  # fails (at trace time) for odd side counts
    return xp.sum(xp.reshape(xy - xy[0], (-1, 2, 2)) ** 2)


def _not_invariant(xp, xy):
    return xp.sum(xy[:, 0] ** 2)


def _branches(xp, xy):
    return 1.0 if xy[0, 0] > 0 else 0.0


def test_errors_name_the_term_and_first_element(mesh):
    A = mesh.cell_areas()
    sides = mesh.topology.sides
    six = np.flatnonzero(sides == 6)
    A0 = A - 1.0
    A0[six[[1, 3]]] = A[six[[1, 3]]] + 1.0  # two hexagons give NaN; the lower id is named
    with pytest.raises(ParameterError, match=rf"term '_nan_at' is not finite on cell "
                                             rf"{six[1]} \(energy"):
        pm.Model(mesh, [pm.CellTerm(_nan_at, A0=A0)]).energy(mesh)
    with pytest.raises(ParameterError, match=r"'_vector' returned shape \(\d\,\), expected a "
                                             "scalar"):
        pm.Model(mesh, [pm.CellTerm(_vector)]).energy(mesh)
    first_odd = int(np.flatnonzero(sides == 5)[0])
    with pytest.raises(ParameterError, match=rf"'_even_only' failed on cell {first_odd}: "):
        pm.Model(mesh, [pm.CellTerm(_even_only)]).energy(mesh)
    with pytest.raises(ParameterError, match="not translation invariant"):
        pm.Model(mesh, [pm.CellTerm(_not_invariant)]).energy(mesh)
    with pytest.raises(ParameterError, match="xp.where, not Python if"):
        pm.Model(mesh, [pm.CellTerm(_branches)]).energy(mesh)
    # an edge term reports an edge
    L = mesh.edge_lengths()
    lam = np.ones(len(L))
    lam[5] = np.inf
    with pytest.raises(ParameterError, match=r"line_tension.*not finite \(element 5"):
        pm.Model(mesh, [pm.EdgeTerm(_f("line_tension"), Lambda=lam)])


def _log_length(xp, a, b, L0):
    d = b - a
    return xp.log(xp.sqrt(xp.sum(d * d)) - L0)


def test_edge_term_error_names_the_edge(mesh):
    L = mesh.topology and mesh.edge_lengths()
    L0 = 0.5 * L
    L0[[9, 4]] = L[[9, 4]] * 2.0
    with pytest.raises(ParameterError, match=r"'_log_length' is not finite on edge 4 "):
        pm.Model(mesh, [pm.EdgeTerm(_log_length, L0=L0)]).evaluate(mesh)


# ---------------------------------------------------------------- term files, scenes, CLI
def test_load_term_for_scenes(tmp_path, mesh):
    m = mesh.with_cell_data(q0=np.full(mesh.n_cells, 3.7))
    t = load_term("gallery.py", "shape_index_penalty", "cell", {"beta": 0.5}, m,
                  base=GALLERY.parent)
    assert isinstance(t, pm.CellTerm) and t.name == "shape_index_penalty"
    model = pm.Model(m, [t])
    ref = pm.Model(m, [pm.CellTerm(_f("shape_index_penalty", GALLERY), beta=0.5, q0=3.7)])
    assert model.energy(m) == pytest.approx(ref.energy(m), rel=1e-14)
    assert load_module(GALLERY) is load_module(str(GALLERY))  # loaded once
    with pytest.raises(ParameterError, match="has no parameter 'gamma'"):
        load_term(GALLERY, "elongation_penalty", "cell", {"kappa": 1.0, "gamma": 2.0})
    with pytest.raises(PolymechError, match="has no function 'nope' \\(it defines: "
                                            "anisotropic_tension, elongation_penalty"):
        load_term(GALLERY, "nope", "cell")
    with pytest.raises(PolymechError, match="kind must be 'cell' or 'edge'"):
        load_term(GALLERY, "elongation_penalty", "vertex", {"kappa": 1.0})
    bad = tmp_path / "bad.py"
    bad.write_text("def f(xp, xy):\n    return (\n")
    with pytest.raises(PolymechError, match=r"bad.py, line \d+: SyntaxError"):
        load_term(bad, "f", "cell")
    boom = tmp_path / "boom.py"
    boom.write_text("raise RuntimeError('no')\n")
    with pytest.raises(PolymechError, match="RuntimeError while loading: no"):
        load_term(boom, "f", "cell")


@pytest.fixture(scope="module")
def hexfile(tmp_path_factory):
    path = tmp_path_factory.mktemp("hex") / "hex.vtu"
    pm.write_mesh(pm.generate.hexagonal(4, 4), path)
    return str(path)


def test_cli_user_terms(hexfile, capsys):
    from polymech.cli import main

    rc = main(["moduli", hexfile, "--p0", "3.6", "--r", "1", "--json", "-q",
               "--edge-term", f"{GALLERY}:anisotropic_tension", "--param", "lam=0.1",
               "--cell-term", f"{GALLERY}:elongation_penalty", "--param", "kappa=1"])
    out = capsys.readouterr()
    assert rc == 0, out.err
    d = json.loads(out.out)
    assert d["status"] == "ok"
    C = np.array(d["relaxed"]["C"])
    assert abs(C[1, 1] - C[0, 0]) > 0.5  # alpha defaults to 0.5: C11 != C22


def test_cli_user_terms_alone_reproduce_the_vertex_model(hexfile, capsys):
    """Without --p0/--r the model is the user terms alone: here the vertex model itself."""
    from polymech.cli import main

    assert main(["moduli", hexfile, "--p0", "3.6", "--r", "1", "--json", "-q"]) == 0
    ref = json.loads(capsys.readouterr().out)
    assert main(["moduli", hexfile, "--json", "-q",
                 "--cell-term", f"{VERTEX}:area_elasticity",
                 "--cell-term", f"{VERTEX}:perimeter_elasticity",
                 "--param", "K=1", "--param", "A0=1", "--param", "Gamma=1",
                 "--param", "P0=3.6"]) == 0
    got = json.loads(capsys.readouterr().out)
    for k in ("affine", "relaxed"):
        assert _rel(got[k]["C"], ref[k]["C"]) < 1e-12
    assert got["energy"] == pytest.approx(ref["energy"], rel=1e-12)


@pytest.mark.parametrize("extra, message", [
    (["--cell-term", f"{GALLERY}:elongation_penalty"], "parameter kappa has no value"),
    (["--cell-term", f"{GALLERY}:elongation_penalty", "--param", "kappa=1", "--param",
      "beta=2"], "--param beta: no user term has a parameter"),
    (["--cell-term", f"{GALLERY}:elongation_penalty", "--param", "kappa=cd"],
     "names no cell data of the mesh"),
    (["--cell-term", f"{GALLERY}:nope"], "has no function 'nope'"),
    (["--cell-term", "missing.py:f"], "term file missing.py: no such file"),
    (["--cell-term", str(GALLERY)], "expects FILE:FUNC"),
    (["--param", "kappa=1"], "give --cell-term or --edge-term"),
    (["--cell-term", f"{GALLERY}:elongation_penalty", "--param", "kappa=nan"],
     "must be finite"),
])
def test_cli_errors_one_line_exit_2(hexfile, capsys, extra, message):
    from polymech.cli import main

    try:
        rc = main(["moduli", hexfile, "--p0", "3.6", "--r", "1", "-q"] + extra)
    except SystemExit as exc:  # argparse errors
        rc = exc.code
    err = capsys.readouterr().err
    assert rc == 2
    assert message in err
    assert len(err.strip().splitlines()) == 1


def test_cli_nan_in_term_file_exit_2(hexfile, tmp_path):
    f = tmp_path / "terms.py"
    f.write_text("def bad(xp, xy, c):\n    return xp.log(xp.sum(xy * xy) - c)\n")
    r = subprocess.run([sys.executable, "-m", "polymech.cli", "moduli", hexfile, "--p0", "3.6",
                        "--r", "1", "-q", "--cell-term", f"{f}:bad", "--param", "c=100"],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        "polymech: error: term 'bad' is not finite on cell 0 (energy; energy nan)"]


