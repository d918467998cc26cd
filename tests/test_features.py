"""The onset feature vector (RL state)."""

from __future__ import annotations

import numpy as np
import pytest

from zrob_imrl import load_config
from zrob_imrl.audio.features import n_bins, onset_vector, vector_to_onsets
from zrob_imrl.audio.onsets import Onsets


def test_bins_hold_the_strongest_onset(cfg):
    assert n_bins(cfg) == 75  # 1.5 s window, 20 ms bins
    o = Onsets(np.array([-0.01, 0.0, 0.005, 0.019, 0.05, 1.49, 1.5, 2.0]),
               np.array([9.0, 0.2, 0.7, 0.1, 0.3, 0.4, 9.0, 9.0]))
    v = onset_vector(o, cfg)
    assert v.shape == (75,) and v.dtype == np.float32
    assert v[0] == pytest.approx(0.7) and v[2] == pytest.approx(0.3) and v[74] == pytest.approx(0.4)
    assert np.count_nonzero(v) == 3  # outside [0, window) dropped


def test_bin_width_from_config_and_inverse():
    cfg = load_config(overrides=["audio.bin=0.01", "pattern.window=1.0"])
    v = onset_vector(Onsets(np.array([0.123]), np.array([0.5])), cfg)
    assert len(v) == 100 and np.argmax(v) == 12
    back = vector_to_onsets(v, cfg)
    assert back.times == pytest.approx([0.125]) and back.strengths == pytest.approx([0.5])
    assert not onset_vector(Onsets(np.zeros(0), np.zeros(0)), cfg).any()
