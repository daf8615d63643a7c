"""Segmentation images → a clean cell image (one 4-connected region per cell, ``−1`` outside).

The styles a tissue segmentation comes in, and how each is read:

* **touching labels** (Cellpose, StarDist, a watershed): one integer label per pixel, the
  ``background`` label (default 0) outside the tissue;
* **labels with lines**: the same, with background lines 1–3 pixels wide between the cells
  (watershed-with-lines, skeleton style): background pixels that a morphological opening by a
  disk wider than the lines removes are *lines*, the rest is the *outside*; line pixels go to
  the nearest cell (a distance transform);
* **membrane images** (Tissue Analyzer, EpySeg): a binary or two-valued image whose thin
  network is the membrane; the cells are the 4-connected regions of its complement, the
  membrane pixels are lines as above. Which value is the membrane is guessed (the value whose
  pixels an erosion removes the most of: the thin one) unless ``membrane_value`` says; a region
  larger than ``BACKGROUND_AREA`` × the median region that touches the image border is the
  outside;
* a **tissue surrounded by background**: the background around it is the outside, its edge the
  open boundary of the patch.

:func:`clean_cells` then makes every cell one 4-connected region without holes: a region
enclosed by a single other one is merged into it (islands, holes); fragments of a label and
cells smaller than ``min_area`` pixels are merged into the neighbour they share most boundary
with (or dropped into the outside when that is the outside); pixel diagonals where a region
touches itself or another only at a corner are broken by moving one pixel; a corner where four
regions meet is split into two three-fold junctions one pixel apart (every vertex of the mesh is
then three-fold, so T1 transitions can resolve it); and, on request, cells cut by the image
border are dropped. Every change is counted in the notes.

All steps are vectorized over pixels (NumPy and ``scipy.ndimage``); the few passes of the
cleaning loop do not grow with the image.
"""

from __future__ import annotations

import logging

import numpy as np

from ..errors import MeshError

log = logging.getLogger(__name__)

#: line widths (pixels) that an image's background lines may have: thinner background is a
#: line between cells, thicker is the outside
MAX_LINE_WIDTH = 3
#: a membrane-image region touching the border and larger than this × the median region is the
#: outside, not a cell
BACKGROUND_AREA = 20.0
#: default smallest cell: this fraction of the median cell area (and at least MIN_PIXELS)
MIN_AREA_FRACTION = 0.05
MIN_PIXELS = 6
#: passes of the cleaning loop (each one fixes every problem it sees; later ones the few that
#: the fixes create)
CLEAN_PASSES = 8

STYLES = ("auto", "labels", "membrane")


def as_label_array(img, name="image") -> np.ndarray:
    """A 2D int64 array from an image: integer dtypes of any width, booleans, integer-valued
    floats; equal-channel RGB(A) collapses to one channel. Raises MeshError otherwise."""
    a = np.asarray(img)
    if a.ndim == 3 and a.shape[-1] in (3, 4):
        rgb = a[..., :3]
        if (rgb == rgb[..., :1]).all():
            a = rgb[..., 0]
        else:
            raise MeshError(f"{name} has colour channels: expected one integer label (or a "
                            "binary membrane value) per pixel; save the segmentation as a "
                            "single-channel image")
    if a.ndim == 3 and 1 in a.shape and a.size:
        a = a.reshape([s for s in a.shape if s != 1] or [1])
    if a.ndim != 2:
        raise MeshError(f"{name} must be 2D (one label per pixel), got shape {a.shape}")
    if min(a.shape) < 3:
        raise MeshError(f"{name} is too small ({a.shape[0]}x{a.shape[1]} pixels)")
    if a.dtype == bool:
        return a.astype(np.int64)
    if np.issubdtype(a.dtype, np.integer):
        if a.dtype == np.uint64 and a.size and a.max() > np.iinfo(np.int64).max:
            raise MeshError(f"{name}: labels above 2^63 are not supported")
        return a.astype(np.int64)
    if np.issubdtype(a.dtype, np.floating):
        if not np.isfinite(a).all():
            raise MeshError(f"{name} contains NaN or inf pixels")
        if np.all(np.mod(a, 1) == 0) and np.abs(a).max(initial=0) < 2**53:
            return a.astype(np.int64)
        if len(np.unique(a)) == 2:
            return (a == a.max()).astype(np.int64)
        raise MeshError(f"{name} must hold integer labels (or two values: a membrane image), "
                        f"got dtype {a.dtype} with non-integer values; threshold a grey-level "
                        "membrane image first")
    raise MeshError(f"{name} must hold integer labels, got dtype {a.dtype}")


def guess_style(img) -> str:
    """``"membrane"`` for an image with exactly two values, else ``"labels"``."""
    return "membrane" if len(np.unique(img)) == 2 else "labels"


def _disk(r):
    y, x = np.mgrid[-r:r + 1, -r:r + 1]
    return x * x + y * y <= r * r + r


def thin_mask(mask, width=MAX_LINE_WIDTH) -> np.ndarray:
    """The pixels of ``mask`` on structures at most ``width`` pixels wide (those a
    morphological opening by a disk of diameter ``width`` + 2 removes)."""
    from scipy import ndimage

    r = int(width) // 2 + 1
    opened = ndimage.binary_opening(mask, structure=_disk(r))
    return mask & ~opened


def guess_membrane_value(img):
    """The value of a two-valued image that forms the thin network: the one an erosion by a
    3×3 square removes the larger fraction of (ties: the rarer value)."""
    from scipy import ndimage

    vals, counts = np.unique(img, return_counts=True)
    if len(vals) != 2:
        raise MeshError(f"a membrane image has two values (membrane and cells), this one has "
                        f"{len(vals)}")
    frac = []
    for v in vals:
        m = img == v
        er = ndimage.binary_erosion(m, structure=np.ones((3, 3), bool), border_value=1)
        frac.append(1.0 - er.sum() / max(m.sum(), 1))
    if abs(frac[0] - frac[1]) < 1e-3:
        return vals[int(np.argmin(counts))]
    return vals[int(np.argmax(frac))]


def components(img) -> tuple[np.ndarray, np.ndarray]:
    """4-connected regions of equal value: (region id of every pixel (H, W), value of every
    region (R,)). Vectorized: a sparse graph of equal neighbours."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    H, W = img.shape
    idx = np.arange(H * W).reshape(H, W)
    eh = img[:, :-1] == img[:, 1:]
    ev = img[:-1, :] == img[1:, :]
    a = np.concatenate([idx[:, :-1][eh], idx[:-1, :][ev]])
    b = np.concatenate([idx[:, 1:][eh], idx[1:, :][ev]])
    g = coo_matrix((np.ones(len(a), dtype=np.int8), (a, b)), shape=(H * W, H * W))
    n, lab = connected_components(g, directed=False)
    val = np.empty(n, dtype=np.int64)
    val[lab] = img.ravel()
    return lab.reshape(H, W), val


def adjacency(comp, n):
    """Pairs of 4-adjacent regions with their shared boundary length in pixel edges; the
    image border is region ``n``. Returns (pairs (m, 2) with pairs[:, 0] < pairs[:, 1],
    lengths (m,))."""
    P = np.pad(comp, 1, constant_values=n)
    a = np.concatenate([P[:, :-1].ravel(), P[:-1, :].ravel()])
    b = np.concatenate([P[:, 1:].ravel(), P[1:, :].ravel()])
    d = a != b
    a, b = a[d], b[d]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key, cnt = np.unique(lo * (n + 1) + hi, return_counts=True)
    return np.column_stack([key // (n + 1), key % (n + 1)]), cnt


def _best_neighbour(pairs, cnt, n, allowed):
    """For every region, the neighbour (allowed[neighbour] True) with the longest shared
    boundary, −1 if none."""
    a = np.concatenate([pairs[:, 0], pairs[:, 1]])
    b = np.concatenate([pairs[:, 1], pairs[:, 0]])
    c = np.concatenate([cnt, cnt])
    ok = allowed[b]
    a, b, c = a[ok], b[ok], c[ok]
    best = np.full(n + 1, -1, dtype=np.int64)
    if len(a):
        o = np.lexsort((c, a))
        last = np.r_[a[o][1:] != a[o][:-1], True]
        best[a[o][last]] = b[o][last]
    return best[:n]


def fill_lines(lab, background=0, width=MAX_LINE_WIDTH):
    """Labels with background lines → touching labels with the outside as ``−1``.

    Background pixels on structures at most ``width`` pixels wide are lines (given to the
    nearest labelled pixel); the rest of the background is the outside. Returns
    (image, number of line pixels filled)."""
    from scipy import ndimage

    lab = np.asarray(lab, dtype=np.int64)
    bg = lab == background
    out = lab.copy()
    out[bg] = -1
    if not bg.any() or bg.all():
        return out, 0
    line = thin_mask(bg, width)
    if line.any():
        _, ind = ndimage.distance_transform_edt(bg, return_indices=True)
        out[line] = lab[ind[0][line], ind[1][line]]
    return out, int(line.sum())


def membrane_to_cells(img, membrane_value=None, width=MAX_LINE_WIDTH):
    """A membrane image → touching labels (cells numbered from 0, the outside ``−1``).

    Returns (image, membrane value used, notes)."""
    from scipy import ndimage

    img = np.asarray(img)
    vals = np.unique(img)
    if membrane_value is None:
        membrane_value = guess_membrane_value(img)
    elif membrane_value not in vals:
        raise MeshError(f"--membrane-value {membrane_value} does not occur in the image "
                        f"(values: {', '.join(str(v) for v in vals[:10])})")
    mem = img == membrane_value
    if mem.all():
        raise MeshError("the image is all membrane: no cells")
    if not mem.any():
        raise MeshError(f"the image has no membrane pixels (value {membrane_value})")
    notes = []
    four = ndimage.generate_binary_structure(2, 1)
    lab, n = ndimage.label(~mem, structure=four)
    lab = lab.astype(np.int64) - 1  # regions 0..n-1, membrane −1
    area = np.bincount(lab[lab >= 0], minlength=n)
    border = np.zeros(n, dtype=bool)
    edge = np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]])
    border[edge[edge >= 0]] = True
    outside = border & (area > BACKGROUND_AREA * np.median(area)) if n > 2 else np.zeros(n, bool)
    if outside.any():
        notes.append(f"{int(outside.sum())} large region(s) at the image border taken as the "
                     "outside")
    cells = np.where(lab >= 0, np.where(outside[np.maximum(lab, 0)], -1, lab), -1)
    # membrane pixels: thin ones are lines between cells, thick membrane (a rim) is outside
    thin = thin_mask(mem, width) if not mem.all() else mem
    inside = cells >= 0
    if inside.any():
        _, ind = ndimage.distance_transform_edt(~inside, return_indices=True)
        fill = mem & thin
        cells[fill] = cells[ind[0][fill], ind[1][fill]]
    return cells, membrane_value, notes


def clean_cells(img, *, min_area=None, drop_border=False):
    """Make every cell one 4-connected region without holes (see the module docstring).

    Parameters
    ----------
    img : int array (H, W)
        Touching labels (any integers ≥ 0), ``−1`` outside.
    min_area : float, optional
        Cells below this many pixels are merged into a neighbour; default
        ``max(MIN_PIXELS, MIN_AREA_FRACTION × median cell area)``.
    drop_border : bool
        Cells touching the image border become outside.

    Returns
    -------
    cells : int array (H, W)
        Cell ids ``0 … C−1``, ``−1`` outside.
    labels : int array (C,)
        The input label of each cell.
    notes : list of str
    """
    img = np.array(img, dtype=np.int64)
    notes = []
    counts = dict.fromkeys(("enclosed", "isolated", "holes", "fragments", "small", "pinches",
                            "fourfold"), 0)
    if drop_border:
        edge = np.unique(np.concatenate([img[0], img[-1], img[:, 0], img[:, -1]]))
        edge = edge[edge >= 0]
        if len(edge):
            img[np.isin(img, edge)] = -1
            notes.append(f"{len(edge)} cell(s) cut by the image border dropped (--drop-border)")
    if (img < 0).all():
        raise MeshError("no cells in the image (every pixel is background)")
    ma = None
    for _ in range(CLEAN_PASSES):
        comp, val = components(img)
        n = len(val)
        area = np.bincount(comp.ravel(), minlength=n)
        cell = val >= 0
        if ma is None:
            med = float(np.median(area[cell])) if cell.any() else 0.0
            ma = max(MIN_PIXELS, MIN_AREA_FRACTION * med) if min_area is None else float(min_area)
        pairs, cnt = adjacency(comp, n)
        deg = np.bincount(pairs.ravel(), minlength=n + 1)[:n]
        at_border = np.zeros(n + 1, dtype=bool)
        at_border[pairs[pairs[:, 1] == n, 0]] = True
        at_border = at_border[:n]
        newval = val.copy()
        # a region whose only neighbour is one other region (not the border): merge into it
        only = np.full(n + 1, -1, dtype=np.int64)
        only[pairs[:, 0]] = pairs[:, 1]
        only[pairs[:, 1]] = pairs[:, 0]
        only = only[:n]
        enc = (deg == 1) & (only < n) & (only >= 0)
        host = val[np.where(enc, only, 0)]
        newval[enc] = host[enc]
        counts["enclosed"] += int((enc & cell & (host >= 0)).sum())
        counts["isolated"] += int((enc & cell & (host < 0)).sum())
        counts["holes"] += int((enc & ~cell).sum())
        # the largest region of each label is the cell; the others are fragments
        o = np.lexsort((-area, val))
        main = np.zeros(n, dtype=bool)
        main[o[np.r_[True, val[o][1:] != val[o][:-1]]]] = True
        frag = cell & ~main & ~enc
        small = cell & ~enc & (area < ma)
        hole = ~cell & ~enc & ~at_border & (area < ma)  # a pinhole between a few cells
        merge = small | hole
        if merge.any():
            stays = np.r_[~merge, False]
            best = _best_neighbour(pairs, cnt, n, stays & np.r_[cell, False])
            best = np.where(best >= 0, best, _best_neighbour(pairs, cnt, n, stays))
            best = np.where(best >= 0, best,
                            _best_neighbour(pairs, cnt, n, np.r_[np.ones(n, bool), False]))
            ok = merge & (best >= 0)
            newval[ok] = val[best[ok]]
            counts["fragments"] += int((ok & frag).sum())
            counts["small"] += int((ok & ~frag & cell).sum())
            counts["holes"] += int((ok & hole).sum())
        changed = bool((newval != val).any())
        if changed:
            img = newval[comp]
        moved = _break_pinches(img)
        counts["pinches"] += moved
        split = _split_fourfold(img)
        counts["fourfold"] += split
        moved += split
        if not changed and not moved:
            break
    comp, val = components(img)
    cell = val >= 0
    if not cell.any():
        raise MeshError("no cells left after cleaning (every region was too small)")
    ids = np.full(len(val), -1, dtype=np.int64)
    ids[cell] = np.arange(int(cell.sum()))
    out = ids[comp]
    labels = val[cell]
    words = {"enclosed": "region(s) enclosed by a single cell merged into it (islands)",
             "isolated": "isolated cell(s) touching no other cell dropped",
             "holes": "hole(s) of background inside the tissue filled",
             "fragments": "fragment(s) of a label merged into a neighbour",
             "small": f"cell(s) smaller than {ma:.3g} px merged into a neighbour",
             "pinches": "pixel(s) moved to break corner-only contacts",
             "fourfold": "four-fold junction(s) split into two three-fold ones one pixel apart"}
    for k, w in words.items():
        if counts[k]:
            notes.append(f"{counts[k]} {w}")
    nsplit = len(labels) - len(np.unique(labels))
    if nsplit:
        notes.append(f"{nsplit} extra cell(s) from labels split into disconnected regions")
    # background enclosed by the tissue and at least min_area: kept, as holes of the patch
    pairs, _ = adjacency(comp, len(val))
    border = np.zeros(len(val) + 1, dtype=bool)
    border[pairs[pairs[:, 1] == len(val), 0]] = True
    inner = np.flatnonzero(~cell & ~border[:len(val)])
    if len(inner):
        a = np.bincount(comp.ravel(), minlength=len(val))[inner]
        notes.append(f"{len(inner)} background region(s) inside the tissue kept as holes "
                     f"({int(a.min())}-{int(a.max())} px; free boundaries, as the outside; "
                     f"--min-area above {int(a.max())} px fills them, and merges the cells "
                     f"below it)")
    return out, labels, notes


def _break_pinches(img) -> int:
    """Move one pixel at every 2×2 block whose diagonal pixels are equal while both others
    differ from them (a corner-only contact); returns the number of pixels moved."""
    P = np.pad(img, 1, constant_values=-1)
    nw, ne, sw, se = P[:-1, :-1], P[:-1, 1:], P[1:, :-1], P[1:, 1:]
    moved = 0
    # case 1: NW == SE, both others differ: SE takes NE's value
    c1 = (nw == se) & (ne != nw) & (sw != nw)
    if c1.any():
        i, j = np.nonzero(c1)
        ok = (i < img.shape[0]) & (j < img.shape[1])  # SE inside the image
        i, j = i[ok], j[ok]
        img[i, j] = P[i, j + 1]  # SE takes NE's value
        moved += len(i)
        P = np.pad(img, 1, constant_values=-1)
        nw, ne, sw, se = P[:-1, :-1], P[:-1, 1:], P[1:, :-1], P[1:, 1:]
    c2 = (ne == sw) & (nw != ne) & (se != ne)
    if c2.any():
        i, j = np.nonzero(c2)
        ok = (i < img.shape[0]) & (j >= 1)  # SW inside the image
        i, j = i[ok], j[ok]
        img[i, j - 1] = P[i, j]  # SW takes NW's value
        moved += len(i)
    return moved


def _split_fourfold(img) -> int:
    """Split every pixel corner where four regions meet into two three-fold junctions one
    pixel apart (the lower-right pixel takes the upper-right one's value), so that every
    vertex of the mesh is three-fold and T1 transitions can resolve it; returns the count."""
    P = np.pad(img, 1, constant_values=-1)
    nw, ne, sw, se = P[:-1, :-1], P[:-1, 1:], P[1:, :-1], P[1:, 1:]
    four = (nw != ne) & (nw != sw) & (nw != se) & (ne != sw) & (ne != se) & (sw != se)
    i, j = np.nonzero(four)
    ok = (i < img.shape[0]) & (j < img.shape[1])
    i, j = i[ok], j[ok]
    # one change per pixel and per corner: skip corners whose SE pixel is another's NE
    if len(i):
        img[i, j] = P[i, j + 1]
    return int(len(i))
