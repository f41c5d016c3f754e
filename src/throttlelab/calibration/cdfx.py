"""ASAM CDF 2.0 (CDFX): calibration values as XML, and back.

Written with :mod:`xml.etree.ElementTree`, read with :mod:`xml.parsers.expat` (for the
line numbers of the messages); standard library only. This module knows the format only;
which constants go in and how a block's entries are named is
:mod:`throttlelab.calibration.files`.

Written::

    <MSRSW>
      <SHORT-NAME>tl_pi</SHORT-NAME>
      <CATEGORY>CDF20</CATEGORY>
      <SW-SYSTEMS><SW-SYSTEM>
        <SHORT-NAME>tl_pi</SHORT-NAME>
        <SW-INSTANCE-SPEC><SW-INSTANCE-TREE>
          <SHORT-NAME>tl_pi</SHORT-NAME>
          <CATEGORY>NO_VCD</CATEGORY>
          <SW-INSTANCE>                          one per scalar or block
            <SHORT-NAME>V_MAX</SHORT-NAME>
            <LONG-NAME>v_max [V]</LONG-NAME>
            <CATEGORY>VALUE</CATEGORY>           VAL_BLK for a vector or matrix
            <SW-FEATURE-REF>tl_pi</SW-FEATURE-REF>
            <SW-VALUE-CONT>
              <UNIT-DISPLAY-NAME>V</UNIT-DISPLAY-NAME>
              <SW-ARRAYSIZE><V>nx</V><V>ny</V></SW-ARRAYSIZE>   blocks only
              <SW-VALUES-PHYS><V>12.0</V></SW-VALUES-PHYS>
            </SW-VALUE-CONT>
          </SW-INSTANCE>

A block's ``SW-ARRAYSIZE`` gives its sizes as DCM's ``nx @ ny`` does: the number of
columns first, then (for a matrix) the number of rows; its values follow row by row, a
matrix's in one ``VG`` per row. A block whose entries' units differ has no
``UNIT-DISPLAY-NAME``; each entry's unit is then an XML comment in its ``SW-VALUE-CONT``.
Values are written with :func:`repr` (exact to the last bit when read back).

Read: every ``SW-INSTANCE`` anywhere below the ``MSRSW`` root (namespace prefixes are
ignored), of category ``VALUE`` or ``VAL_BLK``, with its ``SW-VALUES-PHYS`` numbers (``V``,
also inside ``VG`` groups). Other categories (curves, maps, axes, texts), text values
(``VT``), a wrong count of values, a name given twice and entity declarations (a
document that could expand without bound) are refused with a
:class:`~throttlelab.calibration.dcm.CalibrationFileError` naming the file, the line and
the instance.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from xml.parsers import expat

from .dcm import CalibrationFileError, Entry, parse_number

__all__ = ["DOCTYPE", "format_cdfx", "parse_cdfx"]

#: The document type declaration of a CDF 2.0 file.
DOCTYPE = (
    '<!DOCTYPE MSRSW PUBLIC "-//ASAM//DTD CALIBRATION DATA FORMAT:V2.0.0:LAI:IAI:XML:'
    'CDF200.XSD//EN" "cdf_v2.0.0.sl.dtd">'
)
#: Categories of an instance a controller can have, and their shape class.
CATEGORIES = {"VALUE": "scalar", "BOOLEAN": "scalar", "VAL_BLK": "block"}


def _sub(parent: ET.Element, tag: str, text: str | None = None) -> ET.Element:
    el = ET.SubElement(parent, tag)
    if text is not None:
        el.text = text
    return el


def format_cdfx(entries: Iterable[Entry], *, system: str, comments: Sequence[str] = ()) -> str:
    """The CDF 2.0 XML text of ``entries``.

    Parameters
    ----------
    entries : iterable of Entry
        Scalars (``VALUE``) and blocks (``VAL_BLK``), written in this order.
    system : str, keyword-only
        Name of the system, the instance tree and the feature (the C module's name).
    comments : sequence of str, keyword-only
        XML comments written first inside the root (the header).

    Returns
    -------
    str
        The document (UTF-8 declaration, document type, two-space indentation).
    """
    root = ET.Element("MSRSW")
    for text in comments:
        root.append(ET.Comment(f" {text.replace('--', '- -')} "))
    _sub(root, "SHORT-NAME", system)
    _sub(root, "CATEGORY", "CDF20")
    sw_system = _sub(_sub(root, "SW-SYSTEMS"), "SW-SYSTEM")
    _sub(sw_system, "SHORT-NAME", system)
    tree = _sub(_sub(sw_system, "SW-INSTANCE-SPEC"), "SW-INSTANCE-TREE")
    _sub(tree, "SHORT-NAME", system)
    _sub(tree, "CATEGORY", "NO_VCD")
    for e in entries:
        inst = _sub(tree, "SW-INSTANCE")
        _sub(inst, "SHORT-NAME", e.name)
        if e.long_name:
            _sub(inst, "LONG-NAME", e.long_name)
        _sub(inst, "CATEGORY", "VAL_BLK" if e.is_block else "VALUE")
        _sub(inst, "SW-FEATURE-REF", system)
        cont = _sub(inst, "SW-VALUE-CONT")
        for note in e.notes:
            cont.append(ET.Comment(f" {note.replace('--', '- -')} "))
        if e.unit:
            _sub(cont, "UNIT-DISPLAY-NAME", e.unit)
        if e.is_block:
            sizes = _sub(cont, "SW-ARRAYSIZE")
            for n in reversed(e.shape):
                _sub(sizes, "V", str(n))
        phys = _sub(cont, "SW-VALUES-PHYS")
        if len(e.shape) == 2:
            width = e.shape[1]
            for k in range(0, len(e.values), width):
                group = _sub(phys, "VG")
                for v in e.values[k : k + width]:
                    _sub(group, "V", repr(float(v)))
        else:
            for v in e.values:
                _sub(phys, "V", repr(float(v)))
    ET.indent(root, space="  ")
    body = ET.tostring(root, encoding="unicode")
    return f'<?xml version="1.0" encoding="UTF-8"?>\n{DOCTYPE}\n{body}\n'


@dataclass
class _Node:
    """An element of the read document, with the line it starts on."""

    tag: str
    line: int
    children: list[_Node] = field(default_factory=list)
    parts: list[str] = field(default_factory=list)

    @property
    def text(self) -> str:
        return "".join(self.parts).strip()

    @property
    def full_text(self) -> str:
        """Its text and that of its descendants (a LONG-NAME's ``L-4`` parts)."""
        return " ".join(filter(None, [self.text, *(c.full_text for c in self.children)]))

    def find(self, tag: str) -> _Node | None:
        return next((c for c in self.children if c.tag == tag), None)

    def findall(self, tag: str) -> list[_Node]:
        return [c for c in self.children if c.tag == tag]

    def iter(self, tag: str) -> Iterable[_Node]:
        for c in self.children:
            if c.tag == tag:
                yield c
            yield from c.iter(tag)


def _parse_xml(data: bytes, source: str) -> _Node:
    parser = expat.ParserCreate()
    parser.buffer_text = True
    stack: list[_Node] = []
    roots: list[_Node] = []

    def start(tag: str, _attrs: dict[str, str]) -> None:
        node = _Node(tag.rpartition(":")[2], parser.CurrentLineNumber)
        (stack[-1].children if stack else roots).append(node)
        stack.append(node)

    def end(_tag: str) -> None:
        stack.pop()

    def chars(text: str) -> None:
        if stack:
            stack[-1].parts.append(text)

    def entity(name: str, *_args: object) -> None:
        line = parser.CurrentLineNumber
        raise CalibrationFileError(
            f"{source}: line {line}: entity declaration {name!r} refused (a CDFX file needs none)"
        )

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.CharacterDataHandler = chars
    parser.EntityDeclHandler = entity
    try:
        parser.Parse(data, True)
    except expat.ExpatError as exc:
        raise CalibrationFileError(
            f"{source}: line {exc.lineno}: not well-formed XML ({expat.ErrorString(exc.code)})"
        ) from None
    return roots[0]


def parse_cdfx(data: bytes, source: str = "CDFX") -> list[Entry]:
    """The ``VALUE`` and ``VAL_BLK`` instances of a CDF 2.0 document, in document order.

    Parameters
    ----------
    data : bytes
        The file's content (its encoding as its XML declaration says).
    source : str
        The file's name, for the messages.

    Returns
    -------
    list of Entry
        With ``kind`` (the category), ``line``, ``long_name`` and ``unit`` from the file.

    Raises
    ------
    CalibrationFileError
        Not well-formed XML, a root other than ``MSRSW``, an instance without a name, of
        another category or without numbers, a wrong count of values, a name given twice;
        the message names the line.
    """
    root = _parse_xml(data, source)
    if root.tag != "MSRSW":
        raise CalibrationFileError(
            f"{source}: line {root.line}: root element {root.tag}, a CDFX file has MSRSW"
        )
    entries: list[Entry] = []
    seen: dict[str, int] = {}
    for inst in root.iter("SW-INSTANCE"):
        where = f"{source}: line {inst.line}"
        name_node = inst.find("SHORT-NAME")
        name = name_node.text if name_node is not None else ""
        if not name:
            raise CalibrationFileError(f"{where}: SW-INSTANCE without a SHORT-NAME")
        category_node = inst.find("CATEGORY")
        category = category_node.text if category_node is not None else "VALUE"
        what = f"{category} {name}"
        if category not in CATEGORIES:
            raise CalibrationFileError(
                f"{where}: {what}: category {category}; a controller's "
                "constants are numbers (VALUE, VAL_BLK)"
            )
        if name in seen:
            raise CalibrationFileError(
                f"{where}: {what}: {name} is given twice (also line {seen[name]})"
            )
        seen[name] = inst.line
        cont = inst.find("SW-VALUE-CONT")
        phys = cont.find("SW-VALUES-PHYS") if cont is not None else None
        if phys is None:
            raise CalibrationFileError(f"{where}: {what}: no SW-VALUE-CONT/SW-VALUES-PHYS")
        values: list[float] = []
        for node in phys.iter("VT"):
            raise CalibrationFileError(
                f"{source}: line {node.line}: {what}: a text value "
                f"({node.text!r}); a controller's constants are "
                "numbers"
            )
        for node in phys.iter("V"):
            number = parse_number(node.text)
            if number is None:
                raise CalibrationFileError(
                    f"{source}: line {node.line}: {what}: {node.text!r} is not a number"
                )
            values.append(number)
        shape: tuple[int, ...] = ()
        if CATEGORIES[category] == "block":
            sizes = []
            size_node = cont.find("SW-ARRAYSIZE") if cont is not None else None
            for node in size_node.findall("V") if size_node is not None else []:
                n = parse_number(node.text)
                if n is None or n != int(n) or n < 1:
                    raise CalibrationFileError(
                        f"{source}: line {node.line}: {what}: SW-ARRAYSIZE {node.text!r} is "
                        "not a size"
                    )
                sizes.append(int(n))
            if len(sizes) > 2:
                raise CalibrationFileError(
                    f"{where}: {what}: {len(sizes)} dimensions; a controller's blocks are "
                    "vectors and matrices"
                )
            shape = tuple(reversed(sizes)) if sizes else (len(values),)
            groups = phys.findall("VG")
            if (
                len(shape) == 2
                and groups
                and any(len(list(g.iter("V"))) != shape[1] for g in groups)
            ):
                raise CalibrationFileError(
                    f"{where}: {what}: a VG (one row) needs {shape[1]} values"
                )
        size = 1
        for n in shape:
            size *= n
        if len(values) != size:
            dims = " x ".join(str(n) for n in shape) if shape else "a scalar"
            raise CalibrationFileError(
                f"{where}: {what}: {len(values)} values, {dims} needs {size}"
            )
        unit_node = cont.find("UNIT-DISPLAY-NAME") if cont is not None else None
        long_node = inst.find("LONG-NAME")
        entries.append(
            Entry(
                name,
                tuple(values),
                shape,
                unit_node.text if unit_node is not None else "",
                long_node.full_text if long_node is not None else "",
                category,
                inst.line,
            )
        )
    return entries
