"""Benchmark: a paper-scale training run (N = 200, T = 25, intrinsic) on the simulated rig.

Runs ``zrob_imrl.train`` with audio rendering and onset detection in the loop, and
reports the wall time, the steps per second and where the time goes (each stage is
wrapped with a timer; the wrappers cost well under a microsecond a call).

    python benchmarks/bench_train.py [--episodes 200] [--steps 25] [--midi midi/straight_eighths.mid]
"""

from __future__ import annotations

import argparse
import functools
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TIMES: dict[str, float] = defaultdict(float)
CALLS: dict[str, int] = defaultdict(int)


def timed(owner, name: str, label: str) -> None:
    """Replace ``owner.name`` by a wrapper that adds its run time to ``TIMES[label]``."""
    fn = getattr(owner, name)

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        t = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            TIMES[label] += time.perf_counter() - t
            CALLS[label] += 1

    setattr(owner, name, wrapper)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--steps", type=int, default=25)
    ap.add_argument("--midi", default=str(ROOT / "midi" / "straight_eighths.mid"))
    ap.add_argument("--budget-s", type=float, default=180.0)
    args = ap.parse_args(argv)

    import zrob_imrl.env as env_mod
    import zrob_imrl.sim.acoustics as acoustics
    import zrob_imrl.sim.arm as arm
    import zrob_imrl.train as train_mod
    from zrob_imrl.agent import DDPG, Curiosity
    from zrob_imrl.rig import SimRig

    timed(arm, "simulate", "rig: arm physics")
    timed(acoustics, "render", "rig: microphone audio")
    timed(env_mod, "detect_onsets", "onset detection")
    timed(env_mod, "match_onsets", "reward and matching")
    timed(env_mod, "onset_vector", "onset vector")
    timed(DDPG, "act", "agent: act")
    timed(DDPG, "update", "agent: DDPG update")
    timed(Curiosity, "reward", "internal model and r_int")
    timed(SimRig, "perform", "rig total")
    timed(train_mod.Trainer, "save_checkpoint", "checkpoints")
    timed(train_mod.Trainer, "_one_step", "step total")

    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        run = train_mod.train(midi=args.midi, intrinsic=True, episodes=args.episodes, steps=args.steps,
                              seed=0, quiet=True, overrides=[f"train.runs_dir={tmp}"])
        wall = time.perf_counter() - t
        n = len(run.metrics())
    steps = args.episodes * args.steps
    print(f"bench_train: N = {args.episodes}, T = {args.steps}, intrinsic, simulated rig, "
          f"{Path(args.midi).name}")
    print(f"  wall time {wall:7.1f} s for {n} steps: {n / wall:6.1f} steps/s, {1e3 * wall / n:5.1f} ms/step")
    print(f"  {'stage':28s} {'total s':>8} {'ms/call':>8} {'share':>6}")
    for label in ("rig total", "rig: arm physics", "rig: microphone audio", "onset detection",
                  "onset vector", "reward and matching", "agent: act", "agent: DDPG update",
                  "internal model and r_int", "checkpoints", "step total"):
        tot = TIMES[label]
        calls = max(CALLS[label], 1)
        print(f"  {label:28s} {tot:8.2f} {1e3 * tot / calls:8.2f} {100 * tot / wall:5.1f}%")
    other = wall - TIMES["step total"] - TIMES["checkpoints"]
    print(f"  {'start-up and the rest':28s} {other:8.2f}")
    ok = wall <= args.budget_s or steps != 5000
    print(f"  budget {args.budget_s:.0f} s for the paper-scale run: {'PASS' if ok else 'FAIL'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
