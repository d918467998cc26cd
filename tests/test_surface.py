"""The notebook surface as docs/design.md and the README write it."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import zrob_imrl as z
from zrob_imrl.errors import SimError, TrajectoryError


def _fresh(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_import_registers_the_env_and_loads_no_torch():
    code = ("import sys, gymnasium, zrob_imrl; print('ZRobDrum-v0' in gymnasium.registry, "
            "'torch' in sys.modules, 'zrob_imrl.env' in sys.modules)")
    assert _fresh(code) == "True False False"


def test_z_train_is_the_train_function_before_and_after_importing_the_module():
    code = ("import zrob_imrl as z; a = callable(z.train); import zrob_imrl.train as m; "
            "from zrob_imrl.train import train, Run; print(a, callable(z.train), z.train is m, m.Run is Run)")
    assert _fresh(code) == "True True True True"


def test_z_train_runs_a_short_run(tmp_path, root):
    run = z.train(midi=root / "midi" / "triplets.mid", episodes=1, steps=2, seed=3, quiet=True,
                  overrides=[f"train.runs_dir={tmp_path}"])
    assert run.info["status"] == "done" and len(run.metrics()) == 2
    assert len(run.info["start_action"]) == 4 and set(run.info["start_params"]) == {"right", "left"}


def test_run_json_records_the_per_seed_start(tmp_path, root):
    starts = []
    for seed in (0, 1):
        run = z.train(midi=root / "midi" / "triplets.mid", episodes=1, steps=1, seed=seed, quiet=True,
                      overrides=[f"train.runs_dir={tmp_path}", "agent.start_offset=0.9"])
        starts.append(run.info["start_action"])
        for arm, p in run.info["start_params"].items():
            lo, hi = run.cfg.arm(arm).f_range
            assert lo <= p["f"] <= hi
    assert np.abs(np.subtract(*starts)).max() > 0.1   # two seeds, two starting points


def test_plan_from_params_takes_stroke_params_pairs_and_dicts(cfg, root):
    pattern = z.load_midi(root / "midi" / "straight_eighths.mid", cfg)
    a = z.plan_from_params(pattern, {"right": z.StrokeParams(8.0, 0.6), "left": z.StrokeParams(7.0, 0.5)}, cfg)
    b = z.plan_from_params(pattern, {"right": (8.0, 0.6), "left": {"f": 7.0, "A": 0.5}}, cfg)
    assert a.strokes == b.strokes
    with pytest.raises(TrajectoryError, match="missing \\['left'\\]"):
        z.plan_from_params(pattern, {"right": (8.0, 0.6)}, cfg)
    with pytest.raises(TrajectoryError, match="stroke parameters must be"):
        z.plan_from_params(pattern, {"right": "fast", "left": (7.0, 0.5)}, cfg)


def test_simulate_takes_the_configs_arms(cfg, root):
    from zrob_imrl.sim import simulate

    pattern = z.load_midi(root / "midi" / "straight_eighths.mid", cfg)
    plan = z.plan_from_action(pattern, [0.5, 0.5, 0.5, 0.5], cfg)
    by_config = simulate(plan, cfg.arms, cfg.drum, cfg.sim)
    by_name = simulate(plan, {a.name: a.physics for a in cfg.arms}, cfg.drum, cfg.sim)
    assert [h.time for h in by_config.hits] == [h.time for h in by_name.hits] and by_config.hits
    np.testing.assert_array_equal(by_config.traces["left"].phi, by_name.traces["left"].phi)
    with pytest.raises(SimError, match="cfg.arms"):
        simulate(plan, [1, 2], cfg.drum, cfg.sim)
