"""The rig comparison as pages and PNGs: one controller's, and a campaign's (chapter-5 view).

:func:`write_comparison` writes one :class:`~throttlelab.rig.compare.RigComparison` as
``<stem>.png`` (two panels like the thesis: experimental and simulated response; difference
between the desired and the closed-loop response) and a self-contained ``<stem>.html``.
:func:`write_campaign` writes every controller's comparison: ``rig_comparison.csv``,
``rig_comparison.md``, ``rig_overlay.png``, ``index.html`` and each controller's page.

A package rather than one module so that the layers stay apart (tests/test_layers.py):
:mod:`~throttlelab.rig.page.text` builds the HTML, CSV and Markdown without plotting,
:mod:`~throttlelab.rig.page.plots` draws the figures (matplotlib, imported on use) and
writes the files; this facade re-exports the two writers.
"""

from __future__ import annotations

from .plots import write_campaign, write_comparison

__all__ = ["write_campaign", "write_comparison"]
