"""One config tree, loaded into typed dataclasses and validated on load.

The dataclass defaults below *are* the default config; ``configs/default.yaml`` is the
same tree written out with comments (a test keeps the two equal).  A YAML file given to
:func:`load_config` only needs the keys it changes, and ``overrides`` such as
``"train.episodes=20"`` or ``"arms.left.f_range=[6, 10]"`` are applied on top.

Every error names the dotted key: an unknown key names the nearest valid key, a value
out of range names the range and its unit.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import math
import re
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Union

import yaml

from .errors import ConfigError, SimError
from .trajectory import SINGLE_STROKE_RANGES

PI = math.pi


def fld(default: Any, lo: float | None = None, hi: float | None = None, unit: str = "",
        doc: str = "") -> Any:
    """A dataclass field with an inclusive range and a unit, checked on load."""
    meta = {"range": (lo, hi), "unit": unit, "doc": doc}
    if isinstance(default, (list, dict)) or dataclasses.is_dataclass(default):
        return field(default_factory=lambda: copy.deepcopy(default), metadata=meta)
    return field(default=default, metadata=meta)


# --------------------------------------------------------------------------- schema


@dataclass
class PatternConfig:
    """How a MIDI file becomes a pattern for the arms (see ``docs/midi.md``)."""

    window: float = fld(1.5, 0.1, 30.0, "s", "longest pattern accepted; also the take length")
    channels: list[int] = fld([10], 1, 16, "", "MIDI channels played (1-16; GM drums are 10)")
    note_map: dict[int, str] = fld({38: "right", 40: "left"}, doc="note number -> arm")
    unmapped: str = fld("alternate", doc="notes not in note_map: alternate | ignore | error | an arm name")
    merge: float = fld(0.001, 0.0, 0.02, "s", "notes of one arm closer than this are one stroke")
    strict: bool = fld(False, doc="notes of one arm closer than it can strike (1 / its f_range high): false = a warning, true = an error (docs/midi.md)")


@dataclass(frozen=True)
class ArmParams:
    """Mechanics of one ZRob arm holding a 40 cm hickory stick (``docs/contact.md``)."""

    L1: float = fld(0.15, 0.01, 1.0, "m", "motor axis to gripper pivot")
    L2: float = fld(0.30, 0.01, 1.0, "m", "gripper pivot to stick tip")
    r2: float = fld(0.08, 0.0, 1.0, "m", "gripper pivot to the stick's centre of mass")
    m: float = fld(0.05, 0.001, 1.0, "kg", "stick mass")
    I: float = fld(7.0e-4, 1e-7, 0.1, "kg*m^2", "stick (and moving jaw) inertia about its centre of mass")
    k: float = fld(10.0, 0.01, 1000.0, "N*m/rad", "gripper spring stiffness")
    phi_rest: float = fld(-0.2, -1.5, 1.5, "rad", "spring rest angle of the stick to the link (+ = tip up)")
    c: float = fld(0.04, 0.0, 10.0, "N*m*s/rad", "gripper joint damping")
    phi_min: float = fld(-0.9, -3.0, 0.0, "rad", "lower hard stop of the gripper")
    phi_max: float = fld(0.9, 0.0, 3.0, "rad", "upper hard stop of the gripper")
    stop_k: float = fld(60.0, 0.0, 1e6, "N*m/rad^1.5", "stiffness of the rubber hard stops")
    stop_c: float = fld(0.5, 0.0, 100.0, "s/rad", "Hunt-Crossley damping of the hard stops")
    tracking_tau: float = fld(0.003, 0.0, 0.1, "s", "motor tracking time constant (0 = exact)")
    max_speed: float = fld(40.0, 0.1, 1000.0, "rad/s", "motor speed limit")
    max_accel: float = fld(1500.0, 1.0, 1e6, "rad/s^2", "motor acceleration limit (peak torque / arm inertia)")

    @property
    def delta(self) -> float:
        """Eq. 3: inertia of the stick about the gripper pivot, kg*m^2."""
        return self.I + self.m * self.r2 ** 2

    @property
    def beta(self) -> float:
        """Eq. 4: coupling inertia m L1 r2, kg*m^2."""
        return self.m * self.L1 * self.r2

    def validate(self) -> None:
        """Raise :class:`SimError` for a value the model cannot use."""
        for name in ("L1", "L2", "r2", "m", "I", "k", "max_speed", "max_accel"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise SimError(f"ArmParams.{name} must be > 0, got {v!r}")
        for name in ("c", "stop_k", "stop_c", "tracking_tau"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise SimError(f"ArmParams.{name} must be >= 0, got {v!r}")
        if not (self.phi_min < self.phi_rest < self.phi_max):
            raise SimError(f"need phi_min < phi_rest < phi_max, got {self.phi_min}, "
                           f"{self.phi_rest}, {self.phi_max}")
        if self.r2 > self.L2:
            raise SimError(f"ArmParams.r2 = {self.r2} m lies beyond the tip (L2 = {self.L2} m)")
        if self.k <= self.m * 9.81 * self.r2:
            raise SimError(f"spring k = {self.k} N*m/rad is too weak to hold the stick "
                           f"(needs > m g r2 = {self.m * 9.81 * self.r2:.4f} N*m/rad)")

    def _validate(self, path: str) -> None:
        _as_config_error(self.validate, path)


@dataclass(frozen=True)
class DrumParams:
    """The snare's batter head: a horizontal plane below the motor axis (``docs/contact.md``)."""

    height: float = fld(-0.118, -2.0, 2.0, "m", "membrane height relative to the motor axis")
    x_min: float = fld(0.25, -2.0, 2.0, "m", "near edge of the head under the stick tip")
    x_max: float = fld(0.60, -2.0, 2.0, "m", "far edge of the head")
    k_c: float = fld(3.0e5, 1.0, 1e10, "N/m^n", "Hunt-Crossley contact stiffness")
    n: float = fld(1.5, 1.0, 3.0, "", "contact force exponent")
    c_h: float = fld(0.05, 0.0, 10.0, "s/m", "Hunt-Crossley damping")

    def validate(self) -> None:
        if not self.x_min < self.x_max:
            raise SimError(f"DrumParams needs x_min < x_max, got {self.x_min}, {self.x_max}")
        for name in ("k_c", "n"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise SimError(f"DrumParams.{name} must be > 0, got {v!r}")
        if not (math.isfinite(self.c_h) and self.c_h >= 0):
            raise SimError(f"DrumParams.c_h must be >= 0, got {self.c_h!r}")

    def _validate(self, path: str) -> None:
        _as_config_error(self.validate, path)


@dataclass(frozen=True)
class SimParams:
    """The built-in simulated rig: integrator settings and realism switches."""

    dt: float = fld(1.0e-3, 1e-6, 0.01, "s", "RK4 step in free flight")
    dt_contact: float = fld(1.0e-4, 1e-7, 0.01, "s", "RK4 step near and in contact")
    contact_margin: float = fld(1.0e-3, 0.0, 0.1, "m", "tip gap below which the fine step is used")
    settle: float = fld(0.1, 0.0, 5.0, "s", "rest before the first stroke")
    tail: float = fld(0.1, 0.0, 5.0, "s", "simulated after the last stroke ends")
    min_hit_velocity: float = fld(0.05, 0.0, 10.0, "m/s", "slower contacts are not hits")
    jitter: float = fld(0.0, 0.0, 0.05, "s", "SD of random timing error per stroke (realism)")
    param_noise: float = fld(0.0, 0.0, 0.2, "", "relative SD of per-take physical parameter noise (realism)")

    def validate(self) -> None:
        for name in ("dt", "dt_contact"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0 < v <= 0.01):
                raise SimError(f"SimParams.{name} must be in (0, 0.01] s, got {v!r}")
        if self.dt_contact > self.dt:
            raise SimError(f"SimParams.dt_contact = {self.dt_contact} s must not exceed dt = {self.dt} s")
        for name in ("contact_margin", "settle", "tail", "min_hit_velocity", "jitter", "param_noise"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise SimError(f"SimParams.{name} must be >= 0, got {v!r}")

    def _validate(self, path: str) -> None:
        _as_config_error(self.validate, path)

    def halved(self) -> "SimParams":
        """The same settings with both time steps halved (convergence checks)."""
        return dataclasses.replace(self, dt=self.dt / 2, dt_contact=self.dt_contact / 2)


@dataclass(frozen=True)
class AcousticParams:
    """What the simulated microphone hears (``zrob_imrl.sim.acoustics``; amplitudes in full scale)."""

    latency: float = fld(0.004, 0.0, 1.0, "s", "stick contact to onset in the recording")
    gain: float = fld(0.25, 0.0, 10.0, "", "peak amplitude of a hit at v_ref")
    v_ref: float = fld(10.0, 0.01, 100.0, "m/s", "reference impact speed")
    exponent: float = fld(0.8, 0.01, 4.0, "", "loudness law: amplitude ~ v ** exponent")
    head_freq: float = fld(210.0, 20.0, 2000.0, "Hz", "batter head fundamental")
    head_decay: float = fld(0.05, 0.001, 2.0, "s", "head tone decay time constant")
    snare_decay: float = fld(0.03, 0.001, 2.0, "s", "snare-wire noise decay time constant")
    snare_band: tuple[float, float] = fld((1500.0, 9000.0), 1.0, 96000.0, "Hz", "snare noise pass band")
    click_decay: float = fld(0.0004, 1e-5, 0.01, "s", "stick click decay time constant")
    length: float = fld(0.3, 0.01, 5.0, "s", "length of one hit template")
    variants: int = fld(4, 1, 64, "", "distinct noise bursts the hits cycle through")
    noise_level: float = fld(0.002, 0.0, 1.0, "", "RMS of the background white noise")
    hum_level: float = fld(0.004, 0.0, 1.0, "", "peak amplitude of the motor hum's fundamental")
    hum_freq: float = fld(150.0, 1.0, 10000.0, "Hz", "hum fundamental")
    hum_harmonics: int = fld(5, 0, 50, "", "hum harmonics (amplitude 1/k for the k-th)")

    def validate(self, sr: int) -> None:
        """Raise :class:`SimError` for values the renderer cannot use at rate ``sr``."""
        positive = ("gain", "v_ref", "exponent", "head_freq", "head_decay", "snare_decay",
                    "click_decay", "length", "hum_freq")
        for name in positive:
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise SimError(f"AcousticParams.{name} must be > 0, got {v!r}")
        for name in ("latency", "noise_level", "hum_level"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise SimError(f"AcousticParams.{name} must be >= 0, got {v!r}")
        lo, hi = self.snare_band
        if not 0 < lo < hi < sr / 2:
            raise SimError(f"AcousticParams.snare_band must satisfy 0 < low < high < sr/2 = "
                           f"{sr / 2:g} Hz, got {self.snare_band}")
        if self.variants < 1 or self.hum_harmonics < 0:
            raise SimError("AcousticParams.variants must be >= 1 and hum_harmonics >= 0")

    def amplitude(self, velocity):
        """Peak amplitude of a hit with downward tip speed ``velocity`` (m/s)."""
        import numpy as np

        v = np.maximum(np.asarray(velocity, dtype=float), 0.0)
        return self.gain * (v / self.v_ref) ** self.exponent


def _as_config_error(check, path: str) -> None:
    try:
        check()
    except SimError as exc:
        raise ConfigError(f"{path}: {exc}") from None


@dataclass
class ArmConfig:
    """One arm: its name, its exploration range (paper Fig. 10) and its vertical shift."""

    name: str = "right"
    f_range: list[float] = fld([5.0, 11.0], 1.0, 12.0, "Hz", "stroke frequency explored")
    A_range: list[float] = fld([PI / 8, PI / 4], PI / 8, PI / 4, "rad", "stroke amplitude explored")
    B: float = fld(PI / 12, 0.0, PI / 6, "rad", "vertical shift of every stroke (Table 1)")
    gain: float = fld(1.0, 0.0, 10.0, "", "loudness of this arm's hits at the microphone relative to acoustics.gain (zrob identify fits it)")
    physics: ArmParams = field(default_factory=ArmParams)

    def _validate(self, path: str) -> None:
        for key in ("f_range", "A_range"):
            lo_hi = getattr(self, key)
            if len(lo_hi) != 2 or lo_hi[0] > lo_hi[1]:
                raise ConfigError(f"{path}.{key} must be [low, high] with low <= high, got {lo_hi}")


def _default_arms() -> list[ArmConfig]:
    """The paper's pair: springs of different stiffness.  The right gripper is stiff and
    well damped (15.8 Hz, damping ratio 0.2), the left soft and lightly damped (8.6 Hz, 0.03)."""
    return [ArmConfig(name="right", physics=ArmParams(k=10.0, c=0.04)),
            ArmConfig(name="left", physics=ArmParams(k=3.0, c=0.0033))]


@dataclass
class AudioConfig:
    """Recording and onset detection."""

    sr: int = fld(44100, 8000, 192000, "Hz", "sample rate")
    channels: int = fld(1, 1, 32, "", "input channels")
    device: str = fld("", doc="input device name or index; empty = default")
    pre_roll: float = fld(0.3, 0.0, 5.0, "s", "recorded before pattern time 0")
    latency: float = fld(0.004, 0.0, 1.0, "s", "calibrated delay from a hit to its onset in the audio, removed when aligning takes")
    bin: float = fld(0.02, 0.001, 0.2, "s", "onset feature vector bin width")


@dataclass
class OnsetConfig:
    """Onset detection tuned for robot drumming (see ``docs/onsets.md``)."""

    method: str = fld("learned", doc="learned: the onset model picks the envelope peaks that are strokes; rules: the thresholds below do (docs/onsets.md)")
    candidate_threshold: float = fld(0.4, 0.0, 60.0, "dB", "learned: envelope peaks the model looks at")
    min_prob: float | None = fld(None, 0.0, 1.0, "", "learned: probability a peak belongs to a stroke that keeps it; empty = the onset model's own (0.5 for models that record none; docs/onsets.md)")
    screen: bool = fld(True, doc="learned: the model judges only the peaks that pass min_snr (the rest are dropped either way); false: the model judges every peak, as before the screen (the same onsets but for a rounding at min_prob, docs/performance.md)")
    model: str = fld("", doc="learned: onset model file calibrated on this drum by zrob calibrate --onsets (relative to the config file); empty = the shipped model (also named shipped:3); shipped:1, shipped:2 = the ones shipped until 2026-12-23 and 2026-12-24 (docs/onsets.md)")

    frame: float = fld(0.0232, 0.002, 0.1, "s", "analysis window (rounded to a power of two in samples)")
    hop: float = fld(0.0029, 0.0005, 0.05, "s", "hop between frames")
    n_mels: int = fld(64, 8, 256, "", "mel bands")
    fmin: float = fld(40.0, 0.0, 10000.0, "Hz", "lowest band edge")
    fmax: float = fld(16000.0, 1000.0, 96000.0, "Hz", "highest band edge (capped at sr/2)")
    background: float = fld(0.15, 0.02, 2.0, "s", "window of the stationary background removed from each band")
    lag: int = fld(2, 1, 10, "frames", "spectral flux lag")
    top: float = fld(0.5, 0.01, 1.0, "", "fraction of bands, those rising most, averaged into the envelope")
    threshold: float = fld(1.0, 0.0, 60.0, "dB", "rules: mean rise across bands an onset needs")
    spread: float = fld(2.5, 0.0, 100.0, "", "rules: and this many robust deviations (MAD) above the envelope's median")
    relative: float = fld(0.1, 0.0, 1.0, "", "rules: peak also needs this fraction of the loudest peak's strength")
    min_snr: float = fld(6.0, -60.0, 60.0, "dB", "power an onset adds over the stationary background")
    min_gap: float = fld(0.025, 0.0, 1.0, "s", "closest two onsets may be")
    refine: bool = True
    attack_contrast: float = fld(15.0, 0.0, 120.0, "dB", "rise of the waveform envelope that times an onset to the sample (else soft_lead)")
    sharp_rise: float = fld(6.0, 0.0, 120.0, "dB", "fine flux rise that marks a sharp attack, timed on the waveform whatever its contrast")
    soft_lead: float = fld(0.010, 0.0, 0.05, "s", "rules: an onset not visible in the waveform starts this long before the fine flux peak")


@dataclass
class RewardConfig:
    """Extrinsic reward (see ``docs/reward.md``)."""

    kind: str = fld("matched", doc="matched | paper (Eq. 6)")
    window: float = fld(0.05, 0.001, 0.5, "s", "largest onset-to-note distance that matches")
    velocity_weight: float = fld(0.1, 0.0, 10.0, "", "weight of loudness departing from MIDI velocity")


@dataclass
class AgentConfig:
    """DDPG (paper section 4.1 and Table 2)."""

    actor_lr: float = fld(0.001, 0.0, 1.0, "", "Table 2")
    critic_lr: float = fld(0.002, 0.0, 1.0, "", "Table 2")
    tau: float = fld(0.005, 0.0, 1.0, "", "soft target update, Table 2")
    gamma: float = fld(0.99, 0.0, 1.0, "", "discount, Table 2")
    sigma: float = fld(0.05, 0.0, 10.0, "", "exploration noise scale, Table 2")
    ou_theta: float = fld(0.15, 0.0, 10.0, "", "Ornstein-Uhlenbeck mean reversion")
    ou_dt: float = fld(1.0, 1e-6, 100.0, "", "Ornstein-Uhlenbeck time step (needs 0 < ou_theta * ou_dt < 2)")
    noise: str = fld("ou", doc="ou | gaussian | none")
    actor_hidden: list[int] = fld([150, 100], 1, 4096, "", "actor layers, section 4.1")
    critic_state_hidden: list[int] = fld([20, 20], 1, 4096, "", "critic state path, section 4.1")
    critic_action_hidden: list[int] = fld([20], 1, 4096, "", "critic action path, section 4.1")
    critic_merged_hidden: list[int] = fld([], 1, 4096, "", "layers after the two critic paths join (none: one linear layer to Q)")
    batch_size: int = fld(64, 1, 65536)
    buffer_size: int = fld(100000, 1, 10**8)
    warmup_steps: int = fld(0, 0, 10**8, "steps", "random actions before the policy acts")
    start_offset: float = fld(0.0, 0.0, 0.95, "", "per-seed random start: the initial policy's action for "
                              "s = 0 is drawn uniformly from [-x, x]^D (0: the networks' own)")
    gradient_steps: int = fld(1, 0, 1000, "", "updates per environment step")


@dataclass
class CuriosityConfig:
    """Internal model and intrinsic reward (Algorithm 2)."""

    kind: str = fld("progress", doc="progress | progress_literal | progress_mean | iac | surprise | none "
                                     "(docs/intrinsic.md)")
    lr: float = fld(0.0001, 0.0, 1.0, "", "internal model learning rate, Table 2")
    beta: float = fld(1.0, 0.0, 1000.0, "", "weight of the intrinsic reward")
    normalize: bool = False
    window: int = fld(10, 1, 10**4, "", "iac: takes in each of the two windows whose mean errors are compared")


@dataclass
class TrainConfig:
    """Algorithm 1."""

    episodes: int = fld(200, 1, 10**6, "", "N")
    steps: int = fld(25, 1, 10**6, "", "T")
    intrinsic: bool = False
    runs_dir: str = "runs"
    record: bool = fld(True, doc="keep every take as a dataset in the run: RUN/takes (Parquet), RUN/audio "
                                 "(FLAC), RUN/telemetry (hardware); docs/data.md")
    threads: int = fld(1, 1, 256, "", "torch CPU threads (the paper's small networks run fastest on one)")


@dataclass
class MotorConfig:
    """One AK motor driving one arm (CAN rig); the ``*_max`` fields override the model's MIT ranges (0 = model's)."""

    arm: str = fld("right", doc="the arm this motor moves")
    id: int = fld(1, 1, 127, "", "CAN id of the motor (standard 11-bit frame)")
    model: str = fld("AK80-6", doc="AK80-6 | AK60-6 | AK80-9 | AK70-10 (MIT ranges)")
    direction: int = fld(1, -1, 1, "", "+1 or -1: sign of motor angle per arm angle")
    zero: float = fld(0.0, -12.5, 12.5, "rad", "motor angle at arm angle 0 (after set-zero)")
    kp: float = fld(40.0, 0.0, 500.0, "N*m/rad", "position gain streamed with every setpoint")
    kd: float = fld(1.0, 0.0, 5.0, "N*m*s/rad", "velocity gain streamed with every setpoint")
    p_max: float = fld(0.0, 0.0, 100.0, "rad", "override the model's position range (0 = model's)")
    v_max: float = fld(0.0, 0.0, 1000.0, "rad/s", "override the model's velocity range (0 = model's)")
    t_max: float = fld(0.0, 0.0, 1000.0, "N*m", "override the model's torque range (0 = model's)")
    kp_max: float = fld(0.0, 0.0, 5000.0, "N*m/rad", "override the model's kp range (0 = model's)")
    kd_max: float = fld(0.0, 0.0, 100.0, "N*m*s/rad", "override the model's kd range (0 = model's)")

    def _validate(self, path: str) -> None:
        from .robot.mit import MODELS

        if self.model not in MODELS:
            near = difflib.get_close_matches(self.model, list(MODELS), n=1)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise ConfigError(f"{path}.model = {self.model!r} is not one of {', '.join(MODELS)}{hint}")
        if self.direction not in (-1, 1):
            raise ConfigError(f"{path}.direction must be 1 or -1, got {self.direction}")


def _default_motors() -> list[MotorConfig]:
    return [MotorConfig(arm="right", id=1), MotorConfig(arm="left", id=2)]


@dataclass
class CanConfig:
    """Host-streamed MIT mode over python-can (``docs/hardware.md``)."""

    interface: str = fld("", doc="python-can interface: socketcan | pcan | slcan | gs_usb | kvaser | virtual; empty = not configured")
    channel: str = fld("can0", doc="python-can channel (can0, PCAN_USBBUS1, /dev/ttyACM0, ...)")
    bitrate: int = fld(1000000, 10000, 8000000, "bit/s", "CAN bit rate (AK motors: 1 Mbit/s)")
    rate: float = fld(500.0, 10.0, 2000.0, "Hz", "setpoint streaming rate per motor")
    reply_timeout: float = fld(0.05, 0.002, 5.0, "s", "longest silence of a motor before a safe stop")
    realtime: bool = fld(False, doc="run the streaming thread with SCHED_FIFO priority when the OS allows it (off: with the GIL it stalls more than it helps, see docs/hardware.md)")
    sim_motors: bool = fld(False, doc="with interface virtual: simulated AK motors answer in this process (demos)")
    motors: list[MotorConfig] = field(default_factory=_default_motors)


@dataclass
class SerialConfig:
    """An Arduino that hosts the trajectory functions (``docs/protocol.md``)."""

    port: str = fld("", doc="serial port (/dev/ttyACM0, COM3); empty = not configured")
    baudrate: int = fld(115200, 1200, 4000000, "baud", "serial speed")
    ready_timeout: float = fld(4.0, 0.1, 30.0, "s", "wait for the ready banner after opening (the board resets)")
    reply_timeout: float = fld(0.5, 0.01, 10.0, "s", "wait for an ack or a status reply")
    heartbeat: float = fld(0.2, 0.01, 5.0, "s", "host heartbeat period; the board stops the motors after 3 missed")
    retries: int = fld(3, 0, 20, "", "resends of a frame that got no ack or a nack")


@dataclass
class RobotConfig:
    """Hardware rigs (``rig: can`` or ``rig: serial``): drivers and safety limits."""

    min_angle: float = fld(-0.6, -PI, PI, "rad", "lowest arm angle any setpoint may command")
    max_angle: float = fld(1.5, -PI, PI, "rad", "highest arm angle any setpoint may command")
    max_velocity: float = fld(60.0, 0.1, 1000.0, "rad/s", "fastest arm velocity any setpoint may command (Table 1 peaks at 59.2)")
    max_temperature: float = fld(70.0, 0.0, 150.0, "degC", "motor temperature that triggers a safe stop")
    lead: float = fld(0.2, 0.0, 5.0, "s", "hold the start angle this long before the plan's first move")
    can: CanConfig = field(default_factory=CanConfig)
    serial: SerialConfig = field(default_factory=SerialConfig)

    def _validate(self, path: str) -> None:
        if self.min_angle >= self.max_angle:
            raise ConfigError(f"{path}.min_angle = {self.min_angle} must be below max_angle = {self.max_angle}")
        arms = [m.arm for m in self.can.motors]
        ids = [m.id for m in self.can.motors]
        if len(set(arms)) != len(arms) or len(set(ids)) != len(ids):
            raise ConfigError(f"{path}.can.motors: arms {arms} and ids {ids} must be unique")


@dataclass
class StandinConfig:
    """``rig: standin``: the simulated rig with hidden parameters, a stand-in for real arms (``docs/sim2real.md``).

    ``zrob_imrl.standin``.  Only the seed is in the config: the values it draws stay
    inside the rig, so identification cannot read them."""

    seed: int = fld(0, 0, 2**32 - 1, "", "draws the hidden parameters (springs, damping, rest angles, drum, latency, gains)")
    spread: float = fld(1.0, 0.0, 2.0, "", "scale of the draws' ranges (1 = the documented plausible ranges, 0 = the defaults)")
    sound: str = fld("", doc="drum sample (WAV/FLAC) the microphone hears, or a drum's velocity layers as files separated by commas, softest first (a hit plays the layer of its speed); empty = a synthetic drum unlike the default's")


@dataclass
class Config:
    """The whole tree.  ``rig`` picks the rig; ``sim`` is the built-in default."""

    rig: str = fld("sim", doc="sim | can | serial | standin")
    seed: int = fld(0, 0, 2**32 - 1)
    pattern: PatternConfig = field(default_factory=PatternConfig)
    arms: list[ArmConfig] = field(default_factory=_default_arms)
    sim: SimParams = field(default_factory=SimParams)
    drum: DrumParams = field(default_factory=DrumParams)
    acoustics: AcousticParams = field(default_factory=AcousticParams)
    audio: AudioConfig = field(default_factory=AudioConfig)
    onsets: OnsetConfig = field(default_factory=OnsetConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    agent: AgentConfig = field(default_factory=AgentConfig)
    curiosity: CuriosityConfig = field(default_factory=CuriosityConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    standin: StandinConfig = field(default_factory=StandinConfig)

    @property
    def arm_names(self) -> list[str]:
        return [a.name for a in self.arms]

    def arm(self, name: str) -> ArmConfig:
        for a in self.arms:
            if a.name == name:
                return a
        raise ConfigError(f"no arm named {name!r}; arms are {self.arm_names}")

    def _validate(self, path: str) -> None:
        names = self.arm_names
        if not names:
            raise ConfigError("arms: at least one arm is needed")
        if len(set(names)) != len(names):
            raise ConfigError(f"arms: names must be unique, got {names}")
        for note, arm in self.pattern.note_map.items():
            if not 0 <= note <= 127:
                raise ConfigError(f"pattern.note_map: note {note} is outside [0, 127]")
            if arm not in names:
                raise ConfigError(f"pattern.note_map.{note} = {arm!r} is not an arm; arms are {names}")
        u = self.pattern.unmapped
        if u not in ("alternate", "ignore", "error") and u not in names:
            raise ConfigError(
                f"pattern.unmapped = {u!r}; allowed: alternate, ignore, error or an arm name {names}")
        if self.rig in ("can", "serial"):
            self._check_limits()

    def _check_limits(self) -> None:
        """A hardware rig: every plan the exploration range can produce stays within the
        robot's limits, so that no run dies mid-way on a limit known at its start.

        A stroke of arm ``i`` spans ``[B - A, B + A]`` (lowest point on the note, held at
        ``B + A`` between notes) and peaks at ``2 pi f A`` rad/s; the approach between takes
        runs between hold angles at most half ``max_velocity`` (``robot/can.py``), so
        the corners ``A = A_range[1]``, ``f = f_range[1]`` decide.
        """
        r = self.robot
        for i, arm in enumerate(self.arms):
            key = f"arms[{i}] ({arm.name})"
            a_max, f_max, B = arm.A_range[1], arm.f_range[1], arm.B
            if B - a_max < r.min_angle - 1e-12:
                raise ConfigError(
                    f"{key}: its lowest stroke angle B - A_range[1] = {B:.4f} - {a_max:.4f} = {B - a_max:.4f} rad "
                    f"is below robot.min_angle = {r.min_angle:.4g} rad; the largest A that fits is "
                    f"{B - r.min_angle:.4f} rad (lower robot.min_angle, or narrow A_range, or raise B)")
            if B + a_max > r.max_angle + 1e-12:
                raise ConfigError(
                    f"{key}: its hold angle B + A_range[1] = {B + a_max:.4f} rad is above robot.max_angle = "
                    f"{r.max_angle:.4g} rad; the largest A that fits is {r.max_angle - B:.4f} rad")
            v = 2.0 * math.pi * f_max * a_max
            if v > r.max_velocity + 1e-9:
                raise ConfigError(
                    f"{key}: its fastest stroke 2 pi f_range[1] A_range[1] = {v:.2f} rad/s exceeds "
                    f"robot.max_velocity = {r.max_velocity:.4g} rad/s; at f = {f_max:g} Hz the largest A "
                    f"that fits is {r.max_velocity / (2 * math.pi * f_max):.4f} rad")


#: string fields with a fixed set of values
CHOICES: dict[str, tuple[str, ...]] = {
    "rig": ("sim", "can", "serial", "standin"),
    "reward.kind": ("matched", "paper"),
    "onsets.method": ("learned", "rules"),
    "agent.noise": ("ou", "gaussian", "none"),
    "curiosity.kind": ("progress", "progress_literal", "progress_mean", "iac", "surprise", "none"),
    "robot.can.interface": ("", "socketcan", "pcan", "slcan", "gs_usb", "kvaser", "virtual",
                            "ixxat", "vector", "canalystii", "usb2can", "seeedstudio", "serial"),
}

# ------------------------------------------------------------------------- building

_EXPR = re.compile(r"^[0-9.eE\s*/+\-()]*$")


def _number(text: str) -> float | None:
    """Parse ``'0.5'``, ``'pi/8'`` or ``'2*pi'``: plain arithmetic with ``pi`` only."""
    s = text.strip()
    if _EXPR.match(s.replace("pi", "")) and s:
        try:
            return float(eval(s, {"__builtins__": {}}, {"pi": math.pi}))  # noqa: S307 - checked above
        except Exception:
            return None
    return None


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _convert(tp: Any, value: Any, key: str, meta: typing.Mapping[str, Any]) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, key)
    if origin in (Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _convert(args[0], value, key, meta)
    if origin is list:
        (item,) = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key} must be a list, got {value!r}")
        if dataclasses.is_dataclass(item):
            return [_build(item, v, f"{key}.{i}") for i, v in enumerate(value)]
        return [_convert(item, v, f"{key}[{i}]", meta) for i, v in enumerate(value)]
    if origin is tuple:
        items = typing.get_args(tp)
        if not isinstance(value, (list, tuple)) or len(value) != len(items):
            raise ConfigError(f"{key} must be a list of {len(items)} values, got {value!r}")
        return tuple(_convert(t, v, f"{key}[{i}]", meta) for i, (t, v) in enumerate(zip(items, value)))
    if origin is dict:
        kt, vt = typing.get_args(tp)
        if not isinstance(value, dict):
            raise ConfigError(f"{key} must be a mapping, got {value!r}")
        return {_convert(kt, k, f"{key} key", {}): _convert(vt, v, f"{key}.{k}", {})
                for k, v in value.items()}
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key} must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, str) and value.strip().lstrip("-").isdigit():
            value = int(value)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key} must be an integer, got {value!r}")
        return _check_range(value, key, meta)
    if tp is float:
        if isinstance(value, str):
            parsed = _number(value)
            if parsed is None:
                raise ConfigError(f"{key} must be a number, got {value!r}")
            value = parsed
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ConfigError(f"{key} must be a finite number, got {value!r}")
        return _check_range(float(value), key, meta)
    if tp is str:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            value = str(value)
        if not isinstance(value, str):
            raise ConfigError(f"{key} must be a string, got {value!r}")
        choices = CHOICES.get(key)
        if choices and value not in choices:
            near = difflib.get_close_matches(value, choices, n=1)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise ConfigError(f"{key} = {value!r} is not one of {', '.join(choices)}{hint}")
        return value
    raise ConfigError(f"{key}: unsupported type {_type_name(tp)}")  # a schema bug, not user input


def _check_range(value: float, key: str, meta: typing.Mapping[str, Any]) -> float:
    lo, hi = meta.get("range", (None, None))
    # tolerate rounding of values such as pi/8 written with few digits
    tol = 1e-6 * max(1.0, abs(value))
    if (lo is not None and value < lo - tol) or (hi is not None and value > hi + tol):
        unit = meta.get("unit", "")
        rng = f"[{'-inf' if lo is None else f'{lo:.6g}'}, {'inf' if hi is None else f'{hi:.6g}'}]"
        raise ConfigError(f"{key.split('[')[0]} = {value!r} is outside {rng} {unit}".rstrip())
    return value


def _build(cls: type, data: Any, path: str) -> Any:
    if not isinstance(data, dict):
        raise ConfigError(f"{path or 'config'} must be a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if not f.name.startswith("_")}
    for key in data:
        if key not in fields:
            dotted = f"{path}.{key}" if path else str(key)
            near = difflib.get_close_matches(str(key), list(fields), n=1, cutoff=0.5)
            if near:
                where = f"{path}.{near[0]}" if path else near[0]
                raise ConfigError(f"unknown config key {dotted!r}; did you mean {where!r}?")
            raise ConfigError(f"unknown config key {dotted!r}; valid keys here: {', '.join(fields)}")
    kwargs = {}
    for name, f in fields.items():
        if name in data:
            kwargs[name] = _convert(hints[name], data[name], f"{path}.{name}" if path else name, f.metadata)
    obj = cls(**kwargs)
    if hasattr(obj, "_validate"):
        obj._validate(path)
    return obj


# ------------------------------------------------------------------- dict plumbing


def _plain(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


def to_dict(cfg: Any) -> dict:
    """The config as plain data (what ``save_config`` writes)."""
    return _plain(dataclasses.asdict(cfg))


def _merge(base: Any, extra: Any) -> Any:
    """Deep-merge ``extra`` into ``base``.

    A list of named mappings (the arms) that only names known entries changes those and
    keeps the rest; a list that names a new entry replaces the list.
    """
    if isinstance(base, dict) and isinstance(extra, dict):
        out = dict(base)
        for k, v in extra.items():
            out[k] = _merge(base[k], v) if k in base else v
        return out
    if (isinstance(base, list) and isinstance(extra, list) and extra
            and all(isinstance(x, dict) and "name" in x for x in extra)
            and all(isinstance(x, dict) and "name" in x for x in base)):
        by_name = {x["name"]: x for x in extra}
        if set(by_name) <= {b["name"] for b in base}:  # changes to known arms: keep the others
            return [_merge(b, by_name[b["name"]]) if b["name"] in by_name else b for b in base]
        return extra  # a new set of arms replaces the defaults
    return extra


def _set_dotted(tree: dict, dotted: str, value: Any) -> None:
    parts = dotted.split(".")
    node: Any = tree
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        here = ".".join(parts[: i + 1])
        if isinstance(node, list):
            idx = _list_index(node, part, here)
            if last:
                node[idx] = value
                return
            node = node[idx]
            continue
        if not isinstance(node, dict):
            raise ConfigError(f"--set {dotted}: {'.'.join(parts[:i])} is not a section")
        if last:
            node[part] = value
            return
        if part not in node:
            node[part] = {}  # unknown section: _build names the nearest key
        node = node[part]


def _list_index(node: list, part: str, here: str) -> int:
    if part.isdigit() and int(part) < len(node):
        return int(part)
    names = [x.get("name") for x in node if isinstance(x, dict)]
    if part in names:
        return names.index(part)
    raise ConfigError(f"--set {here}: no entry {part!r}; entries are {names or list(range(len(node)))}")


def parse_override(text: str) -> tuple[str, Any]:
    """``'a.b=value'`` -> ``('a.b', value)`` with the value parsed as YAML."""
    if "=" not in text:
        raise ConfigError(f"override {text!r} must look like dotted.key=value")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key:
        raise ConfigError(f"override {text!r} has no key")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    return key, value


def _read_yaml(path: Path) -> dict:
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ConfigError(f"config file {str(path)!r} not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read config file {str(path)!r}: {exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark else ""
        raise ConfigError(f"config file {str(path)!r}{where} is not valid YAML") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"config file {str(path)!r} must hold a mapping at the top")
    return data


def _beside(data: dict, path: Path) -> dict:
    """``onsets.model`` given relative in the file ``path`` names a file beside it (where
    ``zrob calibrate --onsets`` stores it): made absolute, so a run's saved config finds it."""
    onsets = data.get("onsets")
    model = onsets.get("model") if isinstance(onsets, dict) else None
    if (isinstance(model, str) and model and not model.startswith("shipped:")
            and not Path(model).expanduser().is_absolute()):
        data = dict(data, onsets=dict(onsets, model=str((path.parent / model).absolute())))
    return data


def load_config(path: str | Path | None = None, overrides: Iterable[str] = (),
                base: Config | None = None) -> Config:
    """Load the default config (or ``base``), a YAML file over it, then ``dotted.key=value`` overrides."""
    tree = to_dict(base if base is not None else Config())
    if path is not None:
        tree = _merge(tree, _beside(_read_yaml(Path(path)), Path(path)))
    for text in overrides:
        key, value = parse_override(text)
        _set_dotted(tree, key, value)
    return _build(Config, tree, "")


def with_overrides(cfg: Config, overrides: Iterable[str]) -> Config:
    """A copy of ``cfg`` with ``dotted.key=value`` overrides applied and validated."""
    return load_config(None, overrides, base=cfg)


def config_from_dict(data: dict) -> Config:
    """Build and validate a config from plain data (for example a run's saved config)."""
    return _build(Config, _merge(to_dict(Config()), data), "")


def save_config(cfg: Config, path: str | Path) -> None:
    """Write the resolved config as YAML, atomically (a reader never sees half a file)."""
    from .fsio import atomic_write_text

    atomic_write_text(path, yaml.safe_dump(to_dict(cfg), sort_keys=False))


__all__ = [
    "Config", "PatternConfig", "ArmConfig", "ArmParams", "DrumParams", "SimParams", "AcousticParams", "AudioConfig", "OnsetConfig", "RewardConfig",
    "AgentConfig", "CuriosityConfig", "TrainConfig", "RobotConfig", "CanConfig",
    "SerialConfig", "MotorConfig", "StandinConfig", "load_config", "save_config",
    "config_from_dict", "with_overrides", "to_dict", "parse_override", "SINGLE_STROKE_RANGES",
]
