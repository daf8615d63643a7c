"""The relaxation-spectrum view: log–log storage and loss moduli against ω (PNG).

Each curve pair is one :class:`~polymech.response.rheology.RheologyResult`; solid lines are the
storage modulus, dashed ones the loss, dots mark the crossovers G′ = G″. Needs matplotlib
(the ``plot`` extra); it draws off-screen (Agg).
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError


def plot_spectrum(results, path, name="G", labels=None, title=None, ax=None):
    """Draw M′(ω) and M″(ω) of modulus ``name`` for one or several results.

    Parameters
    ----------
    results : RheologyResult or sequence of them
    path : str or Path or None
        PNG to write (None: only draw into ``ax``).
    name : str
        ``G``, ``K``, ``Y``, ``G_xy`` (``nu`` is no modulus: its loss may be negative).
    labels : sequence of str, optional
    title : str, optional
    ax : matplotlib Axes, optional

    Returns
    -------
    The matplotlib Axes.
    """
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
    except ImportError:  # pragma: no cover - the plot extra
        raise ParameterError("plotting needs matplotlib (pip install 'polymech[plot]')") \
            from None
    if name not in ("G", "K", "Y", "G_xy"):
        raise ParameterError(f"plot_spectrum draws G, K, Y or G_xy (got {name!r})")
    if not isinstance(results, (list, tuple)):
        results = [results]
    labels = list(labels) if labels is not None else [None] * len(results)
    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(6.4, 4.6))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (res, lab) in enumerate(zip(results, labels)):
        c = colors[i % len(colors)]
        om = np.asarray(res.omega)
        order = np.argsort(om)
        sto = np.asarray(res.storage[name])[order]
        los = np.asarray(res.loss[name])[order]
        om = om[order]
        if res.reduced is not None and len(om) > 1 and np.isfinite(sto).all():
            # the reduced model draws smooth curves between the requested frequencies
            from .rheology import complex_moduli

            om = np.logspace(np.log10(om[0]), np.log10(om[-1]), 400)
            z = complex_moduli(res.reduced.stiffness(om))[name]
            sto, los = z.real, z.imag
        pos = sto > 0
        ax.loglog(om[pos], sto[pos], "-", color=c, label=(f"{lab}: " if lab else "") + f"{name}′")
        ax.loglog(om[los > 0], los[los > 0], "--", color=c,
                  label=(f"{lab}: " if lab else "") + f"{name}″")
        for w in res.crossover(name):
            val = np.interp(np.log(w), np.log(om), np.log(np.maximum(sto, 1e-300)))
            ax.plot([w], [np.exp(val)], "o", color=c, ms=5)
    ax.set_xlabel("ω  [K A0 / ζ]")
    ax.set_ylabel(f"{name}′ (solid), {name}″ (dashed)  [K A0]")
    if title:
        ax.set_title(title)
    ax.legend(fontsize=7, ncol=2)
    ax.grid(True, which="major", alpha=0.3)
    if own and path is not None:
        ax.figure.tight_layout()
        ax.figure.savefig(path, dpi=120)
        plt.close(ax.figure)
    return ax
