"""The default onset detector on recorded snare hits under a ringing tail (issue 17).

A rebound adds energy above what the primary's decay alone would give; the tail's own
fluctuations and a room's decay are not strokes (docs/onsets.md, "Rebounds under a
ringing tail").  Hits: Debian's hydrogen-drumkits, the benchmark's snares, which the
shipped model was not trained on.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import require_system

from zrob_imrl import detect_onsets

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
SR = 44100
T0 = 0.2
# The benchmark's 23 snare hits, which the shipped model has not heard, by what the shipped
# model does with them now.  The hits it does not get right yet are strict xfails: the day a
# model gets one right, its test fails and the lists here move (docs/onsets.md, "Rebounds
# under a ringing tail").
BENCH_HITS = ["snare-opaque-2mics_normal-shot1.flac", "snare-opaque-normal-mic-normal_shot2.flac",
              "snare-opaque-normal-mic-normal_shot3.flac"] + [f"Snare-{k}.wav" for k in range(5)] + [
    "snare1.flac", "snare3.flac"] + [f"jsnare_0{k}.flac" for k in range(2, 6)] + [
    f"rsnare_0{k}.flac" for k in range(2, 6)] + [f"PearlSnare-{v}.wav" for v in ("Hard", "Hardest", "Med", "Soft", "Softest")]
# What the shipped model (training recipe 10, feature version 4 at its threshold 0.3,
# docs/onsets.md "The shipped model since 2026-12-24") does not get right yet.  These clips
# are placed in digital silence, so the detector hears them over its noise floor (docs/onsets.md,
# "Digital silence").  9 / 18 / 10 of the 23 pass the three tests (recipe 7, shipped until
# 2026-12-24: 8 / 20 / 10; 7 / 16 / 9 before the floor).  A rebound 3 dB under the tail, 40 and
# 55 ms after the stroke, is not found on 14 of the 23 (on the fast-decaying Forzee and Black
# Pearl snares that puts it at 8-33 % of the primary's amplitude).
REBOUND_MISSED = {"snare-opaque-normal-mic-normal_shot2.flac", "snare-opaque-normal-mic-normal_shot3.flac",
                  "Snare-0.wav", "Snare-1.wav", "Snare-2.wav", "Snare-3.wav", "Snare-4.wav", "snare3.flac",
                  "rsnare_03.flac", "PearlSnare-Hard.wav", "PearlSnare-Hardest.wav", "PearlSnare-Med.wav",
                  "PearlSnare-Soft.wav", "PearlSnare-Softest.wav"}
# a second onset 33-44 ms after a single stroke: the long-sustain Millo snares, whose tails rise
# again, and two others
SINGLE_EXTRA = {"snare1.flac", "jsnare_02.flac", "jsnare_03.flac", "jsnare_04.flac", "rsnare_03.flac"}
# in a room (RT60 0.5 s): more than one onset, on all but ten hits
REVERB_EXTRA = set(BENCH_HITS) - {"snare-opaque-2mics_normal-shot1.flac", "snare-opaque-normal-mic-normal_shot3.flac",
                                  "Snare-2.wav", "Snare-4.wav", "snare3.flac", "rsnare_02.flac", "rsnare_04.flac",
                                  "PearlSnare-Hardest.wav", "PearlSnare-Soft.wav", "PearlSnare-Softest.wav"}


def cases(known_wrong: set[str]):
    return [pytest.param(h, marks=pytest.mark.xfail(strict=True, reason="not yet (docs/onsets.md)"))
            if h in known_wrong else h for h in BENCH_HITS]


def hits():
    onset_scenes = pytest.importorskip("onset_scenes")
    require_system("hydrogen")
    return {s.name: s for s in onset_scenes.load_samples(SR)}


def place(strokes, duration: float = 1.0) -> np.ndarray:
    """``(time of the true onset, gain, sample)`` summed into one clip."""
    import onset_scenes

    y = np.zeros(int(duration * SR), np.float32)
    for t, gain, s in strokes:
        onset_scenes._add(y, int(round(t * SR)) - s.pre, gain * s.audio)
    return y


def rebound_gain(s, gap: float, level_db: float, gain: float = 0.6) -> float:
    """The rebound's gain that puts it ``level_db`` against the primary's tail in its first 20 ms."""
    import onset_scenes

    a = gain * s.audio[s.pre:]
    unit = onset_scenes.tail_levels([(int(round(T0 * SR)), a), (int(round((T0 + gap) * SR)), a)], SR, SR)[1]
    return gain * 10 ** ((level_db - unit) / 20)


def test_the_lists_name_the_benchmark_hits():
    assert set(hits()) == set(BENCH_HITS)


@pytest.mark.parametrize("name", cases(REBOUND_MISSED))
def test_rebound_3_db_under_the_tail_is_found(name):
    """A rebound whose first 20 ms stand 3 dB under the primary's tail there, 40 and 55 ms after it."""
    s = hits()[name]
    found = []
    for gap in (0.040, 0.055):
        y = place([(T0, 0.6, s), (T0 + gap, rebound_gain(s, gap, -3.0), s)])
        o = detect_onsets(y, SR).times
        assert np.min(np.abs(o - T0)) < 0.02  # the primary
        found.append(bool(np.any(np.abs(o - (T0 + gap)) < 0.02)))
    assert all(found), found


@pytest.mark.parametrize("name", cases(SINGLE_EXTRA))
def test_the_tail_of_a_single_stroke_alone_gives_no_onset(name):
    o = detect_onsets(place([(T0, 0.6, hits()[name])]), SR).times
    assert len(o) == 1 and abs(o[0] - T0) < 0.02, np.round(o - T0, 3)


@pytest.mark.parametrize("name", cases(REVERB_EXTRA))
def test_a_reverberant_single_stroke_gives_one_onset(name):
    """One stroke in a room (RT60 0.5 s, reverberant energy 6 dB under the direct sound): one onset."""
    import onset_scenes

    room = onset_scenes._room_ir(SR, np.random.default_rng(3), 0.5)
    y = onset_scenes._fftconv(place([(T0, 0.6, hits()[name])]), room)
    o = detect_onsets(y, SR).times
    assert len(o) == 1 and abs(o[0] - T0) < 0.02, np.round(o - T0, 3)
