"""One vendor-like record of a valve written in every log format by its own tool.

The record: ``ThrPos`` [deg] and ``I_Motor`` [mA] at 1 ms, ``PWM_Duty`` [%] and ``UBatt``
[V] at 10 ms, the values on the resolution of :data:`DBC_TEXT` (raw integers x factor, as
cantools decodes them), the angle from the package's virtual bench (a simulated valve)
driven by duty x battery. The writers are the real tools: asammdf (MDF4), scipy.io.savemat
(MATLAB v5), hdf5storage (MATLAB v7.3), python-can (ASC, BLF and MF4 bus logging), the csv
module and pyarrow.
:func:`expected` is the measurement the record must map onto, computed here with numpy.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

DBC_TEXT = """VERSION ""

NS_ :

BS_:

BU_: ETC HOST

BO_ 291 ETC_Pos: 8 ETC
 SG_ ThrPos : 0|16@1- (0.01,0) [-327.68|327.67] "deg" HOST
 SG_ I_Motor : 16|16@1- (1,0) [-32768|32767] "mA" HOST

BO_ 292 ETC_Drive: 8 ETC
 SG_ PWM_Duty : 0|16@1- (0.01,0) [-100|100] "%" HOST
 SG_ UBatt : 16|16@1+ (0.001,0) [0|65.535] "V" HOST

BO_ 1024 Other_Ecu: 8 HOST
 SG_ Speed : 0|16@1+ (1,0) [0|65535] "rpm" ETC
"""
#: The map every format is read with (units given: MATLAB files carry none).
MAP_TEXT = """[channels]
angle = { name = "ThrPos", unit = "deg" }
current = { name = "I_Motor", unit = "mA" }
duty = { name = "PWM_Duty", unit = "%" }
battery = "UBatt"
"""
N_FAST, N_SLOW = 1500, 150


@dataclass(frozen=True)
class Record:
    """The record's raw integers and physical values."""

    t_fast: np.ndarray
    t_slow: np.ndarray
    pos_raw: np.ndarray
    cur_raw: np.ndarray
    duty_raw: np.ndarray
    bat_raw: np.ndarray

    @property
    def pos_deg(self) -> np.ndarray:
        return self.pos_raw * 0.01 + 0

    @property
    def cur_mA(self) -> np.ndarray:
        return self.cur_raw * 1.0

    @property
    def duty_pct(self) -> np.ndarray:
        return self.duty_raw * 0.01 + 0

    @property
    def bat_V(self) -> np.ndarray:
        return self.bat_raw * 0.001 + 0


def make_record() -> Record:
    """Duty steps at 10 ms on a 12 V battery with ripple, the valve's angle at 1 ms."""
    import throttlelab as tl
    from throttlelab.identify.experiments import Excitation, virtual_bench

    j = np.arange(N_SLOW)
    duty_raw = np.array([0, 2500, -1500, 3500, 1000, 4000, 0, 3000, -2000, 2000])[j // 15]
    bat_raw = 12000 + (j % 7) * 13
    t_fast, t_slow = np.arange(N_FAST) / 1000, j / 100
    v = np.interp(t_fast, t_slow, duty_raw * 1e-4) * np.interp(t_fast, t_slow, bat_raw * 1e-3)
    m = virtual_bench(Excitation("rec", 1e-3, v), tl.default_params(), noise_V=0.0, adc_bits=0)
    pos_raw = np.round(np.degrees(m.angle_rad) / 0.01).astype(np.int64)
    cur_raw = np.round(m.current_A * 1000).astype(np.int64)
    return Record(t_fast, t_slow, pos_raw, cur_raw, duty_raw.astype(np.int64), bat_raw)


def expected(rec: Record) -> dict[str, np.ndarray]:
    """The measurement of the record: the grid where both rates overlap, SI units."""
    keep = rec.t_fast <= rec.t_slow[-1]
    t = rec.t_fast[keep]
    return {
        "time_s": t,
        "angle_rad": rec.pos_deg[keep] * (math.pi / 180),
        "current_A": rec.cur_mA[keep] * 1e-3,
        "voltage_V": np.interp(t, rec.t_slow, rec.duty_pct * 0.01)
        * np.interp(t, rec.t_slow, rec.bat_V),
    }


# --------------------------------------------------------------------------- writers
def write_mdf4(rec: Record, path: Path) -> Path:
    from asammdf import MDF, Signal

    mdf = MDF(version="4.10")
    mdf.append(
        [
            Signal(rec.pos_deg, rec.t_fast, name="ThrPos", unit="deg"),
            Signal(rec.cur_mA, rec.t_fast, name="I_Motor", unit="mA"),
        ]
    )
    mdf.append(
        [
            Signal(rec.duty_pct, rec.t_slow, name="PWM_Duty", unit="%"),
            Signal(rec.bat_V, rec.t_slow, name="UBatt", unit="V"),
        ]
    )
    mdf.save(path, overwrite=True)
    mdf.close()
    return path


def mat_layouts(rec: Record) -> dict[str, dict]:
    """The record in each MATLAB layout, as the writers take it."""
    fields = [("Data", "O"), ("Name", "O"), ("Unit", "O"), ("XIndex", "O")]
    xs = np.array([(rec.t_fast, "Time", "s", 0.0), (rec.t_slow, "Time", "s", 0.0)], dtype=fields)
    ys = np.array(
        [
            (rec.pos_deg, "ThrPos", "deg", 1.0),
            (rec.cur_mA, "I_Motor", "mA", 1.0),
            (rec.duty_pct, "PWM_Duty", "%", 2.0),
            (rec.bat_V, "UBatt", "V", 2.0),
        ],
        dtype=fields,
    )
    sig = [("values", "O"), ("label", "O"), ("dimensions", "O")]
    return {
        "vectors": {
            "fast": {"t": rec.t_fast, "ThrPos": rec.pos_deg, "I_Motor": rec.cur_mA},
            "slow": {"t": rec.t_slow, "PWM_Duty": rec.duty_pct, "UBatt": rec.bat_V},
        },
        "dspace": {"rec_001": {"X": xs, "Y": ys, "Description": "ControlDesk recording"}},
        "simulink": {
            "fast": {
                "time": rec.t_fast,
                "blockName": "model/To Workspace",
                "signals": np.array(
                    [(rec.pos_deg, "ThrPos", 1.0), (rec.cur_mA, "I_Motor", 1.0)], dtype=sig
                ),
            },
            "slow": {
                "time": rec.t_slow,
                "blockName": "model/To Workspace1",
                "signals": np.array(
                    [(rec.duty_pct, "PWM_Duty", 1.0), (rec.bat_V, "UBatt", 1.0)], dtype=sig
                ),
            },
        },
    }


def write_mat(rec: Record, path: Path, layout: str, version: str) -> Path:
    data = mat_layouts(rec)[layout]
    if version == "v5":
        import scipy.io

        scipy.io.savemat(path, data)
    else:
        import hdf5storage

        hdf5storage.savemat(str(path), data, format="7.3", matlab_compatible=True)
    return path


def write_trace(rec: Record, path: Path, dbc: Path) -> Path:
    import can
    import cantools

    db = cantools.database.load_file(str(dbc))
    pos, drive = db.get_message_by_name("ETC_Pos"), db.get_message_by_name("ETC_Drive")
    other = db.get_message_by_name("Other_Ecu")
    writer = _mf4_writer(path) if path.suffix == ".mf4" else can.Logger(str(path))
    # BLF holds integer nanoseconds and python-can's writer truncates: half a nanosecond
    # more makes it store the nearest one, so the trace holds the record's times
    half_ns = 0.5e-9 if path.suffix == ".blf" else 0.0
    try:
        for k, t in enumerate(rec.t_fast + half_ns):
            raw = {"ThrPos": int(rec.pos_raw[k]), "I_Motor": int(rec.cur_raw[k])}
            writer(
                can.Message(
                    timestamp=float(t),
                    arbitration_id=pos.frame_id,
                    is_extended_id=False,
                    data=pos.encode(raw, scaling=False, strict=False),
                )
            )
            if k % 10 == 0 and k // 10 < N_SLOW:
                j = k // 10
                raw = {"PWM_Duty": int(rec.duty_raw[j]), "UBatt": int(rec.bat_raw[j])}
                data = drive.encode(raw, scaling=False, strict=False)
                writer(
                    can.Message(
                        timestamp=float(t),
                        arbitration_id=drive.frame_id,
                        is_extended_id=False,
                        data=data,
                    )
                )
            if k % 100 == 0:
                writer(
                    can.Message(
                        timestamp=float(t),
                        arbitration_id=other.frame_id,
                        is_extended_id=False,
                        data=bytes(8),
                    )
                )
    finally:
        writer.stop()
    return path


def _mf4_writer(path: Path):
    """python-can's MF4 bus-logging writer with its header's start at the epoch.

    The writer stores each frame's time less the header's start, which it takes from the
    clock (``datetime.now()``): frames stamped with absolute times would lose a quarter
    of a microsecond to the epoch's float. With the start at 0 s the log holds the
    record's times as a logger's relative master time does.
    """
    import datetime as dt
    from unittest import mock

    import can.io.mf4

    class _Epoch(dt.datetime):
        @classmethod
        def now(cls, tz=None):  # noqa: ANN206 - datetime's signature
            return dt.datetime.fromtimestamp(0.0, tz)

    with mock.patch.object(can.io.mf4, "datetime", _Epoch):
        writer = can.io.MF4Writer(str(path))
    assert writer._start_time == 0.0  # noqa: SLF001 - the premise of the exact times
    return writer


def write_csv(rec: Record, path: Path) -> Path:
    """The record as a vendor CSV: one row per 1 ms, slow columns empty between samples."""
    slow = {int(round(t * 1000)): j for j, t in enumerate(rec.t_slow)}
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, delimiter=";")
        w.writerow(["time", "ThrPos", "I_Motor", "PWM_Duty", "UBatt"])
        w.writerow(["s", "deg", "mA", "%", "V"])
        for k, t in enumerate(rec.t_fast):
            j = slow.get(k)
            w.writerow(
                [
                    repr(float(t)),
                    repr(float(rec.pos_deg[k])),
                    repr(float(rec.cur_mA[k])),
                    "" if j is None else repr(float(rec.duty_pct[j])),
                    "" if j is None else repr(float(rec.bat_V[j])),
                ]
            )
    return path


def write_parquet(rec: Record, path: Path) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq

    slow = np.full(rec.t_fast.size, -1)
    slow[np.round(rec.t_slow * 1000).astype(int)] = np.arange(rec.t_slow.size)
    has = slow >= 0

    def col(values: np.ndarray) -> pa.Array:
        full = np.zeros(rec.t_fast.size)
        full[has] = values[slow[has]]
        return pa.array(full, mask=~has)

    fields = [
        pa.field("time", pa.float64(), metadata={"unit": "s"}),
        pa.field("ThrPos", pa.float64(), metadata={"unit": "deg"}),
        pa.field("I_Motor", pa.float64(), metadata={"unit": "mA"}),
        pa.field("PWM_Duty", pa.float64(), metadata={"unit": "%"}),
        pa.field("UBatt", pa.float64(), metadata={"unit": "V"}),
    ]
    table = pa.Table.from_arrays(
        [
            pa.array(rec.t_fast),
            pa.array(rec.pos_deg),
            pa.array(rec.cur_mA),
            col(rec.duty_pct),
            col(rec.bat_V),
        ],
        schema=pa.schema(fields),
    )
    pq.write_table(table, path)
    return path
