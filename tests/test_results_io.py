"""Results files reload exactly: the full result (moduli, fields, relaxed mesh with its final
topology, diagnostics, the model rebuilt) equal to the bit; the file always describes the
state it holds; writes are atomic (a killed writer leaves the old file or none)."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import h5py
import numpy as np
import pytest

import polymech as pm
from polymech.errors import ParameterError, PolymechError
from polymech.io.results import read_points, write_result_group

from _export_helpers import read_vtkhdf, t1_result, vtk_arrays


def same(a, b):
    """Bitwise equality of two values (arrays, floats incl. NaN, dicts, lists)."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, (np.ndarray, float, np.floating)):
        a, b = np.asarray(a), np.asarray(b)
        return a.shape == b.shape and a.dtype.kind == b.dtype.kind and \
            a.tobytes() == b.tobytes()
    return a == b


@pytest.fixture(scope="module")
def t1(tmp_path_factory):
    mesh, model, res = t1_result()
    path = tmp_path_factory.mktemp("results") / "r.h5"
    pm.write_results(path, res, input_mesh=mesh, command="test")
    return mesh, model, res, path


def test_round_trip_is_bitwise(t1):
    mesh, model, res, path = t1
    back = pm.read_results(path)
    assert isinstance(back, pm.ModuliResult)
    for name in ("affine", "relaxed"):
        a, b = getattr(res, name), getattr(back, name)
        for k in ("C", "G", "K", "Y", "nu", "G_xy"):
            assert same(getattr(a, k), getattr(b, k)), (name, k)
    assert res.fields.keys() == back.fields.keys() and len(res.fields) == 6
    for k in res.fields:
        assert same(res.fields[k], back.fields[k]), k
    for k in ("vertices", "offsets", "indices", "images", "box"):
        assert same(getattr(res.mesh, k), getattr(back.mesh, k)), k
    for k in ("energy", "area", "max_force", "stress", "null_fraction", "residual", "tau",
              "smallest_nonzero_eigenvalue", "lowest_eigenvalues", "t2_cells"):
        assert same(getattr(res, k), getattr(back, k)), k
    for k in ("n_zero_modes", "n_negative_modes", "n_t1", "n_t2", "status", "message",
              "solver", "method", "n_factorizations", "timings", "meta", "check",
              "solve_iterations"):
        assert getattr(res, k) == getattr(back, k), k
    assert back.n_t1 == res.n_t1 > 0
    # the JSON of CONVENTIONS §5, byte for byte
    assert json.dumps(res.to_dict()) == json.dumps(back.to_dict())
    # the relaxation's diagnostics
    r0, r1 = res.relax, back.relax
    for k in ("status", "message", "n_iter", "n_fire", "n_t1", "n_t2", "n_negative_modes",
              "n_negative_start", "counters", "timings", "min_edge", "force_tol",
              "stress_tol", "solver", "energy", "max_force"):
        assert same(getattr(r0, k), getattr(r1, k)), k
    assert same(r0.cell_ids, r1.cell_ids) and len(r1.t1_events) == res.n_t1
    assert r0.t1_events == r1.t1_events  # (tuples back as tuples)
    assert [tuple(h) for h in r0.history] == r1.history
    # the input mesh, and the root attributes
    for k in ("vertices", "offsets", "indices", "images", "box"):
        assert same(getattr(mesh, k), getattr(back.input_mesh, k)), k
    assert back.attrs["schema"] == "polymech-results" and back.attrs["command"] == "test"


def test_model_is_rebuilt_for_the_final_topology(t1):
    mesh, model, res, path = t1
    back = pm.read_results(path)
    assert [type(t).__name__ for t in back.model.terms] == \
        ["AreaElasticity", "PerimeterElasticity", "LineTension"]
    for t0, t1_ in zip(res.model.terms, back.model.terms):
        for k, v in t0.parameters().items():
            assert same(np.asarray(v), np.asarray(t1_.parameters()[k])), k
    lam = back.model.term("tension").Lambda
    assert lam.shape == (back.mesh.topology.edges.n,)
    assert not np.all(lam == lam[0])  # per-edge values survived
    # the rebuilt model evaluates the stored state to the same bits
    assert back.model.energy(back.mesh) == res.model.energy(res.mesh)
    e0 = res.model.evaluate(res.mesh, order=1)
    e1 = back.model.evaluate(back.mesh, order=1)
    assert same(e0.gradient, e1.gradient) and same(e0.dE_de, e1.dE_de)
    # and the state is a mesh input with its per-cell parameters
    m = pm.read_mesh(path)
    assert same(m.vertices, res.mesh.vertices) and same(m.cell_data["P0"],
                                                        np.full(m.n_cells, 3.6))


def test_the_file_describes_the_state_it_holds(t1, tmp_path, caplog):
    """Passing the start model (whose per-edge Λ belongs to edges the T1s removed) writes the
    final model instead; the file's Λ is per final edge."""
    mesh, model, res, path = t1
    assert model.topology.edges.n == res.model.topology.edges.n  # same count, other edges
    assert not np.array_equal(model.topology.indices, res.mesh.indices)
    with caplog.at_level("WARNING"):
        pm.write_results(tmp_path / "w.h5", res, model)
    assert "not the model of the result's state" in caplog.text
    with h5py.File(tmp_path / "w.h5") as f:
        np.testing.assert_array_equal(f["parameters/Lambda"][()],
                                      res.model.term("tension").Lambda)
    orphan = pm.read_results(tmp_path / "w.h5")
    orphan.model = None
    with pytest.raises(ParameterError, match="does not belong"):
        pm.write_results(tmp_path / "x.h5", orphan, model)
    assert not (tmp_path / "x.h5").exists()


def test_rewrite_is_identical(t1, tmp_path):
    mesh, model, res, path = t1
    back = pm.read_results(path)
    pm.write_results(tmp_path / "again.h5", back, input_mesh=back.input_mesh, command="test")
    again = pm.read_results(tmp_path / "again.h5")
    assert json.dumps(back.to_dict()) == json.dumps(again.to_dict())

    def datasets(p):
        out = {}
        with h5py.File(p) as f:
            f.visititems(lambda n, o: out.__setitem__(n, o[()].tobytes())
                         if isinstance(o, h5py.Dataset) else None)
        return out

    assert datasets(path) == datasets(tmp_path / "again.h5")


def test_nan_moduli_and_unrelaxed_result_round_trip(tmp_path):
    """A collapsed state: NaN moduli, no fields, t2 cells; an unrelaxed one: no /relax."""
    m = pm.generate.hexagonal(2, 2)
    res = pm.compute_moduli(pm.Model.vertex_model(m, 0.0, 1.0), m)
    assert not res.ok
    pm.write_results(tmp_path / "c.h5", res)
    back = pm.read_results(tmp_path / "c.h5")
    assert back.status == res.status and back.message == res.message
    assert np.isnan(back.relaxed.G) and same(back.relaxed.C, res.relaxed.C)
    assert json.dumps(res.to_dict()) == json.dumps(back.to_dict())
    res2 = pm.compute_moduli(pm.Model.vertex_model(m, 3.0, 0.1), m, relax=False)
    pm.write_results(tmp_path / "u.h5", res2)
    back2 = pm.read_results(tmp_path / "u.h5")
    assert back2.relax is None and json.dumps(res2.to_dict()) == json.dumps(back2.to_dict())


def test_custom_terms_are_stored_but_not_rebuilt(tmp_path, caplog):
    class Softer(pm.AreaElasticity):  # not a built-in class: its code is not in the file
        name = "softer"

        def bind(self, n_cells, n_edges):
            b = super().bind(n_cells, n_edges)
            return Softer(b.K, b.A0)

    m = pm.generate.hexagonal(2, 2)
    model = pm.Model(m, [Softer(0.5, 1.0), pm.PerimeterElasticity(0.1, 3.0)])
    res = pm.compute_moduli(model, m)
    pm.write_results(tmp_path / "s.h5", res)
    with caplog.at_level("WARNING"):
        back = pm.read_results(tmp_path / "s.h5")
    assert back.model is None and "not a built-in term" in caplog.text
    assert back.terms[0]["class"] == "Softer" and back.terms[0]["group"] == "terms/0"
    with h5py.File(tmp_path / "s.h5") as f:
        np.testing.assert_array_equal(f["parameters/terms/0/K"][()], 0.5)
    assert same(back.relaxed.C, res.relaxed.C)


def test_damaged_files_raise_one_line(t1, tmp_path):
    mesh, model, res, path = t1
    data = path.read_bytes()
    (tmp_path / "half.h5").write_bytes(data[: len(data) // 2])
    with pytest.raises(PolymechError, match="not a readable HDF5 file"):
        pm.read_results(tmp_path / "half.h5")
    import shutil

    shutil.copy(path, tmp_path / "cut.h5")
    with h5py.File(tmp_path / "cut.h5", "a") as f:
        del f["mesh/indices"]
    with pytest.raises(PolymechError, match="incomplete or damaged") as exc:
        pm.read_results(tmp_path / "cut.h5")
    assert "\n" not in str(exc.value)
    with pytest.raises(PolymechError, match="no such file"):
        pm.read_results(tmp_path / "none.h5")


KILL_SCRIPT = textwrap.dedent("""
    import sys, time, h5py
    import polymech as pm
    path, marker, first = sys.argv[1], sys.argv[2], sys.argv[3] == "1"
    m = pm.generate.hexagonal(2, 2)
    res = pm.compute_moduli(pm.Model.vertex_model(m, 3.0, 0.1), m)
    if first:
        pm.write_results(path, res, command="old")
    orig = h5py.Group.create_dataset
    calls = [0]
    def slow(self, *a, **k):
        calls[0] += 1
        if calls[0] == 5:  # mid-write: tell the parent, then wait to be killed
            open(marker, "w").close()
            time.sleep(60)
        return orig(self, *a, **k)
    h5py.Group.create_dataset = slow
    pm.write_results(path, res, command="new")
""")


@pytest.mark.parametrize("existing", [True, False])
def test_killed_writer_leaves_old_file_or_none(tmp_path, existing):
    path, marker = tmp_path / "r.h5", tmp_path / "marker"
    script = tmp_path / "w.py"
    script.write_text(KILL_SCRIPT)
    p = subprocess.Popen([sys.executable, str(script), str(path), str(marker),
                          "1" if existing else "0"], stderr=subprocess.PIPE)
    t0 = time.time()
    while not marker.exists():
        assert p.poll() is None, p.stderr.read().decode()[-2000:]
        assert time.time() - t0 < 120
        time.sleep(0.05)
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    p.stderr.close()
    if existing:
        back = pm.read_results(path)  # the old file, complete
        assert back.attrs["command"] == "old" and back.ok
        assert back.relaxed.G == pytest.approx(0.0516, abs=1e-4)
    else:
        assert not path.exists()
    leftovers = [f for f in os.listdir(tmp_path) if f.startswith(".polymech-")]
    assert len(leftovers) == 1  # SIGKILL leaves the hidden temporary, never a partial r.h5


def test_sweep_points_export_as_a_series(tmp_path):
    """A sweep file (/points/<k>/ laid out by write_result_group) reads point by point and
    exports to .pvd and temporal .vtkhdf, one step per point."""
    m = pm.generate.hexagonal(2, 2)
    results = []
    with h5py.File(tmp_path / "sweep.h5", "w") as f:
        f.attrs["schema"] = "polymech-sweep"  # as `polymech run` writes it (scene/sweep.py)
        f.attrs["schema_version"] = 1
        for k, p0 in enumerate((3.0, 3.4)):
            res = pm.compute_moduli(pm.Model.vertex_model(m, p0, 0.1), m)
            g = f.create_group(f"points/{k}")
            write_result_group(g, res)
            g.attrs["p0"], g.attrs["r"], g.attrs["seed"] = p0, 0.1, 0
            results.append(res)
    pts = read_points(tmp_path / "sweep.h5")
    assert list(pts) == ["0", "1"]
    for r, b in zip(results, pts.values()):
        assert json.dumps(r.to_dict()) == json.dumps(b.to_dict())
    with pytest.raises(PolymechError, match="sweep file"):
        pm.read_results(tmp_path / "sweep.h5")
    files = pm.export_vtk(tmp_path / "sweep.h5", tmp_path / "sweep.pvd")
    assert len(files) == 3
    pm.export_vtk(tmp_path / "sweep.h5", tmp_path / "sweep.vtkhdf")
    for k, r in enumerate(results):
        pts_, off, conn, pd, cd, fd = vtk_arrays(read_vtkhdf(tmp_path / "sweep.vtkhdf", step=k))
        assert float(fd["point_p0"][0]) == r.meta["p0"]
        np.testing.assert_array_equal(pd["u_xy"][:, :2], r.fields["xy"][pd["vertex_id"]])
    with pytest.raises(PolymechError, match="a .vtu holds one state"):
        pm.export_vtk(tmp_path / "sweep.h5", tmp_path / "one.vtu")
    pm.export_vtk(tmp_path / "sweep.h5", tmp_path / "one.vtu", point=1)
    from polymech.cli import main

    assert main(["info", str(tmp_path / "sweep.h5"), "--json"]) == 0


def test_atomic_write_keeps_permissions(tmp_path):
    """The temporary file is private (mkstemp); the result gets the umask's or the replaced
    file's permissions."""
    m = pm.generate.hexagonal(2, 2)
    res = pm.compute_moduli(pm.Model.vertex_model(m, 3.0, 0.1), m)
    old = os.umask(0o022)
    try:
        pm.write_results(tmp_path / "p.h5", res)
        assert os.stat(tmp_path / "p.h5").st_mode & 0o777 == 0o644
        os.chmod(tmp_path / "p.h5", 0o640)
        pm.write_results(tmp_path / "p.h5", res)
        assert os.stat(tmp_path / "p.h5").st_mode & 0o777 == 0o640
    finally:
        os.umask(old)
