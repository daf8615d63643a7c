"""Command-line options that say how to read an input mesh (shared by ``moduli``, ``check``
and the other verbs that take a MESH argument), and the reader that applies them.

Segmentation images (``.png``, ``.tif``, ``.npy``; :mod:`polymech.io.labels`) come in pixels.
:func:`read_input` returns them in the units of the dimensionless model: lengths in units of
√A0, A0 the mean cell area of the image unless ``--a0`` gives it (in px², or µm² with
``--pixel-size``), so that ``--p0``/``--r`` mean what they mean for a unit-area tissue. What was
done (the units, the cleaning of the segmentation) is kept on ``args`` and
:func:`input_notes` returns it: ``moduli`` puts it in the result's message, ``check`` prints it.
"""

from __future__ import annotations

import os

import numpy as np

from ..errors import PolymechError
from .common import box_argument, integer, number

#: the image options and their defaults (used to tell whether one was given)
_IMAGE_OPTIONS = {"pixel_size": None, "a0": None, "image_style": "auto", "background": 0,
                  "membrane_value": None, "edge_points": 0, "drop_border": False,
                  "line_width": 3, "min_area": None, "merge_junctions": 0.0}


def add_input_arguments(p):
    """Options of how MESH is read (periodic box, units, segmentation images)."""
    box_argument(p)
    p.add_argument("--unit-area", action="store_true",
                   help="rescale the mesh to unit mean cell area first (images always are: "
                        "see --a0)")
    g = p.add_argument_group("segmentation images (.png, .tif, .npy: label or membrane "
                             "images, in pixels)")
    g.add_argument("--pixel-size", type=number("--pixel-size", low=0, low_open=True,
                                               magnitude=1e12),
                   metavar="UM", help="length of one pixel (e.g. in um): lengths are then "
                                      "reported in those units")
    g.add_argument("--a0", type=number("--a0", low=0, low_open=True, magnitude=1e12),
                   metavar="AREA", help="reference area A0 of the dimensionless model, in px^2 "
                                        "(or um^2 with --pixel-size); default: the mean cell "
                                        "area of the image")
    g.add_argument("--image-style", choices=("auto", "labels", "membrane"), default="auto",
                   help="auto (default): an image with two values is a membrane image, "
                        "else a label image")
    g.add_argument("--background", type=integer("--background", low=None), default=0,
                   metavar="LABEL", help="background label of a label image (default 0): "
                                         "lines between cells and the outside")
    g.add_argument("--membrane-value", type=integer("--membrane-value", low=None),
                   metavar="V", help="the membrane's value in a membrane image (default: "
                                     "guessed, the value forming the thin network)")
    g.add_argument("--edge-points", type=integer("--edge-points", low=0, high=1000), default=0,
                   metavar="N", help="points along each cell-cell boundary besides its "
                                     "junctions, to follow curved membranes (default 0: one "
                                     "straight edge per neighbour pair; each point is a "
                                     "two-fold vertex, which slides freely in the vertex "
                                     "model)")
    g.add_argument("--drop-border", action="store_true",
                   help="drop the cells cut by the image border (default: keep them, their "
                        "cut is open boundary)")
    g.add_argument("--line-width", type=integer("--line-width", low=1, high=50), default=3,
                   metavar="PX", help="widest background line / membrane between two cells "
                                      "(default 3 px); wider background is the outside")
    g.add_argument("--min-area", type=number("--min-area", low=0, magnitude=1e12),
                   metavar="PX", help="merge cells smaller than this many pixels into a "
                                      "neighbour (default 5%% of the median cell area, at least "
                                      "6 px)")
    g.add_argument("--merge-junctions", type=number("--merge-junctions", low=0, high=1e6),
                   default=0.0, metavar="PX",
                   help="merge junctions closer than this (px) into one vertex (default 0: "
                        "keep them, joined by a short edge that T1 transitions can resolve)")


def _given_image_options(args):
    return [k for k, d in _IMAGE_OPTIONS.items() if getattr(args, k, d) != d]


def is_image(path) -> bool:
    """Is ``path`` a segmentation image (by suffix)?"""
    from ..io.labels import IMAGE_EXT

    return os.path.splitext(os.fspath(path))[1].lower() in IMAGE_EXT


def read_input(args):
    """The mesh named by ``args.mesh``, read with the input options (module docstring).

    Sets ``args.input_notes`` (list of str) and ``args.input_info`` (dict: the image's
    segmentation info and ``length_unit`` / ``A0`` for images)."""
    from ..io import read_mesh

    box = None if getattr(args, "box", None) is None else np.asarray(args.box).reshape(2, 2)
    args.input_notes, args.input_info = [], {}
    if is_image(args.mesh):
        if box is not None:
            raise PolymechError(f"{args.mesh}: a segmentation image is an open patch; it takes "
                                "no --box")
        return _read_image(args)
    given = _given_image_options(args)
    if given:
        opt = "--" + given[0].replace("_", "-")
        raise PolymechError(f"{opt} applies to segmentation images (.png, .tif, .npy), not to "
                            f"{args.mesh}")
    mesh = read_mesh(args.mesh, box=box)
    if getattr(args, "unit_area", False):
        s = float(np.sqrt(np.mean(mesh.cell_areas())))
        mesh = mesh.scaled(1.0 / s)
        args.input_notes.append(f"rescaled to unit mean cell area (lengths in units of "
                                f"{s:.6g} mesh units)")
        args.input_info["length_unit"] = s
    return mesh


def _read_image(args):
    from ..io.labels import read_image_mesh

    mesh, info = read_image_mesh(
        args.mesh, pixel_size=getattr(args, "pixel_size", None), a0=getattr(args, "a0", None),
        style=getattr(args, "image_style", "auto"), background=getattr(args, "background", 0),
        membrane_value=getattr(args, "membrane_value", None),
        edge_points=getattr(args, "edge_points", 0),
        merge_tol=getattr(args, "merge_junctions", 0.0),
        min_area=getattr(args, "min_area", None),
        drop_border=getattr(args, "drop_border", False),
        line_width=getattr(args, "line_width", 3))
    args.input_notes = [info["note"]] + info["notes"]
    args.input_info = info
    return mesh


def input_notes(args) -> list:
    """What :func:`read_input` did to the input (units, segmentation changes), as lines."""
    return list(getattr(args, "input_notes", []))


def annotate(result, args):
    """Put the input notes (units first) in front of ``result.message``."""
    notes = input_notes(args)
    if notes:
        result.message = "; ".join(notes + ([result.message] if result.message else []))
    return result
