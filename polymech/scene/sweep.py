"""Running a scene: every sweep point once, by one writer, on any executor; resumable.

The results file (``[output] file``) is rewritten atomically (temporary file, then rename)
after every finished point, so a killed run (Ctrl-C or ``kill -9``) leaves a valid file that
holds every point finished so far. While the sweep runs, each finished point lives in its own
results file under ``FILE.points/`` (written atomically as well) and the main file links it
(HDF5 external links: ``/points/<k>`` reads like a group); once every point is done the main
file is consolidated into one self-contained file and the folder removed. A rerun of the same
scene skips the points already there; a rerun of a *changed* scene against the file is refused
unless ``force``. Points are computed by workers (local processes, a Dask cluster) and only
the main process writes.
"""

from __future__ import annotations

import datetime as _dt
import json
import logging
import os
import shutil
import time

import numpy as np

from .._version import __version__
from ..errors import SceneError
from ..io.results import atomic_path, write_result_group
from .point import run_point

log = logging.getLogger(__name__)

SCHEMA = "polymech-sweep"
SCHEMA_VERSION = 1


def _points_dir(path):
    return os.fspath(path) + ".points"


def existing_points(scene, path, force=False) -> set:
    """Indices of the points already in the results file ``path`` (its scene must be this
    one, else :class:`SceneError` unless ``force``, which discards the file)."""
    import h5py

    path = os.fspath(path)
    if not os.path.exists(path):
        return set()
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        if force:
            return _discard(path)
        raise SceneError(f"{path}: exists but is not a readable HDF5 file ({exc}); remove it "
                         "or run with --force") from None
    with f:
        if f.attrs.get("schema") != SCHEMA or f.attrs.get("scene_digest") != scene.digest():
            if force:
                f.close()
                return _discard(path)
            what = ("a results file of another scene" if f.attrs.get("schema") == SCHEMA
                    else "not a sweep file of polymech")
            raise SceneError(f"{path}: is {what}; refusing to mix (rerun with --force to "
                             "start over, or change [output] file)")
        done = set()
        pts = f.get("points")
        if pts is not None:
            for k in pts:
                try:
                    pts[k]  # an external link whose file is gone raises
                    done.add(int(k))
                except KeyError:
                    continue
    return done


def _discard(path):
    os.remove(path)
    shutil.rmtree(_points_dir(path), ignore_errors=True)
    return set()


def _write_point(scene, path, pr):
    """The point's own results file, atomically."""
    import h5py

    folder = _points_dir(path)
    os.makedirs(folder, exist_ok=True)
    target = os.path.join(folder, f"{pr.index}.h5")
    with atomic_path(target) as tmp:
        with h5py.File(tmp, "w") as f:
            write_result_group(f, pr.result, pr.result.model)
            if not np.isfinite(pr.result.relaxed.C).all() and "relaxed" not in \
                    scene.compute["moduli"] and "moduli/relaxed" in f:
                del f["moduli/relaxed"]
            if "affine" not in scene.compute["moduli"] and "moduli/affine" in f:
                del f["moduli/affine"]
            f.attrs["index"] = pr.index
            for k, v in pr.values.items():
                f.attrs[k] = v
            for k, v in pr.result.meta.items():
                if k in ("p0", "r", "tension") and k not in pr.values:
                    f.attrs[k] = v
            f.attrs["values"] = json.dumps(pr.values)
            f.attrs["skipped"] = json.dumps(pr.skipped)
            f.attrs["counts"] = json.dumps(pr.counts)
            f.attrs["seconds"] = pr.seconds
    return target


def _write_main(scene, path, done, consolidate=False):
    """Rewrite the main file atomically: attributes and a link (or, consolidated, a copy) of
    every finished point."""
    import h5py

    path = os.fspath(path)
    folder = _points_dir(path)
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs.update({"schema": SCHEMA, "schema_version": SCHEMA_VERSION,
                            "polymech_version": __version__,
                            "created": _dt.datetime.now(_dt.timezone.utc).isoformat(),
                            "scene": scene.source, "scene_digest": scene.digest(),
                            "axes": json.dumps(scene.axes), "n_points": len(scene.points()),
                            "complete": len(done) == len(scene.points())})
            g = f.create_group("points")
            for k in sorted(done):
                src = os.path.join(folder, f"{k}.h5")
                if consolidate:
                    with h5py.File(src, "r") as s:
                        dst = g.create_group(str(k))
                        for name in s:
                            s.copy(s[name], dst, name=name)
                        dst.attrs.update(dict(s.attrs))
                else:
                    g[str(k)] = h5py.ExternalLink(os.path.relpath(src, os.path.dirname(
                        os.path.abspath(path))), "/")
    if consolidate:
        shutil.rmtree(folder, ignore_errors=True)


def _label(values):
    return ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                     for k, v in values.items()) or "single point"


def run_scene(scene, *, workers=1, dask=False, scheduler=None, force=False, progress=None,
              quiet=None):
    """Run every point of ``scene`` not yet in its results file.

    Parameters
    ----------
    scene : Scene
    workers : int
        Local worker processes (1: in this process).
    dask : bool
        A Dask ``LocalCluster`` of ``workers`` processes.
    scheduler : str, optional
        The address of a running Dask scheduler (``tcp://host:8786``).
    force : bool
        Discard a results file made by another scene.
    progress : callable, optional
        Called as ``progress(done, total, point_result)`` after every finished point (and
        once as ``progress(done, total, None)`` before the first): the command line's bar.
    quiet : ignored
        (Kept for callers of earlier versions: the library reports nothing by itself.)

    Returns
    -------
    dict
        ``file``, ``n_points``, ``computed``, ``skipped_points`` (already there), ``status``
        counts, ``seconds``, ``csv`` and ``plot`` paths.
    """
    t0 = time.perf_counter()
    path = scene.path(scene.output["file"])
    pts = scene.points()
    done = existing_points(scene, path, force=force)
    todo = [(k, v) for k, v in enumerate(pts) if k not in done]
    if scene.warm_start and (workers > 1 or dask or scheduler):
        raise SceneError("[sweep] warm_start runs the points one after the other: use one "
                         "local worker (--workers 1)")
    statuses = {}
    if progress is not None:
        progress(len(done), len(pts), None)
    for pr in _execute(scene, todo, workers, dask, scheduler):
        _write_point(scene, path, pr)
        done.add(pr.index)
        _write_main(scene, path, done)
        statuses[str(pr.result.status)] = statuses.get(str(pr.result.status), 0) + 1
        log.info("point %d (%s): %s in %.1f s", pr.index, _label(pr.values), pr.result.status,
                 pr.seconds)
        if progress is not None:
            progress(len(done), len(pts), pr)
    if len(done) == len(pts) and os.path.isdir(_points_dir(path)):
        _write_main(scene, path, done, consolidate=True)
    out = {"file": path, "n_points": len(pts), "computed": len(todo),
           "skipped_points": len(pts) - len(todo), "status": statuses,
           "seconds": time.perf_counter() - t0}
    if len(done) == len(pts):
        from .summary import summarize

        out.update(summarize(scene, path))
    return out


def _execute(scene, todo, workers, dask, scheduler):
    """Yield PointResults as they finish."""
    if not todo:
        return
    if scheduler or dask:
        yield from _dask(scene, todo, workers, scheduler)
        return
    if workers <= 1:
        prev = None
        for k, v in todo:
            pr = run_point(scene, k, v) if not (scene.warm_start and prev is not None) else \
                _warm(scene, k, v, prev)
            prev = pr
            yield pr
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as ex:
        futs = [ex.submit(run_point, scene, k, v) for k, v in todo]
        try:
            for fut in as_completed(futs):
                yield fut.result()
        except BaseException:
            for fut in futs:
                fut.cancel()
            raise


def _warm(scene, k, v, prev):
    """Point ``k`` started from the relaxed state of the previous point (a warm start may land
    in another local minimum than a cold one: the result says it was warm)."""
    pr = run_point(scene, k, v, start=prev.result.mesh)
    pr.skipped.append("cold start (warm start from the previous point's relaxed state)")
    return pr


def _dask(scene, todo, workers, scheduler):
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise SceneError("--dask / --scheduler need Dask: pip install 'polymech[dask]'") \
            from None
    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        cluster = LocalCluster(n_workers=max(workers, 1), threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    try:
        futs = [client.submit(run_point, scene, k, v, pure=False) for k, v in todo]
        for fut in as_completed(futs):
            yield fut.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
