"""``DrumEnv``: the learning problem as a gymnasium environment (``ZRobDrum-v0``).

One step is one take: action in [-1, 1]^D -> ``plan_from_action`` -> ``rig.perform`` ->
``detect_onsets`` -> observation (the onset feature vector, K bins over the pattern
window) and the extrinsic reward.  ``reset`` returns the zero vector (s_0 in the paper)
and the episode is truncated after ``train.steps`` takes.  A bad take (lost audio, a
rig fault) is performed again, up to ``max_retakes`` times, and never learned from.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from .audio.features import n_bins, onset_vector
from .audio.onsets import Onsets, detect_onsets
from .config import Config, load_config
from .errors import ZRobError
from .latent import action_dim, action_to_params, plan_from_action
from .reward import Match, extrinsic_reward, match_onsets
from .rig import Take, make_rig
from .score import Pattern, load_midi
from .trajectory import Plan


class BadTakeError(ZRobError):
    """Every attempt at a take came back bad (audio overflow or a rig fault)."""


@dataclass(frozen=True)
class StepResult:
    """What one take gave: onsets in pattern time, their match to the notes, the reward."""

    onsets: Onsets
    match: Match
    r_ext: float
    take: Take
    action: np.ndarray  # the action played, clipped to [-1, 1]
    plan: Plan | None = None  # what the arms were commanded
    retakes: int = 0          # bad takes performed again before this one


class DrumEnv(gym.Env):
    """The arms play ``pattern`` once per step with the action's stroke parameters."""

    metadata = {"render_modes": []}

    def __init__(self, cfg: Config | None = None, midi: str | Path | None = None,
                 pattern: Pattern | None = None, rig: Any = None, max_retakes: int = 3) -> None:
        self.cfg = cfg or load_config()
        if pattern is None:
            if midi is None:
                raise ZRobError("DrumEnv needs a MIDI file (midi=...) or a pattern")
            pattern = load_midi(midi, self.cfg)
        self.pattern = pattern
        self.rig = rig if rig is not None else make_rig(self.cfg)
        self.max_retakes = int(max_retakes)
        k, d = n_bins(self.cfg), action_dim(self.cfg)
        self.observation_space = gym.spaces.Box(0.0, np.inf, shape=(k,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(d,), dtype=np.float32)
        self.max_steps = self.cfg.train.steps
        self.t = 0
        self.last: StepResult | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(self.observation_space.shape, np.float32), {}

    def _perform(self, action: np.ndarray) -> tuple[Take, Plan, int]:
        plan = plan_from_action(self.pattern, action, self.cfg)
        for retakes in range(self.max_retakes + 1):
            take = self.rig.perform(plan)
            if not take.bad:
                return take, plan, retakes
        raise BadTakeError(f"{self.max_retakes + 1} takes in a row came back bad "
                           "(lost audio or a rig fault); check the audio device and the rig")

    def evaluate(self, action) -> StepResult:
        """Perform one take with ``action`` and score it, without advancing the episode."""
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1.0, 1.0)
        take, plan, retakes = self._perform(a)
        onsets = detect_onsets(take.audio, take.sr, self.cfg).shifted(take.t0)
        match = match_onsets(onsets, self.pattern, self.cfg.reward.window)
        r_ext = extrinsic_reward(onsets, self.pattern, self.cfg, match)
        return StepResult(onsets, match, r_ext, take, a, plan, retakes)

    def step(self, action):
        res = self.evaluate(action)
        self.last = res
        self.t += 1
        obs = onset_vector(res.onsets, self.cfg)
        params = action_to_params(res.action, self.cfg)
        info = {
            "onsets": res.onsets,
            "errors": res.match.errors,
            "timing_error_ms": res.match.timing_error_ms,
            "extra": len(res.match.extra),
            "missed": res.match.missed,
            "params": {arm: {"f": p.f, "A": p.A} for arm, p in params.items()},
            "take": res.take,
            "plan": res.plan,
            "retakes": res.retakes,
        }
        return obs, float(res.r_ext), False, self.t >= self.max_steps, info

    def close(self) -> None:
        close = getattr(self.rig, "close", None)
        if close is not None:
            close()

