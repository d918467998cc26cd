"""Extrinsic rewards: Eq. 6 as written, the matched default, and their edge cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from zrob_imrl import load_config
from zrob_imrl.audio.onsets import Onsets
from zrob_imrl.reward import extrinsic_reward, match_onsets, paper_reward
from zrob_imrl.score import Note, Pattern


def pattern(times, velocities=None):
    velocities = velocities or [100] * len(times)
    return Pattern(1.0, tuple(Note(t, v, "right" if i % 2 == 0 else "left")
                              for i, (t, v) in enumerate(zip(times, velocities))))


def onsets(times, strengths=None):
    return Onsets(np.array(times, float), np.array(strengths or [1.0] * len(times), float))


P = pattern([0.0, 0.25, 0.5, 0.75])


def test_eq6_is_minus_squared_distance_to_nearest_note():
    o = onsets([0.01, 0.24, 0.30, 0.75])
    expected = -(0.01 ** 2 + 0.01 ** 2 + 0.05 ** 2 + 0.0)
    assert paper_reward(o, P) == pytest.approx(expected)


def test_eq6_scores_silence_as_perfect_and_matched_does_not(cfg):
    silent = onsets([])
    assert paper_reward(silent, P) == 0.0
    assert extrinsic_reward(silent, P, load_config(overrides=["reward.kind=paper"])) == 0.0
    assert extrinsic_reward(silent, P, cfg) == pytest.approx(-1.0)
    perfect = onsets([0.0, 0.25, 0.5, 0.75])
    assert extrinsic_reward(perfect, P, cfg) == pytest.approx(0.0)


def test_matched_penalises_timing_missed_extra_and_loudness(cfg):
    w = cfg.reward.window
    r_late = extrinsic_reward(onsets([0.0, 0.25, 0.5, 0.76]), P, cfg)
    assert r_late == pytest.approx(-((0.01 / w) ** 2) / 4)
    r_missed = extrinsic_reward(onsets([0.0, 0.25, 0.5]), P, cfg)
    assert r_missed == pytest.approx(-1 / 4)
    # a rebound 40 ms after a note costs (0.04 / w)^2, one far from every note costs 1
    r_rebound = extrinsic_reward(onsets([0.0, 0.04, 0.25, 0.5, 0.75]), P, cfg)
    assert r_rebound == pytest.approx(-((0.04 / w) ** 2) / 4)
    r_far = extrinsic_reward(onsets([0.0, 0.125, 0.25, 0.5, 0.75]), P, cfg)
    assert r_far == pytest.approx(-1 / 4)
    loud = pattern([0.0, 0.5], [127, 64])
    right = extrinsic_reward(onsets([0.0, 0.5], [1.0, 0.5]), loud, cfg)
    wrong = extrinsic_reward(onsets([0.0, 0.5], [0.5, 1.0]), loud, cfg)
    assert right == pytest.approx(-cfg.reward.velocity_weight * (0.5 - 64 / 127) ** 2 / 2)
    assert wrong < right


def test_matching_is_one_to_one():
    m = match_onsets(onsets([0.001, 0.002, 0.26]), P, 0.05)
    assert m.pairs == ((0, 0), (1, 2))
    assert m.extra == (1,) and m.missed == 2
    assert m.errors[0] == pytest.approx(0.001) and math.isnan(m.errors[2])
    assert m.timing_error_ms == pytest.approx(5.5)


@pytest.mark.parametrize("kind", ["paper", "matched"])
@pytest.mark.parametrize("o, p", [
    (onsets([]), pattern([])), (onsets([0.3]), pattern([])), (onsets([]), pattern([0.5])),
    (onsets([0.5]), pattern([0.5])), (onsets([0.2, 0.9]), pattern([0.5])),
    (onsets([0.5], [0.0]), pattern([0.5])),
])
def test_never_nan_or_infinite(kind, o, p):
    r = extrinsic_reward(o, p, load_config(overrides=[f"reward.kind={kind}"]))
    assert math.isfinite(r) and r <= 0.0
