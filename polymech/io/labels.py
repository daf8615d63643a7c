"""Segmentation images (label or membrane images) → polygon meshes.

:func:`image_to_mesh` takes a 2D image of any common style — touching labels (Cellpose,
StarDist, a watershed), labels with background lines 1–3 px wide between cells
(watershed-with-lines), a binary membrane / skeleton image (Tissue Analyzer, EpySeg), a tissue
surrounded by background — and returns an open tissue patch:

1. the image becomes touching labels with the outside marked (lines and membrane pixels go to
   the nearest cell; :mod:`polymech.io.segmentation`);
2. every cell is cleaned into one 4-connected region without holes (islands and holes merged,
   fragments and tiny cells merged into a neighbour, corner-only contacts broken, border cells
   dropped on request), each change counted in the notes;
3. the crack graph of the clean image gives the mesh (:mod:`polymech.io.cracks`): junctions
   where three or more regions meet, one edge per pair of neighbours (or ``edge_points`` more
   points along it), consistently counter-clockwise cells, the outside as the open boundary.

Units: :func:`image_to_mesh` returns pixels (× ``pixel_size`` when given), x along columns,
y up. :func:`read_image_mesh` returns the mesh in the units of the dimensionless model
(CONVENTIONS.md §4): lengths in units of √A0, A0 the mean cell area unless given, with a note
that says so — what the command line (``read_input``) and scenes use. The mesh carries cell
data ``label`` (the cell's label in the image; membrane images: the region number) and
``pixel_area``. :func:`read_label_image` reads ``.npy``, ``.png`` (8/16 bit) and ``.tif``
(8/16/32 bit, one page) images.
"""

from __future__ import annotations

import logging
import os

import numpy as np

from ..errors import MeshError
from . import segmentation as seg
from .cracks import cells_to_mesh

log = logging.getLogger(__name__)

#: image suffixes read as segmentations
IMAGE_EXT = (".npy", ".png", ".tif", ".tiff")
#: times the hole-filling / meshing loop may repeat
_MESH_PASSES = 4


def read_label_image(path) -> np.ndarray:
    """Load a 2D segmentation image (``.npy``, ``.png``, ``.tif``/``.tiff``) as an array.

    Returns the stored array unchanged (any integer or float dtype, maybe with channels);
    :func:`image_to_mesh` checks and converts it."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if not os.path.exists(path):
        raise MeshError(f"{path}: no such file")
    try:
        if ext == ".npy":
            img = np.load(path, allow_pickle=False)
        elif ext in (".tif", ".tiff"):
            import tifffile

            img = tifffile.imread(path)
        else:
            import imageio.v3 as iio

            img = iio.imread(path)
    except ImportError as exc:  # pragma: no cover - both are core dependencies
        raise MeshError(f"{path}: reading {ext} images needs {exc.name} (pip install "
                        f"{exc.name})") from None
    except Exception as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise MeshError(f"{path}: not a readable image ({msg})") from None
    img = np.asarray(img)
    if img.dtype == object:
        raise MeshError(f"{path}: not an image array")
    return img


def image_to_mesh(image, *, style="auto", background=0, membrane_value=None, edge_points=0,
                  merge_tol=0.0, min_area=None, drop_border=False, line_width=seg.MAX_LINE_WIDTH,
                  pixel_size=1.0, name="image"):
    """Polygon mesh (an open patch) of a segmentation image; see the module docstring.

    Parameters
    ----------
    image : array (H, W)
        Integer labels (any integer dtype), or two values (a membrane image).
    style : {"auto", "labels", "membrane"}
        ``auto``: an image with exactly two values is a membrane image, else labels.
    background : int
        Label of the background (label images): lines between cells, and the outside.
    membrane_value : int, optional
        The membrane's value in a membrane image (default: guessed, the thin one).
    edge_points : int
        Points along each cell–cell boundary besides its two junctions (0: straight edges).
    merge_tol : float
        Junctions closer than this (pixels, along their shared boundary) are merged.
    min_area : float, optional
        Cells smaller than this (pixels) are merged into a neighbour (default: 5 % of the
        median cell area, at least 6 pixels).
    drop_border : bool
        Drop the cells cut by the image border (else their cut is open boundary).
    line_width : int
        Widest background line / membrane (pixels) between two cells.
    pixel_size : float
        Length of one pixel; the mesh is scaled by it.

    Returns
    -------
    mesh : PolygonMesh
        Validated open patch; cell data ``label``, ``pixel_area``.
    info : dict
        ``style``, ``n_cells``, ``n_labels`` (distinct labels kept), ``dropped`` (labels of
        the image that are not cells of the mesh), ``notes`` (list of str: every change made),
        ``n_junctions``, ``membrane_value`` (membrane images), ``pixel_size``,
        ``mean_area_px`` (mean cell area in pixels²).
    """
    if style not in seg.STYLES:
        raise MeshError(f"unknown image style {style!r} (choose from {', '.join(seg.STYLES)})")
    if not (np.isfinite(pixel_size) and pixel_size > 0):
        raise MeshError(f"the pixel size must be positive, got {pixel_size}")
    edge_points = int(edge_points)
    if edge_points < 0:
        raise MeshError(f"edge points must be >= 0, got {edge_points}")
    img = seg.as_label_array(image, name)
    if style == "auto":
        style = seg.guess_style(img)
    notes = []
    info = {"style": style, "pixel_size": float(pixel_size)}
    if style == "membrane":
        cells0, mv, n0 = seg.membrane_to_cells(img, membrane_value, line_width)
        info["membrane_value"] = int(mv)
        notes += n0
        present = None
    else:
        if membrane_value is not None:
            raise MeshError("a membrane value applies to membrane images (two values), not to "
                            "label images")
        # labels of any sign and size → 0 … n−1 (−1 is the outside below)
        vals, inv = np.unique(img, return_inverse=True)
        inv = inv.reshape(img.shape)
        bg = int(np.searchsorted(vals, background))
        bg = bg if bg < len(vals) and vals[bg] == background else -2
        cells0, nline = seg.fill_lines(inv, bg, line_width)
        if nline:
            notes.append(f"{nline} background line pixel(s) between cells given to the "
                         "nearest cell")
        present = vals[vals != background]
    cells, labels, n1 = seg.clean_cells(cells0, min_area=min_area, drop_border=drop_border)
    if style != "membrane":
        labels = vals[labels]
    notes += n1
    for _ in range(_MESH_PASSES):
        if int(cells.max()) < 1:
            raise MeshError(f"{name} has a single cell (no junction where three regions "
                            "meet): nothing to mesh")
        mesh, minfo = cells_to_mesh(cells, edge_points=edge_points, merge_tol=merge_tol,
                                    labels=labels, pixel_size=pixel_size)
        if mesh is not None:
            break
        filled = _fill_holes(cells, minfo["holes"])
        notes.append(f"{filled} region(s) inside {len(minfo['holes'])} ring-shaped cell(s) "
                     "merged into them")
        ulab, lab_id = np.unique(labels, return_inverse=True)
        cells, lid, n2 = seg.clean_cells(np.where(cells >= 0, lab_id[np.maximum(cells, 0)], -1),
                                         min_area=min_area)
        labels = ulab[lid]
    else:
        raise MeshError(f"{name}: cells enclose other cells even after filling their holes")
    try:
        mesh.validate()
    except MeshError as exc:
        raise MeshError(f"{name}: the segmentation does not give a valid mesh ({exc}); "
                        "try --edge-points 2") from None
    if present is not None:
        info["dropped"] = sorted(set(present.tolist()) - set(labels.tolist()))
    else:
        info["dropped"] = []
    info.update(n_cells=int(mesh.n_cells), n_labels=int(len(np.unique(labels))),
                n_junctions=int(minfo["n_junctions"]),
                n_merged_junctions=int(minfo["n_merged_junctions"]),
                n_refined_edges=int(minfo["n_refined"]),
                mean_area_px=float(np.mean(mesh.cell_data["pixel_area"])), notes=notes)
    for n in notes:
        log.info("%s: %s", name, n)
    return mesh, info


def labels_to_mesh(labels, background=0, merge_tol=0.0, pixel_size=1.0, **kw):
    """:func:`image_to_mesh` of a label image (``style="labels"``): (mesh, info)."""
    return image_to_mesh(labels, style="labels", background=background, merge_tol=merge_tol,
                         pixel_size=pixel_size, **kw)


def _fill_holes(cells, holes) -> int:
    """Give every region enclosed by one of the cells ``holes`` alone to that cell (in place);
    returns the number of regions filled."""
    from scipy import ndimage

    mask = np.isin(cells, holes)
    inner = ndimage.binary_fill_holes(mask) & ~mask
    lab, n = ndimage.label(inner)
    if n == 0:
        return 0
    # the cells each inner region touches
    P = np.pad(lab, 1)
    C = np.pad(np.where(mask, cells, -1), 1, constant_values=-1)
    a, b = [], []
    for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0)):
        sh = np.roll(np.roll(C, dr, axis=0), dc, axis=1)
        m = (P > 0) & (sh >= 0)
        a.append(P[m])
        b.append(sh[m])
    a, b = np.concatenate(a), np.concatenate(b)
    pairs = np.unique(np.stack([a, b], axis=1), axis=0)
    cnt = np.bincount(pairs[:, 0], minlength=n + 1)
    owner = np.full(n + 1, -1, dtype=np.int64)
    single = cnt[pairs[:, 0]] == 1
    owner[pairs[single, 0]] = pairs[single, 1]
    sel = (lab > 0) & (owner[lab] >= 0)
    cells[sel] = owner[lab[sel]]
    return int((owner[1:] >= 0).sum())


def read_image_mesh(path, *, pixel_size=None, a0=None, **options):
    """A segmentation image as a mesh in the units of the dimensionless model.

    Parameters
    ----------
    path : str or Path
        ``.npy``, ``.png``, ``.tif``.
    pixel_size : float, optional
        Length of one pixel (e.g. µm); the units note then says µm.
    a0 : float, optional
        The reference area A0 in px² (or the pixel size's unit squared); default: the mean cell
        area of the image.
    **options
        Of :func:`image_to_mesh` (style, background, membrane_value, edge_points, ...).

    Returns
    -------
    mesh : PolygonMesh
        Lengths in units of √A0 (the mean cell area is 1 by default).
    info : dict
        That of :func:`image_to_mesh`, plus ``note`` (the units sentence for a result's
        message), ``length_unit`` (√A0 in px or µm), ``length_unit_name``, ``A0`` and
        ``mean_area`` (in px² or µm²).
    """
    path = os.fspath(path)
    if a0 is not None and not (np.isfinite(a0) and a0 > 0):
        raise MeshError(f"A0 must be a positive area, got {a0}")
    mesh, info = image_to_mesh(read_label_image(path), pixel_size=1.0 if pixel_size is None
                               else pixel_size, name=path, **options)
    unit = "px" if pixel_size is None else "um"
    mean_area = float(np.mean(mesh.cell_areas()))
    A0 = mean_area if a0 is None else float(a0)
    ell = float(np.sqrt(A0))
    what = "the mean cell area" if a0 is None else "given by --a0"
    px = "" if pixel_size is None else f" = {A0 / pixel_size ** 2:.6g} px^2"
    info.update(length_unit=ell, length_unit_name=unit, A0=A0, mean_area=mean_area,
                note=(f"{path}: {info['style']} image, {info['n_cells']} cells; dimensionless "
                      f"units: A0 = {what} = {A0:.6g} {unit}^2{px}, lengths in units of "
                      f"sqrt(A0) = {ell:.6g} {unit}, moduli in units of K*A0"))
    return mesh.scaled(1.0 / ell), info
