"""The seed paper's figures, regenerated: Fig. 3(d-f), Fig. 4 and Fig. 5 (simulation dots on
the mean-field lines), and a render of a T1-relaxed Voronoi tissue with per-edge tension.

    python examples/seed_figures.py [--out docs/img] [--only fig3 fig4 fig5 render]
                                    [--nx 4] [--ny 4] [--cells 400]

The PNGs in docs/img (and the README) are made by this script with its defaults. Each figure's
dots come from relaxing a hexagonal mesh (``--nx`` x ``--ny`` cells; Fig. 3 and 5 use 2 x 2)
at every point; the script prints the largest relative deviation of the dots from the mean
field and exits with status 1 if it exceeds 1e-8 (absolute where the value is 0; the affine
moduli where the mean field has a unique value).
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import polymech as pm
from polymech.plot import seed

HERE = Path(__file__).resolve().parent
TOL = 1e-8
PARTS = ("fig3", "fig4", "fig5", "render")


def render_voronoi(out, cells=400, seed_=1):
    """A T1-relaxed periodic Voronoi tissue (p0 = 3.6, Γ = 1, per-edge Λ uniform in
    [0, 0.05]) written to a results file and rendered: shape index and the shear field."""
    mesh = pm.generate.voronoi(cells, seed=seed_)
    rng = np.random.default_rng(seed_)
    model = pm.Model(mesh, [pm.AreaElasticity(1.0, 1.0), pm.PerimeterElasticity(1.0, 3.6),
                            pm.LineTension(rng.uniform(0.0, 0.05, mesh.topology.edges.n))])
    res = pm.compute_moduli(model, mesh)
    from polymech.io.render import render

    with tempfile.TemporaryDirectory() as tmp:  # the results file, as a user would have it
        h5 = Path(tmp) / "voronoi.h5"
        pm.write_results(h5, res, input_mesh=mesh, command="examples/seed_figures.py")
        render(h5, out, cells="shape_index", arrows="u_xy", size=(1000, 800),
               arrow_length=1.5)
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(HERE.parent / "docs" / "img"))
    ap.add_argument("--only", nargs="+", choices=PARTS, default=list(PARTS))
    ap.add_argument("--nx", type=int, default=4, help="Fig. 4 hexagonal mesh columns")
    ap.add_argument("--ny", type=int, default=4)
    ap.add_argument("--shade", type=int, default=12,
                    help="Fig. 4: values of p0 > p* of the shaded constrained range")
    ap.add_argument("--cells", type=int, default=400, help="cells of the rendered tissue")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    worst = 0.0
    if "fig3" in args.only:
        t = time.perf_counter()
        d = seed.fig3_data()
        seed.fig3(d, out / "fig3.png")
        worst = max(worst, d["max_rel_dev"])
        print(f"fig3: {len(d['r'])} r x {len(d['p0'])} p0, largest relative deviation "
              f"{d['max_rel_dev']:.2e} ({time.perf_counter() - t:.1f} s) -> {out / 'fig3.png'}")
    if "fig4" in args.only:
        t = time.perf_counter()
        d = seed.fig4_data(pm.generate.hexagonal(args.nx, args.ny), n_shade=args.shade)
        seed.fig4(d, out / "fig4.png")
        worst = max(worst, d["dev_relaxed"], d["dev_affine"])
        print(f"fig4: {d['n_cells']} cells, {len(d['p0'])} p0 at r = {d['r']:g}, largest "
              f"relative deviation relaxed {d['dev_relaxed']:.2e} affine "
              f"{d['dev_affine']:.2e} ({time.perf_counter() - t:.1f} s) -> {out / 'fig4.png'}")
    if "fig5" in args.only:
        t = time.perf_counter()
        d = seed.fig5_data()
        seed.fig5(d, out / "fig5.png")
        worst = max(worst, d["max_rel_dev"])
        print(f"fig5: {len(d['p0'])} points, largest relative deviation "
              f"{d['max_rel_dev']:.2e} ({time.perf_counter() - t:.1f} s) -> {out / 'fig5.png'}")
    if "render" in args.only:
        t = time.perf_counter()
        res = render_voronoi(out / "render_voronoi.png", args.cells)
        print(f"render: {res.mesh.n_cells} cells, {res.n_t1} T1, status {res.status}, "
              f"G = {res.relaxed.G:.6g} ({time.perf_counter() - t:.1f} s) -> "
              f"{out / 'render_voronoi.png'}")
    print(f"largest relative deviation from the mean field: {worst:.2e}")
    return 0 if worst <= TOL else 1


if __name__ == "__main__":
    sys.exit(main())
