"""DrumEnv: the gymnasium face of the problem, and what it does with bad takes."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from zrob_imrl import load_config
from zrob_imrl.env import BadTakeError, DrumEnv
from zrob_imrl.rig import SimRig

MIDI = Path(__file__).resolve().parent.parent / "midi" / "triplets.mid"


def test_registered_and_shaped():
    env = gym.make("ZRobDrum-v0", midi=str(MIDI), cfg=load_config(overrides=["train.steps=3"]))
    obs, info = env.reset(seed=0)
    assert obs.shape == (75,) and not obs.any() and env.action_space.shape == (4,)
    for t in range(3):
        obs, r, terminated, truncated, info = env.step(np.zeros(4, np.float32))
        assert env.observation_space.contains(obs)
        assert -10 < r <= 0 and not terminated and truncated == (t == 2)
    assert {"onsets", "errors", "timing_error_ms", "extra", "missed", "params", "take"} <= set(info)
    assert len(info["errors"]) == 6 and obs.max() > 0
    env.close()


class FlakyRig(SimRig):
    """A simulated rig whose first ``bad`` takes come back marked bad (lost audio)."""

    def __init__(self, cfg, bad: int):
        super().__init__(cfg)
        self.bad_left = bad
        self.calls = 0

    def perform(self, plan):
        take = super().perform(plan)
        self.calls += 1
        if self.bad_left > 0:
            self.bad_left -= 1
            take.bad = True
        return take


def test_bad_takes_are_retaken_and_never_scored():
    cfg = load_config()
    good = DrumEnv(cfg, midi=MIDI, rig=SimRig(cfg))
    env = DrumEnv(cfg, midi=MIDI, rig=FlakyRig(cfg, bad=2))
    env.reset()
    obs, r, *_ = env.step(np.zeros(4))
    assert env.rig.calls == 3
    # the take scored is the third one performed: the same strokes as a clean first take
    # (only the microphone noise differs from take to take)
    good.reset()
    obs_good, r_good, *_ = good.step(np.zeros(4))
    np.testing.assert_array_equal(np.nonzero(obs)[0], np.nonzero(obs_good)[0])
    assert r == pytest.approx(r_good, abs=0.02)


def test_a_rig_that_only_gives_bad_takes_raises():
    cfg = load_config()
    env = DrumEnv(cfg, midi=MIDI, rig=FlakyRig(cfg, bad=100), max_retakes=3)
    env.reset()
    with pytest.raises(BadTakeError, match="4 takes in a row came back bad"):
        env.step(np.zeros(4))
    assert env.rig.calls == 4


def test_needs_a_pattern():
    from zrob_imrl.errors import ZRobError

    with pytest.raises(ZRobError, match="needs a MIDI file"):
        DrumEnv(load_config())
