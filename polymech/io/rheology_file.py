"""The viscoelastic response in a results file (CONVENTIONS.md §4, §7).

A rheology results file is a results file (schema ``polymech-results``: /mesh, /parameters,
/state, /moduli, /fields, /diagnostics of the reference state — readable by
:func:`~polymech.io.read_results`, and a mesh input of every verb) with one more group::

    /rheology          omega (m,), C (m,3,3) complex128, C_real, C_imag (m,3,3),
                       error_estimate (m,), friction (V,) when per vertex
                       attrs: method, solver, friction (scalar), tol, status, message,
                       n_zero_modes, n_negative_modes, n_coupled_modes, null_fraction (3,),
                       fluidity (3,3), n_basis, n_factorizations, crossover_G, crossover_K,
                       crossover_G_xy
    /rheology/storage  G, K, Y, nu, G_xy (m,)
    /rheology/loss     G, K, Y, nu, G_xy (m,)
    /rheology/spectrum rates (k,), G, K, G_xy (k,) strengths (fast route: the reduced model
                       as a generalized Maxwell model, M*(ω) = M_aff − Σ g_r/(θ_r + iω))
    /rheology/timings  attrs: stage → seconds

C is stored both as HDF5 complex (h5py's compound of r, i) and as two real arrays, for readers
without complex support.
"""

from __future__ import annotations

import datetime as _dt
import os
from dataclasses import dataclass

import numpy as np

from ..errors import PolymechError
from .results import (SCHEMA, SCHEMA_VERSION, _attrs, _py, atomic_path, read_results,
                      state_model, write_result_group)

#: the names of the derived moduli (CONVENTIONS.md §3)
NAMES = ("G", "K", "Y", "nu", "G_xy")


def write_rheology(path, result, model=None, command="") -> str:
    """Write a :class:`~polymech.response.rheology.RheologyResult` to HDF5, atomically.

    Parameters
    ----------
    path : str or Path
        ``.h5``.
    result : RheologyResult
    model : Model, optional
        Default ``result.model``.
    command : str
        The command line (root attribute).
    """
    import h5py

    from .._version import __version__

    model = state_model(result.static, model if model is not None else result.model)
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w", track_order=True) as f:
            _attrs(f, schema=SCHEMA, schema_version=SCHEMA_VERSION,
                   polymech_version=__version__,
                   created=_dt.datetime.now(_dt.timezone.utc).isoformat(), command=command)
            write_result_group(f, result.static, model)
            write_rheology_group(f.create_group("rheology", track_order=True), result)
    return os.fspath(path)


def write_rheology_group(g, result):
    """Lay out the /rheology group of ``result`` under the h5py group ``g``."""
    C = np.asarray(result.C, dtype=complex)
    g.create_dataset("omega", data=np.asarray(result.omega, dtype=float))
    g.create_dataset("C", data=C)
    g.create_dataset("C_real", data=C.real)
    g.create_dataset("C_imag", data=C.imag)
    g.create_dataset("error_estimate", data=np.asarray(result.error_estimate, dtype=float))
    scalar = np.ndim(result.friction) == 0
    if not scalar:
        g.create_dataset("friction", data=np.asarray(result.friction, dtype=float))
    cross = {f"crossover_{k}": np.asarray(result.crossover(k), dtype=float)
             for k in ("G", "K", "G_xy")}
    _attrs(g, method=result.method, solver=result.solver,
           friction=float(result.friction) if scalar else None,
           tol=result.tol, status=str(result.status), message=result.message,
           n_zero_modes=result.n_zero_modes, n_negative_modes=result.n_negative_modes,
           n_coupled_modes=int(result.n_coupled_modes),
           null_fraction=np.asarray(result.null_fraction, dtype=float),
           fluidity=np.asarray(result.fluidity, dtype=float), n_basis=int(result.n_basis),
           n_factorizations=int(result.n_factorizations), **cross)
    for part in ("storage", "loss"):
        pg = g.create_group(part, track_order=True)
        for k in NAMES:
            pg.create_dataset(k, data=np.asarray(getattr(result, part)[k], dtype=float))
    if result.reduced is not None:
        sg = g.create_group("spectrum", track_order=True)
        rates, _ = result.relaxation_spectrum("G")
        sg.create_dataset("rates", data=rates)
        for k in ("G", "K", "G_xy"):
            sg.create_dataset(k, data=result.relaxation_spectrum(k)[1])
    tg = g.create_group("timings", track_order=True)
    _attrs(tg, **{k: float(v) for k, v in result.timings.items()})


@dataclass
class StoredRheology:
    """What :func:`read_rheology` returns.

    Attributes
    ----------
    omega : ndarray (m,)
    C : complex ndarray (m, 3, 3)
    storage, loss : dict name → ndarray (m,)
    error_estimate : ndarray (m,)
    attrs : dict
        The /rheology attributes (method, status, n_coupled_modes, …).
    friction : float or ndarray (V,)
    spectrum : dict or None
        ``rates`` and the strengths of G, K, G_xy (fast route).
    timings : dict
    static : StoredResult
        The reference state and its static moduli (:func:`~polymech.io.read_results`).
    """

    omega: np.ndarray
    C: np.ndarray
    storage: dict
    loss: dict
    error_estimate: np.ndarray
    attrs: dict
    friction: object
    spectrum: dict | None
    timings: dict
    static: object


def read_rheology(path) -> StoredRheology:
    """Read the /rheology group (and the static part) of a rheology results file."""
    import h5py

    static = read_results(path)
    path = os.fspath(path)
    with h5py.File(path, "r") as f:
        if "rheology" not in f:
            raise PolymechError(f"{path}: results file has no /rheology group (written by "
                                "'polymech moduli', not 'polymech rheology'?)")
        g = f["rheology"]
        attrs = {k: _py(v) for k, v in g.attrs.items()}
        friction = g["friction"][()] if "friction" in g else attrs.get("friction")
        spectrum = ({k: g["spectrum"][k][()] for k in g["spectrum"]}
                    if "spectrum" in g else None)
        return StoredRheology(
            omega=g["omega"][()], C=g["C"][()],
            storage={k: g["storage"][k][()] for k in g["storage"]},
            loss={k: g["loss"][k][()] for k in g["loss"]},
            error_estimate=g["error_estimate"][()], attrs=attrs, friction=friction,
            spectrum=spectrum,
            timings={k: _py(v) for k, v in g["timings"].attrs.items()} if "timings" in g
            else {},
            static=static)
