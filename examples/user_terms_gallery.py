"""The gallery of user-defined energy terms (docs/user_terms.md): what each does to the moduli.

    python examples/user_terms_gallery.py [--nx 8 --ny 8] [--p0 3.6] [--r 1] [--voronoi N]

Starting from the vertex model (K = A0 = 1, Γ = r, P0 = p0) on a hexagonal lattice (or a
periodic Voronoi tiling with ``--voronoi N``), each gallery term of ``examples/terms/gallery.py``
is added in turn; the mesh is relaxed (vertices and box) and the affine and relaxed moduli come
from the sparse Schur complement, the term's derivatives from JAX. The script prints one row
per model (C11, C22, C12, C66, G, K of the relaxed response) and the change of G and K
against the plain vertex model, and checks the re-implemented vertex model
(``examples/terms/vertex_model.py``) against the built-in one. Exits 1 if that check fails or
a state is flagged.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

import polymech as pm
from polymech.energy.user_files import load_function

HERE = Path(__file__).resolve().parent
GALLERY = HERE / "terms" / "gallery.py"
VERTEX = HERE / "terms" / "vertex_model.py"


def models(mesh, p0, r):
    """(label, list of terms) of every row of the table."""
    base = list(pm.Model.vertex_model(mesh, p0, r).terms)
    g = lambda name: load_function(GALLERY, name)  # noqa: E731
    v = lambda name: load_function(VERTEX, name)  # noqa: E731
    return [
        ("vertex model (built-in)", base),
        ("vertex model (user terms)", [pm.CellTerm(v("area_elasticity"), K=1.0, A0=1.0),
                                       pm.CellTerm(v("perimeter_elasticity"), Gamma=r, P0=p0)]),
        ("+ anisotropic tension lam=0.1 alpha=0.5",
         base + [pm.EdgeTerm(g("anisotropic_tension"), lam=0.1, alpha=0.5)]),
        ("+ shape-index penalty beta=0.5 q0=3.5",
         base + [pm.CellTerm(g("shape_index_penalty"), beta=0.5, q0=3.5)]),
        ("+ shape-index penalty beta=0.5 q0=4.0",
         base + [pm.CellTerm(g("shape_index_penalty"), beta=0.5, q0=4.0)]),
        ("+ elongation penalty kappa=1",
         base + [pm.CellTerm(g("elongation_penalty"), kappa=1.0)]),
    ]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nx", type=int, default=8)
    ap.add_argument("--ny", type=int, default=8)
    ap.add_argument("--voronoi", type=int, default=None, metavar="N",
                    help="a periodic Voronoi tiling of N cells (seed 1) instead")
    ap.add_argument("--p0", type=float, default=3.6)
    ap.add_argument("--r", type=float, default=1.0)
    args = ap.parse_args(argv)

    mesh = (pm.generate.voronoi(args.voronoi, seed=1) if args.voronoi
            else pm.generate.hexagonal(args.nx, args.ny))
    print(f"{mesh.n_cells} cells; vertex model p0 = {args.p0}, r = {args.r}")
    head = (f"{'model':42} {'C11':>9} {'C22':>9} {'C12':>9} {'C66':>9} {'G':>9} {'K':>9} "
            f"{'dG':>9} {'dK':>9} {'status':>8}")
    print(head)
    print("-" * len(head))
    ok, ref, rows = True, None, {}
    for label, terms in models(mesh, args.p0, args.r):
        res = pm.compute_moduli(pm.Model(mesh, terms), mesh)
        C = res.relaxed.C
        ref = ref or res
        rows[label] = res
        ok &= bool(res.ok)
        print(f"{label:42} {C[0, 0]:9.5f} {C[1, 1]:9.5f} {C[0, 1]:9.5f} {C[2, 2]:9.5f} "
              f"{res.relaxed.G:9.5f} {res.relaxed.K:9.5f} {res.relaxed.G - ref.relaxed.G:+9.5f} "
              f"{res.relaxed.K - ref.relaxed.K:+9.5f} {res.status:>8}")
    a, b = rows["vertex model (built-in)"], rows["vertex model (user terms)"]
    dev = float(np.abs(a.relaxed.C - b.relaxed.C).max() / np.abs(a.relaxed.C).max())
    print(f"user-term vertex model vs built-in: relaxed C agrees to {dev:.1e} (relative)")
    return 0 if ok and dev < 1e-10 else 1


if __name__ == "__main__":
    sys.exit(main())
