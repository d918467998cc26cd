"""``zrob calibrate``: the constant delay between a commanded stroke and its onset.

The rig performs ``n`` identical single strokes of one arm, one per take, each at rest
before it.  For each take the strongest onset near the stroke is located in pattern
time *without* the latency correction, and its offset from the commanded lowest point
is recorded.  The mean offset is the rig's ``audio.latency`` (clipped to its range
[0, 1] s); the standard deviation is the timing jitter of the whole chain (host, bus or
serial, motor, microphone, audio I/O).  :func:`save_latency` writes the value into the
rig's YAML config in place, keeping its comments.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .audio.onsets import detect_onsets
from .errors import ConfigError, ZRobError
from .trajectory import Stroke, make_plan


# s: a take whose driver skipped setpoints this long near the stroke (its host fell behind)
# is not timed; a skip of one or two 500 Hz ticks moves the lowest setpoint by 2-4 ms at most
LATE_SKIP = 0.005


@dataclass
class Calibration:
    arm: str
    strokes: int
    offsets: list[float] = field(default_factory=list)   # s, onset - commanded lowest point
    missed: int = 0
    bad_takes: int = 0
    latency_before: float = 0.0
    late_takes: int = 0   # the host fell behind at the stroke (setpoints skipped): not timed

    @property
    def mean(self) -> float:
        return float(np.mean(self.offsets)) if self.offsets else math.nan

    @property
    def sd(self) -> float:
        return float(np.std(self.offsets, ddof=1)) if len(self.offsets) > 1 else math.nan

    @property
    def latency(self) -> float:
        """The value to store as ``audio.latency`` (the mean offset within [0, 1] s)."""
        return float(min(max(self.mean, 0.0), 1.0))

    def to_dict(self) -> dict:
        d = asdict(self)
        # JSON has no NaN: the jitter of a single heard stroke is unknown (null)
        d.update(mean=self.mean, sd=None if math.isnan(self.sd) else self.sd, latency=self.latency)
        return d


def calibration_plan(cfg, arm: str, f: float | None = None, A: float | None = None):
    """One stroke of ``arm`` at the middle of its exploration range, lowest point at
    ``min(0.5, window / 2)``; the other arms hold their start angle."""
    a = cfg.arm(arm)
    f = float(np.mean(a.f_range)) if f is None else float(f)
    A = float(np.mean(a.A_range)) if A is None else float(A)
    t = min(0.5, cfg.pattern.window / 2)
    hold = {x.name: x.B + float(np.mean(x.A_range)) for x in cfg.arms}
    return make_plan(cfg.pattern.window, cfg.arm_names, [Stroke(arm, t, f, A, a.B)], hold)


def calibrate(rig, cfg, strokes: int = 10, arm: str | None = None, f: float | None = None,
              A: float | None = None, search: float = 0.1) -> Calibration:
    """Perform ``strokes`` identical strokes on ``rig`` and measure command -> onset offsets.

    ``search``: an onset counts when it lies within ``search`` seconds of the commanded
    lowest point (the strongest such onset is taken).
    """
    if strokes < 1:
        raise ConfigError(f"calibrate needs at least 1 stroke, got {strokes}")
    arm = arm or cfg.arm_names[0]
    plan = calibration_plan(cfg, arm, f, A)
    target = plan.strokes[0].time
    cal = Calibration(arm, strokes, latency_before=cfg.audio.latency)
    for _ in range(strokes):
        take = rig.perform(plan)
        if take.bad:
            cal.bad_takes += 1
            continue
        if take.skipped_near(target) > LATE_SKIP:   # the stroke came late: its offset is the host's
            cal.late_takes += 1
            continue
        onsets = detect_onsets(take.audio, take.sr, cfg).shifted(take.t0 + cfg.audio.latency)
        times, strength = np.asarray(onsets.times), np.asarray(onsets.strengths)
        near = np.abs(times - target) <= search
        if not near.any():
            cal.missed += 1
            continue
        i = np.flatnonzero(near)[np.argmax(strength[near])]
        cal.offsets.append(float(times[i] - target))
    if not cal.offsets:
        raise ZRobError(f"calibration found no onset within {1e3 * search:.0f} ms of any of the "
                        f"{strokes} strokes of arm {arm!r} ({cal.bad_takes} bad takes, {cal.late_takes} "
                        "with setpoints skipped by a host that fell behind): is the microphone on, the "
                        "drum in reach and the host idle?")
    return cal


_NOTE = "  # written by zrob calibrate"


def save_latency(path: str | Path, latency: float) -> Path:
    """Set ``audio.latency`` in the YAML file ``path`` in place (:func:`save_setting`)."""
    return save_setting(path, "audio", "latency", f"{latency:.6f}")


def save_setting(path: str | Path, section: str, key: str, value: str) -> Path:
    """Set ``section.key`` to ``value`` (YAML text) in the YAML file ``path`` in place; add the
    section when the file has none.  Every comment stays, the one on the rewritten line too
    (a line without one gets ``# written by zrob calibrate``), and so does every other byte
    of the file except the old value."""
    from .fsio import atomic_write_text, read_text

    path = Path(path)
    text = read_text(path) if path.exists() else ""
    pattern = re.compile(r"^(?P<head>(?P<indent>[ \t]+)" + re.escape(key)
                         + r":[ \t]*)(?P<value>[^#\n]*?)(?P<tail>[ \t]*#.*)?$")
    lines = text.splitlines()
    out: list[str] = []
    in_section, done = False, False
    indent: str | None = None      # the indentation of the section's own keys
    last_key = -1                  # index in ``out`` of the section's last key line
    for line in lines:
        bare = line.split("#")[0].strip()
        if bare and re.match(r"^\S", line):        # a top-level key: sections change here only
            if in_section and not done:               # section without the key: add it
                out.insert(last_key + 1, f"{indent or '  '}{key}: {value}{_NOTE}")
                done = True
            in_section = bare == f"{section}:"
            indent, last_key = None, len(out)
            out.append(line)
            continue
        if in_section and not done and bare:
            here = line[:len(line) - len(line.lstrip())]
            indent = here if indent is None else indent
            m = pattern.match(line)
            if m and m.group("indent") == indent:
                tail = m.group("tail") or _NOTE
                out.append(f"{m.group('head')}{value}{tail}")
                done = True
                continue
            last_key = len(out)
        out.append(line)
    if in_section and not done:
        out.insert(last_key + 1, f"{indent or '  '}{key}: {value}{_NOTE}")
        done = True
    if not done:
        if re.search(r"^" + re.escape(section) + r":\s*\{", text, re.M):
            raise ConfigError(f"{path}: write {section}.{key} = {value} by hand (flow-style {section} section)")
        out += ["", f"{section}:", f"  {key}: {value}{_NOTE}"]
    atomic_write_text(path, "\n".join(out).rstrip("\n") + "\n")  # comments kept, never half a file
    return path


# ------------------------------------------------------------- zrob calibrate --identify

#: gaps between an arm's two strokes in a take, in periods of its stroke (1: back to back)
ID_GAPS = (1.0, 1.3, 2.0)


def identification_plans(cfg, takes: int = 60, seed: int = 0) -> list:
    """The designed takes of ``zrob calibrate --identify``: each arm plays two strokes a
    take, at an (f, A) spread over its exploration range (a Latin hypercube over the
    takes) and a gap of 1, 1.3 or 2 periods, the arms apart in time.

    Why these: the hit's timing against the command moves with the stick's lag (k, c,
    phi_rest) differently at each f and A, while the head height and the latency shift
    every hit alike only to first order; a second stroke soon after the first starts from
    a stick still moving, which is what separates the damping c from k (``docs/sim2real.md``).
    """
    if takes < 1:
        raise ConfigError(f"--takes must be at least 1, got {takes}")
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x1D]))
    window = cfg.pattern.window
    n_arms = len(cfg.arms)
    slot = window / n_arms
    cols = {}
    for a in cfg.arms:  # one Latin hypercube per arm: f and A each in ``takes`` strata
        cols[a.name] = [(a.f_range[0] + (a.f_range[1] - a.f_range[0]) * (rng.permutation(takes) + rng.uniform(size=takes)) / takes),
                        (a.A_range[0] + (a.A_range[1] - a.A_range[0]) * (rng.permutation(takes) + rng.uniform(size=takes)) / takes),
                        rng.integers(len(ID_GAPS), size=takes)]
    hold = {x.name: x.B + float(np.mean(x.A_range)) for x in cfg.arms}
    plans = []
    for i in range(takes):
        strokes = []
        for j, a in enumerate(cfg.arms):
            f, A, g = float(cols[a.name][0][i]), float(cols[a.name][1][i]), ID_GAPS[int(cols[a.name][2][i])]
            first = j * slot + min(0.2, 0.25 * slot)
            second = min(first + g / f, (j + 1) * slot - 0.5 / f)
            strokes.append(Stroke(a.name, first, f, A, a.B))
            if second - first >= 1.0 / f - 1e-9:
                strokes.append(Stroke(a.name, second, f, A, a.B))
        plans.append(make_plan(window, cfg.arm_names, strokes, hold))
    return plans


def record_identification(rig, cfg, run_dir: str | Path, takes: int = 60, seed: int = 0,
                          progress=None) -> Path:
    """Play :func:`identification_plans` on ``rig`` and record them as a run directory
    (``config.yaml`` and ``takes/``, ``audio/`` as training records them) that
    ``zrob identify`` reads."""
    from .config import save_config
    from .data import TakeRecorder, take_row
    from .fsio import make_dir

    run_dir = make_dir(run_dir)
    save_config(cfg, run_dir / "config.yaml")
    recorder = TakeRecorder(run_dir, cfg.arm_names)
    try:
        for i, plan in enumerate(identification_plans(cfg, takes, seed)):
            take = rig.perform(plan)
            retakes = 0
            while take.bad and retakes < 3:
                retakes += 1
                take = rig.perform(plan)
            onsets = detect_onsets(take.audio, take.sr, cfg).shifted(take.t0)
            firsts = {a.name: plan.arm_strokes(a.name)[0] for a in cfg.arms if plan.arm_strokes(a.name)}
            row = take_row(1, i + 1, take, plan, onsets, cfg, {a: (st.f, st.A) for a, st in firsts.items()},
                           retakes=retakes, take_no=i)
            recorder.add(row, take.audio, take.sr, take.t0,
                         telemetry=take.telemetry if cfg.rig in ("can", "serial") else None)
            if progress is not None and (i + 1) % 10 == 0:
                progress(f"take {i + 1}/{takes} recorded")
        recorder.end_episode(1)
    finally:
        recorder.close()
    return run_dir



# ------------------------------------------------------------- zrob calibrate --onsets

#: a recorded stroke starts this long before its onset (the attack stays whole) and lasts this long
HIT_PRE, HIT_LEN = 0.002, 0.6
#: soft strokes' amplitudes: the lowest ``SOFT_SPAN`` of the arm's A_range (the stiff arm does not
#: rebound there); loud strokes are at the top of it
SOFT_SPAN = 0.1
#: a stroke followed within ``HIT_LEN`` (and after ``min_gap``) by an onset of at least this
#: fraction of its strength bounced: it is not used as a single stroke
BOUNCE = 0.2
#: the fraction of training scenes heard through another room as well
REVERB = 0.25
#: the fraction of stroke groups with a servo click beside them (and half that of scenes of clicks
#: alone) in the training scenes: without them a fine-tune unlearns that a click is no stroke
CLICKS = 0.3
#: the fraction of placed strokes in the training scenes whose tail swells in one band
#: (``onset_tuning.band_swells``): 0, the scenes as they were. Recipe 5's 0.5 was tried (the
#: drum's other strokes buzz and ring otherwise than the few recorded ones) and measured no
#: better on drums left out of training (docs/onsets.md; ``bench_onsets.py --calibration-swells``)
SWELLS = 0.0
#: whether each stroke of the training scenes is a recording of about its loudness
#: (``onset_tuning.drum_scene``'s ``by_level``), not any recording at any level
BY_LEVEL = False


@dataclass
class DrumFigures:
    """Detection on the check scenes (strokes of this drum left out of the fine-tuning)."""

    onsets: int = 0
    rebounds: int = 0
    found: int = 0
    rebounds_found: int = 0
    detected: int = 0

    @property
    def f1(self) -> float:
        return 2 * self.found / max(1, self.onsets + self.detected)

    @property
    def rebound_recall(self) -> float:
        return self.rebounds_found / max(1, self.rebounds)

    @property
    def extra(self) -> int:
        return self.detected - self.found

    def to_dict(self) -> dict:
        return dict(asdict(self), f1=self.f1, rebound_recall=self.rebound_recall, extra=self.extra)


@dataclass
class OnsetCalibration:
    """What ``zrob calibrate --onsets`` did: strokes heard, scenes, and the figures on check
    scenes before (the shipped model) and after (``model``, fine-tuned on this drum)."""

    arm: str
    takes: int
    heard: int
    missed: int
    bad_takes: int
    bounced: int
    scenes: int
    epochs: int
    candidates: int
    before: DrumFigures
    after: DrumFigures
    model: object = field(repr=False, default=None)

    def to_dict(self) -> dict:
        d = {k: v for k, v in asdict(self).items() if k not in ("model", "before", "after")}
        return dict(d, before=self.before.to_dict(), after=self.after.to_dict())


def stiff_arm(cfg) -> str:
    """The arm with the stiffest gripper spring: its soft strokes do not rebound."""
    return max(cfg.arms, key=lambda a: a.physics.k).name


def onset_calibration_plans(cfg, arm: str, soft: int = 16, loud: int = 4, seed: int = 0) -> list:
    """One stroke a take: ``soft`` strokes at amplitudes in the lowest ``SOFT_SPAN`` of the arm's
    A_range and ``loud`` at its top, each at a frequency spread over its f_range (so the drum
    is heard over the range of loudness training will play)."""
    if soft < 2 or loud < 0:
        raise ConfigError(f"calibrate --onsets needs at least 2 soft strokes and no negative count "
                          f"of loud ones, got {soft} and {loud}")
    a = cfg.arm(arm)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x0A5E7]))
    lo, hi = a.A_range
    plans = []
    for n, amp in ((soft, lambda u: lo + SOFT_SPAN * (hi - lo) * u), (loud, lambda u: hi)):
        fs = a.f_range[0] + (a.f_range[1] - a.f_range[0]) * (rng.permutation(n) + rng.uniform(size=n)) / max(n, 1)
        for f, u in zip(fs, rng.uniform(size=n)):
            plans.append(calibration_plan(cfg, arm, float(f), float(amp(u))))
    return plans


#: a second onset is the arm's bounce only if the stroke sounds at least this much louder there
#: (dB, mean over bands) than the other strokes of its kind do at the same delay: a bounce is a
#: new excitation of the head, the drum's own tail is the same after every stroke
RISE_DB = 3.0
#: the bounce check's frames (s) and band edges (Hz)
_FRAME, _HOP, _BANDS = 0.006, 0.0015, (0.0, 1000.0, 3000.0, 8000.0, np.inf)


def band_power(y: np.ndarray, sr: int) -> np.ndarray:
    """Power per band (``_BANDS``) and frame (``_FRAME`` long, ``_HOP`` apart, frame i centred
    at sample i * hop) of ``y``: (bands, frames)."""
    n, hop = int(round(_FRAME * sr)), int(round(_HOP * sr))
    x = np.pad(np.asarray(y, np.float64), (n // 2, n))
    frames = np.lib.stride_tricks.sliding_window_view(x, n)[::hop][: len(y) // hop + 1]
    power = np.abs(np.fft.rfft(frames * np.hanning(n), axis=1)) ** 2
    f = np.fft.rfftfreq(n, 1.0 / sr)
    return np.stack([power[:, (f >= lo) & (f < hi)].sum(axis=1) for lo, hi in zip(_BANDS[:-1], _BANDS[1:])])


def stroke_levels(seg: np.ndarray, sr: int, floor: np.ndarray | None = None) -> np.ndarray:
    """Level (dB) per band and frame (:func:`band_power`) of one recorded stroke against its own
    loudest frame, over the floor's median power per band (``floor``: the audio before the
    stroke) so that a soft stroke's end sits at the floor's level, as a loud one's does."""
    P = band_power(seg, sr)
    if floor is not None and len(floor) > int(round(2 * _FRAME * sr)):
        P = P + np.median(band_power(floor, sr)[:, 1:-1], axis=1)[:, None]
    return 10.0 * np.log10(P / max(float(P.sum(axis=0).max()), 1e-30) + 1e-12)


def bounced_strokes(segments: list[np.ndarray], seconds: list[np.ndarray], kinds: list[str], sr: int,
                    floors: list | None = None) -> list[bool]:
    """Which strokes bounced: those with a later onset (``seconds``: delays after the stroke, s)
    where the stroke sounds at least ``RISE_DB`` louder (mean over bands, best frame within
    +-3 ms) than the quieter quarter of the other strokes of its kind (``kinds``; their lower
    quartile per band and frame) do at that delay.

    A stroke's second onset that its kind's other strokes share at the same delay is the drum's
    own tail (a buzz building, a ringing head beating) heard as a stroke by a detector that has
    not heard this drum, not a bounce: one recording played 16 times gives it every time, a
    bounce adds a new attack that the others do not have.  A kind of fewer than 3 strokes has
    nothing to compare with: every later onset is a bounce, as before this check."""
    levels = [stroke_levels(seg, sr, None if floors is None else floors[k]) for k, seg in enumerate(segments)]
    out = []
    hop, near = _HOP, int(round(0.003 / _HOP))
    for k, (lv, delays) in enumerate(zip(levels, seconds)):
        if not len(delays):
            out.append(False)
            continue
        same = [levels[j] for j in range(len(levels)) if kinds[j] == kinds[k] and j != k]
        if len(same) < 2:
            out.append(True)
            continue
        m = min(x.shape[1] for x in same + [lv])
        # against the lower quartile, not the median: where most strokes of a kind bounce, each at
        # its own delay, the median at one stroke's delay is another's bounce ringing
        excess = (lv[:, :m] - np.percentile(np.stack([x[:, :m] for x in same]), 25, axis=0)).mean(axis=0)
        rise = False
        for d in delays:
            i = int(round((d + HIT_PRE) / hop))
            if i - near < m and excess[max(0, i - near):i + near + 1].max() >= RISE_DB:
                rise = True
        out.append(rise)
    return out


def stroke_kinds(cfg, plans: list) -> list[str]:
    """"loud" for a plan whose stroke's amplitude is in the upper half of its arm's A_range, else
    "soft" (:func:`onset_calibration_plans` plays both): strokes of one kind sound alike."""
    out = []
    for plan in plans:
        s = plan.strokes[0]
        lo, hi = cfg.arm(s.arm).A_range
        out.append("loud" if s.A > 0.5 * (lo + hi) else "soft")
    return out


def record_strokes(rig, cfg, plans: list, search: float = 0.1, progress=None, model=None,
                   kinds: list[str] | None = None):
    """Play ``plans`` and cut each take's stroke out of it, as heard by the shipped detector
    (or by ``model``, an onset model in its place):
    ``(hits, noise, missed, bad_takes, bounced)``.  A hit starts ``HIT_PRE`` before the strongest
    onset within ``search`` of the commanded lowest point and lasts ``HIT_LEN``; a stroke heard
    again within it (an onset of ``BOUNCE`` of its strength or more) that sounds louder there than
    the other strokes of its kind (``kinds``, one per plan; default :func:`stroke_kinds`) do at that delay bounced
    and is left out (:func:`bounced_strokes`).  The take's audio before the stroke (more than
    50 ms before the onset) is its noise floor."""
    from .audio.onsets import detect_onsets

    p = dataclasses.replace(cfg.onsets, model="")
    kinds = list(kinds) if kinds is not None else stroke_kinds(cfg, plans)
    segs, later, kind_of, floors, missed, bad = [], [], [], [], 0, 0
    pre, length = int(round(HIT_PRE * cfg.audio.sr)), int(round(HIT_LEN * cfg.audio.sr))
    for k, plan in enumerate(plans):
        take = rig.perform(plan)
        retakes = 0
        while take.bad and retakes < 3:
            retakes += 1
            take = rig.perform(plan)
        if take.bad:
            bad += 1
            continue
        if take.sr != cfg.audio.sr:
            raise ConfigError(f"the rig recorded at {take.sr} Hz, the config says audio.sr = {cfg.audio.sr}")
        y = np.asarray(take.audio, dtype=np.float32)
        y = y.mean(axis=1) if y.ndim == 2 else y
        on = detect_onsets(y, take.sr, p, model=model)
        target = plan.strokes[0].time - take.t0 - cfg.audio.latency   # in seconds from the first sample
        near = np.abs(on.times - target) <= search
        j = int(np.flatnonzero(near)[np.argmax(on.strengths[near])]) if near.any() else -1
        i0 = int(round(on.times[j] * take.sr)) if j >= 0 else -1
        if i0 - pre < 0 or i0 + length > len(y):
            missed += 1
            continue
        after = ((on.times > on.times[j] + p.min_gap) & (on.times < on.times[j] + HIT_LEN)
                 & (on.strengths >= BOUNCE * on.strengths[j]))
        segs.append(y[i0 - pre:i0 + length].copy())
        later.append(on.times[after] - on.times[j])
        kind_of.append(kinds[k])
        floor = y[:i0 - int(0.05 * take.sr)]
        floors.append(floor.copy() if len(floor) >= int(0.1 * take.sr) else None)
        if progress is not None and (k + 1) % 5 == 0:
            progress(f"stroke {k + 1}/{len(plans)} recorded ({len(segs)} heard)")
    flags = bounced_strokes(segs, later, kind_of, cfg.audio.sr, floors)
    tails = sum(len(d) > 0 and not b for d, b in zip(later, flags))
    if tails and progress is not None:
        progress(f"{tails} strokes heard again where the others of their kind sound the same: the drum's own "
                 "tail, not a bounce; kept, so that the calibration teaches the detector it is no stroke")
    hits = [seg for seg, b in zip(segs, flags) if not b]
    noise = [fl for fl, b in zip(floors, flags) if not b and fl is not None]
    return hits, noise, missed, bad, int(sum(flags))


def drum_candidates(hits: list, noise: list, sr: int, p, version: int, scenes: int, seed: int,
                    before: int | None = None):
    """Candidates (patch, scalars, labels, offsets) of ``scenes`` scenes of ``drum_scene``."""
    from .audio.onset_tuning import drum_scene, labels
    from .audio.onsets import candidates, onset_envelope

    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5CE4E]))
    X, S, Y, D = [], [], [], []
    pre = int(round(HIT_PRE * sr))
    for _ in range(scenes):
        y, truth, _ = drum_scene(hits, pre, noise, rng, sr, reverb=REVERB, clicks=CLICKS, swells=SWELLS,
                                 by_level=BY_LEVEL)
        env, P, bg, n_fft, hop = onset_envelope(y, sr, p)
        idx, _, _, f = candidates(len(y), env, P, bg, n_fft, hop, p, version, y=y, sr=sr, before=before)
        if f is None:
            continue
        lab, off = labels(idx * hop / sr, truth)
        X.append(f.patch), S.append(f.scalars), Y.append(lab), D.append(off)
    return tuple(np.concatenate(v) for v in (X, S, Y, D))


def drum_figures(scenes: list, sr: int, p, model) -> DrumFigures:
    """``model``'s detection on ``scenes`` (``(audio, onsets, is_rebound)``), at +-20 ms."""
    from .audio.onsets import detect_onsets
    from .reward import match_times

    fig = DrumFigures()
    for y, truth, rebound in scenes:
        est = detect_onsets(y, sr, p, model=model).times
        m = match_times(truth, est, 0.02)
        found = np.zeros(len(truth), dtype=bool)
        for i, _ in m.pairs:
            found[i] = True
        fig.onsets += len(truth)
        fig.rebounds += int(rebound.sum())
        fig.found += int(found.sum())
        fig.rebounds_found += int(found[rebound].sum())
        fig.detected += len(est)
    return fig


def calibration_base(cfg):
    """The onset model ``calibrate --onsets`` starts from: the shipped one the config names
    (``onsets.model: shipped:1`` calibrates the model a rig's runs were made with), else the
    newest shipped one; a file calibrated before is not fine-tuned again (its drum's strokes
    would count twice), the calibration starts afresh from the newest."""
    from .audio.onset_model import default_model, is_shipped, model_for

    model = cfg.onsets.model
    return model_for(model) if is_shipped(model) else default_model()


def calibrate_onsets(rig, cfg, arm: str | None = None, soft: int = 16, loud: int = 4, scenes: int = 160,
                     check_scenes: int = 24, epochs: int = 6, lr: float = 3e-4, seed: int = 0,
                     progress=None, base=None) -> OnsetCalibration:
    """Adapt the onset model to the rig's drum (``docs/onsets.md``, "Self-calibration").

    The stiff arm (``stiff_arm``) plays ``soft`` single strokes of small amplitude, which do not
    rebound, and ``loud`` strong ones (:func:`onset_calibration_plans`); each is cut out of its
    take where the shipped detector hears it nearest the command (:func:`record_strokes`).  Every
    fourth is kept for checking.  The others, mixed as single, double and triple strokes over the
    recorded noise floor (``onset_tuning.drum_scene``: a rebound is another, softer hit of the same
    head), label ``scenes`` scenes by where each was placed, on which the shipped model is trained
    further for ``epochs`` (``onset_tuning.fine_tune``).  The figures before and after are on
    ``check_scenes`` scenes of the strokes kept for checking.

    ``base``: the onset model to start from and to hear the strokes with (default
    :func:`calibration_base`); the leave-one-source-out benchmark calibrates each fold's model,
    which has not heard the drum, where the shipped model may have (``bench_onsets.py
    --calibrate``).
    """
    from .audio.onset_tuning import drum_scene, fine_tune

    arm = arm or stiff_arm(cfg)
    if arm not in cfg.arm_names:
        raise ConfigError(f"no arm {arm!r} in the config (arms: {', '.join(cfg.arm_names)})")
    if scenes < 1 or check_scenes < 1 or epochs < 1:
        raise ConfigError(f"calibrate --onsets needs at least 1 scene, check scene and epoch, "
                          f"got {scenes}, {check_scenes} and {epochs}")
    say = progress or (lambda line: None)
    plans = onset_calibration_plans(cfg, arm, soft, loud, seed)
    say(f"playing {len(plans)} single strokes of arm {arm!r} ({soft} soft, {loud} loud)")
    base = calibration_base(cfg) if base is None else base
    hits, noise, missed, bad, bounced = record_strokes(rig, cfg, plans, progress=say, model=base)
    if len(hits) < 4 or not noise:
        hint = ("is the microphone on and the drum in reach (or, if they bounced, try the stiffer arm with --arm)?"
                if bounced <= len(plans) // 2 else
                "most strokes were heard twice: if the arm does not bounce at these small amplitudes, the "
                "detector hears the drum's ringing tail as a second stroke; try the stiffer arm with --arm, "
                "or damp the drum")
        raise ZRobError(f"calibrate --onsets heard {len(hits)} single strokes of the {len(plans)} of arm {arm!r} "
                        f"({bad} bad takes, {bounced} bounced): it needs at least 4; {hint}")
    sr = cfg.audio.sr
    p = dataclasses.replace(cfg.onsets, model="", method="learned")
    check, train = hits[3::4], [h for i, h in enumerate(hits) if i % 4 != 3]
    say(f"{len(hits)} single strokes heard ({bounced} bounced, {missed} missed): {len(train)} to train on, {len(check)} to check; "
        f"building {scenes} scenes")
    X, S, Y, D = drum_candidates(train, noise, sr, p, base.version, scenes, seed, base.before)
    say(f"{len(Y)} candidates, {int(Y.sum())} of them strokes'; fine-tuning {epochs} epochs")
    model = fine_tune(base, X, S, Y, D, epochs, lr, seed, log=progress,
                      calibrated_on=np.array(f"{len(train)} strokes of arm {arm}, {scenes} scenes, {epochs} epochs"))
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xC4EC]))
    pre = int(round(HIT_PRE * sr))
    held = [drum_scene(check, pre, noise, rng, sr) for _ in range(check_scenes)]
    before, after = drum_figures(held, sr, p, base), drum_figures(held, sr, p, model)
    return OnsetCalibration(arm, len(plans), len(hits), missed, bad, bounced, scenes, epochs, len(Y), before, after, model)


def save_onset_model(model, out: str | Path, config: str | Path | None = None) -> str:
    """Write ``model`` to ``out`` and, given the rig's ``config`` file, set its ``onsets.model``
    (the file name alone when it lies beside the config).  Returns the value to set."""
    import json

    out = Path(out)
    existed = out.exists()
    model.save(out)
    value = str(out.absolute())
    if config is not None:
        if out.absolute().parent == Path(config).absolute().parent:
            value = out.name
        try:
            save_setting(config, "onsets", "model", json.dumps(value))
        except BaseException:
            if not existed:  # nothing half-done: no model file that no config names
                out.unlink(missing_ok=True)
            raise
    return value

__all__ = ["Calibration", "calibrate", "calibration_plan", "save_latency", "save_setting", "identification_plans",
           "record_identification", "OnsetCalibration", "DrumFigures", "calibrate_onsets", "onset_calibration_plans",
           "record_strokes", "save_onset_model", "stiff_arm"]
