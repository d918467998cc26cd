#!/usr/bin/env python3
"""Stream both motors at robot.can.rate (default 500 Hz) for 10 s against simulated AK motors.

    python benchmarks/bench_can.py [--seconds 10] [--rate 500] [--realtime]

Runs on python-can's in-process virtual bus (no network traffic).  Prints the achieved
rate, median and 99th-percentile period jitter and deadline misses (a tick sent more than
half a period late).  Target: p99 jitter < 1 ms.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import uuid

from zrob_imrl import load_config
from zrob_imrl.robot.can import CanDriver
from zrob_imrl.robot.sim import SimAkMotors
from zrob_imrl.trajectory import Stroke, make_plan


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=500.0)
    ap.add_argument("--realtime", action="store_true",
                    help="ask for SCHED_FIFO (robot.can.realtime; off by default, see docs/hardware.md)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    channel = f"zrob-bench-{uuid.uuid4().hex}"
    cfg = load_config(overrides=["robot.can.interface=virtual", f"robot.can.channel={channel}",
                                 f"robot.can.rate={args.rate}", "robot.lead=0",
                                 f"robot.can.realtime={'true' if args.realtime else 'false'}"])
    # a stroke every 0.25 s on each arm, alternating
    strokes = [Stroke("right" if i % 2 == 0 else "left", 0.125 * i + 0.1, 8.0, math.pi / 6, math.pi / 12)
               for i in range(int(args.seconds / 0.125) - 1)]
    plan = make_plan(args.seconds, ("right", "left"), strokes)
    # with --realtime the simulated motors get real-time priority as well
    with SimAkMotors(channel, {1: "AK80-6", 2: "AK80-6"}, realtime=args.realtime), \
            CanDriver(cfg) as drv:
        tel = drv.perform(plan, 0.0, args.seconds)
    doc = {"seconds": args.seconds, "target_rate_hz": args.rate, "motors": 2,
           "achieved_rate_hz": round(tel["rate"], 3), "ticks": tel["ticks"],
           "frames_sent": 2 * tel["ticks"], "replies": tel["replies"],
           "jitter_median_ms": round(1e3 * tel["jitter_median"], 4),
           "jitter_p99_ms": round(1e3 * tel["jitter_p99"], 4),
           "jitter_max_ms": round(1e3 * tel["jitter_max"], 4),
           "deadline_misses": tel["misses"], "skipped_setpoints": tel["skipped"],
           "realtime_thread": tel["realtime"], "target_p99_ms": 1.0,
           "pass": tel["jitter_p99"] < 1e-3}
    if args.json:
        print(json.dumps(doc))
    else:
        for k, v in doc.items():
            print(f"{k:>20}: {v}")
    return 0 if doc["pass"] else 1


if __name__ == "__main__":
    sys.exit(main())
