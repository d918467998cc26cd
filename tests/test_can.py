"""The CAN driver against simulated AK motors on python-can's in-process virtual bus.

No test here touches a network address: ``interface="virtual"`` is a queue in this process.
"""

from __future__ import annotations

import _thread
import math
import threading
import time
import uuid

import numpy as np
import pytest

from zrob_imrl import load_config
from zrob_imrl.errors import DriverError
from zrob_imrl.robot import mit
from zrob_imrl.robot.can import CanDriver
from zrob_imrl.robot.sim import SimAkMotors
from zrob_imrl.trajectory import Stroke, make_plan

can = pytest.importorskip("can")


@pytest.fixture
def channel():
    return f"zrob-test-{uuid.uuid4().hex}"


def make_cfg(channel, *extra):
    return load_config(overrides=["robot.can.interface=virtual", f"robot.can.channel={channel}",
                                  "robot.lead=0.05", "robot.can.motors.1.model=AK80-9", *extra])


@pytest.fixture
def sim(channel):
    with SimAkMotors(channel, {1: "AK80-6", 2: "AK80-9"}) as s:
        yield s


def short_plan(duration=0.3):
    strokes = [Stroke("right", 0.1, 8.0, math.pi / 6, math.pi / 12),
               Stroke("left", 0.2, 6.0, math.pi / 5, math.pi / 12)]
    return make_plan(duration, ("right", "left"), strokes)


def settle(cond, timeout=1.0):
    """Wait until the simulated motors (their own thread) have processed what was sent."""
    end = time.monotonic() + timeout
    while not cond() and time.monotonic() < end:
        time.sleep(0.005)
    return cond()


def test_frames_decoded_by_the_motor_match_the_plan(channel, sim):
    cfg = make_cfg(channel)
    plan = short_plan()
    with CanDriver(cfg) as drv:
        tel = drv.perform(plan, -0.1, 0.3)
    assert settle(lambda: sim[1].specials == ["enter", "exit"] and sim[2].specials == ["enter", "exit"])
    assert tel["misses"] <= 5  # the bench measures timing; this test checks the data
    t = tel["t"]
    for arm, mid, model in (("right", 1, "AK80-6"), ("left", 2, "AK80-9")):
        got = np.array([c[1] for c in sim[mid].commands])
        # the stream (setpoints skipped by a late tick are not sent), then the zero-torque
        # command of the safe stop
        sent = tel["sent"]
        assert len(got) == sent.sum() + 1
        stream = got[:-1]
        q = mit.step(-12.5, 12.5, 16)
        np.testing.assert_allclose(stream, tel["arms"][arm]["command"][sent], atol=q / 2 + 1e-9)
        after = t[sent] >= -0.1 - 1e-9
        want = plan.evaluate(arm, t[sent][after])[0]
        assert np.max(np.abs(stream[after] - want)) <= q / 2 + 1e-9
        kp = np.array([c[3] for c in sim[mid].commands])
        assert np.allclose(kp[:-1], 40.0, atol=500 / 4095) and sim[mid].commands[-1][3] == 0.0
        assert sim[mid].commands[-1][4] == 0.0 and abs(sim[mid].commands[-1][5]) < 18 / 4095 * 2
        # the motor followed: telemetry holds its replies
        meas = tel["arms"][arm]["angle"]
        assert np.nanmax(np.abs(meas[-20:] - want[-20:])) < 0.1
    assert tel["rate"] == pytest.approx(500.0, rel=0.02)


def test_frames_use_standard_ids(channel, sim):
    spy = can.Bus(interface="virtual", channel=channel)
    try:
        with CanDriver(make_cfg(channel)):
            pass
        seen = []
        while (msg := spy.recv(timeout=0.05)) is not None:
            seen.append(msg)
        sent = [m for m in seen if m.arbitration_id in (1, 2) and bytes(m.data)[:7] == b"\xff" * 7]
        assert sent and all(not m.is_extended_id for m in sent)
        assert {bytes(m.data) for m in sent} == {mit.ENTER, mit.EXIT}
    finally:
        spy.shutdown()


def test_six_byte_replies(channel, sim):
    sim[1].short_replies = True
    with CanDriver(make_cfg(channel)) as drv:
        tel = drv.perform(short_plan(0.1), -0.05, 0.1)
    assert np.all(np.isnan(tel["arms"]["right"]["temperature"]))
    assert drv.motors["right"].short_replies > 0


def _fault_during(channel, sim, fault, match, *extra):
    cfg = make_cfg(channel, *extra)
    drv = CanDriver(cfg).open()
    timer = threading.Timer(0.15, fault)
    timer.start()
    t = time.perf_counter()
    try:
        with pytest.raises(DriverError, match=match) as err:
            drv.perform(short_plan(3.0), -0.1, 3.0)
        assert time.perf_counter() - t < 1.0
    finally:
        timer.cancel()
        drv.close()
    # safe stop: a zero-torque command, then exit motor mode, for every motor
    assert settle(lambda: all(sim[m].specials[-1] == "exit" for m in (1, 2)))
    for mid in (1, 2):
        last = sim[mid].commands[-1]
        assert last[3] == 0.0 and last[4] == 0.0 and abs(last[5]) < 0.01
        assert sim[mid].specials[-1] == "exit" and not sim[mid].enabled
    return err.value


def test_silent_motor_stops_everything(channel, sim):
    err = _fault_during(channel, sim, lambda: setattr(sim[2], "silent", True),
                        r"motor 'left' \(CAN id 2\) did not reply", "robot.can.reply_timeout=0.03")
    assert "commanded safe" in str(err)


def test_motor_error_code(channel, sim):
    _fault_during(channel, sim, lambda: setattr(sim[1], "error", 2),
                  r"motor 'right' \(CAN id 1\) reports error 2: over current")


def test_over_temperature(channel, sim):
    _fault_during(channel, sim, lambda: setattr(sim[2], "temperature", 95.0),
                  r"motor 'left' .* over temperature: 95 degC > robot.max_temperature = 70")


def test_exception_in_the_receiver_reaches_the_caller(channel, sim, monkeypatch):
    def boom():
        monkeypatch.setattr(CanDriver, "_on_message", lambda self, msg: 1 / 0)
    _fault_during(channel, sim, boom, "CAN receiver failed: ZeroDivisionError")


def test_ctrl_c_stops_the_motors(channel, sim):
    drv = CanDriver(make_cfg(channel)).open()
    timer = threading.Timer(0.15, _thread.interrupt_main)
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            drv.perform(short_plan(3.0), -0.1, 3.0)
        assert settle(lambda: sim[1].specials[-1] == "exit" and sim[2].specials[-1] == "exit")
    finally:
        timer.cancel()
        drv.close()


def test_limits_are_checked_before_anything_is_sent(channel, sim):
    cfg = make_cfg(channel, "robot.max_angle=0.5")
    with CanDriver(cfg) as drv:
        before = len(sim[1].commands), len(sim[2].commands)
        with pytest.raises(DriverError, match=r"arm 'right'.*outside robot.min_angle..max_angle.*nothing was sent"):
            drv.perform(short_plan(), -0.1, 0.3)
        time.sleep(0.05)
        assert (len(sim[1].commands), len(sim[2].commands)) == before
    cfg = make_cfg(channel, "robot.max_velocity=5")
    with CanDriver(cfg) as drv, pytest.raises(DriverError, match="exceeds robot.max_velocity = 5"):
        drv.perform(short_plan(), -0.1, 0.3)


def test_setpoints_beyond_the_motors_mit_range_are_refused(channel, sim):
    with CanDriver(make_cfg(channel, "robot.can.motors.0.v_max=10")) as drv:
        with pytest.raises(DriverError, match=r"motor 'right' .* beyond its MIT ranges .*nothing was sent"):
            drv.perform(short_plan(), -0.1, 0.3)


def test_no_motor_answering(channel):
    with pytest.raises(DriverError, match=r"motor 'right' \(CAN id 1\) did not answer enter-motor-mode"):
        CanDriver(make_cfg(channel)).open()


def test_unconfigured_or_bad_interface():
    with pytest.raises(DriverError, match="robot.can.interface is not set"):
        CanDriver(load_config()).open()
    with pytest.raises(DriverError, match="cannot open CAN interface 'socketcan' channel 'zrobnope0'"):
        CanDriver(load_config(overrides=["robot.can.interface=socketcan",
                                         "robot.can.channel=zrobnope0"])).open()


def test_plan_arm_without_motor(channel, sim):
    plan = make_plan(0.2, ("right", "third"), [Stroke("third", 0.1, 8.0, 0.5, 0.2)])
    with CanDriver(make_cfg(channel)) as drv, pytest.raises(DriverError, match="'third'"):
        drv.perform(plan, 0.0, 0.2)


def test_sim_motors_in_process_demo(channel):
    cfg = make_cfg(channel, "robot.can.sim_motors=true")
    with CanDriver(cfg) as drv:
        tel = drv.perform(short_plan(0.1), -0.05, 0.1)
        assert drv._sim is not None and tel["replies"]["right"] > 50
    assert drv._sim is None
    with pytest.raises(DriverError, match="needs robot.can.interface = virtual"):
        CanDriver(load_config(overrides=["robot.can.sim_motors=true", "robot.can.interface=socketcan"])).open()
