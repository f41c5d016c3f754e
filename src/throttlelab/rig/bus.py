"""Open a python-can bus from ``INTERFACE:CHANNEL`` and ``KEY=VALUE`` options.

Any python-can interface works (socketcan, pcan, kvaser, vector, slcan, virtual,
udp_multicast, ...). ``udp_multicast`` is opened with a hop limit of 0 unless the user asks
for more (``hop_limit=1``): the kernel then delivers the frames to the sockets of this host
only, so a demo pairing cannot flood a plant network.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

__all__ = ["BusError", "BusSpec", "import_rig_extra", "open_bus", "parse_bus"]


class BusError(ValueError):
    """A bus that cannot be named or opened; the message names it."""


def import_rig_extra() -> None:
    """Import the ``rig`` extra's packages, or raise one clear error naming the missing one."""
    for module, package in (("can", "python-can"), ("cantools", "cantools")):
        try:
            importlib.import_module(module)
        except ImportError:
            raise BusError(
                f'the rig needs {package} (the rig extra): pip install -e ".[rig]"'
            ) from None


def _value(text: str) -> Any:
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


@dataclass(frozen=True)
class BusSpec:
    """A bus as named on the command line.

    Attributes
    ----------
    interface : str
        python-can interface name.
    channel : str
        Channel (``vcan0``, ``239.74.163.2``, ``PCAN_USBBUS1``, ...).
    options : dict
        Further keyword arguments of :class:`can.Bus` (``bitrate``, ``hop_limit``, ...).
    """

    interface: str
    channel: str
    options: dict[str, Any] = field(default_factory=dict)

    def __str__(self) -> str:
        return f"{self.interface}:{self.channel}"


#: whole-number options and their ranges (python-can passes a wrong one on to the driver,
#: which ignores it or fails naming no option): bit rates [bit/s], the multicast hop limit
_WHOLE = {
    "bitrate": (1, 10**7),
    "data_bitrate": (1, 10**8),
    "hop_limit": (0, 255),
    "port": (1, 65535),
}
#: software buses: python-can takes any keyword and ignores the unknown ones, so a typo
#: would do nothing; their own arguments (and bitrate, which the A2L's BAUDRATE records)
_SOFTWARE = {
    "udp_multicast": ("port", "hop_limit", "fd", "bitrate"),
    "virtual": ("rx_queue_size", "preserve_timestamps", "bitrate"),
}


def _check_option(interface: str, key: str, value: Any) -> None:
    """Refuse a ``--bus-option`` of the wrong kind, range or name, naming it."""
    if key in _WHOLE:
        low, high = _WHOLE[key]
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise BusError(
                f"--bus-option {key}: must be a whole number in {low} .. {high}, got {value!r}"
            )
    known = _SOFTWARE.get(interface)
    if known is not None and key not in known:
        raise BusError(
            f"--bus-option {key}: the {interface} bus has no such argument (it "
            f"takes {', '.join(known)})"
        )


def parse_bus(text: str, options: Sequence[str] = ()) -> BusSpec:
    """``INTERFACE:CHANNEL`` and ``KEY=VALUE`` strings as a :class:`BusSpec`.

    Raises :class:`BusError` naming ``--bus`` or ``--bus-option`` for a malformed value or
    an interface python-can does not have.
    """
    import_rig_extra()
    import can

    interface, sep, channel = text.partition(":")
    if not sep or not interface or not channel:
        raise BusError(
            f"--bus: expected INTERFACE:CHANNEL (e.g. socketcan:vcan0 or "
            f"udp_multicast:239.74.163.2), got {text!r}"
        )
    valid = sorted(can.interfaces.VALID_INTERFACES)
    if interface not in valid:
        raise BusError(f"--bus: unknown interface {interface!r}; python-can has {', '.join(valid)}")
    opts: dict[str, Any] = {}
    for item in options:
        key, eq, value = item.partition("=")
        if not eq or not key.isidentifier():
            raise BusError(f"--bus-option: expected KEY=VALUE, got {item!r}")
        if key in opts:
            raise BusError(f"--bus-option {key}: given twice")
        opts[key] = _value(value)
        _check_option(interface, key, opts[key])
    if interface == "udp_multicast":
        opts.setdefault("hop_limit", 0)
    return BusSpec(interface, channel, opts)


def open_bus(spec: BusSpec, *, receive_own_messages: bool = False):
    """Open the bus; :class:`BusError` naming it if python-can cannot.

    python-can's udp_multicast interface needs msgpack: its absence is named too.
    """
    import can

    if spec.interface == "udp_multicast":
        try:
            importlib.import_module("msgpack")
        except ImportError:
            raise BusError(
                '--bus: udp_multicast needs msgpack (the rig extra): pip install -e ".[rig]"'
            ) from None
    kwargs = dict(spec.options)
    if receive_own_messages:
        kwargs["receive_own_messages"] = True
    try:
        return can.Bus(interface=spec.interface, channel=spec.channel, **kwargs)
    except (can.CanError, OSError, ValueError, TypeError, ImportError) as exc:
        detail = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise BusError(f"--bus: cannot open {spec}: {detail}") from None
    except Exception as exc:  # noqa: BLE001  (a vendor driver whose library is absent)
        # python-can 4.6's kvaser interface, without Kvaser's canlib installed, fails with
        # NameError: name 'canGetNumberOfChannels' is not defined
        text = str(exc).strip()
        detail = f"{type(exc).__name__}: {text.splitlines()[0] if text else ''}"
        raise BusError(
            f"--bus: cannot open {spec}: python-can's {spec.interface!r} driver "
            f"failed ({detail}); is the vendor's driver library installed?"
        ) from None
