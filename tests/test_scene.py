"""Scenes and sweeps: validation before work, only what is declared is computed, resumable
files that survive kill -9, the same file (to the bit) from every executor."""

import json
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from polymech.cli import main
from polymech.scene import load_scene, parse_scene, run_point, run_scene

BASE = """
[mesh]
generate = "voronoi"
cells = 30
seed = 1
[energy]
p0 = 3.5
r = 1.0
[output]
file = "out.h5"
"""


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


BAD = [
    ("[mesh]\ngenerate='voronoi'\ncells=30\n[energy]\np0=3.5\nr=1\n", "[output] is missing"),
    (BASE.replace("[mesh]", "[mesh]\nnx = 4"), "[mesh] 'nx' does not apply"),
    (BASE.replace("cells = 30", "cells = 2"), "[mesh] cells must be >= 3"),
    (BASE.replace("cells = 30", "cells = 'many'"), "[mesh] cells must be a integer"),
    (BASE.replace("seed = 1", "seed = -3"), "[mesh] seed must be >= 0"),
    (BASE.replace('generate = "voronoi"', 'generate = "cubic"'), "[mesh] generate = 'cubic'"),
    (BASE.replace('generate = "voronoi"\ncells = 30\nseed = 1', 'file = "a.vtu"\ngenerate = "voronoi"'),
     "[mesh] give exactly one"),
    (BASE.replace("r = 1.0", "r = -1.0"), "[energy] r must be >= 0"),
    (BASE.replace("r = 1.0", ""), "[energy] give both 'p0' and 'r'"),
    (BASE.replace("p0 = 3.5", "p0 = nan"), "[energy] p0 must be finite"),
    (BASE.replace("p0 = 3.5", "p0 = 1e300"), "[energy] p0 = 1e+300 is too large"),
    (BASE + "[relax]\nbox = 'yes'\n", "[relax] box must be true or false"),
    (BASE + "[relax]\nmax_iters = 10\n", "[relax] unknown key 'max_iters'"),
    (BASE + "[relax]\nforce_tol = 0\n", "[relax] force_tol must be > 0"),
    (BASE + "[compute]\nmoduli = ['relaxd']\n", "[compute] moduli: 'relaxd' is not one of"),
    (BASE + "[compute]\ncomponents = []\n", "[compute] components is empty"),
    (BASE + "[compute]\nsolver = 'magic'\n", "[compute] solver = 'magic' is not one of"),
    (BASE + "[compute]\nmoduli = ['affine']\nfields = ['nonaffine']\n", "[compute] fields"),
    (BASE + "[sweep]\nq = [1, 2]\n", "[sweep] unknown axis 'q'"),
    (BASE + "[sweep]\np0 = []\n", "[sweep] p0 is empty"),
    (BASE + "[sweep]\nr = [1, -2]\n", "[sweep] r must be >= 0"),
    (BASE + "[sweep]\np0 = {start = 3, stop = 4}\n", "[sweep] p0 range needs 'num'"),
    (BASE + "[sweep]\np0 = 3.5\n", "[sweep] p0 must be a list"),
    (BASE + "[sweep]\nseed = [1, 1]\n", "[sweep] seed repeats a value"),
    (BASE.replace('file = "out.h5"', 'file = "out.vtu"'), "[output] file must end in .h5"),
    (BASE + "[tissue]\nx = 1\n", "unknown section [tissue]"),
    (BASE + "[[energy.term]]\nfunction = 'f'\n", "[energy.term 1] needs 'file'"),
    (BASE.replace("[output]", "[output]\naggregate = 'seed'"), "[output] aggregate = 'seed'"),
    ("not = [valid toml", "not valid TOML"),
]


def test_bad_scene_corpus_is_large_enough():
    assert len(BAD) >= 15


@pytest.mark.parametrize("text, match", BAD, ids=[m[:40] for _, m in BAD])
def test_bad_scene_exit_2_one_line_naming_the_key(tmp_path, text, match, capsys):
    p = write(tmp_path, text)
    code = main(["run", str(p), "-q"])
    err = capsys.readouterr()
    assert code == 2, err
    lines = [ln for ln in err.err.splitlines() if ln.strip()]
    assert len(lines) == 1 and match in lines[0], lines
    assert not (tmp_path / "out.h5").exists()


def test_missing_scene_file(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.toml")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_only_the_relaxed_shear_modulus_is_one_solve_of_declared_terms(tmp_path):
    s = parse_scene(BASE + "[relax]\nbox = false\n[compute]\nmoduli = ['relaxed']\n"
                    "components = ['G']\n", base=str(tmp_path))
    pr = run_point(s, 0, {})
    res = pr.result
    assert res.status == "ok" and res.n_rhs == 1 and res.n_factorizations == 0
    assert np.isfinite(res.relaxed.G) and np.isnan(res.relaxed.K) and np.isnan(res.relaxed.C).all()
    assert np.isnan(res.affine.G) and res.fields == {}
    assert set(pr.counts["terms"]) == {"area", "perimeter"}  # no tension declared: none built
    assert any("other than G" in x for x in pr.skipped)
    # the same modulus from the full computation
    full = run_point(parse_scene(BASE + "[relax]\nbox = false\n", base=str(tmp_path)), 0, {})
    assert abs(full.result.relaxed.G - res.relaxed.G) <= 1e-12 * abs(res.relaxed.G)
    assert full.result.n_rhs == 3


def test_energies_only_build_no_hessian(tmp_path):
    s = parse_scene(BASE + "[relax]\nenabled = false\n[compute]\nmoduli = []\n",
                    base=str(tmp_path))
    pr = run_point(s, 0, {})
    assert pr.counts["hessian"] == 0 and pr.counts["gradient"] == 1
    assert np.isfinite(pr.result.energy) and pr.result.stress is not None
    assert any("no Hessian" in x for x in pr.skipped)


def test_affine_only_needs_no_factorization(tmp_path):
    s = parse_scene(BASE + "[relax]\nenabled = false\n[compute]\nmoduli = ['affine']\n",
                    base=str(tmp_path))
    pr = run_point(s, 0, {})
    assert pr.counts["hessian"] == 0  # local Hessians only: no sparse matrix
    assert np.isfinite(pr.result.affine.G) and np.isnan(pr.result.relaxed.G)


SWEEP = BASE.replace("cells = 30", "cells = 24") + """
[sweep]
p0 = [3.3, 3.5, 3.7]
r = [0.5, 1.0, 2.0]
"""


def _values(path):
    """Every dataset and the result attributes of a sweep file (no timings / dates)."""
    out = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if "timings" in name:
                return
            if isinstance(obj, h5py.Dataset):
                out[name] = obj[()]
            for k, v in obj.attrs.items():
                if k in ("created", "seconds", "total") or "timings" in name:
                    continue
                out[f"{name}@{k}"] = v
        f.visititems(visit)
    return out


def _equal(a, b):
    assert a.keys() == b.keys()
    for k in a:
        x, y = a[k], b[k]
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), k
        else:
            assert x == y or (isinstance(x, float) and np.isnan(x) and np.isnan(y)), k


def test_dask_local_cluster_equals_serial_to_the_bit(tmp_path):
    pytest.importorskip("distributed")
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    sa = load_scene(write(tmp_path / "a", SWEEP))
    sb = load_scene(write(tmp_path / "b", SWEEP))
    ra = run_scene(sa, workers=1, quiet=True)
    rb = run_scene(sb, workers=2, dask=True, quiet=True)
    assert ra["n_points"] == rb["n_points"] == 9 and ra["status"] == rb["status"]
    _equal(_values(tmp_path / "a" / "out.h5"), _values(tmp_path / "b" / "out.h5"))
    with h5py.File(tmp_path / "a" / "out.h5", "r") as f:
        assert f.attrs["complete"] and len(f["points"]) == 9
        g = f["points/4"]
        assert json.loads(g.attrs["values"]) == {"p0": 3.5, "r": 1.0}
        assert g.attrs["p0"] == 3.5 and g.attrs["r"] == 1.0


def test_processes_equal_serial_and_rerun_skips(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    text = SWEEP.replace("r = [0.5, 1.0, 2.0]", "r = [1.0]")
    ra = run_scene(load_scene(write(tmp_path / "a", text)), workers=1, quiet=True)
    rb = run_scene(load_scene(write(tmp_path / "b", text)), workers=2, quiet=True)
    assert rb["computed"] == ra["computed"] == 3
    _equal(_values(tmp_path / "a" / "out.h5"), _values(tmp_path / "b" / "out.h5"))
    again = run_scene(load_scene(tmp_path / "a" / "s.toml"), workers=1, quiet=True)
    assert again["computed"] == 0 and again["skipped_points"] == 3 == ra["n_points"]


def test_changed_scene_is_refused_unless_forced(tmp_path, capsys):
    p = write(tmp_path, BASE)
    assert main(["run", str(p), "-q", "--workers", "1"]) == 0
    p.write_text(BASE.replace("p0 = 3.5", "p0 = 3.6"))
    capsys.readouterr()
    assert main(["run", str(p), "-q", "--workers", "1"]) == 2
    assert "another scene" in capsys.readouterr().err
    assert main(["run", str(p), "-q", "--workers", "1", "--force"]) == 0
    with h5py.File(tmp_path / "out.h5", "r") as f:
        assert f["points/0"].attrs["p0"] == 3.6


def test_sigkill_midway_leaves_a_valid_file_and_the_rerun_completes_it(tmp_path):
    text = BASE.replace("cells = 30", "cells = 60") + "[sweep]\np0 = [3.2, 3.3, 3.4, 3.5, 3.6, 3.7]\n"
    (tmp_path / "k").mkdir()
    (tmp_path / "ref").mkdir()
    sk = write(tmp_path / "k", text)
    out = tmp_path / "k" / "out.h5"
    proc = subprocess.Popen([sys.executable, "-m", "polymech.cli", "run", str(sk), "-q",
                             "--workers", "1"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    t0 = time.time()
    n = 0
    while time.time() - t0 < 240:
        time.sleep(0.2)
        if proc.poll() is not None:
            break
        try:
            with h5py.File(out, "r") as f:
                n = len(f["points"])
        except (OSError, KeyError):
            n = 0
        if n >= 2:
            break
    assert proc.poll() is None, "the sweep ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    with h5py.File(out, "r") as f:  # opens cleanly, holds the finished points
        kept = sorted(int(k) for k in f["points"])
        assert len(kept) >= 2 and not f.attrs["complete"]
        for k in kept:
            assert "moduli/relaxed" in f["points"][str(k)]
    res = run_scene(load_scene(sk), workers=1, quiet=True)
    assert res["skipped_points"] >= 2 and res["n_points"] == 6
    ref = run_scene(load_scene(write(tmp_path / "ref", text)), workers=1, quiet=True)
    assert ref["computed"] == 6
    _equal(_values(out), _values(tmp_path / "ref" / "out.h5"))
    assert not os.path.exists(str(out) + ".points")  # consolidated


def test_warm_start_needs_one_worker(tmp_path, capsys):
    p = write(tmp_path, BASE + "[sweep]\np0 = [3.4, 3.5]\nwarm_start = true\n")
    assert main(["run", str(p), "-q", "--workers", "2"]) == 2
    assert "warm_start" in capsys.readouterr().err
    assert main(["run", str(p), "-q"]) == 0  # defaults to one worker


def test_scene_with_a_mesh_file_and_cell_data(tmp_path):
    import polymech as pm

    mesh = pm.generate.voronoi(30, seed=2)
    rng = np.random.default_rng(0)
    mesh = mesh.with_cell_data(K=rng.uniform(0.5, 2, 30), A0=np.ones(30),
                               Gamma=np.full(30, 0.8), P0=np.full(30, 3.5))
    pm.write_mesh(mesh, tmp_path / "m.vtu")
    s = parse_scene('[mesh]\nfile = "m.vtu"\n[energy]\nK = "cell_data"\nA0 = "cell_data"\n'
                    'Gamma = "cell_data"\nP0 = "cell_data"\n[output]\nfile = "o.h5"\n',
                    base=str(tmp_path))
    pr = run_point(s, 0, {})
    assert pr.result.status == "ok"
    np.testing.assert_allclose(pr.result.model.cell_parameters()["K"][:5],
                               mesh.cell_data["K"][:5])


def test_aggregate_over_seeds_with_one_component(tmp_path):
    """Mean ± SE over seeds when only G is asked for (the other moduli are NaN in every row and
    must not split the groups): the README's sweep example."""
    text = BASE.replace("[output]", """[compute]
moduli = ["relaxed"]
components = ["G"]
[sweep]
p0 = [3.3, 3.6]
seed = [1, 2]
[output]
aggregate = "seed"
plot = true""")
    res = run_scene(load_scene(write(tmp_path, text)), workers=1, quiet=True)
    assert res["computed"] == 4
    import csv
    rows = list(csv.DictReader(open(tmp_path / "out.by_seed.csv")))
    assert [r["p0"] for r in rows] == ["3.3", "3.6"]
    assert all(r["n"] == "2" for r in rows) and all(np.isfinite(float(r["G_se"])) for r in rows)
    assert set(rows[0]) == {"p0", "n", "n_flagged", "G", "G_se"}
    assert (tmp_path / "out.png").exists()
