"""The examples run (the README's main job included) and the shipped meshes are what they say."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

import polymech as pm

ROOT = Path(__file__).resolve().parent.parent


def _load(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_main_example_matches_mean_field(tmp_path, capsys):
    mod = _load("hexagonal_moduli")
    assert mod.main(["--out", str(tmp_path), "--p0", "3.0", "3.9"]) == 0
    out = capsys.readouterr().out
    assert "largest relative deviation" in out
    assert (tmp_path / "p0_3.h5").exists()


def test_shipped_meshes_are_valid_and_match_their_generators():
    spec = importlib.util.spec_from_file_location("mk", ROOT / "meshes" / "make_meshes.py")
    mk = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mk)
    for name, make in mk.MESHES.items():
        m = pm.read_mesh(ROOT / "meshes" / name)
        ref = make()
        np.testing.assert_allclose(m.vertices, ref.vertices, atol=1e-12)
        np.testing.assert_array_equal(m.indices, ref.indices)
        np.testing.assert_allclose(m.box, ref.box)


def test_disordered_ensemble_scene_runs(tmp_path):
    """The shipped ensemble scene, shrunk (40 cells, 2 seeds, 2 values of p0): the same file
    layout, CSV and mean ± SE table that ``polymech run`` writes for the README."""
    from polymech.scene import parse_scene, run_scene

    text = (ROOT / "examples" / "disordered_ensemble.toml").read_text()
    text = text.replace("cells = 400", "cells = 40")
    text = text.replace("p0 = [3.0, 3.5, 3.7, 3.75, 3.8, 3.85, 3.9, 3.95, 4.0]", "p0 = [3.2, 3.6]")
    text = text.replace("seed = [1, 2, 3, 4, 5, 6, 7, 8]", "seed = [1, 2]")
    res = run_scene(parse_scene(text, base=str(tmp_path)), workers=1, quiet=True)
    assert res["n_points"] == 4 and res["computed"] == 4
    assert "±" in res["table"] and (tmp_path / "disordered_ensemble.by_seed.csv").exists()
    assert (tmp_path / "disordered_ensemble.png").exists()


def test_user_terms_gallery_example_runs(capsys):
    pytest.importorskip("jax", reason="the gallery needs the jax extra")
    mod = _load("user_terms_gallery")
    assert mod.main(["--nx", "2", "--ny", "2"]) == 0
    out = capsys.readouterr().out
    assert "anisotropic tension" in out and "elongation penalty" in out
    assert "relaxed C agrees to" in out


def test_seed_figures_example_fig4_dots_on_the_mean_field(tmp_path, capsys):
    """Fig. 4 on a 4-cell hexagonal mesh: every dot within 1e-8 of the mean field."""
    mod = _load("seed_figures")
    assert mod.main(["--only", "fig4", "--nx", "2", "--ny", "2", "--shade", "3",
                     "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if ln.startswith("fig4:"))
    rel = float(line.split("relaxed ")[1].split()[0])
    aff = float(line.split("affine ")[1].split()[0])
    assert rel <= 1e-8 and aff <= 1e-8
    assert (tmp_path / "fig4.png").stat().st_size > 20000


def test_rheology_spectrum_example_runs(tmp_path, capsys):
    """The G′(ω), G″(ω) map on 16-cell meshes: solids keep a relaxed plateau, the compatible
    states are viscous liquids (relaxed G = 0) with a crossover; nothing flagged."""
    import json

    mod = _load("rheology_spectrum")
    assert mod.main(["--nx", "4", "--cells", "16", "--p0", "3.5", "4.0", "--n-omega", "21",
                     "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "crossover" in out and "spectrum.png" in out
    rows = json.loads((tmp_path / "spectrum.json").read_text())
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows)
    for r in rows:
        assert r["max_error_estimate"] <= 1e-8
        assert abs(r["low_frequency_loss_slope"] - 1) < 0.005  # G″ ∝ ω below the slowest rate
        if r["p0"] == 3.5:
            assert r["G_relaxed"] > 0.01 and r["crossover"] == []
        else:
            assert abs(r["G_relaxed"]) < 1e-10 and len(r["crossover"]) >= 1
            assert r["n_zero_modes"] > 2 and r["n_coupled_modes"] == 0
    assert (tmp_path / "spectrum.png").stat().st_size > 20000
    assert len(list(tmp_path.glob("*.h5"))) == 4


def test_assembly_benchmark_runs(capsys):
    """benchmarks/bench_assembly.py on a tiny mesh: its three variants, one table."""
    spec = importlib.util.spec_from_file_location("ba", ROOT / "benchmarks" / "bench_assembly.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    from polymech import assembly
    chunk = assembly.CHUNK
    assert mod.main(["--sizes", "60", "--repeat", "1"]) == 0
    out = capsys.readouterr().out
    for name in ("morton ", "morton, chunk 20000", "random"):
        assert name in out
    assert assembly.CHUNK == chunk  # restored after the 20000-element variant
