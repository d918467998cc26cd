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
# long-sustain snares whose tails ring at -2 to -8 dB of the hit for 35-50 ms
RINGING = ["snare-opaque-normal-mic-normal_shot2.flac", "snare-opaque-normal-mic-normal_shot3.flac",
           "snare1.flac", "snare3.flac", "jsnare_02.flac", "jsnare_04.flac", "rsnare_02.flac",
           "rsnare_03.flac", "PearlSnare-Hard.wav"]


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


@pytest.mark.parametrize("name", RINGING)
def test_rebound_3_db_under_the_tail_is_found(name):
    s = hits()[name]
    found = []
    for gap in (0.040, 0.055):
        y = place([(T0, 0.6, s), (T0 + gap, rebound_gain(s, gap, -3.0), s)])
        o = detect_onsets(y, SR).times
        assert np.min(np.abs(o - T0)) < 0.02  # the primary
        found.append(bool(np.any(np.abs(o - (T0 + gap)) < 0.02)))
    assert all(found), found


def test_the_tail_of_a_single_stroke_alone_gives_no_onset():
    """Each benchmark snare, one stroke alone: one onset, at its attack."""
    extra = {}
    for name, s in hits().items():
        o = detect_onsets(place([(T0, 0.6, s)]), SR).times
        assert np.min(np.abs(o - T0)) < 0.02, name
        if len(o) != 1:
            extra[name] = np.round(o - T0, 3).tolist()
    assert not extra, extra


def test_a_reverberant_single_stroke_gives_one_onset():
    """Each benchmark snare, one stroke in a room (RT60 0.3-0.8 s): one onset."""
    import onset_scenes

    rng = np.random.default_rng(3)
    extra = {}
    for name, s in hits().items():
        y = onset_scenes._fftconv(place([(T0, 0.6, s)]), onset_scenes._room_ir(SR, rng, rng.uniform(0.3, 0.8)))
        o = detect_onsets(y, SR).times
        assert np.min(np.abs(o - T0)) < 0.02, name
        if len(o) != 1:
            extra[name] = np.round(o - T0, 3).tolist()
    assert not extra, extra
