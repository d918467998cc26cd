"""Deep deterministic policy gradient (Lillicrap et al. 2015), hand-written in PyTorch.

One gradient step (:meth:`DDPG._gradient_step`) is the whole algorithm::

    y      = r + gamma * (1 - terminated) * Q'(s', mu'(s'))       # targets, no grad
    L_Q    = mean (Q(s, a) - y)^2                                  # critic step
    L_mu   = -mean Q(s, mu(s))                                     # actor step (critic fixed)
    theta' <- tau * theta + (1 - tau) * theta'                     # both target networks

Conventions:

- The networks act in ``[-1, 1]^act_dim`` (tanh output). With ``action_low``/``action_high``
  (any finite gymnasium ``Box``), :meth:`act` returns actions in the environment's range and
  :meth:`store` takes them in that range; the buffer holds the ``[-1, 1]`` form.
- Exploration noise is added in the ``[-1, 1]`` space, then clipped to it: ``'ou'``
  (Ornstein-Uhlenbeck, :class:`OUNoise`, reset by :meth:`reset_noise`), ``'gaussian'``
  (``sigma * N(0, 1)`` per step) or ``'none'``.
- ``warmup_steps``: while fewer transitions than that were stored, :meth:`act` with
  ``explore=True`` returns uniform random actions, and :meth:`update` does nothing until
  more than ``warmup_steps`` transitions were stored (SB3's ``learning_starts``). With the
  default 0 the first update happens after the first :meth:`store`; batches are drawn
  uniformly *with replacement* from whatever the buffer holds.
- ``start_offset``: with a value x > 0 the actor's output bias is shifted at creation so
  that mu(0) is a per-seed point drawn uniformly from ``[-x, x]^act_dim``
  (:meth:`_offset_start`), so that seeds do not all start in one basin.
- ``terminated`` is a true terminal state (no bootstrap). A time-limit truncation is not:
  store ``terminated=False`` for it (as gymnasium's ``terminated`` flag already does).
- Randomness: the networks are initialised from ``seed`` inside ``torch.random.fork_rng``
  (the global torch RNG is left untouched); everything afterwards (batch indices, noise,
  warm-up actions) comes from one ``numpy.random.Generator`` whose state is checkpointed.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
from typing import Any, Sequence

import numpy as np
import torch
import torch.nn.functional as F

from ..config import AgentConfig
from .adam import adam_step, make_adam, set_grads
from .errors import AgentError, CheckpointError
from .nets import Actor, Critic
from .state import load_state, save_state

NOISES = ("ou", "gaussian", "none")
_KIND = "ddpg"


class OUNoise:
    """Ornstein-Uhlenbeck noise, Euler-Maruyama step of size ``dt``::

        x <- x + theta * (mu - x) * dt + sigma * sqrt(dt) * N(0, 1)

    It starts at ``mu`` and :meth:`reset` puts it back there. The stationary law of this
    discrete (AR(1)) process has mean ``mu`` and variance
    ``sigma^2 * dt / (1 - (1 - theta*dt)^2) = sigma^2 / (theta * (2 - theta*dt))``, which
    tends to the continuous-time ``sigma^2 / (2 theta)`` as ``dt -> 0``. Default ``dt = 1``
    (Lillicrap et al.'s form): with the paper's sigma 0.05 and theta 0.15 the stationary
    std is 0.095 and the correlation time about 1/theta = 6.7 steps, short against an
    episode of 25 steps.
    """

    def __init__(self, dim: int, sigma: float, theta: float, dt: float = 1.0, mu: float = 0.0):
        if not (0.0 < theta * dt < 2.0):
            raise AgentError(f"OU noise needs 0 < theta*dt < 2 to be stationary, got {theta * dt}")
        self.sigma, self.theta, self.dt, self.mu = float(sigma), float(theta), float(dt), float(mu)
        self.x = np.full(dim, self.mu)

    def reset(self) -> None:
        self.x[:] = self.mu

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        self.x += self.theta * (self.mu - self.x) * self.dt + \
            self.sigma * math.sqrt(self.dt) * rng.standard_normal(self.x.shape)
        return self.x.copy()

    @property
    def stationary_variance(self) -> float:
        return self.sigma ** 2 / (self.theta * (2.0 - self.theta * self.dt))


class ReplayBuffer:
    """Preallocated ring buffer: one numpy array per field, with torch views of the same memory.

    :meth:`add` writes through numpy (cheap per step); :meth:`sample` gathers with
    ``index_select`` on the torch views (no copy of the whole buffer, no per-step
    numpy -> torch conversion).
    """

    def __init__(self, capacity: int, obs_dim: int, act_dim: int):
        self.capacity, self.obs_dim, self.act_dim = int(capacity), int(obs_dim), int(act_dim)
        f32 = np.float32
        self.obs = np.zeros((self.capacity, obs_dim), f32)
        self.act = np.zeros((self.capacity, act_dim), f32)
        self.rew = np.zeros(self.capacity, f32)
        self.next_obs = np.zeros((self.capacity, obs_dim), f32)
        self.done = np.zeros(self.capacity, f32)
        self._views = tuple(torch.from_numpy(a) for a in self._arrays)
        self.ptr = 0  # next slot to write
        self.size = 0

    @property
    def _arrays(self) -> tuple[np.ndarray, ...]:
        return (self.obs, self.act, self.rew, self.next_obs, self.done)

    def __len__(self) -> int:
        return self.size

    def add(self, obs: np.ndarray, act: np.ndarray, rew: float, next_obs: np.ndarray, done: float) -> None:
        i = self.ptr
        self.obs[i] = obs
        self.act[i] = act
        self.rew[i] = rew
        self.next_obs[i] = next_obs
        self.done[i] = done
        self.ptr = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, idx: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """``(obs, act, rew, next_obs, done)`` at the int64 indices ``idx``."""
        return tuple(v.index_select(0, idx) for v in self._views)

    def state_dict(self, rows: bool = True) -> dict[str, Any]:
        """Pointer, size and the filled rows; ``rows=False``: without the rows (``external``),
        for a caller that keeps them elsewhere (``agent.replaylog``) and fills them on load."""
        n = self.size
        names = ("obs", "act", "rew", "next_obs", "done")
        meta = {"ptr": self.ptr, "size": n, "capacity": self.capacity}
        if not rows:
            return {**meta, "external": True}
        return {**meta, **{k: torch.from_numpy(a[:n].copy()) for k, a in zip(names, self._arrays)}}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`; an ``external`` one sets pointer and size, the rows stay zero."""
        n, ptr = int(state["size"]), int(state["ptr"])
        if int(state["capacity"]) != self.capacity or not (0 <= n <= self.capacity) or not (0 <= ptr < self.capacity):
            raise CheckpointError("replay buffer in the checkpoint does not match its config")
        if n < self.capacity and ptr != n % self.capacity:
            raise CheckpointError("replay buffer pointer is inconsistent with its size")
        if state.get("external"):
            self.ptr, self.size = ptr, n
            return
        for k, a in zip(("obs", "act", "rew", "next_obs", "done"), self._arrays):
            src = state[k].numpy()
            if src.shape != (n, *a.shape[1:]):
                raise CheckpointError(f"replay buffer field {k!r} has shape {src.shape}, expected {(n, *a.shape[1:])}")
            a[:n] = src
        self.ptr, self.size = ptr, n


def _bounds(low: Any, high: Any, act_dim: int) -> tuple[np.ndarray, np.ndarray] | None:
    if low is None and high is None:
        return None
    if low is None or high is None:
        raise AgentError("give both action_low and action_high, or neither")
    lo = np.broadcast_to(np.asarray(low, np.float64), (act_dim,)).copy()
    hi = np.broadcast_to(np.asarray(high, np.float64), (act_dim,)).copy()
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise AgentError("DDPG needs a bounded action space (finite action_low/action_high)")
    if not np.all(hi > lo):
        raise AgentError(f"action_high must exceed action_low everywhere, got {lo} .. {hi}")
    return lo, hi


_ONE = torch.ones(())  # the engine's seed gradient of a scalar loss
_mse_loss_backward = torch.ops.aten.mse_loss_backward.default


class DDPG:
    """DDPG agent; paper architecture and Table 2 hyper-parameters by default.

    Arguments beyond :class:`~zrob_imrl.config.AgentConfig`:

    - ``critic_merged_hidden``: hidden layers after the critic's two paths are joined
      (default ``[]``: one linear layer maps the joined paths to Q). With
      ``critic_state_hidden=[]``, ``critic_action_hidden=[]`` and ``[400, 300]`` here the
      critic is SB3's ``concat(s, a) -> 400 -> 300 -> 1``.
    - ``ou_dt``: step of the OU process (default 1.0, see :class:`OUNoise`).
    """

    def __init__(self, obs_dim: int, act_dim: int, config: AgentConfig | None = None, seed: int = 0,
                 action_low: Any = None, action_high: Any = None, *,
                 critic_merged_hidden: Sequence[int] = (), ou_dt: float = 1.0):
        cfg = dataclasses.replace(config) if config is not None else AgentConfig()
        if not (isinstance(obs_dim, (int, np.integer)) and obs_dim > 0
                and isinstance(act_dim, (int, np.integer)) and act_dim > 0):
            raise AgentError(f"obs_dim and act_dim must be positive integers, got {obs_dim}, {act_dim}")
        if cfg.noise not in NOISES:
            raise AgentError(f"agent.noise = {cfg.noise!r} is not one of {', '.join(NOISES)}")
        if cfg.batch_size < 1 or cfg.buffer_size < 1 or cfg.gradient_steps < 0 or cfg.warmup_steps < 0:
            raise AgentError("batch_size and buffer_size must be >= 1, gradient_steps and warmup_steps >= 0")
        self.obs_dim, self.act_dim, self.cfg, self.seed = int(obs_dim), int(act_dim), cfg, int(seed)
        self.critic_merged_hidden = [int(h) for h in critic_merged_hidden]
        self.ou_dt = float(ou_dt)
        b = _bounds(action_low, action_high, self.act_dim)
        self.action_low, self.action_high = b if b is not None else (None, None)

        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed)
            self.actor = Actor(self.obs_dim, self.act_dim, cfg.actor_hidden)
            self.critic = Critic(self.obs_dim, self.act_dim, cfg.critic_state_hidden,
                                 cfg.critic_action_hidden, self.critic_merged_hidden)
        if cfg.start_offset > 0.0:
            self._offset_start(cfg.start_offset)
        self.actor_target = copy.deepcopy(self.actor)
        self.critic_target = copy.deepcopy(self.critic)
        for p in (*self.actor_target.parameters(), *self.critic_target.parameters()):
            p.requires_grad_(False)
        self._actor_params = list(self.actor.parameters())
        self._critic_params = list(self.critic.parameters())
        self._online = [*self._actor_params, *self.critic.parameters()]
        self._targets = [*self.actor_target.parameters(), *self.critic_target.parameters()]
        # torch.optim.Adam's state and steps, without importing torch._dynamo (agent.adam)
        self.actor_opt = make_adam(self._actor_params, lr=cfg.actor_lr, fused=True)
        self.critic_opt = make_adam(self.critic.parameters(), lr=cfg.critic_lr, fused=True)

        self.buffer = ReplayBuffer(cfg.buffer_size, self.obs_dim, self.act_dim)
        self.rng = np.random.default_rng(self.seed)
        self.noise = OUNoise(self.act_dim, cfg.sigma, cfg.ou_theta, self.ou_dt)
        self.steps = 0      # transitions stored
        self.n_updates = 0  # gradient steps done

    def _offset_start(self, half_width: float) -> None:
        """Shift the actor's output bias so that mu(0) is a point drawn from the seed.

        A freshly initialised actor gives nearly the same action for every seed (its
        output is small, so mu(s) is near 0 in [-1, 1]^D), and a run rarely leaves the
        basin it starts in.  Drawing mu(0) uniformly from ``[-half_width, half_width]^D``
        spreads the seeds over the action space; only the output bias changes, so the
        networks stay as the paper has them.  The draw uses its own generator, so the
        agent's random stream (noise, batches, warm-up) is the same as without it.
        """
        target = np.random.default_rng((self.seed, 0x57A27)).uniform(-half_width, half_width, self.act_dim)
        with torch.no_grad():
            zero = torch.zeros(1, self.obs_dim)
            pre = torch.atanh(self.actor(zero).clamp(-0.999999, 0.999999))[0].double()
            self.actor.out.bias += (torch.from_numpy(np.arctanh(target)) - pre).float()

    @property
    def start_action(self) -> np.ndarray:
        """The deterministic policy's action for the zero state (``s_0``), environment range."""
        return self.act(np.zeros(self.obs_dim, np.float32), explore=False)

    # ------------------------------------------------------------------ actions

    def scale_action(self, a: np.ndarray) -> np.ndarray:
        """``[-1, 1]`` -> environment range (identity without bounds)."""
        if self.action_low is None:
            return np.asarray(a, np.float32)
        lo, hi = self.action_low, self.action_high
        return (lo + (np.asarray(a, np.float64) + 1.0) * 0.5 * (hi - lo)).astype(np.float32)

    def unscale_action(self, a: np.ndarray) -> np.ndarray:
        """Environment range -> ``[-1, 1]`` (identity without bounds)."""
        if self.action_low is None:
            return np.asarray(a, np.float32)
        lo, hi = self.action_low, self.action_high
        return (2.0 * (np.asarray(a, np.float64) - lo) / (hi - lo) - 1.0).astype(np.float32)

    def _obs(self, obs: Any) -> np.ndarray:
        o = np.asarray(obs, np.float32)
        if o.shape[-1:] != (self.obs_dim,) or o.ndim > 2:
            raise AgentError(f"observation must have shape ({self.obs_dim},) or (n, {self.obs_dim}), got {o.shape}")
        return o

    def act(self, obs: Any, explore: bool = True) -> np.ndarray:
        """The action for ``obs`` in the environment's range (``float32``).

        ``explore=False``: the deterministic policy mu(s) (``obs`` may be a batch).
        ``explore=True``: uniform random during warm-up, else mu(s) + noise, clipped.
        """
        o = self._obs(obs)
        if explore and o.ndim != 1:
            raise AgentError("act(explore=True) takes one observation, not a batch")
        if explore and self.steps < self.cfg.warmup_steps:
            return self.scale_action(self.rng.uniform(-1.0, 1.0, self.act_dim))
        with torch.no_grad():
            a = self.actor(torch.from_numpy(o)).numpy()
        return self.add_noise(a) if explore else self.scale_action(a)

    def add_noise(self, a: np.ndarray) -> np.ndarray:
        """mu(s) (``[-1, 1]``, as the actor gives it) + this step's noise, clipped, in the
        environment's range: :meth:`act`'s last part, also for a group of seeds whose
        actors ran as one batch (:mod:`zrob_imrl.agent.batched`)."""
        if self.cfg.noise != "none":
            if self.cfg.noise == "ou":
                eps = self.noise.sample(self.rng)
            else:
                eps = self.cfg.sigma * self.rng.standard_normal(self.act_dim)
            a = np.clip(a + eps, -1.0, 1.0)
        return self.scale_action(a)

    def reset_noise(self) -> None:
        """Start a new episode's noise (OU back to its mean)."""
        self.noise.reset()

    # ----------------------------------------------------------------- learning

    def store(self, obs: Any, action: Any, reward: float, next_obs: Any, terminated: bool) -> None:
        """Add one transition; ``action`` in the environment's range (as :meth:`act` returns)."""
        o, o2 = self._obs(obs), self._obs(next_obs)
        a = np.asarray(action, np.float32)
        if o.ndim != 1 or o2.ndim != 1 or a.shape != (self.act_dim,):
            raise AgentError(f"store takes one transition: obs ({self.obs_dim},), action ({self.act_dim},)")
        self.buffer.add(o, np.clip(self.unscale_action(a), -1.0, 1.0), float(reward), o2, float(bool(terminated)))
        self.steps += 1

    def td_target(self, rew: torch.Tensor, next_obs: torch.Tensor, done: torch.Tensor) -> torch.Tensor:
        """``y = r + gamma * (1 - done) * Q'(s', mu'(s'))`` with the target networks."""
        with torch.no_grad():
            q_next = self.critic_target(next_obs, self.actor_target(next_obs))
            return rew + self.cfg.gamma * (1.0 - done) * q_next

    def _gradient_step(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        idx = torch.from_numpy(self.rng.integers(0, self.buffer.size, self.cfg.batch_size))
        obs, act, rew, next_obs, done = self.buffer.sample(idx)

        y = self.td_target(rew, next_obs, done)
        # The gradients are autograd's for these losses, bit for bit, computed by the networks'
        # own backward passes (agent/nets.py: the same kernels, without recording a graph)
        with torch.no_grad():
            # critic: minimise (Q(s, a) - y)^2 over the batch
            q, tape = self.critic.taped(obs, act)
            critic_loss = F.mse_loss(q, y)
            grads, _ = self.critic.backward(tape, _mse_loss_backward(_ONE, q, y, 1))   # 1: mean
            set_grads(self._critic_params, grads)
        adam_step(self.critic_opt)        # critic_opt.step(), bit for bit (agent.adam)

        with torch.no_grad():
            # actor: maximise Q(s, mu(s)); gradients only into the actor (dQ/da through the critic)
            a, atape = self.actor.taped(obs)
            q_pi, ctape = self.critic.taped(obs, a)
            actor_loss = -q_pi.mean()
            _, g_a = self.critic.backward(ctape, _ONE.neg().expand(q_pi.shape) / q_pi.numel(),
                                          weights=False, wrt_act=True)
            set_grads(self._actor_params, self.actor.backward(atape, g_a))
        adam_step(self.actor_opt)

        with torch.no_grad():  # theta' <- theta' + tau (theta - theta')
            torch._foreach_lerp_(self._targets, self._online, self.cfg.tau)
        self.n_updates += 1
        return critic_loss, actor_loss, q

    def update(self) -> dict[str, float]:
        """``gradient_steps`` DDPG gradient steps; the last one's losses, ``{}`` if none ran.

        Nothing runs until more than ``warmup_steps`` transitions were stored.
        """
        if self.cfg.gradient_steps == 0 or self.steps <= self.cfg.warmup_steps or self.buffer.size == 0:
            return {}
        for _ in range(self.cfg.gradient_steps):
            critic_loss, actor_loss, q = self._gradient_step()
        return {"critic_loss": critic_loss.item(), "actor_loss": actor_loss.item(), "q": q.detach().mean().item()}

    # -------------------------------------------------------------- checkpoints

    def state_dict(self, buffer: bool = True) -> dict[str, Any]:
        """Everything needed for an exact resume, as plain tensors and builtins.

        ``buffer=False`` leaves the replay buffer's rows out (its pointer and size stay):
        the caller keeps them itself (:class:`~zrob_imrl.agent.replaylog.ReplayLog`).
        """
        def bounds(x: np.ndarray | None) -> list[float] | None:
            return None if x is None else [float(v) for v in x]

        return {
            "obs_dim": self.obs_dim, "act_dim": self.act_dim, "seed": self.seed,
            "config": dataclasses.asdict(self.cfg),
            "action_low": bounds(self.action_low), "action_high": bounds(self.action_high),
            "critic_merged_hidden": list(self.critic_merged_hidden), "ou_dt": self.ou_dt,
            "actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
            "actor_target": self.actor_target.state_dict(), "critic_target": self.critic_target.state_dict(),
            "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
            "buffer": self.buffer.state_dict(rows=buffer), "noise": torch.from_numpy(self.noise.x.copy()),
            "rng": self.rng.bit_generator.state, "steps": self.steps, "n_updates": self.n_updates,
        }

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> "DDPG":
        """A new agent from :meth:`state_dict`; raises :class:`CheckpointError` if it does not fit."""
        try:
            known = {f.name for f in dataclasses.fields(AgentConfig)}
            cfg = AgentConfig(**{k: v for k, v in state["config"].items() if k in known})
            agent = cls(state["obs_dim"], state["act_dim"], cfg, state["seed"], state["action_low"],
                        state["action_high"], critic_merged_hidden=state["critic_merged_hidden"],
                        ou_dt=state["ou_dt"])
            for name in ("actor", "critic", "actor_target", "critic_target"):
                getattr(agent, name).load_state_dict(state[name])
            for name in ("actor_opt", "critic_opt"):  # a copy: never share Adam moments with the source
                getattr(agent, name).load_state_dict(copy.deepcopy(state[name]))
            agent.buffer.load_state_dict(state["buffer"])
            noise = state["noise"].numpy().astype(np.float64)
            if noise.shape != agent.noise.x.shape:
                raise CheckpointError(f"noise state has shape {noise.shape}, expected {agent.noise.x.shape}")
            agent.noise.x[:] = noise
            agent.rng.bit_generator.state = state["rng"]
            agent.steps, agent.n_updates = int(state["steps"]), int(state["n_updates"])
        except CheckpointError:
            raise
        except (KeyError, TypeError, ValueError, RuntimeError, AttributeError, IndexError) as exc:
            raise CheckpointError(f"DDPG checkpoint does not fit: {type(exc).__name__}: {exc}") from None
        return agent

    def save(self, path: str | os.PathLike) -> None:
        """Write a complete checkpoint atomically (see :mod:`zrob_imrl.agent.state`)."""
        save_state(path, _KIND, self.state_dict())

    @classmethod
    def load(cls, path: str | os.PathLike) -> "DDPG":
        """Read a checkpoint written by :meth:`save`; :class:`CheckpointError` if it is bad."""
        return cls.from_state_dict(load_state(path, _KIND))

    @classmethod
    def for_spaces(cls, observation_space: Any, action_space: Any, config: AgentConfig | None = None,
                   seed: int = 0, **kwargs: Any) -> "DDPG":
        """An agent for gymnasium ``Box`` spaces (observations are flattened)."""
        from gymnasium import spaces

        if not isinstance(observation_space, spaces.Box) or not isinstance(action_space, spaces.Box):
            raise AgentError("DDPG needs Box observation and action spaces")
        return cls(int(np.prod(observation_space.shape)), int(np.prod(action_space.shape)), config, seed,
                   action_space.low.reshape(-1), action_space.high.reshape(-1), **kwargs)


__all__ = ["DDPG", "OUNoise", "ReplayBuffer", "NOISES"]
