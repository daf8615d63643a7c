"""Off-screen pictures of a result with pyvista: cells coloured by a cell field with a colour
bar, arrows for a displacement field, a title with p0, r, G, K and the status.

No X server is needed: VTK renders headless through EGL (Mesa's, in software, where there is
no GPU). When ``DISPLAY`` is unset, :func:`render` asks VTK for its EGL window directly
(``VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow``), which skips VTK's failed X connection and
its warning; set the variable yourself to choose another (e.g. ``vtkOSOpenGLRenderWindow``
for an OSMesa build of VTK).
"""

from __future__ import annotations

import logging
import os
import sys

import numpy as np

from ..errors import PolymechError
from .export import grid_arrays, load_results, to_vtk, uniform_p0_r
from .results import atomic_path

log = logging.getLogger(__name__)

#: suffixes :func:`render` writes
RENDER_EXT = (".png", ".jpg", ".jpeg")
#: components of a 9-component tensor field, by suffix (``stress_xx``, ...)
TENSOR_COMPONENTS = {"xx": 0, "xy": 1, "yy": 4}
DEFAULT_SIZE = (1200, 900)


def _headless():
    if sys.platform.startswith("linux") and not os.environ.get("DISPLAY") \
            and not os.environ.get("WAYLAND_DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")


def _scalars(arrays, name):
    """(values (N,), label) of the cell field ``name``: a scalar field, the magnitude of a
    vector one, or a component ``NAME_xx`` / ``_yy`` / ``_xy`` of a 9-component tensor."""
    cd = arrays.cell_data
    if name in cd:
        v = np.asarray(cd[name], dtype=float)
        if v.ndim == 1:
            return v, name
        return np.linalg.norm(v, axis=1), f"|{name}|"
    base, _, comp = name.rpartition("_")
    if base in cd and comp in TENSOR_COMPONENTS and np.ndim(cd[base]) == 2 \
            and np.shape(cd[base])[1] == 9:
        return np.asarray(cd[base], dtype=float)[:, TENSOR_COMPONENTS[comp]], name
    tensors = [k for k, v in cd.items() if np.ndim(v) == 2 and np.shape(v)[1] == 9]
    extra = [f"{t}_{c}" for t in tensors for c in TENSOR_COMPONENTS]
    raise PolymechError(f"unknown cell field {name!r} (choose from "
                        f"{', '.join([k for k in cd if k != 'tile'] + extra)})")


def _vectors(arrays, name):
    pd = arrays.point_data
    vec = [k for k, v in pd.items() if np.ndim(v) == 2 and np.shape(v)[1] == 3]
    if name not in vec:
        raise PolymechError(f"unknown displacement field {name!r} (choose from "
                            f"{', '.join(vec) or 'none: the result has no fields'})")
    return np.asarray(pd[name], dtype=float)


def title_line(result) -> str:
    """p0, r, G, K and the status of a result, for titles."""
    p0, r = uniform_p0_r(result)
    parts = []
    if p0 is not None:
        parts.append(f"p0 = {p0:.4g}   r = {r:.4g}")
    G, K = result.relaxed.G, result.relaxed.K
    parts.append(f"G = {G:.4g}   K = {K:.4g}" if np.isfinite(G) else "G, K undefined")
    parts.append(f"status {result.status}")
    parts.append(f"{result.mesh.n_cells} cells")
    return "   |   ".join(parts)


def render(result_or_path, out, cells="shape_index", arrows=None, tile=None,
           size=DEFAULT_SIZE, title=True, arrow_length=1.0, cmap="viridis", point=None,
           edges=True):
    """Render a result off-screen to a PNG (or JPEG).

    Parameters
    ----------
    result_or_path : ModuliResult or path of a results file
    out : str or Path
    cells : str or None
        Cell field to colour by (:mod:`polymech.io.export` names; vectors by magnitude,
        ``stress_xx`` / ``stress_yy`` / ``stress_xy`` for tensor components); None: plain.
    arrows : str or None
        Point vector field drawn as arrows (``u_xy``, ``displacement``, ...); the longest
        arrow is ``arrow_length`` mean cell diameters.
    tile : (int, int), optional
    size : (int, int)
        Image width and height in pixels.
    title : bool or str
        True: :func:`title_line`; a string: that; False: none.

    Returns
    -------
    str
        The path written.
    """
    from .paths import check_output

    out = os.fspath(out)
    check_output(out, RENDER_EXT, "the picture (-o)")
    w, h = (int(s) for s in size)
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise PolymechError(f"picture size {w} x {h} out of range (16 to 8192 pixels)")
    items = load_results(result_or_path, point)
    if len(items) != 1:
        raise PolymechError(f"a sweep file has {len(items)} points: pick one to render")
    result = items[0][1]
    arrays = grid_arrays(result, tile)
    scal = None if cells is None else _scalars(arrays, cells)
    vec = None if arrows is None else _vectors(arrays, arrows)

    _headless()
    import pyvista as pv

    pv.OFF_SCREEN = True
    grid = pv.wrap(to_vtk(arrays))
    plotter = pv.Plotter(off_screen=True, window_size=(w, h))
    try:
        plotter.set_background("white")
        font = max(8, int(round(h / 60)))
        if scal is not None:
            vals, label = scal
            grid.cell_data["_colour"] = vals
            finite = vals[np.isfinite(vals)]
            clim = (float(finite.min()), float(finite.max())) if len(finite) else (0.0, 1.0)
            if clim[0] == clim[1]:
                clim = (clim[0] - 0.5, clim[1] + 0.5)
            plotter.add_mesh(grid, scalars="_colour", cmap=cmap, clim=clim, show_edges=edges,
                             edge_color="black", line_width=1, preference="cell",
                             scalar_bar_args={"title": label, "color": "black",
                                              "vertical": True, "title_font_size": font,
                                              "label_font_size": font, "fmt": "%.3g",
                                              "position_x": 0.86, "position_y": 0.1,
                                              "height": 0.75, "width": 0.06})
        else:
            plotter.add_mesh(grid, color="lightgray", show_edges=edges, edge_color="black",
                             line_width=1)
        if vec is not None:
            norm = np.linalg.norm(vec, axis=1)
            vmax = float(norm.max()) if len(norm) else 0.0
            if vmax > 0:
                diam = float(np.sqrt(np.mean(result.mesh.cell_areas())))
                pts = pv.PolyData(arrays.points)
                pts.point_data["_vec"] = vec
                glyphs = pts.glyph(orient="_vec", scale="_vec",
                                   factor=arrow_length * diam / vmax,
                                   geom=pv.Arrow(tip_length=0.3, tip_radius=0.12,
                                                 shaft_radius=0.04))
                plotter.add_mesh(glyphs, color="red")
            else:
                log.warning("field %s is zero everywhere: no arrows drawn", arrows)
        text = title_line(result) if title is True else (title or "")
        if arrows:
            text = f"{text}\narrows: {arrows}" if text else f"arrows: {arrows}"
        if text:
            plotter.add_text(text, position="upper_left", font_size=font, color="black")
        plotter.view_xy()
        plotter.enable_parallel_projection()
        plotter.reset_camera(bounds=grid.bounds)
        plotter.camera.zoom(0.92)
        try:
            with atomic_path(out) as tmp:
                plotter.screenshot(tmp)
        except OSError as exc:
            raise PolymechError(f"{out}: cannot write ({exc.strerror or exc})") from None
    finally:
        plotter.close()
    return out
