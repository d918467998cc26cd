"""The learning core: hand-written DDPG and the internal model / intrinsic reward.

Importing this package imports torch (``import zrob_imrl`` alone does not)::

    from zrob_imrl.agent import DDPG, Curiosity, train_on_gym
"""

from __future__ import annotations

from .curiosity import Curiosity, InternalModel, IntrinsicStep, RunningStd
from .ddpg import DDPG, OUNoise, ReplayBuffer
from .errors import AgentError, CheckpointError
from .gym import evaluate, train_on_gym
from .nets import Actor, Critic, TwoPathNet
from .state import atomic_write_bytes, load_state, save_state

__all__ = [
    "DDPG", "OUNoise", "ReplayBuffer", "Curiosity", "InternalModel", "IntrinsicStep", "RunningStd",
    "train_on_gym", "evaluate", "Actor", "Critic", "TwoPathNet", "AgentError", "CheckpointError",
    "save_state", "load_state", "atomic_write_bytes",
]
