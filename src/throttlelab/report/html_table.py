"""The HTML pieces of the comparison page that need no plotting: the definitions shown on
hover over the table's headers, the table with its sort keys, and the inline sort script.

``sortTable(tableId, column, ascending)`` (JavaScript, on the page) sorts the rows of
``#comparison-table`` by the ``data-value`` of the cells (numbers numerically, ``Infinity``
included; empty values, not applicable, last) and returns the row ids in the new order, so a
browser test can drive it; clicking a header calls it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection, Sequence
from html import escape
from typing import Any

__all__ = ["DEFINITIONS", "SORT_JS", "format_cell", "sort_value", "table_html"]

#: what each column measures (the hover text of the table's headers)
DEFINITIONS = {
    "controller": "controller id of the registry (links to its section)",
    "placement": "full: every closed-loop pole placed; partial: the structure fixes some",
    "model_order": "order of the plant model the design needs",
    "n_tunables": "number of tuning parameters of the design",
    "settling_spec_s": "settling-time specification of the design [s]",
    "lin_settling_s": "5 % settling time of a 0.1 rad step on the linear plant [s]",
    "lin_overshoot_pct": "overshoot of the linear 0.1 rad step [% of the step]",
    "nl_settling_s": "5 % settling time of the design step 0.2 -> 1.3 rad on the nonlinear "
    "plant [s] (the speed of the overview)",
    "nl_overshoot_pct": "overshoot of the nonlinear design step [% of the step]",
    "nl_sse_mrad": "steady-state error at the end of the nonlinear design step [mrad]",
    "nl_max_ideal_mrad": "largest difference from the ideal response (n-fold pole at Ts) [mrad]",
    "nl_rms_ideal_mrad": "RMS difference from the ideal response [mrad]",
    "nl_peak_V": "largest motor voltage of the nonlinear design step [V]",
    "nl_saturation_ms": "time the voltage spends at the supply limit [ms]",
    "lc_mrad": "limit-cycle amplitude on the worn valve, no added dither [mrad]",
    "lc_dither_mrad": "limit-cycle amplitude on the worn valve with 1 V, 100 Hz dither [mrad]",
    "tolerated_sigma": "largest relative Monte Carlo parameter spread at which every run "
    "still settles in time (robustness of the overview)",
    "mc_pass_fraction": "fraction of Monte Carlo runs passing at the reporting sigma",
    "spring_error_mrad": "angle error left after the return spring fails at 1.5 s [mrad]",
    "spring_recovery_s": "time to return within the band after the spring failure [s]",
    "disturbance_peak_mrad": "largest deviation after a 0.2 N m load-torque step [mrad]",
    "dist_sensitivity_dB": "peak of |angle / disturbance torque| over frequency [dB rad/N m]",
    "gain_margin_dB": "factor on the loop gain before instability [dB] (guide: 6 dB)",
    "gain_margin_low_dB": "factor below 1 on the loop gain before instability [dB]",
    "phase_margin_deg": "phase lag at the crossover before instability [deg] (guide: 45 deg)",
    "delay_margin_s": "extra loop delay before instability [s]",
    "delay_margin_samples": "extra loop delay before instability [whole samples]",
    "modulus_margin": "smallest distance of the loop's Nyquist curve from -1",
    "margin_method": "how the margins were found: closed-loop eigenvalues or simulation",
    "drive_rms_mrad": "RMS tracking error on the seeded 1200 s drive cycle [mrad]",
}

#: the sort of the table: sortTable(tableId, column, ascending); numbers by data-value
SORT_JS = """
function sortTable(tableId, col, ascending) {
  var table = document.getElementById(tableId), body = table.tBodies[0];
  var rows = Array.prototype.slice.call(body.rows);
  function key(row) {
    var cell = row.cells[col], v = cell.getAttribute('data-value');
    if (v === null || v === '') { return null; }
    var x = parseFloat(v);
    return isNaN(x) ? v.toLowerCase() : x;
  }
  rows.sort(function (a, b) {
    var x = key(a), y = key(b);
    if (x === null) { return y === null ? 0 : 1; }
    if (y === null) { return -1; }
    var c = (typeof x === typeof y) ? (x < y ? -1 : x > y ? 1 : 0)
                                    : (typeof x === 'number' ? -1 : 1);
    return ascending ? c : -c;
  });
  rows.forEach(function (r) { body.appendChild(r); });
  var ths = table.tHead.rows[0].cells;
  for (var k = 0; k < ths.length; k++) { ths[k].removeAttribute('aria-sort'); }
  ths[col].setAttribute('aria-sort', ascending ? 'ascending' : 'descending');
  return rows.map(function (r) { return r.id; });
}
function openSection() {
  var el = document.getElementById(location.hash.slice(1));
  if (el && el.tagName === 'DETAILS') { el.open = true; }
}
document.addEventListener('DOMContentLoaded', function () {
  document.querySelectorAll('table.sortable th').forEach(function (th, k) {
    th.addEventListener('click', function () {
      sortTable(th.closest('table').id, k, th.getAttribute('aria-sort') !== 'ascending');
    });
  });
  openSection();
});
window.addEventListener('hashchange', openSection);
"""


def format_cell(value: Any, key: str = "", *, never: Collection[str] = ()) -> str:
    """The shown text of a table cell: 4 significant digits, ``n/a`` for None/nan,
    ``never`` for an infinite value of a key in ``never`` (settling times), ``yes``/``no``
    for flags."""
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if math.isnan(value):
            return "n/a"
        if math.isinf(value):
            return "never" if key in never else ("inf" if value > 0 else "-inf")
        return f"{value:.4g}"
    return str(value)


def sort_value(value: Any) -> str:
    """The sort key of a cell: ``repr`` of a float, ``Infinity``, or empty for ``nan``."""
    if isinstance(value, float):
        if math.isnan(value):
            return ""
        return {math.inf: "Infinity", -math.inf: "-Infinity"}.get(value, repr(value))
    return str(value)


def table_html(
    rows: Sequence[dict[str, Any]],
    columns: Sequence[tuple[str, str, str]],
    fmt: Callable[[Any, str], str],
) -> str:
    """The comparison table: headers with units and definitions (``title``), rows with ids
    ``row-<controller>``, the controller cell linking to its section, sort keys in
    ``data-value``; ``fmt(value, key)`` gives the shown text."""
    head = "".join(
        f'<th title="{escape(DEFINITIONS.get(k, ""))}" data-key="{k}">{escape(h)}</th>'
        for k, h, _u in columns
    )
    body = []
    for r in rows:
        cid = escape(str(r["controller"]))
        cells = [f'<td data-value="{cid}"><a href="#{cid}">{cid}</a></td>']
        cells += [
            f'<td data-value="{escape(sort_value(r[k]))}">{escape(fmt(r[k], k))}</td>'
            for k, _h, _u in columns[1:]
        ]
        body.append(f'<tr id="row-{cid}">' + "".join(cells) + "</tr>")
    return (
        f'<table id="comparison-table" class="sortable"><thead><tr>{head}</tr></thead>'
        f"<tbody>{''.join(body)}</tbody></table>"
    )
