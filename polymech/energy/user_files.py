"""Term files: Python files defining user energy functions, loaded once, turned into terms.

The command line (``--cell-term FILE:FUNC``, ``--edge-term FILE:FUNC``, ``--param NAME=VALUE``)
and scenes (``[[energy.term]] file = ..., function = ..., kind = "cell", <parameters>``) both
go through :func:`load_term`. A file is executed once per process (cached by its resolved
path, size and modification time), so every term built from it shares the function object and
therefore the compiled kernels (:mod:`polymech.energy.user`).
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import sys
from pathlib import Path

from ..errors import ParameterError, PolymechError
from .user import CellTerm, EdgeTerm, require_jax

#: kind → term class (singular and plural spellings)
KINDS = {"cell": CellTerm, "cells": CellTerm, "edge": EdgeTerm, "edges": EdgeTerm}

_MODULES = {}


def load_module(file, base=None):
    """Execute the term file ``file`` (relative to ``base`` if given) once; returns the module.

    Raises
    ------
    PolymechError
        The file is missing or raises while it is executed (the message names the file and,
        for a syntax error, the line).
    """
    path = Path(file)
    if base is not None and not path.is_absolute():
        path = Path(base) / path
    try:
        real = path.resolve(strict=True)
        st = real.stat()
    except OSError:
        raise PolymechError(f"term file {file}: no such file") from None
    if not real.is_file():
        raise PolymechError(f"term file {file}: not a file")
    key = (os.fspath(real), st.st_size, st.st_mtime_ns)
    mod = _MODULES.get(key)
    if mod is not None:
        return mod
    name = "polymech_terms_" + hashlib.sha1(key[0].encode()).hexdigest()[:12]
    spec = importlib.util.spec_from_file_location(name, real)
    if spec is None or spec.loader is None:
        raise PolymechError(f"term file {file}: cannot be loaded as Python (use a .py file)")
    mod = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(mod)
    except SyntaxError as exc:
        raise PolymechError(f"term file {file}, line {exc.lineno}: SyntaxError: "
                            f"{exc.msg}") from None
    except Exception as exc:
        raise PolymechError(f"term file {file}: {type(exc).__name__} while loading: "
                            f"{_line(exc)}") from None
    sys.modules.setdefault(name, mod)
    _MODULES[key] = mod
    return mod


def _line(exc) -> str:
    s = str(exc).strip().splitlines()
    return s[0] if s else ""


def parse_spec(spec, option="--cell-term"):
    """``"FILE:FUNC"`` → (file, function); the last ``:`` separates them."""
    file, sep, func = str(spec).rpartition(":")
    if not sep or not file or not func.isidentifier():
        raise PolymechError(f"{option} expects FILE:FUNC (a Python file and a function in it), "
                            f"got {spec!r}")
    return file, func


def term_parameters(fn, kind="cell"):
    """The parameter names of a term function (after its geometric arguments) and their
    defaults: (tuple of names, dict name → default)."""
    cls = _kind(kind)
    ps = [p for p in inspect.signature(fn).parameters.values()
          if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
    rest = ps[len(cls._geometric):]
    return (tuple(p.name for p in rest),
            {p.name: p.default for p in rest if p.default is not p.empty})


def _kind(kind):
    cls = KINDS.get(str(kind).lower())
    if cls is None:
        raise PolymechError(f"term kind must be 'cell' or 'edge', got {kind!r}")
    return cls


def load_function(file, function, base=None):
    """The function ``function`` of term file ``file``."""
    mod = load_module(file, base)
    fn = getattr(mod, function, None)
    if fn is None or not callable(fn):
        have = sorted(k for k, v in vars(mod).items()
                      if inspect.isfunction(v) and not k.startswith("_")
                      and getattr(v, "__module__", None) == mod.__name__)
        raise PolymechError(f"term file {file} has no function {function!r} (it defines: "
                            f"{', '.join(have) or 'none'})")
    return fn


def load_term(file, function, kind="cell", params=None, mesh=None, *, strict=True, base=None):
    """A :class:`~polymech.energy.CellTerm` or :class:`~polymech.energy.EdgeTerm` from a term
    file — the entry point of the command line and of scenes.

    Parameters
    ----------
    file : str or path
        The Python file (relative to ``base`` if given, e.g. the scene's directory).
    function : str
        The function in it.
    kind : {"cell", "edge"}
    params : mapping, optional
        Parameter values by name: numbers, per-element sequences, or (cell terms) names of
        mesh cell-data arrays. A parameter not given comes from the mesh cell data of the
        same name (cell terms, when ``mesh`` is given), else from the function's default.
    mesh : PolygonMesh, optional
        Resolves cell-data names now (otherwise the Model resolves them).
    strict : bool
        Refuse parameters the function does not take (scenes); the command line shares one
        ``--param`` list between terms and checks the leftovers itself.
    base : str or path, optional

    Returns
    -------
    UserTerm

    Raises
    ------
    PolymechError
        Missing JAX (names the extra), a missing file or function, a file that fails to load,
        a parameter without a value, an unknown parameter (``strict``).
    """
    cls = _kind(kind)
    require_jax()
    fn = load_function(file, function, base)
    try:
        names, defaults = term_parameters(fn, kind)
    except (TypeError, ValueError):
        raise PolymechError(f"term {function!r} ({file}): cannot read its signature") from None
    params = dict(params or {})
    if strict:
        unknown = sorted(set(params) - set(names))
        if unknown:
            raise ParameterError(f"term {function!r} ({file}) has no parameter "
                                 f"{', '.join(map(repr, unknown))} (its parameters: "
                                 f"{', '.join(names) or 'none'})")
    cell_data = getattr(mesh, "cell_data", {}) if mesh is not None else {}
    kw = {}
    for k in names:
        if k in params:
            kw[k] = params[k]
        elif cls is CellTerm and k in cell_data:
            kw[k] = k  # the mesh cell data of that name
        elif k not in defaults:
            raise ParameterError(f"term {function!r} ({file}): parameter {k} has no value "
                                 f"(give --param {k}=VALUE, a value in the scene's term "
                                 "table, or mesh cell data of that name)")
    term = cls(fn, **kw)
    term.source = (os.fspath(Path(file) if base is None or Path(file).is_absolute()
                             else Path(base) / file), function)
    if mesh is not None:
        term = term.for_mesh(mesh)
    return term
