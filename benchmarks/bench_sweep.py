"""Runs per hour: the same runs as a ``zrob sweep`` on local Ray vs one after the other.

Paper-scale runs by default (N = 200 episodes of T = 25 steps, intrinsic reward, one
pattern, seeds 0..RUNS-1).  First the runs are started one after the other, each as a
plain ``zrob train`` process; then the same runs as one sweep on a local Ray cluster of
``--cpus`` cores (one CPU per task; a task trains up to ``--group-seeds`` seeds together,
the sweep's default).  Printed: runs per hour of each, their ratio, the
median seconds per run, and the overhead per run: the wall-clock time per run and CPU
slot that is not the training loop itself (``elapsed_s`` in ``run.json``), i.e. process
start and imports for the plain runs, and Ray's start, scheduling, worker start and the
one-take evaluation of each run for the sweep.

    python benchmarks/bench_sweep.py [--episodes 200] [--steps 25] [--runs 4] [--cpus 2] [--group-seeds K] [--set KEY=VALUE]
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from zrob_imrl.sweep import GROUP_SEEDS

ROOT = Path(__file__).resolve().parent.parent


def sequential(midi: Path, args: argparse.Namespace, where: Path) -> tuple[float, list[float], list[float]]:
    """Total wall time, per-run wall times and per-run training-loop times of plain processes."""
    walls, loops = [], []
    t0 = time.perf_counter()
    for seed in range(args.runs):
        runs = where / f"seed-{seed}"
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "zrob_imrl", "train", "--midi", str(midi), "--intrinsic",
                        "--episodes", str(args.episodes), "--steps", str(args.steps), "--seed", str(seed),
                        "--runs-dir", str(runs), "--quiet", *[x for kv in args.set for x in ("--set", kv)]],
                       check=True, stdout=subprocess.DEVNULL)
        walls.append(time.perf_counter() - t)
        loops.append(json.loads(next(runs.glob("*/run.json")).read_text())["elapsed_s"])
    return time.perf_counter() - t0, walls, loops


def on_ray(midi: Path, args: argparse.Namespace, where: Path) -> tuple[float, list[float], list[float]]:
    """Total wall time (Ray's start and stop included), per-run task times and each run's share
    of its task's training loop: a task trains its seeds together in one loop on one CPU, and
    each seed records the task's wall time as its ``elapsed_s``."""
    from zrob_imrl.sweep import execution_order, grid_from_dict, plan, run_sweep, tasks

    grid = grid_from_dict({"name": "bench", "patterns": [str(midi)], "seeds": {"from": 0, "count": args.runs},
                           "episodes": args.episodes, "steps": args.steps,
                           "set": list(args.set), "settings": {"int": {"intrinsic": True}},
                           "evaluate": {"takes": 1}})
    seats = {spec.path: len(task) for task in tasks(execution_order(plan(grid, where)), args.cpus, args.group_seeds)
             for spec in task}   # the grouping the sweep will use
    t0 = time.perf_counter()
    res = run_sweep(grid, where, num_cpus=args.cpus, quiet=True, report_at_end=False, group_seeds=args.group_seeds)
    total = time.perf_counter() - t0
    if res.failed:
        raise SystemExit(f"bench_sweep: runs failed: {res.failed}")
    loops = [json.loads((path / "run.json").read_text())["elapsed_s"] / k for path, k in sorted(seats.items())]
    return total, list(res.seconds.values()), loops


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--steps", type=int, default=25)
    ap.add_argument("--runs", type=int, default=4, help="runs in each mode (seeds 0..RUNS-1)")
    ap.add_argument("--cpus", type=int, default=2, help="cores of the local Ray cluster")
    ap.add_argument("--midi", default=str(ROOT / "midi" / "straight_eighths.mid"))
    ap.add_argument("--group-seeds", type=int, default=GROUP_SEEDS,
                    help=f"the sweep's --group-seeds (default {GROUP_SEEDS}, the sweep's own; 1: a Ray task per run)")
    ap.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="config overrides of every run in both modes (default: train.record=false, as the "
                         "experiment's grids)")
    args = ap.parse_args(argv)
    args.set = ["train.record=false"] if args.set is None else args.set
    midi = Path(args.midi).resolve()
    print(f"{args.runs} runs of N = {args.episodes} episodes x T = {args.steps} steps ({midi.name}, intrinsic), "
          f"one after the other, then as a sweep on local Ray with {args.cpus} CPUs; --set {' '.join(args.set)}",
          flush=True)
    tmp = Path(tempfile.mkdtemp(prefix="bench_sweep-"))
    try:
        s_total, s_walls, s_loops = sequential(midi, args, tmp / "plain")
        r_total, r_tasks, r_loops = on_ray(midi, args, tmp / "sweep")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    med = statistics.median
    s_rate, r_rate = 3600 * args.runs / s_total, 3600 * args.runs / r_total
    s_over = (s_total - sum(s_loops)) / args.runs
    r_over = (r_total * min(args.cpus, args.runs) - sum(r_loops)) / args.runs
    print(f"{'':22} {'runs/h':>8} {'total s':>8} {'s/run':>8} {'loop s/run':>10} {'overhead s/run':>14}")
    print(f"{'one after the other':22} {s_rate:8.1f} {s_total:8.1f} {med(s_walls):8.1f} {med(s_loops):10.1f} {s_over:14.1f}")
    print(f"{f'sweep, Ray {args.cpus} CPUs':22} {r_rate:8.1f} {r_total:8.1f} {med(r_tasks):8.1f} {med(r_loops):10.1f} {r_over:14.1f}")
    print(f"ratio (sweep / one after the other): {r_rate / s_rate:.2f}x the runs per hour; "
          f"Ray's overhead per run: {r_over:.1f} s against {s_over:.1f} s for a plain process "
          f"(s/run: the process's wall time, or the Ray task's; loop: the training loop's share of a CPU "
          f"per run, a task's seconds divided among its seeds in the sweep)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
