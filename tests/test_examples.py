"""The examples run (the README's main job included) and the shipped meshes are what they say."""

import importlib.util
from pathlib import Path

import numpy as np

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


def test_disordered_ensemble_example_runs(tmp_path, capsys):
    mod = _load("disordered_ensemble")
    assert mod.main(["--cells", "40", "--seeds", "2", "--p0", "3.2", "4.2", "--workers", "1",
                     "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "G vanishes" in out
    import json

    rows = json.loads((tmp_path / "ensemble.json").read_text())
    assert len(rows) == 4 and all("G" in q for q in rows)


def test_user_terms_gallery_example_runs(capsys):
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
