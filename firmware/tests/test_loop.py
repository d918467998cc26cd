"""Firmware in the loop: the Uno image runs in simavr and zrob_imrl's SerialDriver drives it.

``make -C firmware test`` builds the image (``build/avr/uno/zrob.elf``) and the harness
(``build/sim/zrob_sim``: UART0 on a pseudo-terminal, an emulated MCP2515 on the SPI bus
with stub AK motors behind it), then runs this file.  The harness logs what reaches the
motors in simulated microseconds, so timing (control ticks, the heartbeat watchdog, the
reply timeout) is judged in the chip's own time, not in the host's.
"""

from __future__ import annotations

import math
import re
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from zrob_imrl import load_config
from zrob_imrl.errors import DriverError
from zrob_imrl.robot import protocol as P
from zrob_imrl.robot.serial import SerialDriver
from zrob_imrl.trajectory import RollPlan, Stroke, make_plan

FIRMWARE = Path(__file__).resolve().parent.parent
ELF = FIRMWARE / "build" / "avr" / "uno" / "zrob.elf"
SIM = FIRMWARE / "build" / "sim" / "zrob_sim"
CONTROL_US = 4000        # ZROB_CONTROL_US in zrob_arduino/config.h
REPLY_TIMEOUT_US = 20000  # ZROB_REPLY_TIMEOUT_US
P_MAX = 12.5             # AK80-6 MIT position range, the firmware's default model


class Sim:
    """One simulated Uno with its CAN shield and two stub motors (ids 1 and 2)."""

    def __init__(self, tmp_path: Path, *args: str) -> None:
        if not (ELF.exists() and SIM.exists()):
            pytest.fail("build the image and the harness first: make -C firmware avr sim")
        self.log = tmp_path / "sim.log"
        self.stderr = open(tmp_path / "sim.err", "w+")
        self.proc = subprocess.Popen([str(SIM), "--log", str(self.log), *args, str(ELF)],
                                     stdout=subprocess.PIPE, stderr=self.stderr, text=True)
        self.port = ""
        for line in self.proc.stdout:   # simavr prints what it loaded, then the harness its pty
            if line.startswith("pty "):
                self.port = line.split()[1]
                break
        if not self.port:
            self.stderr.seek(0)
            pytest.fail(f"harness did not start: {self.stderr.read()}")

    def events(self) -> list[tuple[float, str]]:
        out = []
        for line in self.log.read_text().splitlines():
            us, _, rest = line.partition(" ")
            out.append((float(us), rest))
        return out

    def commands(self, motor: int) -> list[tuple[float, dict[str, float]]]:
        """(sim us, fields) of every MIT command that reached ``motor``."""
        pat = re.compile(rf"motor {motor} cmd (.*)")
        out = []
        for us, ev in self.events():
            m = pat.match(ev)
            if m:
                out.append((us, {k: float(v) for k, v in (kv.split("=") for kv in m.group(1).split()
                                                          if "=" in kv)}))
        return out

    def times(self, what: str) -> list[float]:
        return [us for us, ev in self.events() if ev == what]

    def close(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.proc.stdout.close()
        self.stderr.close()


@pytest.fixture
def sim(tmp_path, request):
    s = Sim(tmp_path, *getattr(request, "param", ()))
    yield s
    s.close()


def wait_for(cond, timeout: float = 30.0) -> bool:
    """Poll ``cond`` until it holds or ``timeout`` (host) seconds pass: the simulated chip
    runs at most at real time and slower on a loaded host, so waits are for events."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.01)
    return cond()


def cfg_for(sim: Sim, *extra: str):
    return load_config(overrides=[f"robot.serial.port={sim.port}", *extra])


def plan_of(n: int = 8, duration: float = 1.0):
    """Strokes alternating between the arms, 8 Hz, A = pi/6, B = pi/12 (26 rad/s peaks)."""
    strokes = [Stroke("right" if i % 2 == 0 else "left", 0.1 + 0.1 * i, 8.0, math.pi / 6, math.pi / 12)
               for i in range(n)]
    return make_plan(duration, ("right", "left"), strokes, {"right": 0.3, "left": 0.2})


def test_banner_after_boot_with_the_motors_safe(sim):
    with SerialDriver(cfg_for(sim)) as drv:
        assert drv.ready_info == (1, 2, 32, "zrob-uno")
        assert drv.status()["state"] == "idle"
    ev = sim.events()
    first_host = next(us for us, e in ev if e == "host_frame")
    boot = [e for us, e in ev if us < first_host and e.startswith("motor")]
    # at power-up each motor gets a zero-torque command and leaves motor mode; none enters it
    assert "motor 1 exit" in boot and "motor 2 exit" in boot
    assert not any(e.endswith("enter") for _, e in ev)


def test_plan_plays_on_the_chip_at_its_control_rate(sim):
    plan = plan_of()
    t_begin, t_end = -0.1, 1.0
    with SerialDriver(cfg_for(sim)) as drv:
        tel = drv.perform(plan, t_begin, t_end)
        assert drv.status()["state"] == "done"
    assert tel["overruns"] == 0 and 0 < tel["max_loop_us"] < CONTROL_US
    assert tel["end"] - tel["start"] == pytest.approx(t_end - t_begin, abs=0.002)
    assert (tel["board_end_us"] - tel["board_start_us"]) % 2**32 == pytest.approx(1e6 * (t_end - t_begin),
                                                                                 abs=CONTROL_US)
    # telemetry every 20 ms, measured angles following the plan (the stub motor lags 5 ms)
    tt = tel["telemetry_t"]
    assert len(tt) == pytest.approx((t_end - t_begin) / 0.02, abs=2)
    assert np.median(np.diff(tt)) == pytest.approx(0.02, abs=0.001)
    lag = plan.evaluate("right", tt - 0.005)[0]
    assert np.median(np.abs(tel["arms"]["right"]["angle"] - lag)) < 0.05

    check_setpoints(sim, tel, plan, t_begin, t_end)
    # closing sends STOP: both motors leave motor mode
    last_cmd = max(us for us, c in sim.commands(1) if c["kp"] > 0)
    assert any(us > last_cmd for us in sim.times("motor 1 exit"))
    assert any(us > last_cmd for us in sim.times("motor 2 exit"))


def test_roll_plays_on_the_chip(sim):
    # the two arms half a period apart, 10 Hz, from t0 = 0.1 s for 0.8 s
    roll = RollPlan(1.0, ("right", "left"), 10.0, 10.0, 0.5, 0.5, 0.3, 0.3, math.pi, 0.8, t0=0.1)
    with SerialDriver(cfg_for(sim)) as drv:
        tel = drv.perform(roll, 0.0, 1.0)
    assert tel["overruns"] == 0 and tel["max_loop_us"] < CONTROL_US
    check_setpoints(sim, tel, roll, 0.0, 1.0)


def tick_setpoints(sim: Sim, tel: dict, motor: int, t_begin: float, t_end: float):
    """The MIT commands ``motor`` received during the take, the chip's control tick (4 ms
    grid from STARTED) each arrived in, and how long after its tick's start (sim us)."""
    start_us = tel["board_start_us"]
    n_ticks = int(round((t_end - t_begin) * 1e6 / CONTROL_US)) + 1
    cmds = [(us, c) for us, c in sim.commands(motor) if start_us <= us < start_us + n_ticks * CONTROL_US]
    ticks = [int((us - start_us) // CONTROL_US) for us, _ in cmds]
    latency = np.array([us - start_us - k * CONTROL_US for (us, _), k in zip(cmds, ticks)])
    return cmds, ticks, latency, n_ticks


def check_setpoints(sim: Sim, tel: dict, plan, t_begin: float, t_end: float) -> None:
    """Every setpoint the motors received, on the chip's 4 ms grid from STARTED, is the plan."""
    for motor, arm in ((1, "right"), (2, "left")):
        cmds, ticks, latency, n_ticks = tick_setpoints(sim, tel, motor, t_begin, t_end)
        # one setpoint per tick, sent within its own tick (simulated time); how soon after
        # the tick's start (~1 ms for arm 0, ~2 ms for arm 1) is a budget that
        # benchmarks/bench_firmware.py reports, not a behaviour
        assert ticks == list(range(n_ticks)), f"motor {motor}: one setpoint per tick"
        assert np.all((latency >= 0) & (latency < CONTROL_US))
        t = t_begin + np.arange(n_ticks) * CONTROL_US * 1e-6
        angle, vel, _ = plan.evaluate(arm, t)
        p = np.array([c["p"] for _, c in cmds])
        v = np.array([c["v"] for _, c in cmds])
        assert np.max(np.abs(p - angle)) < 2 * P_MAX / 65535 + 1e-4   # 16-bit position quantum
        assert np.max(np.abs(v - vel)) < 2 * 76.0 / 4095 + 1e-3       # 12-bit velocity quantum
        assert all(c["kp"] == pytest.approx(40.0, abs=0.07) and c["kd"] == pytest.approx(1.0, abs=0.002)
                   for _, c in cmds)


def test_garbage_frames_are_dropped_and_the_board_keeps_working(sim):
    plan = plan_of(n=4, duration=0.6)
    with SerialDriver(cfg_for(sim)) as drv:
        before = drv.status()["errors"]
        bad_crc = bytearray(P.encode_frame(P.PING, 7, b""))
        bad_crc[2] ^= 0x41                       # corrupt the CRC, keep it nonzero
        junk = (b"\x13\x37 line noise \x00" + bytes(bad_crc) + bytes(range(1, 201)) + b"\x00"
                + b"\x05\x01\x00")               # COBS block with a zero inside
        with drv._write_lock:
            drv._port.write(junk)
        # the board counts them as the bytes arrive: ask until it has (or long enough)
        assert wait_for(lambda: drv.status()["errors"] - before >= 4)
        assert drv.status()["errors"] - before == 4
        tel = drv.perform(plan, -0.05, 0.6)
        assert tel["overruns"] == 0


def watchdog_reaction(sim: Sim, heartbeat: float) -> tuple[int, float, list[float]]:
    """Start a plan, then let the host go quiet (no more PINGs) until the board reports
    its heartbeat watchdog.  Returns the watchdog (ms), the simulated ms from the last
    host frame to the first motor's exit, and the exits after it (sim us)."""
    cfg = cfg_for(sim, f"robot.serial.heartbeat={heartbeat}")
    watchdog_ms = int(round(3 * heartbeat * 1e3))
    drv = SerialDriver(cfg).open()
    try:
        drv.upload(plan_of(n=10, duration=3.0))
        drv.request(P.START, P.start(-0.1, 3.0, 50, watchdog_ms))
        drv._next_event((P.STARTED,), time.perf_counter() + 10.0, "STARTED")   # it plays
        drv._stop.set()                          # the host goes quiet: no more PINGs
        for t in drv._threads:
            t.join(5.0)
        deframer, errors = P.Deframer(), []

        def heard_the_watchdog():
            errors.extend(P.parse_error(f.body) for f in deframer.feed(drv._port.read(4096))
                          if f.type == P.ERROR)
            return (2, 0xFF, "heartbeat lost") in errors

        assert wait_for(heard_the_watchdog), errors
    finally:
        drv._port.close()
    last_host = max(sim.times("host_frame"))
    exits = [us for us in sim.times("motor 1 exit") + sim.times("motor 2 exit") if us > last_host]
    return watchdog_ms, (min(exits) - last_host) / 1e3 if exits else math.nan, exits


@pytest.mark.parametrize("heartbeat", [0.2])
def test_heartbeat_watchdog_stops_the_motors_in_simulated_time(sim, heartbeat):
    watchdog_ms, quiet_ms, exits = watchdog_reaction(sim, heartbeat)
    assert len(exits) == 2
    # in simulated time, so the host's load cannot move it: never before the watchdog; the
    # last PING may wait for a tick in progress (< 2 ms) before it is handled, the check
    # runs on the next loop pass (after at most one more tick), then two CAN frames per motor
    assert watchdog_ms <= quiet_ms <= watchdog_ms + 5, quiet_ms
    for motor in (1, 2):
        assert not [us for us, c in sim.commands(motor) if us > max(exits) and c["kp"] > 0]


@pytest.mark.parametrize("sim, arm, text", [
    (("--motor-error", "2", "2", "300"), "left", "over current"),
    (("--motor-temp", "1", "85"), "right", "temperature limit"),
    (("--silent-motor", "1", "300"), "right", "does not reply"),
], indirect=["sim"], ids=["motor-error", "over-temperature", "silent-motor"])
def test_motor_faults_stop_both_motors(sim, arm, text):
    with SerialDriver(cfg_for(sim)) as drv:
        with pytest.raises(DriverError, match=rf"arm '{arm}' reports .*{text}"):
            drv.perform(plan_of(), -0.1, 1.0)
        assert drv.status()["state"] == "fault"
    ev = sim.events()
    enter = min(us for us, e in ev if e.endswith("enter"))
    exit_ = {m: min(us for us, e in ev if e == f"motor {m} exit" and us > enter) for m in (1, 2)}
    assert abs(exit_[1] - exit_[2]) < 5000            # both stopped together
    if text == "does not reply":                       # silent since 300 ms after entering
        last = max(us for us, e in ev if e.startswith("motor 1 reply"))
        assert REPLY_TIMEOUT_US <= exit_[1] - last <= REPLY_TIMEOUT_US + 5000


@pytest.mark.parametrize("sim", [("--no-can",)], indirect=True)
def test_missing_can_controller_is_reported_and_nothing_starts(sim):
    with SerialDriver(cfg_for(sim)) as drv:
        with pytest.raises(DriverError, match="not allowed in this state"):
            drv.perform(plan_of(n=2, duration=0.4), -0.05, 0.4)
        assert (5, 0xFF, "MCP2515 CAN controller not answering on SPI") in drv.board_errors
    assert not sim.commands(1) and not sim.times("motor 1 enter")
