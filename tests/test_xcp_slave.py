"""The ECU's XCP slave against pyxcp, the real master (in one process, on 127.0.0.1).

Independent references: pyxcp (its CONNECT, GET_STATUS, GET_ID, SET_MTA, UPLOAD,
SHORT_UPLOAD, DOWNLOAD and SHORT_DOWNLOAD, and the error code it reports for a negative
response), the IEEE 754 bytes of the design's parameter vector packed by ``struct``, and
the ranges of :mod:`throttlelab.calibration.names`.
"""

from __future__ import annotations

import struct
import sys
import threading
import time

import pytest

from throttlelab.calibration import constants
from throttlelab.calibration.live import LiveError, LiveSession, Location
from throttlelab.controllers import design
from throttlelab.params import default_params
from throttlelab.rig.xcp_slave import BASE_ADDRESS, TcpTransport, XcpSlave

P0 = default_params()
D = design("obs-lsf-i", P0, settling_time_s=0.1)
CONSTS = constants(D, P0)
NAMES = [c.name for c in CONSTS]


@pytest.fixture()
def slave():
    values = [float(v) for v in D.params]
    writes: list[tuple[int, float]] = []

    def write(index: int, value: float) -> None:
        values[index] = value
        writes.append((index, value))

    s = XcpSlave(lambda: CONSTS, lambda: values, write, ident="tl_test")
    transport = TcpTransport(s, "127.0.0.1", 0)
    stop = threading.Event()

    def serve() -> None:
        while not stop.is_set():
            transport.poll()
            time.sleep(2e-4)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    yield transport.address[1], values, writes, s
    stop.set()
    thread.join(5)
    transport.close()


def _master(port: int):
    hooks = sys.excepthook, sys.displayhook
    from pyxcp import Master
    from pyxcp.config import create_application_from_config, set_application

    sys.excepthook, sys.displayhook = hooks
    app = create_application_from_config(
        {
            "General": {"disable_error_handling": True},
            "Transport": {
                "Eth": {"host": "127.0.0.1", "port": port, "protocol": "TCP", "ipv6": False}
            },
        }
    )
    set_application(app)
    return Master("eth", config=app)


def test_pyxcp_reads_the_parameter_vector_as_the_memory_layout_says(slave):
    port, values, _writes, _s = slave
    with _master(port) as x:
        res = x.connect()
        assert str(res.commModeBasic.byteOrder) == "INTEL" and res.maxCto >= 8
        assert x.identifier(0) == "tl_test"
        x.getStatus()
        x.setMta(BASE_ADDRESS)
        image = bytes(x.upload(8 * 16))
        image += bytes(x.shortUpload(8 * 8, BASE_ADDRESS + 8 * 16))
        x.disconnect()
    assert image == struct.pack("<24d", *values[:24])


def test_pyxcp_writes_a_gain_and_refusals_carry_the_xcp_error_code(slave):
    port, values, writes, s = slave
    k = NAMES.index("C_0")
    new = 1.1 * D.params[k]
    with _master(port) as x:
        x.connect()
        x.shortDownload(BASE_ADDRESS + 8 * k, 0, struct.pack("<d", new))
        assert writes == [(k, new)] and values[k] == new
        x.setMta(BASE_ADDRESS + 8 * k)
        x.download(struct.pack("<d", D.params[k]))
        assert values[k] == D.params[k]
        from pyxcp.types import XcpResponseError

        refused = []
        for address, data in (
            (BASE_ADDRESS + 8 * k, struct.pack("<d", 1e9)),  # beyond its range
            (BASE_ADDRESS + 8 * NAMES.index("N"), struct.pack("<d", 3.0)),  # structural
            (BASE_ADDRESS + 8 * len(NAMES), struct.pack("<d", 1.0)),  # outside the memory
            (BASE_ADDRESS + 8 * k + 4, struct.pack("<d", 1.0)),  # half of one, half of next
        ):
            with pytest.raises(XcpResponseError) as info:
                x.shortDownload(address, 0, data)
            code = info.value.get_error_code()
            refused.append(int(getattr(code, "value", code)))
        x.disconnect()
    assert refused == [0x22, 0x23, 0x24, 0x22]
    assert len(writes) == 2  # nothing of the refused writes reached the loop
    assert "C_0" in s.log[0] and "N: read-only" in s.log[1]


def test_live_session_reads_writes_and_names_refusals(slave):
    port, values, _writes, _s = slave
    k = NAMES.index("C_1")
    where = Location(BASE_ADDRESS + 8 * k, "<d")
    with LiveSession("127.0.0.1", port) as live:
        assert live.read("C_1", where) == D.params[k]
        live.write("C_1", where, 0.9 * D.params[k])
        assert values[k] == 0.9 * D.params[k]
        with pytest.raises(LiveError, match="C_1: write: the ECU refused it: ERR_OUT_OF_RANGE"):
            live.write("C_1", where, -1e12)
    with pytest.raises(LiveError, match="cannot connect"):
        LiveSession("127.0.0.1", 1).__enter__()
