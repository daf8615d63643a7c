"""The seed's Fig. 4 on a shipped mesh: affine and relaxed G, K, Y, ν against p0 at r = 0.1,
side by side with the mean-field theory.

    python examples/hexagonal_moduli.py [--mesh meshes/hexagonal_8x8.vtu] [--r 0.1] [--out DIR]

For every p0 the mesh is relaxed (vertices and box) to its ground state — leaving the hexagonal
saddle for p0 > p* — then the moduli come from the sparse Schur complement. The script prints
the table, writes one HDF5 results file per point, and exits with status 1 if a relaxed modulus
differs from the mean field by more than 1e-8 (relative; absolute where the value is 0).
"""

import argparse
import sys
from pathlib import Path


import polymech as pm
from polymech import meanfield as mf

HERE = Path(__file__).resolve().parent
P0S = [0.5, 1.0, 2.0, 3.0, 3.5, 3.7, 3.9, 4.2, 4.6]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mesh", default=str(HERE.parent / "meshes" / "hexagonal_8x8.vtu"))
    ap.add_argument("--r", type=float, default=0.1)
    ap.add_argument("--p0", type=float, nargs="*", default=P0S)
    ap.add_argument("--out", default="out/hexagonal_moduli")
    args = ap.parse_args(argv)

    mesh = pm.read_mesh(args.mesh)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"mesh {args.mesh}: {mesh.n_cells} cells; r = {args.r}; p* = {mf.P_STAR:.6f}")
    head = (f"{'p0':>5} {'regime':>12} | {'G_aff':>10} {'G':>10} {'G_mf':>10} | {'K_aff':>9} "
            f"{'K':>9} {'K_mf':>9} | {'Y':>9} {'nu':>9} | {'zero':>4} {'status':>6} "
            f"{'rel.dev':>8}")
    print(head)
    print("-" * len(head))
    worst = 0.0
    for p0 in args.p0:
        model = pm.Model.vertex_model(mesh, p0, args.r)
        res = pm.compute_moduli(model, mesh)
        m = mf.mean_field(p0, args.r)
        pm.write_results(out / f"p0_{p0:g}.h5", res, command=" ".join(sys.argv))
        dev = 0.0
        if res.ok:
            for k in ("G", "K", "Y", "nu"):
                got, ref = getattr(res.relaxed, k), float(getattr(m, k))
                dev = max(dev, abs(got - ref) / (abs(ref) if ref != 0 else 1.0))
            worst = max(worst, dev)
        rel, aff = res.relaxed, res.affine
        print(f"{p0:5.2f} {str(m.regime):>12} | {aff.G:10.6f} {rel.G:10.6f} {float(m.G):10.6f} | "
              f"{aff.K:9.5f} {rel.K:9.5f} {float(m.K):9.5f} | {rel.Y:9.5f} {rel.nu:9.5f} | "
              f"{res.n_zero_modes:4d} {res.status:>6} {dev:8.1e}")
    print(f"largest relative deviation from the mean field: {worst:.2e}; results in {out}/")
    return 0 if worst <= 1e-8 else 1


if __name__ == "__main__":
    sys.exit(main())
