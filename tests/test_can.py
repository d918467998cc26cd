"""The CAN driver against simulated AK motors on python-can's in-process virtual bus.

No test here touches a network address: ``interface="virtual"`` is a queue in this process.
"""

from __future__ import annotations

import math
import os
import signal
import threading
import time
import uuid

import numpy as np
import pytest

from zrob_imrl import load_config
from zrob_imrl.errors import DriverError
from zrob_imrl.robot import mit
from zrob_imrl.robot.can import CanDriver
from zrob_imrl.robot.driver import sleep_until
from zrob_imrl.robot.sim import SimAkMotors
from zrob_imrl.trajectory import Stroke, make_plan

from drivercheck import check_timeline

can = pytest.importorskip("can")


@pytest.fixture
def channel():
    return f"zrob-test-{uuid.uuid4().hex}"


def make_cfg(channel, *extra):
    # a generous reply timeout: a loaded machine may starve the simulated motors' thread;
    # the tests of a silent motor set their own
    return load_config(overrides=["robot.can.interface=virtual", f"robot.can.channel={channel}",
                                  "robot.lead=0.05", "robot.can.motors.1.model=AK80-9",
                                  "robot.can.reply_timeout=1.0", *extra])


@pytest.fixture
def sim(channel):
    with SimAkMotors(channel, {1: "AK80-6", 2: "AK80-9"}) as s:
        yield s


def short_plan(duration=0.3):
    strokes = [Stroke("right", 0.1, 8.0, math.pi / 6, math.pi / 12),
               Stroke("left", 0.2, 6.0, math.pi / 5, math.pi / 12)]
    return make_plan(duration, ("right", "left"), strokes)


def settle(cond, timeout=10.0):
    """Wait until the simulated motors (their own thread) have processed what was sent."""
    end = time.monotonic() + timeout
    while not cond() and time.monotonic() < end:
        time.sleep(0.005)
    return cond()


def test_frames_decoded_by_the_motor_match_the_plan(channel, sim):
    cfg = make_cfg(channel)
    plan = short_plan(0.5)    # at rest from 0.3 s: the motors settle before the end
    with CanDriver(cfg) as drv:
        tel = drv.perform(plan, -0.1, 0.5)
    assert settle(lambda: sim[1].specials == ["enter", "exit"] and sim[2].specials == ["enter", "exit"])
    check_timeline(tel)
    t, sent = tel["t"], tel["sent"]
    q = mit.step(-12.5, 12.5, 16)
    for arm, mid, model in (("right", 1, "AK80-6"), ("left", 2, "AK80-9")):
        got = np.array([c[1] for c in sim[mid].commands])
        # the stream (setpoints skipped by a late tick are not sent), then the zero-torque
        # command of the safe stop
        assert len(got) == sent.sum() + 1
        stream = got[:-1]
        np.testing.assert_allclose(stream, tel["arms"][arm]["command"][sent], atol=q / 2 + 1e-9)
        after = t[sent] >= -0.1 - 1e-9
        want = plan.evaluate(arm, t[sent][after])[0]
        assert np.max(np.abs(stream[after] - want)) <= q / 2 + 1e-9
        # each frame reached the motor after the tick that sent it
        received = np.array([c[0] for c in sim[mid].commands[:-1]])
        assert np.all(received >= tel["sent_at"][sent])
        kp = np.array([c[3] for c in sim[mid].commands])
        assert np.allclose(kp[:-1], 40.0, atol=500 / 4095) and sim[mid].commands[-1][3] == 0.0
        assert sim[mid].commands[-1][4] == 0.0 and abs(sim[mid].commands[-1][5]) < 18 / 4095 * 2
        # the motor followed: telemetry holds its replies (at rest from 0.3 s; the last
        # setpoint is always sent)
        rest = sent & (t >= 0.45)
        meas = tel["arms"][arm]["angle"][rest]
        assert np.isfinite(meas).any()
        assert np.nanmax(np.abs(meas - plan.evaluate(arm, t[rest])[0])) < 0.1
        assert 0 < tel["replies"][arm] <= sent.sum() + 1   # + the answer to enter-motor-mode


def test_late_ticks_are_counted_and_overdue_setpoints_skipped(channel, sim):
    """The miss and skip rules on a deterministic clock: the wait function wakes on time
    but reports tick 30 as 0.7 periods late (a miss) and tick 60 as 3.2 periods late (a
    miss that skips setpoints 60-62 and sends 63, the one due then)."""
    period = 1 / 500
    first = []

    def wait(deadline):
        sleep_until(deadline)
        first.append(deadline)
        k = round((deadline - first[0]) / period)
        return deadline + {30: 0.7, 60: 3.2}.get(k, 0.0) * period

    plan = short_plan()
    with CanDriver(make_cfg(channel), wait=wait) as drv:
        tel = drv.perform(plan, -0.1, 0.3)
    assert tel["misses"] == 2 and tel["skipped"] == 3
    assert np.flatnonzero(~tel["sent"]).tolist() == [60, 61, 62]
    assert tel["sent_at"][63] == pytest.approx(first[0] + 63.2 * period, abs=1e-9)
    check_timeline(tel)
    assert settle(lambda: sim[1].specials == ["enter", "exit"])
    got = np.array([c[1] for c in sim[1].commands[:-1]])
    np.testing.assert_allclose(got, tel["arms"]["right"]["command"][tel["sent"]], atol=mit.step(-12.5, 12.5, 16))


def test_a_host_tick_woken_late_is_no_silent_motor(channel, sim):
    """The host, not the motor, was late: tick 30 reports waking 3 reply timeouts after its
    deadline, once both motors have answered every earlier command.  The motors answered
    all they were sent, so the take completes (the overdue setpoints are skipped, the last
    one is sent) instead of a "did not reply" stop."""
    period, timeout = 1 / 500, 1.0
    first, drv = [], None

    def wait(deadline):
        sleep_until(deadline)
        first.append(deadline)
        if round((deadline - first[0]) / period) == 30:
            assert sim.wait_idle() and settle(lambda: all(   # every frame handled and its reply received
                m.replies == len(sim[m.motor_id].commands) + len(sim[m.motor_id].specials)
                for m in drv.motors.values()))
            return deadline + 3 * timeout
        return deadline

    with CanDriver(make_cfg(channel, f"robot.can.reply_timeout={timeout}"), wait=wait) as drv:
        tel = drv.perform(short_plan(), -0.1, 0.3)
    assert tel["misses"] >= 1 and tel["sent"][-1] and not tel["sent"][31:-1].any()
    check_timeline(tel)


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
    """``fault()`` once the motors are receiving the setpoints of a 10 s plan (an event,
    not a timer a loaded machine may fire late); the driver must raise ``match`` and stop."""
    cfg = make_cfg(channel, *extra)
    drv = CanDriver(cfg).open()
    before = len(sim[1].commands)
    fired = threading.Event()

    def fault_once_streaming():
        if settle(lambda: len(sim[1].commands) > before + 10):
            fault()
            fired.set()

    plan = short_plan(10.0)
    try:
        with pytest.raises(DriverError, match=match) as err:
            drv.perform(plan, -0.1, 10.0,
                        on_start=lambda start: threading.Thread(target=fault_once_streaming, daemon=True).start())
        assert fired.is_set()
    finally:
        drv.close()
    # safe stop: a zero-torque command, then exit motor mode, for every motor
    assert settle(lambda: all(sim[m].specials[-1] == "exit" for m in (1, 2)))
    for mid in (1, 2):
        last = sim[mid].commands[-1]
        assert last[3] == 0.0 and last[4] == 0.0 and abs(last[5]) < 0.01
        assert sim[mid].specials[-1] == "exit" and not sim[mid].enabled
    # it stopped at the fault, not at the end of the plan (5050 setpoints and the lead)
    assert len(sim[1].commands) - before - 1 < 10.1 * 500 / 2
    return err.value


def test_silent_motor_stops_everything(channel, sim):
    err = _fault_during(channel, sim, lambda: setattr(sim[2], "silent", True),
                        r"motor 'left' \(CAN id 2\) did not reply", "robot.can.reply_timeout=0.2")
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
    """A real SIGINT once the motors are receiving setpoints.  Python's own handler is put
    in place for it: a test run started in the background by a non-interactive shell
    inherits SIGINT ignored, and Ctrl-C then raises nothing (that is the shell's doing,
    not the driver's)."""
    fired = threading.Event()

    def interrupt_once_streaming():
        if settle(lambda: len(sim[1].commands) > 10):
            fired.set()
            os.kill(os.getpid(), signal.SIGINT)

    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        drv = CanDriver(make_cfg(channel)).open()
        try:
            with pytest.raises(KeyboardInterrupt):
                drv.perform(short_plan(10.0), -0.1, 10.0,
                            on_start=lambda start: threading.Thread(target=interrupt_once_streaming).start())
            assert fired.is_set()
            assert settle(lambda: sim[1].specials[-1] == "exit" and sim[2].specials[-1] == "exit")
            assert len(sim[1].commands) < 10.1 * 500 / 2   # stopped early, not at the plan's end
        finally:
            drv.close()
    finally:
        signal.signal(signal.SIGINT, old)


def test_limits_are_checked_before_anything_is_sent(channel, sim):
    cfg = make_cfg(channel, "robot.max_angle=0.5")
    with CanDriver(cfg) as drv:
        before = len(sim[1].commands), len(sim[2].commands)
        with pytest.raises(DriverError, match=r"arm 'right'.*outside robot.min_angle..max_angle.*nothing was sent"):
            drv.perform(short_plan(), -0.1, 0.3)
        drv.set_zero()   # a marker: the motors handle frames in order
        assert settle(lambda: sim[1].specials[-1] == "zero" and sim[2].specials[-1] == "zero")
        assert (len(sim[1].commands), len(sim[2].commands)) == before
    cfg = make_cfg(channel, "robot.max_velocity=5")
    with CanDriver(cfg) as drv, pytest.raises(DriverError, match="exceeds robot.max_velocity = 5"):
        drv.perform(short_plan(), -0.1, 0.3)


def test_prepare_packs_the_take_before_perform_streams_it(channel, sim):
    plan = short_plan()
    with CanDriver(make_cfg(channel)) as drv:
        drv.prepare(plan, -0.1, 0.3)
        assert drv._prepared is not None            # packed: perform only streams
        lead = drv.lead_time(plan, -0.1)
        tel = drv.perform(plan, -0.1, 0.3)
        assert drv._prepared is None and lead == pytest.approx(0.005 + tel["lead"])
    check_timeline(tel)
    assert settle(lambda: sim[1].specials == ["enter", "exit"])
    np.testing.assert_allclose([c[1] for c in sim[1].commands[:-1]],
                               tel["arms"]["right"]["command"][tel["sent"]], atol=mit.step(-12.5, 12.5, 16))
    np.testing.assert_allclose(tel["arms"]["right"]["command"][tel["t"] >= -0.1 - 1e-9],
                               plan.evaluate("right", tel["t"][tel["t"] >= -0.1 - 1e-9])[0], atol=1e-12)
    with CanDriver(make_cfg(channel, "robot.max_angle=0.5")) as drv:
        with pytest.raises(DriverError, match="nothing was sent"):
            drv.prepare(plan, -0.1, 0.3)


def test_setpoints_beyond_the_motors_mit_range_are_refused(channel, sim):
    with CanDriver(make_cfg(channel, "robot.can.motors.0.v_max=10")) as drv:
        with pytest.raises(DriverError, match=r"motor 'right' .* beyond its MIT ranges .*nothing was sent"):
            drv.perform(short_plan(), -0.1, 0.3)


def test_no_motor_answering(channel):
    with pytest.raises(DriverError, match=r"motor 'right' \(CAN id 1\) did not answer enter-motor-mode"):
        CanDriver(make_cfg(channel, "robot.can.reply_timeout=0.05")).open()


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
        assert drv._sim is not None and tel["replies"]["right"] > 0
        assert np.isfinite(tel["arms"]["right"]["angle"]).any()
    assert drv._sim is None
    with pytest.raises(DriverError, match="needs robot.can.interface = virtual"):
        CanDriver(load_config(overrides=["robot.can.sim_motors=true", "robot.can.interface=socketcan"])).open()
