"""HardwareRig: driver + recorder, aligned to pattern time; zrob calibrate on it.

The microphone is a fake recorder on its own clock (perf_counter + 1000 s) that puts a
click where the simulated hardware really was at the stroke's lowest point: the
time the lowest setpoint went onto the bus to the simulated AK motor (CAN) or the fake board's own
start time (serial).  The recorded CAN training run's microphone is an ALSA file PCM
(``alsafile.py``) opened through the real PortAudio/ALSA capture code.  Only in-process
buses and pseudo-terminals are used.
"""

from __future__ import annotations

import time
import uuid

import numpy as np
import pytest

from zrob_imrl import load_config
from zrob_imrl.audio.capture import Recording
from zrob_imrl.audio.onsets import detect_onsets
from zrob_imrl.calibrate import LATE_SKIP, calibrate, calibration_plan, save_latency
from zrob_imrl.errors import DriverError
from zrob_imrl.rig import HardwareRig, make_rig

from drivercheck import check_clock_map, check_timeline

pytest.importorskip("can")
pytest.importorskip("serial")


class FakeRecorder:
    def __init__(self, sr=44100, clicks=lambda: [], offset=1000.0, seed=0):
        self.sr, self.clicks, self.offset = sr, clicks, offset
        self.rng = np.random.default_rng(seed)
        self.closed = False

    def now(self):
        return time.perf_counter() + self.offset

    def start_take(self, duration, open_end=False):
        self._t0 = self.now() + 0.0123      # the first block's ADC time, a little later
        self._n = int(round(duration * self.sr))

    def cancel_take(self):
        self._n = 0

    def finish_take(self, timeout=None, until=None):
        if until is not None:               # as the Recorder: at least the planned length
            self._n = max(self._n, int(np.ceil((until - self._t0) * self.sr)))
        end = self._t0 + self._n / self.sr - self.offset
        while time.perf_counter() < end:
            time.sleep(0.005)
        audio = self.rng.normal(0, 1e-3, self._n).astype(np.float32)
        burst = (0.5 * np.exp(-np.arange(2000) / 300.0) * self.rng.normal(0, 1, 2000)).astype(np.float32)
        for perf in self.clicks():
            i = int(round((perf + self.offset - self._t0) * self.sr))
            if 0 <= i < self._n:
                k = min(2000, self._n - i)
                audio[i:i + k] += burst[:k]
        return Recording(audio[:, None], self.sr, self._t0)

    def close(self):
        self.closed = True


def lowest_setpoint_times(motor, sim=None):
    """perf_counter times at which the lowest setpoint of each stroke (a local minimum
    below 0.3 rad, strokes at least 0.2 s apart) went onto the bus to a simulated AK
    motor: a real bus delivers it within a millisecond, while a loaded machine may run the
    simulated motors' thread 100 ms behind, which is the test machine's lag, not the rig's.
    With ``sim``: once it has handled every frame sent so far."""
    if sim is not None:
        assert sim.wait_idle()
    cmds = motor.commands
    out = []
    for k in range(1, len(cmds) - 1):
        if cmds[k][1] < cmds[k - 1][1] and cmds[k][1] <= cmds[k + 1][1] and cmds[k][1] < 0.3:
            if not any(abs(cmds[k][0] - s) < 0.2 for s in out):
                out.append(cmds[k][6])
    return out


def late_at_strokes(cfg, late_takes: int):
    """A CanDriver whose host falls behind at the right arm's stroke in its first
    ``late_takes`` takes: the tick due 20 ms before the lowest point wakes 20 periods
    late, so the driver skips the 40 ms of setpoints around it (its rule for a host
    that fell behind), on a deterministic clock otherwise."""
    from zrob_imrl.robot.can import CanDriver
    from zrob_imrl.robot.driver import sleep_until

    period = 1 / cfg.robot.can.rate
    state = {"left": late_takes, "at": None}

    def wait(deadline):
        sleep_until(deadline)
        at = state["at"]
        return deadline + 20 * period if at is not None and at <= deadline < at + period else deadline

    drv = CanDriver(cfg, wait=wait)
    perform = drv.perform

    def perform_late(plan, t_begin, t_end, on_start=None):
        def started(start):
            state["at"] = None
            if plan.strokes and plan.strokes[0].arm == "right" and state["left"] > 0:
                state["left"] -= 1
                state["at"] = start + plan.strokes[0].time - t_begin - 0.02
            if on_start is not None:
                on_start(start)
        return perform(plan, t_begin, t_end, on_start=started)

    drv.perform = perform_late
    return drv, state


def first_onset(take, cfg):
    on = detect_onsets(take.audio, take.sr, cfg).shifted(take.t0)
    assert len(on) >= 1
    return float(on.times[np.argmax(on.strengths)])


@pytest.fixture
def can_rig():
    from zrob_imrl.robot.sim import SimAkMotors

    channel = f"zrob-rig-{uuid.uuid4().hex}"
    cfg = load_config(overrides=["rig=can", "robot.can.interface=virtual", f"robot.can.channel={channel}",
                                 "robot.lead=0.05", "audio.latency=0.0", "pattern.window=1.0",
                                 "robot.can.reply_timeout=1.0"])   # a loaded machine starves the sim
    with SimAkMotors(channel) as sim:
        clicks = lambda: lowest_setpoint_times(sim[1], sim)  # noqa: E731
        rig = HardwareRig(cfg, recorder=FakeRecorder(cfg.audio.sr, clicks))
        rig.clicks = clicks
        yield rig, cfg, sim
        rig.close()


def hit_time(rig, take):
    """Pattern time of the click in ``take`` by the driver's start: when motor 1's lowest
    setpoint went onto the bus, however late the machine made that."""
    tel = take.telemetry
    due = tel["start"] + tel["t"] - tel["t_begin"]
    (hit,) = [c for c in rig.clicks() if due[0] <= c <= due[-1] + 0.1]
    return tel["t_begin"] + hit - tel["start"]


def test_can_take_is_aligned_to_pattern_time(can_rig):
    rig, cfg, sim = can_rig
    plan = calibration_plan(cfg, "right")
    take = rig.perform(plan)
    assert not take.bad and take.sr == cfg.audio.sr
    assert take.duration == pytest.approx(cfg.audio.pre_roll + cfg.pattern.window, abs=1e-3)
    assert take.t0 == pytest.approx(-cfg.audio.pre_roll, abs=1.5 / take.sr)
    tel = take.telemetry
    assert tel["take"] == 0 and tel["audio_covered"]
    # the driver streamed against the start it reports, and the take is aligned by it:
    # the click is heard at the pattern time at which the motor got its lowest setpoint
    idx = check_timeline(tel)
    at_stroke = np.argmin(np.abs(tel["t"] - plan.strokes[0].time))
    if tel["sent"][at_stroke]:   # the lowest setpoint sent is the stroke's (unless a late tick skipped it)
        lowest = idx[np.argmin(tel["arms"]["right"]["command"][idx])]
        assert abs(lowest - at_stroke) <= 1
    assert first_onset(take, cfg) == pytest.approx(hit_time(rig, take), abs=0.001)
    # latency is removed from t0
    rig.cfg = load_config(overrides=["audio.latency=0.01"], base=cfg)
    take2 = rig.perform(plan)
    assert take2.t0 == pytest.approx(take.t0 - 0.01, abs=2 / take.sr)


def test_a_driver_that_starts_late_is_recorded_to_its_end(can_rig):
    """The take is sized from the driver's expected start; a host that makes the driver
    start 0.6 s late (more than the take's tail) still gets the whole window, aligned."""
    rig, cfg, sim = can_rig
    perform = rig.driver.perform

    def late(*args, **kw):
        time.sleep(0.6)
        return perform(*args, **kw)

    rig.driver.perform = late
    plan = calibration_plan(cfg, "right")
    take = rig.perform(plan)
    assert take.telemetry["audio_covered"] and not take.bad
    assert take.duration == pytest.approx(cfg.audio.pre_roll + cfg.pattern.window, abs=1e-3)
    assert first_onset(take, cfg) == pytest.approx(hit_time(rig, take), abs=0.001)


def test_calibrate_on_the_can_rig_and_save(can_rig, tmp_path):
    rig, cfg, sim = can_rig
    takes, perform = [], rig.perform
    rig.perform = lambda plan: takes.append(perform(plan)) or takes[-1]
    cal = calibrate(rig, cfg, strokes=3)
    # each offset is where the motor really was at its lowest point, relative to the
    # command, however late the loaded machine made that (a take whose setpoints at the
    # stroke a loaded host skipped is not timed)
    target = calibration_plan(cfg, cal.arm).strokes[0].time
    truth = [hit_time(rig, take) - target for take in takes if take.skipped_near(target) <= LATE_SKIP]
    assert len(cal.offsets) + cal.late_takes == 3 and not cal.missed and not cal.bad_takes
    np.testing.assert_allclose(cal.offsets, truth, atol=0.001)
    assert cal.mean == pytest.approx(np.mean(truth), abs=0.001)
    f = tmp_path / "rig.yaml"
    f.write_text("rig: can\naudio:\n  device: ''   # mic\n  latency: 0.001  # old\nrobot:\n  lead: 0.1\n")
    save_latency(f, 0.0123)
    text = f.read_text()
    assert "latency: 0.012300" in text and "# mic" in text and "lead: 0.1" in text
    assert load_config(f).audio.latency == pytest.approx(0.0123)
    g = tmp_path / "bare.yaml"
    g.write_text("rig: can\n")
    save_latency(g, 0.02)
    assert load_config(g).audio.latency == pytest.approx(0.02)


def test_skipped_near_is_the_longest_run_of_skipped_setpoints_around_a_time():
    from zrob_imrl.rig import Take

    t = -0.3 + np.arange(700) / 500          # 500 Hz setpoints from pattern time -0.3 s
    sent = np.ones(700, bool)
    sent[(t > 0.4 - 1e-9) & (t < 0.41 - 1e-9)] = False   # 5 skipped, 80-90 ms before 0.49
    sent[(t > 0.48 - 1e-9) & (t < 0.495 - 1e-9)] = False  # 8 skipped, to 4 ms before it
    take = Take(np.zeros(10), 44100, -0.3, telemetry={"t": t, "sent": sent, "period": 1 / 500})
    assert take.skipped_near(0.49) == pytest.approx(0.016)       # the second run
    assert take.skipped_near(0.49, before=0.1) == pytest.approx(0.016)
    assert take.skipped_near(0.44) == pytest.approx(0.010)       # the first run, 5 ticks
    assert take.skipped_near(0.3) == 0.0 and take.skipped_near(0.49, after=-0.0105) == 0.0
    assert Take(np.zeros(10), 44100, 0.0).skipped_near(0.5) == 0.0   # simulated rig: no ticks
    assert Take(np.zeros(10), 44100, 0.0, telemetry={"t": t}).skipped_near(0.5) == 0.0


def test_calibrate_leaves_out_a_stroke_the_host_was_late_for():
    """A take whose driver skipped the setpoints around the lowest point (its host fell
    behind by 40 ms) would give the host's delay as latency: calibrate counts it as not
    timed and measures the other strokes, each where the motor really was."""
    from zrob_imrl.robot.sim import SimAkMotors

    channel = f"zrob-rig-{uuid.uuid4().hex}"
    cfg = load_config(overrides=["rig=can", "robot.can.interface=virtual", f"robot.can.channel={channel}",
                                 "robot.lead=0.05", "audio.latency=0.0", "pattern.window=1.0",
                                 "robot.can.reply_timeout=1.0"])
    with SimAkMotors(channel) as sim:
        drv, state = late_at_strokes(cfg, 1)
        drv.open()   # HardwareRig takes a driver open (it closes it)
        clicks = lambda: lowest_setpoint_times(sim[1], sim)  # noqa: E731
        with HardwareRig(cfg, driver=drv, recorder=FakeRecorder(cfg.audio.sr, clicks)) as rig:
            rig.clicks = clicks
            takes, perform = [], rig.perform
            rig.perform = lambda plan: takes.append(perform(plan)) or takes[-1]
            cal = calibrate(rig, cfg, strokes=3)
            target = calibration_plan(cfg, cal.arm).strokes[0].time
            # 30 ms of the gap in the window (more if a loaded host skipped beside it)
            assert state["left"] == 0 and takes[0].skipped_near(target) >= 0.03 - 1e-9
            timed = [t for t in takes if t.skipped_near(target) <= LATE_SKIP]
            assert cal.late_takes >= 1 and len(cal.offsets) + cal.late_takes == 3 and not cal.missed
            np.testing.assert_allclose(cal.offsets, [hit_time(rig, t) - target for t in timed], atol=0.001)
    assert cal.to_dict()["late_takes"] == cal.late_takes


def test_close_leaves_the_motors_safe(can_rig):
    rig, cfg, sim = can_rig
    rig.close()
    end = time.monotonic() + 10
    while sim[1].specials[-1] != "exit" and time.monotonic() < end:
        time.sleep(0.01)
    assert sim[1].specials[-1] == "exit" and sim[2].specials[-1] == "exit" and rig.recorder.closed


@pytest.mark.parametrize("name", ["zrob_can.yaml", "zrob_serial.yaml"])
def test_calibrate_runs_on_the_shipped_hardware_configs(root, name):
    """``configs/zrob_can.yaml`` and ``configs/zrob_serial.yaml`` as shipped (limits, gains,
    lead, arms), with only the link pointed at the simulated motors / board, a reply
    timeout a loaded machine can meet and no latency: calibration's strokes pass the
    limits and every offset is where the hardware really was."""
    from zrob_imrl.robot.fakeboard import FakeBoard
    from zrob_imrl.robot.sim import SimAkMotors

    base = load_config(root / "configs" / name)
    if base.rig == "can":
        channel = f"zrob-shipped-{uuid.uuid4().hex}"
        cfg = load_config(overrides=["robot.can.interface=virtual", f"robot.can.channel={channel}",
                                     "robot.can.reply_timeout=1.0", "audio.latency=0.0"], base=base)
        with SimAkMotors(channel) as sim:
            clicks = lambda: lowest_setpoint_times(sim[1], sim)  # noqa: E731
            with HardwareRig(cfg, recorder=FakeRecorder(cfg.audio.sr, clicks)) as rig:
                rig.clicks = clicks
                takes, perform = [], rig.perform
                rig.perform = lambda plan: takes.append(perform(plan)) or takes[-1]
                cal = calibrate(rig, cfg, strokes=2)
                target = calibration_plan(cfg, cal.arm).strokes[0].time
                np.testing.assert_allclose(cal.offsets, [hit_time(rig, t) - target for t in takes
                                                         if t.skipped_near(target) <= LATE_SKIP], atol=0.001)
            end = time.monotonic() + 10
            while sim[1].specials[-1] != "exit" and time.monotonic() < end:
                time.sleep(0.01)
            assert sim[1].specials[-1] == "exit" and sim[2].specials[-1] == "exit"   # left safe
    else:
        with FakeBoard() as board:
            cfg = load_config(overrides=[f"robot.serial.port={board.port}", "audio.latency=0.0"], base=base)
            plan = calibration_plan(cfg, "left")
            clicks = lambda: [board._t_start + plan.strokes[0].time - board._window[0]]  # noqa: E731
            with HardwareRig(cfg, recorder=FakeRecorder(cfg.audio.sr, clicks)) as rig:
                cal = calibrate(rig, cfg, strokes=2, arm="left")
            assert board.wait_idle() and board.motors_safe   # it handled the STOP
    assert len(cal.offsets) + cal.late_takes == 2 and not cal.missed and not cal.bad_takes


def test_serial_take_is_aligned_through_the_board_clock():
    from zrob_imrl.robot.fakeboard import FakeBoard

    with FakeBoard() as board:
        cfg = load_config(overrides=["rig=serial", f"robot.serial.port={board.port}", "audio.latency=0.0",
                                     "robot.serial.heartbeat=1.0", "pattern.window=1.0"])
        plan = calibration_plan(cfg, "left")
        # the board's own start time (its clock is perf_counter based) + the stroke time
        clicks = lambda: [board._t_start + plan.strokes[0].time - board._window[0]]  # noqa: E731
        with HardwareRig(cfg, recorder=FakeRecorder(cfg.audio.sr, clicks)) as rig:
            take = rig.perform(plan)
            assert not take.bad
            tel = take.telemetry
            check_clock_map(rig.driver, tel, board, tel["t_begin"], max(plan.end, cfg.pattern.window))
            # heard where the board played it, by the driver's start (within its clock map)
            heard = plan.strokes[0].time + board._t_start - tel["start"]
            assert first_onset(take, cfg) == pytest.approx(heard, abs=0.001)
        assert board.wait_idle() and board.motors_safe   # it handled the STOP


def test_make_rig_needs_a_configured_driver():
    from zrob_imrl.errors import NotAvailableError

    with pytest.raises(NotAvailableError, match="robot.serial.port is empty"):
        make_rig(load_config(overrides=["rig=serial"]))
    with pytest.raises(DriverError, match="cannot open serial port"):
        make_rig(load_config(overrides=["rig=serial", "robot.serial.port=/nonexistent/tty"]))


def _zrob(*args):
    import subprocess
    import sys

    # a hang guard, not a time budget: on a loaded 2-core machine rescore alone took over 120 s
    return subprocess.run([sys.executable, "-m", "zrob_imrl", *args], capture_output=True, text=True, timeout=900)


def test_cli_devices_lists_serial_and_can():
    import json

    out = _zrob("devices", "--json")
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert {"audio_inputs", "serial_ports", "can_interfaces"} <= set(doc)
    assert all({"device", "description"} <= set(p) for p in doc["serial_ports"])
    assert all({"interface", "channel"} <= set(c) for c in doc["can_interfaces"])


def test_cli_calibrate_on_the_simulated_rig_saves_the_latency(tmp_path):
    import json

    f = tmp_path / "rig.yaml"
    f.write_text("audio:\n  latency: 0.5\n")
    out = _zrob("calibrate", "--strokes", "2", "--json", "--config", str(f), "--save",
                "--set", "acoustics.latency=0.03")
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert len(doc["offsets"]) == 2 and doc["set"].startswith("--set audio.latency=")
    assert load_config(f).audio.latency == pytest.approx(doc["latency"], abs=1e-6) and doc["latency"] > 0.01
    bad = _zrob("calibrate", "--save")
    assert bad.returncode == 2 and "give --config" in bad.stderr


def test_cli_calibrate_one_stroke_has_no_jitter_and_no_nan(capsys):
    import json

    from zrob_imrl import cli

    assert cli.main(["calibrate", "--strokes", "1"]) == 0
    out = capsys.readouterr().out
    assert "jitter (SD) n/a" in out and "nan" not in out.lower()
    assert cli.main(["calibrate", "--strokes", "1", "--json"]) == 0

    def no_nan(name):
        raise AssertionError(f"{name} in the JSON")

    assert json.loads(capsys.readouterr().out, parse_constant=no_nan)["sd"] is None


def test_board_vanishing_during_training_keeps_the_last_checkpoint(tmp_path, monkeypatch, root):
    import json

    import zrob_imrl.env as env_mod
    from zrob_imrl.agent.state import load_state
    from zrob_imrl.robot.fakeboard import FakeBoard
    from zrob_imrl.train import train

    with FakeBoard() as board:
        made = []

        class VanishingRig(HardwareRig):
            def perform(self, plan):
                if self.takes == 2:          # the first take of episode 2
                    board.vanish_after = 0.1
                return super().perform(plan)

        def fake_make_rig(cfg, seed=None):
            made.append(VanishingRig(cfg, recorder=FakeRecorder(cfg.audio.sr)))
            return made[-1]

        monkeypatch.setattr(env_mod, "make_rig", fake_make_rig)
        # the board's own watchdog (3 heartbeats) is real time: 3 s, which a loaded machine's
        # heartbeat thread meets; the vanishing is noticed by the reader, not the watchdog
        sets = ["rig=serial", f"robot.serial.port={board.port}", "robot.serial.heartbeat=1.0",
                f"train.runs_dir={tmp_path}", "pattern.window=1.0"]
        with pytest.raises(DriverError, match="watchdog stops the motors"):
            train(midi=root / "midi" / "straight_eighths.mid", episodes=2, steps=2, quiet=True, overrides=sets)
        assert board.wait_idle() and board.motors_safe and made and made[0].recorder.closed
    (run,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    assert json.loads((run / "run.json").read_text())["status"] == "failed"
    state = load_state(run / "checkpoint.pt", "zrob-run")
    assert state["rig_takes"] == 2


RAMP = 2000   # the file microphone plays a sawtooth of exact samples: (n % RAMP - RAMP / 2) / 2048


def _zrob_on_alsa(home, *args):
    """``zrob ARGS`` in a fresh process whose PortAudio reads the test's asoundrc."""
    import os
    import subprocess
    import sys

    env = dict(os.environ, HOME=str(home))
    env.pop("ALSA_CONFIG_PATH", None)
    return subprocess.Popen([sys.executable, "-m", "zrob_imrl", *args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _ramp_samples(x):
    """The sawtooth values in ``x`` (exact in a 24-bit FLAC), and the share of consecutive ones."""
    ints = np.round(np.asarray(x, np.float64) * 2048)
    exact = np.array_equal(ints, np.asarray(x, np.float64) * 2048) and ints.min() >= -RAMP // 2 and ints.max() < RAMP // 2
    return exact, float(np.mean(np.diff(ints) == 1))


@pytest.mark.needs("portaudio")
def test_training_on_the_can_rig_through_alsa_records_survives_sigkill_and_rescores(tmp_path, root):
    """A CAN-rig run (simulated AK motors on a virtual bus, started by the driver) whose
    microphone is an ALSA file PCM opened through the real capture code: killed with
    SIGKILL mid-run, every take the checkpoint covers reads back; resumed, its Parquet
    rows, telemetry and FLAC files read back as the run logged; ``zrob rescore`` on it.

    ALSA's ``null`` device, under the file PCM, delivers samples as fast as they are
    read, not at the sample rate: the stream runs through the file in its first moments
    and then repeats the file's last period.  So the FLACs hold the file's exact
    samples (the sawtooth), but not at the times the stream's clock gives them; when a
    stroke is heard is tested with the clock-exact fake recorder above.
    """
    import json
    import time

    import soundfile as sf

    from zrob_imrl.audio.capture import audio_t0
    from zrob_imrl.data import read_takes, read_telemetry
    from zrob_imrl.train import Run
    from alsafile import write_asoundrc

    (tmp_path / "home").mkdir()
    home = write_asoundrc(tmp_path / "home", ((np.arange(44100 * 30) % RAMP) - RAMP // 2) / 2048.0)
    runs = tmp_path / "runs"
    sets = ["rig=can", "robot.can.interface=virtual", "robot.can.sim_motors=true",
            f"robot.can.channel=zrob-rec-{uuid.uuid4().hex}", "robot.lead=0.05", "robot.can.reply_timeout=1.0",
            "audio.device=zrobtest", "pattern.window=1.0"]
    cmd = ["train", "--midi", str(root / "midi" / "straight_eighths.mid"), "--episodes", "2", "--steps", "2", "--runs-dir", str(runs),
           "--quiet", *[a for s in sets for a in ("--set", s)]]
    proc = _zrob_on_alsa(home, *cmd)
    try:   # SIGKILL once the first take of episode 2 is logged (episode 1 is checkpointed)
        end = time.monotonic() + 300
        while time.monotonic() < end and proc.poll() is None:
            logs = list(runs.glob("*/metrics.jsonl"))
            if logs and logs[0].read_bytes().count(b"\n") >= 3:
                break
            time.sleep(0.005)
        assert proc.poll() is None, proc.stderr.read()
    finally:
        proc.kill()
        proc.wait()
    (path,) = [p.parent for p in runs.glob("*/metrics.jsonl")]
    logged = Run(path).metrics()
    killed = read_takes(path).to_pylist()
    assert [(t["episode"], t["step"]) for t in killed] == [(x["episode"], x["step"]) for x in logged[:len(killed)]]
    assert len(killed) >= 2                                    # at least the takes the checkpoint covers
    for t in killed:
        audio, sr = sf.read(path / t["audio"], dtype="float64")
        assert sr == 44100 and len(audio) == round(sr * 1.3) and _ramp_samples(audio)[0]

    resumed = _zrob_on_alsa(home, "train", "--resume", str(path), "--quiet")
    _, err = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, err
    m = Run(path).metrics()
    takes = read_takes(path).to_pylist()
    assert [(t["episode"], t["step"]) for t in takes] == [(x["episode"], x["step"]) for x in m] == [
        (1, 1), (1, 2), (2, 1), (2, 2)]
    for t, x in zip(takes, m):
        assert t["rig"] == "can" and t["r_ext"] == pytest.approx(x["r_ext"]) and t["r_int"] == pytest.approx(x["r_int"])
        assert t["action"] == pytest.approx(x["action"]) and len(t["onset_times"]) == x["onsets"]
        assert t["f_right"] == pytest.approx(x["params"]["right"]["f"]) and t["hit_times"] == []  # no ground truth
        audio, sr = sf.read(path / t["audio"], dtype="float64")
        assert sr == 44100 and len(audio) == round(sr * (0.3 + 1.0))
        assert audio_t0(path / t["audio"]) == pytest.approx(t["t0"], abs=1e-6)
        exact, consecutive = _ramp_samples(audio)
        assert exact and consecutive > 0.9       # the file's own samples, through PortAudio and ALSA
    tel = read_telemetry(path).to_pandas()
    assert set(tel.arm) == {"right", "left"} and set(zip(tel.episode, tel.step)) == {(1, 1), (1, 2), (2, 1), (2, 2)}
    one = tel[(tel.episode == 1) & (tel.step == 1) & (tel.arm == "right")]
    assert len(one) > 100 and one.t.is_monotonic_increasing
    sent = one.command.notna() & one.angle.notna()
    # the angles are the motor's replies, and it moved through most of the commanded range
    # (how closely it followed, and how many ticks a loaded machine skipped, depend on how
    # promptly it ran the streamer and the simulated motor, whose physics run in real time)
    cmd, angle = one.command[sent], one.angle[sent]
    assert sent.sum() > 20 and np.ptp(angle) > 0.5 * np.ptp(cmd)

    out = _zrob("rescore", str(path), "--name", "same", "--json")
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert doc["takes"] == 4 and doc["added"] == doc["removed"] == 0
    import pyarrow.parquet as pq

    for r, x in zip(pq.read_table(path / "rescored" / "same.parquet").to_pylist(), m):
        assert r["r_ext"] == pytest.approx(x["r_ext"], abs=1e-4)   # the run's own config reproduces it
