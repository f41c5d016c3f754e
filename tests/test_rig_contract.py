"""The bus contract and the virtual ECU's receive path, in one process.

Independent references: the CRC-8 SAE J1850 of the ``crccheck`` package (a separate
implementation of the published algorithm), the DBC itself read by cantools (ranges,
scaling, value tables), the registry of controllers, and a twin ECU that never received
the frame under test (a bad frame must change nothing that the twin does not do too).
"""

from __future__ import annotations

import math
import struct

import can
import cantools
import numpy as np
import pytest
from crccheck.crc import Crc8SaeJ1850
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from throttlelab.controllers import REGISTRY, design
from throttlelab.params import default_params
from throttlelab.rig.contract import (
    DBC_PATH,
    ECU_MESSAGES,
    HOST_MESSAGES,
    MAX_COUNTER_STEP,
    Receiver,
    Sender,
    controller_code,
    crc8,
    database,
)
from throttlelab.rig.ecu import WATCHDOG_TICKS, VirtualEcu
from throttlelab.stepper import MODE_CLOSED_LOOP, MODE_LIMP_HOME, MODE_OFF, MODE_VOLTAGE

P0 = default_params()
DESIGN = design("obs-lsf-i", P0, settling_time_s=0.1)


def _crc_reference(frame_id: int, payload: bytes) -> int:
    return Crc8SaeJ1850.calc(bytes([frame_id & 0xFF, frame_id >> 8, *payload]))


@given(st.integers(0, 0x7FF), st.binary(min_size=7, max_size=7))
def test_crc_is_sae_j1850(frame_id, payload):
    assert crc8(frame_id, payload) == _crc_reference(frame_id, payload)


def test_crc_check_value_of_the_standard():
    # AUTOSAR's CRC library specification lists 0x4B as the check value of CRC-8 SAE
    # J1850 over the ASCII digits "123456789"; crc8 prefixes the identifier, so check the
    # table through an identifier whose two bytes are the first two digits.
    frame_id = ord("2") << 8 | ord("1")
    assert crc8(frame_id, b"3456789") == 0x4B


def test_dbc_is_the_contract():
    db = cantools.database.load_file(str(DBC_PATH), strict=True)
    names = {m.name for m in db.messages}
    assert set(HOST_MESSAGES) | set(ECU_MESSAGES) == names
    for m in db.messages:
        assert m.length == 8 and not m.is_extended_frame
        sig = {s.name.split("_", 1)[1]: s for s in m.signals}
        assert sig["Counter"].start == 0 and sig["Counter"].length == 4
        assert sig["Checksum"].start == 56 and sig["Checksum"].length == 8
    status = db.get_message_by_name("TL_StatusA")
    assert status.get_signal_by_name("StA_Angle").unit == "rad"
    assert db.get_message_by_name("TL_StatusB").cycle_time == 1
    # every controller of the comparison has a code, and the codes are the command's too
    for cid in REGISTRY:
        code = controller_code(cid)
        table = db.get_message_by_name("TL_Command").get_signal_by_name("Cmd_Controller")
        assert str(table.choices[code]) == cid


def test_sender_counts_checksums_and_range_checks():
    tx = Sender(HOST_MESSAGES)
    frames = [tx.encode("TL_Command", {"Mode": 1, "Setpoint": 0.25}) for _ in range(18)]
    counters = [f.data[0] & 0x0F for f in frames]
    assert counters == [k % 16 for k in range(18)]
    for f in frames:
        assert f.data[7] == _crc_reference(f.arbitration_id, bytes(f.data[:7]))
    decoded = database().decode_message(0x100, frames[0].data)
    assert decoded["Cmd_Setpoint"] == pytest.approx(0.25, abs=1e-9)
    with pytest.raises(cantools.database.EncodeError):
        tx.encode("TL_VoltageCmd", {"Voltage": 16.5})  # beyond the DBC's +/-16 V


def _frame(tx: Sender, name: str, **signals) -> can.Message:
    return tx.encode(name, signals)


def _raw(data: bytes, frame_id: int = 0x100) -> can.Message:
    return can.Message(arbitration_id=frame_id, data=bytes(data), is_extended_id=False)


def test_receiver_drops_each_kind_of_bad_frame():
    tx, rx = Sender(HOST_MESSAGES), Receiver(HOST_MESSAGES)
    good = _frame(tx, "TL_Command", Mode=1, Setpoint=0.5)
    assert rx.check(good, 0.0) is not None
    assert rx.check(good, 0.001) is None  # the same frame again: stale counter
    short = can.Message(
        arbitration_id=0x100, data=bytes(_frame(tx, "TL_Command", Mode=1))[:6], is_extended_id=False
    )
    assert rx.check(short, 0.002) is None
    bad = bytearray(_frame(tx, "TL_Command", Mode=1, Setpoint=0.5).data)
    bad[3] ^= 0x01
    assert rx.check(_raw(bad), 0.003) is None
    for _ in range(MAX_COUNTER_STEP + 1):
        jumped = _frame(tx, "TL_Command", Mode=1, Setpoint=0.5)
    assert rx.check(jumped, 0.004) is None
    # a mode outside the value table, with a right CRC and counter
    raw = bytearray(_frame(tx, "TL_Command", Mode=1, Setpoint=0.5).data)
    raw[0] = (raw[0] & 0x0F) | (9 << 4)
    raw[7] = _crc_reference(0x100, bytes(raw[:7]))
    assert rx.check(_raw(raw), 0.005) is None
    assert rx.rejected == {
        "stale counter": 1,
        "length": 1,
        "checksum": 1,
        "counter jump": 1,
        "range": 1,
    }
    foreign = can.Message(arbitration_id=0x7FF, data=bytes(8), is_extended_id=False)
    assert rx.check(foreign, 0.006) is None and rx.foreign == 1


def _ecu() -> tuple[VirtualEcu, Sender]:
    ecu = VirtualEcu({"obs-lsf-i": DESIGN}, P0)
    return ecu, Sender(HOST_MESSAGES)


def _command(ecu: VirtualEcu, tx: Sender, mode: int, setpoint: float = 0.0) -> list:
    code = controller_code("obs-lsf-i")
    ecu.receive(
        tx.encode("TL_Command", {"Mode": mode, "Setpoint": setpoint, "Controller": code}), 0.0
    )
    return ecu.tick()


def _decode(frames: list[can.Message]) -> dict[str, float]:
    out: dict[str, float] = {}
    for f in frames:
        out.update(database().decode_message(f.arbitration_id, f.data, decode_choices=False))
    return out


def test_watchdog_puts_the_ecu_into_limp_home_and_only_off_leaves_it():
    ecu, tx = _ecu()
    for _ in range(50):
        status = _decode(_command(ecu, tx, MODE_CLOSED_LOOP, 0.6))
    assert status["StB_Mode"] == MODE_CLOSED_LOOP and status["StB_Voltage"] != 0.0
    quiet = 0
    while ecu.mode != MODE_LIMP_HOME:
        status = _decode(ecu.tick())
        quiet += 1
    # the frame taken at the last commanded sample, then WATCHDOG_TICKS - 1 samples more
    assert quiet == WATCHDOG_TICKS
    assert status["StB_FaultWatchdog"] == 1 and status["StB_Voltage"] == 0.0
    assert WATCHDOG_TICKS * ecu.sample_time_s <= 0.020  # within 20 ms of the last frame
    status = _decode(_command(ecu, tx, MODE_CLOSED_LOOP, 0.6))  # refused: still limp-home
    assert status["StB_Mode"] == MODE_LIMP_HOME and status["StB_Voltage"] == 0.0
    _command(ecu, tx, MODE_OFF)
    status = _decode(_command(ecu, tx, MODE_CLOSED_LOOP, 0.6))
    assert status["StB_Mode"] == MODE_CLOSED_LOOP and status["StB_FaultWatchdog"] == 0


def test_limits_drop_frames_instead_of_clipping():
    ecu, tx = _ecu()
    _command(ecu, tx, MODE_CLOSED_LOOP, 0.6)
    _command(ecu, tx, MODE_CLOSED_LOOP, P0.th_max + 0.1)  # within the DBC, beyond the travel
    assert ecu.setpoint_rad == pytest.approx(0.6, abs=1e-9)
    assert "outside the travel" in ecu.receiver.last_rejection
    ecu.receive(tx.encode("TL_VoltageCmd", {"Voltage": 13.0}), 0.0)  # beyond the 12 V supply
    assert ecu.voltage_cmd_V == 0.0 and "beyond the supply" in ecu.receiver.last_rejection
    assert _decode(ecu.tick())["StB_RxError"] == 1


def test_calibration_write_is_acknowledged_and_refused_where_it_must_be():
    ecu, tx = _ecu()
    names = DESIGN.param_names
    k_aw = names.index("C[0]")  # a state-feedback gain [V/rad]
    h_index = names.index("h [s]")
    structural = names.index("aw")  # the anti-windup state's index
    gains_c = [abs(v) for nm, v in zip(names, DESIGN.params, strict=True) if nm.startswith("C[")]
    big = 11 * max(gains_c)  # beyond ten times the largest gain of the matrix C
    acks = []
    for index, value in (
        (k_aw, 0.5),
        (h_index, 0.002),
        (len(names) + 3, 1.0),
        (structural, 0.0),
        (k_aw, big),
    ):
        (ack,) = ecu.receive(tx.encode("TL_CalWrite", {"Index": index, "Value": value}), 0.0)
        acks.append(database().decode_message(ack.arbitration_id, ack.data, decode_choices=True))
    assert [str(a["CalA_Result"]) for a in acks] == [
        "Accepted",
        "ReadOnly",
        "UnknownIndex",
        "ReadOnly",
        "OutOfRange",
    ]
    assert acks[0]["CalA_Value"] == 0.5 and ecu.plant.controller_params[k_aw] == 0.5
    assert acks[1]["CalA_Value"] == pytest.approx(1e-3)  # unchanged
    # a NaN (which the sender refuses to encode) written into a frame by hand: dropped
    raw = bytearray(tx.encode("TL_CalWrite", {"Index": k_aw, "Value": 1.0}).data)
    raw[2:6] = struct.pack("<f", math.nan)
    raw[7] = _crc_reference(0x110, bytes(raw[:7]))
    frame = can.Message(arbitration_id=0x110, data=bytes(raw), is_extended_id=False)
    assert ecu.receive(frame, 0.0) == [] and ecu.receiver.rejected["range"] == 1
    assert ecu.plant.controller_params[k_aw] == 0.5


def _twin_pair():
    a, tx_a = _ecu()
    b, tx_b = _ecu()
    for _ in range(30):  # both holding 0.6 rad in closed loop
        _command(a, tx_a, MODE_CLOSED_LOOP, 0.6)
        _command(b, tx_b, MODE_CLOSED_LOOP, 0.6)
    return a, b, tx_a


def _plainly_bad(frame: can.Message, last_counter: int) -> bool:
    """Bad by the contract's own words, checked without the code under test."""
    data = bytes(frame.data)
    if len(data) != 8:
        return True
    if _crc_reference(frame.arbitration_id, data[:7]) != data[7]:
        return True
    step = ((data[0] & 0x0F) - last_counter) % 16
    return step == 0 or step > MAX_COUNTER_STEP


FUZZ_IDS = st.sampled_from([0x100, 0x101, 0x102, 0x110, 0x200, 0x201, 0x111, 0x7FF])


@st.composite
def fuzz_frames(draw):
    frame_id = draw(FUZZ_IDS)
    data = bytearray(draw(st.binary(min_size=0, max_size=8)))
    if len(data) == 8 and draw(st.booleans()):
        data[7] = _crc_reference(frame_id, bytes(data[:7]))  # a right CRC on random content
    return can.Message(
        arbitration_id=frame_id, data=bytes(data), is_extended_id=False, dlc=len(data)
    )


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(fuzz_frames(), min_size=1, max_size=6))
def test_fuzzed_frames_never_crash_and_a_bad_one_never_moves_the_valve(frames):
    a, b, tx = _twin_pair()
    for frame in frames:
        last = (
            a.cmd_counter
            if frame.arbitration_id == 0x100
            else a.receiver._last.get(frame.arbitration_id, (None,))[0]
        )
        bad = last is not None and _plainly_bad(frame, last) or len(frame.data) != 8
        if frame.arbitration_id not in (0x100, 0x101, 0x102, 0x110):
            bad = True  # not a host message: never acted on
        a.receive(frame, 0.0)
        sa, sb = _decode(a.tick()), _decode(b.tick())
        if not bad:
            return  # a frame that may be valid: the twins may part from here
        for key in ("StB_Voltage", "StB_Mode", "StA_Angle", "StB_ControllerId"):
            assert sa[key] == sb[key], key
        assert a.setpoint_rad == b.setpoint_rad and a.voltage_cmd_V == b.voltage_cmd_V
        assert a.plant.spring_intact and a.plant.wire_intact


def test_voltage_mode_applies_the_commanded_voltage_exactly():
    ecu, tx = _ecu()
    volts = np.linspace(-3.0, 3.0, 7)
    applied = []
    for v in volts:
        ecu.receive(tx.encode("TL_VoltageCmd", {"Voltage": float(v)}), 0.0)
        applied.append(_decode(_command(ecu, tx, MODE_VOLTAGE))["StB_Voltage"])
    np.testing.assert_allclose(applied, volts, atol=5e-4)  # the 1 mV resolution of the DBC
