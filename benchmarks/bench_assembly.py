"""Hessian assembly against one energy + gradient on periodic Voronoi tissue, 10^3 – 10^5 cells
(issue 10: H ≤ 3 × (E+g) at 10^4 and 10^5), side by side in one run:

* ``morton``: the mesh as ``pm.generate.voronoi`` builds it (cells numbered along a Morton
  curve of their seeds, vertices in the order the cells first visit them), chunks of
  ``assembly.CHUNK`` elements (the library's setting);
* ``morton, chunk 20000``: the same mesh with the previous chunk size;
* ``random``: the same tessellation with its cells in random order (vertices renumbered
  accordingly), as the generator numbered them before; library chunks.

    python benchmarks/bench_assembly.py [--sizes 1000 10000 100000] [--repeat 7] [--seed 1]

Medians of ``--repeat`` evaluations at the generated state (the pattern is built before
timing). "H" is the upper triangle as assembled, what Newton and PARDISO take.
"""

import argparse
import statistics
import time

import numpy as np


def _median(f, repeat):
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def _shuffled(mesh, seed):
    """The same tiling with its cells in random order (vertices renumbered by first visit)."""
    import polymech as pm

    rng = np.random.default_rng(seed)
    order = rng.permutation(mesh.n_cells)
    Y = mesh.corner_positions()
    sides = np.diff(mesh.offsets)
    pos = np.concatenate([np.arange(mesh.offsets[c], mesh.offsets[c + 1]) for c in order])
    offsets = np.concatenate([[0], np.cumsum(sides[order])])
    return pm.PolygonMesh.from_corners(Y[pos], offsets, box=mesh.box, tol=1e-7)


def _time(mesh, repeat):
    import polymech as pm

    asm = pm.Model.vertex_model(mesh, 3.5, 1.0).assembler
    Y = mesh.corner_positions()
    asm.evaluate(Y, order=2, mixed=False)
    eg = _median(lambda: asm.evaluate(Y, order=1, mixed=False), repeat)
    h = _median(lambda: asm.evaluate(Y, order=2, mixed=False), repeat)
    return eg, h


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=[1000, 10000, 100000])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    import polymech as pm
    from polymech import assembly

    print(f"{'N':>7} {'variant':<22} {'E+g ms':>8} {'H ms':>8} {'H/(E+g)':>8} {'H / lib H':>10}")
    print("-" * 68)
    chunk = assembly.CHUNK
    for n in args.sizes:
        mesh = pm.generate.voronoi(n, seed=args.seed)
        rows = []
        rows.append(("morton", *_time(mesh, args.repeat)))
        assembly.CHUNK = 20000
        try:
            rows.append(("morton, chunk 20000", *_time(mesh, args.repeat)))
        finally:
            assembly.CHUNK = chunk
        rows.append(("random", *_time(_shuffled(mesh, args.seed), args.repeat)))
        h_lib = rows[0][2]
        for name, eg, h in rows:
            print(f"{n:>7} {name:<22} {1e3 * eg:>8.1f} {1e3 * h:>8.1f} {h / eg:>8.2f} "
                  f"{h / h_lib:>10.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
