"""The records of an Intel HEX or S-record image checked line by line before it is read.

bincopy reads a whole image at once: a record cut short fails inside ``bytes.fromhex``
with no line, and a file cut at a line boundary (no end-of-file or termination record)
reads as a shorter, valid-looking image, which a patch would then complete with a fresh
end record. :func:`check_records` finds each of these first and names the file and the
line:

* a record that is not hexadecimal, of odd length, or whose byte count disagrees with
  its length;
* a record whose checksum does not match;
* an Intel HEX file without its end-of-file record (type 01), or an S-record file
  without its termination record (S7, S8 or S9): a truncated file;
* records after that end record.

Standard library only.
"""

from __future__ import annotations

import re

__all__ = ["ImageRecordError", "check_records"]

_HEX = re.compile(r"[0-9A-Fa-f]*")


class ImageRecordError(ValueError):
    """A malformed or missing record; the message names the file and the line."""


def _bytes(body: str, where: str) -> bytes:
    if len(body) % 2 or not _HEX.fullmatch(body):
        raise ImageRecordError(f"{where}: not a whole record of hexadecimal digits (cut short?)")
    return bytes.fromhex(body)


def _ihex(line: str, where: str) -> int:
    """The record type of one Intel HEX record, checked."""
    data = _bytes(line[1:], where)
    if len(data) < 5 or len(data) != 5 + data[0]:
        raise ImageRecordError(
            f"{where}: the record holds {max(len(data) - 5, 0)} data "
            f"bytes, its byte count says {data[0] if data else 0} "
            "(cut short?)"
        )
    if sum(data) & 0xFF:
        want = (-sum(data[:-1])) & 0xFF
        raise ImageRecordError(
            f"{where}: checksum 0x{data[-1]:02X}, the record's bytes give 0x{want:02X}"
        )
    return data[3]


def _srec(line: str, where: str) -> str:
    """The record type (``'0'`` .. ``'9'``) of one S-record, checked."""
    kind = line[1:2]
    if not kind.isdigit() or kind == "4":
        raise ImageRecordError(f"{where}: unknown S-record type {line[:2]!r}")
    data = _bytes(line[2:], where)
    if len(data) < 2 or len(data) != 1 + data[0]:
        raise ImageRecordError(
            f"{where}: the record holds {max(len(data) - 1, 0)} bytes, its "
            f"count says {data[0] if data else 0} (cut short?)"
        )
    if (sum(data[:-1]) + data[-1]) & 0xFF != 0xFF:
        want = 0xFF - (sum(data[:-1]) & 0xFF)
        raise ImageRecordError(
            f"{where}: checksum 0x{data[-1]:02X}, the record's bytes give 0x{want:02X}"
        )
    return kind


def check_records(text: str, kind: str, origin: str) -> None:
    """Check every record of an image's ``text`` (``kind`` ``"ihex"`` or ``"srec"``).

    Parameters
    ----------
    text : str
        The image file's text.
    kind : str
        ``"ihex"`` (Intel HEX) or ``"srec"`` (Motorola S-records).
    origin : str
        The file's name, for the messages.

    Raises
    ------
    ImageRecordError
        The first malformed record, a record after the end record, or a missing end
        record; the message names ``origin`` and the line.
    """
    end_line = 0
    for number, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line:
            continue
        where = f"{origin}: line {number}"
        if end_line:
            raise ImageRecordError(f"{where}: a record after the end record of line {end_line}")
        if kind == "ihex":
            if _ihex(line, where) == 0x01:
                end_line = number
        elif _srec(line, where) in "789":
            end_line = number
    if not end_line:
        what = (
            "end-of-file record (type 01)"
            if kind == "ihex"
            else "termination record (S7, S8 or S9)"
        )
        raise ImageRecordError(f"{origin}: no {what}: the file is truncated")
