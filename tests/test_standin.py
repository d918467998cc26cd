"""The stand-in rig heard through a drum's velocity layers (``standin.sound: a.wav,b.wav``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("soundfile")
import soundfile as sf  # noqa: E402

from zrob_imrl import calibrate as C  # noqa: E402
from zrob_imrl.config import load_config  # noqa: E402
from zrob_imrl.errors import NotAvailableError  # noqa: E402
from zrob_imrl.standin import StandinRig, layer_of, sound_files  # noqa: E402

SR = 44100


def test_layers_share_the_speeds_up_to_twice_v_ref():
    assert layer_of([0.0, 6.6, 6.7, 13.4, 19.9, 40.0, -1.0], 3, 10.0).tolist() == [0, 0, 1, 2, 2, 2, 0]
    assert layer_of([3.0, 17.0], 1, 10.0).tolist() == [0, 0]
    assert sound_files(" a.wav , b.flac,") == ["a.wav", "b.flac"] and sound_files("") == []


def _burst(path: Path, freq: float) -> str:
    t = np.arange(int(0.3 * SR)) / SR
    sf.write(path, (np.sin(2 * np.pi * freq * t) * np.exp(-t / 0.05)).astype(np.float32), SR)
    return str(path)


def _high_share(audio: np.ndarray) -> float:
    spec = np.abs(np.fft.rfft(audio.astype(np.float64))) ** 2
    f = np.fft.rfftfreq(len(audio), 1.0 / SR)
    return float(spec[f > 2000].sum() / spec.sum())


def test_soft_strokes_play_the_soft_layer_and_loud_strokes_the_loud_one(tmp_path):
    """Two layers that cannot be mistaken (a 300 Hz and a 5 kHz burst): the calibration's soft
    stroke that lands slowest (under v_ref = 10 m/s) sounds low, the fastest (over 15 m/s)
    high; with the layers swapped the other way round; one file alone plays at every speed."""
    low, high = _burst(tmp_path / "low.wav", 300.0), _burst(tmp_path / "high.wav", 5000.0)
    base = ["rig=standin", "standin.seed=2", "standin.spread=0"]
    cfg = load_config(None, [*base, f"standin.sound={low},{high}"])
    arm = C.stiff_arm(cfg)
    plans = C.onset_calibration_plans(cfg, arm, soft=4, loud=2, seed=0)
    rig = StandinRig(cfg, seed=0)

    def speed(plan):  # the first contact's tip speed, as the hidden rig plays it
        return rig._simulate(plan, rig._hidden.drum)[3].hits[0].velocity

    # a stroke's speed comes from its frequency as much as its amplitude: the slowest and the fastest
    softest, loudest = min(plans, key=speed), max(plans, key=speed)
    assert speed(softest) < 10.0 < 15.0 < speed(loudest)
    for rig_sound, expect_loud_high in (((low, high), True), ((high, low), False)):
        rig = StandinRig(load_config(None, [*base, f"standin.sound={','.join(rig_sound)}"]), seed=0)
        soft_take, loud_take = rig.perform(softest), rig.perform(loudest)
        s, l_ = _high_share(soft_take.audio), _high_share(loud_take.audio)
        if expect_loud_high:
            assert s < 0.1 and l_ > 0.5  # the loud take's bounces play the soft layer
        else:
            assert s > 0.9 and l_ < 0.5
    one = StandinRig(load_config(None, [*base, f"standin.sound={high}"]), seed=0)
    assert _high_share(one.perform(softest).audio) > 0.9 and _high_share(one.perform(loudest).audio) > 0.9


def test_a_layer_that_cannot_be_read_fails_at_construction(tmp_path):
    good = _burst(tmp_path / "good.wav", 300.0)
    with pytest.raises(NotAvailableError, match="missing.wav"):
        StandinRig(load_config(None, ["rig=standin", f"standin.sound={good},{tmp_path / 'missing.wav'}"]), seed=0)
