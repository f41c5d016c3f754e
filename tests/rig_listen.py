"""A bystander on the bus for the rig tests: decodes what it hears with cantools alone.

``python rig_listen.py GROUP SECONDS OUT.json`` listens on ``udp_multicast:GROUP`` (hop
limit 0) for SECONDS or until SIGTERM, then writes, per frame of the ECU's status and the
host's command, the receive time and the decoded signals. It uses the DBC file and
python-can directly, none of throttlelab's bus code, so the tests check the ECU from
outside.
"""

from __future__ import annotations

import json
import signal
import sys
import time
from pathlib import Path

import can
import cantools

DBC = Path(__file__).parents[1] / "src" / "throttlelab" / "rig" / "throttlelab_valve.dbc"


def main() -> None:
    group, seconds, out = sys.argv[1], float(sys.argv[2]), Path(sys.argv[3])
    db = cantools.database.load_file(str(DBC))
    bus = can.Bus(interface="udp_multicast", channel=group, hop_limit=0)
    stopped = []
    signal.signal(signal.SIGTERM, lambda *_: stopped.append(True))
    print("listening", flush=True)
    frames = []
    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end and not stopped:
            msg = bus.recv(timeout=0.05)
            if msg is None:
                continue
            try:
                m = db.get_message_by_frame_id(msg.arbitration_id)
            except KeyError:
                continue
            if m.name not in ("TL_StatusA", "TL_StatusB", "TL_Command"):
                continue
            frames.append(
                {"t": time.monotonic(), "name": m.name, **m.decode(msg.data, decode_choices=False)}
            )
    finally:
        bus.shutdown()
    out.write_text(json.dumps(frames))


if __name__ == "__main__":
    main()
