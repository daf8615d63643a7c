"""User-defined energy terms without JAX (issue 15): the built-in model needs no JAX, a user term
names the extra to install, and a CLI run without user terms never imports JAX. These run on any
installation; the rest of the user-term tests (tests/test_user_terms.py) need the jax extra."""

import sys
from pathlib import Path
import subprocess

import numpy as np
import pytest

import polymech as pm
from polymech.energy import user
from polymech.energy.user_files import load_function, load_term
from polymech.errors import PolymechError

ROOT = Path(__file__).resolve().parent.parent
VERTEX = ROOT / "examples" / "terms" / "vertex_model.py"
GALLERY = ROOT / "examples" / "terms" / "gallery.py"


def _f(name, file=VERTEX):
    return load_function(file, name)


@pytest.fixture(scope="module")
def mesh():
    return pm.generate.voronoi(20, seed=21)


@pytest.fixture(scope="module")
def hexfile(tmp_path_factory):
    path = tmp_path_factory.mktemp("hex") / "hex.vtu"
    pm.write_mesh(pm.generate.hexagonal(4, 4), path)
    return str(path)


def test_without_jax_builtins_work_and_user_terms_name_the_extra(monkeypatch, mesh):
    monkeypatch.setattr(user, "_JAX", None)
    monkeypatch.setitem(sys.modules, "jax", None)  # import jax → ImportError
    monkeypatch.setitem(sys.modules, "jax.numpy", None)
    model = pm.Model.vertex_model(mesh, 3.5, 0.5)
    assert np.isfinite(model.evaluate(mesh).energy)
    with pytest.raises(PolymechError, match=r"pip install 'polymech\[jax\]'"):
        pm.CellTerm(_f("area_elasticity"), K=1.0, A0=1.0)
    with pytest.raises(PolymechError, match=r"polymech\[jax\]"):
        load_term(GALLERY, "elongation_penalty", "cell", {"kappa": 1.0})


def test_cli_without_user_terms_does_not_import_jax(hexfile):
    code = ("import sys; from polymech.cli import main; "
            f"rc = main(['moduli', {hexfile!r}, '--p0', '3.6', '--r', '1', '-q', '--json']); "
            "print('jax' in sys.modules, rc, file=sys.stderr)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.stderr.strip().splitlines()[-1] == "False 0"



def test_a_term_undefined_at_an_inverted_cell_refuses_the_fire_trial():
    """A user term that is NaN for A < 0 (here 0·√A): the FIRE trial that inverts the
    squeezed triangle is refused as any inverting trial is — the relaxation ends `collapsed`
    (T1 and T2 off) naming the cell, not with an error from the trial's evaluation."""
    sys.path.insert(0, str(Path(__file__).parent))
    from test_t2 import _flatten

    mesh0 = pm.generate.voronoi(100, seed=3)
    c = int(np.flatnonzero(mesh0.topology.sides == 3)[0])
    mesh = _flatten(mesh0, c, 0.02)
    s = np.zeros(mesh.n_cells)
    s[c] = 1000.0

    def pull(xp, xy, s):  # squeezes cell c
        x, y = xy[:, 0], xy[:, 1]
        A = 0.5 * xp.sum(x * xp.roll(y, -1) - y * xp.roll(x, -1))
        return s * A + 0.0 * xp.sqrt(A)

    terms = list(pm.Model.vertex_model(mesh, 3.7, 1.0).terms) + [pm.CellTerm(pull, s=s)]
    r = pm.relax(pm.Model(mesh, terms), mesh, t1=False, t2=False, first_order="fire",
                 t1_threshold=1e-6)
    assert r.status == "collapsed", r.message
    assert f"ids {c}" in r.message
