#!/usr/bin/env python3
"""Timing budgets of the Uno firmware in simavr, as medians over repeats.

    make -C firmware avr sim && python benchmarks/bench_firmware.py [--repeats 3] [--json]

Each repeat plays firmware/tests/test_loop.py's plan (8 strokes, 1.1 s) on the simulated
Uno through SerialDriver and measures, in simulated time: how long after its control
tick's start (4 ms grid) each motor's setpoint leaves (max over the take; budget 3 ms:
arm 0 ~1 ms, arm 1 ~2 ms, a host frame just before the tick ~0.5 ms), the longest loop
pass the board reports (budget: one tick) and its overruns (0); then it lets the host go
quiet and measures the heartbeat watchdog's reaction after 3 x heartbeat (budget 5 ms).
The tests check the behaviour (one setpoint per tick, within its tick, equal to the
plan; never stopped before the watchdog); these are the margins.  Exit status 1 when a
budget is missed.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

FIRMWARE = Path(__file__).resolve().parent.parent / "firmware"
sys.path.insert(0, str(FIRMWARE / "tests"))

from test_loop import CONTROL_US, ELF, SIM, Sim, cfg_for, plan_of, tick_setpoints, watchdog_reaction  # noqa: E402

from zrob_imrl.robot.serial import SerialDriver  # noqa: E402

TARGETS = {   # metric: (budget, comparison)
    "setpoint_latency_max_us_motor1": (3000.0, "<"),
    "setpoint_latency_max_us_motor2": (3000.0, "<"),
    "max_loop_us": (float(CONTROL_US), "<"),
    "overruns": (0.0, "<="),
    "watchdog_late_ms": (5.0, "<="),
}


def one_repeat(tmp: Path, heartbeat: float) -> dict:
    out: dict[str, float] = {}
    (tmp / "play").mkdir()
    sim = Sim(tmp / "play")
    try:
        plan, t_begin, t_end = plan_of(), -0.1, 1.0
        with SerialDriver(cfg_for(sim)) as drv:
            tel = drv.perform(plan, t_begin, t_end)
        for motor in (1, 2):
            _, _, latency, _ = tick_setpoints(sim, tel, motor, t_begin, t_end)
            out[f"setpoint_latency_max_us_motor{motor}"] = float(latency.max())
            out[f"setpoint_latency_median_us_motor{motor}"] = float(np.median(latency))
        out["max_loop_us"], out["overruns"] = float(tel["max_loop_us"]), float(tel["overruns"])
    finally:
        sim.close()
    (tmp / "watchdog").mkdir()
    sim = Sim(tmp / "watchdog")
    try:
        watchdog_ms, quiet_ms, _ = watchdog_reaction(sim, heartbeat)
        out["watchdog_late_ms"] = quiet_ms - watchdog_ms
    finally:
        sim.close()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--heartbeat", type=float, default=0.2, help="robot.serial.heartbeat (watchdog 3x)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if not (ELF.exists() and SIM.exists()):
        print("bench_firmware: build the image and the harness first: make -C firmware avr sim", file=sys.stderr)
        return 2
    runs = []
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory(prefix="zrob-bench-fw-") as tmp:
            runs.append(one_repeat(Path(tmp), args.heartbeat))
    median = {k: float(np.median([r[k] for r in runs])) for k in runs[0]}
    results = {}
    for k in runs[0]:
        target, op = TARGETS.get(k, (None, None))
        ok = None if target is None else (median[k] < target if op == "<" else median[k] <= target)
        results[k] = {"median": round(median[k], 3), "target": None if target is None else f"{op} {target:g}",
                      "pass": ok, "runs": [round(r[k], 3) for r in runs]}
    doc = {"repeats": args.repeats, "control_us": CONTROL_US, "results": results,
           "pass": all(v["pass"] is not False for v in results.values())}
    if args.json:
        print(json.dumps(doc))
    else:
        print(f"Uno firmware in simavr, {args.repeats} repeats, simulated time")
        print(f"{'metric':>36} {'median':>10} {'target':>8}  verdict  runs")
        for k, v in results.items():
            verdict = "" if v["pass"] is None else "PASS" if v["pass"] else "FAIL"
            print(f"{k:>36} {v['median']:>10.3f} {v['target'] or '':>8}  {verdict:7}  {v['runs']}")
    return 0 if doc["pass"] else 1


if __name__ == "__main__":
    sys.exit(main())
