"""Test scenes for onset detection built from real recorded snare samples.

Debian's ``hydrogen-drumkits`` package ships recorded snare hits from several acoustic
kits.  A scene places them at known times as single, double and triple strokes (35-80
ms apart, rebounds at 35-65 % of the primary's loudness), the way a ZRob arm's gripper
rebounds, and then adds one of the conditions a real rig brings: nothing (clean), white
noise at 20 dB SNR, a servo-like harmonic whine, or a room reverb.

The true onset of a placed sample is where its waveform first reaches 10 % of its peak.
Used by ``benchmarks/bench_onsets.py`` and by the tests (which skip when the package is
not installed).

``make_training_scene`` builds the scenes the onset model learns from
(``scripts/train_onset_model.py``) out of *other* recordings of the same package (rim
shots, snares with the wires off, electronic snares and the kits the benchmark leaves
out) and of the snares recorded into three soundfonts (``SOUNDFONT_HITS``, rendered by
fluidsynth), so that the benchmark measures the model on drums it has never heard.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from zrob_imrl.audio.onset_tuning import servo_click  # noqa: F401 - the scenes' clicks are the package's
# recipes 4 and 5's swelling tails are the package's too (the calibration's scenes use them)
from zrob_imrl.audio.onset_tuning import as_drum, new_drum, new_synth_snare, synth_snare
from zrob_imrl.audio.onset_tuning import band_swells as _band_swells
from zrob_imrl.audio.onset_tuning import swell_band as _swell_band  # noqa: F401 - pinned by the tests
from zrob_imrl.audio.onset_tuning import tail_swells as _tail_swells

KITS = Path("/usr/share/hydrogen/data/drumkits")
# acoustic snare hits (rim shots and electronic snares left out)
SNARE_GLOBS = ["ColomboAcousticDrumkit/snare-opaque*normal?shot*", "ForzeeStereo/Snare-*.wav",
               "Millo-Drums_v.1/snare*.flac", "Millo_MultiLayered2/?snare_0[2-5].flac",
               "The Black Pearl 1.0/PearlSnare-[HMS]*.wav"]
# the onset model's training hits: none of them is in SNARE_GLOBS
# hits that are not hits: BJA Pacific's "Snare Roll" instrument, several strokes a file
# (restrikes() finds them); left out of every glob below
ROLL_GLOBS = ("BJA_Pacific/SN3_*.aiff",)
TRAIN_GLOBS = ["BJA_Pacific/SN_*.aiff", "BJA_Pacific/SN4_*.aiff", "ColomboAcousticDrumkit/snare-opaque-normal-mic-rimshot*",
               "ForzeeStereo/SnareOff-*.wav", "ForzeeStereo/SnareRim-*.wav", "ForzeeStereo/SnareOffRim-*.wav",
               "Millo_MultiLayered2/?snare_01.flac",
               "The Black Pearl 1.0/PearlSnareRimshot-*.wav", "VariBreaks/VP Snare *.flac",
               "ElectricEmpireKit/EE_Snare_*.flac"]
CONDITIONS = ("clean", "noise20dB", "whine", "reverb")
# more training hits: snares, rim shots and side sticks recorded into soundfonts, rendered
# one at a time by fluidsynth (reverb and chorus off).  (soundfont, MIDI channel, drum
# kit programs, notes); the avldrums Black Pearl kit is left out: it is the drum of the
# benchmark's "The Black Pearl" kit
SOUNDFONTS = Path("/usr/share/sounds/sf2")
SOUNDFONT_HITS = [("Red_Zeppelin_4_LV2.sf2", 0, (None,), (38, 40, 37)),
                  ("FluidR3_GM.sf2", 9, (0, 8, 16, 24, 25, 32, 40, 48), (38, 40)),
                  ("TimGM6mb.sf2", 9, (0, 8, 16, 24, 25, 32, 40, 48), (38, 40))]
SOUNDFONT_VELOCITIES = (40, 70, 100, 127)


@dataclass(frozen=True)
class Sample:
    name: str
    audio: np.ndarray  # mono float32 at the scene rate, starting at its true onset - pre
    pre: int           # samples before the true onset (kept so the attack is intact)
    kit: str = ""      # which drum (and stroke) it is, where the name does not say


def _trim(y: np.ndarray, sr: int, max_len: float) -> tuple[np.ndarray, int]:
    """``y`` from 2 ms before its true onset (10 % of its peak), ``max_len`` long, faded out, peak 1."""
    onset = int(np.argmax(np.abs(y) >= 0.1 * np.abs(y).max()))
    pre = min(onset, int(0.002 * sr))
    y = np.array(y[onset - pre: onset - pre + int(max_len * sr)], dtype=np.float32)
    fade = min(len(y), int(0.05 * sr))
    y[-fade:] *= np.linspace(1.0, 0.0, fade, dtype=np.float32)
    return (y / np.abs(y).max()).astype(np.float32), pre


def available() -> bool:
    return KITS.is_dir() and bool(sample_paths())


def sample_paths(globs: tuple[str, ...] = tuple(SNARE_GLOBS)) -> list[Path]:
    out: list[Path] = []
    for g in globs:
        out.extend(sorted(KITS.glob(g)))
    return out


@lru_cache(maxsize=8)
def load_samples(sr: int = 44100, max_len: float = 0.6,
                 globs: tuple[str, ...] = tuple(SNARE_GLOBS)) -> tuple[Sample, ...]:
    """Every snare sample, mono, resampled to ``sr``, trimmed to start 2 ms before its onset."""
    import librosa
    import soundfile as sf

    out = []
    for path in sample_paths(globs):
        y, file_sr = sf.read(str(path), dtype="float32", always_2d=True)
        y = y.mean(axis=1)
        if file_sr != sr:
            y = librosa.resample(y, orig_sr=file_sr, target_sr=sr)
        y, pre = _trim(y, sr, max_len)
        out.append(Sample(path.name, y, pre))
    return tuple(out)


def soundfonts_available() -> bool:
    import shutil

    return shutil.which("fluidsynth") is not None and all((SOUNDFONTS / f).is_file() for f, *_ in SOUNDFONT_HITS)


@lru_cache(maxsize=2)
def soundfont_samples(sr: int = 44100, max_len: float = 0.6, restriking: bool = False) -> tuple[Sample, ...]:
    """Every ``SOUNDFONT_HITS`` hit at every ``SOUNDFONT_VELOCITIES``, rendered by fluidsynth,
    with the renders that differ only in gain (one recording at several velocities) once.

    Empty if fluidsynth or a soundfont is missing.  Names: ``sf:<font>:<program>:<note>:v<velocity>``.
    """
    if not soundfonts_available():
        return ()
    return tuple(s for spec in SOUNDFONT_HITS for s in font_samples(spec, sr, max_len, restriking))


@lru_cache(maxsize=4)
def font_samples(spec: tuple, sr: int = 44100, max_len: float = 0.6, restriking: bool = False) -> tuple[Sample, ...]:
    """The hits of one ``SOUNDFONT_HITS`` entry (rendered by fluidsynth), or none if its font
    or fluidsynth is missing.  A render that strikes again (``restrikes``: 3 of the 52 at
    44.1 kHz, whose tails swell back to within 10 dB of the attack) is left out, as the rolls
    are, unless ``restriking``."""
    import shutil
    import subprocess
    import tempfile

    import mido
    import soundfile as sf

    font, channel, programs, notes = spec
    if shutil.which("fluidsynth") is None or not (SOUNDFONTS / font).is_file():
        return ()
    gap, tps = 1.5, 960  # s between hits; MIDI ticks per second at 480 per 0.5 s beat
    out: list[Sample] = []
    hits = [(prog, note, v) for prog in programs for note in notes for v in SOUNDFONT_VELOCITIES]
    track = mido.MidiTrack([mido.MetaMessage("set_tempo", tempo=500000)])
    current = None
    for k, (prog, note, v) in enumerate(hits):
        wait = int(0.5 * tps) if k == 0 else int((gap - 0.3) * tps)
        if prog is not None and prog != current:
            track.append(mido.Message("program_change", channel=channel, program=prog, time=wait))
            wait, current = 0, prog
        track.append(mido.Message("note_on", channel=channel, note=note, velocity=v, time=wait))
        track.append(mido.Message("note_off", channel=channel, note=note, velocity=0, time=int(0.3 * tps)))
    track.append(mido.MetaMessage("end_of_track", time=tps))
    with tempfile.TemporaryDirectory() as tmp:
        mid, wav = Path(tmp) / "hits.mid", Path(tmp) / "hits.wav"
        mido.MidiFile(ticks_per_beat=480, tracks=[track]).save(mid)
        subprocess.run(["fluidsynth", "-ni", "-q", "-R", "0", "-C", "0", "-g", "0.5", "-r", str(sr),
                        "-F", str(wav), str(SOUNDFONTS / font), str(mid)], check=True, capture_output=True)
        y, _ = sf.read(str(wav), dtype="float32", always_2d=True)
    y = y.mean(axis=1)
    for k, (prog, note, v) in enumerate(hits):
        t = 0.5 + k * gap
        seg = y[int((t - 0.05) * sr): int((t + 1.0) * sr)]
        if np.abs(seg).max() < 1e-4:
            continue
        a, pre = _trim(seg, sr, max_len)
        kit = f"sf:{font.split('.')[0]}:{prog}:{note}"
        if any(s.kit == kit and _same_recording(a, s.audio) for s in out):
            continue
        if not restriking and len(restrikes(a[pre:], sr)):  # not one stroke: no clean label
            continue
        out.append(Sample(f"{kit}:v{v}", a, pre, kit))
    return tuple(out)


def _same_recording(a: np.ndarray, b: np.ndarray, sr: int = 44100) -> bool:
    """Whether two trimmed hits are one recording at two gains (first 0.1 s correlate > 0.98)."""
    n = min(len(a), len(b), int(0.1 * sr))
    x, y = a[:n], b[:n]
    c = np.correlate(x, y, "full")[n - 100: n + 100]
    return float(np.abs(c).max() / np.sqrt(float(x @ x) * float(y @ y) + 1e-12)) > 0.98


def restrikes(a: np.ndarray, sr: int = 44100, frame: float = 0.005, fall: float = 15.0,
              back: float = 10.0) -> np.ndarray:
    """Times (s from the start) where a sample struck again: its level (RMS over ``frame``)
    came back within ``back`` dB of its first peak (in the first 30 ms) after falling
    ``fall`` dB under it.  A single hit's tail fluctuates, but not back to its attack's
    level: a roll or a flam does.  Every hit that a scene labels as one stroke must give none."""
    n = int(frame * sr)
    if len(a) < n:
        return np.zeros(0)
    x = np.asarray(a, dtype=np.float64)[: len(a) // n * n].reshape(-1, n)
    db = 20 * np.log10(np.sqrt((x ** 2).mean(axis=1)) + 1e-12)
    k0 = int(np.argmax(db[: int(round(0.03 / frame)) + 1]))
    peak, after = db[k0], db[k0:]
    hit = np.nonzero((after >= peak - back) & (np.minimum.accumulate(after) <= peak - fall))[0]
    return (k0 + hit) * frame


def training_samples(sr: int = 44100) -> tuple[Sample, ...]:
    """The onset model's training hits: ``TRAIN_GLOBS`` and the soundfonts' (none is a benchmark hit)."""
    return load_samples(sr, globs=tuple(TRAIN_GLOBS)) + soundfont_samples(sr)


@dataclass(frozen=True)
class Scene:
    audio: np.ndarray
    sr: int
    onsets: np.ndarray     # true onset times (s)
    loudness: np.ndarray   # relative amplitude of each onset (primary of a group = its level)
    strokes: np.ndarray    # 1, 2 or 3: the size of the group each onset belongs to
    condition: str


def _room_ir(sr: int, rng: np.random.Generator, rt60: float = 0.5) -> np.ndarray:
    from zrob_imrl.audio.onset_tuning import room_ir

    return room_ir(sr, rng, rt60)


def make_scene(seed: int, condition: str = "clean", sr: int = 44100, duration: float = 3.0) -> Scene:
    """One scene of ``duration`` seconds with stroke groups every 250-450 ms."""
    if condition not in CONDITIONS:
        raise ValueError(f"condition must be one of {CONDITIONS}")
    rng = np.random.default_rng(seed)
    samples = load_samples(sr)
    y = np.zeros(int(duration * sr) + sr, dtype=np.float32)
    times, levels, groups = [], [], []
    t = 0.15 + rng.uniform(0, 0.05)
    while t < duration - 0.35:
        s = samples[rng.integers(len(samples))]
        size = int(rng.choice([1, 2, 3]))
        level = rng.uniform(0.3, 1.0)
        tt, lv = t, level
        for k in range(size):
            if k:
                tt += rng.uniform(0.035, 0.080)
                lv = level * rng.uniform(0.35, 0.65)
            start = int(round(tt * sr)) - s.pre
            y[start: start + len(s.audio)] += lv * s.audio
            times.append(tt)
            levels.append(lv)
            groups.append(size)
        t = tt + rng.uniform(0.25, 0.45)
    y = y[: int(duration * sr)]
    signal_rms = float(np.sqrt(np.mean(y ** 2)))
    n = np.arange(len(y)) / sr
    if condition == "noise20dB":
        y = y + rng.standard_normal(len(y)).astype(np.float32) * signal_rms / 10.0
    elif condition == "whine":
        f0 = rng.uniform(180.0, 420.0)
        whine = sum(np.sin(2 * np.pi * f0 * h * n + rng.uniform(0, 2 * np.pi)) / h for h in range(1, 9))
        whine *= 1.0 + 0.1 * np.sin(2 * np.pi * 3.0 * n)  # slow load variation
        y = y + (signal_rms * whine / np.sqrt(np.mean(whine ** 2))).astype(np.float32)
    elif condition == "reverb":
        y = np.convolve(y, _room_ir(sr, rng))[: len(y)].astype(np.float32)
    return Scene(y.astype(np.float32), sr, np.array(times), np.array(levels), np.array(groups), condition)


def _kit(sample: Sample) -> str:
    """Which drum a training sample is (the file name's stem up to its take number)."""
    if sample.kit:
        return sample.kit
    return sample.name.split("-")[0].split("_")[0][:4]


def _vary(a: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Another hit of the same drum, roughly: +-4 % in speed and pitch, and a spectral tilt."""
    import scipy.signal as ss

    r = rng.uniform(0.96, 1.04)
    b = np.interp(np.arange(0, len(a) - 1, r), np.arange(len(a)), a).astype(np.float32)
    if rng.random() < 0.5:
        kind = "high" if rng.random() < 0.5 else "low"
        num, den = ss.butter(1, rng.uniform(2000, 8000) / 22050, kind)
        b = (0.6 * b + 0.4 * ss.lfilter(num, den, b)).astype(np.float32)
    return b / np.abs(b).max()


def _peak_rms(x: np.ndarray, frame: int) -> float:
    """The loudest ``frame``-sample frame's RMS."""
    n = -(-len(x) // frame) * frame
    y = np.zeros(n, dtype=np.float64)
    y[: len(x)] = x
    return float(np.sqrt((y.reshape(-1, frame) ** 2).mean(axis=1)).max())


def _wire_buzz(a: np.ndarray, pre: int, rng: np.random.Generator, sr: int = 44100) -> np.ndarray:
    """The hit with a snare's wire buzz added to its tail (training recipe 6): noise of the
    hit's own spectrum (its magnitudes, random phases), high-passed at 1-3 kHz half the time
    (the wires are the high part), under an envelope that starts 2-8 ms after the onset,
    builds with a time constant of 5-30 ms and decays with one of 80-300 ms, its loudest
    5 ms frame 3-14 dB under the hit's.  Loose wires on a slack head buzz like this: a
    noise that keeps within a few dB of its peak for tens of milliseconds and swings in
    every band as noise does, with no attack of its own (docs/onsets.md, "Wire buzz").
    The attack, up to the envelope's start, is untouched."""
    n = len(a)
    spec = np.fft.rfft(a.astype(np.float64))
    noise = np.fft.irfft(np.abs(spec) * np.exp(2j * np.pi * rng.random(len(spec))), n)
    if rng.random() < 0.5:
        f = np.fft.rfftfreq(n, 1.0 / sr)
        fc = rng.uniform(1000.0, 3000.0)
        noise = np.fft.irfft(np.fft.rfft(noise) / (1.0 + (fc / np.maximum(f, 1e-9)) ** 4), n)
    t = (np.arange(n) - pre) / sr - rng.uniform(0.002, 0.008)
    rise, decay = rng.uniform(0.005, 0.030), rng.uniform(0.080, 0.300)
    tp = np.maximum(t, 0.0)
    buzz = noise * np.where(t > 0.0, (1.0 - np.exp(-tp / rise)) * np.exp(-tp / decay), 0.0)
    frame = int(0.005 * sr)
    gain = _peak_rms(a, frame) / max(_peak_rms(buzz, frame), 1e-12) * 10 ** (-rng.uniform(3.0, 14.0) / 20)
    return (a + gain * buzz).astype(np.float32)


#: what each training recipe adds to recipe 1's scenes (``make_training_scene``): ``wide``
#: rebounds down to 15 % and 25-90 ms after the stroke, ``clicks`` servo clicks before
#: strokes and in the gaps, ``reverb`` reverb in more scenes, ``alone`` 15 % of the scenes
#: servo clicks alone, ``swells`` swelling tails on half the strokes (``band``: in one part
#: of the spectrum), ``buzz`` a wire buzz on a third of them.  Recipes 2-6 each add to the
#: one before; recipe 7 is recipe 1 with the clicks alone only; ``floored``: every scene of
#: clicks alone over a noise floor (recipe 8); ``heard``: every scene as the detector hears it,
#: a scene in digital silence over its noise floor (``onsets.with_noise_floor``; recipe 9).
RECIPES: dict[int, frozenset[str]] = {
    1: frozenset(),
    2: frozenset({"wide", "clicks", "reverb"}),
    3: frozenset({"wide", "clicks", "reverb", "alone"}),
    4: frozenset({"wide", "clicks", "reverb", "alone", "swells"}),
    5: frozenset({"wide", "clicks", "reverb", "alone", "swells", "band"}),
    6: frozenset({"wide", "clicks", "reverb", "alone", "swells", "band", "buzz"}),
    7: frozenset({"alone"}),
    8: frozenset({"alone", "floored"}),
    9: frozenset({"alone", "heard"}),
    10: frozenset({"alone", "drums"}),
    11: frozenset({"alone", "drums", "recorded decay"}),
    12: frozenset({"alone", "drums", "synth"}),
}


def make_training_scene(seed: int, sr: int = 44100, duration: float = 3.0, samples: tuple[Sample, ...] | None = None,
                        recipe: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """A scene for training the onset model: ``(audio, true onset times)``.

    Like ``make_scene`` but from ``training_samples()``, with wider ranges (strokes
    30-85 ms apart, rebounds at 30-70 %), rebounds that are another take of the same drum or a
    varied copy as often as an exact copy, one of clean / noise (12-35 dB SNR) / whine
    (100-600 Hz, any harmonic tilt) / reverb (RT60 0.2-0.9 s) / all three, and a random
    overall gain.  ``samples``: the hits to draw from (``training_samples()`` by default).

    ``recipe`` 2 adds what a drum never heard brings (docs/onsets.md, "Rebounds under a
    ringing tail"): rebounds down to 15 % of the primary and 25-90 ms after it (more of
    them under the tail), servo clicks before hits and in the gaps (not strokes), and
    reverb in more scenes.  Recipe 3: and 15 % of the scenes servo clicks alone.  Recipe 4:
    and half the strokes with swelling tails (:func:`_tail_swells`), so that a tail's own
    rises, on a drum whose tail rings or buzzes unlike the training kits', are no strokes.
    Recipe 5: the same swells in one part of the spectrum only (:func:`_band_swells`).
    Recipe 6: and a third of the strokes (each rebound drawn on its own) with a wire buzz
    in the tail (:func:`_wire_buzz`): a noise-like tail near its peak for tens of ms.
    Recipe 7: recipe 1 and the clicks alone of recipe 3, nothing else (``RECIPES``).  Recipe 8:
    recipe 7 with every scene of clicks alone over a noise floor (recipe 7 leaves half of them in
    digital silence, where it learned to call a sharp attack a click; docs/onsets.md, "Digital
    silence"); a microphone's clicks always come with one.  Recipe 9: recipe 7 with every scene
    as the learned detector hears it, a scene in digital silence over the detector's noise floor
    (``onsets.with_noise_floor``), so that training sees what detection does.  Recipe 10: recipe 7
    with two thirds of the stroke groups played on a drum no kit has (``onset_tuning.as_drum``:
    resampled, the tail's decay changed, a body resonance), every stroke of a group on the same one.
    Recipe 11: recipe 10's drums with their tails' decay as recorded (the same scenes otherwise).
    Recipe 12: recipe 10 with a quarter of the stroke groups (drawn before its drum) played on an
    electronic snare (``onset_tuning.synth_snare``: a falling tone and band-passed noise), every
    stroke of the group a new hit of the same snare.
    """
    if recipe not in RECIPES:
        raise ValueError(f"no training recipe {recipe} (recipes: {', '.join(map(str, RECIPES))})")
    has = RECIPES[recipe]
    rng = np.random.default_rng(seed)
    samples = training_samples(sr) if samples is None else samples
    if "alone" in has and rng.random() < 0.15:  # servo clicks alone: loud transients that are not strokes
        y = make_nuisance(int(rng.integers(1 << 30)) + 10 ** 6, "clicks", sr, duration)
        if rng.random() < 0.5 or "floored" in has:
            y = y + rng.uniform(0.0005, 0.005) * rng.standard_normal(len(y)).astype(np.float32)
        return _heard(y.astype(np.float32), sr, has), np.zeros(0)
    kits = [_kit(s) for s in samples]
    y = np.zeros(int(duration * sr) + sr, dtype=np.float32)
    times = []
    t = 0.15 + rng.uniform(0, 0.05)
    while t < duration - 0.35:
        i = int(rng.integers(len(samples)))
        same = [s for s, k in zip(samples, kits) if k == kits[i]]
        size = int(rng.choice([1, 2, 3]))
        level = rng.uniform(0.2, 1.0)
        tt, lv = t, level
        # recipe 12: a quarter of the groups played on an electronic snare, every stroke a new hit of it
        synth = new_synth_snare(rng) if "synth" in has and rng.random() < 0.25 else None
        # recipe 10: two thirds of the groups played on a drum no kit has, all its strokes alike
        drum = (new_drum(rng, decay="recorded decay" not in has)
                if synth is None and "drums" in has and rng.random() < 2 / 3 else None)
        for k in range(size):
            a, pre = samples[i].audio, samples[i].pre
            if k:
                tt += rng.uniform(0.025, 0.090) if "wide" in has else rng.uniform(0.030, 0.085)
                lv = level * (rng.uniform(0.15, 0.70) if "wide" in has else rng.uniform(0.30, 0.70))
            if synth is not None:
                a, pre = synth_snare(synth, rng, sr)  # every stroke a new hit (no kit sample varied)
            elif k:
                u = rng.random()
                if u < 0.4:
                    other = same[int(rng.integers(len(same)))]
                    a, pre = other.audio, other.pre
                elif u < 0.8:
                    a = _vary(a, rng)
            if "swells" in has and rng.random() < 0.5:
                a = _band_swells(a, rng, sr) if "band" in has else _tail_swells(a, rng, sr)
            if "buzz" in has and rng.random() < 1 / 3:
                a = _wire_buzz(a, pre, rng, sr)
            if drum is not None:
                a, pre = as_drum(a, pre, drum, sr)
            start = int(round(tt * sr)) - pre
            y[start: start + len(a)] += lv * a[: len(y) - start]
            times.append(tt)
        if "clicks" in has and rng.random() < 0.3:  # a servo click just before the stroke, or in the gap
            tc = t - rng.uniform(0.003, 0.015) if rng.random() < 0.6 else tt + rng.uniform(0.1, 0.2)
            _add(y, int(round(tc * sr)), level * 10 ** (-rng.uniform(10, 30) / 20) * servo_click(rng, sr))
        t = tt + rng.uniform(0.15, 0.45)
    y = y[: int(duration * sr)]
    rms = float(np.sqrt(np.mean(y ** 2)))
    n = np.arange(len(y)) / sr
    conds = ["clean", "noise", "whine", "reverb", "mix"] + (["reverb"] if "reverb" in has else [])
    cond = rng.choice(conds)
    if cond in ("noise", "mix"):
        y = y + rng.standard_normal(len(y)).astype(np.float32) * rms / 10 ** (rng.uniform(12, 35) / 20)
    if cond in ("whine", "mix"):
        f0, harmonics = rng.uniform(100, 600), int(rng.integers(3, 12))
        whine = sum(np.sin(2 * np.pi * f0 * h * n + rng.uniform(0, 6.3)) / h ** rng.uniform(0.5, 1.5)
                    for h in range(1, harmonics))
        whine *= 1 + rng.uniform(0, 0.2) * np.sin(2 * np.pi * rng.uniform(0.5, 6) * n)
        y = y + (rms * rng.uniform(0.3, 2.0) * whine / np.sqrt(np.mean(whine ** 2))).astype(np.float32)
    if cond in ("reverb", "mix") and rng.random() < 0.8:
        y = _fftconv(y, _room_ir(sr, rng, rt60=rng.uniform(0.2, 0.9)))
    y *= rng.uniform(0.1, 1.0)
    return _heard(y.astype(np.float32), sr, has), np.array(times)


def _heard(y: np.ndarray, sr: int, has: frozenset) -> np.ndarray:
    """A training scene as the learned detector hears it (``heard``: over its floor in digital silence)."""
    from zrob_imrl.audio.onsets import with_noise_floor

    return with_noise_floor(y, sr) if "heard" in has else y


# --- leave-one-source-out (benchmarks/bench_onsets.py --loso) -------------------------------

#: every snare-like sample set there is, by source (a drum kit or a soundfont): the
#: leave-one-source-out benchmark trains on all but one and tests on the one left out
SOURCES: dict[str, tuple[str, ...]] = {
    "BJA_Pacific": ("BJA_Pacific/SN_*.aiff", "BJA_Pacific/SN4_*.aiff"),  # not SN3_*, the "Snare Roll"
    "Colombo": ("ColomboAcousticDrumkit/snare-opaque*",),
    "Forzee": ("ForzeeStereo/Snare-*.wav", "ForzeeStereo/SnareOff-*.wav", "ForzeeStereo/SnareRim-*.wav",
               "ForzeeStereo/SnareOffRim-*.wav"),
    "Millo1": ("Millo-Drums_v.1/snare*.flac",),
    "Millo2": ("Millo_MultiLayered2/?snare_0*.flac",),
    "BlackPearl": ("The Black Pearl 1.0/PearlSnare-*.wav", "The Black Pearl 1.0/PearlSnareRimshot-*.wav"),
    "VariBreaks": ("VariBreaks/VP Snare *.flac",),
    "ElectricEmpire": ("ElectricEmpireKit/EE_Snare_*.flac",),
    "FluidR3": (),  # the FluidR3 GM soundfont's snares, rendered by fluidsynth (if installed)
}
# the sources that are a soundfont's snares, not a hydrogen kit's files
SOURCE_FONTS = {"FluidR3": "FluidR3_GM.sf2"}
#: drums that no source holds, trained on by nothing and used for no decision: the model of all
#: the sources is tested on them (``bench_onsets.py --fresh``). Millo_MultiLayered3's "Snare
#: Rock", seven velocity layers (its waveforms correlate 0.23-0.33 with any source's hit, 0.67-0.95
#: with each other)
FRESH: dict[str, tuple[str, ...]] = {"Millo3": ("Millo_MultiLayered3/sd_0*.flac",)}
LOSO_CONDITIONS = ("clean", "noise20dB", "whine", "reverb", "clicks")
NUISANCES = ("silence", "noise", "whine", "clicks", "clicks_noise")


def source_samples(name: str, sr: int = 44100) -> tuple[Sample, ...]:
    """The hits of one of ``SOURCES`` or ``FRESH`` (empty if it is not installed)."""
    if name in SOURCE_FONTS:
        spec = next(s for s in SOUNDFONT_HITS if s[0] == SOURCE_FONTS[name])
        return font_samples(spec, sr)
    if not KITS.is_dir():
        return ()
    return load_samples(sr, globs=SOURCES[name] if name in SOURCES else FRESH[name])


def _drumkit(name: str):
    """The ``drumkit.xml`` root of one of ``SOURCES`` or ``FRESH`` that is a hydrogen kit and
    its XML namespace prefix; ``(None, "")`` for a soundfont or a kit without one."""
    import xml.etree.ElementTree as ET

    globs = SOURCES.get(name) or FRESH.get(name, ())
    if not globs:
        return None, ""
    try:
        root = ET.parse(KITS / globs[0].split("/")[0] / "drumkit.xml").getroot()
    except (OSError, ET.ParseError):
        return None, ""
    return root, (root.tag[: root.tag.index("}") + 1] if root.tag.startswith("{") else "")


def kit_instruments(name: str) -> dict[str, str]:
    """File name -> instrument of one of ``SOURCES`` that is a hydrogen kit, from its
    ``drumkit.xml`` (empty for a soundfont or a kit without one): which recordings are layers
    of one drum, and which are other drums of the same kit."""
    root, ns = _drumkit(name)
    if root is None:
        return {}
    out = {}
    for ins in root.iter(ns + "instrument"):
        for f in ins.iter(ns + "filename"):
            if f.text:
                out[Path(f.text).name] = ins.findtext(ns + "name") or ""
    return out


def kit_velocities(name: str) -> dict[str, float]:
    """File name -> the lowest velocity (0-1) of its layer in the kit's ``drumkit.xml``, for
    one of ``SOURCES`` or ``FRESH`` that is a hydrogen kit (empty otherwise): the order of a
    drum's velocity layers, softest first, which the file names do not always give
    ("PearlSnare-Hard" sorts before "-Soft")."""
    root, ns = _drumkit(name)
    if root is None:
        return {}
    out = {}
    for layer in root.iter(ns + "layer"):
        f, lo = layer.findtext(ns + "filename"), layer.findtext(ns + "min")
        try:
            if f:
                out[Path(f).name] = float(lo)
        except (TypeError, ValueError):
            pass
    return out


def extra_drums(sr: int = 44100) -> list[str]:
    """The soundfonts of ``SOUNDFONT_HITS`` that are installed and not one of ``SOURCES``: drums
    a leave-one-source-out fold may train on in every fold (never tested), as ``sf:<font>``."""
    fonts = [spec for spec in SOUNDFONT_HITS if spec[0] not in SOURCE_FONTS.values()]
    return [f"sf:{spec[0]}" for spec in fonts if font_samples(spec, sr)]


def drum_samples(name: str, sr: int = 44100) -> tuple[Sample, ...]:
    """The hits of a source (``source_samples``) or of an extra drum (``extra_drums``)."""
    if name.startswith("sf:"):
        return font_samples(next(s for s in SOUNDFONT_HITS if s[0] == name[3:]), sr)
    return source_samples(name, sr)


def sources(sr: int = 44100) -> list[str]:
    """The names of the ``SOURCES`` installed on this machine."""
    return [s for s in SOURCES if source_samples(s, sr)]


def _add(y: np.ndarray, start: int, a: np.ndarray) -> None:
    start = max(0, start)
    n = min(len(a), len(y) - start)
    if n > 0:
        y[start:start + n] += a[:n]


def _fftconv(y: np.ndarray, ir: np.ndarray) -> np.ndarray:
    import scipy.signal as ss

    return ss.fftconvolve(y, ir)[: len(y)].astype(np.float32)


def _whine(rng: np.random.Generator, n: np.ndarray, f0: float, harmonics: int, tilt: float) -> np.ndarray:
    w = sum(np.sin(2 * np.pi * f0 * h * n + rng.uniform(0, 6.3)) / h ** tilt for h in range(1, harmonics))
    return w * (1 + 0.1 * np.sin(2 * np.pi * rng.uniform(0.5, 6) * n))


@dataclass(frozen=True)
class SourceScene:
    """A leave-one-source-out test scene: ``Scene`` plus, per onset, whether it is a rebound
    and (rebounds) its level against what the other strokes sound in its first 20 ms (dB)."""

    audio: np.ndarray
    sr: int
    onsets: np.ndarray
    rebound: np.ndarray    # bool: second or third stroke of a group
    tail_db: np.ndarray    # rebound's energy over the tail's in its first 20 ms; nan for primaries
    condition: str


def tail_levels(parts: list[tuple[int, np.ndarray]], n: int, sr: int) -> np.ndarray:
    """Per placed stroke ``(start sample of its true onset, its audio from there)``: its energy
    in its first 20 ms against the sum of every other stroke's over the same samples, dB."""
    mix = np.zeros(n + sr, dtype=np.float64)
    for start, a in parts:
        _add(mix, start, a.astype(np.float64))
    w = int(0.020 * sr)
    out = []
    for start, a in parts:
        own = a[:w].astype(np.float64)
        rest = mix[start:start + len(own)] - own
        out.append(10.0 * np.log10((own @ own + 1e-20) / (rest @ rest + 1e-20)))
    return np.array(out)


def make_source_scene(seed: int, samples: tuple[Sample, ...], condition: str = "clean", sr: int = 44100,
                      duration: float = 3.0) -> SourceScene:
    """A test scene from ``samples`` (one source): stroke groups of 1-3 every 250-450 ms, strokes
    35-80 ms apart, rebounds at 20-70 % of the primary, under ``LOSO_CONDITIONS[k]``.

    ``clicks``: a servo click 3-15 ms before 60 % of the primaries, 14-26 dB under the stroke.
    """
    if condition not in LOSO_CONDITIONS:
        raise ValueError(f"condition must be one of {LOSO_CONDITIONS}")
    rng = np.random.default_rng(seed)
    n = int(duration * sr)
    y = np.zeros(n + sr, dtype=np.float32)
    times, rebound, parts = [], [], []
    clicks = []
    t = 0.15 + rng.uniform(0, 0.05)
    while t < duration - 0.35:
        size = int(rng.choice([1, 2, 3]))
        level = rng.uniform(0.3, 1.0)
        tt, lv = t, level
        s = samples[rng.integers(len(samples))]
        for k in range(size):
            if k:
                tt += rng.uniform(0.035, 0.080)
                lv = level * rng.uniform(0.20, 0.70)
                s = samples[rng.integers(len(samples))] if rng.random() < 0.5 else s  # another take or the same
            start = int(round(tt * sr))
            _add(y, start - s.pre, lv * s.audio)
            parts.append((start, lv * s.audio[s.pre:]))
            times.append(tt)
            rebound.append(k > 0)
        if rng.random() < 0.6:
            clicks.append((t - rng.uniform(0.003, 0.015), level * 10 ** (-rng.uniform(14, 26) / 20)))
        t = tt + rng.uniform(0.25, 0.45)
    tail = tail_levels(parts, n, sr)
    y = y[:n]
    rms = float(np.sqrt(np.mean(y ** 2)))
    tn = np.arange(n) / sr
    if condition == "noise20dB":
        y = y + rng.standard_normal(n).astype(np.float32) * rms / 10.0
    elif condition == "whine":
        w = _whine(rng, tn, rng.uniform(180.0, 420.0), 9, 1.0)
        y = y + (rms * w / np.sqrt(np.mean(w ** 2))).astype(np.float32)
    elif condition == "reverb":
        y = _fftconv(y, _room_ir(sr, rng, rt60=rng.uniform(0.3, 0.8)))
    elif condition == "clicks":
        for tc, a in clicks:
            _add(y, int(round(tc * sr)), a * servo_click(rng, sr))
    rebound = np.array(rebound)
    return SourceScene(y.astype(np.float32), sr, np.array(times), rebound, np.where(rebound, tail, np.nan), condition)


def make_nuisance(seed: int, kind: str, sr: int = 44100, duration: float = 3.0) -> np.ndarray:
    """A clip with no stroke in it: digital silence, white noise, a motor whine, servo
    clicks alone (every 0.15-0.5 s, peaks 0.01-0.2 of full scale, as in ``clicks`` scenes),
    or those clicks over a quiet white noise floor (``clicks_noise``: -70 to -50 dB of full
    scale, as a room and a preamp give at a real rig; in digital silence a click stands
    180-200 dB over the background, which no microphone records)."""
    rng = np.random.default_rng(seed)
    n = int(duration * sr)
    tn = np.arange(n) / sr
    if kind == "silence":
        return np.zeros(n, np.float32)
    if kind == "noise":
        return (rng.uniform(0.003, 0.05) * rng.standard_normal(n)).astype(np.float32)
    if kind == "whine":
        w = _whine(rng, tn, rng.uniform(100, 600), int(rng.integers(3, 12)), rng.uniform(0.5, 1.5))
        return (rng.uniform(0.01, 0.2) * w / np.abs(w).max()).astype(np.float32)
    if kind in ("clicks", "clicks_noise"):
        y = np.zeros(n, np.float32)
        t = rng.uniform(0.05, 0.2)
        while t < duration - 0.01:
            _add(y, int(t * sr), rng.uniform(0.01, 0.2) * servo_click(rng, sr))
            t += rng.uniform(0.15, 0.5)
        if kind == "clicks_noise":
            y += (10 ** (rng.uniform(-70, -50) / 20) * rng.standard_normal(n)).astype(np.float32)
        return y
    raise ValueError(f"kind must be one of {NUISANCES}")
