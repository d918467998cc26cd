"""Our DDPG against stable-baselines3's DDPG on Pendulum-v1, side by side.

Settings: rl-baselines3-zoo's DDPG entry for Pendulum-v1 (gamma 0.98, buffer 200k,
learning_starts 10k, Gaussian action noise 0.1, lr 1e-3 for both networks, 400-300
actor and critic, batch 256, one gradient step per environment step, tau 0.005), 20k
steps. Ours uses a plain ``concat(s, a) -> 400 -> 300 -> 1`` critic
(``critic_state_hidden=[]``, ``critic_action_hidden=[]``, ``critic_merged_hidden=[400,
300]``), i.e. exactly SB3's architecture, and SB3's initialisation (PyTorch defaults).

Protocol, the same for both: each seed trains a fresh agent; the score is the mean
return of 10 evaluation episodes with the deterministic policy on environments reset
with seeds 10000..10009 (also shown: the mean of the last 10 training episodes). The
time per gradient step is the median wall time of one training call that does exactly
one gradient step (ours: ``DDPG.update``; SB3: ``model.train(1, 256)``), both including
batch sampling, measured in this process with the same ``torch.set_num_threads``.
Which of the two trains first alternates with the seed, so a change in machine load
does not favour one side. The paper's small networks (actor 150-100, critic 20-20 / 20)
are timed the same way in short runs after a 1000-step warm-up.

    python benchmarks/bench_ddpg_vs_sb3.py                    # the full run (~15-20 min)
    python benchmarks/bench_ddpg_vs_sb3.py --steps 3000 --seeds 1 --learning-starts 1000
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import gymnasium as gym
import numpy as np
import torch

from zrob_imrl.agent import DDPG, train_on_gym
from zrob_imrl.config import AgentConfig

ENV = "Pendulum-v1"
EVAL_SEED = 10_000


def zoo_config(learning_starts: int) -> AgentConfig:
    return AgentConfig(actor_lr=1e-3, critic_lr=1e-3, tau=0.005, gamma=0.98, noise="gaussian", sigma=0.1,
                       actor_hidden=[400, 300], critic_state_hidden=[], critic_action_hidden=[],
                       batch_size=256, buffer_size=200_000, warmup_steps=learning_starts, gradient_steps=1)


def evaluate(policy, episodes: int) -> float:
    env = gym.make(ENV)
    total = []
    for i in range(episodes):
        obs, _ = env.reset(seed=EVAL_SEED + i)
        done, ret = False, 0.0
        while not done:
            obs, r, term, trunc, _ = env.step(policy(obs))
            ret += float(r)
            done = term or trunc
        total.append(ret)
    env.close()
    return float(np.mean(total))


def timed(fn, times: list[float], keep=lambda out: True):
    def wrapper(*a, **k):
        t0 = time.perf_counter()
        out = fn(*a, **k)
        dt = time.perf_counter() - t0
        if keep(out):
            times.append(dt)
        return out
    return wrapper


def run_ours(seed: int, steps: int, cfg: AgentConfig, merged: list[int], episodes: int) -> dict:
    env = gym.make(ENV)
    agent = DDPG.for_spaces(env.observation_space, env.action_space, cfg, seed, critic_merged_hidden=merged)
    env.close()
    times: list[float] = []
    agent.update = timed(agent.update, times, keep=bool)  # only calls that did a gradient step
    t0 = time.perf_counter()
    returns = train_on_gym(ENV, steps, seed, agent=agent)
    wall = time.perf_counter() - t0
    score = evaluate(lambda o: agent.act(np.asarray(o, np.float32), explore=False), episodes) if episodes else float("nan")
    return {"eval": score, "last10": float(np.mean(returns[-10:])) if returns else float("nan"),
            "ms": 1e3 * statistics.median(times) if times else float("nan"), "updates": len(times), "wall": wall}


def run_sb3(seed: int, steps: int, learning_starts: int, episodes: int, net_arch) -> dict:
    from stable_baselines3 import DDPG as SB3DDPG
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.noise import NormalActionNoise

    env = Monitor(gym.make(ENV))
    model = SB3DDPG("MlpPolicy", env, gamma=0.98, buffer_size=200_000, learning_starts=learning_starts,
                    action_noise=NormalActionNoise(np.zeros(1), 0.1 * np.ones(1)), learning_rate=1e-3,
                    batch_size=256, tau=0.005, train_freq=1, gradient_steps=1,
                    policy_kwargs=dict(net_arch=net_arch), seed=seed, device="cpu", verbose=0)
    times: list[float] = []
    model.train = timed(model.train, times)
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - t0
    returns = env.get_episode_rewards()
    score = evaluate(lambda o: model.predict(o, deterministic=True)[0], episodes) if episodes else float("nan")
    env.close()
    return {"eval": score, "last10": float(np.mean(returns[-10:])) if returns else float("nan"),
            "ms": 1e3 * statistics.median(times) if times else float("nan"), "updates": len(times), "wall": wall}


def fmt(x: float, nd: int = 1) -> str:
    return f"{x:.{nd}f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--seeds", type=int, default=3, help="number of seeds (0, 1, ...)")
    ap.add_argument("--learning-starts", type=int, default=10_000)
    ap.add_argument("--eval-episodes", type=int, default=10)
    ap.add_argument("--threads", type=int, default=1, help="torch.set_num_threads for both")
    ap.add_argument("--small-updates", type=int, default=2000, help="timed updates with the paper's nets")
    args = ap.parse_args(argv)

    import stable_baselines3

    torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, stable-baselines3 {stable_baselines3.__version__}, "
          f"gymnasium {gym.__version__}, threads {torch.get_num_threads()}")
    print(f"{ENV}: {args.steps} steps, learning_starts {args.learning_starts}, seeds 0..{args.seeds - 1}, "
          f"score = mean return of {args.eval_episodes} deterministic evaluation episodes\n")

    cfg = zoo_config(args.learning_starts)
    rows = []
    for seed in range(args.seeds):
        jobs = [("ours", lambda: run_ours(seed, args.steps, cfg, [400, 300], args.eval_episodes)),
                ("sb3", lambda: run_sb3(seed, args.steps, args.learning_starts, args.eval_episodes, [400, 300]))]
        if seed % 2:
            jobs.reverse()
        res = {}
        for name, job in jobs:
            res[name] = job()
            r = res[name]
            print(f"  seed {seed} {name:4s}: eval {fmt(r['eval'])}  last10 {fmt(r['last10'])}  "
                  f"{fmt(r['ms'], 2)} ms/step over {r['updates']} updates  ({fmt(r['wall'])} s)", flush=True)
        rows.append((seed, res["ours"], res["sb3"]))

    print("\nseed | ours eval | SB3 eval | ours last10 | SB3 last10 | ours ms/step | SB3 ms/step | time ratio")
    print("-----|-----------|----------|-------------|------------|--------------|-------------|-----------")
    for seed, o, s in rows:
        print(f"{seed:4d} | {o['eval']:9.1f} | {s['eval']:8.1f} | {o['last10']:11.1f} | {s['last10']:10.1f} | "
              f"{o['ms']:12.2f} | {s['ms']:11.2f} | {o['ms'] / s['ms']:9.2f}")

    def ms(xs):
        return (statistics.mean(xs), statistics.stdev(xs) if len(xs) > 1 else 0.0)

    oe, se = ms([o["eval"] for _, o, _ in rows]), ms([s["eval"] for _, _, s in rows])
    ol, sl = ms([o["last10"] for _, o, _ in rows]), ms([s["last10"] for _, _, s in rows])
    om = statistics.median([o["ms"] for _, o, _ in rows])
    sm = statistics.median([s["ms"] for _, _, s in rows])
    print(f"mean | {oe[0]:9.1f} | {se[0]:8.1f} | {ol[0]:11.1f} | {sl[0]:10.1f} | {om:12.2f} | {sm:11.2f} | "
          f"{om / sm:9.2f}")
    print(f" std | {oe[1]:9.1f} | {se[1]:8.1f} | {ol[1]:11.1f} | {sl[1]:10.1f} |")
    n = len(rows)
    se_diff = ((oe[1] ** 2 + se[1] ** 2) / n) ** 0.5
    print(f"\nreturn: ours - SB3 = {oe[0] - se[0]:+.1f} (standard error of the difference {se_diff:.1f}); "
          f"{'within seed noise or better' if oe[0] - se[0] >= -2 * se_diff else 'WORSE than SB3 beyond seed noise'}")
    print(f"time per gradient step (400-300, batch 256): ours/SB3 = {om / sm:.2f}")

    # the paper's small networks, ours; SB3 with comparable plain-MLP sizes for reference
    warm = 1000
    small = []
    for label, c in (("ours, paper nets, batch 256", AgentConfig(batch_size=256)),
                     ("ours, paper nets, batch 64 (paper default)", AgentConfig())):
        c.warmup_steps = warm
        r = run_ours(0, warm + args.small_updates, c, [], 0)
        small.append((label, r["ms"]))
    r = run_sb3(0, warm + args.small_updates, warm, 0, dict(pi=[150, 100], qf=[20, 20]))
    small.append(("SB3, actor 150-100, critic concat 20-20, batch 256", r["ms"]))
    print(f"\ntime per gradient step, small networks ({args.small_updates} timed updates each):")
    for label, v in small:
        print(f"  {label:52s} {v:6.2f} ms   ratio to SB3 400-300: {v / sm:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
