"""Synthetic segmentations for tests, examples and benchmarks: one noisy Voronoi tissue drawn
in every common image style.

:func:`synthetic_tissue` rasterises a Voronoi tessellation of Lloyd-relaxed seeds whose pixels
are displaced by a smooth random field before the nearest seed is looked up, so cell
boundaries wiggle like real membranes (amplitude ``wiggle`` pixels). :func:`render` draws the
same tissue as touching labels, labels with background lines, a membrane image, or a tissue
inside background.
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError

RENDER_STYLES = ("labels", "lines", "membrane", "island")


def synthetic_tissue(n_cells=250, shape=(512, 512), seed=0, wiggle=2.0, lloyd=2):
    """A touching-label image (labels 1 … n_cells) of a noisy Voronoi tissue.

    Parameters
    ----------
    n_cells : int
    shape : (H, W)
    seed : int
    wiggle : float
        Amplitude (pixels) of the smooth displacement that makes boundaries wiggle.
    lloyd : int
        Lloyd iterations on the seeds (more regular cells).

    Returns
    -------
    int32 array (H, W)
    """
    from scipy import ndimage
    from scipy.spatial import cKDTree

    H, W = shape
    rng = np.random.default_rng(seed)
    pts = rng.uniform([0, 0], [H, W], size=(n_cells, 2))
    ii, jj = np.mgrid[0:H, 0:W]
    pix = np.column_stack([ii.ravel() + 0.5, jj.ravel() + 0.5])
    for _ in range(lloyd):
        _, lab = cKDTree(pts).query(pix)
        cnt = np.bincount(lab, minlength=n_cells)
        ok = cnt > 0
        pts[ok] = np.column_stack([np.bincount(lab, pix[:, 0], n_cells)[ok],
                                   np.bincount(lab, pix[:, 1], n_cells)[ok]]) / cnt[ok, None]
    if wiggle > 0:
        sigma = 0.25 * np.sqrt(H * W / n_cells)
        u = np.stack([ndimage.gaussian_filter(rng.standard_normal((H, W)), sigma, mode="wrap")
                      for _ in range(2)])
        u *= wiggle / max(float(u.std()), 1e-300)
        pix = pix + u.reshape(2, -1).T
    _, lab = cKDTree(pts).query(pix)
    return (lab + 1).reshape(H, W).astype(np.int32)


def boundary_pixels(labels, width=1):
    """Pixels on a cell boundary, a line ``width`` pixels wide: for odd widths the pixels whose
    right or lower neighbour has another label (1 px), for even ones the pixels on both sides
    of each boundary (2 px), grown symmetrically to ``width``."""
    from scipy import ndimage

    L = np.asarray(labels)
    b = np.zeros(L.shape, dtype=bool)
    h = L[:, :-1] != L[:, 1:]
    v = L[:-1, :] != L[1:, :]
    b[:, :-1] |= h
    b[:-1, :] |= v
    if width % 2 == 0:  # both sides of every crack
        b[:, 1:] |= h
        b[1:, :] |= v
    if width > 2:
        b = ndimage.binary_dilation(b, iterations=(width - 1) // 2)
    return b


def render(labels, style, width=1, background=0, radius=None, dtype=None):
    """The tissue ``labels`` (touching labels ≥ 1) drawn in one image style.

    Parameters
    ----------
    style : {"labels", "lines", "membrane", "island"}
        ``labels``: unchanged; ``lines``: background lines of ``width`` px between cells;
        ``membrane``: a binary image, membrane 1 (``width`` px) on cells 0; ``island``: the
        cells whose centre lies within ``radius`` (default 0.4 × the image size) of the image
        centre, in background.
    """
    L = np.asarray(labels).copy()
    if style == "labels":
        out = L
    elif style == "lines":
        out = np.where(boundary_pixels(L, width), background, L)
    elif style == "membrane":
        out = boundary_pixels(L, width).astype(np.uint8)
    elif style == "island":
        H, W = L.shape
        r = 0.4 * min(H, W) if radius is None else radius
        ii, jj = np.nonzero(L >= 0)
        lab = L[ii, jj]
        n = int(L.max()) + 1
        cnt = np.maximum(np.bincount(lab, minlength=n), 1)
        ci = np.bincount(lab, ii + 0.5, n) / cnt
        cj = np.bincount(lab, jj + 0.5, n) / cnt
        inside = np.hypot(ci - H / 2, cj - W / 2) < r
        inside[background] = False
        out = np.where(inside[L], L, background)
    else:
        raise ParameterError(f"unknown style {style!r} (choose from "
                             f"{', '.join(RENDER_STYLES)})")
    return out.astype(dtype) if dtype is not None else out
