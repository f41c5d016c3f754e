"""The rig: a valve behind a CAN bus, driven from the host, logged to MDF4.

Modules (the bus modules need the ``rig`` extra: python-can, cantools, msgpack; the log
needs the ``mdf`` extra: asammdf; each imports them only when used):

``contract``  the bus contract: the shipped DBC, checksums, alive counters, frame checks
``bus``       opening a python-can bus from ``INTERFACE:CHANNEL`` and ``KEY=VALUE`` options
``ecu``       the virtual valve ECU: the stepped loop behind the bus, its safety functions
``ecu_loop``  the ECU's 1 kHz loop against the wall clock (or in lockstep, for tests)
``host``      the host side: wait for the ECU, play a scenario or a voltage experiment, log
``run``       one logged experiment (pure data)
``compare``   an experiment beside its simulation: measures, difference from the desired
              response
``page``      the comparison as a page and PNGs (matplotlib)

See docs/rig.md.
"""

from __future__ import annotations

__all__: list[str] = []
