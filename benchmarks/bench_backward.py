"""Benchmark: a take's learning with the networks' own backward passes against autograd.

Two identical learners of a default run (``bench_learning_floor.learners``) in one process:
one as the package runs it (``Actor.backward``/``TwoPathNet.backward``, agent/nets.py), one
with the same steps written with autograd (``loss.backward()``, the code before), run
alternately for 12 rounds of 100 takes; prints the medians of CPU ms a take, their ratio,
and whether the two learners' parameters are still equal bit for bit at the end.

    taskset -c 1 python benchmarks/bench_backward.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_learning_floor import ROOT, learners, takes  # noqa: E402

from zrob_imrl.agent.adam import adam_step, zero_grad  # noqa: E402
from zrob_imrl.agent.curiosity import Curiosity  # noqa: E402
from zrob_imrl.agent.ddpg import DDPG  # noqa: E402


def old_gradient_step(self):
    """DDPG._gradient_step with autograd (the code before)."""
    idx = torch.from_numpy(self.rng.integers(0, self.buffer.size, self.cfg.batch_size))
    obs, act, rew, next_obs, done = self.buffer.sample(idx)
    y = self.td_target(rew, next_obs, done)
    q = self.critic(obs, act)
    critic_loss = F.mse_loss(q, y)
    zero_grad(self._critic_params)
    critic_loss.backward()
    adam_step(self.critic_opt)
    actor_loss = -self.critic(obs, self.actor(obs)).mean()
    zero_grad(self._actor_params)
    actor_loss.backward(inputs=self._actor_params)
    adam_step(self.actor_opt)
    with torch.no_grad():
        torch._foreach_lerp_(self._targets, self._online, self.cfg.tau)
    self.n_updates += 1
    return critic_loss, actor_loss, q

def old_reward(self, s, a, s_next):
    """Curiosity.reward with autograd (the code before)."""
    self.remember(s, a, s_next)
    n = self._n
    S, A, S2, S2d = (v[:n] for v in self._views)
    with torch.no_grad():
        rows = self._row_errors(S, A, S2d)
    error_before, surprise = float(rows.sum()), float(rows[-1])
    loss = (self.model(S[-1:], A[-1:]) - S2[-1:]).pow(2).sum()
    zero_grad(self._params)
    loss.backward()
    adam_step(self.opt)
    with torch.no_grad():
        error_after = float(self._row_errors(S, A, S2d).sum())
    return self.conclude(error_before, error_after, surprise)

class OldDDPG(DDPG):
    _gradient_step = old_gradient_step


class OldCur(Curiosity):
    reward = old_reward



def main() -> int:
    midi = ROOT / "midi" / "straight_eighths.mid"
    new, old = learners(midi), learners(midi)
    old[0].__class__, old[1].__class__ = OldDDPG, OldCur
    for L in (new, old):
        takes(*L, 50)
    T: dict[str, list[float]] = {"new": [], "old": []}
    for rnd in range(12):
        for name, L in (("new", new), ("old", old)) if rnd % 2 else (("old", old), ("new", new)):
            t = time.thread_time()
            takes(*L, 100)
            T[name].append((time.thread_time() - t) / 100 * 1e3)
    same = all(torch.equal(p, q) for a, b in ((new[0].actor, old[0].actor), (new[0].critic, old[0].critic),
                                              (new[1].model, old[1].model))
               for p, q in zip(a.parameters(), b.parameters()))
    med = {k: float(np.median(v)) for k, v in T.items()}
    print("bench_backward: 12 rounds of 100 takes each, alternately, one thread")
    print(f"  CPU ms a take (medians): autograd {med['old']:.3f}, own backward {med['new']:.3f}, "
          f"ratio {med['new'] / med['old']:.2f}")
    print("  rounds:", {k: [round(x, 2) for x in v] for k, v in T.items()})
    print(f"  actors, critics and internal models equal bit for bit after 1250 takes: {same}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
