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


def plain_render(hits, duration, sr, params, seed, t_start):
    """The microphone signal as numpy computes it, pass by pass: zeros, plus the normals times
    the noise level, plus the hum, plus the hits, clipped (what ``render`` did before its noise
    and hum were one compiled pass)."""
    from zrob_imrl.sim import acoustics

    n = int(round(duration * sr))
    rng = np.random.default_rng(seed)
    out = np.zeros(n, dtype=np.float32)
    if params.noise_level > 0:
        out += rng.standard_normal(n, dtype=np.float32) * np.float32(params.noise_level)
    if params.hum_level > 0 and params.hum_harmonics > 0:
        offset = int(rng.integers(sr))
        buf = acoustics._hum_buffer(params, sr)
        out += buf[offset:offset + n] if offset + n <= buf.size else acoustics._hum(params, sr, offset, n)
    times, vels = acoustics._hit_arrays(hits)
    if times.size:
        acoustics._add_hits(out, times, vels, sr, params, rng, t_start)
    np.clip(out, -1.0, 1.0, out=out)
    return out


@pytest.mark.parametrize("params", [AcousticParams(), AcousticParams(noise_level=0.0),
                                    AcousticParams(hum_level=0.0), QUIET, AcousticParams(noise_level=0.3)],
                         ids=["default", "hum only", "noise only", "quiet", "loud noise, clipped"])
def test_render_is_the_plain_numpy_signal_bit_for_bit(params):
    hits = [(0.05, 4.0), (0.3, 9.0), (0.34, 2.5), (0.9, 14.0)]
    for seed, duration, sr, t_start in ((0, 1.8, 44100, -0.3), (7, 4.7, 44100, 0.0), (3, 0.5, 48000, 0.1),
                                        (11, 0.0, 44100, 0.0)):
        # 4.7 s runs past the hum's 4 s buffer at most offsets: the hum computed for the take
        a = render(hits, duration, sr=sr, params=params, seed=seed, t_start=t_start)
        b = plain_render(hits, duration, sr, params, seed, t_start)
        assert a.dtype == np.float32 and a.tobytes() == b.tobytes(), (seed, duration, sr)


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


# ------------------------------------------- the band-pass filter without scipy.signal


@pytest.mark.parametrize("order", [1, 2, 3, 4])
def test_the_bandpass_design_is_scipys_butter_bit_for_bit(order):
    """sim.bandpass against scipy.signal.butter(..., btype="bandpass", output="sos") over
    bands from the wires' default to narrow, wide and near-Nyquist ones, at several rates."""
    from scipy.signal import butter

    from zrob_imrl.sim.bandpass import butter_bandpass_sos

    rng = np.random.default_rng(order)
    bands = [(1500.0, 9000.0), (1000.0, 12000.0), (200.0, 400.0), (3000.0, 3100.0), (20.0, 21000.0)]
    bands += [tuple(sorted(rng.uniform(30.0, 10000.0, 2))) for _ in range(12)]
    for sr in (16000, 22050, 44100, 48000, 96000):
        for band in bands:
            if band[1] >= sr / 2:
                continue
            ref = butter(order, band, btype="bandpass", fs=sr, output="sos")
            ours = butter_bandpass_sos(order, band, sr)
            assert ours.dtype == ref.dtype and ours.shape == ref.shape
            assert ours.tobytes() == ref.tobytes(), (order, band, sr, ours - ref)


def test_the_bandpass_filter_is_scipys_sosfilt_bit_for_bit():
    from scipy.signal import butter, sosfilt as scipy_sosfilt

    from zrob_imrl.sim.bandpass import sosfilt

    rng = np.random.default_rng(0)
    for order, band, sr in ((2, (1500.0, 9000.0), 44100), (3, (200.0, 400.0), 48000), (1, (50.0, 9000.0), 22050)):
        sos = butter(order, band, btype="bandpass", fs=sr, output="sos")
        for x in (rng.standard_normal(8820), rng.standard_normal(17).astype(np.float32), np.zeros(5), np.ones(3)):
            ref = scipy_sosfilt(sos, x)
            ours = sosfilt(sos, x)
            assert ours.dtype == ref.dtype == np.float64 and ours.tobytes() == ref.tobytes()


def test_the_hit_templates_are_those_scipy_signal_makes(monkeypatch):
    """The templates built with sim.bandpass against the same code with scipy.signal's
    butter and sosfilt put in (every sample, every variant), and rendering loads no
    scipy.signal."""
    import subprocess
    import sys

    import scipy.signal

    import zrob_imrl.sim.acoustics as acoustics

    for params, sr in ((AcousticParams(), 44100), (AcousticParams(snare_band=(800.0, 6000.0)), 48000)):
        ours = acoustics.hit_templates.__wrapped__(params, sr)
        with monkeypatch.context() as m:
            m.setattr(acoustics, "butter_bandpass_sos",
                      lambda order, band, fs: scipy.signal.butter(order, band, btype="bandpass", fs=fs, output="sos"))
            m.setattr(acoustics, "sosfilt", scipy.signal.sosfilt)
            ref = acoustics.hit_templates.__wrapped__(params, sr)
        assert ours.tobytes() == ref.tobytes()
    code = ("import sys; from zrob_imrl.sim.acoustics import render; render([(0.1, 5.0)], 0.5); "
            "print('scipy.signal' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
