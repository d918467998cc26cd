"""The internal model and the intrinsic reward (paper section 3.4, Algorithm 2).

The internal model ``p`` has the critic's architecture (a state path, 20-20 in the paper,
and an action path, 20, joined and mapped linearly) but outputs the predicted next
onset vector ``s'`` (``obs_dim`` values) instead of Q. Its error over a memory ``M`` is
Eq. 7, ``E(p) = sum_{(s, a, s') in M} sum_k (p(s, a)_k - s'_k)^2``.

One call of :meth:`Curiosity.reward` with the newest transition ``(s, a, s')``:

1. append ``(s, a, s')`` to the episode memory (so the memory includes the newest one);
2. ``E(p)`` over the memory with the current model;
3. one Adam step (lr 0.0001, Table 2) on the newest transition only, loss
   ``sum_k (p(s, a)_k - s'_k)^2``;
4. ``E(p')`` over the same memory with the updated model;
5. ``r_int`` by ``kind`` (``docs/intrinsic.md`` gives the listing's and the prose's words
   for each reading):

   ``progress``          ``E(p) - E(p')``: positive when the update made the model better
                         on what it saw this episode (the prose's reading of the listing)
   ``progress_literal``  ``E(p') - E(p)``: the listing's last line taken literally
   ``progress_mean``     ``(E(p) - E(p')) / |M|``: the same on the *mean* error over the
                         memory, so that it does not grow with the step index
   ``iac``               windowed learning progress (Oudeyer, Kaplan and Hafner's
                         Intelligent Adaptive Curiosity): the mean of the last ``window``
                         newest-transition errors before their update, subtracted from
                         the mean of the ``window`` before those; positive when the
                         prediction error is falling.  Its history runs across episodes.
   ``surprise``          the newest transition's error before the update (ICM-style)
   ``none``              0

The model learns in every ``kind`` (so :meth:`predict` and the logged errors exist in
all modes); ``kind`` only picks the reward. With ``normalize=True`` the reward is divided
by the running standard deviation (Welford, sample std) of the raw values seen so far,
including the current one; until two values were seen it is returned unscaled. The mean
is not subtracted, so the sign keeps its meaning. The caller combines
``r = r_ext + beta * r_int`` (:attr:`Curiosity.beta`, or :meth:`Curiosity.combine`).
Errors are summed in float64 so that small improvements are not lost to rounding.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
import torch

from ..config import CuriosityConfig
from .adam import adam_step, make_adam, set_grads
from .errors import AgentError, CheckpointError
from .nets import TwoPathNet
from .state import load_state, save_state

KINDS = ("progress", "progress_literal", "progress_mean", "iac", "surprise", "none")
_KIND = "curiosity"


class InternalModel(TwoPathNet):
    """p(s, a) -> predicted s': the critic's two-path architecture with ``obs_dim`` outputs."""

    def __init__(self, obs_dim: int, act_dim: int, state_hidden: Sequence[int] = (20, 20),
                 action_hidden: Sequence[int] = (20,), merged_hidden: Sequence[int] = ()):
        super().__init__(obs_dim, act_dim, obs_dim, state_hidden, action_hidden, merged_hidden)


@dataclass(frozen=True)
class IntrinsicStep:
    """What one :meth:`Curiosity.reward` call computed."""

    reward: float        #: the intrinsic reward returned (normalised if configured), before beta
    raw: float           #: the reward before normalisation
    error_before: float  #: E(p) over the episode memory (newest transition included)
    error_after: float   #: E(p') over the same memory after the update
    surprise: float      #: the newest transition's error before the update
    memory: int          #: transitions in the memory


def windowed_progress(errors: Sequence[float], window: int) -> float:
    """Learning progress over a sliding window (IAC): ``mean(older) - mean(newer)``.

    ``newer`` is the last ``w`` errors and ``older`` the ``w`` before them, with
    ``w = min(window, len(errors) // 2)``; 0 until two errors exist.  Positive when the
    prediction error is falling.
    """
    w = min(int(window), len(errors) // 2)
    if w < 1:
        return 0.0
    e = np.asarray(errors[-2 * w:], np.float64)
    return float(e[:w].mean() - e[w:].mean())


class RunningStd:
    """Welford's running mean and variance."""

    def __init__(self) -> None:
        self.count, self.mean, self.m2 = 0, 0.0, 0.0

    def update(self, x: float) -> None:
        self.count += 1
        d = x - self.mean
        self.mean += d / self.count
        self.m2 += d * (x - self.mean)

    @property
    def std(self) -> float:
        """Sample standard deviation (``ddof=1``); ``nan`` before two values."""
        return math.sqrt(self.m2 / (self.count - 1)) if self.count > 1 else math.nan

    def state_dict(self) -> dict[str, Any]:
        return {"count": self.count, "mean": self.mean, "m2": self.m2}

    def load_state_dict(self, s: dict[str, Any]) -> None:
        self.count, self.mean, self.m2 = int(s["count"]), float(s["mean"]), float(s["m2"])


class Curiosity:
    """Internal model, episode memory and intrinsic reward (Algorithm 2).

    ``state_hidden``/``action_hidden``/``merged_hidden`` default to the paper's critic
    (pass ``AgentConfig.critic_state_hidden`` etc. to follow a changed critic).
    """

    def __init__(self, obs_dim: int, act_dim: int, config: CuriosityConfig | None = None, seed: int = 0, *,
                 state_hidden: Sequence[int] = (20, 20), action_hidden: Sequence[int] = (20,),
                 merged_hidden: Sequence[int] = ()):
        cfg = dataclasses.replace(config) if config is not None else CuriosityConfig()
        if cfg.kind not in KINDS:
            raise AgentError(f"curiosity.kind = {cfg.kind!r} is not one of {', '.join(KINDS)}")
        if not (isinstance(obs_dim, (int, np.integer)) and obs_dim > 0
                and isinstance(act_dim, (int, np.integer)) and act_dim > 0):
            raise AgentError(f"obs_dim and act_dim must be positive integers, got {obs_dim}, {act_dim}")
        self.obs_dim, self.act_dim, self.cfg, self.seed = int(obs_dim), int(act_dim), cfg, int(seed)
        self.hidden = {"state_hidden": [int(h) for h in state_hidden],
                       "action_hidden": [int(h) for h in action_hidden],
                       "merged_hidden": [int(h) for h in merged_hidden]}
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed)
            self.model = InternalModel(self.obs_dim, self.act_dim, **self.hidden)
        self._params = list(self.model.parameters())
        self.opt = make_adam(self._params, lr=cfg.lr, foreach=True)  # torch.optim.Adam's, agent.adam
        self.stats = RunningStd()
        self.history: list[float] = []   # iac: the newest transitions' errors, the last 2 * window
        # the episode memory: rows 0 .. n - 1 of preallocated arrays (grown by doubling), with
        # torch views of the same memory and s' also in float64 (the errors are summed in it)
        self._n = 0
        self._grow(32)
        self.last: IntrinsicStep | None = None

    # ------------------------------------------------------------------ basics

    @property
    def beta(self) -> float:
        return self.cfg.beta

    @property
    def kind(self) -> str:
        return self.cfg.kind

    def combine(self, r_ext: float, r_int: float) -> float:
        """``r_ext + beta * r_int``."""
        return float(r_ext) + self.cfg.beta * float(r_int)

    def __len__(self) -> int:
        return self._n

    def reset(self) -> None:
        """Clear the episode memory (Algorithm 1: once per episode)."""
        self._n = 0

    def _grow(self, capacity: int) -> None:
        """Room for ``capacity`` transitions in the memory, the rows held so far kept."""
        n, k, d = self._n, self.obs_dim, self.act_dim
        arrays = (np.zeros((capacity, k), np.float32), np.zeros((capacity, d), np.float32),
                  np.zeros((capacity, k), np.float32), np.zeros((capacity, k), np.float64))
        if n:
            for new, old in zip(arrays, (self._S, self._A, self._S2, self._S2d)):
                new[:n] = old[:n]
        self._S, self._A, self._S2, self._S2d = arrays
        self._views = tuple(torch.from_numpy(x) for x in arrays)

    def _check(self, x: Any, dim: int, what: str) -> np.ndarray:
        v = np.asarray(x, np.float32)
        if v.shape[-1:] != (dim,) or v.ndim > 2:
            raise AgentError(f"{what} must have shape ({dim},) or (n, {dim}), got {v.shape}")
        return v

    def predict(self, s: Any, a: Any) -> np.ndarray:
        """The model's predicted next onset vector for ``(s, a)`` (one pair or a batch)."""
        s_, a_ = self._check(s, self.obs_dim, "s"), self._check(a, self.act_dim, "a")
        with torch.no_grad():
            return self.model(torch.from_numpy(s_), torch.from_numpy(a_)).numpy()

    def error(self, s: Any, a: Any, s_next: Any) -> float:
        """Eq. 7 over the given transitions (batches), with the current model."""
        s_, a_, s2 = (self._check(s, self.obs_dim, "s"), self._check(a, self.act_dim, "a"),
                      self._check(s_next, self.obs_dim, "s_next"))
        with torch.no_grad():
            return float(self._row_errors(torch.from_numpy(s_), torch.from_numpy(a_),
                                          torch.from_numpy(s2).double()).sum())

    def _row_errors(self, S: torch.Tensor, A: torch.Tensor, S2d: torch.Tensor) -> torch.Tensor:
        """Each row's squared error, in float64; ``S2d`` is s' as float64 (``S2.double()``)."""
        return (self.model(S, A).double() - S2d).pow(2).sum(-1)

    def memory(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The episode memory as arrays ``(S, A, S')``."""
        n = self._n
        return self._S[:n].copy(), self._A[:n].copy(), self._S2[:n].copy()

    def remember(self, s: Any, a: Any, s_next: Any) -> None:
        """Append a transition to the episode memory without training or rewarding."""
        s_, a_, s2 = (self._check(s, self.obs_dim, "s"), self._check(a, self.act_dim, "a"),
                      self._check(s_next, self.obs_dim, "s_next"))
        if s_.ndim != 1 or a_.ndim != 1 or s2.ndim != 1:
            raise AgentError("remember/reward take one transition, not a batch")
        n = self._n
        if n == len(self._S):
            self._grow(2 * n)
        self._S[n], self._A[n], self._S2[n], self._S2d[n] = s_, a_, s2, s2
        self._n = n + 1

    # ------------------------------------------------------------------ reward

    def reward(self, s: Any, a: Any, s_next: Any) -> float:
        """Algorithm 2 for the newest transition; returns r_int (``self.last`` has details)."""
        self.remember(s, a, s_next)
        n = self._n
        S, A, S2, S2d = (v[:n] for v in self._views)  # the memory, newest row last
        with torch.no_grad():
            rows = self._row_errors(S, A, S2d)
        error_before, surprise = float(rows.sum()), float(rows[-1])

        # one step on the newest transition's squared error, sum((p(s, a) - s')^2); its gradient
        # d/dp = 2 (p(s, a) - s') back through the model, autograd's bit for bit (agent/nets.py)
        with torch.no_grad():
            pred, tape = self.model.taped(S[-1:], A[-1:])
            grads, _ = self.model.backward(tape, 2.0 * (pred - S2[-1:]))
            set_grads(self._params, grads)
        adam_step(self.opt)       # opt.step(), bit for bit (agent.adam)

        with torch.no_grad():
            error_after = float(self._row_errors(S, A, S2d).sum())
        return self.conclude(error_before, error_after, surprise)

    def conclude(self, error_before: float, error_after: float, surprise: float) -> float:
        """Algorithm 2's last step from its two errors and the surprise: r_int (``self.last``
        has details).  :meth:`reward`'s end, also for a group of seeds whose models learned
        as one batch (:mod:`zrob_imrl.agent.batched`)."""
        raw = self._raw(error_before, error_after, surprise, len(self))
        r = raw
        if self.cfg.normalize and self.cfg.kind != "none":
            self.stats.update(raw)
            std = self.stats.std
            if self.stats.count > 1 and std > 0.0:
                r = raw / std
        self.last = IntrinsicStep(r, raw, error_before, error_after, surprise, len(self))
        return r

    def _raw(self, error_before: float, error_after: float, surprise: float, memory: int) -> float:
        """The reward of ``self.kind`` before normalisation (see the module docstring)."""
        kind = self.cfg.kind
        if kind == "progress":
            return error_before - error_after
        if kind == "progress_literal":
            return error_after - error_before
        if kind == "progress_mean":
            return (error_before - error_after) / memory
        if kind == "iac":
            self.history = (self.history + [surprise])[-2 * self.cfg.window:]
            return windowed_progress(self.history, self.cfg.window)
        if kind == "surprise":
            return surprise
        return 0.0

    # ------------------------------------------------------------- checkpoints

    def state_dict(self) -> dict[str, Any]:
        S, A, S2 = self.memory()
        return {
            "obs_dim": self.obs_dim, "act_dim": self.act_dim, "seed": self.seed,
            "config": dataclasses.asdict(self.cfg), "hidden": dict(self.hidden),
            "model": self.model.state_dict(), "opt": self.opt.state_dict(), "stats": self.stats.state_dict(),
            "history": list(self.history),
            "memory": {"s": torch.from_numpy(S), "a": torch.from_numpy(A), "s_next": torch.from_numpy(S2)},
        }

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> "Curiosity":
        try:
            known = {f.name for f in dataclasses.fields(CuriosityConfig)}
            cfg = CuriosityConfig(**{k: v for k, v in state["config"].items() if k in known})
            cur = cls(state["obs_dim"], state["act_dim"], cfg, state["seed"], **state["hidden"])
            cur.model.load_state_dict(state["model"])
            cur.opt.load_state_dict(copy.deepcopy(state["opt"]))  # never share moments
            cur.stats.load_state_dict(state["stats"])
            cur.history = [float(x) for x in state.get("history", [])]  # absent before iac existed
            m = state["memory"]
            S, A, S2 = m["s"].numpy(), m["a"].numpy(), m["s_next"].numpy()
            if not (S.shape == S2.shape and S.shape[1:] == (cur.obs_dim,)
                    and A.shape == (len(S), cur.act_dim)):
                raise CheckpointError("curiosity memory in the checkpoint has the wrong shape")
            for row in zip(S, A, S2):
                cur.remember(*row)
        except CheckpointError:
            raise
        except (KeyError, TypeError, ValueError, RuntimeError, AttributeError, IndexError, AgentError) as exc:
            raise CheckpointError(f"curiosity checkpoint does not fit: {type(exc).__name__}: {exc}") from None
        return cur

    def save(self, path: str | os.PathLike) -> None:
        save_state(path, _KIND, self.state_dict())

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Curiosity":
        return cls.from_state_dict(load_state(path, _KIND))


__all__ = ["Curiosity", "InternalModel", "IntrinsicStep", "RunningStd", "KINDS", "windowed_progress"]
