"""zrob-imrl: train ZRob drumming robots with intrinsically motivated RL.

The notebook surface (names kept stable, see ``docs/design.md``)::

    import zrob_imrl as z
    cfg = z.load_config()
    pattern = z.load_midi("midi/straight_eighths.mid", cfg)
    plan = z.plan_from_action(pattern, [0, 0, 0, 0], cfg)
    take = z.make_rig(cfg).perform(plan)          # the simulated pair unless the config names hardware
    onsets = z.detect_onsets(take.audio, take.sr).shifted(take.t0)   # pattern time
    r = z.extrinsic_reward(onsets, pattern, cfg)
    run = z.train(midi="midi/straight_eighths.mid", intrinsic=True, episodes=20, steps=25, seed=0)

``gymnasium.make("ZRobDrum-v0", midi=...)`` works once the package is imported.
Importing the package needs no sound card, serial port or PortAudio, and loads
no torch: hardware libraries and the learning code are imported where they are used.
"""

from __future__ import annotations

__version__ = "0.1.0"

from .config import Config, load_config, save_config  # noqa: E402
from .errors import (  # noqa: E402
    AudioError, ConfigError, DriverError, MidiError, MidiWarning, SimError, TrajectoryError, ZRobError,
    ZRobWarning,
)
from .audio.features import onset_vector  # noqa: E402
from .audio.onsets import Onsets, detect_onsets  # noqa: E402
from .latent import (  # noqa: E402
    StrokeParams, action_to_params, params_to_action, plan_from_action, plan_from_params,
)
from .reward import extrinsic_reward, match_onsets  # noqa: E402
from .rig import SimRig, Take, make_rig  # noqa: E402
from .score import Note, Pattern, load_midi  # noqa: E402
from .trajectory import Plan, Stroke, roll, single_stroke  # noqa: E402

__all__ = [
    "__version__", "Config", "load_config", "save_config", "load_midi", "Pattern", "Note",
    "Plan", "Stroke", "StrokeParams", "single_stroke", "roll", "plan_from_action", "plan_from_params",
    "action_to_params", "params_to_action", "make_rig", "SimRig", "Take", "detect_onsets",
    "Onsets", "onset_vector", "extrinsic_reward", "match_onsets", "ZRobError", "ConfigError", "MidiError",
    "TrajectoryError", "SimError", "AudioError", "DriverError", "ZRobWarning", "MidiWarning", "train",
]


def _register_env() -> None:
    """``ZRobDrum-v0`` in gymnasium's registry; the environment itself loads on ``make``."""
    import gymnasium

    if "ZRobDrum-v0" not in gymnasium.registry:
        gymnasium.register(id="ZRobDrum-v0", entry_point="zrob_imrl.env:DrumEnv")


_register_env()


def __getattr__(name: str):
    """``z.train``: Algorithm 1 (:func:`zrob_imrl.train.train`), loaded with torch on first use."""
    if name == "train":
        import importlib

        return importlib.import_module(".train", __name__)  # a callable module: z.train(...)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
