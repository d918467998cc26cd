"""MIDI -> Pattern on files as DAWs and notation programs write them."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from midibytes import END, midi, tempo

from zrob_imrl import ConfigError, MidiError, MidiWarning, load_config, load_midi
from zrob_imrl.score import write_midi

DATA = Path(__file__).parent / "data"


def _write(tmp_path: Path, data: bytes, name: str = "x.mid") -> Path:
    p = tmp_path / name
    p.write_bytes(data)
    return p


def test_format0_running_status_and_tempo_change(tmp_path, cfg):
    # 96 ticks per quarter.  120 qpm, then 240 qpm from tick 96 (t = 0.5 s).
    # Running status: one 0x99 status byte, then bare data pairs; velocity 0 = note-off.
    ev = [
        (0, tempo(500000)),
        (0, b"\x99\x26\x64"),   # 38 vel 100 at 0.0 s
        (24, b"\x26\x00"),       # off (running status)
        (24, b"\x28\x50"),       # 40 vel 80 at tick 48 = 0.25 s
        (24, b"\x28\x00"),
        (24, tempo(250000)),     # tick 96 = 0.5 s
        (0, b"\x99\x26\x7f"),    # status again after the meta event: 38 vel 127 at 0.5 s
        (48, b"\x28\x21"),       # tick 144: 0.5 + 48/96 * 0.25 = 0.625 s, vel 33
        (12, b"\x89\x28\x00"),   # a real note-off
        (36, b"\x26\x01"),       # running status on 0x89: note-off, not a note
        (0, END),
    ]
    p = load_midi(_write(tmp_path, midi(0, 96, ev)), cfg)
    assert [round(n.time, 9) for n in p.notes] == [0.0, 0.25, 0.5, 0.625]
    assert [n.velocity for n in p.notes] == [100, 80, 127, 33]
    assert [n.arm for n in p.notes] == ["right", "left", "right", "left"]
    # the end of track is at tick 192: 0.5 + 96/96 * 0.25
    assert p.duration == pytest.approx(0.75, abs=1e-9)


def test_format1_separate_tempo_track_and_other_channels(tmp_path, cfg):
    conductor = [(0, tempo(600000)), (480, tempo(300000)), (480, END)]  # 100 qpm, then 200
    drums = [(0, b"\x99\x26\x40"), (240, b"\x99\x26\x00"),
             (240, b"\x99\x28\x41"),           # tick 480 -> 0.6 s
             (240, b"\x99\x26\x42"),           # tick 720 -> 0.6 + 240/480 * 0.3 = 0.75 s
             (0, b"\x90\x3c\x64"),             # piano on channel 1 at the same instant: ignored
             (240, b"\x80\x3c\x00"), (0, END)]
    p = load_midi(_write(tmp_path, midi(1, 480, conductor, drums)), cfg)
    assert [n.time for n in p.notes] == pytest.approx([0.0, 0.6, 0.75], abs=1e-9)
    assert [n.velocity for n in p.notes] == [64, 65, 66]
    assert p.duration == pytest.approx(0.9, abs=1e-9)


def test_file_written_by_abc2midi(cfg):
    """Format 0 from a notation program, tempo doubling at the second bar, notes 1 tick late."""
    cfg = load_config(overrides=["pattern.window=2"])
    p = load_midi(DATA / "abc2midi_tempo_change.mid", cfg)
    # 480 ticks/quarter: 1 tick = 1/960 s at 120 qpm, 1/1920 s at 240 qpm (from tick 961)
    ticks_first = [1, 241, 481, 721]
    ticks_second = [961, 1201, 1441, 1681]
    expected = [t / 960 for t in ticks_first] + [961 / 960 + (t - 961) / 1920 for t in ticks_second]
    got = [n.time for n in p.notes]
    assert max(abs(a - b) for a, b in zip(got, expected)) < 1e-9
    assert len(got) == 8
    assert [n.velocity for n in p.notes] == [110, 70, 90, 70] * 2
    assert [n.pitch for n in p.notes] == [38, 40] * 4


def test_channel_mapping_from_config(tmp_path):
    ev = [(0, b"\x90\x26\x64"), (100, b"\x80\x26\x00"), (0, END)]  # channel 1 only
    path = _write(tmp_path, midi(0, 96, ev))
    with pytest.raises(MidiError, match="channel\\(s\\) 1"):
        load_midi(path, load_config())
    p = load_midi(path, load_config(overrides=["pattern.channels=[1, 10]"]))
    assert len(p.notes) == 1


def test_simultaneous_notes(tmp_path, cfg):
    # at t = 0: 38 (right), 40 (left); at tick 96: two unmapped toms at one instant;
    # at tick 192: 38 twice (layered) -> one stroke with the louder velocity
    ev = [(0, b"\x99\x26\x50"), (0, b"\x99\x28\x51"),
          (96, b"\x99\x2d\x60"), (0, b"\x99\x30\x61"),
          (96, b"\x99\x26\x30"), (0, b"\x99\x26\x70"), (96, END)]
    p = load_midi(_write(tmp_path, midi(0, 96, ev)), cfg)
    by_time = [(round(n.time, 6), n.arm, n.velocity) for n in p.notes]
    assert by_time[:2] == [(0.0, "left", 81), (0.0, "right", 80)]
    assert {a for t, a, v in by_time if t == 0.5} == {"right", "left"}
    assert [(a, v) for t, a, v in by_time if t == 1.0] == [("right", 112)]


def test_unmapped_alternate_and_error(tmp_path):
    ev = [(0, b"\x99\x24\x64"), (48, b"\x99\x24\x64"), (48, b"\x99\x24\x64"), (48, END)]
    path = _write(tmp_path, midi(0, 96, ev))
    p = load_midi(path, load_config())
    assert [n.arm for n in p.notes] == ["right", "left", "right"]
    assert [n.arm for n in load_midi(path, load_config(overrides=["pattern.unmapped=left"])).notes] == ["left"] * 3
    with pytest.raises(MidiError, match="not in pattern.note_map"):
        load_midi(path, load_config(overrides=["pattern.unmapped=error"]))
    with pytest.raises(MidiError, match="no playable notes"):
        load_midi(path, load_config(overrides=["pattern.unmapped=ignore"]))


@pytest.mark.parametrize("make, match", [
    (lambda: b"hello, this is not a MIDI file\n" * 4, "not a MIDI file"),
    (lambda: midi(0, 96, [(0, b"\x99\x26\x64"), (96, END)])[:-6], "truncated"),
    (lambda: midi(0, 96, [(0, b"\xff\x01\x03abc"), (96, END)]), "no playable notes"),
    (lambda: midi(0, 96, [(0, b"\x99\x26\x64"), (96 * 8, END)]), "longer than the window"),
    (lambda: midi(2, 96, [(0, b"\x99\x26\x64"), (96, END)]), "format 2"),
    (lambda: b"", "is empty"),
    (lambda: b"garbage", r"not a MIDI file \(no MThd header\)"),
    (lambda: b"MTh", "not a MIDI file"),
    (lambda: b"RIFF\x10\x00\x00\x00RMIDdata", "RIFF file"),
    (lambda: b"MThd\x00\x00", "truncated"),
])
def test_bad_files_give_one_clear_error(tmp_path, cfg, make, match):
    with pytest.raises(MidiError, match=match):
        load_midi(_write(tmp_path, make()), cfg)


def test_missing_file(tmp_path, cfg):
    with pytest.raises(MidiError, match="not found"):
        load_midi(tmp_path / "nope.mid", cfg)


def test_write_midi_round_trip(tmp_path, cfg):
    notes = [(0.0, 38, 90), (0.125, 40, 60), (0.5, 38, 127)]
    path = tmp_path / "w.mid"
    write_midi(path, notes, 1.0, bpm=240)
    p = load_midi(path, cfg)
    assert [(round(n.time, 6), n.pitch, n.velocity) for n in p.notes] == notes
    assert p.duration == pytest.approx(1.0)


def test_shipped_patterns(root, cfg):
    files = sorted((root / "midi").glob("*.mid"))
    assert len(files) == 5
    for f in files:
        with warnings.catch_warnings():
            warnings.simplefilter("error", MidiWarning)  # every arm has time to strike
            p = load_midi(f, cfg)
        assert p.duration == pytest.approx(1.0, abs=1e-6)
        assert {n.arm for n in p.notes} == {"right", "left"}
        assert p.times == sorted(p.times)


def _kit_bar(tmp_path: Path) -> Path:
    """One 4/4 bar at 240 qpm in GM kit style: hi-hat 42 on every eighth, kick 36 on 1
    and 3, snare 38 on 2 and 4 (only 38 is in the default note_map)."""
    ev, prev = [(0, tempo(250000))], 0
    for k in range(8):
        pitches = [42] + [36] * (k in (0, 4)) + [38] * (k in (2, 6))
        for j, p in enumerate(pitches):
            ev.append((48 * k - prev if j == 0 else 0, bytes([0x99, p, 100])))
            prev = 48 * k
    ev.append((48 * 8 - prev, END))
    return _write(tmp_path, midi(0, 96, ev), "kit.mid")


def test_kit_style_file_keeps_alternating_next_to_mapped_notes(tmp_path, cfg):
    with warnings.catch_warnings():
        warnings.simplefilter("error", MidiWarning)
        p = load_midi(_kit_bar(tmp_path), cfg)
    assert len(p.notes) == 12  # no note lost to a collision with the mapped snare
    assert all(n.arm == "right" for n in p.notes if n.pitch == 38)
    by_time: dict[float, list[str]] = {}
    for n in p.notes:
        by_time.setdefault(round(n.time, 6), []).append(n.arm)
    assert all(sorted(a) == ["left", "right"] for a in by_time.values() if len(a) == 2)
    singles = [a[0] for t, a in sorted(by_time.items()) if len(a) == 1]  # the hi-hats between
    assert singles == ["left", "right", "left", "right"]
    for arm in ("right", "left"):
        times = [n.time for n in p.for_arm(arm)]
        assert min(b - a for a, b in zip(times, times[1:])) == pytest.approx(0.125)


def _two_snares(tmp_path: Path, gap: float) -> Path:
    path = tmp_path / f"gap{gap}.mid"
    write_midi(path, [(0.2, 38, 100), (0.2 + gap, 38, 100)], 0.6, note_length=0.01)
    return path


def test_notes_closer_than_the_arm_can_strike_warn(tmp_path, cfg):
    with pytest.warns(MidiWarning) as rec:
        p = load_midi(_two_snares(tmp_path, 0.04), cfg)
    assert len(rec) == 1
    text = str(rec[0].message)
    assert "closer than the arm can strike" in text and "0.200 s and 0.240 s" in text and "right" in text
    assert "90.9 ms" in text  # 1 / 11 Hz, the top of arms.right.f_range
    assert [n.arm for n in p.notes] == ["right", "right"]  # both kept, reported
    with pytest.raises(MidiError, match=r"closer than the arm can strike: 0\.200 s and 0\.240 s"):
        load_midi(_two_snares(tmp_path, 0.04), load_config(overrides=["pattern.strict=true"]))


def test_the_limit_is_one_period_at_the_top_of_f_range(tmp_path, cfg):
    path = _two_snares(tmp_path, 0.0875)  # 87.5 ms: under 1/11 s, over 1/12 s
    with pytest.warns(MidiWarning, match="87 ms|88 ms"):
        load_midi(path, cfg)
    with warnings.catch_warnings():
        warnings.simplefilter("error", MidiWarning)
        load_midi(path, load_config(overrides=["arms.right.f_range=[5, 12]"]))
        load_midi(_two_snares(tmp_path, 0.1), cfg)
        load_midi(_two_snares(tmp_path, 0.1), load_config(overrides=["pattern.strict=true"]))
    with pytest.raises(ConfigError, match="pattern.strict"):
        load_config(overrides=["pattern.strict=sometimes"])


def test_closer_than_one_period_is_heard_once_on_the_simulated_arm(tmp_path, cfg):
    """Why the limit matters: at the fastest f, 40 ms apart the second stroke does not sound."""
    from zrob_imrl import detect_onsets, make_rig
    from zrob_imrl.latent import StrokeParams, plan_from_params

    rig = make_rig(cfg)
    params = {a: StrokeParams(cfg.arm(a).f_range[1], 3 * math.pi / 16) for a in cfg.arm_names}
    heard = []
    for gap in (0.04, 0.1):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", MidiWarning)
            pattern = load_midi(_two_snares(tmp_path, gap), cfg)
        take = rig.perform(plan_from_params(pattern, params, cfg))
        onsets = detect_onsets(take.audio, take.sr, cfg).shifted(take.t0)
        heard.append(int(np.sum((onsets.times > 0.1) & (onsets.times < 0.45))))
    assert heard == [1, 2]
