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

import math
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .audio.onsets import detect_onsets
from .errors import ConfigError, ZRobError
from .trajectory import Stroke, make_plan


@dataclass
class Calibration:
    arm: str
    strokes: int
    offsets: list[float] = field(default_factory=list)   # s, onset - commanded lowest point
    missed: int = 0
    bad_takes: int = 0
    latency_before: float = 0.0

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
                        f"{strokes} strokes of arm {arm!r} ({cal.bad_takes} bad takes): is the "
                        "microphone on and the drum in reach?")
    return cal


_LATENCY = re.compile(r"^(?P<head>(?P<indent>[ \t]+)latency:[ \t]*)(?P<value>[^#\n]*?)(?P<tail>[ \t]*#.*)?$")
_NOTE = "  # written by zrob calibrate"


def save_latency(path: str | Path, latency: float) -> Path:
    """Set ``audio.latency`` in the YAML file ``path`` in place; add an ``audio:`` section
    when the file has none.  Every comment stays, the one on the rewritten line too (a
    line without one gets ``# written by zrob calibrate``), and so does every other byte
    of the file except the old value."""
    from .fsio import atomic_write_text, read_text

    path = Path(path)
    text = read_text(path) if path.exists() else ""
    lines = text.splitlines()
    value = f"{latency:.6f}"
    out: list[str] = []
    in_audio, done = False, False
    indent: str | None = None      # the indentation of the audio section's own keys
    last_key = -1                  # index in ``out`` of the section's last key line
    for line in lines:
        bare = line.split("#")[0].strip()
        if bare and re.match(r"^\S", line):        # a top-level key: sections change here only
            if in_audio and not done:                 # audio section without latency: add it
                out.insert(last_key + 1, f"{indent or '  '}latency: {value}{_NOTE}")
                done = True
            in_audio = bare == "audio:"
            indent, last_key = None, len(out)
            out.append(line)
            continue
        if in_audio and not done and bare:
            here = line[:len(line) - len(line.lstrip())]
            indent = here if indent is None else indent
            m = _LATENCY.match(line)
            if m and m.group("indent") == indent:
                tail = m.group("tail") or _NOTE
                out.append(f"{m.group('head')}{value}{tail}")
                done = True
                continue
            last_key = len(out)
        out.append(line)
    if in_audio and not done:
        out.insert(last_key + 1, f"{indent or '  '}latency: {value}{_NOTE}")
        done = True
    if not done:
        if re.search(r"^audio:\s*\{", text, re.M):
            raise ConfigError(f"{path}: write audio.latency = {value} by hand (flow-style audio section)")
        out += ["", "audio:", f"  latency: {value}{_NOTE}"]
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

__all__ = ["Calibration", "calibrate", "calibration_plan", "save_latency", "identification_plans",
           "record_identification"]
