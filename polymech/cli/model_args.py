"""Command-line options that define the energy (model) of a run, and the model they build."""

from __future__ import annotations

from .common import number


def add_model_arguments(p):
    """--p0, --r, --tension."""
    p.add_argument("--p0", type=number("--p0"), help="preferred shape index (with --r)")
    p.add_argument("--r", type=number("--r", low=0), help="rigidity ratio Gamma / (K A0)")
    p.add_argument("--tension", type=number("--tension"), default=0.0,
                   help="uniform line tension Lambda per edge")


def build_model(args, mesh):
    """The :class:`~polymech.model.Model` the options describe, on ``mesh``."""
    from ..model import Model

    return Model.vertex_model(mesh, args.p0, args.r,
                              tension=args.tension if args.tension else None)
