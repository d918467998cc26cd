"""Latent space: action in [-1, 1]^4 <-> f and A per arm, and plan_from_action."""

from __future__ import annotations

import numpy as np
import pytest

from zrob_imrl import TrajectoryError, load_midi, plan_from_action
from zrob_imrl.latent import action_dim, action_to_params, params_to_action


def test_action_maps_onto_the_exploration_range(cfg):
    assert action_dim(cfg) == 4
    lo = action_to_params([-1, -1, -1, -1], cfg)
    hi = action_to_params([1, 1, 1, 1], cfg)
    for arm in cfg.arms:
        assert (lo[arm.name].f, lo[arm.name].A) == pytest.approx((arm.f_range[0], arm.A_range[0]))
        assert (hi[arm.name].f, hi[arm.name].A) == pytest.approx((arm.f_range[1], arm.A_range[1]))
    a = np.array([0.3, -0.2, 0.9, -0.7])
    np.testing.assert_allclose(params_to_action(action_to_params(a, cfg), cfg), a)
    # arm-major order: (f, A) of the right arm, then of the left
    p = action_to_params([1, -1, -1, 1], cfg)
    assert p["right"].f == cfg.arms[0].f_range[1] and p["left"].A == cfg.arms[1].A_range[1]


@pytest.mark.parametrize("action, match", [
    ([0, 0, 0], "4 values"), ([0, 0, 0, 1.5], r"\[-1, 1\]"), ([0, 0, float("nan"), 0], "finite"),
])
def test_bad_actions(cfg, action, match):
    with pytest.raises(TrajectoryError, match=match):
        action_to_params(action, cfg)


def test_plan_from_action_one_stroke_per_note(root, cfg):
    pattern = load_midi(root / "midi" / "straight_eighths.mid", cfg)
    plan = plan_from_action(pattern, [0.5, 0.0, -0.5, 1.0], cfg)
    assert len(plan.strokes) == len(pattern.notes)
    assert [(s.arm, s.time) for s in plan.strokes] == [(n.arm, n.time) for n in pattern.notes]
    params = action_to_params([0.5, 0.0, -0.5, 1.0], cfg)
    for s in plan.strokes:
        assert s.f == params[s.arm].f and s.A == params[s.arm].A and s.B == cfg.arm(s.arm).B
    t = np.linspace(plan.start, plan.end, 20001)
    for arm in cfg.arm_names:
        angle, _, _ = plan.evaluate(arm, t)
        for s in plan.arm_strokes(arm):
            near = np.abs(t - s.time) < 1e-3
            assert angle[near].min() == pytest.approx(s.B - s.A, abs=1e-4)
