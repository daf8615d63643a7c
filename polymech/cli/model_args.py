"""Command-line options that define the energy (model) of a run, and the model they build.

Built-in terms: ``--p0``, ``--r`` (the dimensionless vertex model), ``--tension``. User terms
(CONVENTIONS.md §8): ``--cell-term FILE:FUNC`` and ``--edge-term FILE:FUNC`` (repeatable), with
their parameters from ``--param NAME=VALUE`` (one list shared by all terms, each function's
parameters looked up by name; VALUE a number or the name of a mesh cell-data array), else from
mesh cell data of the same name, else from the function's default. JAX is imported only when a
user term is given.
"""

from __future__ import annotations

import argparse

from .common import number


def _param(s):
    name, sep, value = s.partition("=")
    name = name.strip()
    if not sep or not name.isidentifier() or not value.strip():
        raise argparse.ArgumentTypeError(f"--param expects NAME=VALUE, got {s!r}")
    value = value.strip()
    try:
        float(value)
    except ValueError:
        if not value.isidentifier():
            raise argparse.ArgumentTypeError(
                f"--param {name}: {value!r} is neither a number nor a cell-data name") from None
        return name, value  # the name of a mesh cell-data array
    return name, number(f"--param {name}")(value)


def add_model_arguments(p):
    """--p0, --r, --tension, --cell-term, --edge-term, --param."""
    p.add_argument("--p0", type=number("--p0"), help="preferred shape index (with --r)")
    p.add_argument("--r", type=number("--r", low=0), help="rigidity ratio Gamma / (K A0)")
    p.add_argument("--tension", type=number("--tension"), default=0.0,
                   help="uniform line tension Lambda per edge")
    p.add_argument("--cell-term", action="append", default=[], metavar="FILE:FUNC",
                   help="add the user cell energy FUNC(xp, xy, ...) of the Python file FILE "
                        "(repeatable; needs the 'jax' extra)")
    p.add_argument("--edge-term", action="append", default=[], metavar="FILE:FUNC",
                   help="add the user edge energy FUNC(xp, a, b, ...) (repeatable)")
    p.add_argument("--param", action="append", default=[], type=_param, metavar="NAME=VALUE",
                   help="a user-term parameter: a number or a mesh cell-data name (repeatable)")


def user_terms(args, mesh):
    """The user terms the options name, loaded and checked (empty without any)."""
    from ..errors import PolymechError

    specs = [("cell", s, "--cell-term") for s in getattr(args, "cell_term", [])] + \
            [("edge", s, "--edge-term") for s in getattr(args, "edge_term", [])]
    params = {}
    for name, value in getattr(args, "param", []):
        if name in params:
            raise PolymechError(f"--param {name} given twice")
        params[name] = value
    if not specs:
        if params:
            raise PolymechError("--param sets parameters of user terms: give --cell-term or "
                                "--edge-term")
        return []
    from ..energy.user_files import load_term, parse_spec, term_parameters, load_function

    terms, used = [], set()
    for kind, spec, option in specs:
        file, func = parse_spec(spec, option)
        term = load_term(file, func, kind, params, mesh, strict=False)
        used.update(term_parameters(load_function(file, func), kind)[0])
        terms.append(term)
    unused = sorted(set(params) - used)
    if unused:
        raise PolymechError(f"--param {unused[0]}: no user term has a parameter of that name")
    return terms


def build_model(args, mesh):
    """The :class:`~polymech.model.Model` the options describe, on ``mesh``.

    The vertex model (area and perimeter elasticity) is included when ``--p0``/``--r`` are
    given or the mesh carries per-cell Gamma and P0; with user terms and neither, the model is
    the user terms (and ``--tension``) alone.
    """
    from ..model import Model

    tension = args.tension if args.tension else None
    extra = user_terms(args, mesh)
    if not extra:
        return _scale_note(args, mesh, Model.vertex_model(mesh, args.p0, args.r,
                                                          tension=tension))
    from ..energy import LineTension

    cd = mesh.cell_data
    if args.p0 is not None or args.r is not None or ("Gamma" in cd and "P0" in cd):
        base = Model.vertex_model(mesh, args.p0, args.r, tension=tension)
        terms, meta = list(base.terms), dict(base.meta)
    else:
        terms = [LineTension(tension)] if tension is not None else []
        meta = {"tension": tension} if tension is not None else {}
    meta["user_terms"] = ",".join(t.name for t in extra)
    return _scale_note(args, mesh, Model(mesh, terms + extra, meta))


#: a mesh whose mean cell area is further than this factor from the model's mean A0 gets a
#: note (and a warning on stderr): its cells shrink or swell that much in the relaxation
AREA_SCALE_NOTE = 4.0


def _scale_note(args, mesh, model):
    """``model``, after noting (``args.input_notes``, and a warning in the log) a mesh (not an
    image) whose mean cell area is far from the model's mean A0: a tyssue sheet or a mesh in
    pixels or µm read with ``--p0``/``--r`` (A0 = 1) relaxes toward cells of area ~1, most
    likely not what was meant (tyssue's ``sheet6x5`` has mean area 0.02, its
    ``15_cells_patch`` 26: that patch then shrinks until a boundary edge vanishes); and a mesh
    rescaled by ``--unit-area`` whose per-cell A0 (cell data) stayed in the mesh's units."""
    import logging

    import numpy as np

    from ..energy import AreaElasticity

    from .inputs import is_image

    mesh_arg = getattr(args, "mesh", None)
    if mesh_arg is not None and is_image(mesh_arg):
        return model  # in units of A0 by construction (--a0 when given)
    a0 = [np.asarray(t.A0, dtype=float) for t in model.terms if isinstance(t, AreaElasticity)]
    if not a0 or mesh.n_cells == 0:
        return model
    mean_a0 = float(np.mean(a0[0]))
    mean_a = float(np.mean(np.abs(mesh.cell_areas())))
    if not (mean_a0 > 0 and mean_a > 0):
        return model
    ratio = mean_a / mean_a0
    if 1.0 / AREA_SCALE_NOTE <= ratio <= AREA_SCALE_NOTE:
        return model
    how = ("--unit-area rescaled the vertices, not the per-cell A0 of the mesh's cell data"
           if getattr(args, "unit_area", False) else
           "--unit-area rescales the mesh to unit mean cell area first")
    note = (f"the mesh's mean cell area {mean_a:.4g} is {ratio:.3g} x the model's A0 "
            f"({mean_a0:.4g}): its cells {'shrink' if ratio > 1 else 'swell'} toward A0 when "
            f"relaxed; {how}")
    logging.getLogger("polymech.cli").warning(note)
    if not hasattr(args, "input_notes"):
        args.input_notes = []
    args.input_notes.append(note)
    return model
