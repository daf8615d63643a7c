"""The sweep machinery: a 4 × 4 sweep on 2 local workers against serial, and the per-point
overhead of scenes (parsing, scheduling, file writes) against bare ``compute_moduli`` calls.

    python benchmarks/bench_sweep.py [--cells 100] [--repeat 3] [--out benchmarks/results/sweep.txt]

All in one run on this machine (medians of ``--repeat``): the wall time of the whole sweep
serial (``--workers 1``), on 2 local processes and on a 2-worker Dask LocalCluster (cluster
start-up included, as a user meets it); and per point: a bare ``compute_moduli`` of the same
mesh and model, ``run_point`` (scene objects, thread limits), and ``run_scene`` per point
(atomic point files, main-file rewrite, final consolidation, CSV).
"""

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

SCENE = """
[mesh]
generate = "voronoi"
cells = {cells}
seed = 1
[energy]
p0 = 3.5
r = 1.0
[sweep]
p0 = [3.2, 3.4, 3.6, 3.8]
r = [0.25, 0.5, 1.0, 2.0]
[output]
file = "out.h5"
"""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)

    import polymech as pm
    from polymech.scene import parse_scene, run_point, run_scene

    text = SCENE.format(cells=args.cells)
    lines = []

    def timed(fn):
        ts = []
        for _ in range(args.repeat):
            with tempfile.TemporaryDirectory() as d:
                s = parse_scene(text, base=d)
                t = time.perf_counter()
                fn(s)
                ts.append(time.perf_counter() - t)
        return statistics.median(ts)

    serial = timed(lambda s: run_scene(s, workers=1, quiet=True))
    procs = timed(lambda s: run_scene(s, workers=2, quiet=True))
    dask = timed(lambda s: run_scene(s, workers=2, dask=True, quiet=True))
    n = 16
    s = parse_scene(text, base=tempfile.gettempdir())
    pts = s.points()
    mesh = pm.generate.voronoi(args.cells, seed=1)
    bare = []
    for v in pts:
        t = time.perf_counter()
        pm.compute_moduli(pm.Model.vertex_model(mesh, v["p0"], v["r"]), mesh)
        bare.append(time.perf_counter() - t)
    rp = []
    for k, v in enumerate(pts):
        t = time.perf_counter()
        run_point(s, k, v)
        rp.append(time.perf_counter() - t)
    b, r = sum(bare) / n, sum(rp) / n
    lines += [f"4 x 4 sweep of {args.cells}-cell Voronoi tissues (medians of {args.repeat}, "
              "2-core machine)",
              f"{'executor':<28}{'wall s':>9}{'vs serial':>11}",
              f"{'serial (--workers 1)':<28}{serial:9.2f}{1.0:11.2f}",
              f"{'2 local processes':<28}{procs:9.2f}{serial / procs:11.2f}",
              f"{'Dask LocalCluster, 2':<28}{dask:9.2f}{serial / dask:11.2f}",
              "",
              f"per point [s]: bare compute_moduli {b:.3f}, run_point {r:.3f} "
              f"(+{(r - b) * 1e3:.1f} ms), run_scene serial {serial / n:.3f} "
              f"(+{(serial / n - b) * 1e3:.1f} ms: files, links, consolidation, CSV)"]
    print("\n".join(lines))
    if args.out:
        Path(args.out).write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
