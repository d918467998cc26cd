"""Benchmark: a paper-scale training run (N = 200, T = 25, intrinsic) on the simulated rig.

Runs ``zrob_imrl.train`` with audio rendering and onset detection in the loop, and
reports where the time goes per take.  Each stage is wrapped with a timer that adds up
both wall time and CPU time of the loop's thread (``time.thread_time``; the wrappers
cost well under a microsecond a call); the run's total is the process's CPU time, the
take recorder's writer thread included.  CPU time is what counts on a shared, loaded machine:
wall time there grows with the other processes' load, CPU time hardly does.

    taskset -c 1 python benchmarks/bench_train.py [--episodes 200] [--steps 25] [--midi ...] [--set k=v]

Printed: the per-take breakdown now, the same figures before issue 19's work (recorded
below in ``BEFORE``, measured the same way) and their ratio; the CPU seconds of one
paper-scale run on one core (with fewer episodes than 200 the per-take and
per-episode costs are scaled to 5000 takes and 200 checkpoints, and the line says so;
each stage's first call, which loads what a process loads once, is kept out of its
per-call figure and counted once with the start-up);
the process's minor page faults per take (memory freed and faulted in again every take shows
there: ``zrob_imrl.memory``); and what twice the one-core rate would be (2 cores, one run per core, if two runs at once
did not slow each other: ``--machine`` runs one per core at the same time and prints the
runs per hour so measured).  ``docs/performance.md`` has the
figures and what changed.  To compare two versions fairly on a shared machine, run
both at once, one per core (``PYTHONPATH=OTHER/src taskset -c 0 python
benchmarks/bench_train.py`` beside ``taskset -c 1 python benchmarks/bench_train.py``);
``benchmarks/proto_batched_seeds.py`` measures what batching several seeds' learning
would save.

    python benchmarks/bench_train.py --machine --set train.record=false

    taskset -c 1 python benchmarks/bench_train.py --seeds 10 [--episodes 20] --set train.record=false

``--seeds K``: K single runs (seeds 0 .. K-1) one after another and, at the same time in a
forked process on the same cores, the same K seeds as one group (``zrob_imrl.group``,
their learning batched), so that both meet the same load.
Printed side by side: CPU s per run (process CPU, writer processes included) and per
take, the learning's CPU ms per seed and take (act, DDPG update, internal model), each
stage's CPU ms per call (the group's measured on each seed's thread; its learning per
seed and take), and whether each group run's ``metrics.jsonl`` is byte for byte its
single run's.
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
WALL: dict[str, float] = defaultdict(float)
CPU: dict[str, float] = defaultdict(float)
CALLS: dict[str, int] = defaultdict(int)
#: label -> CPU s of its first call: what a process pays once (imports behind it, compiled
#: kernels read from their cache, the mel filter bank), kept out of the per-call figures
FIRST: dict[str, float] = {}
PAPER_EPISODES, PAPER_STEPS = 200, 25

#: label -> CPU ms per call before issue 19 (commit 3470d91; taskset -c 1, N = 200, load
#: average 3-7 on the 2-core machine, wall 159.7 s); "checkpoints" is per episode, the rest per take
BEFORE: dict[str, float] = {
    "rig total": 5.95, "rig: arm physics": 4.62, "rig: microphone audio": 1.22,
    "onset detection": 11.06, "onset vector": 0.03, "reward and matching": 0.07,
    "agent: act": 0.18, "agent: DDPG update": 2.07, "internal model and r_int": 1.56,
    "checkpoints": 10.81, "step total": 21.34,
}
BEFORE_RUN_S = 110.5  # CPU s of the whole paper-scale run (start-up included), before

STAGES = ("rig total", "rig: arm physics", "rig: microphone audio", "onset detection",
          "onset vector", "reward and matching", "agent: act", "agent: DDPG update",
          "internal model and r_int", "checkpoints", "step total")


def timed(owner, name: str, label: str) -> None:
    """Replace ``owner.name`` by a wrapper that adds its wall and CPU time to ``label``.

    CPU time of the calling thread: the take recorder's writer thread (``train.record``)
    runs beside the loop, and its work is counted once, as "other threads".
    """
    fn = getattr(owner, name)

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        t, c = time.perf_counter(), time.thread_time()
        try:
            return fn(*args, **kwargs)
        finally:
            if label in FIRST:
                WALL[label] += time.perf_counter() - t
                CPU[label] += time.thread_time() - c
                CALLS[label] += 1
            else:  # the first call: once per process, not per take (see FIRST)
                FIRST[label] = time.thread_time() - c

    setattr(owner, name, wrapper)



def _children_cpu() -> float:
    """CPU seconds (user + system) of this process's children that have ended and been
    waited for: the take recorder's writer process, which ``train`` waits for at its end."""
    import resource

    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _page_faults() -> int:
    """The process's minor page faults so far (Unix, as ``_children_cpu``)."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=PAPER_EPISODES)
    ap.add_argument("--steps", type=int, default=PAPER_STEPS)
    ap.add_argument("--midi", default=str(ROOT / "midi" / "straight_eighths.mid"))
    ap.add_argument("--goal-s", type=float, default=30.0, help="CPU s per paper-scale run aimed at")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="config override, e.g. train.record=false (repeatable)")
    ap.add_argument("--seeds", type=int, default=0, metavar="K",
                    help="K single runs against one group of the same K seeds (zrob_imrl.group)")
    ap.add_argument("--machine", action="store_true",
                    help="one run per core at the same time: the runs per hour the whole machine gives")
    args = ap.parse_args(argv)
    if args.machine:
        return machine_mode(argv if argv is not None else sys.argv[1:])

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

    if args.seeds:
        return seeds_mode(args, train_mod)

    with tempfile.TemporaryDirectory() as tmp:
        t, c, c_main = time.perf_counter(), time.process_time(), time.thread_time()
        kids, faults = _children_cpu(), _page_faults()
        run = train_mod.train(midi=args.midi, intrinsic=True, episodes=args.episodes, steps=args.steps,
                              seed=0, quiet=True, overrides=[f"train.runs_dir={tmp}", *args.set])
        wall, cpu, cpu_main = time.perf_counter() - t, time.process_time() - c, time.thread_time() - c_main
        faults = _page_faults() - faults
        cpu += _children_cpu() - kids   # the take recorder's writer process, waited for at the run's end
        n = len(run.metrics())
    try:
        cores = sorted(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        cores = []
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"bench_train: N = {args.episodes}, T = {args.steps}, intrinsic, simulated rig, "
          f"{Path(args.midi).name}; cores {cores}, load average {load:.1f}"
          + (f"; --set {' '.join(args.set)}" if args.set else ""))
    print(f"  this run: wall {wall:6.1f} s, CPU {cpu:6.1f} s for {n} takes "
          f"({1e3 * cpu / n:5.2f} CPU ms/take)")
    print(f"  {'stage (CPU ms per call)':28s} {'now':>7} {'before':>7} {'ratio':>6} {'wall ms':>8}")
    for label in STAGES:
        calls = max(CALLS[label], 1)
        now, was = 1e3 * CPU[label] / calls, BEFORE.get(label)
        ratio = f"{now / was:6.2f}" if was else ""
        print(f"  {label:28s} {now:7.2f} {was if was is not None else float('nan'):7.2f} {ratio:>6} "
              f"{1e3 * WALL[label] / calls:8.2f}")
    episodes = max(CALLS["checkpoints"], 1)
    per_take = CPU["step total"] / max(CALLS["step total"], 1)
    per_ckpt = CPU["checkpoints"] / episodes
    threads = cpu - cpu_main  # the take recorder's feeder thread and writer process (Parquet, FLAC)
    # start-up, the first take and checkpoint (imports, kernels read from their cache: once per
    # process, so not scaled with the takes), run files, progress
    rest = cpu_main - CPU["step total"] - CPU["checkpoints"]
    first = FIRST.get("step total", 0.0) + FIRST.get("checkpoints", 0.0)
    per_take_threads = threads / max(CALLS["step total"] + ("step total" in FIRST), 1)  # over every take
    # the first take and checkpoint are in ``rest``: the others are scaled (a whole run's figure
    # is then its measured CPU to the last digit)
    takes = PAPER_EPISODES * PAPER_STEPS - ("step total" in FIRST)
    paper = (takes * per_take + PAPER_EPISODES * PAPER_STEPS * per_take_threads
             + (PAPER_EPISODES + 1 - ("checkpoints" in FIRST)) * per_ckpt + rest)
    scaled = (args.episodes, args.steps) != (PAPER_EPISODES, PAPER_STEPS)
    print(f"  other threads and processes (take recording): {1e3 * per_take_threads:.2f} CPU ms/take; "
          f"start-up and the rest: {rest:.2f} CPU s, once per process (of it the first take and "
          f"checkpoint: {first:.2f}; first onset detection {FIRST.get('onset detection', 0.0):.2f})")
    # memory given back to the kernel and faulted in again every take shows here (memory.py)
    print(f"  minor page faults of the process, its start-up included: {faults / max(1, n):.1f} per take")
    how = (f"scaled from this run's {n} takes and {episodes} checkpoints to 5000 and 201"
           if scaled else "measured")
    print(f"  paper-scale run (N = 200, T = 25) on one core: {paper:6.1f} CPU s ({how}); "
          f"before {BEFORE_RUN_S:.1f} s, ratio {paper / BEFORE_RUN_S:.2f}")
    print(f"  paper-scale runs per hour if both cores ran one this fast: {2 * 3600 / paper:6.0f} "
          f"(before {2 * 3600 / BEFORE_RUN_S:.0f}; --machine measures two at once)")
    ok = paper <= args.goal_s
    print(f"  goal {args.goal_s:.0f} CPU s per paper-scale run: {'MET' if ok else 'NOT MET'}")
    return 0


def machine_mode(argv: list[str]) -> int:
    """This benchmark once per core, all at the same time, each pinned to its core; prints
    each run's figures and the paper-scale runs per hour of the machine so measured (the runs
    share caches and memory, so each is slower than a run alone)."""
    import re
    import subprocess

    cores = sorted(os.sched_getaffinity(0))
    child = [a for a in argv if a != "--machine"]
    procs = []
    for core in cores:
        procs.append(subprocess.Popen(
            [sys.executable, os.path.abspath(__file__), *child], stdout=subprocess.PIPE, text=True,
            preexec_fn=lambda core=core: os.sched_setaffinity(0, {core})))
    outs = [p.communicate()[0] for p in procs]
    if any(p.returncode for p in procs):
        print("".join(outs))
        print("bench_train --machine: a run failed", file=sys.stderr)
        return 1
    papers, walls = [], []
    for core, out in zip(cores, outs):
        paper = float(re.search(r"paper-scale run \(N = 200, T = 25\) on one core:\s+([\d.]+) CPU s", out).group(1))
        wall, cpu, n = re.search(r"this run: wall\s+([\d.]+) s, CPU\s+([\d.]+) s for (\d+) takes", out).groups()
        papers.append(paper)
        walls.append(float(wall) if int(n) == PAPER_EPISODES * PAPER_STEPS else float("nan"))
        print(f"  core {core}: this run wall {float(wall):6.1f} s, CPU {float(cpu):6.1f} s; "
              f"paper-scale run {paper:6.1f} CPU s")
    print(f"bench_train --machine: {len(cores)} runs at once, one per core; load average "
          f"{os.getloadavg()[0]:.1f} at the end")
    per_hour = f"{3600 * len(cores) / (sum(papers) / len(papers)):.0f} by CPU time"
    if all(w == w for w in walls):  # whole paper-scale runs: their wall time is measured, not scaled
        per_hour += f", {3600 * len(cores) / (sum(walls) / len(walls)):.0f} by wall time"
    print(f"  paper-scale run, CPU s: {min(papers):.1f}-{max(papers):.1f}"
          + (f"; wall s: {min(walls):.1f}-{max(walls):.1f}" if all(w == w for w in walls) else ""))
    print(f"  paper-scale runs per hour on the machine, measured: {per_hour}")
    return 0

LEARNING_SINGLE = ("agent: act", "agent: DDPG update", "internal model and r_int")
LEARNING_GROUP = ("batched: act", "batched: DDPG update", "batched: internal model and r_int")


def seeds_mode(args, train_mod) -> int:
    """``--seeds K``: K single runs and one group of the same seeds, CPU side by side.

    After a short warm-up run (imports, first calls), the process forks: the child trains
    the group while the parent trains the single runs one after another, both on the same
    cores at the same time, so that both see the same load (each counts its own CPU)."""
    import json

    from zrob_imrl.agent.batched import BatchedSeeds
    from zrob_imrl.group import Seat, train_group

    for name, label in zip(("act", "update", "reward"), LEARNING_GROUP):
        timed(BatchedSeeds, name, label)
    K, N, T = args.seeds, args.episodes, args.steps
    sets = ["train.intrinsic=true", f"train.episodes={N}", f"train.steps={T}", *args.set]
    with tempfile.TemporaryDirectory() as tmp:
        train_mod.train(midi=args.midi, overrides=[*sets[:1], "train.episodes=1", "train.steps=2", *args.set],
                        quiet=True, run_dir=Path(tmp) / "warm-up")
        for d in (CPU, WALL, CALLS):
            d.clear()
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:  # the group
            os.close(r)
            t, c, kids = time.perf_counter(), time.process_time(), _children_cpu()
            results = train_group([Seat(Path(tmp) / f"group-{seed}", args.midi, None, (*sets, f"seed={seed}"))
                                   for seed in range(K)])
            doc = {"cpu": time.process_time() - c + _children_cpu() - kids, "wall": time.perf_counter() - t,
                   "learn": sum(CPU[x] for x in LEARNING_GROUP),
                   "stages": {x: [CPU[x], CALLS[x]] for x in (*STAGES, *LEARNING_GROUP)},
                   "failed": [repr(x) for x in results if isinstance(x, BaseException)]}
            os.write(w, json.dumps(doc).encode())
            os._exit(0)
        os.close(w)
        single, wall_single = [], 0.0
        for seed in range(K):
            t, c, kids = time.perf_counter(), time.process_time(), _children_cpu()
            train_mod.train(midi=args.midi, overrides=[*sets, f"seed={seed}"], quiet=True,
                            run_dir=Path(tmp) / f"single-{seed}")
            single.append(time.process_time() - c + _children_cpu() - kids)
            wall_single += time.perf_counter() - t
        learn_single = sum(CPU[x] for x in LEARNING_SINGLE)
        with os.fdopen(r) as f:
            doc = json.loads(f.read())
        os.waitpid(pid, 0)
        group, wall_group, learn_group, failed = doc["cpu"], doc["wall"], doc["learn"], doc["failed"]
        same = sum((Path(tmp) / f"group-{s}" / "metrics.jsonl").read_bytes()
                   == (Path(tmp) / f"single-{s}" / "metrics.jsonl").read_bytes() for s in range(K))
    takes = N * T
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"bench_train --seeds {K}: N = {N}, T = {T}, intrinsic, simulated rig, {Path(args.midi).name}; "
          f"load average {load:.1f}" + (f"; --set {' '.join(args.set)}" if args.set else ""))
    print("  single runs and the group at the same time, in two processes on the same cores")
    one, per = sum(single) / K, group / K
    scale = PAPER_EPISODES * PAPER_STEPS / takes
    print(f"  {'CPU per run':34s} {'single':>9} {'group':>9} {'ratio':>6}")
    print(f"  {'this run (s)':34s} {one:9.2f} {per:9.2f} {per / one:6.2f}")
    print(f"  {'per take (ms)':34s} {1e3 * one / takes:9.2f} {1e3 * per / takes:9.2f}")
    print(f"  {'learning per seed and take (ms)':34s} {1e3 * learn_single / (K * takes):9.2f} "
          f"{1e3 * learn_group / (K * takes):9.2f} {learn_group / max(learn_single, 1e-12):6.2f}")
    print(f"  {'paper-scale run (s)':34s} {one * scale:9.1f} {per * scale:9.1f}"
          + ("   (scaled from this run's takes)" if scale != 1 else ""))
    print(f"  {'runs per hour, 2 cores this fast':34s} {2 * 3600 / (one * scale):9.0f} "
          f"{2 * 3600 / (per * scale):9.0f}")
    print(f"  {'stage (CPU ms per call)':34s} {'single':>9} {'group':>9}   (group: the seeds' loops, "
          "their learning batched)")
    stages = doc["stages"]
    for label in STAGES:
        if label in LEARNING_SINGLE:
            continue
        g_cpu, g_calls = stages[label]
        print(f"  {label:34s} {1e3 * CPU[label] / max(CALLS[label], 1):9.2f} {1e3 * g_cpu / max(g_calls, 1):9.2f}")
    for one_label, group_label in zip(LEARNING_SINGLE, LEARNING_GROUP):
        g_cpu, _ = stages[group_label]
        print(f"  {one_label + ' (per seed)':34s} {1e3 * CPU[one_label] / max(CALLS[one_label], 1):9.2f} "
              f"{1e3 * g_cpu / (K * takes):9.2f}")
    print(f"  wall: {wall_single:.1f} s for the {K} single runs, {wall_group:.1f} s for the group")
    print(f"  group runs whose metrics.jsonl is byte for byte the single run's: {same}/{K}"
          + (f"; {len(failed)} failed: {failed[0]}" if failed else ""))
    return 0 if same == K and not failed else 1


if __name__ == "__main__":
    sys.exit(main())
