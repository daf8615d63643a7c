"""The command line as a user meets it: the README's check, JSON, exit codes, one-line errors."""

import json
import subprocess
import sys

import numpy as np
import pytest

from polymech.cli import main

EXE = [sys.executable, "-m", "polymech.cli"]


def run(args, cwd):
    return subprocess.run(EXE + args, cwd=cwd, capture_output=True, text=True)


def test_new_user_check(tmp_path):
    """polymech generate hexagonal --nx 8 --ny 8 -o hex.vtu && polymech moduli hex.vtu ... --json"""
    p = run(["generate", "hexagonal", "--nx", "8", "--ny", "8", "-o", "hex.vtu"], tmp_path)
    assert p.returncode == 0, p.stderr
    assert p.stdout == ""
    p = run(["moduli", "hex.vtu", "--p0", "3.0", "--r", "0.1", "--json"], tmp_path)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)  # exactly one JSON object on stdout
    assert round(out["relaxed"]["G"], 5) == 0.05160
    assert round(out["relaxed"]["K"], 5) == 1.19160
    assert round(out["affine"]["G"], 5) == 0.07740
    for key in ("affine", "relaxed", "energy", "area", "max_force", "stress", "n_cells",
                "n_vertices", "n_zero_modes", "n_negative_modes", "n_t1", "timings", "status"):
        assert key in out
    assert out["status"] == "ok" and out["n_cells"] == 64 and out["n_vertices"] == 128
    assert set(out["relaxed"]) == {"C", "G", "K", "Y", "nu", "G_xy"}


def test_results_file_and_reuse(tmp_path):
    assert main(["generate", "voronoi", "--cells", "40", "--seed", "4", "-o",
                 str(tmp_path / "v.vtu")]) == 0
    code = main(["moduli", str(tmp_path / "v.vtu"), "--p0", "3.0", "--r", "1", "--no-relax", "-o",
                 str(tmp_path / "res.h5")])
    assert code in (0, 3)
    import h5py

    with h5py.File(tmp_path / "res.h5") as f:
        assert f.attrs["schema"] == "polymech-results"
        assert f["mesh/vertices"].shape == (80, 2)
        assert f["fields/nonaffine/xy"].shape == (80, 2)
        assert f["moduli/relaxed/C"].shape == (3, 3)
        assert "G" in f["moduli/relaxed"].attrs
        assert f["parameters"].attrs["p0"] == 3.0
    # the results file is a mesh input
    assert main(["check", str(tmp_path / "res.h5")]) == 0


def test_flagged_state_exit_code_3(tmp_path, capsys):
    main(["generate", "hexagonal", "--nx", "2", "--ny", "2", "-o", str(tmp_path / "h.vtu")])
    capsys.readouterr()
    code = main(["moduli", str(tmp_path / "h.vtu"), "--p0", "0", "--r", "1", "--json"])
    assert code == 3
    cap = capsys.readouterr()
    out = json.loads(cap.out)
    assert out["status"] == "collapsed" and out["relaxed"]["G"] is None
    assert "collapsed" in cap.err


@pytest.mark.parametrize("args, match", [
    (["moduli", "missing.vtu", "--p0", "3", "--r", "1"], "no such file"),
    (["moduli", "h.vtu", "--p0", "x", "--r", "1"], "must be a number"),
    (["moduli", "h.vtu", "--p0", "nan", "--r", "1"], "finite"),
    (["moduli", "h.vtu", "--r", "1"], "both p0 and r"),
    (["moduli", "h.vtu", "--p0", "3", "--r", "-1"], "r must be >= 0"),
    (["moduli", "h.vtu", "--p0", "3", "--r", "1", "--solver", "magic"], "invalid choice"),
    (["generate", "hexagonal", "--nx", "3", "--ny", "2", "-o", "x.vtu"], "even"),
    (["generate", "voronoi", "--cells", "0", "-o", "x.vtu"], ">= 3"),
    (["generate", "phi", "--nx", "2", "--ny", "2", "--phi", "2.2", "-o", "x.vtu"], "--h"),
    (["meanfield", "--p0", "3"], "required"),
    (["frobnicate"], "invalid choice"),
    (["moduli", "bad.vtu", "--p0", "3", "--r", "1"], "not a readable"),
])
def test_bad_input_one_line_exit_2(tmp_path, args, match):
    main(["generate", "hexagonal", "--nx", "2", "--ny", "2", "-o", str(tmp_path / "h.vtu")])
    (tmp_path / "bad.vtu").write_text("this is not a mesh\n")
    p = run(args, tmp_path)
    assert p.returncode == 2, (p.stdout, p.stderr)
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, p.stderr
    assert "Traceback" not in p.stderr
    assert match in lines[0], lines[0]


def test_meanfield_json(capsys):
    assert main(["meanfield", "--p0", "3", "--r", "0.1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {"G", "K", "Y", "nu", "a", "p", "regime", "affine"}
    assert out["regime"] == "incompatible"
    np.testing.assert_allclose(out["G"], 0.0516018789775661, rtol=1e-12)
    np.testing.assert_allclose(out["affine"]["G"], 1.5 * out["G"], rtol=1e-14)
    assert main(["meanfield", "--p0", "4.2", "--r", "0.1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["regime"] == "compatible" and out["G"] == 0 and out["K"] == 1
    assert "G" not in out["affine"] and len(out["affine"]["G_range"]) == 2


def test_generate_all_kinds(tmp_path):
    from polymech.io import read_mesh

    for args in (["hexagonal", "--nx", "4", "--ny", "2"],
                 ["tilted", "--nx", "4", "--ny", "2", "--tilt", "0.3"],
                 ["phi", "--nx", "2", "--ny", "2", "--phi", "2.3", "--h", "0.8", "--w", "1.2"],
                 ["phi", "--nx", "2", "--ny", "2", "--phi", "2.3", "--p0", "4.2", "--branch", "-1"],
                 ["voronoi", "--cells", "30", "--seed", "1"]):
        out = str(tmp_path / f"{args[0]}.vtu")
        assert main(["generate", *args, "-o", out]) == 0
        m = read_mesh(out)
        assert m.periodic and m.n_cells > 0


def test_fixed_box_reports_stress(tmp_path, capsys):
    main(["generate", "hexagonal", "--nx", "4", "--ny", "4", "-o", str(tmp_path / "h.vtu")])
    capsys.readouterr()
    assert main(["moduli", str(tmp_path / "h.vtu"), "--p0", "3", "--r", "0.1", "--fixed-box",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    # unit-area hexagons at p0 = 3 are under tension: sigma is reported, not zeroed
    assert out["stress"][0] > 1e-3 and abs(out["stress"][0] - out["stress"][1]) < 1e-12
    assert out["area"] == pytest.approx(16.0)


def test_a_mesh_far_from_unit_area_is_noted_and_unit_area_rescales_it(tmp_path, capsys, caplog):
    """A mesh in other units (tyssue's sheets: mean cell area 0.02 or 26) read with --p0/--r
    (A0 = 1): a warning on stderr and a note in the message name the factor and --unit-area;
    with --unit-area neither, and the moduli are those of the unit-area mesh."""
    import polymech as pm

    unit = pm.generate.hexagonal(4, 4)
    pm.io.write_mesh(unit.scaled(5.0), tmp_path / "big.vtu")  # mean cell area 25
    pm.io.write_mesh(unit, tmp_path / "unit.vtu")
    args = ["--p0", "3.5", "--r", "1", "--no-relax", "--json"]
    assert main(["moduli", str(tmp_path / "big.vtu"), *args]) in (0, 3)
    out = json.loads(capsys.readouterr().out)
    assert "mean cell area 25 is 25 x the model's A0 (1)" in out["message"]
    assert "shrink toward A0" in out["message"] and "--unit-area" in out["message"]
    warned = [r for r in caplog.records if r.levelname == "WARNING"]
    assert len(warned) == 1 and "--unit-area" in warned[0].getMessage()
    caplog.clear()
    assert main(["moduli", str(tmp_path / "big.vtu"), "--unit-area", *args]) == 0
    scaled = json.loads(capsys.readouterr().out)
    assert "A0" not in scaled["message"] and not caplog.records
    assert main(["moduli", str(tmp_path / "unit.vtu"), *args]) == 0
    ref = json.loads(capsys.readouterr().out)
    assert ref["message"] == "" and not caplog.records
    assert scaled["relaxed"]["G"] == pytest.approx(ref["relaxed"]["G"], rel=1e-10)
    # --unit-area rescales the vertices, not per-cell parameters of the mesh's cell data
    n = unit.n_cells
    pm.io.write_mesh(unit.scaled(5.0).with_cell_data(K=np.ones(n), A0=np.full(n, 25.0),
                                                     Gamma=np.ones(n), P0=np.full(n, 18.0)),
                     tmp_path / "cd.vtu")
    main(["moduli", str(tmp_path / "cd.vtu"), "--no-relax", "--json"])
    assert "A0" not in json.loads(capsys.readouterr().out)["message"]  # consistent units
    main(["moduli", str(tmp_path / "cd.vtu"), "--unit-area", "--no-relax", "--json"])
    msg = json.loads(capsys.readouterr().out)["message"]
    assert "0.04 x the model's A0 (25)" in msg and "not the per-cell A0" in msg
    # a small mesh (swelling) is noted the other way
    pm.io.write_mesh(unit.scaled(0.1), tmp_path / "small.vtu")
    main(["moduli", str(tmp_path / "small.vtu"), *args])
    assert "0.01 x the model's A0 (1): its cells swell" in json.loads(capsys.readouterr().out)[
        "message"]


def test_a_mesh_with_fourfold_vertices_is_split_unless_kept(tmp_path, capsys):
    """A square lattice from a file (every vertex four-fold): `moduli` splits them and says
    so; --keep-vertices keeps them (the moduli of the frozen-junction tissue)."""
    import polymech as pm
    from _lattices import square_lattice

    mesh = square_lattice(6, jitter=0.02, seed=3)
    pm.io.write_mesh(mesh, tmp_path / "squares.vtu")
    assert main(["check", str(tmp_path / "squares.vtu"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["vertex_edges"] == {"4": 36}
    assert any("36 vertex(es) where four or more cells meet" in n for n in info["notes"])
    args = ["moduli", str(tmp_path / "squares.vtu"), "--p0", "3.6", "--r", "1", "--json", "-q"]
    assert main(args + ["-o", str(tmp_path / "split.h5")]) == 0
    split = json.loads(capsys.readouterr().out)
    assert "36 vertex split(s) of vertices where four or more cells met" in split["message"]
    res = pm.io.read_results(tmp_path / "split.h5")
    assert res.relax.counters["vertices_split"] == 36
    ev = res.relax.split_events
    assert len(ev) == 36 and all(e["slope"] < 0 for e in ev)
    assert {len(e["cells"]) for e in ev} == {4} and all(len(e["pair"]) == 2 for e in ev)
    assert all(isinstance(e["pair"], tuple) for e in ev)
    assert main(args + ["--keep-vertices"]) == 0
    kept = json.loads(capsys.readouterr().out)
    assert "split" not in kept["message"]
    assert kept["relaxed"]["G"] != pytest.approx(split["relaxed"]["G"], rel=1e-3)
