"""Segmentation images → meshes: time per image size and style, and what each style gives.

    python benchmarks/bench_segmentation.py [--sizes 512 1024 2048]

Prints one row per (size, style): cells, vertices, seconds for image → mesh, and the ratio of
the time to the pixel count (µs per megapixel… per pixel), so that the linear scaling shows.
"""

import argparse
import time

import numpy as np

from polymech.io.labels import image_to_mesh
from polymech.io.synthetic import render, synthetic_tissue


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="+", default=[512, 1024, 2048])
    ap.add_argument("--cell-px", type=float, default=1024.0, help="mean cell area in px^2")
    a = ap.parse_args(argv)
    print(f"{'size':>6} {'style':>10} {'cells':>7} {'verts':>7} {'seconds':>8} {'ns/px':>7}")
    for S in a.sizes:
        n = int(S * S / a.cell_px)
        L = synthetic_tissue(n, (S, S), seed=0, lloyd=1)
        for style, w in (("labels", 1), ("lines", 2), ("membrane", 1)):
            img = render(L, style, width=w)
            t = time.perf_counter()
            mesh, info = image_to_mesh(img)
            dt = time.perf_counter() - t
            print(f"{S:>6} {style + str(w):>10} {mesh.n_cells:>7} {mesh.n_vertices:>7} "
                  f"{dt:>8.3f} {1e9 * dt / (S * S):>7.0f}")


if __name__ == "__main__":
    main()
