"""The simulated rig: deterministic takes, realism switches, alignment to pattern time."""

from __future__ import annotations

import numpy as np
import pytest

from zrob_imrl import load_config, load_midi, plan_from_action
from zrob_imrl.audio.onsets import detect_onsets
from zrob_imrl.errors import NotAvailableError
from zrob_imrl.rig import SimRig, make_rig


@pytest.fixture
def plan(root, cfg):
    return plan_from_action(load_midi(root / "midi" / "straight_eighths.mid", cfg), [0.0, -0.5, 0.0, 0.5], cfg)


def test_make_rig_default_is_the_simulated_pair(cfg):
    assert isinstance(make_rig(cfg), SimRig)
    with pytest.raises(NotAvailableError, match="hardware drivers"):
        make_rig(load_config(overrides=["rig=can"]))


def test_take_covers_the_window_from_the_pre_roll(cfg, plan):
    take = SimRig(cfg).perform(plan)
    assert take.sr == cfg.audio.sr and take.audio.dtype == np.float32
    assert take.duration == pytest.approx(cfg.audio.pre_roll + cfg.pattern.window, abs=1e-4)
    assert take.t0 == pytest.approx(-cfg.audio.pre_roll - cfg.audio.latency)
    assert not take.bad and len(take.hits) >= len(plan.strokes)


def test_same_seed_same_takes_and_resume_at_a_take(cfg, plan):
    a, b = SimRig(cfg, seed=3), SimRig(cfg, seed=3)
    first = [a.perform(plan).audio for _ in range(3)]
    second = [b.perform(plan).audio for _ in range(3)]
    for x, y in zip(first, second):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(first[0], first[1])  # each take has its own noise
    resumed = SimRig(cfg, seed=3)
    resumed.takes = 2
    np.testing.assert_array_equal(resumed.perform(plan).audio, first[2])
    assert not np.array_equal(SimRig(cfg, seed=4).perform(plan).audio, first[0])


def test_realism_switches(plan):
    plain = SimRig(load_config())
    h0 = [h.time for h in plain.perform(plan).hits]
    h1 = [h.time for h in plain.perform(plan).hits]
    assert h0 == h1  # without realism the arms repeat themselves exactly
    jit = SimRig(load_config(overrides=["sim.jitter=0.003"]))
    hj = [[h.time for h in jit.perform(plan).hits] for _ in range(2)]
    assert hj[0] != hj[1]
    firsts = np.array([hj[0][0], hj[1][0]])
    assert np.all(np.abs(firsts - h0[0]) < 0.015)
    noisy = SimRig(load_config(overrides=["sim.param_noise=0.05"]))
    hn = [[(h.arm, round(h.time, 5)) for h in noisy.perform(plan).hits] for _ in range(2)]
    assert hn[0] != hn[1]


def test_onsets_land_on_the_hits_in_pattern_time(cfg, plan):
    take = SimRig(cfg).perform(plan)
    onsets = detect_onsets(take.audio, take.sr, cfg).shifted(take.t0)
    primary = []
    for arm in cfg.arm_names:  # the first hit of each stroke
        times = sorted(h.time for h in take.hits if h.arm == arm)
        primary += [t for i, t in enumerate(times) if i == 0 or t - times[i - 1] > 0.05]
    for t in primary:
        assert np.min(np.abs(onsets.times - t)) < 0.002, t
