"""The serial driver against a fake Arduino on a pseudo-terminal (os.openpty)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from zrob_imrl import load_config
from zrob_imrl.errors import DriverError
from zrob_imrl.robot import protocol as P
from zrob_imrl.robot.fakeboard import FakeBoard
from zrob_imrl.robot.serial import SerialDriver
from zrob_imrl.trajectory import Stroke, make_plan

from drivercheck import check_clock_map

pytest.importorskip("serial")


def plan_of(duration=0.3, n=2):
    strokes = [Stroke("right" if i % 2 == 0 else "left", 0.05 + 0.1 * i, 8.0, math.pi / 6, math.pi / 12)
               for i in range(n)]
    return make_plan(duration, ("right", "left"), strokes, {"right": 0.3, "left": 0.2})


def cfg_for(board, *extra):
    # generous: the fake board's heartbeat watchdog (3 heartbeats, 3 s) and the host's ACK,
    # STARTED and silence deadlines are real time, and a loaded machine may hold the PING
    # thread, the reader or the board for a good part of a second
    return load_config(overrides=[f"robot.serial.port={board.port}", "robot.serial.reply_timeout=1.0",
                                  "robot.serial.heartbeat=1.0", *extra])


def check_telemetry(tel, plan, arm, t_begin):
    """Each telemetry angle is the plan at the board's tick that computed it: between the
    previous stamp and its own (the board stamps a sample just after computing it)."""
    tt, angle = tel["telemetry_t"], tel["arms"][arm]["angle"]
    assert len(tt) >= 1 and np.all(np.diff(tt) > 0)
    lo = np.concatenate([[t_begin - 0.01], tt[:-1]])
    for a, b, got in zip(lo, tt, angle):
        grid = np.linspace(a - 0.001, b + 0.001, 2001)
        assert np.min(np.abs(plan.evaluate(arm, np.clip(grid, t_begin, None))[0] - got)) < 0.01


@pytest.fixture
def board():
    with FakeBoard() as b:
        yield b


def assert_same_plan(got, want):
    assert got is not None and got.arms == want.arms and len(got.strokes) == len(want.strokes)
    for a, b in zip(got.strokes, want.strokes):
        assert a.arm == b.arm
        for k in ("time", "f", "A", "B"):
            assert getattr(a, k) == pytest.approx(getattr(b, k), rel=1e-6, abs=1e-7)  # float32
    assert got.hold == pytest.approx(dict(want.hold))


def test_plan_round_trip():
    # pyserial empties the input buffer when it opens the port: the board boots (bootloader
    # noise, then READY) well after that, as an Uno does after the reset the opening causes,
    # however late a loaded machine opens it
    with FakeBoard(boot_delay=1.5) as board:
        _plan_round_trip(board)


def _plan_round_trip(board):
    plan = plan_of(1.0, n=15)   # three PLAN_STROKES frames
    with SerialDriver(cfg_for(board)) as drv:
        assert drv.ready_info[3] == "fakeboard"
        t = time.perf_counter()
        tel = drv.perform(plan, -0.1, 0.3)
        assert_same_plan(board.plan, plan)
        # the start timestamp, mapped from the board's clock, lies in the performance
        assert t < tel["start"] < time.perf_counter()
        check_clock_map(drv, tel, board, -0.1, 0.3)
        check_telemetry(tel, plan, "right", -0.1)
        assert drv.status()["state"] == "done"
    assert board.wait_idle() and board.motors_safe and board.received[-1].type == P.STOP
    assert drv.dropped == 1   # the bootloader noise before the banner


def test_garbage_and_crc_errors_are_dropped_and_resent(board):
    board.garbage_between = True
    board.corrupt_every = 5
    plan = plan_of(0.5, n=12)
    with SerialDriver(cfg_for(board, "robot.serial.retries=6")) as drv:
        for _ in range(2):
            try:
                drv.perform(plan, -0.05, 0.2)
            except DriverError as exc:  # a corrupted STARTED/DONE is lost: allowed, retake
                assert "in time" in str(exc)
        assert drv.dropped > 3
        assert_same_plan(board.plan, plan)


def test_unanswered_frame_is_resent(board):
    board.ignore_first = {P.PLAN_BEGIN, P.START}
    # exactly one resend each: the answer to it must not be mistaken for lost on a loaded machine
    with SerialDriver(cfg_for(board, "robot.serial.reply_timeout=3.0")) as drv:
        drv.perform(plan_of(), -0.05, 0.1)
    begins = [f for f in board.received if f.type == P.PLAN_BEGIN]
    assert len(begins) == 2 and begins[0].seq == begins[1].seq


def test_device_vanishing_mid_performance(board):
    board.vanish_after = 0.1
    drv = SerialDriver(cfg_for(board)).open()
    t = time.perf_counter()
    with pytest.raises(DriverError, match="vanished|write failed|closed") as err:
        drv.perform(plan_of(20.0, n=4), -0.1, 20.0)
    assert time.perf_counter() - t < 10.0   # it noticed, rather than waiting for the 20 s plan's DONE
    assert "watchdog stops the motors" in str(err.value)
    assert board.wait_idle() and board.motors_safe
    drv.close()   # closing a dead link is fine


def test_board_error_names_the_arm_and_stops(board):
    board.error_after = (0.05, 3, 1)
    with SerialDriver(cfg_for(board)) as drv:
        with pytest.raises(DriverError, match="arm 'left' reports motor fault: injected; STOP sent"):
            drv.perform(plan_of(3.0), -0.1, 3.0)
    assert board.wait_idle() and board.motors_safe
    assert any(f.type == P.STOP for f in board.received)


def test_limits_checked_before_anything_is_sent(board):
    with SerialDriver(cfg_for(board, "robot.max_angle=0.6")) as drv:
        n = len([f for f in board.received if f.type != P.PING])
        with pytest.raises(DriverError, match="nothing was sent"):
            drv.perform(plan_of(), -0.1, 0.3)
        assert len([f for f in board.received if f.type != P.PING]) == n


def test_board_refusal_is_reported(board):
    board.max_strokes = 3
    with SerialDriver(cfg_for(board)) as drv:
        drv.ready_info = drv.ready_info[:2] + (100,) + drv.ready_info[3:]   # host believes more
        with pytest.raises(DriverError, match="did not accept PLAN_BEGIN: NACK: plan too large"):
            drv.perform(plan_of(1.0, n=5), -0.1, 0.3)


def test_no_banner_and_missing_port(tmp_path):
    import os
    import tty

    master, slave = os.openpty()   # a silent device
    tty.setraw(slave)
    try:
        cfg = load_config(overrides=[f"robot.serial.port={os.ttyname(slave)}", "robot.serial.ready_timeout=0.3"])
        with pytest.raises(DriverError, match="no READY banner"):
            SerialDriver(cfg).open()
    finally:
        os.close(master)
        os.close(slave)
    with pytest.raises(DriverError, match="cannot open serial port"):
        SerialDriver(load_config(overrides=[f"robot.serial.port={tmp_path / 'nope'}"])).open()
    with pytest.raises(DriverError, match="robot.serial.port is not set"):
        SerialDriver(load_config()).open()


def test_roll_plan_round_trip(board):
    from zrob_imrl.trajectory import RollPlan

    roll = RollPlan(1.0, ("right", "left"), 8.0, 6.0, math.pi / 6, math.pi / 5, 0.3, 0.35, 1.0, 0.5, t0=0.1)
    with SerialDriver(cfg_for(board)) as drv:
        tel = drv.perform(roll, 0.0, 0.7)
        assert isinstance(board.plan, RollPlan)
        assert board.plan.wire() == pytest.approx(roll.wire(), rel=1e-6)   # float32 on the wire
        t = np.linspace(0.0, 0.7, 71)
        for arm in roll.arms:
            np.testing.assert_allclose(board.plan.evaluate(arm, t)[0], roll.evaluate(arm, t)[0], atol=1e-5)
        check_clock_map(drv, tel, board, 0.0, 0.7)
        with pytest.raises(DriverError, match="in this order"):
            drv.upload(RollPlan(1.0, ("left", "right"), 8.0, 6.0, 0.5, 0.5, 0.3, 0.3, 0.0, 0.5))


def test_a_heartbeat_woken_late_is_no_silent_board(board):
    """The host's heartbeat thread, not the board, was late: once every PING was answered,
    one wait between heartbeats lasts more than twice the silence limit (3 heartbeats +
    the reply timeout).  The board answered all it was sent: no fault, and a take runs."""
    import threading

    cfg = cfg_for(board, "robot.serial.heartbeat=0.5", "robot.serial.reply_timeout=0.5")
    limit = 3 * 0.5 + 0.5
    with SerialDriver(cfg) as drv:
        overslept, seq_at = threading.Event(), []

        class LateWait(threading.Event):
            def wait(self, timeout=None):
                if threading.current_thread().name == "zrob-serial-heartbeat" and not overslept.is_set():
                    end = time.monotonic() + 10
                    while (drv._ping_sent or not drv._pongs) and time.monotonic() < end:
                        time.sleep(0.005)   # every PING answered
                    time.sleep(2.5 * limit)
                    seq_at.append(drv._seq)
                    overslept.set()
                    return self.is_set()   # woken late, not stopped: the heartbeat goes on
                return super().wait(timeout)

        drv._stop = LateWait()
        end = time.monotonic() + 60
        while not overslept.is_set() and time.monotonic() < end:
            time.sleep(0.05)
        assert overslept.is_set()
        # two more PINGs written: the check after the late wait has run
        while (drv._seq - seq_at[0]) % 256 < 2 and drv._fault is None and time.monotonic() < end:
            time.sleep(0.01)
        assert drv._fault is None, drv._fault
        drv.perform(plan_of(), -0.05, 0.1)
    assert board.wait_idle() and board.motors_safe
