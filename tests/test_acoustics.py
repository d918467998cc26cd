"""The simulated microphone (src/zrob_imrl/sim/acoustics.py)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from zrob_imrl.errors import SimError
from zrob_imrl.sim.acoustics import AcousticParams, hit_templates, render
from zrob_imrl.sim.arm import Hit

QUIET = AcousticParams(noise_level=0.0, hum_level=0.0)


def peak(x: np.ndarray) -> float:
    return float(np.abs(x).max())


def test_shape_dtype_and_determinism():
    hits = [Hit(0.1, "right", 5.0), Hit(0.35, "left", 12.0)]
    a = render(hits, 1.0, seed=3)
    b = render(hits, 1.0, seed=3)
    assert a.dtype == np.float32 and a.shape == (44100,)
    np.testing.assert_array_equal(a, b)


def test_different_seeds_give_different_noise():
    a = render([], 0.5, seed=1)
    b = render([], 0.5, seed=2)
    assert not np.array_equal(a, b)
    assert np.std(a - b) > 0.5 * AcousticParams().noise_level


def test_silence_without_hits_and_noise():
    x = render([], 1.0, params=QUIET)
    assert x.shape == (44100,)
    assert not x.any()
    assert not render(np.zeros((0, 2)), 0.2, params=QUIET).any()


@pytest.mark.parametrize("t_hit", [0.0, 0.1, 0.2371, 0.50001])
@pytest.mark.parametrize("t_start", [0.0, -0.3])
def test_onset_lands_at_hit_time_plus_latency(t_hit, t_start):
    sr = 44100
    params = QUIET
    x = render([Hit(t_hit, "right", 4.0)], 1.0, sr=sr, params=params, t_start=t_start)
    first = int(np.argmax(np.abs(x) > 0.1 * peak(x)))
    expected = (t_hit + params.latency - t_start) * sr
    assert abs(first - expected) <= 1.0


def test_loudness_grows_with_velocity():
    velocities = [0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 35.0]
    peaks = [peak(render([(0.1, v)], 0.4, params=QUIET)) for v in velocities]
    assert all(a < b for a, b in zip(peaks, peaks[1:])), peaks


def test_hit_at_35_percent_velocity_is_clearly_quieter():
    loud = render([(0.1, 10.0)], 0.4, params=QUIET)
    soft = render([(0.1, 3.5)], 0.4, params=QUIET)
    ratio = peak(soft) / peak(loud)
    assert ratio == pytest.approx(0.35 ** AcousticParams().exponent, rel=1e-3)
    assert 20 * np.log10(ratio) < -6.0  # dB


def test_hit_inputs_accepted_in_three_forms():
    as_hits = render([Hit(0.1, "right", 5.0)], 0.3, params=QUIET)
    as_pairs = render([(0.1, 5.0)], 0.3, params=QUIET)
    as_array = render(np.array([[0.1, 5.0]]), 0.3, params=QUIET)
    np.testing.assert_array_equal(as_hits, as_pairs)
    np.testing.assert_array_equal(as_hits, as_array)


def test_hit_before_the_window_contributes_its_tail():
    x = render([(-0.02, 10.0)], 0.3, params=QUIET, t_start=0.0)
    assert peak(x[:100]) > 0.01
    assert abs(x[0]) < peak(render([(0.0, 10.0)], 0.3, params=replace(QUIET, latency=0.0)))


def test_head_tone_and_motor_hum_are_where_they_should_be():
    sr = 44100
    hum_only = render([], 1.0, sr=sr, params=AcousticParams(noise_level=0.0))
    spec = np.abs(np.fft.rfft(hum_only))
    freqs = np.fft.rfftfreq(hum_only.size, 1 / sr)
    assert abs(freqs[np.argmax(spec)] - AcousticParams().hum_freq) < 2.0
    tone = hit_templates(AcousticParams(), sr)[0]
    spec = np.abs(np.fft.rfft(tone * np.hanning(tone.size)))
    freqs = np.fft.rfftfreq(tone.size, 1 / sr)
    low = (freqs > 50) & (freqs < 1000)
    assert 180.0 <= freqs[low][np.argmax(spec[low])] <= 250.0


def test_templates_start_sharp_and_decay():
    sr = 44100
    for tmpl in hit_templates(AcousticParams(), sr):
        assert abs(tmpl[0]) > 0.5 * peak(tmpl)
        tail = tmpl[int(0.2 * sr):]
        assert peak(tail) < 0.05 * peak(tmpl)


def test_bad_values_raise_sim_error():
    with pytest.raises(SimError):
        render([], -1.0)
    with pytest.raises(SimError):
        render([], 1.0, params=AcousticParams(gain=0.0))
    with pytest.raises(SimError):
        render([], 1.0, sr=8000, params=AcousticParams(snare_band=(1000.0, 5000.0)))
