"""Property test: every valid measurement file loads to exactly the values written.

Random valid records (any length from the fit minimum up, strictly increasing but
otherwise arbitrary sample instants, angles anywhere in the physical range including its
ends, with or without a current column) are written here, independently of
:func:`write_measurement`, as CSV text with the columns in a random order, extra columns,
comment lines, ``key = value`` metadata, blank lines, padding around values, a
byte-order mark or CRLF line ends, and as Parquet files with the columns in a random
order. :func:`load_measurement` must return the written arrays bit for bit.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa  # a test dependency (the README's test command installs it)
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from throttlelab.identify.measurements import ANGLE_RANGE_RAD, MIN_SAMPLES, load_measurement

_SETTINGS = settings(
    max_examples=300,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
# metadata keys: one word; Parquet keys starting 'pandas' or 'ARROW' belong to the writers
_META_KEY = st.text("abcdefghijklmnopqrstuvwxyz_0123456789", min_size=1, max_size=12).filter(
    lambda k: not k.startswith("pandas")
)
# metadata values: printable text without '#' or ',' is kept verbatim (leading/trailing
# blanks are stripped by the format, so none are drawn)
_META_VALUE = st.text(
    st.characters(codec="utf-8", categories=("L", "N", "P", "S"), exclude_characters="#,"),
    max_size=20,
).map(str.strip)


@st.composite
def records(draw: st.DrawFn) -> dict[str, np.ndarray]:
    """Columns of a valid measurement: time_s, voltage_V, angle_rad and maybe current_A."""
    n = draw(st.integers(min_value=MIN_SAMPLES, max_value=400))
    rng = np.random.default_rng(draw(st.integers(min_value=0, max_value=2**32 - 1)))
    t0 = draw(st.floats(min_value=-10.0, max_value=1000.0))
    # sample steps from 10 us to 100 ms, nonuniform: far above one ulp of |t| <= 1050 s
    dt = 10.0 ** rng.uniform(-5.0, -1.0, n - 1)
    cols = {"time_s": t0 + np.concatenate([[0.0], np.cumsum(dt)])}
    lo, hi = ANGLE_RANGE_RAD
    angle = rng.uniform(lo, hi, n)
    # the ends of the range and signed zeros are legal values and must come back as such
    special = np.array([lo, hi, 0.0, -0.0])
    pick = rng.random(n) < 0.1
    angle[pick] = rng.choice(special, int(pick.sum()))
    cols["voltage_V"] = rng.uniform(-14.0, 14.0, n) * 10.0 ** rng.integers(-6, 1, n)
    cols["angle_rad"] = angle
    if draw(st.booleans()):
        cols["current_A"] = rng.normal(0.0, 3.0, n)
    return cols


def _format(x: float, style: str) -> str:
    """``x`` as text that parses back to the same float (shortest repr or 17 digits)."""
    return repr(float(x)) if style == "repr" else f"{x:.17e}"


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory):
    """One folder whose files every example overwrites."""
    return tmp_path_factory.mktemp("measurements_property")


def _check(m, cols: dict[str, np.ndarray], meta: dict[str, str] | None = None) -> None:
    assert m.n_samples == cols["time_s"].size
    for c in ("time_s", "voltage_V", "angle_rad"):
        np.testing.assert_array_equal(getattr(m, c), cols[c], strict=True)
        # bit for bit, signed zeros included
        assert np.array_equal(np.signbit(getattr(m, c)), np.signbit(cols[c]))
    if "current_A" in cols:
        assert m.has_current
        np.testing.assert_array_equal(m.current_A, cols["current_A"], strict=True)
    else:
        assert m.current_A is None and not m.has_current
    if meta is not None:
        assert dict(m.meta) == meta


@_SETTINGS
@given(
    cols=records(),
    data=st.data(),
    style=st.sampled_from(["repr", "exp"]),
    newline=st.sampled_from(["\n", "\r\n"]),
    bom=st.booleans(),
)
def test_random_csv_files_load_exactly(cols, data, style, newline, bom, folder) -> None:
    names = list(cols)
    extra = data.draw(st.lists(st.sampled_from(["note", "step", "temp_K"]), unique=True))
    header = data.draw(st.permutations(names + extra))
    meta = data.draw(st.dictionaries(_META_KEY, _META_VALUE, max_size=4))
    pad = data.draw(st.sampled_from(["", " ", "  "]))
    n = cols["time_s"].size
    lines = [f"# {k} = {v}" for k, v in meta.items()]
    lines += ["# a free comment line, kept out of the data", ""]
    lines.append(",".join(f"{pad}{c}{pad}" for c in header))
    comment_at = set(data.draw(st.lists(st.integers(0, n - 1), max_size=3)))
    for k in range(n):
        if k in comment_at:
            lines += ["# a comment between data rows", ""]
        fields = [
            f"{pad}{_format(cols[c][k], style)}{pad}" if c in cols else "text, not a number"
            for c in header
        ]
        lines.append(",".join(f'"{f}"' if "," in f else f for f in fields))
    text = newline.join(lines) + newline
    path = folder / "m.csv"
    path.write_bytes(("\ufeff" if bom else "").encode() + text.encode("utf-8"))
    _check(load_measurement(path), cols, meta)


@_SETTINGS
@given(cols=records(), data=st.data(), suffix=st.sampled_from([".parquet", ".pq"]))
def test_random_parquet_files_load_exactly(cols, data, suffix, folder) -> None:
    order = data.draw(st.permutations(list(cols)))
    meta = data.draw(st.dictionaries(_META_KEY, _META_VALUE, max_size=4))
    table = pa.table({c: cols[c] for c in order})
    if data.draw(st.booleans()):  # an extra column is ignored
        table = table.append_column("note", pa.array(["x"] * table.num_rows))
    table = table.replace_schema_metadata(meta)
    path = folder / f"m{suffix}"
    pq.write_table(table, path)
    _check(load_measurement(path), cols, meta)
