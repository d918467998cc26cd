"""Run the DDPG agent on a standard gymnasium task (a check against known results)."""

from __future__ import annotations

from typing import Any, Callable

import gymnasium as gym
import numpy as np

from ..config import AgentConfig
from .ddpg import DDPG


def train_on_gym(env_id: str, steps: int, seed: int = 0, config: AgentConfig | None = None, *,
                 agent: DDPG | None = None, env_kwargs: dict[str, Any] | None = None,
                 agent_kwargs: dict[str, Any] | None = None,
                 callback: Callable[[int, dict[str, float]], None] | None = None) -> list[float]:
    """Train for ``steps`` environment steps; the returns of the finished episodes.

    One environment step = ``act`` (explore) -> ``env.step`` -> ``store`` (``terminated``
    only; a time-limit truncation bootstraps) -> ``update``. The environment is reset with
    ``seed`` once (its action space too), and the noise at every episode start. Pass
    ``agent`` to train an existing agent (e.g. to evaluate it afterwards); otherwise one
    is made from ``config``, ``seed`` and ``agent_kwargs``. ``callback(step, losses)`` is
    called after every update.
    """
    env = gym.make(env_id, **(env_kwargs or {}))
    try:
        if agent is None:
            agent = DDPG.for_spaces(env.observation_space, env.action_space, config, seed, **(agent_kwargs or {}))
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(seed)
        obs = np.asarray(obs, np.float32).reshape(-1)
        agent.reset_noise()
        returns: list[float] = []
        ep_return = 0.0
        for t in range(int(steps)):
            action = agent.act(obs)
            next_obs, reward, terminated, truncated, _ = env.step(action.reshape(env.action_space.shape))
            next_obs = np.asarray(next_obs, np.float32).reshape(-1)
            agent.store(obs, action, float(reward), next_obs, bool(terminated))
            losses = agent.update()
            if callback is not None:
                callback(t, losses)
            ep_return += float(reward)
            obs = next_obs
            if terminated or truncated:
                returns.append(ep_return)
                ep_return = 0.0
                obs, _ = env.reset()
                obs = np.asarray(obs, np.float32).reshape(-1)
                agent.reset_noise()
        return returns
    finally:
        env.close()


def evaluate(agent: DDPG, env_id: str, episodes: int = 10, seed: int = 0,
             env_kwargs: dict[str, Any] | None = None) -> list[float]:
    """Returns of ``episodes`` episodes with the deterministic policy (no noise, no learning)."""
    env = gym.make(env_id, **(env_kwargs or {}))
    try:
        returns = []
        for i in range(int(episodes)):
            obs, _ = env.reset(seed=seed + i)
            done, total = False, 0.0
            while not done:
                a = agent.act(np.asarray(obs, np.float32).reshape(-1), explore=False)
                obs, r, terminated, truncated, _ = env.step(a.reshape(env.action_space.shape))
                total += float(r)
                done = terminated or truncated
            returns.append(total)
        return returns
    finally:
        env.close()


__all__ = ["train_on_gym", "evaluate"]
