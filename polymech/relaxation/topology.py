"""Topology changes during a relaxation: T2 removal of collapsing triangles, then the
dissolving of two-fold vertices at short edges (which no T1 can take), then T1 swaps of short
edges, batched (every candidate of one check at once) and rebound to the model; and, at
convergence, the splitting of higher-order vertices where a split lowers the
energy (:func:`resolve_vertices`).

A quadruple of cells swapped back and forth gets a longer new edge each time (× 2, the
hysteresis), so that a swap cannot ping-pong forever.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from ..mesh import changes, splits
from .scales import cell_force_scales
from .state import State

log = logging.getLogger(__name__)


#: Newton stops for a T1 at once only when an edge falls below this × the threshold
URGENT = 0.25


class TopologyLog:
    """Every change of one relaxation, and the hysteresis counts of the T1 quadruples."""

    def __init__(self):
        self.t1 = []
        self.t2 = []
        self.twofold = []
        self.splits = []
        self.kept = {}  # higher-order vertex (current id) → its ring cells (start ids), stable
        self.unsplittable = {}  # … unstable, but every split tried folds a cell
        self.swap_count = {}

    @property
    def n_t1(self):
        """T1 transitions so far."""
        return len(self.t1)

    @property
    def n_t2(self):
        """T2 transitions so far."""
        return len(self.t2)

    @property
    def n_changes(self):
        """Topology changes of every kind so far (T1, T2, dissolved two-fold vertices, split
        higher-order vertices)."""
        return len(self.t1) + len(self.t2) + len(self.twofold) + len(self.splits)


def t1_threshold(mesh, opts) -> float:
    """Absolute T1 threshold: ``opts.t1_threshold`` × the current mean edge length (a
    uniformly shrinking or growing tissue triggers nothing)."""
    return opts.t1_threshold * float(np.mean(mesh.edge_lengths()))


def _squeeze_swaps(mesh, opts):
    """(cell, edge) pairs: polygons of four or more sides whose area fell below the T2 area
    (× the mean cell area), smallest first, each with its shortest swappable side — cells
    squeezed flat with finite edges (seen near the rigidity transition, p0 ≈ 3.9, where a
    small cell gains perimeter by thinning into a sliver). T2 removes triangles only; these
    are first reduced to a triangle (:func:`_squeeze`)."""
    areas = mesh.cell_areas()
    a = float(np.mean(np.abs(areas)))
    topo = mesh.topology
    cand = np.flatnonzero((areas < opts.t2_area * a) & (topo.sides > 3))
    return _squeeze_pairs(mesh, cand[np.argsort(areas[cand])])


def _squeeze_pairs(mesh, cells):
    """(cell, its shortest swappable side) for those of ``cells`` that have one."""
    out = []
    for c in cells:
        edges = changes.t1_candidates(mesh, np.inf, among=_sides_of(mesh, c))
        if len(edges):
            out.append((int(c), int(edges[0])))
    return out


def _sides_of(mesh, c):
    """Edge ids of the sides of cell ``c``."""
    return mesh.topology.edges.side[mesh.offsets[c]:mesh.offsets[c + 1]]


#: rounds of squeezing swaps in one topology step (each takes one side off each polygon)
SQUEEZE_ROUNDS = 16


def _squeeze(mesh, model, opts, tlog, cell_ids):
    """Reduce every squeezed polygon (:func:`_squeeze_swaps`) to a triangle by T1 swaps of
    its shortest swappable side, so that the T2 step that follows removes it: one swap per
    polygon and round, the polygons of a round in one batch (one rebuild of the mesh, not
    one per swap: at 10⁵ cells a rebuild and the edge table cost ~100 ms). The swaps are
    T1 records like any other (their ``squeeze`` key names the cell). Returns (mesh, model,
    changed)."""
    changed = False
    swaps = _squeeze_swaps(mesh, opts)
    squeezed = [c for c, _ in swaps]  # decided once: a polygon whose area a swap lets grow
    for _ in range(SQUEEZE_ROUNDS):   # past the T2 area is still reduced to a triangle
        if not swaps:
            break
        thr = t1_threshold(mesh, opts)
        new_mesh, recs = changes.t1(mesh, np.array([e for _, e in swaps]),
                                    opts.t1_new_length * thr)
        if not recs:
            break
        owners = [c for c, _ in swaps]
        for r in recs:  # the squeezed cell loses the side: it is P or Q of the swap
            r["squeeze"] = int(cell_ids[next(c for c in owners if c in r["cells"][:2])])
        model = _record_t1(recs, mesh, new_mesh, model, cell_ids, tlog)
        mesh, changed = new_mesh, True
        swaps = _squeeze_pairs(mesh, [c for c in squeezed  # T1 keeps the cell ids
                                      if mesh.topology.sides[c] > 3])
        for r in recs:
            log.info("squeezed cell %d by a T1 of edge %s", r["squeeze"], r["edge"])
    return mesh, model, changed


def _record_t1(recs, mesh, new_mesh, model, cell_ids, tlog):
    """Log the T1 records ``recs`` of ``mesh`` → ``new_mesh``: start-mesh cell ids, the
    energy change of each swap (the energies of its four cells, whose sides carry every term
    the swap changed), the hysteresis counts. Returns the model rebound to ``new_mesh``."""
    quads = np.array([r["cells"] for r in recs])  # disjoint: one swap per cell
    inside = quads >= 0  # −1: the outside, at a boundary swap of an open patch
    e_old = model.assembler.cell_energies(mesh.corner_positions(), quads[inside])
    model = model.rebind(new_mesh)
    e_new = model.assembler.cell_energies(new_mesh.corner_positions(), quads[inside])
    dE = np.where(inside, (e_new - e_old)[np.maximum(quads, 0)], 0.0).sum(axis=1)
    start_ids = np.where(inside, cell_ids[np.maximum(quads, 0)], -1)
    for r, d, key, ids in zip(recs, dE.tolist(), _quad_keys(quads, cell_ids),
                              start_ids.tolist()):
        tlog.swap_count[key] = tlog.swap_count.get(key, 0) + 1
        r["cells"] = tuple(ids)
        r["energy_change"] = d
    tlog.t1.extend(recs)
    return model


def _quads(topo, edges) -> np.ndarray:
    """The cells (P, Q, R, S) around each edge to swap, (K, 4) (−1: the outside)."""
    fr = changes.interior_frames(topo, edges)
    if fr is not None:
        return np.stack([fr[k] for k in "PQRS"], axis=1)
    return np.array([changes.swap_cells(topo, i) for i in edges], dtype=np.int64)


def _quad_keys(quads, cell_ids):
    """The hysteresis key of each quadruple (K, 4): the frozenset of its start-mesh cell ids."""
    ids = np.where(quads >= 0, cell_ids[np.maximum(quads, 0)], -1).tolist()
    return [frozenset(c for c in row if c >= 0) for row in ids]


def pending(state, opts, urgent=False) -> bool:
    """Is there a T1 or T2 to do at this state? With ``urgent``, only T2s and T1s of edges
    below a quarter of the threshold (collapsing: Newton defers the others to its end, so
    that one symbolic analysis serves more iterations and a batch holds more swaps)."""
    mesh = state.mesh
    if opts.t2 and (len(_t2_cands(mesh, opts)) or _squeeze_swaps(mesh, opts)):
        return True
    if opts.t1:
        thr = t1_threshold(mesh, opts)
        if urgent:
            thr *= URGENT
            if mesh.edge_lengths().min() >= thr:
                return False
        return (len(changes.t1_candidates(mesh, thr)) > 0
                or len(changes.twofold_candidates(mesh, thr, limit=1)) > 0)
    return False


def _t2_cands(mesh, opts):
    a = float(np.mean(np.abs(mesh.cell_areas())))
    thr = t1_threshold(mesh, opts) if opts.t1 else 0.0
    return changes.t2_candidates(mesh, opts.t2_area * a, edge_threshold=thr,
                                 edge_area=0.1 * a)


def apply(state: State, opts, tlog: TopologyLog, timings, forced=(), widen=1.0) -> State | None:
    """Apply every pending T2, then every pending T1 (a batch; the edges below ``widen`` × the
    threshold, and the edge ids ``forced`` whatever their length, where a swap is possible);
    a new :class:`State` with the model rebound, or None when nothing changed."""
    t0 = time.perf_counter()
    mesh, model, cell_ids = state.mesh, state.model, state.cell_ids
    vertex_ids = state.vertex_ids
    changed = False
    if opts.t2:
        mesh, model, changed = _squeeze(mesh, model, opts, tlog, cell_ids)
        cand = _t2_cands(mesh, opts)
        if len(cand):
            new_mesh, recs, cmap = changes.t2(mesh, cand)
            if recs:
                for r in recs:
                    r["cell"] = int(cell_ids[r["cell"]])
                tlog.t2.extend(recs)
                gone = np.zeros(mesh.n_vertices, dtype=bool)  # each T2 keeps its first vertex
                gone[[v for r in recs for v in r["vertices"][1:]]] = True
                vertex_ids = vertex_ids[~gone]
                vmap = np.cumsum(~gone) - 1  # new id of every old vertex; a merged one: its
                for r in recs:  # triangle's first (the three edges out of it keep their Λ)
                    vmap[list(r["vertices"][1:])] = vmap[r["vertices"][0]]
                model = model.rebind(new_mesh, cell_map=cmap, vertex_map=vmap)
                cell_ids = cell_ids[cmap >= 0]
                mesh = new_mesh
                changed = True
                log.info("%d T2 transition(s) (total %d)", len(recs), tlog.n_t2)
    if opts.t1:
        # a two-fold vertex (a segmentation's chain point, a corner of one boundary cell) that
        # slid onto a neighbour: dissolved, its two edges one (no T1 takes such an edge)
        two = changes.twofold_candidates(mesh, widen * t1_threshold(mesh, opts))
        if len(two):
            new_mesh, recs = changes.dissolve_twofold(mesh, two)
            for r in recs:
                r["cells"] = tuple(int(cell_ids[c]) if c >= 0 else -1 for c in r["cells"])
            tlog.twofold.extend(recs)
            kept = np.ones(mesh.n_vertices, dtype=bool)
            kept[two] = False
            vertex_ids = vertex_ids[kept]
            model = model.rebind(new_mesh, vertex_map=np.where(kept, np.cumsum(kept) - 1, -1))
            mesh = new_mesh
            changed = True
            log.info("%d two-fold vertex(es) dissolved (total %d)", len(recs),
                     len(tlog.twofold))
        thr = t1_threshold(mesh, opts)
        cand = changes.t1_candidates(mesh, widen * thr)
        if len(forced) and not changed:  # (a T2 renumbered the edges: forced ids are stale)
            # (only the forced ids are tested: a full candidate pass loops over every edge)
            extra = changes.t1_candidates(mesh, np.inf, among=forced)
            cand = np.concatenate([cand, np.setdiff1d(extra, cand)])
        if len(cand):
            lens = np.empty(len(cand))
            for q, key in enumerate(_quad_keys(_quads(mesh.topology, cand), cell_ids)):
                k = tlog.swap_count.get(key, 0)
                lens[q] = min(opts.t1_new_length * thr * 2.0 ** min(k, 30),
                              0.5 * thr / opts.t1_threshold)
            new_mesh, recs = changes.t1(mesh, cand, lens)
            if recs:
                model = _record_t1(recs, mesh, new_mesh, model, cell_ids, tlog)
                mesh = new_mesh
                changed = True
                log.info("%d T1 transition(s) (total %d)", len(recs), tlog.n_t1)
    timings["topology"] = timings.get("topology", 0.0) + time.perf_counter() - t0
    if not changed:
        return None
    return State(model, mesh, state.box, cell_ids, vertex_ids)


#: the first-order energy change of a split is measured with its new edge this × the mean edge
#: (and twice that: the O(ℓ) remainder is extrapolated away)
SPLIT_PROBE = 1e-6
#: a split is made where its slope dE/dℓ (the most negative over the new edge's allowed
#: directions) is below −this × the largest force scale of the vertex's cells (and below the
#: probes' rounding, 64 eps × the cells' energy / ℓ)
SPLIT_SLOPE = 1e-9
#: directions tried for a split's new edge: the steepest, then the allowed ones of this grid
SPLIT_DIRECTIONS = 72
#: candidate (split, direction) pairs tested for a fold per vertex, best first
SPLIT_TRIES = 6


def _ring_cells_batches(cand, rings, n_cells):
    """The vertices ``cand`` in batches whose rings share no cell (greedy, in order)."""
    todo, out = list(cand), []
    while todo:
        used = np.zeros(n_cells, dtype=bool)
        batch, rest = [], []
        for v in todo:
            if used[rings[v]].any():
                rest.append(v)
            else:
                batch.append(v)
                used[rings[v]] = True
        out.append(batch)
        todo = rest
    return out


def _in_arc(phi, a, b):
    """Is the angle ``phi`` (array) on the counter-clockwise arc from a to b (inclusive)?"""
    two = 2 * np.pi
    return np.mod(phi - a, two) <= np.mod(b - a, two) + 1e-12


def _candidates(T, G, dirs, i, j):
    """(slope, unit n) of the allowed directions of split (i, j), best first: v1 = v + ℓn/2
    moves out of v2's cells and v2 out of v1's (n not on the arc of v2's edges j … i − 1, −n
    not on that of v1's edges i … j − 1; elsewhere a cell folds at every length). Slope T +
    n·G; the steepest n = −G/|G| where allowed, then a grid of ``SPLIT_DIRECTIONS`` (the best
    2 × ``SPLIT_TRIES``)."""
    d = len(dirs)
    ang = np.arctan2(dirs[:, 1], dirs[:, 0])
    phi = np.linspace(-np.pi, np.pi, SPLIT_DIRECTIONS, endpoint=False)
    gn = float(np.linalg.norm(G))
    if gn > 0:
        phi = np.concatenate([[np.arctan2(-G[1], -G[0])], phi])
    n = np.column_stack([np.cos(phi), np.sin(phi)])
    bad2 = _in_arc(phi, ang[j], ang[(i - 1) % d])
    bad1 = _in_arc(phi + np.pi, ang[i], ang[(j - 1) % d])
    ok = ~bad2 & ~bad1
    slope = T + n @ G
    order = np.flatnonzero(ok)[np.argsort(slope[ok], kind="stable")][:2 * SPLIT_TRIES]
    return [(float(slope[k]), n[k]) for k in order]


def resolve_vertices(state: State, opts, tlog: TopologyLog, timings) -> State | None:
    """Split the higher-order vertices (four or more edges, also on an open boundary;
    :mod:`polymech.mesh.splits`) that a split destabilizes, each by its steepest allowed
    split; a new :class:`State` with the model rebound, or None when nothing changed.

    Called at force balance. The energy change of a split by a new edge of length ℓ pointing
    along the unit vector n (v1 = v + ℓn/2, v2 = v − ℓn/2) is, to first order,
    ℓ (T + n·G): T the new edge's tension (∂E/∂ℓ of its own length), G half the difference
    of the forces of v1's and v2's sectors (the vertex's net force drops out). Both are read
    off probes of the ring cells' energy along ±x and +y at ℓ = ``SPLIT_PROBE`` × the mean
    edge and at 2ℓ (the O(ℓ) remainder extrapolated away), for every split of the vertex.
    A split allows only the directions that move v1 out of v2's cells and v2 out of v1's
    (else a cell folds at every length); over those, the steepest (n = −G/|G| where allowed)
    is made where its slope is below −``SPLIT_SLOPE`` × the largest force scale of the
    vertex's cells and the probes' rounding: the vertex is unstable, whatever the remainder of
    order ℓ² does at finite ℓ (near the rigidity transition, where the tensions are small, a
    split at a T1's new edge length can cost energy before the neighbours relax). The new
    edge is placed at a T1's new length (``t1_new_length`` × the threshold, at most half the
    mean edge); a split that folds a cell there takes the next allowed direction or split
    (``SPLIT_TRIES``), then a quarter of the length. A vertex no split destabilizes is kept
    (``tlog.kept``: stable, as a four-fold vertex can be in the vertex model, or flat at zero
    tension) and tried again at the next call; one whose every tried split folds a cell is
    ``tlog.unsplittable``; a vertex of five or more edges splits once per call (the rest is
    decided at the next balance). Vertices sharing no cell are probed and tested together;
    the splits are made at once (one that folds a cell with a neighbour's split waits for the
    next call). A per-edge tension of the new edge is the mean of the vertex's edges' (a
    T1's new edge takes the swapped one's)."""
    t0 = time.perf_counter()
    mesh, model, cell_ids, vertex_ids = state.mesh, state.model, state.cell_ids, state.vertex_ids
    tlog.kept, tlog.unsplittable = {}, {}
    cand = splits.higher_order_vertices(mesh).tolist()
    if not cand:
        return None
    L_mean = float(np.mean(mesh.edge_lengths()))
    probe = SPLIT_PROBE * L_mean
    length = min(opts.t1_new_length * t1_threshold(mesh, opts), 0.5 * L_mean)
    c_scale = cell_force_scales(model, mesh)
    off, vcells = mesh.topology.vertex_cells
    rings = {v: vcells[off[v]:off[v + 1]] for v in cand}
    ring_of = {v: splits.vertex_ring(mesh, v) for v in cand}
    Y0 = mesh.corner_positions()
    ident = np.arange(mesh.n_vertices)
    batches = _ring_cells_batches(cand, rings, mesh.n_cells)
    probes = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]])
    options = {v: splits.split_options(len(ring_of[v][1])) for v in cand}  # (+ the outside)
    tried_of = {v: [] for v in cand}  # (slope, (v, i, j), n), best first
    floor = {}
    eps = np.finfo(float).eps

    def ring_energies(m, splits_made, cells):
        probed = _local_new_tension(model, model.rebind(m, vertex_map=ident), mesh, m,
                                    [sp[0] for sp in splits_made])
        return probed.assembler.cell_energies(m.corner_positions(), cells)

    for batch in batches:
        cells = np.concatenate([rings[v] for v in batch])
        e_old = model.assembler.cell_energies(Y0, cells)
        before = {v: float(e_old[rings[v]].sum()) for v in batch}
        for v in batch:
            floor[v] = max(SPLIT_SLOPE * float(c_scale[rings[v]].max()),
                           64 * eps * float(np.abs(e_old[rings[v]]).sum()) / probe)
        for o in range(max(len(options[v]) for v in batch)):
            tried = [(v, *options[v][o]) for v in batch if o < len(options[v])]
            slope = np.empty((len(tried), 3))
            for q, n in enumerate(probes):
                sl = []
                for h in (probe, 2 * probe):
                    m, _ = splits.split_vertices(mesh, tried, h,
                                                 np.repeat(n[None], len(tried), axis=0),
                                                 check=False, rings=ring_of, records=False)
                    e_new = ring_energies(m, tried, cells)
                    sl.append([(float(e_new[rings[sp[0]]].sum()) - before[sp[0]]) / h
                               for sp in tried])
                slope[:, q] = 2.0 * np.asarray(sl[0]) - np.asarray(sl[1])
            T = 0.5 * (slope[:, 0] + slope[:, 1])
            G = np.column_stack([0.5 * (slope[:, 0] - slope[:, 1]), slope[:, 2] - T])
            for t, sp in enumerate(tried):
                dirs = ring_of[sp[0]][1]
                tried_of[sp[0]] += [(s_, sp, n_) for s_, n_ in
                                    _candidates(float(T[t]), G[t], dirs, sp[1], sp[2])]
    unstable = []
    for v in cand:
        tried_of[v].sort(key=lambda x: x[0])
        if tried_of[v] and tried_of[v][0][0] < -floor[v]:
            unstable.append(v)
        else:
            tlog.kept[v] = tuple(int(cell_ids[c]) for c in rings[v])
    # a split per unstable vertex that folds no cell: tested batch by batch (rings disjoint,
    # so one vertex's fold does not block another), the next candidate where it folds
    chosen = {}
    for batch in _ring_cells_batches(unstable, rings, mesh.n_cells):
        # distinct (split, direction) candidates well apart (5° at least), best first
        picks = {}
        for v in batch:
            seen = []
            for s_, sp, n_ in tried_of[v]:
                if s_ >= -floor[v]:
                    break
                if any(sp == q and float(n_ @ m_) > np.cos(np.radians(5)) for _, q, m_ in seen):
                    continue
                seen.append((s_, sp, n_))
                if len(seen) >= SPLIT_TRIES:
                    break
            picks[v] = [(s_, sp, n_, ell) for ell in (length, 0.25 * length)
                        for s_, sp, n_ in seen]
        at = {v: 0 for v in batch}
        while True:
            left = [v for v in batch if v not in chosen and at[v] < len(picks[v])]
            if not left:
                break
            sel = [picks[v][at[v]] for v in left]
            _, recs = splits.split_vertices(mesh, [p[1] for p in sel], [p[3] for p in sel],
                                            np.array([p[2] for p in sel]), rings=ring_of)
            for v, p, r in zip(left, sel, recs):
                if r["valid"]:
                    chosen[v] = p
                else:
                    at[v] += 1
    for v in unstable:
        if v not in chosen:
            tlog.unsplittable[v] = tuple(int(cell_ids[c]) for c in rings[v])
    take = [v for v in unstable if v in chosen]
    new_mesh = recs = None
    while take:  # all at once; a split folding a cell with a neighbour's waits
        new_mesh, recs = splits.split_vertices(
            mesh, [chosen[v][1] for v in take], [chosen[v][3] for v in take],
            np.array([chosen[v][2] for v in take]), rings=ring_of)
        bad = [k for k, r in enumerate(recs) if not r["valid"]]
        if not bad:
            break
        take = [v for k, v in enumerate(take) if k != bad[-1]]
    if not take:
        timings["topology"] = timings.get("topology", 0.0) + time.perf_counter() - t0
        return None
    for r, v in zip(recs, take):
        r["cells"] = tuple(int(cell_ids[c]) for c in r["cells"])
        r["pair"] = tuple(int(cell_ids[c]) if c >= 0 else -1 for c in r["pair"])
        r["slope"] = chosen[v][0]
        del r["valid"]
    tlog.splits.extend(recs)
    vertex_ids = np.concatenate([vertex_ids, vertex_ids[take]])
    new_model = _local_new_tension(model, model.rebind(new_mesh, vertex_map=ident), mesh,
                                   new_mesh, take)
    log.info("%d higher-order vertex(es) split (total %d)", len(recs), len(tlog.splits))
    timings["topology"] = timings.get("topology", 0.0) + time.perf_counter() - t0
    return State(new_model, new_mesh, state.box, cell_ids, vertex_ids)


def _local_new_tension(old_model, model, old_mesh, new_mesh, split):
    """``model`` (rebound to ``new_mesh``) with the per-edge tension of each split's new edge
    (between vertex ``split[k]`` and the new vertex V + k) the mean of that vertex's edges'
    in ``old_model`` (the remap gave it the mean of all edges: nothing disappeared)."""
    t_old, t = old_model.term("tension"), model.term("tension")
    if t_old is None or np.all(t_old.Lambda == t_old.Lambda[0]):
        return model
    from ..energy import LineTension
    from ..model import Model

    old = old_mesh.topology.edges.verts
    ne = new_mesh.topology.edges.verts
    lam = np.array(t.Lambda, dtype=float)
    V = old_mesh.n_vertices
    inner = new_mesh.topology.edges.cells[:, 1] >= 0
    for k, v in enumerate(split):  # (a new boundary edge keeps the remap's: its cell's others)
        new = ((ne[:, 0] == v) & (ne[:, 1] == V + k)) | ((ne[:, 1] == v) & (ne[:, 0] == V + k))
        lam[new & inner] = float(np.mean(t_old.Lambda[(old == v).any(axis=1)]))
    terms = [LineTension(lam) if x is t else x for x in model.terms]
    return Model(new_mesh, terms, model.meta)
