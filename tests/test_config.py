"""Config: defaults, YAML files, --set overrides and the errors that name the key."""

from __future__ import annotations

import math

import pytest
import yaml

from zrob_imrl import ConfigError, load_config
from zrob_imrl.config import Config, config_from_dict, save_config, to_dict


def test_defaults_follow_the_paper(cfg):
    assert (cfg.train.episodes, cfg.train.steps) == (200, 25)
    a = cfg.agent
    assert (a.actor_lr, a.critic_lr, a.tau, a.gamma, a.sigma) == (0.001, 0.002, 0.005, 0.99, 0.05)
    assert cfg.curiosity.lr == 0.0001
    assert a.actor_hidden == [150, 100] and a.critic_state_hidden == [20, 20]
    assert a.critic_action_hidden == [20]
    assert cfg.rig == "sim" and cfg.arm_names == ["right", "left"]


def test_shipped_default_yaml_equals_the_dataclass_defaults(root):
    shipped = yaml.safe_load((root / "configs" / "default.yaml").read_text())
    assert config_from_dict(shipped) == Config()
    # and it spells out every key, at every level (no silent defaults hidden in code only)
    def keys(d, prefix=""):
        if isinstance(d, dict):
            return {k for name, v in d.items() for k in {f"{prefix}{name}"} | keys(v, f"{prefix}{name}.")}
        if isinstance(d, list):
            return {k for i, v in enumerate(d) for k in keys(v, f"{prefix}{i}.")}
        return set()

    assert keys(shipped) == keys(to_dict(Config()))


def test_yaml_file_and_overrides(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("train:\n  episodes: 7\narms:\n  - name: left\n    B: pi/12\n")
    cfg = load_config(f, ["train.steps=3", "arms.right.f_range=[6, 9]", "agent.actor_hidden=[64, 64]"])
    assert (cfg.train.episodes, cfg.train.steps) == (7, 3)
    assert cfg.arm("right").f_range == [6.0, 9.0]
    assert cfg.arm("left").B == pytest.approx(math.pi / 12)
    assert cfg.agent.actor_hidden == [64, 64]


def test_round_trip_through_saved_yaml(tmp_path):
    cfg = load_config(overrides=["seed=5", "reward.kind=paper"])
    save_config(cfg, tmp_path / "r.yaml")
    assert load_config(tmp_path / "r.yaml") == cfg


@pytest.mark.parametrize("override, message", [
    ("train.episode=3", "unknown config key 'train.episode'; did you mean 'train.episodes'?"),
    ("trian.episodes=3", "did you mean 'train'?"),
    ("pattern.window=50", "pattern.window = 50.0 is outside [0.1, 30] s"),
    ("arms.0.A_range=[0.1, 0.5]", "arms.0.A_range = 0.1 is outside [0.392699, 0.785398] rad"),
    ("train.episodes=0", "train.episodes = 0 is outside [1, 1e+06]"),
    ("agent.batch_size=many", "agent.batch_size must be an integer"),
    ("rig=simm", "rig = 'simm' is not one of sim, can, serial, standin; did you mean 'sim'?"),
    ("train.intrinsic=maybe", "train.intrinsic must be true or false"),
    ("arms.middle.B=0.1", "no entry 'middle'"),
    ("pattern.note_map={38: center}", "pattern.note_map.38 = 'center' is not an arm"),
    ("arms.0.f_range=[9, 6]", "low <= high"),
    ("noequals", "must look like dotted.key=value"),
])
def test_errors_name_the_key(override, message):
    with pytest.raises(ConfigError) as err:
        load_config(overrides=[override])
    assert message in str(err.value)
    assert "\n" not in str(err.value)


def test_bad_files(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("train: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(bad)
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="mapping"):
        load_config(bad)


# --------------------------------------------- hardware limits against the exploration range


@pytest.mark.parametrize("rig", ["can", "serial"])
@pytest.mark.parametrize("sets, message", [
    (["robot.min_angle=-0.3"], r"arms\[0\] \(right\): its lowest stroke angle B - A_range\[1\] = 0.2618 - 0.7854 "
                               r"= -0.5236 rad is below robot.min_angle = -0.3 rad; the largest A that fits is 0.5618 rad"),
    (["robot.max_angle=0.9"], r"hold angle B \+ A_range\[1\] = 1.0472 rad is above robot.max_angle = 0.9 rad; "
                              r"the largest A that fits is 0.6382 rad"),
    (["robot.max_velocity=40"], r"fastest stroke 2 pi f_range\[1\] A_range\[1\] = 54.28 rad/s exceeds "
                                r"robot.max_velocity = 40 rad/s; at f = 11 Hz the largest A that fits is 0.5787 rad"),
])
def test_hardware_limits_must_hold_every_plan_of_the_exploration_range(rig, sets, message):
    with pytest.raises(ConfigError, match=message):
        load_config(None, [f"rig={rig}", *sets])
    load_config(None, ["rig=sim", *sets])                     # the simulated rig has no such limits
    if sets == ["robot.min_angle=-0.3"]:                      # narrowing A to what fits loads
        load_config(None, [f"rig={rig}", *sets, "arms.right.A_range=[pi/8, 0.56]", "arms.left.A_range=[pi/8, 0.56]"])


@pytest.mark.parametrize("name", ["zrob_can.yaml", "zrob_serial.yaml"])
def test_shipped_hardware_configs_fit_the_exploration_range(root, name):
    cfg = load_config(root / "configs" / name)
    for arm in cfg.arms:
        assert arm.B - arm.A_range[1] >= cfg.robot.min_angle
        assert 2 * math.pi * arm.f_range[1] * arm.A_range[1] <= cfg.robot.max_velocity
