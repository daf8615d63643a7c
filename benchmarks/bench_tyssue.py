"""polymech against tyssue on the same periodic Voronoi meshes: energy + gradient time and
agreement (area and perimeter elasticity, p0 = 3.5, r = 1).

    python benchmarks/bench_tyssue.py --tyssue-python /path/to/venv/bin/python
                                      [--sizes 1000 10000 100000] [--repeat 5]

tyssue lives in its own environment (``python -m venv V && V/bin/pip install tyssue numpy
scipy pandas tables quantities scikit-image``; tyssue 1.1.0's optional C++ mesh generation is
not needed). For every size the mesh is written once (vertices, half-edges, the box) and both
codes evaluate the energy and its gradient on it, each in its own process: the table gives the
medians, the ratio, and how far the energies and gradients agree.
"""

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TYSSUE_SIDE = r'''
import json, sys, time, statistics
import numpy as np, pandas as pd
from tyssue import Sheet, PlanarGeometry
from tyssue.dynamics import effectors, model_factory
d = np.load(sys.argv[1]); repeat = int(sys.argv[2])
V, off, idx, img, box = d["vertices"], d["offsets"], d["indices"], d["images"], d["box"]
n = len(off) - 1
sides = np.diff(off)
face = np.repeat(np.arange(n), sides)
nxt = np.arange(1, len(idx) + 1); nxt[off[1:] - 1] = off[:-1]
vert_df = pd.DataFrame({"x": V[:, 0], "y": V[:, 1]})
edge_df = pd.DataFrame({"srce": idx, "trgt": idx[nxt], "face": face})
face_df = pd.DataFrame(index=np.arange(n))
sheet = Sheet("bench", {"vert": vert_df, "edge": edge_df, "face": face_df})
sheet.update_specs({"settings": {"boundaries": {"x": [0.0, float(box[0, 0])],
                                                "y": [0.0, float(box[1, 1])]}}})
sheet.face_df["area_elasticity"] = 1.0
sheet.face_df["prefered_area"] = 1.0
sheet.face_df["perimeter_elasticity"] = 1.0
sheet.face_df["prefered_perimeter"] = 3.5
sheet.face_df["is_alive"] = 1
model = model_factory([effectors.FaceAreaElasticity, effectors.PerimeterElasticity])
PlanarGeometry.update_all(sheet)
ts = []
for _ in range(repeat):
    t = time.perf_counter()
    PlanarGeometry.update_all(sheet)
    E = model.compute_energy(sheet)
    g = model.compute_gradient(sheet)
    ts.append(time.perf_counter() - t)
g = g.reindex(sheet.vert_df.index).to_numpy()[:, :2]
np.save(sys.argv[3], g)
print(json.dumps({"energy": float(E), "seconds": statistics.median(ts),
                  "area_sum": float(sheet.face_df.area.sum())}))
'''


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tyssue-python", required=True)
    ap.add_argument("--sizes", type=int, nargs="*", default=[1000, 10000, 100000])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)

    import polymech as pm

    lines = [f"{'cells':>8} {'polymech s':>11} {'tyssue s':>10} {'ratio':>7} {'|dE|/E':>9} "
             f"{'max |dg|':>9}"]
    with tempfile.TemporaryDirectory() as d:
        script = Path(d) / "tyssue_side.py"
        script.write_text(TYSSUE_SIDE)
        for n in args.sizes:
            mesh = pm.generate.voronoi(n, seed=1)
            # tyssue unwraps periodic edges by the minimum image: wrap the mesh so that
            # no edge is longer than half the box (true for these meshes)
            f = Path(d) / f"m{n}.npz"
            np.savez(f, vertices=mesh.vertices, offsets=mesh.offsets, indices=mesh.indices,
                     images=mesh.images, box=mesh.box)
            model = pm.Model.vertex_model(mesh, 3.5, 1.0)
            Y = mesh.corner_positions()
            ts = []
            for _ in range(args.repeat):
                t = time.perf_counter()
                ev = model.assembler.evaluate(Y, order=1, mixed=False)
                ts.append(time.perf_counter() - t)
            tp = statistics.median(ts)
            gfile = Path(d) / f"g{n}.npy"
            p = subprocess.run([args.tyssue_python, str(script), str(f), str(args.repeat),
                                str(gfile)], capture_output=True, text=True)
            if p.returncode != 0:
                lines.append(f"{n:>8} tyssue failed: {p.stderr.strip().splitlines()[-1:]}")
                print(lines[-1], flush=True)
                continue
            r = json.loads(p.stdout.strip().splitlines()[-1])
            gt = np.load(gfile)
            dE = abs(r["energy"] - ev.energy) / abs(ev.energy)
            dg = float(np.abs(gt - ev.gradient).max())
            lines.append(f"{n:>8} {tp:11.4f} {r['seconds']:10.4f} {r['seconds'] / tp:7.1f} "
                         f"{dE:9.1e} {dg:9.1e}")
            print(lines[-1], flush=True)
    lines.insert(0, f"energy + gradient, periodic Voronoi, medians of {args.repeat} "
                    "(ratio = tyssue / polymech)")
    text = "\n".join(lines)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
