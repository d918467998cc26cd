"""How sensitive is the simulated pair to 1 % parameter changes (paper Fig. 3)?

Over a grid of 3 s two-arm rolls (stroke frequency f, amplitude A) it changes the
stroke frequency, both springs' stiffness or both rest angles by 1 % and counts the
rolls whose hit sequence changes (a different hit count, or a hit moved by > 1 ms).

    python benchmarks/sensitivity_scan.py
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from zrob_imrl import load_config
from zrob_imrl.sim import simulate
from zrob_imrl.trajectory import Stroke, make_plan


def roll(f: float, A: float, B: float, duration: float = 3.0):
    n = int(duration * f)
    strokes = [Stroke("right", 0.1 + i / f, f, A, B) for i in range(n)]
    strokes += [Stroke("left", 0.1 + (i + 0.5) / f, f, A, B) for i in range(n)]
    return make_plan(duration, ["right", "left"], strokes)


def changed(a, b) -> bool:
    ta, tb = np.array([h.time for h in a.hits]), np.array([h.time for h in b.hits])
    return len(ta) != len(tb) or bool(np.abs(ta - tb).max() > 1e-3)


def main() -> None:
    cfg = load_config()
    arms = {a.name: a.physics for a in cfg.arms}
    B = cfg.arms[0].B
    rows = []
    for f in np.arange(3.0, 11.51, 0.5):
        for A in np.linspace(math.pi / 8, math.pi / 4, 4):
            plan = roll(f, A, B)
            base = simulate(plan, arms, cfg.drum, cfg.sim)
            faster = make_plan(plan.duration, plan.arms, [replace(s, f=s.f * 1.01) for s in plan.strokes])
            stiff = {n: replace(p, k=1.01 * p.k) for n, p in arms.items()}
            rest = {n: replace(p, phi_rest=1.01 * p.phi_rest) for n, p in arms.items()}
            rows.append([changed(base, simulate(faster, arms, cfg.drum, cfg.sim)),
                         changed(base, simulate(plan, stiff, cfg.drum, cfg.sim)),
                         changed(base, simulate(plan, rest, cfg.drum, cfg.sim))])
    r = np.array(rows)
    print(f"sensitivity_scan: {len(r)} rolls of 3 s (f 3-11.5 Hz, A pi/8-pi/4)")
    for i, name in enumerate(("frequency", "spring stiffness", "rest angle")):
        print(f"  1 % {name:17s} changes the hit sequence in {100 * r[:, i].mean():5.1f} % of rolls")
    print(f"  all three                      in {100 * r.all(axis=1).mean():5.1f} % of rolls")


if __name__ == "__main__":
    main()
