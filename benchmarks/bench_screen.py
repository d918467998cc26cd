"""Benchmark: the onset detector's screen (``onsets.screen``) against judging every candidate.

On simulated takes of every shipped pattern (random actions; timing jitter and parameter
noise on; every second seed with 0.01 microphone noise) it runs ``detect_onsets`` with
``screen: true`` and ``screen: false`` on the same audio and prints how many takes' onsets
differ (times and strengths compared bit for bit), how many candidates the network judges
either way, and the median CPU ms of a detection each way with their ratio.

    taskset -c 1 python benchmarks/bench_screen.py [--takes 300] [--seeds 2]

``docs/performance.md`` ("The screen") has the figures.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from zrob_imrl.audio import onsets as O
from zrob_imrl.audio.onset_model import default_model
from zrob_imrl.config import load_config
from zrob_imrl.env import DrumEnv

ROOT = Path(__file__).resolve().parent.parent


def timed(y: np.ndarray, sr: int, p) -> tuple[O.Onsets, float]:
    t0 = time.thread_time()
    o = O.detect_onsets(y, sr, p)
    return o, time.thread_time() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--takes", type=int, default=300, help="takes per pattern and seed")
    ap.add_argument("--seeds", type=int, default=2)
    args = ap.parse_args()
    version = default_model().version
    differ, takes, sampled, cands, judged = [], 0, 0, 0, 0
    cpu = {True: [], False: []}
    for k, midi in enumerate(sorted((ROOT / "midi").glob("*.mid"))):
        for seed in range(args.seeds):
            noise = ["acoustics.noise_level=0.01"] if seed % 2 else []
            cfg = load_config(overrides=["sim.jitter=0.002", "sim.param_noise=0.02", f"seed={100 + seed}", *noise])
            env = DrumEnv(cfg, midi=midi)
            env.reset()
            rng = np.random.default_rng(10 * k + seed)
            on, off = dataclasses.replace(cfg.onsets, screen=True), dataclasses.replace(cfg.onsets, screen=False)
            for i in range(args.takes):
                take = env._perform(rng.uniform(-1, 1, env.action_space.shape))[0]
                y = O.to_mono(take.audio)
                (a, ta), (b, tb) = timed(y, take.sr, on), timed(y, take.sr, off)
                if takes:  # the first call compiles the kernels
                    cpu[True].append(ta)
                    cpu[False].append(tb)
                takes += 1
                if not (np.array_equal(a.times, b.times) and np.array_equal(a.strengths, b.strengths)):
                    differ.append((midi.stem, seed, i))
                if i % 10 == 0:
                    e = O.onset_envelope(y, take.sr, on)
                    _, _, snr, _ = O.candidates(len(y), e.env, e.power, e.background, e.n_fft, e.hop, on, version)
                    sampled, cands, judged = sampled + 1, cands + len(snr), judged + int((snr >= on.min_snr).sum())
            env.close()
            print(f"  {midi.stem}, seed {100 + seed}: {takes} takes so far, {len(differ)} with other onsets", flush=True)
    a, b = np.median(cpu[True]) * 1e3, np.median(cpu[False]) * 1e3
    print(f"takes {takes}; takes whose onsets differ: {len(differ)} {differ[:10]}")
    print(f"candidates per take (every tenth take): {cands / max(1, sampled):.1f}, judged by the network "
          f"with the screen: {judged / max(1, sampled):.1f} ({judged / max(1, cands):.2f} of them)")
    print(f"detection, median CPU ms a take: screen {a:.2f}, every candidate {b:.2f}, ratio {a / b:.2f}")


if __name__ == "__main__":
    main()
