"""zrob-imrl: train ZRob drumming robots with intrinsically motivated RL.

The notebook surface (names kept stable, see ``DESIGN.md``)::

    import zrob_imrl as z
    cfg = z.load_config()
    pattern = z.load_midi("midi/straight_eighths.mid", cfg)
    plan = z.plan_from_action(pattern, [0, 0, 0, 0], cfg)

Importing the package needs no sound card, serial port or PortAudio: hardware
libraries are imported where they are used.
"""

from __future__ import annotations

__version__ = "0.1.0"

from .config import Config, load_config, save_config  # noqa: E402
from .errors import (  # noqa: E402
    AudioError, ConfigError, DriverError, MidiError, SimError, TrajectoryError, ZRobError,
)
from .latent import action_to_params, params_to_action, plan_from_action, plan_from_params  # noqa: E402
from .score import Note, Pattern, load_midi  # noqa: E402
from .trajectory import Plan, Stroke, roll, single_stroke  # noqa: E402

__all__ = [
    "__version__", "Config", "load_config", "save_config", "load_midi", "Pattern", "Note",
    "Plan", "Stroke", "single_stroke", "roll", "plan_from_action", "plan_from_params",
    "action_to_params", "params_to_action", "ZRobError", "ConfigError", "MidiError",
    "TrajectoryError", "SimError", "AudioError", "DriverError",
]
