"""BokehJS in the studio page: a plot's ``<style>`` elements rewritten only when they change.

Measured in Chromium (issue 29, ``benchmarks/bench_studio_browser.py``; the trace of a
slider move): after the step's data change, each plot shown repaints in its own animation
frame callback, and BokehJS (3.9) writes the text of every renderer's position stylesheet
on every paint, the same text as before (``RendererView.update_position``:
``InlineStyleSheet.replace``, a ``<style>`` element's ``textContent`` set). Each write
invalidates the styles of the plot's shadow tree, and the next visual property read (every
one consults ``getComputedStyle``, bokeh/bokeh#15286) recomputes them: a repaint of one of
the studio's figures took 19-30 ms, of it 15-28 ms of forced style recalculations, and the
frame after a slider move 150-200 ms for the three step plots (the ``frame_done`` of the
benchmark). A ``<style>`` whose text is unchanged is left alone here: the same CSS, the
same rendering, without the recalculations (the same repaint: 1.2-5 ms).

:func:`install` adds the script to a page's document, run once when BokehJS says the
document is ready; the script sets ``window.__tl_style_writes`` (``installed`` false where
this BokehJS has no ``InlineStyleSheet._update``, which then keeps its own behaviour).
"""

from __future__ import annotations

from typing import Any

__all__ = ["SCRIPT", "install"]

#: the page script: wrap ``core/dom``'s ``InlineStyleSheet._update`` once per page
SCRIPT = """
if (window.__tl_style_writes === undefined) {
  let proto = null;
  try {
    const dom = Bokeh.require("core/dom");
    proto = dom.InlineStyleSheet != null ? dom.InlineStyleSheet.prototype : null;
  } catch (err) {
    proto = null;
  }
  const installed = proto != null && typeof proto._update === "function";
  if (installed) {
    const update = proto._update;
    proto._update = function (css) {
      if (this.el.textContent !== css) {  // an unchanged sheet: no style invalidation
        update.call(this, css);
      }
    };
  }
  window.__tl_style_writes = {installed: installed, bokeh: Bokeh.version};
}
"""


def install(doc: Any) -> None:
    """Run :data:`SCRIPT` in the browser when Bokeh's ``document_ready`` fires for ``doc``
    (a Bokeh ``Document``; None, as outside a served page, does nothing)."""
    if doc is None:
        return
    from bokeh.models import CustomJS

    doc.js_on_event("document_ready", CustomJS(code=SCRIPT))
