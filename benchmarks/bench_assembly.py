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

A second table times what a periodic Newton step and the moduli add to H: the strain columns
(Ξ and ∂²E/∂e², ``mixed=True``), and the Hessian diagonal (FIRE's masses); side by side, the
products h G X of every element from the terms' factors (``Local.matvec``) against the
unpacked dense blocks (``Local.full()`` and a batched matmul: what ``evaluate`` does, its
packed blocks made for H anyway), and the diagonal of the local Hessians from the factors
(``Local.diagonal``: what ``Assembler.diagonal`` does) against the packed blocks' diagonal
rows (as it did before), both with the local terms' evaluation.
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


def _assembler(mesh, mixed=False):
    """The vertex model's assembler on ``mesh`` with its pattern built, and the corners."""
    import polymech as pm

    asm = pm.Model.vertex_model(mesh, 3.5, 1.0).assembler
    Y = mesh.corner_positions()
    asm.evaluate(Y, order=2, mixed=mixed)
    return asm, Y


def _time(mesh, repeat):
    asm, Y = _assembler(mesh)
    eg = _median(lambda: asm.evaluate(Y, order=1, mixed=False), repeat)
    h = _median(lambda: asm.evaluate(Y, order=2, mixed=False), repeat)
    return eg, h


def _mixed(mesh, repeat):
    """(H ms, H + mixed ms, diagonal ms, h G X from the factors ms, from dense blocks ms,
    local diagonals from the factors ms, from packed blocks ms)."""
    from polymech.assembly import _strain_columns
    from polymech.energy.base import packed_layout
    from polymech.geometry import gather

    asm, Y = _assembler(mesh, mixed=True)
    h = _median(lambda: asm.evaluate(Y, order=2, mixed=False), repeat)
    hm = _median(lambda: asm.evaluate(Y, order=2, mixed=True), repeat)
    dg = _median(lambda: asm.diagonal(Y, mixed=False), repeat)
    chunks = [(s, lo, hi) for s in asm.sets for lo, hi in s.chunks()]

    def local(s, lo, hi):
        return asm._local(s, gather(Y, s.pos[lo:hi]), s.ids[lo:hi], 2)

    blocks = []
    for s, lo, hi in chunks:
        loc = local(s, lo, hi)
        loc.assemble()
        blocks.append((loc, _strain_columns(gather(Y, s.pos[lo:hi]))))

    def factors():
        for loc, V in blocks:
            loc.matvec(V)

    def dense():
        for loc, V in blocks:
            dX = np.ascontiguousarray(V.transpose(2, 0, 1))  # (n, 2m, 3)
            np.matmul(np.ascontiguousarray(np.moveaxis(loc.full(), -1, 0)), dX)

    def diag_packed():  # as before: the packed blocks, their diagonal rows
        for s, lo, hi in chunks:
            local(s, lo, hi).assemble()[packed_layout(s.m).off]

    def diag_factors():  # the library: Local.diagonal
        for s, lo, hi in chunks:
            local(s, lo, hi).diagonal()

    return (h, hm, dg, _median(factors, repeat), _median(dense, repeat),
            _median(diag_factors, repeat), _median(diag_packed, repeat))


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
    mixed = []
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
        mixed.append((n, *_mixed(mesh, args.repeat)))
    print()
    print(f"{'N':>7} {'H ms':>8} {'H+mixed':>8} {'diag ms':>8} {'hGX fact':>9} {'hGX dense':>10} "
          f"{'dense/fact':>10} {'dg fact':>8} {'dg packed':>10} {'packed/fact':>11}")
    print("-" * 98)
    for n, h, hm, dg, fa, de, df, dp in mixed:
        print(f"{n:>7} {1e3 * h:>8.1f} {1e3 * hm:>8.1f} {1e3 * dg:>8.1f} {1e3 * fa:>9.1f} "
              f"{1e3 * de:>10.1f} {de / fa:>10.2f} {1e3 * df:>8.1f} {1e3 * dp:>10.1f} "
              f"{dp / df:>11.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
