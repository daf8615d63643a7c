"""Figures (matplotlib, the optional ``plot`` extra): the seed paper's Fig. 3(d–f), 4 and 5
with simulation dots on the mean-field lines (:mod:`polymech.plot.seed`)."""

from .seed import (compatible_meshes, constrained_range, fig3, fig3_data, fig4, fig4_data,
                   fig5, fig5_data)

__all__ = ["fig3", "fig3_data", "fig4", "fig4_data", "fig5", "fig5_data",
           "compatible_meshes", "constrained_range"]
