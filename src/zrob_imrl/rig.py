"""Rigs: perform a :class:`~zrob_imrl.trajectory.Plan` and return a :class:`Take`.

The environment sees only ``rig.perform(plan) -> Take``.  :class:`SimRig`, the default,
simulates both arms (``zrob_imrl.sim.arm``) and renders what the microphone hears
(``zrob_imrl.sim.acoustics``).  Hardware rigs (CAN, serial) perform the plan on the
robots while recording.

A take covers pattern time ``[-audio.pre_roll, pattern.window)``.  ``Take.t0`` is the
pattern time of audio sample 0 *after* removing the rig's calibrated latency
(``audio.latency``): an onset heard ``x`` seconds into the audio happened at pattern
time ``t0 + x``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .config import Config, load_config
from .errors import ConfigError, NotAvailableError
from .robot.driver import clock_offset
from .trajectory import Plan, make_plan


@dataclass
class Take:
    """One recorded performance: mono ``audio`` at ``sr`` Hz, sample 0 at pattern time ``t0``."""

    audio: np.ndarray
    sr: int
    t0: float
    bad: bool = False            # samples lost or a fault: retake, never learn from it
    hits: list = field(default_factory=list)       # ground truth (simulated rigs only)
    telemetry: dict[str, Any] = field(default_factory=dict)

    @property
    def duration(self) -> float:
        return len(self.audio) / self.sr

    def skipped_near(self, time: float, before: float = 0.05, after: float = 0.01) -> float:
        """The longest run (s) of setpoints the driver skipped within ``[time - before,
        time + after]`` (pattern time) because its host fell behind (telemetry ``sent``):
        the arm did not get that part of its trajectory, so a stroke there is late or
        misshapen and its onset says nothing of the rig's latency.  0.0 for a take
        without setpoint ticks (the simulated rig, the serial board, which times its own)."""
        tel = self.telemetry or {}
        t, sent = tel.get("t"), tel.get("sent")
        if t is None or sent is None:
            return 0.0
        t, sent = np.asarray(t, float), np.asarray(sent, bool)
        gap = ~sent[(t >= time - before) & (t <= time + after)]
        if not gap.any():
            return 0.0
        edges = np.diff(np.concatenate([[0], gap.astype(np.int8), [0]]))
        longest = int(np.max(np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)))
        period = tel.get("period")
        if period is None:
            period = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
        return longest * float(period)


class SimRig:
    """The built-in simulated pair of ZRob arms with a microphone.

    Deterministic for a seed: take ``n`` draws its timing jitter, parameter noise and
    microphone noise from ``SeedSequence([seed, n])``, so a run resumed at take ``n``
    (``rig.takes = n``) hears exactly what the uninterrupted run heard.
    """

    def __init__(self, cfg: Config | None = None, seed: int | None = None) -> None:
        self.cfg = cfg or load_config()
        self.seed = self.cfg.seed if seed is None else int(seed)
        self.takes = 0
        self.arms = {a.name: a.physics for a in self.cfg.arms}

    def _rng(self, take: int) -> np.random.Generator:
        return np.random.default_rng(np.random.SeedSequence([self.seed, take]))

    def _jittered(self, plan: Plan, rng: np.random.Generator) -> Plan:
        sd = self.cfg.sim.jitter
        if sd <= 0 or not plan.strokes:
            return plan
        strokes = []
        last: dict[str, float] = {}
        for s in plan.strokes:  # time order; keep each arm's strokes in order
            t = s.time + float(rng.normal(0.0, sd))
            t = max(t, last.get(s.arm, -np.inf) + 2e-3)
            last[s.arm] = t
            strokes.append(dataclasses.replace(s, time=t))
        return make_plan(plan.duration, plan.arms, strokes, plan.hold)

    def _noisy_arms(self, rng: np.random.Generator) -> dict:
        sd = self.cfg.sim.param_noise
        if sd <= 0:
            return self.arms
        out = {}
        for name, p in self.arms.items():
            g = 1.0 + rng.normal(0.0, sd, size=3)
            out[name] = dataclasses.replace(p, k=p.k * g[0], c=p.c * abs(g[1]),
                                            phi_rest=p.phi_rest * g[2])
        return out

    def _heard(self, hits: list) -> list | np.ndarray:
        """The hits as the microphone renders them: an arm's ``gain`` scales its loudness
        (the speed is scaled by ``gain ** (1 / exponent)``); all gains 1: the hits as they are."""
        gains = {x.name: x.gain for x in self.cfg.arms}
        if all(g == 1.0 for g in gains.values()) or not hits:
            return hits
        e = self.cfg.acoustics.exponent
        return np.array([(h.time, h.velocity * gains[h.arm] ** (1.0 / e)) for h in hits], dtype=float)

    def _simulate(self, plan: Plan, drum):
        """The arms' motion for take number ``self.takes``: the plan as played (timing
        jitter), the arms as they are this take (parameter noise), integrated over the
        pattern window and its pre-roll on ``drum``.  Returns (take number, the take's
        random stream, the plan as played, the simulation, window start, window end)."""
        from .sim.arm import simulate

        missing = [a for a in plan.arms if a not in self.arms]
        if missing:
            raise ConfigError(f"the plan plays arm(s) {missing} that the config does not define")
        take_no = self.takes
        rng = self._rng(take_no)
        played = self._jittered(plan, rng)
        arms = self._noisy_arms(rng)
        start, end = -self.cfg.audio.pre_roll, self.cfg.pattern.window
        result = simulate(played, arms, drum, self.cfg.sim, t_start=start, t_end=end)
        return take_no, rng, played, result, start, end

    def perform(self, plan: Plan) -> Take:
        """Simulate ``plan`` on both arms and render the microphone signal."""
        from .sim.acoustics import render

        take_no, rng, played, result, start, end = self._simulate(plan, self.cfg.drum)
        a = self.cfg.audio
        audio = render(self._heard(result.hits), end - start, sr=a.sr, params=self.cfg.acoustics,
                       seed=int(rng.integers(2**31)), t_start=start)
        self.takes += 1
        return Take(audio, a.sr, start - a.latency, hits=result.hits,
                    telemetry={"take": take_no, "traces": result.traces, "plan": played})

    def close(self) -> None:
        """Nothing to release (hardware rigs stop their motors here)."""

    def __enter__(self) -> "SimRig":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


#: seconds recorded past the driver's end of a take (the pattern's last sound rings into it)
TAKE_TAIL = 0.3


class HardwareRig:
    """A hardware driver (``rig: can`` or ``rig: serial``) plus a microphone recorder.

    ``perform(plan)`` starts a take, then the driver; the take is aligned to pattern time
    from the stream's ADC timestamp of its first sample, the driver's start timestamp
    (``time.perf_counter``, mapped onto the stream clock with paired readings of
    ``recorder.now()``) and the calibrated ``audio.latency``.  The returned take covers
    pattern time ``[-audio.pre_roll, pattern.window)`` like :class:`SimRig`'s, and is
    ``bad`` when samples were lost or the recording did not cover that window.

    ``driver`` and ``recorder`` may be given (tests, demos); by default the config's
    driver (:class:`~zrob_imrl.robot.can.CanDriver` or
    :class:`~zrob_imrl.robot.serial.SerialDriver`) and a sounddevice
    :class:`~zrob_imrl.audio.capture.Recorder` on ``audio.device`` are opened.
    """

    def __init__(self, cfg: Config | None = None, driver=None, recorder=None,
                 seed: int | None = None) -> None:
        self.cfg = cfg or load_config()
        self.takes = 0
        self.seed = self.cfg.seed if seed is None else int(seed)
        if driver is None:
            if self.cfg.rig == "can":
                from .robot.can import CanDriver

                driver = CanDriver(self.cfg)
            elif self.cfg.rig == "serial":
                from .robot.serial import SerialDriver

                driver = SerialDriver(self.cfg)
            else:
                raise ConfigError(f"HardwareRig needs rig: can or rig: serial, not {self.cfg.rig!r}")
            driver.open()
        self.driver = driver
        if recorder is None:
            from .audio.capture import Recorder

            a = self.cfg.audio
            recorder = Recorder(a.device or None, sr=a.sr, channels=a.channels)
            try:
                recorder.open()
            except BaseException:
                self.driver.close()
                raise
        self.recorder = recorder

    def perform(self, plan: Plan) -> Take:
        """Perform ``plan`` on the robots while recording; returns the aligned take."""
        import time

        a = self.cfg.audio
        pre, window = a.pre_roll, self.cfg.pattern.window
        sr = int(self.recorder.sr)
        t_begin = min(plan.start, -pre)
        t_end = max(plan.end, window)
        prepare = getattr(self.driver, "prepare", None)
        if prepare is not None:
            prepare(plan, t_begin, t_end)
        lead = float(getattr(self.driver, "lead_time", lambda p, t: 0.5)(plan, t_begin))
        offset = clock_offset(self.recorder.now)
        # sized from the driver's expected start, but open-ended: a driver that starts late
        # (a loaded host, a slow link) is recorded to its actual end, known once it returns
        self.recorder.start_take(lead + (t_end - t_begin) + TAKE_TAIL, open_end=True)
        called = time.perf_counter()
        try:
            tel = self.driver.perform(plan, t_begin, t_end)
        except BaseException:
            self.recorder.cancel_take()
            raise
        after = clock_offset(self.recorder.now)
        rec = self.recorder.finish_take(until=tel["start"] + after + (t_end - t_begin) + TAKE_TAIL)
        offset = 0.5 * (offset + after)  # the two clocks drift apart slowly
        start_stream = tel["start"] + offset          # stream time of pattern time t_begin
        pt0 = t_begin + (rec.t0 - start_stream)       # pattern time of the recording's sample 0
        n = int(round((pre + window) * sr))
        i0 = int(round((-pre - pt0) * sr))
        audio = np.asarray(rec.audio, dtype=np.float32)
        mono = audio[:, 0] if audio.ndim == 2 and audio.shape[1] == 1 else (
            audio.mean(axis=1) if audio.ndim == 2 else audio)
        out = np.zeros(n, dtype=np.float32)
        lo, hi = max(i0, 0), min(i0 + n, len(mono))
        covered = hi > lo and lo == i0 and hi == i0 + n
        if hi > lo:
            out[lo - i0:hi - i0] = mono[lo:hi]
        take_no = self.takes
        self.takes += 1
        tel = dict(tel, take=take_no, clock_offset=offset, start_delay=start_stream - offset - called,
                   audio_covered=covered, overflows=rec.overflows, plan=plan)
        return Take(out, sr, pt0 + i0 / sr - a.latency, bad=rec.bad or not covered, telemetry=tel)

    def close(self) -> None:
        """Stop the motors safely and release the driver and the recorder."""
        try:
            self.driver.close()
        finally:
            self.recorder.close()

    def __enter__(self) -> "HardwareRig":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def make_rig(cfg: Config | None = None, seed: int | None = None):
    """The rig the config names: :class:`SimRig` for ``rig: sim`` (the default), the stand-in
    for real arms for ``rig: standin`` (``zrob_imrl.standin``),
    :class:`HardwareRig` for ``rig: can`` / ``rig: serial`` once its driver is configured."""
    cfg = cfg or load_config()
    if cfg.rig == "sim":
        return SimRig(cfg, seed)
    if cfg.rig == "standin":
        from .standin import StandinRig

        return StandinRig(cfg, seed)
    what = {"can": ("robot.can.interface", cfg.robot.can.interface, "configs/zrob_can.yaml"),
            "serial": ("robot.serial.port", cfg.robot.serial.port, "configs/zrob_serial.yaml")}.get(cfg.rig)
    if what is None:  # pragma: no cover - CHOICES restricts rig
        raise ConfigError(f"unknown rig {cfg.rig!r}")
    key, value, example = what
    if not value:
        raise NotAvailableError(f"rig {cfg.rig!r} needs the hardware drivers configured: {key} is empty "
                                f"(see {example} and docs/hardware.md); or use rig: sim")
    return HardwareRig(cfg, seed=seed)


__all__ = ["Take", "SimRig", "HardwareRig", "make_rig"]
