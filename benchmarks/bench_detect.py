"""Benchmark: onset detection per take, the compiled path against the plain numpy/scipy one.

Plays ``--takes`` seeded simulated takes (the five patterns in turn, random actions,
timing jitter and parameter noise on), then times ``detect_onsets`` on each take with
``plain=True`` and with the default path, alternately, as CPU time of this thread
(``time.thread_time``: what counts on a shared, loaded machine), and checks that both
give the same onsets bit for bit.

    taskset -c 1 python benchmarks/bench_detect.py [--takes 200] [--method learned|rules]
    taskset -c 1 python benchmarks/bench_detect.py --models shipped:1 shipped:2

``--models`` times the default path of several onset models (``onsets.model``: a shipped
model's name or a file) on the same takes instead, alternately, and counts the takes on
which they find the same onsets.

Run against an older source tree (``PYTHONPATH=OLD/src``) whose ``detect_onsets`` has
no ``plain`` argument, it times that tree's one path.  ``docs/performance.md`` quotes
the figures.
"""

from __future__ import annotations

import argparse
import inspect
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
MIDIS = ("straight_eighths.mid", "syncopated.mid", "triplets.mid", "waltz_3_4.mid", "accented.mid")


def sim_takes(n: int, seed: int = 0) -> list[tuple[np.ndarray, int]]:
    """``n`` simulated takes' audio and rate, the patterns in turn, seeded random actions."""
    from zrob_imrl import load_config
    from zrob_imrl.env import DrumEnv

    rng = np.random.default_rng(seed)
    per = -(-n // len(MIDIS))
    out = []
    for k, midi in enumerate(MIDIS):
        cfg = load_config(overrides=["sim.jitter=0.003", "sim.param_noise=0.05", f"seed={seed + k}"])
        env = DrumEnv(cfg, midi=ROOT / "midi" / midi)
        env.reset()
        for _ in range(per):
            take = env.step(rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32))[4]["take"]
            out.append((np.asarray(take.audio), int(take.sr)))
        env.close()
    return out[:n]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--takes", type=int, default=200)
    ap.add_argument("--method", choices=("learned", "rules"), default="learned")
    ap.add_argument("--models", nargs="+", metavar="MODEL",
                    help="time these onset models (a shipped model's name or a file) against each other")
    args = ap.parse_args(argv)

    from zrob_imrl.audio.onsets import detect_onsets
    from zrob_imrl.config import OnsetConfig

    p = OnsetConfig(method=args.method)
    has_plain = "plain" in inspect.signature(detect_onsets).parameters
    try:  # as in a training run and every zrob command: freed arrays stay for the next take
        from zrob_imrl.memory import hold_freed_memory
        hold_freed_memory()
    except ImportError:  # an older source tree on PYTHONPATH
        pass
    takes = sim_takes(args.takes)
    if args.models:
        paths = {m: (OnsetConfig(model=m), {}) for m in args.models}
    else:
        paths = {"fast": (p, {}), "plain": (p, {"plain": True})} if has_plain else {"this tree": (p, {})}
    for y, sr in takes[:5]:  # compile and warm up
        for q, kw in paths.values():
            detect_onsets(y, sr, q, **kw)
    cpu: dict[str, list[float]] = {name: [] for name in paths}
    same = 0
    for y, sr in takes:
        got = []
        for name, (q, kw) in paths.items():
            c = time.thread_time()
            o = detect_onsets(y, sr, q, **kw)
            cpu[name].append(time.thread_time() - c)
            got.append((o.times.tobytes(), o.strengths.tobytes()))
        same += all(g == got[0] for g in got)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"bench_detect: {len(takes)} simulated takes, method {args.method}, load average {load:.1f}")
    width = max(10, *map(len, paths))
    for name, t in cpu.items():
        print(f"  {name:{width}s} median {1e3 * np.median(t):6.2f} CPU ms/take, mean {1e3 * np.mean(t):6.2f}")
    first, *rest = paths
    if args.models:
        for name in rest:
            print(f"  {name} / {first} (medians): {np.median(cpu[name]) / np.median(cpu[first]):.2f}")
        print(f"  the same onsets on {same} of {len(takes)} takes")
        return 0
    if has_plain:
        ratio = np.median(cpu["fast"]) / np.median(cpu["plain"])
        print(f"  fast / plain (medians): {ratio:.2f}; identical onsets on {same} of {len(takes)} takes")
    return 0 if same == len(takes) else 1


if __name__ == "__main__":
    sys.exit(main())
