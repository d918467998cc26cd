"""Prototype, not used by the package: what K seeds' learning would cost as one batched computation.

Issue 19 asks whether training several seeds of one (pattern, setting) in one process,
their small networks updated as one batched computation, would pay.  This measures only
the learning side (the part per-op overhead dominates): per take, one DDPG gradient step
(paper networks, batch 64) and one internal-model step (Algorithm 2 over an episode
memory of n rows), for K seeds

- separately: K agents of the package (``DDPG.update`` + ``Curiosity.reward``), as K
  processes or K runs in a row would do them;
- batched: the same networks stacked to ``(K, out, in)`` weights, every layer one
  ``baddbmm``, losses summed over seeds (so each seed's gradient is its own), one fused
  Adam over the stacked parameters, one lerp for all targets.

Printed: CPU ms per seed and take for both, at K = 1, 2, 5, 10, 20.  This form (every
layer a ``bmm``, fused Adam on the stacked tensors) is not bit-identical to a single
seed's run; the package's batched learner (``zrob_imrl.agent.batched``, used by
``zrob_imrl.group`` and ``zrob sweep``) is, by running the few layers where ``bmm`` adds
in another order seed by seed and Adam on every seed's slices.  ``bench_train.py
--seeds K`` measures that one in whole runs.

    taskset -c 1 python benchmarks/proto_batched_seeds.py
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import torch

OBS, ACT, BATCH, MEMORY = 75, 4, 64, 13  # onset bins, action dims, DDPG batch, mean episode memory


def stacked(K: int, sizes: list[int]) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """K copies of a Linear stack as (K, out, in) weights and (K, 1, out) biases, requiring grad."""
    out = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        w = (torch.rand(K, b, a) * 2 - 1) / a ** 0.5
        bias = (torch.rand(K, 1, b) * 2 - 1) / a ** 0.5
        out.append((w.requires_grad_(), bias.requires_grad_()))
    return out


def run(x: torch.Tensor, layers, last_linear: bool = True) -> torch.Tensor:
    for i, (w, b) in enumerate(layers):
        x = torch.baddbmm(b, x, w.transpose(1, 2))
        if i < len(layers) - 1 or not last_linear:
            x = torch.relu(x)
    return x


class Batched:
    """K seeds' actor, critic, targets and internal model, stacked."""

    def __init__(self, K: int):
        self.K = K
        self.actor = stacked(K, [OBS, 150, 100, ACT])
        self.cs, self.ca, self.co = stacked(K, [OBS, 20, 20]), stacked(K, [ACT, 20]), stacked(K, [40, 1])
        self.ms, self.ma, self.mo = stacked(K, [OBS, 20, 20]), stacked(K, [ACT, 20]), stacked(K, [40, OBS])
        flat = lambda groups: [t for g in groups for pair in g for t in pair]  # noqa: E731
        self.actor_p = flat([self.actor])
        self.critic_p = flat([self.cs, self.ca, self.co])
        self.model_p = flat([self.ms, self.ma, self.mo])
        with torch.no_grad():
            self.targets = [t.detach().clone() for t in self.actor_p + self.critic_p]
        n = len(self.actor_p)
        self.t_actor = [(self.targets[i], self.targets[i + 1]) for i in range(0, n, 2)]
        tc = self.targets[n:]
        self.t_cs, self.t_ca, self.t_co = [(tc[0], tc[1]), (tc[2], tc[3])], [(tc[4], tc[5])], [(tc[6], tc[7])]
        self.opt_a = torch.optim.Adam(self.actor_p, lr=1e-3, fused=True)
        self.opt_c = torch.optim.Adam(self.critic_p, lr=2e-3, fused=True)
        self.opt_m = torch.optim.Adam(self.model_p, lr=1e-4, fused=True)
        cap = 5000
        self.obs, self.act = torch.rand(K, cap, OBS), torch.rand(K, cap, ACT) * 2 - 1
        self.rew, self.next_obs = torch.rand(K, cap), torch.rand(K, cap, OBS)
        self.rng = np.random.default_rng(0)

    def actor_f(self, s, layers):
        return torch.tanh(run(s, layers))

    def critic_f(self, s, a, sp, ap, op):
        return run(torch.cat((run(s, sp, False), run(a, ap, False)), -1), op).squeeze(-1)

    def ddpg_step(self):
        K = self.K
        idx = torch.from_numpy(self.rng.integers(0, self.obs.shape[1], (K, BATCH)))
        rows = torch.arange(K)[:, None]
        obs, act, rew, nxt = self.obs[rows, idx], self.act[rows, idx], self.rew[rows, idx], self.next_obs[rows, idx]
        with torch.no_grad():
            y = rew + 0.99 * self.critic_f(nxt, self.actor_f(nxt, self.t_actor), self.t_cs, self.t_ca, self.t_co)
        q = self.critic_f(obs, act, self.cs, self.ca, self.co)
        loss = (q - y).pow(2).mean(1).sum()
        for p in self.critic_p:
            p.grad = None
        loss.backward()
        self.opt_c.step()
        a_loss = -self.critic_f(obs, self.actor_f(obs, self.actor), self.cs, self.ca, self.co).mean(1).sum()
        for p in self.actor_p:
            p.grad = None
        a_loss.backward(inputs=self.actor_p)
        self.opt_a.step()
        with torch.no_grad():
            torch._foreach_lerp_(self.targets, self.actor_p + self.critic_p, 0.005)
        return loss.detach().view(1)

    def model_step(self, S, A, S2):
        def p(S, A):  # the internal model: the critic's two paths, obs_dim outputs
            return run(torch.cat((run(S, self.ms, False), run(A, self.ma, False)), -1), self.mo)
        with torch.no_grad():
            before = (p(S, A).double() - S2.double()).pow(2).sum(-1).sum(-1)
        loss = (p(S[:, -1:], A[:, -1:]) - S2[:, -1:]).pow(2).sum()
        for q in self.model_p:
            q.grad = None
        loss.backward()
        self.opt_m.step()
        with torch.no_grad():
            after = (p(S, A).double() - S2.double()).pow(2).sum(-1).sum(-1)
        return (before - after).tolist()


def cpu_ms(fn, repeat: int) -> float:
    for _ in range(20):
        fn()
    c = time.thread_time()
    for _ in range(repeat):
        fn()
    return 1e3 * (time.thread_time() - c) / repeat


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ks", default="1,2,5,10,20")
    ap.add_argument("--repeat", type=int, default=200)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    from zrob_imrl.agent import DDPG, Curiosity
    from zrob_imrl.config import AgentConfig, CuriosityConfig

    rng = np.random.default_rng(1)
    print(f"learning per take (one DDPG step, one internal-model step over {MEMORY} memory rows), "
          "CPU ms per seed")
    print(f"  {'K':>3} {'separate':>9} {'batched':>9} {'ratio':>6}")
    for K in [int(k) for k in args.ks.split(",")]:
        agents = [DDPG(OBS, ACT, AgentConfig(), seed=i) for i in range(K)]
        curios = [Curiosity(OBS, ACT, CuriosityConfig(), seed=i) for i in range(K)]
        for ag in agents:
            for _ in range(300):
                s = (rng.random(OBS) < 0.1).astype(np.float32)
                ag.store(s, rng.uniform(-1, 1, ACT), 0.0, s, False)
        mem = [(rng.random((MEMORY, OBS)) < 0.1).astype(np.float32) for _ in range(3)]
        for c in curios:
            for row in range(MEMORY - 1):
                c.remember(mem[0][row], mem[1][row, :ACT], mem[2][row])

        def separate():
            for ag, c in zip(agents, curios):
                ag.update()
                c.reward(mem[0][-1], mem[1][-1, :ACT], mem[2][-1])
                c._n -= 1  # keep the memory at MEMORY rows

        b = Batched(K)
        S = torch.from_numpy(np.stack([mem[0]] * K))
        A = torch.from_numpy(np.stack([mem[1][:, :ACT]] * K))
        S2 = torch.from_numpy(np.stack([mem[2]] * K))

        def batched():
            b.ddpg_step()
            b.model_step(S, A, S2)

        rep = max(10, args.repeat // K)
        sep, bat = cpu_ms(separate, rep) / K, cpu_ms(batched, rep) / K
        print(f"  {K:3d} {sep:9.3f} {bat:9.3f} {bat / sep:6.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
