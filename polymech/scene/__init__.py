"""Scenes (TOML files that declare what to model and compute — and nothing else is done) and
resumable sweeps over their parameters, on local processes or a Dask cluster."""

from .point import PointResult, build_mesh, build_model, run_point
from .schema import Scene, load_scene, parse_scene
from .summary import aggregate, summarize, summary_rows
from .sweep import existing_points, run_scene

__all__ = ["Scene", "load_scene", "parse_scene", "run_scene", "run_point", "PointResult",
           "build_mesh", "build_model", "existing_points", "summary_rows", "summarize",
           "aggregate"]
