"""A stand-in for real arms: the simulated rig with hidden parameters (``rig: standin``).

The real ZRob arms are not here, so identification (``zrob identify``) and, later,
pretraining are measured on this: the simulated pair whose physical parameters are
drawn away from the config's values from ``standin.seed``, within the ranges below
(``docs/sim2real.md`` says why they are plausible), with the config's timing jitter and
per-take parameter noise (``configs/standin.yaml`` turns both on) and a drum sound unlike
the default's (a recorded snare, ``standin.sound``, or a synthetic drum of other modes).

The drawn values live only inside :class:`StandinRig` (``_hidden``): the run directory
keeps the config (the seed, not the values), the takes carry no simulated hits
(``Take.hits`` is empty, as on hardware), so what identification can use is what a real
rig would give it: the commanded plans, the audio and what was detected in it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from .config import AcousticParams, ArmParams, Config, DrumParams
from .errors import NotAvailableError
from .rig import SimRig, Take
from .trajectory import Plan

#: the draws, relative to the config's value: (kind, low, high) at ``standin.spread = 1``;
#: ``log``: the value times exp(U(log low, log high)); ``add``: the value plus U(low, high)
RANGES: dict[str, tuple[str, float, float]] = {
    "k": ("log", 0.7, 1.4),            # gripper spring stiffness (springs of one batch: +-30 %)
    "c": ("log", 0.6, 1.6),            # gripper damping (friction of the pivot, poorly known)
    "phi_rest": ("add", -0.1, 0.1),    # rad, how the stick sits in the gripper
    "gain": ("log", 0.6, 1.5),         # loudness of each arm at the microphone (distance, angle)
    "height": ("add", -0.01, 0.01),    # m, the drum head's height under the motor axis
    "k_c": ("log", 0.5, 2.0),          # contact stiffness (head tension)
    "latency": ("add", -0.002, 0.008), # s, the acoustic and audio-interface latency
}


@dataclass(frozen=True)
class Hidden:
    """The drawn values (never written anywhere: tests and benchmarks compare against them)."""

    arms: dict[str, ArmParams]
    gains: dict[str, float]
    drum: DrumParams
    latency: float


def _draw(rng: np.random.Generator, key: str, value: float, spread: float) -> float:
    kind, lo, hi = RANGES[key]
    if kind == "log":
        return float(value * math.exp(spread * rng.uniform(math.log(lo), math.log(hi))))
    return float(value + spread * rng.uniform(lo, hi))


def draw_hidden(cfg: Config) -> Hidden:
    """The stand-in's parameters for ``cfg.standin.seed`` (deterministic)."""
    s = cfg.standin
    rng = np.random.default_rng(np.random.SeedSequence([s.seed, 0x57A1D]))
    arms, gains = {}, {}
    for a in cfg.arms:
        p = a.physics
        phi = _draw(rng, "phi_rest", p.phi_rest, s.spread)
        phi = min(max(phi, p.phi_min + 0.05), p.phi_max - 0.05)
        arms[a.name] = dataclasses.replace(p, k=_draw(rng, "k", p.k, s.spread), c=_draw(rng, "c", p.c, s.spread),
                                           phi_rest=phi)
        gains[a.name] = _draw(rng, "gain", a.gain, s.spread)
    drum = dataclasses.replace(cfg.drum, height=_draw(rng, "height", cfg.drum.height, s.spread),
                               k_c=_draw(rng, "k_c", cfg.drum.k_c, s.spread))
    latency = max(0.0, _draw(rng, "latency", cfg.acoustics.latency, s.spread))
    return Hidden(arms, gains, drum, latency)


#: the synthetic drum when no sample is given: a lower, looser head, a softer stick
#: and duller wires than the default's
SYNTH_DRUM = dict(head_freq=165.0, head_decay=0.08, snare_decay=0.05, snare_band=(900.0, 6500.0),
                  click_decay=0.0008, hum_freq=120.0, noise_level=0.003)


def sound_files(sound: str) -> list[str]:
    """The files of ``standin.sound``: one, or a drum's velocity layers separated by commas
    (softest first); ``''``: none (the synthetic drum)."""
    return [str(Path(f.strip()).expanduser()) for f in sound.split(",") if f.strip()]


def layer_of(velocity, layers: int, v_ref: float) -> np.ndarray:
    """Which of ``layers`` velocity layers a hit of tip speed ``velocity`` (m/s) plays: the
    layers share the speeds from 0 to ``2 v_ref`` equally (as a sampler's layers share MIDI
    velocities 0-127), faster hits the loudest layer. A drum struck harder sounds brighter,
    not only louder: a stand-in that scales one recording has one timbre at every speed."""
    v = np.maximum(np.asarray(velocity, dtype=float), 0.0)
    return np.minimum((v / (2.0 * v_ref) * layers).astype(np.int64), layers - 1)


@lru_cache(maxsize=16)
def _sample_template(path: str, sr: int, length: float) -> np.ndarray:
    """A recorded drum hit as a (1, n) template: mono, at ``sr``, from its first sample
    above 1 % of its peak, peak 1."""
    import soundfile as sf
    from scipy.signal import resample_poly

    try:
        x, file_sr = sf.read(path, dtype="float64", always_2d=True)
    except (RuntimeError, OSError) as exc:
        raise NotAvailableError(f"standin.sound {path!r} cannot be read ({exc}); the shipped "
                                "configs/standin.yaml names a snare of hydrogen-drumkits "
                                "(apt-get install hydrogen-drumkits), or set standin.sound to ''") from None
    x = x.mean(axis=1)
    if file_sr != sr:
        g = math.gcd(int(sr), int(file_sr))
        x = resample_poly(x, sr // g, file_sr // g)
    peak = np.abs(x).max()
    if not peak > 0:
        raise NotAvailableError(f"standin.sound {path!r} is silent")
    start = int(np.argmax(np.abs(x) >= 0.01 * peak))
    x = x[start:start + int(length * sr)] / peak
    return x.astype(np.float32)[None, :]


class StandinRig(SimRig):
    """The simulated rig with hidden parameters, heard through another drum.

    Takes are made like :class:`~zrob_imrl.rig.SimRig`'s (same seeding per take, same
    jitter and parameter noise) but with the hidden arms, drum, latency and per-arm
    gains, and with ``Take.hits`` empty, as a hardware rig has no ground truth.
    """

    def __init__(self, cfg: Config | None = None, seed: int | None = None) -> None:
        super().__init__(cfg, seed)
        self._hidden = draw_hidden(self.cfg)
        self.arms = dict(self._hidden.arms)   # SimRig's parameter noise works on these
        acoustics = self.cfg.acoustics
        if not self.cfg.standin.sound:
            acoustics = dataclasses.replace(acoustics, **SYNTH_DRUM)
        self._acoustics: AcousticParams = dataclasses.replace(acoustics, latency=self._hidden.latency)
        for f in sound_files(self.cfg.standin.sound):  # every file read now: a bad one fails here
            _sample_template(f, self.cfg.audio.sr, acoustics.length)

    def _templates(self) -> np.ndarray:
        """The hit templates: the synthetic drum's variants, or the recorded sound's layers
        (one row per file of ``standin.sound``, softest first)."""
        from .sim.acoustics import hit_templates

        files = sound_files(self.cfg.standin.sound)
        if not files:
            return hit_templates(self._acoustics, self.cfg.audio.sr)
        rows = [_sample_template(f, self.cfg.audio.sr, self._acoustics.length)[0] for f in files]
        out = np.zeros((len(rows), max(len(r) for r in rows)), dtype=np.float32)
        for i, r in enumerate(rows):
            out[i, :len(r)] = r
        return out

    def perform(self, plan: Plan) -> Take:
        """Play ``plan`` on the hidden rig; the take as a real rig's (no hits, no traces)."""
        from .sim.acoustics import render

        take_no, rng, played, result, start, end = self._simulate(plan, self._hidden.drum)
        a = self.cfg.audio
        p = self._acoustics
        audio = render(None, end - start, sr=a.sr, params=p, seed=int(rng.integers(2**31)), t_start=start)
        if result.hits:
            times = np.array([h.time for h in result.hits])
            amps = np.array([self._hidden.gains[h.arm] for h in result.hits]) * p.amplitude(
                [h.velocity for h in result.hits])
            templates = self._templates()
            which = rng.integers(templates.shape[0], size=times.size)
            if self.cfg.standin.sound and templates.shape[0] > 1:  # velocity layers: by the hit's speed
                which = layer_of([h.velocity for h in result.hits], templates.shape[0], p.v_ref)
            starts = np.round((times + p.latency - start) * a.sr).astype(np.int64)
            m, n = templates.shape[1], audio.size
            for s, amp, w in zip(starts, amps.astype(np.float32), which):
                lo, hi = max(s, 0), min(s + m, n)
                if lo < hi and amp > 0:
                    audio[lo:hi] += amp * templates[w, lo - s:hi - s]
            np.clip(audio, -1.0, 1.0, out=audio)
        self.takes += 1
        return Take(audio, a.sr, start - a.latency, hits=[], telemetry={"take": take_no})


__all__ = ["RANGES", "Hidden", "StandinRig", "draw_hidden", "SYNTH_DRUM", "layer_of", "sound_files"]
