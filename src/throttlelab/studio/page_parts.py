"""What the studio page's mixins use of the page, declared once for the type checker.

:class:`~.app.Studio` is assembled from mixins (:class:`~.display.ResultsView`,
:class:`~.pole_panel.PoleViews`, :class:`~.downloads.ExportActions`), each a concept of the
page in a module of its own. They share the page's state, engine, figures and widgets,
which ``Studio.__init__`` makes, and call a few of each other's methods.
:class:`PageParts` names those with their types. It holds annotations only, so at run time
it adds nothing: every attribute is still the one the page sets, and every method is
still found on the mixin that defines it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import panel as pn

    from .engine import Engine
    from .state import StudioState
    from .valve import ValvePanel

__all__ = ["PageParts"]


class PageParts:
    """The page's parts its mixins read and write (made by :class:`~.app.Studio`)."""

    # the page's state and its compute engine
    state: StudioState
    engine: Engine
    #: the Bokeh figures by name (:func:`~.views.figures`)
    figs: dict[str, Any]
    #: the recorded times of the last change's stages [ms]
    timings: dict[str, float]
    valve: ValvePanel

    # panes of text (HTML) beside the plots
    measures: pn.pane.HTML
    scenario_measures: pn.pane.HTML
    timing: pn.pane.HTML
    pins_text: pn.pane.HTML
    stale_banner: pn.pane.HTML
    robust_banner: pn.pane.HTML
    poles_banner: pn.pane.HTML
    cli: pn.pane.HTML
    envelope_text: pn.pane.HTML
    tolerated_text: pn.pane.HTML
    margins: pn.pane.HTML
    report_text: pn.pane.HTML
    #: the messages under the fields and the Monte Carlo settings that refused a value
    field_errors: dict[str, pn.pane.HTML]
    mc_errors: dict[str, pn.pane.HTML]

    # layouts and widgets
    pins_list: pn.Column
    design_views: pn.Column
    robust_views: pn.Column
    pole_views: pn.Column
    cli_card: pn.Card
    export_report: pn.widgets.FileDownload
    #: the design whose fields the sliders show (None: show them again)
    _sliders_shown: tuple[Any, ...] | None

    # methods one mixin calls on another (or on the page)
    _note_change: Callable[..., None]
    _refresh_all: Callable[[], None]
    _sync_sliders: Callable[..., None]
    _show_poles: Callable[[], None]
    _show_nyquist: Callable[[Any], None]
    _show_pin_views: Callable[[], None]
    _pin_results_arrived: Callable[[], None]
    _on_unpin: Callable[[int], None]
