#!/usr/bin/env python3
"""Timing targets of the CAN driver against simulated AK motors, as medians over repeats.

    python benchmarks/bench_can.py [--seconds 10] [--repeats 3] [--takes 3] [--rate 500] [--realtime] [--json]

Each repeat streams both motors at robot.can.rate (default 500 Hz) for ``--seconds`` and
then performs ``--takes`` calibration strokes on a CAN HardwareRig whose fake microphone
clicks when motor 1 receives its lowest setpoint (tests/test_hardware_rig.py's
FakeRecorder).  It reports the deadline misses (a tick woken more than half a period
late), the skipped setpoints, the median and 99th-percentile period jitter, and the
alignment error of a take (the onset heard minus the commanded lowest point, in pattern
time, with audio.latency = 0): the medians over repeats, each with its target and PASS or
FAIL.  The tests check the behaviour (every setpoint sent or skipped, none early or
stale, the take aligned by the driver's start) on any machine; these numbers need a
quiet one.  A repeat stopped by a fault (a motor silent past robot.can.reply_timeout
while the host stalls) is reported and fails the run.  python-can's in-process virtual
bus only: no network traffic.  Exit status 1 when a target fails.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import uuid
from pathlib import Path

import numpy as np

from zrob_imrl import load_config
from zrob_imrl.errors import DriverError
from zrob_imrl.robot.can import CanDriver
from zrob_imrl.robot.sim import SimAkMotors
from zrob_imrl.trajectory import Stroke, make_plan

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

# (metric, target, what the target means); misses are per 1000 ticks
TARGETS = {
    "deadline_misses_per_1000_ticks": (1.0, "<="),
    "jitter_median_ms": (0.1, "<"),
    "jitter_p99_ms": (1.0, "<"),
    "alignment_error_ms": (6.0, "abs<"),     # |median onset - commanded lowest point|
    "alignment_spread_ms": (3.0, "<"),       # SD over the takes of a repeat
}


def stream(seconds: float, rate: float, realtime: bool) -> dict:
    """One ``seconds`` stream of a stroke every 0.125 s, alternating arms."""
    channel = f"zrob-bench-{uuid.uuid4().hex}"
    cfg = load_config(overrides=["robot.can.interface=virtual", f"robot.can.channel={channel}",
                                 f"robot.can.rate={rate}", "robot.lead=0",
                                 f"robot.can.realtime={'true' if realtime else 'false'}"])
    strokes = [Stroke("right" if i % 2 == 0 else "left", 0.125 * i + 0.1, 8.0, math.pi / 6, math.pi / 12)
               for i in range(int(seconds / 0.125) - 1)]
    plan = make_plan(seconds, ("right", "left"), strokes)
    # with --realtime the simulated motors get real-time priority as well
    with SimAkMotors(channel, {1: "AK80-6", 2: "AK80-6"}, realtime=realtime), CanDriver(cfg) as drv:
        tel = drv.perform(plan, 0.0, seconds)
    return {"ticks": tel["ticks"], "rate_hz": tel["rate"], "misses": tel["misses"], "skipped": tel["skipped"],
            "deadline_misses_per_1000_ticks": 1e3 * tel["misses"] / len(tel["t"]),
            "jitter_median_ms": 1e3 * tel["jitter_median"], "jitter_p99_ms": 1e3 * tel["jitter_p99"],
            "jitter_max_ms": 1e3 * tel["jitter_max"]}


def alignment(takes: int, realtime: bool) -> dict:
    """Onset minus commanded lowest point over ``takes`` single strokes of a CAN rig."""
    from test_hardware_rig import FakeRecorder, first_onset, lowest_setpoint_times

    from zrob_imrl.calibrate import calibration_plan
    from zrob_imrl.rig import HardwareRig

    channel = f"zrob-bench-{uuid.uuid4().hex}"
    cfg = load_config(overrides=["rig=can", "robot.can.interface=virtual", f"robot.can.channel={channel}",
                                 "robot.lead=0.05", "audio.latency=0.0", "pattern.window=1.0",
                                 f"robot.can.realtime={'true' if realtime else 'false'}"])
    plan = calibration_plan(cfg, "right")
    errors = []
    with SimAkMotors(channel, realtime=realtime) as sim:
        clicks = lambda: lowest_setpoint_times(sim[1])  # noqa: E731
        with HardwareRig(cfg, recorder=FakeRecorder(cfg.audio.sr, clicks)) as rig:
            for _ in range(takes):
                take = rig.perform(plan)
                errors.append(first_onset(take, cfg) - plan.strokes[0].time)
    e = 1e3 * np.asarray(errors)
    return {"alignment_error_ms": float(np.median(e)),
            "alignment_spread_ms": float(np.std(e, ddof=1)) if len(e) > 1 else 0.0}


def verdict(name: str, value: float) -> bool:
    target, op = TARGETS[name]
    return {"<=": value <= target, "<": value < target, "abs<": abs(value) < target}[op]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--takes", type=int, default=3, help="calibration takes per repeat for the alignment error")
    ap.add_argument("--rate", type=float, default=500.0)
    ap.add_argument("--realtime", action="store_true",
                    help="ask for SCHED_FIFO (robot.can.realtime; off by default, see docs/hardware.md)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    runs, faults = [], []
    for _ in range(args.repeats):
        try:   # a motor silent past robot.can.reply_timeout stops a take: a result too
            runs.append({**stream(args.seconds, args.rate, args.realtime), **alignment(args.takes, args.realtime)})
        except DriverError as exc:
            faults.append(str(exc))
    if not runs:
        print(f"bench_can: every repeat stopped with a fault: {faults}", file=sys.stderr)
        return 1
    median = {k: float(np.median([r[k] for r in runs])) for k in runs[0]}
    results = {k: {"median": round(median[k], 4), "target": f"{TARGETS[k][1]} {TARGETS[k][0]:g}",
                   "pass": verdict(k, median[k]), "runs": [round(r[k], 4) for r in runs]}
               for k in TARGETS}
    doc = {"seconds": args.seconds, "repeats": args.repeats, "takes": args.takes, "target_rate_hz": args.rate,
           "realtime": args.realtime, "rate_hz": round(median["rate_hz"], 3),
           "misses": [r["misses"] for r in runs], "skipped": [r["skipped"] for r in runs],
           "jitter_max_ms": [round(r["jitter_max_ms"], 3) for r in runs],
           "faults": faults, "results": results,
           "pass": not faults and all(v["pass"] for v in results.values())}
    if args.json:
        print(json.dumps(doc))
    else:
        print(f"CAN stream {args.seconds:g} s at {args.rate:g} Hz, {args.repeats} repeats "
              f"(realtime={args.realtime}); rate {doc['rate_hz']} Hz, misses {doc['misses']}, "
              f"skipped {doc['skipped']}, max jitter {doc['jitter_max_ms']} ms")
        for f in faults:
            print(f"repeat stopped (FAIL): {f}")
        print(f"{'metric':>32} {'median':>9} {'target':>9}  verdict  runs")
        for k, v in results.items():
            print(f"{k:>32} {v['median']:>9.4f} {v['target']:>9}  {'PASS' if v['pass'] else 'FAIL':7}  {v['runs']}")
    return 0 if doc["pass"] else 1


if __name__ == "__main__":
    sys.exit(main())
