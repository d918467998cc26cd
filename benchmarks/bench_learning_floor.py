"""Benchmark: how much of a take's learning is the networks' matrix products.

Builds the agent and internal model of a default run (the paper's networks, the observation
size of ``--midi``), fills the replay buffer, then runs ``--takes`` takes' learning (one
``act``, one DDPG ``update`` and one ``Curiosity.reward``, as a run does) twice: once timed
as CPU time of this thread, once under ``torch.profiler`` to add up the self time of the
matrix products (``aten::mm``, ``addmm``, ``bmm``, ``baddbmm``, ``mv``, ``addmv``): the
arithmetic that no change of the code around it removes.  Printed, per take: the learning's
CPU time, the products' share, and what the products would cost a paper-scale run (5000
takes).  ``docs/performance.md`` ("The floor") quotes it.

    taskset -c 1 python benchmarks/bench_learning_floor.py [--takes 300]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
PRODUCTS = {"aten::mm", "aten::addmm", "aten::bmm", "aten::baddbmm", "aten::mv", "aten::addmv"}


def learners(midi: Path):
    """A default run's agent and internal model, the replay buffer filled with random transitions."""
    import torch

    from zrob_imrl import load_config
    from zrob_imrl.agent import DDPG, Curiosity
    from zrob_imrl.env import DrumEnv

    torch.set_num_threads(1)
    cfg = load_config()
    env = DrumEnv(cfg, midi=midi)
    k, d = int(env.observation_space.shape[0]), int(env.action_space.shape[0])
    env.close()
    a = cfg.agent
    agent = DDPG(k, d, a, seed=0, critic_merged_hidden=a.critic_merged_hidden)
    cur = Curiosity(k, d, cfg.curiosity, seed=1, state_hidden=a.critic_state_hidden,
                    action_hidden=a.critic_action_hidden, merged_hidden=a.critic_merged_hidden)
    rng = np.random.default_rng(0)
    for _ in range(max(a.batch_size, a.warmup_steps) + 10):
        s, s2 = rng.random(k, dtype=np.float32), rng.random(k, dtype=np.float32)
        agent.store(s, agent.act(s), float(rng.standard_normal()), s2, False)
    return agent, cur, rng, k


def takes(agent, cur, rng, k: int, n: int, steps: int = 25) -> None:
    """``n`` takes' learning; the internal model's episode memory starts over every ``steps`` takes."""
    s = rng.random(k, dtype=np.float32)
    for i in range(n):
        if i % steps == 0:
            cur.reset()
        a = agent.act(s)
        s2 = rng.random(k, dtype=np.float32)
        agent.store(s, a, 0.0, s2, False)
        agent.update()
        cur.reward(s, a, s2)
        s = s2


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--takes", type=int, default=300)
    ap.add_argument("--midi", default=str(ROOT / "midi" / "straight_eighths.mid"))
    args = ap.parse_args(argv)
    from torch.profiler import ProfilerActivity, profile

    agent, cur, rng, k = learners(Path(args.midi))
    takes(agent, cur, rng, k, 50)   # warm-up: first steps make the optimizers' state
    t = time.thread_time()
    takes(agent, cur, rng, k, args.takes)
    per_take = (time.thread_time() - t) / args.takes
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        takes(agent, cur, rng, k, args.takes)
    events = prof.key_averages()
    products = sum(e.self_cpu_time_total for e in events if e.key in PRODUCTS) / 1e6 / args.takes
    count = sum(e.count for e in events if e.key in PRODUCTS) / args.takes
    print(f"bench_learning_floor: {args.takes} takes, observation {k}, the default networks, one thread")
    print(f"  learning (act, DDPG update, internal model) per take: {1e3 * per_take:6.3f} CPU ms")
    print(f"  of it matrix products ({count:.0f} a take, self time under the profiler): "
          f"{1e3 * products:6.3f} ms ({products / per_take:.0%})")
    print(f"  the products in a paper-scale run (5000 takes): {5000 * products:5.1f} s; "
          f"all of the learning: {5000 * per_take:5.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
