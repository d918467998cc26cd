"""MIDI file -> :class:`Pattern`: the notes the arms play, in seconds, with an arm each.

Real files come from DAWs and notation programs, so this reads what they write: format
0 and 1, tempo maps in a separate track, tempo changes mid-pattern, running status,
``note_on`` with velocity 0 as a note-off, several notes at one instant.  Only the
configured channels are played (default: channel 10, General MIDI drums).

Arm assignment (``docs/midi.md``): a note number in ``pattern.note_map`` goes to that
arm (default 38 acoustic snare -> right, 40 electric snare -> left); other notes follow
``pattern.unmapped``, by default alternating between the arms in time order, as a
drummer alternates sticking: each goes to the arm with the most room around it (the
longest time to that arm's nearest note, mapped notes included), on a tie to the arm
that played least recently, so simultaneous notes go to different arms.  Notes of one
arm closer than ``pattern.merge`` become one stroke (the loudest velocity); notes of one
arm closer than one stroke at its fastest frequency are reported.
"""

from __future__ import annotations

import bisect
import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import mido

from .config import Config, load_config
from .errors import MidiError, MidiWarning


@dataclass(frozen=True)
class Note:
    """One note to play: pattern time (s), MIDI velocity (1-127), arm name, note number."""

    time: float
    velocity: int
    arm: str
    pitch: int = 38


@dataclass(frozen=True)
class Pattern:
    """What the arms must play: ``duration`` seconds, notes in time order."""

    duration: float
    notes: tuple[Note, ...]
    source: str = ""

    @property
    def times(self) -> list[float]:
        return [n.time for n in self.notes]

    def for_arm(self, arm: str) -> tuple[Note, ...]:
        return tuple(n for n in self.notes if n.arm == arm)

    def to_dict(self) -> dict:
        """The ``zrob midi --json`` document."""
        return {"duration": self.duration,
                "notes": [{"time": n.time, "velocity": n.velocity, "arm": n.arm} for n in self.notes]}

    def to_json(self) -> str:
        return json.dumps(self.to_dict())


@dataclass(frozen=True)
class _RawNote:
    time: float
    pitch: int
    velocity: int
    channel: int  # 1-16


def _read(path: Path) -> mido.MidiFile:
    if not path.exists():
        raise MidiError(f"MIDI file {str(path)!r} not found")
    if path.is_dir():
        raise MidiError(f"{str(path)!r} is a directory, not a MIDI file")
    try:
        with open(path, "rb") as f:
            head = f.read(4)
    except OSError as exc:
        raise MidiError(f"cannot read MIDI file {str(path)!r}: {exc.strerror or exc}") from None
    # mido reports a file shorter than a header as truncated; say what it is instead
    if not head:
        raise MidiError(f"{str(path)!r} is empty (0 bytes), not a MIDI file")
    if head == b"RIFF":
        raise MidiError(f"{str(path)!r} is a RIFF file (an .rmi or a WAV), not a standard MIDI file; "
                        "save it as a .mid")
    if head != b"MThd":
        raise MidiError(f"{str(path)!r} is not a MIDI file (no MThd header)")
    try:
        mid = mido.MidiFile(str(path))
    except EOFError:
        raise MidiError(f"{str(path)!r} is truncated (the file ends inside a track)") from None
    except (OSError, ValueError, KeyError, IndexError, TypeError) as exc:
        raise MidiError(f"{str(path)!r} is not a readable MIDI file: {exc}") from None
    if mid.type == 2:
        raise MidiError(f"{str(path)!r} is a format 2 MIDI file (independent sequences); "
                        "save it as format 0 or 1")
    if mid.ticks_per_beat <= 0:
        raise MidiError(f"{str(path)!r} uses SMPTE time division, which is not supported")
    return mid


def _events(mid: mido.MidiFile) -> tuple[list[_RawNote], float]:
    """Note onsets (s) of every channel, and the time of the last event (s).

    Tempo changes apply to all tracks (format 1 keeps them in the first track).  Times
    are computed from integer ticks segment by segment, so they do not drift.
    """
    tpb = mid.ticks_per_beat
    timed: list[tuple[int, int, mido.Message]] = []  # (abs tick, track, msg)
    for ti, track in enumerate(mid.tracks):
        tick = 0
        for msg in track:
            tick += msg.time
            timed.append((tick, ti, msg))
    timed.sort(key=lambda x: (x[0], x[1]))  # stable within a track
    tempo, seg_tick, seg_time = 500000, 0, 0.0
    notes: list[_RawNote] = []
    last = 0.0
    for tick, _, msg in timed:
        now = seg_time + mido.tick2second(tick - seg_tick, tpb, tempo)
        last = max(last, now)
        if msg.type == "set_tempo":
            seg_tick, seg_time, tempo = tick, now, msg.tempo
        elif msg.type == "note_on" and msg.velocity > 0:
            notes.append(_RawNote(now, msg.note, msg.velocity, msg.channel + 1))
    return notes, last


def _assign(raw: list[_RawNote], cfg: Config, src: str) -> list[Note]:
    """Give every note an arm (see the module docstring and ``docs/midi.md``)."""
    arms = cfg.arm_names
    pc = cfg.pattern
    mapped = [Note(n.time, n.velocity, pc.note_map[n.pitch], n.pitch) for n in raw if n.pitch in pc.note_map]
    out = list(mapped)
    rest = sorted((n for n in raw if n.pitch not in pc.note_map), key=lambda r: (r.time, r.pitch))
    if rest and pc.unmapped == "error":
        n = rest[0]
        raise MidiError(f"{src}: note {n.pitch} at {n.time:.3f} s is not in pattern.note_map "
                        f"({dict(pc.note_map)}) and pattern.unmapped is 'error'")
    if pc.unmapped in arms:
        return out + [Note(n.time, n.velocity, pc.unmapped, n.pitch) for n in rest]
    if pc.unmapped != "alternate":  # ignore
        return out
    # alternate: every note an arm plays, mapped or not, counts for the sticking
    placed: dict[str, list[float]] = {a: sorted(n.time for n in mapped if n.arm == a) for a in arms}
    order = sorted(mapped, key=lambda n: (n.time, n.pitch))
    last: dict[str, int] = {a: -1 for a in arms}  # when (in playing order) the arm last played
    seq, i = 0, 0
    for n in rest:
        while i < len(order) and order[i].time <= n.time + pc.merge:  # mapped notes of this instant first
            last[order[i].arm] = seq
            seq, i = seq + 1, i + 1
        arm = max(arms, key=lambda a: (_room(placed[a], n.time), -last[a]))
        bisect.insort(placed[arm], n.time)
        last[arm] = seq
        seq += 1
        out.append(Note(n.time, n.velocity, arm, n.pitch))
    return out


def _room(times: list[float], t: float) -> float:
    """Time from ``t`` to the nearest of ``times`` (inf if there is none)."""
    return min((abs(t - x) for x in times), default=math.inf)


def _too_close(notes: list[Note], cfg: Config, src: str) -> None:
    """Warn (or, with ``pattern.strict``, refuse) notes of one arm closer than it can strike.

    A note is one stroke of period ``1/f`` whose lowest point is on the note; two strokes
    of one arm closer than that overlap and the arm turns back before it is up again
    (``docs/trajectory.md``).  The agent's fastest stroke is the top of the arm's
    ``f_range``, so notes closer than ``1 / f_range[1]`` overlap whatever it chooses, and
    the second one may not sound at all.
    """
    found = []
    for arm in cfg.arms:
        limit = 1.0 / arm.f_range[1]
        times = [n.time for n in notes if n.arm == arm.name]
        found += [(a, b, arm.name, limit) for a, b in zip(times, times[1:]) if b - a < limit - 1e-9]
    if not found:
        return
    found.sort()
    pairs = "; ".join(f"{a:.3f} s and {b:.3f} s ({1e3 * (b - a):.0f} ms) on arm {arm}"
                      for a, b, arm, _ in found[:5])
    more = f" and {len(found) - 5} more" if len(found) > 5 else ""
    limits = ", ".join(sorted({f"{1e3 * lim:.1f} ms for {arm} (1 / arms.{arm}.f_range high)"
                               for _, _, arm, lim in found}))
    msg = (f"{src}: notes closer than the arm can strike: {pairs}{more}; one stroke needs {limits}, "
           "so the second stroke starts before the arm is up again and may not sound")
    if cfg.pattern.strict:
        raise MidiError(msg + " (pattern.strict is true)")
    warnings.warn(MidiWarning(msg + " (pattern.strict: true makes this an error)"), stacklevel=3)


def _merge_close(notes: list[Note], merge: float) -> list[Note]:
    """One stick cannot hit twice at once: notes of one arm within ``merge`` s become one."""
    kept: dict[str, Note] = {}
    out: list[Note] = []
    for n in sorted(notes, key=lambda x: (x.time, x.arm)):
        prev = kept.get(n.arm)
        if prev is not None and n.time - prev.time <= merge:
            if n.velocity > prev.velocity:
                merged = Note(prev.time, n.velocity, prev.arm, prev.pitch)
                out[out.index(prev)] = merged
                kept[n.arm] = merged
            continue
        out.append(n)
        kept[n.arm] = n
    return sorted(out, key=lambda x: (x.time, x.arm))


def load_midi(path: str | Path, cfg: Config | None = None) -> Pattern:
    """Read a MIDI file into a :class:`Pattern` for the configured arms.

    Raises :class:`MidiError` for a missing, truncated or non-MIDI file, a file with no
    playable notes on the configured channels, and a pattern longer than
    ``pattern.window``.  Notes of one arm closer than it can strike (``1 / f`` at the
    top of its ``f_range``) give a :class:`MidiWarning`, or with ``pattern.strict`` a
    :class:`MidiError`.
    """
    cfg = cfg or load_config()
    path = Path(path)
    src = str(path)
    mid = _read(path)
    try:
        raw, last = _events(mid)
    except (ValueError, TypeError) as exc:
        raise MidiError(f"{src!r} has an invalid event: {exc}") from None
    channels = set(cfg.pattern.channels)
    played = [n for n in raw if n.channel in channels]
    if not played:
        others = sorted({n.channel for n in raw})
        hint = (f"; notes are on channel(s) {', '.join(map(str, others))}: add them to pattern.channels"
                if others else "")
        raise MidiError(f"{src!r} has no playable notes on channel(s) "
                        f"{', '.join(map(str, sorted(channels)))}{hint}")
    notes = _merge_close(_assign(played, cfg, src), cfg.pattern.merge)
    if not notes:
        raise MidiError(f"{src!r} has no playable notes: every note is unmapped and "
                        "pattern.unmapped is 'ignore'")
    duration = max(last, notes[-1].time)
    if duration > cfg.pattern.window + 1e-9:
        raise MidiError(f"{src!r} is {duration:.3f} s long, longer than the window of "
                        f"{cfg.pattern.window:g} s (pattern.window)")
    _too_close(notes, cfg, src)
    return Pattern(duration=duration, notes=tuple(notes), source=src)


def write_midi(path: str | Path, notes: Iterable[tuple[float, int, int]], duration: float,
               bpm: float = 120.0, time_signature: tuple[int, int] = (4, 4),
               ticks_per_beat: int = 480, channel: int = 10, note_length: float = 0.05) -> None:
    """Write ``(time s, pitch, velocity)`` notes as a format 1 MIDI file on ``channel``.

    Track 0 holds tempo and time signature, track 1 the notes; the end of track falls at
    ``duration`` seconds, so :func:`load_midi` reads the same duration back.
    """
    tempo = mido.bpm2tempo(bpm)

    def ticks(t: float) -> int:
        return int(round(mido.second2tick(t, ticks_per_beat, tempo)))

    mid = mido.MidiFile(type=1, ticks_per_beat=ticks_per_beat)
    meta = mido.MidiTrack()
    meta.append(mido.MetaMessage("set_tempo", tempo=tempo, time=0))
    meta.append(mido.MetaMessage("time_signature", numerator=time_signature[0],
                                 denominator=time_signature[1], time=0))
    meta.append(mido.MetaMessage("end_of_track", time=ticks(duration)))
    events: list[tuple[int, int, mido.Message]] = []
    for t, pitch, vel in notes:
        on = ticks(t)
        off = min(ticks(t + note_length), ticks(duration))
        events.append((on, 1, mido.Message("note_on", note=pitch, velocity=vel, channel=channel - 1)))
        events.append((off, 0, mido.Message("note_off", note=pitch, velocity=0, channel=channel - 1)))
    events.sort(key=lambda e: (e[0], e[1]))
    track = mido.MidiTrack()
    now = 0
    for tick, _, msg in events:
        track.append(msg.copy(time=tick - now))
        now = tick
    track.append(mido.MetaMessage("end_of_track", time=max(0, ticks(duration) - now)))
    mid.tracks.extend([meta, track])
    from .fsio import atomic_file

    with atomic_file(path) as f:  # whole or absent; FileError if it cannot be written
        mid.save(file=f)
