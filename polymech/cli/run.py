"""``polymech run SCENE.toml``: a scene and its sweep (CONVENTIONS.md §6)."""

from __future__ import annotations

import os
import sys
import time

from .common import EXIT_FLAGGED, EXIT_OK, integer, print_json


def add_parser(sub):
    r = sub.add_parser("run", help="run a scene (and its sweep) from a TOML file")
    r.add_argument("scene")
    r.add_argument("--workers", type=integer("--workers", low=1, high=4096),
                   default=None, help="local worker processes (default: the number of cores)")
    r.add_argument("--dask", action="store_true",
                   help="run the points on a Dask LocalCluster of --workers processes")
    r.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the points on the Dask cluster of this scheduler (tcp://host:8786)")
    r.add_argument("--force", action="store_true",
                   help="start over when the results file belongs to another scene")
    r.add_argument("--check-only", action="store_true",
                   help="validate the scene and print its points; compute nothing")
    r.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")


class SweepProgress:
    """Progress of a sweep on stderr: a tqdm bar on a terminal, a line per point otherwise."""

    def __init__(self):
        self.bar, self.t0 = None, time.perf_counter()

    def __call__(self, done, total, pr):
        if pr is None:
            if sys.stderr.isatty():
                from tqdm import tqdm

                self.bar = tqdm(total=total, initial=done, unit="point", file=sys.stderr,
                                desc="polymech run")
            elif done:
                print(f"polymech run: {done}/{total} points already in the file",
                      file=sys.stderr, flush=True)
            return
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix_str(str(pr.result.status))
            return
        values = ", ".join(f"{k}={v:g}" for k, v in pr.values.items()) or "single point"
        print(f"polymech run: point {pr.index} ({values}) {pr.result.status} in "
              f"{pr.seconds:.1f} s — {done}/{total} done, {time.perf_counter() - self.t0:.0f} s "
              "elapsed", file=sys.stderr, flush=True)

    def close(self):
        """Close the bar (if any)."""
        if self.bar is not None:
            self.bar.close()


def run(args, argv):
    from ..errors import SceneError
    from ..io import check_output
    from ..scene import load_scene, run_scene

    scene = load_scene(args.scene)
    if args.dask and args.scheduler:
        raise SceneError("give --dask (a local cluster) or --scheduler ADDRESS, not both")
    out_file = scene.path(scene.output["file"])
    check_output(out_file, (".h5", ".hdf5"), "[output] file", inputs=(args.scene,))
    pts = scene.points()
    if args.check_only:
        info = {"scene": args.scene, "valid": True, "n_points": len(pts), "axes": scene.axes,
                "file": out_file}
        if args.json:
            print_json(info)
        else:
            print(f"{args.scene}: valid, {len(pts)} point(s) over "
                  f"{', '.join(scene.axes) or 'no axis'} -> {out_file}")
        return EXIT_OK
    workers = args.workers or (1 if scene.warm_start else (os.cpu_count() or 1))
    bar = None if args.quiet else SweepProgress()
    try:
        res = run_scene(scene, workers=workers, dask=args.dask, scheduler=args.scheduler,
                        force=args.force, progress=bar)
    finally:
        if bar is not None:
            bar.close()
    if args.json:
        print_json({k: v for k, v in res.items() if k != "table"})
    else:
        print(f"{res['file']}: {res['n_points']} point(s), {res['computed']} computed, "
              f"{res['skipped_points']} already there; status {res['status'] or '{}'}; "
              f"{res['seconds']:.1f} s")
        if res.get("table"):
            print(res["table"])
        for k in ("csv", "aggregate_csv", "plot"):
            if res.get(k):
                print(f"{k}: {res[k]}")
    flagged = sum(v for k, v in res["status"].items() if k != "ok")
    if flagged:
        print(f"polymech: {flagged} point(s) flagged (see the status column of the CSV)",
              file=sys.stderr)
        return EXIT_FLAGGED
    return EXIT_OK
