r"""User-defined energy terms: one plain function of one cell or one edge, differentiated exactly.

A user writes the energy of a single element against the array namespace ``xp`` that polymech
passes in (CONVENTIONS.md §8)::

    def shape(xp, xy, beta, c):            # a cell term: xy (k, 2), the cell's corners, CCW
        ...
        return beta * (P * P / A - c) ** 2

    def aniso(xp, a, b, lam, alpha):       # an edge term: a, b (2,), its end points
        ...

and wraps it as :class:`CellTerm` or :class:`EdgeTerm` with its parameters (scalars, per-cell or
per-edge arrays, or — for cell terms — the name of a mesh cell-data array). The term then
behaves exactly like the built-in ones: per side-count bucket polymech evaluates the function
vectorized over the elements (``jax.vmap``) and obtains the energy, the gradient and the dense
local Hessian (n, m, 2, m, 2) by automatic differentiation in float64 on the CPU (forward over
reverse mode, symmetrized); the assembler scatters them into the cached sparsity pattern and
derives Ξ = ∂²E/∂u∂e, ∂E/∂e and ∂²E/∂e² from them (:mod:`polymech.assembly`), so relaxation,
Schur moduli, finite strain and rheology see no difference.

Compilation is cached per function, support, derivative order, side count and row count, and
only two row counts ever occur: a block is cut into chunks of
:data:`~polymech.tolerances.USER_TERM_ROWS` rows and small ones of
:data:`~polymech.tolerances.USER_TERM_SMALL_ROWS` (the last padded with copies of a valid
row), so a run compiles each (side count, order) once or twice however the bucket sizes change
under T1 transitions, and terms rebuilt from the same function (``Model.rebind``) reuse the
kernels. Set ``POLYMECH_JAX_CACHE=DIR`` to keep the compiled kernels across processes (JAX's
persistent compilation cache).

Requirements on a term, checked at every evaluation:

* it returns a scalar that is finite (energy, gradient and Hessian) — otherwise a
  :class:`~polymech.errors.ParameterError` names the term and the first offending element;
* it depends on corner *differences* only (translation invariance: periodic corners are
  unwrapped images, and the strain derivatives assume it) — polymech passes every element's
  corners centred on their mean (no loss of digits far from the origin) and checks once per
  function and corner count that a rigid shift leaves generic elements' energies unchanged;
* it uses ``xp`` operations (``xp.where``, not Python ``if`` on values).

JAX is an optional dependency (extra ``jax``) imported on first use only; without it the
built-in terms work and constructing a user term raises a :class:`~polymech.errors.PolymechError`
naming the extra.
"""

from __future__ import annotations

import copy
import logging
import os
import time

import numpy as np

from .. import tolerances as tol
from ..errors import NonFiniteEnergy, ParameterError, PolymechError
from .base import EnergyTerm, per_element

log = logging.getLogger(__name__)

#: what to install for user-defined terms
EXTRA = "pip install 'polymech[jax]'"
#: names of the built-in terms; a user term of the same name is called ``user_<name>``
_RESERVED = ("area", "perimeter", "tension")

_JAX = None
_JAX_ON_CPU = True


def require_jax():
    """Import JAX once, float64 enabled; returns ``(jax, jax.numpy, cpu device)``.

    Raises
    ------
    PolymechError
        When JAX is not installed (names the extra to install).
    """
    global _JAX
    if _JAX is None:
        try:
            import jax
            import jax.numpy as jnp
        except Exception as exc:  # ImportError, or a broken installation
            raise PolymechError(f"user-defined energy terms need JAX ({type(exc).__name__}: "
                                f"{_first_line(exc)}): {EXTRA}") from None
        jax.config.update("jax_enable_x64", True)
        cache = os.environ.get("POLYMECH_JAX_CACHE")
        if cache:
            jax.config.update("jax_compilation_cache_dir", cache)
            jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        global _JAX_ON_CPU
        _JAX_ON_CPU = jax.default_backend() == "cpu"
        _JAX = (jax, jnp, jax.devices("cpu")[0])
    return _JAX


def _first_line(exc, limit=300) -> str:
    s = str(exc).strip().splitlines()
    s = s[0] if s else ""
    return s if len(s) <= limit else s[:limit] + "..."


class _NonScalar(Exception):
    def __init__(self, shape):
        super().__init__(f"returned shape {tuple(shape)}, expected a scalar")
        self.shape = tuple(shape)


class _Kernel:
    """The vectorized, compiled derivatives of one user function (shared by every term built
    from it: rebinding a model after T1/T2 does not recompile).

    Parameters
    ----------
    fn : callable
    support : {"cells", "edges"}
    names : tuple of str
        The function's parameters, passed by keyword.
    """

    def __init__(self, fn, support, names):
        self.fn, self.support, self.names = fn, support, tuple(names)
        self._jitted = {}
        self.traces = 0
        #: corner counts whose translation invariance was checked
        self.translation_checked = set()
        #: seconds spent in calls that compiled, by (side count, order)
        self.compile_seconds = {}

    def one(self, Y, p):
        """The energy of one element: ``Y`` (m, 2), ``p`` (n_parameters,) (traced)."""
        _, jnp, _ = require_jax()
        self.traces += 1
        kw = {k: p[i] for i, k in enumerate(self.names)}
        if self.support == "cells":
            out = self.fn(jnp, Y, **kw)
        else:
            out = self.fn(jnp, Y[0], Y[1], **kw)
        out = jnp.asarray(out)
        if out.shape != ():
            raise _NonScalar(out.shape)
        return out.astype(jnp.float64)

    def compiled(self, order):
        """jit(vmap(...)) returning (energy,) + (gradient,) at order 1 + (Hessian,) at order 2."""
        f = self._jitted.get(order)
        if f is None:
            jax, jnp, _ = require_jax()
            one = self.one
            if order <= 1:
                def elem(Y, p):
                    return jax.value_and_grad(one)(Y, p)
            else:
                def vg(Y, p):
                    v, g = jax.value_and_grad(one)(Y, p)
                    return g, (v, g)

                def elem(Y, p):
                    h, (v, g) = jax.jacfwd(vg, has_aux=True)(Y, p)
                    return v, g, 0.5 * (h + jnp.transpose(h, (2, 3, 0, 1)))
            f = jax.jit(jax.vmap(elem))
            self._jitted[order] = f
        return f

    def __call__(self, order, Y, P):
        """Evaluate rows ``Y`` (n, m, 2) with parameters ``P`` (n, n_parameters) at ``order``
        (1 or 2): list of numpy arrays with n rows (energy, gradient[, Hessian])."""
        jax, _, cpu = require_jax()
        f = self.compiled(max(order, 1))
        n, m = Y.shape[0], Y.shape[1]
        shapes = [(n,), (n, m, 2)] + ([(n, m, 2, m, 2)] if order >= 2 else [])
        outs = [np.empty(s) for s in shapes]
        for lo, hi, S in _chunks(n, order):
            y, p = Y[lo:hi], P[lo:hi]
            if hi - lo < S:  # pad with copies of the first row (a valid element)
                pad = S - (hi - lo)
                y = np.concatenate([y, np.repeat(y[:1], pad, axis=0)])
                p = np.concatenate([p, np.repeat(p[:1], pad, axis=0)])
            before = self.traces
            t0 = time.perf_counter()
            if _JAX_ON_CPU:
                r = f(y, p)
            else:  # another default backend: keep user terms in float64 on the CPU
                with jax.default_device(cpu):
                    r = f(y, p)
            for o, x in zip(outs, r):
                o[lo:hi] = np.asarray(x)[:hi - lo]
            if self.traces != before:
                dt = time.perf_counter() - t0
                key = (m, max(order, 1))
                self.compile_seconds[key] = self.compile_seconds.get(key, 0.0) + dt
                log.info("compiled user term %s for %d-corner elements, order %d, %d rows: "
                         "%.2f s", getattr(self.fn, "__name__", "?"), m, max(order, 1), S, dt)
        return outs


#: cost model of one kernel call (seconds): overhead, and per row at order 1 and 2 — decides
#: whether a remainder is padded to a large chunk or cut into small ones
_CALL_COST, _ROW_COST = 5e-5, {1: 5e-7, 2: 5e-6}


def _chunks(n, order):
    """(lo, hi, padded rows) of the kernel calls for n rows: chunks of ``USER_TERM_ROWS``, the
    remainder as one padded large chunk or as small ones (``USER_TERM_SMALL_ROWS``), whichever
    is cheaper — so only two row counts are ever compiled."""
    small, big = tol.USER_TERM_SMALL_ROWS, tol.USER_TERM_ROWS
    c = _ROW_COST[max(order, 1)]
    out, lo = [], 0
    while n - lo >= big:
        out.append((lo, lo + big, big))
        lo += big
    r = n - lo
    if r:
        k = -(-r // small)
        if k * (_CALL_COST + small * c) <= _CALL_COST + big * c:
            out += [(a, min(a + small, n), small) for a in range(lo, n, small)]
        else:
            out.append((lo, n, big))
    return out


_KERNELS = {}


def _kernel(fn, support, names) -> _Kernel:
    key = (fn, support, tuple(names))
    k = _KERNELS.get(key)
    if k is None:
        k = _KERNELS[key] = _Kernel(fn, support, names)
    return k


_MISSING = object()


class UserTerm(EnergyTerm):
    """A user-defined energy term (base of :class:`CellTerm` and :class:`EdgeTerm`).

    Parameters
    ----------
    fn : callable
        ``fn(xp, xy, **params)`` (cells) or ``fn(xp, a, b, **params)`` (edges) returning the
        element's energy, a scalar.
    **params
        A value for each parameter of ``fn`` (after the geometric arguments) that has no
        default: a scalar, an array with one value per element, or (cell terms) the name of a
        mesh cell-data array, resolved by :meth:`for_mesh` (the :class:`~polymech.model.Model`
        does this).
    """

    support = "cells"
    _geometric = ("xp", "xy")
    _element = "cell"

    def __init__(self, fn, **params):
        require_jax()
        if not callable(fn):
            raise ParameterError(f"a user energy term needs a function, got {type(fn).__name__}")
        name = getattr(fn, "__name__", "term").replace("<", "").replace(">", "") or "term"
        self.name = f"user_{name}" if name in _RESERVED else name
        self.fn = fn
        self.names, defaults = self._signature(fn)
        unknown = sorted(set(params) - set(self.names))
        if unknown:
            raise ParameterError(
                f"term '{self.name}' has no parameter {', '.join(map(repr, unknown))} (its "
                f"parameters: {', '.join(self.names) or 'none'})")
        self._given = {k: params.get(k, defaults.get(k, _MISSING)) for k in self.names}
        self._values = None  # per-element arrays once bound
        self.kernel = _kernel(fn, self.support, self.names)
        #: (term file, function name) when loaded by :func:`polymech.energy.user_files.load_term`
        self.source = None

    def _signature(self, fn):
        import inspect

        try:
            sig = inspect.signature(fn)
        except (TypeError, ValueError):
            raise ParameterError(f"term '{self.name}': cannot read the function's "
                                 "signature") from None
        ps = [p for p in sig.parameters.values()
              if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
        ng = len(self._geometric)
        head = [p for p in ps if p.kind != p.KEYWORD_ONLY][:ng]
        if len(head) < ng:
            raise ParameterError(
                f"term '{self.name}': a {self._element} term is fn({', '.join(self._geometric)}"
                f", <parameters>), got fn({', '.join(p.name for p in ps)})")
        rest = [p for p in ps if p not in head]
        defaults = {p.name: p.default for p in rest if p.default is not p.empty}
        return tuple(p.name for p in rest), defaults

    # ------------------------------------------------------------------ parameters
    def for_mesh(self, mesh) -> "UserTerm":
        """The term with parameters that name mesh cell data replaced by those arrays."""
        if not any(isinstance(v, str) for v in self._given.values()):
            return self
        given = dict(self._given)
        for k, v in given.items():
            if not isinstance(v, str):
                continue
            if self.support != "cells":
                raise ParameterError(f"term '{self.name}': parameter {k} = {v!r}: only cell "
                                     "terms take parameters from mesh cell data")
            if v not in mesh.cell_data:
                have = ", ".join(sorted(mesh.cell_data)) or "none"
                raise ParameterError(f"term '{self.name}': parameter {k} = {v!r} names no cell "
                                     f"data of the mesh (it has: {have})")
            given[k] = np.asarray(mesh.cell_data[v], dtype=float)
        out = copy.copy(self)
        out._given = given
        return out

    def bind(self, n_cells, n_edges):
        """The term with every parameter broadcast to a per-element (n,) array and checked
        (finite; one value per cell or edge), named in the error otherwise."""
        n = n_cells if self.support == "cells" else n_edges
        values = {}
        for k, v in self._given.items():
            if v is _MISSING:
                raise ParameterError(f"term '{self.name}': parameter {k} has no value")
            if isinstance(v, str):
                raise ParameterError(f"term '{self.name}': parameter {k} = {v!r} names mesh "
                                     "cell data: resolve it with term.for_mesh(mesh) (Model "
                                     "does)")
            try:
                values[k] = per_element(v, n, k)
            except ParameterError as exc:
                raise ParameterError(f"term '{self.name}': {exc}") from None
            except (TypeError, ValueError) as exc:
                raise ParameterError(f"term '{self.name}': parameter {k} is not a number or "
                                     f"an array of numbers ({_first_line(exc)})") from None
        out = copy.copy(self)
        out._given = dict(values)
        out._values = values
        return out

    def parameters(self):
        """Per-element parameter arrays, named ``<term>.<parameter>`` (so that they never
        shadow the built-in K, A0, Gamma, P0 in results files)."""
        src = self._values if self._values is not None else self._given
        return {f"{self.name}.{k}": v for k, v in src.items() if v is not _MISSING}

    def _rebound(self, values):
        out = copy.copy(self)
        out._given = dict(values)
        out._values = None
        return out

    def remap(self, old_topology, new_topology, cell_map=None, vertex_map=None):
        """The term on a new topology: per-cell parameters of the surviving cells (T2; T1
        keeps cell ids), per-edge ones matched by the pair of cells an edge separates as
        :meth:`polymech.energy.LineTension.remap` does (new edges: the mean of the lost
        ones)."""
        if self._values is None:
            return self
        if self.support == "cells":
            if cell_map is None:  # T1: cells keep their ids
                return self
            keep = np.asarray(cell_map) >= 0
            return self._rebound({k: v[keep] for k, v in self._values.items()})
        from .tension import LineTension  # per-edge values follow the cell pair of an edge

        return self._rebound({k: LineTension(v).remap(old_topology, new_topology,
                                                      cell_map, vertex_map).Lambda
                              for k, v in self._values.items()})

    def _params(self, ids):
        if self._values is None:
            raise ParameterError(f"term '{self.name}' is not bound to a mesh (add it to a Model)")
        P = np.empty((len(ids), len(self.names)))
        for i, k in enumerate(self.names):
            P[:, i] = self._values[k][ids]
        return P

    # ------------------------------------------------------------------ evaluation
    def _evaluate(self, order, Y, ids, P):
        """Kernel outputs for rows ``Y`` with element ids ``ids``; user errors → ParameterError
        naming the term and the first offending element."""
        try:
            return self.kernel(order, Y, P)
        except _NonScalar as exc:
            raise ParameterError(f"term '{self.name}' {exc} ({self._element} "
                                 f"{int(np.min(ids))})") from None
        except PolymechError:
            raise
        except Exception as exc:  # an error in the user's function
            where = self._probe(Y, ids, P)
            hint = ""
            if "Concretization" in type(exc).__name__ or "TracerBool" in type(exc).__name__:
                hint = " (branch on values with xp.where, not Python if)"
            at = f" on {self._element} {where}" if where is not None else ""
            raise ParameterError(f"term '{self.name}' failed{at}: {type(exc).__name__}: "
                                 f"{_first_line(exc)}{hint}") from None

    def _probe(self, Y, ids, P, limit=10000):
        """Element id of the first row (lowest id) on which the plain function raises with
        numpy as ``xp``, or None (only on the error path)."""
        order = np.argsort(ids, kind="stable")[:limit]
        for i in order:
            kw = {k: float(P[i, j]) for j, k in enumerate(self.names)}
            try:
                if self.support == "cells":
                    self.fn(np, np.array(Y[i]), **kw)
                else:
                    self.fn(np, np.array(Y[i, 0]), np.array(Y[i, 1]), **kw)
            except Exception:
                return int(ids[i])
        return None

    def _check_finite(self, outs, ids):
        bad = ~np.isfinite(outs[0])
        for o in outs[1:]:
            bad |= ~np.isfinite(o.reshape(len(bad), -1)).all(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[np.argmin(ids[bad])])
            what = "energy" if not np.isfinite(outs[0][i]) else \
                "gradient" if not np.isfinite(outs[1][i]).all() else "Hessian"
            raise NonFiniteEnergy(f"term '{self.name}' is not finite on {self._element} "
                                 f"{int(ids[i])} ({what}; energy {outs[0][i]:.6g})")

    def _check_translation(self, Yc, ids, P):
        """Once per kernel and corner count: the energy of generic elements (regular polygons
        of this block's size, perturbed; this block's parameters) must not change under a
        rigid shift — at the real state a critical point (a regular lattice) could hide it."""
        k = self.kernel
        m = Yc.shape[1]
        if m in k.translation_checked:
            return
        n = min(len(ids), tol.USER_TERM_SMALL_ROWS)
        rng = np.random.default_rng(m)
        size = float(np.sqrt((Yc[:n] ** 2).sum(axis=2).mean())) or 1.0
        ang = 2 * np.pi * np.arange(m) / m
        Y = size * (np.stack([np.cos(ang), np.sin(ang)], axis=1)[None]
                    + 0.1 * rng.standard_normal((n, m, 2)))
        shift = size * np.array([0.7, -0.4])
        e0 = self._evaluate(1, Y, ids[:n], P[:n])[0]
        e1 = self._evaluate(1, Y + shift, ids[:n], P[:n])[0]
        ok = np.isfinite(e0) & np.isfinite(e1)
        d = np.where(ok, np.abs(e1 - e0), 0.0)
        scale = np.abs(np.where(ok, e0, 0.0)).max(initial=0.0)
        bad = d > tol.USER_TERM_TRANSLATION_RTOL * scale
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ParameterError(
                f"term '{self.name}' is not translation invariant ({self._element} "
                f"{int(ids[i])}'s parameters: a rigid shift changes a test element's energy "
                f"by {d[i]:.3g} of {abs(e0[i]):.3g}): a term must depend on corner "
                "differences only")
        k.translation_checked.add(m)

    def local(self, block, out, order=2):
        """Add the energy, gradient (order ≥ 1) and dense Hessian (order 2) of the elements
        of ``block`` to ``out``, computed by the compiled kernel on the centred corners."""
        Y = np.ascontiguousarray(block.Y, dtype=float)
        Yc = Y - Y.mean(axis=1, keepdims=True)
        ids = np.asarray(block.ids)
        P = self._params(ids)
        outs = self._evaluate(order, Yc, ids, P)
        if order < 1:
            outs = outs[:1]
        self._check_finite(outs, ids)
        self._check_translation(Yc, ids, P)
        out.energy += outs[0]
        if order >= 1:
            out.gradient += outs[1]
            if order >= 2:
                out.add_dense(outs[2])

    def force_scale(self, mesh) -> np.ndarray:
        """Per-element force scale at the state of ``mesh``, (n,): the largest corner force
        plus the energy over the mean side, |E|/L̄ (nonzero at critical points too; over the
        shortest side instead, the short edges of a raw Voronoi tissue made it 50 × the
        built-in terms' scale for the same energy, and the relaxation took other decisions).
        The relaxation takes its rounding floor and FIRE hand-over from it, as it takes
        K(|A| + |A0|)L and Γ(P + |P0|) from the built-in terms."""
        topo = mesh.topology
        Yall = mesh.corner_positions()
        if self.support == "cells":
            groups = [(b.pos, b.cells) for b in topo.buckets]
            n = topo.n_cells
        else:
            groups = [(topo.edges.pos, np.arange(topo.edges.n))]
            n = topo.edges.n
        out = np.zeros(n)
        for pos, ids in groups:
            if not len(ids):
                continue
            Y = Yall[pos]
            Yc = Y - Y.mean(axis=1, keepdims=True)
            e, g = self._evaluate(1, Yc, ids, self._params(ids))
            side = np.linalg.norm(np.roll(Yc, -1, axis=1) - Yc, axis=2).mean(axis=1)
            with np.errstate(divide="ignore", invalid="ignore"):
                s = np.hypot(g[..., 0], g[..., 1]).max(axis=1) + np.abs(e) / side
            out[ids] = np.where(np.isfinite(s), s, 0.0)
        return out

    def change(self, Y, dY, ids):
        r"""E(Y + dY) − E(Y) per element.

        For a step that is small against the element (largest corner displacement δ at most
        :data:`~polymech.tolerances.USER_TERM_CHANGE_STEP` × its shortest side) the change is
        the integral of the directional derivative, :math:`\int_0^1 \nabla E(Y + t\,dY)\cdot
        dY\,dt`, by Gauss–Legendre quadrature — 3 points for δ up to
        :data:`~polymech.tolerances.USER_TERM_CHANGE_TINY` × the side, else 5: no cancellation
        between two energies, so it is accurate to the rounding of the change itself (Newton's
        line search compares it with predicted decreases far below the rounding of E), exact
        for energies polynomial of degree ≤ 6 (≤ 10) along the step, in error by
        O((δ/L)^6) (O((δ/L)^10)) relative otherwise. Larger steps take the direct difference,
        whose rounding error ε|E| is then far below the change. A non-finite trial energy
        counts as +inf (the step is refused).
        """
        Y = np.asarray(Y, dtype=float)
        dY = np.asarray(dY, dtype=float)
        n = len(ids)
        if n == 0:
            return np.zeros(0)
        ids = np.asarray(ids)
        P = self._params(ids)
        Yc = Y - Y.mean(axis=1, keepdims=True)
        side = np.linalg.norm(np.roll(Yc, -1, axis=1) - Yc, axis=2).min(axis=1)
        step = np.abs(dY).max(axis=(1, 2))
        kind = np.where(step <= tol.USER_TERM_CHANGE_TINY * side, 0,
                        np.where(step <= tol.USER_TERM_CHANGE_STEP * side, 1, 2))
        out = np.empty(n)
        for k in (0, 1, 2):
            r = np.flatnonzero(kind == k)
            if not len(r):
                continue
            y, d, i, p = Yc[r], dY[r], ids[r], P[r]
            if k < 2:
                t, w = _gauss_legendre(3 if k == 0 else 5)
                q = len(t)
                e, g = self._evaluate(1, np.concatenate([y + ti * d for ti in t]),
                                      np.tile(i, q), np.tile(p, (q, 1)))
                v = np.einsum("q,qnkc,nkc->n", w, g.reshape(q, len(r), *y.shape[1:]), d)
                ok = np.isfinite(g.reshape(q, len(r), -1)).all(axis=(0, 2))
            else:
                q = 2
                e = self._evaluate(1, np.concatenate([y, y + d]), np.tile(i, 2),
                                   np.tile(p, (2, 1)))[0]
                v = e[len(r):] - e[:len(r)]
            ok = np.isfinite(e.reshape(q, len(r))).all(axis=0) & np.isfinite(v) & \
                (ok if k < 2 else True)
            out[r] = np.where(ok, v, np.inf)
        return out

    def __repr__(self):
        return f"{type(self).__name__}({self.name}, parameters={list(self.names)})"


_GL = {}


def _gauss_legendre(n):
    """n-point Gauss–Legendre nodes and weights on [0, 1]."""
    r = _GL.get(n)
    if r is None:
        x, w = np.polynomial.legendre.leggauss(n)
        r = _GL[n] = (0.5 * (x + 1.0), 0.5 * w)
    return r


class CellTerm(UserTerm):
    """A user-defined cell energy ``fn(xp, xy, **params)``: ``xy`` (k, 2) the corners of one
    cell, counter-clockwise (centred on their mean), ``xp`` the array namespace
    (``jax.numpy``); returns a scalar.

    Parameters
    ----------
    fn : callable
    **params
        Scalars, per-cell arrays (C,), or names of mesh cell-data arrays.

    Examples
    --------
    >>> def area(xp, xy, K, A0):
    ...     x, y = xy[:, 0], xy[:, 1]
    ...     A = 0.5 * xp.sum(x * xp.roll(y, -1) - y * xp.roll(x, -1))
    ...     return 0.5 * K * (A - A0) ** 2
    >>> term = CellTerm(area, K=1.0, A0="A0")    # doctest: +SKIP
    """

    support = "cells"
    _geometric = ("xp", "xy")
    _element = "cell"


class EdgeTerm(UserTerm):
    """A user-defined edge energy ``fn(xp, a, b, **params)``: ``a``, ``b`` (2,) the ends of one
    unique edge (it runs a → b counter-clockwise around ``Topology.edges.cells[:, 0]``);
    returns a scalar. Parameters: scalars or per-edge arrays (E,), remapped after T1 swaps
    like :class:`~polymech.energy.LineTension`'s Λ.
    """

    support = "edges"
    _geometric = ("xp", "a", "b")
    _element = "edge"
