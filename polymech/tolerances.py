"""Every numerical default of polymech, named once.

Functions take these as keyword defaults; the CLI, scenes and docs read them from here. Units:
forces and stresses in model units (K A0^{3/2} per length, K A0 per area); eigenvalue
tolerances are relative to the scale named in each entry.
"""

from __future__ import annotations

# ---------------------------------------------------------------- convergence of a ground state
#: largest vertex force |∂E/∂x_v| accepted as force balance
FORCE_TOL = 1e-10
#: largest |σ| component (of the relaxed box modes) accepted as stress-free
STRESS_TOL = 1e-10
#: Newton also needs its last step below this × the mean edge length (near a singular point of
#: the ground-state manifold the force is small long before the state has converged)
STEP_TOL = 1e-9
#: forces and stress below this × their tolerances count as converged whatever the last step:
#: near and in the compatible regime minima are degenerate (the energy quartic along soft
#: directions), Newton's steps there shrink by ~1 % per iteration with forces at 1e-14, and
#: the step test alone left 400-cell Voronoi tissues at p0 = 4 `not_converged` after 1000
#: iterations
STEP_WAIVER = 1e-3
#: a state handed to the moduli is force balanced if its max force is below this (or 100 × the
#: relaxation's own tolerance, when that was raised to the rounding floor)
MODULI_FORCE_TOL = 1e-8

# ---------------------------------------------------------------- eigenvalues and zero modes
#: eigenvalues below ZERO_TOL × the eigenvalue scale (mean |diag H|, or the affine stiffness per
#: vertex where H vanishes) count as zero modes
ZERO_TOL = 1e-8
#: flag ``singular`` when ‖Π_null Ξ‖ / ‖Ξ‖ exceeds this
SINGULAR_TOL = 1e-6
#: relative residual of the refined Schur solves
SOLVE_RTOL = 1e-13
#: relative tolerance of the Krylov (MINRES / CG) path
ITERATIVE_RTOL = 1e-10
#: a one-sided finite-strain response differing by more than this (of the stiffness scale)
#: between +ε and −ε is non-analytic (a kink)
ANALYTIC_TOL = 1e-2

# ---------------------------------------------------------------- topology changes
#: swap (T1) edges shorter than this × the current mean edge length
T1_THRESHOLD = 0.02
#: the new edge of a T1, in units of the threshold length
T1_NEW_LENGTH = 1.5
#: a cell whose area falls below this × the mean cell area is collapsing: a triangle is then
#: removed by a T2 transition (when T2 is on), any other cell is reported ``collapsed``
COLLAPSE_AREA = 1e-6
#: a triangle whose area falls below this × the mean cell area (or whose edges all fall below
#: the T1 threshold) is removed by a T2 transition when T2 is on
T2_AREA = 1e-3

# ---------------------------------------------------------------- relaxation strategy
#: Newton: initial Levenberg–Marquardt damping of the Jacobi-scaled system
NEWTON_MU0 = 1e-3
#: Newton: a trial step is accepted when actual / predicted energy decrease exceeds this
NEWTON_ACCEPT = 1e-4
#: Newton: a step whose actual / predicted decrease is within this of 1 divides the damping by
#: 10 (the quadratic model is exact there; the usual ÷3 at most left the last iterations of a
#: Voronoi relaxation converging linearly, ~10× per iteration instead of quadratically)
NEWTON_EXACT = 0.05
#: Newton: the damping never falls below this (× the mean diagonal), a safeguard: along exact
#: zero modes (degenerate minima, the floppy manifold above p*) the step is rounding noise
#: amplified by 1/μ
NEWTON_MU_MIN = 1e-9
#: Newton: a chord step (the factorization of the last Newton step whose quadratic model was
#: exact, reused on the new gradient) is kept when it contracts max(max force, max |σ|) by this
#: factor at least; else a Newton step follows. The damping of that factorization sets its rate
#: (~10× per step measured on 10⁴-cell Voronoi tissue), one solve and one energy + gradient its
#: cost (~1/6 of a Newton iteration there)
CHORD_RATE = 0.25
#: Newton: chord steps are on (``RelaxOptions.chord="auto"``) from this many vertices: below,
#: a factorization costs little more than the solve and the evaluation a chord step takes, and
#: Newton's quadratic convergence is the cheaper path (10³-cell Voronoi, 2000 vertices, seeds
#: 1 and 2: 1.24 / 1.76 s with chord steps against 1.17 / 1.74 s without)
CHORD_MIN_VERTICES = 10000
#: Newton applies the deferred T1 batch once the max force is below this × the force scale
#: (or at convergence, whichever comes first), not after polishing to the tolerance: the
#: batch kicks the forces back up to O(0.1–1), and the last iterations to 1e-10 and the
#: polishing steps were spent for nothing (10⁵ cells: ~4 factorizations of ~4 s per batch)
DEFER_NEAR = 1e-5
#: hand over from the first-order (FIRE) phase to Newton when the max force is below this ×
#: the force scale of the start and no T1 happened in the last ``FIRE_QUIET`` iterations
FIRE_HANDOVER = 1e-2
FIRE_QUIET = 50
#: Newton hands back to FIRE when its max force, still above the handover force, has not
#: halved in this many iterations (after a T1 batch far from the basin Newton's steps are
#: damped gradient steps at ~10× the cost of a FIRE step: measured 20 such iterations on a
#: 10⁴-cell Voronoi tissue)
NEWTON_SLOW = 5

# ---------------------------------------------------------------- finite strain
#: the seed's strain amplitude
STRAIN_EPS = 1e-3
#: amplitude of the ±ε cross-check of floppy states
CHECK_EPS = 1e-4
#: floppy states up to this many vertices get the ±ε check automatically
AUTO_CHECK_VERTICES = 20000

# ---------------------------------------------------------------- user-defined energy terms
#: user-term kernels run on blocks of these two row counts (padded; one or two compilations per
#: side count and derivative order however the bucket sizes change)
USER_TERM_SMALL_ROWS = 64
USER_TERM_ROWS = 1024
#: a user term whose energy changes by more than this (relative) under a rigid shift of test
#: elements is not translation invariant (an error)
USER_TERM_TRANSLATION_RTOL = 1e-8
#: energy changes of user terms by Gauss–Legendre quadrature of the directional derivative for
#: steps up to this × the element's shortest side, by direct difference beyond
USER_TERM_CHANGE_STEP = 0.1
#: ... with 3 Gauss points (instead of 5) for steps up to this × the shortest side
USER_TERM_CHANGE_TINY = 1e-3

# ---------------------------------------------------------------- viscoelastic response (§7)
#: fast (reduced) route: target relative error ‖ΔC*(ω)‖_F / ‖C*(ω)‖_F at every frequency
RHEOLOGY_TOL = 1e-8
#: fast route: largest reduced basis (vectors) before it gives up (flagged ``not_converged``)
RHEOLOGY_MAX_BASIS = 1500
#: a Krylov direction whose norm after orthogonalization falls below this × its norm before
#: is dropped (deflation)
RHEOLOGY_DEFLATION = 1e-12
#: exact route: refine each solve until the relative residual reaches this (or stagnates)
RHEOLOGY_EXACT_RTOL = 1e-14
#: default frequency grid of the command line (ω in units of K A0 / ζ)
RHEOLOGY_OMEGA_MIN = 1e-4
RHEOLOGY_OMEGA_MAX = 1e4
RHEOLOGY_N_OMEGA = 81
#: time-domain protocol: strain amplitude (its non-linear error is O(amplitude²) relative)
TIME_DOMAIN_AMPLITUDE = 1e-5
#: time-domain protocol: time steps per period, periods of the smooth amplitude ramp, of
#: settling and of measurement
TIME_DOMAIN_STEPS = 64
TIME_DOMAIN_RAMP = 4
TIME_DOMAIN_SETTLE = 4
TIME_DOMAIN_MEASURE = 2
#: time-domain protocol: chord Newton iterations of a step stop when the (estimated) remaining
#: change of u is below this × the amplitude × the mean edge length
TIME_DOMAIN_RTOL = 1e-9
