"""Calibration files (DCM, CDFX): written, read back, applied with ``--calibration``.

Independent references: dcmreader (a DCM parser from the registry) reads the files written
here; the design's own parameter vector and labels (matrix groups rebuilt from the labels
in this file, not by the module's layout); bit patterns compared with :meth:`float.hex`;
calibrated runs compared with runs of a design whose parameter vector is changed here with
numpy and :func:`dataclasses.replace` and handed to the same command in place of the design.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import logging
import re
from pathlib import Path

import numpy as np
import pytest

import throttlelab.controllers as controllers
from throttlelab.calibration import (
    CalibrationError,
    CalibrationFileError,
    apply_calibration,
    constants,
    load_calibration,
    read_calibration,
    write_calibration,
)
from throttlelab.calibration.cdfx import parse_cdfx
from throttlelab.calibration.dcm import parse_dcm
from throttlelab.calibration.files import read_entries
from throttlelab.calibration.names import group_of
from throttlelab.cli import main
from throttlelab.controllers import REGISTRY, design
from throttlelab.params import default_params

P0 = default_params()
#: one of each structure: proportional, small LTI, 4-state LTI, 6-state observer, sliding mode
SOME = ("p", "pi", "dpi", "obs1-lsf-i", "smc-boundary", "open-loop")


def _design(cid: str):
    return design(cid, P0, settling_time_s=REGISTRY[cid].default_settling_time_s)


def call(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as exc:
            rc = exc.code
        except Exception as exc:  # noqa: BLE001 - a traceback is a failure of the CLI
            pytest.fail(f"main({argv}) raised {exc!r}")
    return rc, out.getvalue(), err.getvalue()


def _hex(values) -> list[str]:
    return [float(v).hex() for v in values]


# --------------------------------------------------------------------------- dcmreader
def _dcmreader(path: Path):
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    from dcmReader.dcm_reader import DcmReader  # its import calls logging.basicConfig(DEBUG)

    root.handlers[:], root.level = handlers, level
    logging.disable(logging.CRITICAL)  # and it logs on the root logger
    try:
        reader = DcmReader()
        reader.read(str(path))
    finally:
        logging.disable(logging.NOTSET)
    return reader


@pytest.mark.parametrize("cid", SOME)
def test_dcmreader_reads_every_constant_bit_for_bit_with_its_unit(cid, tmp_path):
    d = _design(cid)
    consts = constants(d, P0)
    path = tmp_path / "cal.dcm"
    assert write_calibration(d, P0, path) == d.params.size
    reader = _dcmreader(path)
    by_name = {c.name: c for c in consts}
    seen: list[int] = []
    for par in reader._parameter_list:
        c = by_name[par.name]
        assert float(par.value).hex() == float(d.params[c.index]).hex(), par.name
        assert par.unit == c.unit and par.description == c.label
        seen.append(c.index)
    for blk in reader._block_parameter_list:
        # the group of the block, rebuilt here from the design's labels
        members = [
            k
            for k, lb in enumerate(d.param_names)
            if group_of(lb) != lb and re.sub(r"\W+", "_", group_of(lb)).upper() == blk.name
        ]
        values = [v for row in blk.values for v in row]
        assert _hex(values) == _hex(d.params[members]), blk.name
        labels = [d.param_names[k] for k in members]
        columns = {lb.split("[")[1].rstrip("]").split(",")[-1] for lb in labels}
        assert blk.x_dimension == len(columns) and len(blk.values) == blk.y_dimension
        units = {consts[k].unit for k in members}
        assert blk.unit == (units.pop() if len(units) == 1 else None)
        seen += members
    assert sorted(seen) == list(range(d.params.size))  # every constant once


# --------------------------------------------------------------------------- round trips
@pytest.mark.parametrize("cid", list(REGISTRY))
def test_dcm_cdfx_dcm_round_trip_to_the_last_bit(cid, tmp_path):
    d = _design(cid)
    write_calibration(d, P0, tmp_path / "a.dcm")
    d1 = load_calibration(d, P0, tmp_path / "a.dcm")
    assert _hex(d1.params) == _hex(d.params)
    write_calibration(d1, P0, tmp_path / "b.cdfx")
    values = read_calibration(tmp_path / "b.cdfx")
    assert list(values) == [c.name for c in constants(d)]
    assert _hex(values.values()) == _hex(d.params)
    d2 = load_calibration(d1, P0, tmp_path / "b.cdfx")
    write_calibration(d2, P0, tmp_path / "c.dcm")
    assert (tmp_path / "c.dcm").read_bytes() == (tmp_path / "a.dcm").read_bytes()
    # one scalar per constant (a tool's A2L of single values) reads back the same
    write_calibration(d2, P0, tmp_path / "d.cdfx", blocks=False)
    entries, _fmt = read_entries(tmp_path / "d.cdfx")
    assert [e.name for e in entries] == [c.name for c in constants(d)]
    assert _hex(load_calibration(d, P0, tmp_path / "d.cdfx").params) == _hex(d.params)


AWKWARD = (0.1 + 0.2, 1e-300, 5e-324, -0.0, 1 / 3, -2.2250738585072014e-308, 7.000000000000001)


@pytest.mark.parametrize("fmt", ["dcm", "cdfx"])
def test_awkward_doubles_come_back_exactly(fmt, tmp_path):
    d = _design("dpi")
    consts = constants(d, P0)
    values = {c.name: c.value for c in consts}
    gains = [c for c in consts if c.name.startswith(("A_", "C_"))]
    for c, v in zip(gains, AWKWARD, strict=False):
        values[c.name] = v
    cal = apply_calibration(d, P0, values)
    path = tmp_path / f"x.{fmt}"
    write_calibration(cal, P0, path)
    back = read_calibration(path)
    assert _hex(back[c.name] for c in consts) == _hex(values[c.name] for c in consts)


def test_cli_export_both_ways_and_back(tmp_path):
    a, b, c = tmp_path / "a.dcm", tmp_path / "sub" / "b.cdfx", tmp_path / "c.dcm"
    rc, out, err = call(["calibrate", "export", "obs-lsf-i", "--out", str(a), "--json"])
    assert rc == 0, err
    assert json.loads(out) == {
        "file": str(a),
        "format": "dcm",
        "constants": 46,
        "controller": "obs-lsf-i",
    }
    assert call(["calibrate", "export", "obs-lsf-i", "--calibration", str(a), "--out", str(b)])[
        :2
    ] == (0, f"wrote {b}\n")
    assert b.read_text(encoding="utf-8").startswith("<?xml")
    assert (
        call(["calibrate", "export", "obs-lsf-i", "--calibration", str(b), "--out", str(c)])[0] == 0
    )
    assert c.read_bytes() == a.read_bytes()
    # --format overrides the suffix; an unknown suffix without it is refused, nothing written
    x = tmp_path / "cal.xml"
    assert call(["calibrate", "export", "pi", "--format", "dcm", "--out", str(x)])[0] == 0
    assert x.read_text(encoding="utf-8").count("KONSERVIERUNG_FORMAT 2.0") == 1
    rc, _out, err = call(["calibrate", "export", "pi", "--out", str(tmp_path / "cal.txt")])
    assert rc == 2 and "--out" in err and not (tmp_path / "cal.txt").exists()


# --------------------------------------------------------------------------- hand-written
def _hand_dcm(d, k: float) -> str:
    """A DCM for the ``p`` controller written as a person would (any order, comments,
    other number spellings, the gain block without a description), gain ``k`` [V/rad]."""
    by = {c.name: c.value for c in constants(d, P0)}
    assert (by["V_MAX"], by["H"], by["N"], by["AW"]) == (12.0, 0.001, 0.0, -1.0)
    return f"""* hand-made calibration of the P controller
! another comment style

KONSERVIERUNG_FORMAT 2.0

FUNKTIONEN
  FKT tl_p "" "P controller"
END

FESTWERTEBLOCK D 3
* gains on ref, angle, current
   WERT {k!r}   {-k!r}
   WERT {by["D_CURRENT"]!r}
END
FESTWERT H
   EINHEIT_W "s"
   WERT 1e-3
END
FESTWERT V_MAX
   WERT 12
END
FESTWERT N
   WERT 0
END
FESTWERT AW
   WERT -1.0
END
FESTWERT U0
   WERT {by["U0"]!r}
END

FESTWERT DITHER_AMPLITUDE
   LANGNAME "dither amplitude [V]"
   WERT 0.0
END
FESTWERT DITHER_FREQUENCY
   WERT 0.0
END
"""


def _with_gain(d, k: float):
    """``d`` with its D row set to (k, -k, D_CURRENT), built here from the labels."""
    p = np.array(d.params)
    p[d.param_names.index("D[ref]")] = k
    p[d.param_names.index("D[angle]")] = -k
    return dataclasses.replace(d, params=p)


@contextlib.contextmanager
def _designed_as(changed):
    """Every ``design(...)`` of a command returns ``changed`` (a design built by the test)."""
    original = controllers.design
    controllers.design = lambda *args, **kw: changed
    try:
        yield
    finally:
        controllers.design = original


K = 6.5  # V/rad, the designed P gain is about 4.96 V/rad


def test_hand_written_dcm_reads_with_the_design_and_changes_the_gain(tmp_path):
    d = _design("p")
    path = tmp_path / "hand.dcm"
    path.write_text(_hand_dcm(d, K), encoding="utf-8")
    cal = load_calibration(d, P0, path)
    assert _hex(cal.params) == _hex(_with_gain(d, K).params)
    assert cal.record.extras["calibration"] == {
        "source": str(path),
        "changed": ["D_REF", "D_ANGLE"],
    }
    assert _hex(d.params) != _hex(cal.params)  # the design itself is left as it was
    # without the design the block's entries are named by their positions
    assert set(read_calibration(path)) >= {"D_0", "D_1", "D_2"}


@pytest.mark.parametrize("command", [
    ["simulate", "--controller", "p", "--seed", "3"],
    ["margins", "p"],
    ["montecarlo", "--controller", "p", "--n", "6", "--duration", "1.5"],
])  # fmt: skip
def test_calibrated_command_equals_the_command_on_the_changed_design(command, tmp_path):
    d = _design("p")
    path = tmp_path / "hand.dcm"
    path.write_text(_hand_dcm(d, K), encoding="utf-8")
    csv = command[0] == "simulate"
    out_a, out_b = tmp_path / "a.csv", tmp_path / "b.csv"
    extra_a = ["--out", str(out_a)] if csv else []
    extra_b = ["--out", str(out_b)] if csv else []
    rc, calibrated, err = call([*command, "--json", "--calibration", str(path), *extra_a])
    assert rc == 0, err
    with _designed_as(_with_gain(d, K)):
        rc, reference, err = call([*command, "--json", *extra_b])
    assert rc == 0, err
    assert calibrated == reference.replace(str(out_b), str(out_a))
    rc, designed, _err = call([*command, "--json"])
    assert rc == 0 and designed != calibrated  # the file's gain made a difference
    if csv:
        assert out_a.read_bytes() == out_b.read_bytes()


def test_codegen_writes_the_files_values(tmp_path):
    d = _design("p")
    path = tmp_path / "hand.dcm"
    path.write_text(_hand_dcm(d, K), encoding="utf-8")
    rc, out, err = call(
        ["codegen", "p", "--calibration", str(path), "--out", str(tmp_path / "c"), "--json"]
    )
    assert rc == 0, err
    assert json.loads(out)["gains"]["D[ref]"] == K
    source = (tmp_path / "c" / "tl_p.c").read_text(encoding="utf-8")
    assert re.search(r"#define TL_P_P_D_ANGLE\s+\(-6\.5\)", source)


# --------------------------------------------------------------------------- errors
def _edit(text: str, old: str, new: str) -> str:
    assert old in text
    return text.replace(old, new, 1)


def _bad_files(d) -> list[tuple[str, str, str]]:
    good = _hand_dcm(d, K)
    return [
        (
            "unknown",
            _edit(good, "FESTWERT H\n", "FESTWERT KP_EXTRA\n WERT 1.0\nEND\nFESTWERT H\n"),
            r"line \d+: KP_EXTRA: not a constant of controller 'p'",
        ),
        (
            "missing",
            _edit(good, 'FESTWERT H\n   EINHEIT_W "s"\n   WERT 1e-3\nEND\n', ""),
            r": H: missing; controller 'p' needs every one of its 10 constants",
        ),
        (
            "range",
            _edit(good, "WERT 12\n", "WERT 12.5\n"),
            r"line \d+: V_MAX: 12\.5 V is outside its range 0\.0 \.\. 12\.0",
        ),
        (
            "read-only",
            _edit(good, "WERT -1.0\n", "WERT 0.0\n"),
            r"line \d+: AW: is read-only \(structural\)",
        ),
        (
            "bad number",
            _edit(good, "WERT 12\n", "WERT 12,5\n"),
            r"line 20: FESTWERT V_MAX: '12,5' is not a number",
        ),
        (
            "bad line",
            _edit(good, "FESTWERT N\n", "FESTWERT N\n   GAIN 3\n"),
            r"line 23: FESTWERT N: unexpected 'GAIN 3'",
        ),
        (
            "no END",
            good.rstrip().removesuffix("END"),
            r"line \d+: FESTWERT DITHER_FREQUENCY has no END",
        ),
        (
            "block size",
            _edit(good, "FESTWERTEBLOCK D 3", "FESTWERTEBLOCK D 3 @ 2"),
            r"line 10: FESTWERTEBLOCK D: 3 values, 3 @ 2 needs 6",
        ),
        (
            "twice",
            good + "FESTWERT H\n   WERT 0.001\nEND\n",
            r"FESTWERT H: H is given twice \(also line 15\)",
        ),
        ("not dcm", "<MSRSW>", r"line 1: not well-formed XML"),
    ]


BAD = (
    "unknown",
    "missing",
    "range",
    "read-only",
    "bad number",
    "bad line",
    "no END",
    "block size",
    "twice",
    "not dcm",
)


@pytest.mark.parametrize("label", BAD)
def test_a_bad_calibration_is_one_line_naming_it_and_writes_nothing(label, tmp_path):
    d = _design("p")
    cases = {case[0]: case for case in _bad_files(d)}
    assert tuple(cases) == BAD
    _label, text, pattern = cases[label]
    path = tmp_path / "bad.dcm"
    path.write_text(text, encoding="utf-8")
    for argv, out in (
        (["simulate", "--controller", "p", "--out"], tmp_path / "run.csv"),
        (["calibrate", "export", "p", "--out"], tmp_path / "new" / "cal.cdfx"),
    ):
        rc, stdout, err = call([*argv, str(out), "--calibration", str(path)])
        assert rc == 2, label
        assert stdout == "" and err.count("\n") == 1, err
        assert err.startswith(f"throttlelab: error: --calibration: {path}: "), err
        assert re.search(pattern, err), (label, err)
        assert not out.exists() and not (tmp_path / "new").exists()


def test_missing_file_and_wrong_block_shape(tmp_path):
    rc, _out, err = call(["margins", "p", "--calibration", str(tmp_path / "none.dcm")])
    assert rc == 2 and "none.dcm: cannot read calibration file" in err
    d = _design("ipd")
    path = tmp_path / "a.dcm"
    write_calibration(d, P0, path)
    text = path.read_text(encoding="utf-8")
    start = text.index("FESTWERTEBLOCK A 2 @ 2")
    end = text.index("END", start)
    path.write_text(
        text[:start] + "FESTWERTEBLOCK A 4\n   WERT 1.0 0.0 0.0 0.625\n" + text[end:],
        encoding="utf-8",
    )
    with pytest.raises(
        CalibrationFileError,
        match=r"line \d+: FESTWERTEBLOCK A: a vector of 4, "
        r"but the A of controller 'ipd' is a 2 x 2 matrix",
    ):
        load_calibration(d, P0, path)


def test_apply_calibration_names_the_constant():
    d = _design("pi")
    values = {c.name: c.value for c in constants(d, P0)}
    with pytest.raises(CalibrationError, match="C_0: must be a finite number"):
        apply_calibration(d, P0, {**values, "C_0": float("nan")})
    with pytest.raises(CalibrationError, match="^D_CURRENT: missing"):
        apply_calibration(d, P0, {k: v for k, v in values.items() if k != "D_CURRENT"})
    with pytest.raises(CalibrationError, match="^XYZ: not a constant of controller 'pi'"):
        apply_calibration(d, P0, {**values, "XYZ": 1.0})
    same = apply_calibration(d, P0, {k: np.float64(v) for k, v in values.items()})
    assert _hex(same.params) == _hex(d.params) and same.record.extras["calibration"] == {
        "changed": []
    }


# --------------------------------------------------------------------------- the parsers
def test_dcm_parser_reads_sections_comments_and_split_rows():
    text = """* header
KONSERVIERUNG_FORMAT 2.0
MODULKOPF Projekt throttle
VARIANTENKODIERUNG
  KRITERIUM X
END
. dot comment
FESTWERTEBLOCK M 3 @ 2
   LANGNAME "M[0..1, a|b|c]"
   EINHEIT_W "V"
   WERT 1 2
   WERT 3 4 5
   WERT 6
END
"""
    (e,) = parse_dcm(text, "x.dcm")
    assert (e.name, e.shape, e.values, e.unit, e.long_name, e.line) == (
        "M",
        (2, 3),
        (1.0, 2.0, 3.0, 4.0, 5.0, 6.0),
        "V",
        "M[0..1, a|b|c]",
        8,
    )
    for bad, message in (
        ("FESTWERT X\nWERT 1\nEND\n", r"line 1: expected KONSERVIERUNG_FORMAT 2.0 first"),
        ("KONSERVIERUNG_FORMAT 1.0\n", r"line 1: KONSERVIERUNG_FORMAT 1.0: only DCM 2.0"),
        ("KONSERVIERUNG_FORMAT 2.0\nKENNLINIE K 4\n", r"line 2: KENNLINIE K: a curve"),
        ('KONSERVIERUNG_FORMAT 2.0\nFESTWERT X\n TEXT "a"\nEND\n', r"line 3: .* a text value"),
        ("KONSERVIERUNG_FORMAT 2.0\nFESTWERT X\n WERT inf\nEND\n", r"'inf' is not a number"),
        ("KONSERVIERUNG_FORMAT 2.0\nFESTWERT X\n VAR A=1\nEND\n", r"line 3: .*variant"),
        ("", r"no KONSERVIERUNG_FORMAT 2.0 line"),
    ):
        with pytest.raises(CalibrationFileError, match=message):
            parse_dcm(bad, "x.dcm")


def test_cdfx_parser_takes_namespaces_rows_and_refuses_entities_and_texts():
    doc = b"""<?xml version="1.0"?>
<c:MSRSW xmlns:c="urn:x"><c:SW-SYSTEMS><c:SW-SYSTEM><c:SW-INSTANCE-SPEC><c:SW-INSTANCE-TREE>
<c:SW-INSTANCE><c:SHORT-NAME>M</c:SHORT-NAME><c:LONG-NAME><c:L-4>M[0..1, 0..1]</c:L-4>
</c:LONG-NAME><c:CATEGORY>VAL_BLK</c:CATEGORY><c:SW-VALUE-CONT>
<c:SW-ARRAYSIZE><c:V>2</c:V><c:V>2</c:V></c:SW-ARRAYSIZE>
<c:SW-VALUES-PHYS><c:VG><c:V>1</c:V><c:V>2</c:V></c:VG><c:VG><c:V>3</c:V><c:V>4e0</c:V></c:VG>
</c:SW-VALUES-PHYS></c:SW-VALUE-CONT></c:SW-INSTANCE>
</c:SW-INSTANCE-TREE></c:SW-INSTANCE-SPEC></c:SW-SYSTEM></c:SW-SYSTEMS></c:MSRSW>"""
    (e,) = parse_cdfx(doc, "x.cdfx")
    assert (e.name, e.shape, e.values, e.long_name, e.line) == (
        "M",
        (2, 2),
        (1.0, 2.0, 3.0, 4.0),
        "M[0..1, 0..1]",
        3,
    )
    bomb = b'<?xml version="1.0"?><!DOCTYPE MSRSW [<!ENTITY a "aaaa">]><MSRSW>&a;</MSRSW>'
    with pytest.raises(CalibrationFileError, match="line 1: entity declaration 'a' refused"):
        parse_cdfx(bomb, "x.cdfx")
    text = doc.replace(b"<c:V>3</c:V>", b"<c:VT>three</c:VT>")
    with pytest.raises(CalibrationFileError, match=r"line 6: VAL_BLK M: a text value"):
        parse_cdfx(text, "x.cdfx")
    with pytest.raises(CalibrationFileError, match=r"line 1: root element FOO"):
        parse_cdfx(b"<FOO/>", "x.cdfx")
    with pytest.raises(CalibrationFileError, match=r"x.cdfx: line 2: not well-formed XML"):
        parse_cdfx(b"<MSRSW>\n<A></B></MSRSW>", "x.cdfx")


def test_a_tool_style_file_of_scalars_and_a_latin1_dcm_are_read(tmp_path):
    d = _design("pi")
    lines = ["KONSERVIERUNG_FORMAT 2.0"]
    for c in constants(d, P0):
        lines += [
            f"FESTWERT {c.name}",
            f'  LANGNAME "{c.label} \xb0"',
            f"  WERT {c.value!r}",
            "END",
        ]
    path = tmp_path / "tool.dcm"
    path.write_bytes("\r\n".join(lines).encode("latin-1"))
    entries, fmt = read_entries(path)
    assert fmt == "dcm" and entries[0].long_name.endswith("\xb0")
    assert _hex(load_calibration(d, P0, path).params) == _hex(d.params)
