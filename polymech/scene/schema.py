"""The scene file (TOML, CONVENTIONS.md §6): what it may say, checked before any work.

A scene declares the mesh, the energy terms, the relaxation, what to compute, an optional
sweep and the output; :func:`parse_scene` turns the TOML text into a :class:`Scene` or raises
:class:`~polymech.errors.SceneError` naming the section and the key — unknown keys, wrong types
and impossible values are refused, so a typo never runs for an hour with a default.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass, field

from ..errors import SceneError
from ..linalg.backends import SOLVER_NAMES

GENERATORS = ("hexagonal", "tilted", "phi", "voronoi")
MODULI = ("affine", "relaxed")
COMPONENTS = ("C", "G", "K", "Y", "nu", "G_xy")
FIELDS = ("nonaffine",)
#: axes a sweep may run over (besides per-cell parameter scales ``<name>_scale``)
AXES = ("p0", "r", "seed", "tension")
SCALE_AXES = ("K_scale", "A0_scale", "Gamma_scale", "P0_scale")


def _kind(v):
    return type(v).__name__


def _num(section, key, v, low=None, high=None, low_open=False, integer=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise SceneError(f"[{section}] {key} must be a {'integer' if integer else 'number'}, "
                         f"got {_kind(v)} {v!r}")
    if integer and not float(v).is_integer():
        raise SceneError(f"[{section}] {key} must be an integer, got {v!r}")
    if not math.isfinite(v):
        raise SceneError(f"[{section}] {key} must be finite, got {v!r}")
    if abs(v) > 1e150:
        raise SceneError(f"[{section}] {key} = {v!r} is too large (its square would overflow)")
    if low is not None and (v < low or (low_open and v == low)):
        raise SceneError(f"[{section}] {key} must be {'>' if low_open else '>='} {low}, got {v!r}")
    if high is not None and v > high:
        raise SceneError(f"[{section}] {key} must be <= {high}, got {v!r}")
    return int(v) if integer else float(v)


def _bool(section, key, v):
    if not isinstance(v, bool):
        raise SceneError(f"[{section}] {key} must be true or false, got {_kind(v)} {v!r}")
    return v


def _str(section, key, v, choices=None):
    if not isinstance(v, str):
        raise SceneError(f"[{section}] {key} must be a string, got {_kind(v)} {v!r}")
    if choices is not None and v not in choices:
        raise SceneError(f"[{section}] {key} = {v!r} is not one of {', '.join(choices)}")
    return v


def _subset(section, key, v, choices):
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        raise SceneError(f"[{section}] {key} must be a list of strings, got {v!r}")
    bad = [x for x in v if x not in choices]
    if bad:
        raise SceneError(f"[{section}] {key}: {bad[0]!r} is not one of {', '.join(choices)}")
    if len(set(v)) != len(v):
        raise SceneError(f"[{section}] {key} repeats an entry: {v!r}")
    return list(v)


def _keys(section, table, allowed):
    if not isinstance(table, dict):
        raise SceneError(f"[{section}] must be a table, got {_kind(table)}")
    unknown = [k for k in table if k not in allowed]
    if unknown:
        raise SceneError(f"[{section}] unknown key '{unknown[0]}' (known: "
                         f"{', '.join(sorted(allowed))})")


@dataclass
class Scene:
    """A validated scene. Every section is a plain dict of checked values (defaults filled in);
    ``axes`` the sweep axes in file order (name → list of values); ``base`` the scene's folder
    (relative paths in it are relative to it)."""

    mesh: dict
    energy: dict
    relax: dict
    compute: dict
    output: dict
    run: dict
    axes: dict = field(default_factory=dict)
    warm_start: bool = False
    base: str = "."
    source: str = ""

    def digest(self) -> str:
        """SHA-256 of everything that determines the results (not the output section): a
        rerun against a file made by another scene is refused."""
        spec = {k: getattr(self, k) for k in ("mesh", "energy", "relax", "compute", "axes",
                                              "warm_start")}
        return hashlib.sha256(json.dumps(spec, sort_keys=True, default=str).encode()).hexdigest()

    def points(self) -> list[dict]:
        """Every sweep point: a dict axis → value, in product order (the last axis fastest);
        one empty point without a sweep."""
        pts = [{}]
        for name, values in self.axes.items():
            pts = [dict(p, **{name: v}) for p in pts for v in values]
        return pts

    def path(self, p) -> str:
        """``p`` resolved against the scene's folder."""
        return p if os.path.isabs(p) else os.path.normpath(os.path.join(self.base, p))


def _mesh(t):
    _keys("mesh", t, {"generate", "file", "cells", "seed", "nx", "ny", "tilt", "phi", "h", "w",
                      "p0", "branch", "box", "unit_area"})
    if ("generate" in t) == ("file" in t):
        raise SceneError("[mesh] give exactly one of 'generate' and 'file'")
    out = {}
    if "file" in t:
        out["file"] = _str("mesh", "file", t["file"])
        if "box" in t:
            b = t["box"]
            if not isinstance(b, list) or len(b) != 4:
                raise SceneError(f"[mesh] box must be a list of 4 numbers (a1x, a1y, a2x, a2y), "
                                 f"got {b!r}")
            out["box"] = [_num("mesh", "box", x) for x in b]
        out["unit_area"] = _bool("mesh", "unit_area", t.get("unit_area", False))
        extra = set(t) - {"file", "box", "unit_area"}
        if extra:
            raise SceneError(f"[mesh] '{sorted(extra)[0]}' is for generated meshes, not 'file'")
        return out
    g = out["generate"] = _str("mesh", "generate", t["generate"], GENERATORS)
    need = {"voronoi": ("cells",), "hexagonal": ("nx", "ny"), "tilted": ("nx", "ny", "tilt"),
            "phi": ("nx", "ny", "phi")}[g]
    allowed = set(need) | {"generate", "seed"} | ({"h", "w", "p0", "branch"} if g == "phi" else set())
    for k in t:
        if k not in allowed:
            raise SceneError(f"[mesh] '{k}' does not apply to generate = {g!r}")
    for k in need:
        if k not in t:
            raise SceneError(f"[mesh] generate = {g!r} needs '{k}'")
    if "cells" in t:
        out["cells"] = _num("mesh", "cells", t["cells"], low=3, high=10**7, integer=True)
    for k in ("nx", "ny"):
        if k in t:
            out[k] = _num("mesh", k, t[k], low=1, high=10**5, integer=True)
    out["seed"] = _num("mesh", "seed", t.get("seed", 0), low=0, integer=True)
    if "tilt" in t:
        out["tilt"] = _num("mesh", "tilt", t["tilt"])
    if g == "phi":
        out["phi"] = _num("mesh", "phi", t["phi"], low=0, high=math.pi, low_open=True)
        if ("p0" in t) == ("h" in t or "w" in t):
            raise SceneError("[mesh] generate = 'phi' needs either 'p0' or both 'h' and 'w'")
        for k in ("h", "w"):
            if k in t:
                out[k] = _num("mesh", k, t[k], low=0, low_open=True)
        if "p0" in t:
            out["p0"] = _num("mesh", "p0", t["p0"])
            out["branch"] = t.get("branch", 1)
            if out["branch"] not in (1, -1):
                raise SceneError(f"[mesh] branch must be 1 or -1, got {out['branch']!r}")
    return out


def _energy(t):
    _keys("energy", t, {"p0", "r", "K", "A0", "Gamma", "P0", "tension", "term"})
    out = {}
    if ("p0" in t) != ("r" in t):
        raise SceneError("[energy] give both 'p0' and 'r' (or neither, with K, A0, Gamma, P0)")
    if "p0" in t:
        out["p0"] = _num("energy", "p0", t["p0"])
        out["r"] = _num("energy", "r", t["r"], low=0)
    for k in ("K", "A0", "Gamma", "P0"):
        if k in t:
            v = t[k]
            if v == "cell_data":
                out[k] = v
            else:
                out[k] = _num("energy", k, v, low=0 if k in ("K", "Gamma") else None)
    out["tension"] = _num("energy", "tension", t.get("tension", 0.0))
    terms = t.get("term", [])
    if not isinstance(terms, list) or not all(isinstance(x, dict) for x in terms):
        raise SceneError("[energy] term must be an array of tables ([[energy.term]])")
    out["term"] = []
    for i, term in enumerate(terms):
        sec = f"energy.term {i + 1}"
        for k in ("file", "function"):
            if k not in term:
                raise SceneError(f"[{sec}] needs '{k}'")
        params = {k: v for k, v in term.items() if k not in ("file", "function", "kind")}
        for k, v in params.items():
            if isinstance(v, str):
                continue  # the name of a mesh cell-data array
            if isinstance(v, list):
                [_num(sec, k, x) for x in v]
            else:
                _num(sec, k, v)
        out["term"].append({"file": _str(sec, "file", term["file"]),
                            "function": _str(sec, "function", term["function"]),
                            "kind": _str(sec, "kind", term.get("kind", "cell"),
                                         ("cell", "edge")),
                            "params": params})
    if "p0" not in out and not ({"Gamma", "P0"} <= set(out)) and not out["term"]:
        raise SceneError("[energy] needs 'p0' and 'r', or 'Gamma' and 'P0' (numbers or "
                         "\"cell_data\"), or a [[energy.term]]")
    return out


def _relax(t):
    _keys("relax", t, {"enabled", "box", "t1", "t2", "force_tol", "max_iter", "first_order",
                       "t1_threshold", "split_vertices"})
    return {"enabled": _bool("relax", "enabled", t.get("enabled", True)),
            "box": _bool("relax", "box", t.get("box", True)),
            "t1": _bool("relax", "t1", t.get("t1", True)),
            "t2": _bool("relax", "t2", t.get("t2", True)),
            "split_vertices": _bool("relax", "split_vertices", t.get("split_vertices", True)),
            "force_tol": _num("relax", "force_tol", t.get("force_tol", 1e-10), low=0,
                              low_open=True),
            "max_iter": _num("relax", "max_iter", t.get("max_iter", 1000), low=1, integer=True),
            "first_order": _str("relax", "first_order", t.get("first_order", "auto"),
                                ("auto", "fire", "none")),
            "t1_threshold": _num("relax", "t1_threshold", t.get("t1_threshold", 0.02), low=0,
                                 high=0.49, low_open=True)}


def _compute(t):
    _keys("compute", t, {"moduli", "components", "fields", "method", "solver", "eps",
                         "scheme", "spectrum", "check"})
    out = {"moduli": _subset("compute", "moduli", t.get("moduli", list(MODULI)), MODULI),
           "components": _subset("compute", "components", t.get("components", list(COMPONENTS)),
                                 COMPONENTS),
           "fields": _subset("compute", "fields", t.get("fields", []), FIELDS),
           "method": _str("compute", "method", t.get("method", "schur"),
                          ("schur", "finite-strain")),
           "solver": _str("compute", "solver", t.get("solver", "auto"), SOLVER_NAMES),
           "eps": _num("compute", "eps", t.get("eps", 1e-3), low=0, high=0.49, low_open=True),
           "scheme": _str("compute", "scheme", t.get("scheme", "one-sided"),
                          ("one-sided", "central")),
           "spectrum": _bool("compute", "spectrum", t.get("spectrum", False))}
    chk = t.get("check", "auto")
    if chk not in (True, False, "auto"):
        raise SceneError(f"[compute] check must be true, false or \"auto\", got {chk!r}")
    out["check"] = chk
    if not out["components"]:
        raise SceneError("[compute] components is empty: nothing to report of the moduli")
    if out["fields"] and "relaxed" not in out["moduli"]:
        raise SceneError("[compute] fields = [\"nonaffine\"] needs \"relaxed\" in moduli")
    if out["method"] == "finite-strain" and out["components"] != list(COMPONENTS):
        raise SceneError("[compute] components: the finite-strain method measures all moduli")
    return out


def _axis(name, v):
    if isinstance(v, dict):
        _keys(f"sweep.{name}", v, {"start", "stop", "num"})
        for k in ("start", "stop", "num"):
            if k not in v:
                raise SceneError(f"[sweep] {name} range needs '{k}'")
        n = _num("sweep", f"{name}.num", v["num"], low=1, high=10**6, integer=True)
        a, b = _num("sweep", f"{name}.start", v["start"]), _num("sweep", f"{name}.stop", v["stop"])
        vals = [a + (b - a) * i / (n - 1) for i in range(n)] if n > 1 else [a]
    elif isinstance(v, list):
        if not v:
            raise SceneError(f"[sweep] {name} is empty")
        vals = [_num("sweep", name, x, integer=name == "seed", low=0 if name in ("seed", "r")
                     else None) for x in v]
    else:
        raise SceneError(f"[sweep] {name} must be a list of values or a table "
                         f"{{start, stop, num}}, got {_kind(v)} {v!r}")
    if name == "seed":
        vals = [int(x) for x in vals]
    if name == "r" and any(x < 0 for x in vals):
        raise SceneError(f"[sweep] r must be >= 0, got {min(vals)!r}")
    if name.endswith("_scale") and any(x <= 0 for x in vals):
        raise SceneError(f"[sweep] {name} must be > 0")
    if len(set(vals)) != len(vals):
        raise SceneError(f"[sweep] {name} repeats a value")
    return vals


def parse_scene(text, base=".", name="scene") -> Scene:
    """A :class:`Scene` from TOML ``text`` (the folder ``base`` resolves relative paths)."""
    import tomllib

    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{name}: not valid TOML ({exc})") from None
    known = {"mesh", "energy", "relax", "compute", "sweep", "output", "run"}
    for k in doc:
        if k not in known:
            raise SceneError(f"unknown section [{k}] (known: {', '.join(sorted(known))})")
    for k in ("mesh", "energy", "output"):
        if k not in doc:
            raise SceneError(f"[{k}] is missing (a scene needs [mesh], [energy] and [output])")
    out_t = doc["output"]
    _keys("output", out_t, {"file", "csv", "plot", "aggregate"})
    if "file" not in out_t:
        raise SceneError("[output] needs 'file' (the HDF5 results file)")
    output = {"file": _str("output", "file", out_t["file"]),
              "csv": _str("output", "csv", out_t["csv"]) if "csv" in out_t else None,
              "plot": out_t.get("plot", False),
              "aggregate": (_str("output", "aggregate", out_t["aggregate"])
                            if "aggregate" in out_t else None)}
    if not output["file"].lower().endswith((".h5", ".hdf5")):
        raise SceneError(f"[output] file must end in .h5 or .hdf5, got {output['file']!r}")
    if not isinstance(output["plot"], (bool, str)):
        raise SceneError(f"[output] plot must be true, false or a PNG path, got {output['plot']!r}")
    run_t = doc.get("run", {})
    _keys("run", run_t, {"threads"})
    run = {"threads": _num("run", "threads", run_t.get("threads", 1), low=1, high=1024,
                           integer=True)}
    scene = Scene(mesh=_mesh(doc["mesh"]), energy=_energy(doc["energy"]),
                  relax=_relax(doc.get("relax", {})), compute=_compute(doc.get("compute", {})),
                  output=output, run=run, base=base, source=text)
    sweep = doc.get("sweep", {})
    if not isinstance(sweep, dict):
        raise SceneError("[sweep] must be a table")
    for k, v in sweep.items():
        if k == "warm_start":
            scene.warm_start = _bool("sweep", k, v)
            continue
        if k not in AXES and k not in SCALE_AXES:
            raise SceneError(f"[sweep] unknown axis '{k}' (axes: "
                             f"{', '.join(AXES + SCALE_AXES)}, and warm_start)")
        scene.axes[k] = _axis(k, v)
    if ("p0" in scene.axes or "r" in scene.axes) and "p0" not in scene.energy:
        raise SceneError("[sweep] p0 / r axes need [energy] p0 and r")
    if "seed" in scene.axes and scene.mesh.get("generate") != "voronoi":
        raise SceneError("[sweep] a seed axis needs [mesh] generate = \"voronoi\"")
    if output["aggregate"] is not None and output["aggregate"] not in scene.axes:
        raise SceneError(f"[output] aggregate = {output['aggregate']!r} is not a sweep axis")
    return scene


def load_scene(path) -> Scene:
    """Read and validate the scene file ``path``."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise SceneError(f"{path}: no such file")
    if os.path.isdir(path):
        raise SceneError(f"{path}: is a directory, not a scene file")
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(f"{path}: cannot be read ({exc})") from None
    return parse_scene(text, base=os.path.dirname(os.path.abspath(path)), name=path)
