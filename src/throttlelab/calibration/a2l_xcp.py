"""How a calibration tool reaches the memory an A2L describes: ``IF_DATA XCP`` and its A2ML.

:func:`with_xcp` adds to the text of :func:`~throttlelab.calibration.a2l.a2l_text`

* an ``A2ML`` block (first in the MODULE): the part of the ASAM XCP 1.x meta language the
  IF_DATA uses, in the standard's structure (``PROTOCOL_LAYER``, ``XCP_ON_CAN``,
  ``XCP_ON_TCP_IP`` under ``IF_DATA "XCP"``), so that CANape, INCA, a2ltool or pyxcp parse
  it without a file of their own;
* ``IF_DATA XCP`` (after MOD_PAR): ``PROTOCOL_LAYER`` (version, timeouts T1-T7 [ms],
  MAX_CTO, MAX_DTO, byte order, byte granularity, the optional commands served,
  ``COMMUNICATION_MODE_SUPPORTED BLOCK SLAVE MASTER MAX_BS MIN_ST`` when the block modes
  are) and either ``XCP_ON_CAN`` (``CAN_ID_MASTER``, ``CAN_ID_SLAVE`` with bit 31 set for
  a 29-bit identifier, ``BAUDRATE`` [Hz]) or ``XCP_ON_TCP_IP`` (port, ``ADDRESS`` or
  ``HOST_NAME``).

:func:`xcp_on_can` reads the two identifiers back from an A2L (also after a2ltool rewrote
it), for a master that takes them from the file.
"""

from __future__ import annotations

import ipaddress
import re
from collections.abc import Sequence

__all__ = ["T1_MS", "XCP_COMMANDS", "with_xcp", "xcp_on_can"]

#: XCP command codes by name (the optional commands an IF_DATA may list).
XCP_COMMANDS = {
    "GET_COMM_MODE_INFO": 0xFB, "GET_ID": 0xFA, "SET_REQUEST": 0xF9, "GET_SEED": 0xF8,
    "UNLOCK": 0xF7, "SET_MTA": 0xF6, "UPLOAD": 0xF5, "SHORT_UPLOAD": 0xF4,
    "BUILD_CHECKSUM": 0xF3, "TRANSPORT_LAYER_CMD": 0xF2, "USER_CMD": 0xF1, "DOWNLOAD": 0xF0,
    "DOWNLOAD_NEXT": 0xEF, "DOWNLOAD_MAX": 0xEE, "SHORT_DOWNLOAD": 0xED, "MODIFY_BITS": 0xEC,
}  # fmt: skip
#: Command timeout the master should allow (T1) and T2 (long commands) [ms].
T1_MS, T2_MS = 1000, 2000

_ENUM = ",\n".join(f'            "{n}" = 0x{c:02X}' for n, c in XCP_COMMANDS.items())
_A2ML = f"""    /begin A2ML
      /* the part of the ASAM XCP 1.x meta language this file's IF_DATA uses */
      struct Protocol_Layer {{
        uint;  /* XCP protocol layer version, e.g. 0x0100 */
        uint; uint; uint; uint; uint; uint; uint;  /* T1 .. T7 [ms] */
        uchar;  /* MAX_CTO */
        uint;  /* MAX_DTO */
        enum {{ "BYTE_ORDER_MSB_LAST" = 0, "BYTE_ORDER_MSB_FIRST" = 1 }};
        enum {{ "ADDRESS_GRANULARITY_BYTE" = 1, "ADDRESS_GRANULARITY_WORD" = 2,
               "ADDRESS_GRANULARITY_DWORD" = 4 }};
        taggedstruct {{
          ("OPTIONAL_CMD" enum {{
{_ENUM}
          }})*;
          "COMMUNICATION_MODE_SUPPORTED" taggedunion {{
            "BLOCK" taggedstruct {{
              "SLAVE";
              "MASTER" struct {{ uchar; uchar; }};  /* MAX_BS, MIN_ST [100 us] */
            }};
            "INTERLEAVED" uchar;  /* QUEUE_SIZE */
          }};
        }};
      }};
      struct CAN_Parameters {{
        uint;  /* XCP on CAN version, e.g. 0x0100 */
        taggedstruct {{
          "CAN_ID_BROADCAST" ulong;  /* bit 31 set: 29-bit identifier */
          "CAN_ID_MASTER" ulong;  /* commands, master -> slave */
          "CAN_ID_SLAVE" ulong;  /* responses, slave -> master */
          "BAUDRATE" ulong;  /* [Hz] */
          "SAMPLE_POINT" uchar;
          "MAX_DLC_REQUIRED";
        }};
      }};
      struct TCP_IP_Parameters {{
        uint;  /* XCP on TCP_IP version, e.g. 0x0100 */
        uint;  /* PORT */
        taggedunion {{ "HOST_NAME" char[256]; "ADDRESS" char[15]; }};
      }};
      taggedstruct Common_Parameters {{
        block "PROTOCOL_LAYER" struct Protocol_Layer;
      }};
      block "IF_DATA" taggedunion if_data {{
        "XCP" struct {{
          taggedstruct Common_Parameters;
          taggedstruct {{
            block "XCP_ON_CAN" struct {{
              struct CAN_Parameters;
              taggedstruct Common_Parameters;
            }};
            block "XCP_ON_TCP_IP" struct {{
              struct TCP_IP_Parameters;
              taggedstruct Common_Parameters;
            }};
          }};
        }};
      }};
    /end A2ML"""


def _if_data(
    *,
    can: tuple[int, int] | None,
    baudrate: int | None,
    tcp: tuple[str, int] | None,
    max_cto: int,
    big_endian: bool,
    commands: Sequence[str],
    block: tuple[int, int] | None,
) -> list[str]:
    order = "BYTE_ORDER_MSB_FIRST" if big_endian else "BYTE_ORDER_MSB_LAST"
    lines = [
        "    /begin IF_DATA XCP",
        "      /begin PROTOCOL_LAYER",
        f"        0x0100 {T1_MS} {T2_MS} 0 0 0 0 0 {max_cto} {max_cto} {order} "
        "ADDRESS_GRANULARITY_BYTE",
        *[f"        OPTIONAL_CMD {c}" for c in commands],
    ]
    if block is not None:
        lines.append(
            f"        COMMUNICATION_MODE_SUPPORTED BLOCK SLAVE MASTER {block[0]} {block[1]}"
        )
    lines.append("      /end PROTOCOL_LAYER")
    if can is not None:
        lines += [
            "      /begin XCP_ON_CAN",
            "        0x0100",
            f"        CAN_ID_MASTER 0x{can[0]:X}",
            f"        CAN_ID_SLAVE 0x{can[1]:X}",
        ]
        if baudrate:
            lines.append(f"        BAUDRATE {int(baudrate)}")
        lines.append("      /end XCP_ON_CAN")
    else:
        host, port = tcp  # type: ignore[misc]
        try:
            kind = "ADDRESS" if ipaddress.ip_address(host).version == 4 else "HOST_NAME"
        except ValueError:
            kind = "HOST_NAME"
        lines += [
            "      /begin XCP_ON_TCP_IP",
            "        0x0100",
            f"        {int(port)}",
            f'        {kind} "{host}"',
            "      /end XCP_ON_TCP_IP",
        ]
    return [*lines, "    /end IF_DATA"]


def with_xcp(
    text: str,
    *,
    can: tuple[int, int] | None = None,
    baudrate: int | None = None,
    tcp: tuple[str, int] | None = None,
    max_cto: int,
    commands: Sequence[str] = (),
    block: tuple[int, int] | None = None,
) -> str:
    """The A2L ``text`` with the A2ML and ``IF_DATA XCP`` of one XCP link.

    Parameters
    ----------
    text : str
        An A2L of :func:`~throttlelab.calibration.a2l.a2l_text` (one MODULE, with MOD_PAR).
    can : tuple of int, optional, keyword-only
        ``(CAN_ID_MASTER, CAN_ID_SLAVE)``, bit 31 set for a 29-bit identifier: XCP on CAN.
    baudrate : int, optional, keyword-only
        The CAN bus's bit rate [bit/s] (``BAUDRATE``; left out if not given).
    tcp : tuple of (str, int), optional, keyword-only
        ``(host, port)``: XCP on TCP (give ``can`` or ``tcp``).
    max_cto : int, keyword-only
        MAX_CTO = MAX_DTO [bytes].
    commands : sequence of str, keyword-only
        The optional commands served (names of :data:`XCP_COMMANDS`).
    block : tuple of int, optional, keyword-only
        ``(MAX_BS, MIN_ST)`` when the slave and master block modes are served.

    Returns
    -------
    str
        The new text (the MODULE's other content unchanged).

    Raises
    ------
    ValueError
        Neither or both of ``can`` and ``tcp``, an unknown command, or a text without the
        MODULE and MOD_PAR it needs.
    """
    if (can is None) == (tcp is None):
        raise ValueError("can and tcp: give one XCP transport")
    unknown = [c for c in commands if c not in XCP_COMMANDS]
    if unknown:
        raise ValueError(f"commands: unknown {', '.join(unknown)}")
    lines = text.split("\n")
    module = [k for k, line in enumerate(lines) if line.lstrip().startswith("/begin MODULE")]
    par = [k for k, line in enumerate(lines) if line.strip() == "/end MOD_PAR"]
    if len(module) != 1 or len(par) != 1 or "/begin A2ML" in text or "IF_DATA XCP" in text:
        raise ValueError("text: expected one MODULE with MOD_PAR and no A2ML or IF_DATA XCP yet")
    block_lines = _if_data(
        can=can,
        baudrate=baudrate,
        tcp=tcp,
        max_cto=max_cto,
        big_endian="BYTE_ORDER MSB_FIRST" in text,
        commands=commands,
        block=block,
    )
    out = lines[: module[0] + 1] + _A2ML.split("\n") + lines[module[0] + 1 : par[0] + 1]
    return "\n".join(out + block_lines + lines[par[0] + 1 :])


_COMMENT = re.compile(r"/\*.*?\*/|//[^\n]*", re.S)
_CAN_BLOCK = re.compile(r"/begin\s+XCP_ON_CAN\b(.*?)/end\s+XCP_ON_CAN\b", re.S)


def xcp_on_can(text: str) -> tuple[int, int] | None:
    """``(CAN_ID_MASTER, CAN_ID_SLAVE)`` of the A2L's first ``XCP_ON_CAN`` (the A2L's
    format: bit 31 set for a 29-bit identifier), or ``None`` if it has none or lacks one
    of the two."""
    found = _CAN_BLOCK.search(_COMMENT.sub(" ", text))
    if found is None:
        return None
    tokens = found.group(1).split()
    ids: dict[str, int] = {}
    for key, value in zip(tokens, tokens[1:], strict=False):
        if key in ("CAN_ID_MASTER", "CAN_ID_SLAVE") and key not in ids:
            try:
                ids[key] = int(value, 0)
            except ValueError:
                return None
    if len(ids) != 2:
        return None
    return ids["CAN_ID_MASTER"], ids["CAN_ID_SLAVE"]
