"""Onset detection: resolution, timing, strength, robustness, rates and channel layouts."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from zrob_imrl import detect_onsets
from zrob_imrl.config import load_config
from zrob_imrl.errors import AudioError
from zrob_imrl.reward import match_times
from zrob_imrl.sim.acoustics import render

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
QUIET = load_config().acoustics
LAT = QUIET.latency


def hits_audio(hits, sr=44100, duration=1.0, seed=0, **kw):
    params = QUIET.__class__(**{**QUIET.__dict__, **kw})
    return render(hits, duration, sr=sr, params=params, seed=seed)


@pytest.mark.parametrize("gap", [0.035, 0.05, 0.08])
def test_resolves_rebounds_35_ms_and_more_apart(gap):
    # a primary and a rebound at 35 % of its speed, as the soft arm plays them
    y = hits_audio([(0.3, 10.0), (0.3 + gap, 3.5), (0.7, 8.0)])
    o = detect_onsets(y, 44100)
    expected = np.array([0.3, 0.3 + gap, 0.7]) + LAT
    assert len(o) == 3
    assert np.max(np.abs(o.times - expected)) < 0.0015


def test_times_onsets_to_a_millisecond():
    rng = np.random.default_rng(1)
    times = np.sort(rng.uniform(0.1, 2.8, 12))
    times = times[np.concatenate([[True], np.diff(times) > 0.06])]
    y = hits_audio([(t, rng.uniform(3, 15)) for t in times], duration=3.0)
    o = detect_onsets(y, 44100)
    assert len(o) == len(times)
    assert np.median(np.abs(o.times - (times + LAT))) < 0.001


def test_strength_grows_with_loudness():
    y = hits_audio([(0.2, 2.0), (0.5, 5.0), (0.8, 12.0)])
    o = detect_onsets(y, 44100)
    assert len(o) == 3 and np.all(np.diff(o.strengths) > 0)


@pytest.mark.parametrize("make", [
    lambda rng: np.zeros(44100, np.float32),
    lambda rng: (0.05 * rng.standard_normal(44100)).astype(np.float32),
    lambda rng: (0.2 * sum(np.sin(2 * np.pi * 310 * k * np.arange(44100) / 44100) / k for k in range(1, 8))).astype(np.float32),
])
def test_silence_noise_and_steady_whine_give_no_onsets(make):
    assert len(detect_onsets(make(np.random.default_rng(0)), 44100)) == 0


def test_hits_under_a_loud_motor_whine():
    t = np.arange(44100) / 44100
    whine = 0.1 * sum(np.sin(2 * np.pi * 280 * k * t) / k for k in range(1, 8))
    y = hits_audio([(0.25, 6.0), (0.6, 6.0)]) + whine.astype(np.float32)
    o = detect_onsets(y, 44100)
    np.testing.assert_allclose(o.times, np.array([0.25, 0.6]) + LAT, atol=0.0015)


@pytest.mark.parametrize("sr", [22050, 44100, 48000])
def test_sample_rates(sr):
    y = hits_audio([(0.2, 8.0), (0.5, 8.0), (0.535, 3.0)], sr=sr)
    o = detect_onsets(y, sr)
    np.testing.assert_allclose(o.times, np.array([0.2, 0.5, 0.535]) + LAT, atol=0.002)


def test_multichannel_layouts_agree():
    y = hits_audio([(0.2, 8.0), (0.6, 4.0)])
    mono = detect_onsets(y, 44100).times
    stereo_cn = np.stack([y, 0.8 * y])   # librosa's (channels, n)
    stereo_nc = stereo_cn.T.copy()       # sounddevice's (n, channels)
    np.testing.assert_allclose(detect_onsets(stereo_cn, 44100).times, mono, atol=1e-4)
    np.testing.assert_allclose(detect_onsets(stereo_nc, 44100).times, mono, atol=1e-4)


def test_bad_input():
    with pytest.raises(AudioError, match="NaN"):
        detect_onsets(np.array([0.0, np.nan] * 1000), 44100)
    with pytest.raises(AudioError, match="sample rate"):
        detect_onsets(np.zeros(1000), 1000)
    with pytest.raises(AudioError, match="1-D or 2-D"):
        detect_onsets(np.zeros((2, 2, 100)), 44100)
    assert len(detect_onsets(np.zeros(0), 44100)) == 0


def test_real_snare_recordings_single_strokes():
    """Recorded snares (Debian's hydrogen-drumkits), one stroke at a time, 0.7 s apart."""
    onset_scenes = pytest.importorskip("onset_scenes")
    if not onset_scenes.available():
        pytest.skip("hydrogen-drumkits is not installed")
    samples = onset_scenes.load_samples()
    sr = 44100
    y = np.zeros(int(sr * (0.7 * len(samples) + 1)), np.float32)
    truth = []
    for i, s in enumerate(samples):
        start = int((0.2 + 0.7 * i) * sr)
        y[start:start + len(s.audio)] += 0.6 * s.audio
        truth.append((start + s.pre) / sr)
    o = detect_onsets(y, sr)
    err = np.array([np.min(np.abs(o.times - t)) for t in truth])
    assert np.all(err < 0.006) and np.median(err) < 0.001 and np.mean(err < 0.003) >= 0.9
    # a few recordings hold a second burst of their own (snare wires) 20-70 ms later
    assert len(truth) <= len(o) <= len(truth) + 3


def test_real_snare_rebounds_on_held_out_scenes():
    """Recorded snares as single, double and triple strokes (35-80 ms apart, rebounds at
    35-65 %), on scenes the detector was not tuned on (the benchmark uses seeds 1000+,
    tuning used 5000+).  Pins the rebound timing of docs/onsets.md, step 5: the earlier
    pipeline (12 ms frames, one-step refine) scored 0.88 here, this one 0.92."""
    onset_scenes = pytest.importorskip("onset_scenes")
    if not onset_scenes.available():
        pytest.skip("hydrogen-drumkits is not installed")
    scores, errs = [], []
    for seed in range(7000, 7008):
        sc = onset_scenes.make_scene(seed, "clean", duration=3.0)
        est = detect_onsets(sc.audio, sc.sr).times
        m = match_times(sc.onsets, est, 0.02)
        scores.append(2 * len(m.pairs) / (len(sc.onsets) + len(est)))
        errs += list(np.abs(m.errors[np.isfinite(m.errors)]))
    assert np.mean(scores) >= 0.9, np.round(scores, 3)
    assert np.median(errs) <= 0.003
