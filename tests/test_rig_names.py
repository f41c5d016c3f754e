"""One name for the controller in the rig's records (issue 27, item 3).

:class:`~throttlelab.rig.host.EcuInfo` and :class:`~throttlelab.rig.run.RigRun` call the
registry id ``controller``, as every other result class does; ``controller_id`` stays
readable as a read-only alias, and :meth:`RigHost.play` still takes its old keyword. The
host talks to a virtual ECU in lockstep over python-can's in-process ``virtual`` bus (real
frames through the bus contract); the MDF4 log is read back with asammdf itself.
"""

from __future__ import annotations

import dataclasses
import threading

import can
import numpy as np
import pytest
from asammdf import MDF

from throttlelab.controllers import design
from throttlelab.rig.contract import controller_code
from throttlelab.rig.ecu import VirtualEcu
from throttlelab.rig.ecu_loop import run_lockstep, warm_up
from throttlelab.rig.host import EcuInfo, RigError, RigHost
from throttlelab.rig.log import read_run, write_run
from throttlelab.rig.run import RigRun
from throttlelab.stepper import MODE_CLOSED_LOOP


@pytest.mark.parametrize("cls", [EcuInfo, RigRun])
def test_rig_records_name_the_controller_controller(cls):
    names = {f.name for f in dataclasses.fields(cls)}
    assert "controller" in names
    assert not any(n.endswith("controller_id") for n in names)
    alias = vars(cls)["controller_id"]
    assert isinstance(alias, property) and alias.fset is None


def test_ecu_info_alias_reads_the_field_and_cannot_be_set():
    info = EcuInfo("pi", 1, False)
    assert info.controller == "pi" and info.controller_id == "pi"
    with pytest.raises(AttributeError):
        info.controller_id = "lsf-i"  # type: ignore[misc]


@pytest.fixture
def lockstep_host(params):
    """A RigHost and a lockstep VirtualEcu (lsf-i, Ts 0.1 s) on one in-process bus."""
    channel = f"tl_rig_names_{id(params)}"
    ecu_bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    host_bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    designs = {"lsf-i": design("lsf-i", params, settling_time_s=0.1)}
    warm_up(designs, params, None)  # the kernels compiled before the host's 5 s lost timeout
    ecu = VirtualEcu(designs, params)
    stop = threading.Event()
    thread = threading.Thread(
        target=run_lockstep, args=(ecu, ecu_bus), kwargs={"stop": stop.is_set}, daemon=True
    )
    thread.start()
    host = RigHost(host_bus, f"virtual:{channel}", lockstep=True)
    try:
        yield host
    finally:
        host.send_off()
        stop.set()
        thread.join(timeout=30)  # hang guard only
        ecu_bus.shutdown()
        host_bus.shutdown()
    assert not thread.is_alive()


def _play(host: RigHost, n: int, **names) -> RigRun:
    return host.play(
        name="hold",
        n=n,
        mode=MODE_CLOSED_LOOP,
        demand=np.full(n, 0.5),
        controller_code=controller_code("lsf-i"),
        settling_time_s=0.1,
        **names,
    )


def test_play_records_the_controller_under_both_keywords(lockstep_host, tmp_path):
    info = lockstep_host.wait_for_ecu(30.0)
    assert (info.controller, info.controller_id) == ("lsf-i", "lsf-i")
    new = _play(lockstep_host, 20, controller="lsf-i")
    assert new.complete and new.n_samples == 20
    assert (new.controller, new.controller_id) == ("lsf-i", "lsf-i")
    assert new.meta["ecu_controller"] == "lsf-i"
    old = _play(lockstep_host, 20, controller_id="lsf-i")  # the keyword of earlier callers
    assert old.controller == "lsf-i" and old.complete
    with pytest.raises(RigError, match=r"^controller: 'pi' and its old name controller_id"):
        _play(lockstep_host, 5, controller="pi", controller_id="lsf-i")

    path = write_run(new, tmp_path / "hold.mf4")
    with MDF(str(path)) as mdf:
        header = str(mdf.header.comment)
    assert "lsf-i" in header and "controller_id" not in header
    back = read_run(path)
    assert back.controller == "lsf-i" and back.settling_time_s == 0.1
    np.testing.assert_array_equal(back.angle_rad, new.angle_rad)
