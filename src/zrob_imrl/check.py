"""``zrob check``: a step-by-step check of a hardware rig before the first run.

The steps, each one :class:`Step` (one line: OK, or what failed and how to fix it):

1. the link opens: the CAN interface (``robot.can``) or the serial port (``robot.serial``);
2. CAN: every motor answers enter-motor-mode (its id, the model's MIT ranges, temperature,
   error code); serial: the board says READY (protocol version, name) and its STATUS;
3. the microphone opens at ``audio.sr`` and records ~0.5 s of the silent rig: its noise
   floor (RMS, dBFS) and the headroom of its peak to full scale;
4. one slow, small stroke per arm (the bottom of ``A_range`` and of ``f_range``),
   performed through :class:`~zrob_imrl.rig.HardwareRig` so the take is aligned, must be
   heard: an onset of the default detector within ``SEARCH`` of the commanded contact;
   the offset is the chain's latency (``zrob calibrate --save`` measures and stores it).

The check stops at the first failure; the motors are always commanded safe at the end
(``driver.close()``: CAN zero torque and exit motor mode, serial STOP).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Callable

import numpy as np

from .errors import ConfigError, ZRobError

SEARCH = 0.1            # s: an onset this close to the commanded contact is the stroke's
RETAKES = 2             # more takes of a stroke whose setpoints a host that fell behind skipped
SILENCE = 0.5           # s of the silent rig recorded for the noise floor
SILENT_DBFS = -100.0    # a noise floor below this is a dead input (digital zero)
CLIP_PEAK = 0.999       # a peak at full scale in silence: the input clips
PROBE_IDS = range(1, 128)   # CAN ids asked when a configured motor does not answer


@dataclass
class Step:
    """One check: ``ok``, what was seen (``detail``), how to fix it (``fix``), the numbers."""

    name: str
    ok: bool
    detail: str
    fix: str = ""
    values: dict[str, Any] = field(default_factory=dict)

    def line(self) -> str:
        head = f"{'OK  ' if self.ok else 'FAIL'} {self.name}: {self.detail}"
        return head + (f"; fix: {self.fix}" if self.fix and not self.ok else "")


@dataclass
class CheckResult:
    rig: str
    steps: list[Step] = field(default_factory=list)
    safe: bool = False       # the motors were commanded safe at the end

    @property
    def ok(self) -> bool:
        return bool(self.steps) and all(s.ok for s in self.steps)

    @property
    def failed(self) -> Step | None:
        return next((s for s in self.steps if not s.ok), None)

    def to_dict(self) -> dict[str, Any]:
        return {"rig": self.rig, "ok": self.ok, "safe": self.safe,
                "failed": self.failed.name if self.failed else None,
                "steps": [asdict(s) for s in self.steps]}


class _Stop(Exception):
    """A step failed: the check ends there."""


def _db(x: float) -> float | None:
    """20 log10(x), None for 0 (JSON has no -inf)."""
    return 20.0 * math.log10(x) if x > 0 else None


# ---------------------------------------------------------------------- the steps


def _link_step(cfg, driver) -> Step:
    from .errors import DriverError

    if cfg.rig == "can":
        cc = cfg.robot.can
        name, what = "CAN bus", f"interface {cc.interface!r} channel {cc.channel!r}"
        fix = ("set robot.can.interface and robot.can.channel (zrob devices lists them); "
               f"socketcan: sudo ip link set {cc.channel or 'can0'} up type can bitrate {cc.bitrate}")
        values = {"interface": cc.interface, "channel": cc.channel, "bitrate": cc.bitrate}
    else:
        sc = cfg.robot.serial
        name, what = "serial port", repr(sc.port)
        fix = ("set robot.serial.port (zrob devices lists the serial ports); is the board plugged "
               "in, and no other program (a serial monitor) holding the port?")
        values = {"port": sc.port, "baudrate": sc.baudrate}
    try:
        driver.connect()
    except DriverError as exc:
        return Step(name, False, str(exc), fix, values)
    rate = f" at {values['bitrate']} bit/s" if cfg.rig == "can" else f" at {values['baudrate']} baud"
    return Step(name, True, f"{what} open{rate}", values=values)


def _can_motor_steps(cfg, driver) -> list[Step]:
    """One step per motor, in config order, from what each answered to enter-motor-mode."""
    from .errors import DriverError

    error = None
    try:
        driver.enter()
    except DriverError as exc:
        error = exc
    rc = driver.rc
    steps = []
    for i, m in enumerate(driver.motors.values()):
        lim = m.limits
        values = {"arm": m.arm, "id": m.motor_id, "p_max": lim.p_max, "v_max": lim.v_max,
                  "t_max": lim.t_max, "temperature": None, "error": None}
        name = f"motor {m.arm}"
        model = cfg.robot.can.motors[i].model
        r = m.last
        if r is None:
            wait = driver.enter_timeout
            others = driver.probe(PROBE_IDS)
            values["answering_ids"] = others
            if others:
                fix = (f"a motor answers as CAN id {', '.join(map(str, others))}: set "
                       f"robot.can.motors[{i}].id (arm {m.arm!r}) to its id, or give the motor id "
                       f"{m.motor_id} with the CubeMars tool")
            else:
                fix = ("power the motor; check CANH/CANL, the 120 ohm termination at both ends, "
                       f"robot.can.bitrate ({driver.cc.bitrate}) and that the motor runs MIT mode")
            steps.append(Step(name, False, f"no answer from CAN id {m.motor_id} within {wait:.2f} s", fix, values))
            return steps
        values.update(temperature=r.temperature, error=r.error, position=float(m.to_arm(r.position)))
        temp = "temperature n/a (6-byte replies)" if r.temperature is None else f"{r.temperature:.0f} degC"
        detail = (f"CAN id {m.motor_id}, {model} (+-{lim.p_max:g} rad, +-{lim.v_max:g} rad/s, "
                  f"+-{lim.t_max:g} N m), {temp}, error code {r.error}")
        if r.error:
            steps.append(Step(name, False, f"{detail} ({r.error_text})",
                              "power-cycle the motor to clear its fault; over/under voltage: check the "
                              "supply; encoder fault or phase current unbalance: check the motor's cables "
                              "before running it again", values))
            return steps
        if r.temperature is not None and r.temperature > rc.max_temperature:
            steps.append(Step(name, False, f"{detail}: above robot.max_temperature = "
                              f"{rc.max_temperature:.0f} degC",
                              "let the motor cool down; if it heats at rest, lower its kp/kd or "
                              "check the arm for binding", values))
            return steps
        steps.append(Step(name, True, detail, values=values))
    if error is not None:   # every motor answered cleanly, and yet entering failed
        steps.append(Step("motors", False, str(error), "see docs/hardware.md (Safety)"))
    return steps


def _board_step(cfg, driver) -> Step:
    from .errors import DriverError

    fix = ("flash the firmware (docs/firmware.md); check robot.serial.port and "
           f"robot.serial.baudrate ({cfg.robot.serial.baudrate})")
    try:
        driver.open()
        st = driver.status()
    except DriverError as exc:
        return Step("board", False, str(exc), fix)
    version, n_arms, max_strokes, name = driver.ready_info
    values = {"protocol": version, "name": name, "arms": n_arms, "max_strokes": max_strokes,
              "state": st["state"], "errors": st["errors"],
              "angles": {a: float(v) for a, v in st["angles"].items()}}
    detail = (f"{name!r} READY, protocol version {version}, {n_arms} arms, up to {max_strokes} "
              f"strokes; state {st['state']}, {st['errors']} frame errors")
    if st["state"] == "fault":
        return Step("board", False, detail, "reset the board (its watchdog or an error stopped it)", values)
    return Step("board", True, detail, values=values)


def _microphone_step(cfg, recorder) -> tuple[Step, Any]:
    """Open the input (unless given) and measure the silent rig: (step, open recorder or None)."""
    a = cfg.audio
    name = "microphone"
    what = f"{a.device or 'default input'!s} at {a.sr} Hz, {a.channels} channel(s)"
    values: dict[str, Any] = {"device": a.device, "sr": a.sr, "channels": a.channels}
    if recorder is None:
        from .audio.capture import Recorder

        recorder = Recorder(a.device or None, sr=a.sr, channels=a.channels)
        try:
            recorder.open()
        except ZRobError as exc:
            return Step(name, False, str(exc), "zrob devices lists the inputs: set audio.device, "
                        "and audio.sr to a rate the input supports", values), None
    try:
        recorder.start_take(SILENCE)
        rec = recorder.finish_take()
    except ZRobError as exc:
        return Step(name, False, f"{what}: {exc}", "check the input's driver and cable", values), recorder
    x = np.asarray(rec.audio, dtype=np.float64)
    x = x.reshape(len(x), -1)
    rms, peak = float(np.sqrt(np.mean(x ** 2))), float(np.max(np.abs(x))) if x.size else 0.0
    floor, peak_db = _db(rms), _db(peak)
    values.update(noise_dbfs=floor, peak_dbfs=peak_db, headroom_db=None if peak_db is None else -peak_db,
                  seconds=rec.duration, overflows=rec.overflows)
    if floor is None or floor < SILENT_DBFS:
        shown = "-inf" if floor is None else f"{floor:.1f}"
        return Step(name, False, f"{what}: silent, noise floor {shown} dBFS (digital zero)",
                    "the input delivers no signal: unmute it, check cable and phantom power, "
                    "or pick the right input (audio.device; zrob devices lists them)", values), recorder
    detail = f"{what}: noise floor {floor:.1f} dBFS, peak {peak_db:.1f} dBFS ({-peak_db:.1f} dB headroom)"
    if peak >= CLIP_PEAK:
        return Step(name, False, f"{detail}: clips while the rig is silent",
                    "lower the input gain", values), recorder
    if rec.bad:
        return Step(name, False, f"{detail}: {rec.overflows} input overflow(s)",
                    "keep the host idle; a larger audio buffer may help", values), recorder
    return Step(name, True, detail, values=values), recorder


def stroke_plan(cfg, arm: str):
    """The check's stroke of ``arm``: one single stroke at the bottom of its ``A_range``
    and ``f_range`` (the slowest, smallest Table 1 allows in the range), lowest point at
    ``min(0.5, window / 2)``, the other arms holding."""
    from .calibrate import calibration_plan

    a = cfg.arm(arm)
    return calibration_plan(cfg, arm, f=float(a.f_range[0]), A=float(a.A_range[0]))


def _stroke_step(cfg, rig, arm: str) -> Step:
    from .audio.onsets import detect_onsets
    from .calibrate import LATE_SKIP

    plan = stroke_plan(cfg, arm)
    s = plan.strokes[0]
    values: dict[str, Any] = {"arm": arm, "f": s.f, "A": s.A, "B": s.B, "lowest": s.B - s.A,
                              "top": s.B + s.A, "peak_velocity": 2 * math.pi * s.f * s.A}
    what = f"A {s.A:.3f} rad, f {s.f:g} Hz ({s.B - s.A:+.3f} .. {s.B + s.A:+.3f} rad, " \
           f"{values['peak_velocity']:.1f} rad/s)"
    name = f"stroke {arm}"
    try:
        take = rig.perform(plan)
        for _ in range(RETAKES):   # a host that fell behind at the stroke: its latency is the host's
            if take.bad or take.skipped_near(s.time) <= LATE_SKIP:
                break
            take = rig.perform(plan)
    except ZRobError as exc:
        return Step(name, False, f"{what}: {exc}", "see the motor and safety notes in docs/hardware.md", values)
    peak = float(np.max(np.abs(take.audio))) if len(take.audio) else 0.0
    values["peak_dbfs"] = _db(peak)
    if take.bad:
        return Step(name, False, f"{what}: the take lost samples or did not cover the window",
                    "keep the host idle during takes", values)
    # without the latency correction, as zrob calibrate measures: the whole chain's delay
    onsets = detect_onsets(take.audio, take.sr, cfg).shifted(take.t0 + cfg.audio.latency)
    times, strength = np.asarray(onsets.times), np.asarray(onsets.strengths)
    near = np.abs(times - s.time) <= SEARCH
    values["onsets"] = int(len(times))
    if not near.any():
        return Step(name, False, f"{what}: not heard (no onset within {1e3 * SEARCH:.0f} ms of the "
                    f"commanded contact; {len(times)} elsewhere)",
                    "is the drum in reach of the stick (drum.height, arms.*.B) and the microphone "
                    "near the drum with enough gain?", values)
    late = take.skipped_near(s.time)
    if late > LATE_SKIP:   # heard, but when the arm got the stroke late: not the rig's latency
        values["skipped"] = late
        return Step(name, False, f"{what}: the host fell behind at the stroke in {RETAKES + 1} takes "
                    f"({1e3 * late:.0f} ms of setpoints skipped), so its latency cannot be measured",
                    "keep the host idle during the check (no other heavy program running: the "
                    "streaming thread needs its 2 ms ticks on time; docs/hardware.md)", values)
    i = np.flatnonzero(near)[np.argmax(strength[near])]
    latency = float(times[i] - s.time)
    values["latency"] = latency
    level = "peak -inf dBFS" if peak <= 0 else f"peak {_db(peak):.1f} dBFS ({-_db(peak):.1f} dB headroom)"
    if peak >= CLIP_PEAK:
        level = "peak at full scale: it clips, lower the input gain"
    return Step(name, True, f"{what}: heard, latency {1e3 * latency:+.1f} ms (onset - commanded contact; "
                f"the config's audio.latency is {1e3 * cfg.audio.latency:.1f} ms, zrob calibrate --save "
                f"measures and stores it), {level}", values=values)


# ------------------------------------------------------------------------- driver


def check_rig(cfg, driver=None, recorder=None,
              on_step: Callable[[Step], None] | None = None) -> CheckResult:
    """Run the steps on the rig ``cfg`` names (``rig: can`` or ``rig: serial``), stopping
    at the first failure; the motors are commanded safe at the end in every case.

    ``driver``: an unopened driver to use instead of the config's; ``recorder``: an open
    recorder instead of a sounddevice one on ``audio.device`` (tests, demos); both are
    closed at the end.  ``on_step``
    is called with each step as it completes (the CLI prints it at once).
    """
    if cfg.rig not in ("can", "serial"):
        raise ConfigError(f"zrob check tests a hardware rig (rig: can or rig: serial); "
                          f"this config has rig: {cfg.rig}")
    if driver is None:
        if cfg.rig == "can":
            from .robot.can import CanDriver

            driver = CanDriver(cfg)
        else:
            from .robot.serial import SerialDriver

            driver = SerialDriver(cfg)
    result = CheckResult(cfg.rig)

    def add(*steps: Step) -> None:
        for st in steps:
            result.steps.append(st)
            if on_step is not None:
                on_step(st)
            if not st.ok:
                raise _Stop

    rec = recorder   # closed at the end like the driver, whoever opened it
    try:
        add(_link_step(cfg, driver))
        add(*(_can_motor_steps(cfg, driver) if cfg.rig == "can" else [_board_step(cfg, driver)]))
        step, rec = _microphone_step(cfg, recorder)
        add(step)
        from .rig import HardwareRig

        rig = HardwareRig(cfg, driver=driver, recorder=rec)
        for arm in cfg.arm_names:
            add(_stroke_step(cfg, rig, arm))
    except _Stop:
        pass
    finally:
        try:
            driver.close()
            result.safe = True
        finally:
            if rec is not None:
                rec.close()
    return result


__all__ = ["Step", "CheckResult", "check_rig", "stroke_plan"]
