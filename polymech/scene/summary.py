"""What a finished sweep leaves besides its HDF5 file: the summary table (CSV), the mean ±
standard error over an axis (e.g. over seeds: the disordered ensemble), and a plot of every
requested modulus over the swept axes."""

from __future__ import annotations

import csv
import json
import logging
import os

import numpy as np

from ..io.results import atomic_path

MODULI_KEYS = ("G", "K", "Y", "nu", "G_xy")

log = logging.getLogger(__name__)


def aggregate(rows, axis, keys, axes):
    """Mean and standard error of ``keys`` over ``axis`` for every combination of the other
    swept ``axes``, over the points with status ok: list of dicts (``n`` = points averaged).
    (The groups are the swept axes' values only: a modulus not asked for is NaN in every row,
    and NaN never equals NaN.)"""
    axes = [a for a in axes if a != axis]
    groups = {}
    for r in rows:
        groups.setdefault(tuple(r[a] for a in axes), []).append(r)
    out = []
    for key, rs in groups.items():
        ok = [r for r in rs if r["status"] == "ok"]
        row = dict(zip(axes, key))
        row["n"] = len(ok)
        row["n_flagged"] = len(rs) - len(ok)
        for k in keys:
            v = np.array([r[k] for r in ok], dtype=float)
            row[k] = float(v.mean()) if len(v) else float("nan")
            row[f"{k}_se"] = float(v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1 else float("nan")
        out.append(row)
    return out


def format_table(rows, keys):
    """A plain-text table of ``rows`` (mean ± standard error where present)."""
    if not rows:
        return ""
    cols = [k for k in rows[0] if not k.endswith("_se")]
    head = " ".join(f"{c:>12}" for c in cols)
    lines = [head, "-" * len(head)]
    for r in rows:
        cells = []
        for c in cols:
            v = r[c]
            if c in keys and np.isfinite(r.get(f"{c}_se", np.nan)):
                cells.append(f"{v:.4f}±{r[c + '_se']:.4f}".rjust(12))
            elif isinstance(v, float):
                cells.append(f"{v:12.6g}")
            else:
                cells.append(f"{v!s:>12}")
        lines.append(" ".join(cells))
    return "\n".join(lines)


def summarize(scene, path):
    """Write the CSV (and the aggregate CSV, the plot when asked); returns their paths and the
    aggregate table as text."""
    rows = summary_rows(scene, path)
    stem = os.path.splitext(path)[0]
    csv_path = scene.path(scene.output["csv"]) if scene.output["csv"] else stem + ".csv"
    out = {"csv": write_csv(rows, csv_path)}
    keys = [k for k in MODULI_KEYS if k in scene.compute["components"]] or list(MODULI_KEYS)
    if scene.output["aggregate"]:
        agg = aggregate(rows, scene.output["aggregate"], keys, scene.axes)
        out["aggregate_csv"] = write_csv(agg, stem + f".by_{scene.output['aggregate']}.csv")
        out["table"] = format_table(agg, keys)
    plot = scene.output["plot"]
    if plot:
        png = scene.path(plot) if isinstance(plot, str) else stem + ".png"
        out["plot"] = plot_sweep(scene, rows, png, keys)
    return out


def plot_sweep(scene, rows, png, keys):
    """Every requested modulus against the first swept axis, one line per combination of the
    others (mean ± standard error over the aggregated axis); None without matplotlib."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        log.warning("the sweep plot needs matplotlib: pip install 'polymech[plot]'")
        return None
    agg_axis = scene.output["aggregate"]
    axes = [a for a in scene.axes if a != agg_axis]
    data = aggregate(rows, agg_axis, keys, scene.axes) if agg_axis else [dict(r) for r in rows]
    if not axes:
        return None
    x = axes[0]
    others = axes[1:]
    fig, axs = plt.subplots(1, len(keys), figsize=(4 * len(keys), 3.4), squeeze=False)
    combos = sorted({tuple(r[o] for o in others) for r in data})
    for ax, k in zip(axs[0], keys):
        for combo in combos:
            rs = sorted((r for r in data if tuple(r[o] for o in others) == combo and
                         (r.get("status", "ok") == "ok")), key=lambda r: r[x])
            if not rs:
                continue
            xs = [r[x] for r in rs]
            ys = [r[k] for r in rs]
            err = [r.get(f"{k}_se", 0.0) for r in rs]
            label = ", ".join(f"{o}={v:g}" for o, v in zip(others, combo)) or None
            ax.errorbar(xs, ys, yerr=np.nan_to_num(err), marker="o", ms=3, capsize=2,
                        label=label)
        ax.set_xlabel(x)
        ax.set_ylabel(k)
        ax.grid(alpha=0.3)
    if others:
        axs[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)
    return png


def summary_rows(scene, path):
    """One dict per point of a complete results file: axes, status, moduli, diagnostics."""
    import h5py

    rows = []
    with h5py.File(path, "r") as f:
        for k in sorted(f["points"], key=int):
            g = f["points"][k]
            row = {"index": int(k), **json.loads(g.attrs["values"])}
            st = g["state"].attrs
            row["status"] = st.get("status", "")
            for name in ("affine", "relaxed"):
                grp = f"moduli/{name}"
                for m in MODULI_KEYS:
                    key = m if name == "relaxed" else f"{m}_aff"
                    row[key] = float(g[grp].attrs[m]) if grp in g and m in g[grp].attrs \
                        else float("nan")
            row.update(energy=float(st.get("energy", np.nan)),
                       max_force=float(st.get("max_force", np.nan)),
                       n_t1=int(st.get("n_t1", 0)), n_t2=int(st.get("n_t2", 0)),
                       seconds=float(g.attrs.get("seconds", np.nan)))
            rows.append(row)
    return rows


def write_csv(rows, path):
    """The summary table as CSV (atomically)."""
    if not rows:
        return None
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    return path
