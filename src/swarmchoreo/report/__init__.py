"""Visualisation: static PNG previews (matplotlib).

``import swarmchoreo.report`` is cheap: matplotlib is imported only when a figure is drawn.

- :func:`preview_primitive` -- two-panel PNG of one motion primitive (paper Fig. 2 / Fig. 3 style).
- :func:`preview_show` -- one ``NN-<name>.png`` preview per primitive of a show.
"""

from __future__ import annotations

from swarmchoreo.report.preview import preview_primitive, preview_show

__all__ = ["preview_primitive", "preview_show"]
