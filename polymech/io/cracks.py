r"""A clean cell image → a polygon mesh, through its *crack graph*.

The input is an integer image whose pixels hold a cell id ``0 … C−1`` or ``−1`` (outside: the
background, and everything beyond the image border). Every cell must be one 4-connected region
without holes (what :mod:`polymech.io.segmentation` delivers). The boundaries between regions
run along pixel edges, the *cracks*; pixel corners are the nodes of this planar graph:

* a **junction** is a corner where three or more cracks meet (three or four regions, the
  outside counting as one); the four corners of the image are junctions too, so that a cell
  cut by the image border keeps its corner;
* a **chain** is a maximal run of cracks between two junctions: the boundary between one pair
  of neighbouring regions; it becomes one polygon edge (or ``edge_points + 1`` edges through
  points sampled along it, which follow a curved membrane);
* each cell is the cycle of its chains, found by walking its boundary with the cell on the
  left (at each corner the sharpest left turn: the face traversal of the planar graph), so
  every cell comes out counter-clockwise and the two cells of a chain run it in opposite
  directions — the orientation is consistent by construction, not by sorting angles.

Junctions joined by a chain shorter than ``merge_tol`` pixels are merged, on request, by
contracting that chain (a graph contraction keeps the orientation); contractions that would
leave a cell with fewer than three corners or touch a cell twice are not made. The default
(``merge_tol=0``) keeps such junctions joined by a short edge: every vertex stays three-fold, so
that T1 transitions can resolve it. A cell bounded by only one or two chains gets points along
them, so that every polygon has at least three corners; a chain on the open boundary that
strays far from its chord (``DEVIATION_PX``, ``DEVIATION_REL``) gets points along it, and so do
the chains of a cell whose polygon would not be simple and counter-clockwise (up to
``REFINE_ROUNDS`` times). Points inside the tissue are avoided otherwise: each is a two-fold
vertex, which slides freely in the vertex model.

Everything is vectorized over pixels, cracks and chains (pointer jumping for the walks): no
Python loop over cells or junctions. Coordinates are in pixels, x along columns and y up
(y = H − row; the image's top-left corner is (0, H)), so counter-clockwise is counter-clockwise
on screen.
"""

from __future__ import annotations

import numpy as np

from ..errors import MeshError
from ..mesh import PolygonMesh
from ..mesh.validate import side_crossings

#: direction codes of a half-crack: east, north, west, south (counter-clockwise order)
_DI = np.array([0, -1, 0, 1])
_DJ = np.array([1, 0, -1, 0])
#: a chain whose crack midpoints stray from its chord by more than max(DEVIATION_PX,
#: DEVIATION_REL × chord) pixels gets points along it (a strongly curved boundary)
DEVIATION_PX = 3.0
DEVIATION_REL = 0.25
#: a cell whose polygon area is outside this range × its pixel area (or that is not a simple
#: counter-clockwise polygon) gets more points along its boundary, up to REFINE_ROUNDS times
AREA_RATIO = (0.6, 1.6)
REFINE_ROUNDS = 6


class CrackGraph:
    """The half-cracks of a cell image, their successors around each region, and its chains.

    Parameters
    ----------
    cells : int array (H, W)
        Cell ids ``0 … C−1``, ``−1`` outside.

    Attributes
    ----------
    H, W : int
    corner : int array (n,)
        Start corner of each half-crack (flat index into the (H+3, W+3) corner grid of the
        image padded by one pixel; corner (i, j) is the top-left corner of padded pixel (i, j)).
    end : int array (n,)
        End corner.
    left : int array (n,)
        The region on the left of each half-crack (cell id or −1).
    nxt : int array (n,)
        The next half-crack around the region on the left.
    twin : int array (n,)
        The same crack run the other way.
    junction : bool array ((H+3)(W+3),)
    """

    def __init__(self, cells):
        cells = np.asarray(cells, dtype=np.int64)
        H, W = cells.shape
        self.H, self.W = H, W
        P = np.full((H + 2, W + 2), -1, dtype=np.int64)
        P[1:-1, 1:-1] = cells
        self.nc = nc = W + 3
        ncorner = (H + 3) * nc
        hc = P[:-1, :] != P[1:, :]          # (H+1, W+2): crack below padded pixel (a, j)
        vc = P[:, :-1] != P[:, 1:]          # (H+2, W+1): crack right of padded pixel (r, b)
        ex = np.zeros((4, H + 3, W + 3), dtype=bool)
        lab = np.full((4, H + 3, W + 3), -1, dtype=np.int64)
        ex[0, 1:H + 2, 0:W + 2] = hc
        lab[0, 1:H + 2, 0:W + 2] = P[:-1, :]   # east: the pixel above is on the left
        ex[2, 1:H + 2, 1:W + 3] = hc
        lab[2, 1:H + 2, 1:W + 3] = P[1:, :]    # west: the pixel below
        ex[1, 1:H + 3, 1:W + 2] = vc
        lab[1, 1:H + 3, 1:W + 2] = P[:, :-1]   # north: the pixel to the west
        ex[3, 0:H + 2, 1:W + 2] = vc
        lab[3, 0:H + 2, 1:W + 2] = P[:, 1:]    # south: the pixel to the east
        exf = ex.ravel()
        ids = np.flatnonzero(exf)            # sorted: searchsorted maps dense → compact
        if len(ids) == 0:
            raise MeshError("the image has no boundary between two regions: nothing to mesh")
        d = ids // ncorner
        corner = ids % ncorner
        i, j = corner // nc, corner % nc
        ie, je = i + _DI[d], j + _DJ[d]
        end = ie * nc + je
        # successor: the sharpest left turn at the end corner (never back: no corner has a
        # single crack)
        cand = np.stack([(d + 1) % 4, d, (d + 3) % 4], axis=1) * ncorner + end[:, None]
        ok = exf[cand]
        k = np.argmax(ok, axis=1)
        if not ok.any(axis=1).all():  # pragma: no cover - impossible for a pixel image
            raise MeshError("internal error: a crack ends at a corner without a successor")
        self.nxt = np.searchsorted(ids, cand[np.arange(len(ids)), k])
        self.twin = np.searchsorted(ids, ((d + 2) % 4) * ncorner + end)
        self.corner, self.end, self.left = corner, end, lab.ravel()[ids]
        self.dir = d
        deg = ex.reshape(4, -1).sum(axis=0)
        junction = deg >= 3
        for (ci, cj) in ((1, 1), (1, W + 1), (H + 1, 1), (H + 1, W + 1)):  # image corners
            junction[ci * nc + cj] = deg[ci * nc + cj] >= 2
        self.junction = junction
        self._chains()

    # ------------------------------------------------------------------ geometry
    def xy(self, corner) -> np.ndarray:
        """Pixel coordinates (x right, y up) of flat corner ids, (n, 2)."""
        corner = np.asarray(corner)
        i, j = corner // self.nc, corner % self.nc
        return np.column_stack([j - 1.0, self.H + 1.0 - i])

    # ------------------------------------------------------------------ chains
    def _chains(self):
        n = len(self.corner)
        start = self.junction[self.corner]
        # a boundary loop without any junction (an island): its smallest corner becomes one
        head, rank = _list_rank(self.nxt, start)
        loose = head < 0
        if loose.any():
            cyc = _cycle_ids(self.nxt[loose], np.flatnonzero(loose), n)
            # per loop, the half-crack with the smallest start corner starts it
            hc = np.flatnonzero(loose)
            key = np.lexsort((self.corner[hc], cyc))
            first = hc[key[np.r_[True, np.diff(cyc[key]) != 0]]]
            self.junction[self.corner[first]] = True
            start = self.junction[self.corner]
            head, rank = _list_rank(self.nxt, start)
        heads, cid = np.unique(head, return_inverse=True)
        self.chain_of = cid                        # chain of each half-crack
        self.rank = rank                           # position along its chain
        m = len(heads)
        length = np.bincount(cid, minlength=m)
        last = np.empty(m, dtype=np.int64)
        last[cid[rank == length[cid] - 1]] = np.flatnonzero(rank == length[cid] - 1)
        self.n_chains = m
        self.chain_head, self.chain_last, self.chain_len = heads, last, length
        self.chain_start = self.corner[heads]
        self.chain_end = self.end[last]
        self.chain_left = self.left[heads]
        self.chain_twin = cid[self.twin[heads]]
        self.chain_succ = cid[self.nxt[last]]

    def crack_midpoints(self) -> np.ndarray:
        """Midpoint of every half-crack, (n, 2)."""
        return 0.5 * (self.xy(self.corner) + self.xy(self.end))


def _list_rank(nxt, start):
    """Head (first element: a ``start`` one) of every element's run along ``nxt`` and its
    distance from it, by pointer jumping; −1 heads for elements on cycles without a start."""
    n = len(nxt)
    prev = np.empty(n, dtype=np.int64)
    prev[nxt] = np.arange(n)
    ptr = np.where(start, np.arange(n), prev)
    dist = np.where(start, 0, 1).astype(np.int64)
    for _ in range(int(np.ceil(np.log2(max(n, 2)))) + 2):
        done = start[ptr]
        if done.all():
            break
        dist = np.where(done, dist, dist + dist[ptr])
        ptr = np.where(done, ptr, ptr[ptr])
    head = np.where(start[ptr], ptr, -1)
    return head, dist


def _cycle_ids(succ_local, members, n):
    """Cycle id of each element of ``members`` (global ids) under the permutation restricted
    to them (``succ_local`` = their successors, global ids)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    g = coo_matrix((np.ones(len(members)), (members, succ_local)), shape=(n, n))
    _, lab = connected_components(g, directed=True, connection="weak")
    return lab[members]


def cells_to_mesh(cells, *, edge_points=0, merge_tol=0.0, labels=None, pixel_size=1.0):
    """Polygon mesh of a clean cell image (see the module docstring).

    Parameters
    ----------
    cells : int array (H, W)
        Cell ids ``0 … C−1`` (each a 4-connected region without holes, every id present),
        ``−1`` outside.
    edge_points : int
        Points sampled along each chain (0: one straight edge per pair of neighbours).
    merge_tol : float
        Junctions joined by a chain whose ends are closer than this (pixels) are merged.
    labels : array (C,), optional
        Stored as cell data ``label`` (the label of each cell in the user's image).
    pixel_size : float
        Length of one pixel (the mesh is scaled by it).

    Returns
    -------
    mesh : PolygonMesh
        An open patch, cells in id order; cell data ``label`` and ``pixel_area``.
    info : dict
        ``n_junctions`` (vertices at junctions), ``n_merged_junctions`` (contracted chains),
        ``n_chains``, ``n_refined`` (chains with more points than ``edge_points``), ``holes``
        (cells whose boundary has more than one loop; then ``mesh`` is None and the caller
        fills them: :func:`polymech.io.labels.image_to_mesh`).
    """
    cells = np.asarray(cells, dtype=np.int64)
    C = int(cells.max()) + 1 if cells.size else 0
    if C < 1:
        raise MeshError("the image has no cells (every pixel is background)")
    g = CrackGraph(cells)
    m = g.n_chains
    cl = g.chain_left
    cellchain = cl >= 0
    # ---- cycles of chains around each region; one per cell
    cyc = _cycle_ids(g.chain_succ, np.arange(m), m)
    ncyc = int(cyc.max()) + 1
    cyc_cell = np.full(ncyc, -1, dtype=np.int64)
    cyc_cell[cyc] = cl
    per_cell = np.bincount(cyc_cell[cyc_cell >= 0], minlength=C)
    holes = np.flatnonzero(per_cell > 1)
    missing = np.flatnonzero(per_cell == 0)
    if len(missing):
        raise MeshError(f"internal error: cell {int(missing[0])} has no boundary")
    info = {"holes": holes}
    if len(holes):
        return None, info
    # ---- contract short chains (merge close junctions), guarded
    P0 = g.xy(g.chain_start)
    P1 = g.xy(g.chain_end)
    short = (np.hypot(*(P1 - P0).T) < merge_tol) & (g.chain_start != g.chain_end)
    short &= short[g.chain_twin]
    nj_corner = np.flatnonzero(g.junction)
    for _ in range(4):
        vid, nv = _contract(g, nj_corner, short)
        bad = _bad_cells(g, vid, cellchain, short)
        if not len(bad):
            break
        # keep every chain of a cell that a contraction would break
        off = np.isin(cl, bad) | np.isin(cl[g.chain_twin], bad)
        short &= ~(off | off[g.chain_twin])
    else:  # pragma: no cover - the guard converges in one or two rounds
        short[:] = False
        vid, nv = _contract(g, nj_corner, short)
    keep = ~short
    # ---- points along chains: at least enough for three corners per cell, more where the
    # straight edge would stray far from a curved boundary
    nkept = np.bincount(cyc[keep], minlength=ncyc)
    need = np.where(nkept == 1, 2, np.where(nkept == 2, 1, 0))
    k = need[cyc]
    k = np.where(g.chain_start == g.chain_end, np.maximum(k, 2), k)
    kmin = np.where(cellchain, k, 0)
    k = np.maximum(k, int(edge_points))
    dev, chord = _chain_deviation(g)
    tol = np.maximum(DEVIATION_PX, DEVIATION_REL * chord)
    open_side = g.chain_left[g.chain_twin] < 0  # only along the open boundary: a point inside
    kdev = np.ceil(np.sqrt(dev / tol)).astype(np.int64) - 1  # is a two-fold vertex (floppy)
    k = np.maximum(k, np.where(open_side, kdev, 0))
    k = np.where(cellchain, k, 0)
    canon = np.arange(m) <= g.chain_twin
    cr = _cycle_rank(g.chain_succ, cyc)
    pix = np.bincount(cells[cells >= 0], minlength=C).astype(float)
    for _ in range(REFINE_ROUNDS):
        # no more points than cracks (distinct points), no fewer than the cell needs
        k = np.maximum(np.minimum(k, g.chain_len - 1), kmin)
        k = np.where(keep, np.maximum(k, k[g.chain_twin]), 0)
        mesh = _assemble(g, k, keep, canon, vid, nv, cr, C, pixel_size)
        invalid, poor = _bad_polygons(mesh, pix * float(pixel_size) ** 2)
        if not len(invalid) and not len(poor):
            break
        # an invalid polygon gets points on all its chains; one that is merely a poor picture
        # of its pixels only on its open-boundary chains (a point inside is a two-fold
        # vertex, which slides freely in the vertex model)
        on = np.isin(cl, invalid) | np.isin(cl[g.chain_twin], invalid)
        on |= open_side & np.isin(cl, poor)
        if not on.any():
            break
        k = np.where(on, 2 * k + 1, k)
    cd = {"pixel_area": pix}
    if labels is not None:
        cd["label"] = np.asarray(labels, dtype=float)
    mesh = mesh.with_cell_data(**cd)
    info.update(n_junctions=int(nv), n_merged_junctions=int(short.sum() // 2),
                n_chains=int(m // 2 if m else 0),
                n_refined=int(((k > int(edge_points)) & canon).sum()))
    return mesh, info


def _assemble(g, k, keep, canon, vid, nv, cr, C, pixel_size):
    """The mesh with ``k[c]`` points along every kept chain c (equal for a chain and its
    twin), junction vertices first."""
    cl = g.chain_left
    kc = np.where(canon, k, 0)
    base = nv + np.concatenate([[0], np.cumsum(kc)[:-1]])
    pts = _chain_points(g, np.flatnonzero(kc > 0), kc)
    nj_corner = np.flatnonzero(vid >= 0)
    vsum = np.zeros((nv, 2))
    np.add.at(vsum, vid[nj_corner], g.xy(nj_corner))
    vcount = np.bincount(vid[nj_corner], minlength=nv)
    vxy = vsum / np.maximum(vcount, 1)[:, None]
    sel = np.flatnonzero((cl >= 0) & keep)
    sel = sel[np.lexsort((cr[sel], cl[sel]))]
    cnt = 1 + k[sel]
    sides = np.bincount(cl[sel], weights=cnt, minlength=C).astype(np.int64)
    offsets = np.concatenate([[0], np.cumsum(sides)])
    # corner list per chain: its start vertex, then its points (reversed for a twin)
    tot = int(cnt.sum())
    c = np.repeat(sel, cnt)
    within = np.arange(tot) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    is_c = canon[c]
    owner = np.where(is_c, c, g.chain_twin[c])
    q = np.where(is_c, within - 1, k[c] - within)
    indices = np.where(within == 0, vid[g.chain_start[c]], base[owner] + q)
    verts = np.concatenate([vxy, pts]) if len(pts) else vxy
    used = np.zeros(len(verts), dtype=bool)
    used[indices] = True
    remap = np.cumsum(used) - 1
    return PolygonMesh(verts[used] * float(pixel_size), offsets, remap[indices])


def _chain_deviation(g):
    """Largest distance of a chain's crack midpoints from the chord between its ends, and the
    chord's length, per chain (pixels)."""
    mid = g.crack_midpoints()
    a = g.xy(g.chain_start)[g.chain_of]
    b = g.xy(g.chain_end)[g.chain_of]
    d = b - a
    L = np.hypot(d[:, 0], d[:, 1])
    r = mid - a
    cross = np.abs(d[:, 0] * r[:, 1] - d[:, 1] * r[:, 0])
    dist = np.where(L > 0, cross / np.maximum(L, 1e-300), np.hypot(r[:, 0], r[:, 1]))
    dev = np.zeros(g.n_chains)
    np.maximum.at(dev, g.chain_of, dist)
    chord = np.hypot(*(g.xy(g.chain_end) - g.xy(g.chain_start)).T)
    return dev, chord


def _bad_polygons(mesh, pixel_area):
    """Cells whose polygon is invalid (not counter-clockwise, self-intersecting), and cells
    whose polygon's area is far from their pixel count: (invalid ids, poor ids)."""
    a = mesh.cell_areas()
    ratio = a / np.maximum(pixel_area, 1e-300)
    poor = (ratio < AREA_RATIO[0]) | (ratio > AREA_RATIO[1])
    bad = a <= 0
    for b, cross, _, _ in side_crossings(mesh, mesh.corner_positions()):
        bad[b.cells[cross.any(axis=1)]] = True
    return np.flatnonzero(bad), np.flatnonzero(poor & ~bad)


def _contract(g, nj_corner, short):
    """Vertex id of every corner after contracting the ``short`` chains: (vid over all corners
    (−1 where no junction), number of vertices)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    nj = len(nj_corner)
    loc = np.full(len(g.junction), -1, dtype=np.int64)
    loc[nj_corner] = np.arange(nj)
    a, b = loc[g.chain_start[short]], loc[g.chain_end[short]]
    gr = coo_matrix((np.ones(len(a)), (a, b)), shape=(nj, nj))
    nv, comp = connected_components(gr, directed=False)
    vid = np.full(len(g.junction), -1, dtype=np.int64)
    vid[nj_corner] = comp
    return vid, nv


def _bad_cells(g, vid, cellchain, short):
    """Cells that the contraction would break: one touching a merged vertex twice, or one
    whose chains were all contracted (cells left with one or two chains get points)."""
    sel = np.flatnonzero(cellchain & ~short)
    cell = g.chain_left[sel]
    v = vid[g.chain_start[sel]]
    key, cnt = np.unique(np.stack([cell, v], axis=1), axis=0, return_counts=True)
    dup = key[cnt > 1, 0]
    # a cell whose chains were all contracted
    C = int(g.chain_left.max()) + 1
    has = np.bincount(cell, minlength=C) > 0
    had = np.bincount(g.chain_left[cellchain], minlength=C) > 0
    gone = np.flatnonzero(had & ~has)
    return np.union1d(dup, gone)


def _cycle_rank(succ, cyc):
    """Position of every chain in its cycle, counted from the cycle's smallest chain id."""
    m = len(succ)
    first = np.full(int(cyc.max()) + 1, m, dtype=np.int64)
    np.minimum.at(first, cyc, np.arange(m))
    start = np.arange(m) == first[cyc]
    head, rank = _list_rank(succ, start)
    return rank


def _chain_points(g, chains, kc):
    """``kc[c]`` points along each chain c in ``chains`` (in chain order): the mean of the crack
    midpoints in equal pieces of the chain around each point, (Σ kc, 2)."""
    if len(chains) == 0:
        return np.zeros((0, 2))
    mid = g.crack_midpoints()
    on = np.isin(g.chain_of, chains)
    h = np.flatnonzero(on)
    h = h[np.lexsort((g.rank[h], g.chain_of[h]))]
    # cumulative sums of the midpoints along each chain (global, offset per chain)
    cs = np.vstack([np.zeros((1, 2)), np.cumsum(mid[h], axis=0)])
    pos = np.searchsorted(np.sort(g.chain_of[h]), chains)  # start of each chain in h order
    L = g.chain_len[chains]
    kk = kc[chains]
    c_rep = np.repeat(np.arange(len(chains)), kk)
    qq = np.arange(int(kk.sum())) - np.repeat(np.cumsum(kk) - kk, kk) + 1  # 1..k
    kr, Lr = kk[c_rep], L[c_rep]
    lo = np.floor((qq - 0.5) / (kr + 1) * Lr).astype(np.int64)
    hi = np.ceil((qq + 0.5) / (kr + 1) * Lr).astype(np.int64)
    lo = np.clip(lo, 0, Lr - 1)
    hi = np.clip(np.maximum(hi, lo + 1), 1, Lr)
    s = pos[c_rep]
    return (cs[s + hi] - cs[s + lo]) / (hi - lo)[:, None]
