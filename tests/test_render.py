"""Off-screen renders (pyvista through EGL, no X server): a non-blank picture whose colours
vary over the mesh, arrows that change it, the requested size, one-line errors."""

import numpy as np
import pytest

import polymech as pm
from polymech.cli import main
from polymech.errors import PolymechError
from polymech.io.render import render, title_line

from _export_helpers import t1_result


@pytest.fixture(scope="module")
def results_file(tmp_path_factory):
    mesh, model, res = t1_result()
    path = tmp_path_factory.mktemp("render") / "r.h5"
    pm.write_results(path, res, input_mesh=mesh)
    return path


def _image(path):
    import imageio.v3 as iio

    img = np.asarray(iio.imread(path))
    return img[..., :3].astype(int)


def _red(img):
    return (img[..., 0] > 120) & (img[..., 1] < 80) & (img[..., 2] < 80)


def test_cells_coloured_and_arrows_change_the_picture(results_file, tmp_path):
    plain = render(results_file, tmp_path / "plain.png", cells="shape_index", size=(640, 480))
    arrows = render(results_file, tmp_path / "arrows.png", cells="shape_index",
                    arrows="u_xy", size=(640, 480))
    a, b = _image(plain), _image(arrows)
    assert a.shape == (480, 640, 3)
    white = (a == 255).all(axis=-1)
    assert 0.15 < 1 - white.mean() < 0.95  # the mesh fills part of the picture
    mesh_px = a[~white]
    colours = np.unique(mesh_px // 8, axis=0)  # quantised: antialiasing is not variation
    assert len(colours) > 40  # the colour map varies over the cells
    # the viridis fill spans dark purple to yellow-green: blue-ish and green-ish pixels
    assert ((mesh_px[:, 2] > mesh_px[:, 1] + 30) & (mesh_px[:, 2] > 90)).sum() > 500
    assert ((mesh_px[:, 1] > mesh_px[:, 2] + 30) & (mesh_px[:, 1] > 150)).sum() > 100
    # arrows are red (no red in viridis): absent before, present after
    assert _red(a).sum() == 0
    assert _red(b).sum() > 500
    changed = (np.abs(a - b).sum(axis=-1) > 60).mean()
    assert changed > 0.003


def test_other_fields_tiles_and_sizes(results_file, tmp_path):
    out = render(results_file, tmp_path / "t.png", cells="stress_xy", tile=(2, 2),
                 arrows="displacement", size=(300, 200), title=False)
    img = _image(out)
    assert img.shape == (200, 300, 3) and img.std() > 20
    out = render(results_file, tmp_path / "n.png", cells=None, size=(200, 200))
    assert _image(out).std() > 10


def test_title_names_parameters_moduli_status(results_file):
    res = pm.read_results(results_file)
    t = title_line(res)
    assert "p0 = 3.6" in t and "r = 1" in t and f"G = {res.relaxed.G:.4g}" in t
    assert "status ok" in t and "400 cells" in t


def test_bad_requests(results_file, tmp_path):
    with pytest.raises(PolymechError, match="unknown cell field 'nope'.*stress_xy"):
        render(results_file, tmp_path / "x.png", cells="nope")
    with pytest.raises(PolymechError, match="unknown displacement field 'area'"):
        render(results_file, tmp_path / "x.png", arrows="area")
    with pytest.raises(PolymechError, match="must end in"):
        render(results_file, tmp_path / "x.gif")
    with pytest.raises(PolymechError, match="size"):
        render(results_file, tmp_path / "x.png", size=(4, 4))
    assert not (tmp_path / "x.png").exists()


def test_cli_render(results_file, tmp_path, capsys):
    out = tmp_path / "cli.png"
    assert main(["render", str(results_file), "-o", str(out), "--cells", "pressure",
                 "--arrows", "u_shear", "--size", "320", "240", "--cmap", "magma"]) == 0
    assert _image(out).shape == (240, 320, 3)
    assert main(["render", str(results_file), "-o", str(out), "--cmap", "nocmap"]) == 2
    assert "unknown colour map" in capsys.readouterr().err
