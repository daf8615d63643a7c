"""The seed's figures: dots on the mean field, the shaded constrained range against the
mean-field range of the φ family, the ``plot`` verb."""

import json

import numpy as np
import pytest

from polymech import meanfield as mf
from polymech.cli import main
from polymech.plot import seed


def test_fig3_dots_on_the_mean_field():
    d = seed.fig3_data(p0s=(1.0, 3.0, 4.2), rs=(0.1, 10.0))
    assert d["a"].shape == (2, 3) and np.isfinite(d["a"]).all()
    assert d["max_rel_dev"] < 1e-8
    # the seed's high-r tension, 4 p0/p*² (1 − p0²/p*²) + O(1/r)
    hi = mf.high_r(3.0, 10.0)["tension"]
    assert d["tension"][1, 1] == pytest.approx(hi, rel=0.05)
    assert abs(d["tension"][0, 2]) < 1e-12 and d["a"][0, 2] == pytest.approx(1.0, abs=1e-9)


def test_fig5_points_on_the_maps():
    d = seed.fig5_data(p0s=(2.0, 4.0), rs=(0.1, 1.0), n_grid=(20, 10))
    assert d["maps"]["G"].shape == (10, 20)
    assert d["max_rel_dev"] < 1e-8 and np.isfinite(d["points"]["K"]).all()


def test_constrained_range_covers_the_phi_family():
    """The shading: affine moduli of φ-family and tilted compatible lattices; its G range
    approaches the mean-field range of the φ family (max to 0.2 %, min near 0)."""
    for p0 in (3.9, 4.5):
        rng = seed.constrained_range(p0, 0.1, n_phi=48)
        lo, hi = mf.affine_shear_range(p0, 0.1)
        assert rng["G"][1] == pytest.approx(hi, rel=2e-3) and rng["G"][1] <= hi * (1 + 1e-9)
        assert rng["G"][0] < 0.01 * hi
        k = 1.0 + 0.1 * p0 ** 2 / 4  # affine K of every compatible shape
        assert rng["K"][0] == pytest.approx(k, rel=1e-10)
        assert rng["K"][1] == pytest.approx(k, rel=1e-10)


def test_plot_verb(tmp_path, capsys):
    out = tmp_path / "f3.png"
    assert main(["plot", "fig3", "-o", str(out), "--p0", "2", "4", "--rs", "1", "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["max_rel_dev"] < 1e-8 and out.stat().st_size > 10000
    assert main(["plot", "fig4", "-o", str(tmp_path / "x.txt")]) == 2
