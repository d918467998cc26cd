"""``zrob check``: each step and each failure, on the simulated AK motors (python-can
virtual bus), the Python board on a pseudo-terminal, and the real PortAudio/ALSA path
with a ``file`` PCM as the microphone (in a subprocess, as in test_capture.py).

In-process CAN and serial checks hear the strokes through test_hardware_rig's
FakeRecorder, which puts a click where the simulated hardware was at its lowest point.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import uuid

import numpy as np
import pytest
from alsafile import write_asoundrc

from zrob_imrl import load_config
from zrob_imrl.check import check_rig, stroke_plan

from test_hardware_rig import FakeRecorder, late_at_strokes, lowest_setpoint_times

pytest.importorskip("can")
pytest.importorskip("serial")

STEPS_CAN = ["CAN bus", "motor right", "motor left", "microphone", "stroke right", "stroke left"]


def can_cfg(channel, *extra):
    return load_config(overrides=["rig=can", "robot.can.interface=virtual", f"robot.can.channel={channel}",
                                  "robot.lead=0.05", "audio.latency=0.0", "pattern.window=1.0",
                                  "robot.can.reply_timeout=1.0", *extra])


@pytest.fixture
def channel():
    return f"zrob-check-{uuid.uuid4().hex}"


def hits_of(sim, delay=0.0):
    """Clicks ``delay`` s after either simulated motor got a stroke's lowest setpoint."""
    return lambda: [t + delay for t in lowest_setpoint_times(sim[1], sim) + lowest_setpoint_times(sim[2])]


def ended_safe(sim, ids=(1, 2)):
    """Every motor got a zero-torque command (kp = kd = 0, torque 0 within one 12-bit step)
    and then exit-motor-mode as its last frames."""
    end = time.monotonic() + 10
    while time.monotonic() < end and not all(sim[i].specials and sim[i].specials[-1] == "exit" for i in ids):
        time.sleep(0.01)
    for i in ids:
        m = sim[i]
        if not m.specials or m.specials[-1] != "exit" or not m.commands:
            return False
        kp, kd, torque = m.commands[-1][3:6]
        if kp != 0.0 or kd != 0.0 or abs(torque) > 0.01:
            return False
    return True


def names(result):
    return [s.name for s in result.steps]


def test_can_rig_passes_every_step(channel):
    from zrob_imrl.robot.sim import SimAkMotors

    cfg = can_cfg(channel, "audio.latency=0.02")
    with SimAkMotors(channel) as sim:
        shown = []
        # the microphone hears each hit 30 ms after the motor got its lowest setpoint
        result = check_rig(cfg, recorder=FakeRecorder(cfg.audio.sr, hits_of(sim, 0.03)), on_step=shown.append)
        assert result.ok and result.safe and ended_safe(sim)
    assert names(result) == STEPS_CAN and shown == result.steps
    motor = result.steps[1]
    assert motor.values["id"] == 1 and motor.values["error"] == 0 and motor.values["temperature"] == 25
    assert motor.values["v_max"] == 76.0 and "AK80-6" in motor.detail and "error code 0" in motor.detail
    mic = result.steps[3].values
    # FakeRecorder's noise is N(0, 1e-3): -60 dBFS
    assert mic["noise_dbfs"] == pytest.approx(-60.0, abs=0.5) and mic["headroom_db"] > 40
    for arm, st in zip(("right", "left"), result.steps[4:]):
        s = stroke_plan(cfg, arm).strokes[0]
        a = cfg.arm(arm)
        assert (s.A, s.f) == (a.A_range[0], a.f_range[0])
        assert st.values["A"] == s.A and st.values["lowest"] >= cfg.robot.min_angle
        # the latency is the whole chain's (30 ms, plus however late the loaded host sent the
        # setpoint), not what is left after the configured audio.latency (10 ms); a loaded
        # host that skips the lowest setpoint moves it by a tick or two (2-4 ms at 500 Hz)
        assert 0.02 <= st.values["latency"] < 0.1 and "zrob calibrate --save" in st.detail
    assert all(s.line().startswith("OK   ") for s in result.steps)
    json.dumps(result.to_dict(), allow_nan=False)


@pytest.mark.parametrize("late_takes", [1, 3])
def test_a_host_that_falls_behind_at_the_stroke_is_played_again_then_named(channel, late_takes):
    """The stroke's onset in a take whose setpoints around the lowest point were skipped
    gives the host's delay, not the rig's latency: the check plays the stroke again (up
    to twice); late in every take, the step fails naming the host, with the motors safe."""
    from zrob_imrl.robot.sim import SimAkMotors

    cfg = can_cfg(channel, "audio.latency=0.02")
    with SimAkMotors(channel) as sim:
        drv, state = late_at_strokes(cfg, late_takes)
        result = check_rig(cfg, driver=drv, recorder=FakeRecorder(cfg.audio.sr, hits_of(sim, 0.03)))
        assert result.safe and ended_safe(sim)
    if late_takes == 1:
        assert result.ok and state["left"] == 0
        assert 0.02 <= result.steps[4].values["latency"] < 0.1
    else:
        assert not result.ok and names(result) == STEPS_CAN[:5] and state["left"] == 0
        st = result.failed
        # of the 40 ms skipped, those from 20 ms before the lowest point to the 10 ms after
        # it that Take.skipped_near looks at (more if a loaded host skipped beside them)
        skipped = st.values["skipped"]
        assert skipped >= 0.03 - 1e-9 and "keep the host idle" in st.fix
        assert f"the host fell behind at the stroke in 3 takes ({1e3 * skipped:.0f} ms of setpoints skipped)" in st.detail


def test_no_answer_stops_at_that_motor_and_ends_safe(channel):
    from zrob_imrl.robot.sim import SimAkMotors

    cfg = can_cfg(channel, "robot.can.reply_timeout=0.1")
    with SimAkMotors(channel) as sim:
        sim[1].silent = True
        rec = FakeRecorder(cfg.audio.sr)
        result = check_rig(cfg, recorder=rec)
        assert ended_safe(sim, ids=(2,)) and sim[1].specials[-1] == "exit"
    assert not result.ok and result.safe and names(result) == ["CAN bus", "motor right"]
    st = result.failed
    assert "no answer from CAN id 1" in st.detail and "termination" in st.fix
    assert st.values["answering_ids"] == [] and st.line().startswith("FAIL motor right: ")
    assert rec.closed


def test_wrong_id_names_the_id_that_answers(channel):
    from zrob_imrl.robot.sim import SimAkMotors

    cfg = can_cfg(channel, "robot.can.reply_timeout=0.1")
    with SimAkMotors(channel, {7: "AK80-6", 2: "AK80-6"}) as sim:
        result = check_rig(cfg, recorder=FakeRecorder(cfg.audio.sr))
        assert ended_safe(sim, ids=(2,))
    st = result.failed
    assert names(result) == ["CAN bus", "motor right"]
    assert st.values["answering_ids"] == [7]
    assert "a motor answers as CAN id 7" in st.fix and "robot.can.motors[0].id" in st.fix


def test_motor_error_code(channel):
    from zrob_imrl.robot.sim import SimAkMotors

    cfg = can_cfg(channel)
    with SimAkMotors(channel) as sim:
        sim[1].error = 4
        result = check_rig(cfg, recorder=FakeRecorder(cfg.audio.sr))
        assert ended_safe(sim)
    st = result.failed
    assert names(result) == ["CAN bus", "motor right"] and st.values["error"] == 4
    assert "error code 4 (under voltage)" in st.detail and "power-cycle" in st.fix


def test_over_temperature_of_the_second_motor(channel):
    from zrob_imrl.robot.sim import SimAkMotors

    cfg = can_cfg(channel, "robot.max_temperature=60")
    with SimAkMotors(channel) as sim:
        sim[2].temperature = 75.0
        result = check_rig(cfg, recorder=FakeRecorder(cfg.audio.sr))
        assert ended_safe(sim)
    assert names(result) == ["CAN bus", "motor right", "motor left"]
    assert result.steps[0].ok and result.steps[1].ok
    st = result.failed
    assert st.values["temperature"] == 75 and "above robot.max_temperature = 60 degC" in st.detail
    assert "cool" in st.fix


def test_a_stroke_not_heard(channel):
    from zrob_imrl.robot.sim import SimAkMotors

    cfg = can_cfg(channel)
    with SimAkMotors(channel) as sim:
        result = check_rig(cfg, recorder=FakeRecorder(cfg.audio.sr))   # no clicks: the drum is out of reach
        assert ended_safe(sim)
        assert lowest_setpoint_times(sim[1])   # the stroke was played
    assert names(result) == STEPS_CAN[:5] and not result.ok and result.safe
    st = result.failed
    assert "not heard" in st.detail and "drum in reach" in st.fix and "latency" not in st.values


def test_serial_rig_passes_every_step():
    from zrob_imrl.robot.fakeboard import FakeBoard

    with FakeBoard() as board:
        # a 1 s heartbeat: the fake board's real-time watchdog (3 heartbeats) is not what a
        # loaded machine should trip here
        cfg = load_config(overrides=["rig=serial", f"robot.serial.port={board.port}", "audio.latency=0.0",
                                     "robot.serial.heartbeat=1.0", "pattern.window=1.0"])
        heard = []

        def clicks():   # the board plays the stroke on its own clock (perf_counter based)
            if getattr(board, "_started", False) and board.plan is not None:
                t = board._t_start + board.plan.strokes[0].time - board._window[0]
                if t not in heard:
                    heard.append(t)
            return heard

        result = check_rig(cfg, recorder=FakeRecorder(cfg.audio.sr, clicks))
        assert board.wait_idle() and board.motors_safe   # it handled the STOP
    assert result.ok and names(result) == ["serial port", "board", "microphone", "stroke right", "stroke left"]
    b = result.steps[1]
    assert b.values["name"] == "fakeboard" and b.values["protocol"] == 1 and "READY" in b.detail
    # the clicks come on the board's own clock, so the latency is about 0; the host's map of
    # that clock is off by up to half a round trip, which a loaded machine makes longer
    assert all(-0.02 <= s.values["latency"] < 0.1 for s in result.steps[3:])


def test_serial_port_that_does_not_open():
    cfg = load_config(overrides=["rig=serial", "robot.serial.port=/nonexistent/ttyACM9"])
    result = check_rig(cfg, recorder=FakeRecorder(cfg.audio.sr))
    assert names(result) == ["serial port"] and result.safe
    assert "cannot open serial port" in result.failed.detail and "zrob devices" in result.failed.fix


def test_cli_check_passes_with_exit_0(channel, monkeypatch, capsys):
    from zrob_imrl import cli
    from zrob_imrl.audio import capture
    from zrob_imrl.robot.sim import SimAkMotors

    with SimAkMotors(channel) as sim:
        class Mic(FakeRecorder):   # the microphone that hears the simulated motors
            def __init__(self, device=None, sr=44100, channels=1):
                super().__init__(sr, hits_of(sim))

            def open(self):
                return self

        monkeypatch.setattr(capture, "Recorder", Mic)
        code = cli.main(["check", "--set", "rig=can", "--set", "robot.can.interface=virtual",
                         "--set", f"robot.can.channel={channel}", "--set", "robot.lead=0.05",
                         "--set", "robot.can.reply_timeout=1.0", "--set", "audio.latency=0"])
    out = capsys.readouterr()
    assert code == 0, out
    lines = out.out.splitlines()
    assert [ln.split(":")[0] for ln in lines[:-1]] == [f"OK   {n}" for n in STEPS_CAN]
    assert lines[-1] == "all 6 checks passed" and out.err == ""


def test_cli_check_needs_a_hardware_rig(capsys):
    from zrob_imrl import cli

    assert cli.main(["check"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("zrob check: error: zrob check tests a hardware rig") and len(err.splitlines()) == 1


# ------------------------------------------------------- the real microphone path


def alsa_home(tmp_path, signal):
    return write_asoundrc(tmp_path, signal)


def zrob_check(home, *args):
    """``zrob check`` in a fresh process (PortAudio reads the test's asoundrc at start),
    with the simulated motors started by the driver in that process."""
    env = dict(os.environ, HOME=str(home))
    env.pop("ALSA_CONFIG_PATH", None)
    sets = ["rig=can", "robot.can.interface=virtual", "robot.can.sim_motors=true",
            f"robot.can.channel=zrob-check-{uuid.uuid4().hex}", "robot.lead=0.05",
            "robot.can.reply_timeout=1.0", "audio.device=zrobtest", "pattern.window=1.0"]
    cmd = [sys.executable, "-m", "zrob_imrl", "check", *args]
    for s in sets:
        cmd += ["--set", s]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900)   # a hang guard


@pytest.mark.needs("portaudio")
def test_silent_microphone_fails_through_portaudio(tmp_path):
    home = alsa_home(tmp_path, np.zeros(44100 * 20))
    out = zrob_check(home)
    assert out.returncode == 2, out.stderr
    lines = out.stdout.splitlines()
    assert [ln.split(":")[0] for ln in lines] == ["OK   CAN bus", "OK   motor right", "OK   motor left",
                                                  "FAIL microphone"]
    assert "silent, noise floor -inf dBFS" in lines[-1] and "fix: the input delivers no signal" in lines[-1]
    assert out.stderr == "zrob check: error: microphone failed; the motors were commanded safe\n"


@pytest.mark.needs("portaudio")
def test_microphone_noise_floor_through_portaudio_then_a_stroke_not_heard(tmp_path):
    sr = 44100
    t = np.arange(sr * 20) / sr
    # a steady 997 Hz tone of RMS 0.01 (-40 dBFS), peak 0.01414 (36.99 dB headroom): no onsets
    home = alsa_home(tmp_path, 0.01 * np.sqrt(2) * np.sin(2 * np.pi * 997 * t))
    out = zrob_check(home, "--json")
    assert out.returncode == 2, out.stderr
    doc = json.loads(out.stdout)
    assert set(doc) == {"rig", "ok", "safe", "failed", "steps"}
    assert doc["rig"] == "can" and doc["ok"] is False and doc["safe"] is True and doc["failed"] == "stroke right"
    assert [s["name"] for s in doc["steps"]] == STEPS_CAN[:5]
    assert all(set(s) == {"name", "ok", "detail", "fix", "values"} for s in doc["steps"])
    mic = doc["steps"][3]
    assert mic["ok"] and mic["values"]["sr"] == sr
    assert mic["values"]["noise_dbfs"] == pytest.approx(-40.0, abs=0.1)
    assert mic["values"]["headroom_db"] == pytest.approx(36.99, abs=0.1)
    assert "not heard" in doc["steps"][4]["detail"]
