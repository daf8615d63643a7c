"""Is a :class:`~polymech.mesh.polygon.PolygonMesh` a valid polygon tiling?

:func:`validate` runs every check below and raises :class:`~polymech.errors.MeshError` naming
the first problem (with cell / vertex ids); every loader calls it.

Checks, in order: array shapes, finite coordinates, at least 3 corners per cell, vertex ids in
range, corner images of the right shape, no unused vertex, a right-handed finite box (periodic)
or no images (open), cell data of length C with finite parameters (K, Γ ≥ 0), no repeated
corner in a cell, no two vertices at one place, positive (counter-clockwise) areas, no
self-intersecting cell, at most two cells per edge, the two owners of an edge running it in
opposite directions, and (periodic) every edge shared by two cells and the cells covering the
box exactly.
"""

from __future__ import annotations

import numpy as np

from ..box import to_fractional
from ..errors import MeshError
from ..geometry import gather
from .build import wrap01

#: cell data names that are per-cell energy parameters (CONVENTIONS.md §1)
PARAMETER_NAMES = ("K", "A0", "Gamma", "P0")


def validate(mesh, area_rtol=1e-9):
    """Raise :class:`MeshError` naming the first problem of ``mesh``; see the module docstring.

    Parameters
    ----------
    mesh : PolygonMesh
    area_rtol : float
        Relative tolerance (× √C) of the periodic area-coverage check.
    """
    v, off, idx = mesh.vertices, mesh.offsets, mesh.indices
    if v.ndim != 2 or v.shape[1] != 2:
        raise MeshError(f"vertices must have shape (V, 2), got {v.shape}")
    if len(v) == 0 or len(off) < 2:
        raise MeshError("the mesh is empty (no vertices or no cells)")
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        raise MeshError(f"vertex {int(np.flatnonzero(bad)[0])} has a NaN or inf coordinate")
    if off[0] != 0 or off[-1] != len(idx) or (np.diff(off) < 0).any():
        raise MeshError("cell offsets are not a valid CSR offsets array")
    sides = np.diff(off)
    if (sides < 3).any():
        c = int(np.flatnonzero(sides < 3)[0])
        raise MeshError(f"cell {c} has {sides[c]} corners (fewer than 3)")
    if (idx < 0).any() or (idx >= len(v)).any():
        k = int(np.flatnonzero((idx < 0) | (idx >= len(v)))[0])
        c = int(np.searchsorted(off, k, side="right") - 1)
        raise MeshError(f"cell {c} refers to vertex {int(idx[k])}, which does not exist "
                        f"(V = {len(v)})")
    if mesh.images.shape != (len(idx), 2):
        raise MeshError(f"images must have shape (nnz, 2) = ({len(idx)}, 2), "
                        f"got {mesh.images.shape}")
    used = np.bincount(idx, minlength=len(v))
    if (used == 0).any():
        raise MeshError(f"vertex {int(np.flatnonzero(used == 0)[0])} belongs to no cell "
                        "(dangling vertex)")
    if mesh.periodic:
        check_box(mesh.box)
    elif (mesh.images != 0).any():
        raise MeshError("corner images are given but the mesh has no box")
    _check_cell_data(mesh)
    topo = mesh.topology
    # repeated corner: the same (vertex, image) twice in one cell
    cell = topo.cell_of_corner
    key = np.stack([cell, idx, mesh.images[:, 0], mesh.images[:, 1]], 1)
    k = _first_duplicate_row(key)
    if k is not None:
        raise MeshError(f"cell {int(key[k, 0])} repeats corner vertex {int(key[k, 1])}")
    _check_duplicate_vertices(mesh)
    areas = mesh.cell_areas()
    bad = ~(areas > 0)
    if bad.any():
        c = int(np.flatnonzero(bad)[0])
        kind = "zero" if areas[c] == 0 else ("negative (clockwise)" if areas[c] < 0
                                             else "undefined")
        raise MeshError(f"cell {c} has {kind} area {areas[c]:.6g}")
    _check_self_intersection(mesh, mesh.corner_positions())
    e = topo.edges
    over = e.count > 2
    if over.any():
        i = int(np.flatnonzero(over)[0])
        raise MeshError(f"edge {tuple(int(x) for x in e.verts[i])} is shared by "
                        f"{int(e.count[i])} cells (more than two)")
    # orientation: the two owners must traverse the edge in opposite directions
    dkey, _ = topo.side_keys(directed=True)
    k = _first_duplicate_row(dkey[:, None])
    if k is not None:
        a, b = int(idx[k]), int(idx[topo.next_corner[k]])
        raise MeshError(f"edge ({a}, {b}) is run in the same direction by two cells "
                        "(inconsistent orientation)")
    if mesh.periodic:
        single = e.count < 2
        if single.any():
            i = int(np.flatnonzero(single)[0])
            raise MeshError(f"edge {tuple(int(x) for x in e.verts[i])} of cell "
                            f"{int(e.cells[i, 0])} has no neighbour: the cells do not "
                            "tile the periodic box")
        tot, box_a = float(areas.sum()), mesh.area()
        if abs(tot - box_a) > area_rtol * box_a * max(1.0, np.sqrt(mesh.n_cells)):
            raise MeshError(f"cells cover area {tot:.12g} but the box has area "
                            f"{box_a:.12g}: the cells do not tile the periodic box")


def check_box(box, scale=None):
    """Raise :class:`MeshError` unless ``box`` (2, 2) is a finite, right-handed,
    non-degenerate pair of lattice vectors (rows); ``scale`` (a length of the mesh, optional)
    rules out boxes too small to hold it."""
    box = np.asarray(box, dtype=float)
    if box.shape != (2, 2) or not np.isfinite(box).all():
        raise MeshError("box must be a finite 2x2 array (rows = lattice vectors)")
    det = float(np.linalg.det(box))
    if det <= 0:
        raise MeshError(f"box has determinant {det:.6g} <= 0 (rows must be a "
                        "right-handed pair of lattice vectors)")
    la, lb = (float(np.linalg.norm(r)) for r in box)
    if det <= 1e-9 * la * lb:
        raise MeshError(f"box is degenerate (determinant {det:.3g} for lattice vectors of "
                        f"lengths {la:.3g} and {lb:.3g}: nearly parallel)")
    if scale is not None and scale > 0 and min(la, lb) < 1e-9 * scale:
        raise MeshError(f"box is degenerate (a lattice vector of length {min(la, lb):.3g} for a "
                        f"mesh of size {scale:.3g})")
    return box


def _check_cell_data(mesh):
    for name, arr in mesh.cell_data.items():
        if len(arr) != mesh.n_cells:
            raise MeshError(f"cell data '{name}' has length {len(arr)}, expected "
                            f"{mesh.n_cells} (one value per cell)")
        if name in PARAMETER_NAMES:
            a = np.asarray(arr, dtype=float)
            bad = ~np.isfinite(a)
            if bad.any():
                c = int(np.flatnonzero(bad)[0])
                raise MeshError(f"cell data '{name}' is not finite (cell {c}: {a[c]})")
            if name in ("K", "Gamma") and (a < 0).any():
                c = int(np.flatnonzero(a < 0)[0])
                raise MeshError(f"cell data '{name}' must be >= 0 (cell {c}: {a[c]:.6g})")


def near_pair(points, tol, period=None):
    """The first pair (i, j) of ``points`` (n, 2) closer than ``tol`` per coordinate, or None.

    Grid hashing (no KD-tree, so reading a mesh does not load scipy.spatial): two points that
    close share a cell of side 2·tol in one of four grids shifted by tol; candidates found by
    sorting are then checked exactly. ``period`` (scalar) wraps coordinates (fractional
    coordinates of a periodic mesh, period 1)."""
    p = np.asarray(points, dtype=float)
    if len(p) < 2 or not tol > 0:
        return None
    h = 2.0 * tol
    best = None
    for sx in (0.0, tol):
        for sy in (0.0, tol):
            q = np.floor((p + np.array([sx, sy])) / h).astype(np.int64)
            if period is not None:
                nb = max(int(np.floor(period / h)), 1)
                q %= nb
            order = np.lexsort((q[:, 1], q[:, 0]))
            qs = q[order]
            same = np.flatnonzero((qs[1:] == qs[:-1]).all(axis=1))
            if not len(same):
                continue
            a, b = order[same], order[same + 1]
            d = np.abs(p[a] - p[b])
            if period is not None:
                d = np.minimum(d, period - d)
            close = (d < tol).all(axis=1)
            if close.any():
                k = int(np.flatnonzero(close)[0])
                pair = tuple(sorted((int(a[k]), int(b[k]))))
                best = pair if best is None or pair < best else best
    return best


def _check_duplicate_vertices(mesh):
    v = mesh.vertices
    if len(v) < 2:
        return
    lengths = mesh.edge_lengths()
    scale = float(np.median(lengths)) if len(lengths) else 1.0
    if mesh.periodic:
        s = wrap01(to_fractional(v, mesh.box))
        pair = near_pair(s, 1e-10 * scale / np.min(np.linalg.norm(mesh.box, axis=1)), period=1.0)
    else:
        pair = near_pair(v, 1e-10 * scale)
    if pair is not None:
        raise MeshError(f"vertices {pair[0]} and {pair[1]} coincide (duplicate vertex)")


def check_simple(mesh):
    """Raise :class:`MeshError` naming the first self-intersecting cell of ``mesh``."""
    _check_self_intersection(mesh, mesh.corner_positions())


def side_crossings(mesh, y):
    """Per side-count bucket of ``mesh`` with k ≥ 4: ``(bucket, cross, i, j)`` where ``cross``
    (C_k, n_pairs) bool marks the non-adjacent side pairs (i, j) of each cell that cross, for
    the corner positions ``y`` (nnz, 2) (vectorized per bucket).

    Sides i (corners p, p') and j (q, q') cross where q, q' lie strictly on opposite sides of
    the line of side i and p, p' on opposite sides of that of side j: with d = p' − p,
    o(q) = d × (q − p), the products o(q) o(q') and the like for side j are negative. Corners
    are taken relative to each cell's first one (digits kept far from the origin), gathered by
    ``np.take`` (fancy indexing costs several times as much)."""
    for b in mesh.topology.buckets:
        k = b.k
        if k < 4:
            continue
        Y = gather(y, b.pos)  # (C, k, 2)
        Y -= Y[:, :1]
        X, Z = Y[..., 0], Y[..., 1]
        DX, DZ = np.roll(X, -1, axis=1) - X, np.roll(Z, -1, axis=1) - Z
        i, j = np.triu_indices(k, 2)
        keep = ~((i == 0) & (j == k - 1))
        i, j = i[keep], j[keep]
        i1, j1 = (i + 1) % k, (j + 1) % k

        def side(a, c, c1):  # o of corners c and c1 against side a, (C, n_pairs) each
            xa, za = np.take(X, a, axis=1), np.take(Z, a, axis=1)
            dx, dz = np.take(DX, a, axis=1), np.take(DZ, a, axis=1)
            o = dx * (np.take(Z, c, axis=1) - za) - dz * (np.take(X, c, axis=1) - xa)
            o *= dx * (np.take(Z, c1, axis=1) - za) - dz * (np.take(X, c1, axis=1) - xa)
            return o < 0

        cross = side(i, j, j1)
        cross &= side(j, i, i1)
        yield b, cross, i, j


def self_intersections(mesh, y):
    """(cell, side i, side j) of the first crossing of non-adjacent sides per bucket, for the
    corner positions ``y`` (nnz, 2) of ``mesh``'s cells: a list, empty when every cell is a
    simple polygon."""
    out = []
    for b, cross, i, j in side_crossings(mesh, y):
        if cross.any():
            c, s = np.argwhere(cross)[0]
            out.append((int(b.cells[c]), int(i[s]), int(j[s])))
    return out


def _check_self_intersection(mesh, y):
    """Non-adjacent sides of a cell must not cross."""
    hits = self_intersections(mesh, y)
    if hits:
        c, i, j = min(hits)
        raise MeshError(f"cell {c} is self-intersecting (sides {i} and {j} cross)")


def _first_duplicate_row(key):
    """Index of the first row of ``key`` (n, m) that occurs more than once, or None."""
    if key.shape[1] == 1:
        k = key[:, 0]
        order = np.argsort(k, kind="stable")
        ks = k[order]
        dup = np.flatnonzero(ks[1:] == ks[:-1])
        if not len(dup):
            return None
        rows = np.union1d(order[dup], order[dup + 1])
        return int(rows.min())
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    dup = np.flatnonzero(cnt[inv] > 1)
    return int(dup[0]) if len(dup) else None
