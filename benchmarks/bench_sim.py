"""Benchmark: one simulated take = both arms' physics + the microphone signal.

For every shipped pattern (midi/*.mid, 1 s each) the default action's plan is played
on the simulated rig's physics and rendered to 1 s of 44.1 kHz audio, exactly as
``SimRig.perform`` does, timed in two parts.  A warm-up run compiles the numba
integrator (or loads it from the cache) and is not timed.  Times are CPU time of this
thread (``time.thread_time``: what counts on a shared, loaded machine, where wall time
grows with the others' load).  Prints the median and the p10/p90 spread over the
repeats, and exits 1 if a median total exceeds the budget (10 ms by default).  The full
default take (pre-roll + 1.5 s window) is timed too.

    python benchmarks/bench_sim.py [--repeats 50] [--budget-ms 10]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from zrob_imrl import load_config, load_midi, plan_from_action
from zrob_imrl.rig import SimRig
from zrob_imrl.sim import render, simulate

ROOT = Path(__file__).resolve().parent.parent


def one_take(plan, cfg, seed: int) -> tuple[float, float, int]:
    """Time (physics s, audio s, hit count) of 1 s of both arms, rendered."""
    t0 = time.thread_time()
    result = simulate(plan, {a.name: a.physics for a in cfg.arms}, cfg.drum, cfg.sim,
                      t_start=0.0, t_end=1.0)
    t1 = time.thread_time()
    audio = render(result.hits, 1.0, sr=44100, params=cfg.acoustics, seed=seed)
    t2 = time.thread_time()
    assert audio.size == 44100
    return t1 - t0, t2 - t1, len(result.hits)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument("--budget-ms", type=float, default=10.0)
    ap.add_argument("--action", default="0,0,0,0")
    args = ap.parse_args(argv)
    cfg = load_config()
    action = [float(x) for x in args.action.split(",")]
    t = time.thread_time()
    warm_plan = plan_from_action(load_midi(ROOT / "midi" / "straight_eighths.mid", cfg), action, cfg)
    one_take(warm_plan, cfg, 0)  # warm-up: JIT compile or cache load, template build
    warm = time.thread_time() - t
    n = max(args.repeats, 30)
    print(f"bench_sim: 1 s of both arms + 1 s of 44.1 kHz audio, action {action}, "
          f"{n} repeats per pattern (warm-up {warm * 1e3:.0f} ms excluded), CPU ms")
    print(f"  {'pattern':18s} {'hits':>4}  {'physics':>8}  {'audio':>7}  {'total':>7}  {'p10':>6}  {'p90':>6}   (ms)")
    worst = 0.0
    for path in sorted((ROOT / "midi").glob("*.mid")):
        plan = plan_from_action(load_midi(path, cfg), action, cfg)
        rows = np.array([one_take(plan, cfg, seed)[:2] for seed in range(1, n + 1)]) * 1e3
        total = rows.sum(axis=1)
        hits = one_take(plan, cfg, 0)[2]
        p10, p50, p90 = np.percentile(total, [10, 50, 90])
        worst = max(worst, p50)
        print(f"  {path.stem:18s} {hits:4d}  {np.median(rows[:, 0]):8.2f}  {np.median(rows[:, 1]):7.2f}"
              f"  {p50:7.2f}  {p10:6.2f}  {p90:6.2f}")
    rig = SimRig(cfg)
    rig.perform(warm_plan)
    full = []
    for _ in range(n):
        t = time.thread_time()
        rig.perform(warm_plan)
        full.append(time.thread_time() - t)
    p10, p50, p90 = np.percentile(np.array(full) * 1e3, [10, 50, 90])
    print(f"  SimRig.perform, default take ({cfg.audio.pre_roll + cfg.pattern.window:.1f} s): "
          f"median {p50:.2f} ms (p10 {p10:.2f}, p90 {p90:.2f})")
    ok = worst <= args.budget_ms
    print(f"  worst median {worst:.2f} ms, budget {args.budget_ms:.1f} ms: {'PASS' if ok else 'FAIL'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
