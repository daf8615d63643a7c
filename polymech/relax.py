r"""Ground states: Newton over vertices and box, with saddle escape and a first-order fallback.

The unknowns are vertex displacements u and, when the box relaxes, a symmetric strain e of the
box (no rotation): corners move as :math:`\mathbf y = (I+e)\mathbf X + \mathbf u`. Each Newton
step solves the full system

.. math::

    \begin{pmatrix} H + \mu D & \Xi \\ \Xi^{\mathsf T} & \partial^2_e E + \mu D_e\end{pmatrix}
    \begin{pmatrix} \delta u \\ \delta e \end{pmatrix} = -\begin{pmatrix} g \\ \partial_e E
    \end{pmatrix}

(Levenberg–Marquardt damping μ on the Jacobi-scaled system, one vertex pinned against
translations). μ is raised until the damped matrix is positive definite (read from the
factorization's inertia), so every step is a descent step even where H is indefinite or
singular; trial steps are accepted on the ratio of actual to predicted energy change, where the
actual change is computed per element without cancellation
(:meth:`~polymech.assembly.Assembler.energy_change`) — so the ratio stays meaningful down to
forces of 1e-12 and below. Steps that invert a cell are rejected.

At a stationary point the lowest eigenvalues are checked (inertia of the scaled Hessian + τI).
A negative mode — e.g. the regular hexagonal lattice for p0 > p*, a saddle — is followed by a
line search along its eigenvector (shift-invert Lanczos with the factorization already made),
and Newton continues; the result records every escape. A stalled Newton run falls back to
L-BFGS (SciPy) for a while, then resumes Newton.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from . import solvers, topology
from .box import deformation_gradient

log = logging.getLogger(__name__)


@dataclass
class RelaxOptions:
    """Options of :func:`relax`.

    Attributes
    ----------
    box : bool or (bool, bool, bool)
        Relax the box shape (strain DOFs, no rotation) as well as the vertices; three flags
        relax only some Voigt modes (e.g. ``(False, True, False)``: the box height alone, the
        seed's uniaxial protocol).
    force_tol, stress_tol : float
        Convergence: max vertex force |∂E/∂x_v| and max |σ| component (model units).
    max_iter : int
        Newton iterations (accepted or not).
    solver : str
        Factorization backend for the Newton systems (see :mod:`polymech.solvers`).
    escape_saddles : bool
        Check stationary points for negative modes and leave along them.
    max_escapes : int
    zero_tol : float
        Eigenvalues below ``zero_tol`` × mean |diag| (scaled system) count as zero.
    collapse_area : float
        A cell whose area falls below this fraction of the initial mean |area| is collapsed.
    fallback : {"lbfgs", "none"}
        First-order method for far starts when Newton stalls.
    polish_steps : int
        Extra Newton steps once the tolerances are met, while each gains a factor 10.
    t1 : bool
        Swap edges shorter than ``t1_threshold`` × the current mean edge length (T1
        transitions, :mod:`polymech.topology`) and keep relaxing; ``False`` freezes the
        topology (a vanishing edge is then reported, status ``singular``).
    t1_threshold, t1_new_length : float
        The swap threshold, and the new edge's length in units of the threshold.
    max_t1 : int, optional
        Stop (``not_converged``) after this many swaps (default 10 per cell).
    max_curvature_steps : int
        Negative-curvature line searches taken when an indefinite Hessian keeps forcing the
        damping up (Newton then creeps); they do not count as saddle escapes.
    step_tol : float
        Convergence also needs the last Newton step below this × mean edge length: near a
        singular point of the ground-state manifold the force is small long before the
        state has converged (the Newton step is not).
    """

    box: bool = True
    force_tol: float = 1e-10
    stress_tol: float = 1e-10
    max_iter: int = 300
    solver: str = "auto"
    escape_saddles: bool = True
    max_escapes: int = 10
    zero_tol: float = 1e-8
    collapse_area: float = 1e-6
    fallback: str = "lbfgs"
    polish_steps: int = 3
    step_tol: float = 1e-9
    max_curvature_steps: int = 100
    t1: bool = True
    t1_threshold: float = 0.02
    t1_new_length: float = 1.5
    max_t1: int | None = None


@dataclass
class RelaxResult:
    """Outcome of :func:`relax`.

    Attributes
    ----------
    mesh : PolygonMesh
        Final state (same topology).
    energy, max_force : float
    stress : ndarray (3,) or None
        Voigt (σxx, σyy, σxy) = (1/A) ∂E/∂e; None for open meshes.
    converged : bool
    status : str
        ``ok``, ``collapsed``, ``unstable`` or ``not_converged``.
    message : str
    n_iter : int
    escapes : list of dict
        One per saddle left: eigenvalue (scaled units) and energy drop.
    n_negative_modes : int or None
        Of the (box-augmented) Hessian at the final state.
    n_negative_start : int or None
        Of the start state: > 0 means relaxation began on an unstable state (e.g. the regular
        hexagonal lattice for p0 > p*, a saddle) and had to leave it.
    used_fallback : bool
    collapsed_cells : ndarray
    history : list of (energy, max_force, max_stress, mu)
    timings : dict
    model : Model
        The model of the final topology (a new one after T1 swaps).
    n_t1 : int
    t1_events : list of dict
        Per swap: edge (a, b), cells (P, Q, R, S), old and new length, energy change.
    min_edge : float
        Shortest edge of the final state.
    force_tol, stress_tol : float
        The tolerances used: the requested ones, raised to the rounding floor where the model's
        stiffnesses make them unreachable (e.g. r = 1e6).
    """

    mesh: object
    energy: float
    max_force: float
    stress: np.ndarray | None
    converged: bool
    status: str = "ok"
    message: str = ""
    n_iter: int = 0
    escapes: list = field(default_factory=list)
    n_negative_modes: int | None = None
    n_negative_start: int | None = None
    used_fallback: bool = False
    collapsed_cells: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    history: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    solver: str = ""
    model: object = None
    n_t1: int = 0
    t1_events: list = field(default_factory=list)
    min_edge: float = float("nan")
    force_tol: float = float("nan")
    stress_tol: float = float("nan")


class _State:
    """Vertices and box, with the map from a step z = (du, de) to corner displacements.

    No DOF is pinned: the damping μ > 0 keeps the translation modes regular and the gradient
    (zero net force) gives a step no translation component.
    """

    def __init__(self, model, mesh, box):
        self.model = model
        self.mesh = mesh
        flags = (box,) * 3 if isinstance(box, (bool, np.bool_)) else tuple(bool(b) for b in box)
        if len(flags) != 3:
            raise ValueError("box must be a bool or three flags (relax e_xx, e_yy, gamma_xy)")
        self.modes = np.flatnonzero(flags) if mesh.periodic else np.zeros(0, dtype=int)
        self.relax_box = len(self.modes) > 0
        self.nv = mesh.n_vertices
        self.n = 2 * self.nv + len(self.modes)

    def corners(self):
        return self.mesh.corner_positions()

    def split(self, z):
        du = z[: 2 * self.nv].reshape(-1, 2)
        de = np.zeros(3)
        de[self.modes] = z[2 * self.nv:]
        return du, de

    def dcorners(self, z):
        du, de = self.split(z)
        Fm = deformation_gradient(de) - np.eye(2)
        return self.corners() @ Fm.T + du[self.mesh.indices]

    def apply(self, z):
        du, de = self.split(z)
        F = deformation_gradient(de)
        m = self.mesh
        box = m.box @ F.T if self.relax_box else m.box
        return m.with_geometry(m.vertices @ F.T + du, box)

    def system(self, ev):
        """Full gradient (n,) and Hessian (n, n) incl. the relaxed box modes, with a pattern
        that is the same at every call (so the factorization's analysis is reused)."""
        g = ev.gradient.ravel()
        H = ev.hessian
        if not self.relax_box:
            return g, H
        md = self.modes
        nb = len(md)
        g = np.concatenate([g, ev.dE_de[md]])
        nu = H.shape[0]
        aug = getattr(self, "_aug", None)
        if aug is None or aug[0].shape != H.indices.shape or not np.array_equal(aug[0],
                                                                                H.indices):
            rows = np.repeat(np.arange(nu), np.diff(H.indptr))
            r_xi = np.repeat(np.arange(nu), nb)
            c_xi = np.tile(np.arange(nu, nu + nb), nu)
            r_bb = np.repeat(np.arange(nu, nu + nb), nb)
            c_bb = np.tile(np.arange(nu, nu + nb), nb)
            R = np.concatenate([rows, r_xi, c_xi, r_bb])
            Cc = np.concatenate([H.indices, c_xi, r_xi, c_bb])
            order = np.lexsort((Cc, R))
            n = nu + nb
            indptr = np.zeros(n + 1, dtype=np.int64)
            np.cumsum(np.bincount(R, minlength=n), out=indptr[1:])
            self._aug = (H.indices, order, indptr, Cc[order])
        _, order, indptr, cols = self._aug
        xi = ev.xi[:, md].ravel()
        data = np.concatenate([H.data, xi, xi, ev.d2E_de2[np.ix_(md, md)].ravel()])
        A = sp.csr_matrix((data[order], cols, indptr), shape=(nu + nb, nu + nb))
        A.has_sorted_indices = True
        return g, A


def _rounding_floor(model, mesh):
    """Forces and stresses below which rounding dominates: a vertex force is a sum of terms as
    large as K(|A|+|A0|)L and Γ(P+|P0|), so it cannot be resolved below ~eps times that (at
    r = 1e6 an absolute 1e-10 is below rounding). Returns (force floor, stress floor)."""
    eps = np.finfo(float).eps
    A = np.abs(mesh.cell_areas())
    P = mesh.cell_perimeters()
    L = float(np.mean(mesh.edge_lengths()))
    par = model.cell_parameters()
    s = np.zeros(mesh.n_cells)
    if "K" in par:
        s += np.asarray(par["K"]) * (A + np.abs(par["A0"])) * L
    if "Gamma" in par:
        s += np.asarray(par["Gamma"]) * (P + np.abs(par["P0"]))
    t = model.term("tension")
    lam = float(np.abs(t.Lambda).max()) if t is not None else 0.0
    fscale = float(s.max() if len(s) else 0.0) + lam
    nnz = len(mesh.indices)
    f_floor = 64 * eps * fscale
    s_floor = 64 * eps * fscale * L * np.sqrt(nnz) / max(mesh.area(), 1e-300)
    return f_floor, s_floor


def _scaled(H, s):
    """S H S for S = diag(s), keeping the pattern of H exactly."""
    rows = np.repeat(np.arange(H.shape[0]), np.diff(H.indptr))
    A = sp.csr_matrix((H.data * s[rows] * s[H.indices], H.indices, H.indptr), shape=H.shape)
    A.has_sorted_indices = True
    return A


def _metrics(state, ev):
    f = np.linalg.norm(ev.gradient, axis=1)
    maxf = float(f.max()) if len(f) else 0.0
    stress = None
    if state.mesh.periodic:
        stress = ev.dE_de / state.mesh.area()
    return maxf, stress


def relax(model, mesh, options: RelaxOptions | None = None, **kw) -> RelaxResult:
    """Relax ``mesh`` to a stationary, stable state of ``model`` (topology fixed).

    Parameters
    ----------
    model : Model
    mesh : PolygonMesh
        Start state.
    options : RelaxOptions, optional
        Or keyword arguments of :class:`RelaxOptions`.
    """
    opt = options or RelaxOptions(**kw)
    if options is not None and kw:
        opt = RelaxOptions(**{**opt.__dict__, **kw})
    t_start = time.perf_counter()
    timings = {"assembly": 0.0, "factorization": 0.0, "line_search": 0.0, "eigen": 0.0,
               "fallback": 0.0}
    backend = solvers.resolve_backend(opt.solver)
    fz = solvers.Factorizer(backend)
    st = _State(model, mesh, opt.box)
    asm = model.assembler
    a_ref = float(np.mean(np.abs(mesh.cell_areas())))
    L_ref = float(np.mean(mesh.edge_lengths()))
    step_tol = opt.step_tol * L_ref
    last_step = np.inf
    mu = 1e-3
    nu = 2.0
    history = []
    escapes = []
    used_fallback = False
    stalls = 0
    status, message = "not_converged", ""
    n_neg = None
    n_neg_start = None
    converged = False
    polish_left, last_metric = opt.polish_steps, None
    indefinite_streak = 0
    n_curvature_steps = 0
    it = 0
    ev = None
    max_t1 = opt.max_t1 if opt.max_t1 is not None else 10 * mesh.n_cells
    f_floor = s_floor = None
    ftol, stol = opt.force_tol, opt.stress_tol
    t1_events = []
    swap_count = {}
    while it < opt.max_iter:
        if opt.t1:
            # threshold relative to the current mean edge (a uniformly shrinking or growing
            # tissue triggers nothing)
            t1_thr = opt.t1_threshold * float(np.mean(st.mesh.edge_lengths()))
            cand = topology.t1_candidates(st.mesh, t1_thr)
            if len(cand):
                if len(t1_events) + len(cand) > max_t1:
                    status = "not_converged"
                    message = f"more than {max_t1} T1 transitions; stopped"
                    break
                t0 = time.perf_counter()
                Y_old = st.corners()
                e_old = asm.element_energies(Y_old)
                # hysteresis: a quadruple of cells swapped back and forth gets a longer new
                # edge each time (x2), so a swap cannot ping-pong forever
                lens = np.empty(len(cand))
                for q, i in enumerate(cand):
                    k = swap_count.get(frozenset(topology.swap_cells(st.mesh.topology, i)), 0)
                    lens[q] = min(opt.t1_new_length * t1_thr * 2.0 ** k,
                                  0.5 * t1_thr / opt.t1_threshold)
                new_mesh, recs = topology.t1(st.mesh, cand, lens)
                for rec in recs:
                    key = frozenset(rec["cells"])
                    swap_count[key] = swap_count.get(key, 0) + 1
                if recs:
                    model = model.rebind(new_mesh)
                    asm = model.assembler
                    st = _State(model, new_mesh, opt.box)
                    dE = asm.energy(st.corners()) - sum(float(v.sum()) for v in e_old.values())
                    for rec in recs:
                        rec["energy_change"] = dE / len(recs)
                    t1_events.extend(recs)
                    log.info("%d T1 transition(s) (total %d)", len(recs), len(t1_events))
                    mu, nu = max(mu, 1e-6), 2.0
                    polish_left, last_metric, last_step = opt.polish_steps, None, np.inf
                    timings["t1"] = timings.get("t1", 0.0) + time.perf_counter() - t0
        t0 = time.perf_counter()
        ev = asm.evaluate(st.corners(), order=2, mixed=st.relax_box or mesh.periodic)
        timings["assembly"] += time.perf_counter() - t0
        maxf, stress = _metrics(st, ev)
        smax = float(np.abs(stress[st.modes]).max()) if st.relax_box else 0.0
        history.append((ev.energy, maxf, smax, mu))
        areas = st.mesh.cell_areas()
        small = np.flatnonzero(areas < opt.collapse_area * a_ref)
        if len(small):
            status = "collapsed"
            message = (f"{len(small)} cell(s) collapsed to zero area (ids "
                       f"{', '.join(str(int(c)) for c in small[:10])}"
                       f"{', ...' if len(small) > 10 else ''})")
            break
        g, H = st.system(ev)
        # Jacobi scaling per DOF block (vertices; box modes)
        d = np.abs(H.diagonal())
        nvr = 2 * st.nv
        s = np.empty(st.n)
        s[:nvr] = 1.0 / np.sqrt(max(d[:nvr].mean(), 1e-300))
        if st.relax_box:
            s[nvr:] = 1.0 / np.sqrt(max(d[nvr:].mean(), 1e-300))
        Hs = _scaled(H, s)
        dpos = solvers.diagonal_positions(Hs)
        gs = s * g
        metric = max(maxf, smax)
        polishing = False
        if it == 0 or f_floor is None:
            f_floor, s_floor = _rounding_floor(model, st.mesh)
            ftol, stol = max(opt.force_tol, f_floor), max(opt.stress_tol, s_floor)
        met = maxf <= ftol and smax <= stol and last_step <= step_tol
        if met:
            # polish: Newton converges quadratically, so a few more steps reach rounding level
            # (moduli at a residual stress σ are off by O(σ))
            if (polish_left > 0 and metric > 1e-15 and
                    (last_metric is None or metric < 0.1 * last_metric)):
                polish_left -= 1
                polishing = True
            last_metric = metric
        if met and not polishing:
            if not opt.escape_saddles:
                converged = True
                status = "ok"
                break
            t0 = time.perf_counter()
            mc = solvers.count_modes(Hs, opt.zero_tol, fz, need_zero=False)
            n_neg = mc.n_negative
            timings["eigen"] += time.perf_counter() - t0
            if not n_neg:
                converged = True
                status = "ok"
                break
            if len(escapes) >= opt.max_escapes:
                converged = True
                status = "unstable"
                message = (f"{n_neg} negative mode(s) remain after {len(escapes)} saddle "
                           "escapes")
                break
            t0 = time.perf_counter()
            esc = _escape(st, Hs, s, fz, opt)
            timings["eigen"] += time.perf_counter() - t0
            if esc is None:
                converged = True
                status = "unstable"
                message = f"{n_neg} negative mode(s) but no descent along the lowest one"
                break
            escapes.append(esc["info"])
            log.info("left a saddle along a negative mode: lambda=%.3g, dE=%.3g",
                     esc["info"]["eigenvalue"], esc["info"]["energy_change"])
            st.mesh = st.apply(esc["z"])
            mu = 1e-3
            nu = 2.0
            polish_left, last_metric, last_step = opt.polish_steps, None, np.inf
            it += 1
            continue
        # ------------------------------------------------- negative-curvature step (stalls)
        if (opt.escape_saddles and indefinite_streak >= 4
                and n_curvature_steps < opt.max_curvature_steps):
            t0 = time.perf_counter()
            esc = _escape(st, Hs, s, fz, opt)
            timings["eigen"] += time.perf_counter() - t0
            indefinite_streak = 0
            if esc is not None:
                n_curvature_steps += 1
                st.mesh = st.apply(esc["z"])
                mu, nu = 1e-3, 2.0
                last_step = np.inf
                it += 1
                continue
        # ---------------------------------------------------------------- damped Newton step
        accepted = False
        raised = False
        for attempt in range(60):
            t0 = time.perf_counter()
            try:
                F = fz.factorize(solvers.add_diagonal(Hs, mu, dpos))
            except np.linalg.LinAlgError:
                F = None
            timings["factorization"] += time.perf_counter() - t0
            if it == 0 and attempt == 0 and F is not None and F.inertia is not None:
                # eigenvalues below -mu0 of the scaled start Hessian: an unstable start
                n_neg_start = F.inertia[1]
            if F is None or (F.inertia is not None and F.inertia[1] > 0):
                mu *= 8.0
                raised = True
                continue
            z = -s * F.solve(gs)
            pred = -(g @ z + 0.5 * z @ (H @ z))
            if not (pred > 0) or not np.isfinite(pred):
                mu *= 4.0
                continue
            t0 = time.perf_counter()
            dY = st.dcorners(z)
            new_mesh = st.apply(z)
            if (new_mesh.cell_areas() <= 0).any():
                timings["line_search"] += time.perf_counter() - t0
                mu *= 4.0
                nu = 2.0
                continue
            actual = -asm.energy_change(st.corners(), dY)
            timings["line_search"] += time.perf_counter() - t0
            rho = actual / pred
            if rho > 1e-4:
                st.mesh = new_mesh
                du, de = st.split(z)
                last_step = max(float(np.abs(du).max()), float(np.abs(de).max()) * L_ref)
                mu = max(mu * max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3), 1e-12)
                nu = 2.0
                accepted = True
                break
            mu *= nu
            nu *= 2.0
        it += 1
        # an indefinite Hessian forced the damping up: Newton is creeping like gradient descent
        indefinite_streak = indefinite_streak + 1 if raised else 0
        if not accepted and polishing:
            polish_left = 0  # rounding level reached; go on to the stability check
            continue
        if not accepted:
            stalls += 1
            if opt.fallback == "lbfgs" and stalls <= 3:
                t0 = time.perf_counter()
                st.mesh = _lbfgs(st, asm)
                timings["fallback"] += time.perf_counter() - t0
                used_fallback = True
                mu, nu = 1e-3, 2.0
                continue
            status = "not_converged"
            message = "Newton stalled (no acceptable step) and the fallback did not help"
            break
    else:
        status = "not_converged"
        message = f"no convergence in {opt.max_iter} iterations"
    if ev is None:
        ev = asm.evaluate(st.corners(), order=1, mixed=mesh.periodic)
    maxf, stress = _metrics(st, ev)
    if status == "not_converged" and not message:
        message = f"max force {maxf:.3g} > {ftol:g}"
    if ftol > opt.force_tol or stol > opt.stress_tol:
        note = (f"tolerances raised to the rounding floor of this model (force {ftol:.2g}, "
                f"stress {stol:.2g}): its forces are sums of terms up to ~{ftol / 64 / 2.2e-16:.2g}")
        message = f"{message}; {note}" if message else note
    lengths = st.mesh.edge_lengths()
    min_edge = float(lengths.min()) if len(lengths) else float("nan")
    if status in ("not_converged", "ok") and min_edge < 1e-4 * L_ref:
        k = int(np.argmin(lengths))
        a, b = (int(x) for x in st.mesh.topology.edges.verts[k])
        hint = ("; T1 transitions are off (t1=False)" if not opt.t1 else
                "; no T1 is possible there (not two trivalent vertices between four cells)")
        status = "singular"
        converged = False
        message = (f"edge ({a}, {b}) vanishes (length {min_edge:.2g}, mean "
                   f"{float(lengths.mean()):.3g}): the perimeter term is not differentiable "
                   f"there and H grows like 1/length{hint}")
    if status == "ok" and escapes:
        message = (f"left {len(escapes)} saddle(s) along negative modes (lowest eigenvalue "
                   f"{min(e['eigenvalue'] for e in escapes):.3g}, energy "
                   f"{escapes[0]['energy_before']:.6g} -> {ev.energy:.6g})")
    elif status == "ok" and n_neg_start:
        message = (f"left an unstable start (its Hessian had {n_neg_start} negative mode(s): "
                   f"a saddle region) along its negative modes; energy {history[0][0]:.6g} -> "
                   f"{ev.energy:.6g}, final state stable")
    fz.close()
    timings["total"] = time.perf_counter() - t_start
    coll = np.zeros(0, dtype=int)
    if status == "collapsed":
        areas = st.mesh.cell_areas()
        coll = np.flatnonzero(areas < opt.collapse_area * a_ref)
    return RelaxResult(
        mesh=st.mesh, energy=float(ev.energy), max_force=maxf,
        stress=None if stress is None else np.asarray(stress, dtype=float),
        converged=converged and status == "ok", status=status, message=message, n_iter=it,
        escapes=escapes, n_negative_modes=n_neg if n_neg is not None else None,
        n_negative_start=n_neg_start,
        used_fallback=used_fallback, collapsed_cells=coll, history=history, timings=timings,
        solver=backend, model=model, n_t1=len(t1_events), t1_events=t1_events,
        min_edge=min_edge, force_tol=ftol, stress_tol=stol,
    )


def _escape(st, Hs, s, fz, opt):
    """Line search along the lowest eigenvector of the scaled Hessian; None if no descent."""
    shift = max(10 * opt.zero_tol, 1e-8)
    F = None
    for _ in range(40):
        F = fz.factorize(solvers.add_diagonal(Hs, shift))
        if F.inertia is None or F.inertia[1] == 0:
            break
        shift *= 4.0
    try:
        w, V = spla.eigsh(Hs, k=1, sigma=-shift, which="LM", OPinv=F.operator(), tol=1e-8,
                          maxiter=2000)
        lam, v = float(w[0]), V[:, 0]
    except spla.ArpackNoConvergence as exc:  # pragma: no cover - rare
        if len(exc.eigenvalues) == 0:
            return None
        lam, v = float(exc.eigenvalues[0]), exc.eigenvectors[:, 0]
    if lam >= 0:
        return None
    z = s * v
    # step scale: 1% of the mean edge length for the largest vertex displacement
    du, _ = st.split(z)
    L = float(np.mean(st.mesh.edge_lengths()))
    amax = float(np.abs(du).max()) or 1.0
    Y = st.corners()
    asm = st.model.assembler
    e0 = asm.energy(Y)
    best = (0.0, None)
    for sign in (1.0, -1.0):
        for j in range(-12, 7):
            alpha = sign * 0.01 * L / amax * 2.0 ** j
            zz = alpha * z
            m_new = st.apply(zz)
            if (m_new.cell_areas() <= 0).any():
                continue
            dE = asm.energy_change(Y, st.dcorners(zz))
            if dE < best[0]:
                best = (dE, zz)
    if best[1] is None:
        return None
    return {"z": best[1], "info": {"eigenvalue": lam, "energy_change": best[0],
                                   "energy_before": e0}}


def _lbfgs(st, asm, maxiter=2000):
    """A first-order stretch (SciPy L-BFGS) on (u, e); returns the new mesh.

    The strain gradient is taken with respect to the step's own parametrization
    y = (I + e) X + u, i.e. with the start corners X as reference.
    """
    from scipy.optimize import minimize

    Y0 = st.mesh.corner_positions()

    def fun(z):
        m = st.apply(z)
        if (m.cell_areas() <= 0).any():
            return np.inf, np.zeros_like(z)
        ev = asm.evaluate(m.corner_positions(), order=1, mixed=st.relax_box, reference=Y0)
        g = ev.gradient.ravel()
        if st.relax_box:
            g = np.concatenate([g, ev.dE_de[st.modes]])
        return ev.energy - e0, g

    e0 = asm.energy(Y0)
    res = minimize(fun, np.zeros(st.n), jac=True, method="L-BFGS-B",
                   options={"maxiter": maxiter, "gtol": 1e-12, "ftol": 1e-16})
    return st.apply(res.x)
